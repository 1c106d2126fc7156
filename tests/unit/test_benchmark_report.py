"""The benchmark report (``python -m benchmarks.report``) on a small synthetic schema-1 result.

No benchmark runs here: the records are made up, with round numbers, so that the tables
can be checked for them and each target passes or fails on purpose.
"""

import copy
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
if str(REPO) not in sys.path:  # the benchmarks package lives at the repository root
    sys.path.insert(0, str(REPO))

from benchmarks import report  # noqa: E402


def rec(case, n, threads, ns, variant=None, steps=1, **extra):
    wall = ns * 1e-9 * n * steps
    r = {"case": case, "status": "ok", "n": n, "threads": threads, "wall_s": wall, "steps": steps,
         "ns_per_particle_step": ns, "pairs": None, "pairs_per_s": None, "wall_min_s": 0.9 * wall}
    if variant is not None:
        r["variant"] = variant
    r.update(extra)
    return r


def skip(case, reason, **extra):
    r = {"case": case, "status": "skipped", "reason": reason, "n": None, "threads": None, "wall_s": None,
         "steps": None, "ns_per_particle_step": None, "pairs_per_s": None}
    r.update(extra)
    return r


def synthetic():
    dens = []
    for n, ns in ((10_000, 123.4), (100_000, 150.0)):
        dens.append(rec("density", n, 1, ns, "density_h_kernel", pairs=4.0 * n, pairs_per_s=2.5e7,
                        newton_iterations_mean=2.5, kernel_sums_per_particle=2.5))
        dens.append(rec("density", n, 2, ns / 1.9, "density_h_kernel", pairs=4.0 * n, pairs_per_s=4.75e7,
                        newton_iterations_mean=2.5, kernel_sums_per_particle=2.5))
    dens.append(rec("density", 10_000, 1, 170.0, "NeutralHydro.density", pairs=4e4, pairs_per_s=2.0e7,
                    newton_iterations_mean=2.5))
    cref = rec("c_reference", 100_000, 1, 125.0, "C -O3 serial", pairs=4e5, pairs_per_s=3.2e7,
               numba_over_c_1thread=1.2, numba_over_c_1thread_min=1.25, numba_pairs_per_s_1thread=2.67e7,
               numba_over_c_2threads=0.65, max_rel_diff={"rho": 4.5e-16, "h": 8.0e-16},
               compiler="/usr/bin/cc", compiler_version="cc 12.2.0", cflags=["-O3"])
    hydro = [
        # 1 thread: 1e4 passes the 60 ns target, 1e6 fails it (the worst N counts); max/min = 1.5
        rec("hydro_step", 1_000, 1, 70.0), rec("hydro_step", 10_000, 1, 50.0),
        rec("hydro_step", 100_000, 1, 55.0), rec("hydro_step", 1_000_000, 1, 75.0),
        # 2 threads: speedup 2.0 at 1e5, 1.5 at 1e6 -> the 1.8 target fails on 1e6
        rec("hydro_step", 100_000, 2, 27.5), rec("hydro_step", 1_000_000, 2, 50.0),
    ]
    two = [
        rec("twofluid_step", 10_000, 1, 190.0, "seed_paper.toml"),      # <= 200: PASS
        rec("twofluid_step", 100_000, 1, 200.0, "seed_paper.toml"),     # flat: 200/190 = 1.05 PASS
        rec("twofluid_step", 100_000, 2, 105.0, "seed_paper.toml"),     # speedup 1.90: PASS
        skip("twofluid_step", "synthetic: 1e3 left out on purpose", n=1_000, threads=2),
    ]
    startup = [
        rec("startup", 90, 2, 0.0, "cold Numba cache", wall_s=7.25, compile_s=5.75, samples_s=[7.25],
            import_s=0.55, ns_per_particle_step=None),
        rec("startup", 90, 2, 0.0, "warm Numba cache", wall_s=1.5, warm_overhead_s=1.5, samples_s=[1.5],
            import_s=0.55, ns_per_particle_step=None),
    ]
    memory = [
        rec("memory", 1_000_000, 2, 0.0, "hydro (soundwave box)", wall_s=8.0, ns_per_particle_step=None,
            bytes_per_particle=415.0, marginal_bytes_per_particle=352.0, peak_rss_bytes=512 * 2**20,
            baseline_rss_bytes=108 * 2**20, peak_source="VmHWM"),
        rec("memory", 100_000, 2, 0.0, "two-fluid (seed_paper.toml)", wall_s=8.0, ns_per_particle_step=None,
            bytes_per_particle=2500.0, peak_rss_bytes=400 * 2**20, baseline_rss_bytes=108 * 2**20),
    ]
    seed = [
        rec("seed_run", 1_600, 1, 0.0, "criteria=physical", steps=700, wall_s=95.5, extrapolated=False,
            t_end=17.2, mean_dt=17.2 / 700, ad_explicit_steps=14_000),
        rec("seed_run", 1_600, 1, 0.0, "criteria=paper", steps=350_000, wall_s=840.0, extrapolated=True,
            t_end=17.2, interval_steps=2000, mean_dt=17.2 / 350_000, dt_ratio_default_over_paper=30.0),
    ]
    for r in seed:  # record() computes the per-particle time from wall_s
        r["ns_per_particle_step"] = r["wall_s"] * 1e9 / (r["n"] * r["steps"])
    return {
        "schema": 1, "suite": "slabsph benchmarks", "quick": False, "created_utc": "2026-01-02T03:04:05+00:00",
        "command": ["/tmp/venv/bin/python", "-m", "benchmarks"], "settings": {"threads": [1, 2]},
        "machine": {"cpu_model": "Synthetic CPU 9000", "cores": 2, "cores_usable": 2, "python": "3.11.7",
                    "numpy": "2.4.6", "numba": "0.68.1", "numba_threading_layer": "omp",
                    "git_revision": "0123456789abcdef0123", "load_average_start": [0.25, 0.2, 0.1],
                    "load_average_end": [0.5, 0.3, 0.2]},
        "results": dens + [cref] + hydro + two + startup + memory + seed,
    }


