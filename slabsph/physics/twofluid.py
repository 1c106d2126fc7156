"""Ion-neutral coupling: the two-fluid SPH of the paper's section II, in its fixed order.

After the neutral densities (eq. 3) are known, :meth:`TwoFluid.evaluate`

1. sorts the ions, builds their ghosts, and solves the smoothing lengths that keep a
   fixed neighbour number: ions among ions, ions among neutrals, neutrals among ions;
2. interpolates the neutral density (SPH summation), velocity and sound speed at the ions;
3. sets the ion density from the ionisation law (eq. 4) (at the neutrals: step 6) and
   the ion masses by eq. (5) in closed form, ``m_a = rho_i,a V_a`` with the SPH volume
   ``V_a = 1 / sum_b W_ab``, so that the ion summation density (eq. 6) follows eq. (4);
4. gets the field: each ion carries a constant magnetic flux ``phi_a`` (the field is
   frozen into the ions, eq. 24 following the ions; ``induction = "flux"``), so
   ``B_a = phi_a / V_a`` and the flux ``sum_a m_a B_a / rho_i,a`` is conserved to
   round-off; with ``induction = "eq14"`` B is integrated with eq. (14) instead;
5. computes the drift velocity (eq. 10, or eq. 7) with the ion viscosity (eqs. 8-9),
   the ion velocity (eq. 13) and the induction rate (eq. 14);
6. interpolates the drift to the neutrals (Neville polynomial through the nearest ions,
   or SPH) and returns the drag acceleration (eq. 11) and the heating rate (eq. 28).

All are :meth:`TwoFluid.ion_drift` (step 6 with ``neutral_part``), most of them in one
compiled call (:func:`ion_rates`): the super steps of the drift (``[timestep]
ad_integrator = "sts"``, :mod:`slabsph.sts`) move the ions through frozen neutrals and need
only steps 1-5 (:meth:`TwoFluid.drift_rate`).

On a free slab (``extrapolate``) the ions of the surface bands, and bared ions (beyond
the last neutral, so with no neutral neighbour), get their drift by linear
extrapolation from the inner ions, as the paper's boundary particles do.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .. import arrays
from ..boundary import (POSITION, SCALAR, VECTOR, band_size, collect_field, extend_field,
                        extrapolate_linear, surface_column_mass)
from ..errors import SmoothingLengthError
from ..kernels import SUPPORT
from ..neighbours import number_density_h, pair_ranges
from . import ambipolar
from .ionisation import IonisationLaw


@dataclass(frozen=True)
class TwoFluidParams:
    gamma_ad: float
    drift_form: int
    neutral_drift: str
    neville_points: int
    alpha_star: float
    beta_star: float
    softening: float
    induction: str
    gradient_correction: bool
    viscosity_on: str
    eta: float
    h_tol: float
    h_max_iter: int
    #: the drift is super-time-stepped (``[timestep] ad_integrator = "sts"``): the ions are
    #: carried by the neutral flow between the super steps
    split_drift: bool = False

    @classmethod
    def from_config(cls, cfg) -> "TwoFluidParams":
        ad = cfg.ambipolar
        return cls(ad.gamma_ad, 10 if ad.drift_form == "eq10" else 7, ad.neutral_drift,
                   ad.neville_points, ad.alpha_star, ad.beta_star, ad.softening, ad.induction,
                   ad.gradient_correction, ad.viscosity_velocity, cfg.particles.eta, cfg.particles.h_tolerance, cfg.particles.h_max_iterations,
                   split_drift=cfg.timestep.ad_integrator == "sts")


#: ``h_rate`` of the solve that takes no extrapolated guesses (the ions among the ions): an
#: empty array rather than None, so that :func:`number_density_h` has one compiled signature.
_NO_RATE = np.empty(0)

#: The number-density solves of :func:`ion_rates`, by the status it returns when one fails.
_SOLVES = {1: "ions among ions", 2: "ions among neutrals", 3: "neutrals among ions"}
#: The status of :func:`ion_rates` where the boundary bands leave too few interior ions.
_TOO_FEW_INTERIOR = 4


class TwoFluid:
    """Ions, the ionisation law and the drift/drag/induction coupling to the neutrals."""

    def __init__(self, params: TwoFluidParams, law: IonisationLaw, boundary):
        self.params = params
        self.law = law
        self.boundary = boundary
        self._work = arrays.WorkBuffers()
        # the argument lists of ion_rates kept by ion_drift, by layouts and options
        self._calls: dict[tuple, _IonRatesCall] = {}

    def evaluate(self, neutrals, ions, neutral_layout, initial: bool = False,
                 dt: float = 0.0) -> None:
        """Fill the ion state and the neutrals' ``rho_i``, ``v_d``, ``a_drag``, ``heat_ad``.

        ``initial``: the set-up evaluation, where the field of ``induction = "eq14"`` runs is
        initialised from the fluxes the ions were given. With ``split_drift`` (super-time-
        stepped drift, ``[timestep] ad_integrator = "sts"``) the stored induction rate
        ``ions.dBdt`` is that of the transport with the neutrals, eq. (14) with ``v_n``; the
        drift's part is integrated by the super steps (:meth:`drift_rate`).

        ``dt``: the step since the previous evaluation (0 outside a step). The cross-species
        smoothing lengths start from their previous values extrapolated over it, except with
        ``split_drift``, where the super steps have solved them since.
        """
        split = self.params.split_drift
        self.ion_drift(neutrals, ions, neutral_layout, initial,
                       induction="neutral" if split else "ion", dt=0.0 if split else dt,
                       neutral_part=True)

    def drift_rate(self, neutrals, ions, neutral_layout):
        """The ambipolar operator of the super steps at the current ion positions (neutrals
        frozen): ``dz_a/dt = v_d,a`` and, with ``induction = "eq14"``, ``dB_a/dt`` of eq. (14)
        with the drift velocity alone (else None). Fills the ion state like :meth:`ion_drift`."""
        eq14 = self.params.induction == "eq14"
        self.ion_drift(neutrals, ions, neutral_layout, induction="drift" if eq14 else None)
        return ions.v_d, (ions.dBdt if eq14 else None)

    def ion_drift(self, neutrals, ions, neutral_layout, initial: bool = False,
                  induction: str | None = "ion", dt: float = 0.0, neutral_part: bool = False):
        """The ion part (steps 1-5): sort, ghosts, smoothing lengths, neutral quantities at the
        ions, ionisation, masses, field, drift velocity, ion velocity and induction rate.

        ``induction``: the velocity eq. (14) is evaluated with, ``"ion"`` (eq. 13's
        ``v_n + v_d``), ``"neutral"`` (``v_n``), ``"drift"`` (``v_d``), or None to skip it.
        ``dt > 0``: the guesses of ``h_x`` of both species are extrapolated over ``dt`` by
        their ``h_x_rate`` (:func:`slabsph.neighbours.number_density_h`), which takes the
        change of this solve. ``neutral_part``: also step 6, the ion density at the
        neutrals (eq. 4), the drift interpolated to them, the drag (eq. 11) and the heating
        (eq. 28). Returns the ion ghost layout.
        """
        bnd = self.boundary
        in_order, widest = bnd.wrap_and_scan(
            ions.z, (ions.h, ions.h_x, neutrals.h_x) if bnd.has_ghosts else ())
        ions.sort_by_position(in_order)
        lay_i = bnd.ghosts(ions.z, 1.25 * SUPPORT * widest if bnd.has_ghosts else 0.0)
        key = (neutral_layout.slots, lay_i.slots, induction, initial, neutral_part)
        call = self._calls.get(key)
        if (call is None or call.neutrals is not neutrals or call.ions is not ions
                or call.params is not self.params):
            call = self._ion_rates_call(neutrals, ions, neutral_layout, lay_i, induction, initial,
                                        neutral_part)
            if neutral_layout.is_identity and lay_i.is_identity:
                if len(self._calls) >= 8:
                    self._calls.clear()
                self._calls[key] = call
        status = ion_rates(*call.before_dt, dt, *call.after_dt)
        if status == _TOO_FEW_INTERIOR:
            raise ValueError("too few interior ions for the boundary extrapolation")
        if status:
            zt, first, last = {1: (call.zi, lay_i.first, lay_i.last), 2: (ions.z, 0, ions.n),
                               3: (neutrals.z, 0, neutrals.n)}[status]
            bad = first + int(np.argmin(call.solve_it[first:last]))
            raise SmoothingLengthError(f"{_SOLVES[status]}: smoothing length did not converge "
                                       f"at z = {zt[bad]:.6g}")
        return lay_i

    def _ion_rates_call(self, neutrals, ions, lay_n, lay_i, induction, initial, neutral_part):
        """The arguments of :func:`ion_rates` but ``dt``, with the ghost slots of the
        extended fields filled (:class:`slabsph.boundary.GhostLayout`). Without ghosts
        (a free slab) they are the particle arrays and work buffers themselves, the same
        from call to call: :meth:`ion_drift` keeps them. (Built anew, they cost some 15 us
        of Python per call of 130-150 us at the seed slab's N = 1600; kept, the seed run's
        steps, 19 calls each with the super steps, take 3.73 ms instead of 4.05 on 1 thread.)"""
        prm = self.params
        bnd = self.boundary
        work = self._work
        ni = ions.n
        n_ext_n = lay_n.n_ext
        (zn,) = lay_n.extended((neutrals.z,), (POSITION,), (work.get("zn", n_ext_n),))
        n_ext_i = lay_i.n_ext
        # (h_ii is ions.h itself when the ions have no ghosts, and a view of its buffer when
        # they fit in its padding: the ion-ion solve then writes ions.h)
        zi, h_ii = lay_i.extended((ions.z, ions.h), (POSITION, SCALAR), work.many(("zi", "h_ii"), n_ext_i))
        m_n, rho_n, v_n, c_n = lay_n.extended(
            (neutrals.m, neutrals.rho, neutrals.v, neutrals.c), (SCALAR, SCALAR, VECTOR, SCALAR),
            work.many(("m_n", "rho_n", "v_n", "c_n"), n_ext_n))
        # (the neutrals' h_x is solved inside: extended there)
        hxn = lay_n.output(neutrals.h_x, work.get("hxn", n_ext_n))
        n_solve = max(n_ext_i, ni, neutrals.n)
        solve_it = work.get("solve_it", n_solve, np.int64)
        visc_on_drift = prm.viscosity_on == "drift"
        v_rel = ions.v_d if visc_on_drift else work.get("v_rel", ni)
        v_ind = {"ion": ions.v, "neutral": ions.v_n, "drift": ions.v_d, None: ions.v}[induction]
        # the ion fields extended inside: the real arrays without ghosts, else views of
        # their padded buffers or scratch arrays (GhostLayout.output)
        reals = (ions.m, ions.rho_sum, ions.rho_i, ions.B, ions.c, v_rel, v_ind, ions.dBdt,
                 ions.v_d, ions.h_x)
        m_i, rho_sum, rho_i_e, B_e, c_e, v_pred, v_ind_e, dbdt, vd_e, hxi = (
            reals if lay_i.is_identity else
            tuple([lay_i.output(real, scratch) for real, scratch in zip(reals, work.many(
                ("m_i", "rho_sum", "rho_i_e", "B_e", "c_e", "v_pred", "v_ind", "dbdt", "vd_e",
                 "hxi"), n_ext_i))]))
        before_dt = (
            # neutrals, their fields extended by their layout (lay_n.slots) and work arrays
            neutrals.z, neutrals.m, neutrals.h_x, neutrals.h_x_rate, zn, hxn, m_n, rho_n, v_n,
            c_n, lay_n.slots, work.get("start_ni", neutrals.n, np.int64),
            *work.many(("vol_n", "hinv_xn", "right_reach", "left_reach"), n_ext_n),
            work.get("sigma_n", neutrals.n),
            # ions
            ions.z, ions.h, ions.h_x, ions.h_x_rate, ions.phi, ions.bared, ions.rho_n, ions.v_n,
            ions.c, ions.rho_i, ions.m, ions.B, ions.rho_sum, ions.v_d, ions.v, ions.dBdt,
            *work.many(("start_in", "ion_neutral_lo", "ion_neutral_hi"), ni, np.int64),
            *work.many(("drag", "sigma_i"), ni),
            # the solves' outputs (as long as the longest of their targets)
            work.get("solve_n", n_solve), solve_it,
            # ions extended (lay_i.slots)
            zi, h_ii, work.get("start_ii", n_ext_i, np.int64), m_i, rho_sum, rho_i_e, B_e, c_e,
            v_rel, v_pred, v_ind, v_ind_e, dbdt,
            *work.many(("ion_ion_lo", "ion_ion_hi"), n_ext_i, np.int64),
            *work.many(("vol_i", "hinv_ii", "mag", "visc", "diag"), n_ext_i),
            *work.many(("right_reach_i", "left_reach_i"), n_ext_i), lay_i.slots,
            # parameters
            prm.eta, prm.h_tol, prm.h_max_iter)
        after_dt = (
            _NO_RATE, self.law.params,
            prm.induction == "flux" or initial, prm.drift_form, prm.alpha_star, prm.beta_star,
            prm.softening, prm.gradient_correction, prm.gamma_ad, visc_on_drift,
            _INDUCTION_CODES[induction], not bnd.has_ghosts, bnd.kind == "extrapolate", bnd.band,
            # step 6
            neutral_part, prm.neutral_drift != "neville", prm.neville_points, neutrals.rho,
            neutrals.rho_i, neutrals.v_d, neutrals.a_drag, neutrals.heat_ad, vd_e, hxi,
            work.get("hinv_xi", n_ext_i),
            *work.many(("neville_start", "neutral_ion_lo", "neutral_ion_hi"), neutrals.n,
                       np.int64))
        return _IonRatesCall(neutrals, ions, prm, before_dt, after_dt, zi, solve_it)


@dataclass(frozen=True)
class _IonRatesCall:
    """The arguments of one :func:`ion_rates` call but ``dt`` (:meth:`TwoFluid._ion_rates_call`),
    for the species ``neutrals`` and ``ions`` and the parameters ``params``; ``zi`` and
    ``solve_it`` are among them (the ions' extended positions, the solves' iteration
    counts), for the error messages."""

    neutrals: object
    ions: object
    params: TwoFluidParams
    before_dt: tuple
    after_dt: tuple
    zi: np.ndarray
    solve_it: np.ndarray


#: ``induction`` of :meth:`TwoFluid.ion_drift` as :func:`ion_rates` takes it.
_INDUCTION_CODES = {None: 0, "ion": 1, "neutral": 2, "drift": 3}


@njit(cache=True)
def ion_rates(z_n, m_n_real, h_x_n, h_x_rate_n, zn, hxn, m_n, rho_n, v_n, c_n, slots_n,
              start_ni, vol_n, hinv_xn, right_reach_n, left_reach_n, sigma_n,
              z, h, h_x, h_x_rate, phi, bared, rho_n_i, v_n_i, c, rho_i, m, B, rho_sum, v_d, v,
              dBdt, start_in, lo_in, hi_in, drag, sigma_i, solve_n, solve_it,
              zi, h_ii, start_ii, m_i, rho_sum_e, rho_i_e, B_e, c_e, v_rel, v_pred, v_ind, v_ind_e,
              dbdt_e, lo_ii, hi_ii, vol_i, hinv_ii, mag, visc, diag, right_reach_i, left_reach_i, slots,
              eta, h_tol, h_max_iter, dt, no_rate, law, field_from_flux, form, alpha_s, beta_s,
              eps, correct, gamma_ad, visc_on_drift, induction, free, extrapolate, band,
              neutral_part, sph_drift, neville_points, rho_nn, rho_i_n, v_d_n, a_drag, heat_ad,
              vd_e, hxi, hinv_xi, neville_start, lo_ni, hi_ni):
    """Steps 1-5 of :meth:`TwoFluid.ion_drift` once the ions are sorted and their ghost
    layout is known, and with ``neutral_part`` step 6, in one call: a kernel called from
    Python costs some 2 us more than from here, and the step makes 22 of these calls (with
    the Python between them, 9% of a step at N = 1e4).

    Arguments: the neutrals' arrays (``z_n .. h_x_rate_n``), their fields extended by their
    layout ``slots_n`` (``zn .. c_n``; ``hxn`` is ``GhostLayout.output`` of ``h_x_n``, solved
    here) and work arrays; the ions' arrays (``z .. dBdt``: ``rho_n_i``, ``v_n_i``, ``c`` are
    the neutral quantities at the ions) and work arrays, with ``solve_n``, ``solve_it`` as
    long as the longest of the solves' targets; the ions' extended fields,
    each ``GhostLayout.output`` of its real array (:func:`slabsph.boundary.extend_field`;
    ``v_rel`` is the velocity the ion viscosity acts on, ``v_d`` itself with
    ``visc_on_drift``, ``v_ind`` that of eq. 14) and their layout ``slots``; then the
    parameters: the ionisation ``law``, eq. (10) or (7) as ``form``, the ion viscosity
    (``alpha_s``, ``beta_s``, ``eps``), ``induction`` (:data:`_INDUCTION_CODES`), a ``free``
    slab (bared ions) with ``extrapolate``-d boundary ``band``-s; then step 6's: the drift
    interpolated to the neutrals by Neville polynomials through ``neville_points`` ions or
    (``sph_drift``) by SPH, the neutrals' density ``rho_nn`` and their outputs (``rho_i_n``
    .. ``heat_ad``), the ions' ``v_d`` and ``h_x`` extended (``vd_e``, ``hxi``) and work
    arrays.

    Returns 0; the key of the solve in :data:`_SOLVES` that failed (its ``solve_it`` is -1
    where it did not converge); or :data:`_TOO_FEW_INTERIOR` where the boundary bands leave
    fewer than 4 interior ions.
    """
    ni, nn = z.shape[0], z_n.shape[0]
    first, last = slots[0], slots[0] + slots[1]
    # (constants passed on are made run-time values, np.bool_(...), np.int64(...): a literal
    # argument is typed as its value, and each value compiles a copy of the kernel, some
    # 30 s of a cold start for number_density_h's and 13 s for drift_kernel's)
    yes, no, zero = np.bool_(True), np.bool_(False), np.int64(0)
    scalar, vector = np.int64(SCALAR), np.int64(VECTOR)
    # smoothing lengths (fixed neighbour number; h_ii is h itself without ghosts, else a
    # view of its buffer or a scratch array): ions among ions, ions among neutrals (from
    # guesses extrapolated over dt), neutrals among ions (likewise)
    if number_density_h(zi, zi, first, last, h_ii, eta, h_tol, h_max_iter, solve_n, solve_it,
                        start_ii, yes, no_rate, 0.0):
        return 1
    collect_field(h_ii, h, slots)
    extend_field(h, h_ii, slots, scalar)
    if number_density_h(z, zn, zero, ni, h_x, eta, h_tol, h_max_iter, solve_n[:ni],
                        solve_it[:ni], start_in, no, h_x_rate, dt):
        return 2
    if number_density_h(z_n, zi, zero, nn, h_x_n, eta, h_tol, h_max_iter, solve_n[:nn],
                        solve_it[:nn], start_ni, no, h_x_rate_n, dt):
        return 3
    extend_field(h_x_n, hxn, slots_n, scalar)

    # neutral quantities at the ions: eq. (3)'s density, Shepard-interpolated v and c
    ambipolar.volumes_and_inverse_h(m_n, rho_n, hxn, vol_n, hinv_xn)
    ambipolar.neutrals_at_targets(z, h_x, zero, ni, zn, hxn, hinv_xn, m_n, vol_n, v_n, c_n,
                                  start_in, right_reach_n, left_reach_n, lo_in, hi_in, rho_n_i,
                                  v_n_i, c)

    # boundary bands and bared ions (free slab; the ions are sorted: both are the first
    # n_lo and the last n_hi ions)
    n_lo = n_hi = 0
    if free:
        # bared ions (beyond the last neutral) join the boundary region (paper, sec. II)
        n_lo, n_hi = mark_bared(z, z_n, bared)
    if extrapolate:
        h_max = arrays.largest((h,))
        n_lo = max(n_lo, band_size(z, h, h_max, band, no))
        n_hi = max(n_hi, band_size(z, h, h_max, band, yes))

    # ion density (eq. 4), masses (eq. 5) and field, summation density (eq. 6).
    # Each ion's volume is its SPH number-density volume V_a = 1 / sum_b W_ab = h_a / eta,
    # so eq. (5) in closed form gives m_a = rho_i,a V_a: the summation density (eq. 6)
    # then follows eq. (4), and m_a / rho_i,a = V_a holds exactly. The field is the flux
    # an ion carries per volume, B_a = phi_a / V_a, so sum_a m_a B_a / rho_i,a = sum_a phi_a.
    # (Updating m by the ratio rho_i / sum_b m_b W_ab instead leaves odd-even mass modes
    # that the kernel sum cannot see, and B = phi rho_i / m then zigzags.)
    ambipolar.ion_masses_and_field(h, eta, rho_n_i, law, phi, field_from_flux, rho_i, m, B)
    pair_ranges(zi, h_ii, zi, h_ii, lo_ii, hi_ii, right_reach_i, left_reach_i, yes)
    extend_field(m, m_i, slots, scalar)
    ambipolar.gather_sum(zi, h_ii, first, last, m_i, lo_ii, hi_ii, rho_sum_e)
    collect_field(rho_sum_e, rho_sum, slots)

    # drift velocity (eq. 10 / eq. 7), ion velocity (eq. 13), induction (eq. 14)
    extend_field(rho_i, rho_i_e, slots, scalar)
    extend_field(B, B_e, slots, scalar)
    extend_field(c, c_e, slots, scalar)
    ambipolar.volumes_and_inverse_h(m_i, rho_i_e, h_ii, vol_i, hinv_ii)
    # The ion viscosity acts on the ion velocities relative to the neutral flow (the drift;
    # viscosity_velocity = "drift") or on the full ion velocities of eq. 13 ("ion"). It
    # depends on the drift itself: it is evaluated at the predictor v* = v_n + v_d(magnetic)
    # and its self term is treated implicitly, v_d = (mag + visc(v*) + D v_d*) /
    # (gamma_AD rho_n + D) with D = -d visc / d v_a. Lagging it by a step, or taking it
    # explicitly, is unstable once visc dominates the drag on the smallest scales (weak
    # coupling).
    ambipolar.drift_kernel(zi, h_ii, hinv_ii, vol_i, m_i, rho_i_e, B_e, zi, c_e, lo_ii, hi_ii,
                           first, last, form, 0.0, 0.0, eps, correct, yes, mag, visc, diag)
    ambipolar.magnetic_drift(mag[first:last], gamma_ad, rho_n_i, drag, v_d)
    if alpha_s > 0.0 or beta_s > 0.0:
        if not visc_on_drift:
            arrays.add_into(v_rel, v_n_i, v_d)
        extend_field(v_rel, v_pred, slots, vector)
        ambipolar.drift_kernel(zi, h_ii, hinv_ii, vol_i, m_i, rho_i_e, B_e, v_pred, c_e, lo_ii,
                               hi_ii, first, last, form, alpha_s, beta_s, eps, correct, no,
                               mag, visc, diag)
        # (the viscous pass leaves mag untouched)
        ambipolar.implicit_viscous_drift(mag[first:last], visc[first:last], diag[first:last],
                                         drag, v_d)
    if n_lo + n_hi > 0:
        if ni - n_lo - n_hi < 4:
            return _TOO_FEW_INTERIOR
        extrapolate_ion_bands(z_n, m_n_real, z, n_lo, n_hi, sigma_n, sigma_i, v_d)
    arrays.add_into(v, v_n_i, v_d)
    if induction > 0:
        extend_field(v_ind, v_ind_e, slots, vector)
        ambipolar.induction_kernel(zi, hinv_ii, vol_i, B_e, v_ind_e, lo_ii, hi_ii, first, last,
                                   correct, dbdt_e)
        collect_field(dbdt_e, dBdt, slots)
    if not neutral_part:
        return 0

    # step 6: the drift at the neutrals, their ion density (eq. 4), the drag (eq. 11) and
    # heating (eq. 28)
    extend_field(v_d, vd_e, slots, vector)
    if sph_drift:
        extend_field(h_x, hxi, slots, scalar)
        ambipolar.volumes_and_inverse_h(m_i, rho_i_e, hxi, vol_i, hinv_xi)   # V = m / rho_i
        pair_ranges(z_n, h_x_n, zi, hxi, lo_ni, hi_ni, right_reach_i, left_reach_i, no)
        ambipolar.shepard_interpolate(z_n, h_x_n, zero, nn, zi, hinv_xi, vol_i, vd_e, lo_ni, hi_ni,
                                      v_d_n)
    else:
        ambipolar.neville_interpolate(z_n, zi, vd_e, neville_points, v_d_n, neville_start)
    ambipolar.drag_and_heating(gamma_ad, rho_nn, law, v_d_n, rho_i_n, a_drag, heat_ad)
    return 0


@njit(cache=True)
def mark_bared(z_i, z_n, bared):
    """``(n_lo, n_hi)``: the bared ions (beyond the outermost neutrals, so with no neutral
    neighbour) of the z-sorted ions, the first ``n_lo`` and the last ``n_hi``; ``bared``
    takes 1 for them and 0 for the others."""
    ni = z_i.shape[0]
    n_lo = np.searchsorted(z_i, z_n[0], side="left")
    n_hi = ni - np.searchsorted(z_i, z_n[-1], side="right")
    for a in range(ni):
        bared[a] = 1 if a < n_lo or a >= ni - n_hi else 0
    return n_lo, n_hi


@njit(cache=True)
def extrapolate_ion_bands(z_n, m_n, z_i, n_lo, n_hi, sigma_n, sigma, v_d):
    """Replace the drift ``v_d`` of the first ``n_lo`` and last ``n_hi`` of the z-sorted
    ions (at least 4 others) by a limited linear fit over the next inner ions
    (:func:`slabsph.boundary.extrapolate_linear`), in the neutrals' column-mass coordinate
    interpolated to the ions. Only the neutrals around these ions are summed
    (:func:`slabsph.boundary.surface_column_mass`); ``sigma_n``, ``sigma`` are work arrays
    as long as the neutrals and the ions."""
    ni, nn = z_i.shape[0], z_n.shape[0]
    k = min(8, (ni - n_lo - n_hi) // 2)
    # neutrals up to one beyond the deepest fit ion on either side
    p_lo = min(nn, np.searchsorted(z_n, z_i[n_lo + k - 1], side="right") + 1)
    p_hi = max(0, np.searchsorted(z_n, z_i[ni - n_hi - k], side="left") - 1)
    surface_column_mass(m_n, p_lo, nn - p_hi, sigma_n)
    lower = np.arange(n_lo + k)
    upper = np.arange(ni - n_hi - k, ni)
    sigma[:n_lo + k] = np.interp(z_i[:n_lo + k], z_n[:p_lo], sigma_n[:p_lo])
    sigma[ni - n_hi - k:] = np.interp(z_i[ni - n_hi - k:], z_n[p_hi:], sigma_n[p_hi:])
    extrapolate_linear(sigma, v_d, lower[:n_lo], lower[n_lo:])
    extrapolate_linear(sigma, v_d, upper[k:], upper[:k])
