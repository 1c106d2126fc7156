"""The compiled array helpers of :mod:`slabsph.arrays` against NumPy (one and several
parallel chunks)."""

import numpy as np
import pytest

from slabsph.arrays import _SCAN_CHUNK, is_sorted, largest


@pytest.mark.parametrize("n", [0, 1, 2, 5000, 2 * _SCAN_CHUNK + 5])
def test_is_sorted_matches_numpy(n):
    rng = np.random.default_rng(n)
    z = np.sort(rng.uniform(size=n))
    assert is_sorted(z)
    if n >= 2:
        z[n // 2], z[n // 2 - 1] = z[n // 2 - 1], z[n // 2]     # one descent in the middle
        want = bool(np.all(z[1:] >= z[:-1]))
        assert is_sorted(z) == want, f"is_sorted says {is_sorted(z)}, NumPy {want}"


def test_largest_matches_numpy_and_keeps_nan():
    rng = np.random.default_rng(1)
    a, b, c = rng.normal(size=7), rng.normal(size=2 * _SCAN_CHUNK + 5), rng.normal(size=1)
    want = max(np.max(a), np.max(b), np.max(c))
    assert largest((a, b, c)) == want
    assert largest((b,)) == np.max(b)
    b[_SCAN_CHUNK + 1234] = np.nan     # in the second parallel chunk
    assert np.isnan(largest((a, b, c))), "a NaN must propagate, as it does through np.max"
    assert largest((np.empty(0),)) == -np.inf
