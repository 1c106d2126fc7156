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


@njit(cache=True, inline="always")
def _smallest(per_chunk, n_chunks):
    """The smallest of the first ``n_chunks`` values (infinite if none): a serial loop, as
    in a ``parallel=True`` function ``np.full`` and ``.min()`` would each launch a parallel
    region of their own (microseconds per call)."""
    best = np.inf
    for k in range(n_chunks):
        best = min(best, per_chunk[k])
    return best


@njit(cache=True, parallel=True)
def _neutral_limits(paper, h, v, c, acc, alpha, beta_over_alpha, mu_max, v_alfven, with_alfven):
    """``(min h / signal, min h / |a|)`` over the particles (chunked parallel minima).
    ``paper``: the signal is ``|v|``; else ``c + |v| + 1.2 (alpha c + beta mu_max) [+ v_A]``."""
    n = h.shape[0]
    n_chunks = (n + _CHUNK - 1) // _CHUNK
    cour = np.empty(max(n_chunks, 1))       # (np.full and .min() would be parallel regions
    accel = np.empty(max(n_chunks, 1))      # of their own: explicit loops, see _smallest)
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
    return _smallest(cour, n_chunks), _smallest(accel, n_chunks)


def neutral_timestep(criteria: str, courant: float, h, v, c, acc, alpha, beta_over_alpha,
                     mu_max, v_alfven=None) -> float:
    """Smallest per-particle time step of the neutrals (infinite if nothing limits it)."""
    with_alfven = v_alfven is not None
    cour, accel = _neutral_limits(criteria == "paper", h, v, c, acc, alpha, float(beta_over_alpha),
                                  mu_max, v_alfven if with_alfven else h, with_alfven)
    return courant * min(cour, float(np.sqrt(accel)))


@njit(cache=True, parallel=True)
def _ion_limits(paper, h, h_x, B, rho_i, rho_n, c, v, gamma_ad):
    """``(min h / signal, min h^2 / eta_AD)`` over the ions (chunked parallel minima), with
    ``h = min(h, h_x)`` in the first; see :func:`ion_timestep`."""
    n = h.shape[0]
    n_chunks = (n + _CHUNK - 1) // _CHUNK
    signal = np.empty(max(n_chunks, 1))
    diffusion = np.empty(max(n_chunks, 1))
    for k in prange(n_chunks):
        best_s = np.inf
        best_d = np.inf
        for a in range(k * _CHUNK, min((k + 1) * _CHUNK, n)):
            hh = min(h[a], h_x[a])
            if paper:
                v_a = abs(B[a]) / np.sqrt(rho_i[a])
                best_s = min(best_s, hh / max(v_a, _TINY), hh / max(abs(v[a]), _TINY))
            else:
                v_an = abs(B[a]) / np.sqrt(rho_n[a])
                best_s = min(best_s, hh / max(c[a] + v_an + abs(v[a]), _TINY))
            eta_ad = B[a] * B[a] / (gamma_ad * rho_i[a] * rho_n[a])
            # the drift is a sum over ions: its stability is set by the ion smoothing length
            best_d = min(best_d, h[a] * h[a] / max(eta_ad, _TINY))
        signal[k] = best_s
        diffusion[k] = best_d
    return _smallest(signal, n_chunks), _smallest(diffusion, n_chunks)


def ion_timestep(criteria: str, courant: float, ions, gamma_ad: float,
                 diffusion_limit: bool = True) -> float:
    """Ion limits. ``paper``: eq. (33) with the ion Alfven speed ``B / sqrt(mu0 rho_i)`` and
    the smallest of the ion's smoothing lengths. ``physical``: the fast signal speed of
    the coupled fluid, ``h / (c_s + v_A,n + |v|)`` with ``v_A,n = B / sqrt(mu0 rho_n)``, and
    the ambipolar-diffusion limit ``h^2 / eta_AD``, ``eta_AD = B^2 / (mu0 gamma_AD rho_i rho_n)``
    (:func:`ad_diffusion_timestep`), left out with ``diffusion_limit = False`` (the drift is
    super-time-stepped, :mod:`slabsph.sts`).
    """
    signal, diffusion = _ion_limits(criteria == "paper", ions.h, ions.h_x, ions.B, ions.rho_i,
                                    ions.rho_n, ions.c, ions.v, float(gamma_ad))
    if criteria == "paper" or not diffusion_limit:
        return courant * float(signal)
    return courant * float(min(signal, diffusion))


def ad_diffusion_timestep(courant: float, ions, gamma_ad: float) -> float:
    """The explicit ambipolar-diffusion limit ``C min_a h_a^2 / eta_AD,a`` of the ``physical``
    criteria, whatever the criteria in use: the explicit step the super steps are measured in."""
    _, diffusion = _ion_limits(False, ions.h, ions.h_x, ions.B, ions.rho_i, ions.rho_n, ions.c,
                               ions.v, float(gamma_ad))
    return courant * float(diffusion)


@njit(cache=True, parallel=True)
def _cooling_limit(u, cool, heat_cr, heat_ad, ad_heating, beta):
    """``min u / max(|Omega|, |beta Lambda|)`` (chunked parallel minimum); see
    :func:`cooling_timestep`."""
    n = u.shape[0]
    n_chunks = (n + _CHUNK - 1) // _CHUNK
    best = np.empty(max(n_chunks, 1))
    for k in prange(n_chunks):
        b = np.inf
        for i in range(k * _CHUNK, min((k + 1) * _CHUNK, n)):
            net = cool[i] - heat_cr[i]
            if ad_heating:
                net -= heat_ad[i]
            scale = max(abs(net), abs(beta[i] * cool[i]))
            b = min(b, u[i] / max(scale, _TINY))
        best[k] = b
    return _smallest(best, n_chunks)


def cooling_timestep(courant: float, u, cool, heat_cr, heat_ad, ad_heating: bool, beta) -> float:
    """Cooling limit ``dt <= C u / max(|Omega|, |dOmega/du| u)``: the cooling time, and near
    thermal equilibrium (Omega -> 0) the relaxation time ``1/|dOmega/du| = u / |beta Lambda|``;
    ``Omega = cool - heat_cr [- heat_ad]`` (eq. 21), ``beta`` the exponent of eq. (30)."""
    return courant * float(_cooling_limit(u, cool, heat_cr, heat_ad, bool(ad_heating), beta))
