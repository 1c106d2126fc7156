"""Independent analytic / high-accuracy reference solutions for the slabsph tests.

Nothing here imports ``slabsph``: these are the yardsticks the code under test is
measured against.  Code units as in SPEC.md section 1 (``G = 1``, ``mu0 = 1``,
``[l] = 200 AU``, ``[t] = 1e3 yr``).  Equation numbers ``(NN)`` refer to the seed paper
(Nejad-Asghar & Molteni, thermal phases of a 1D molecular cloud) as corrected by SPEC.md.

Contents
--------
1. ``ad_wave_roots``, ``jeans_omega2``: linear magnetosonic wave with ion-neutral drag
   (SPEC section 7, ``ad_wave`` / ``jeans``).
2. ``cshock_downstream_D``, ``cshock_profile``, ``cshock_width_10_90``,
   ``cshock_dxi_dD``: steady perpendicular isothermal C-shock
   (Wardle 1991, MNRAS 250, 523; Mac Low et al. 1995, ApJ 442, 726).
3. ``field_roots``, ``field_growth_rate``: Field (1965, ApJ 142, 531) thermal
   instability dispersion relation.
4. Seed-gas microphysics (eqs. 18, 19, 21, 29, 30): ``seed_lambda``, ``seed_beta``,
   ``T_from_u``, ``u_from_T``, ``net_cooling``, ``cooling_box_T``.
5. The seed sech^2 slab (eq. 31) and its thermal-instability criteria (SPEC section 6):
   ``seed_slab_state``, ``seed_slab_criteria``, ``seed_slab_criterion_values``,
   ``sign_change_positions``, ``seed_slab_sign_changes``.

Derivatives of analytic functions are taken with the complex-step method,
``f'(x) = Im f(x + i h) / h`` (Squire & Trapp 1998, SIAM Review 40, 110), which is exact
to round-off for holomorphic functions; every function fed to it below is built from
``cosh``, ``tanh``, powers, ``exp`` and ``log10`` only (no ``abs``, no branches).
"""

import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq

# ---------------------------------------------------------------------------
# Constants of the seed problem (SPEC sections 1-2; paper section III.B)
# ---------------------------------------------------------------------------

#: k_B / m_H in code units [u]/K (paper's value, SPEC section 1).
KB_OVER_MH = 8.3e-3
#: Hydrogen (H2 + H) and helium mass fractions.
X_H = 0.75
Y_HE = 0.25
#: 1 / mu = X/2 + Y/4.
INV_MU = X_H / 2.0 + Y_HE / 4.0
#: Specific gas constant R = p / (rho T) = (k_B/m_H)/mu, eq. (18).
R_SEED = KB_OVER_MH * INV_MU
#: Specific heat c_v = du/dT = (k_B/m_H)(5X/4 + 3Y/8), eq. (19).
CV_SEED = KB_OVER_MH * (5.0 * X_H / 4.0 + 3.0 * Y_HE / 8.0)
#: Effective adiabatic index gamma = 1 + p/(rho u) = 1 + R/c_v (= 1.424).
GAMMA_SEED = 1.0 + R_SEED / CV_SEED
#: Reference density of the cooling fit, eqs. (29)-(30).
RHO_REF_COOL = 2.24e-4
#: Cosmic-ray heating per unit mass [u]/[t].
GAMMA_CR = 1.1e-3
#: Ion-neutral drag coefficient gamma_AD [l]^3 [m]^-1 [t]^-1.
GAMMA_AD_DRAG = 1.8e10
#: Ionisation law (4): rho_i = EPS rho^0.5 (1 + EPS_PRIME rho^-2.5).
EPS_ION = 1.8e-9
EPS_PRIME_ION = 3.5e-17
#: Seed slab (section III.B): central density, temperature, magnetic/gas pressure ratio,
#: half thickness.
SEED_RHO0 = 2.24e-4
SEED_T0 = 50.0
SEED_ALPHA0 = 1.0
SEED_ZMAX = 93.2

#: Newton polishing of polynomial roots: iterations and relative step tolerance.
_NEWTON_MAX_ITER = 50
_NEWTON_RTOL = 1e-15
#: Complex-step size, relative to the magnitude of the argument.
_CSTEP_REL = 1e-20


