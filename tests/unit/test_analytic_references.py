"""Checks of the analytic reference helpers (tests/helpers/analytic.py).

These test the yardsticks, not slabsph: against the numbers quoted in SPEC.md section 7,
against closed-form limits derived by hand, and against independent quadratures.
"""

import numpy as np
import pytest
from scipy.integrate import quad

from tests.helpers import analytic as an

# --- tolerances (each with its reason) ------------------------------------------------
#: SPEC quotes the ad_wave roots to 5 decimals.
AD_WAVE_ABS_TOL = 1e-5
#: Weak-damping perturbation theory is first order in eta: relative error O(eta k^2/omega).
AD_WAVE_PERTURB_REL_TOL = 2e-3
#: Polished polynomial roots: residual relative to the size of the terms.
POLY_RESIDUAL_REL_TOL = 1e-12
#: SPEC quotes D2 = 6.5794 (5 significant figures).
CSHOCK_D2_ABS_TOL = 1e-4
#: The default profile stops at D2 - 1e-6 (D2 - 1).
CSHOCK_END_REL_TOL = 2e-6
#: Profile (DOP853, rtol 1e-10, spline-read levels) vs adaptive quadrature of dxi/dD.
CSHOCK_WIDTH_REL_TOL = 1e-7
#: The shifted profile must not depend on the start offset (only the tail moves).
CSHOCK_START_INDEP_ABS_TOL = 1e-7
#: Seed facts are quoted to 3-4 digits: allow half a unit in the last quoted digit.
HALF_ULP = 0.5
#: Closed-form / quadrature cooling checks against the DOP853 integration (rtol 1e-12).
COOLING_REL_TOL = 1e-9
#: Approach to the equilibrium temperature after ~40 cooling times.
COOLING_EQ_REL_TOL = 1e-8
#: Field limits: relative corrections are O((n/(k c_ad))^2) for k -> inf, O(k^2) for the
#: isochoric root and O(k) for the growing root of the k -> 0 pair.
FIELD_LIMIT_REL_TOL = 1e-5
#: Complex-step derivatives vs hand-derived formulae (both exact up to round-off).
DERIV_REL_TOL = 1e-9
#: Hydrostatic balance of the analytic slab state (closed forms, round-off only).
HYDROSTATIC_REL_TOL = 1e-12


def _check_abs(name, measured, expected, tol):
    assert abs(measured - expected) <= tol, (
        f"{name}: measured {measured!r}, expected {expected!r} "
        f"(|diff|={abs(measured - expected):.3e} > tol {tol:.1e})")


def _check_rel(name, measured, expected, tol):
    rel = abs(measured - expected) / abs(expected)
    assert rel <= tol, (
        f"{name}: measured {measured!r}, expected {expected!r} "
        f"(rel diff={rel:.3e} > tol {tol:.1e})")


def _check_quoted(name, measured, quoted, last_digit):
    """Agreement with a number quoted with its last digit at ``last_digit``."""
    _check_abs(name, measured, quoted, HALF_ULP * last_digit)


# --- 1. ad_wave / Jeans ---------------------------------------------------------------

AD_K = 2.0 * np.pi
AD_ARGS = dict(rho0=1.0, cs=0.5, vA=1.0, eta=0.01, G=0.0)


def test_ad_wave_spec_roots():
    r = an.ad_wave_roots(AD_K, **AD_ARGS)
    expected = [-7.02126 - 0.15789j, -0.07900j, 7.02126 - 0.15789j]
    for i, (m, e) in enumerate(zip(r, expected)):
        _check_abs(f"ad_wave root {i} real", m.real, e.real, AD_WAVE_ABS_TOL)
        _check_abs(f"ad_wave root {i} imag", m.imag, e.imag, AD_WAVE_ABS_TOL)
    assert np.all(r.imag < 0), f"all modes must be damped (Im omega < 0), got {r}"


