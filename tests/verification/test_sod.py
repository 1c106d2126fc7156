"""Sod's shock tube against the exact Riemann solution (SPEC section 7, issue 2)."""

import numpy as np
import pytest

from tests.helpers.riemann import exact_solution, wave_speeds
from tests.helpers.runs import run_config

LEFT, RIGHT, GAMMA, T_END = (1.0, 0.0, 1.0), (0.125, 0.0, 0.1), 1.4, 0.2
#: Issue 2: density L1 error (mean over particles) at ~400 + 50 particles.
L1_TOL = 0.005
#: Issue 2: shock within half a smoothing length of 1.75216 t.
SHOCK_TOL_H = 0.5
#: Issue 2: total energy conserved by leapfrog over the run (adiabatic, reflecting ends).
ENERGY_TOL = 1e-5


def _l1(sim):
    ps = sim.neutrals
    ex = exact_solution(ps.z, T_END, LEFT, RIGHT, GAMMA)
    return float(np.mean(np.abs(ps.rho - ex["rho"])))


def _shock_position(sim):
    """Where the density crosses halfway between post-shock and pre-shock values."""
    ps = sim.neutrals
    rho2 = exact_solution(np.array([0.3]), T_END, LEFT, RIGHT, GAMMA)["rho"][0]
    mid = 0.5 * (rho2 + RIGHT[0])
    sel = ps.z > 0.25
    z, rho, h = ps.z[sel], ps.rho[sel], ps.h[sel]
    k = np.nonzero((rho[:-1] >= mid) & (rho[1:] < mid))[0][-1]
    zs = z[k] + (mid - rho[k]) * (z[k + 1] - z[k]) / (rho[k + 1] - rho[k])
    return zs, h[k + 1]


@pytest.fixture(scope="module")
def sod450():
    return run_config("sod")


def test_density_l1_error_and_convergence(sod450):
    l1_450 = _l1(sod450)
    l1_900 = _l1(run_config("sod", ["particles.n_neutral=900"]))
    assert l1_450 <= L1_TOL, f"density L1 error {l1_450:.5f} > {L1_TOL} at N = 450"
    assert l1_900 < l1_450, f"L1 error does not decrease with N: {l1_450:.5f} -> {l1_900:.5f}"


def test_shock_position(sod450):
    speed = wave_speeds(LEFT, RIGHT, GAMMA)["right_shock"]
    assert abs(speed - 1.75216) < 1e-5
    zs, h = _shock_position(sod450)
    off = abs(zs - speed * T_END) / h
    assert off < SHOCK_TOL_H, f"shock at z = {zs:.5f}, exact {speed * T_END:.5f}: {off:.2f} h off"


def test_energy_conservation(sod450):
    ps = sod450.neutrals
    e_end = float(np.sum(ps.m * (0.5 * ps.v**2 + ps.u)))
    e_0 = 0.5 * LEFT[2] / (GAMMA - 1) + 0.5 * RIGHT[2] / (GAMMA - 1)   # exact initial energy
    # the reflecting walls do no work (the waves have not reached them), so E is constant
    rel = abs(e_end - e_0) / e_0
    assert rel < ENERGY_TOL, f"total energy changed by {rel:.2e} (tolerance {ENERGY_TOL})"


def test_momentum_balance(sod450):
    """With walls at rest, d(momentum)/dt = p_wall_left - p_wall_right = 0.9 exactly."""
    ps = sod450.neutrals
    mom = float(np.sum(ps.m * ps.v))
    expected = (LEFT[2] - RIGHT[2]) * T_END
    assert abs(mom - expected) < 1e-8, f"momentum {mom!r} vs (p_L - p_R) t = {expected}"
