"""Sod's shock tube (SPEC section 7): two uniform states meeting at ``z_interface``.

Equal-mass particles on a lattice in each half, so the spacing ratio equals the
density ratio (8 for the standard states); ``u = p / ((gamma - 1) rho)``.
"""

from __future__ import annotations

import numpy as np


def setup(cfg, eos) -> dict:
    n = cfg.particles.n_neutral
    zmin, zmax = cfg.boundary.zmin, cfg.boundary.zmax
    zi = cfg.problem.z_interface
    (rho_l, v_l, p_l), (rho_r, v_r, p_r) = cfg.problem.left, cfg.problem.right
    mass_l, mass_r = rho_l * (zi - zmin), rho_r * (zmax - zi)
    m = (mass_l + mass_r) / n
    n_l = int(round(mass_l / m))
    n_r = n - n_l
    if n_l < 2 or n_r < 2:
        raise ValueError(f"[particles] n_neutral = {n} leaves fewer than 2 particles on a side")
    dz_l, dz_r = (zi - zmin) / n_l, (zmax - zi) / n_r
    z = np.concatenate([zmin + (np.arange(n_l) + 0.5) * dz_l, zi + (np.arange(n_r) + 0.5) * dz_r])
    left = z < zi
    rho = np.where(left, rho_l, rho_r)
    p = np.where(left, p_l, p_r)
    return {
        "z": z,
        "v": np.where(left, v_l, v_r),
        # equal masses up to the rounding of n_l: each side keeps its own exact mass
        "m": np.where(left, mass_l / n_l, mass_r / n_r),
        "u": eos.internal_energy(rho, p),
        "h": cfg.particles.eta * np.where(left, dz_l, dz_r),
    }


def exact_solution(z, t, left, right, gamma, z0=0.0):
    """Exact Riemann solution (Toro 2009, ch. 4) sampled at ``z`` and ``t > 0``.

    Used by ``slabsph plot --exact`` to overlay the reference. Returns ``rho, v, p``.
    The test suite checks it against its own independent solver.
    """
    rl, vl, pl = left
    rr, vr, pr = right
    cl, cr = np.sqrt(gamma * pl / rl), np.sqrt(gamma * pr / rr)
    g1 = (gamma - 1.0) / (2.0 * gamma)
    g2 = (gamma + 1.0) / (2.0 * gamma)

    def f_and_df(p, rk, pk, ck):  # Toro eqs. (4.6)-(4.7) and their derivatives
        if p > pk:
            ak, bk = 2.0 / ((gamma + 1.0) * rk), (gamma - 1.0) / (gamma + 1.0) * pk
            s = np.sqrt(ak / (p + bk))
            return (p - pk) * s, s * (1.0 - 0.5 * (p - pk) / (p + bk))
        ratio = p / pk
        return (2.0 * ck / (gamma - 1.0) * (ratio**g1 - 1.0),
                ratio ** (-g2) / (rk * ck))

    p = max(1e-10, 0.5 * (pl + pr))
    for _ in range(100):
        fl, dfl = f_and_df(p, rl, pl, cl)
        fr, dfr = f_and_df(p, rr, pr, cr)
        p_new = max(1e-12 * p, p - (fl + fr + vr - vl) / (dfl + dfr))
        if abs(p_new - p) < 1e-14 * p:
            p = p_new
            break
        p = p_new
    fl, _ = f_and_df(p, rl, pl, cl)
    fr, _ = f_and_df(p, rr, pr, cr)
    vs = 0.5 * (vl + vr) + 0.5 * (fr - fl)
    gm = (gamma - 1.0) / (gamma + 1.0)

    s = (np.asarray(z, dtype=float) - z0) / t
    rho, vel, pres = np.empty_like(s), np.empty_like(s), np.empty_like(s)

    def side(mask, rk, vk, pk, ck, sign):
        # sign = -1 for the left wave, +1 for the right wave (Toro section 4.5)
        if p > pk:  # shock
            sk = vk + sign * ck * np.sqrt(g2 * p / pk + g1)
            inside = mask & (sign * (s - sk) > 0.0)
            star = mask & ~inside
            rho[star] = rk * (p / pk + gm) / (gm * p / pk + 1.0)
        else:       # rarefaction
            head = vk + sign * ck
            cstar = ck * (p / pk) ** g1
            tail = vs + sign * cstar
            inside = mask & (sign * (s - head) > 0.0)
            fan = mask & ~inside & (sign * (s - tail) > 0.0)
            star = mask & ~inside & ~fan
            rho[star] = rk * (p / pk) ** (1.0 / gamma)
            c_fan = 2.0 / (gamma + 1.0) * (ck - sign * (gamma - 1.0) / 2.0 * (vk - s[fan]))
            vel[fan] = 2.0 / (gamma + 1.0) * (-sign * ck + (gamma - 1.0) / 2.0 * vk + s[fan])
            rho[fan] = rk * (c_fan / ck) ** (2.0 / (gamma - 1.0))
            pres[fan] = pk * (c_fan / ck) ** (1.0 / g1)
        rho[inside], vel[inside], pres[inside] = rk, vk, pk
        vel[star], pres[star] = vs, p

    side(s < vs, rl, vl, pl, cl, -1.0)
    side(s >= vs, rr, vr, pr, cr, +1.0)
    return rho, vel, pres
