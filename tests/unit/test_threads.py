"""One and two Numba threads give the same answers (every particle gathers its own sums, or
the force sweep sums in fixed chunks whatever the thread count)."""

import numba
import numpy as np
import pytest

from tests.helpers.runs import run_config

#: Every sum runs in the same order on any thread count: identical to round-off.
THREAD_TOL = 1e-14


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 Numba threads")
def test_one_and_two_threads_agree():
    runs = {}
    for threads in (1, 2):
        sim = run_config("sod", [f"run.threads={threads}", "run.t_end=0.05", "output.times=[0.05]"])
        runs[threads] = sim.neutrals
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    for name in ("z", "v", "u", "rho", "h", "acc", "dudt", "alpha"):
        a, b = getattr(runs[1], name), getattr(runs[2], name)
        diff = float(np.max(np.abs(a - b)) / max(np.max(np.abs(a)), 1e-300))
        assert diff <= THREAD_TOL, f"{name}: 1 vs 2 threads differ by {diff:.2e} (relative)"