def _polish_roots(coeffs, roots):
    """Refine the roots of the polynomial ``coeffs`` (highest power first) by Newton."""
    p = np.poly1d(coeffs)
    dp = p.deriv()
    out = []
    for r in roots:
        r = complex(r)
        for _ in range(_NEWTON_MAX_ITER):
            d = dp(r)
            if d == 0:
                break
            step = p(r) / d
            r -= step
            if abs(step) <= _NEWTON_RTOL * max(abs(r), 1e-300):
                break
        out.append(r)
    return np.array(out, dtype=complex)


def _cubic_roots(coeffs):
    """All roots of a cubic: ``numpy.roots`` (companion matrix) then Newton polish."""
    coeffs = np.asarray(coeffs, dtype=complex)
    return _polish_roots(coeffs, np.roots(coeffs))


def _complex_step(fun, x, rel=_CSTEP_REL):
    """Derivative of a real-analytic ``fun`` at real ``x`` by the complex step."""
    x = np.asarray(x, dtype=float)
    h = rel * np.where(x == 0.0, 1.0, np.abs(x))
    return np.imag(fun(x + 1j * h)) / h


# ---------------------------------------------------------------------------
# 1. Magnetosonic wave with ion-neutral drag; Jeans
# ---------------------------------------------------------------------------

def jeans_omega2(k, cs, vA, rho0, G=1.0):
    """Magneto-Jeans dispersion relation ``omega^2 = k^2 (cs^2 + vA^2) - 4 pi G rho0``.

    SPEC section 7 (``jeans``): uniform periodic medium, perturbations
    ``exp(i(kz - omega t))``; ``omega^2 < 0`` is gravitational instability with growth
    rate ``sqrt(-omega^2)``.
    """
    k = np.asarray(k, dtype=float)
    return k**2 * (cs**2 + vA**2) - 4.0 * np.pi * G * rho0


def ad_wave_roots(k, rho0, cs, vA, eta, G=1.0):
    """The three roots omega of the damped fast-wave dispersion relation (SPEC section 7).

    ``omega^3 + i eta k^2 omega^2 - [k^2 (cs^2 + vA^2) - 4 pi G rho0] omega
    - i eta k^2 (k^2 cs^2 - 4 pi G rho0) = 0``, ``eta = vA^2 / (gamma_AD rho_i)``:
    isothermal neutrals, massless ions, field perpendicular to k (e.g. Mac Low et al.
    1995; Choi, Kim & Wiita 2009).  Convention: perturbations ``~ exp(i k z - i omega t)``,
    so ``Im(omega) < 0`` is damping.  Roots from ``numpy.roots`` polished by Newton
    iteration, sorted by real part (ties by imaginary part).  ``k`` may be an array: the
    result then has shape ``k.shape + (3,)``.
    """
    k_arr = np.asarray(k, dtype=float)
    out = np.empty(k_arr.shape + (3,), dtype=complex)
    for idx in np.ndindex(k_arr.shape):
        kk = float(k_arr[idx])
        coeffs = [1.0,
                  1j * eta * kk**2,
                  -(kk**2 * (cs**2 + vA**2) - 4.0 * np.pi * G * rho0),
                  -1j * eta * kk**2 * (kk**2 * cs**2 - 4.0 * np.pi * G * rho0)]
        r = _cubic_roots(coeffs)
        out[idx] = r[np.lexsort((r.imag, r.real))]
    return out[()] if k_arr.shape else out


# ---------------------------------------------------------------------------
# 2. Steady perpendicular isothermal C-shock
# ---------------------------------------------------------------------------

def _cshock_check(A, M):
    if not (A > 1.0 and M > 0.0):
        raise ValueError(f"C-shock needs A = v_s/v_A > 1 and M > 0 (got A={A}, M={M})")


def cshock_downstream_D(A, M):
    """Downstream compression D2 of the perpendicular isothermal C-shock.

    Downstream the fluids comove, so flux freezing gives ``b = D``; inserting that into
    the total-momentum jump ``b^2 = 1 + 2 A^2 (D-1)(1/D - 1/M^2)`` and dividing by
    ``D - 1`` gives ``D^2 + (1 + 2A^2/M^2) D - 2 A^2 = 0``; D2 is the positive root.
    (A = 5, M = 50 -> 6.5794, SPEC section 7.)
    """
    _cshock_check(A, M)
    c1 = 1.0 + 2.0 * A**2 / M**2
    disc = np.sqrt(c1**2 + 8.0 * A**2)
    # stable form of (-c1 + disc)/2
    return 4.0 * A**2 / (c1 + disc)


