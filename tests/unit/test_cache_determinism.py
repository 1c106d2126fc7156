"""Compiled and cached code give bitwise the same step.

A restart continues in a new process, which loads the kernels from Numba's cache, while the
uninterrupted run may have compiled them itself. Both must compute the same bits (with
fast-math reassociation in the vectorised sweeps they did not). Two subprocesses share a
fresh cache directory: the first compiles everything, the second loads it.
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]

SCRIPT = """
import sys
import numpy as np
import slabsph
cfg = slabsph.load_config(sys.argv[1], ["output.dir='" + sys.argv[3] + "'", "run.t_end=1.0",
                                        "output.times=[0.0]", "particles.n_neutral=600",
                                        "particles.n_ion=600"])
sim = slabsph.Simulation(cfg)
for _ in range(3):
    sim.step()
fields = {}
for species, ps in (("neutral", sim.neutrals), ("ion", sim.ions)):
    for name in ("z", "v", "h", "rho", "acc", "dudt", "v_d", "dBdt", "B"):
        if hasattr(ps, name):
            fields[species + "." + name] = getattr(ps, name)
np.savez(sys.argv[2], **fields)
"""


def test_compiled_and_cached_kernels_agree_bitwise(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba_cache"),
           "PYTHONPATH": os.pathsep.join([str(REPO)] + ([os.environ["PYTHONPATH"]]
                                                         if os.environ.get("PYTHONPATH") else []))}
    outputs = []
    for k in range(2):            # the first run compiles and caches, the second loads
        out = tmp_path / f"state{k}.npz"
        proc = subprocess.run([sys.executable, "-c", SCRIPT, str(REPO / "configs" / "seed_paper.toml"),
                               str(out), str(tmp_path / f"run{k}")], cwd=REPO, env=env,
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr[-3000:]
        outputs.append(np.load(out))
    differ = [name for name in outputs[0].files
              if not np.array_equal(outputs[0][name], outputs[1][name], equal_nan=True)]
    assert not differ, f"compiled and cached kernels differ in {differ}"
