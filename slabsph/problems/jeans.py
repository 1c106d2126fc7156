"""Jeans test: a periodic uniform medium with the mean density subtracted (SPEC section 7).

A standing perturbation ``rho = rho0 (1 + A sin(k z))`` at rest, isothermal (or adiabatic),
optionally with a flux-frozen field ``B0``. Linear theory:
``omega^2 = k^2 (c_s^2 + v_A^2) - 4 pi G rho0``; the mode oscillates as ``cos(omega t)``
when ``omega^2 > 0`` and grows as ``cosh(sqrt(-omega^2) t)`` otherwise.
"""

from __future__ import annotations

import numpy as np

from .lattice import sine_perturbed_lattice


def setup(cfg, eos) -> dict:
    n = cfg.particles.n_neutral
    prm = cfg.problem
    z, dz, _, delta = sine_perturbed_lattice(cfg)
    rho = prm.rho0 * (1.0 + delta)
    if eos.isothermal:
        u = np.full(n, eos.cs2_iso / (eos.gamma - 1.0))
    else:
        u = np.full(n, prm.p0 / ((eos.gamma - 1.0) * prm.rho0)) * (rho / prm.rho0) ** (eos.gamma - 1.0)
    return {
        "z": z,
        "v": np.zeros(n),
        "m": np.full(n, prm.rho0 * dz),
        "u": u,
        "h": np.full(n, cfg.particles.eta * dz),
        "b_per_rho": np.full(n, prm.B0 / prm.rho0),
    }
