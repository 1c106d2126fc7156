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

from ..arrays import SERIAL_BELOW
from ..kernels import FASTMATH, NORM_1D, SUPPORT, m4_dshape_masked, m4_shape, m4_shape_masked
from ..neighbours import (NO_SHIFT, search_from, searched_ranges, start_shift, support_reach,
                          window_run)
from .hydro import SWEEP_CHUNK, monaghan_pi_slope
from .ionisation import ion_density_at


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
    """Symmetrised radial gradient ``(dW/dr(r, h_1) + dW/dr(r, h_2)) / 2`` (branch-free, zero
    outside both supports, so that the fixed-offset sums vectorise)."""
    return 0.5 * NORM_1D * (m4_dshape_masked(r * hinv_1) * hinv_1 * hinv_1
                            + m4_dshape_masked(r * hinv_2) * hinv_2 * hinv_2)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _w_sym_masked(r, hinv_1, hinv_2):
    """:func:`_w_sym` for any ``r >= 0``, branch-free (``w = (2-q)_+^3/4 - (1-q)_+^3``)."""
    a1 = max(2.0 - r * hinv_1, 0.0)
    b1 = max(1.0 - r * hinv_1, 0.0)
    a2 = max(2.0 - r * hinv_2, 0.0)
    b2 = max(1.0 - r * hinv_2, 0.0)
    return 0.5 * NORM_1D * ((0.25 * a1 * a1 * a1 - b1 * b1 * b1) * hinv_1
                            + (0.25 * a2 * a2 * a2 - b2 * b2 * b2) * hinv_2)


#: Sources on either side of an ion summed by the window pass of :func:`neutrals_at_targets`
#: (the supports hold about 2.4 neutral spacings): ``s - 4 .. s + 3`` around its first source
#: at or right of it, ``s``. Eight sources fill one AVX-512 vector: the loop over them
#: vectorises (24 -> 13 ns per ion), where the loop over the ions cannot, their sources'
#: loads being gathers, which LLVM does not emit for this CPU (AMD Zen). Where every ion's
#: ``s`` is the same number of places along, those loads are contiguous, and the loop over
#: the ions vectorises instead (:func:`_neutral_window_pass_shifted`, 15 -> 8 ns per ion).
TARGET_WINDOW = 4
#: Targets per parallel chunk of :func:`neutrals_at_targets`.
_TARGET_CHUNK = 128


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _store_neutral_state(t, rho_t, num_v, num_c, den, rho_out, v_out, c_out):
    rho_out[t] = rho_t
    v_out[t] = num_v / den if den > 0.0 else np.nan
    c_out[t] = num_c / den if den > 0.0 else np.nan


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _neutral_window_pass(zt, ht, t0, t1, zs, hinv_s, m, vol, v, c, start, rho_out, v_out,
                         c_out):
    """The sums of :func:`neutrals_at_targets` over the fixed window of the
    ``2 TARGET_WINDOW`` sources ``s - 4 .. s + 3`` around each target's first source at or
    right of it (``s = start[t]``), with the masked kernel (sources outside the supports
    add zero). Not inlined (inlined into the parallel kernel, the loop did not vectorise),
    and with NumPy's error model (no zero-division check in the loop). Its pair sum is
    written out, not :func:`_neutral_pair`: with that call the loop over the sources did
    not vectorise."""
    for t in range(t0, t1):
        zt_ = zt[t]
        hinv_t = 1.0 / ht[t]
        s0 = np.uintp(start[t] - TARGET_WINDOW)
        rho_t = 0.0
        num_v = 0.0
        num_c = 0.0
        den = 0.0
        for d in range(2 * TARGET_WINDOW):
            s = s0 + np.uintp(d)
            w = _w_sym_masked(abs(zt_ - zs[s]), hinv_t, hinv_s[s])
            rho_t += m[s] * w
            wv = vol[s] * w
            den += wv
            num_v += wv * v[s]
            num_c += wv * c[s]
        _store_neutral_state(t, rho_t, num_v, num_c, den, rho_out, v_out, c_out)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _neutral_pair(zt_, hinv_t, s, zs, hinv_s, m, vol, v, c):
    """What source ``s`` adds to the sums of :func:`_neutral_window_pass`: ``(m w, V w,
    V w v, V w c)``."""
    w = _w_sym_masked(abs(zt_ - zs[s]), hinv_t, hinv_s[s])
    wv = vol[s] * w
    return m[s] * w, wv, wv * v[s], wv * c[s]


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _neutral_window_pass_shifted(zt, ht, t0, t1, zs, hinv_s, m, vol, v, c, shift, rho_out,
                                 v_out, c_out):
    """:func:`_neutral_window_pass` of targets whose first source at or right of them is
    ``start[t] = t + shift`` (ions and neutrals that alternate, as in the seed slab): the
    sources' loads are contiguous from target to target, and the loop over the targets
    vectorises (inlined into the parallel kernel, the eight sources written out)."""
    one = np.uintp(1)
    for t in range(t0, t1):
        tu = np.uintp(t)
        zt_ = zt[tu]
        hinv_t = 1.0 / ht[tu]
        s = np.uintp(t + shift - TARGET_WINDOW)
        r0, d0, v0, c0 = _neutral_pair(zt_, hinv_t, s, zs, hinv_s, m, vol, v, c)
        r1, d1, v1, c1 = _neutral_pair(zt_, hinv_t, s + one, zs, hinv_s, m, vol, v, c)
        r2, d2, v2, c2 = _neutral_pair(zt_, hinv_t, s + np.uintp(2), zs, hinv_s, m, vol, v, c)
        r3, d3, v3, c3 = _neutral_pair(zt_, hinv_t, s + np.uintp(3), zs, hinv_s, m, vol, v, c)
        r4, d4, v4, c4 = _neutral_pair(zt_, hinv_t, s + np.uintp(4), zs, hinv_s, m, vol, v, c)
        r5, d5, v5, c5 = _neutral_pair(zt_, hinv_t, s + np.uintp(5), zs, hinv_s, m, vol, v, c)
        r6, d6, v6, c6 = _neutral_pair(zt_, hinv_t, s + np.uintp(6), zs, hinv_s, m, vol, v, c)
        r7, d7, v7, c7 = _neutral_pair(zt_, hinv_t, s + np.uintp(7), zs, hinv_s, m, vol, v, c)
        _store_neutral_state(tu, ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7)),
                             ((v0 + v1) + (v2 + v3)) + ((v4 + v5) + (v6 + v7)),
                             ((c0 + c1) + (c2 + c3)) + ((c4 + c5) + (c6 + c7)),
                             ((d0 + d1) + (d2 + d3)) + ((d4 + d5) + (d6 + d7)),
                             rho_out, v_out, c_out)


