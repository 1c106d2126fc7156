"""Time integrators; the fixed order of the stages of one step lives here.

* ``leapfrog``: kick-drift-kick (second order). Half kick of ``v`` and ``u`` with the
  current rates, drift of ``z`` by a full step, a predicted ``v, u`` at the end of the
  step for the rate evaluation (as Phantom does), then the closing half kick.
* ``euler``: the paper's first-order scheme, ``z += dt v``, ``v += dt a``, ``u += dt du/dt``.

``evaluate(ps)`` recomputes every rate of the particle set in place (it may reorder it).
"""

from __future__ import annotations


def leapfrog_step(ps, dt: float, evaluate, evolve_u: bool) -> None:
    ps.v_half[:] = ps.v + 0.5 * dt * ps.acc
    ps.z += dt * ps.v_half
    ps.v[:] = ps.v_half + 0.5 * dt * ps.acc          # predictor for the rates
    if evolve_u:
        ps.u_half[:] = ps.u + 0.5 * dt * ps.dudt
        ps.u[:] = ps.u_half + 0.5 * dt * ps.dudt
    evaluate(ps)
    ps.v[:] = ps.v_half + 0.5 * dt * ps.acc
    if evolve_u:
        ps.u[:] = ps.u_half + 0.5 * dt * ps.dudt


def euler_step(ps, dt: float, evaluate, evolve_u: bool) -> None:
    ps.z += dt * ps.v
    ps.v += dt * ps.acc
    if evolve_u:
        ps.u += dt * ps.dudt
    evaluate(ps)


INTEGRATORS = {"leapfrog": leapfrog_step, "euler": euler_step}
