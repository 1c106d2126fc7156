"""Ionisation equilibrium: the ion density from the neutral density (paper eqs. 2 and 4).

* ``seed``: ``rho_i = epsilon rho^(1/2) (1 + epsilon' rho^(-5/2))`` (eq. 4 in code units,
  ``epsilon = 1.8e-9``, ``epsilon' = 3.5e-17``; Fiedler & Mouschovias 1992);
* ``constant``: ``rho_i = C``;
* ``power``: ``rho_i = C rho^nu``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

_LAWS = {"seed": 0, "constant": 1, "power": 2}


@dataclass(frozen=True)
class IonisationLaw:
    code: int
    epsilon: float
    epsilon_prime: float
    C: float
    nu: float

    @classmethod
    def from_config(cls, icfg) -> "IonisationLaw":
        return cls(_LAWS[icfg.law], icfg.epsilon, icfg.epsilon_prime, icfg.C, icfg.nu)

    def __call__(self, rho):
        """Ion density at neutral density ``rho`` (array)."""
        rho = np.ascontiguousarray(rho, dtype=np.float64)
        out = np.empty_like(rho)
        self.density_into(rho, out)
        return out

    @property
    def params(self) -> tuple:
        """The law as the argument of :func:`ion_density_at` (for kernels that apply it in
        a pass of their own)."""
        return (self.code, self.epsilon, self.epsilon_prime, self.C, self.nu)

    def density_into(self, rho, out) -> None:
        """:meth:`__call__` into the preallocated ``out`` (contiguous float64 arrays)."""
        ion_density(rho, self.params, out)


@njit(cache=True, inline="always")
def ion_density_at(rho, law):
    """The equilibrium ion density at neutral density ``rho`` of the law ``law =
    (code, eps, eps', C, nu)`` (:attr:`IonisationLaw.params`): eq. (4) as
    ``eps sqrt(rho) (1 + eps' / (rho^2 sqrt(rho)))`` (one square root, no power), or a
    test law."""
    code, eps, eps_prime, C, nu = law
    if code == 0:
        sq = np.sqrt(rho)
        return eps * sq * (1.0 + eps_prime / (rho * rho * sq))
    if code == 1:
        return C
    return C * rho ** nu


@njit(cache=True, inline="always")
def ion_density_log_slope_at(rho, law):
    """``d ln rho_i / d rho`` of :func:`ion_density_at` at ``rho``: for eq. (4),
    ``(1/2 - 5/2 q / (1 + q)) / rho`` with ``q = eps' / (rho^2 sqrt(rho))``; 0 for the
    constant law, ``nu / rho`` for the power law."""
    code, _, eps_prime, _, nu = law
    if code == 0:
        q = eps_prime / (rho * rho * np.sqrt(rho))
        return (0.5 - 2.5 * q / (1.0 + q)) / rho
    if code == 1:
        return 0.0
    return nu / rho


@njit(cache=True, parallel=True)
def ion_density(rho, law, out):
    """Fill ``out`` with :func:`ion_density_at` of every ``rho``."""
    for i in prange(rho.shape[0]):
        out[i] = ion_density_at(rho[i], law)
