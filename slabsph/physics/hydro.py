"""Neutral-gas SPH: summation density with adaptive h, pressure force, viscosity, energy.

The inputs are *extended*: the real particles, sorted by ``z``, occupy ``[first, last)``
and ghost copies (periodic images or mirror images, built by :mod:`slabsph.boundary`)
sit on either side; outputs are indexed by real particle. Kernels loop over the real
particles and walk outward over their neighbours in the sorted array (no neighbour
lists); every particle gathers its own sums, so the ``prange`` loops have no write
conflicts and give the same answer on any number of threads. The hot loops use
:data:`slabsph.kernels.FASTMATH` (reassociation and FMA contraction, NaN-safe).

Equations (SPEC section 3; paper section II):

* density (3) with ``h = eta m / rho`` solved together with it by Halley iteration, and
  the grad-h factor ``Omega_i = 1 + (h_i / rho_i) sum_j m_j dW_ij/dh`` (Price 2012, eqs.
  (103)-(104) written for 1D);
* momentum (12) in the conservative grad-h form (Price 2012, eq. 120) with Monaghan's
  artificial viscosity, eqs. (8)-(9), and per-particle ``alpha`` from a switch;
* energy ``du_i/dt = P_i / (Omega_i rho_i^2) sum_j m_j v_ij dW_ij(h_i)/dz
  + 1/2 sum_j m_j Pi_ij v_ij dWbar_ij/dz`` (the neutral energy of SPEC section 3 without
  the cooling source, which :mod:`slabsph.physics.cooling` adds).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..kernels import FASTMATH, NORM_1D, SUPPORT, m4_dshape, m4_h_terms


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _density_sums(i, z, m, v, hinv):
    """Unnormalised gather sums of particle ``i`` at smoothing length ``1 / hinv``, one walk:

    ``s_w = sum_j m_j w(q)``, ``s_h = sum_j m_j (w + q w')``,
    ``s_hh = sum_j m_j (2 w + 4 q w' + q^2 w'')`` and
    ``s_v = sum_j m_j v_ij w'(q) sign(z_ij)`` and
    ``s_vh = sum_j m_j v_ij (2 w' + q w'') sign(z_ij)``, ``q = |z_ij| hinv``, so that
    ``rho = NORM s_w / h``, ``d rho / dh = -NORM s_h / h^2``,
    ``d^2 rho / dh^2 = NORM s_hh / h^3``, ``S = sum_j m_j v_ij dW_ij/dz_i = NORM s_v / h^2``
    and ``dS/dh = -NORM s_vh / h^3``.

    Walks outward from ``i`` (left neighbours, then right) while ``q < 2``; indices are
    cast to ``np.uintp`` (never negative), which spares Numba's wraparound checks.
    """
    iu = np.uintp(i)
    zi = z[iu]
    vi = v[iu]
    s_w = m[iu]            # w(0) = 1
    s_h = m[iu]            # w(0) + 0 w'(0)
    s_hh = 2.0 * m[iu]     # 2 w(0)
    s_v = 0.0
    s_vh = 0.0
    j = i
    while j > 0:
        j -= 1
        ju = np.uintp(j)
        q = (zi - z[ju]) * hinv
        if not q < SUPPORT:
            break
        w, wh, whh, dw, dwh = m4_h_terms(q)
        mj = m[ju]
        s_w += mj * w
        s_h += mj * wh
        s_hh += mj * whh
        mv = mj * (vi - v[ju])                 # sign(z_ij) = +1
        s_v += mv * dw
        s_vh += mv * dwh
    j = i + 1
    n = z.shape[0]
    while j < n:
        ju = np.uintp(j)
        q = (z[ju] - zi) * hinv
        if not q < SUPPORT:
            break
        w, wh, whh, dw, dwh = m4_h_terms(q)
        mj = m[ju]
        s_w += mj * w
        s_h += mj * wh
        s_hh += mj * whh
        mv = mj * (vi - v[ju])                 # sign(z_ij) = -1
        s_v -= mv * dw
        s_vh -= mv * dwh
        j += 1
    return s_w, s_h, s_hh, s_v, s_vh


@njit(cache=True)
def density_at(i, z, m, v, h):
    """``(rho_i, d rho_i / dh, sum_j m_j v_ij dW_ij/dz_i)`` of particle ``i`` at fixed ``h``."""
    hinv = 1.0 / h
    s_w, s_h, _, s_v, _ = _density_sums(i, z, m, v, hinv)
    return NORM_1D * hinv * s_w, -NORM_1D * hinv * hinv * s_h, NORM_1D * hinv * hinv * s_v


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def density_h_kernel(z, m, v, first, last, eta, tol, max_iter, h, rho, omega, divv, n_iter):
    """Solve ``rho_i = sum_j m_j W(z_ij, h_i)`` with ``h_i = eta m_i / rho_i`` (eq. 3).

    ``z, m, v`` are extended (ghosts included) with the real particles in ``[first, last)``;
    the outputs are indexed by real particle (``i - first``). ``h`` holds the initial
    guesses on entry and the solution on exit.

    The root of ``f(h) = rho(h) - eta m / h`` is found by Halley's method (cubic
    convergence; ``f, f', f''`` all come from one walk over the neighbours), which also
    gives the grad-h factor ``omega = 1 + (h / rho) d rho / dh`` and the velocity divergence
    ``divv_i = -(1/(Omega_i rho_i)) sum_j m_j v_ij dW_ij(h_i)/dz_i`` (continuity eq. 15).
    It stops at the first ``h`` whose correction is below ``tol h``, takes that correction,
    and carries the sums to the corrected ``h`` to first order with the derivatives of the
    same walk (a re-summation would change them by O(correction^2), i.e. round-off): from
    the previous step's ``h`` advanced with ``div v`` that is one or two walks. ``n_iter`` counts the walks (-1: no convergence); returns the number of
    particles that failed.
    """
    failed = 0
    for i in prange(first, last):
        k = i - first
        hi = h[k]
        mi = m[i]
        it = 0
        converged = False
        rho_s = drho_dh = d2rho = s_v = s_vh = step = 0.0
        hinv = 1.0 / hi
        while it < max_iter:
            hinv = 1.0 / hi
            s_w, s_h, s_hh, s_v, s_vh = _density_sums(i, z, m, v, hinv)
            rho_s = NORM_1D * hinv * s_w
            drho_dh = -NORM_1D * hinv * hinv * s_h
            d2rho = NORM_1D * hinv * hinv * hinv * s_hh
            it += 1
            target = eta * mi * hinv
            f = rho_s - target
            f1 = drho_dh + target * hinv
            f2 = d2rho - 2.0 * target * hinv * hinv
            denominator = 2.0 * f1 * f1 - f * f2
            if f1 > 0.0 and denominator > 0.0:
                hnew = hi - 2.0 * f * f1 / denominator
            elif f1 > 0.0:
                hnew = hi - f / f1
            else:
                hnew = 0.5 * hi * (1.0 + target / rho_s)
            # keep each step within a factor of 2 (safeguard far from the root)
            if hnew > 2.0 * hi:
                hnew = 2.0 * hi
            elif hnew < 0.5 * hi:
                hnew = 0.5 * hi
            step = hnew - hi
            if abs(step) < tol * hi:
                converged = True
                break
            hi = hnew
        if not converged:
            failed += 1
            step = 0.0
        # The last correction is below tol h: take it, and carry the sums from the walk's h
        # to the new one to first order (their error is then O(step^2), round-off).
        rho_new = rho_s + drho_dh * step
        om = 1.0 + (hi + step) / rho_new * (drho_dh + d2rho * step)
        s_div = NORM_1D * hinv * hinv * (s_v - hinv * s_vh * step)
        h[k] = hi + step
        rho[k] = rho_new
        omega[k] = om
        n_iter[k] = it if converged else -1
        divv[k] = -s_div / (om * rho_new)
    return failed


@njit(cache=True, parallel=True)
def pressure_terms(p, B, omega, rho, h, p_ext, p_force_term, p_gas_term, hinv):
    """``(p + B^2/2 - P_ext) / (Omega rho^2)`` (momentum, eq. 12), ``p / (Omega rho^2)``
    (first law) and ``1 / h`` of every particle."""
    for i in prange(p.shape[0]):
        inv = 1.0 / (omega[i] * rho[i] * rho[i])
        p_force_term[i] = (p[i] + 0.5 * B[i] * B[i] - p_ext) * inv
        p_gas_term[i] = p[i] * inv
        hinv[i] = 1.0 / h[i]


@njit(cache=True, inline="always", fastmath=FASTMATH)
def monaghan_pi(dz, dv, hbar, cbar, rhobar, alpha, beta, eps):
    """Monaghan artificial viscosity, eqs. (8)-(9): returns (Pi_ij, mu_ij); 0 if receding.

    Written without a branch on approach/recession (``min(v_ij z_ij, 0)``): in noisy flows
    its sign is random and a branch would mispredict half the time.
    """
    vr = min(dv * dz, 0.0)
    mu = hbar * vr / (dz * dz + eps * hbar * hbar)       # <= 0
    return (-alpha * cbar * mu + beta * mu * mu) / rhobar, -mu


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _force_pair(i, ju, s, r, hinv_i, z, v, m, h, hinv, rho, c, alpha, p_force_term,
                beta_over_alpha, eps, pti, pgi):
    """Terms of neighbour ``ju`` in particle ``i``'s sums: ``(acc, du/dt, mu)``;
    ``s = sign(z_i - z_j)``, ``r = |z_i - z_j|``."""
    hinv_j = hinv[ju]
    qi = r * hinv_i
    qj = r * hinv_j
    if qi >= SUPPORT and qj >= SUPPORT:
        return 0.0, 0.0, 0.0
    fi = NORM_1D * hinv_i * hinv_i * m4_dshape(qi)
    fj = NORM_1D * hinv_j * hinv_j * m4_dshape(qj)
    dv = v[i] - v[ju]
    alpha_ij = 0.5 * (alpha[i] + alpha[ju])
    visc, mu = monaghan_pi(s * r, dv, 0.5 * (h[i] + h[ju]), 0.5 * (c[i] + c[ju]),
                           0.5 * (rho[i] + rho[ju]), alpha_ij, beta_over_alpha * alpha_ij, eps)
    fbar = 0.5 * (fi + fj)
    mj = m[ju]
    return (-mj * s * (pti * fi + p_force_term[ju] * fj + visc * fbar),
            mj * s * dv * (pgi * fi + 0.5 * visc * fbar), mu)


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def force_kernel(z, v, m, h, hinv, rho, c, alpha, p_force_term, p_gas_term, right_reach,
                 left_reach, beta_over_alpha, eps, first, last, acc, dudt, mu_max):
    """Pressure + viscous acceleration (eq. 12) and adiabatic + viscous du/dt of each particle.

    Extended inputs (ghosts included; real particles in ``[first, last)``):
    ``p_force_term = (p + B^2/2 - P_ext) / (Omega rho^2)`` pushes (gas + magnetic, minus a
    constant external pressure at a free surface); ``p_gas_term = p / (Omega rho^2)`` enters
    the first law; ``hinv = 1 / h``. Each particle gathers its own sums (no write
    conflicts, the same result on any number of threads), walking outward until neither
    its own support nor any farther particle's (``right_reach``/``left_reach`` of
    :func:`slabsph.neighbours.support_reach`) reaches it, so every pair with ``|z_ij| < 2 max(h_i, h_j)``
    is seen. Outputs are indexed by real particle (``i - first``).
    """
    n = z.shape[0]
    for i in prange(first, last):
        iu = np.uintp(i)
        zi = z[iu]
        hinv_i = hinv[iu]
        radius = SUPPORT * h[iu]
        pti = p_force_term[iu]
        pgi = p_gas_term[iu]
        a = 0.0
        du = 0.0
        mumax = 0.0
        j = i
        while j > 0:
            j -= 1
            ju = np.uintp(j)
            r = zi - z[ju]
            if r >= radius and right_reach[ju] <= zi:
                break
            da, ddu, mu = _force_pair(iu, ju, 1.0, r, hinv_i, z, v, m, h, hinv, rho, c, alpha,
                                      p_force_term, beta_over_alpha, eps, pti, pgi)
            a += da
            du += ddu
            mumax = max(mumax, mu)
        j = i + 1
        while j < n:
            ju = np.uintp(j)
            r = z[ju] - zi
            if r >= radius and left_reach[ju] >= zi:
                break
            da, ddu, mu = _force_pair(iu, ju, -1.0, r, hinv_i, z, v, m, h, hinv, rho, c, alpha,
                                      p_force_term, beta_over_alpha, eps, pti, pgi)
            a += da
            du += ddu
            mumax = max(mumax, mu)
            j += 1
        k = i - first
        acc[k] = a
        dudt[k] = du
        mu_max[k] = mumax


@njit(cache=True, parallel=True)
def viscosity_switch_kernel(alpha, divv, divv_old, h, c, dt, have_history,
                            scheme, alpha_max, alpha_min, decay):
    """Advance per-particle viscosity ``alpha`` over ``dt``.

    ``scheme`` 1: Morris & Monaghan (1997), ``dalpha/dt = -(alpha - alpha_min)/tau
    + max(-div v, 0)(alpha_max - alpha)`` integrated exactly for frozen coefficients.
    ``scheme`` 2: Cullen & Dehnen (2010), ``alpha_loc = alpha_max A / (A + c^2/(2h)^2)`` with
    ``A = max(-d(div v)/dt, 0)`` from time differencing; alpha jumps up to ``alpha_loc`` and
    otherwise decays towards it on ``tau = h / (decay c)``. ``tau`` uses the local sound speed.
    """
    for i in prange(alpha.shape[0]):
        tau = h[i] / (decay * c[i]) if c[i] > 0.0 else np.inf
        if scheme == 1:
            src = max(-divv[i], 0.0)
            rate = 1.0 / tau + src
            eq = (alpha_min / tau + src * alpha_max) / rate if rate > 0.0 else alpha[i]
            a = eq + (alpha[i] - eq) * np.exp(-rate * dt)
        else:
            a_src = 0.0
            if have_history and dt > 0.0:
                a_src = max(-(divv[i] - divv_old[i]) / dt, 0.0)
            # shocks also show up as strong convergence: keep alpha high where div v << 0
            hs = 2.0 * h[i]
            loc = alpha_max * hs * hs * a_src / (hs * hs * a_src + c[i] * c[i]) if a_src > 0.0 else 0.0
            if loc < alpha_min:
                loc = alpha_min
            if alpha[i] < loc:
                a = loc
            else:
                a = loc + (alpha[i] - loc) * np.exp(-dt / tau)
        if a < alpha_min:
            a = alpha_min
        if a > alpha_max:
            a = alpha_max
        alpha[i] = a