def test_ad_wave_residual_and_weak_damping_limit():
    k, eta, cs, vA = AD_K, AD_ARGS["eta"], AD_ARGS["cs"], AD_ARGS["vA"]
    r = an.ad_wave_roots(k, **AD_ARGS)
    cf2 = cs**2 + vA**2
    for w in r:
        terms = [w**3, 1j * eta * k**2 * w**2, k**2 * cf2 * w, eta * k**4 * cs**2]
        res = w**3 + 1j * eta * k**2 * w**2 - k**2 * cf2 * w - 1j * eta * k**4 * cs**2
        scale = max(abs(t) for t in terms)
        assert abs(res) <= POLY_RESIDUAL_REL_TOL * scale, f"residual {abs(res):.3e} at {w}"
    # first-order perturbation in eta (derived by hand): fast wave
    # Im omega = -eta k^2 vA^2 / (2 cf^2); slow diffusive root omega = -i eta k^2 cs^2/cf^2
    _check_rel("fast-wave damping", r[2].imag, -eta * k**2 * vA**2 / (2 * cf2),
               AD_WAVE_PERTURB_REL_TOL)
    _check_rel("diffusive root", r[1].imag, -eta * k**2 * cs**2 / cf2,
               AD_WAVE_PERTURB_REL_TOL)


def test_ad_wave_limits_and_jeans():
    k = 3.0
    # eta = 0: ideal magnetosonic/Jeans waves omega^2 = jeans_omega2
    r = an.ad_wave_roots(k, rho0=0.05, cs=0.7, vA=0.4, eta=0.0, G=1.0)
    w2 = an.jeans_omega2(k, 0.7, 0.4, 0.05, 1.0)
    _check_rel("eta=0 fast root", r[2].real, np.sqrt(w2), 1e-12)
    _check_abs("eta=0 zero root", abs(r[1]), 0.0, 1e-12)
    # eta -> inf: the field decouples, sound/Jeans waves omega^2 -> k^2 cs^2 - 4 pi G rho0
    r = an.ad_wave_roots(k, rho0=0.05, cs=0.7, vA=0.4, eta=1e8, G=1.0)
    w2s = k**2 * 0.7**2 - 4 * np.pi * 0.05
    _check_rel("eta->inf sound root", r[2].real, np.sqrt(w2s), 1e-6)
    # Jeans-unstable medium: a growing mode exp(-i omega t) with Im omega > 0
    r = an.ad_wave_roots(0.1, rho0=1.0, cs=0.5, vA=1.0, eta=0.0, G=1.0)
    g2 = -an.jeans_omega2(0.1, 0.5, 1.0, 1.0, 1.0)
    assert g2 > 0
    _check_rel("Jeans growth rate", r.imag.max(), np.sqrt(g2), 1e-12)
    arr = an.ad_wave_roots(np.array([AD_K, 2 * AD_K]), **AD_ARGS)
    assert arr.shape == (2, 3)
    np.testing.assert_allclose(arr[0], an.ad_wave_roots(AD_K, **AD_ARGS), rtol=1e-14)


# --- 2. C-shock -----------------------------------------------------------------------

CS_A, CS_M = 5.0, 50.0


def test_cshock_D2_spec_value_and_jump_condition():
    D2 = an.cshock_downstream_D(CS_A, CS_M)
    _check_abs("C-shock D2 (A=5, M=50)", D2, 6.5794, CSHOCK_D2_ABS_TOL)
    # downstream comoving: b = D must satisfy b^2 = 1 + 2A^2(D-1)(1/D - 1/M^2)
    b2 = 1 + 2 * CS_A**2 * (D2 - 1) * (1 / D2 - 1 / CS_M**2)
    _check_rel("b(D2)^2 = D2^2", b2, D2**2, 1e-14)
    # strong-shock, cold limit M -> inf: D2 -> (-1 + sqrt(1 + 8A^2))/2
    _check_rel("M->inf limit", an.cshock_downstream_D(CS_A, 1e12),
               (-1 + np.sqrt(1 + 8 * CS_A**2)) / 2, 1e-12)


