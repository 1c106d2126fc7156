"""``exp`` and ``log`` that LLVM can vectorise.

Without a vector maths library (Numba's SVML support needs Intel's ``icc_rt``), every
``np.exp`` or ``np.log`` in a compiled loop stays a scalar libm call, 4-6 ns each, and keeps
the whole loop scalar. These are written in plain arithmetic, bit casts and selects, so a
loop that calls them vectorises like any other (about 1.5 ns per call on this machine's
AVX-512, memory included).

Accuracy, checked in ``tests/unit/test_vecmath.py`` against NumPy over the whole double
range: ``exp`` within 1 ulp, ``log`` within 2 ulp, ``log10`` within 4; ``inf``, ``nan``,
zero, negative and subnormal arguments give what NumPy gives (subnormal results of ``exp``
to 1e-12 relative).

Method (Cody & Waite reduction, as in Cephes and fdlibm):

* ``exp(x) = 2^k exp(r)`` with ``k = round(x / ln 2)`` and ``|r| <= ln(2)/2``; ``exp(r)`` is
  its Taylor series to ``r^13`` (truncation below 4e-18). ``2^k`` is added to the exponent
  bits of ``exp(r)``; subnormal results take one rounding multiplication by ``2^-54``.
* ``log(x) = e ln 2 + log(m)`` with ``x = m 2^e`` and ``m`` in ``[sqrt(1/2), sqrt(2))``; then
  ``log(m) = log(1 + f) = 2 atanh(s)`` with ``s = f/(2 + f)``, ``|s| <= 0.172``, summed to
  ``s^23`` and arranged as in fdlibm so that the exact ``f = m - 1`` is added last.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

#: The ``fastmath`` flags a loop calling these may use: the accuracy above is tested under
#: them. Not ``reassoc`` (nor the project's FASTMATH, which has it): reassociation may fold the
#: Cody-Waite reduction into one product with ``ln 2`` (214 ulp near the overflow).
CALLER_FASTMATH = {"contract", "arcp"}
#: :data:`CALLER_FASTMATH` without FMA contraction, for loops that must give the same bits
#: compiled in the running process and loaded from Numba's cache: with contraction the
#: closing pass did not (``configs/sod.toml``, the time step after 5 steps).
CALLER_FASTMATH_NO_FMA = CALLER_FASTMATH - {"contract"}

_LN2_HI = 6.93147180369123816490e-01      # ln 2 split so that k ln2_hi is exact for |k| < 2^11
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.4426950408889634
_INV_LN10 = 0.43429448190325176
_SQRT2 = 1.4142135623730951
_SMALLEST_NORMAL = 2.2250738585072014e-308
_TWO_54 = 18014398509481984.0
_TWO_MINUS_54 = 1.0 / _TWO_54
_LN_DBL_MAX = 709.782712893384             # exp overflows from here on
_MANTISSA_BITS = (1 << 52) - 1
_EXPONENT_ONE = 1023 << 52
_MAGNITUDE_BITS = (1 << 63) - 1


@intrinsic
def _bits_as_float(typingctx, bits):
    """The float64 whose IEEE bit pattern is the int64 ``bits`` (a register bit cast)."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())
    return types.float64(types.int64), codegen


@intrinsic
def _float_as_bits(typingctx, x):
    """The IEEE bit pattern of the float64 ``x`` as an int64."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))
    return types.int64(types.float64), codegen


@njit(cache=True, inline="always")
def exp(x):
    """``e^x`` within 1 ulp; vectorisable."""
    xc = min(max(x, -746.0), 710.0)            # beyond these the result is 0 or inf anyway
    kf = np.floor(xc * _INV_LN2 + 0.5)
    r = (xc - kf * _LN2_HI) - kf * _LN2_LO
    p = 1.6059043836821613e-10                 # 1/13!, then Horner down to 1/0!
    p = p * r + 2.08767569878681e-09
    p = p * r + 2.505210838544172e-08
    p = p * r + 2.755731922398589e-07
    p = p * r + 2.7557319223985893e-06
    p = p * r + 2.48015873015873e-05
    p = p * r + 0.0001984126984126984
    p = p * r + 0.001388888888888889
    p = p * r + 0.008333333333333333
    p = p * r + 0.041666666666666664
    p = p * r + 0.16666666666666666
    p = p * r + 0.5
    p = p * r + 1.0
    p = p * r + 1.0
    # 2^k goes straight into the exponent field of p (in [0.7, 1.42]): an integer add, which
    # no reassociation of the caller's fastmath can turn into an overflowing 2^k product
    small = xc < -708.0                        # subnormal result: scale by 2^54 less, then back
    k = np.int64(kf) + (54 if small else 0)
    out = _bits_as_float(_float_as_bits(p) + (k << 52))
    out = out * _TWO_MINUS_54 if small else out
    out = np.inf if x >= _LN_DBL_MAX else out
    return x if x != x else out


@njit(cache=True, inline="always")
def log(x):
    """Natural logarithm within 2 ulp; vectorisable."""
    tiny = x < _SMALLEST_NORMAL
    bits = _float_as_bits(x * _TWO_54 if tiny else x)        # subnormals made normal
    e = (bits >> 52) - (1023 + 54 if tiny else 1023)
    m = _bits_as_float((bits & _MANTISSA_BITS) | _EXPONENT_ONE)  # in [1, 2)
    big = m > _SQRT2
    m = m * 0.5 if big else m
    ef = np.float64(e + 1 if big else e)
    f = m - 1.0                                # exact
    s = f / (2.0 + f)                          # log(1 + f) = 2 atanh(s), |s| <= 0.172
    z = s * s
    r = 2.0 / 23.0                             # 2 atanh(s)/s - 2 = z (2/3 + 2z/5 + ...), Horner
    r = r * z + 2.0 / 21.0
    r = r * z + 2.0 / 19.0
    r = r * z + 2.0 / 17.0
    r = r * z + 2.0 / 15.0
    r = r * z + 2.0 / 13.0
    r = r * z + 2.0 / 11.0
    r = r * z + 2.0 / 9.0
    r = r * z + 2.0 / 7.0
    r = r * z + 2.0 / 5.0
    r = r * z + 2.0 / 3.0
    r = r * z
    hfsq = 0.5 * f * f                         # 2s = f - hfsq (1 - s): fdlibm's arrangement,
    out = ef * _LN2_HI - ((hfsq - (s * (hfsq + r) + ef * _LN2_LO)) - f)   # f itself unrounded
    if x == 0.0:
        out = -np.inf
    if x < 0.0 or x != x:
        out = np.nan
    if x == np.inf:
        out = np.inf
    return out


@njit(cache=True, inline="always")
def log10(x):
    """Base-10 logarithm, ``log(x) / ln 10`` (within 4 ulp); vectorisable."""
    return log(x) * _INV_LN10


@njit(cache=True, inline="always")
def order_key(x):
    """An int64 that orders the float64 ``x`` as its value (``-0.0`` just below ``+0.0``; NaN
    beyond the infinity of its sign): the bit pattern, with the magnitude bits of negative
    numbers flipped. An integer minimum or maximum vectorises, a floating-point one does not
    (not without the ``nnan`` flag); :func:`from_order_key` turns it back."""
    bits = _float_as_bits(x)
    return bits if bits >= 0 else bits ^ _MAGNITUDE_BITS


@njit(cache=True, inline="always")
def from_order_key(key):
    """The float64 of an :func:`order_key` (the flip is its own inverse)."""
    return _bits_as_float(key if key >= 0 else key ^ _MAGNITUDE_BITS)
