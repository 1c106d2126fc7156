"""The benchmark suite runs (``python -m benchmarks --quick``) and writes schema-1 JSON.

This checks the suite, not the speed: every case is present, either measured (positive
wall time, consistent per-particle numbers) or skipped with a reason; no case errors.
"""

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
CASES = ("density", "hydro_step", "twofluid_step", "startup", "memory", "seed_run", "c_reference")
RECORD_KEYS = ("case", "status", "n", "threads", "wall_s", "steps", "ns_per_particle_step", "pairs_per_s")
MACHINE_KEYS = ("cpu_model", "cores", "python", "numpy", "numba", "git_revision")
#: The issue's budget for --quick is one minute. With the kernels in the Numba cache (as they
#: are here, after the CLI tests) it takes some 12 s on 2 cores; it leaves out the cold-cache
#: start, whose compile alone is about a minute. On an oversubscribed machine (load average
#: above the core count at the start) the guard is relaxed to two minutes.
QUICK_BUDGET_S = 60.0
LOADED_BUDGET_S = 120.0


def _is_number(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


@pytest.fixture(scope="module")
def quick_results(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "quick.json"
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "--quick", "--json", str(out)],
                          cwd=REPO, capture_output=True, text=True, timeout=170,
                          env={**os.environ, "PYTHONPATH": os.pathsep.join(
                              [str(REPO)] + ([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else []))})
    wall = time.perf_counter() - t0
    assert out.exists(), f"no JSON written (exit {proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return json.loads(out.read_text()), proc, wall


def test_quick_suite_is_quick(quick_results):
    doc, _, wall = quick_results
    m = doc["machine"]
    load = (m.get("load_average_start") or [0.0])[0]
    budget = QUICK_BUDGET_S if load <= (m.get("cores_usable") or 1) else LOADED_BUDGET_S
    assert wall < budget, f"--quick took {wall:.1f} s (budget {budget} s, load average {load})"


def test_schema_and_machine(quick_results):
    doc, _, _ = quick_results
    assert doc["schema"] == 1
    assert doc["quick"] is True
    m = doc["machine"]
    for key in MACHINE_KEYS:
        assert key in m, key
    assert isinstance(m["cpu_model"], str) and m["cpu_model"]
    assert isinstance(m["cores"], int) and m["cores"] >= 1
    for key in ("python", "numpy", "numba"):
        assert isinstance(m[key], str) and m[key][0].isdigit(), (key, m[key])
    assert m["git_revision"] is None or (isinstance(m["git_revision"], str) and len(m["git_revision"]) >= 7)
    assert isinstance(doc["results"], list) and doc["results"]


def test_records(quick_results):
    doc, _, _ = quick_results
    errors = [f"{r['case']} {r.get('variant', '')} N={r.get('n')}: {r.get('reason')}"
              for r in doc["results"] if r.get("status") == "error"]
    assert not errors, "cases failed:\n" + "\n".join(errors)
    for r in doc["results"]:
        for key in RECORD_KEYS:
            assert key in r, (key, r)
        assert r["case"] in CASES, r["case"]
        assert r["status"] in ("ok", "skipped"), r
        if r["status"] == "skipped":
            assert isinstance(r["reason"], str) and r["reason"].strip(), r
            continue
        assert isinstance(r["n"], int) and r["n"] > 0, r
        assert isinstance(r["threads"], int) and r["threads"] >= 1, r
        assert isinstance(r["steps"], int) and r["steps"] >= 1, r
        assert _is_number(r["wall_s"]) and r["wall_s"] > 0, r
        for key in ("ns_per_particle_step", "pairs_per_s"):
            assert r[key] is None or (_is_number(r[key]) and r[key] > 0), (key, r)
        if r["ns_per_particle_step"] is not None:
            expect = r["wall_s"] * 1e9 / (r["n"] * r["steps"])
            assert math.isclose(r["ns_per_particle_step"], expect, rel_tol=1e-9), r


def test_every_case_present(quick_results):
    doc, _, _ = quick_results
    seen = {}
    for r in doc["results"]:
        seen.setdefault(r["case"], set()).add(r["status"])
    missing = [c for c in CASES if c not in seen]
    assert not missing, f"cases missing from the results: {missing}"
    # the cases that need nothing but the package must have measured something
    for case in ("density", "hydro_step", "startup", "memory"):
        assert "ok" in seen[case], (case, seen[case])


def test_case_contents(quick_results):
    doc, _, _ = quick_results
    ok = [r for r in doc["results"] if r["status"] == "ok"]
    dens = [r for r in ok if r["case"] == "density"]
    assert {r["n"] for r in dens} == {1_000, 10_000}
    for r in dens:
        assert _is_number(r["pairs_per_s"]) and r["pairs_per_s"] > 0
        # 1% jitter, eta = 1.2: each particle sees its 2 + 2 lattice neighbours
        if r.get("variant") == "density_h_kernel":
            assert 3.9 < r["pairs_per_particle"] < 4.1, r
    start = {r["variant"]: r for r in doc["results"] if r["case"] == "startup"}
    assert set(start) == {"cold Numba cache", "warm Numba cache"}, set(start)
    # --quick times the warm start only; the cold one is recorded as skipped, with its reason
    assert start["cold Numba cache"]["status"] == "skipped", start["cold Numba cache"]
    assert start["warm Numba cache"]["status"] == "ok", start["warm Numba cache"]
    assert start["warm Numba cache"]["warm_overhead_s"] > 0
    # the step cases' 2-thread records carry the speedups of the probes timed in their blocks
    steps = [r for r in ok if r["case"] in ("hydro_step", "twofluid_step")]
    for r in steps:
        if r["threads"] > 1 and 1 in {s["threads"] for s in steps}:
            got = r["host_probe_speedups"]
            assert set(got) == {"compute", "throughput", "memory"}, r
            assert all(0.2 < v <= r["threads"] * 1.2 for v in got.values()), r
            full, of = r["host_full_core_rounds"]
            assert 0 <= full <= of and of >= 1, r
            assert (r["speedup_full_core_rounds"] is None) == (full == 0), r
        else:
            assert "host_probe_speedups" not in r, r
            assert "host_full_core_rounds" not in r, r
    for r in (r for r in ok if r["case"] == "memory"):
        assert r["bytes_per_particle"] > 0, r
    for r in (r for r in ok if r["case"] == "c_reference"):
        assert r["max_rel_diff"]["rho"] <= 1e-12, r
        assert r["numba_over_c_1thread"] > 0
    for r in (r for r in ok if r["case"] == "seed_run" and r.get("extrapolated")):
        assert r["extrapolated"] is True


def test_probe_speedups():
    """Each probe's speedup: its median 1-thread time over its median on each thread count;
    the throughput probe's two blocks of each round count as one series."""
    from benchmarks.common import PROBE, ROUND_END, probe_speedups

    samples = {(PROBE, "compute", 1): [4.0, 5.0, 9.0], (PROBE, "compute", 2): [2.0, 2.5, 20.0],
               (PROBE, "throughput", 1): [3.0], (PROBE, "throughput", 1, ROUND_END): [3.0],
               (PROBE, "throughput", 2): [1.0], (PROBE, "throughput", 2, ROUND_END): [2.0, 2.0],
               (PROBE, "memory", 1): [3.0], (PROBE, "memory", 2): [2.0], (100_000, 2): [1.0]}
    assert probe_speedups(samples) == {2: {"compute": 2.0, "throughput": 1.5, "memory": 1.5}}
    assert list(probe_speedups(samples)[2]) == ["compute", "throughput", "memory"]
    assert probe_speedups({(100_000, 1): [1.0]}) == {}


def _rounds_fixture(probe_2t, step_1t, step_2t, n_per_block=3):
    """Samples and rounds of :func:`benchmarks.common.time_interleaved` as it would record
    them: per round, the throughput probe's opening and closing blocks (1 s on 1 thread,
    ``probe_2t[r]`` = (opening, closing) on 2) and blocks of one step on 1 and 2 threads."""
    from benchmarks.common import PROBE, ROUND_END

    samples, rounds = {}, {}

    def block(key, value, r):
        samples.setdefault(key, []).extend([value] * n_per_block)
        rounds.setdefault(key, []).extend([r] * n_per_block)

    for r, (opening, closing) in enumerate(probe_2t):
        block((PROBE, "throughput", 1), 1.0, r)
        block((PROBE, "throughput", 2), opening, r)
        block((7, 1), step_1t[r], r)
        block((7, 2), step_2t[r], r)
        block((PROBE, "throughput", 1, ROUND_END), 1.0, r)
        block((PROBE, "throughput", 2, ROUND_END), closing, r)
    return samples, rounds


def test_full_core_rounds_need_the_probe_at_both_ends():
    """A round is a full-core round when the throughput probe reached 0.9 per thread in
    the block that opened it and in the one that closed it; the step's speedup in those
    rounds is the ratio of the medians of their samples only."""
    from benchmarks.common import FULL_CORE_FRACTION, full_core_rounds, full_core_speedup

    assert FULL_CORE_FRACTION == 0.9
    two_cores, one_core = 1.0 / 1.95, 1.0 / 1.25       # probe times on 2 threads (1 s on 1)
    limit = 1.0 / 1.8 - 1e-9                           # a speedup of exactly 0.9 x 2, just inside
    probe = [(two_cores, two_cores), (one_core, one_core), (two_cores, one_core),
             (one_core, two_cores), (limit, two_cores), (two_cores, 1.0 / 1.79)]
    step_1t = [10.0, 7.0, 8.0, 8.0, 10.0, 9.0]
    step_2t = [10.0 / 1.9, 7.0 / 1.2, 8.0 / 1.4, 8.0 / 1.4, 10.0 / 1.9, 9.0 / 1.7]
    samples, rounds = _rounds_fixture(probe, step_1t, step_2t)
    full, n_rounds = full_core_rounds(samples, rounds, 2)
    assert (full, n_rounds) == ([0, 4], 6), (full, n_rounds)
    got = full_core_speedup(samples, rounds, (7, 1), (7, 2), 2)
    assert got["host_full_core_rounds"] == [2, 6], got
    assert got["speedup_full_core_rounds"] == pytest.approx(1.9, rel=1e-12), got
    assert got["full_core_fraction"] == 0.9
    # the same samples over all rounds: a lower speedup, which the rounds of one core pull down
    import statistics
    everything = statistics.median(samples[7, 1]) / statistics.median(samples[7, 2])
    assert everything < 1.8, everything
    # no full-core round: no speedup; no probe blocks at all: no fields
    samples, rounds = _rounds_fixture([(one_core, one_core)] * 3, [1.0] * 3, [0.5] * 3)
    assert full_core_speedup(samples, rounds, (7, 1), (7, 2), 2) == {
        "host_full_core_rounds": [0, 3], "speedup_full_core_rounds": None, "full_core_fraction": 0.9}
    assert full_core_speedup({(7, 1): [1.0], (7, 2): [0.5]}, {(7, 1): [0], (7, 2): [0]},
                             (7, 1), (7, 2), 2) == {}


def test_interleaved_rounds_and_the_wait_for_full_core_rounds():
    """:func:`benchmarks.common.time_interleaved` gives every sample its round, runs every
    configuration once per round, and with ``until`` adds rounds until it holds (or until
    ``max_s``)."""
    from benchmarks.common import Settings, time_interleaved

    settings = Settings(quick=True, threads=[1], min_time=0.0, min_repeats=1)
    fns = {"a": (1, lambda: time.sleep(0.01)), "b": (1, lambda: time.sleep(0.01))}
    rounds: dict = {}
    samples = time_interleaved(fns, settings, warmup=0, rounds=rounds,
                               until=lambda s, r: max(r["a"]) >= 4)
    assert max(rounds["a"]) == 4 and max(rounds["b"]) == 4, rounds
    assert len(rounds["a"]) == len(samples["a"]) and rounds["a"] == sorted(rounds["a"])
    assert set(rounds["a"]) == set(range(5)), rounds["a"]
    rounds = {}
    t0 = time.perf_counter()
    time_interleaved(fns, settings, warmup=0, rounds=rounds, until=lambda s, r: False, max_s=0.5)
    took = time.perf_counter() - t0
    # (a round is two blocks of about 0.15 s: the one running at max_s is finished)
    assert took < 0.5 + 2 * 0.2 + 0.3, f"max_s = 0.5 s did not stop the rounds: {took:.2f} s"
    assert max(rounds["a"]) >= 1, rounds["a"]


def test_prepare_runs_before_every_block_and_restarts_a_long_simulation():
    """``(threads, call, prepare)``: ``prepare`` runs untimed before each block; the step
    cases' ``_Stepper`` uses it to set a simulation up again once it has taken its steps."""
    from benchmarks.cases_steps import _Stepper
    from benchmarks.common import Settings, time_interleaved

    class Clock:
        step = 0

    class FakeSim:
        def __init__(self):
            self.clock = Clock()

        def step(self):
            time.sleep(0.01)
            self.clock.step += 1

    made = []

    def make(n, threads):
        made.append((n, threads))
        return FakeSim()

    st = _Stepper(make, 5, 1, restart_after=20)
    settings = Settings(quick=True, threads=[1], min_time=0.0, min_repeats=1)
    rounds: dict = {}
    samples = time_interleaved({"a": (1, st, st.prepare)}, settings, warmup=0, rounds=rounds,
                               until=lambda s, r: max(r["a"]) >= 5)
    # 6 blocks of some 15 steps (one untimed): a restart before each block after 20 steps
    blocks = max(rounds["a"]) + 1
    assert blocks == 6, rounds["a"]
    assert st.steps_taken == len(samples["a"]) + blocks, (st.steps_taken, len(samples["a"]))
    assert st.restarts >= 2 and len(made) == 1 + st.restarts, (st.restarts, made)
    assert st.sim.clock.step < 20 + 20, st.sim.clock.step
