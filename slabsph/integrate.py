"""Time integrators; the fixed order of the stages of one step lives here.

* ``leapfrog``: kick-drift-kick (second order). Half kick of ``v`` and ``u`` with the
  current rates, drift of ``z`` by a full step, a predicted ``v, u`` at the end of the
  step for the rate evaluation (as Phantom does), then the closing half kick.
* ``euler``: the paper's first-order scheme, ``z += dt v``, ``v += dt a``, ``u += dt du/dt``.

Both also advance the smoothing length as the initial guess of the next density solve,
``dh/dt = h div v`` (``h rho`` is constant per particle in 1D, eq. 3), so that the
h-rho iteration usually needs a single neighbour walk. Each stage is one fused Numba
loop over the particles.

``evaluate(ps)`` recomputes every rate of the particle set in place (it may reorder it).
"""

from __future__ import annotations

from numba import njit, prange


@njit(cache=True, inline="always")
def _predict_h(h, divv, dt):
    """``h exp(dt div v)`` to first order, kept within a factor of 2."""
    f = 1.0 + dt * divv
    return h * min(max(f, 0.5), 2.0)


@njit(cache=True, parallel=True)
def _kick_drift(z, v, acc, v_half, u, dudt, u_half, h, divv, dt, evolve_u):
    """Leapfrog opening half kick, drift, and the predicted end-of-step ``v`` and ``u``."""
    half = 0.5 * dt
    for i in prange(z.shape[0]):
        vh = v[i] + half * acc[i]
        v_half[i] = vh
        z[i] += dt * vh
        v[i] = vh + half * acc[i]
        if evolve_u:
            uh = u[i] + half * dudt[i]
            u_half[i] = uh
            u[i] = uh + half * dudt[i]
        h[i] = _predict_h(h[i], divv[i], dt)


@njit(cache=True, parallel=True)
def _closing_kick(v, acc, v_half, u, dudt, u_half, dt, evolve_u):
    half = 0.5 * dt
    for i in prange(v.shape[0]):
        v[i] = v_half[i] + half * acc[i]
        if evolve_u:
            u[i] = u_half[i] + half * dudt[i]


@njit(cache=True, parallel=True)
def _euler_update(z, v, acc, u, dudt, h, divv, dt, evolve_u):
    for i in prange(z.shape[0]):
        z[i] += dt * v[i]
        v[i] += dt * acc[i]
        if evolve_u:
            u[i] += dt * dudt[i]
        h[i] = _predict_h(h[i], divv[i], dt)


@njit(cache=True, parallel=True)
def ion_predictor(z, v, v_start, B, dBdt, dBdt_start, dt, with_field):
    """The ions' start of a step: ``v_start = v``, ``dBdt_start = dBdt``, and the Euler
    predictor ``z += dt v`` (and ``B += dt dB/dt`` where eq. 14 integrates the field).
    ``v`` is the velocity the step carries the ions with."""
    for a in prange(z.shape[0]):
        v_start[a] = v[a]
        dBdt_start[a] = dBdt[a]
        z[a] += dt * v[a]
        if with_field:
            B[a] += dt * dBdt[a]


@njit(cache=True, parallel=True)
def ion_corrector(z, v, v_start, B, dBdt, dBdt_start, dt, with_field):
    """The trapezoidal correction of :func:`ion_predictor` with the end-of-step rates,
    ``z += dt/2 (v - v_start)`` (and the same for ``B``)."""
    half = 0.5 * dt
    for a in prange(z.shape[0]):
        z[a] += half * (v[a] - v_start[a])
        if with_field:
            B[a] += half * (dBdt[a] - dBdt_start[a])


def leapfrog_step(ps, dt: float, evaluate, evolve_u: bool) -> None:
    _kick_drift(ps.z, ps.v, ps.acc, ps.v_half, ps.u, ps.dudt, ps.u_half, ps.h, ps.divv, dt, evolve_u)
    evaluate(ps)
    _closing_kick(ps.v, ps.acc, ps.v_half, ps.u, ps.dudt, ps.u_half, dt, evolve_u)


def euler_step(ps, dt: float, evaluate, evolve_u: bool) -> None:
    _euler_update(ps.z, ps.v, ps.acc, ps.u, ps.dudt, ps.h, ps.divv, dt, evolve_u)
    evaluate(ps)


INTEGRATORS = {"leapfrog": leapfrog_step, "euler": euler_step}
