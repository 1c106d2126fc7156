"""Time integrators; the fixed order of the stages of one step lives here.

A step is the integrator's opening stage (:attr:`Integrator.open`), the evaluation of every
rate, and one closing pass (:func:`close_step`): leapfrog's closing half kick, the viscosity
switch and the neutrals' time-step minima. They share the pass because each is a few
operations per particle, and at large N a pass over memory of their own costs more than
their arithmetic.

* ``leapfrog``: kick-drift-kick (second order). Half kick of ``v`` and ``u`` with the
  current rates, drift of ``z`` by a full step, a predicted ``v, u`` at the end of the
  step for the rate evaluation (as Phantom does), then the closing half kick.
* ``euler``: the paper's first-order scheme, ``z += dt v``, ``v += dt a``, ``u += dt du/dt``.

The density solve that follows either opening starts from ``h`` advanced over the step,
``dh/dt = h div v`` (:func:`slabsph.physics.hydro.predicted_h`), chunk by chunk inside
its sweep rather than in the opening pass (at N = 1e6 that pass is bound by memory, and
``h`` and ``div v`` were three of its thirteen streams). Each stage is one fused Numba
loop over the particles.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from numba import njit, prange

from . import vecmath
from .arrays import SERIAL_BELOW, balanced_chunks, chunk_bounds
from .physics.hydro import switched_alpha
from .timestep import (CHUNK, alfven_speed, keep_larger, limits_from_rates, neutral_rates,
                       smallest)


@njit(cache=True, inline="always")
def _kick_drift_at(i, z, v, acc, v_half, u, dudt, u_half, dt, evolve_u):
    half = 0.5 * dt
    vh = v[i] + half * acc[i]
    v_half[i] = vh
    z[i] += dt * vh
    v[i] = vh + half * acc[i]
    if evolve_u:
        uh = u[i] + half * dudt[i]
        u_half[i] = uh
        u[i] = uh + half * dudt[i]


@njit(cache=True, parallel=True, error_model="numpy")
def _kick_drift(z, v, acc, v_half, u, dudt, u_half, dt, evolve_u):
    """Leapfrog opening half kick, drift, and the predicted end-of-step ``v`` and ``u``
    (serial below :data:`slabsph.arrays.SERIAL_BELOW` particles, as the loops below)."""
    n = z.shape[0]
    if n < SERIAL_BELOW:
        for i in range(n):
            _kick_drift_at(i, z, v, acc, v_half, u, dudt, u_half, dt, evolve_u)
    else:
        for i in prange(n):
            _kick_drift_at(i, z, v, acc, v_half, u, dudt, u_half, dt, evolve_u)


@njit(cache=True, inline="always")
def _euler_at(i, z, v, acc, u, dudt, dt, evolve_u):
    z[i] += dt * v[i]
    v[i] += dt * acc[i]
    if evolve_u:
        u[i] += dt * dudt[i]


@njit(cache=True, parallel=True, error_model="numpy")
def _euler_update(z, v, acc, u, dudt, dt, evolve_u):
    n = z.shape[0]
    if n < SERIAL_BELOW:
        for i in range(n):
            _euler_at(i, z, v, acc, u, dudt, dt, evolve_u)
    else:
        for i in prange(n):
            _euler_at(i, z, v, acc, u, dudt, dt, evolve_u)


@njit(cache=True, inline="always")
def _predict_ion(a, z, v, v_start, B, dBdt, dBdt_start, dt, with_field):
    v_start[a] = v[a]
    dBdt_start[a] = dBdt[a]
    z[a] += dt * v[a]
    if with_field:
        B[a] += dt * dBdt[a]


@njit(cache=True, parallel=True, error_model="numpy")
def ion_predictor(z, v, v_start, B, dBdt, dBdt_start, dt, with_field):
    """The ions' start of a step: ``v_start = v``, ``dBdt_start = dBdt``, and the Euler
    predictor ``z += dt v`` (and ``B += dt dB/dt`` where eq. 14 integrates the field).
    ``v`` is the velocity the step carries the ions with."""
    n = z.shape[0]
    if n < SERIAL_BELOW:
        for a in range(n):
            _predict_ion(a, z, v, v_start, B, dBdt, dBdt_start, dt, with_field)
    else:
        for a in prange(n):
            _predict_ion(a, z, v, v_start, B, dBdt, dBdt_start, dt, with_field)


@njit(cache=True, inline="always")
def _correct_ion(a, z, v, v_start, B, dBdt, dBdt_start, half, with_field):
    z[a] += half * (v[a] - v_start[a])
    if with_field:
        B[a] += half * (dBdt[a] - dBdt_start[a])


@njit(cache=True, parallel=True, error_model="numpy")
def ion_corrector(z, v, v_start, B, dBdt, dBdt_start, dt, with_field):
    """The trapezoidal correction of :func:`ion_predictor` with the end-of-step rates,
    ``z += dt/2 (v - v_start)`` (and the same for ``B``)."""
    half = 0.5 * dt
    n = z.shape[0]
    if n < SERIAL_BELOW:
        for a in range(n):
            _correct_ion(a, z, v, v_start, B, dBdt, dBdt_start, half, with_field)
    else:
        for a in prange(n):
            _correct_ion(a, z, v, v_start, B, dBdt, dBdt_start, half, with_field)


@njit(cache=True)
def ions_from_drift_state(z, B, z0, y, slot, ids, with_field):
    """The ions at the state ``y`` of a super-time-stepped drift, held in a fixed order
    (``slot[id]`` is an ion's place in it; the ions themselves are re-sorted by position
    as they move): ``z = z0 + y[:n]`` (``z0`` the positions at the start, in the fixed order)
    and, ``with_field``, ``B = y[n:]``."""
    n = z.shape[0]
    for a in range(n):
        k = slot[ids[a]]
        z[a] = z0[k] + y[k]
        if with_field:
            B[a] = y[n + k]


@njit(cache=True)
def drift_state_rate(rate, v_d, dbdt, slot, ids, with_field):
    """The rate of the drift state of :func:`ions_from_drift_state`, in its fixed order, from
    the ions' drift velocities ``v_d`` (and, ``with_field``, field rates ``dbdt``)."""
    n = v_d.shape[0]
    for a in range(n):
        k = slot[ids[a]]
        rate[k] = v_d[a]
        if with_field:
            rate[n + k] = dbdt[a]


