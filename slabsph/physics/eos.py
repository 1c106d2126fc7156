"""Equations of state (SPEC section 1).

* ``seed``: the paper's molecular gas, eq. (18) ``p = 8.3e-3 (1/mu) rho T`` and eq. (19)
  ``u = 8.3e-3 (5X/4 + 3Y/8) T``; this is an ideal gas with
  ``gamma = 1 + (1/mu) / (5X/4 + 3Y/8)`` (1.424 for X = 0.75, Y = 0.25).
* ``gamma``: ideal gas ``p = (gamma - 1) rho u``.
* ``isothermal``: ``p = c_s^2 rho``; the internal energy is carried but not evolved.

Temperatures of the ``gamma`` and ``isothermal`` models are reported for the seed gas's
mean molecular weight.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ..units import KB_OVER_MH


@dataclass(frozen=True)
class EquationOfState:
    """Resolved EOS parameters: plain numbers for the kernels."""

    model: str
    gamma: float          #: adiabatic index (seed: 1.424)
    isothermal: bool
    cs2_iso: float        #: isothermal sound speed squared (isothermal model)
    inv_mu: float         #: 1/mu = X/2 + Y/4
    kelvin_per_u: float   #: T / u

    @classmethod
    def from_config(cls, eos_cfg) -> "EquationOfState":
        X, Y = eos_cfg.X, eos_cfg.Y
        inv_mu = X / 2.0 + Y / 4.0
        if eos_cfg.model == "seed":
            cv_factor = 5.0 * X / 4.0 + 3.0 * Y / 8.0         # eq. (19)
            gamma = 1.0 + inv_mu / cv_factor
            return cls("seed", gamma, False, 0.0, inv_mu, 1.0 / (KB_OVER_MH * cv_factor))
        if eos_cfg.model == "gamma":
            g = eos_cfg.gamma
            return cls("gamma", g, False, 0.0, inv_mu, (g - 1.0) / (KB_OVER_MH * inv_mu))
        cs2 = eos_cfg.sound_speed**2
        # u = c_s^2 / (gamma - 1) is only carried for reporting; kelvin from p/rho = c_s^2
        g = eos_cfg.gamma
        return cls("isothermal", g, True, cs2, inv_mu, (g - 1.0) / (KB_OVER_MH * inv_mu))

    @property
    def kernel_constants(self) -> tuple[float, bool, float]:
        """``(gamma, isothermal, cs2_iso)``, the arguments of :func:`pressure_and_sound_speed_at`."""
        return self.gamma, self.isothermal, self.cs2_iso

    def temperature(self, u):
        """Temperature in K from the internal energy per unit mass (eq. 19 inverted)."""
        if self.isothermal:
            return np.full_like(np.asarray(u, dtype=float), self.cs2_iso / (KB_OVER_MH * self.inv_mu))
        return np.asarray(u) * self.kelvin_per_u

    def internal_energy(self, rho, p):
        """Internal energy per unit mass of gas at density ``rho`` and pressure ``p``."""
        if self.isothermal:
            return np.full_like(np.asarray(rho, dtype=float), self.cs2_iso / (self.gamma - 1.0))
        return np.asarray(p) / ((self.gamma - 1.0) * np.asarray(rho))

    def pressure_over_density(self, T):
        """``p / rho`` (the isothermal sound speed squared) at temperature ``T`` (K), eq. (18)."""
        if self.isothermal:
            return np.full_like(np.asarray(T, dtype=float), self.cs2_iso)
        return (self.gamma - 1.0) * np.asarray(T, dtype=float) / self.kelvin_per_u

    def internal_energy_from_T(self, T):
        """Internal energy per unit mass at temperature ``T`` (K)."""
        return np.asarray(T, dtype=float) / self.kelvin_per_u


@njit(cache=True, inline="always")
def pressure_and_sound_speed_at(rho, u, gamma, isothermal, cs2_iso):
    """``(p, c)`` of one particle (eqs. 18-19 or their simple forms): ``p = (gamma - 1) rho u``,
    ``c = sqrt(gamma p / rho) = sqrt(gamma (gamma - 1) u)``; ``p = c_s^2 rho`` isothermal."""
    if isothermal:
        return cs2_iso * rho, np.sqrt(cs2_iso)
    return (gamma - 1.0) * rho * u, np.sqrt(gamma * (gamma - 1.0) * u)
