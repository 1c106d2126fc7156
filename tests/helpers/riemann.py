"""Exact Riemann solver for the 1D Euler equations of an ideal gas.

Reference implementation for the test suite, following E. F. Toro,
"Riemann Solvers and Numerical Methods for Fluid Dynamics", 3rd ed., ch. 4.
States are given as primitive variables (rho, v, p); ``gamma`` is the ratio
of specific heats.  Equation numbers below refer to that chapter.
"""

import numpy as np

#: Relative convergence tolerance on p* for the Newton-Raphson iteration
#: (change measure of Toro eq. 4.44).
PRESSURE_TOL = 1.0e-14
#: Maximum number of Newton-Raphson iterations.
MAX_ITER = 100


def _sound_speed(rho, p, gamma):
    """Ideal-gas sound speed a = sqrt(gamma p / rho) (Toro eq. 3.6)."""
    return np.sqrt(gamma * p / rho)


def _check_state(rho, p, side):
    if not (np.isfinite(rho) and np.isfinite(p)) or rho <= 0.0 or p <= 0.0:
        raise ValueError(f"{side} state must have rho > 0 and p > 0 "
                         f"(got rho={rho!r}, p={p!r})")


def _f_k(p, rho_k, p_k, a_k, gamma):
    """Toro eqs. 4.6/4.7 (and 4.37): f_K(p) and its derivative f_K'(p).

    Shock branch (p > p_K) uses A_K = 2/((gamma+1) rho_K),
    B_K = (gamma-1)/(gamma+1) p_K; rarefaction branch (p <= p_K) the
    isentropic relation.
    """
    if p > p_k:
        a_coef = 2.0 / ((gamma + 1.0) * rho_k)
        b_coef = (gamma - 1.0) / (gamma + 1.0) * p_k
        root = np.sqrt(a_coef / (p + b_coef))
        f = (p - p_k) * root
        df = root * (1.0 - 0.5 * (p - p_k) / (b_coef + p))
    else:
        ratio = p / p_k
        f = 2.0 * a_k / (gamma - 1.0) * (ratio ** ((gamma - 1.0) / (2.0 * gamma)) - 1.0)
        df = ratio ** (-(gamma + 1.0) / (2.0 * gamma)) / (rho_k * a_k)
    return f, df


def _initial_guess(rho_l, v_l, p_l, a_l, rho_r, v_r, p_r, a_r, gamma):
    """Adaptive starting value for p* (Toro sec. 4.3.2 and sec. 9.5.1).

    PVRS estimate (eq. 4.47) when the pressure ratio is small and it lies
    between p_L and p_R; two-rarefaction estimate (eq. 4.46) when it falls
    below both; two-shock estimate (eq. 4.48) otherwise.
    """
    p_min, p_max = min(p_l, p_r), max(p_l, p_r)
    p_pv = 0.5 * (p_l + p_r) - 0.125 * (v_r - v_l) * (rho_l + rho_r) * (a_l + a_r)
    p_pv = max(p_pv, PRESSURE_TOL * p_min)
    if p_max / p_min <= 2.0 and p_min <= p_pv <= p_max:
        return p_pv
    if p_pv < p_min:
        z = (gamma - 1.0) / (2.0 * gamma)
        num = a_l + a_r - 0.5 * (gamma - 1.0) * (v_r - v_l)
        den = a_l / p_l ** z + a_r / p_r ** z
        return (num / den) ** (1.0 / z)
    g_l = np.sqrt((2.0 / ((gamma + 1.0) * rho_l))
                  / (p_pv + (gamma - 1.0) / (gamma + 1.0) * p_l))
    g_r = np.sqrt((2.0 / ((gamma + 1.0) * rho_r))
                  / (p_pv + (gamma - 1.0) / (gamma + 1.0) * p_r))
    return (g_l * p_l + g_r * p_r - (v_r - v_l)) / (g_l + g_r)


