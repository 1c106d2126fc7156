"""The per-particle updates of the coupling that apply the ionisation law in their own pass
(``ambipolar.ion_masses_and_field``, ``ambipolar.drag_and_heating``) against eq. (4) written
out in NumPy (``tests.helpers.analytic.ion_density``) and eqs. (5), (11) and (28)."""

import numpy as np
import pytest

from slabsph.physics.ambipolar import drag_and_heating, ion_masses_and_field
from slabsph.physics.ionisation import IonisationLaw
from tests.helpers.analytic import EPS_ION, EPS_PRIME_ION, ion_density

#: the laws' own arithmetic differs from the reference's powers by a few ulp
LAW_RTOL = 1e-13


#: the laws of :mod:`slabsph.physics.ionisation` by name, with C = 0.3 and nu = 0.7
LAWS = {name: IonisationLaw(code, EPS_ION, EPS_PRIME_ION, 0.3, 0.7)
        for code, name in enumerate(("seed", "constant", "power"))}


def _reference_law(name, rho):
    if name == "seed":
        return ion_density(rho)
    if name == "constant":
        return np.full_like(rho, 0.3)
    return 0.3 * rho**0.7


@pytest.mark.parametrize("name", ["seed", "constant", "power"])
def test_masses_field_and_drag_apply_the_law(name):
    law = LAWS[name]
    rng = np.random.default_rng(3)
    n, eta, gamma_ad = 257, 1.2, 3.5
    rho_n = 10.0 ** rng.uniform(-1.0, 3.0, n)
    h = rng.uniform(0.5, 2.0, n)
    phi = rng.normal(size=n)
    v_d = rng.normal(size=n)
    want_rho_i = _reference_law(name, rho_n)

    rho_i, m, B = np.empty(n), np.empty(n), np.empty(n)
    ion_masses_and_field(h, eta, rho_n, law.params, phi, True, rho_i, m, B)
    err = np.max(np.abs(rho_i / want_rho_i - 1.0))
    assert err < LAW_RTOL, f"{name}: ion density off eq. (4) by {err:.2e} (relative)"
    vol = h / eta
    assert np.allclose(m, want_rho_i * vol, rtol=LAW_RTOL, atol=0.0), "masses off eq. (5)"
    assert np.allclose(B, phi / vol, rtol=1e-15, atol=0.0), "field is not the flux per volume"

    rho_i_n, a_drag, heat = np.empty(n), np.empty(n), np.empty(n)
    drag_and_heating(gamma_ad, rho_n, law.params, v_d, rho_i_n, a_drag, heat)
    assert np.array_equal(rho_i_n, rho_i), "neutrals and ions apply the law differently"
    g = gamma_ad * want_rho_i
    assert np.allclose(a_drag, g * v_d, rtol=LAW_RTOL, atol=0.0), "drag off eq. (11)"
    assert np.allclose(heat, g * v_d**2, rtol=LAW_RTOL, atol=0.0), "heating off eq. (28)"


def test_field_integrated_by_eq14_sets_the_flux():
    law = LAWS["seed"]
    n, eta = 16, 1.2
    h = np.linspace(0.5, 1.5, n)
    B = np.linspace(-1.0, 2.0, n)
    phi, rho_i, m = np.zeros(n), np.empty(n), np.empty(n)
    ion_masses_and_field(h, eta, np.ones(n), law.params, phi, False, rho_i, m, B)
    assert np.allclose(phi, B * h / eta, rtol=1e-15, atol=0.0), "phi = B V without the flux law"
