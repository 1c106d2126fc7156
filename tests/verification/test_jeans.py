"""Jeans test: periodic uniform medium with the mean density subtracted (issue 3)."""

import numpy as np
import pytest
from scipy.optimize import curve_fit

import slabsph
from tests.helpers.analytic import jeans_omega2
from tests.helpers.runs import CONFIGS

#: Issue 3: growth rate and oscillation frequency within 2% of the dispersion relation.
RATE_TOL = 0.02


def _mode_amplitude(sim, k):
    ps = sim.neutrals
    return 2.0 * np.mean((ps.rho / sim.cfg.problem.rho0 - 1.0) * np.sin(k * ps.z))


@pytest.mark.parametrize("length,B0", [(3.0, 0.0), (1.0, 0.0), (3.0, 0.5), (1.0, 0.5)])
def test_jeans_dispersion(length, B0):
    cfg = slabsph.load_config(CONFIGS / "jeans.toml", [f"boundary.zmax={length}", f"jeans.B0={B0}"])
    sim = slabsph.Simulation(cfg)
    k = 2 * np.pi / length
    w2 = jeans_omega2(k, cfg.eos.sound_speed, B0 / np.sqrt(cfg.problem.rho0), cfg.problem.rho0, 1.0)
    rate = np.sqrt(abs(w2))
    t_stop = 3.0 / rate if w2 < 0 else 2 * np.pi / rate      # e-foldings / one period
    ts, amps = [0.0], [_mode_amplitude(sim, k)]
    while sim.clock.t < t_stop:
        sim.step()
        ts.append(sim.clock.t)
        amps.append(_mode_amplitude(sim, k))
    model = (lambda t, a, r: a * np.cosh(r * t)) if w2 < 0 else (lambda t, a, r: a * np.cos(r * t))
    (amp, measured), _ = curve_fit(model, np.array(ts), np.array(amps), p0=[amps[0], rate])
    kind = "growth rate" if w2 < 0 else "frequency"
    rel = measured / rate - 1.0
    assert abs(rel) < RATE_TOL, f"L={length}, B0={B0}: {kind} {measured:.5f} vs {rate:.5f} ({rel:+.2%})"