@njit(cache=True, fastmath=FASTMATH)
def _neutral_range_sums(zt, ht, t0, t1, zs, hinv_s, m, vol, v, c, lo, hi, rho_out, v_out,
                        c_out):
    """The sums of :func:`neutrals_at_targets` over each target's pair range (one call
    per chunk, as the walks of the neutral sweeps)."""
    for t in range(t0, t1):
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
        _store_neutral_state(t, rho_t, num_v, num_c, den, rho_out, v_out, c_out)


@njit(cache=True, parallel=True)
def neutrals_at_targets(zt, ht, first, last, zs, hs, hinv_s, m, vol, v, c, start, right_reach,
                        left_reach, lo, hi, rho_out, v_out, c_out):
    """The neutral state at the ions, one pass over the ion-neutral pairs
    ``|z_t - z_s| < 2 max(h_t, h_s)``: ``rho_out = sum_s m_s W_ts`` (eq. 3's density at the
    ions) and the Shepard-normalised interpolations ``sum_s V_s f_s W_ts / sum_s V_s W_ts``
    of the velocity and sound speed (:func:`shepard_interpolate`; ``V = m / rho``).
    ``hinv_s`` are the sources' ``1 / h``. Targets without sources get NaN.

    ``start[t]`` is each target's first source at or right of it (as the number-density
    solve of the targets among the sources leaves it). Where a window of 3 or
    :data:`TARGET_WINDOW` sources on either side holds every pair of the targets of a
    chunk, or of all but a few at one end (:func:`slabsph.neighbours.window_run`, with the
    sources' reaches, which go into ``right_reach``, ``left_reach``; checked with contiguous
    loads where the targets' starts are shifted alike), the sums run over
    that fixed window (vectorised over its sources, or over the targets where their starts
    are shifted alike); the other targets find their pair ranges (into ``lo``, ``hi``) and
    sum them.
    """
    support_reach(zs, hs, right_reach, left_reach)
    n_chunks = (last - first + _TARGET_CHUNK - 1) // _TARGET_CHUNK
    for ch in prange(n_chunks):
        t0 = first + ch * _TARGET_CHUNK
        t1 = min(t0 + _TARGET_CHUNK, last)
        # (a width of 3 implies 4 but where the sources end; either fits the 8-source pass)
        p0, p1, _, shift = window_run(zt, ht, zs, right_reach, left_reach, start, t0, t1,
                                      TARGET_WINDOW - 1, TARGET_WINDOW, True)
        if shift == NO_SHIFT:
            _neutral_window_pass(zt, ht, p0, p1, zs, hinv_s, m, vol, v, c, start, rho_out,
                                 v_out, c_out)
        else:
            _neutral_window_pass_shifted(zt, ht, p0, p1, zs, hinv_s, m, vol, v, c, shift,
                                         rho_out, v_out, c_out)
        for r0, r1 in ((t0, p0), (p1, t1)):       # the targets outside the window's run
            if r1 > r0:
                searched_ranges(zt, ht, zs, right_reach, left_reach, r0, r1, lo, hi)
                _neutral_range_sums(zt, ht, r0, r1, zs, hinv_s, m, vol, v, c, lo, hi,
                                    rho_out, v_out, c_out)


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


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _gather_offsets(z, h, w, lo, hi, out):
    """:func:`gather_sum` for the targets ``[lo, hi)`` from themselves and their neighbours
    ``a -+ 1, 2`` (masked kernel: the loop over the targets vectorises)."""
    for a in range(lo, hi):
        au = np.uintp(a)
        zi = z[au]
        hinv_a = 1.0 / h[au]
        acc = w[au]                        # w(0) = 1
        for d in (1, 2):
            off = np.uintp(d)
            acc += (w[au - off] * m4_shape_masked((zi - z[au - off]) * hinv_a)
                    + w[au + off] * m4_shape_masked((z[au + off] - zi) * hinv_a))
        out[au] = NORM_1D * hinv_a * acc


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def gather_sum(z, h, first, last, w, lo, hi, out):
    """``out_a = sum_b w_b W(|z_ab|, h_a)``: the ion summation density of eq. (6) (w = m).
    The targets of a chunk whose ranges reach at most two places (:func:`_offset_run`) sum
    those offsets in a vectorised pass, the others their ranges."""
    n = z.shape[0]
    n_chunks = (last - first + SWEEP_CHUNK - 1) // SWEEP_CHUNK
    for ch in prange(n_chunks):
        i0 = first + ch * SWEEP_CHUNK
        i1 = min(i0 + SWEEP_CHUNK, last)
        lo_v, hi_v = _offset_run(lo, hi, i0, i1, n)
        _gather_offsets(z, h, w, lo_v, hi_v, out)
        for a in range(i0, i1):
            if lo_v <= a < hi_v:
                continue
            acc = 0.0
            hinv_a = 1.0 / h[a]
            for b in range(lo[a], hi[a]):
                q = abs(z[a] - z[b]) * hinv_a
                if q < SUPPORT:
                    acc += w[b] * m4_shape(q)[0]
            out[a] = NORM_1D * hinv_a * acc