def star_state(rho_l, v_l, p_l, rho_r, v_r, p_r, gamma):
    """Star-region pressure and velocity (p*, v*) (Toro sec. 4.2-4.3).

    Solves f(p) = f_L(p) + f_R(p) + (v_R - v_L) = 0 (eq. 4.5) by
    Newton-Raphson (eq. 4.43) until 2|p_k - p_{k-1}|/(p_k + p_{k-1}) <=
    1e-14 (eq. 4.44), then v* = (v_L + v_R)/2 + (f_R(p*) - f_L(p*))/2
    (eq. 4.9).  Raises ValueError if the data generate vacuum, i.e. the
    pressure positivity condition (eq. 4.40) is violated.
    """
    rho_l, v_l, p_l = float(rho_l), float(v_l), float(p_l)
    rho_r, v_r, p_r = float(rho_r), float(v_r), float(p_r)
    gamma = float(gamma)
    if not gamma > 1.0:
        raise ValueError(f"gamma must be > 1 (got {gamma!r})")
    _check_state(rho_l, p_l, "left")
    _check_state(rho_r, p_r, "right")
    a_l = _sound_speed(rho_l, p_l, gamma)
    a_r = _sound_speed(rho_r, p_r, gamma)
    dv = v_r - v_l
    dv_crit = 2.0 * (a_l + a_r) / (gamma - 1.0)
    if dv_crit <= dv:
        raise ValueError("vacuum is generated: pressure positivity condition "
                         f"(Toro eq. 4.40) violated, (dv)_crit={dv_crit!r} "
                         f"<= v_R - v_L={dv!r}")

    p = _initial_guess(rho_l, v_l, p_l, a_l, rho_r, v_r, p_r, a_r, gamma)
    p_floor = PRESSURE_TOL * min(p_l, p_r)
    for _ in range(MAX_ITER):
        f_l, df_l = _f_k(p, rho_l, p_l, a_l, gamma)
        f_r, df_r = _f_k(p, rho_r, p_r, a_r, gamma)
        p_new = p - (f_l + f_r + dv) / (df_l + df_r)
        if p_new < 0.0:
            p_new = p_floor
        change = 2.0 * abs(p_new - p) / (p_new + p)
        p = p_new
        if change <= PRESSURE_TOL:
            break
    else:
        raise RuntimeError(f"Newton-Raphson for p* did not converge "
                           f"(last relative change {change:.3e})")
    f_l, _ = _f_k(p, rho_l, p_l, a_l, gamma)
    f_r, _ = _f_k(p, rho_r, p_r, a_r, gamma)
    v_star = 0.5 * (v_l + v_r) + 0.5 * (f_r - f_l)
    return p, v_star


def _side(rho_k, v_k, p_k, p_star, v_star, gamma, sign):
    """Wave data on one side; sign = -1 for the left wave, +1 for the right.

    Returns (is_shock, rho_star_k, speeds), where speeds is (S_K,) for a
    shock (eqs. 4.52/4.59) or (S_HK, S_TK) for a rarefaction
    (eqs. 4.55/4.62), and rho_star_k is given by eqs. 4.50/4.57 (shock) or
    4.53/4.60 (rarefaction).
    """
    a_k = _sound_speed(rho_k, p_k, gamma)
    gm = (gamma - 1.0) / (gamma + 1.0)
    ratio = p_star / p_k
    if p_star > p_k:
        rho_s = rho_k * (ratio + gm) / (gm * ratio + 1.0)
        s = v_k + sign * a_k * np.sqrt((gamma + 1.0) / (2.0 * gamma) * ratio
                                       + (gamma - 1.0) / (2.0 * gamma))
        return True, rho_s, (s,)
    rho_s = rho_k * ratio ** (1.0 / gamma)
    a_s = a_k * ratio ** ((gamma - 1.0) / (2.0 * gamma))
    return False, rho_s, (v_k + sign * a_k, v_star + sign * a_s)


