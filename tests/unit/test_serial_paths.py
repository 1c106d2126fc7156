"""The kernels that loop on the calling thread below :data:`slabsph.arrays.SERIAL_BELOW`
elements give the same results on either side of it: each against NumPy at one element
fewer (serial loop) and one more (parallel region)."""

import numpy as np
import pytest

from slabsph import arrays
from slabsph.arrays import SERIAL_BELOW, add_into, increase, is_sorted, largest
from slabsph.diagnostics import mass_weighted_sums
from slabsph.integrate import _kick_drift, ion_corrector, ion_predictor
from slabsph.neighbours import support_reach, supports_in_order
from slabsph.physics import ambipolar
from slabsph.physics.gravity import slab_gravity
from tests.helpers.analytic import slab_field_by_cumsum

SIZES = [SERIAL_BELOW - 1, SERIAL_BELOW + 1]


def _arrays(n, count, seed, lo=0.5, hi=1.5):
    rng = np.random.default_rng(seed)
    return [rng.uniform(lo, hi, n) for _ in range(count)]


def _exact(name, got, want):
    assert np.array_equal(got, want), \
        f"{name}: largest difference {np.max(np.abs(got - want)):.3e} from NumPy"


@pytest.mark.parametrize("n", SIZES)
def test_element_wise_array_helpers(n):
    a, b = _arrays(n, 2, n)
    out = np.empty(n)
    add_into(out, a, b)
    _exact("add_into", out, a + b)
    c = a.copy()
    increase(c, b)
    _exact("increase", c, a + b)
    b[-1] = 7.0                  # (two arrays of n elements in all: the same side of the threshold)
    pair = (a[: n // 2], b[n // 2:])
    got, want = largest(pair), np.max(np.concatenate(pair))
    assert got == want == 7.0, f"largest {got}, NumPy {want}"
    z = np.sort(a)
    assert is_sorted(z)
    z[n // 2], z[n // 2 + 1] = z[n // 2 + 1], z[n // 2] + 1e-3
    assert not is_sorted(z), "a descent in the middle was missed"


@pytest.mark.parametrize("n", SIZES)
def test_leapfrog_opening_and_ion_transport(n):
    z, v, acc, u, dudt = _arrays(n, 5, n + 1, -1.0, 1.0)
    dt = 1e-2
    want_vh, want_uh = v + 0.5 * dt * acc, u + 0.5 * dt * dudt
    want_z, want_v, want_u = z + dt * want_vh, want_vh + 0.5 * dt * acc, want_uh + 0.5 * dt * dudt
    v_half, u_half = np.empty(n), np.empty(n)
    _kick_drift(z, v, acc, v_half, u, dudt, u_half, dt, True)
    for name, got, want in (("z", z, want_z), ("v", v, want_v), ("u", u, want_u),
                            ("v_half", v_half, want_vh)):
        _exact(f"kick-drift {name}", got, want)

    zi, vi, B, dBdt = _arrays(n, 4, n + 2, -1.0, 1.0)
    z0, B0 = zi.copy(), B.copy()
    v_start, dBdt_start = np.empty(n), np.empty(n)
    ion_predictor(zi, vi, v_start, B, dBdt, dBdt_start, dt, True)
    _exact("predicted z", zi, z0 + dt * vi)
    _exact("predicted B", B, B0 + dt * dBdt)
    v_end = vi + 0.25
    ion_corrector(zi, v_end, v_start, B, dBdt, dBdt_start, dt, True)
    _exact("corrected z", zi, (z0 + dt * vi) + 0.5 * dt * (v_end - v_start))


@pytest.mark.parametrize("n", SIZES)
def test_coupling_updates(n):
    m, rho, h, mag, visc, diag, rho_n, v_d = _arrays(n, 8, n + 3)
    vol, hinv = np.empty(n), np.empty(n)
    ambipolar.volumes_and_inverse_h(m, rho, h, vol, hinv)
    _exact("volumes", vol, m / rho)
    _exact("1/h", hinv, 1.0 / h)
    gamma = 3.5
    drag, drift = np.empty(n), np.empty(n)
    ambipolar.magnetic_drift(mag, gamma, rho_n, drag, drift)
    _exact("drag", drag, gamma * rho_n)
    _exact("magnetic drift", drift, mag / (gamma * rho_n))
    implicit = v_d.copy()
    ambipolar.implicit_viscous_drift(mag, visc, diag, drag, implicit)
    _exact("implicit drift", implicit, (mag + visc + diag * v_d) / (drag + diag))
    law = (1, 0.0, 0.0, 0.25, 0.0)              # the constant ionisation law, rho_i = C
    rho_i, a_drag, heat = np.empty(n), np.empty(n), np.empty(n)
    ambipolar.drag_and_heating(gamma, rho, law, v_d, rho_i, a_drag, heat)
    _exact("neutral rho_i", rho_i, np.full(n, 0.25))
    _exact("drag acceleration", a_drag, gamma * 0.25 * v_d)
    _exact("ambipolar heating", heat, gamma * 0.25 * (v_d * v_d))


@pytest.mark.parametrize("n", SIZES)
def test_weighted_sums(n):
    m, a, b, c = _arrays(n, 4, n + 4)
    got = mass_weighted_sums(m, a, b, c)
    for k, x in enumerate((a, b, c)):
        want = np.sum(m * x)
        assert abs(got[k] / want - 1.0) < 1e-13, f"sum {k}: {got[k]!r}, NumPy {want!r}"


@pytest.mark.parametrize("n", SIZES)
@pytest.mark.parametrize("periodic", [False, True])
def test_slab_gravity(n, periodic):
    rng = np.random.default_rng(n + 5)
    length = 10.0
    z = np.sort(rng.uniform(0.0, length, n))
    m = rng.uniform(0.1, 10.0, n)
    g, acc0 = np.empty(n), rng.normal(size=n)
    acc = acc0.copy()
    slab_gravity(z, m, 1.0, periodic, length, g, acc)
    ref = slab_field_by_cumsum(z, m, periodic, length)
    err = np.max(np.abs(g - ref)) / np.max(np.abs(ref))
    assert err < 1e-12, f"slab gravity differs from NumPy's cumulative sum by {err:.2e}"
    assert np.max(np.abs(acc - (acc0 + g))) == 0.0, "acc must gain exactly the field"


@pytest.mark.parametrize("n", SIZES)
def test_support_reaches(n):
    rng = np.random.default_rng(n + 6)
    z = np.sort(rng.uniform(0.0, 1.0, n))
    h = np.full(n, 2.0 / n)
    assert supports_in_order(z, h), "equal smoothing lengths keep the supports in order"
    h[n // 2] = 0.2                                      # one wide support: out of order
    assert not supports_in_order(z, h)
    right, left = arrays.empty(n), arrays.empty(n)
    support_reach(z, h, right, left)
    _exact("right reach", right, np.maximum.accumulate(z + 2.0 * h))
    _exact("left reach", left, np.minimum.accumulate((z - 2.0 * h)[::-1])[::-1])