@pytest.mark.parametrize("nu", [0.0, 0.5, 1.0])
def test_cshock_profile_ends_at_D2(nu):
    D2 = an.cshock_downstream_D(CS_A, CS_M)
    xi, D, b = an.cshock_profile(CS_A, CS_M, nu)
    assert np.all(np.diff(xi) > 0) and np.all(np.diff(D) > 0), "D must rise with xi"
    _check_rel(f"nu={nu} end D", D[-1], D2, CSHOCK_END_REL_TOL)
    _check_rel(f"nu={nu} end b", b[-1], D2, CSHOCK_END_REL_TOL)
    # algebraic momentum relation along the whole profile
    b2 = 1 + 2 * CS_A**2 * (D - 1) * (1 / D - 1 / CS_M**2)
    np.testing.assert_allclose(b**2, b2, rtol=1e-13)
    assert np.all(b >= D - 1e-12), "ions lead (b > D) inside a C-shock"
    # origin choice: D = (1 + D2)/2 at xi = 0
    mid = np.interp(0.0, xi, D)
    _check_rel(f"nu={nu} D(xi=0)", mid, 0.5 * (1 + D2), 1e-6)
    # slopes vanish at both ends (fixed points)
    slope = an.cshock_dD_dxi(D, CS_A, CS_M, nu)
    assert slope[-1] < 1e-5 * slope.max() and slope[0] < 1e-5 * slope.max()


@pytest.mark.parametrize("nu", [0.0, 0.5])
def test_cshock_width_vs_quadrature(nu):
    D2 = an.cshock_downstream_D(CS_A, CS_M)
    xi, D, _ = an.cshock_profile(CS_A, CS_M, nu)
    width = an.cshock_width_10_90(xi, D, D2)
    lo, hi = 1 + 0.1 * (D2 - 1), 1 + 0.9 * (D2 - 1)
    ref, _ = quad(an.cshock_dxi_dD, lo, hi, args=(CS_A, CS_M, nu),
                  epsabs=0, epsrel=1e-12, limit=200)
    _check_rel(f"nu={nu} 10-90 width", width, ref, CSHOCK_WIDTH_REL_TOL)
    # and the naive slope (b - D computed directly) agrees with the cancellation-free one
    Dm = np.linspace(lo, hi, 50)
    b = an.cshock_b_of_D(Dm, CS_A, CS_M)
    naive = Dm**nu * (b - Dm) / (CS_A * b * (1 / Dm**2 - 1 / CS_M**2))
    np.testing.assert_allclose(an.cshock_dD_dxi(Dm, CS_A, CS_M, nu), naive, rtol=1e-10)


def test_cshock_start_offset_independence():
    xi1, D1, _ = an.cshock_profile(CS_A, CS_M, 0.5, D_start=1 + 1e-6)
    xi2, D2_, _ = an.cshock_profile(CS_A, CS_M, 0.5, D_start=1 + 1e-8)
    probe = np.linspace(-2.0, 3.0, 11)
    diff = np.max(np.abs(np.interp(probe, xi1, D1) - np.interp(probe, xi2, D2_)))
    assert diff <= CSHOCK_START_INDEP_ABS_TOL, f"shifted profiles differ by {diff:.3e}"


# --- 3. Field (1965) ------------------------------------------------------------------

FIELD_STATE = dict(rho0=1.0, T0=1.0, c_v=1.5, R=1.0)   # gamma = 1 + R/c_v = 5/3


