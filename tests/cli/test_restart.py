"""Restarts, checkpoints on SIGTERM and the stop file, numerical guards, info and dry runs (issue 7)."""

import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from tests.helpers.runs import CONFIGS, REPO

SOD = str(CONFIGS / "sod.toml")
#: A Sod run long enough to be interrupted: some 2 s of steps after the start-up (with
#: 1800 neutrals the steps took 0.37 s once the run loop got faster, and a stop 0.3 s after
#: the first snapshot could come after the end).
LONG = ["--set", "particles.n_neutral=5400"]


def _cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "slabsph.cli", *args], cwd=REPO,
                          capture_output=True, text=True, **kw)


def _identical(a, b):
    """Every particle dataset and the step of two snapshot files agree bitwise."""
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        assert fa["Header"].attrs["Step"][0] == fb["Header"].attrs["Step"][0]
        for grp in ("PartType0",):
            for name in fa[grp]:
                assert np.array_equal(fa[grp][name][...], fb[grp][name][...]), f"{grp}/{name} differs"


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("full")
    assert _cli("run", SOD, "-o", str(out), "-q", *LONG).returncode == 0
    return out


def test_restart_from_a_middle_output_is_bitwise(uninterrupted, tmp_path):
    part = tmp_path / "part"
    assert _cli("run", SOD, "-o", str(part), "-q", *LONG, "--set", "run.t_end=0.1",
                "--set", "output.times=[0.0,0.1]").returncode == 0
    proc = _cli("run", SOD, "-o", str(part), "-q", *LONG, "--restart", str(part / "snapshot_0001.h5"))
    assert proc.returncode == 0, proc.stderr
    _identical(uninterrupted / "snapshot_0002.h5", part / "snapshot_0002.h5")
    assert (uninterrupted / "timeseries.ev").read_text() == (part / "timeseries.ev").read_text()


@pytest.mark.parametrize("how", ["sigterm", "stop_file"])
def test_interrupt_checkpoints_and_resume_completes_identically(uninterrupted, tmp_path, how):
    out = tmp_path / how
    proc = subprocess.Popen([sys.executable, "-m", "slabsph.cli", "run", SOD, "-o", str(out), *LONG],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while not (out / "snapshot_0000.h5").exists() and time.time() < deadline:
        time.sleep(0.05)
    time.sleep(0.3)
    if how == "sigterm":
        proc.send_signal(signal.SIGTERM)
    else:
        (out / "stop").write_text("")
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert "Traceback" not in err and "--resume" in err, err
    assert (out / "checkpoint.h5").exists()
    resumed = _cli("run", SOD, "-q", *LONG, "--resume", str(out))
    assert resumed.returncode == 0, resumed.stderr
    _identical(uninterrupted / "snapshot_0002.h5", out / "snapshot_0002.h5")


def test_unstable_setting_stops_with_the_guard_message(tmp_path):
    proc = _cli("run", SOD, "-o", str(tmp_path), "-q", "--set", "timestep.courant=50")
    assert proc.returncode == 1
    assert "Traceback" not in proc.stderr and "run stopped" in proc.stderr, proc.stderr
    assert "neutral id" in proc.stderr and "step" in proc.stderr, proc.stderr
    # no snapshot with NaNs: the final output was never reached
    assert not (tmp_path / "snapshot_0002.h5").exists()
    for snap in tmp_path.glob("snapshot_*.h5"):
        with h5py.File(snap, "r") as fh:
            assert np.all(np.isfinite(fh["PartType0/Densities"][...]))


def test_info_and_dry_run(uninterrupted, tmp_path):
    proc = _cli("info", str(uninterrupted / "snapshot_0002.h5"))
    assert proc.returncode == 0
    for word in ("slabsph", "git", "step", "5400 neutrals", "sod", "run.t_end"):
        assert word in proc.stdout, f"'{word}' missing from info:\n{proc.stdout}"
    dry = _cli("run", SOD, "-o", str(tmp_path / "never"), "--dry-run")
    assert dry.returncode == 0 and "first time step" in dry.stdout, dry.stdout + dry.stderr
    assert not (tmp_path / "never").exists(), "a dry run must write nothing"


@pytest.mark.parametrize("command", ["info", "restart"])
def test_bad_files_are_one_line_errors(tmp_path, command):
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"not an hdf5 file at all")
    args = ["info", str(bad)] if command == "info" else ["run", SOD, "-o", str(tmp_path), "--restart", str(bad)]
    proc = _cli(*args)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr and str(bad) in lines[0], proc.stderr


