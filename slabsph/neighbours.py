"""Neighbour search on z-sorted particles (the 1D "cell list" is the sorted order itself).

Every pair loop of slabsph runs over contiguous index ranges of a sorted array, found
here once per sweep with searches that gallop from the previous target's result (binary
searches where that does not help): O(N log N) worst case, about O(N) for sorted targets,
no tree, no lists.

* :func:`pair_ranges` -- for target particles (z_t, h_t) and sorted sources (z_s, h_s), the
  range of sources with ``|z_t - z_s| < 2 max(h_t, h_s)`` (gather *and* scatter), so
  symmetrised-kernel sums and pairwise forces see every interacting pair;
* :func:`number_density_h` -- smoothing lengths that keep a fixed neighbour number,
  ``h = eta / n(h)`` with ``n = sum_s W(z_t - z_s, h)`` (Newton iteration), used for the
  ions and for the cross-species smoothing lengths (SPEC section 3);
* :func:`support_reach` -- the running reach of the kernel supports, which bounds the
  outward neighbour walks of the pair loops;
* :func:`offsets_cover` -- whether a fixed number of index offsets holds every neighbour of
  a chunk of particles, the width of the vectorised offset sweeps.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .arrays import SERIAL_BELOW, balanced_chunks, chunk_bounds
from .kernels import FASTMATH, NORM_1D, SUPPORT, m4_h_moments_masked, m4_h_terms


#: Targets per parallel chunk of :func:`pair_ranges` (each chunk walks its targets in order).
_CHUNK = 512
#: Targets per parallel chunk of :func:`number_density_h`: smaller, as a chunk whose window
#: reaches past either end of the sources walks (only the first and last do).
_NUMBER_CHUNK = 128
#: Largest galloping step of :func:`search_from` before it bisects the rest of the array.
_GALLOP_MAX = 16


@njit(cache=True, inline="always")
def search_from(a, x, k, right):
    """``np.searchsorted(a, x, side="right" if right else "left")`` for sorted ``a``, found by
    galloping outward from the guess ``k`` (steps 1, 2, 4, .. ``_GALLOP_MAX``) and bisecting
    the bracket: O(log |result - k|) near the guess, a plain binary search beyond it.

    The answer is the first index with ``a[j] > x`` (right) or ``a[j] >= x`` (left), or
    ``len(a)``; any guess gives the same answer, a good one only makes it cheap.
    """
    n = a.shape[0]
    if k < 0:
        k = 0
    elif k > n:
        k = n
    if k == n or (a[k] > x if right else a[k] >= x):
        # answer <= k (index n counts as "predicate holds"): gallop left until it fails
        hi = k
        step = 1
        lo = k - 1
        while lo >= 0 and (a[lo] > x if right else a[lo] >= x):
            hi = lo
            if step == _GALLOP_MAX:
                lo = -1           # far from the guess: bisect all of [0, hi]
                break
            step *= 2
            lo = hi - step
        lo = lo + 1 if lo >= 0 else 0
    else:
        # answer > k: gallop right until the predicate holds
        lo = k + 1
        step = 1
        probe = k + 1
        while probe < n and not (a[probe] > x if right else a[probe] >= x):
            lo = probe + 1
            if step == _GALLOP_MAX:
                probe = n         # far from the guess: bisect all of [lo, n]
                break
            step *= 2
            probe = k + step
        hi = probe if probe < n else n
    while lo < hi:
        mid = (lo + hi) >> 1
        if a[mid] > x if right else a[mid] >= x:
            hi = mid
        else:
            lo = mid + 1
    return lo


@njit(cache=True, inline="always", fastmath=FASTMATH)
def offsets_cover(z, h, h_first, lo, hi, width, mutual, right_reach, left_reach,
                  own_reach=False):
    """Whether every neighbour of every particle ``i`` in ``[lo, hi)`` of sorted ``z`` is at
    most ``width`` places away: the particles ``i -+ (width + 1)`` are outside the support
    ``2 h_i`` (``h[i - h_first]``) and, with ``mutual`` (pairs with ``|z_ij| < 2 max(h_i,
    h_j)``), no particle from there outwards reaches back to ``z_i`` (the running reaches of
    :func:`support_reach`, ``h_first = 0``; ``own_reach``, a constant: the supports' ends are
    in order, :func:`supports_in_order`, and each is its own reach). As ``z`` is sorted,
    nothing farther can be a neighbour then. Needs ``lo > width`` and ``hi < len(z) - width - 1``; branch-free, so
    the check vectorises."""
    bad = 0
    d = np.uintp(width + 1)
    for i in range(lo, hi):
        iu = np.uintp(i)
        zi = z[iu]
        radius = SUPPORT * h[iu - np.uintp(h_first)]
        outside = z[iu + d] - zi >= radius and zi - z[iu - d] >= radius
        if mutual and own_reach:
            outside = (outside and z[iu + d] - SUPPORT * h[iu + d] >= zi
                       and z[iu - d] + SUPPORT * h[iu - d] <= zi)
        elif mutual:
            outside = outside and left_reach[iu + d] >= zi and right_reach[iu - d] <= zi
        bad += 0 if outside else 1
    return bad == 0


#: The ``shift`` of targets whose first sources are not all the same number of places
#: along (:func:`start_shift`, :func:`window_run`).
NO_SHIFT = np.iinfo(np.int64).min


#: Particles per parallel chunk of :func:`support_reach`.
_SCAN_CHUNK = 4096


@njit(cache=True, inline="always")
def _ends_descend(z, h, ju, right, left):
    """1 if either end of particle ``ju``'s support (``right = z + 2 h``, ``left = z - 2 h``)
    lies before that of the particle before it, else 0."""
    before = ju - np.uintp(1)
    return 1 if (right < z[before] + SUPPORT * h[before]
                 or left < z[before] - SUPPORT * h[before]) else 0


@njit(cache=True, inline="always")
def _support_descents(z, h, ch, n_chunks) -> int:
    """How many particles of chunk ``ch`` have a support end before the previous one's."""
    count = 0
    lo, hi = chunk_bounds(ch, n_chunks, z.shape[0])
    for j in range(max(lo, 1), hi):
        ju = np.uintp(j)
        count += _ends_descend(z, h, ju, z[ju] + SUPPORT * h[ju], z[ju] - SUPPORT * h[ju])
    return count


