"""The sech^2 layer stays in magnetohydrostatic equilibrium (issue 3, SPEC section 7).

Ideal MHD, alpha0 = 1 (and 0), the seed's rho0, T0 and extent, adiabatic, no cooling,
to t = 100 [t], for both slab boundaries and for equal and graded particle masses.
"""

import numpy as np
import pytest

from slabsph.problems import slab

#: Issue 3 tolerances.
CENTRAL_TOL = 0.01        # central density change
PROFILE_TOL = 0.02        # L1 relative profile deviation inside |z| < 4 z_inf
KINETIC_TOL = 1e-4        # kinetic / thermal energy
ENERGY_TOL = 1e-3         # total energy (leapfrog)
MASS_RATIO_TOL = 1.10     # neighbouring particle masses within 10% of each other

CASES = {
    "extrapolate-equal": ["boundary.kind=extrapolate"],
    "pressure-equal": ["boundary.kind=pressure"],
    "extrapolate-graded": ["boundary.kind=extrapolate", "slab.spacing_exponent=0.25",
                           "particles.n_neutral=1000"],
    "pressure-graded": ["boundary.kind=pressure", "slab.spacing_exponent=0.25",
                        "particles.n_neutral=1000"],
    "extrapolate-equal-alpha0=0": ["boundary.kind=extrapolate", "slab.alpha0=0"],
    "pressure-equal-alpha0=0": ["boundary.kind=pressure", "slab.alpha0=0"],
}


def _central_density(ps):
    return float(np.interp(0.0, ps.z, ps.rho))


@pytest.mark.parametrize("case", list(CASES))
def test_equilibrium(case, record_property):
    from slabsph import Simulation, load_config
    from tests.helpers.runs import CONFIGS

    cfg = load_config(CONFIGS / "spitzer.toml", CASES[case])
    sim = Simulation(cfg)
    rho_c0 = _central_density(sim.neutrals)
    e0 = sim.diagnostics()
    sim.run(write=False)
    ps, e1 = sim.neutrals, sim.diagnostics()
    zi = slab.z_inf(cfg, sim.eos)
    rho_exact = cfg.problem.rho0 / np.cosh(ps.z / zi) ** 2

    def l1(sel):
        return float(np.sum(np.abs(ps.rho - rho_exact)[sel]) / np.sum(rho_exact[sel]))

    central = abs(_central_density(ps) / rho_c0 - 1.0)
    inner = l1(np.abs(ps.z) < 4 * zi)
    outer_sel = np.abs(ps.z) > 45.0
    outer = l1(outer_sel) if outer_sel.sum() > 0 else float("nan")
    kin = e1["ekin"] / e1["etherm"]
    energy = abs(e1["etot"] - e0["etot"]) / abs(e0["etot"])
    for key, val in dict(central=central, inner_l1=inner, outer_l1=outer, n_outer=int(outer_sel.sum()),
                         kinetic_ratio=kin, energy=energy).items():
        record_property(key, val)
    print(f"{case}: central {central:.2e}, L1 inner {inner:.2e}, L1 outer (|z|>45, "
          f"{outer_sel.sum()} particles) {outer:.2e}, Ekin/Eth {kin:.2e}, dE/E {energy:.2e}")
    assert central < CENTRAL_TOL, f"{case}: central density changed by {central:.2e}"
    assert inner < PROFILE_TOL, f"{case}: inner profile L1 error {inner:.2e}"
    assert kin < KINETIC_TOL, f"{case}: kinetic/thermal energy {kin:.2e}"
    assert energy < ENERGY_TOL, f"{case}: total energy changed by {energy:.2e}"


def test_graded_masses_resolve_the_outer_layers():
    """Issue 3: at least 100 neutrals per side in 45 < |z| < 93.2, smooth mass ratios."""
    from slabsph import Simulation, load_config
    from tests.helpers.runs import CONFIGS

    cfg = load_config(CONFIGS / "spitzer.toml", CASES["extrapolate-graded"] + ["run.t_end=0",
                                                                             "output.times=[0]"])
    ps = Simulation(cfg).neutrals
    for side in (ps.z > 45.0, ps.z < -45.0):
        assert side.sum() >= 100, f"only {side.sum()} particles in one outer layer"
    ratio = np.max(np.maximum(ps.m[1:] / ps.m[:-1], ps.m[:-1] / ps.m[1:]))
    assert ratio < MASS_RATIO_TOL, f"neighbouring mass ratio up to {ratio:.3f}"