#: The kill test's run: 31 outputs, every 0.02 [t] to t = 0.6 (the waves reflect off the
#: walls), some 5 s of steps after the start-up: long enough that 20 runs killed at most
#: 0.3 s past their start-up do not finish it (they wrote 5-18 of the 31 in six trials).
KILLED_OUTPUTS = 31
KILLED = ["--set", "particles.n_neutral=5400", "--set", "run.t_end=0.6", "--set",
          "output.times=[" + ",".join(f"{0.02 * k:.2f}" for k in range(KILLED_OUTPUTS)) + "]"]


def test_sigkill_at_random_moments_leaves_complete_files_and_resume_finishes(tmp_path):
    """20 SIGKILLs at random moments; every snapshot is complete or absent; --resume finishes
    with outputs identical to the uninterrupted run."""
    import slabsph

    reference = tmp_path / "reference"
    assert _cli("run", SOD, "-o", str(reference), "-q", *KILLED).returncode == 0
    # the moments are drawn around the start-up (imports, cached kernels, set-up, snapshot
    # 0: 1.0-1.4 s on the CI machine), measured here (the fastest of three), so that the
    # kills fall before, during and just after the first snapshot a run writes, on a slower
    # or faster machine alike; a run lives at most 0.3 s past it (under two snapshot
    # intervals), so that 20 runs do not finish the job (each resumes from the last complete
    # snapshot)
    startups = []
    for k in range(3):
        t0 = time.perf_counter()
        assert _cli("run", SOD, "-o", str(tmp_path / f"startup{k}"), "-q", *KILLED,
                    "--set", "run.t_end=0.0", "--set", "output.times=[0.0]").returncode == 0
        startups.append(time.perf_counter() - t0)
    startup = min(startups)
    out = tmp_path / "killed"
    rng = np.random.default_rng(2026)
    kills = 0
    for _ in range(20):
        resumable = any(out.glob("snapshot_*.h5"))
        args = ["--resume", str(out)] if resumable else ["-o", str(out)]
        proc = subprocess.Popen([sys.executable, "-m", "slabsph.cli", "run", SOD, "-q", *KILLED, *args],
                                cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        time.sleep(float(rng.uniform(0.5 * startup, startup + 0.3)))
        if proc.poll() is None:
            proc.kill()
            kills += 1
        proc.wait()
        for snap in out.glob("*.h5"):
            if snap.name != "ti_map.h5":
                slabsph.read_snapshot(snap)        # raises if incomplete or damaged
    assert kills >= 15, f"only {kills} of 20 runs were still going when killed"
    final = _cli("run", SOD, "-q", *KILLED, "--resume", str(out))
    assert final.returncode == 0, final.stderr
    for k in range(KILLED_OUTPUTS):
        _identical(reference / f"snapshot_{k:04d}.h5", out / f"snapshot_{k:04d}.h5")
    assert (reference / "timeseries.ev").read_text() == (out / "timeseries.ev").read_text()


def test_write_failure_mid_run_stops_cleanly_and_keeps_earlier_outputs(tmp_path):
    """The output directory disappears mid-run (replaced by a file; tests run as root, so a
    read-only directory would not stop writes): clear message, earlier outputs intact."""
    import slabsph

    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "slabsph.cli", "run", SOD, "-q", "-o", str(out),
                             *KILLED], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while not (out / "snapshot_0001.h5").exists() and time.time() < deadline:
        time.sleep(0.02)
    moved = tmp_path / "moved"
    out.rename(moved)
    out.write_text("now a file")
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, err
    assert "cannot write output" in err and "Traceback" not in err, err
    for snap in moved.glob("snapshot_*.h5"):
        slabsph.read_snapshot(snap)
    assert (moved / "snapshot_0000.h5").exists()


