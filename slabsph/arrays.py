"""Allocation of the per-particle arrays, staggered so that the hot loops' streams do not
alias in the cache.

NumPy takes arrays larger than a few hundred KB from ``mmap``, page-aligned, so every such
array starts at the same offset modulo 4 KiB. A pair loop streams through a dozen or more of
them at the same index; all of those addresses then fall into the same L1 set, which holds
only 8 lines, and the loop evicts its own data (measured: the force sweep ran 2.4x slower at
N = 1e5 than at 1e4). :func:`empty` and :func:`zeros` start each new array 9 cache lines
further round the 4 KiB page than the previous one (64 distinct offsets), at a cost of at
most 4 KiB per array.
"""

from __future__ import annotations

import itertools
import weakref

import numpy as np
from numba import njit, prange

from . import vecmath

_PAGE = 4096
_LINE = 64
#: cache lines between the start offsets (mod 4 KiB) of consecutively allocated arrays;
#: odd, so that 64 consecutive arrays all get different offsets
_STAGGER_LINES = 9
_slots = itertools.count()
#: Spare elements before and after every array :func:`empty` makes: room for the ghost
#: slots of an extended view of it (:func:`padded_view`), with no copy of the real slots.
GHOST_PAD = 64
#: The buffers :func:`empty` made, by id: only their padding may be written as ghost slots.
_padded_buffers: "weakref.WeakValueDictionary[int, np.ndarray]" = weakref.WeakValueDictionary()


