"""Self-gravity of an infinite slab (SPEC section 2, paper eq. 17), O(N) on sorted particles.

Particle masses are column densities, so Gauss's law gives the exact field of any
particle distribution, ``g(z) = -2 pi G (Sigma(<z) - Sigma(>z))``. A particle's own
mass is split evenly between both sides (it exerts no force on itself), so
``g_i = -2 pi G (2 C_i + m_i - M)`` with ``C_i`` the mass below particle i.

Periodic problems subtract the mean density (the Jeans swindle): the periodic
solution of ``dg/dz = -4 pi G (rho - rho_mean)`` is the slab field plus
``4 pi G rho_mean z`` and a constant fixed by ``sum_i m_i g_i = 0``. Its pair Green's
function is ``phi(d) = 2 pi G (d - d^2 / L)`` for separations ``0 <= d <= L``.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..arrays import SERIAL_BELOW, balanced_chunks, chunk_bounds


#: Target particles per chunk of the parallel prefix sum of :func:`slab_gravity`; the chunks
#: (:func:`slabsph.arrays.balanced_chunks`) depend on N alone, so the field does not depend
#: on the number of threads. (Fixed chunks of 16384 cut the seed slab's 50000 neutrals
#: into three full chunks and a short one, two full ones for one of two threads.)
_SCAN_CHUNK = 16384


@njit(cache=True, parallel=True)
def slab_gravity(z, m, G, periodic, length, g, acc=None):
    """Fill ``g`` with the slab acceleration of particles sorted by ``z`` (and add it to
    ``acc`` if given, in the same pass).

    The mass below each particle is a parallel prefix sum: each chunk sums its own masses,
    a serial pass over the chunks gives the mass below each chunk, and a second parallel
    pass runs the sum on from there."""
    n = z.shape[0]
    n_chunks = balanced_chunks(n, _SCAN_CHUNK)
    # (np.empty and explicit loops: np.zeros and .sum() would be parallel regions of their own)
    below_chunk = np.empty(n_chunks + 1)
    below_chunk[0] = 0.0
    serial = n < SERIAL_BELOW
    if serial:
        for ch in range(n_chunks):
            below_chunk[ch + 1] = _chunk_mass(m, ch, n_chunks)
    else:
        for ch in prange(n_chunks):
            below_chunk[ch + 1] = _chunk_mass(m, ch, n_chunks)
    for ch in range(n_chunks):
        below_chunk[ch + 1] += below_chunk[ch]
    total = below_chunk[n_chunks]
    c = -2.0 * np.pi * G
    slope = 4.0 * np.pi * G * total / length if periodic else 0.0
    weighted = np.empty(max(n_chunks, 1))
    if serial:
        for ch in range(n_chunks):
            weighted[ch] = _chunk_field(z, m, c, total, slope, periodic, below_chunk[ch], ch,
                                         n_chunks, g, acc)
    else:
        for ch in prange(n_chunks):
            weighted[ch] = _chunk_field(z, m, c, total, slope, periodic, below_chunk[ch], ch,
                                         n_chunks, g, acc)
    if periodic:
        mean = 0.0
        for ch in range(n_chunks):
            mean += weighted[ch]
        mean /= total
        if serial:
            for ch in range(n_chunks):
                _remove_mean(g, acc, mean, ch, n_chunks)
        else:
            for ch in prange(n_chunks):
                _remove_mean(g, acc, mean, ch, n_chunks)


@njit(cache=True, inline="always")
def _chunk_mass(m, ch, n_chunks):
    """The mass of chunk ``ch`` of :func:`slab_gravity`."""
    s = 0.0
    lo, hi = chunk_bounds(ch, n_chunks, m.shape[0])
    for i_ in range(lo, hi):
        i = np.uintp(i_)       # unsigned: no wrap-around test
        s += m[i]
    return s


@njit(cache=True, inline="always")
def _chunk_field(z, m, c, total, slope, periodic, below, ch, n_chunks, g, acc):
    """The field of chunk ``ch`` of :func:`slab_gravity` from the mass ``below`` it (and
    added to ``acc`` unless ``periodic``, whose mean is removed first); returns the chunk's
    sum of ``m g`` (periodic, else 0)."""
    work = 0.0
    lo, hi = chunk_bounds(ch, n_chunks, m.shape[0])
    for i_ in range(lo, hi):
        i = np.uintp(i_)       # unsigned: no wrap-around test
        gi = c * (2.0 * below + m[i] - total)
        below += m[i]
        if periodic:
            gi += slope * z[i]
            work += m[i] * gi
        elif acc is not None:
            acc[i] += gi
        g[i] = gi
    return work


@njit(cache=True, inline="always")
def _remove_mean(g, acc, mean, ch, n_chunks):
    """The periodic field's mean out of chunk ``ch`` of :func:`slab_gravity` (and the field
    into ``acc``)."""
    lo, hi = chunk_bounds(ch, n_chunks, g.shape[0])
    for i_ in range(lo, hi):
        i = np.uintp(i_)       # unsigned: no wrap-around test
        g[i] -= mean
        if acc is not None:
            acc[i] += g[i]


@njit(cache=True)
def slab_potential_energy(z, m, G, periodic, length):
    """Gravitational energy ``sum_{i<j} m_i m_j phi(z_j - z_i)`` with sorted ``z``.

    ``phi(d) = 2 pi G d`` for the isolated slab and ``2 pi G (d - d^2/L)`` with the
    Jeans swindle; both are O(N) with running sums of ``m``, ``m z`` and ``m z^2``.
    Its derivative with respect to ``z_k`` is ``-m_k g_k``.
    """
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    w = 0.0
    for j in range(z.shape[0]):
        zj = z[j]
        lin = zj * s0 - s1                       # sum_{i<j} m_i (z_j - z_i)
        w += m[j] * lin
        if periodic:
            quad = zj * zj * s0 - 2.0 * zj * s1 + s2   # sum_{i<j} m_i (z_j - z_i)^2
            w -= m[j] * quad / length
        s0 += m[j]
        s1 += m[j] * zj
        s2 += m[j] * zj * zj
    return 2.0 * np.pi * G * w


def direct_sum_gravity(z, m, G):
    """O(N^2) reference: ``g_i = -2 pi G sum_{j != i} m_j sign(z_i - z_j)`` (tests only)."""
    dz = z[:, None] - z[None, :]
    return -2.0 * np.pi * G * np.sum(m[None, :] * np.sign(dz), axis=1)
