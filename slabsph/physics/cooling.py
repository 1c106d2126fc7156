"""Net cooling of the energy equation (paper eqs. 20-21, 28-30).

``Omega = Lambda(rho) (T / T_ref)^beta(rho) - Gamma_CR - Gamma_AD`` per unit mass, with
``log10 Lambda = a0 + a1 x + a2 x^2``, ``beta = b0 + b1 x + b2 x^2`` and
``x = log10(rho / rho_ref)`` in code units (eqs. 29-30); ``Gamma_CR`` is constant per unit
mass and ``Gamma_AD = gamma_AD rho_i v_d^2`` (eq. 28) comes from the two-fluid coupling.
``du/dt = ... - Omega`` (eq. 20).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from .. import vecmath

_LN10 = np.log(10.0)
#: The source arrays :func:`cooling_kernel` is given without sources (never touched).
_NO_ARRAY = np.empty(0)


@dataclass(frozen=True)
class CoolingModel:
    a0: float
    a1: float
    a2: float
    b0: float
    b1: float
    b2: float
    rho_ref: float
    T_ref: float
    gamma_cr: float
    ad_heating: bool

    @classmethod
    def from_config(cls, ccfg, gamma_cr: float | None = None) -> "CoolingModel":
        a, b = ccfg.log_lambda, ccfg.beta
        return cls(a[0], a[1], a[2], b[0], b[1], b[2], ccfg.rho_ref, ccfg.T_ref,
                   ccfg.gamma_cr if gamma_cr is None else gamma_cr, ccfg.ad_heating)

    def cooling(self, rho, T):
        """``Lambda(rho) (T/T_ref)^beta(rho)`` per unit mass (eq. 21's first term)."""
        rho = np.ascontiguousarray(rho, dtype=np.float64)
        T = np.ascontiguousarray(np.broadcast_to(T, rho.shape), dtype=np.float64)
        out = np.empty_like(rho)
        self.cooling_into(rho, T, out, np.empty_like(rho))
        return out

    def cooling_into(self, rho, T, out, beta_out, t_scale=1.0, sources=None) -> None:
        """:meth:`cooling` into ``out``, and the exponent ``beta(rho)`` into ``beta_out``, at
        the temperatures ``t_scale * T`` (``T`` may be the internal energy ``u`` with the
        equation of state's kelvin per unit ``u``: no array of temperatures is made).

        ``sources = (heat_ad, heat_cr, dudt)``: in the same pass, the energy equation's
        source, ``du/dt += Gamma_CR - Lambda [+ Gamma_AD]`` (eq. 20 with eq. 21's
        ``-Omega``; ``Gamma_AD`` with ``ad_heating``), and ``heat_cr`` takes the constant
        ``Gamma_CR``."""
        with_sources = sources is not None
        heat_ad, heat_cr, dudt = sources if with_sources else (_NO_ARRAY,) * 3
        cooling_kernel(rho, T, self.a0, self.a1, self.a2, self.b0, self.b1, self.b2,
                       self.rho_ref, self.T_ref / t_scale, out, beta_out, with_sources,
                       self.gamma_cr, self.ad_heating, heat_ad, heat_cr, dudt)

    def net_cooling(self, rho, T, heat_ad):
        """``Omega(rho, T)`` including the ambipolar heating if it is switched on."""
        return self.cooling(rho, T) - self.gamma_cr - (heat_ad if self.ad_heating else 0.0)

    @property
    def coefficients(self) -> tuple:
        """``(a0, a1, a2, b0, b1, b2, rho_ref, T_ref)``, the arguments of
        :func:`cooling_law_at` after ``rho, T``."""
        return (self.a0, self.a1, self.a2, self.b0, self.b1, self.b2, self.rho_ref, self.T_ref)


@njit(cache=True, inline="always", fastmath=vecmath.CALLER_FASTMATH)
def cooling_law_at(rho, T, a0, a1, a2, b0, b1, b2, rho_ref, T_ref):
    """``(Lambda(rho) (T / T_ref)^beta(rho), beta(rho), x, ln(T / T_ref))`` at one ``rho, T``
    (eqs. 29-30), with ``x = log10(rho / rho_ref)``."""
    # as one exponential: ln Lambda + beta ln(T / T_ref), three transcendentals instead of
    # five, and those of vecmath, which vectorise (17 -> 5 ns per particle)
    x = vecmath.log10(rho / rho_ref)
    beta = b0 + b1 * x + b2 * x * x
    ln_t = vecmath.log(T / T_ref)
    ln_cooling = _LN10 * (a0 + a1 * x + a2 * x * x) + beta * ln_t
    return vecmath.exp(ln_cooling), beta, x, ln_t


@njit(cache=True, inline="always", fastmath=vecmath.CALLER_FASTMATH)
def _cooling_at(i, rho, T, a0, a1, a2, b0, b1, b2, rho_ref, T_ref, out, beta_out):
    """Particle ``i`` of :func:`cooling_kernel`; returns ``Lambda (T / T_ref)^beta``."""
    cool, beta, _, _ = cooling_law_at(rho[i], T[i], a0, a1, a2, b0, b1, b2, rho_ref, T_ref)
    beta_out[i] = beta
    out[i] = cool
    return cool


@njit(cache=True, parallel=True, fastmath=vecmath.CALLER_FASTMATH)
def cooling_kernel(rho, T, a0, a1, a2, b0, b1, b2, rho_ref, T_ref, out, beta_out, with_sources,
                   gamma_cr, ad_heating, heat_ad, heat_cr, dudt):
    """``Lambda(rho) (T / T_ref)^beta(rho)`` of every particle (eqs. 21, 29, 30), and ``beta``;
    ``with_sources``, also ``heat_cr = Gamma_CR`` and ``dudt += Gamma_CR - Lambda [+ heat_ad]``
    (eq. 20; see :meth:`CoolingModel.cooling_into`). One loop per case: a store under a
    condition in the loop would still enter LLVM's run-time overlap checks."""
    if with_sources:
        for i in prange(rho.shape[0]):
            cool = _cooling_at(i, rho, T, a0, a1, a2, b0, b1, b2, rho_ref, T_ref, out, beta_out)
            heat_cr[i] = gamma_cr
            du = dudt[i] + (gamma_cr - cool)
            if ad_heating:
                du += heat_ad[i]
            dudt[i] = du
    else:
        for i in prange(rho.shape[0]):
            _cooling_at(i, rho, T, a0, a1, a2, b0, b1, b2, rho_ref, T_ref, out, beta_out)
