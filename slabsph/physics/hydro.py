"""Neutral-gas SPH: summation density with adaptive h, pressure force, viscosity, energy.

The inputs are *extended*: the real particles, sorted by ``z``, occupy ``[first, last)``
and ghost copies (periodic images or mirror images, built by :mod:`slabsph.boundary`)
sit on either side. The neighbours are found in the sorted array itself (no neighbour
lists). Both the density solve and the force sweep gather each particle's own sums, in
fixed chunks of :data:`SWEEP_CHUNK` particles, so they have no write conflicts in their
``prange`` loops and give the same answer on any number of threads.

In 1D the neighbour number is nearly constant, so a chunk's neighbours usually all lie
within a few places in index (:data:`MAX_OFFSET`): such a chunk takes a vectorised pass
that sums a fixed number of offsets ``j = i -+ 1 .. width`` with a branch-free masked
kernel (neighbours outside the support add zero); other chunks, the particles at the ends
of the array and the few the density solve leaves unconverged walk outward over their
neighbours one by one. The two parallel sweeps are compiled without fast-math flags, so
their vectorised passes are IEEE-exact per particle: with reassociation allowed, a process
that compiled them and one that loaded them from Numba's cache gave results that differed
at round-off, which broke bitwise restarts. The scalar walks use
:data:`slabsph.kernels.FASTMATH` (reassociation and FMA contraction, NaN-safe), the force
walks without the contraction, for the same reason.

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

from .. import vecmath
from ..arrays import range_max
from ..kernels import (FASTMATH, FASTMATH_NO_FMA, NORM_1D, SUPPORT, h_terms_from_moments,
                       m4_dshape_masked, m4_h_moments, m4_h_moments_masked)
from ..neighbours import offsets_cover
from .eos import pressure_and_sound_speed_at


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


#: Real particles per chunk of the offset sweeps (:func:`density_h_kernel`,
#: :func:`force_kernel`); fixed, so that the result is the same on any number of threads.
SWEEP_CHUNK = 256
#: Widest neighbour offset of the vectorised sweeps (compiled for widths 2 and 3, inlined
#: into the parallel kernels, where LLVM vectorises them; each width adds some 3 s to a cold
#: compile): a chunk whose neighbours lie farther away in index walks
#: each particle's neighbours instead. With eta = 1.2 (support 2.4 spacings) the width is 2
#: where the spacing is regular and 3 where it varies.
MAX_OFFSET = 3
#: Vectorised passes of the density solve before the particles still pending walk: a first
#: solve from rough guesses (1% off) needs two Halley iterations for most particles.
VECTOR_PASSES = 2


@njit(cache=True, inline="always")
def _offset_range(z, h, h_first, i0, i1, mutual, right_reach, left_reach, own_reach=False):
    """``(lo, hi, width)``: the narrowest offset width from 2 to :data:`MAX_OFFSET` that holds
    every neighbour of the particles ``[lo, hi)``, the part of the chunk ``[i0, i1)`` away from
    the ends of the array by more than the width (:func:`slabsph.neighbours.offsets_cover`),
    or ``(i0, i0, 0)`` if none does."""
    n = z.shape[0]
    for width in range(2, MAX_OFFSET + 1):
        lo = max(i0, width + 1)
        hi = max(lo, min(i1, n - width - 1))
        if offsets_cover(z, h, h_first, lo, hi, width, mutual, right_reach, left_reach,
                         own_reach):
            return lo, hi, width
    return i0, i0, 0


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _moments_at_offset(iu, d, zi, vi, hinv, z, m, v):
    """The moments of :func:`slabsph.kernels.m4_h_moments_masked` of particle ``iu`` from its
    neighbours ``iu -+ d``, weighted as in :func:`_density_sums` and summed."""
    off = np.uintp(d)
    jl = iu - off
    w, x1, x2, x3, y0, y1, y2 = m4_h_moments_masked((zi - z[jl]) * hinv)
    jr = iu + off
    wr, x1r, x2r, x3r, y0r, y1r, y2r = m4_h_moments_masked((z[jr] - zi) * hinv)
    ml = m[jl]
    mr = m[jr]
    mvl = ml * (vi - v[jl])                     # sign(z_ij) = +1
    mvr = mr * (vi - v[jr])                     # sign(z_ij) = -1
    return (ml * w + mr * wr, ml * x1 + mr * x1r, ml * x2 + mr * x2r, ml * x3 + mr * x3r,
            mvl * y0 - mvr * y0r, mvl * y1 - mvr * y1r, mvl * y2 - mvr * y2r)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _offset_moments(z, m, v, iu, hinv, width):
    """The moment sums of :func:`_density_sums` of particle ``iu`` over the fixed offsets
    ``j = i -+ 1 .. width`` (masked kernel: neighbours outside the support add zero). With a
    constant ``width`` (2 or 3) the offsets unroll into straight-line code and the loop over
    particles that calls this vectorises."""
    zi = z[iu]
    vi = v[iu]
    a0, a1, a2, a3, b0, b1, b2 = _moments_at_offset(iu, 1, zi, vi, hinv, z, m, v)
    a0 += m[iu]            # w(0) = 1; the self term has no other moment
    for d in (2, 3):        # unrolled, the offsets beyond the constant width dead
        if d <= width:
            c0, c1, c2, c3, e0, e1, e2 = _moments_at_offset(iu, d, zi, vi, hinv, z, m, v)
            a0 += c0
            a1 += c1
            a2 += c2
            a3 += c3
            b0 += e0
            b1 += e1
            b2 += e2
    return h_terms_from_moments(a0, a1, a2, a3, b0, b1, b2)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _halley_h(hi, hinv, eta_m, s_w, s_h, s_hh):
    """Halley's update of ``h`` for the root of ``f(h) = rho(h) - eta m / h`` from the sums
    at ``hi`` (Newton where Halley's denominator fails, a fixed-point step where ``f' <= 0``),
    kept within a factor of 2 of ``hi``."""
    rho_s = NORM_1D * hinv * s_w
    drho_dh = -NORM_1D * hinv * hinv * s_h
    d2rho = NORM_1D * hinv * hinv * hinv * s_hh
    target = eta_m * hinv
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
    return min(max(hnew, 0.5 * hi), 2.0 * hi)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _store_solution(k, hi, hinv, step, s_w, s_h, s_hh, s_hhh, s_v, s_vh, s_vhh,
                    h, rho, omega, divv, active=True):
    """Carry the sums of the last walk (at ``hi``) to ``hi + step`` by their Taylor series to
    second order in ``x = step / hi`` and store ``h, rho, Omega, div v`` of real particle ``k``."""
    x = step * hinv
    c1 = NORM_1D * hinv
    rho_new = c1 * (s_w - x * (s_h - 0.5 * x * s_hh))
    drho_new = -c1 * hinv * (s_h - x * (s_hh - 0.5 * x * s_hhh))
    s_div = c1 * hinv * (s_v - x * (s_vh - 0.5 * x * s_vhh))
    h_new = hi + step
    om_rho = rho_new + h_new * drho_new          # Omega rho, one division for both:
    inv = 1.0 / (om_rho * rho_new)
    if active:
        h[k] = h_new
        rho[k] = rho_new
        omega[k] = om_rho * om_rho * inv
        divv[k] = -s_div * rho_new * inv


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _solve_offsets(z, m, v, first, lo, hi, eta, accept, width, n_pass, h, rho, omega, divv,
                   n_iter):
    """Pass ``n_pass`` (1, 2, ..) of the vectorised h-solve over real particles ``[lo, hi)``,
    summing the fixed offsets ``-+1 .. width`` (:func:`_offset_moments`). It takes the
    particles the passes before left pending (``n_iter = 1 - n_pass``: all on the first
    pass, which expects ``n_iter = 0``), each at its current ``h``: where the Halley
    correction is below ``accept h`` the solution is stored and ``n_iter = n_pass``, else
    ``h`` takes the Halley step and ``n_iter = -n_pass`` (pending; the next pass or the walks
    of :func:`_solve_walk` go on from there). The others are left as they are."""
    for i in range(lo, hi):
        iu = np.uintp(i)
        k = iu - np.uintp(first)
        active = n_iter[k] == 1 - n_pass
        hk = h[k]
        hinv = 1.0 / hk
        s_w, s_h, s_hh, s_hhh, s_v, s_vh, s_vhh = _offset_moments(z, m, v, iu, hinv, width)
        step = _halley_h(hk, hinv, eta * m[iu], s_w, s_h, s_hh) - hk
        ok = abs(step) < accept * hk
        _store_solution(k, hk, hinv, step, s_w, s_h, s_hh, s_hhh, s_v, s_vh, s_vhh,
                        h, rho, omega, divv, active)
        if active:
            n_iter[k] = n_pass if ok else -n_pass


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _solve_walk(z, m, v, i, k, eta, accept, max_iter, walks_before, h, rho, omega, divv,
                n_iter):
    """The h-solve of particle ``i`` (real index ``k``) from its guess ``h[k]`` by Halley walks
    over its neighbours (:func:`_density_sums`), after ``walks_before`` (counted in ``n_iter``
    and against ``max_iter``); returns whether it converged."""
    hi = h[k]
    eta_m = eta * m[i]
    it = walks_before
    converged = False
    s_w = s_h = s_hh = s_hhh = s_v = s_vh = s_vhh = step = 0.0
    hinv = 1.0 / hi
    while it < max_iter:
        hinv = 1.0 / hi
        s_w, s_h, s_hh, s_hhh, s_v, s_vh, s_vhh = _density_sums(i, z, m, v, hinv)
        it += 1
        step = _halley_h(hi, hinv, eta_m, s_w, s_h, s_hh) - hi
        if abs(step) < accept * hi:
            converged = True
            break
        hi += step
    if not converged:
        step = 0.0
    _store_solution(k, hi, hinv, step, s_w, s_h, s_hh, s_hhh, s_v, s_vh, s_vhh,
                    h, rho, omega, divv)
    n_iter[k] = it if converged else -1
    return converged


@njit(cache=True, fastmath=FASTMATH)
def _solve_walks(z, m, v, first, i0, i1, eta, accept, max_iter, h, rho, omega, divv, n_iter):
    """:func:`_solve_walk` of the particles of the chunk ``[i0, i1)`` still pending
    (``n_iter <= 0``, after ``-n_iter`` vectorised passes); returns how many failed. One
    call per chunk, for the reasons of :func:`_forces_walks`."""
    bad = 0
    for i in range(i0, i1):
        k = i - first
        if n_iter[k] <= 0:
            if not _solve_walk(z, m, v, i, k, eta, accept, max_iter, -n_iter[k], h, rho, omega,
                               divv, n_iter):
                bad += 1
    return bad


@njit(cache=True, inline="always")
def predicted_h(h, divv, dt):
    """The density solve's initial guess after a step of ``dt``: ``h exp(dt div v)`` to first
    order (``dh/dt = h div v``, as ``h rho`` is constant per particle in 1D, eq. 3), kept
    within a factor of 2."""
    f = 1.0 + dt * divv
    return h * min(max(f, 0.5), 2.0)


@njit(cache=True, parallel=True)
def density_h_kernel(z, m, v, first, last, eta, tol, max_iter, h, rho, omega, divv, n_iter,
                     guess_dt=0.0, pressure=None):
    """Solve ``rho_i = sum_j m_j W(z_ij, h_i)`` with ``h_i = eta m_i / rho_i`` (eq. 3).

    ``z, m, v`` are extended (ghosts included) with the real particles in ``[first, last)``;
    the outputs are indexed by real particle (``i - first``). ``h`` holds the initial
    guesses on entry and the solution on exit; with ``guess_dt > 0`` each chunk first
    advances its guesses over that step with the ``div v`` on entry (:func:`predicted_h`).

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

    The particles run in fixed chunks of :data:`SWEEP_CHUNK`. In a chunk whose neighbours
    are at most :data:`MAX_OFFSET` places away at the current guesses (:func:`_offset_range`)
    the first :data:`VECTOR_PASSES` Halley iterations are vectorised passes over that fixed
    number of offsets with the masked kernel (:func:`_solve_offsets`); only the particles
    they leave unconverged, those at the ends of the array and those of wider chunks walk
    one by one (:func:`_solve_walk`). ``n_iter`` counts the passes and walks (-1: no
    convergence). Returns the number of particles that failed and the largest ``h`` (NaN
    if any is NaN; found chunk by chunk, while the chunk's ``h`` are in cache).

    ``pressure``, if given, is the tuple of :func:`_pressure_terms_range`'s arguments after
    ``rho, omega, h``: each chunk's pressure terms follow its density solve, while its
    ``rho, omega, h`` are in cache. (As a pass of their own they read and wrote nine arrays
    in memory. At N = 1e6 on 2 threads they added 2.36 ms to the solve, here 1.45 ms; on 1
    thread, where the divisions and the square root bound them, 2.95 ms and here 3.37 ms.)
    """
    accept = 0.5 * tol ** (1.0 / 3.0)
    n_chunks = (last - first + SWEEP_CHUNK - 1) // SWEEP_CHUNK
    # (np.empty and explicit loops: np.zeros and .sum() would be parallel regions of their own)
    failed = np.empty(max(n_chunks, 1), dtype=np.int64)
    h_max = np.empty(max(n_chunks, 1))
    if pressure is not None:       # (a parallel loop takes no tuple made in its function)
        (u, gamma, isothermal, cs2_iso, ideal_mhd, b_per_rho, B, p_ext, p, c, p_force, p_gas,
         hinv, gas_term) = pressure
    for ch in prange(n_chunks):
        i0 = first + ch * SWEEP_CHUNK
        i1 = min(i0 + SWEEP_CHUNK, last)
        for i in range(i0, i1):
            n_iter[i - first] = 0
        if guess_dt > 0.0:
            for k_ in range(i0 - first, i1 - first):
                k = np.uintp(k_)   # unsigned, as the sweep's other loops: no wrap-around test
                h[k] = predicted_h(h[k], divv[k], guess_dt)
        for n_pass in range(1, VECTOR_PASSES + 1):
            lo, hi, width = _offset_range(z, h, first, i0, i1, False, z, z)
            if width == 2:
                _solve_offsets(z, m, v, first, lo, hi, eta, accept, 2, n_pass, h, rho, omega,
                               divv, n_iter)
            elif width == 3:
                _solve_offsets(z, m, v, first, lo, hi, eta, accept, 3, n_pass, h, rho, omega,
                               divv, n_iter)
            else:
                break
            pending = 0
            for i in range(lo, hi):
                pending += 1 if n_iter[i - first] == -n_pass else 0
            if pending == 0:
                break
        failed[ch] = _solve_walks(z, m, v, first, i0, i1, eta, accept, max_iter, h, rho, omega,
                                  divv, n_iter)
        h_max[ch] = range_max(h, i0 - first, i1 - first)
        if pressure is not None:
            _pressure_terms_range(i0 - first, i1 - first, rho, omega, h, u, gamma, isothermal,
                                  cs2_iso, ideal_mhd, b_per_rho, B, p_ext, p, c, p_force, p_gas,
                                  hinv, gas_term)
    total = 0
    for ch in range(n_chunks):
        total += failed[ch]
    return total, range_max(h_max, 0, n_chunks)


@njit(cache=True, inline="always")
def _pressure_terms_at(i, rho, u, omega, h, gamma, isothermal, cs2_iso, ideal_mhd, b_per_rho, B,
                       p_ext, p, c, hinv):
    """Particle ``i`` of :func:`_pressure_terms_range`: stores ``p, c, B, 1/h`` and returns the
    momentum and first-law terms."""
    p_i, c[i] = pressure_and_sound_speed_at(rho[i], u[i], gamma, isothermal, cs2_iso)
    p[i] = p_i
    inv = 1.0 / (omega[i] * rho[i] * rho[i])
    p_mag = 0.0
    if ideal_mhd:
        b = b_per_rho[i] * rho[i]
        B[i] = b
        p_mag = 0.5 * b * b
    hinv[i] = 1.0 / h[i]
    return (p_i + p_mag - p_ext) * inv, p_i * inv


@njit(cache=True, inline="always")
def _pressure_terms_range(i0, i1, rho, omega, h, u, gamma, isothermal, cs2_iso, ideal_mhd,
                          b_per_rho, B, p_ext, p, c, p_force_term, p_gas_term, hinv, gas_term):
    """What the force sweep needs of the particles ``[i0, i1)``, once their densities are
    known: ``p`` and ``c`` (:func:`slabsph.physics.eos.pressure_and_sound_speed_at`), the
    frozen-in field ``B = (B/rho) rho`` (``ideal_mhd``, which implies ``gas_term``),
    ``(p + B^2/2 - P_ext) / (Omega rho^2)`` (momentum, eq. 12), ``p / (Omega rho^2)`` (first
    law; written ``gas_term``, else it is the first, and ``p_gas_term`` is not touched) and
    ``1 / h``. Part of :func:`density_h_kernel`'s sweep.

    One loop per case (:func:`_pressure_loops`, once per equation of state), each with its
    flags constant: inside the density sweep LLVM did not split the loop by case itself,
    and the loop computed both equations of state (two square roots: 3.7 ns per particle
    against 2.0 at N = 1e5 on 1 thread; the divisions and square roots bound it)."""
    if isothermal:
        _pressure_loops(i0, i1, rho, omega, h, u, gamma, True, cs2_iso, ideal_mhd, b_per_rho,
                        B, p_ext, p, c, p_force_term, p_gas_term, hinv, gas_term)
    else:
        _pressure_loops(i0, i1, rho, omega, h, u, gamma, False, cs2_iso, ideal_mhd, b_per_rho,
                        B, p_ext, p, c, p_force_term, p_gas_term, hinv, gas_term)


@njit(cache=True, inline="always")
def _pressure_loops(i0, i1, rho, omega, h, u, gamma, isothermal, cs2_iso, ideal_mhd, b_per_rho,
                    B, p_ext, p, c, p_force_term, p_gas_term, hinv, gas_term):
    """:func:`_pressure_terms_range` for one equation of state (``isothermal`` a constant).

    Not one loop with conditions on the stores: LLVM checks at run time that the arrays a
    vectorised loop stores to do not overlap those it reads, over the whole loop's range,
    whether the store happens or not, and runs its scalar version where they may."""
    # (unsigned indices: no wrap-around test of a negative index, so the loops vectorise)
    if ideal_mhd:                  # (then gas_term too)
        for i_ in range(i0, i1):
            i = np.uintp(i_)
            p_force_term[i], p_gas_term[i] = _pressure_terms_at(
                i, rho, u, omega, h, gamma, isothermal, cs2_iso, True, b_per_rho, B, p_ext, p,
                c, hinv)
    elif gas_term:
        for i_ in range(i0, i1):
            i = np.uintp(i_)
            p_force_term[i], p_gas_term[i] = _pressure_terms_at(
                i, rho, u, omega, h, gamma, isothermal, cs2_iso, False, b_per_rho, B, p_ext, p,
                c, hinv)
    else:
        for i_ in range(i0, i1):
            i = np.uintp(i_)
            p_force_term[i] = _pressure_terms_at(
                i, rho, u, omega, h, gamma, isothermal, cs2_iso, False, b_per_rho, B, p_ext, p,
                c, hinv)[0]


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


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _pair_rates(dz, side, hinv_i, hinv_j, hbar, cbar, rhobar, alpha_ij, beta_over_alpha, eps,
                dv, mj, pti, ptj, pgi):
    """What neighbour ``j`` gives particle ``i``: ``(m_j dv_i/dt, m_j du_i/dt, mu_ij)`` of
    eq. (12) and the energy equation, with ``dz = z_i - z_j``, ``side = sign(dz)``,
    ``pt = (p + B^2/2 - P_ext)/(Omega rho^2)``, ``pg = p/(Omega rho^2)`` and Monaghan's
    viscosity (eqs. 8-9). Branch-free: a pair outside both supports gives zeros."""
    r = side * dz
    qi = r * hinv_i
    qj = r * hinv_j
    fi = NORM_1D * hinv_i * hinv_i * m4_dshape_masked(qi)      # dW/dr (h_i) <= 0
    fj = NORM_1D * hinv_j * hinv_j * m4_dshape_masked(qj)
    visc, mu = monaghan_pi(dz, dv, hbar, cbar, rhobar, alpha_ij, beta_over_alpha * alpha_ij, eps)
    half_visc = 0.5 * visc * (fi + fj)
    pair = pti * fi + ptj * fj + half_visc
    mu = mu if min(qi, qj) < SUPPORT else 0.0
    return -side * mj * pair, side * mj * dv * (pgi * fi + 0.5 * half_visc), mu


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _neighbour_rates(i, j, side, z, v, m, h, hinv, rho, c, alpha, pt, pg, beta_over_alpha, eps):
    """:func:`_pair_rates` of extended particles ``i`` and ``j`` (``side = sign(z_i - z_j)``)."""
    return _pair_rates(z[i] - z[j], side, hinv[i], hinv[j], 0.5 * (h[i] + h[j]), 0.5 * (c[i] + c[j]),
                       0.5 * (rho[i] + rho[j]), 0.5 * (alpha[i] + alpha[j]), beta_over_alpha, eps,
                       v[i] - v[j], m[j], pt[i], pt[j], pg[i])


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _offset_rates(iu, d, z, v, m, h, hinv, rho, c, alpha, pt, pg, beta_over_alpha, eps):
    """:func:`_neighbour_rates` of particle ``iu`` from its neighbours ``iu -+ d``, summed."""
    off = np.uintp(d)
    a_l, du_l, mu_l = _neighbour_rates(iu, iu - off, 1.0, z, v, m, h, hinv, rho, c, alpha, pt, pg,
                                       beta_over_alpha, eps)
    a_r, du_r, mu_r = _neighbour_rates(iu, iu + off, -1.0, z, v, m, h, hinv, rho, c, alpha, pt, pg,
                                       beta_over_alpha, eps)
    return a_l + a_r, du_l + du_r, max(mu_l, mu_r)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _forces_offsets(z, v, m, h, hinv, rho, c, alpha, pt, pg, beta_over_alpha, eps, first, lo, hi,
                    width, acc, dudt, mu_max):
    """The rates of the particles ``[lo, hi)`` from their neighbours at the fixed offsets
    ``-+1 .. width``. With a constant ``width`` (2 or 3) the offsets unroll into straight-line
    code and the loop over the particles vectorises (an offset loop of 4 would not unroll)."""
    for i in range(lo, hi):
        iu = np.uintp(i)
        a, du, mumax = _offset_rates(iu, 1, z, v, m, h, hinv, rho, c, alpha, pt, pg,
                                     beta_over_alpha, eps)
        # written out: with a loop over the offsets (2, 3) the width-3 pass did not
        # vectorise (7x slower per particle than width 2; it runs where the spacing varies)
        da, ddu, mu = _offset_rates(iu, 2, z, v, m, h, hinv, rho, c, alpha, pt, pg,
                                    beta_over_alpha, eps)
        a += da
        du += ddu
        mumax = max(mumax, mu)
        if width == 3:
            da, ddu, mu = _offset_rates(iu, 3, z, v, m, h, hinv, rho, c, alpha, pt, pg,
                                        beta_over_alpha, eps)
            a += da
            du += ddu
            mumax = max(mumax, mu)
        k = iu - np.uintp(first)
        acc[k] = a
        dudt[k] = du
        mu_max[k] = mumax


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _forces_walk(z, v, m, h, hinv, rho, c, alpha, pt, pg, right_reach, left_reach, own_reach,
                 beta_over_alpha, eps, i, k, acc, dudt, mu_max):
    """The rates of particle ``i`` (real index ``k``) from a walk outward over its neighbours,
    each way until neither its support nor any farther particle's reaches it (``own_reach``:
    each particle's support end is its reach, :func:`slabsph.neighbours.supports_in_order`)."""
    n = z.shape[0]
    zi = z[i]
    radius = SUPPORT * h[i]
    a = du = mumax = 0.0
    j = i - 1
    while j >= 0 and not (zi - z[j] >= radius
                          and (z[j] + SUPPORT * h[j] if own_reach else right_reach[j]) <= zi):
        da, ddu, mu = _neighbour_rates(i, j, 1.0, z, v, m, h, hinv, rho, c, alpha, pt, pg,
                                       beta_over_alpha, eps)
        a += da
        du += ddu
        mumax = max(mumax, mu)
        j -= 1
    j = i + 1
    while j < n and not (z[j] - zi >= radius
                         and (z[j] - SUPPORT * h[j] if own_reach else left_reach[j]) >= zi):
        da, ddu, mu = _neighbour_rates(i, j, -1.0, z, v, m, h, hinv, rho, c, alpha, pt, pg,
                                       beta_over_alpha, eps)
        a += da
        du += ddu
        mumax = max(mumax, mu)
        j += 1
    acc[k] = a
    dudt[k] = du
    mu_max[k] = mumax


@njit(cache=True, fastmath=FASTMATH_NO_FMA)
def _forces_walks(z, v, m, h, hinv, rho, c, alpha, pt, pg, right_reach, left_reach, own_reach,
                  beta_over_alpha, eps, first, i0, i1, lo, hi, acc, dudt, mu_max):
    """:func:`_forces_walk` of the particles of the chunk ``[i0, i1)`` outside its vectorised
    part ``[lo, hi)``. One call per chunk: a call per particle costs more than its walk
    (array arguments are reference-counted), and inlined into :func:`force_kernel` the
    walks stop LLVM from vectorising its offset pass. No FMA contraction
    (:data:`slabsph.kernels.FASTMATH_NO_FMA`): compiled and cached code then agree."""
    for i in range(i0, i1):
        if i < lo or i >= hi:
            _forces_walk(z, v, m, h, hinv, rho, c, alpha, pt, pg, right_reach, left_reach,
                         own_reach, beta_over_alpha, eps, i, i - first, acc, dudt, mu_max)


@njit(cache=True, parallel=True)
def force_kernel(z, v, m, h, hinv, rho, c, alpha, p_force_term, p_gas_term, right_reach,
                 left_reach, own_reach, beta_over_alpha, eps, first, last, acc, dudt, mu_max):
    """Pressure + viscous acceleration (eq. 12) and adiabatic + viscous du/dt of each particle.

    Extended inputs (ghosts included, sorted; real particles in ``[first, last)``):
    ``p_force_term = (p + B^2/2 - P_ext) / (Omega rho^2)`` pushes (gas + magnetic, minus a
    constant external pressure at a free surface); ``p_gas_term = p / (Omega rho^2)`` enters
    the first law; ``hinv = 1 / h``; ``right_reach, left_reach`` are the running reaches of
    the supports (:func:`slabsph.neighbours.support_reach`), not read ``own_reach``, where
    each support's end is its reach (:func:`slabsph.neighbours.supports_in_order`). Outputs (``acc``, ``dudt``,
    ``mu_max``) are indexed by real particle (``i - first``).

    Each particle gathers its own rates from every pair with ``|z_ij| < 2 max(h_i, h_j)``,
    so there are no write conflicts and the result is the same on any number of threads.
    The particles run in fixed chunks of :data:`SWEEP_CHUNK`: in a chunk whose pairs are at
    most :data:`MAX_OFFSET` places apart (:func:`_offset_range`) a vectorised pass sums a
    fixed number of offsets with the masked kernel (:func:`_forces_offsets`); the particles
    of wider chunks and those at the ends of the array walk (:func:`_forces_walk`).
    """
    n_chunks = (last - first + SWEEP_CHUNK - 1) // SWEEP_CHUNK
    for ch in prange(n_chunks):
        i0 = first + ch * SWEEP_CHUNK
        i1 = min(i0 + SWEEP_CHUNK, last)
        if own_reach:               # (a constant in each copy: no reach arrays read)
            lo, hi, width = _offset_range(z, h, 0, i0, i1, True, right_reach, left_reach, True)
        else:
            lo, hi, width = _offset_range(z, h, 0, i0, i1, True, right_reach, left_reach, False)
        if width == 2:
            _forces_offsets(z, v, m, h, hinv, rho, c, alpha, p_force_term, p_gas_term,
                            beta_over_alpha, eps, first, lo, hi, 2, acc, dudt, mu_max)
        elif width == 3:
            _forces_offsets(z, v, m, h, hinv, rho, c, alpha, p_force_term, p_gas_term,
                            beta_over_alpha, eps, first, lo, hi, 3, acc, dudt, mu_max)
        _forces_walks(z, v, m, h, hinv, rho, c, alpha, p_force_term, p_gas_term, right_reach,
                      left_reach, own_reach, beta_over_alpha, eps, first, i0, i1, lo, hi, acc,
                      dudt, mu_max)


@njit(cache=True, inline="always")
def switched_alpha(alpha, divv, divv_old, h, hinv, c, dt, inv_dt, have_history, scheme,
                   alpha_max, alpha_min, decay):
    """One particle's viscosity ``alpha`` advanced over ``dt`` (``hinv = 1/h``, ``inv_dt =
    1/dt``, 0 for ``dt = 0``: multiplications, as divisions cost a loop more than anything
    else in it; callers compile with :data:`slabsph.vecmath.CALLER_FASTMATH`).

    ``scheme`` 1: Morris & Monaghan (1997), ``dalpha/dt = -(alpha - alpha_min)/tau
    + max(-div v, 0)(alpha_max - alpha)`` integrated exactly for frozen coefficients.
    ``scheme`` 2: Cullen & Dehnen (2010), ``alpha_loc = alpha_max A / (A + c^2/(2h)^2)`` with
    ``A = max(-d(div v)/dt, 0)`` from time differencing; alpha jumps up to ``alpha_loc`` and
    otherwise decays towards it on ``tau = h / (decay c)``. ``tau`` uses the local sound speed.
    """
    inv_tau = decay * c * hinv             # 1 / tau; 0 (no decay) where c = 0
    if scheme == 1:
        src = max(-divv, 0.0)
        rate = inv_tau + src
        eq = (alpha_min * inv_tau + src * alpha_max) / rate if rate > 0.0 else alpha
        a = eq + (alpha - eq) * vecmath.exp(-rate * dt)
    else:
        a_src = 0.0
        if have_history and dt > 0.0:
            a_src = max(-(divv - divv_old) * inv_dt, 0.0)
        # shocks also show up as strong convergence: keep alpha high where div v << 0
        hs = 2.0 * h
        loc = alpha_max * hs * hs * a_src / (hs * hs * a_src + c * c) if a_src > 0.0 else 0.0
        if loc < alpha_min:
            loc = alpha_min
        if alpha < loc:
            a = loc
        else:
            a = loc + (alpha - loc) * vecmath.exp(-dt * inv_tau)
    if a < alpha_min:
        a = alpha_min
    if a > alpha_max:
        a = alpha_max
    return a