@pytest.fixture
def results():
    return synthetic()


def by_id(tlist):
    out = {}
    for t in tlist:
        out.setdefault(t["id"], []).append(t)
    return out


def test_targets_pass_and_fail(results):
    t = by_id(report.targets(results))
    assert t["hydro_ns"][0]["status"] == "FAIL"
    assert t["hydro_ns"][0]["measured"] == pytest.approx(75.0)
    assert t["density_vs_c"][0]["status"] == "PASS"
    assert t["density_vs_c"][0]["measured"] == pytest.approx(1.2)
    assert t["twofluid_ns"][0]["status"] == "PASS"
    assert t["hydro_speedup"][0]["status"] == "FAIL"
    assert t["hydro_speedup"][0]["measured"] == pytest.approx(1.5)
    assert t["twofluid_speedup"][0]["status"] == "PASS"
    assert t["twofluid_speedup"][0]["measured"] == pytest.approx(200.0 / 105.0)
    assert t["hydro_flat"][0]["status"] == "FAIL"
    assert t["hydro_flat"][0]["measured"] == pytest.approx(75.0 / 50.0)
    assert t["twofluid_flat"][0]["status"] == "PASS"
    assert [m["status"] for m in t["memory"]] == ["PASS", "FAIL"]
    assert t["warm_start"][0]["status"] == "PASS"
    assert t["seed_wall"][0]["status"] == "PASS"
    assert t["seed_vs_alfven"][0]["status"] == "PASS"            # 350 000 / 700 = 500
    assert t["seed_vs_alfven"][0]["measured"] == pytest.approx(500.0)
    assert t["seed_sts"][0]["status"] == "PASS"                  # 14 000 / 700 = 20
    assert t["seed_sts"][0]["measured"] == pytest.approx(20.0)


def test_speedup_target_is_decided_by_the_medians():
    """A second core taken at times by another tenant slows the median of the 2-thread
    samples, not the fastest: the speedup of the fastest samples is shown, the median's
    decides the status."""
    one = rec("hydro_step", 100_000, 1, 30.0)
    two = rec("hydro_step", 100_000, 2, 20.0, wall_min_s=0.9 * 30.0 * 1e-9 * 100_000 / 1.9)
    (t,) = [t for t in report.targets({"schema": 1, "results": [one, two]})
            if t["id"] == "hydro_speedup"]
    assert t["measured"] == pytest.approx(1.5) and t["status"] == "FAIL", t
    assert "min-of-samples 1.90" in t["value"], t["value"]


def test_host_probes_are_shown_but_do_not_decide():
    """The probes' speedups in the same blocks (``host_probe_speedups``) are reported next
    to the speedup target and under the step table; the step's own speedup decides."""
    one = rec("twofluid_step", 100_000, 1, 30.0)
    two = rec("twofluid_step", 100_000, 2, 20.0,
              host_probe_speedups={"compute": 1.97, "memory": 1.45})
    doc = {"schema": 1, "results": [one, two]}
    (t,) = [t for t in report.targets(doc) if t["id"] == "twofluid_speedup"]
    assert t["measured"] == pytest.approx(1.5) and t["status"] == "FAIL", t
    assert "host probes compute 1.97, memory 1.45" in t["note"], t["note"]
    md = report.render_markdown(doc)
    assert "(2 threads: compute 1.97, memory 1.45)" in md, md


