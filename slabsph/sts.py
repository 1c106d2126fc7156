"""Runge-Kutta-Legendre super-time-stepping, second order (RKL2).

Meyer, Balsara & Aslam (2014, MNRAS 444, 3333), the scheme Athena++ and Phantom use to
take diffusion steps far beyond the explicit limit. One super step of length ``dt`` for
``dy/dt = L(y)`` has ``s`` stages, each one evaluation of ``L``::

    Y_0 = y^n
    Y_1 = Y_0 + mu~_1 dt L(Y_0)
    Y_j = mu_j Y_{j-1} + nu_j Y_{j-2} + (1 - mu_j - nu_j) Y_0
          + mu~_j dt L(Y_{j-1}) + gamma~_j dt L(Y_0)          (j = 2 .. s)
    y^{n+1} = Y_s

with ``w_1 = 4 / (s^2 + s - 2)``, ``b_0 = b_1 = b_2 = 1/3``, ``b_j = (j^2 + j - 2) / (2 j (j + 1))``,
``a_j = 1 - b_j``, ``mu_j = (2j - 1)/j b_j/b_{j-1}``, ``nu_j = -(j - 1)/j b_j/b_{j-2}``,
``mu~_1 = b_1 w_1``, ``mu~_j = mu_j w_1`` and ``gamma~_j = -a_{j-1} mu~_j``.

The stability polynomial is ``R_s(z) = a_s + b_s P_s(1 + w_1 z)`` (``P_s`` the Legendre
polynomial), so ``|R_s| <= 1`` for ``z = lambda dt`` in ``[-(s^2 + s - 2)/2, 0]``: with the
forward-Euler limit ``lambda dt_expl = -2`` the super step may be
``dt <= dt_expl (s^2 + s - 2) / 4`` long, and it is second-order accurate for any ``s``.

Pure functions: no state beyond what they are given; one compiled pass per stage.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Callable

import numpy as np
from numba import njit

#: The fewest stages RKL2 has (w_1 = 4 / (s^2 + s - 2) needs s >= 2).
MIN_STAGES = 2


def max_step_ratio(s: int) -> float:
    """Longest super step over the explicit limit that ``s`` stages cover: ``(s^2 + s - 2) / 4``."""
    return (s * s + s - 2) / 4.0


def rkl2_stages(ratio: float) -> int:
    """Fewest stages ``s >= 2`` with ``ratio = dt / dt_expl <= (s^2 + s - 2) / 4``."""
    if not math.isfinite(ratio):
        raise ValueError(f"super-step ratio must be finite, got {ratio!r}")
    if ratio <= max_step_ratio(MIN_STAGES):
        return MIN_STAGES
    s = max(MIN_STAGES, math.ceil(math.sqrt(2.25 + 4.0 * ratio) - 0.5))
    # the square root may round either way: settle on the exact integer condition
    while max_step_ratio(s) < ratio:
        s += 1
    while s > MIN_STAGES and max_step_ratio(s - 1) >= ratio:
        s -= 1
    return s


def plan(ratio: float, max_stages: int) -> tuple[int, int]:
    """``(cycles, stages)``: the fewest equal super steps of at most ``max_stages`` stages
    each that cover ``ratio = dt / dt_expl``, and the stages of each."""
    if max_stages < MIN_STAGES:
        raise ValueError(f"max_stages must be >= {MIN_STAGES}, got {max_stages}")
    cycles = max(1, math.ceil(ratio / max_step_ratio(max_stages)))
    while rkl2_stages(ratio / cycles) > max_stages:   # rounding of the division
        cycles += 1
    return cycles, rkl2_stages(ratio / cycles)


@lru_cache(maxsize=64)
def _coefficients(s: int) -> tuple:
    if s < MIN_STAGES:
        raise ValueError(f"RKL2 needs at least {MIN_STAGES} stages, got {s}")
    j = np.arange(s + 1, dtype=np.float64)
    b = np.full(s + 1, 1.0 / 3.0)
    jj = j[2:]
    b[2:] = (jj * jj + jj - 2.0) / (2.0 * jj * (jj + 1.0))
    a = 1.0 - b
    w1 = 4.0 / (s * s + s - 2.0)
    mu = np.zeros(s + 1)
    nu = np.zeros(s + 1)
    mu_t = np.zeros(s + 1)
    gamma_t = np.zeros(s + 1)
    mu_t[1] = b[1] * w1
    for k in range(2, s + 1):
        mu[k] = (2.0 * k - 1.0) / k * b[k] / b[k - 1]
        nu[k] = -(k - 1.0) / k * b[k] / b[k - 2]
        mu_t[k] = mu[k] * w1
        gamma_t[k] = -a[k - 1] * mu_t[k]
    for arr in (mu, nu, mu_t, gamma_t, a, b):
        arr.setflags(write=False)
    return mu, nu, mu_t, gamma_t, a, b, w1


def rkl2_coefficients(s: int) -> dict:
    """The RKL2 coefficients of an ``s``-stage super step, arrays indexed by stage ``j``
    (entry 0 unused): ``mu``, ``nu``, ``mu_tilde``, ``gamma_tilde``, and ``a``, ``b``, ``w1``."""
    mu, nu, mu_t, gamma_t, a, b, w1 = _coefficients(int(s))
    return {"mu": mu, "nu": nu, "mu_tilde": mu_t, "gamma_tilde": gamma_t, "a": a, "b": b, "w1": w1}


def rkl2_step(y0: np.ndarray, rate: Callable[[np.ndarray], np.ndarray], dt: float, s: int,
              rate0: np.ndarray | None = None) -> np.ndarray:
    """One ``s``-stage RKL2 super step of ``dy/dt = rate(y)`` over ``dt``; returns ``y^{n+1}``.

    ``rate`` is called ``s`` times (once with ``y0`` unless ``rate0 = rate(y0)`` is given,
    then ``s - 1`` times), always with a fresh array it may keep; ``y0`` is not modified.
    """
    mu, nu, mu_t, gamma_t, _, _, _ = _coefficients(int(s))
    y0 = np.ascontiguousarray(y0, dtype=np.float64)
    shape = y0.shape
    y0 = y0.reshape(-1)
    f0 = np.ascontiguousarray(rate(y0.reshape(shape).copy()) if rate0 is None else rate0,
                              dtype=np.float64).reshape(-1)
    y_older = y0
    y_old = y0 + mu_t[1] * dt * f0
    for j in range(2, s + 1):
        f = np.ascontiguousarray(rate(y_old.reshape(shape).copy()), dtype=np.float64).reshape(-1)
        y_new = np.empty_like(y0)
        _stage(float(mu[j]), float(nu[j]), float(1.0 - mu[j] - nu[j]), float(mu_t[j] * dt),
               float(gamma_t[j] * dt), y_old, y_older, y0, f, f0, y_new)
        y_older, y_old = y_old, y_new
    return y_old.reshape(shape)


@njit(cache=True)
def _stage(mu, nu, keep, mu_dt, gamma_dt, y_old, y_older, y0, f, f0, out):
    """``Y_j = mu_j Y_(j-1) + nu_j Y_(j-2) + (1 - mu_j - nu_j) Y_0 + mu~_j dt L(Y_(j-1))
    + gamma~_j dt L(Y_0)`` in one pass (summed left to right, as the NumPy expression would
    be: the same bits), where NumPy would make nine temporary arrays."""
    for i in range(out.shape[0]):
        out[i] = (mu * y_old[i] + nu * y_older[i] + keep * y0[i] + mu_dt * f[i]
                  + gamma_dt * f0[i])


def stability_polynomial(z, s: int):
    """``R_s(z)``: the factor one super step multiplies a mode of ``dy/dt = (z/dt) y`` by,
    evaluated with the stage recurrence itself (not the closed form)."""
    z = np.asarray(z, dtype=np.float64)
    return rkl2_step(np.ones_like(z), lambda y: z * y, 1.0, s)
