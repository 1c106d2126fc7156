"""Figures. The only module that imports matplotlib (with the non-interactive Agg backend)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from . import units  # noqa: E402
from .problems import sod  # noqa: E402

_PROFILE_PANELS = (
    ("rho", r"density $\rho$"),
    ("v", r"velocity $v$"),
    ("p", r"pressure $p$"),
    ("u", r"internal energy $u$"),
)


def plot_profiles(snapshots, out, exact: bool = True) -> Path:
    """Density, velocity, pressure and internal energy against z; snapshots overlaid.

    For the ``sod`` problem the exact Riemann solution at each snapshot's time is drawn
    as a thin black line when ``exact`` is true.
    """
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True, constrained_layout=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, snap in enumerate(snapshots):
        col = colors[k % len(colors)]
        z = snap.neutrals["z"]
        label = f"t = {snap.time:.4g}  ({snap.path.name})"
        for ax, (key, title) in zip(axes.flat, _PROFILE_PANELS):
            ax.plot(z, snap.neutrals[key], ".", ms=2.5, color=col, label=label)
        cfg = snap.config
        if exact and cfg.run.problem == "sod" and snap.time > 0:
            zz = np.linspace(cfg.boundary.zmin, cfg.boundary.zmax, 2000)
            rho, v, p = sod.exact_solution(zz, snap.time, cfg.problem.left, cfg.problem.right,
                                           cfg.eos.gamma, cfg.problem.z_interface)
            u = p / ((cfg.eos.gamma - 1.0) * rho)
            for ax, y in zip(axes.flat, (rho, v, p, u)):
                ax.plot(zz, y, "-", color="k", lw=0.8,
                        label="exact" if k == 0 else None)
    for ax, (_, title) in zip(axes.flat, _PROFILE_PANELS):
        ax.set_ylabel(title + " [code units]")
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel(r"$z$ [code units]")
    axes[0, 0].legend(fontsize=8, markerscale=3)
    first = snapshots[0].config
    fig.suptitle(f"slabsph: {first.run.problem}")
    out = Path(out)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out


# --------------------------------------------------------------------------------------
# the slab: the paper's Fig. 2, physical profiles, the space-time map
# --------------------------------------------------------------------------------------

def _mu(cfg):
    return 1.0 / (cfg.eos.X / 2.0 + cfg.eos.Y / 4.0)


def _unstable_spans(z, flags):
    """Contiguous z intervals (in the given units) where the flag is 1."""
    spans, start = [], None
    for k in range(len(z)):
        if flags[k] == 1 and start is None:
            start = k
        if start is not None and (flags[k] != 1 or k == len(z) - 1):
            end = k if flags[k] == 1 else k - 1
            lo = 0.5 * (z[start] + z[start - 1]) if start > 0 else z[start]
            hi = 0.5 * (z[end] + z[end + 1]) if end < len(z) - 1 else z[end]
            spans.append((lo, hi))
            start = None
    return spans


def plot_cooling_heating(snapshots, out, criterion: str = "profile") -> Path:
    """The paper's Fig. 2: cooling (solid) and heating (dashed) per unit mass against
    position, with a neutral-density axis on top and the unstable regions shaded; one
    panel per snapshot."""
    n = len(snapshots)
    ncol = 2 if n > 1 else 1
    nrow = (n + ncol - 1) // ncol
    fig, axes = plt.subplots(nrow, ncol, figsize=(6.2 * ncol, 3.9 * nrow), squeeze=False,
                             constrained_layout=True)
    key = "ti_" + criterion
    for ax, snap in zip(axes.flat, snapshots):
        nt = snap.neutrals
        if "cool" not in nt or key not in nt:
            raise ValueError(f"{snap.path}: no cooling rates or '{criterion}' flags in this snapshot")
        z = units.length_au(nt["z"])
        cool = units.rate_cgs(nt["cool"])
        heat = units.rate_cgs(nt["heat_cr"] + nt["heat_ad"])
        for lo, hi in _unstable_spans(z, nt[key]):
            ax.axvspan(lo, hi, color="0.85", lw=0)
        ax.plot(z, cool, "-", color="C3", lw=1.4, label=r"cooling $\Lambda$")
        ax.plot(z, heat, "--", color="C0", lw=1.4, label=r"heating $\Gamma_{CR}+\Gamma_{AD}$")
        ax.set_yscale("log")
        ax.set_xlabel("z [AU]")
        ax.set_ylabel(r"rate [erg g$^{-1}$ s$^{-1}$]")
        ax.set_title(f"t = {units.time_yr(snap.time):.4g} yr  ({snap.time:.4g} [t])", fontsize=10)
        # neutral number density on a top axis at the bottom axis' tick positions
        nd = units.number_density_cm3(nt["rho"], _mu(snap.config))
        top = ax.secondary_xaxis("top")
        ticks = [t for t in ax.get_xticks() if z.min() <= t <= z.max()]
        top.set_xticks(ticks)
        top.set_xticklabels([f"{np.interp(t, z, nd):.2g}" for t in ticks], fontsize=7)
        top.set_xlabel(r"$n$ [cm$^{-3}$]", fontsize=8)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=8, loc="upper center")
    fig.suptitle(f"cooling and heating; shaded: thermally unstable ({criterion})", fontsize=11)
    out = Path(out)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out


def plot_slab_profiles(snapshots, out) -> Path:
    """Density, temperature, magnetic field and drift velocity in physical units."""
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True, constrained_layout=True)
    for k, snap in enumerate(snapshots):
        col = f"C{k % 10}"
        nt, io = snap.neutrals, snap.ions
        z = units.length_au(nt["z"])
        label = f"t = {units.time_yr(snap.time):.4g} yr"
        axes[0, 0].semilogy(z, units.number_density_cm3(nt["rho"], _mu(snap.config)), "-", color=col,
                            label=label)
        axes[0, 1].plot(z, nt["temperature"], "-", color=col)
        if io is not None:
            zi = units.length_au(io["z"])
            axes[1, 0].plot(zi, units.magnetic_uT(io["B"]) * 1e4, "-", color=col)     # uT -> uG
            axes[1, 1].plot(zi, units.velocity_kms(io["v_d"]) * 1e3, "-", color=col)  # m/s
        else:
            axes[1, 0].plot(z, units.magnetic_uT(nt["B"]) * 1e4, "-", color=col)
    axes[0, 0].set_ylabel(r"neutral density $n$ [cm$^{-3}$]")
    axes[0, 1].set_ylabel("temperature [K]")
    axes[1, 0].set_ylabel(r"magnetic field [$\mu$G]")
    axes[1, 1].set_ylabel(r"drift velocity $v_i - v_n$ [m s$^{-1}$]")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("z [AU]")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("slabsph: slab profiles")
    out = Path(out)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out


def plot_ti_map(tmap: dict, out, criterion: str = "profile") -> Path:
    """Space-time diagram: fraction of unstable neutrals per z bin against time."""
    if criterion not in tmap["fractions"]:
        raise ValueError(f"criterion '{criterion}' is not in this map "
                         f"(it has {', '.join(tmap['fractions'])})")
    frac = tmap["fractions"][criterion]
    z = units.length_au(tmap["z_edges"])
    t = units.time_yr(np.asarray(tmap["times"]))
    t_edges = np.concatenate([[t[0]], 0.5 * (t[1:] + t[:-1]), [t[-1]]]) if t.size > 1 else np.array([t[0], t[0] + 1])
    fig, ax = plt.subplots(figsize=(8, 5), constrained_layout=True)
    mesh = ax.pcolormesh(z, t_edges, frac, cmap="Greys", vmin=0, vmax=1, shading="flat")
    fig.colorbar(mesh, ax=ax, label="fraction of neutrals thermally unstable")
    ax.set_xlabel("z [AU]")
    ax.set_ylabel("t [yr]")
    ax.set_title(f"thermal instability ({criterion}) over the run")
    out = Path(out)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out


# --------------------------------------------------------------------------------------
# parameter sweeps
# --------------------------------------------------------------------------------------

#: Code units of swept parameters (config SCHEMA) -> (factor to physical, physical unit).
_PARAM_UNITS = {
    "K": (1.0, "K"),
    "[rho]": (units.density_cgs(1.0), r"g cm$^{-3}$"),
    "[l]": (units.length_au(1.0), "AU"),
    "[t]": (units.time_yr(1.0), "yr"),
    "[u]/[t]": (units.rate_cgs(1.0), r"erg g$^{-1}$ s$^{-1}$"),
    "[l]^3 [m]^-1 [t]^-1": (units.UNIT_LENGTH_CGS**3 / (units.UNIT_MASS_CGS * units.UNIT_TIME_CGS),
                            r"cm$^3$ g$^{-1}$ s$^{-1}$"),
    "[l]^-3/2 [m]^1/2": (units.UNIT_MASS_CGS**0.5 / units.UNIT_LENGTH_CGS**1.5, r"g$^{1/2}$ cm$^{-3/2}$"),
    "[l]^-15/2 [m]^5/2": (units.UNIT_MASS_CGS**2.5 / units.UNIT_LENGTH_CGS**7.5,
                          r"g$^{5/2}$ cm$^{-15/2}$"),
}


def _sweep_axis(column: str):
    """(factor to physical units, axis label) of a sweep-summary column."""
    import re

    from .config import SCHEMA

    if "." in column:
        sec, key = column.split(".", 1)
        p = SCHEMA.get(sec, {}).get(key)
        unit = p.unit if p is not None else ""
        if not unit:
            return 1.0, column
        if unit in _PARAM_UNITS:
            factor, label = _PARAM_UNITS[unit]
            return factor, f"{column} [{label}]"
        return 1.0, f"{column} [{unit}, code units]"
    m = re.fullmatch(r"(unstable_mass_fraction|unstable_inner_z_AU)_t(.+)yr", column)
    if m:
        what = ("unstable mass fraction" if m.group(1) == "unstable_mass_fraction"
                else "inner edge |z| of the unstable region [AU]")
        return 1.0, f"{what} at t = {m.group(2)} yr"
    return 1.0, {"T_center_final_K": "final central temperature [K]",
                 "wall_s": "wall time [s]"}.get(column, column)


def _legend_entry(column: str, value) -> str:
    """``T0 = 30 K``: a swept parameter's value in physical units."""
    name = column.split(".")[-1]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return f"{name} = {value}"
    factor, label = _sweep_axis(column)
    unit = label[len(column):].strip()[1:-1] if label != column else ""
    unit = unit if unit and not unit.endswith("code units") else ""
    return f"{name} = {value * factor:g}" + (f" {unit}" if unit else "")


