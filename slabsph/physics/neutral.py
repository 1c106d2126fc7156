"""Derivative evaluation of the neutral fluid: one place for the order of the sweeps.

sort -> ghosts -> density and h (eq. 3), and in the same sweep the equation of state,
magnetic and pressure terms -> pressure, viscosity and energy sums (eq. 12, SPEC section 3)
-> boundary-band extrapolation (free slab) -> slab gravity (eq. 17).

The extended (ghost-padded) copies live in work arrays that are reused from step to
step, each filled for all its fields in one pass (:meth:`GhostLayout.fill`).

In the ideal-MHD limit the field is frozen into the neutrals, ``B_i = (B/rho)_i rho_i``
with ``(B/rho)_i`` constant, and pushes through the magnetic pressure ``B^2/(2 mu0)``
added to the gas pressure in the momentum equation (16). A ``pressure`` boundary
subtracts the constant ``P_ext`` from that total pressure: a uniform state then exerts
no force and a free surface feels ``P_ext``.

:class:`NeutralHydro` is the thin wrapper around the Numba kernels of
:mod:`slabsph.physics.hydro`: it checks and prepares contiguous float64 arrays, unpacks
the parameters into scalars, and copies results back to the real particles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import arrays
from ..boundary import POSITION, SCALAR, VECTOR, band_sizes, extrapolate_bands
from ..errors import SmoothingLengthError
from ..kernels import SUPPORT
from ..neighbours import support_reach, supports_in_order
from . import gravity, hydro

#: A stand-in for an array argument a kernel is told not to touch.
_NO_ARRAY = np.empty(0)

_SWITCH_CODES = {"constant": 0, "morris_monaghan": 1, "cullen_dehnen": 2}


@dataclass(frozen=True)
class HydroParams:
    eta: float
    h_tol: float
    h_max_iter: int
    switch: int
    alpha: float
    beta_over_alpha: float
    alpha_min: float
    decay: float
    eps: float

    @classmethod
    def from_config(cls, cfg) -> "HydroParams":
        vc = cfg.viscosity
        return cls(
            eta=cfg.particles.eta, h_tol=cfg.particles.h_tolerance,
            h_max_iter=cfg.particles.h_max_iterations, switch=_SWITCH_CODES[vc.switch],
            alpha=vc.alpha, beta_over_alpha=(vc.beta / vc.alpha if vc.alpha > 0 else 0.0),
            alpha_min=vc.alpha_min, decay=vc.decay, eps=vc.softening,
        )

    def initial_alpha(self) -> float:
        """Starting alpha: the constant value, or the switch's floor."""
        return self.alpha if self.switch == 0 else self.alpha_min


def unphysical_state(ps) -> str:
    """What makes the neutrals' state unphysical, for the message of a failed density solve:
    the positions, velocities and internal energies that are not finite, and internal
    energies at or below zero (the sound speed of such a particle is NaN, and so is every
    rate it enters). ``""`` when there are none. Only on the error path: it costs passes over
    the particles."""
    facts = []
    for name in ("z", "v", "u"):
        bad = ~np.isfinite(getattr(ps, name))
        if bad.any():
            facts.append(f"{int(bad.sum())} neutrals with a non-finite {name} "
                         f"(the first, id {int(ps.ids[int(np.argmax(bad))])})")
    u = np.where(np.isfinite(ps.u), ps.u, np.inf)
    low = int(np.argmin(u))
    if u[low] <= 0.0:
        facts.append(f"{int(np.count_nonzero(u <= 0.0))} neutrals with u <= 0 (the lowest, "
                     f"u = {u[low]:.4g} at id {int(ps.ids[low])}, z = {ps.z[low]:.6g})")
    return ("; the state is unphysical: " + ", ".join(facts)) if facts else ""