@njit(cache=True, parallel=True, error_model="numpy")
def supports_in_order(z, h) -> bool:
    """Whether both ends ``z_j -+ 2 h_j`` of the supports are non-decreasing along sorted
    particles (wherever ``|dh/dz| < 1/2``): then each is its own running extremum of
    :func:`support_reach`, and the sweeps read them from ``z`` and ``h`` instead of arrays of
    reaches (two streams fewer through memory). Parallel chunks of one vectorised pass."""
    n = z.shape[0]
    n_chunks = balanced_chunks(n, _SCAN_CHUNK)
    descents = np.empty(n_chunks, dtype=np.int64)
    if n < SERIAL_BELOW:
        for ch in range(n_chunks):
            descents[ch] = _support_descents(z, h, ch, n_chunks)
    else:
        for ch in prange(n_chunks):
            descents[ch] = _support_descents(z, h, ch, n_chunks)
    total = 0
    for ch in range(n_chunks):
        total += descents[ch]
    return total == 0


@njit(cache=True, inline="always")
def _monotone_reaches(z, h, lo, hi, right_reach, left_reach):
    """Fill ``right_reach[j] = z_j + 2 h_j`` and ``left_reach[j] = z_j - 2 h_j`` over ``[lo,
    hi)``, and return whether both are non-decreasing there: then they are the running
    maximum and minimum of :func:`support_reach` within the block. Vectorises (unsigned
    indices, a count of the descents)."""
    descents = 0
    for j in range(lo, hi):
        ju = np.uintp(j)
        right = z[ju] + SUPPORT * h[ju]
        left = z[ju] - SUPPORT * h[ju]
        right_reach[ju] = right
        left_reach[ju] = left
        if j > lo:
            descents += _ends_descend(z, h, ju, right, left)
    return descents == 0


#: Particles per block of a :func:`support_reach` chunk: where the supports' ends are out
#: of order (at a slab's edge, where h grows fast) only such a block is scanned serially.
_SCAN_BLOCK = 256


@njit(cache=True, inline="always")
def _raise_prefix(right_reach, lo, hi, carry):
    """Carry a running maximum into ``[lo, hi)``, where ``right_reach`` is non-decreasing:
    the values below the carry (a prefix) become it. Returns the carry past ``hi``."""
    j = lo
    while j < hi and right_reach[j] < carry:
        right_reach[j] = carry
        j += 1
    return max(carry, right_reach[hi - 1])


@njit(cache=True, inline="always")
def _lower_suffix(left_reach, lo, hi, carry):
    """Carry a running minimum from the right into ``[lo, hi)``, where ``left_reach`` is
    non-decreasing: the values above the carry (a suffix) become it. Returns the carry
    past ``lo``."""
    j = hi - 1
    while j >= lo and left_reach[j] > carry:
        left_reach[j] = carry
        j -= 1
    return min(carry, left_reach[lo])