def plot_sweep_summary(table: dict, out, x: str | None = None, y: str | None = None) -> Path:
    """A result of a sweep summary (``slabsph.sweep.read_summary``) against a swept
    parameter: one line per combination of the other swept parameters; finished members
    only. Defaults: ``x`` the first swept parameter, ``y`` the unstable mass fraction at the
    last output time (else the final central temperature)."""
    import difflib
    import math

    columns, params = table["columns"], table["parameters"]
    if not params:
        raise ValueError(f"{table['path']}: the summary has no swept parameter columns")
    if y is None:
        fractions = [c for c in columns if c.startswith("unstable_mass_fraction_")]
        y = fractions[-1] if fractions else "T_center_final_K"
    x = x or params[0]
    for opt, col in (("--x", x), ("--y", y)):
        if col not in columns:
            close = difflib.get_close_matches(col, columns, n=1, cutoff=0.6)
            raise ValueError(f"{table['path']}: {opt} {col}: no such column"
                             + (f" (did you mean '{close[0]}'?)" if close else "")
                             + f"; columns: {', '.join(columns)}")
    others = [p for p in params if p != x]
    fx, xlabel = _sweep_axis(x)
    fy, ylabel = _sweep_axis(y)
    groups: dict = {}
    for row in table["rows"]:
        xv, yv = row.get(x), row.get(y)
        if row.get("status") != "done" or not isinstance(xv, (int, float)) or \
                not isinstance(yv, (int, float)) or isinstance(xv, bool) or isinstance(yv, bool) or \
                math.isnan(xv) or math.isnan(yv):
            continue
        key = tuple(row.get(p) for p in others)
        groups.setdefault(key, []).append((xv * fx, yv * fy))
    if not groups:
        raise ValueError(f"{table['path']}: no finished member has numbers in '{x}' and '{y}'")
    fig, ax = plt.subplots(figsize=(7, 4.8), constrained_layout=True)
    for k, (key, pts) in enumerate(sorted(groups.items(), key=lambda kv: repr(kv[0]))):
        pts.sort()
        label = ", ".join(_legend_entry(p, v) for p, v in zip(others, key)) or None
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", color=f"C{k % 10}", label=label)
    xs = [p[0] for pts in groups.values() for p in pts]
    if min(xs) > 0 and max(xs) / min(xs) > 100:
        ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    if others:
        ax.legend(fontsize=8)
    ax.set_title(f"sweep {Path(table['path']).parent.name}", fontsize=10)
    out = Path(out)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out
