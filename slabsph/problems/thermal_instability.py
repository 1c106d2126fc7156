"""Thermal instability of a uniform gas in thermal equilibrium (SPEC section 7; Field 1965).

Uniform ``rho0, T0`` with the cosmic-ray heating chosen so that ``Omega(rho0, T0) = 0``;
an isobaric perturbation ``drho/rho0 = A sin(k z)``, ``dT/T0 = -A sin(k z)``, at rest.
Linear theory: ``n^3 + (L_T/c_v) n^2 + k^2 c_ad^2 n + (R k^2/c_v)(T0 L_T - rho0 L_rho) = 0``.
"""

from __future__ import annotations

import numpy as np

from ..physics.cooling import CoolingModel
from .lattice import sine_perturbed_lattice


def equilibrium_heating(cfg, eos) -> float:
    """``Gamma_CR`` that balances the cooling at ``(rho0, T0)``."""
    model = CoolingModel.from_config(cfg.cooling)
    return float(model.cooling(np.array([cfg.problem.rho0]), np.array([cfg.problem.T0]))[0])


def setup(cfg, eos) -> dict:
    prm = cfg.problem
    n = cfg.particles.n_neutral
    z, dz, _, delta = sine_perturbed_lattice(cfg)
    T = prm.T0 / (1.0 + delta)          # isobaric: rho T = const
    return {
        "z": z,
        "v": np.zeros(n),
        "m": np.full(n, prm.rho0 * dz),
        "u": np.asarray(eos.internal_energy_from_T(T), dtype=float),
        "h": np.full(n, cfg.particles.eta * dz),
    }
