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

Steps 1-5 are :meth:`TwoFluid.ion_drift`, step 6 :meth:`TwoFluid.neutral_coupling`: the
super steps of the drift (``[timestep] ad_integrator = "sts"``, :mod:`slabsph.sts`) move
the ions through frozen neutrals and need only the first (:meth:`TwoFluid.drift_rate`).

On a free slab (``extrapolate``) the ions of the surface bands, and bared ions (beyond
the last neutral, so with no neutral neighbour), get their drift by linear
extrapolation from the inner ions, as the paper's boundary particles do.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import arrays
from ..boundary import POSITION, SCALAR, VECTOR, band_size, extrapolate_linear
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


def _solve_h(zt, zs, first, last, h, prm, what, work):
    n_out, it = work.get("solve_n", zt.shape[0]), work.get("solve_it", zt.shape[0], np.int64)
    it[:] = 0
    number_density_h(zt, zs, first, last, h, prm.eta, prm.h_tol, prm.h_max_iter, n_out, it)
    if np.any(it[first:last] < 0):
        bad = first + int(np.argmin(it[first:last]))
        raise SmoothingLengthError(f"{what}: smoothing length did not converge at z = {zt[bad]:.6g}")


def _ranges(zt, ht, zs, hs, work, name):
    lo, hi = work.many((name + "_lo", name + "_hi"), zt.shape[0], np.int64)
    pair_ranges(zt, ht, zs, hs, lo, hi)
    return lo, hi


