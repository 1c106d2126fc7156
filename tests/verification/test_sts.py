"""RKL2 super-time-stepping of the ambipolar drift (issue 6): the scheme's coefficients and
stability, the ad_diffusion decay rate at 10x the explicit limit, and the seed run against
the explicit drift."""

import numpy as np
import pytest
from numpy.polynomial import legendre

import slabsph
from slabsph import sts
from slabsph.errors import SimulationError
from slabsph.timestep import ad_diffusion_timestep
from tests.helpers.runs import CONFIGS, cli_run, field_mode_amplitude

#: Issue 6: with sts the ad_diffusion decay rate within 1% of exp(-eta k^2 t) ...
DIFFUSION_TOL = 0.01
#: ... with steps 10x the explicit diffusion limit,
STEP_RATIO = 10.0
#: and the seed run's profiles at t = 17.2 within 1% of the explicit-drift run,
PROFILE_TOL = 0.01
#: in at least 5x fewer steps than the explicit run,
FEWER_STEPS = 5
#: and at least 100x fewer than the ion-Alfven criterion (eq. 33) would need: 357 000 steps
#: measured (docs/seed_reproduction.md), in under 2 minutes.
PAPER_STEPS, MAX_WALL_S = 357_000, 120.0
#: Flux is carried by the ions: conserved to round-off on periodic problems.
FLUX_TOL = 1e-10

STAGES = (2, 3, 4, 5, 7, 10, 16, 33, 64)


@pytest.mark.parametrize("s", STAGES)
def test_rkl2_coefficients_stability_and_order(s):
    """The stage recurrence against the published closed form R_s(z) = a_s + b_s P_s(1 + w1 z)
    (Meyer et al. 2014, eq. 16 ff.), bounded by 1 on [-(s^2+s-2)/2, 0], second order."""
    c = sts.rkl2_coefficients(s)
    assert c["w1"] == pytest.approx(4.0 / (s * s + s - 2))
    j = np.arange(2, s + 1)
    assert np.allclose(c["b"][2:], (j * j + j - 2) / (2.0 * j * (j + 1))) and np.all(c["b"][:3] == 1 / 3)
    z_edge = -2.0 / c["w1"]
    assert z_edge == pytest.approx(-2.0 * sts.max_step_ratio(s))   # the FE edge is z = -2
    z = np.linspace(z_edge, 0.0, 4001)
    r = sts.stability_polynomial(z, s)
    closed = c["a"][s] + c["b"][s] * legendre.legval(1.0 + c["w1"] * z, [0.0] * s + [1.0])
    assert np.max(np.abs(r - closed)) < 1e-12 * s * s
    assert np.max(np.abs(r)) <= 1.0 + 1e-12 * s * s, "unstable inside [-(s^2+s-2)/2, 0]"
    assert np.all(r[1:-1] < 1.0), "every mode inside the interval is damped"
    # local error O(z^3): halving z divides it by 8
    zs = np.array([-1e-2, -5e-3])
    err = np.abs(sts.stability_polynomial(zs, s) - np.exp(zs))
    assert 7.0 < err[0] / err[1] < 9.0, f"s = {s}: local errors {err} are not third order"
    # beyond the edge the polynomial grows: the limit is sharp
    if s >= 4:
        assert abs(sts.stability_polynomial(np.array([1.1 * z_edge]), s)[0]) > 1.0


def test_rkl2_stage_count_and_plan():
    for s in STAGES:
        edge = sts.max_step_ratio(s)
        assert sts.rkl2_stages(edge) == s
        assert sts.rkl2_stages(edge * (1 + 1e-12)) == s + 1
    assert sts.rkl2_stages(1e-3) == sts.MIN_STAGES
    assert sts.plan(25.0, 64) == (1, 10)
    cycles, stages = sts.plan(5000.0, 16)
    assert stages <= 16 and cycles * sts.max_step_ratio(stages) >= 5000.0
    assert (cycles - 1) * sts.max_step_ratio(16) < 5000.0


