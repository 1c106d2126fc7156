"""Steady perpendicular C-shock against the Wardle ODE (SPEC section 7, ``cshock``).

``configs/cshock.toml``: A = v_s/v_A = 5, M = v_s/c_s = 50, isothermal, L = v_A/(gamma_AD
rho_i0) = 1, v_s = 1 (so z is in L and t in L/v_s). The run starts on the steady
profile (see ``slabsph/problems/cshock.py`` for why) and is compared, in the shock frame,
with an independent integration of the ODE (``tests/helpers/analytic.py``) after
30 L/v_s: about one flow time of the gas through the shock, six ion-neutral coupling
times L/v_A. Two ionisation laws: rho_i = C, and rho_i = C rho^0.5.

The runs step with the package's own time-step criteria except that the ion limits use
the ion-ion smoothing length instead of ``min(h, h_x)`` (``slabsph/timestep.py``): the
explicit drift is an SPH sum over the ions, so its stability is set by the ion spacing
(1.1-6 neutral spacings here); the package's criterion takes 5-10x more steps (1e5 for
rho_i = C: minutes).

``test_uniform_gas_with_density_dependent_ionisation_stays_uniform`` guards the one
package defect that broke the rho_i ~ rho^0.5 shock while this test was written: the
field was ``B = phi rho_i / m`` with ``m`` from the iterative eq. (5) update, whose
odd-even mass modes (invisible to the kernel sum) made B zigzag and grow whenever rho_i
depends on rho. ``twofluid.py`` now sets ``m = rho_i V`` and ``B = phi / V`` with the
number-density volume ``V = h / eta``.
"""

import time
import types

import numba
import numpy as np
import pytest

import slabsph
from slabsph.problems import cshock
from slabsph.timestep import ion_timestep, neutral_timestep
from tests.helpers.analytic import cshock_downstream_D, cshock_profile, cshock_width_10_90
from tests.helpers.runs import CONFIGS

A, M = 5.0, 50.0
#: SPEC section 7: D2 for A = 5, M = 50.
D2_SPEC = 6.5794
#: Check of the reference helper against the SPEC number (4 decimals given).
D2_HELPER_TOL = 1e-4
#: The set-up's RK4 profile against the helper's DOP853 one: both integrate the same ODE
#: to <= 1e-5, so any larger difference is a bug in one of them.
IC_PROFILE_TOL = 1e-4
#: Issue: downstream compression within 2% of D2 (measured just behind the shock).
COMPRESSION_TOL = 0.02
#: Issue: steady density profile within 5% (relative L1 over the shock) of the ODE.
PROFILE_L1_TOL = 0.05
#: Issue: 10-90% width within 10% of the ODE's.
WIDTH_TOL = 0.10
#: Steadiness: the profiles at T_EARLY and T_LATE, shifted by u_sh (T_LATE - T_EARLY),
#: agree to 2% (relative L1 over the shock; measured 0.5-0.7%, the level of the frozen-in
#: start-up defects the downstream gas carries, see slabsph/problems/cshock.py).
STEADY_L1_TOL = 0.02
#: Shock speed from the midpoints at T_EARLY and T_LATE: the midpoint is found to
#: ~0.02 L, 1.3% of the 1.5 L the shock moves in between (measured within 0.6%).
SPEED_TOL = 0.03
#: The upstream between the precursor and the far-end rarefaction is untouched:
#: density and velocity within 1% of (rho0, -v0).
UPSTREAM_TOL = 0.01
#: Both cases together must stay well under two minutes (measured 25-30 s on 2 busy cores).
WALL_BUDGET_S = 90.0

T_EARLY, T_LATE = 20.0, 30.0
CASES = {
    "constant": (0.0, []),
    "power": (0.5, ['ionisation.law="power"', "ionisation.nu=0.5"]),
}


