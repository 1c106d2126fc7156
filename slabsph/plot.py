"""Figures. The only module that imports matplotlib (with the non-interactive Agg backend)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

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