@njit(cache=True, inline="always", fastmath=vecmath.CALLER_FASTMATH_NO_FMA)
def _close_chunk(i0, i1, scheme, kick, evolve_u, dt, inv_dt, have_history, switch, limits, v,
                 acc, v_half, u, dudt, u_half, alpha, divv, divv_old, h, c, mu_max, B, rho):
    """The closing pass over the particles ``[i0, i1)``: the order keys of their largest
    :func:`slabsph.timestep.neutral_rates`."""
    _, alpha_max, alpha_min, decay = switch
    paper, beta_over_alpha, with_alfven = limits
    half = 0.5 * dt
    rate_c = vecmath.order_key(0.0)
    rate_a = rate_c
    for i_ in range(i0, i1):
        i = np.uintp(i_)           # unsigned: no wrap-around test, so the loop vectorises
        vi = v[i]
        if kick:
            vi = v_half[i] + half * acc[i]
            v[i] = vi
            if evolve_u:
                u[i] = u_half[i] + half * dudt[i]
        hinv = 1.0 / h[i]
        a = alpha[i]
        if scheme != 0:
            a = switched_alpha(a, divv[i], divv_old[i], h[i], hinv, c[i], dt, inv_dt,
                               have_history, scheme, alpha_max, alpha_min, decay)
            alpha[i] = a
        divv_old[i] = divv[i]
        v_a = alfven_speed(B[i], rho[i]) if with_alfven else 0.0
        r_c, r_a = neutral_rates(paper, hinv, vi, c[i], acc[i], a, beta_over_alpha, mu_max[i],
                                 v_a)
        rate_c = keep_larger(rate_c, r_c)
        rate_a = keep_larger(rate_a, r_a)
    return rate_c, rate_a


