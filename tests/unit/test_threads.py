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


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 Numba threads")
@pytest.mark.parametrize("n", [50_000, 100_003])
def test_chunked_reductions_do_not_depend_on_threads(n):
    """The slab field's prefix sum and the energy budget's sums run over chunks that depend
    on N alone (balanced for 2 threads: 50000 particles made 4 fixed chunks of the field,
    2 full ones for one thread, 1 full and 1 short for the other), so 1 and 2 threads give
    the same bits."""
    from slabsph.diagnostics import mass_weighted_sums
    from slabsph.physics.gravity import slab_gravity

    rng = np.random.default_rng(n)
    z = np.sort(rng.uniform(0.0, 10.0, n))
    m, a, b, c = (rng.uniform(0.1, 10.0, n) for _ in range(4))
    out = {}
    try:
        for threads in (1, 2):
            numba.set_num_threads(threads)
            fields = []
            for periodic in (False, True):
                g, acc = np.empty(n), np.ones(n)
                slab_gravity(z, m, 1.0, periodic, 10.0, g, acc)
                fields += [g, acc]
            out[threads] = (fields, mass_weighted_sums(m, a, b, c))
    finally:
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    for k, (one, two) in enumerate(zip(out[1][0], out[2][0])):
        worst = float(np.max(np.abs(one - two)))
        assert worst == 0.0, f"slab field array {k}: 1 vs 2 threads differ by up to {worst:.3e}"
    assert out[1][1] == out[2][1], f"weighted sums: 1 thread {out[1][1]}, 2 threads {out[2][1]}"