def test_guard_writes_the_last_good_state(tmp_path):
    import slabsph

    proc = _cli("run", SOD, "-o", str(tmp_path), "-q", "--set", "timestep.courant=50")
    assert proc.returncode == 1 and "last good state" in proc.stderr, proc.stderr
    snap = slabsph.read_snapshot(tmp_path / "diagnostic_last_good.h5")
    assert np.all(np.isfinite(snap.neutrals["rho"])) and np.all(snap.neutrals["rho"] > 0)


def test_two_fluid_seed_restart_is_bitwise(tmp_path):
    """The seed config at low resolution: restart from the middle output, identical at the end
    (both species, the energy budget and the thermal-instability map)."""
    low = ["--set", "particles.n_neutral=100", "--set", "particles.n_ion=100",
           "--set", "run.t_end=1.0", "--set", "output.times=[0.0,0.5,1.0]"]
    seed = str(CONFIGS / "seed_paper.toml")
    full, part = tmp_path / "full", tmp_path / "part"
    assert _cli("run", seed, "-o", str(full), "-q", *low).returncode == 0
    assert _cli("run", seed, "-o", str(part), "-q", *low[:-2], "--set", "output.times=[0.0,0.5]",
                "--set", "run.t_end=0.5").returncode == 0
    proc = _cli("run", seed, "-o", str(part), "-q", *low, "--restart", str(part / "snapshot_0001.h5"))
    assert proc.returncode == 0, proc.stderr
    with h5py.File(full / "snapshot_0002.h5", "r") as fa, h5py.File(part / "snapshot_0002.h5", "r") as fb:
        for grp in ("PartType0", "PartType1"):
            for name in fa[grp]:
                assert np.array_equal(fa[grp][name][...], fb[grp][name][...]), f"{grp}/{name} differs"
        for key in ("EnergyRadiated", "EnergyCosmicRays", "EnergyAmbipolar", "Step"):
            assert fa["Header"].attrs[key][0] == fb["Header"].attrs[key][0], key
    assert (full / "timeseries.ev").read_text() == (part / "timeseries.ev").read_text()
    with h5py.File(full / "ti_map.h5", "r") as fa, h5py.File(part / "ti_map.h5", "r") as fb:
        assert np.array_equal(fa["Times"][...], fb["Times"][...])
        for c in fa["UnstableFraction"]:
            assert np.array_equal(fa["UnstableFraction"][c][...], fb["UnstableFraction"][c][...],
                                  equal_nan=True), c


def test_every_snapshot_finds_its_time_series_row_on_disk(tmp_path, monkeypatch):
    """A kill right after a snapshot is written must not lose the .ev row of that state: a
    resume from the snapshot keeps the rows up to its step and writes only the later ones.
    Checked at each snapshot write, the t = 0 one included."""
    import slabsph
    from slabsph import output

    sim = slabsph.Simulation(slabsph.load_config(SOD, ["particles.n_neutral=200",
                                                       "output.times=[0.0, 0.01, 0.02]",
                                                       "run.t_end=0.02"]))
    write = sim._write_snapshot
    seen = []

    def checked(outdir, index):
        rows = output.read_ev(outdir / "timeseries.ev")
        seen.append((sim.clock.step, list(rows["step"])))
        assert rows["step"].size and rows["step"][-1] == sim.clock.step, (
            f"snapshot {index} at step {sim.clock.step}, but the .ev file on disk ends at "
            f"step {rows['step'][-1] if rows['step'].size else 'none'}")
        return write(outdir, index)

    monkeypatch.setattr(sim, "_write_snapshot", checked)
    sim.run(tmp_path)
    assert len(seen) == 3, seen
