"""The Python API path of the README / a notebook: load_config(dict) -> Simulation ->
step() / run(), and the output-time bookkeeping of run()."""

from __future__ import annotations

from pathlib import Path

import h5py
import pytest

import slabsph

#: SPEC: run() lands on each output time; the driver's "reached" tolerance is 1e-12.
OUTPUT_TIME_TOL = 1e-12
T_END = 0.02


def notebook_config(outdir, times=(0.0, 0.01, T_END)):
    """The smallest dict a user would type: required keys plus the Sod boundaries."""
    return slabsph.load_config({
        "run": {"problem": "sod", "t_end": T_END},
        "output": {"dir": str(outdir), "times": list(times)},
        "particles": {"n_neutral": 90},
        "boundary": {"kind": "reflect"},
    })


def test_load_config_from_dict_fills_defaults(tmp_path):
    cfg = notebook_config(tmp_path)
    assert cfg.run.t_end == T_END
    assert cfg.particles.n_neutral == 90
    assert cfg.run.integrator == "leapfrog"  # a default
    assert cfg.source == "<dict>"


def test_step_advances_the_clock(tmp_path):
    sim = slabsph.Simulation(notebook_config(tmp_path / "out"))
    assert (sim.clock.t, sim.clock.step) == (0.0, 0)
    assert sim.clock.dt > 0
    for k in range(1, 4):
        t0, planned = sim.clock.t, sim.clock.dt
        dt = sim.step()
        assert dt == planned > 0
        assert sim.clock.t == t0 + dt
        assert sim.clock.step == k
        assert sim.t == sim.clock.t
    dt = sim.step(1e-4)  # an explicit dt is taken as given
    assert dt == 1e-4 and sim.clock.step == 4
    with pytest.raises(RuntimeError):
        sim.step(0.0)


def test_run_without_writing_reaches_t_end_exactly(tmp_path):
    outdir = tmp_path / "never_created"
    cfg = notebook_config(outdir)
    sim = slabsph.Simulation(cfg)
    for _ in range(3):
        sim.step()
    summary = sim.run(write=False)
    assert sim.clock.t == cfg.run.t_end
    assert summary["t"] == cfg.run.t_end
    assert isinstance(summary["steps"], int) and summary["steps"] > 0
    assert sim.clock.step == summary["steps"] + 3
    assert summary["snapshots"] == []
    assert not outdir.exists()
    # a second run() at t_end has nothing left to do
    again = sim.run(write=False)
    assert again["steps"] == 0 and sim.clock.t == cfg.run.t_end


@pytest.mark.parametrize("times", [(0.0, 0.01, T_END), (0.0, 0.0037, 0.011, 0.0155, 0.0199), (0.005,)],
                         ids=["regular", "irregular", "single_before_end"])
def test_run_writes_each_snapshot_at_its_output_time(tmp_path, times):
    cfg = notebook_config(tmp_path, times)
    sim = slabsph.Simulation(cfg)
    summary = sim.run()
    assert sim.clock.t == cfg.run.t_end
    paths = [Path(p) for p in summary["snapshots"]]
    assert [p.name for p in paths] == [f"snapshot_{k:04d}.h5" for k in range(len(times))]
    for k, (path, tout) in enumerate(zip(paths, times)):
        with h5py.File(path, "r") as fh:
            t = float(fh["Header"].attrs["Time"][0])
            assert int(fh["Header"].attrs["OutputIndex"]) == k
        assert abs(t - tout) <= OUTPUT_TIME_TOL * max(1.0, abs(tout)), (k, t, tout)
        assert slabsph.read_snapshot(path).time == t
    ev = slabsph.read_ev(tmp_path / "timeseries.ev")
    assert ev["time"][-1] == cfg.run.t_end
