"""Conservation by the pairwise-antisymmetric SPH sums and the leapfrog integrator (issue 2)."""

import numpy as np

from tests.helpers.runs import run_config

#: Pair terms are antisymmetric: momentum changes only by round-off.
MOMENTUM_TOL = 1e-13
#: Leapfrog energy error on a periodic nonlinear wave (second order in dt).
ENERGY_TOL = 1e-5


def test_periodic_momentum_and_energy():
    sim = run_config("soundwave", ["soundwave.amplitude=0.05", "particles.n_neutral=200",
                                   "run.t_end=0.6", "output.times=[0.6]"])
    ps = sim.neutrals
    # initial state rebuilt from the config (same set-up, no steps)
    from slabsph import Simulation
    ini = Simulation(sim.cfg).neutrals
    scale = float(np.sum(ini.m * np.abs(ini.v)))
    dp = abs(float(np.sum(ps.m * ps.v) - np.sum(ini.m * ini.v))) / scale
    assert dp < MOMENTUM_TOL, f"relative momentum change {dp:.2e} over {sim.clock.step} steps"
    e0 = float(np.sum(ini.m * (0.5 * ini.v**2 + ini.u)))
    e1 = float(np.sum(ps.m * (0.5 * ps.v**2 + ps.u)))
    assert abs(e1 - e0) / e0 < ENERGY_TOL, f"relative energy change {abs(e1 - e0) / e0:.2e}"
