"""The seed paper's run end to end (issue 5): CLI run and plots, energy budget, and the
choice of time-step criteria and of resolution leaving the profiles unchanged."""

import subprocess
import sys

import numpy as np
import pytest

import slabsph
from tests.helpers.runs import CONFIGS, REPO, cli_run

#: Issue 5: the energy budget (etot + radiated - cosmic-ray heating) closes to 1e-3.
BUDGET_TOL = 1e-3
#: Issue 5: density and temperature at t = 17.2 within 2% over the inner 80% of the mass.
PROFILE_TOL = 0.02
#: The run is cheap at low resolution; the time-step comparison uses this many per species.
LOW_RES = 200


@pytest.fixture(scope="module")
def seed_run(tmp_path_factory):
    # shared with tests/verification/test_sts.py (one CLI run of the config per session)
    return cli_run(tmp_path_factory, "seed_paper")[0]


def test_run_completes_with_all_outputs(seed_run):
    for k, t in enumerate((0.0, 3.5, 10.5, 17.2)):
        snap = slabsph.read_snapshot(seed_run / f"snapshot_{k:04d}.h5")
        assert abs(snap.time - t) < 1e-12, f"snapshot {k} at t = {snap.time}"
        assert snap.ions is not None and "ti_profile" in snap.neutrals
    assert (seed_run / "ti_map.h5").exists() and (seed_run / "timeseries.ev").exists()


def test_energy_budget_closes(seed_run):
    ev = slabsph.read_ev(seed_run / "timeseries.ev")
    budget = ev["ebudget"]
    drift = np.max(np.abs(budget - budget[0])) / abs(budget[0])
    assert ev["time"][-1] == pytest.approx(17.2)
    assert ev["erad"][-1] > 0 and ev["ecr"][-1] > 0 and ev["ead"][-1] > 0
    assert drift < BUDGET_TOL, f"energy budget drifts by {drift:.2e} of its initial value"


def test_plots_through_the_cli(seed_run):
    snaps = [str(seed_run / f"snapshot_{k:04d}.h5") for k in range(4)]
    fig = seed_run / "fig2.png"
    for args in (snaps + ["--out", str(fig)], [str(seed_run / "ti_map.h5"), "--out", str(seed_run / "map.png")]):
        proc = subprocess.run([sys.executable, "-m", "slabsph.cli", "plot", *args], cwd=REPO,
                              capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
    for png in (fig, seed_run / "fig2_profiles.png", seed_run / "map.png"):
        data = png.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, f"{png.name}: not a figure"


def _final_profiles(overrides):
    cfg = slabsph.load_config(CONFIGS / "seed_paper.toml", list(overrides))
    sim = slabsph.Simulation(cfg)
    sim.run(write=False)
    ps = sim.neutrals
    sigma = (np.cumsum(ps.m) - 0.5 * ps.m) / np.sum(ps.m)       # mass coordinate
    return sigma, ps.rho, sim.eos.temperature(ps.u), sim.clock.step


def _compare(a, b):
    """Max relative difference of rho and T over the inner 80% of the mass (and elsewhere)."""
    (sa, ra, ta, _), (sb, rb, tb, _) = a, b
    grid_inner = np.linspace(0.1, 0.9, 801)
    grid_outer = np.concatenate([np.linspace(0.005, 0.1, 50), np.linspace(0.9, 0.995, 50)])
    out = {}
    for name, grid in (("inner", grid_inner), ("outer", grid_outer)):
        d_rho = np.max(np.abs(np.interp(grid, sa, ra) / np.interp(grid, sb, rb) - 1))
        d_T = np.max(np.abs(np.interp(grid, sa, ta) / np.interp(grid, sb, tb) - 1))
        out[name] = max(d_rho, d_T)
    return out


def test_paper_and_physical_time_step_criteria_agree(record_property):
    base = [f"particles.n_neutral={LOW_RES}", f"particles.n_ion={LOW_RES}"]
    physical = _final_profiles(base)
    # eq. 33 with the paper's scheme, the drift inside the step (the config super-time-steps it,
    # which is pointless below the explicit diffusion limit)
    paper = _final_profiles(base + ["timestep.criteria=paper", "timestep.ad_integrator=explicit"])
    diff = _compare(physical, paper)
    record_property("inner", diff["inner"])
    record_property("outer", diff["outer"])
    print(f"physical ({physical[3]} steps) vs paper eq. 33 ({paper[3]} steps): inner 80% of the "
          f"mass {diff['inner']:.2e}, outer 20% {diff['outer']:.2e}")
    assert paper[3] > 20 * physical[3], "the ion-Alfven criterion should need far more steps"
    assert diff["inner"] < PROFILE_TOL, f"criteria change the inner profiles by {diff['inner']:.2%}"


@pytest.mark.slow
def test_default_and_hires_agree():
    """Resolution study (minutes): the default config against seed_paper_hires.toml."""
    default = _final_profiles([])
    cfg = slabsph.load_config(CONFIGS / "seed_paper_hires.toml")
    sim = slabsph.Simulation(cfg)
    sim.run(write=False)
    ps = sim.neutrals
    hires = ((np.cumsum(ps.m) - 0.5 * ps.m) / np.sum(ps.m), ps.rho, sim.eos.temperature(ps.u),
             sim.clock.step)
    diff = _compare(default, hires)
    print(f"default vs hires: inner {diff['inner']:.2e}, outer {diff['outer']:.2e}")
    assert diff["inner"] < PROFILE_TOL, f"resolution changes the inner profiles by {diff['inner']:.2%}"
