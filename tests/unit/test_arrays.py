"""The compiled array helpers of :mod:`slabsph.arrays` against NumPy (one and several
parallel chunks)."""

import numpy as np
import pytest

from slabsph.arrays import (_SCAN_CHUNK, WorkBuffers, balanced_chunks, chunk_bounds, first_invalid,
                            is_sorted, largest)


@pytest.mark.parametrize("n", [0, 1, 2, 5000, 2 * _SCAN_CHUNK + 5])
def test_is_sorted_matches_numpy(n):
    rng = np.random.default_rng(n)
    z = np.sort(rng.uniform(size=n))
    assert is_sorted(z)
    if n >= 2:
        z[n // 2], z[n // 2 - 1] = z[n // 2 - 1], z[n // 2]     # one descent in the middle
        want = bool(np.all(z[1:] >= z[:-1]))
        assert is_sorted(z) == want, f"is_sorted says {is_sorted(z)}, NumPy {want}"


@pytest.mark.parametrize("n", [0, 1, 5, 100, 10_000, 100_000, 1_000_007])
def test_balanced_chunks_cover_the_elements_in_equal_shares(n):
    """The chunks tile [0, n) in order without overlap, none is longer than the target, and
    the static schedule of 1, 2, 3 or 4 threads (contiguous runs of n_chunks / threads
    chunks) gives no thread more than one element more than another."""
    target = 4096
    n_chunks = balanced_chunks(n, target)
    assert n_chunks % 24 == 0, n_chunks
    bounds = [chunk_bounds(k, n_chunks, n) for k in range(n_chunks)]
    assert bounds[0][0] == 0 and bounds[-1][1] == n, (bounds[0], bounds[-1])
    assert all(a[1] == b[0] for a, b in zip(bounds, bounds[1:]))
    longest = max(hi - lo for lo, hi in bounds)
    assert longest <= target, longest
    for threads in (1, 2, 3, 4):
        per = n_chunks // threads
        shares = [bounds[(t + 1) * per - 1][1] - bounds[t * per][0] for t in range(threads)]
        assert max(shares) - min(shares) <= 1, (threads, shares)


def test_largest_matches_numpy_and_keeps_nan():
    rng = np.random.default_rng(1)
    a, b, c = rng.normal(size=7), rng.normal(size=2 * _SCAN_CHUNK + 5), rng.normal(size=1)
    want = max(np.max(a), np.max(b), np.max(c))
    assert largest((a, b, c)) == want
    assert largest((b,)) == np.max(b)
    b[_SCAN_CHUNK + 1234] = np.nan     # in the second parallel chunk
    assert np.isnan(largest((a, b, c))), "a NaN must propagate, as it does through np.max"
    assert largest((np.empty(0),)) == -np.inf
    negative = -np.abs(rng.normal(size=2 * _SCAN_CHUNK + 5)) - 1.0
    assert largest((negative,)) == np.max(negative), "the largest of negative numbers"


@pytest.mark.parametrize("positive", [False, True])
def test_first_invalid_finds_the_first_bad_element(positive):
    rng = np.random.default_rng(2)
    a = rng.uniform(0.5, 1.0, size=1000)
    assert first_invalid(a, positive) == -1
    for bad in (np.nan, np.inf, -np.inf, 0.0, -1e-300):
        b = a.copy()
        b[[700, 300]] = bad
        # non-finite values are always invalid, zero and negative ones only with ``positive``
        expected = 300 if (not np.isfinite(bad) or positive) else -1
        got = first_invalid(b, positive)
        assert got == expected, f"first_invalid of {bad} (positive={positive}): {got}, want {expected}"
    assert first_invalid(np.empty(0), positive) == -1


def test_padded_view_writes_only_the_padding():
    from slabsph.arrays import GHOST_PAD, empty, padded_view

    a = empty(100)
    a[:] = np.arange(100.0)
    view = padded_view(a, 3, 5)
    assert view is not None and view.shape == (108,)
    view[:3] = -1.0
    view[-5:] = -2.0
    assert np.array_equal(a, np.arange(100.0)), "the padding overlaps the array"
    assert np.shares_memory(view, a) and np.array_equal(view[3:-5], a)
    assert padded_view(a, GHOST_PAD, GHOST_PAD) is not None, "GHOST_PAD on either side"
    assert padded_view(a, 10**6, 0) is None, "more ghosts than the buffer has room for"
    assert padded_view(np.arange(100.0)[10:20], 1, 1) is None, "not a padded buffer"
    inner = a[10:20]                     # a view of an array of empty(): its own offset
    assert np.array_equal(padded_view(inner, 3, 2), np.arange(7.0, 22.0)), "offset of a view"


@pytest.mark.parametrize("kind", ["periodic", "reflect"])
def test_extended_views_equal_extended_copies(kind):
    """Ghost layouts extend particle arrays as views of their padded buffers; the result is
    that of the copies made for arrays without padding."""
    from slabsph.arrays import copy
    from slabsph.boundary import POSITION, SCALAR, VECTOR, Boundary

    rng = np.random.default_rng(2)
    z = np.sort(rng.uniform(0.0, 1.0, 200))
    v, h = rng.normal(size=200), rng.uniform(0.01, 0.02, 200)
    lay = Boundary(kind, 0.0, 1.0).ghosts(z, 0.05)
    assert 0 < lay.n_left + lay.n_right
    parity = (POSITION, VECTOR, SCALAR)
    outs = tuple(np.empty(lay.n_ext) for _ in range(3))
    want = lay.extended((z, v, h), parity, outs)          # plain arrays: copies into outs
    assert all(w is o for w, o in zip(want, outs))
    padded = (copy(z), copy(v), copy(h))
    got = lay.extended(padded, parity, tuple(np.empty(lay.n_ext) for _ in range(3)))
    for name, g, w, real in zip(("z", "v", "h"), got, want, padded):
        assert np.shares_memory(g, real), f"{name}: a copy, not a view"
        assert np.array_equal(g, w), f"{name}: view and copy differ"


def test_output_arrays_write_the_real_particles():
    """``GhostLayout.output`` + ``collect``: a kernel writing the real slots of the extended
    array leaves the values in the real array, through a view of its padded buffer, through
    a scratch copy (no padding), and directly without ghosts."""
    from slabsph.arrays import add_into, copy
    from slabsph.boundary import Boundary

    rng = np.random.default_rng(3)
    z = np.sort(rng.uniform(0.0, 1.0, 200))
    want = rng.normal(size=200)
    box = Boundary("periodic", 0.0, 1.0)
    for lay in (box.ghosts(z, 0.05), box.ghosts(z, 0.0)):
        for real, how in ((copy(np.zeros(200)), "padded"), (np.zeros(200), "plain")):
            scratch = np.full(lay.n_ext, np.nan)
            ext = lay.output(real, scratch)
            if lay.is_identity:
                assert ext is real
            else:
                assert (ext is scratch) == (how == "plain"), f"{how}: wrong output array"
            ext[lay.first:lay.last] = want                    # the kernel
            lay.collect(ext, real)
            assert np.array_equal(real, want), f"{how}, {lay.n_ext - lay.n} ghosts: values lost"
    out = np.empty(5)
    add_into(out, np.arange(5.0), np.full(5, 0.5))
    assert np.array_equal(out, np.arange(5.0) + 0.5)


def test_work_buffers_never_hand_out_a_replaced_buffer():
    """The views :meth:`WorkBuffers.many` keeps are those :meth:`WorkBuffers.get` gives, also
    after a buffer has grown (a kept tuple of the old buffer would be written unseen)."""
    work = WorkBuffers()
    a, b = work.many(("a", "b"), 10)
    assert a.shape == b.shape == (10,) and not np.shares_memory(a, b)
    assert work.many(("a", "b"), 10)[0] is a, "the same request returns the kept views"
    work.get("a", 10_000)                          # "a" grows into a new buffer
    a2, b2 = work.many(("a", "b"), 10)
    assert np.shares_memory(a2, work.get("a", 10)) and not np.shares_memory(a2, a), \
        "many() returned a view of the replaced buffer"
    assert np.shares_memory(b2, b)
    ints = work.many(("a",), 10, np.int64)[0]      # another dtype: another buffer
    assert ints.dtype == np.int64 and not np.shares_memory(ints, a2)
    assert work.many(("a",), 10)[0].dtype == np.float64
    # one kept tuple per tuple of names, whatever lengths were asked for (a run whose ghost
    # counts change every step must not accumulate them)
    for n in range(20, 40):
        assert work.many(("a", "b"), n)[1].shape == (n,)
    assert set(work._tuples) == {("a", "b"), ("a",)}, f"kept: {sorted(work._tuples)}"
