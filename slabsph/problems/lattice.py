"""Shared set-up of the periodic wave problems: a lattice displaced by a sine mode."""

from __future__ import annotations

import numpy as np


def sine_perturbed_lattice(cfg):
    """Positions with ``rho = rho0 (1 + A sin(k z))`` to first order in ``A``.

    A uniform periodic lattice ``z0`` displaced by ``xi(z0) = (A / k) cos(k z0)``.
    Returns ``(z, dz, k, delta)`` with the lattice spacing, the wavenumber of the
    ``[problem] wavelengths`` modes in the box and ``delta = A sin(k z)``.
    """
    n = cfg.particles.n_neutral
    zmin, zmax = cfg.boundary.zmin, cfg.boundary.zmax
    prm = cfg.problem
    k = 2.0 * np.pi * prm.wavelengths / (zmax - zmin)
    dz = (zmax - zmin) / n
    z0 = zmin + (np.arange(n) + 0.5) * dz
    z = z0 + prm.amplitude / k * np.cos(k * z0)
    return z, dz, k, prm.amplitude * np.sin(k * z)


def uniform_lattice(cfg, n):
    """``n`` equally spaced positions in the box: ``(z, dz, k)`` with k of the box's modes."""
    zmin, zmax = cfg.boundary.zmin, cfg.boundary.zmax
    dz = (zmax - zmin) / n
    k = 2.0 * np.pi * cfg.problem.wavelengths / (zmax - zmin)
    return zmin + (np.arange(n) + 0.5) * dz, dz, k
