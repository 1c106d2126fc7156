"""Two-fluid SPH kernels: ion-neutral interpolation, drift velocity, induction (paper section II).

Pair sums across and within species use the symmetrised kernel
``W_12 = (W(r, h_1) + W(r, h_2)) / 2`` (Hernquist & Katz 1989), where ``h_1`` is the
smoothing length particle 1 uses for neighbours of particle 2's kind. Sources are
z-sorted; ``lo``/``hi`` come from :func:`slabsph.neighbours.pair_ranges`. Each target
gathers its own sums, so the ``prange`` loops are race-free and thread-count independent.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..kernels import FASTMATH, NORM_1D, SUPPORT, m4_dshape, m4_shape
from ..neighbours import search_from
from .hydro import monaghan_pi_slope


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _w_sym(r, hinv_1, hinv_2):
    """Symmetrised kernel ``(W(r, h_1) + W(r, h_2)) / 2`` from the inverse smoothing lengths."""
    q1 = r * hinv_1
    q2 = r * hinv_2
    w1 = m4_shape(q1)[0] * hinv_1 if q1 < SUPPORT else 0.0
    w2 = m4_shape(q2)[0] * hinv_2 if q2 < SUPPORT else 0.0
    return 0.5 * NORM_1D * (w1 + w2)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _dw_sym(r, hinv_1, hinv_2):
    """Symmetrised radial gradient ``(dW/dr(r, h_1) + dW/dr(r, h_2)) / 2``."""
    return 0.5 * NORM_1D * (m4_dshape(r * hinv_1) * hinv_1 * hinv_1
                            + m4_dshape(r * hinv_2) * hinv_2 * hinv_2)


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def neutrals_at_targets(zt, ht, first, last, zs, hinv_s, m, vol, v, c, lo, hi, rho_out, v_out,
                        c_out):
    """The neutral state at the ions, one pass over the ion-neutral pairs:
    ``rho_out = sum_s m_s W_ts`` (eq. 3's density at the ions) and the Shepard-normalised
    interpolations ``sum_s V_s f_s W_ts / sum_s V_s W_ts`` of the velocity and sound speed
    (:func:`shepard_interpolate`; ``V = m / rho``). ``hinv_s`` are the sources' ``1 / h``.
    Targets without sources get NaN."""
    for t in prange(first, last):
        rho_t = 0.0
        num_v = 0.0
        num_c = 0.0
        den = 0.0
        hinv_t = 1.0 / ht[t]
        for s in range(lo[t], hi[t]):
            w = _w_sym(abs(zt[t] - zs[s]), hinv_t, hinv_s[s])
            rho_t += m[s] * w
            wv = vol[s] * w
            num_v += wv * v[s]
            num_c += wv * c[s]
            den += wv
        rho_out[t] = rho_t
        v_out[t] = num_v / den if den > 0.0 else np.nan
        c_out[t] = num_c / den if den > 0.0 else np.nan


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def shepard_interpolate(zt, ht, first, last, zs, hinv_s, vol, fs, lo, hi, out):
    """Normalised SPH interpolation ``sum_s V_s f_s W_ts / sum_s V_s W_ts``.

    With ``V = m / rho`` of the neutrals this is the neutral velocity at the ions of
    eq. (13); the normalisation keeps a uniform flow exactly uniform (no spurious drift
    from the kernel's 0.2% summation bias). ``hinv_s`` are the sources' ``1 / h``. Targets
    without sources get NaN.
    """
    for t in prange(first, last):
        num = 0.0
        den = 0.0
        hinv_t = 1.0 / ht[t]
        for s in range(lo[t], hi[t]):
            w = vol[s] * _w_sym(abs(zt[t] - zs[s]), hinv_t, hinv_s[s])
            num += w * fs[s]
            den += w
        out[t] = num / den if den > 0.0 else np.nan


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def gather_sum(z, h, first, last, w, lo, hi, out):
    """``out_a = sum_b w_b W(|z_ab|, h_a)``: the ion summation density of eq. (6) (w = m)."""
    for a in prange(first, last):
        acc = 0.0
        hinv_a = 1.0 / h[a]
        for b in range(lo[a], hi[a]):
            q = abs(z[a] - z[b]) * hinv_a
            if q < SUPPORT:
                acc += w[b] * m4_shape(q)[0]
        out[a] = NORM_1D * hinv_a * acc


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def drift_kernel(z, h, hinv, vol, m, rho_i, B, v, c, lo, hi, first, last, form, alpha_s, beta_s,
                 eps, correct, with_mag, out_mag, out_visc, out_diag):
    """Ion force per unit ion mass, magnetic and viscous parts; ``v_d = (mag + visc) / (gamma_AD rho_n)``.

    ``form`` 10 (default, "density inside the operator"), eq. (10):
    ``-(1/(2 mu0 rho_i,a)) sum_b (m_b/rho_i,b)(B_b^2 - B_a^2) dW_ab - rho_i,a sum_b (m_b/rho_i,b) Pi_ab dW_ab``;
    ``form`` 7, eq. (7): ``-(1/(mu0 rho_i,a)) sum_b (m_b/rho_i,b) B_b B_a dW_ab - sum_b m_b Pi_ab dW_ab``.
    ``Pi_ab`` is the ion artificial viscosity of eqs. (8)-(9) with ion densities and the
    ion velocities ``v``; ``c`` the sound speed at the ions. ``alpha_s = beta_s = 0`` skips it.
    ``hinv = 1 / h`` and ``vol = m / rho_i`` per ion (computed once, not per pair).
    ``correct``: divide the magnetic gradient sum by its discrete first moment
    ``-sum_b V_b z_ab dW_ab``, which makes it exact for linear fields (Price 2012, sec. 2.3);
    on a lattice with ``h = 1.2 dz`` the plain M4 gradient is 2.2% too steep.
    ``out_diag`` is ``-d(visc_a)/d(v_a) >= 0``, the self coefficient of the viscous term, for
    its linearised implicit treatment (see :class:`slabsph.physics.twofluid.TwoFluid`).
    ``with_mag`` false skips the magnetic sum (``out_mag`` is left untouched): the second,
    viscous pass of the implicit drift needs only the viscous terms.
    """
    with_visc = alpha_s > 0.0 or beta_s > 0.0
    for a in prange(first, last):
        mag = 0.0
        visc = 0.0
        diag = 0.0
        moment = 0.0
        hinv_a = hinv[a]
        for b in range(lo[a], hi[a]):
            if b == a:
                continue
            dz = z[a] - z[b]
            r = abs(dz)
            if r * hinv_a >= SUPPORT and r * hinv[b] >= SUPPORT:
                continue
            s = 1.0 if dz > 0.0 else -1.0
            dw = _dw_sym(r, hinv_a, hinv[b]) * s
            vol_b = vol[b]
            if with_mag:
                moment -= vol_b * dz * dw
            pi_ab = 0.0
            dpi_dva = 0.0
            if with_visc:
                pi_ab, _, dpi_dva = monaghan_pi_slope(dz, v[a] - v[b], 0.5 * (h[a] + h[b]),
                                                      0.5 * (c[a] + c[b]),
                                                      0.5 * (rho_i[a] + rho_i[b]), alpha_s,
                                                      beta_s, eps)
            if form == 10:
                if with_mag:
                    mag += vol_b * (B[b] * B[b] - B[a] * B[a]) * dw
                visc += vol_b * pi_ab * dw
                diag += vol_b * dpi_dva * dw
            else:
                if with_mag:
                    mag += vol_b * B[b] * B[a] * dw
                visc += m[b] * pi_ab * dw
                diag += m[b] * dpi_dva * dw
        if correct and moment > 0.0:
            mag /= moment
        if form == 10:
            if with_mag:
                out_mag[a] = -0.5 * mag / rho_i[a]
            out_visc[a] = -rho_i[a] * visc
            out_diag[a] = rho_i[a] * diag
        else:
            if with_mag:
                out_mag[a] = -mag / rho_i[a]
            out_visc[a] = -visc
            out_diag[a] = diag


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def induction_kernel(z, hinv, vol, B, v, lo, hi, first, last, correct, out):
    """Eq. (14): ``dB_a/dt = sum_b (m_b / rho_i,b) B_a v_ab dW_ab/dz_a`` (ideal, following the
    ions; ``vol = m / rho_i``, ``hinv = 1 / h``), optionally normalised by the gradient's
    discrete first moment as in :func:`drift_kernel`."""
    for a in prange(first, last):
        acc = 0.0
        moment = 0.0
        hinv_a = hinv[a]
        for b in range(lo[a], hi[a]):
            if b == a:
                continue
            dz = z[a] - z[b]
            r = abs(dz)
            s = 1.0 if dz > 0.0 else -1.0
            dw = _dw_sym(r, hinv_a, hinv[b]) * s
            acc += vol[b] * (v[a] - v[b]) * dw
            moment -= vol[b] * dz * dw
        if correct and moment > 0.0:
            acc /= moment
        out[a] = B[a] * acc


#: Queries per parallel chunk of :func:`neville_interpolate`.
_NEVILLE_CHUNK = 512


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def neville_interpolate(zq, zs, fs, npts, out):
    """Polynomial interpolation of ``fs(zs)`` at ``zq`` through the ``npts`` nearest sorted
    sources (Neville's algorithm, Press et al. 1992 section 3.1), as the paper does for
    the drift velocity at the neutrals. Near the ends the window is shifted inwards.
    Sorted queries are handled in parallel chunks, each searching from the previous
    query's source index.
    """
    ns = zs.shape[0]
    nq = zq.shape[0]
    k = min(npts, ns)
    n_chunks = (nq + _NEVILLE_CHUNK - 1) // _NEVILLE_CHUNK
    for c in prange(n_chunks):
        p = np.empty(k)
        j = 0
        q0 = c * _NEVILLE_CHUNK
        for q in range(q0, min(q0 + _NEVILLE_CHUNK, nq)):
            x = zq[q]
            j = np.searchsorted(zs, x) if q == q0 else search_from(zs, x, j, False)
            start = j - k // 2
            if start < 0:
                start = 0
            if start > ns - k:
                start = ns - k
            for i in range(k):
                p[i] = fs[start + i]
            for level in range(1, k):
                for i in range(k - level):
                    za = zs[start + i]
                    zb = zs[start + i + level]
                    p[i] = ((x - zb) * p[i] + (za - x) * p[i + 1]) / (za - zb)
            out[q] = p[0]