def _step_size(sim):
    """The package's time-step criteria, the ion limits at the ion-ion smoothing length."""
    tc, ps, ions = sim.cfg.timestep, sim.neutrals, sim.ions
    dt_n = neutral_timestep(tc.criteria, tc.courant, ps.h, ps.v, ps.c, ps.acc, ps.alpha,
                            sim.hydro_params.beta_over_alpha, ps.mu_max, None)
    ion_view = types.SimpleNamespace(h=ions.h, h_x=ions.h, B=ions.B, rho_n=ions.rho_n,
                                     rho_i=ions.rho_i, c=ions.c, v=ions.v)
    dt_i = ion_timestep(tc.criteria, tc.courant, ion_view, sim.cfg.ambipolar.gamma_ad)
    return min(dt_n, dt_i, tc.dt_max)


def _run(law):
    nu, overrides = CASES[law]
    cfg = slabsph.load_config(CONFIGS / "cshock.toml", overrides)
    threads = numba.get_num_threads()
    wall0 = time.perf_counter()
    try:
        sim = slabsph.Simulation(cfg)
        snaps = {}
        for target in (T_EARLY, T_LATE):
            while sim.t < target * (1.0 - 1e-12):
                sim.step(min(_step_size(sim), target - sim.t))
            sim.clock.t = target
            snaps[target] = (sim.neutrals.z.copy(), sim.neutrals.rho.copy(), sim.neutrals.v.copy())
    finally:
        numba.set_num_threads(threads)   # the config asks for 1 thread: do not leak it
    par = cshock.parameters(cfg)
    return {"nu": nu, "par": par, "snaps": snaps, "steps": sim.clock.step,
            "wall": time.perf_counter() - wall0, "ref": cshock_profile(A, M, nu)}


@pytest.fixture(scope="module")
def runs():
    return {law: _run(law) for law in CASES}


# -- measurements -----------------------------------------------------------------------

def _midpoint(z, D, D2, z_guess):
    """Where D falls through (1 + D2)/2 going upstream (+z), the crossing nearest z_guess."""
    mid = 0.5 * (1.0 + D2)
    k = np.nonzero((D[:-1] >= mid) & (D[1:] < mid))[0]
    if k.size == 0:
        return float("nan")           # no shock left: every measurement then fails
    zc = z[k] + (mid - D[k]) * (z[k + 1] - z[k]) / (D[k + 1] - D[k])
    return float(zc[np.argmin(np.abs(zc - z_guess))])


def _shock_frame(run, t):
    """``xi`` (upstream at -xi, midpoint at 0, as the ODE) and D of the snapshot at t."""
    par = run["par"]
    z, rho, _ = run["snaps"][t]
    D = rho / par["rho0"]
    zm = _midpoint(z, D, par["D2"], cshock.shock_position(par, t))
    xi = -(z - zm) / par["L"]
    order = np.argsort(xi)
    return xi[order], D[order], zm


def _level_xi(xi, D, level):
    """xi of a level crossing, the mean of the upper and lower monotone envelopes' crossings
    (robust to particle noise around the level)."""
    out = []
    for env in (np.maximum.accumulate(D), np.minimum.accumulate(D[::-1])[::-1]):
        j = int(np.argmax(env >= level))
        if j == 0 or env[j] < level:
            return float("nan")       # no crossing inside the window: fails any tolerance
        out.append(xi[j - 1] + (level - env[j - 1]) * (xi[j] - xi[j - 1]) / (env[j] - env[j - 1]))
    return 0.5 * (out[0] + out[1])


def _window(run):
    """The shock: from 1 L ahead of the ODE's 1% level to 1 L behind its 99% level."""
    xi_o, D_o, _ = run["ref"]
    D2 = run["par"]["D2"]
    lo = np.interp(1.0 + 0.01 * (D2 - 1.0), D_o, xi_o) - 1.0
    hi = np.interp(1.0 + 0.99 * (D2 - 1.0), D_o, xi_o) + 1.0
    return np.linspace(lo, hi, 2001)


def _profile_l1(run, t):
    xi, D, _ = _shock_frame(run, t)
    xi_o, D_o, _ = run["ref"]
    g = _window(run)
    D_sph = np.interp(g, xi, D)
    D_ref = np.interp(g, xi_o, D_o, left=1.0, right=run["par"]["D2"])
    return float(np.sum(np.abs(D_sph - D_ref)) / np.sum(D_ref))