def cshock_b_of_D(D, A, M):
    """Field compression ``b(D) = sqrt(1 + 2 A^2 (D-1)(1/D - 1/M^2))`` (momentum jump)."""
    D = np.asarray(D, dtype=float)
    return np.sqrt(1.0 + 2.0 * A**2 * (D - 1.0) * (1.0 / D - 1.0 / M**2))


def _cshock_b_minus_D(D, b, A, M):
    """``b - D`` without cancellation near D = D2.

    ``b^2 - D^2 = -(D-1)(D-D2)(D-D2m)/D`` with D2, D2m the two roots of
    ``D^2 + (1 + 2A^2/M^2) D - 2A^2``; then ``b - D = (b^2 - D^2)/(b + D)``.
    """
    c1 = 1.0 + 2.0 * A**2 / M**2
    D2 = cshock_downstream_D(A, M)
    D2m = -c1 - D2
    return -(D - 1.0) * (D - D2) * (D - D2m) / (D * (b + D))


def cshock_dD_dxi(D, A, M, nu):
    """Right-hand side ``dD/dxi = D^nu (b - D) / (A b (1/D^2 - 1/M^2))`` (SPEC section 7).

    Shock frame, flow along +xi: neutral momentum
    ``rho v dv/dx = -c_s^2 drho/dx + gamma_AD rho_i rho (v_i - v)`` with ``v = v_s/D``,
    ion flux freezing ``v_i = v_s/b``, ``rho_i = rho_i0 D^nu``, ``x = L xi``,
    ``L = v_A/(gamma_AD rho_i0)``, ``v_A = B0/sqrt(rho0)``.
    """
    b = cshock_b_of_D(D, A, M)
    return D**nu * _cshock_b_minus_D(D, b, A, M) / (A * b * (1.0 / D**2 - 1.0 / M**2))


def cshock_dxi_dD(D, A, M, nu):
    """Inverse slope ``dxi/dD`` (for quadrature checks of the profile)."""
    return 1.0 / cshock_dD_dxi(D, A, M, nu)


def cshock_profile(A, M, nu, D_start=1.0 + 1e-6, D_end=None, n=20001, xi_ref="mid"):
    """Steady C-shock profile ``xi, D, b`` by integration of ``dD/dxi`` (solve_ivp).

    Wardle (1991); Mac Low et al. (1995).  The flow enters from ``xi = -inf`` at
    ``D = 1`` and compresses monotonically toward ``D2 = cshock_downstream_D(A, M)`` as
    ``xi`` increases (``b > D`` inside the shock: the ions are decelerated first).
    Both ends are fixed points of the ODE (``dD/dxi ~ (D-1)`` upstream,
    ``~ (D2-D)`` downstream), so the integration starts at ``D_start`` slightly above 1
    and stops (terminal event) at ``D_end`` (default ``D2 - 1e-6 (D2 - 1)``).

    Origin (``xi_ref``): ``"mid"`` (default) shifts ``xi`` so that the midpoint
    ``D = (1 + D2)/2`` lies at ``xi = 0`` (located by an event of the integrator, so it
    does not depend on the sampling); ``"start"`` keeps ``xi = 0`` at ``D_start``.
    Changing ``D_start`` only moves the upstream tail, not the shifted profile.

    Returns arrays ``xi, D, b`` of length ``n`` on a uniform ``xi`` grid (dense output of
    DOP853, ``rtol = 1e-10``).
    """
    _cshock_check(A, M)
    D2 = cshock_downstream_D(A, M)
    if D_end is None:
        D_end = D2 - 1e-6 * (D2 - 1.0)
    if not (1.0 < D_start < D_end < D2):
        raise ValueError(f"need 1 < D_start < D_end < D2 = {D2} "
                         f"(got D_start={D_start}, D_end={D_end})")
    D_mid = 0.5 * (1.0 + D2)

    def rhs(_xi, y):
        return [cshock_dD_dxi(y[0], A, M, nu)]

    def ev_end(_xi, y):
        return y[0] - D_end
    ev_end.terminal = True
    ev_end.direction = 1

    def ev_mid(_xi, y):
        return y[0] - D_mid
    ev_mid.direction = 1

    # Upper bound on the xi span: each e-fold of (D-1) or (D2-D) costs at most
    # 1/min(slope), so this is generous; the terminal event stops earlier.
    span = 1e3 * A * (1.0 + np.log(1.0 / (D_start - 1.0)) + np.log(1.0 / (D2 - D_end)))
    sol = solve_ivp(rhs, (0.0, span), [D_start], method="DOP853", rtol=1e-10,
                    atol=1e-12, dense_output=True, events=(ev_end, ev_mid))
    if sol.status != 1 or len(sol.t_events[0]) == 0:
        raise RuntimeError(f"C-shock integration did not reach D_end: {sol.message}")
    xi_end = sol.t_events[0][0]
    xi = np.linspace(0.0, xi_end, n)
    D = sol.sol(xi)[0]
    D[0], D[-1] = D_start, D_end
    if xi_ref == "mid":
        xi = xi - sol.t_events[1][0]
    elif xi_ref != "start":
        raise ValueError(f"xi_ref must be 'mid' or 'start' (got {xi_ref!r})")
    return xi, D, cshock_b_of_D(D, A, M)


