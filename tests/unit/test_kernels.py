"""M4 kernel in 1D: normalisation, moments, gradient moments, dW/dh (exact quadrature)."""

import numpy as np
import pytest

from slabsph.kernels import NORM_1D, m4_h_terms, dwdh_m4, dwdr_m4, kernel_values, w_m4

#: Gauss-Legendre on each polynomial piece is exact for the cubic spline; round-off only.
MOMENT_TOL = 1e-10


def _integrate(f, h, order=8):
    """Integrate f(z) over the support [-2h, 2h], exact for piecewise cubics with breaks at +-h."""
    x, w = np.polynomial.legendre.leggauss(order)
    total = 0.0
    for a, b in [(-2 * h, -h), (-h, 0.0), (0.0, h), (h, 2 * h)]:
        z = 0.5 * (b - a) * x + 0.5 * (a + b)
        total += 0.5 * (b - a) * np.sum(w * f(z))
    return total


def _w(z, h):
    out_w, out_dw = np.empty_like(z), np.empty_like(z)
    kernel_values(z, h, out_w, out_dw)
    return out_w, out_dw


@pytest.mark.parametrize("h", [0.37, 1.0, 12.5])
def test_normalisation_and_moments(h):
    norm = _integrate(lambda z: _w(z, h)[0], h)
    first = _integrate(lambda z: z * _w(z, h)[0], h)
    second = _integrate(lambda z: z * z * _w(z, h)[0], h)
    assert abs(norm - 1.0) < MOMENT_TOL, f"int W dz = {norm!r}, expected 1"
    assert abs(first) < MOMENT_TOL * h, f"int z W dz = {first!r}, expected 0"
    # analytic second moment of the M4 spline in 1D: h^2 / 3
    assert abs(second - h * h / 3.0) < MOMENT_TOL * h * h, f"int z^2 W dz = {second!r} vs h^2/3"


@pytest.mark.parametrize("h", [0.37, 1.0, 12.5])
def test_gradient_moments(h):
    zero = _integrate(lambda z: _w(z, h)[1], h)
    minus_one = _integrate(lambda z: z * _w(z, h)[1], h)
    assert abs(zero) < MOMENT_TOL / h, f"int dW/dz dz = {zero!r}, expected 0"
    assert abs(minus_one + 1.0) < MOMENT_TOL, f"int z dW/dz dz = {minus_one!r}, expected -1"


def test_derivatives_match_finite_differences():
    h = 0.8
    for r in np.linspace(0.01, 1.99, 37) * h:
        fd_r = (w_m4(r + 1e-6, h) - w_m4(r - 1e-6, h)) / 2e-6
        fd_h = (w_m4(r, h + 1e-6) - w_m4(r, h - 1e-6)) / 2e-6
        assert abs(dwdr_m4(r, h) - fd_r) < 1e-7, f"dW/dr at r={r}: {dwdr_m4(r, h)} vs {fd_r}"
        assert abs(dwdh_m4(r, h) - fd_h) < 1e-7, f"dW/dh at r={r}: {dwdh_m4(r, h)} vs {fd_h}"


def test_h_solve_terms_match_finite_differences():
    r"""The h-derivatives used by the Halley h-solves and their Taylor carry (``m4_h_terms``):
    ``d^2W/dh^2 = NORM (2w + 4q w' + q^2 w'') / h^3``,
    ``d^3W/dh^3 = -NORM (6w + 18q w' + 9q^2 w'' + q^3 w''') / h^4``,
    ``d(dW/dr)/dh = -NORM (2w' + q w'') / h^3`` and
    ``d^2(dW/dr)/dh^2 = NORM (6w' + 6q w'' + q^2 w''') / h^4``, each against central
    differences of the order below (W and dW/dr themselves for the lowest)."""
    h, e = 0.8, 1e-5

    def whh_of(r, hh):
        return NORM_1D * m4_h_terms(r / hh)[2] / hh**3

    def dwh_of(r, hh):
        return -NORM_1D * m4_h_terms(r / hh)[5] / hh**3

    # 36 points miss q = 1, where w''' jumps (a difference across it is first order in e)
    for r in np.linspace(0.01, 1.99, 36) * h:
        _, _, whh, whhh, _, dwh, dwhh = m4_h_terms(r / h)
        d2 = (w_m4(r, h + e) - 2.0 * w_m4(r, h) + w_m4(r, h - e)) / e**2
        d3 = (whh_of(r, h + e) - whh_of(r, h - e)) / (2 * e)
        d_grad = (dwdr_m4(r, h + e) - dwdr_m4(r, h - e)) / (2 * e)
        d2_grad = (dwh_of(r, h + e) - dwh_of(r, h - e)) / (2 * e)
        assert abs(NORM_1D * whh / h**3 - d2) < 1e-4, f"d2W/dh2 at r={r}: {NORM_1D * whh / h**3} vs {d2}"
        assert abs(-NORM_1D * whhh / h**4 - d3) < 1e-6, f"d3W/dh3 at r={r}: {-NORM_1D * whhh / h**4} vs {d3}"
        assert abs(-NORM_1D * dwh / h**3 - d_grad) < 1e-6, f"d(dW/dr)/dh at r={r}"
        assert abs(NORM_1D * dwhh / h**4 - d2_grad) < 1e-6, \
            f"d2(dW/dr)/dh2 at r={r}: {NORM_1D * dwhh / h**4} vs {d2_grad}"


def test_support_and_continuity():
    h = 1.0
    assert w_m4(2.0, h) == 0.0 and dwdr_m4(2.0, h) == 0.0
    assert abs(w_m4(1.0 - 1e-12, h) - w_m4(1.0 + 1e-12, h)) < 1e-10
    assert abs(w_m4(0.0, h) - 2.0 / 3.0) < 1e-15


def test_masked_forms_match_the_polynomials():
    """The branch-free kernels of the vectorised sweeps against the piecewise polynomials,
    inside the support, and zero outside it."""
    from slabsph.kernels import m4_dshape, m4_dshape_masked, m4_h_moments, m4_h_moments_masked

    inside = np.linspace(0.0, 1.999999, 4001)
    worst = 0.0
    for q in inside:
        ref = np.array(m4_h_moments(q) + (m4_dshape(q),))
        got = np.array(m4_h_moments_masked(q) + (m4_dshape_masked(q),))
        worst = max(worst, float(np.max(np.abs(got - ref))))
    assert worst < 1e-14, f"masked kernel moments differ by up to {worst:.2e} inside the support"
    for q in (2.0, 2.5, 7.0):
        got = m4_h_moments_masked(q) + (m4_dshape_masked(q),)
        assert all(x == 0.0 for x in got), f"masked kernel at q = {q} is {got}, not zero"