class TwoFluid:
    """Ions, the ionisation law and the drift/drag/induction coupling to the neutrals."""

    def __init__(self, params: TwoFluidParams, law: IonisationLaw, boundary):
        self.params = params
        self.law = law
        self.boundary = boundary
        self._work = arrays.WorkBuffers()

    def evaluate(self, neutrals, ions, neutral_layout, initial: bool = False) -> None:
        """Fill the ion state and the neutrals' ``rho_i``, ``v_d``, ``a_drag``, ``heat_ad``.

        ``initial``: the set-up evaluation, where the field of ``induction = "eq14"`` runs is
        initialised from the fluxes the ions were given. With ``split_drift`` (super-time-
        stepped drift, ``[timestep] ad_integrator = "sts"``) the stored induction rate
        ``ions.dBdt`` is that of the transport with the neutrals, eq. (14) with ``v_n``; the
        drift's part is integrated by the super steps (:meth:`drift_rate`).
        """
        ion_layout = self.ion_drift(neutrals, ions, neutral_layout, initial,
                                    induction="neutral" if self.params.split_drift else "ion")
        self.neutral_coupling(neutrals, ions, ion_layout)

    def drift_rate(self, neutrals, ions, neutral_layout):
        """The ambipolar operator of the super steps at the current ion positions (neutrals
        frozen): ``dz_a/dt = v_d,a`` and, with ``induction = "eq14"``, ``dB_a/dt`` of eq. (14)
        with the drift velocity alone (else None). Fills the ion state like :meth:`ion_drift`."""
        eq14 = self.params.induction == "eq14"
        self.ion_drift(neutrals, ions, neutral_layout, induction="drift" if eq14 else None)
        return ions.v_d, (ions.dBdt if eq14 else None)

    def ion_drift(self, neutrals, ions, neutral_layout, initial: bool = False,
                  induction: str | None = "ion"):
        """The ion part (steps 1-5): sort, ghosts, smoothing lengths, neutral quantities at the
        ions, ionisation, masses, field, drift velocity, ion velocity and induction rate.

        ``induction``: the velocity eq. (14) is evaluated with, ``"ion"`` (eq. 13's
        ``v_n + v_d``), ``"neutral"`` (``v_n``), ``"drift"`` (``v_d``), or None to skip it.
        Returns the ion ghost layout for :meth:`neutral_coupling`.
        """
        prm = self.params
        bnd = self.boundary
        work = self._work
        bnd.wrap(ions.z)
        ions.sort_by_position()
        ni = ions.n

        # -- ghosts of both species ------------------------------------------------------
        lay_n = neutral_layout
        n_ext_n = lay_n.n_ext
        (zn,) = lay_n.extended((neutrals.z,), (POSITION,), (work.get("zn", n_ext_n),))
        width = 1.25 * SUPPORT * float(max(np.max(ions.h), np.max(ions.h_x), np.max(neutrals.h_x)))
        lay_i = bnd.ghosts(ions.z, width) if bnd.has_ghosts else bnd.ghosts(ions.z, 0.0)
        n_ext_i = lay_i.n_ext
        # (h_ii is ions.h itself when the ions have no ghosts: the ion-ion solve then writes it)
        zi, h_ii = lay_i.extended((ions.z, ions.h), (POSITION, SCALAR), work.many(("zi", "h_ii"), n_ext_i))
        real_i = slice(lay_i.first, lay_i.last)

        # -- smoothing lengths (fixed neighbour number) ------------------------------------
        _solve_h(zi, zi, lay_i.first, lay_i.last, h_ii, prm, "ions among ions", work)
        if not lay_i.is_identity:
            ions.h[:] = h_ii[real_i]
            lay_i.fill((ions.h,), (SCALAR,), (h_ii,))
        _solve_h(ions.z, zn, 0, ni, ions.h_x, prm, "ions among neutrals", work)
        _solve_h(neutrals.z, zi, 0, neutrals.n, neutrals.h_x, prm, "neutrals among ions", work)

        # -- neutral quantities at the ions ------------------------------------------------
        hxn, m_n, rho_n, v_n, c_n = lay_n.extended(
            (neutrals.h_x, neutrals.m, neutrals.rho, neutrals.v, neutrals.c),
            (SCALAR, SCALAR, SCALAR, VECTOR, SCALAR),
            work.many(("hxn", "m_n", "rho_n", "v_n", "c_n"), n_ext_n))
        vol_n = np.divide(m_n, rho_n, out=work.get("vol_n", n_ext_n))     # V = m / rho
        hinv_xn = np.divide(1.0, hxn, out=work.get("hinv_xn", n_ext_n))
        lo, hi = _ranges(ions.z, ions.h_x, zn, hxn, work, "ion_neutral")
        ambipolar.neutrals_at_targets(ions.z, ions.h_x, 0, ni, zn, hinv_xn, m_n, vol_n, v_n, c_n,
                                      lo, hi, ions.rho_n, ions.v_n, ions.c)
        ions.rho_i[:] = self.law(ions.rho_n)

        # -- boundary bands and bared ions (free slab) --------------------------------------
        band = np.zeros(ni, dtype=bool)
        if not bnd.has_ghosts:
            # bared ions (beyond the last neutral) join the boundary region (paper, sec. II)
            bared = (ions.z < neutrals.z[0]) | (ions.z > neutrals.z[-1])
            ions.bared[:] = bared
            band |= bared
        if bnd.kind == "extrapolate":
            n_lo = band_size(ions.z, ions.h, bnd.band, False)
            n_hi = band_size(ions.z, ions.h, bnd.band, True)
            band[:n_lo] = True
            band[ni - n_hi:] = True

        # -- ion masses (eq. 5) and field ----------------------------------------------------
        # Each ion's volume is its SPH number-density volume V_a = 1 / sum_b W_ab = h_a / eta,
        # so eq. (5) in closed form gives m_a = rho_i,a V_a: the summation density (eq. 6)
        # then follows eq. (4), and m_a / rho_i,a = V_a holds exactly. The field is the flux
        # an ion carries per volume, B_a = phi_a / V_a, so sum_a m_a B_a / rho_i,a = sum_a phi_a.
        # (Updating m by the ratio rho_i / sum_b m_b W_ab instead leaves odd-even mass modes
        # that the kernel sum cannot see, and B = phi rho_i / m then zigzags.)
        vol = np.divide(ions.h, prm.eta, out=work.get("vol_real", ni))
        np.multiply(ions.rho_i, vol, out=ions.m)
        lo_ii, hi_ii = _ranges(zi, h_ii, zi, h_ii, work, "ion_ion")
        (m_i,) = lay_i.extended((ions.m,), (SCALAR,), (work.get("m_i", n_ext_i),))
        rho_sum = work.get("rho_sum", n_ext_i)
        ambipolar.gather_sum(zi, h_ii, lay_i.first, lay_i.last, m_i, lo_ii, hi_ii, rho_sum)
        ions.rho_sum[:] = rho_sum[real_i]
        if prm.induction == "flux" or initial:
            np.divide(ions.phi, vol, out=ions.B)
        else:
            np.multiply(ions.B, vol, out=ions.phi)

        # -- drift velocity (eq. 10 / eq. 7), ion velocity (eq. 13), induction (eq. 14) ----
        rho_i_e, B_e, c_e = lay_i.extended((ions.rho_i, ions.B, ions.c), (SCALAR, SCALAR, SCALAR),
                                           work.many(("rho_i_e", "B_e", "c_e"), n_ext_i))
        hinv_ii = np.divide(1.0, h_ii, out=work.get("hinv_ii", n_ext_i))
        vol_i = np.divide(m_i, rho_i_e, out=work.get("vol_i", n_ext_i))
        # The ion viscosity acts on the ion velocities relative to the neutral flow (the drift;
        # viscosity_velocity = "drift") or on the full ion velocities of eq. 13 ("ion"). It
        # depends on the drift itself: it is
        # evaluated at the predictor v* = v_n + v_d(magnetic) and its self term is treated
        # implicitly, v_d = (mag + visc(v*) + D v_d*) / (gamma_AD rho_n + D) with
        # D = -d visc / d v_a. Lagging it by a step, or taking it explicitly, is unstable
        # once visc dominates the drag on the smallest scales (weak coupling).
        mag, visc, diag = work.many(("mag", "visc", "diag"), n_ext_i)
        kernel_args = (zi, h_ii, hinv_ii, vol_i, m_i, rho_i_e, B_e)
        ambipolar.drift_kernel(*kernel_args, zi, c_e, lo_ii, hi_ii, lay_i.first, lay_i.last,
                               prm.drift_form, 0.0, 0.0, prm.softening, prm.gradient_correction,
                               True, mag, visc, diag)
        drag = np.multiply(prm.gamma_ad, ions.rho_n, out=work.get("drag", ni))
        np.divide(mag[real_i], drag, out=ions.v_d)
        if prm.alpha_star > 0.0 or prm.beta_star > 0.0:
            v_rel = ions.v_d if prm.viscosity_on == "drift" else ions.v_n + ions.v_d
            (v_pred,) = lay_i.extended((v_rel,), (VECTOR,), (work.get("v_pred", n_ext_i),))
            ambipolar.drift_kernel(*kernel_args, v_pred, c_e, lo_ii, hi_ii, lay_i.first,
                                   lay_i.last, prm.drift_form, prm.alpha_star, prm.beta_star,
                                   prm.softening, prm.gradient_correction, False, mag, visc, diag)
            d = diag[real_i]
            # (the viscous pass leaves mag untouched)
            ions.v_d[:] = (mag[real_i] + visc[real_i] + d * ions.v_d) / (drag + d)
        if band.any():
            sigma_n = np.cumsum(neutrals.m) - 0.5 * neutrals.m
            sigma_i = np.interp(ions.z, neutrals.z, sigma_n)
            self._extrapolate_ion_bands(sigma_i, ions.v_d, band)
        np.add(ions.v_n, ions.v_d, out=ions.v)
        if induction is not None:
            v_ind = {"ion": ions.v, "neutral": ions.v_n, "drift": ions.v_d}[induction]
            (v_ind_e,) = lay_i.extended((v_ind,), (VECTOR,), (work.get("v_ind", n_ext_i),))
            dbdt = work.get("dbdt", n_ext_i)
            ambipolar.induction_kernel(zi, hinv_ii, vol_i, B_e, v_ind_e, lo_ii, hi_ii, lay_i.first,
                                       lay_i.last, prm.gradient_correction, dbdt)
            ions.dBdt[:] = dbdt[real_i]
        return lay_i

    def neutral_coupling(self, neutrals, ions, ion_layout) -> None:
        """The neutral part (step 6), after :meth:`ion_drift`: ion density at the neutrals
        (eq. 4), the drift interpolated to them, the drag (eq. 11) and the heating (eq. 28)."""
        prm = self.params
        lay_i = ion_layout
        work = self._work
        neutrals.rho_i[:] = self.law(neutrals.rho)
        n_ext_i = lay_i.n_ext
        zi, vd_e = lay_i.extended((ions.z, ions.v_d), (POSITION, VECTOR), work.many(("zi", "vd_e"), n_ext_i))

        # -- drift at the neutrals, drag (eq. 11) and heating (eq. 28) --------------------
        if prm.neutral_drift == "neville":
            ambipolar.neville_interpolate(neutrals.z, zi, vd_e, prm.neville_points, neutrals.v_d)
        else:
            hxi, m_i, rho_i_e = lay_i.extended((ions.h_x, ions.m, ions.rho_i), (SCALAR, SCALAR, SCALAR),
                                               work.many(("hxi", "m_i", "rho_i_e"), n_ext_i))
            vol_i = np.divide(m_i, rho_i_e, out=work.get("vol_i", n_ext_i))      # V = m / rho_i
            hinv_xi = np.divide(1.0, hxi, out=work.get("hinv_xi", n_ext_i))
            lo_n, hi_n = _ranges(neutrals.z, neutrals.h_x, zi, hxi, work, "neutral_ion")
            ambipolar.shepard_interpolate(neutrals.z, neutrals.h_x, 0, neutrals.n, zi, hinv_xi,
                                          vol_i, vd_e, lo_n, hi_n, neutrals.v_d)
        neutrals.a_drag[:] = prm.gamma_ad * neutrals.rho_i * neutrals.v_d
        neutrals.heat_ad[:] = prm.gamma_ad * neutrals.rho_i * neutrals.v_d**2

    @staticmethod
    def _extrapolate_ion_bands(sigma, values, band):
        """Limited linear fit of ``values`` over the next inner ions, in the column-mass
        coordinate (:func:`slabsph.boundary.extrapolate_linear`)."""
        n = values.shape[0]
        inner = np.nonzero(~band)[0]
        if inner.size < 4:
            raise ValueError("too few interior ions for the boundary extrapolation")
        k = min(8, inner.size // 2)
        idx = np.arange(n)
        extrapolate_linear(sigma, values, np.nonzero(band & (idx < inner[0]))[0], inner[:k])
        extrapolate_linear(sigma, values, np.nonzero(band & (idx > inner[-1]))[0], inner[-k:])
