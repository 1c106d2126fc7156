"""The cooling kernel with the energy equation's sources in the same pass
(:meth:`slabsph.physics.cooling.CoolingModel.cooling_into` with ``sources``) against the
cooling alone and eq. (20)'s source written out in NumPy."""

import numpy as np
import pytest

from slabsph.physics.cooling import CoolingModel


@pytest.mark.parametrize("ad_heating", [False, True])
def test_sources_in_the_cooling_pass_match_the_separate_sum(ad_heating):
    model = CoolingModel(a0=-1.0, a1=0.3, a2=-0.02, b0=2.0, b1=-0.1, b2=0.01, rho_ref=1.0,
                         T_ref=100.0, gamma_cr=0.37, ad_heating=ad_heating)
    rng = np.random.default_rng(3)
    n = 5000
    rho, u = rng.uniform(0.1, 10.0, n), rng.uniform(0.5, 3.0, n)
    heat_ad, dudt0 = rng.uniform(0.0, 0.2, n), rng.normal(size=n)
    kelvin_per_u = 80.0
    cool_alone, beta_alone = np.empty(n), np.empty(n)
    model.cooling_into(rho, u, cool_alone, beta_alone, kelvin_per_u)
    cool, beta, heat_cr, dudt = np.empty(n), np.empty(n), np.full(n, np.nan), dudt0.copy()
    model.cooling_into(rho, u, cool, beta, kelvin_per_u, sources=(heat_ad, heat_cr, dudt))
    assert np.array_equal(cool, cool_alone) and np.array_equal(beta, beta_alone), \
        "the sources must not change the cooling or its exponent"
    assert np.all(heat_cr == 0.37), "heat_cr takes the constant Gamma_CR"
    want = dudt0 + (0.37 - cool_alone)
    if ad_heating:
        want = want + heat_ad
    err = np.max(np.abs(dudt - want))
    assert err == 0.0, f"du/dt differs from eq. (20)'s sources by {err:.2e}"
    ref = 10.0 ** (-1.0 + 0.3 * np.log10(rho) - 0.02 * np.log10(rho) ** 2) \
        * (u * kelvin_per_u / 100.0) ** (2.0 - 0.1 * np.log10(rho) + 0.01 * np.log10(rho) ** 2)
    rel = np.max(np.abs(cool - ref) / ref)
    assert rel < 1e-13, f"cooling differs from eqs. (21, 29, 30) in NumPy by {rel:.2e}"