def sample(x_over_t, rho_l, v_l, p_l, rho_r, v_r, p_r, gamma):
    """Sample the self-similar solution at x/t (Toro sec. 4.5, fig. 4.14).

    Vectorised over ``x_over_t``; returns arrays (rho, v, p).  Covers left
    and right shocks (eqs. 4.50-4.52, 4.57-4.59) and rarefactions including
    points inside the fans, e.g. sonic points at x/t = 0 (eqs. 4.53-4.56,
    4.60-4.63).  The contact (eq. 4.9) is at x/t = v*.
    """
    xi = np.asarray(x_over_t, dtype=float)
    p_star, v_star = star_state(rho_l, v_l, p_l, rho_r, v_r, p_r, gamma)
    g = float(gamma)
    rho = np.empty_like(xi)
    v = np.empty_like(xi)
    p = np.empty_like(xi)

    for sign, (rho_k, v_k, p_k) in ((-1.0, (rho_l, v_l, p_l)),
                                    (+1.0, (rho_r, v_r, p_r))):
        rho_k, v_k, p_k = float(rho_k), float(v_k), float(p_k)
        side = (xi < v_star) if sign < 0 else (xi >= v_star)
        shock, rho_s, speeds = _side(rho_k, v_k, p_k, p_star, v_star, g, sign)
        # "outer" = undisturbed state K; "star" = between wave and contact.
        if shock:
            outer = side & (sign * (xi - speeds[0]) >= 0.0)
            star = side & ~outer
            fan = np.zeros_like(side)
        else:
            head, tail = speeds
            outer = side & (sign * (xi - head) >= 0.0)
            star = side & (sign * (xi - tail) <= 0.0) & ~outer
            fan = side & ~outer & ~star
        rho[outer], v[outer], p[outer] = rho_k, v_k, p_k
        rho[star], v[star], p[star] = rho_s, v_star, p_star
        if np.any(fan):
            a_k = _sound_speed(rho_k, p_k, g)
            # Toro eq. 4.56 (left, sign=-1) and eq. 4.63 (right, sign=+1).
            base = (2.0 / (g + 1.0)
                    - sign * (g - 1.0) / ((g + 1.0) * a_k) * (v_k - xi[fan]))
            rho[fan] = rho_k * base ** (2.0 / (g - 1.0))
            v[fan] = 2.0 / (g + 1.0) * (-sign * a_k + 0.5 * (g - 1.0) * v_k + xi[fan])
            p[fan] = p_k * base ** (2.0 * g / (g - 1.0))
    return rho, v, p


def exact_solution(z, t, left, right, gamma, z0=0.0):
    """Exact solution at positions ``z`` and time ``t > 0`` (Toro sec. 4.5).

    ``left``/``right`` are (rho, v, p) tuples with the discontinuity
    initially at ``z0``.  Returns a dict of arrays 'rho', 'v', 'p' and the
    specific internal energy 'u' = p / ((gamma - 1) rho) (Toro eq. 1.23).
    """
    if not t > 0.0:
        raise ValueError(f"t must be > 0 (got {t!r})")
    xi = (np.asarray(z, dtype=float) - z0) / t
    rho, v, p = sample(xi, *left, *right, gamma)
    return {"rho": rho, "v": v, "p": p, "u": p / ((gamma - 1.0) * rho)}


def wave_speeds(left, right, gamma):
    """Wave speeds of the exact solution (Toro eqs. 4.52, 4.55, 4.59, 4.62).

    Returns a dict with 'left_type'/'right_type' ('shock' or 'rarefaction'),
    'contact' (= v*), and for each side either '<side>_shock' or
    '<side>_head' and '<side>_tail'.  Also contains 'p_star', 'v_star',
    'rho_star_left' and 'rho_star_right' for convenience.
    """
    p_star, v_star = star_state(*left, *right, gamma)
    out = {"contact": v_star, "p_star": p_star, "v_star": v_star}
    for name, sign, state in (("left", -1.0, left), ("right", +1.0, right)):
        rho_k, v_k, p_k = (float(x) for x in state)
        shock, rho_s, speeds = _side(rho_k, v_k, p_k, p_star, v_star,
                                     float(gamma), sign)
        out[f"rho_star_{name}"] = rho_s
        if shock:
            out[f"{name}_type"] = "shock"
            out[f"{name}_shock"] = speeds[0]
        else:
            out[f"{name}_type"] = "rarefaction"
            out[f"{name}_head"], out[f"{name}_tail"] = speeds
    return out
