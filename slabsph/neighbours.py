"""Neighbour search on z-sorted particles (the 1D "cell list" is the sorted order itself).

Every pair loop of slabsph runs over contiguous index ranges of a sorted array, found
here once per sweep with binary searches: O(N log N) worst case, no tree, no lists.

* :func:`pair_ranges` -- for target particles (z_t, h_t) and sorted sources (z_s, h_s), the
  range of sources with ``|z_t - z_s| < 2 max(h_t, h_s)`` (gather *and* scatter), so
  symmetrised-kernel sums and pairwise forces see every interacting pair;
* :func:`number_density_h` -- smoothing lengths that keep a fixed neighbour number,
  ``h = eta / n(h)`` with ``n = sum_s W(z_t - z_s, h)`` (Newton iteration), used for the
  ions and for the cross-species smoothing lengths (SPEC section 3).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .kernels import SUPPORT, dwdh_m4, w_m4


@njit(cache=True)
def pair_ranges(zt, ht, zs, hs, lo, hi):
    """Ranges ``[lo_t, hi_t)`` of sorted sources with ``|z_t - z_s| < 2 max(h_t, h_s)``.

    Gather part: binary searches for ``z_t -+ 2 h_t``. Scatter part: the running maximum
    of ``z_s + 2 h_s`` and the running minimum (from the right) of ``z_s - 2 h_s`` are
    both non-decreasing, so binary searches in them give the first and last source whose
    own support reaches ``z_t``. Sources inside the range but outside both supports carry
    zero kernel weight and are skipped by the pair loops. Targets need not be sorted.
    """
    ns = zs.shape[0]
    right_reach = np.empty(ns)
    left_reach = np.empty(ns)
    run = -np.inf
    for j in range(ns):
        run = max(run, zs[j] + SUPPORT * hs[j])
        right_reach[j] = run
    run = np.inf
    for j in range(ns - 1, -1, -1):
        run = min(run, zs[j] - SUPPORT * hs[j])
        left_reach[j] = run
    for t in range(zt.shape[0]):
        g_lo = np.searchsorted(zs, zt[t] - SUPPORT * ht[t], side="right")
        g_hi = np.searchsorted(zs, zt[t] + SUPPORT * ht[t], side="left")
        s_lo = np.searchsorted(right_reach, zt[t], side="right")
        s_hi = np.searchsorted(left_reach, zt[t], side="left")
        lo[t] = min(g_lo, s_lo)
        hi[t] = max(g_hi, s_hi)


@njit(cache=True, parallel=True)
def number_density_h(zt, zs, first, last, h, eta, tol, max_iter, n_out, n_iter):
    """Solve ``h_t = eta / n_t`` with ``n_t = sum_s W(|z_t - z_s|, h_t)`` for targets
    ``first <= t < last`` against sorted sources (which may be the targets themselves).

    ``h`` holds initial guesses on entry. ``n_iter[t]`` is -1 where the solve failed.
    """
    ns = zs.shape[0]
    for t in prange(first, last):
        ht = h[t]
        zt_ = zt[t]
        it = 0
        ok = False
        n = 0.0
        while it < max_iter:
            n = 0.0
            dn = 0.0
            j = np.searchsorted(zs, zt_ - SUPPORT * ht, side="right")
            while j < ns and zs[j] - zt_ < SUPPORT * ht:
                r = abs(zt_ - zs[j])
                n += w_m4(r, ht)
                dn += dwdh_m4(r, ht)
                j += 1
            f = n - eta / ht
            fp = dn + eta / (ht * ht)
            hnew = ht - f / fp if fp > 0.0 and n > 0.0 else 2.0 * ht
            if hnew > 2.0 * ht:
                hnew = 2.0 * ht
            elif hnew < 0.5 * ht:
                hnew = 0.5 * ht
            it += 1
            if abs(hnew - ht) < tol * ht:
                ht = hnew
                ok = True
                break
            ht = hnew
        h[t] = ht
        n_out[t] = eta / ht
        n_iter[t] = it if ok else -1
