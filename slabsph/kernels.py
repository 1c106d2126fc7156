"""The M4 cubic-spline kernel in one dimension (Monaghan & Lattanzio 1985).

``W(r, h) = (2 / (3 h)) w(q)``, ``q = r / h``, support ``2 h``, with

    w(q) = 1 - 3/2 q^2 + 3/4 q^3   for 0 <= q < 1
           1/4 (2 - q)^3           for 1 <= q < 2
           0                       otherwise.

All functions are scalar Numba leaves used inside the pair loops; ``r >= 0``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Kernel support radius in units of h.
SUPPORT = 2.0
#: 1D normalisation constant sigma of ``W = sigma / h * w(q)``.
NORM_1D = 2.0 / 3.0
#: LLVM fast-math flags of the hot pair loops: reassociation and contraction (FMA) only.
#: No ``nnan``/``ninf``, so that NaN and infinity still propagate to the state checks.
FASTMATH = {"reassoc", "contract", "nsz", "arcp"}
#: :data:`FASTMATH` without FMA contraction, for loops that must give the same bits whether
#: their kernel was compiled in the running process or loaded from Numba's cache (a restart
#: does the latter): with contraction allowed, the force walks did not (the accelerations of
#: ``configs/sod.toml`` after the first evaluation, 1.4e-14 apart).
FASTMATH_NO_FMA = FASTMATH - {"contract"}


@njit(cache=True, inline="always")
def m4_shape3(q):
    r"""Unnormalised ``(w, w', w'', w''')`` for ``0 <= q < 2`` (the callers stop at
    ``q >= 2``): ``W = NORM_1D w / h``, ``dW/dr = NORM_1D w' / h^2``,
    ``dW/dh = -NORM_1D (w + q w') / h^2``, and so on (:func:`m4_h_terms`). The one place of
    the polynomials: the pair loops evaluate them once per pair and apply the powers of
    ``1/h`` once per sum (unused values are optimised away). In the scalar walks this
    branch measured faster than the branch-free form ``(2-q)_+^3/4 - (1-q)_+^3``, which the
    vectorised sweeps use (:func:`m4_h_moments_masked`)."""
    if q < 1.0:
        return 1.0 - q * q * (1.5 - 0.75 * q), q * (2.25 * q - 3.0), 4.5 * q - 3.0, 4.5
    t = 2.0 - q
    return 0.25 * t * t * t, -0.75 * t * t, 1.5 * t, -1.5


@njit(cache=True, inline="always")
def m4_shape2(q):
    """``(w, w', w'')`` of :func:`m4_shape3`, ``0 <= q < 2``."""
    w, dw, d2w, _ = m4_shape3(q)
    return w, dw, d2w


@njit(cache=True, inline="always")
def m4_shape(q):
    """``(w, w')`` of :func:`m4_shape3`, ``0 <= q < 2``."""
    w, dw, _, _ = m4_shape3(q)
    return w, dw


@njit(cache=True, inline="always")
def m4_dshape(q):
    """Unnormalised ``w'(q)`` for any ``q >= 0`` (zero from ``q = 2``)."""
    return m4_shape3(q)[1] if q < SUPPORT else 0.0


@njit(cache=True, inline="always")
def m4_h_moments(q):
    """Per-neighbour moments ``(w, q w', q^2 w'', q^3 w''', w', q w'', q^2 w''')`` of
    :func:`m4_shape3`, ``0 <= q < 2``. The h-derivatives of kernel sums are fixed linear
    combinations of them (:func:`h_terms_from_moments`), so the pair loops sum the moments,
    which costs fewer operations per pair, and combine the sums once per particle."""
    w, dw, d2w, d3w = m4_shape3(q)
    qd2w = q * d2w
    qqd3w = q * q * d3w
    return w, q * dw, q * qd2w, q * qqd3w, dw, qd2w, qqd3w


@njit(cache=True, inline="always")
def m4_h_moments_masked(q):
    """The moments of :func:`m4_h_moments` for any ``q >= 0`` (all zero from ``q = 2``),
    branch-free: ``w = (2-q)_+^3/4 - (1-q)_+^3`` and its derivatives, with selects only. The
    form of the vectorised offset sweeps, which evaluate a fixed number of neighbours per
    particle whether or not they are inside the support."""
    a = max(2.0 - q, 0.0)
    b = max(1.0 - q, 0.0)
    w = 0.25 * a * a * a - b * b * b
    dw = 3.0 * b * b - 0.75 * a * a
    d2w = 1.5 * a - 6.0 * b
    d3w = (6.0 if q < 1.0 else 0.0) - (1.5 if q < SUPPORT else 0.0)
    qd2w = q * d2w
    qqd3w = q * q * d3w
    return w, q * dw, q * qd2w, q * qqd3w, dw, qd2w, qqd3w


@njit(cache=True, inline="always")
def m4_shape_masked(q):
    """``w(q)`` for any ``q >= 0`` (zero from ``q = 2``), branch-free (see
    :func:`m4_h_moments_masked`)."""
    a = max(2.0 - q, 0.0)
    b = max(1.0 - q, 0.0)
    return 0.25 * a * a * a - b * b * b


@njit(cache=True, inline="always")
def m4_dshape_masked(q):
    """``w'(q)`` for any ``q >= 0`` (zero from ``q = 2``), branch-free (see
    :func:`m4_h_moments_masked`)."""
    a = max(2.0 - q, 0.0)
    b = max(1.0 - q, 0.0)
    return 3.0 * b * b - 0.75 * a * a


@njit(cache=True, inline="always")
def h_terms_from_moments(a0, a1, a2, a3, b0, b1, b2):
    r"""The h-derivative terms from the moments of :func:`m4_h_moments` (or their sums), in
    units of ``NORM_1D / h`` (``D = h d/dh``):

    * ``w`` (``W``), ``w + q w'`` (``-D W``), ``2 w + 4 q w' + q^2 w''`` (``h^2 W_hh``),
      ``6 w + 18 q w' + 9 q^2 w'' + q^3 w'''`` (``-h^3 W_hhh``);
    * ``w'`` (``h dW/dr``), ``2 w' + q w''`` (``-h^2 (dW/dr)_h``),
      ``6 w' + 6 q w'' + q^2 w'''`` (``h^3 (dW/dr)_hh``).
    """
    return (a0, a0 + a1, 2.0 * a0 + 4.0 * a1 + a2, 6.0 * a0 + 18.0 * a1 + 9.0 * a2 + a3,
            b0, 2.0 * b0 + b1, 6.0 * (b0 + b1) + b2)


@njit(cache=True, inline="always")
def m4_h_terms(q):
    """The h-derivative terms of :func:`h_terms_from_moments` of one neighbour at ``q``."""
    a0, a1, a2, a3, b0, b1, b2 = m4_h_moments(q)
    return h_terms_from_moments(a0, a1, a2, a3, b0, b1, b2)


@njit(cache=True, inline="always")
def w_m4(r, h):
    """Kernel value ``W(r, h)``."""
    q = r / h
    return NORM_1D / h * m4_shape(q)[0] if q < SUPPORT else 0.0


@njit(cache=True, inline="always")
def dwdr_m4(r, h):
    """Radial derivative ``dW/dr (r, h)`` (<= 0). Multiply by ``sign(z_i - z_j)`` for ``dW_ij/dz_i``."""
    return NORM_1D / (h * h) * m4_dshape(r / h)


@njit(cache=True, inline="always")
def dwdh_m4(r, h):
    """Derivative with respect to the smoothing length, ``dW/dh = -(W + r dW/dr) / h`` in 1D."""
    q = r / h
    return -NORM_1D / (h * h) * m4_h_terms(q)[1] if q < SUPPORT else 0.0


@njit(cache=True)
def kernel_values(r, h, out_w, out_dw):
    """Vectorised kernel and gradient for tests and plotting: fills ``out_w``, ``out_dw``."""
    for k in range(r.shape[0]):
        out_w[k] = w_m4(abs(r[k]), h)
        out_dw[k] = np.sign(r[k]) * dwdr_m4(abs(r[k]), h)
