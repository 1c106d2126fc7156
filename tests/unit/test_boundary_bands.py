"""The free slab's boundary bands (``boundary.band_size``), on profiles worked out by hand."""

import numpy as np
import pytest

from slabsph.boundary import band_size


def _slab(n=40, h=1.2):
    return np.arange(n, dtype=float), np.full(n, h)


@pytest.mark.parametrize("upper", [False, True])
def test_uniform_h_gives_the_papers_4h(upper):
    # depths 0, 1, 2, ...: depth < 4 h = 4.8 for the first 5; the kernels of depths 0-2 reach
    # past the surface (depth < 2.4), and their pairs reach no deeper than 2 + 2.4 = 4.4
    z, h = _slab()
    assert band_size(z, h, float(np.max(h)), 4.0, upper) == 5


@pytest.mark.parametrize("upper", [False, True])
def test_a_wide_surface_kernel_widens_the_band(upper):
    # the surface particle's kernel (h = 3) reaches to depth 6: depths 0-5 see it
    z, h = _slab()
    h[-1 if upper else 0] = 3.0
    assert band_size(z, h, float(np.max(h)), 4.0, upper) == 6


@pytest.mark.parametrize("upper", [False, True])
def test_a_deep_wide_kernel_reaching_the_surface_counts(upper):
    # depth 7 with h = 4 reaches past the surface (7 < 8): everything within its reach
    # (depth < 7 + 8 = 15) is in the band, beyond the first passes' 2 h_max = 8
    z, h = _slab()
    h[-8 if upper else 7] = 4.0
    assert band_size(z, h, float(np.max(h)), 4.0, upper) == 15


def test_surface_column_mass_near_both_surfaces():
    # sigma_k = sum_{j<k} m_j + m_k / 2 near the lower surface; near the upper one the same
    # minus the total mass M; the entries in between are not touched
    from slabsph.boundary import surface_column_mass

    rng = np.random.default_rng(3)
    m = rng.uniform(0.5, 2.0, 50)
    sigma = np.cumsum(m) - 0.5 * m
    out = np.full(50, np.nan)
    surface_column_mass(m, 7, 9, out)
    assert np.array_equal(out[:7], sigma[:7]), np.max(np.abs(out[:7] - sigma[:7]))
    err = np.max(np.abs(out[-9:] - (sigma[-9:] - m.sum())))
    assert err < 1e-13, f"upper column mass off by {err:.3g}"
    assert np.isnan(out[7:-9]).all()