def test_field_no_cooling_is_sound():
    k = 2.0
    r = an.field_roots(k, L_T=0.0, L_rho=0.0, **FIELD_STATE)
    cad = np.sqrt(5.0 / 3.0)
    np.testing.assert_allclose(np.sort(r.imag), [-k * cad, 0.0, k * cad], atol=1e-12)
    np.testing.assert_allclose(r.real, 0.0, atol=1e-12)
    assert np.isnan(an.field_growth_rate(k, L_T=0.0, L_rho=0.0, **FIELD_STATE))


def test_field_isobaric_limit_large_k():
    # isochorically stable (L_T > 0) but isobarically unstable (L_T - rho0 L_rho/T0 < 0)
    L_T, L_rho = 0.2, 1.0
    c_p = 5.0 / 3.0 * FIELD_STATE["c_v"]
    n_iso = -(L_T - FIELD_STATE["rho0"] * L_rho / FIELD_STATE["T0"]) / c_p
    n, roots = an.field_growth_rate(1e3, L_T=L_T, L_rho=L_rho, return_roots=True,
                                    **FIELD_STATE)
    _check_rel("Field k->inf isobaric growth", n, n_iso, FIELD_LIMIT_REL_TOL)
    assert roots.shape == (3,) and np.isclose(roots[0].real, n)
    # small k: the growing root tends to k sqrt(R (rho0 L_rho / L_T - T0)) (derived by
    # balancing the n^2 and constant terms; the relative correction is O(k c_ad c_v/L_T),
    # first order in k, hence the tiny k)
    k = 1e-8
    n_small = an.field_growth_rate(k, L_T=L_T, L_rho=L_rho, **FIELD_STATE)
    _check_rel("Field k->0 growth", n_small, k * np.sqrt(1.0 * (L_rho / L_T - 1.0)),
               FIELD_LIMIT_REL_TOL)


def test_field_isochoric_limit_small_k():
    L_T, L_rho = -0.3, 0.0   # isochorically unstable
    n = an.field_growth_rate(1e-5, L_T=L_T, L_rho=L_rho, **FIELD_STATE)
    _check_rel("Field k->0 isochoric growth", n, -L_T / FIELD_STATE["c_v"],
               FIELD_LIMIT_REL_TOL)


def test_field_stable_and_callables():
    # L_T > 0 and T0 L_T - rho0 L_rho > 0: no growing root
    assert np.isnan(an.field_growth_rate(1.0, L_T=0.5, L_rho=-0.2, **FIELD_STATE))
    # callables evaluated at (rho0, T0) give the same as numbers
    rho0, T0 = 2.24e-4, 30.0
    num = an.field_roots(0.3, rho0, T0, L_T=1e-4, L_rho=5.0, c_v=an.CV_SEED, R=an.R_SEED)
    cal = an.field_roots(0.3, rho0, T0, L_T=lambda r, t: 1e-4, L_rho=lambda r, t: 5.0,
                         c_v=lambda r, t: an.CV_SEED, R=lambda r, t: an.R_SEED,
                         gamma=lambda r, t: an.GAMMA_SEED)
    np.testing.assert_allclose(cal, num, rtol=1e-12)


# --- 4. Seed gas and cooling box ------------------------------------------------------

def test_seed_facts():
    cs = an.seed_sound_speed(50.0)
    _check_quoted("c_s", cs, 0.426, 1e-3)
    zinf = an.seed_z_inf(2.24e-4, 50.0, 1.0, 1.0)
    _check_quoted("z_inf", zinf, 16.06, 1e-2)
    _check_quoted("slab edge / z_inf", 93.2 / zinf, 5.80, 1e-2)
    _check_quoted("u0", an.u_from_T(50.0), 0.428, 1e-3)
    _check_rel("T_from_u(u_from_T)", an.T_from_u(an.u_from_T(50.0)), 50.0, 1e-15)
    state = an.seed_slab_state(np.array([0.0]))
    _check_quoted("B0", state["B"][0], 9.0e-3, 1e-4)
    _check_quoted("Lambda(centre)", state["Lambda"][0], 4.63e-3, 1e-5)
    _check_quoted("gamma_eff", an.GAMMA_SEED, 1.424, 1e-3)
    _check_rel("Lambda(ref density)", an.seed_lambda(2.24e-4), 10**-4.48, 1e-14)
    _check_rel("beta(ref density)", an.seed_beta(2.24e-4), 3.07, 1e-14)
    _check_rel("net_cooling", an.net_cooling(2.24e-4, 50.0),
               state["Lambda"][0] - 1.1e-3, 1e-14)


