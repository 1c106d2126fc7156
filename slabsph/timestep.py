"""Time-step criteria (SPEC section 5, paper eq. 33).

``paper``: ``dt = C min_i(h_i/|v_i|, h_i/v_A,i, sqrt(h_i/|a_i|))`` with the ion Alfven speed
when ions exist. ``physical``: ``dt = C min_i(h_i / (c_s + v_A,n + |v| + 1.2 (alpha c_s +
beta mu_max)), sqrt(h_i/|a_i|))``; the viscous part is Monaghan's (1989) limit that keeps
shocks stable. Pure functions of the particle arrays.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from . import vecmath
from .arrays import SERIAL_BELOW, balanced_chunks, chunk_bounds

_TINY = 1e-300


#: Particles per parallel chunk of the time-step minima, at most (the chunks are equal
#: shares for the threads: :func:`slabsph.arrays.balanced_chunks`).
CHUNK = 4096


@njit(cache=True, inline="always")
def smallest(per_chunk, n_chunks):
    """The smallest of the first ``n_chunks`` values (infinite if none): a serial loop, as
    in a ``parallel=True`` function ``np.full`` and ``.min()`` would each launch a parallel
    region of their own (microseconds per call)."""
    best = np.inf
    for k in range(n_chunks):
        best = min(best, per_chunk[k])
    return best


@njit(cache=True, inline="always")
def keep_smaller(best_key, q):
    """A running minimum of ``q`` kept as :func:`slabsph.vecmath.order_key` (start from
    ``order_key(inf)``): an integer minimum, with which the loop vectorises."""
    return min(best_key, vecmath.order_key(q))


@njit(cache=True, inline="always")
def keep_larger(best_key, r):
    """A running maximum of ``r``, as :func:`keep_smaller` (start from ``order_key(0.0)``)."""
    return max(best_key, vecmath.order_key(r))


@njit(cache=True, inline="always")
def neutral_rates(paper, hinv, v, c, acc, alpha, beta_over_alpha, mu_max, v_alfven):
    """One neutral's ``(signal / h, |a| / h)``, the inverses of the quotients the time step
    is the smallest of (``hinv = 1/h``: multiplications, not divisions). ``paper``: the
    signal is ``|v|``; else ``c + |v| + 1.2 (alpha c + beta mu_max) + v_A`` (``v_alfven`` 0
    without a field)."""
    if paper:
        signal = abs(v)
    else:
        signal = c + abs(v) + 1.2 * (alpha * c + beta_over_alpha * alpha * mu_max) + v_alfven
    return signal * hinv, abs(acc) * hinv


@njit(cache=True, inline="always")
def limits_from_rates(rate_c_key, rate_a_key):
    """``(min h / signal, min h / |a|)`` from the order keys of the largest
    :func:`neutral_rates` (infinite, or near it, where nothing limits)."""
    return (1.0 / max(vecmath.from_order_key(rate_c_key), _TINY),
            1.0 / max(vecmath.from_order_key(rate_a_key), _TINY))


@njit(cache=True, inline="always")
def alfven_speed(B, rho):
    """``|B| / sqrt(mu0 rho)`` (code units, ``mu0 = 1``)."""
    return abs(B) / np.sqrt(rho)


@njit(cache=True, parallel=True, error_model="numpy")
def _neutral_limits(paper, h, v, c, acc, alpha, beta_over_alpha, mu_max, B, rho, with_alfven):
    """``(min h / signal, min h / |a|)`` over the particles (chunked parallel maxima of
    :func:`neutral_rates`, with the Alfven speed of ``B, rho`` ``with_alfven``)."""
    n = h.shape[0]
    n_chunks = balanced_chunks(n, CHUNK)
    cour = np.empty(n_chunks)       # (np.full and .min() would be parallel regions
    accel = np.empty(n_chunks)      # of their own: explicit loops, see smallest)
    if n < SERIAL_BELOW:
        for k in range(n_chunks):
            cour[k], accel[k] = _neutral_chunk_limits(k, n_chunks, paper, h, v, c, acc, alpha,
                                                      beta_over_alpha, mu_max, B, rho, with_alfven)
    else:
        for k in prange(n_chunks):
            cour[k], accel[k] = _neutral_chunk_limits(k, n_chunks, paper, h, v, c, acc, alpha,
                                                      beta_over_alpha, mu_max, B, rho, with_alfven)
    return smallest(cour, n_chunks), smallest(accel, n_chunks)


@njit(cache=True, inline="always")
def _neutral_chunk_limits(k, n_chunks, paper, h, v, c, acc, alpha, beta_over_alpha, mu_max, B,
                          rho, with_alfven):
    """:func:`_neutral_limits` over chunk ``k``."""
    rate_c = vecmath.order_key(0.0)
    rate_a = rate_c
    lo, hi = chunk_bounds(k, n_chunks, h.shape[0])
    for i_ in range(lo, hi):
        i = np.uintp(i_)           # unsigned: no wrap-around test, so the loop vectorises
        v_a = alfven_speed(B[i], rho[i]) if with_alfven else 0.0
        r_c, r_a = neutral_rates(paper, 1.0 / h[i], v[i], c[i], acc[i], alpha[i],
                                 beta_over_alpha, mu_max[i], v_a)
        rate_c = keep_larger(rate_c, r_c)
        rate_a = keep_larger(rate_a, r_a)
    return limits_from_rates(rate_c, rate_a)


def neutral_step_size(courant: float, limits) -> float:
    """``C min(min h / signal, sqrt(min h / |a|))`` from the two minima ``limits``."""
    cour, accel = limits
    return courant * min(float(cour), math.sqrt(accel))


def neutral_timestep(criteria: str, courant: float, h, v, c, acc, alpha, beta_over_alpha,
                     mu_max, field=None) -> float:
    """Smallest per-particle time step of the neutrals (infinite if nothing limits it);
    ``field = (B, rho)`` adds the Alfven speed to the signal (ideal MHD)."""
    with_alfven = field is not None
    B, rho = field if with_alfven else (h, h)
    return neutral_step_size(courant, _neutral_limits(criteria == "paper", h, v, c, acc, alpha,
                                                      float(beta_over_alpha), mu_max, B, rho,
                                                      with_alfven))


@njit(cache=True, parallel=True, error_model="numpy")
def _ion_limits(paper, h, h_x, B, rho_i, rho_n, c, v, gamma_ad):
    """``(min h / signal, min h^2 / eta_AD)`` over the ions (chunked parallel minima), with
    ``h = min(h, h_x)`` in the first; see :func:`ion_timestep`."""
    n = h.shape[0]
    n_chunks = balanced_chunks(n, CHUNK)
    signal = np.empty(n_chunks)
    diffusion = np.empty(n_chunks)
    if n < SERIAL_BELOW:
        for k in range(n_chunks):
            signal[k], diffusion[k] = _ion_chunk_limits(k, n_chunks, paper, h, h_x, B, rho_i,
                                                        rho_n, c, v, gamma_ad)
    else:
        for k in prange(n_chunks):
            signal[k], diffusion[k] = _ion_chunk_limits(k, n_chunks, paper, h, h_x, B, rho_i,
                                                        rho_n, c, v, gamma_ad)
    return smallest(signal, n_chunks), smallest(diffusion, n_chunks)


@njit(cache=True, inline="always")
def _ion_chunk_limits(k, n_chunks, paper, h, h_x, B, rho_i, rho_n, c, v, gamma_ad):
    """:func:`_ion_limits` over chunk ``k``."""
    best_s = vecmath.order_key(np.inf)
    best_d = best_s
    lo, hi = chunk_bounds(k, n_chunks, h.shape[0])
    for a_ in range(lo, hi):
        a = np.uintp(a_)           # unsigned: no wrap-around test, so the loop vectorises
        hh = min(h[a], h_x[a])
        if paper:
            v_a = alfven_speed(B[a], rho_i[a])
            q_s = min(hh / max(v_a, _TINY), hh / max(abs(v[a]), _TINY))
        else:
            v_an = alfven_speed(B[a], rho_n[a])
            q_s = hh / max(c[a] + v_an + abs(v[a]), _TINY)
        best_s = keep_smaller(best_s, q_s)
        eta_ad = B[a] * B[a] / (gamma_ad * rho_i[a] * rho_n[a])
        # the drift is a sum over ions: its stability is set by the ion smoothing length
        best_d = keep_smaller(best_d, h[a] * h[a] / max(eta_ad, _TINY))
    return vecmath.from_order_key(best_s), vecmath.from_order_key(best_d)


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


@njit(cache=True, parallel=True, error_model="numpy")
def _cooling_limit(u, cool, heat_cr, heat_ad, ad_heating, beta):
    """``min u / max(|Omega|, |beta Lambda|)`` (chunked parallel minimum); see
    :func:`cooling_timestep`."""
    n = u.shape[0]
    n_chunks = balanced_chunks(n, CHUNK)
    best = np.empty(n_chunks)
    if n < SERIAL_BELOW:
        for k in range(n_chunks):
            best[k] = _cooling_chunk_limit(k, n_chunks, u, cool, heat_cr, heat_ad, ad_heating, beta)
    else:
        for k in prange(n_chunks):
            best[k] = _cooling_chunk_limit(k, n_chunks, u, cool, heat_cr, heat_ad, ad_heating, beta)
    return smallest(best, n_chunks)


@njit(cache=True, inline="always")
def _cooling_chunk_limit(k, n_chunks, u, cool, heat_cr, heat_ad, ad_heating, beta):
    """:func:`_cooling_limit` over chunk ``k``."""
    b = vecmath.order_key(np.inf)
    lo, hi = chunk_bounds(k, n_chunks, u.shape[0])
    for i_ in range(lo, hi):
        i = np.uintp(i_)           # unsigned: no wrap-around test, so the loop vectorises
        net = cool[i] - heat_cr[i]
        if ad_heating:
            net -= heat_ad[i]
        scale = max(abs(net), abs(beta[i] * cool[i]))
        b = keep_smaller(b, u[i] / max(scale, _TINY))
    return vecmath.from_order_key(b)


def cooling_timestep(courant: float, u, cool, heat_cr, heat_ad, ad_heating: bool, beta) -> float:
    """Cooling limit ``dt <= C u / max(|Omega|, |dOmega/du| u)``: the cooling time, and near
    thermal equilibrium (Omega -> 0) the relaxation time ``1/|dOmega/du| = u / |beta Lambda|``;
    ``Omega = cool - heat_cr [- heat_ad]`` (eq. 21), ``beta`` the exponent of eq. (30)."""
    return courant * float(_cooling_limit(u, cool, heat_cr, heat_ad, bool(ad_heating), beta))