def _xi_at_level(xi, D, level):
    """xi where the monotonic profile D(xi) crosses ``level`` (cubic spline of xi(D))."""
    D = np.asarray(D, dtype=float)
    xi = np.asarray(xi, dtype=float)
    keep = np.concatenate(([True], np.diff(D) > 0))
    if not np.all(np.diff(D[keep]) > 0):
        raise ValueError("D must increase monotonically with xi")
    if not (D[keep][0] <= level <= D[keep][-1]):
        raise ValueError(f"level {level} outside the profile range")
    return float(CubicSpline(D[keep], xi[keep])(level))


def cshock_width_10_90(xi, D, D2=None):
    """Width between the points where ``D - 1`` reaches 10% and 90% of ``D2 - 1``.

    ``D2`` defaults to ``D[-1]``; pass ``cshock_downstream_D(A, M)`` to use the exact
    downstream value (the default profile ends within 1e-6 (D2-1) of it).
    """
    D = np.asarray(D, dtype=float)
    if D2 is None:
        D2 = D[-1]
    lo = 1.0 + 0.1 * (D2 - 1.0)
    hi = 1.0 + 0.9 * (D2 - 1.0)
    return _xi_at_level(xi, D, hi) - _xi_at_level(xi, D, lo)


# ---------------------------------------------------------------------------
# 3. Field (1965) thermal instability
# ---------------------------------------------------------------------------

def _value(q, rho0, T0):
    """A number, or a callable ``q(rho0, T0)`` evaluated at the unperturbed state."""
    return float(q(rho0, T0)) if callable(q) else float(q)


def field_roots(k, rho0, T0, L_T, L_rho, c_v, R, gamma=None):
    """The three roots n of Field's (1965) cubic, no conduction.

    ``n^3 + (L_T/c_v) n^2 + k^2 c_ad^2 n + (R k^2/c_v)(T0 L_T - rho0 L_rho) = 0``.

    Sign convention: perturbations ``~ exp(n t + i k z)``, so ``Re(n) > 0`` grows.
    ``L = Omega(rho, T)`` is the net cooling (loss minus gain) per unit mass,
    ``L_T = (dL/dT)_rho``, ``L_rho = (dL/drho)_T``, ``c_v = du/dT``,
    ``R = p/(rho T)`` and ``c_ad^2 = gamma p/rho = gamma R T0``.  Derivation:
    linearise continuity ``n rho1 = -i k rho0 v1``, momentum ``rho0 n v1 = -i k p1``,
    energy ``c_v n T1 - (p0/rho0^2) n rho1 = -(L_T T1 + L_rho rho1)`` and
    ``p1 = R (T0 rho1 + rho0 T1)``.
    That derivation gives ``gamma = 1 + R/c_v`` (ideal gas with u = u(T)), which is the
    default when ``gamma`` is None.  Each of ``L_T, L_rho, c_v, R, gamma`` may be a number
    or a callable ``f(rho0, T0)``.  Roots sorted by decreasing real part.
    """
    LT = _value(L_T, rho0, T0)
    Lr = _value(L_rho, rho0, T0)
    cv = _value(c_v, rho0, T0)
    RR = _value(R, rho0, T0)
    gam = 1.0 + RR / cv if gamma is None else _value(gamma, rho0, T0)
    cad2 = gam * RR * T0
    k = float(k)
    coeffs = [1.0, LT / cv, k**2 * cad2, RR * k**2 / cv * (T0 * LT - rho0 * Lr)]
    r = _cubic_roots(coeffs)
    return r[np.argsort(-r.real)]


