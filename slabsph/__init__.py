"""slabsph: two-fluid SPH of ambipolar diffusion and thermal phases in a 1D molecular-cloud slab.

Python API (the same path the ``slabsph`` command takes):

>>> import slabsph
>>> cfg = slabsph.load_config("configs/sod.toml", ["run.t_end=0.1"])
>>> sim = slabsph.Simulation(cfg)
>>> summary = sim.run()
>>> snap = slabsph.read_snapshot(summary["snapshots"][-1])
"""

__version__ = "0.1.0"

from .config import ConfigError, load_config  # noqa: E402
from .output import read_ev, read_snapshot  # noqa: E402
from .simulation import Simulation  # noqa: E402
from . import kernel_cache  # noqa: E402

kernel_cache.refresh()     # (before any kernel runs: a cached caller may hold a callee's old code)

__all__ = ["ConfigError", "Simulation", "load_config", "read_snapshot", "read_ev", "__version__"]
