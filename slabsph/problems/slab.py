"""The seed paper's self-gravitating magnetized layer (SPEC section 7, paper eq. 31).

``rho = rho0 / cosh^2(z / z_inf)``, ``z_inf = c_s sqrt((1 + alpha0) / (2 pi G rho0))``
with the isothermal sound speed ``c_s^2 = p / rho`` at ``T0``, uniform temperature, and
``B^2 / (2 mu0) = alpha0 p``: the Spitzer (1942) isothermal sheet with magnetic support.

Particles are spaced uniformly in ``s(z) = int_0^z rho^q dz``: ``q = 1`` gives equal
masses, smaller ``q`` puts more (lighter) particles into the outer layers, with masses
varying smoothly from neighbour to neighbour. Each particle's mass is the exact column
mass of its cell, ``M(z) = rho0 z_inf tanh(z / z_inf)``, and it sits at the cell's mass
median: the set-up inverts the cumulative column mass, so it carries no lattice noise.
"""

from __future__ import annotations

import numpy as np

#: Resolution of the table used to invert s(z) for q < 1.
_TABLE_POINTS = 400_001


def z_inf(cfg, eos) -> float:
    """Scale height of the layer."""
    prm = cfg.problem
    cs2 = isothermal_cs2(cfg, eos)
    return float(np.sqrt(cs2 * (1.0 + prm.alpha0) / (2.0 * np.pi * cfg.gravity.G * prm.rho0)))


def isothermal_cs2(cfg, eos) -> float:
    """``p / rho`` of the initial gas at temperature T0."""
    return float(eos.pressure_over_density(cfg.problem.T0))


def density(z, cfg, eos):
    return cfg.problem.rho0 / np.cosh(np.asarray(z) / z_inf(cfg, eos)) ** 2


def column_mass(z, rho0, zi):
    """Mass per unit area between 0 and z."""
    return rho0 * zi * np.tanh(z / zi)


def _cell_edges(n, q, zedge, zi):
    """Cell edges uniformly spaced in s(z) = int_0^z sech^(2q)(z'/zi) dz' on [-zedge, zedge]."""
    if q == 1.0:
        mass_edges = np.linspace(-1.0, 1.0, n + 1) * np.tanh(zedge / zi)
        return zi * np.arctanh(mass_edges)
    zz = np.linspace(0.0, zedge, _TABLE_POINTS)
    f = np.cosh(zz / zi) ** (-2.0 * q)
    s = np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(zz))])
    targets = np.linspace(-1.0, 1.0, n + 1) * s[-1]
    edges = np.sign(targets) * np.interp(np.abs(targets), s, zz)
    edges[0], edges[-1] = -zedge, zedge
    return edges


def setup(cfg, eos) -> dict:
    prm = cfg.problem
    n = cfg.particles.n_neutral
    zi = z_inf(cfg, eos)
    edges = _cell_edges(n, prm.spacing_exponent, prm.z_edge, zi)
    mass_edges = column_mass(edges, prm.rho0, zi)
    m = np.diff(mass_edges)
    z = zi * np.arctanh(0.5 * (mass_edges[1:] + mass_edges[:-1]) / (prm.rho0 * zi))
    rho = prm.rho0 / np.cosh(z / zi) ** 2
    u = np.full(n, float(eos.internal_energy_from_T(prm.T0)))
    p_gas = isothermal_cs2(cfg, eos) * rho
    b_field = np.sqrt(2.0 * prm.alpha0 * p_gas)          # B^2 / (2 mu0) = alpha0 p, mu0 = 1
    rho_edge = prm.rho0 / np.cosh(prm.z_edge / zi) ** 2
    two_fluid = cfg.magnetic.model == "two_fluid"
    # the neutrals' own pressure at the surface; in the ideal-MHD limit they also carry the
    # field's (with two fluids the magnetic pressure acts on the ions, eq. 10)
    surface = isothermal_cs2(cfg, eos) * rho_edge * (1.0 if two_fluid else 1.0 + prm.alpha0)
    out = {
        "z": z,
        "v": np.zeros(n),
        "m": m,
        "u": u,
        "h": cfg.particles.eta * m / rho,
        "b_per_rho": np.zeros(n) if two_fluid else b_field / rho,
        "surface_pressure": surface,
    }
    if two_fluid:
        out["ions"] = _ions(cfg, eos, zi)
    return out


def _ions(cfg, eos, zi) -> dict:
    """Ions on cells uniform in the same ``s(z)``: each with the exact ion column
    ``int rho_i dz`` of its cell (ionisation law, eq. 4) and the magnetic flux
    ``int B dz`` it carries, placed at the cell's ion-mass median."""
    from ..physics.ionisation import IonisationLaw

    prm = cfg.problem
    n = cfg.particles.n_ion
    law = IonisationLaw.from_config(cfg.ionisation)
    edges = _cell_edges(n, prm.spacing_exponent, prm.z_edge, zi)
    zz = np.linspace(-prm.z_edge, prm.z_edge, _TABLE_POINTS)
    rho = prm.rho0 / np.cosh(zz / zi) ** 2
    rho_i = law(rho)
    b_field = np.sqrt(2.0 * prm.alpha0 * isothermal_cs2(cfg, eos) * rho)

    def cumulative(f):
        return np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(zz))])

    ion_col, flux_col = cumulative(rho_i), cumulative(b_field)
    at_edges = np.interp(edges, zz, ion_col)
    m = np.diff(at_edges)
    z = np.interp(0.5 * (at_edges[1:] + at_edges[:-1]), ion_col, zz)
    phi = np.diff(np.interp(edges, zz, flux_col))
    return {"z": z, "m": m, "phi": phi, "B": phi / np.diff(edges),
            "h": cfg.particles.eta * np.diff(edges)}
