"""The time-step minima of :mod:`slabsph.timestep` and the closing pass of a step
(:func:`slabsph.integrate.close_step`) against NumPy, over several parallel chunks: the
limits as the formulas of SPEC section 5, the viscosity switch as an RK4 integration of its
rate equation. The minima also at a size below :data:`slabsph.arrays.SERIAL_BELOW`, where they
loop on the calling thread."""

import types

import numpy as np
import pytest

from slabsph import arrays
from slabsph.integrate import close_step
from slabsph.timestep import CHUNK, cooling_timestep, ion_timestep, neutral_timestep

N = 2 * CHUNK + 5
SIZES = [arrays.SERIAL_BELOW - 1, N]
COURANT = 0.3
BETA_OVER_ALPHA = 2.0


def _staggered(x):
    a = arrays.empty(x.shape[0])
    a[:] = x
    return a


def _neutrals(seed, n=N):
    rng = np.random.default_rng(seed)
    ps = types.SimpleNamespace(**{name: _staggered(rng.normal(size=n)) for name in
                                  ("v", "acc", "v_half", "u_half", "dudt", "divv", "divv_old",
                                   "B")})
    for name, lo, hi in (("h", 0.01, 0.02), ("c", 0.5, 2.0), ("mu_max", 0.0, 1.0),
                         ("rho", 0.5, 3.0), ("alpha", 0.1, 1.0), ("u", 1.0, 2.0)):
        setattr(ps, name, _staggered(rng.uniform(lo, hi, n)))
    return ps


def _want_neutral_limits(ps, paper, field):
    if paper:
        signal = np.abs(ps.v)
    else:
        signal = ps.c + np.abs(ps.v) + 1.2 * (ps.alpha * ps.c + BETA_OVER_ALPHA * ps.alpha * ps.mu_max)
        if field:
            signal = signal + np.abs(ps.B) / np.sqrt(ps.rho)
    return np.min(ps.h / signal), np.min(ps.h / np.abs(ps.acc))


@pytest.mark.parametrize("n", SIZES)
@pytest.mark.parametrize("paper,field", [(False, False), (False, True), (True, False)])
def test_neutral_timestep_matches_numpy(paper, field, n):
    ps = _neutrals(1, n)
    cour, accel = _want_neutral_limits(ps, paper, field)
    want = COURANT * min(cour, np.sqrt(accel))
    got = neutral_timestep("paper" if paper else "physical", COURANT, ps.h, ps.v, ps.c, ps.acc,
                           ps.alpha, BETA_OVER_ALPHA, ps.mu_max, (ps.B, ps.rho) if field else None)
    assert abs(got / want - 1.0) < 1e-14, f"dt {got!r}, NumPy {want!r}"


@pytest.mark.parametrize("n", SIZES)
@pytest.mark.parametrize("criteria", ["paper", "physical"])
def test_ion_and_cooling_limits_match_numpy(criteria, n):
    rng = np.random.default_rng(2)
    ions = types.SimpleNamespace(**{name: _staggered(rng.uniform(0.5, 1.5, n)) for name in
                                    ("h", "h_x", "rho_i", "rho_n", "c")},
                                 B=_staggered(rng.normal(size=n)), v=_staggered(rng.normal(size=n)))
    hh = np.minimum(ions.h, ions.h_x)
    if criteria == "paper":
        signal = np.minimum(np.min(hh / (np.abs(ions.B) / np.sqrt(ions.rho_i))),
                            np.min(hh / np.abs(ions.v)))
    else:
        signal = np.min(hh / (ions.c + np.abs(ions.B) / np.sqrt(ions.rho_n) + np.abs(ions.v)))
    diffusion = np.min(ions.h**2 * 3.0 * ions.rho_i * ions.rho_n / ions.B**2)
    want = COURANT * (signal if criteria == "paper" else min(signal, diffusion))
    got = ion_timestep(criteria, COURANT, ions, 3.0)
    assert abs(got / want - 1.0) < 1e-14, f"ion dt {got!r}, NumPy {want!r}"

    u, cool, heat_cr, heat_ad, beta = (_staggered(rng.uniform(0.5, 1.5, n)) for _ in range(5))
    scale = np.maximum(np.abs(cool - heat_cr - heat_ad), np.abs(beta * cool))
    want = COURANT * np.min(u / scale)
    got = cooling_timestep(COURANT, u, cool, heat_cr, heat_ad, True, beta)
    assert abs(got / want - 1.0) < 1e-14, f"cooling dt {got!r}, NumPy {want!r}"


def _rk4(rate, alpha, dt, substeps=400):
    h = dt / substeps
    for _ in range(substeps):
        k1 = rate(alpha)
        k2 = rate(alpha + 0.5 * h * k1)
        k3 = rate(alpha + 0.5 * h * k2)
        k4 = rate(alpha + h * k3)
        alpha = alpha + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return alpha


@pytest.mark.parametrize("scheme", [0, 1, 2])
def test_close_step_kicks_switches_and_gives_the_limits(scheme):
    """Leapfrog's closing kick, the switch over ``dt`` and the minima of the new state."""
    ps = _neutrals(3)
    before = types.SimpleNamespace(**{k: np.array(v) for k, v in vars(ps).items()})
    alpha_max, alpha_min, decay, dt = 1.0, 0.1, 0.2, 2e-3
    limits = close_step(ps, dt, True, True, True, (scheme, alpha_max, alpha_min, decay),
                        (False, BETA_OVER_ALPHA, False))

    v_want = before.v_half + 0.5 * dt * before.acc
    u_want = before.u_half + 0.5 * dt * before.dudt
    assert np.max(np.abs(ps.v - v_want)) < 1e-15 * np.max(np.abs(v_want)) + 1e-300
    assert np.max(np.abs(ps.u - u_want)) < 1e-15 * np.max(np.abs(u_want))
    inv_tau = decay * before.c / before.h
    if scheme == 0:
        alpha_want = before.alpha
    elif scheme == 1:       # Morris & Monaghan: relaxation to alpha_min plus the source
        src = np.maximum(-before.divv, 0.0)
        alpha_want = _rk4(lambda a: -(a - alpha_min) * inv_tau + src * (alpha_max - a),
                          before.alpha, dt)
    else:                   # Cullen & Dehnen: jump up to alpha_loc, else decay towards it
        a_src = np.maximum(-(before.divv - before.divv_old) / dt, 0.0)
        hs2 = (2.0 * before.h) ** 2
        loc = np.maximum(alpha_max * hs2 * a_src / (hs2 * a_src + before.c**2), alpha_min)
        alpha_want = np.where(before.alpha < loc, loc,
                              _rk4(lambda a: -(a - loc) * inv_tau, before.alpha, dt))
    alpha_want = np.clip(alpha_want, alpha_min, alpha_max)
    err = np.max(np.abs(ps.alpha - alpha_want))
    assert err < 1e-10, f"switch {scheme}: alpha off the integrated rate equation by {err:.3g}"
    assert np.array_equal(ps.divv_old, before.divv), "divv_old must take div v"

    cour, accel = _want_neutral_limits(ps, False, False)     # of the kicked, switched state
    assert abs(limits[0] / cour - 1.0) < 1e-14 and abs(limits[1] / accel - 1.0) < 1e-14, \
        f"limits {limits}, NumPy {(cour, accel)}"