def _width(run, t):
    xi, D, _ = _shock_frame(run, t)
    g = _window(run)
    sel = (xi >= g[0]) & (xi <= g[-1])
    xi, D = xi[sel], D[sel]
    D2 = run["par"]["D2"]
    return _level_xi(xi, D, 1.0 + 0.9 * (D2 - 1.0)) - _level_xi(xi, D, 1.0 + 0.1 * (D2 - 1.0))


def _downstream_D(run, t):
    """Mean D from 0.5 L to 3 L behind the ODE's 99% level (gas that was inside the shock at
    t = 0, ahead of the midpoint for rho_i ~ rho^0.5, and has been compressed since)."""
    xi, D, _ = _shock_frame(run, t)
    xi_o, D_o, _ = run["ref"]
    x99 = np.interp(1.0 + 0.99 * (run["par"]["D2"] - 1.0), D_o, xi_o)
    sel = (xi > x99 + 0.5) & (xi < x99 + 3.0)
    return float(np.mean(D[sel])), int(np.count_nonzero(sel))


# -- the reference and the initial state --------------------------------------------------

def test_reference_compression_and_initial_profile():
    assert abs(cshock_downstream_D(A, M) - D2_SPEC) < D2_HELPER_TOL, cshock_downstream_D(A, M)
    assert abs(cshock.downstream_compression(A, M) - cshock_downstream_D(A, M)) < 1e-12
    for nu in (0.0, 0.5):
        xi_s, D_s = cshock.steady_profile(A, M, lambda d, nu=nu: d**nu)
        xi_o, D_o, _ = cshock_profile(A, M, nu)
        sel = (xi_o > xi_s[0]) & (xi_o < xi_s[-1])
        err = float(np.max(np.abs(np.interp(xi_o[sel], xi_s, D_s) - D_o[sel])))
        assert err < IC_PROFILE_TOL, f"nu = {nu}: set-up profile differs from the ODE by {err:.2e}"


# -- the runs -----------------------------------------------------------------------------

@pytest.mark.parametrize("law", list(CASES))
def test_downstream_compression(runs, law):
    run = runs[law]
    D_down, n = _downstream_D(run, T_LATE)
    for ref in (D2_SPEC, cshock_downstream_D(A, M)):
        rel = abs(D_down / ref - 1.0)
        assert rel < COMPRESSION_TOL, (f"{law}: downstream D = {D_down:.4f} ({n} particles) vs "
                                       f"{ref:.4f}: {100 * rel:.2f}% > {100 * COMPRESSION_TOL}%")


@pytest.mark.parametrize("law", list(CASES))
def test_profile_matches_wardle_ode(runs, law):
    l1 = _profile_l1(runs[law], T_LATE)
    assert l1 < PROFILE_L1_TOL, (f"{law}: relative L1 of D(xi) against the ODE at t = {T_LATE}: "
                                 f"{100 * l1:.2f}% > {100 * PROFILE_L1_TOL}%")


@pytest.mark.parametrize("law", list(CASES))
def test_width_10_90(runs, law):
    run = runs[law]
    xi_o, D_o, _ = run["ref"]
    w_ref = cshock_width_10_90(xi_o, D_o, cshock_downstream_D(A, M))
    w = _width(run, T_LATE)
    rel = abs(w / w_ref - 1.0)
    assert rel < WIDTH_TOL, (f"{law}: 10-90% width {w:.3f} L vs ODE {w_ref:.3f} L: "
                             f"{100 * rel:.1f}% > {100 * WIDTH_TOL}%")


