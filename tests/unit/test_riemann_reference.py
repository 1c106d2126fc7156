"""Checks of the reference exact Riemann solver against published values.

Reference numbers: E. F. Toro, "Riemann Solvers and Numerical Methods for
Fluid Dynamics", ch. 4 (table 4.2 tests 1-3, table 4.3 exact star states).
"""

import numpy as np
import pytest

from tests.helpers.riemann import exact_solution, sample, star_state, wave_speeds

GAMMA = 1.4

SOD_LEFT = (1.0, 0.0, 1.0)
SOD_RIGHT = (0.125, 0.0, 0.1)
TORO2_LEFT = (1.0, -2.0, 0.4)
TORO2_RIGHT = (1.0, 2.0, 0.4)
TORO3_LEFT = (1.0, 0.0, 1000.0)
TORO3_RIGHT = (1.0, 0.0, 0.01)

# Tolerances (published values are given to 5-6 significant figures).
SOD_ABS_TOL = 5e-5
TORO2_ABS_TOL = 1e-5
TORO3_REL_TOL = 1e-5
CONSERVATION_REL_TOL = 1e-4

# Conservation test set-up.
CONS_TIME = 0.2
CONS_DOMAIN = (-0.5, 0.5)
CONS_CELLS = 200_000
SOD_INITIAL_MASS = 0.5625      # 0.5 * 1 + 0.5 * 0.125
SOD_INITIAL_ENERGY = 1.375     # (0.5 * 1 + 0.5 * 0.1) / (gamma - 1)


def _check_abs(name, measured, expected, tol):
    assert abs(measured - expected) <= tol, (
        f"{name}: measured {measured!r}, expected {expected!r} "
        f"(|diff|={abs(measured - expected):.3e} > tol {tol:.1e})")


def _check_rel(name, measured, expected, tol):
    rel = abs(measured - expected) / abs(expected)
    assert rel <= tol, (
        f"{name}: measured {measured!r}, expected {expected!r} "
        f"(rel diff={rel:.3e} > tol {tol:.1e})")


def _midpoints():
    a, b = CONS_DOMAIN
    dz = (b - a) / CONS_CELLS
    return a + dz * (np.arange(CONS_CELLS) + 0.5), dz


def test_sod_star_state():
    p_star, v_star = star_state(*SOD_LEFT, *SOD_RIGHT, GAMMA)
    _check_abs("Sod p*", p_star, 0.30313, SOD_ABS_TOL)
    _check_abs("Sod u*", v_star, 0.92745, SOD_ABS_TOL)


def test_sod_waves_and_densities():
    w = wave_speeds(SOD_LEFT, SOD_RIGHT, GAMMA)
    assert w["left_type"] == "rarefaction", f"Sod left wave: {w['left_type']}"
    assert w["right_type"] == "shock", f"Sod right wave: {w['right_type']}"
    _check_abs("Sod right shock speed", w["right_shock"], 1.75216, SOD_ABS_TOL)
    _check_abs("Sod rho*R (post-shock)", w["rho_star_right"], 0.26557, SOD_ABS_TOL)
    _check_abs("Sod rho*L (left of contact)", w["rho_star_left"], 0.42632,
               SOD_ABS_TOL)
    # Same densities from sampling just either side of the contact.
    eps = 1e-9
    rho, v, p = sample(np.array([w["contact"] - eps, w["contact"] + eps]),
                       *SOD_LEFT, *SOD_RIGHT, GAMMA)
    _check_abs("Sod sampled rho*L", rho[0], 0.42632, SOD_ABS_TOL)
    _check_abs("Sod sampled rho*R", rho[1], 0.26557, SOD_ABS_TOL)
    # Left fan head/tail: head = -a_L, tail = u* - a*L.
    _check_abs("Sod left head", w["left_head"], -np.sqrt(GAMMA), 1e-12)
    assert w["left_head"] < w["left_tail"] < 0.0 < w["contact"] < w["right_shock"], (
        f"Sod wave ordering: {w}")


