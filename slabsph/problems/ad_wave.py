"""Fast magnetosonic wave damped by ion-neutral drag (SPEC section 7).

Isothermal neutrals, massless ions carrying the field, periodic box, no gravity. A
single travelling eigenmode ``exp(i (k z - omega t))`` of the linear system

    -i omega drho + i k rho0 dv = 0
    -i omega rho0 dv = -i k c_s^2 drho - i k B0 dB
    -i omega dB = -i k B0 dv - eta k^2 dB,      eta = v_A^2 / (gamma_AD rho_i)

whose dispersion relation is the cubic of SPEC section 7 (with G = 0). The oscillating
root with Re(omega) > 0 is set up: ``dv = A c_s cos(k z)`` and the matching ``drho``,
``dB`` (phases from the eigenvector), by displacing neutrals and ions.
"""

from __future__ import annotations

import numpy as np

from .ad_diffusion import ion_lattice
from .lattice import uniform_lattice


def eigenmode(cfg, eos, law_rho_i):
    """(omega, drho/rho0, dv, dB/B0) complex amplitudes per unit dv of the travelling mode."""
    prm = cfg.problem
    L = cfg.boundary.zmax - cfg.boundary.zmin
    k = 2.0 * np.pi * prm.wavelengths / L
    cs2 = eos.cs2_iso
    va2 = prm.B0**2 / prm.rho0
    eta = va2 / (cfg.ambipolar.gamma_ad * law_rho_i)
    roots = np.roots([1.0, 1j * eta * k * k, -k * k * (cs2 + va2), -1j * eta * k**4 * cs2])
    omega = roots[np.argmax(roots.real)]
    drho = k / omega                      # drho/rho0 per unit dv
    dB = k / (omega + 1j * eta * k * k)   # dB/B0 per unit dv
    return omega, drho, dB, k, eta


def setup(cfg, eos) -> dict:
    from ..physics.ionisation import IonisationLaw

    prm = cfg.problem
    law = IonisationLaw.from_config(cfg.ionisation)
    rho_i0 = float(law(np.array([prm.rho0]))[0])
    omega, drho, dB, k, _ = eigenmode(cfg, eos, rho_i0)
    amp = prm.amplitude * np.sqrt(eos.cs2_iso)        # velocity amplitude
    n = cfg.particles.n_neutral
    z0, dz, _ = uniform_lattice(cfg, n)
    # delta(z) = Re[D e^{ikz}] from the displacement xi with delta = -dxi/dz: xi = Re[i D e^{ikz} / k]
    xi = (np.real(1j * amp * drho * np.exp(1j * k * z0)) / k)
    z = z0 + xi
    v = amp * np.cos(k * z)
    zi0, dzi, _ = uniform_lattice(cfg, cfg.particles.n_ion)
    zi = zi0 + np.real(1j * amp * dB * np.exp(1j * k * zi0)) / k
    rho_n_ion = prm.rho0 * (1.0 + np.real(amp * drho * np.exp(1j * k * zi)))
    u = np.full(n, eos.cs2_iso / (eos.gamma - 1.0))
    return {
        "z": z, "v": v, "m": np.full(n, prm.rho0 * dz), "u": u,
        "h": np.full(n, cfg.particles.eta * dz),
        "ions": ion_lattice(cfg, zi, dzi, prm.B0, rho_n_ion),
    }