def field_growth_rate(k, rho0, T0, L_T, L_rho, c_v, R, gamma=None, return_roots=False,
                      imag_tol=1e-9):
    """Growth rate of Field's thermal instability: the largest real positive root n.

    Returns ``nan`` when no root is real and positive (a root is "real" when
    ``|Im n| <= imag_tol * max|n|``).  Growth ``~ exp(n t)``.  With ``return_roots`` the
    result is ``(n, roots)`` (roots from :func:`field_roots`).  Limits (checked in the
    tests): ``k -> inf``: ``n -> -(L_T - rho0 L_rho / T0)/c_p`` with ``c_p = gamma c_v``
    (isobaric); ``k -> 0``: one root ``-> -L_T / c_v`` (isochoric).
    """
    roots = field_roots(k, rho0, T0, L_T, L_rho, c_v, R, gamma)
    scale = max(np.max(np.abs(roots)), 1e-300)
    real = roots[np.abs(roots.imag) <= imag_tol * scale].real
    pos = real[real > 0.0]
    n = float(pos.max()) if pos.size else float("nan")
    return (n, roots) if return_roots else n


# ---------------------------------------------------------------------------
# 4. Seed-gas microphysics
# ---------------------------------------------------------------------------

def _xlog(rho):
    """x = log10(rho / 2.24e-4) (holomorphic, for the complex step too)."""
    return np.log10(rho / RHO_REF_COOL)


def seed_lambda(rho):
    """Cooling normalisation, eq. (29): ``log10 Lambda = -4.48 - 0.87 x - 0.14 x^2``.

    ``x = log10(rho / 2.24e-4)``, rho in code units; Lambda in [u]/[t] (per unit mass).
    """
    x = _xlog(rho)
    return 10.0 ** (-4.48 - 0.87 * x - 0.14 * x**2)


def seed_beta(rho):
    """Cooling temperature exponent, eq. (30): ``beta = 3.07 - 0.11 x - 0.13 x^2``."""
    x = _xlog(rho)
    return 3.07 - 0.11 * x - 0.13 * x**2


def u_from_T(T):
    """Eq. (19): ``u = 8.3e-3 (5X/4 + 3Y/8) T`` [u], X = 0.75, Y = 0.25."""
    return CV_SEED * T


def T_from_u(u):
    """Inverse of eq. (19): ``T = u / (8.3e-3 (5X/4 + 3Y/8))`` [K]."""
    return u / CV_SEED


def seed_pressure(rho, T):
    """Eq. (18): ``p = 8.3e-3 (1/mu) rho T``, ``1/mu = X/2 + Y/4``."""
    return R_SEED * rho * T


def seed_cooling(rho, T):
    """Cooling per unit mass ``Lambda(rho) (T/10 K)^beta(rho)``, eqs. (21), (29), (30)."""
    return seed_lambda(rho) * (T / 10.0) ** seed_beta(rho)


def net_cooling(rho, T, gamma_cr=GAMMA_CR, gamma_ad=0.0):
    """Net cooling per unit mass, eq. (21).

    ``Omega = Lambda(rho) (T/10)^beta(rho) - Gamma_CR - Gamma_AD`` (positive: net cooling).
    """
    return seed_cooling(rho, T) - gamma_cr - gamma_ad


def cooling_box_T(rho, T0, times, gamma_cr=GAMMA_CR, gamma_ad=0.0):
    """Temperature of a uniform gas at rest under ``du/dt = -Omega(rho, T)``, eq. (20).

    ``u = c_v T`` (eq. 19) so ``dT/dt = -Omega/c_v``.  DOP853 with ``rtol = 1e-12`` and
    ``atol = 1e-14 T0``.  ``times`` (>= 0, any order) are where T is returned.
    """
    times = np.atleast_1d(np.asarray(times, dtype=float))
    if np.any(times < 0):
        raise ValueError("times must be >= 0")
    order = np.argsort(times)
    ts = times[order]

    def rhs(_t, y):
        return [-net_cooling(rho, y[0], gamma_cr, gamma_ad) / CV_SEED]

    t_end = ts[-1]
    out = np.empty_like(ts)
    if t_end == 0.0:
        out[:] = T0
    else:
        sol = solve_ivp(rhs, (0.0, t_end), [float(T0)], method="DOP853", rtol=1e-12,
                        atol=1e-14 * T0, t_eval=ts)
        if not sol.success:
            raise RuntimeError(f"cooling_box integration failed: {sol.message}")
        out[:] = sol.y[0]
    res = np.empty_like(out)
    res[order] = out
    return res