@njit(cache=True, inline="always")
def _offset_run(lo, hi, i0, i1, n):
    """``(v0, v1)``: the particles of the chunk ``[i0, i1)`` that a pass over the fixed
    offsets ``-+1, 2`` sums exactly: a run with every pair range ``[lo, hi)`` within two
    places, and two places clear of the array's ends. It is the whole chunk, or, where some
    particles reach farther (at a surface, where the spacing grows), the longer of the runs
    before the first and after the last of them; the others sum their ranges."""
    first_wide = i1
    last_wide = i0 - 1
    for a in range(i0, i1):
        if a - lo[a] > 2 or hi[a] - 1 - a > 2:
            first_wide = min(first_wide, a)
            last_wide = a
    v0, v1 = i0, first_wide
    if i1 - last_wide - 1 > first_wide - i0:
        v0, v1 = last_wide + 1, i1
    v0 = max(v0, 2)
    return v0, max(v0, min(v1, n - 2))


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _drift_pair(a, b, side, z, h, hinv, vol, m, rho_i, B, v, c, form, alpha_s, beta_s, eps,
                with_visc):
    """What ion ``b`` adds to the sums of ion ``a`` in :func:`drift_kernel` (``side =
    sign(z_a - z_b)``): ``(mag, visc, diag, moment)``. All zero outside both supports."""
    dz = z[a] - z[b]
    dw = _dw_sym(side * dz, hinv[a], hinv[b]) * side
    vol_b = vol[b]
    pi_ab = 0.0
    dpi_dva = 0.0
    if with_visc:
        pi_ab, _, dpi_dva = monaghan_pi_slope(dz, v[a] - v[b], 0.5 * (h[a] + h[b]), 0.5 * (c[a] + c[b]),
                                              0.5 * (rho_i[a] + rho_i[b]), alpha_s, beta_s, eps)
    if form == 10:
        return (vol_b * (B[b] * B[b] - B[a] * B[a]) * dw, vol_b * pi_ab * dw,
                vol_b * dpi_dva * dw, -vol_b * dz * dw)
    return vol_b * B[b] * B[a] * dw, m[b] * pi_ab * dw, m[b] * dpi_dva * dw, -vol_b * dz * dw


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _drift_store(a, mag, visc, diag, moment, rho_i, form, correct, with_mag, out_mag, out_visc,
                 out_diag):
    """The outputs of :func:`drift_kernel` for ion ``a`` from its sums."""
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


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _drift_offset(au, d, z, h, hinv, vol, m, rho_i, B, v, c, form, alpha_s, beta_s, eps, with_visc):
    """:func:`_drift_pair` of ion ``au`` from its neighbours ``au -+ d``, summed."""
    off = np.uintp(d)
    ml, vl, dl, mol = _drift_pair(au, au - off, 1.0, z, h, hinv, vol, m, rho_i, B, v, c, form,
                                  alpha_s, beta_s, eps, with_visc)
    mr, vr, dr, mor = _drift_pair(au, au + off, -1.0, z, h, hinv, vol, m, rho_i, B, v, c, form,
                                  alpha_s, beta_s, eps, with_visc)
    return ml + mr, vl + vr, dl + dr, mol + mor


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _drift_offsets(z, h, hinv, vol, m, rho_i, B, v, c, lo, hi, form, alpha_s, beta_s, eps,
                   correct, with_mag, with_visc, out_mag, out_visc, out_diag):
    """:func:`drift_kernel` for the ions ``[lo, hi)`` from the fixed neighbours ``a -+ 1, 2``;
    the loop over the ions vectorises (the offsets written out, see
    :func:`slabsph.physics.hydro._offset_moments`)."""
    for a in range(lo, hi):
        au = np.uintp(a)
        mag, visc, diag, moment = _drift_offset(au, 1, z, h, hinv, vol, m, rho_i, B, v, c, form,
                                                alpha_s, beta_s, eps, with_visc)
        dm, dv_, dd, dmo = _drift_offset(au, 2, z, h, hinv, vol, m, rho_i, B, v, c, form,
                                         alpha_s, beta_s, eps, with_visc)
        _drift_store(au, mag + dm, visc + dv_, diag + dd, moment + dmo, rho_i, form, correct,
                     with_mag, out_mag, out_visc, out_diag)


