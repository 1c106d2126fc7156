"""Issue 8: a sweep killed midway completes only its missing members when rerun, never
rewriting a finished one; a member with an invalid parameter value (or one whose run
fails) is recorded as failed with its error while the others complete; without Dask,
the message says how to install it and --executor processes runs with the standard library."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from slabsph import sweep as sweeps

from .common import (EXIT_MEMBER_FAILED, EXIT_USER_ERROR, SUBPROCESS_TIMEOUT_S, cli_command,
                     cli_env, file_stats, read_manifest, run_cli, write_sweep)

#: Members long enough (~0.6 s each, 200 + 200 particles) that a kill lands between the
#: first finished member and the last: 6 members on 2 workers are 3 rounds.
KILL_SET = {"particles.n_neutral": 200, "particles.n_ion": 200, "run.t_end": 3.5,
            "output.times": [0.0, 3.5]}
KILL_VARY = {"slab.alpha0": [0.5, 1.0, 2.0], "slab.T0": [30.0, 70.0]}
N_KILL = 6
POLL_S = 0.02
#: Seconds for the killed process group (sweep, nannies, workers) to disappear.
GROUP_EXIT_S = 20

#: Python that hides dask and distributed (import fails), then runs the slabsph CLI.
NO_DASK = ("import sys; sys.modules['dask'] = None; sys.modules['distributed'] = None; "
           "from slabsph.cli import main; main()")


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def _manifest_or_none(out):
    try:
        return read_manifest(out)
    except (OSError, ValueError):
        return None


@pytest.fixture(scope="module")
def killed_sweep(tmp_path_factory):
    """Start the sweep (local Dask cluster, 2 workers) in its own process group, SIGKILL the
    group once the manifest shows a finished member but not all; return what was done."""
    pytest.importorskip("distributed", reason="dask.distributed is not installed")
    work = tmp_path_factory.mktemp("kill")
    path = write_sweep(work / "kill.toml", KILL_VARY, fixed=KILL_SET)
    out = work / "sweep"
    proc = subprocess.Popen(cli_command("sweep", path, "--output", out, "--workers", 2), cwd=work,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=cli_env(), start_new_session=True)
    deadline = time.monotonic() + SUBPROCESS_TIMEOUT_S
    seen = None
    while time.monotonic() < deadline and proc.poll() is None:
        manifest = _manifest_or_none(out)
        partial = [p for p in out.glob("*/snapshot_0000.h5")
                   if sweeps.read_completion(p.parent) is None]
        if manifest and 1 <= manifest["counts"]["done"] < N_KILL and partial:
            seen = manifest
            os.killpg(proc.pid, signal.SIGKILL)
            break
        time.sleep(POLL_S)
    proc.wait(timeout=30)
    end = time.monotonic() + GROUP_EXIT_S
    while _group_alive(proc.pid) and time.monotonic() < end:
        time.sleep(0.1)
    assert seen is not None, f"the sweep was not caught midway: {proc.returncode} {proc.stderr.read()}"
    assert not _group_alive(proc.pid), "processes of the killed sweep are still running"
    finished = {p.name: file_stats(p) for p in sorted(out.iterdir())
                if p.is_dir() and sweeps.read_completion(p) is not None}
    dirs = sorted(p.name for p in out.iterdir() if p.is_dir())
    return {"file": path, "out": out, "manifest_at_kill": seen, "finished": finished,
            "dirs_at_kill": dirs, "partial": [d for d in dirs if d not in finished]}


def test_the_kill_left_a_partial_sweep(killed_sweep):
    m = killed_sweep["manifest_at_kill"]
    done = [e["name"] for e in m["members"] if e["status"] == "done"]
    assert 1 <= len(done) < N_KILL
    assert set(done) <= set(killed_sweep["finished"])       # finished members have their marker
    assert len(killed_sweep["finished"]) < N_KILL
    assert killed_sweep["partial"], "no member was caught mid-run"
    assert (killed_sweep["out"] / sweeps.LOCK_NAME).exists()  # a stale lock of a dead process
    print(f"killed with {len(done)} done in the manifest, {len(killed_sweep['finished'])} finished "
          f"on disk, {len(killed_sweep['partial'])} part-written member directories")


def test_rerun_completes_only_the_missing_members(killed_sweep):
    out, finished = killed_sweep["out"], killed_sweep["finished"]
    proc = run_cli("sweep", killed_sweep["file"], "--output", out, "--workers", 2, cwd=out.parent)
    assert proc.returncode == 0, proc.stderr
    n_missing = N_KILL - len(finished)
    assert f"{len(finished)} already done, 0 with an invalid config, {n_missing} to run" in proc.stderr
    ran = [ln.split()[1] for ln in proc.stderr.splitlines() if ln.strip().startswith("[")]
    assert len(ran) == n_missing and not set(ran) & set(finished), (ran, sorted(finished))
    manifest = read_manifest(out)
    assert manifest["counts"] == {"pending": 0, "running": 0, "done": N_KILL, "failed": 0}
    for name, stats in finished.items():                  # never rewritten: same inodes, mtimes
        assert file_stats(out / name) == stats, f"{name} was rewritten by the rerun"
    for name in killed_sweep["partial"]:                   # cleaned and run again to the end
        assert name in ran and sweeps.read_completion(out / name) is not None
        assert sorted(p.name for p in (out / name).glob("snapshot_*.h5")) == \
            ["snapshot_0000.h5", "snapshot_0001.h5"]
    rows = sweeps.read_summary(out / sweeps.SUMMARY_NAME)["rows"]
    assert len(rows) == N_KILL and all(r["status"] == "done" for r in rows)
    assert all(isinstance(r["T_center_final_K"], float) for r in rows)


# --------------------------------------------------------------------------------------
# failing members, and the standard-library executor without Dask
# --------------------------------------------------------------------------------------

#: zip: a good member, an invalid value (alpha0 < 0), a run that fails ([run] max_steps = 1).
FAIL_VARY = {"slab.alpha0": [1.0, -1.0, 1.0], "run.max_steps": [100000, 100000, 1]}


@pytest.fixture(scope="module")
def failing_sweep(tmp_path_factory):
    work = tmp_path_factory.mktemp("fail")
    path = write_sweep(work / "fail.toml", FAIL_VARY, mode="zip")
    out = work / "sweep"
    args = ["sweep", path, "--output", out, "--executor", "processes", "--workers", 2]
    first = subprocess.run([sys.executable, "-c", NO_DASK, *map(str, args)],
                           cwd=work, capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT_S,
                           env=cli_env())
    manifest = read_manifest(out)
    stats = file_stats(out / "alpha0=1_max_steps=100000")
    second = run_cli(*args, cwd=work)
    return {"first": first, "second": second, "manifest": manifest, "out": out, "stats": stats,
            "file": path, "work": work}


def test_failing_members_are_recorded_and_the_others_complete(failing_sweep):
    proc, manifest = failing_sweep["first"], failing_sweep["manifest"]
    assert proc.returncode == EXIT_MEMBER_FAILED, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "2 local processes (standard library)" in proc.stderr
    entries = {e["name"]: e for e in manifest["members"]}
    assert list(entries) == ["alpha0=1_max_steps=100000", "alpha0=-1_max_steps=100000",
                             "alpha0=1_max_steps=1"]
    good, invalid, broken = entries.values()
    assert good["status"] == "done" and good["error"] is None and good["wall_s"] > 0
    assert invalid["status"] == "failed" and invalid["error"]["type"] == "ConfigError"
    assert "[slab] alpha0: -1.0 is out of range" in invalid["error"]["message"]
    assert broken["status"] == "failed" and broken["error"]["type"] == "SimulationError"
    assert "max_steps = 1 reached" in broken["error"]["message"]
    assert manifest["counts"] == {"pending": 0, "running": 0, "done": 1, "failed": 2}
    assert "alpha0=-1_max_steps=100000  failed  ConfigError:" in proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith("sweep: 1 done, 2 failed, 0 pending")
    rows = {r["member"]: r for r in sweeps.read_summary(failing_sweep["out"] / "summary.csv")["rows"]}
    assert rows["alpha0=1_max_steps=100000"]["status"] == "done"
    assert rows["alpha0=1_max_steps=1"]["status"] == "failed"
    assert rows["alpha0=1_max_steps=1"]["T_center_final_K"] is None
    assert isinstance(rows["alpha0=1_max_steps=100000"]["T_center_final_K"], float)


def test_rerun_retries_failed_members_and_keeps_the_finished_one(failing_sweep):
    proc, out = failing_sweep["second"], failing_sweep["out"]
    assert proc.returncode == EXIT_MEMBER_FAILED, proc.stderr
    assert "1 already done, 1 with an invalid config, 1 to run" in proc.stderr
    entries = {e["name"]: e for e in read_manifest(out)["members"]}
    assert entries["alpha0=-1_max_steps=100000"]["attempts"] == 2
    assert entries["alpha0=1_max_steps=1"]["attempts"] == 2
    assert entries["alpha0=1_max_steps=1"]["error"]["type"] == "SimulationError"
    assert file_stats(out / "alpha0=1_max_steps=100000") == failing_sweep["stats"]


def test_without_dask_the_default_executor_says_how_to_install_it(failing_sweep, tmp_path):
    proc = subprocess.run([sys.executable, "-c", NO_DASK, "sweep", str(failing_sweep["file"]),
                           "--output", str(tmp_path / "o")], cwd=tmp_path, capture_output=True,
                          text=True, timeout=SUBPROCESS_TIMEOUT_S, env=cli_env())
    assert proc.returncode == EXIT_USER_ERROR, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("slabsph: error: "), proc.stderr
    assert "pip install 'slabsph[sweep]'" in lines[0] and "--executor processes" in lines[0]
    assert not (tmp_path / "o").exists()


def test_a_second_sweep_in_the_same_directory_is_refused(failing_sweep):
    out = failing_sweep["out"]
    (out / sweeps.LOCK_NAME).write_text(json.dumps({"host": sweeps.socket.gethostname(),
                                                    "pid": os.getpid()}))
    try:
        proc = run_cli("sweep", failing_sweep["file"], "--output", out, "--executor", "processes",
                       cwd=failing_sweep["work"])
    finally:
        (out / sweeps.LOCK_NAME).unlink()
    assert proc.returncode == EXIT_USER_ERROR, proc.stderr
    assert "another slabsph sweep" in proc.stderr and str(os.getpid()) in proc.stderr
