"""Cooling, heating and thermal instability (issue 5, SPEC sections 6-7)."""

import numpy as np
import pytest

import slabsph
from tests.helpers.analytic import (CV_SEED, R_SEED, cooling_box_T, field_growth_rate,
                                    seed_beta, seed_lambda, seed_slab_criteria,
                                    seed_slab_sign_changes)
from tests.helpers.runs import CONFIGS

#: Issue 5: cooling-box temperatures within 0.1% of a high-accuracy ODE integration.
COOLING_TOL = 1e-3
#: Issue 5: thermal-instability growth rate within 5% of Field's dispersion relation.
GROWTH_TOL = 0.05
OUTPUT_TIMES = (3.5, 10.5, 17.2)


@pytest.mark.parametrize("ratio", [1.0, 0.1, 0.01])
def test_cooling_box_follows_the_ode(ratio):
    rho0 = 2.24e-4 * ratio
    cfg = slabsph.load_config(CONFIGS / "cooling_box.toml",
                              [f"cooling_box.rho0={rho0}", f"boundary.zmax={10.0 / ratio}"])
    sim = slabsph.Simulation(cfg)
    reference = cooling_box_T(rho0, cfg.problem.T0, list(OUTPUT_TIMES), gamma_cr=cfg.cooling.gamma_cr)
    for t_out, t_ref in zip(OUTPUT_TIMES, reference):
        while sim.clock.t < t_out - 1e-12:
            sim.step(min(sim.clock.dt, t_out - sim.clock.t))
        T = sim.eos.temperature(sim.neutrals.u)
        err = abs(np.mean(T) / t_ref - 1.0)
        assert np.ptp(T) < 1e-9 * t_ref, "a uniform box must stay uniform"
        assert err < COOLING_TOL, f"rho/rho0 = {ratio}, t = {t_out}: T = {np.mean(T):.5f} K vs ODE {t_ref:.5f} K"


def _mode_growth(overrides, fit_from=0.3):
    cfg = slabsph.load_config(CONFIGS / "thermal_instability.toml", overrides)
    sim = slabsph.Simulation(cfg)
    k = 2 * np.pi / (cfg.boundary.zmax - cfg.boundary.zmin)

    def amplitude():
        ps = sim.neutrals
        return 2 * np.mean((ps.rho / np.mean(ps.rho) - 1) * np.sin(k * ps.z))

    ts, amps = [0.0], [amplitude()]
    while sim.clock.t < cfg.run.t_end - 1e-9:
        sim.step(min(sim.clock.dt, cfg.run.t_end - sim.clock.t))
        ts.append(sim.clock.t)
        amps.append(amplitude())
    ts, amps = np.array(ts), np.array(amps)
    late = ts > fit_from * cfg.run.t_end
    return np.polyfit(ts[late], np.log(np.abs(amps[late])), 1)[0], amps, cfg, k


def _field_rate(rho0, T0, k):
    """Field (1965) for the seed cooling with Gamma_CR constant per mass (test helper)."""
    eps = 1e-6

    def lam(r, T):
        return seed_lambda(r) * (T / 10.0) ** seed_beta(r)

    L_T = (lam(rho0, T0 * (1 + eps)) - lam(rho0, T0 * (1 - eps))) / (2 * eps * T0)
    L_rho = (lam(rho0 * (1 + eps), T0) - lam(rho0 * (1 - eps), T0)) / (2 * eps * rho0)
    return field_growth_rate(k, rho0, T0, L_T, L_rho, CV_SEED, R_SEED)


def test_isobaric_mode_grows_at_fields_rate():
    rate, amps, cfg, k = _mode_growth([])
    expected = _field_rate(cfg.problem.rho0, cfg.problem.T0, k)
    assert expected > 0
    assert abs(rate / expected - 1) < GROWTH_TOL, f"growth {rate:.4e} vs Field {expected:.4e} / [t]"
    assert abs(amps[-1]) > 5 * abs(amps[0]), "the unstable mode should have grown several-fold"


def test_stable_gas_does_not_grow():
    """At the slab-centre density the seed gas is isobarically stable (beta > dlnLambda/dlnrho)."""
    rate, amps, cfg, k = _mode_growth(["thermal_instability.rho0=2.24e-4", "run.t_end=600",
                                       "output.times=[600.0]"], fit_from=0.0)
    assert np.isnan(_field_rate(cfg.problem.rho0, cfg.problem.T0, k)), "Field: no growing root"
    assert rate < 0 and abs(amps[-1]) < abs(amps[0]), f"stable case grew: rate {rate:.3e}"


def test_initial_seed_map_matches_the_analytic_criteria():
    """Particle by particle, except within one smoothing length of an analytic sign change."""
    cfg = slabsph.load_config(CONFIGS / "seed_paper.toml", ["run.t_end=0", "output.times=[0]"])
    sim = slabsph.Simulation(cfg)
    ps = sim.neutrals
    flags = sim.instability_flags()
    analytic = seed_slab_criteria(ps.z)
    assert set(flags) == {"profile", "isothermal_local", "field_isobaric", "isochoric"}
    for crit, got in flags.items():
        changes = np.asarray(seed_slab_sign_changes(crit))
        near = np.zeros(ps.n, dtype=bool)
        for zc in np.concatenate([changes, -changes]):
            near |= np.abs(ps.z - zc) < ps.h
        compared = ~near & (got >= 0) & (analytic[crit] >= 0)
        wrong = compared & (got != analytic[crit])
        assert compared.sum() > 0.7 * ps.n, f"{crit}: only {compared.sum()} particles compared"
        assert wrong.sum() == 0, (f"{crit}: {wrong.sum()} of {compared.sum()} particles disagree, "
                                  f"at z = {ps.z[wrong][:5]}")
    # the paper's reading: the outer parts unstable, the inner part stable
    prof = flags["profile"]
    assert np.all(prof[np.abs(ps.z) < 40] <= 0) and np.mean(prof[(np.abs(ps.z) > 46) & (np.abs(ps.z) < 64)] == 1) == 1.0