def test_seed_slab_net_cooling_everywhere():
    z = np.linspace(-an.SEED_ZMAX, an.SEED_ZMAX, 4001)
    om = an.seed_slab_state(z)["Omega"]
    assert om.min() > 0, f"SPEC: initial slab net cooling everywhere; min Omega {om.min()}"


def test_cooling_box_pure_cooling_closed_form():
    # Gamma = 0: c_v dT/dt = -a T^beta, a = Lambda/10^beta
    # -> T = [T0^(1-beta) + (beta - 1) a t / c_v]^(1/(1-beta))
    rho, T0 = 2.24e-4, 50.0
    beta = an.seed_beta(rho)
    a = an.seed_lambda(rho) / 10.0**beta
    t = np.array([17.2, 0.0, 3.5, 10.5, 100.0])   # unsorted on purpose
    T = an.cooling_box_T(rho, T0, t, gamma_cr=0.0)
    ref = (T0**(1 - beta) + (beta - 1) * a * t / an.CV_SEED) ** (1 / (1 - beta))
    for ti, m, e in zip(t, T, ref):
        _check_rel(f"pure cooling T(t={ti})", m, e, COOLING_REL_TOL)


@pytest.mark.parametrize("rho", [2.24e-4, 1e-6])
def test_cooling_box_with_heating_vs_quadrature(rho):
    # t(T) = c_v int_T^T0 dT' / Omega(rho, T') (implicit exact solution)
    T0 = 50.0
    t = np.array([1.0, 5.0, 17.2])
    T = an.cooling_box_T(rho, T0, t)
    for ti, Ti in zip(t, T):
        tq, _ = quad(lambda x: an.CV_SEED / an.net_cooling(rho, x), Ti, T0,
                     epsabs=0, epsrel=1e-13, limit=200)
        _check_rel(f"rho={rho} t(T={Ti:.6f})", tq, ti, COOLING_REL_TOL)
    # long times: equilibrium Lambda (T/10)^beta = Gamma_CR
    T_eq = 10.0 * (an.GAMMA_CR / an.seed_lambda(rho)) ** (1 / an.seed_beta(rho))
    cool_time = an.CV_SEED * T_eq / an.GAMMA_CR / an.seed_beta(rho)
    T_late = an.cooling_box_T(rho, T0, [40 * cool_time])[0]
    _check_rel(f"rho={rho} equilibrium T", T_late, T_eq, COOLING_EQ_REL_TOL)


# --- 5. The seed slab and its criteria ------------------------------------------------

def _hand_derivatives(z):
    """Hand-derived (chain-rule) discriminants, independent of the complex step."""
    st = an.seed_slab_state(z)
    rho, T, f, zinf = st["rho"], st["T"], st["f"], st["z_inf"]
    x = np.log10(rho / 2.24e-4)
    beta = 3.07 - 0.11 * x - 0.13 * x**2
    lam = st["Lambda"]
    dlnlam_dx = np.log(10) * (-0.87 - 0.28 * x) + (-0.11 - 0.26 * x) * np.log(T / 10)
    dlam_drho = lam * dlnlam_dx / (rho * np.log(10))
    eps_p = 3.5e-17
    dlnri = (0.5 * rho**0.5 - 2 * eps_p * rho**-2) / (rho**0.5 + eps_p * rho**-2)
    gad = f**2 / (1.8e10 * st["rho_i"] * rho**2)
    dgad_drho = -gad * (dlnri + 2) / rho
    iso = dlam_drho - dgad_drho
    dom_dT = lam * beta / T
    isobaric = iso - dom_dT * T / rho
    s = z / zinf
    sech2 = 1 / np.cosh(s) ** 2
    th = np.tanh(s)
    drho = st["drho_dz"]
    # d(Gamma_AD)/dz|_rho-part excluded: f'/f = rho''/rho' = (sech^2 - 2 tanh^2)/(tanh zinf)
    profile = iso - 2 * gad * (sech2 - 2 * th**2) / (th * zinf * drho)
    return {"isothermal_local": iso, "field_isobaric": isobaric, "isochoric": -dom_dT,
            "profile": profile}


