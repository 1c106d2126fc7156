"""Neutral-gas SPH: summation density with adaptive h, pressure force, viscosity, energy.

All arrays are *extended*: the real particles, sorted by ``z``, occupy ``[first, last)``
and ghost copies (periodic images or mirror images, built by :mod:`slabsph.boundary`)
sit on either side. Kernels loop over the real particles and gather from the whole
extended array; every particle gathers its own sums, so the ``prange`` loops have no
write conflicts and give the same answer on any number of threads.

Equations (SPEC section 3; paper section II):

* density (3) with ``h = eta m / rho`` solved together with it by Newton iteration, and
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

from ..kernels import SUPPORT, dwdh_m4, dwdr_m4, w_m4


@njit(cache=True)
def _density_sum(i, z, m, h):
    """Sum rho_i = sum_j m_j W(|z_i - z_j|, h) and d(rho_i)/dh over the sorted array.

    Walks outward from ``i`` (left neighbours first, then right) while ``|z_i - z_j| < 2h``;
    array indices are cast to ``np.uintp`` (they are never negative), which spares Numba's
    negative-index wraparound checks.
    """
    zi = z[np.uintp(i)]
    radius = SUPPORT * h
    rho = m[np.uintp(i)] * w_m4(0.0, h)
    drho_dh = m[np.uintp(i)] * dwdh_m4(0.0, h)
    j = i
    while j > 0:
        j -= 1
        ju = np.uintp(j)
        r = zi - z[ju]
        if not r < radius:
            break
        rho += m[ju] * w_m4(r, h)
        drho_dh += m[ju] * dwdh_m4(r, h)
    j = i + 1
    n = z.shape[0]
    while j < n:
        ju = np.uintp(j)
        r = z[ju] - zi
        if not r < radius:
            break
        rho += m[ju] * w_m4(r, h)
        drho_dh += m[ju] * dwdh_m4(r, h)
        j += 1
    return rho, drho_dh


@njit(cache=True, parallel=True)
def density_h_kernel(z, m, v, h, first, last, eta, tol, max_iter,
                     rho, omega, divv, n_iter):
    """Solve ``rho_i = sum_j m_j W(z_ij, h_i)`` with ``h_i = eta m_i / rho_i`` (eq. 3).

    ``h`` holds the initial guesses on entry and the solution on exit. Also returns the
    grad-h factor ``omega`` and the velocity divergence
    ``divv_i = -(1/(Omega_i rho_i)) sum_j m_j v_ij dW_ij(h_i)/dz_i`` (continuity eq. 15).
    ``n_iter[i]`` is the number of Newton steps, or ``-1`` where the solve failed.
    """
    for i in prange(first, last):
        hi = h[i]
        mi = m[i]
        it = 0
        converged = False
        while it < max_iter:
            rho_s, drho_dh = _density_sum(i, z, m, hi)
            f = rho_s - eta * mi / hi
            fprime = drho_dh + eta * mi / (hi * hi)
            hnew = hi - f / fprime if fprime > 0.0 else 0.5 * hi * (1.0 + eta * mi / (hi * rho_s))
            # keep each step within a factor of 2 (safeguard far from the root)
            if hnew > 2.0 * hi:
                hnew = 2.0 * hi
            elif hnew < 0.5 * hi:
                hnew = 0.5 * hi
            it += 1
            if abs(hnew - hi) < tol * hi:
                hi = hnew
                converged = True
                break
            hi = hnew
        rho_s, drho_dh = _density_sum(i, z, m, hi)
        h[i] = hi
        rho[i] = rho_s
        om = 1.0 + hi / rho_s * drho_dh
        omega[i] = om
        n_iter[i] = it if converged else -1
        # velocity divergence with the same kernel (h_i)
        # (indices cast to np.uintp, as in _density_sum)
        acc = 0.0
        zi = z[i]
        vi = v[i]
        radius = SUPPORT * hi
        j = i
        while j > 0:
            j -= 1
            ju = np.uintp(j)
            r = zi - z[ju]
            if not r < radius:
                break
            acc += m[ju] * (vi - v[ju]) * dwdr_m4(r, hi)      # sign(z_ij) = +1
        j = i + 1
        n = z.shape[0]
        while j < n:
            ju = np.uintp(j)
            r = z[ju] - zi
            if not r < radius:
                break
            acc -= m[ju] * (vi - v[ju]) * dwdr_m4(r, hi)      # sign(z_ij) = -1
            j += 1
        divv[i] = -acc / (om * rho_s)


@njit(cache=True, inline="always")
def monaghan_pi(dz, dv, hbar, cbar, rhobar, alpha, beta, eps):
    """Monaghan artificial viscosity, eqs. (8)-(9): returns (Pi_ij, mu_ij); 0 if receding."""
    vr = dv * dz
    if vr >= 0.0:
        return 0.0, 0.0
    mu = hbar * vr / (dz * dz + eps * hbar * hbar)       # <= 0
    return (-alpha * cbar * mu + beta * mu * mu) / rhobar, -mu


@njit(cache=True, parallel=True)
def force_kernel(z, v, m, h, rho, omega, p_force, p_gas, c, alpha, beta_over_alpha, eps,
                 lo, hi, first, last, acc, dudt, mu_max):
    """Pressure + viscous acceleration (eq. 12) and adiabatic + viscous du/dt of each particle.

    ``p_force`` is the pressure that pushes (gas + magnetic, minus a constant external
    pressure at a free surface); ``p_gas`` is the gas pressure of the first law.
    """
    for i in prange(first, last):
        zi = z[i]
        hi_ = h[i]
        vi = v[i]
        ci = c[i]
        rhoi = rho[i]
        alphai = alpha[i]
        pi_term = p_force[i] / (omega[i] * rhoi * rhoi)
        pi_gas = p_gas[i] / (omega[i] * rhoi * rhoi)
        a = 0.0
        du = 0.0
        mumax = 0.0
        for j in range(lo[i], hi[i]):
            if j == i:
                continue
            ju = np.uintp(j)      # never negative: spares Numba's wraparound checks
            dz = zi - z[ju]
            r = abs(dz)
            hj = h[ju]
            if r >= SUPPORT * hi_ and r >= SUPPORT * hj:
                continue
            s = 1.0 if dz > 0.0 else -1.0
            fi = dwdr_m4(r, hi_)
            fj = dwdr_m4(r, hj)
            dv = vi - v[ju]
            rhoj = rho[ju]
            pj_term = p_force[ju] / (omega[ju] * rhoj * rhoj)
            alpha_ij = 0.5 * (alphai + alpha[ju])
            visc, mu = monaghan_pi(dz, dv, 0.5 * (hi_ + hj), 0.5 * (ci + c[ju]),
                                   0.5 * (rhoi + rhoj), alpha_ij,
                                   beta_over_alpha * alpha_ij, eps)
            fbar = 0.5 * (fi + fj)
            a -= m[ju] * (pi_term * fi + pj_term * fj + visc * fbar) * s
            du += m[ju] * dv * s * (pi_gas * fi + 0.5 * visc * fbar)
            if mu > mumax:
                mumax = mu
        acc[i] = a
        dudt[i] = du
        mu_max[i] = mumax


@njit(cache=True)
def viscosity_switch_kernel(alpha, divv, divv_old, h, c, dt, have_history,
                            scheme, alpha_max, alpha_min, decay):
    """Advance per-particle viscosity ``alpha`` over ``dt``.

    ``scheme`` 1: Morris & Monaghan (1997), ``dalpha/dt = -(alpha - alpha_min)/tau
    + max(-div v, 0)(alpha_max - alpha)`` integrated exactly for frozen coefficients.
    ``scheme`` 2: Cullen & Dehnen (2010), ``alpha_loc = alpha_max A / (A + c^2/(2h)^2)`` with
    ``A = max(-d(div v)/dt, 0)`` from time differencing; alpha jumps up to ``alpha_loc`` and
    otherwise decays towards it on ``tau = h / (decay c)``. ``tau`` uses the local sound speed.
    """
    for i in range(alpha.shape[0]):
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
