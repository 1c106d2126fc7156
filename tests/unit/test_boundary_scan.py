"""The fused pre-density scan (:meth:`slabsph.boundary.Boundary.wrap_and_scan`) against the
separate NumPy operations it replaces: periodic wrap, sortedness and the largest support."""

import numpy as np
import pytest

from slabsph.arrays import _SCAN_CHUNK, balanced_chunks, chunk_bounds
from slabsph.boundary import Boundary


def _numpy_wrap(z, zmin, zmax):
    return zmin + np.mod(z - zmin, zmax - zmin)


@pytest.mark.parametrize("n", [1, 7, _SCAN_CHUNK, 3 * _SCAN_CHUNK + 11])
def test_wrap_and_scan_matches_the_separate_operations(n):
    rng = np.random.default_rng(n)
    bnd = Boundary("periodic", -1.0, 2.0)
    z = np.sort(rng.uniform(-1.0, 2.0, n))
    z[::5] += 3.0 * rng.integers(-2, 3, z[::5].shape)          # whole periods off
    h, h_x = rng.uniform(0.1, 1.0, n), rng.uniform(0.1, 1.0, n)
    other = rng.uniform(0.1, 3.0, 2 * n + 3)                     # another length (the ions')
    want_z = _numpy_wrap(z, -1.0, 2.0)
    in_order, widest = bnd.wrap_and_scan(z, (h, h_x, other))
    assert np.allclose(z, want_z, rtol=0.0, atol=1e-12), "periodic wrap differs from np.mod"
    assert np.all((z >= -1.0) & (z < 2.0)), "wrapped positions must lie in [zmin, zmax)"
    assert in_order == bool(np.all(z[1:] >= z[:-1])), f"sortedness {in_order} wrong"
    want = max(h.max(), h_x.max(), other.max())
    assert widest == want, f"largest support {widest} != {want}"


@pytest.mark.parametrize("edge", [1, "half"])
def test_wrap_and_scan_finds_a_descent_at_a_chunk_edge_and_keeps_nan(edge):
    n = 2 * _SCAN_CHUNK + 5
    z = np.linspace(0.0, 1.0, n, endpoint=False)
    bnd = Boundary("periodic", 0.0, 1.0)
    assert bnd.wrap_and_scan(z, (z,))[0], "a sorted array is sorted"
    # the first element of the second chunk, or of the second thread's first (2 threads)
    n_chunks = balanced_chunks(n, _SCAN_CHUNK)
    k = chunk_bounds(1 if edge == 1 else n_chunks // 2, n_chunks, n)[0]
    z[k], z[k - 1] = z[k - 1], z[k]
    in_order, _ = bnd.wrap_and_scan(z, (z,))
    assert not in_order, f"a descent across the edge before element {k} was missed"
    h = np.ones(n)
    h[_SCAN_CHUNK + 3] = np.nan
    assert np.isnan(bnd.wrap_and_scan(z, (h,))[1]), "a NaN support must propagate"


def test_wrap_and_scan_without_wrap_or_supports():
    z = np.array([0.5, -3.0, 4.0])
    bnd = Boundary("extrapolate", 0.0, 1.0)
    in_order, widest = bnd.wrap_and_scan(z, ())
    assert list(z) == [0.5, -3.0, 4.0], "a free boundary leaves the positions alone"
    assert not in_order and widest == -np.inf, f"got {in_order}, {widest}"
