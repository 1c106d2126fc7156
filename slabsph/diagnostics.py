"""Global and conserved quantities of each step: the columns of the ``.ev`` time series."""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .physics.gravity import slab_potential_energy

#: Particles per chunk of :func:`_weighted_sums` (fixed: the sums do not depend on the
#: number of threads).
_SUM_CHUNK = 8192

#: Column names of the ``.ev`` time series, in order (Phantom layout).
EV_COLUMNS = (
    "time", "dt", "step", "mass", "momentum", "ekin", "etherm", "emag", "epot", "epext", "etot",
    "rhomax", "vmax", "alphamax", "hmin", "flux", "ionmass", "vdmax", "eheatad",
    "erad", "ecr", "ead", "ebudget", "adstages",
)


def global_quantities(clock, ps, G: float = 0.0, boundary=None, p_ext: float = 0.0,
                      ions=None) -> dict:
    """Mass, momentum and energies of the neutral particle set (code units, per unit area).

    ``emag = sum m B^2 / (2 mu0 rho)`` (ideal MHD), ``epot`` the slab's gravitational
    energy (:func:`slab_potential_energy`), ``epext = P_ext sum m / rho`` the work
    potential of a constant external pressure; ``etot`` is the sum of all energies,
    conserved by the equations of motion. With ions: ``emag = sum (m/rho_i) B^2/2`` over the
    ions, the magnetic ``flux = sum m B / rho_i``, total ion mass, max |v_d|, and the
    ambipolar heating power ``eheatad = sum m Gamma_AD``. Cumulative since t = 0: radiated
    ``erad``, cosmic-ray heating ``ecr`` and ambipolar heating ``ead`` (internal: it is the
    dissipated magnetic and kinetic energy); ``ebudget = etot + erad - ecr`` is conserved.
    ``adstages``: RKL2 stages of the last step's super-time-stepped ambipolar drift (0 when
    the drift is explicit; :class:`slabsph.Simulation` fills it in).
    """
    ekin = float(np.sum(0.5 * ps.m * ps.v**2))
    etherm = float(np.sum(ps.m * ps.u))
    emag = float(np.sum(0.5 * ps.m * ps.B**2 / ps.rho))
    flux = ionmass = vdmax = 0.0
    if ions is not None:
        vol = ions.m / ions.rho_i
        emag = float(np.sum(0.5 * vol * ions.B**2))
        flux = float(np.sum(vol * ions.B))             # sum_a m_a B_a / rho_i,a
        ionmass = float(np.sum(ions.m))
        vdmax = float(np.max(np.abs(ions.v_d)))
    epot = 0.0
    if G > 0.0:
        periodic = boundary is not None and boundary.periodic
        length = boundary.length if boundary is not None else 0.0
        epot = float(slab_potential_energy(ps.z, ps.m, G, periodic, length))
    epext = float(p_ext * np.sum(ps.m / ps.rho)) if p_ext else 0.0
    etot = ekin + etherm + emag + epot + epext
    return {
        "time": clock.t,
        "dt": clock.dt,
        "step": clock.step,
        "mass": float(np.sum(ps.m)),
        "momentum": float(np.sum(ps.m * ps.v)),
        "ekin": ekin,
        "etherm": etherm,
        "emag": emag,
        "epot": epot,
        "epext": epext,
        "etot": etot,
        "rhomax": float(np.max(ps.rho)),
        "vmax": float(np.max(np.abs(ps.v))),
        "alphamax": float(np.max(ps.alpha)),
        "hmin": float(np.min(ps.h)),
        "flux": flux,
        "ionmass": ionmass,
        "vdmax": vdmax,
        "eheatad": float(np.sum(ps.m * ps.heat_ad)),
        "erad": clock.e_rad,
        "ecr": clock.e_cr,
        "ead": clock.e_ad,
        "ebudget": etot + clock.e_rad - clock.e_cr,
        "adstages": 0,
    }


@njit(cache=True, parallel=True)
def _weighted_sums(w, a, b, c):
    n = w.shape[0]
    n_chunks = (n + _SUM_CHUNK - 1) // _SUM_CHUNK
    part = np.empty((max(n_chunks, 1), 3))  # (np.zeros, .sum(): parallel regions of their own)
    for ch in prange(n_chunks):
        sa = 0.0
        sb = 0.0
        sc = 0.0
        for i in range(ch * _SUM_CHUNK, min((ch + 1) * _SUM_CHUNK, n)):
            sa += w[i] * a[i]
            sb += w[i] * b[i]
            sc += w[i] * c[i]
        part[ch, 0] = sa
        part[ch, 1] = sb
        part[ch, 2] = sc
    sa = 0.0
    sb = 0.0
    sc = 0.0
    for ch in range(n_chunks):
        sa += part[ch, 0]
        sb += part[ch, 1]
        sc += part[ch, 2]
    return sa, sb, sc


def mass_weighted_sums(m, a, b, c) -> tuple[float, float, float]:
    """``(sum m a, sum m b, sum m c)``, in one parallel pass (fixed chunks, so the same on
    any number of threads): the source powers of the energy budget."""
    sa, sb, sc = _weighted_sums(m, a, b, c)
    return float(sa), float(sb), float(sc)
