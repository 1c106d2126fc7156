"""The sorted 1D interaction ranges against a brute-force O(N^2) neighbour search."""

import numpy as np
import pytest

from slabsph.neighbours import _CHUNK, _SCAN_CHUNK, pair_ranges, support_reach


def _inputs(kind, n, rng):
    if kind == "random":
        z = np.sort(rng.uniform(0.0, 1.0, n))
        h = rng.uniform(0.5, 3.0, n) / n
    elif kind == "clustered":
        z = np.sort(np.concatenate([rng.normal(0.3, 0.01, n // 2), rng.normal(0.7, 0.1, n - n // 2)]))
        # h roughly inversely proportional to the local density, with scatter
        dens = np.gradient(np.arange(n), z)
        h = 1.2 / np.maximum(dens, 1.0) * rng.uniform(0.7, 1.5, n)
    elif kind == "jittered":  # regular spacing, h close to 1.2 spacings (as in the runs)
        z = np.sort((np.arange(n) + rng.uniform(-0.2, 0.2, n)) / n)
        h = 1.2 / n * rng.uniform(0.95, 1.05, n)
    else:  # sorted lattice with smoothly varying h
        z = np.linspace(0.0, 1.0, n)
        h = (1.0 + 5.0 * z**2) * 1.2 / n
    return z, h


@pytest.mark.parametrize("self_sources", [False, True])
@pytest.mark.parametrize("kind", ["random", "clustered", "sorted", "jittered"])
def test_ranges_match_brute_force(kind, self_sources):
    """Ranges of the particles among themselves, by searches or (``self_sources``, where a
    window of 3 places holds the pairs: the jittered lattice, whose end chunks count for all
    but their outer targets) by counts over that window; these must be the searches' ranges
    exactly."""
    rng = np.random.default_rng(7)
    n = 3 * _CHUNK if kind == "jittered" else 600
    z, h = _inputs(kind, n, rng)
    lo = np.empty(n, dtype=np.int64)
    hi = np.empty(n, dtype=np.int64)
    pair_ranges(z, h, z, h, lo, hi, np.empty(z.size), np.empty(z.size), self_sources)
    if self_sources:
        lo_s, hi_s = np.empty_like(lo), np.empty_like(hi)
        pair_ranges(z, h, z, h, lo_s, hi_s, np.empty(z.size), np.empty(z.size), False)
        assert np.array_equal(lo, lo_s) and np.array_equal(hi, hi_s), \
            f"windowed ranges differ from the searched ones at {np.sum((lo != lo_s) | (hi != hi_s))} targets"
    r = np.abs(z[:, None] - z[None, :])
    brute = r < 2.0 * np.maximum(h[:, None], h[None, :])
    missing = 0
    for i in range(n):
        idx = np.nonzero(brute[i])[0]
        missing += np.sum((idx < lo[i]) | (idx >= hi[i]))
    assert missing == 0, f"{missing} neighbour pairs fall outside the interaction ranges ({kind})"
    # the range is tight: its end points are true neighbours, so no sweep is wasted
    ends_ok = sum(brute[i, lo[i]] and brute[i, hi[i] - 1] for i in range(n))
    assert ends_ok == n, f"{n - ends_ok} ranges are wider than their neighbour sets ({kind})"
    # symmetric pair sets: j in range(i) whenever i in range(j) for true neighbours
    found = np.zeros_like(brute)
    for i in range(n):
        found[i, lo[i]:hi[i]] = True
    assert np.array_equal(found & brute, brute), "pair search is not symmetric"


@pytest.mark.parametrize("kind", ["random", "clustered", "sorted", "jittered"])
def test_cross_species_ranges_match_brute_force(kind):
    rng = np.random.default_rng(11)
    if kind == "jittered":
        # both species on jittered lattices of the same spacing, as ions and neutrals are
        zs, hs = _inputs(kind, 3 * _CHUNK, rng)
        zt, ht = _inputs(kind, 3 * _CHUNK, rng)
        zt = zt + 0.5 / zt.size
    else:
        zs, hs = _inputs(kind, 400, rng)
        zt, ht = _inputs("random", 300, rng)
        zt = rng.permutation(zt)  # targets need not be sorted
    lo = np.empty(zt.size, dtype=np.int64)
    hi = np.empty(zt.size, dtype=np.int64)
    pair_ranges(zt, ht, zs, hs, lo, hi, np.empty(zs.size), np.empty(zs.size))
    brute = np.abs(zt[:, None] - zs[None, :]) < 2.0 * np.maximum(ht[:, None], hs[None, :])
    for t in range(zt.size):
        idx = np.nonzero(brute[t])[0]
        assert np.all((idx >= lo[t]) & (idx < hi[t])), f"target {t}: neighbours outside its range"
        if idx.size:
            assert lo[t] == idx[0] and hi[t] == idx[-1] + 1, f"target {t}: range not tight"


def test_number_density_h_keeps_the_neighbour_number():
    from slabsph.neighbours import number_density_h
    n = 200
    zs = (np.arange(-20, n + 20) + 0.5) / n
    h = np.full(zs.size, 1.0 / n)
    dens = np.empty(zs.size)
    it = np.zeros(zs.size, dtype=np.int64)
    number_density_h(zs, zs, 20, 20 + n, h, 1.2, 1e-10, 50, dens, it, np.empty(zs.size, np.int64))
    inner = slice(20, 20 + n)
    assert np.all(it[inner] > 0), "number-density h solve failed"
    # lattice: the M4 number density is n (1 + 0.176%) at h = 1.2 / n (as for the density)
    err = np.max(np.abs(dens[inner] / n - 1.00176))
    assert err < 1e-5, f"number density off by {err:.2e}"


@pytest.mark.parametrize("profile", ["random", "smooth", "edges", "regular"])
@pytest.mark.parametrize("n", [1, 7, _SCAN_CHUNK, 2 * _SCAN_CHUNK + 5])
def test_support_reach_is_the_running_extremum(n, profile):
    """The parallel chunked scan against NumPy's running maximum and minimum, exactly:
    random smoothing lengths with a few wide supports, so that the extrema cross chunk ends
    (the scanned blocks), a smooth profile with one wide support (the blocks whose supports'
    ends are in order, but for one), wide supports at both ends, as at a free slab's
    edges (the extrema carried across blocks and chunks), and the smooth profile alone,
    where no chunk's reaches change with the carried extrema (no second pass)."""
    rng = np.random.default_rng(n)
    if profile == "random":
        z = np.sort(rng.uniform(0.0, 1.0, n))
        h = 1e-4 * rng.uniform(0.5, 1.5, n)
        h[rng.integers(0, n, size=3)] = 0.3
    else:
        z = np.linspace(0.0, 1.0, n) + 0.01 / max(n, 1) * rng.uniform(-1.0, 1.0, n)
        h = 1.2 / max(n, 1) * (1.0 + 0.3 * np.sin(6.0 * z))
        if profile != "regular":
            h[n // 2] *= 20.0
    if profile == "edges":
        z = np.linspace(0.0, 1.0, n)
        h = np.full(n, 1.2 / max(n, 1))
        h[0] = h[-1] = 700.0 / max(n, 1)
    right, left = np.empty(n), np.empty(n)
    support_reach(z, h, right, left)
    want_right = np.maximum.accumulate(z + 2.0 * h)
    want_left = np.minimum.accumulate((z - 2.0 * h)[::-1])[::-1]
    assert np.array_equal(right, want_right), f"right reach off by {np.max(np.abs(right - want_right)):.2e}"
    assert np.array_equal(left, want_left), f"left reach off by {np.max(np.abs(left - want_left)):.2e}"


def _brute_number_density(zt, zs, h):
    from tests.helpers.analytic import m4_w

    return np.array([np.sum(m4_w(np.abs(zt[t] - zs), h[t])) for t in range(zt.size)])


@pytest.mark.parametrize("jitter, clustered, alternating",
                         [(0.1, False, False), (0.4, False, False), (0.1, True, False),
                          (0.1, False, True)])
def test_number_density_h_solves_against_direct_sums(jitter, clustered, alternating):
    """Cross-species solve (targets between the sources) on a jittered lattice: both the
    vectorised window pass (regular spacing, several chunks; with ``alternating`` targets
    and sources, each target's start the same number of places along, its contiguous form)
    and the walks (clustered sources: windows too narrow) give ``h n(h) = eta`` with ``n``
    summed directly."""
    from slabsph.neighbours import _NUMBER_CHUNK as _CHUNK, number_density_h

    rng = np.random.default_rng(int(jitter * 10) + clustered)
    ns = 3 * _CHUNK
    spacing = np.ones(ns)
    if clustered:
        spacing[ns // 3:ns // 2] = 0.3     # 3 times denser: the guesses' windows are too narrow
    zs = np.cumsum(spacing) + jitter * spacing * rng.uniform(-0.5, 0.5, ns)
    zt = np.sort(rng.uniform(zs[10], zs[-10], 2 * _CHUNK + 17))
    if alternating:
        zt = 0.5 * (zs[10:-10] + zs[11:-9])
    h = np.full(zt.size, 1.2) * rng.uniform(0.97, 1.03, zt.size)
    dens = np.empty(zt.size)
    it = np.zeros(zt.size, dtype=np.int64)
    start = np.empty(zt.size, np.int64)
    iterations = {}
    # a first solve; then from the previous h moved by 1e-6 (one iteration converges, tol^(2/3)
    # = 4.6e-6) and by 3e-5 (two: the second vectorised pass where the window still holds)
    for guess in ("3% off", "1e-6 off", "3e-5 off"):
        if guess != "3% off":
            h *= 1.0 + float(guess.split()[0]) * rng.choice([-1.0, 1.0], zt.size)
        number_density_h(zt, zs, 0, zt.size, h, 1.2, 1e-8, 50, dens, it, start)
        assert np.all(it > 0), f"{np.sum(it <= 0)} solves failed ({guess})"
        direct = _brute_number_density(zt, zs, h)
        err = np.max(np.abs(h * direct / 1.2 - 1.0))
        assert err < 1e-8, f"h n(h) / eta - 1 up to {err:.2e} ({guess})"
        assert np.allclose(dens, 1.2 / h, rtol=1e-15)
        iterations[guess] = it.copy()
    if alternating:
        assert np.all(start == np.arange(zt.size) + 11), "alternating species: start = t + 11"
    # from the previous h one iteration converges: the vectorised pass where the spacing is
    # regular, which then decides the result (the chunks around the denser stretch walk)
    one = np.mean(iterations["1e-6 off"] == 1)
    assert one > 0.99, f"only {one:.1%} of the targets converged in one iteration"
    two = np.mean(iterations["3e-5 off"] == 2)
    assert two > 0.99, f"only {two:.1%} of the targets converged in two iterations from 3e-5 off"


def test_number_density_h_extrapolates_its_guesses_over_the_step():
    """Two species expanding homologously, ``z(t) = z(0) (1 + a t)``: every h grows as
    ``1 + a t``, 3e-5 per step, beyond what one iteration accepts from the previous h. With
    ``h_rate`` and ``dt`` the guesses are extrapolated from the previous step's change, and
    from the third solve on every target converges in one iteration (without, in two); the
    rate is the solve's change over ``dt``, and ``h n(h) = eta`` by direct sums."""
    from slabsph.neighbours import _NUMBER_CHUNK as _CHUNK, number_density_h

    rng = np.random.default_rng(11)
    ns = 3 * _CHUNK
    zs0 = np.arange(ns) + 0.05 * rng.uniform(-0.5, 0.5, ns)
    zt0 = 0.5 * (zs0[10:-10] + zs0[11:-9])
    dt, growth = 1.0, 3e-5
    h_plain, h_pred = np.full(zt0.size, 1.2), np.full(zt0.size, 1.2)
    rate = np.zeros(zt0.size)
    dens, it, start = np.empty(zt0.size), np.zeros(zt0.size, np.int64), np.empty(zt0.size, np.int64)
    for step in range(5):
        scale = 1.0 + growth * step * dt
        zs, zt = zs0 * scale, zt0 * scale
        number_density_h(zt, zs, 0, zt.size, h_plain, 1.2, 1e-8, 50, dens, it, start)
        plain_iterations = it.copy()
        h_old = h_pred.copy()
        number_density_h(zt, zs, 0, zt.size, h_pred, 1.2, 1e-8, 50, dens, it, start, False, rate,
                         dt if step > 0 else 0.0)
        assert np.all(it > 0), f"step {step}: {np.sum(it <= 0)} solves failed"
        err = np.max(np.abs(h_pred * _brute_number_density(zt, zs, h_pred) / 1.2 - 1.0))
        assert err < 1e-8, f"step {step}: h n(h) / eta - 1 up to {err:.2e}"
        if step > 0:
            rate_err = np.max(np.abs(rate * dt - (h_pred - h_old)))
            assert rate_err < 1e-15 * np.max(h_pred), f"step {step}: rate off by {rate_err:.2e}"
        if step >= 2:
            assert np.all(plain_iterations >= 2), "the test needs steps one iteration cannot take"
            one = np.mean(it == 1)
            assert one == 1.0, f"step {step}: only {one:.1%} of the extrapolated solves took one iteration"


def test_number_density_h_at_free_ends_trims_the_vectorised_run():
    """A self-solve of a free set (no ghosts, as the ions of a free slab): the targets next
    to either end have no full window, so the end chunks run the vectorised pass on all but
    their few outer targets (:func:`slabsph.neighbours.window_run`), which walk; every
    target's ``h n(h) = eta`` against the direct sum."""
    from slabsph.neighbours import _NUMBER_CHUNK as _CHUNK, number_density_h, window_run

    rng = np.random.default_rng(5)
    n = 3 * _CHUNK
    z = np.arange(n) + 0.1 * rng.uniform(-0.5, 0.5, n)
    h = np.full(n, 1.2)
    dens, it, start = np.empty(n), np.zeros(n, dtype=np.int64), np.empty(n, np.int64)
    for _ in range(2):                # a solve, then one from the solved h (the pass decides)
        number_density_h(z, z, 0, n, h, 1.2, 1e-8, 50, dens, it, start)
        assert np.all(it > 0), f"{np.sum(it <= 0)} solves failed"
    err = np.max(np.abs(h * _brute_number_density(z, z, h) / 1.2 - 1.0))
    assert err < 1e-8, f"h n(h) / eta - 1 up to {err:.2e}"
    runs = [window_run(z, h, z, z, z, start, t0, min(t0 + _CHUNK, n), 3, 4)[:3]
            for t0 in (0, n - _CHUNK)]
    (p0, p1, w0), (q0, q1, w1) = runs
    assert w0 > 0 and 0 < p0 and p1 == _CHUNK, f"first chunk's vectorised run {runs[0]}"
    assert w1 > 0 and q0 == n - _CHUNK and q1 < n, f"last chunk's vectorised run {runs[1]}"
    # told that the sources are the targets, the solve takes them as their own starts and
    # loads the windows contiguously: the same arithmetic, so the same h to the bit
    h_self = np.full(n, 1.2)
    h_general = h_self.copy()
    for _ in range(2):
        number_density_h(z, z, 0, n, h_self, 1.2, 1e-8, 50, dens, it, start, True)
        number_density_h(z, z, 0, n, h_general, 1.2, 1e-8, 50, dens, it, start, False)
    assert np.array_equal(h_self, h_general), \
        f"self-source solve differs by {np.max(np.abs(h_self / h_general - 1.0)):.2e}"


@pytest.mark.parametrize("reaches", ["sources", "support"])
def test_shifted_window_check_agrees_with_the_gathered_one(reaches):
    """Where every target's start is ``t + shift`` (alternating species), the contiguous
    window check gives the same verdict as the gathered one, for windows that hold the
    pairs and windows that do not (wide supports here and there, ends of the set), with
    the sources as their own reaches (the number-density sums) or their support reaches."""
    from slabsph.neighbours import (pair_window_covers, shifted_window_covers, start_shift,
                                    support_reach)

    rng = np.random.default_rng(11)
    ns = 600
    zs = np.arange(ns) + 0.2 * rng.uniform(-0.5, 0.5, ns)
    hs = 1.2 * rng.uniform(0.8, 1.2, ns)
    hs[rng.integers(0, ns, 6)] *= 3.0
    zt = 0.5 * (zs[:-1] + zs[1:])
    ht = 1.2 * rng.uniform(0.8, 1.2, zt.size)
    ht[rng.integers(0, zt.size, 6)] *= 2.0
    start = np.searchsorted(zs, zt, side="left")
    if reaches == "sources":
        right, left = zs, zs
    else:
        right, left = np.empty(ns), np.empty(ns)
        support_reach(zs, hs, right, left)
    verdicts = {True: 0, False: 0}
    for t0 in list(range(0, zt.size, 20)) + [zt.size - 3]:
        for length in (1, 7, 20):
            t1 = min(t0 + length, zt.size)
            shift = start_shift(start, t0, t1)
            assert shift == 1, f"alternating species: shift {shift} at t = {t0}"
            for width in (2, 3, 4):
                gathered = pair_window_covers(zt, ht, zs, right, left, start, t0, t1, width)
                shifted = shifted_window_covers(zt, ht, zs, right, left, t0, t1, shift, width)
                assert gathered == shifted, f"targets {t0}..{t1}, width {width}: {gathered} vs {shifted}"
                verdicts[gathered] += 1
    assert min(verdicts.values()) > 10, f"both verdicts should occur: {verdicts}"
