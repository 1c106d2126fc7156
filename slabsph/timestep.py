"""Time-step criteria (SPEC section 5, paper eq. 33).

``paper``: ``dt = C min_i(h_i/|v_i|, h_i/v_A,i, sqrt(h_i/|a_i|))`` with the ion Alfven speed
when ions exist. ``physical``: ``dt = C min_i(h_i / (c_s + v_A,n + |v| + 1.2 (alpha c_s +
beta mu_max)), sqrt(h_i/|a_i|))``; the viscous part is Monaghan's (1989) limit that keeps
shocks stable. Pure functions of the particle arrays.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

_TINY = 1e-300


#: Particles per parallel chunk of :func:`_neutral_limits`.
_CHUNK = 4096


@njit(cache=True, parallel=True)
def _neutral_limits(paper, h, v, c, acc, alpha, beta_over_alpha, mu_max, v_alfven, with_alfven):
    """``(min h / signal, min h / |a|)`` over the particles (chunked parallel minima).
    ``paper``: the signal is ``|v|``; else ``c + |v| + 1.2 (alpha c + beta mu_max) [+ v_A]``."""
    n = h.shape[0]
    n_chunks = (n + _CHUNK - 1) // _CHUNK
    cour = np.full(n_chunks, np.inf)
    accel = np.full(n_chunks, np.inf)
    for k in prange(n_chunks):
        best_c = np.inf
        best_a = np.inf
        for i in range(k * _CHUNK, min((k + 1) * _CHUNK, n)):
            if paper:
                signal = abs(v[i])
            else:
                signal = c[i] + abs(v[i]) + 1.2 * (alpha[i] * c[i] + beta_over_alpha * alpha[i] * mu_max[i])
                if with_alfven:
                    signal += v_alfven[i]
            best_c = min(best_c, h[i] / max(signal, _TINY))
            best_a = min(best_a, h[i] / max(abs(acc[i]), _TINY))
        cour[k] = best_c
        accel[k] = best_a
    return cour.min(), accel.min()


def neutral_timestep(criteria: str, courant: float, h, v, c, acc, alpha, beta_over_alpha,
                     mu_max, v_alfven=None) -> float:
    """Smallest per-particle time step of the neutrals (infinite if nothing limits it)."""
    with_alfven = v_alfven is not None
    cour, accel = _neutral_limits(criteria == "paper", h, v, c, acc, alpha, float(beta_over_alpha),
                                  mu_max, v_alfven if with_alfven else h, with_alfven)
    return courant * min(cour, float(np.sqrt(accel)))


def ion_timestep(criteria: str, courant: float, ions, gamma_ad: float,
                 diffusion_limit: bool = True) -> float:
    """Ion limits. ``paper``: eq. (33) with the ion Alfven speed ``B / sqrt(mu0 rho_i)`` and
    the smallest of the ion's smoothing lengths. ``physical``: the fast signal speed of
    the coupled fluid, ``h / (c_s + v_A,n + |v|)`` with ``v_A,n = B / sqrt(mu0 rho_n)``, and
    the ambipolar-diffusion limit ``h^2 / eta_AD``, ``eta_AD = B^2 / (mu0 gamma_AD rho_i rho_n)``
    (:func:`ad_diffusion_timestep`), left out with ``diffusion_limit = False`` (the drift is
    super-time-stepped, :mod:`slabsph.sts`).
    """
    h = np.minimum(ions.h, ions.h_x)
    if criteria == "paper":
        v_a = np.abs(ions.B) / np.sqrt(ions.rho_i)
        return courant * float(min(np.min(h / np.maximum(v_a, _TINY)),
                                   np.min(h / np.maximum(np.abs(ions.v), _TINY))))
    v_an = np.abs(ions.B) / np.sqrt(ions.rho_n)
    signal = np.min(h / np.maximum(ions.c + v_an + np.abs(ions.v), _TINY))
    if not diffusion_limit:
        return courant * float(signal)
    return courant * float(min(signal, _diffusion_time(ions, gamma_ad)))


def _diffusion_time(ions, gamma_ad: float) -> float:
    eta_ad = ions.B**2 / (gamma_ad * ions.rho_i * ions.rho_n)
    # the drift is a sum over ions: its stability is set by the ion smoothing length
    return np.min(ions.h * ions.h / np.maximum(eta_ad, _TINY))


def ad_diffusion_timestep(courant: float, ions, gamma_ad: float) -> float:
    """The explicit ambipolar-diffusion limit ``C min_a h_a^2 / eta_AD,a`` of the ``physical``
    criteria, whatever the criteria in use: the explicit step the super steps are measured in."""
    return courant * float(_diffusion_time(ions, gamma_ad))


def cooling_timestep(courant: float, u, net_cooling, relaxation_rate) -> float:
    """Cooling limit ``dt <= C u / max(|Omega|, |dOmega/du| u)``: the cooling time, and near
    thermal equilibrium (Omega -> 0) the relaxation time ``1/|dOmega/du| = u / |beta Lambda|``."""
    scale = np.maximum(np.abs(net_cooling), np.abs(relaxation_rate))
    return courant * float(np.min(u / np.maximum(scale, _TINY)))