def _compile_close_step(scheme: int):
    """The closing pass of :func:`close_step` for the switch scheme ``scheme``; it returns
    the two time-step minima. The scheme is a constant of the compiled loop: where it is
    not, the vectorised loop evaluates both schemes' branches (each with an ``exp``) for
    every particle. One function per scheme, so that a run compiles only its own (each
    copy costs seconds of a cold start). No FMA contraction
    (:data:`slabsph.vecmath.CALLER_FASTMATH_NO_FMA`): compiled and cached code then agree,
    for some 1.5 ns per particle of its 9-10 (N = 1e5, 1 thread)."""

    @njit(cache=True, parallel=True, fastmath=vecmath.CALLER_FASTMATH_NO_FMA)
    def close_pass(kick, evolve_u, dt, have_history, switch, limits, v, acc, v_half, u, dudt,
                   u_half, alpha, divv, divv_old, h, c, mu_max, B, rho):
        inv_dt = 1.0 / dt if dt > 0.0 else 0.0
        n = v.shape[0]
        n_chunks = balanced_chunks(n, CHUNK)
        cour = np.empty(n_chunks)
        accel = np.empty(n_chunks)
        for k in prange(n_chunks):
            i0, i1 = chunk_bounds(k, n_chunks, n)
            keys = _close_chunk(i0, i1, scheme, kick, evolve_u, dt, inv_dt, have_history,
                                switch, limits, v, acc, v_half, u, dudt, u_half, alpha, divv,
                                divv_old, h, c, mu_max, B, rho)
            cour[k], accel[k] = limits_from_rates(keys[0], keys[1])
        return smallest(cour, n_chunks), smallest(accel, n_chunks)

    return close_pass


#: :func:`_compile_close_step` of each switch scheme (0 constant alpha, 1 and 2 the switches
#: of :func:`slabsph.physics.hydro.switched_alpha`).
_CLOSE_PASSES = {scheme: _compile_close_step(scheme) for scheme in (0, 1, 2)}


def close_step(ps, dt: float, kick: bool, evolve_u: bool, have_history: bool, switch: tuple,
               limits: tuple) -> tuple[float, float]:
    """End a step of ``dt`` of the neutrals ``ps``, after the evaluation of its rates.

    * ``kick``: leapfrog's closing half kick, ``v = v_half + dt/2 a`` (and ``u`` ``evolve_u``);
    * the viscosity switch ``switch = (scheme, alpha_max, alpha_min, decay)`` advances
      ``alpha`` over ``dt`` (:func:`slabsph.physics.hydro.switched_alpha`; scheme 0: constant),
      and ``divv_old`` takes ``div v``, the history of the next step;
    * returns the time-step minima ``(min h / signal, min h / |a|)`` of the new state
      (:func:`slabsph.timestep.neutral_rates`, ``limits = (paper, beta/alpha,
      with_alfven)``), for :func:`slabsph.timestep.neutral_step_size`.
    """
    scheme, alpha_max, alpha_min, decay = switch
    paper, beta_over_alpha, with_alfven = limits
    close_pass = _CLOSE_PASSES[int(scheme)]
    cour, accel = close_pass(bool(kick), bool(evolve_u), float(dt), bool(have_history),
                             (int(scheme), float(alpha_max), float(alpha_min), float(decay)),
                             (bool(paper), float(beta_over_alpha), bool(with_alfven)),
                             ps.v, ps.acc, ps.v_half, ps.u, ps.dudt, ps.u_half, ps.alpha,
                             ps.divv, ps.divv_old, ps.h, ps.c, ps.mu_max, ps.B, ps.rho)
    return float(cour), float(accel)


def _leapfrog_open(ps, dt: float, evolve_u: bool) -> None:
    _kick_drift(ps.z, ps.v, ps.acc, ps.v_half, ps.u, ps.dudt, ps.u_half, dt, evolve_u)


def _euler_open(ps, dt: float, evolve_u: bool) -> None:
    _euler_update(ps.z, ps.v, ps.acc, ps.u, ps.dudt, dt, evolve_u)


@dataclass(frozen=True)
class Integrator:
    """The stages of one integrator around the evaluation of the rates."""

    #: ``open(ps, dt, evolve_u)``: everything before the evaluation of a step of ``dt``
    open: Callable
    #: whether :func:`close_step` ends the step with a half kick
    closing_kick: bool


INTEGRATORS = {"leapfrog": Integrator(_leapfrog_open, True), "euler": Integrator(_euler_open, False)}
