"""Compiled and cached code give bitwise the same step.

A restart continues in a new process, which loads the kernels from Numba's cache, while the
uninterrupted run may have compiled them itself. Both must compute the same bits (with
fast-math reassociation in the vectorised sweeps they did not, nor with FMA contraction in
the force walks and the closing pass). Two subprocesses share a fresh cache directory: the
first compiles everything, the second loads it.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]

SCRIPT = """
import json, sys
import numpy as np
import slabsph
config, out, outdir, overrides, steps = sys.argv[1:6]
cfg = slabsph.load_config(config, ["output.dir='" + outdir + "'", "output.times=[0.0]"]
                          + json.loads(overrides))
sim = slabsph.Simulation(cfg)
for _ in range(int(steps)):
    sim.step()
fields = {"dt": np.array([sim.clock.dt])}
for species, ps in (("neutral", sim.neutrals), ("ion", sim.ions)):
    if ps is None:
        continue
    for name in ("z", "v", "u", "h", "rho", "alpha", "acc", "dudt", "v_d", "dBdt", "B"):
        if hasattr(ps, name):
            fields[species + "." + name] = getattr(ps, name)
np.savez(out, **fields)
"""

#: (config, overrides, steps). The seed slab (two fluids, the super steps' drift kernels,
#: cooling); Sod's tube (the force walks and the viscosity switch of the closing pass, whose
#: FMA contraction made the two differ: the accelerations after the first evaluation, the
#: time step after 5 steps).
CASES = {
    "seed_paper": ("seed_paper.toml", ["run.t_end=1.0", "particles.n_neutral=600",
                                       "particles.n_ion=600"], 3),
    "sod": ("sod.toml", [], 20),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_compiled_and_cached_kernels_agree_bitwise(tmp_path, case):
    config, overrides, steps = CASES[case]
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba_cache"),
           "PYTHONPATH": os.pathsep.join([str(REPO)] + ([os.environ["PYTHONPATH"]]
                                                         if os.environ.get("PYTHONPATH") else []))}
    outputs = []
    for k in range(2):            # the first run compiles and caches, the second loads
        out = tmp_path / f"state{k}.npz"
        proc = subprocess.run([sys.executable, "-c", SCRIPT, str(REPO / "configs" / config),
                               str(out), str(tmp_path / f"run{k}"), json.dumps(overrides),
                               str(steps)], cwd=REPO, env=env, capture_output=True, text=True,
                              timeout=600)
        assert proc.returncode == 0, proc.stderr[-3000:]
        outputs.append(np.load(out))
    differ = {name: float(np.max(np.abs(outputs[0][name] - outputs[1][name])))
              for name in outputs[0].files
              if not np.array_equal(outputs[0][name], outputs[1][name], equal_nan=True)}
    assert not differ, f"compiled and cached kernels differ (largest difference by field): {differ}"