# ---------------------------------------------------------------------------
# 5. The seed sech^2 slab and its thermal-instability criteria
# ---------------------------------------------------------------------------

def ion_density(rho, eps=EPS_ION, eps_prime=EPS_PRIME_ION):
    """Ionisation law (2)/(4): ``rho_i = eps rho^0.5 (1 + eps' rho^-2.5)``."""
    return eps * rho**0.5 * (1.0 + eps_prime * rho**-2.5)


def seed_sound_speed(T0=SEED_T0):
    """Isothermal sound speed ``c_s = sqrt(p/rho) = sqrt(8.3e-3 T0/mu)`` (0.426 at 50 K)."""
    return np.sqrt(R_SEED * T0)


def seed_z_inf(rho0=SEED_RHO0, T0=SEED_T0, alpha0=SEED_ALPHA0, G=1.0):
    """Scale height of eq. (31): ``z_inf = c_s sqrt((1 + alpha0)/(2 pi G rho0))``."""
    return seed_sound_speed(T0) * np.sqrt((1.0 + alpha0) / (2.0 * np.pi * G * rho0))


def _slab_rho(z, rho0, zinf):
    return rho0 / np.cosh(z / zinf) ** 2


def _slab_drho_dz(z, rho0, zinf):
    s = z / zinf
    return -2.0 * rho0 * np.tanh(s) / (np.cosh(s) ** 2 * zinf)


def _gamma_ad_heating(rho, f, gamma_ad, eps, eps_prime):
    """Eq. (28) with the corrected drift (25): ``Gamma_AD = f^2/(gamma_AD rho_i rho^2)``."""
    return f**2 / (gamma_ad * ion_density(rho, eps, eps_prime) * rho**2)


def _omega_rho_T_f(rho, T, f, gamma_cr, gamma_ad, eps, eps_prime):
    """Net cooling per unit mass ``Omega(rho, T; f)`` with Gamma_AD at fixed f."""
    return (seed_cooling(rho, T) - gamma_cr
            - _gamma_ad_heating(rho, f, gamma_ad, eps, eps_prime))


def seed_slab_state(z, rho0=SEED_RHO0, T0=SEED_T0, alpha0=SEED_ALPHA0, G=1.0,
                    gamma_ad=GAMMA_AD_DRAG, gamma_cr=GAMMA_CR, eps=EPS_ION,
                    eps_prime=EPS_PRIME_ION):
    """Analytic initial state of the seed slab (section III.B, eq. 31; SPEC section 6).

    ``rho = rho0 / cosh^2(z/z_inf)``, uniform ``T0``, ``p = R rho T0`` (eq. 18),
    ``B^2/2 = alpha0 p`` (mu0 = 1), ``f = d(B^2/2)/dz = alpha0 R T0 drho/dz``,
    ``rho_i`` from (4), ``v_d = -f/(gamma_AD rho rho_i)`` (25, corrected),
    ``Gamma_AD = gamma_AD rho_i v_d^2 = f^2/(gamma_AD rho_i rho^2)`` (28),
    ``Gamma = Gamma_CR + Gamma_AD``, ``Lambda = Lambda(rho) (T/10)^beta`` (the cooling,
    per unit mass) and ``Omega = Lambda - Gamma`` (21).

    Returns a dict of arrays (plus the scalars ``z_inf``, ``c_s``, ``T0``).
    """
    z = np.asarray(z, dtype=float)
    zinf = seed_z_inf(rho0, T0, alpha0, G)
    rho = _slab_rho(z, rho0, zinf)
    drho = _slab_drho_dz(z, rho0, zinf)
    p = seed_pressure(rho, T0)
    B = np.sqrt(2.0 * alpha0 * p)
    f = alpha0 * R_SEED * T0 * drho
    rho_i = ion_density(rho, eps, eps_prime)
    v_d = -f / (gamma_ad * rho * rho_i)
    g_ad = _gamma_ad_heating(rho, f, gamma_ad, eps, eps_prime)
    lam = seed_cooling(rho, T0)
    gam = gamma_cr + g_ad
    return {
        "z": z, "rho": rho, "drho_dz": drho, "T": np.full_like(z, T0), "p": p, "B": B,
        "f": f, "rho_i": rho_i, "v_d": v_d, "Lambda": lam, "Gamma_AD": g_ad,
        "Gamma_CR": np.full_like(z, gamma_cr), "Gamma": gam, "Omega": lam - gam,
        "u": u_from_T(np.full_like(z, T0)),
        "z_inf": zinf, "c_s": seed_sound_speed(T0), "T0": T0,
    }


