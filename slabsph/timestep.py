"""Time-step criteria (SPEC section 5, paper eq. 33).

``paper``: ``dt = C min_i(h_i/|v_i|, h_i/v_A,i, sqrt(h_i/|a_i|))`` with the ion Alfven speed
when ions exist. ``physical``: ``dt = C min_i(h_i / (c_s + v_A,n + |v| + 1.2 (alpha c_s +
beta mu_max)), sqrt(h_i/|a_i|))``; the viscous part is Monaghan's (1989) limit that keeps
shocks stable. Pure functions of the particle arrays.
"""

from __future__ import annotations

import numpy as np

_TINY = 1e-300


def neutral_timestep(criteria: str, courant: float, h, v, c, acc, alpha, beta_over_alpha,
                     mu_max, v_alfven=None) -> float:
    """Smallest per-particle time step of the neutrals (infinite if nothing limits it)."""
    accel = np.min(np.sqrt(h / np.maximum(np.abs(acc), _TINY)))
    if criteria == "paper":
        advect = np.min(h / np.maximum(np.abs(v), _TINY))
        return courant * min(advect, accel)
    signal = c + np.abs(v) + 1.2 * (alpha * c + beta_over_alpha * alpha * mu_max)
    if v_alfven is not None:
        signal = signal + v_alfven
    cour = np.min(h / np.maximum(signal, _TINY))
    return courant * min(cour, accel)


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