@njit(cache=True, parallel=True)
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

    Compiled without fast-math flags, like :func:`slabsph.physics.hydro.force_kernel` (a
    bitwise restart needs the same result from compiled and cached code).
    The ions run in fixed chunks. For the two passes of the default form (magnetic only,
    viscous only), the ions of a chunk whose ranges ``[lo, hi)`` reach at most two places
    (:func:`_offset_run`) sum those fixed offsets in a vectorised pass (pairs outside both
    supports add zero); the other ions and forms sum their ranges.
    """
    with_visc = alpha_s > 0.0 or beta_s > 0.0
    n = z.shape[0]
    n_chunks = (last - first + SWEEP_CHUNK - 1) // SWEEP_CHUNK
    for ch in prange(n_chunks):
        i0 = first + ch * SWEEP_CHUNK
        i1 = min(i0 + SWEEP_CHUNK, last)
        # vectorised for the default form's two passes at width 2 (each variant compiled
        # costs a few seconds); other forms and the particles reaching farther sum their
        # ranges
        lo_v = hi_v = i0
        if form == 10 and with_mag != with_visc:
            lo_v, hi_v = _offset_run(lo, hi, i0, i1, n)
            if with_mag:
                _drift_offsets(z, h, hinv, vol, m, rho_i, B, v, c, lo_v, hi_v, 10, alpha_s,
                               beta_s, eps, correct, True, False, out_mag, out_visc, out_diag)
            else:
                _drift_offsets(z, h, hinv, vol, m, rho_i, B, v, c, lo_v, hi_v, 10, alpha_s,
                               beta_s, eps, correct, False, True, out_mag, out_visc, out_diag)
        for a in range(i0, i1):
            if lo_v <= a < hi_v:
                continue
            mag = visc = diag = moment = 0.0
            for b in range(lo[a], hi[a]):
                if b != a:
                    dm, dv_, dd, dmo = _drift_pair(a, b, 1.0 if z[a] > z[b] else -1.0, z, h, hinv,
                                                   vol, m, rho_i, B, v, c, form, alpha_s, beta_s,
                                                   eps, with_visc)
                    mag += dm
                    visc += dv_
                    diag += dd
                    moment += dmo
            _drift_store(a, mag, visc, diag, moment, rho_i, form, correct, with_mag, out_mag,
                         out_visc, out_diag)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _induction_pair(a, b, side, z, hinv, vol, v):
    """What ion ``b`` adds to the sums of ion ``a`` in :func:`induction_kernel` (``side =
    sign(z_a - z_b)``): ``(V_b v_ab dW_ab, -V_b z_ab dW_ab)``, zero outside both supports."""
    dz = z[a] - z[b]
    dw = _dw_sym(side * dz, hinv[a], hinv[b]) * side
    return vol[b] * (v[a] - v[b]) * dw, -vol[b] * dz * dw


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _induction_offsets(z, hinv, vol, B, v, lo, hi, correct, out):
    """:func:`induction_kernel` for the ions ``[lo, hi)`` from the neighbours ``a -+ 1, 2``
    (vectorised, as :func:`_drift_offsets`)."""
    for a in range(lo, hi):
        au = np.uintp(a)
        acc, moment = _induction_pair(au, au - np.uintp(1), 1.0, z, hinv, vol, v)
        for d, side in ((1, -1.0), (2, 1.0), (2, -1.0)):
            b = au + np.uintp(d) if side < 0.0 else au - np.uintp(d)
            da, dm = _induction_pair(au, b, side, z, hinv, vol, v)
            acc += da
            moment += dm
        out[au] = B[au] * (acc / moment if correct and moment > 0.0 else acc)


@njit(cache=True, parallel=True)
def induction_kernel(z, hinv, vol, B, v, lo, hi, first, last, correct, out):
    """Eq. (14): ``dB_a/dt = sum_b (m_b / rho_i,b) B_a v_ab dW_ab/dz_a`` (ideal, following the
    ions; ``vol = m / rho_i``, ``hinv = 1 / h``), optionally normalised by the gradient's
    discrete first moment as in :func:`drift_kernel`. The ions of a chunk whose ranges reach
    at most two places (:func:`_offset_run`) sum those offsets in a vectorised pass, the
    others their ranges."""
    n = z.shape[0]
    n_chunks = (last - first + SWEEP_CHUNK - 1) // SWEEP_CHUNK
    for ch in prange(n_chunks):
        i0 = first + ch * SWEEP_CHUNK
        i1 = min(i0 + SWEEP_CHUNK, last)
        lo_v, hi_v = _offset_run(lo, hi, i0, i1, n)
        _induction_offsets(z, hinv, vol, B, v, lo_v, hi_v, correct, out)
        for a in range(i0, i1):
            if lo_v <= a < hi_v:
                continue
            acc = 0.0
            moment = 0.0
            for b in range(lo[a], hi[a]):
                if b != a:
                    da, dm = _induction_pair(a, b, 1.0 if z[a] > z[b] else -1.0, z, hinv, vol, v)
                    acc += da
                    moment += dm
            out[a] = B[a] * (acc / moment if correct and moment > 0.0 else acc)


#: Queries per parallel chunk of :func:`neville_interpolate`.
_NEVILLE_CHUNK = 128


@njit(cache=True, inline="always")
def _neville4_pass(zq, zs, fs, start, q0, q1, contiguous, shift, out):
    """:func:`neville_interpolate` through 4 points (the default), written out: the loop
    over the queries vectorises. The operations are those of the general tableau.
    ``contiguous`` (a constant): every query's first point is ``start[q] = q + shift``, so
    the points are loaded contiguously, not gathered."""
    for q in range(q0, q1):
        qu = np.uintp(q)
        x = zq[qu]
        s = np.uintp(q + shift) if contiguous else np.uintp(start[qu])
        z0 = zs[s]
        z1 = zs[s + np.uintp(1)]
        z2 = zs[s + np.uintp(2)]
        z3 = zs[s + np.uintp(3)]
        p0 = ((x - z1) * fs[s] + (z0 - x) * fs[s + np.uintp(1)]) / (z0 - z1)
        p1 = ((x - z2) * fs[s + np.uintp(1)] + (z1 - x) * fs[s + np.uintp(2)]) / (z1 - z2)
        p2 = ((x - z3) * fs[s + np.uintp(2)] + (z2 - x) * fs[s + np.uintp(3)]) / (z2 - z3)
        p0 = ((x - z2) * p0 + (z0 - x) * p1) / (z0 - z2)
        p1 = ((x - z3) * p1 + (z1 - x) * p2) / (z1 - z3)
        out[qu] = ((x - z3) * p0 + (z0 - x) * p1) / (z0 - z3)


@njit(cache=True)
def _neville_tableau(zq, zs, fs, start, q0, q1, k, out):
    """:func:`neville_interpolate` through ``k`` points, the tableau of Press et al. (1992,
    section 3.1) per query."""
    p = np.empty(k)
    for q in range(q0, q1):
        x = zq[q]
        s = start[q]
        for i in range(k):
            p[i] = fs[s + i]
        for level in range(1, k):
            for i in range(k - level):
                za = zs[s + i]
                zb = zs[s + i + level]
                p[i] = ((x - zb) * p[i] + (za - x) * p[i + 1]) / (za - zb)
        out[q] = p[0]


@njit(cache=True, parallel=True)
def neville_interpolate(zq, zs, fs, npts, out, start):
    """Polynomial interpolation of ``fs(zs)`` at ``zq`` through the ``npts`` nearest sorted
    sources (Neville's algorithm, Press et al. 1992 section 3.1), as the paper does for
    the drift velocity at the neutrals. Near the ends the window is shifted inwards.
    Sorted queries are handled in parallel chunks, each searching from the previous
    query's source index; ``start`` (int, as long as ``zq``) takes each query's first
    point. Through 4 points the tableau is written out and vectorises, with contiguous
    loads in a chunk whose queries' first points are all the same number of places along.
    """
    ns = zs.shape[0]
    nq = zq.shape[0]
    k = min(npts, ns)
    n_chunks = (nq + _NEVILLE_CHUNK - 1) // _NEVILLE_CHUNK
    for c in prange(n_chunks):
        q0 = c * _NEVILLE_CHUNK
        q1 = min(q0 + _NEVILLE_CHUNK, nq)
        j = 0
        for q in range(q0, q1):
            j = np.searchsorted(zs, zq[q]) if q == q0 else search_from(zs, zq[q], j, False)
            start[q] = min(max(j - k // 2, 0), ns - k)
        if k == 4:
            shift = start_shift(start, q0, q1)
            if shift == NO_SHIFT:
                _neville4_pass(zq, zs, fs, start, q0, q1, False, 0, out)
            else:          # (ions and neutrals that alternate)
                _neville4_pass(zq, zs, fs, start, q0, q1, True, shift, out)
        else:
            _neville_tableau(zq, zs, fs, start, q0, q1, k, out)


# -- per-ion and per-neutral updates of the coupling (fused elementwise passes) -------------
# (each loops on the calling thread below slabsph.arrays.SERIAL_BELOW elements)

@njit(cache=True, inline="always")
def _volume_and_inverse_h_at(s, m, rho, h, vol_out, hinv_out):
    vol_out[s] = m[s] / rho[s]
    hinv_out[s] = 1.0 / h[s]


@njit(cache=True, parallel=True, error_model="numpy")
def volumes_and_inverse_h(m, rho, h, vol_out, hinv_out):
    """The SPH volumes ``V = m / rho`` and ``1 / h`` of the sources of a pair sum."""
    n = m.shape[0]
    if n < SERIAL_BELOW:
        for s in range(n):
            _volume_and_inverse_h_at(s, m, rho, h, vol_out, hinv_out)
    else:
        for s in prange(n):
            _volume_and_inverse_h_at(s, m, rho, h, vol_out, hinv_out)


@njit(cache=True, parallel=True)
def ion_masses_and_field(h, eta, rho_n, law, phi, field_from_flux, rho_i, m, B):
    """The ion density of the ionisation law ``law`` (eq. 4; :attr:`IonisationLaw.params`)
    at the neutral density ``rho_n`` into ``rho_i``; eq. (5) in closed form,
    ``m_a = rho_i,a V_a`` with the number-density volume ``V_a = h_a / eta``; and the field
    the ion's flux gives, ``B_a = phi_a / V_a``; without ``field_from_flux`` (eq. 14
    integrates B) the flux follows the field, ``phi_a = B_a V_a``. (Parallel at any size:
    with the arguments of the seed slab at N = 1e4, its serial loop ran 6x slower than one
    thread's parallel region, 73 against 12 us; on random arrays it ran as fast. Not
    understood.)"""
    for a in prange(h.shape[0]):
        vol = h[a] / eta
        r = ion_density_at(rho_n[a], law)
        rho_i[a] = r
        m[a] = r * vol
        if field_from_flux:
            B[a] = phi[a] / vol
        else:
            phi[a] = B[a] * vol


@njit(cache=True, inline="always")
def _magnetic_drift_at(a, mag, gamma_ad, rho_n, drag, v_d):
    drag[a] = gamma_ad * rho_n[a]
    v_d[a] = mag[a] / drag[a]


@njit(cache=True, parallel=True, error_model="numpy")
def magnetic_drift(mag, gamma_ad, rho_n, drag, v_d):
    """The drift of eq. (10) without the ion viscosity, ``v_d = mag / (gamma_AD rho_n)``;
    ``drag`` takes ``gamma_AD rho_n``."""
    n = mag.shape[0]
    if n < SERIAL_BELOW:
        for a in range(n):
            _magnetic_drift_at(a, mag, gamma_ad, rho_n, drag, v_d)
    else:
        for a in prange(n):
            _magnetic_drift_at(a, mag, gamma_ad, rho_n, drag, v_d)


@njit(cache=True, inline="always")
def _implicit_viscous_drift_at(a, mag, visc, diag, drag, v_d):
    v_d[a] = (mag[a] + visc[a] + diag[a] * v_d[a]) / (drag[a] + diag[a])


@njit(cache=True, parallel=True, error_model="numpy")
def implicit_viscous_drift(mag, visc, diag, drag, v_d):
    """The drift with the ion viscosity's self term implicit,
    ``v_d = (mag + visc(v*) + D v*) / (gamma_AD rho_n + D)``, from the predictor ``v* = v_d``."""
    n = mag.shape[0]
    if n < SERIAL_BELOW:
        for a in range(n):
            _implicit_viscous_drift_at(a, mag, visc, diag, drag, v_d)
    else:
        for a in prange(n):
            _implicit_viscous_drift_at(a, mag, visc, diag, drag, v_d)


@njit(cache=True, inline="always")
def _drag_and_heating_at(k, gamma_ad, rho, law, v_d, rho_i, a_drag, heat_ad):
    r = ion_density_at(rho[k], law)
    rho_i[k] = r
    g = gamma_ad * r
    a_drag[k] = g * v_d[k]
    heat_ad[k] = g * (v_d[k] * v_d[k])


@njit(cache=True, parallel=True, error_model="numpy")
def drag_and_heating(gamma_ad, rho, law, v_d, rho_i, a_drag, heat_ad):
    """The neutrals' ion density of the ionisation law ``law`` (eq. 4;
    :attr:`IonisationLaw.params`) at their density ``rho`` into ``rho_i``, their drag
    acceleration ``gamma_AD rho_i v_d`` (eq. 11) and ambipolar heating ``gamma_AD rho_i v_d^2``
    (eq. 28)."""
    n = v_d.shape[0]
    if n < SERIAL_BELOW:
        for k in range(n):
            _drag_and_heating_at(k, gamma_ad, rho, law, v_d, rho_i, a_drag, heat_ad)
    else:
        for k in prange(n):
            _drag_and_heating_at(k, gamma_ad, rho, law, v_d, rho_i, a_drag, heat_ad)