def seed_slab_criterion_values(z, rho0=SEED_RHO0, T0=SEED_T0, alpha0=SEED_ALPHA0, G=1.0,
                               gamma_ad=GAMMA_AD_DRAG, gamma_cr=GAMMA_CR, eps=EPS_ION,
                               eps_prime=EPS_PRIME_ION):
    """Continuous discriminants of the SPEC section 6 criteria; positive means unstable.

    All derivatives are analytic (complex step on closed-form functions):

    - ``'profile'``: ``(d(Lambda - Gamma)/dz) / (drho/dz)`` along the slab (T uniform,
      f = f(z)); ``nan`` where drho/dz = 0 (z = 0; its analytic limit exists, but the
      criterion reads a sign of two vanishing slopes, see :func:`seed_slab_criteria`).
    - ``'isothermal_local'``: ``(dOmega/drho)_{T, f}``.
    - ``'field_isobaric'``: ``(dOmega/drho)_{p, f}``, i.e. along ``T = p/(R rho)``
      (Omega per unit mass; Field's ``(dOmega/dT)_p < 0`` times ``-T/rho``).
    - ``'isochoric'``: ``-(dOmega/dT)_{rho, f}``.

    Also returns ``'drho_dz'`` for the undefined-mask of the profile criterion.
    """
    z = np.asarray(z, dtype=float)
    zinf = seed_z_inf(rho0, T0, alpha0, G)
    args = (gamma_cr, gamma_ad, eps, eps_prime)
    rho = _slab_rho(z, rho0, zinf)
    drho = _slab_drho_dz(z, rho0, zinf)
    f = alpha0 * R_SEED * T0 * drho

    def lam_minus_gam_of_z(zz):
        rr = _slab_rho(zz, rho0, zinf)
        ff = alpha0 * R_SEED * T0 * _slab_drho_dz(zz, rho0, zinf)
        return _omega_rho_T_f(rr, T0, ff, *args)

    d_lg_dz = _complex_step(lam_minus_gam_of_z, z)
    with np.errstate(divide="ignore", invalid="ignore"):
        profile = np.where(drho != 0.0, d_lg_dz / np.where(drho != 0.0, drho, 1.0), np.nan)

    iso = _complex_step(lambda r: _omega_rho_T_f(r, T0, f, *args), rho)
    pT = rho * T0  # p / R, held fixed
    isobaric = _complex_step(lambda r: _omega_rho_T_f(r, pT / r, f, *args), rho)
    isochoric = -_complex_step(lambda t: _omega_rho_T_f(rho, t, f, *args),
                               np.full_like(z, T0))
    return {"profile": profile, "isothermal_local": iso, "field_isobaric": isobaric,
            "isochoric": isochoric, "drho_dz": drho}


