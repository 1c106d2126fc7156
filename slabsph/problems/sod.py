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