def empty(n: int, dtype=np.float64) -> np.ndarray:
    """An uninitialised contiguous array of ``n`` elements, with its start staggered (above)
    and :data:`GHOST_PAD` spare elements on either side in its buffer."""
    dtype = np.dtype(dtype)
    pad = GHOST_PAD
    raw = np.empty(int(n) + 2 * pad + _PAGE // dtype.itemsize, dtype=dtype)
    target = (next(_slots) * _STAGGER_LINES * _LINE) % _PAGE
    shift = ((target - raw.ctypes.data - pad * dtype.itemsize) % _PAGE) // dtype.itemsize
    _padded_buffers[id(raw)] = raw
    out = raw[shift + pad:shift + pad + int(n)]
    _remember(out, shift + pad)
    return out


#: What :func:`padded_view` knows of an array, by id: ``[weak reference (tells a live array
#: from a later one with the same id), offset in its buffer, n_before, n_after, last view]``.
#: ``a.ctypes.data`` costs some 2.5 us a call, and a step asks for the same views as the one
#: before, seven a hydro step.
_known: "dict[int, list]" = {}


def _remember(a: np.ndarray, offset: int) -> list:
    key = id(a)
    entry = _known[key] = [weakref.ref(a, lambda _ref, key=key: _known.pop(key, None)), offset,
                           -1, -1, None]
    return entry


def padded_view(a: np.ndarray, n_before: int, n_after: int):
    """The array ``a`` (made by :func:`empty`) with ``n_before`` elements of its buffer
    before it and ``n_after`` after it, as one contiguous view; None if ``a`` is not such an
    array or its buffer has too little room. Writing the extra elements leaves ``a`` as it
    is: they are the padding of its own buffer."""
    entry = _known.get(id(a))
    if entry is None or entry[0]() is not a:
        base = a.base                               # a view of an array of empty()?
        if base is None or _padded_buffers.get(id(base)) is not base or a.ndim != 1:
            return None
        entry = _remember(a, (a.ctypes.data - base.ctypes.data) // a.itemsize)
    elif entry[2] == n_before and entry[3] == n_after:
        return entry[4]
    base, offset = a.base, entry[1]
    if offset < n_before or offset + a.shape[0] + n_after > base.shape[0]:
        return None
    entry[2:] = n_before, n_after, base[offset - n_before:offset + a.shape[0] + n_after]
    return entry[4]


def zeros(n: int, dtype=np.float64) -> np.ndarray:
    """:func:`empty`, filled with zeros."""
    out = empty(n, dtype)
    out[...] = 0
    return out


def copy(a: np.ndarray) -> np.ndarray:
    """A staggered contiguous copy of the 1D array ``a``."""
    out = empty(a.shape[0], a.dtype)
    out[...] = a
    return out


class WorkBuffers:
    """Named work arrays reused from step to step (no allocation in the steady state): a
    buffer grows by 25% when a longer one is asked for; all are staggered (:func:`empty`)."""

    def __init__(self):
        self._buffers: dict[str, np.ndarray] = {}
        self._views: dict[str, np.ndarray] = {}
        # the last tuple :meth:`many` returned for each tuple of names, with its length,
        # dtype and the generation of the buffers it views (a buffer that grows makes a new
        # generation: no tuple returns an old buffer)
        self._tuples: dict[tuple, tuple] = {}
        self._generation = 0

    def get(self, name: str, n: int, dtype=np.float64) -> np.ndarray:
        """The first ``n`` elements of buffer ``name`` (contents undefined)."""
        # a step asks for some 60 buffers: the last view of each is kept, as slicing and
        # comparing dtypes cost more than the rest of the lookup
        view = self._views.get(name)
        if view is not None and view.shape[0] == n and view.dtype.type is dtype:
            return view
        buf = self._buffers.get(name)
        if buf is None or buf.shape[0] < n or buf.dtype != dtype:
            buf = self._buffers[name] = empty(int(1.25 * n) + 16, dtype=dtype)
            self._generation += 1
        view = self._views[name] = buf[:n]
        return view

    def many(self, names: tuple[str, ...], n: int, dtype=np.float64) -> tuple[np.ndarray, ...]:
        """:meth:`get` of several buffers of the same length. The tuple of views is kept
        (a step asks for some 15, and building one costs four times a lookup)."""
        kept = self._tuples.get(names)
        if (kept is not None and kept[0] == self._generation and kept[1] == n
                and kept[2] is dtype):
            return kept[3]
        views = tuple([self.get(name, n, dtype) for name in names])
        self._tuples[names] = (self._generation, n, dtype, views)
        return views


#: Elements per parallel chunk of :func:`is_sorted` and :func:`largest`.
_SCAN_CHUNK = 8192


#: Below this many elements the cheap element-wise and reduction kernels (a few operations
#: per element) loop on the calling thread, with no parallel region: a region costs some
#: 2.5 us on 1 thread and 3.5 us on 2 (omp layer, entered from compiled code; measured
#: 2026-12-23), where such a pass over 5000 elements takes 1-5 us on one thread. On 1
#: thread a region is pure overhead, and the two-fluid step at N = 1e4 (5000 particles of
#: each species) enters some 40. The kernels keep their chunks whichever way they loop, so
#: the results do not change.
SERIAL_BELOW = 8192

#: :func:`balanced_chunks` makes chunk counts multiples of this: an equal share for 1, 2, 3,
#: 4, 6, 8, 12 or 24 threads.
_SHARES = 24


@njit(cache=True, inline="always")
def balanced_chunks(n, target):
    """How many chunks of :func:`chunk_bounds` to cut ``n`` elements into: some ``target``
    elements each, and a multiple of :data:`_SHARES` of them, so that the static schedule of
    a ``prange`` over the chunks gives each of 1, 2, 3, 4, .. threads the same work. With
    fixed chunks of 4096, N = 1e4 made three chunks, two of them one thread's, and N = 1e5
    25, 13 of them one thread's. (The thread count itself, ``numba.get_num_threads()``,
    would keep the kernel out of the cache.) The chunks depend on ``n`` alone, so results
    do not depend on the thread count. Minima, maxima and counts do not depend on the
    chunks either; fixed-order sums keep fixed chunks. (The closing pass's element-wise
    updates, with fastmath, did change in the last bits with its chunks: Sod after 100
    steps, 1e-16 relative.)"""
    n_chunks = max((n + target - 1) // target, 1)
    return (n_chunks + _SHARES - 1) // _SHARES * _SHARES


@njit(cache=True, inline="always")
def chunk_bounds(k, n_chunks, n):
    """``[lo, hi)`` of chunk ``k`` of ``n_chunks`` over ``n`` elements: lengths that differ
    by at most one."""
    return k * n // n_chunks, (k + 1) * n // n_chunks


@njit(cache=True, parallel=True, error_model="numpy")
def is_sorted(z) -> bool:
    """Whether ``z`` is in non-decreasing order, by parallel chunks (NumPy's ``any(z[1:] <
    z[:-1])`` allocates, is serial and costs some 8 us at N = 5000)."""
    n = z.shape[0]
    n_chunks = balanced_chunks(n, _SCAN_CHUNK)
    descents = np.empty(n_chunks, dtype=np.int64)   # (np.zeros and .sum() would be
    if n < SERIAL_BELOW:                            # parallel regions of their own)
        for ch in range(n_chunks):
            _chunk_descents(z, ch, n_chunks, n, descents)
    else:
        for ch in prange(n_chunks):
            _chunk_descents(z, ch, n_chunks, n, descents)
    total = 0
    for ch in range(n_chunks):
        total += descents[ch]
    return total == 0


@njit(cache=True, inline="always")
def _chunk_descents(z, ch, n_chunks, n, descents):
    lo, hi = chunk_bounds(ch, n_chunks, n)
    descents[ch] = count_descents(z, max(lo, 1), hi)


@njit(cache=True, inline="always")
def count_descents(z, lo, hi) -> int:
    """How many ``i`` in ``[lo, hi)`` (``lo >= 1``) have ``z[i] < z[i - 1]``: the serial
    part of :func:`is_sorted`."""
    count = 0
    for i in range(lo, hi):
        iu = np.uintp(i)           # unsigned indices and a select: the loop vectorises (5x)
        count += 1 if z[iu] < z[iu - np.uintp(1)] else 0
    return count


@njit(cache=True, parallel=True, error_model="numpy")
def largest(arrays) -> float:
    """The largest element of a tuple of arrays (``-inf`` if all are empty, NaN if any
    element is NaN, as ``np.max``): one call and one parallel region over the chunks of all
    the arrays, where ``max(np.max(a), np.max(b), ...)`` pays NumPy's serial reduction and
    its overhead per array."""
    n_arrays = len(arrays)
    first_chunk = np.empty(n_arrays + 1, dtype=np.int64)
    first_chunk[0] = 0
    n_elements = 0
    for k in range(n_arrays):
        first_chunk[k + 1] = first_chunk[k] + (arrays[k].shape[0] + _SCAN_CHUNK - 1) // _SCAN_CHUNK
        n_elements += arrays[k].shape[0]
    n_chunks = first_chunk[n_arrays]
    per_chunk = np.empty(max(n_chunks, 1))
    if n_elements < SERIAL_BELOW:
        for g in range(n_chunks):
            _chunk_max(arrays, first_chunk, g, per_chunk)
    else:
        for g in prange(n_chunks):
            _chunk_max(arrays, first_chunk, g, per_chunk)
    return range_max(per_chunk, 0, n_chunks)


@njit(cache=True, inline="always")
def _chunk_max(arrays, first_chunk, g, per_chunk):
    """The largest element of chunk ``g`` of :func:`largest`'s arrays into ``per_chunk[g]``."""
    k = 0
    while first_chunk[k + 1] <= g:
        k += 1
    a = arrays[k]
    lo = (g - first_chunk[k]) * _SCAN_CHUNK
    per_chunk[g] = range_max(a, lo, min(lo + _SCAN_CHUNK, a.shape[0]))


@njit(cache=True, inline="always")
def range_max(a, lo, hi) -> float:
    """The largest of ``a[lo:hi]`` (``-inf`` if empty, NaN if any is NaN, as ``np.max``):
    the serial part of :func:`largest`, for kernels that find a maximum chunk by chunk."""
    best = vecmath.order_key(-np.inf)    # (an integer maximum: the loop vectorises)
    nan = False
    for i in range(lo, hi):
        x = a[np.uintp(i)]                 # unsigned: no wrap-around test
        nan |= np.isnan(x)
        best = max(best, vecmath.order_key(x))
    return np.nan if nan else vecmath.from_order_key(best)


@njit(cache=True, parallel=True, error_model="numpy")
def add_into(out, a, b) -> None:
    """``out[i] = a[i] + b[i]`` in parallel: ``np.add`` runs on one thread, 30-55 us at 5e4
    elements. ``out`` should not be ``a`` (:func:`increase` is): an output that overlaps an
    input fails LLVM's run-time overlap check and the loop runs unvectorised."""
    n = out.shape[0]
    if n < SERIAL_BELOW:
        for i in range(n):
            out[i] = a[i] + b[i]
    else:
        for i in prange(n):
            out[i] = a[i] + b[i]


@njit(cache=True, parallel=True, error_model="numpy")
def increase(out, b) -> None:
    """``out[i] += b[i]`` in parallel (:func:`add_into` in place)."""
    n = out.shape[0]
    if n < SERIAL_BELOW:
        for i in range(n):
            out[i] += b[i]
    else:
        for i in prange(n):
            out[i] += b[i]


@njit(cache=True)
def first_invalid(a, positive: bool) -> int:
    """The index of the first element of ``a`` that is not finite (or, ``positive``, not
    above zero), -1 if there is none. A counting pass without an early exit first (``x - x
    == 0`` holds only for finite ``x``), the search only where it finds one: NumPy's
    ``np.any(~np.isfinite(a) | (a <= 0))`` makes three temporary arrays."""
    n = a.shape[0]
    bad = 0
    for i in range(n):
        x = a[np.uintp(i)]
        ok = x - x == 0.0 and (x > 0.0 or not positive)
        bad += 0 if ok else 1
    if bad == 0:
        return -1
    for i in range(n):
        x = a[i]
        if not (x - x == 0.0 and (x > 0.0 or not positive)):
            return i
    return -1
