"""Neutral-gas SPH: summation density with adaptive h, pressure force, viscosity, energy.

The inputs are *extended*: the real particles, sorted by ``z``, occupy ``[first, last)``
and ghost copies (periodic images or mirror images, built by :mod:`slabsph.boundary`)
sit on either side. Kernels walk outward from each particle over its neighbours in the
sorted array (no neighbour lists). The density solve gathers each particle's own sums;
the force sweep evaluates each pair once and adds it to both particles, in fixed chunks
whose contributions across a chunk end are merged afterwards. Neither has write conflicts
in its ``prange`` loop, and both give the same answer on any number of threads. The hot
loops use :data:`slabsph.kernels.FASTMATH` (reassociation and FMA contraction, NaN-safe).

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

from ..kernels import FASTMATH, NORM_1D, SUPPORT, h_terms_from_moments, m4_dshape, m4_h_moments


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _density_sums(i, z, m, v, hinv):
    r"""Unnormalised gather sums of particle ``i`` at smoothing length ``h = 1 / hinv``, one
    walk: the terms of :func:`slabsph.kernels.h_terms_from_moments` (``q = |z_ij| hinv``),

    ``s_w = sum_j m_j w``, ``s_h = sum_j m_j (w + q w')``, ``s_hh = sum_j m_j (2 w + ...)``,
    ``s_hhh = sum_j m_j (6 w + ...)``, and with ``m_j v_ij sign(z_ij)`` in place of ``m_j``,
    ``s_v`` (of ``w'``), ``s_vh`` (``2 w' + q w''``), ``s_vhh`` (``6 w' + ...``), so that
    ``rho = NORM s_w / h``, ``rho' = -NORM s_h / h^2``, ``rho'' = NORM s_hh / h^3``,
    ``rho''' = -NORM s_hhh / h^4`` (primes: d/dh), and ``S = sum_j m_j v_ij dW_ij/dz_i =
    NORM s_v / h^2``, ``S' = -NORM s_vh / h^3``, ``S'' = NORM s_vhh / h^4``.

    Walks outward from ``i`` (left neighbours, then right) while ``q < 2``, summing the
    moments of :func:`slabsph.kernels.m4_h_moments`; indices are cast to ``np.uintp``
    (never negative), which spares Numba's wraparound checks.
    """
    iu = np.uintp(i)
    zi = z[iu]
    vi = v[iu]
    a0 = m[iu]             # w(0) = 1; the self term has no other moment
    a1 = a2 = a3 = b0 = b1 = b2 = 0.0
    j = i
    while j > 0:
        j -= 1
        ju = np.uintp(j)
        q = (zi - z[ju]) * hinv
        if not q < SUPPORT:
            break
        w, qdw, qqd2w, qqqd3w, dw, qd2w, qqd3w = m4_h_moments(q)
        mj = m[ju]
        a0 += mj * w
        a1 += mj * qdw
        a2 += mj * qqd2w
        a3 += mj * qqqd3w
        mv = mj * (vi - v[ju])                 # sign(z_ij) = +1
        b0 += mv * dw
        b1 += mv * qd2w
        b2 += mv * qqd3w
    j = i + 1
    n = z.shape[0]
    while j < n:
        ju = np.uintp(j)
        q = (z[ju] - zi) * hinv
        if not q < SUPPORT:
            break
        w, qdw, qqd2w, qqqd3w, dw, qd2w, qqd3w = m4_h_moments(q)
        mj = m[ju]
        a0 += mj * w
        a1 += mj * qdw
        a2 += mj * qqd2w
        a3 += mj * qqqd3w
        mv = mj * (vi - v[ju])                 # sign(z_ij) = -1
        b0 -= mv * dw
        b1 -= mv * qd2w
        b2 -= mv * qqd3w
        j += 1
    return h_terms_from_moments(a0, a1, a2, a3, b0, b1, b2)


@njit(cache=True)
def density_at(i, z, m, v, h):
    """``(rho_i, d rho_i / dh, sum_j m_j v_ij dW_ij/dz_i)`` of particle ``i`` at fixed ``h``."""
    hinv = 1.0 / h
    s_w, s_h, _, _, s_v, _, _ = _density_sums(i, z, m, v, hinv)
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

    A walk at ``h`` whose Halley correction ``s`` is below ``(tol/8)^(1/3) h`` is the last:
    the corrected ``h + s`` is then within ``O(s^3)`` of the root, and ``rho``, ``rho'`` and
    ``S`` are carried from ``h`` to ``h + s`` by their Taylor series to ``s^2`` (with
    ``rho'''`` and ``S''`` of the same walk), again within ``O(s^3)``. Measured at that
    bound (Sod, jittered box): h and rho within ``tol / 20``, omega and div v within ``tol``.
    From the previous step's ``h`` advanced with ``div v`` that is one walk, rarely two.
    ``n_iter`` counts the walks (-1: no convergence); returns the number of particles that
    failed.
    """
    accept = 0.5 * tol ** (1.0 / 3.0)
    failed = 0
    for i in prange(first, last):
        k = i - first
        hi = h[k]
        mi = m[i]
        it = 0
        converged = False
        s_w = s_h = s_hh = s_hhh = s_v = s_vh = s_vhh = step = 0.0
        hinv = 1.0 / hi
        while it < max_iter:
            hinv = 1.0 / hi
            s_w, s_h, s_hh, s_hhh, s_v, s_vh, s_vhh = _density_sums(i, z, m, v, hinv)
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
            if abs(step) < accept * hi:
                converged = True
                break
            hi = hnew
        if not converged:
            failed += 1
            step = 0.0
        # Taylor series in x = step / h of the walk's sums, to x^2 (errors O(x^3), see above)
        x = step * hinv
        c1 = NORM_1D * hinv
        rho_new = c1 * (s_w - x * (s_h - 0.5 * x * s_hh))
        drho_new = -c1 * hinv * (s_h - x * (s_hh - 0.5 * x * s_hhh))
        s_div = c1 * hinv * (s_v - x * (s_vh - 0.5 * x * s_vhh))
        h_new = hi + step
        om_rho = rho_new + h_new * drho_new          # Omega rho, one division for both:
        inv = 1.0 / (om_rho * rho_new)
        h[k] = h_new
        rho[k] = rho_new
        omega[k] = om_rho * om_rho * inv
        n_iter[k] = it if converged else -1
        divv[k] = -s_div * rho_new * inv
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
def monaghan_pi_slope(dz, dv, hbar, cbar, rhobar, alpha, beta, eps):
    """Monaghan artificial viscosity, eqs. (8)-(9), and its slope: ``(Pi_ij, -mu_ij,
    dPi_ij/dv_i)``, all 0 for a receding pair.

    Written without a branch on approach/recession (``min(v_ij z_ij, 0)``): in noisy flows
    its sign is random and a branch would mispredict half the time. One division per pair:
    ``Pi = (mu / rhobar) (beta mu - alpha cbar)`` and ``dPi/dv_i = (2 beta mu - alpha cbar)
    (dmu/dv_i) / rhobar`` from one reciprocal. Callers that do not use the slope lose it
    to the optimiser (the function is inlined).
    """
    vr = min(dv * dz, 0.0)
    inv = 1.0 / ((dz * dz + eps * hbar * hbar) * rhobar)
    mu_over_rho = hbar * vr * inv                    # <= 0
    mu = mu_over_rho * rhobar
    slope = (2.0 * beta * mu - alpha * cbar) * hbar * dz * inv if vr < 0.0 else 0.0
    return mu_over_rho * (beta * mu - alpha * cbar), -mu, slope


@njit(cache=True, inline="always", fastmath=FASTMATH)
def monaghan_pi(dz, dv, hbar, cbar, rhobar, alpha, beta, eps):
    """``(Pi_ij, -mu_ij)`` of :func:`monaghan_pi_slope`."""
    pi, mu_pos, _ = monaghan_pi_slope(dz, dv, hbar, cbar, rhobar, alpha, beta, eps)
    return pi, mu_pos


#: Particles per chunk of the pair sweep of :func:`force_kernel`; fixed, so that the order of
#: every sum, and hence the result, is the same on any number of threads.
FORCE_CHUNK = 512


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def force_kernel(z, v, m, h, hinv, rho, c, alpha, p_force_term, p_gas_term, left_reach,
                 beta_over_alpha, eps, first, last, acc, dudt, mu_max, spill):
    """Pressure + viscous acceleration (eq. 12) and adiabatic + viscous du/dt of each particle.

    Extended inputs (ghosts included, sorted; real particles in ``[first, last)``):
    ``p_force_term = (p + B^2/2 - P_ext) / (Omega rho^2)`` pushes (gas + magnetic, minus a
    constant external pressure at a free surface); ``p_gas_term = p / (Omega rho^2)`` enters
    the first law; ``hinv = 1 / h``. Outputs (``acc``, ``dudt``, ``mu_max``) are indexed by
    real particle (``i - first``); what the pairs give ghosts is dropped.

    Each pair is evaluated once: particle ``i`` walks right until neither its support nor
    any farther particle's (``left_reach`` of :func:`slabsph.neighbours.left_support_reach`)
    reaches it, so every pair with ``|z_ij| < 2 max(h_i, h_j)`` is seen, and adds the
    antisymmetric pair force and each side's du/dt to both particles. The sweep runs over
    fixed chunks of :data:`FORCE_CHUNK` particles in parallel; a chunk's contributions to
    particles beyond its end go to its row of ``spill`` (3, chunks, width), added after the
    parallel loop in chunk order, so no two threads write one element and the sums' order
    does not depend on the thread count. Returns the spill width the sweep needed: if it
    exceeds ``spill.shape[2]`` the outputs are incomplete and the call must be repeated with
    a wider ``spill``.
    """
    n = z.shape[0]
    width = spill.shape[2]
    n_chunks = (last + FORCE_CHUNK - 1) // FORCE_CHUNK
    needed = np.zeros(n_chunks, dtype=np.int64)
    for ch in prange(n_chunks):
        i0 = ch * FORCE_CHUNK
        i1 = min(i0 + FORCE_CHUNK, last)
        for i in range(max(i0, first), i1):
            acc[i - first] = 0.0
            dudt[i - first] = 0.0
            mu_max[i - first] = 0.0
        for k in range(width):
            spill[0, ch, k] = 0.0
            spill[1, ch, k] = 0.0
            spill[2, ch, k] = 0.0
        for i in range(i0, i1):
            iu = np.uintp(i)
            zi = z[iu]
            vi = v[iu]
            mi = m[iu]
            hi = h[iu]
            ci = c[iu]
            rhoi = rho[iu]
            alphai = alpha[iu]
            hinv_i = hinv[iu]
            radius = SUPPORT * hi
            pti = p_force_term[iu]
            pgi = p_gas_term[iu]
            a = 0.0
            du = 0.0
            mumax = 0.0
            j = i + 1
            while j < n:
                ju = np.uintp(j)
                r = z[ju] - zi                      # z_i < z_j: sign(z_i - z_j) = -1
                if r >= radius and left_reach[ju] >= zi:
                    break
                hinv_j = hinv[ju]
                qi = r * hinv_i
                qj = r * hinv_j
                if qi >= SUPPORT and qj >= SUPPORT:    # walked past: a farther one reaches i
                    j += 1
                    continue
                fi = NORM_1D * hinv_i * hinv_i * m4_dshape(qi)
                fj = NORM_1D * hinv_j * hinv_j * m4_dshape(qj)
                dv = vi - v[ju]
                alpha_ij = 0.5 * (alphai + alpha[ju])
                visc, mu = monaghan_pi(-r, dv, 0.5 * (hi + h[ju]), 0.5 * (ci + c[ju]),
                                       0.5 * (rhoi + rho[ju]), alpha_ij,
                                       beta_over_alpha * alpha_ij, eps)
                half_visc = 0.5 * visc * (fi + fj)
                pair = pti * fi + p_force_term[ju] * fj + half_visc    # symmetric in i, j
                mj = m[ju]
                a += mj * pair
                du -= mj * dv * (pgi * fi + 0.5 * half_visc)
                mumax = max(mumax, mu)
                acc_j = -mi * pair
                dudt_j = -mi * dv * (p_gas_term[ju] * fj + 0.5 * half_visc)
                if j < i1:
                    if j >= first:
                        kj = j - first
                        acc[kj] += acc_j
                        dudt[kj] += dudt_j
                        mu_max[kj] = max(mu_max[kj], mu)
                else:
                    k = j - i1
                    if k < width:
                        spill[0, ch, k] += acc_j
                        spill[1, ch, k] += dudt_j
                        spill[2, ch, k] = max(spill[2, ch, k], mu)
                    needed[ch] = max(needed[ch], k + 1)
                j += 1
            if i >= first:
                ki = i - first
                acc[ki] += a
                dudt[ki] += du
                mu_max[ki] = max(mu_max[ki], mumax)
    need = 0
    for ch in range(n_chunks):
        need = max(need, needed[ch])
    if need > width:
        return need
    for ch in range(n_chunks):
        i1 = min(ch * FORCE_CHUNK + FORCE_CHUNK, last)
        for k in range(min(needed[ch], last - i1)):
            kj = i1 + k - first
            if kj >= 0:
                acc[kj] += spill[0, ch, k]
                dudt[kj] += spill[1, ch, k]
                mu_max[kj] = max(mu_max[kj], spill[2, ch, k])
    return need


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