def test_rkl2_heat_equation():
    """A super step of 25 explicit limits on the periodic heat equation: each Fourier mode is
    multiplied by R_s(lambda_k dt) (linear), the smooth mode is exp(-D k^2 dt) to second
    order, and the grid-scale mode is damped, not amplified."""
    n, D = 64, 1.0
    dx = 1.0 / n
    x = np.arange(n) * dx

    def laplacian(y):
        return D * (np.roll(y, 1) - 2 * y + np.roll(y, -1)) / dx**2

    dt_fe = dx * dx / (2 * D)                     # forward Euler: lambda_max dt = -2
    s = sts.rkl2_stages(25.0)
    for mode in (1, n // 2):
        k = 2 * np.pi * mode
        y0 = np.cos(k * x)
        y = sts.rkl2_step(y0, laplacian, 25.0 * dt_fe, s)
        lam = -4 * D / dx**2 * np.sin(k * dx / 2) ** 2
        assert np.allclose(y, sts.stability_polynomial(np.array([lam * 25 * dt_fe]), s)[0] * y0,
                           atol=1e-12)
        assert np.max(np.abs(y)) < 1.0
    # the smooth mode: z = lambda dt = -0.12, local error ~ 0.055 |z|^3 for large s
    lam = -4 * D / dx**2 * np.sin(np.pi * dx) ** 2
    y = sts.rkl2_step(np.sin(2 * np.pi * x), laplacian, 25.0 * dt_fe, s)
    exact = np.exp(lam * 25 * dt_fe) * np.sin(2 * np.pi * x)
    assert np.max(np.abs(y - exact)) < 0.1 * abs(lam * 25 * dt_fe) ** 3


def _diffusion_rate(integrator, induction="flux", n=64):
    """Decay rate of the ad_diffusion field perturbation with every step forced to
    STEP_RATIO explicit diffusion limits (measured at the start of each step)."""
    cfg = slabsph.load_config(CONFIGS / "ad_diffusion.toml",
                              [f"particles.n_neutral={n}", f"particles.n_ion={n}",
                               f"timestep.ad_integrator={integrator}", f"ambipolar.induction={induction}"])
    sim = slabsph.Simulation(cfg)
    k = 2 * np.pi * cfg.problem.wavelengths / (cfg.boundary.zmax - cfg.boundary.zmin)

    def amplitude():
        return field_mode_amplitude(sim.ions, k)

    flux0 = sim.diagnostics()["flux"]
    ts, amps, ratios = [0.0], [amplitude()], []
    while sim.clock.t < cfg.run.t_end - 1e-12:
        dt_explicit = ad_diffusion_timestep(cfg.timestep.courant, sim.ions, cfg.ambipolar.gamma_ad)
        dt = min(STEP_RATIO * dt_explicit, cfg.run.t_end - sim.clock.t)
        if dt < cfg.run.t_end - sim.clock.t:
            ratios.append(dt / dt_explicit)
        sim.step(dt)
        ts.append(sim.clock.t)
        amps.append(amplitude())
    rate = -np.polyfit(ts, np.log(np.abs(amps)), 1)[0]
    eta = cfg.problem.B0**2 / (cfg.ambipolar.gamma_ad * cfg.ionisation.C * cfg.problem.rho0)
    dflux = abs(sim.diagnostics()["flux"] / flux0 - 1.0)
    return rate / (eta * k * k) - 1.0, min(ratios), len(ts) - 1, dflux, sim


@pytest.mark.parametrize("induction", ["flux", "eq14"])
def test_ad_diffusion_decay_rate_at_ten_explicit_limits(induction, record_property):
    err, ratio, steps, dflux, sim = _diffusion_rate("sts", induction)
    record_property("rate_error", err)
    print(f"sts, {induction}: {steps} steps of >= {ratio:.3f} explicit limits, "
          f"{sim.ad_stages_total} RKL2 stages; decay rate off by {err:+.3%}")
    assert ratio >= STEP_RATIO * (1 - 1e-9), f"steps only {ratio:.3f}x the explicit limit"
    assert abs(err) < DIFFUSION_TOL, f"sts at {STEP_RATIO:g}x the explicit limit: rate off by {err:+.3%}"
    if induction == "flux":
        assert dflux < FLUX_TOL, f"magnetic flux changed by {dflux:.2e}"


def test_explicit_drift_fails_at_ten_explicit_limits():
    """The control: the explicit drift with the same steps is unstable (so sts is doing the work)."""
    try:
        err = _diffusion_rate("explicit")[0]
    except SimulationError:
        return
    assert abs(err) > 10 * DIFFUSION_TOL, f"explicit drift at 10x its limit: rate off by only {err:+.3%}"


def _final_profiles(outdir):
    """Neutral density, temperature, velocity and the ion field (interpolated to the neutrals)
    at t = 17.2, per neutral id, with the neutrals' mass coordinate."""
    snap = slabsph.read_snapshot(outdir / "snapshot_0003.h5")
    assert snap.time == pytest.approx(17.2)
    n, i = snap.neutrals, snap.ions
    order = np.argsort(n["ids"])
    by_z = np.argsort(i["z"])
    B = np.interp(n["z"], i["z"][by_z], i["B"][by_z])
    m = n["m"][order]
    sigma = (np.cumsum(m) - 0.5 * m) / np.sum(m)
    return snap.step, sigma, {"rho": n["rho"][order], "T": n["temperature"][order],
                              "B": B[order], "v": n["v"][order]}


def test_seed_run_sts_matches_explicit(tmp_path_factory, record_property):
    """The default seed config (sts) against the same run with the explicit drift: max
    relative difference of rho, T and B over every neutral (the velocity relative to its
    maximum, since it crosses zero at the centre), at equal neutral id (= mass coordinate)."""
    out_sts, wall = cli_run(tmp_path_factory, "seed_paper")
    out_exp, _ = cli_run(tmp_path_factory, "seed_paper", ["timestep.ad_integrator=explicit"])
    steps_sts, sigma, a = _final_profiles(out_sts)
    steps_exp, _, b = _final_profiles(out_exp)
    inner = (sigma > 0.1) & (sigma < 0.9)
    diffs = {}
    for name in a:
        scale = np.max(np.abs(b[name])) if name == "v" else np.abs(b[name])
        d = np.abs(a[name] - b[name]) / scale
        diffs[name] = (float(np.max(d)), float(np.max(d[inner])))
        record_property(name, diffs[name])
    ev = slabsph.read_ev(out_sts / "timeseries.ev")
    stages = ev["adstages"][1:]
    print(f"sts {steps_sts} steps ({wall:.1f} s, {int(stages.sum())} RKL2 stages, "
          f"{stages.min():.0f}-{stages.max():.0f} per step) vs explicit {steps_exp}: "
          + ", ".join(f"{k} {v[0]:.1e} (inner 80% {v[1]:.1e})" for k, v in diffs.items()))
    assert ev["step"][-1] == steps_sts and np.all(stages >= 2 * sts.MIN_STAGES)
    for name, (d_all, _) in diffs.items():
        assert d_all < PROFILE_TOL, f"{name}: sts differs from the explicit drift by {d_all:.2%}"
    assert steps_sts * FEWER_STEPS <= steps_exp, f"sts {steps_sts} steps vs explicit {steps_exp}"
    assert steps_sts * 100 <= PAPER_STEPS, f"{steps_sts} steps: not 100x fewer than eq. 33's"
    assert wall < MAX_WALL_S, f"the default seed run took {wall:.0f} s"


def test_sts_needs_two_fluid():
    with pytest.raises(slabsph.ConfigError, match=r"\[timestep\] ad_integrator.*two_fluid"):
        slabsph.load_config(CONFIGS / "sod.toml", ["timestep.ad_integrator=sts"])
