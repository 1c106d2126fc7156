"""Ambipolar diffusion of a field perturbation through fixed neutrals (SPEC section 7).

Uniform neutrals held fixed, constant ion density, ``B = B0 + d sin(k z)`` carried by the
ions. Linear theory: the perturbation decays as ``exp(-eta k^2 t)`` with
``eta = B0^2 / (mu0 gamma_AD rho_i rho)``. The ions start on a lattice displaced by
``xi = (d / (B0 k)) cos(k z0)``, each carrying the flux ``B0 dz0``.
"""

from __future__ import annotations

import numpy as np

from .lattice import uniform_lattice


def setup(cfg, eos) -> dict:
    prm = cfg.problem
    n = cfg.particles.n_neutral
    z, dz, _ = uniform_lattice(cfg, n)
    u = np.full(n, eos.cs2_iso / (eos.gamma - 1.0) if eos.isothermal else 1.0)
    zi0, dzi, k = uniform_lattice(cfg, cfg.particles.n_ion)
    zi = zi0 + prm.amplitude / k * np.cos(k * zi0)      # B = B0 (1 + d sin kz) to first order
    return {
        "z": z, "v": np.zeros(n), "m": np.full(n, prm.rho0 * dz), "u": u,
        "h": np.full(n, cfg.particles.eta * dz),
        "ions": ion_lattice(cfg, zi, dzi, prm.B0, np.full(zi.size, prm.rho0)),
    }


def ion_lattice(cfg, zi, dzi, B0, rho_n):
    """Ions carrying the flux ``B0 dzi`` each, with masses from the ionisation law."""
    from ..physics.ionisation import IonisationLaw

    law = IonisationLaw.from_config(cfg.ionisation)
    return {"z": zi, "phi": np.full(zi.size, B0 * dzi), "m": law(rho_n) * dzi,
            "B": np.full(zi.size, B0), "h": np.full(zi.size, cfg.particles.eta * dzi)}
