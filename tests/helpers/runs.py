"""Small helpers to run configs in-process for the tests (no files written)."""

import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import slabsph

REPO = Path(__file__).resolve().parents[2]
CONFIGS = REPO / "configs"


def run_config(name, overrides=(), write=False, outdir=None):
    """Load ``configs/<name>.toml`` with overrides, run it to t_end; return the Simulation."""
    cfg = slabsph.load_config(CONFIGS / f"{name}.toml", list(overrides))
    sim = slabsph.Simulation(cfg)
    sim.run(outdir=outdir, write=write)
    return sim


#: CLI runs of this test session: (config, --set overrides) -> (output directory, wall seconds)
_CLI_RUNS = {}


def cli_run(tmp_path_factory, name, overrides=()):
    """``slabsph run configs/<name>.toml --quiet`` with ``--set`` overrides, once per test
    session (test modules that need the same run share it, e.g. the seed run); returns the
    output directory and the wall time of the run in seconds."""
    key = (name, tuple(overrides))
    if key not in _CLI_RUNS:
        out = tmp_path_factory.mktemp(name)
        sets = [arg for o in overrides for arg in ("--set", o)]
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "slabsph.cli", "run", str(CONFIGS / f"{name}.toml"),
                               "--output", str(out), "--quiet", *sets], cwd=REPO, capture_output=True,
                              text=True)
        wall = time.perf_counter() - t0
        assert proc.returncode == 0, proc.stderr
        _CLI_RUNS[key] = (out, wall)
    return _CLI_RUNS[key]


def field_mode_amplitude(ions, k):
    """Amplitude of the ``sin(k z)`` Fourier mode of the ion field ``B``, volume-weighted
    with the ions' SPH volumes ``m / rho_i`` (the ad_diffusion observable)."""
    vol = ions.m / ions.rho_i
    return 2 * np.sum(vol * (ions.B - np.mean(ions.B)) * np.sin(k * ions.z)) / np.sum(vol)
