"""Issue 8, end to end on dask.distributed: an 8-member sweep on a local cluster of 2 workers
gives 8 member directories, a complete manifest and a summary whose rows equal those of
running each member alone with `slabsph run` (bitwise identical snapshots); the same sweep
on a separately started `dask scheduler` + `dask worker` on loopback gives the same."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest

import slabsph
from slabsph import sweep as sweeps

from .common import (SUBPROCESS_TIMEOUT_S, assert_runs_bitwise_equal, cli_command, cli_env,
                     read_manifest, run_cli, same_number, write_sweep)

pytest.importorskip("distributed", reason="dask.distributed is not installed (pip install 'slabsph[sweep]')")

#: 4 field strengths x 2 temperatures: the issue's 8 members.
VARY = {"slab.alpha0": [0.5, 1.0, 1.5, 2.0], "slab.T0": [30.0, 70.0]}
N_MEMBERS = 8
LOCAL_WORKERS = 2
#: Seconds to wait for the external scheduler to write its file and for its worker to join.
CLUSTER_START_S = 60


@pytest.fixture(scope="module")
def sweep_file(tmp_path_factory):
    return write_sweep(tmp_path_factory.mktemp("sweepfile") / "alpha0_T0.toml", VARY)


@pytest.fixture(scope="module")
def local_sweep(sweep_file, tmp_path_factory):
    """The sweep through the CLI on a local Dask cluster of 2 workers."""
    out = tmp_path_factory.mktemp("local") / "sweep"
    t0 = time.perf_counter()
    proc = run_cli("sweep", sweep_file, "--output", out, "--workers", LOCAL_WORKERS, cwd=out.parent)
    return proc, out, time.perf_counter() - t0


@pytest.fixture(scope="module")
def standalone_runs(local_sweep, tmp_path_factory):
    """Every member again with `slabsph run <member>/config_resolved.toml`, two at a time."""
    _, out, _ = local_sweep
    base = tmp_path_factory.mktemp("standalone")
    members = sorted(p for p in out.iterdir() if p.is_dir())
    runs, procs = {}, []
    for mdir in members:
        runs[mdir.name] = base / mdir.name
        procs.append(subprocess.Popen(cli_command("run", mdir / "config_resolved.toml", "--output",
                                                  base / mdir.name, "--quiet"), cwd=base,
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                      env=cli_env()))
        if len(procs) >= LOCAL_WORKERS:
            _finish(procs.pop(0))
    for p in procs:
        _finish(p)
    return runs


def _finish(proc):
    _, err = proc.communicate(timeout=SUBPROCESS_TIMEOUT_S)
    assert proc.returncode == 0, err


def test_local_sweep_completes(local_sweep):
    proc, out, wall = local_sweep
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert "8 members (grid of slab.alpha0 x slab.T0)" in lines[0] and "8 to run" in lines[0]
    # (a warning of the host, e.g. a busy port, may come between the header lines)
    assert any("dask local cluster, 2 workers" in ln for ln in lines[1:4]), lines[:4]
    done_lines = [ln for ln in lines if ln.strip().startswith("[") and "/8]" in ln]
    assert len(done_lines) == N_MEMBERS and all("  done  " in ln for ln in done_lines), lines
    assert lines[-1].startswith("sweep: 8 done, 0 failed, 0 pending"), lines[-1]
    print(f"local 8-member sweep: {wall:.1f} s")


def test_eight_member_directories_each_like_slabsph_run(local_sweep):
    _, out, _ = local_sweep
    dirs = sorted(p.name for p in out.iterdir() if p.is_dir())
    manifest = read_manifest(out)
    assert dirs == sorted(m["dir"] for m in manifest["members"]) and len(dirs) == N_MEMBERS
    for name in dirs:
        mdir = out / name
        for f in ("config_resolved.toml", "snapshot_0000.h5", "snapshot_0001.h5", "snapshot_0002.h5",
                  "timeseries.ev", "ti_map.h5", sweeps.COMPLETION_NAME):
            assert (mdir / f).is_file(), f"{name}: missing {f}"
        cfg = slabsph.load_config(mdir / "config_resolved.toml")
        assert cfg.output.dir == str(mdir)
        assert not list(mdir.glob("*.tmp"))
    assert not (out / sweeps.LOCK_NAME).exists()


def test_manifest_is_complete(local_sweep, sweep_file):
    _, out, _ = local_sweep
    manifest = read_manifest(out)
    sw = sweeps.load_sweep(sweep_file, out)
    assert manifest["counts"] == {"pending": 0, "running": 0, "done": 8, "failed": 0}
    assert manifest["parameters"] == ["slab.alpha0", "slab.T0"] and manifest["mode"] == "grid"
    assert [m["name"] for m in manifest["members"]] == [m.name for m in sw.members]
    for entry, member in zip(manifest["members"], sw.members):
        assert entry["parameters"] == member.params
        assert entry["status"] == "done" and entry["error"] is None and entry["attempts"] == 1
        assert entry["wall_s"] > 0 and entry["started"] and entry["finished"]


def test_summary_rows_equal_standalone_runs(local_sweep, standalone_runs, sweep_file):
    _, out, _ = local_sweep
    table = sweeps.read_summary(out / sweeps.SUMMARY_NAME)
    sw = sweeps.load_sweep(sweep_file, out)
    assert table["parameters"] == list(sw.keys)
    assert [r["member"] for r in table["rows"]] == [m.name for m in sw.members]
    result_cols = table["columns"][table["columns"].index("wall_s") + 1:]
    assert result_cols[-1] == "T_center_final_K" and len(result_cols) == 2 * 3 + 1
    for row, member in zip(table["rows"], sw.members):
        assert row["status"] == "done" and row["wall_s"] > 0
        assert {k: row[k] for k in sw.keys} == member.params
        alone = sweeps.run_results(standalone_runs[member.name])
        assert list(alone) == result_cols
        for col in result_cols:
            assert same_number(row[col], alone[col]), f"{member.name} {col}: {row[col]!r} vs {alone[col]!r}"


def test_member_snapshots_bitwise_equal_standalone_runs(local_sweep, standalone_runs):
    _, out, _ = local_sweep
    for name, alone in standalone_runs.items():
        assert_runs_bitwise_equal(out / name, alone)
        member_cfg = slabsph.load_config(out / name / "config_resolved.toml").to_dict()
        alone_cfg = slabsph.load_config(alone / "config_resolved.toml").to_dict()
        member_cfg["output"].pop("dir"), alone_cfg["output"].pop("dir")
        assert member_cfg == alone_cfg


def test_rerun_of_a_finished_sweep_runs_nothing(local_sweep, sweep_file):
    _, out, _ = local_sweep
    before = {p.name: p.stat().st_mtime_ns for p in out.glob("*/snapshot_0002.h5")}
    proc = run_cli("sweep", sweep_file, "--output", out, cwd=out.parent)
    assert proc.returncode == 0, proc.stderr
    assert "8 already done, 0 with an invalid config, 0 to run" in proc.stderr
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("*/snapshot_0002.h5")} == before


# --------------------------------------------------------------------------------------
# a separately started scheduler and worker on loopback
# --------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def external_cluster(tmp_path_factory):
    """`dask scheduler` + `dask worker --nthreads 1` on 127.0.0.1; yields the address."""
    work = tmp_path_factory.mktemp("cluster")
    sched_file = work / "scheduler.json"
    procs = []
    env = cli_env()
    try:
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
             "--port", "0", "--no-dashboard", "--scheduler-file", str(sched_file)],
            cwd=work, stdout=subprocess.DEVNULL, stderr=open(work / "scheduler.log", "w"), env=env,
            start_new_session=True))
        deadline = time.monotonic() + CLUSTER_START_S
        while not sched_file.exists() and time.monotonic() < deadline:
            assert procs[0].poll() is None, (work / "scheduler.log").read_text()
            time.sleep(0.1)
        assert sched_file.exists(), "the scheduler did not write its file"
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", "--nthreads", "1", "--nworkers", "1",
             "--no-dashboard", "--scheduler-file", str(sched_file)],
            cwd=work, stdout=subprocess.DEVNULL, stderr=open(work / "worker.log", "w"), env=env,
            start_new_session=True))
        import distributed

        with distributed.Client(address, timeout=CLUSTER_START_S, set_as_default=False) as client:
            client.wait_for_workers(1, timeout=CLUSTER_START_S)
            pids = client.run(os.getpid)                     # {worker address: pid}
        host = sweeps.socket.gethostname()
        yield {"address": address, "scheduler_file": sched_file, "dir": work,
               "workers": {f"{host}:{pid}" for pid in pids.values()}}
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, 9)
                p.wait()


def test_external_scheduler_gives_the_same_results(external_cluster, local_sweep, sweep_file,
                                                   tmp_path):
    _, local_out, _ = local_sweep
    out = tmp_path / "sweep"
    t0 = time.perf_counter()
    proc = run_cli("sweep", sweep_file, "--output", out, "--scheduler", external_cluster["address"],
                   cwd=tmp_path)
    wall = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stderr
    assert f"dask scheduler {external_cluster['address']}, 1 worker" in proc.stderr, proc.stderr
    manifest = read_manifest(out)
    assert manifest["counts"]["done"] == N_MEMBERS
    assert {m["worker"] for m in manifest["members"]} == external_cluster["workers"]
    ext = sweeps.read_summary(out / sweeps.SUMMARY_NAME)
    loc = sweeps.read_summary(local_out / sweeps.SUMMARY_NAME)
    assert ext["columns"] == loc["columns"]
    for a, b in zip(ext["rows"], loc["rows"]):
        for col in ext["columns"]:
            if col != "wall_s":
                assert same_number(a[col], b[col]), f"{a['member']} {col}: {a[col]!r} vs {b[col]!r}"
    for mdir in sorted(p for p in out.iterdir() if p.is_dir()):
        assert_runs_bitwise_equal(mdir, local_out / mdir.name)
    print(f"external-scheduler 8-member sweep: {wall:.1f} s")


def test_scheduler_address_from_environment(external_cluster, tmp_path):
    path = write_sweep(tmp_path / "env.toml", {"slab.alpha0": [1.0, 2.0]})
    out = tmp_path / "sweep"
    proc = run_cli("sweep", path, "--output", out, "--quiet", cwd=tmp_path,
                   env=cli_env(DASK_SCHEDULER_ADDRESS=external_cluster["address"]))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "" and proc.stderr == ""                  # --quiet
    manifest = read_manifest(out)
    assert manifest["counts"]["done"] == 2
    assert {m["worker"] for m in manifest["members"]} == external_cluster["workers"]


def test_unreachable_scheduler_is_a_user_error(sweep_file, tmp_path):
    proc = run_cli("sweep", sweep_file, "--output", tmp_path / "o", "--scheduler-file",
                   tmp_path / "missing.json", cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip() == f"slabsph: error: --scheduler-file {tmp_path / 'missing.json'}: no such file"
    assert not (tmp_path / "o").exists()