def _full_core_pair(case, n, all_rounds, full, of, in_full):
    one = rec(case, n, 1, 30.0)
    two = rec(case, n, 2, 30.0 / all_rounds, host_full_core_rounds=[full, of],
              speedup_full_core_rounds=in_full, full_core_fraction=0.9,
              host_probe_speedups={"compute": 1.98, "throughput": 1.40, "memory": 1.45})
    return [one, two]


def test_speedup_target_is_judged_on_the_full_core_rounds():
    """Where the records have them, the speedup in the rounds in which the throughput probe
    showed each thread a core of its own decides: it passes or fails whatever the speedup
    over all rounds; with too few such rounds (and no failure) the target is host-limited,
    never PASS."""
    def target(recs, settings=None):
        doc = {"schema": 1, "results": recs, **({"settings": settings} if settings else {})}
        (t,) = [t for t in report.targets(doc) if t["id"] == "hydro_speedup"]
        return t

    recs = (_full_core_pair("hydro_step", 100_000, 1.5, 4, 9, 1.92)
            + _full_core_pair("hydro_step", 1_000_000, 1.6, 3, 9, 1.85))
    t = target(recs)
    assert t["status"] == "PASS" and t["measured"] == pytest.approx(1.85), t
    assert "1.85 in the full-core rounds (worst: N = 1e6, 3 of 9 rounds), all rounds 1.60" in t["value"], t
    assert "host probes compute 1.98, throughput 1.40, memory 1.45" in t["note"], t

    recs = (_full_core_pair("hydro_step", 100_000, 1.9, 4, 9, 1.75)
            + _full_core_pair("hydro_step", 1_000_000, 1.9, 3, 9, 1.85))
    t = target(recs)
    assert t["status"] == "FAIL" and t["measured"] == pytest.approx(1.75), t

    recs = (_full_core_pair("hydro_step", 100_000, 1.5, 2, 9, 1.95)
            + _full_core_pair("hydro_step", 1_000_000, 1.6, 5, 9, 1.90))
    t = target(recs)
    assert t["status"] == "host-limited", t
    assert "2 of 9 rounds at N = 1e5 (fewer than 3); all rounds 1.50" in t["note"], t
    # the number of rounds wanted comes from the run's settings when it has them
    assert target(recs, {"full_core_rounds": 2})["status"] == "PASS"
    # a failure elsewhere is a failure, host-limited or not
    recs[3]["speedup_full_core_rounds"] = 1.70
    assert target(recs)["status"] == "FAIL"

    md = report.render_markdown({"schema": 1, "results": recs})
    assert "1 FAIL" in md and "*host-limited*" in md, md
    assert "| 1.95 (2 of 9) |" in md, md
    assert "speedup of at least 0.9 per thread" in md, md


def test_targets_flip_with_the_value(results):
    bad = copy.deepcopy(results)
    for r in bad["results"]:
        if r["case"] == "twofluid_step" and r.get("n") == 10_000:
            r["ns_per_particle_step"] = 250.0
        if r["case"] == "c_reference":
            r["numba_over_c_1thread"] = 1.45
        if r.get("variant") == "warm Numba cache":
            r["warm_overhead_s"] = 2.0                           # "< 2 s" is strict
        if r.get("variant") == "criteria=physical":
            r["wall_s"] = 130.0
            del r["ad_explicit_steps"]
    t = by_id(report.targets(bad))
    assert t["twofluid_ns"][0]["status"] == "FAIL"
    assert t["density_vs_c"][0]["status"] == "FAIL"
    assert t["warm_start"][0]["status"] == "FAIL"
    assert t["seed_wall"][0]["status"] == "FAIL"
    assert t["seed_sts"][0]["status"] == "not measured"


