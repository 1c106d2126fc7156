"""Linear sound wave in a periodic box (SPEC section 7).

A right-going wave ``rho = rho0 (1 + A sin(k z))``, ``v = c A sin(k z)`` with the
adiabatic (or isothermal) sound speed ``c``, set up by displacing a uniform lattice by
``xi(z0) = (A / k) cos(k z0)``; the internal energy follows the adiabat.
"""

from __future__ import annotations

import numpy as np

from .lattice import sine_perturbed_lattice


def setup(cfg, eos) -> dict:
    n = cfg.particles.n_neutral
    prm = cfg.problem
    z, dz, _, delta = sine_perturbed_lattice(cfg)
    c = sound_speed(cfg, eos)
    u0 = float(eos.internal_energy(np.array([prm.rho0]), np.array([prm.p0]))[0])
    u = u0 * (1.0 + delta) ** (eos.gamma - 1.0) if not eos.isothermal else np.full(n, u0)
    return {
        "z": z,
        "v": c * delta,
        "m": np.full(n, prm.rho0 * dz),
        "u": u,
        "h": np.full(n, cfg.particles.eta * dz),
    }


def sound_speed(cfg, eos) -> float:
    """Sound speed of the unperturbed medium."""
    if eos.isothermal:
        return float(np.sqrt(eos.cs2_iso))
    return float(np.sqrt(eos.gamma * cfg.problem.p0 / cfg.problem.rho0))