def test_sod_sonic_fan_is_continuous():
    """Profile is continuous across the fan edges and the fan is linear in v."""
    w = wave_speeds(SOD_LEFT, SOD_RIGHT, GAMMA)
    xi = np.linspace(w["left_head"], w["left_tail"], 101)
    rho, v, p = sample(xi, *SOD_LEFT, *SOD_RIGHT, GAMMA)
    _check_abs("Sod fan head rho", rho[0], 1.0, 1e-12)
    _check_abs("Sod fan tail rho", rho[-1], w["rho_star_left"], 1e-10)
    _check_abs("Sod fan tail v", v[-1], w["v_star"], 1e-10)
    _check_abs("Sod fan tail p", p[-1], w["p_star"], 1e-10)
    # Along the fan v - xi = a, and the Riemann invariant v + 2a/(g-1) is constant.
    a = v - xi
    inv = v + 2.0 * a / (GAMMA - 1.0)
    _check_abs("Sod fan Riemann invariant spread", np.ptp(inv), 0.0, 1e-12)


def test_toro2_star_state():
    p_star, v_star = star_state(*TORO2_LEFT, *TORO2_RIGHT, GAMMA)
    _check_abs("Toro test 2 p*", p_star, 0.00189, TORO2_ABS_TOL)
    _check_abs("Toro test 2 u*", v_star, 0.0, TORO2_ABS_TOL)


def test_toro2_symmetric_rarefactions():
    w = wave_speeds(TORO2_LEFT, TORO2_RIGHT, GAMMA)
    assert w["left_type"] == w["right_type"] == "rarefaction", f"Toro 2 waves: {w}"
    # Fan tails straddle x/t = 0 symmetrically -> star density from table 4.3.
    _check_abs("Toro test 2 rho*L", w["rho_star_left"], 0.02185, TORO2_ABS_TOL)
    _check_abs("Toro test 2 rho*R", w["rho_star_right"], 0.02185, TORO2_ABS_TOL)


def test_toro3_star_state():
    p_star, v_star = star_state(*TORO3_LEFT, *TORO3_RIGHT, GAMMA)
    _check_rel("Toro test 3 p*", p_star, 460.894, TORO3_REL_TOL)
    _check_rel("Toro test 3 u*", v_star, 19.5975, TORO3_REL_TOL)


def test_vacuum_generation_raises():
    with pytest.raises(ValueError):
        star_state(1.0, -20.0, 0.4, 1.0, 20.0, 0.4, GAMMA)


def test_sod_mass_conservation():
    z, dz = _midpoints()
    sol = exact_solution(z, CONS_TIME, SOD_LEFT, SOD_RIGHT, GAMMA)
    mass = np.sum(sol["rho"]) * dz
    _check_rel("Sod mass at t=0.2", mass, SOD_INITIAL_MASS, CONSERVATION_REL_TOL)


def test_sod_energy_conservation():
    z, dz = _midpoints()
    sol = exact_solution(z, CONS_TIME, SOD_LEFT, SOD_RIGHT, GAMMA)
    energy = np.sum(sol["rho"] * (sol["u"] + 0.5 * sol["v"] ** 2)) * dz
    _check_rel("Sod total energy at t=0.2", energy, SOD_INITIAL_ENERGY,
               CONSERVATION_REL_TOL)


def test_sod_momentum_balance():
    """Momentum grows by (p_L - p_R) t since the boundary fluxes are p_L, p_R."""
    z, dz = _midpoints()
    sol = exact_solution(z, CONS_TIME, SOD_LEFT, SOD_RIGHT, GAMMA)
    momentum = np.sum(sol["rho"] * sol["v"]) * dz
    expected = (SOD_LEFT[2] - SOD_RIGHT[2]) * CONS_TIME
    _check_rel("Sod momentum at t=0.2", momentum, expected, CONSERVATION_REL_TOL)
