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

CRITERIA = ("profile", "isothermal_local", "field_isobaric", "isochoric")

#: Snapshot dataset name of each criterion (``ThermallyUnstable<Criterion>``).
DATASET_NAMES = {
    "profile": "ThermallyUnstableProfile",
    "isothermal_local": "ThermallyUnstableIsothermalLocal",
    "field_isobaric": "ThermallyUnstableFieldIsobaric",
    "isochoric": "ThermallyUnstableIsochoric",
}


def _dlog_law_drho(law, rho):
    """``d ln rho_i / d rho`` of the ionisation law (central difference in ln rho)."""
    eps = 1e-6
    up, down = law(rho * (1 + eps)), law(rho * (1 - eps))
    return (np.log(up) - np.log(down)) / (2 * eps * rho)


def criterion_flags(z, rho, T, cooling, heat_ad, law, which=CRITERIA, undefined_slope=1e-3) -> dict:
    """Flags of the requested criteria for z-sorted neutrals (pure: arrays in, arrays out)."""
    lam = cooling.cooling(rho, T)
    gam_ad = heat_ad if cooling.ad_heating else np.zeros_like(rho)
    out = {}
    if "profile" in which:
        drho = np.gradient(rho, z)
        dnet = np.gradient(lam - cooling.gamma_cr - gam_ad, z)
        flags = np.where(dnet / np.where(drho == 0, 1.0, drho) > 0, 1, 0)
        small = np.abs(drho) <= undefined_slope * np.max(np.abs(drho))
        out["profile"] = np.where(small, -1, flags).astype(np.int8)
    dlam_drho_T = lam * cooling.dlog_cooling_drho(rho, T)
    dgad_drho_f = -gam_ad * (_dlog_law_drho(law, rho) + 2.0 / rho) if law is not None else 0.0 * rho
    domega_drho_T = dlam_drho_T - dgad_drho_f
    domega_dT_rho = cooling.beta(rho) * lam / T
    if "isothermal_local" in which:
        out["isothermal_local"] = (domega_drho_T > 0).astype(np.int8)
    if "field_isobaric" in which:
        out["field_isobaric"] = (domega_drho_T - T / rho * domega_dT_rho > 0).astype(np.int8)
    if "isochoric" in which:
        out["isochoric"] = (domega_dT_rho < 0).astype(np.int8)
    return out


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
        idx = np.clip(np.searchsorted(self.z_edges, z, side="right") - 1, 0, self.z_edges.size - 2)
        nb = self.z_edges.size - 1
        for c in self.criteria:
            f = flags[c]
            ok = f >= 0
            count = np.bincount(idx[ok], minlength=nb).astype(float)
            unstable = np.bincount(idx[ok], weights=(f[ok] == 1).astype(float), minlength=nb)
            with np.errstate(invalid="ignore", divide="ignore"):
                self.rows[c].append(np.where(count > 0, unstable / count, np.nan))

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