def seed_slab_criteria(z, drho_dz_tol=1e-6, **kwargs):
    """Thermal-instability flags of SPEC section 6 for the analytic seed slab.

    Returns a dict of int8 arrays: 1 unstable, 0 stable, -1 undefined, for
    ``'profile'``, ``'isothermal_local'``, ``'field_isobaric'`` and ``'isochoric'``
    (discriminants from :func:`seed_slab_criterion_values`, unstable where > 0).

    Undefined: ``'profile'`` where ``|drho/dz| < drho_dz_tol * max|drho/dz|`` over the
    slab (``max|drho/dz| = (4/(3 sqrt 3)) rho0 / z_inf``); with the default 1e-6 that is
    ``|z| < 3.8e-7 z_inf`` (about 6e-6 [l]), i.e. only the centre, where a particle code
    cannot give the two vanishing slopes a sign (the analytic ratio has a finite limit
    there, stable for the seed slab).  Any criterion is undefined where its value is not
    finite.
    Keyword arguments go to :func:`seed_slab_state` / :func:`seed_slab_criterion_values`.
    """
    vals = seed_slab_criterion_values(z, **kwargs)
    rho0 = kwargs.get("rho0", SEED_RHO0)
    zinf = seed_z_inf(rho0, kwargs.get("T0", SEED_T0), kwargs.get("alpha0", SEED_ALPHA0),
                      kwargs.get("G", 1.0))
    drho_max = 4.0 / (3.0 * np.sqrt(3.0)) * rho0 / zinf
    out = {}
    for name in ("profile", "isothermal_local", "field_isobaric", "isochoric"):
        v = vals[name]
        flags = np.where(v > 0.0, 1, 0).astype(np.int8)
        undefined = ~np.isfinite(v)
        if name == "profile":
            undefined |= np.abs(vals["drho_dz"]) < drho_dz_tol * drho_max
        flags[undefined] = -1
        out[name] = flags
    return out


def sign_change_positions(z, flags):
    """Positions where a flag array switches between 0 and 1.

    Undefined samples (-1) are skipped: consecutive *defined* samples with different
    flags give one change, placed at the midpoint of their z values.  ``z`` must be
    sorted.  Returns a float array (possibly empty).
    """
    z = np.asarray(z, dtype=float)
    flags = np.asarray(flags)
    ok = flags >= 0
    zz, ff = z[ok], flags[ok]
    idx = np.nonzero(np.diff(ff) != 0)[0]
    return 0.5 * (zz[idx] + zz[idx + 1])


def seed_slab_sign_changes(criterion, zmax=SEED_ZMAX, n=4001, **kwargs):
    """Sign-change positions ``z`` in ``[0, zmax]`` of one criterion, refined by brentq.

    The continuous discriminant of :func:`seed_slab_criterion_values` is bracketed on an
    ``n``-point grid and each root refined to ``xtol = 1e-10``.  The slab is symmetric:
    the changes at negative z are the negatives of these.
    """
    def val(zz):
        return float(seed_slab_criterion_values(np.array([zz]), **kwargs)[criterion][0])

    zs = np.linspace(0.0, zmax, n)[1:]  # z = 0 is undefined for 'profile'
    v = seed_slab_criterion_values(zs, **kwargs)[criterion]
    roots = []
    for i in np.nonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0)[0]:
        roots.append(brentq(val, zs[i], zs[i + 1], xtol=1e-10, rtol=1e-14))
    return np.array(roots)


def m4_dwdr(r, h):
    """dW/dr of the 1D M4 cubic spline, ``W = (2 / (3 h)) w(r / h)``, written out from its
    polynomials (independent of the package's kernel code), for the all-pairs references."""
    q = r / h
    if q < 1.0:
        return 2.0 / 3.0 / h**2 * (-3.0 * q + 2.25 * q * q)
    if q < 2.0:
        return 2.0 / 3.0 / h**2 * (-0.75 * (2.0 - q) ** 2)
    return 0.0


def m4_w(r, h):
    """W of the 1D M4 cubic spline for an array of ``r >= 0``, written out from its
    polynomials (independent of the package's kernel code)."""
    q = np.asarray(r, dtype=float) / h
    w = np.where(q < 1.0, 1.0 - 1.5 * q**2 + 0.75 * q**3,
                 np.where(q < 2.0, 0.25 * (2.0 - q) ** 3, 0.0))
    return 2.0 / 3.0 / h * w


def slab_field_by_cumsum(z, m, periodic, length, G=1.0):
    """Eq. (17) at sorted ``z`` from NumPy's serial cumulative mass, ``g = -2 pi G (2 M_below
    + m - M)``; ``periodic``: plus the Jeans swindle's ``4 pi G M z / L``, less its mass-weighted
    mean (no net force)."""
    below = np.cumsum(m) - m
    ref = -2.0 * np.pi * G * (2.0 * below + m - m.sum())
    if periodic:
        ref += 4.0 * np.pi * G * m.sum() / length * z
        ref -= np.sum(m * ref) / m.sum()
    return ref
