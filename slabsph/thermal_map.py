"""Thermal-instability criteria per neutral particle and the space-time map (SPEC section 6).

Flags: 1 unstable, 0 stable, -1 undefined. ``Lambda`` is the cooling per unit mass
``Lambda(rho) (T/10 K)^beta``, ``Gamma = Gamma_CR + Gamma_AD``, ``Omega = Lambda - Gamma``.

* ``profile`` (the paper's Fig. 2 reading of eq. 32): ``(d(Lambda - Gamma)/dz) / (drho/dz) > 0``
  from sorted finite differences along the slab; undefined where ``|drho/dz|`` is below
  ``undefined_slope`` times its maximum (the slab centre);
* ``isothermal_local``: ``dOmega/drho|_T > 0``, analytic in rho for eqs. 29-30, with
  ``Gamma_CR`` constant per unit mass and ``Gamma_AD = f^2 / (gamma_AD rho_i rho^2)``
  differentiated at fixed magnetic-pressure gradient ``f``;
* ``field_isobaric``: Field (1965), ``(dOmega/drho)_p = dOmega/drho|_T - (T/rho) dOmega/dT|_rho > 0``;
* ``isochoric``: ``(dOmega/dT)_rho = beta Lambda / T < 0``.

Field's criteria assume thermal equilibrium; the seed slab is net cooling everywhere, so
these are diagnostics of the local slopes, as in the paper.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from . import vecmath
from .physics.cooling import cooling_law_at
from .physics.ionisation import ion_density_log_slope_at

CRITERIA = ("profile", "isothermal_local", "field_isobaric", "isochoric")

#: Snapshot dataset name of each criterion (``ThermallyUnstable<Criterion>``).
DATASET_NAMES = {
    "profile": "ThermallyUnstableProfile",
    "isothermal_local": "ThermallyUnstableIsothermalLocal",
    "field_isobaric": "ThermallyUnstableFieldIsobaric",
    "isochoric": "ThermallyUnstableIsochoric",
}


_LN10 = np.log(10.0)
#: ``law`` argument of :func:`_criteria_kernel` without an ionisation law (never used).
_NO_LAW = (0, 0.0, 0.0, 0.0, 0.0)


def criterion_flags(z, rho, T, cooling, heat_ad, law, which=CRITERIA, undefined_slope=1e-3) -> dict:
    """Flags of the requested criteria for z-sorted neutrals (pure: arrays in, arrays out);
    ``law`` is the :class:`slabsph.physics.ionisation.IonisationLaw` of the two-fluid runs
    (None without ions, where there is no ambipolar heating: its slope is then left out). All four criteria are
    one compiled call (:func:`_criteria_kernel`): the run loop asks for them every step."""
    rho = np.ascontiguousarray(rho, dtype=np.float64)
    z, heat_ad = (np.ascontiguousarray(a, dtype=np.float64) for a in (z, heat_ad))
    T = np.full(rho.shape, T, dtype=np.float64) if np.ndim(T) == 0 else \
        np.ascontiguousarray(T, dtype=np.float64)
    out = np.empty((len(CRITERIA), rho.shape[0]), dtype=np.int8)
    _criteria_kernel(z, rho, T, heat_ad, cooling.coefficients,
                     float(cooling.gamma_cr), bool(cooling.ad_heating),
                     law.params if law is not None else _NO_LAW, law is not None,
                     float(undefined_slope), out)
    return {c: out[k] for k, c in enumerate(CRITERIA) if c in which}


@njit(cache=True, inline="always")
def _gradient_weights(z, i):
    """``(a, b, c)`` with ``df/dz(z_i) = a f_(i-1) + b f_i + c f_(i+1)`` as ``np.gradient(f, z)``
    takes it: second order on the uneven grid inside (one division), first order at the two
    ends (there ``a`` or ``c`` multiplies the sample itself: the caller clamps the indices)."""
    n = z.shape[0]
    if i == 0:
        w = 1.0 / (z[1] - z[0])
        return 0.0, -w, w
    if i == n - 1:
        w = 1.0 / (z[n - 1] - z[n - 2])
        return -w, w, 0.0
    dx1 = z[i] - z[i - 1]
    dx2 = z[i + 1] - z[i]
    inv = 1.0 / (dx1 * dx2 * (dx1 + dx2))
    return -dx2 * dx2 * inv, (dx2 - dx1) * (dx1 + dx2) * inv, dx1 * dx1 * inv


@njit(cache=True, fastmath=vecmath.CALLER_FASTMATH)
def _criteria_kernel(z, rho, T, heat_ad, coefficients, gamma_cr, ad_heating, law, with_law,
                     undefined_slope, out):
    """The four flags of :data:`CRITERIA`, in that order, into the rows of ``out``.

    Per particle, from eqs. 29-30 (``Lambda`` of :func:`cooling_law_at`, ``x = log10(rho /
    rho_ref)``): ``d ln Lambda/d rho|_T = (ln10 (a1 + 2 a2 x) + ln(T/T_ref) (b1 + 2 b2 x)) /
    (ln10 rho)``; ``d Gamma_AD/d rho|_f = -Gamma_AD (d ln rho_i/d rho + 2/rho)`` (the law's slope
    from :func:`slabsph.physics.ionisation.ion_density_log_slope_at`); ``dOmega/dT|_rho =
    beta Lambda / T``. The profile criterion takes the slopes along the slab
    (:func:`_gradient_weights`) of ``rho`` and ``Omega``; it is undefined where ``|drho/dz| <=
    undefined_slope max|drho/dz|``."""
    a0, a1, a2, b0, b1, b2, rho_ref, T_ref = coefficients
    n = rho.shape[0]
    net = np.empty(n)
    for i in range(n):
        r = rho[i]
        t = T[i]
        inv_r = 1.0 / r
        cool, beta, x, ln_t = cooling_law_at(r, t, a0, a1, a2, b0, b1, b2, rho_ref, T_ref)
        gam_ad = heat_ad[i] if ad_heating else 0.0
        net[i] = cool - gamma_cr - gam_ad
        dlam_drho = cool * (a1 + 2.0 * a2 * x + ln_t * (b1 + 2.0 * b2 * x) / _LN10) * inv_r
        dgad_drho = 0.0
        if with_law:
            dgad_drho = -gam_ad * (ion_density_log_slope_at(r, law) + 2.0 * inv_r)
        domega_drho = dlam_drho - dgad_drho
        domega_dT = beta * cool / t
        out[1, i] = 1 if domega_drho > 0.0 else 0                          # isothermal_local
        out[2, i] = 1 if domega_drho - t * inv_r * domega_dT > 0.0 else 0  # field_isobaric
        out[3, i] = 1 if domega_dT < 0.0 else 0                            # isochoric
    if n < 2:
        out[0, :] = -1
        return
    drho = np.empty(n)
    dnet = np.empty(n)
    steepest = 0.0
    for i in range(n):
        a, b, c = _gradient_weights(z, i)
        lo, hi = max(i - 1, 0), min(i + 1, n - 1)
        drho[i] = a * rho[lo] + b * rho[i] + c * rho[hi]
        dnet[i] = a * net[lo] + b * net[i] + c * net[hi]
        steepest = max(steepest, abs(drho[i]))
    for i in range(n):
        d = drho[i]
        if abs(d) <= undefined_slope * steepest:
            out[0, i] = -1
        else:
            out[0, i] = 1 if dnet[i] * d > 0.0 else 0


class SpaceTimeMap:
    """Rows of binned instability flags over time: the content of ``ti_map.h5``.

    Each row holds, per z bin, the fraction of the (defined) neutrals in it that are
    unstable, NaN where a bin has none.
    """

    def __init__(self, criteria, z_edges):
        self.criteria = tuple(criteria)
        self.z_edges = np.asarray(z_edges, dtype=float)
        self.times: list[float] = []
        self.rows: dict[str, list[np.ndarray]] = {c: [] for c in self.criteria}

    def add(self, t: float, z, flags: dict) -> None:
        """Add the row of time ``t``; a second row at the same time (a step that lands on an
        output time, then the output itself) is not added."""
        if self.times and self.times[-1] == float(t):
            return
        self.times.append(float(t))
        flags = np.stack([np.asarray(flags[c], dtype=np.int8) for c in self.criteria])
        fractions = _binned_fractions(np.ascontiguousarray(z, dtype=np.float64), self.z_edges,
                                      flags)
        for k, c in enumerate(self.criteria):
            self.rows[c].append(fractions[k])

    def arrays(self) -> dict:
        return {c: np.array(self.rows[c]) for c in self.criteria}

    @classmethod
    def continued(cls, criteria, z_edges, previous: dict, t_until: float,
                  keep_last: bool) -> "SpaceTimeMap":
        """A map that keeps the rows of ``previous`` (a read ``ti_map.h5``) before ``t_until``,
        and the row at ``t_until`` too if ``keep_last`` (the resumed run will not redo it)."""
        tmap = cls(criteria, z_edges)
        if previous is None or not np.array_equal(previous["z_edges"], tmap.z_edges):
            return tmap
        for k, t in enumerate(previous["times"]):
            if (t < t_until or (keep_last and t == t_until)) and \
                    all(c in previous["fractions"] for c in tmap.criteria):
                tmap.times.append(float(t))
                for c in tmap.criteria:
                    tmap.rows[c].append(previous["fractions"][c][k])
        return tmap


@njit(cache=True)
def _binned_fractions(z, edges, flags):
    """Per criterion (row of ``flags``) and z bin (``edges``, increasing; particles beyond
    them count in the end bins), the fraction of the particles with a defined flag (>= 0)
    that are unstable (1), NaN where a bin has none."""
    n_crit, n_bins = flags.shape[0], edges.shape[0] - 1
    bins = np.searchsorted(edges, z, side="right") - 1
    count = np.zeros((n_crit, n_bins))
    unstable = np.zeros((n_crit, n_bins))
    for i in range(z.shape[0]):
        b = min(max(bins[i], 0), n_bins - 1)
        for k in range(n_crit):
            f = flags[k, i]
            if f >= 0:
                count[k, b] += 1.0
                if f == 1:
                    unstable[k, b] += 1.0
    out = np.empty((n_crit, n_bins))
    for k in range(n_crit):
        for b in range(n_bins):
            out[k, b] = unstable[k, b] / count[k, b] if count[k, b] > 0.0 else np.nan
    return out