@njit(cache=True, inline="always")
def _chunk_reaches(z, h, lo, hi, right_reach, left_reach):
    """The running reaches of :func:`support_reach` within ``[lo, hi)`` alone: each block
    of ``_SCAN_BLOCK`` particles takes its ends (:func:`_monotone_reaches`) or, where they
    are out of order, a serial scan; then the extrema are carried from block to block."""
    for b0 in range(lo, hi, _SCAN_BLOCK):
        b1 = min(b0 + _SCAN_BLOCK, hi)
        if not _monotone_reaches(z, h, b0, b1, right_reach, left_reach):
            run = -np.inf
            for j in range(b0, b1):
                run = max(run, z[j] + SUPPORT * h[j])
                right_reach[j] = run
            run = np.inf
            for j in range(b1 - 1, b0 - 1, -1):
                run = min(run, z[j] - SUPPORT * h[j])
                left_reach[j] = run
    carry = -np.inf
    for b0 in range(lo, hi, _SCAN_BLOCK):
        carry = _raise_prefix(right_reach, b0, min(b0 + _SCAN_BLOCK, hi), carry)
    carry = np.inf
    for b0 in range(lo + (hi - 1 - lo) // _SCAN_BLOCK * _SCAN_BLOCK, lo - 1, -_SCAN_BLOCK):
        carry = _lower_suffix(left_reach, b0, min(b0 + _SCAN_BLOCK, hi), carry)


@njit(cache=True, inline="always")
def _carries_change(right_reach, left_reach, from_left, from_right, n):
    """Whether the extrema carried into some chunk of :func:`support_reach` change any of its
    reaches (:func:`_raise_prefix`, :func:`_lower_suffix`: only if they pass the reach at
    the chunk's near end)."""
    n_chunks = from_left.shape[0]
    for ch in range(n_chunks):
        lo, hi = chunk_bounds(ch, n_chunks, n)
        if hi > lo and (right_reach[lo] < from_left[ch] or left_reach[hi - 1] > from_right[ch]):
            return True
    return False


@njit(cache=True, parallel=True, error_model="numpy")
def support_reach(z, h, right_reach, left_reach):
    """Running maximum of ``z_j + 2 h_j`` from the left and minimum of ``z_j - 2 h_j`` from
    the right over sorted particles: no particle left of ``j`` reaches past
    ``right_reach[j]``, none right of ``j`` below ``left_reach[j]``.

    A parallel scan: each chunk scans its own particles (:func:`_chunk_reaches`: where the
    supports' ends are in order, as wherever ``|dh/dz| < 1/2``, the scan is the ends
    themselves, found by one vectorised pass), a short serial pass carries the extrema of
    the chunks before (after) each chunk, and a second parallel pass applies them where they
    change anything, if they change anything anywhere (maxima and minima are exact, so the
    result is that of one serial scan)."""
    n = z.shape[0]
    n_chunks = balanced_chunks(n, _SCAN_CHUNK)
    serial = n < SERIAL_BELOW
    if serial:
        for ch in range(n_chunks):
            lo, hi = chunk_bounds(ch, n_chunks, n)
            _chunk_reaches(z, h, lo, hi, right_reach, left_reach)
    else:
        for ch in prange(n_chunks):
            lo, hi = chunk_bounds(ch, n_chunks, n)
            _chunk_reaches(z, h, lo, hi, right_reach, left_reach)
    from_left = np.empty(n_chunks)
    from_right = np.empty(n_chunks)
    run = -np.inf
    for ch in range(n_chunks):
        from_left[ch] = run
        lo, hi = chunk_bounds(ch, n_chunks, n)
        if hi > lo:
            run = max(run, right_reach[hi - 1])
    run = np.inf
    for ch in range(n_chunks - 1, -1, -1):
        from_right[ch] = run
        lo, hi = chunk_bounds(ch, n_chunks, n)
        if hi > lo:
            run = min(run, left_reach[lo])
    if not _carries_change(right_reach, left_reach, from_left, from_right, n):
        return                     # (as where the supports' ends are in order: no second region)
    # Within a chunk both reaches are non-decreasing, so the carried extrema replace a prefix
    # of right_reach and a suffix of left_reach: those of the particles that reach less far
    # than a neighbouring chunk's do, usually a few
    if serial:
        for ch in range(n_chunks):
            _carry_into_chunk(right_reach, left_reach, from_left, from_right, ch, n_chunks, n)
    else:
        for ch in prange(n_chunks):
            _carry_into_chunk(right_reach, left_reach, from_left, from_right, ch, n_chunks, n)


@njit(cache=True, inline="always")
def _carry_into_chunk(right_reach, left_reach, from_left, from_right, ch, n_chunks, n):
    """The extrema carried from the chunks before and after chunk ``ch`` applied to it."""
    lo, hi = chunk_bounds(ch, n_chunks, n)
    if hi > lo:
        _raise_prefix(right_reach, lo, hi, from_left[ch])
        _lower_suffix(left_reach, lo, hi, from_right[ch])


@njit(cache=True)
def searched_ranges(zt, ht, zs, right_reach, left_reach, t0, t1, lo, hi):
    """The ranges of :func:`pair_ranges` of the targets ``[t0, t1)``, from the sources'
    reaches (:func:`support_reach`): four searches per target, galloping from the previous
    target's results (full binary searches at ``t0`` and wherever ``z_t`` decreases or
    jumps ahead by more than ``2 h_t``: unsorted targets, independent searches)."""
    g_lo = 0
    g_hi = 0
    s_lo = 0
    s_hi = 0
    for t in range(t0, t1):
        z = zt[t]
        a = z - SUPPORT * ht[t]
        b = z + SUPPORT * ht[t]
        if t == t0 or not (0.0 <= z - zt[t - 1] <= SUPPORT * ht[t]):
            g_lo = np.searchsorted(zs, a, side="right")
            g_hi = np.searchsorted(zs, b, side="left")
            s_lo = np.searchsorted(right_reach, z, side="right")
            s_hi = np.searchsorted(left_reach, z, side="left")
        else:
            g_lo = search_from(zs, a, g_lo, True)
            g_hi = search_from(zs, b, g_hi, False)
            s_lo = search_from(right_reach, z, s_lo, True)
            s_hi = search_from(left_reach, z, s_hi, False)
        lo[t] = min(g_lo, s_lo)
        hi[t] = max(g_hi, s_hi)


@njit(cache=True, fastmath=FASTMATH)
def pair_window_covers(zt, ht, zs, right_reach, left_reach, start, t0, t1, width):
    """Whether the sources ``s - width .. s + width - 1`` around each target's first source
    at or right of it (``s = start[t]``) hold all its pairs ``|z_t - z_s| < 2 max(h_t,
    h_s)``, for every target of ``[t0, t1)``: the sources ``s - width - 1`` and ``s + width``
    exist, lie outside ``2 h_t``, and no source from there outwards reaches ``z_t`` (the
    running reaches of :func:`support_reach`; with ``zs`` itself in their place only the
    targets' supports count, the gather sums of :func:`number_density_h`). Branch-free, so
    the check vectorises; not inlined: inlined into a kernel, it stops LLVM from vectorising
    the pass that follows it."""
    ns = zs.shape[0]
    bad = 0
    for t in range(t0, t1):
        tu = np.uintp(t)
        s = start[tu]
        z = zt[tu]
        radius = SUPPORT * ht[tu]
        inside = s > width and s + width < ns
        jl = np.uintp(max(s - width - 1, 0))
        jr = np.uintp(min(s + width, ns - 1))
        ok = (zs[jl] <= z - radius and right_reach[jl] <= z and zs[jr] >= z + radius
              and left_reach[jr] >= z)
        bad += 0 if (inside and ok) else 1
    return bad == 0


@njit(cache=True, fastmath=FASTMATH)
def shifted_window_covers(zt, ht, zs, right_reach, left_reach, t0, t1, shift, width):
    """:func:`pair_window_covers` for targets whose first source at or right of them is
    ``start[t] = t + shift`` (the targets themselves, or two species that alternate): the
    same test, with the sources and reaches next to the window loaded contiguously, not
    gathered (starts that grow with ``t`` are inside wherever the extreme ones are)."""
    ns = zs.shape[0]
    if t1 <= t0:
        return True
    if t0 + shift <= width or t1 - 1 + shift + width >= ns:
        return False
    below = np.uintp(width + 1)
    above = np.uintp(width)
    bad = 0
    for t in range(t0, t1):
        tu = np.uintp(t)
        s = np.uintp(t + shift)
        z = zt[tu]
        radius = SUPPORT * ht[tu]
        ok = (zs[s - below] <= z - radius and right_reach[s - below] <= z
              and zs[s + above] >= z + radius and left_reach[s + above] >= z)
        bad += 0 if ok else 1
    return bad == 0


@njit(cache=True)
def _window_covers(zt, ht, zs, right_reach, left_reach, start, t0, t1, width, shift):
    """:func:`shifted_window_covers` where ``shift`` is one (not :data:`NO_SHIFT`), else
    :func:`pair_window_covers`. Not inlined: inlined into :func:`number_density_h`, it
    kept LLVM from vectorising the gathered form of the pass (2.4x slower)."""
    if shift == NO_SHIFT:
        return pair_window_covers(zt, ht, zs, right_reach, left_reach, start, t0, t1, width)
    return shifted_window_covers(zt, ht, zs, right_reach, left_reach, t0, t1, shift, width)


#: Sources on either side whose counts give the ranges of :func:`pair_ranges` of targets
#: that are the sources (a support holds 2.4 spacings where they are regular).
SELF_RANGE_WINDOW = 3


@njit(cache=True, inline="always")
def _self_window_ranges(z, h, right_reach, left_reach, t0, t1, width, lo, hi):
    """:func:`searched_ranges` of targets ``[t0, t1)`` that are the sorted sources
    themselves, where ``width`` places on either side hold every target's pairs
    (:func:`shifted_window_covers` with shift 0). The four searches become counts over that
    window, and the loop vectorises: ``z`` and the reaches are sorted and the window brackets
    each answer, so the counts are the searches' results exactly."""
    for t in range(t0, t1):
        tu = np.uintp(t)
        zt_ = z[tu]
        radius = SUPPORT * h[tu]
        below = 0                  # left of t within 2 h_t: at or below z_t - 2 h_t
        reach_below = 0            # left of t, not reaching z_t
        above = 0
        reach_above = 0
        for d in range(1, width + 1):
            b = tu - np.uintp(d)
            below += 1 if z[b] <= zt_ - radius else 0
            reach_below += 1 if right_reach[b] <= zt_ else 0
        for d in range(1, width):
            b = tu + np.uintp(d)
            above += 1 if z[b] < zt_ + radius else 0
            reach_above += 1 if left_reach[b] < zt_ else 0
        lo[tu] = t - width + min(below, reach_below)
        hi[tu] = t + 1 + max(above, reach_above)


@njit(cache=True, parallel=True)
def pair_ranges(zt, ht, zs, hs, lo, hi, right_reach, left_reach, self_sources=False):
    """Ranges ``[lo_t, hi_t)`` of sorted sources with ``|z_t - z_s| < 2 max(h_t, h_s)``;
    ``right_reach``, ``left_reach`` (as long as the sources) are work arrays that take the
    sources' :func:`support_reach`.

    Gather part: searches for ``z_t -+ 2 h_t``. Scatter part: the running maximum
    of ``z_s + 2 h_s`` and the running minimum (from the right) of ``z_s - 2 h_s`` are
    both non-decreasing, so searches in them give the first and last source whose
    own support reaches ``z_t``. Sources inside the range but outside both supports carry
    zero kernel weight and are skipped by the pair loops. Targets need not be sorted.

    The four searches return exactly what ``np.searchsorted`` would. Targets are handled
    in chunks of ``_CHUNK`` in parallel (:func:`searched_ranges`). ``self_sources``: the
    targets are the sources (``zt`` is ``zs``); where the pairs of a chunk's targets lie
    within :data:`SELF_RANGE_WINDOW` places of each (or do once a few targets at one end are
    left out, :func:`trimmed_runs`, as next to a free surface), it counts them there instead
    (:func:`_self_window_ranges`, the same ranges) and searches for the rest.
    """
    nt = zt.shape[0]
    support_reach(zs, hs, right_reach, left_reach)
    n_chunks = (nt + _CHUNK - 1) // _CHUNK
    for c in prange(n_chunks):
        t0 = c * _CHUNK
        t1 = min(t0 + _CHUNK, nt)
        p0 = p1 = t0               # the run of targets with windowed ranges
        if self_sources:
            for a, b in trimmed_runs(t0, t1):
                if shifted_window_covers(zt, ht, zs, right_reach, left_reach, a, b, 0,
                                         SELF_RANGE_WINDOW):
                    p0, p1 = a, b
                    break
        if p1 > p0:
            _self_window_ranges(zt, ht, right_reach, left_reach, p0, p1, SELF_RANGE_WINDOW, lo,
                                hi)
        searched_ranges(zt, ht, zs, right_reach, left_reach, t0, p0, lo, hi)
        searched_ranges(zt, ht, zs, right_reach, left_reach, p1, t1, lo, hi)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _number_sums(zt_, zs, start, hinv):
    """``sum_s w``, ``sum_s (w + q w')``, ``sum_s (2 w + 4 q w' + q^2 w'')`` (unnormalised,
    ``q = |z_t - z_s| hinv``) over the sources within ``2 h`` of ``z_t``; ``start`` is the
    first source at or right of ``z_t``. One walk outward, as the neutral density does."""
    ns = zs.shape[0]
    s_w = 0.0
    s_h = 0.0
    s_hh = 0.0
    j = start
    while j > 0:
        j -= 1
        q = (zt_ - zs[np.uintp(j)]) * hinv
        if not q < SUPPORT:
            break
        w, wh, whh, _, _, _, _ = m4_h_terms(q)
        s_w += w
        s_h += wh
        s_hh += whh
    j = start
    while j < ns:
        q = (zs[np.uintp(j)] - zt_) * hinv
        if not q < SUPPORT:
            break
        w, wh, whh, _, _, _, _ = m4_h_terms(q)
        s_w += w
        s_h += wh
        s_hh += whh
        j += 1
    return s_w, s_h, s_hh


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _halley_number_h(ht, hinv, eta, s_w, s_h, s_hh):
    """Halley's update of ``h`` for the root of ``f(h) = n(h) - eta / h`` from the sums of
    :func:`_number_sums` at ``ht`` (Newton where Halley's denominator fails, doubling where
    the sums see no source or ``f' <= 0``), kept within a factor of 2 of ``ht``."""
    n = NORM_1D * hinv * s_w
    target = eta * hinv
    f = n - target
    f1 = -NORM_1D * hinv * hinv * s_h + target * hinv
    f2 = NORM_1D * hinv * hinv * hinv * s_hh - 2.0 * target * hinv * hinv
    denominator = 2.0 * f1 * f1 - f * f2
    if n <= 0.0 or f1 <= 0.0:
        hnew = 2.0 * ht
    elif denominator > 0.0:
        hnew = ht - 2.0 * f * f1 / denominator
    else:
        hnew = ht - f / f1
    return min(max(hnew, 0.5 * ht), 2.0 * ht)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _number_moments_at(zt_, zs, s, d, hinv):
    """Masked moments ``w, q w', q^2 w''`` (:func:`slabsph.kernels.m4_h_moments_masked`) of
    the sources ``s - d`` (left of the target) and ``s + d - 1``, summed."""
    off = np.uintp(d)
    wl, xl1, xl2, _, _, _, _ = m4_h_moments_masked((zt_ - zs[s - off]) * hinv)
    wr, xr1, xr2, _, _, _, _ = m4_h_moments_masked((zs[s + off - np.uintp(1)] - zt_) * hinv)
    return wl + wr, xl1 + xr1, xl2 + xr2


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _number_window_sums(zt_, zs, s, hinv, width):
    """The sums of :func:`_number_sums` over the fixed window of sources ``s - width .. s +
    width - 1`` around the target's first source on its right, ``s`` (masked kernel: sources
    outside the support add zero; with a constant ``width`` the offsets unroll and the loop
    over targets vectorises)."""
    a0, a1, a2 = _number_moments_at(zt_, zs, s, 1, hinv)
    for d in (2, 3, 4):      # unrolled, the offsets beyond the constant width dead
        if d <= width:
            b0, b1, b2 = _number_moments_at(zt_, zs, s, d, hinv)
            a0 += b0
            a1 += b1
            a2 += b2
    return a0, a0 + a1, 2.0 * a0 + 4.0 * a1 + a2


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _number_pass(zt, zs, h, start, t0, t1, eta, accept, width, contiguous, shift, n_pass,
                 n_out, n_iter):
    """Vectorised Halley iteration ``n_pass`` of the targets of ``[t0, t1)`` over their
    windows: those still pending (all in the first pass; ``n_iter = 1 - n_pass`` after it)
    take the Halley step, and ``n_iter = n_pass`` where it converged (correction below
    ``accept h``: ``h`` is the corrected one), ``-n_pass`` where they are still pending; the
    others keep their ``h`` and ``n_iter`` (stored back unchanged: a store that depends
    on the target keeps the loop vectorised, a conditional one would not).
    ``contiguous`` (a constant): ``start[t] = t + shift`` for all these targets, so the
    windows are contiguous loads, not gathers."""
    for t in range(t0, t1):
        tu = np.uintp(t)           # unsigned indices: no wrap-around test, so it vectorises
        ht = h[tu]
        hinv = 1.0 / ht
        s = np.uintp(t + shift) if contiguous else np.uintp(start[tu])
        s_w, s_h, s_hh = _number_window_sums(zt[tu], zs, s, hinv, width)
        hnew = _halley_number_h(ht, hinv, eta, s_w, s_h, s_hh)
        ok = abs(hnew - ht) < accept * ht
        before = 0 if n_pass == 1 else n_iter[tu]
        active = before == 1 - n_pass
        h_t = hnew if active else ht
        h[tu] = h_t
        n_out[tu] = eta / h_t
        n_iter[tu] = (n_pass if ok else -n_pass) if active else before


@njit(cache=True, inline="always")
def start_shift(start, t0, t1):
    """``shift`` if ``start[t] = t + shift`` for every ``t`` of ``[t0, t1)`` (a non-empty
    range), else :data:`NO_SHIFT` (vectorises)."""
    shift = start[t0] - t0
    off = 0
    for t in range(t0, t1):
        off += 0 if start[np.uintp(t)] - t == shift else 1
    return shift if off == 0 else NO_SHIFT


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _number_walk(zt, zs, t, start, h, eta, accept, max_iter, walks_before, n_out, n_iter):
    """Halley iterations of target ``t`` from ``h[t]`` by walks over its sources
    (:func:`_number_sums`), after ``walks_before``; returns whether it converged."""
    ht = h[t]
    zt_ = zt[t]
    it = walks_before
    ok = False
    while it < max_iter:
        hinv = 1.0 / ht
        s_w, s_h, s_hh = _number_sums(zt_, zs, start, hinv)
        hnew = _halley_number_h(ht, hinv, eta, s_w, s_h, s_hh)
        it += 1
        converged = abs(hnew - ht) < accept * ht
        ht = hnew
        if converged:
            ok = True
            break
    h[t] = ht
    n_out[t] = eta / ht
    n_iter[t] = it if ok else -1
    return ok


@njit(cache=True, fastmath=FASTMATH)
def _number_walks(zt, zs, t0, t1, p0, p1, start, h, eta, accept, max_iter, n_out, n_iter):
    """:func:`_number_walk` of the targets of ``[t0, t1)`` outside the run ``[p0, p1)`` that
    had the vectorised passes, and of those they left pending (``n_iter = -passes``);
    returns how many failed. One call per chunk: a call per target costs more than its walk
    (array arguments are reference-counted), and inlined into :func:`number_density_h` the
    walks stop LLVM from vectorising its pass."""
    bad = 0
    for t in range(t0, t1):
        inside = p0 <= t < p1
        if not inside or n_iter[t] < 0:
            if not _number_walk(zt, zs, t, start[t], h, eta, accept, max_iter,
                                -n_iter[t] if inside else 0, n_out, n_iter):
                bad += 1
    return bad


@njit(cache=True, inline="always")
def _extrapolate_guesses(h, h_rate, t0, t1, dt):
    """``h += dt h_rate`` for the targets ``[t0, t1)``, kept within a factor 2 of ``h``;
    ``h_rate`` keeps the old ``h`` for :func:`_update_rates` (vectorises)."""
    for t in range(t0, t1):
        tu = np.uintp(t)
        old = h[tu]
        h[tu] = min(max(old + dt * h_rate[tu], 0.5 * old), 2.0 * old)
        h_rate[tu] = old


@njit(cache=True, inline="always")
def _update_rates(h, h_rate, t0, t1, inv_dt):
    """``h_rate = (h - h_old) / dt``, with ``h_old`` where :func:`_extrapolate_guesses` left it."""
    for t in range(t0, t1):
        tu = np.uintp(t)
        h_rate[tu] = (h[tu] - h_rate[tu]) * inv_dt


#: Targets trimmed off either end of a chunk whose window check fails, before the check is
#: tried again (:func:`window_run`, :func:`pair_ranges`): the targets next to a free
#: surface, where the spacing grows, take the general path (walks, searches).
WINDOW_TRIM = 16


@njit(cache=True, inline="always")
def trimmed_runs(t0, t1):
    """The runs a window check of the chunk ``[t0, t1)`` tries, in order: the whole chunk,
    then the chunk less :data:`WINDOW_TRIM` targets at its start, then at its end."""
    trim = min(WINDOW_TRIM, t1 - t0)
    return (t0, t1), (t0 + trim, t1), (t0, t1 - trim)


@njit(cache=True)
def window_run(zt, ht, zs, right_reach, left_reach, start, t0, t1, w_min, w_max,
               shifted=False):
    """``(p0, p1, width, shift)``: the targets ``[p0, p1)`` of the chunk ``[t0, t1)`` whose
    pairs a window of ``width`` (``w_min .. w_max``, the narrowest that does) sources on
    either side holds (:func:`pair_window_covers`): the whole chunk, or the chunk less
    :data:`WINDOW_TRIM` targets at one end; ``(t0, t0, 0, NO_SHIFT)`` if neither. With
    ``shifted``, ``shift`` is that of the run's starts (:func:`start_shift`; the window is
    then checked with contiguous loads, :func:`shifted_window_covers`), else
    :data:`NO_SHIFT`."""
    for lo, hi in trimmed_runs(t0, t1):
        shift = start_shift(start, lo, hi) if shifted and hi > lo else NO_SHIFT
        for width in range(w_min, w_max + 1):
            if _window_covers(zt, ht, zs, right_reach, left_reach, start, lo, hi, width, shift):
                return lo, hi, width, shift
    return t0, t0, 0, NO_SHIFT


#: Vectorised Halley passes of :func:`number_density_h` before the targets still pending
#: walk: a second one where a step moves h by more than the first pass accepts (the
#: cross-species solves of a coarse slab, a seventh of their targets at N = 1e4).
NUMBER_PASSES = 2


@njit(cache=True, inline="always")
def _count_pending(n_iter, t0, t1, n_pass):
    """How many targets of ``[t0, t1)`` pass ``n_pass`` left pending (vectorises)."""
    pending = 0
    for t in range(t0, t1):
        pending += 1 if n_iter[np.uintp(t)] == -n_pass else 0
    return pending


@njit(cache=True, parallel=True)
def number_density_h(zt, zs, first, last, h, eta, tol, max_iter, n_out, n_iter, start,
                     self_sources=False, h_rate=None, dt=0.0):
    """Solve ``h_t = eta / n_t`` with ``n_t = sum_s W(|z_t - z_s|, h_t)`` for targets
    ``first <= t < last`` against sorted sources (which may be the targets themselves).

    ``h`` holds initial guesses on entry. Halley's iteration, one sum over the sources per
    step (as :func:`slabsph.physics.hydro.density_h_kernel`). Its error after a correction
    ``dh`` is O(dh^3), so the iteration stops once ``|dh| < tol^(2/3) h`` and takes that
    correction: the result is then good to O(tol^2), as a Newton iteration stopped at
    ``tol`` is, and nothing else depends on the sums (``n_t = eta / h_t``).

    Targets run in fixed chunks. Each target's first source at or right of it goes into
    ``start`` (a search that gallops from the previous target's). Where a window of 3 (or
    4) sources on either side holds every source of every target of the chunk
    (:func:`pair_window_covers`; with eta = 1.2 a support holds 2.4 source spacings, so 3
    where the spacing is regular; each width compiled costs seconds), or does once a few
    targets at one end are left out (:func:`window_run`), the first iterations are
    vectorised passes over that window (:func:`_number_pass`, up to :data:`NUMBER_PASSES`,
    while it still holds the pairs); targets left pending, and the others, walk
    (:func:`_number_walk`). ``n_iter[t]`` counts the iterations, -1 where the solve failed;
    returns the number of failed solves.

    Where every target of the run has its start the same number of places along
    (``start[t] = t + shift``: the targets themselves, or two species that alternate, as
    the seed slab's ions and neutrals do), the window checks and the passes load the
    windows contiguously instead of gathering them (:func:`shifted_window_covers`); a chunk
    that the passes solved entirely skips the walks' loop. ``self_sources``: the sources
    are the targets (``zt`` is ``zs``); each target is then its own start (the walks and
    windows need a source at or right of the target, not the first), found without
    searches.

    ``h_rate`` (indexed like ``h``), with ``dt > 0``: the guesses are extrapolated from the
    rate of the previous solve, ``h += dt h_rate`` (:func:`_extrapolate_guesses`; within a
    factor 2 of ``h``), and ``h_rate`` takes the change of this solve over ``dt``. From
    the previous step's h alone, the cross-species solves of the seed slab at N = 1e4 left
    2-15% of their targets for a second iteration; extrapolated, none.
    """
    n_targets = last - first
    n_chunks = (n_targets + _NUMBER_CHUNK - 1) // _NUMBER_CHUNK
    accept = tol ** (2.0 / 3.0)
    predict = h_rate is not None and dt > 0.0
    inv_dt = 1.0 / dt if dt > 0.0 else 0.0
    # (np.empty and explicit loops: with parallel=True, np.zeros and .sum() would each be
    # a parallel region of their own, some microseconds per call)
    failed = np.empty(max(n_chunks, 1), dtype=np.int64)
    for c in prange(n_chunks):
        t0 = first + c * _NUMBER_CHUNK
        t1 = min(t0 + _NUMBER_CHUNK, last)
        if predict:
            _extrapolate_guesses(h, h_rate, t0, t1, dt)
        if self_sources:
            for t in range(t0, t1):
                start[t] = t
        else:
            s = np.searchsorted(zs, zt[t0], side="left")
            start[t0] = s
            for t in range(t0 + 1, t1):
                s = search_from(zs, zt[t], s, False)
                start[t] = s
        p0, p1, width, shift = window_run(zt, h, zs, zs, zs, start, t0, t1, 3, 4, True)
        contiguous = shift != NO_SHIFT
        passes = 0
        for n_pass in range(1, NUMBER_PASSES + 1):
            # (a later pass only where it pays, over a quarter of the run pending: the pass
            # costs as much for every target, a walk some 5 passes' worth; and only where the
            # window still holds the pairs at the new h)
            if n_pass > 1 and not (4 * _count_pending(n_iter, p0, p1, n_pass - 1) > p1 - p0
                                   and _window_covers(zt, h, zs, zs, zs, start, p0, p1, width,
                                                      shift)):
                break
            passes = n_pass
            if contiguous:
                if width == 3:
                    _number_pass(zt, zs, h, start, p0, p1, eta, accept, 3, True, shift, n_pass,
                                 n_out, n_iter)
                elif width == 4:
                    _number_pass(zt, zs, h, start, p0, p1, eta, accept, 4, True, shift, n_pass,
                                 n_out, n_iter)
            elif width == 3:
                _number_pass(zt, zs, h, start, p0, p1, eta, accept, 3, False, 0, n_pass, n_out,
                             n_iter)
            elif width == 4:
                _number_pass(zt, zs, h, start, p0, p1, eta, accept, 4, False, 0, n_pass, n_out,
                             n_iter)
        if width == 0 or p0 > t0 or p1 < t1 or _count_pending(n_iter, p0, p1, passes) > 0:
            failed[c] = _number_walks(zt, zs, t0, t1, p0, p1, start, h, eta, accept, max_iter,
                                      n_out, n_iter)
        else:
            failed[c] = 0          # (the walks' loop over the chunk costs 1 ns a target)
        if predict:
            _update_rates(h, h_rate, t0, t1, inv_dt)
    total = 0
    for c in range(n_chunks):
        total += failed[c]
    return total
