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
from numba import njit


@njit(cache=True)
def slab_gravity(z, m, G, periodic, length, g):
    """Fill ``g`` with the slab acceleration of particles sorted by ``z``."""
    n = z.shape[0]
    total = 0.0
    for i in range(n):
        total += m[i]
    below = 0.0
    for i in range(n):
        g[i] = -2.0 * np.pi * G * (2.0 * below + m[i] - total)
        below += m[i]
    if periodic:
        rho_mean = total / length
        mean = 0.0
        for i in range(n):
            g[i] += 4.0 * np.pi * G * rho_mean * z[i]
            mean += m[i] * g[i]
        mean /= total
        for i in range(n):
            g[i] -= mean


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
