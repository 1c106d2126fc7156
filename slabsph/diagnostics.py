"""Global and conserved quantities of each step: the columns of the ``.ev`` time series."""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .arrays import SERIAL_BELOW, balanced_chunks, chunk_bounds
from .physics.gravity import slab_potential_energy

#: Target particles per chunk of the sums below; the chunks
#: (:func:`slabsph.arrays.balanced_chunks`) depend on N alone, so the sums do not depend on
#: the number of threads. (Fixed chunks of 8192 cut 50000 particles into seven, four of them
#: one thread's of two.)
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

    The sums and extrema of each species are one compiled pass (:func:`_neutral_totals`,
    :func:`_ion_totals`): the run loop writes this row every step.
    """
    (mass, momentum, ekin, etherm, emag, volume, eheatad, rhomax, vmax, alphamax,
     hmin) = (float(x) for x in _neutral_totals(ps.m, ps.v, ps.u, ps.B, ps.rho, ps.alpha, ps.h,
                                                ps.heat_ad))
    flux = ionmass = vdmax = 0.0
    if ions is not None:
        emag, flux, ionmass, vdmax = (float(x) for x in _ion_totals(ions.m, ions.rho_i, ions.B,
                                                                   ions.v_d))
    epot = 0.0
    if G > 0.0:
        periodic = boundary is not None and boundary.periodic
        length = boundary.length if boundary is not None else 0.0
        epot = float(slab_potential_energy(ps.z, ps.m, G, periodic, length))
    epext = p_ext * volume if p_ext else 0.0
    etot = ekin + etherm + emag + epot + epext
    return {
        "time": clock.t,
        "dt": clock.dt,
        "step": clock.step,
        "mass": mass,
        "momentum": momentum,
        "ekin": ekin,
        "etherm": etherm,
        "emag": emag,
        "epot": epot,
        "epext": epext,
        "etot": etot,
        "rhomax": rhomax,
        "vmax": vmax,
        "alphamax": alphamax,
        "hmin": hmin,
        "flux": flux,
        "ionmass": ionmass,
        "vdmax": vdmax,
        "eheatad": eheatad,
        "erad": clock.e_rad,
        "ecr": clock.e_cr,
        "ead": clock.e_ad,
        "ebudget": etot + clock.e_rad - clock.e_cr,
        "adstages": 0,
    }


@njit(cache=True, inline="always")
def _larger(best, x):
    """``max(best, x)`` that keeps a NaN, as ``np.max`` does."""
    return x if (x > best or x != x) else best


@njit(cache=True, parallel=True)
def _neutral_totals(m, v, u, B, rho, alpha, h, heat_ad):
    """``(sum m, sum m v, sum m v^2/2, sum m u, sum m B^2/(2 rho), sum m/rho, sum m heat_ad,
    max rho, max |v|, max alpha, min h)`` in one pass, by fixed chunks (the same on any
    number of threads)."""
    n = m.shape[0]
    n_chunks = balanced_chunks(n, _SUM_CHUNK)
    part = np.empty((max(n_chunks, 1), 11))
    for ch in prange(n_chunks):
        s0 = s1 = s2 = s3 = s4 = s5 = s6 = 0.0
        rmax = vmax = amax = -np.inf
        hmin = np.inf
        lo, hi = chunk_bounds(ch, n_chunks, n)
        for i_ in range(lo, hi):
            i = np.uintp(i_)       # unsigned: no wrap-around test
            mi = m[i]
            vi = v[i]
            s0 += mi
            s1 += mi * vi
            s2 += 0.5 * mi * vi * vi
            s3 += mi * u[i]
            s4 += 0.5 * mi * B[i] * B[i] / rho[i]
            s5 += mi / rho[i]
            s6 += mi * heat_ad[i]
            rmax = _larger(rmax, rho[i])
            vmax = _larger(vmax, abs(vi))
            amax = _larger(amax, alpha[i])
            hmin = -_larger(-hmin, -h[i])
        part[ch, 0] = s0
        part[ch, 1] = s1
        part[ch, 2] = s2
        part[ch, 3] = s3
        part[ch, 4] = s4
        part[ch, 5] = s5
        part[ch, 6] = s6
        part[ch, 7] = rmax
        part[ch, 8] = vmax
        part[ch, 9] = amax
        part[ch, 10] = hmin
    out = np.zeros(11)
    out[7:10] = -np.inf
    out[10] = np.inf
    for ch in range(n_chunks):
        for k in range(7):
            out[k] += part[ch, k]
        for k in range(7, 10):
            out[k] = _larger(out[k], part[ch, k])
        out[10] = -_larger(-out[10], -part[ch, 10])
    return out


@njit(cache=True, parallel=True)
def _ion_totals(m, rho_i, B, v_d):
    """``(sum (m/rho_i) B^2/2, sum (m/rho_i) B, sum m, max |v_d|)`` of the ions, one pass."""
    n = m.shape[0]
    n_chunks = balanced_chunks(n, _SUM_CHUNK)
    part = np.empty((max(n_chunks, 1), 4))
    for ch in prange(n_chunks):
        s0 = s1 = s2 = 0.0
        vdmax = -np.inf
        lo, hi = chunk_bounds(ch, n_chunks, n)
        for i_ in range(lo, hi):
            i = np.uintp(i_)       # unsigned: no wrap-around test
            vol = m[i] / rho_i[i]
            s0 += 0.5 * vol * B[i] * B[i]
            s1 += vol * B[i]
            s2 += m[i]
            vdmax = _larger(vdmax, abs(v_d[i]))
        part[ch, 0] = s0
        part[ch, 1] = s1
        part[ch, 2] = s2
        part[ch, 3] = vdmax
    out = np.zeros(4)
    out[3] = -np.inf
    for ch in range(n_chunks):
        for k in range(3):
            out[k] += part[ch, k]
        out[3] = _larger(out[3], part[ch, 3])
    return out


@njit(cache=True, inline="always")
def _chunk_weighted_sums(w, a, b, c, ch, n_chunks, part):
    """The three sums of :func:`_weighted_sums` over chunk ``ch`` into ``part[ch]``."""
    sa = 0.0
    sb = 0.0
    sc = 0.0
    lo, hi = chunk_bounds(ch, n_chunks, w.shape[0])
    for i_ in range(lo, hi):
        i = np.uintp(i_)       # unsigned: no wrap-around test
        sa += w[i] * a[i]
        sb += w[i] * b[i]
        sc += w[i] * c[i]
    part[ch, 0] = sa
    part[ch, 1] = sb
    part[ch, 2] = sc


@njit(cache=True, parallel=True, error_model="numpy")
def _weighted_sums(w, a, b, c):
    n = w.shape[0]
    n_chunks = balanced_chunks(n, _SUM_CHUNK)
    part = np.empty((max(n_chunks, 1), 3))  # (np.zeros, .sum(): parallel regions of their own)
    if n < SERIAL_BELOW:
        for ch in range(n_chunks):
            _chunk_weighted_sums(w, a, b, c, ch, n_chunks, part)
    else:
        for ch in prange(n_chunks):
            _chunk_weighted_sums(w, a, b, c, ch, n_chunks, part)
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
