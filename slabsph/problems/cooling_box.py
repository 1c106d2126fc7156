"""Uniform gas at rest cooling and heating (SPEC section 7): ``du/dt = -Omega(rho0, T)``.

A periodic uniform lattice; with no gradients the gas stays at rest and each particle
follows the same ODE, integrated by the code's own scheme and time-step control.
"""

from __future__ import annotations

import numpy as np


def setup(cfg, eos) -> dict:
    n = cfg.particles.n_neutral
    prm = cfg.problem
    zmin, zmax = cfg.boundary.zmin, cfg.boundary.zmax
    dz = (zmax - zmin) / n
    return {
        "z": zmin + (np.arange(n) + 0.5) * dz,
        "v": np.zeros(n),
        "m": np.full(n, prm.rho0 * dz),
        "u": np.full(n, float(eos.internal_energy_from_T(prm.T0))),
        "h": np.full(n, cfg.particles.eta * dz),
    }