def test_markdown_tables(results):
    md = report.render_markdown(results, source="synthetic.json", figure="figures/x.png")
    # machine line
    for s in ("Synthetic CPU 9000", "2 cores", "Python 3.11.7", "numpy 2.4.6", "numba 0.68.1",
              "git 0123456789ab", "2026-01-02T03:04:05", "0.25/0.20/0.10"):
        assert s in md, s
    # density: N, threads, variant, ns/particle, pairs/s, walks, ns/walk
    assert "| 1e4 | 1 | `density_h_kernel` | 123.4 |" in md
    assert "25.0 M" in md and "2.50" in md and "49.4" in md            # 123.4 / 2.5
    # c_reference: C ns/particle and per walk, both ratios, pairs/s, diff
    assert "| 1e5 | 125.0 | 50.0 | 1.20 | 1.25 | 32.0 M | 26.7 M | 0.65 (2 threads) | 8e-16 (h) |" in md
    # hydro_step: ns and the speedup
    assert "| 1e5 | 2 |" in md and "| 27.5 |" in md and "| 2.00 |" in md and "| 1.50 |" in md
    # twofluid_step, startup, memory, seed_run
    assert "| 190.0 |" in md and "| 1.90 |" in md
    assert "| warm Numba cache | 1.50 |" in md and "5.75" in md
    assert "| hydro (soundwave box) | 1e6 | 2 | 415 | 352 | 512 | 108 | VmHWM |" in md
    assert "| criteria=physical | ok | 1,600 | 1 | 95.50 | 700 |" in md
    assert "≈ 350,000 steps" in md and "≈ 14,000 steps" in md
    # targets table and the comparison with other codes
    assert "| hydro_step <= 60 ns/particle-step, 1 thread, every N >= 1e4 | 75.0 ns (worst: N = 1e6) | **FAIL** |" in md
    assert "**PASS**" in md
    assert "1000–2000" in md and "4000" in md and "110–150" in md
    assert "50.0 (0.025–0.05×)" in md                                  # hydro 1e4 vs SWIFT
    assert "49.4 (5.5×)" in md                                         # density walk vs the 9 ns floor
    # the skipped record, with its reason
    assert "**skipped**" in md and "synthetic: 1e3 left out on purpose" in md
    assert "![cost per particle against N](figures/x.png)" in md


def test_missing_and_broken_cases_do_not_crash():
    doc = {"schema": 1, "machine": {}, "results": [
        {"case": "density", "status": "error", "reason": "RuntimeError: boom", "n": 1000, "threads": 1},
        {"case": "c_reference", "status": "skipped", "reason": "no C compiler found"},
        {"case": "hydro_step", "status": "failed", "reason": "it failed"},
    ]}
    md = report.render_markdown(doc)
    assert "RuntimeError: boom" in md and "no C compiler found" in md and "it failed" in md
    assert md.count("not run") >= 4  # twofluid_step, startup, memory, seed_run
    statuses = {t["status"] for t in report.targets(doc)}
    assert statuses == {"not measured"}
    assert report.render_markdown({"results": []})  # nothing at all


def test_document_markers(tmp_path, results):
    out = tmp_path / "performance.md"
    report.update_document(out, report.render_markdown(results))
    text = out.read_text()
    assert report.BEGIN in text and report.END in text and "## Discussion" in text
    # hand-written text around the markers survives a regeneration
    out.write_text("# Mine\n\nbefore\n\n" + text[text.index(report.BEGIN):text.index(report.END)]
                   + report.END + "\n\nafter\n")
    report.update_document(out, "new generated part\n")
    new = out.read_text()
    assert new.startswith("# Mine\n\nbefore\n\n" + report.BEGIN)
    assert new.endswith(report.END + "\n\nafter\n")
    assert "new generated part" in new and "Synthetic CPU 9000" not in new


def test_figure_written(tmp_path, results):
    path = report.plot_scaling(results, tmp_path / "fig" / "scaling.png", dpi=50)  # low dpi: fast
    assert path.exists() and path.stat().st_size > 2_000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_command_line(tmp_path, results):
    import json

    src = tmp_path / "r.json"
    src.write_text(json.dumps(results))
    out = tmp_path / "docs" / "performance.md"
    assert report.main([str(src), "--out", str(out), "--no-figure"]) == 0
    text = out.read_text()
    assert "Synthetic CPU 9000" in text and "![" not in text
    assert report.main([str(tmp_path / "missing.json"), "--out", str(out), "--no-figure"]) == 2


def test_partial_sizes_are_incomplete(results):
    """Passing on the sizes measured is not a pass when the target's other sizes were not run."""
    part = copy.deepcopy(results)
    part["results"] = [r for r in part["results"] if not (r["case"] == "hydro_step" and r["n"] == 1_000_000)]
    t = by_id(report.targets(part))
    assert t["hydro_ns"][0]["status"] == "incomplete"      # 50 and 55 ns pass, 1e6 missing
    assert t["hydro_speedup"][0]["status"] == "incomplete"  # 2.0 at 1e5 passes, 1e6 missing
    assert t["hydro_flat"][0]["status"] == "incomplete"     # 55/50 = 1.1 passes, 1e6 missing
    assert "1e6" in t["hydro_ns"][0]["note"]
