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