class NeutralHydro:
    """SPH sums of the neutral species on a bounded domain."""

    def __init__(self, params: HydroParams, boundary, eos, ideal_mhd: bool = False,
                 p_ext: float = 0.0, G: float = 0.0, cooling=None):
        self.params = params
        self.boundary = boundary
        self.eos = eos
        self.ideal_mhd = ideal_mhd
        self.p_ext = p_ext
        self.G = G
        self.cooling = cooling
        self.layout = None
        self.h_max = 0.0                   # the largest h of the last density solve
        self._extended_zvm = None
        self._extended_pressure = None
        self._zero_B = None                # the B array last zeroed (nothing else writes it)
        self._zero_grav = None             # the same for the gravity, with G = 0
        self._work = arrays.WorkBuffers()

    def evaluate(self, ps, coupling=None, guess_dt: float = 0.0) -> None:
        """Every rate of the neutrals at their current positions, velocities, energies.

        ``coupling(ps, layout)``, if given, runs after the densities and returns an extra
        acceleration (the ion-neutral drag) added before the boundary extrapolation.
        ``guess_dt``: the step the neutrals have just taken (see :meth:`density`).
        """
        self.density(ps, with_h_x=coupling is not None, guess_dt=guess_dt)
        extra = coupling(ps, self.layout) if coupling is not None else None
        self.forces(ps)
        if extra is not None:
            arrays.increase(ps.acc, extra)
        if self.boundary.kind == "extrapolate":
            self.extrapolate_boundary_rates(ps)
        if self.G > 0.0:
            gravity.slab_gravity(ps.z, ps.m, self.G, self.boundary.periodic, self.boundary.length,
                                 ps.grav, ps.acc)
        elif ps.grav is not self._zero_grav:
            ps.grav[:] = 0.0               # no gravity: zeroed once per array, not every step
            self._zero_grav = ps.grav
        if self.cooling is not None:
            self.add_cooling(ps)

    def add_cooling(self, ps) -> None:
        """Energy source of eq. (20): ``du/dt -= Omega`` (eqs. 21, 28-30). Local, so never
        extrapolated at the boundary (the heating Gamma_AD of band particles already is)."""
        cool = self.cooling
        sources = (ps.heat_ad, ps.heat_cr, ps.dudt)
        if self.eos.isothermal:
            cool.cooling_into(ps.rho, self.eos.temperature(ps.u), ps.cool, ps.cool_beta,
                              sources=sources)
        else:                      # T = u kelvin_per_u, with no temperature array
            cool.cooling_into(ps.rho, ps.u, ps.cool, ps.cool_beta, self.eos.kelvin_per_u,
                              sources=sources)

    # -- density -------------------------------------------------------------------
    def density(self, ps, with_h_x: bool = True, guess_dt: float = 0.0) -> None:
        """Summation density and h of every particle, plus grad-h factor and div v. The
        ghost layer covers the supports of ``h`` and, ``with_h_x`` (the ions' sums use this
        layout), of ``h_x``. The solve starts from the stored ``h``, advanced with the
        stored ``div v`` over ``guess_dt`` (the step the particles have just moved; 0: as
        stored) by :func:`slabsph.physics.hydro.predicted_h`. The layer is sized from the
        stored ``h`` with a margin of 1.25; where the solved ``h`` outgrows it, the solve is
        repeated in a wider layer, from that solution."""
        # (no layer, so no widest support, at free ends: the loop ends after one solve)
        ghosts = self.boundary.has_ghosts
        supports = ((ps.h, ps.h_x) if with_h_x else (ps.h,)) if ghosts else ()
        in_order, widest = self.boundary.wrap_and_scan(ps.z, supports)
        ps.sort_by_position(in_order)
        width = 1.25 * SUPPORT * widest if ghosts else np.inf
        prm = self.params
        for attempt in range(8):
            if self.boundary.has_ghosts and width >= self.boundary.length:
                i = int(np.argmax(ps.h))
                raise SmoothingLengthError(
                    f"smoothing length of neutral id {int(ps.ids[i])} at z = {ps.z[i]:.6g} grew to "
                    f"{ps.h[i]:.4g}, beyond the domain length {self.boundary.length:.4g}"
                    + unphysical_state(ps))
            lay = self.boundary.ghosts(ps.z, width)
            n_ext = lay.n_ext
            z, v, m = lay.extended((ps.z, ps.v, ps.m), (POSITION, VECTOR, SCALAR),
                                   self._work.many(("z", "v", "m"), n_ext))
            failed, h_max = hydro.density_h_kernel(z, m, v, lay.first, lay.last, prm.eta,
                                                   prm.h_tol, prm.h_max_iter, ps.h, ps.rho,
                                                   ps.omega, ps.divv, ps.h_iter,
                                                   guess_dt if attempt == 0 else 0.0,
                                                   self._pressure_outputs(ps, lay))
            if SUPPORT * h_max < width:
                break
            width = 1.25 * SUPPORT * h_max
        else:  # pragma: no cover - pathological
            raise SmoothingLengthError("smoothing lengths keep outgrowing the ghost layer")
        if failed:
            bad = int(np.argmin(ps.h_iter))
            raise SmoothingLengthError(
                f"h-rho iteration did not converge for particle id {int(ps.ids[bad])} at "
                f"z = {ps.z[bad]:.6g} within {prm.h_max_iter} iterations" + unphysical_state(ps))
        self.layout = lay
        self.h_max = h_max
        self._extended_zvm = (z, v, m)
        if not self.ideal_mhd and ps.B is not self._zero_B:
            ps.B[:] = 0.0                  # no field: zeroed once per array, not every step
            self._zero_B = ps.B

    def _pressure_outputs(self, ps, lay) -> tuple:
        """The arguments with which the density sweep also computes the equation of state,
        the frozen-in field (ideal MHD) and the pressure terms of the force sweep
        (:func:`slabsph.physics.hydro._pressure_terms_range`), these straight into the real
        slots of their extended arrays, kept for :meth:`forces`. Without a field or an
        external pressure the momentum and the first law take the same term, one array."""
        n_ext = lay.n_ext
        p_force, hinv = self._work.many(("p_force_ext", "hinv_ext"), n_ext)
        gas_term = self.ideal_mhd or self.p_ext != 0.0
        p_gas = self._work.get("p_gas_ext", n_ext) if gas_term else p_force
        real = slice(lay.first, lay.last)
        self._extended_pressure = (p_force, p_gas, hinv)
        # (not p_force twice: an output that overlaps another fails LLVM's run-time overlap
        # check, and the loop runs its scalar version, 6.8x slower at N = 1e6)
        return (ps.u, *self.eos.kernel_constants, self.ideal_mhd, ps.b_per_rho, ps.B,
                self.p_ext, ps.p, ps.c, p_force[real], p_gas[real] if gas_term else _NO_ARRAY,
                hinv[real], gas_term)

    # -- forces --------------------------------------------------------------------
    def forces(self, ps) -> None:
        """Pressure + viscous acceleration and du/dt, right after :meth:`density` (whose
        layout, extended positions, velocities and masses, and pressure terms it uses)."""
        lay = self.layout
        prm = self.params
        n_ext = lay.n_ext
        z, v, m = self._extended_zvm
        p_force, p_gas, hinv = self._extended_pressure
        distinct = (p_force, hinv) if p_gas is p_force else (p_force, p_gas, hinv)
        # (the pressure terms' ghost slots in the same call)
        h, rho, c, alpha = lay.extended((ps.h, ps.rho, ps.c, ps.alpha), (SCALAR,) * 4,
                                        self._work.many(("h_ext", "rho_ext", "c_ext", "alpha_ext"), n_ext),
                                        also=distinct)
        ext = (h, hinv, rho, c, alpha, p_force, p_gas)
        right_reach, left_reach = self._work.many(("right_reach", "left_reach"), n_ext)
        own_reach = supports_in_order(z, h)
        if not own_reach:
            support_reach(z, h, right_reach, left_reach)
        hydro.force_kernel(z, v, m, *ext, right_reach, left_reach, own_reach, prm.beta_over_alpha,
                           prm.eps, lay.first, lay.last, ps.acc, ps.dudt, ps.mu_max)
        if self.eos.isothermal:
            ps.dudt[:] = 0.0

    def extrapolate_boundary_rates(self, ps) -> None:
        """The paper's boundary particles: linear extrapolation of the hydro rates (SPEC 4),
        after :meth:`density` (whose largest h it uses) and :meth:`forces`.

        The fit is linear in the Lagrangian column-mass coordinate: there the pressure
        acceleration of a hydrostatic slab, ``-g = 2 pi G (2 sigma - M)``, is exactly linear
        whatever the density profile, so the extrapolation keeps an equilibrium intact.
        """
        n_lo, n_hi = band_sizes(ps.z, ps.h, self.h_max, self.boundary.band,
                                self.boundary.fit_particles)
        extrapolate_bands(ps.m, n_lo, n_hi, self.boundary.fit_particles,
                          self._work.get("sigma", ps.n), (ps.acc, ps.dudt, ps.v_d, ps.heat_ad))
