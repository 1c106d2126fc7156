"""Global and conserved quantities of each step: the columns of the ``.ev`` time series."""

from __future__ import annotations

import numpy as np

#: Column names of the ``.ev`` time series, in order (Phantom layout).
EV_COLUMNS = (
    "time", "dt", "step", "mass", "momentum", "ekin", "etherm", "etot",
    "rhomax", "vmax", "alphamax", "hmin",
)


def global_quantities(t: float, dt: float, step: int, ps) -> dict:
    """Mass, momentum and energies of the neutral particle set (code units)."""
    ekin = float(np.sum(0.5 * ps.m * ps.v**2))
    etherm = float(np.sum(ps.m * ps.u))
    return {
        "time": t,
        "dt": dt,
        "step": step,
        "mass": float(np.sum(ps.m)),
        "momentum": float(np.sum(ps.m * ps.v)),
        "ekin": ekin,
        "etherm": etherm,
        "etot": ekin + etherm,
        "rhomax": float(np.max(ps.rho)),
        "vmax": float(np.max(np.abs(ps.v))),
        "alphamax": float(np.max(ps.alpha)),
        "hmin": float(np.min(ps.h)),
    }
