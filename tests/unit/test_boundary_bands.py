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
    assert band_size(z, h, 4.0, upper) == 5


@pytest.mark.parametrize("upper", [False, True])
def test_a_wide_surface_kernel_widens_the_band(upper):
    # the surface particle's kernel (h = 3) reaches to depth 6: depths 0-5 see it
    z, h = _slab()
    h[-1 if upper else 0] = 3.0
    assert band_size(z, h, 4.0, upper) == 6


@pytest.mark.parametrize("upper", [False, True])
def test_a_deep_wide_kernel_reaching_the_surface_counts(upper):
    # depth 7 with h = 4 reaches past the surface (7 < 8): everything within its reach
    # (depth < 7 + 8 = 15) is in the band, beyond the first passes' 2 h_max = 8
    z, h = _slab()
    h[-8 if upper else 7] = 4.0
    assert band_size(z, h, 4.0, upper) == 15