@pytest.mark.parametrize("law", list(CASES))
def test_steady(runs, law):
    run = runs[law]
    par = run["par"]
    dt = T_LATE - T_EARLY
    # the late profile against the early one moved by u_sh dt, over the late shock window
    z1, rho1, _ = run["snaps"][T_EARLY]
    z2, rho2, _ = run["snaps"][T_LATE]
    zm2 = cshock.shock_position(par, T_LATE)
    g = zm2 - _window(run) * par["L"]
    early = np.interp(g - par["u_shock"] * dt, z1, rho1)
    late = np.interp(g, z2, rho2)
    diff = float(np.sum(np.abs(late - early)) / np.sum(late))
    assert diff < STEADY_L1_TOL, (f"{law}: profiles at t = {T_EARLY} and {T_LATE} differ by "
                                  f"{100 * diff:.2f}% (L1) after the shift u_sh dt")
    speed = (_shock_frame(run, T_LATE)[2] - _shock_frame(run, T_EARLY)[2]) / dt
    rel = abs(speed / par["u_shock"] - 1.0)
    assert rel < SPEED_TOL, (f"{law}: shock speed {speed:.4f} vs v_s/D2 = {par['u_shock']:.4f} "
                             f"({100 * rel:.1f}%)")


@pytest.mark.parametrize("law", list(CASES))
def test_upstream_undisturbed(runs, law):
    """The domain is long enough: the far-end rarefaction has not reached the precursor."""
    run = runs[law]
    par = run["par"]
    z, rho, v = run["snaps"][T_LATE]
    zs = cshock.shock_position(par, T_LATE)
    front = cshock.rarefaction_front(par, T_LATE)
    sel = (z > zs + cshock.PRECURSOR_L * par["L"]) & (z < front)
    assert np.count_nonzero(sel) > 10
    d_rho = float(np.max(np.abs(rho[sel] / par["rho0"] - 1.0)))
    d_v = float(np.max(np.abs(v[sel] / par["v0"] + 1.0)))
    assert max(d_rho, d_v) < UPSTREAM_TOL, f"{law}: upstream disturbed: rho {d_rho:.2e}, v {d_v:.2e}"


def test_run_time(runs):
    wall = sum(r["wall"] for r in runs.values())
    info = ", ".join(f"{k}: {r['steps']} steps {r['wall']:.1f} s" for k, r in runs.items())
    assert wall < WALL_BUDGET_S, f"C-shock runs took {wall:.1f} s ({info})"


# -- the ion field with a density-dependent ionisation law --------------------------------

#: A uniform static two-fluid gas must stay uniform to round-off (measured ~1e-15; the
#: former B = phi rho_i / m gave 1e-3 after one evaluation and 1e-2 after 60 steps).
UNIFORM_B_TOL = 1e-9


def test_uniform_gas_with_density_dependent_ionisation_stays_uniform():
    """64 neutrals and 41 ions (incommensurate lattices) in a periodic box, at rest, with a
    uniform flux and rho_i = C rho^0.5: nothing may move and B must stay uniform."""
    cfg = slabsph.load_config({
        "run": {"problem": "ad_diffusion", "t_end": 0.3, "threads": 1},
        "output": {"dir": "unused", "times": [0.3]},
        "particles": {"n_neutral": 64, "n_ion": 41},
        "eos": {"model": "isothermal", "sound_speed": 0.02},
        "magnetic": {"model": "two_fluid"},
        "ambipolar": {"gamma_ad": 1.0e4},
        "ionisation": {"law": "power", "C": 0.01, "nu": 0.5},
        "boundary": {"kind": "periodic", "zmin": 0.0, "zmax": 1.0},
        "ad_diffusion": {"rho0": 1.0, "B0": 1.0, "amplitude": 0.0},
    })
    threads = numba.get_num_threads()
    try:
        sim = slabsph.Simulation(cfg)
        steps = sim.run(write=False)["steps"]
    finally:
        numba.set_num_threads(threads)
    spread = float(np.std(sim.ions.B) / np.mean(sim.ions.B))
    d_rho = float(np.std(sim.neutrals.rho) / np.mean(sim.neutrals.rho))
    assert max(spread, d_rho) < UNIFORM_B_TOL, (
        f"after {steps} steps a uniform gas has std(B)/B = {spread:.2e}, std(rho)/rho = {d_rho:.2e}")