def test_seed_slab_state_hydrostatic_and_identities():
    z = np.linspace(0.5, an.SEED_ZMAX, 200)
    st = an.seed_slab_state(z)
    zinf = st["z_inf"]
    # d(p + B^2/2)/dz = (1 + alpha0) dp/dz = rho g, g = -4 pi G rho0 zinf tanh(z/zinf)
    g = -4 * np.pi * 2.24e-4 * zinf * np.tanh(z / zinf)
    np.testing.assert_allclose(2 * an.R_SEED * 50.0 * st["drho_dz"], st["rho"] * g,
                               rtol=HYDROSTATIC_REL_TOL)
    np.testing.assert_allclose(st["B"] ** 2 / 2, st["p"], rtol=1e-14)
    np.testing.assert_allclose(1.8e10 * st["rho_i"] * st["v_d"] ** 2, st["Gamma_AD"],
                               rtol=1e-12)
    np.testing.assert_allclose(st["Omega"], st["Lambda"] - 1.1e-3 - st["Gamma_AD"],
                               rtol=1e-13)
    assert np.all(st["v_d"] > 0) and np.all(st["f"] < 0), \
        "field pressure falls outward, ions drift outward for z > 0"


def test_seed_slab_criteria_vs_hand_derivatives():
    z = np.concatenate((np.linspace(0.01, an.SEED_ZMAX, 400), [1e-4]))
    cs_vals = an.seed_slab_criterion_values(z)
    hand = _hand_derivatives(z)
    for name in ("isothermal_local", "field_isobaric", "isochoric", "profile"):
        err = np.max(np.abs(cs_vals[name] - hand[name]) / np.abs(hand[name]))
        assert err <= DERIV_REL_TOL, f"{name}: complex step vs hand, max rel err {err:.3e}"


def test_seed_slab_profile_criterion_paper_claim():
    z = np.linspace(0.0, an.SEED_ZMAX, 9321)
    fl = an.seed_slab_criteria(z)
    prof = fl["profile"]
    assert prof[0] == -1, "profile criterion undefined at the slab centre"
    inner = (z > 0) & (z < 40.0)
    outer = z > 45.0
    assert np.all(prof[inner] == 0), "paper: inner part stable"
    frac = np.mean(prof[outer] == 1)
    assert frac > 0.75, f"paper: outer parts unstable; unstable fraction {frac:.3f}"
    changes = an.sign_change_positions(z, prof)
    refined = an.seed_slab_sign_changes("profile")
    assert len(changes) == len(refined) == 3, f"changes {changes}, refined {refined}"
    np.testing.assert_allclose(changes, refined, atol=z[1] - z[0])
    assert np.all(fl["isochoric"] == 0), "(dOmega/dT)_rho > 0: isochorically stable"
    # the flags are symmetric in z
    fl_neg = an.seed_slab_criteria(-z[1:])
    for name in fl:
        assert np.array_equal(fl_neg[name], fl[name][1:]), name


def test_sign_change_positions_skips_undefined():
    z = np.arange(8.0)
    flags = np.array([-1, 0, 0, -1, 1, 1, 0, 0])
    np.testing.assert_allclose(an.sign_change_positions(z, flags), [3.0, 5.5])
