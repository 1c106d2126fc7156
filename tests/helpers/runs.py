"""Small helpers to run configs in-process for the tests (no files written)."""

from pathlib import Path

import slabsph

REPO = Path(__file__).resolve().parents[2]
CONFIGS = REPO / "configs"


def run_config(name, overrides=(), write=False, outdir=None):
    """Load ``configs/<name>.toml`` with overrides, run it to t_end; return the Simulation."""
    cfg = slabsph.load_config(CONFIGS / f"{name}.toml", list(overrides))
    sim = slabsph.Simulation(cfg)
    sim.run(outdir=outdir, write=write)
    return sim
