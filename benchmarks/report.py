"""Benchmark report: ``python -m benchmarks.report [RESULTS.json] [--out docs/performance.md]
[--figure docs/figures/performance_scaling.png]``.

Turns a benchmark results JSON (``"schema": 1``, see ``benchmarks/README.md``) into

* the generated part of ``docs/performance.md``: the text between ``<!-- BEGIN GENERATED -->``
  and ``<!-- END GENERATED -->`` is replaced, hand-written text around the markers is kept
  (a missing file is created with a header, the markers and a "Discussion" section);
* a log-log figure of the cost per particle (and step) against N.

Importable pieces (no Numba, no package import; matplotlib only for the figure):
:func:`render_markdown`, :func:`targets`, :func:`plot_scaling`, :func:`update_document`,
:func:`load_results`. Records that were skipped or failed are listed with their reason;
a case without records is "not run". Nothing here raises on a missing key: the value is
shown as "-" and a target without its measurement is "not measured".
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_JSON = REPO / "benchmarks" / "results" / "latest.json"
DEFAULT_OUT = REPO / "docs" / "performance.md"
DEFAULT_FIGURE = REPO / "docs" / "figures" / "performance_scaling.png"

BEGIN = "<!-- BEGIN GENERATED -->"
END = "<!-- END GENERATED -->"
SCHEMA = 1

#: The order of the case sections (that of the suite).
CASES = ("density", "c_reference", "hydro_step", "twofluid_step", "startup", "memory", "seed_run")

# --- the targets ----------------------------------------------------------------
HYDRO_NS_MAX = 60.0            #: hydro_step ns/particle-step, 1 thread, every N >= 1e4
TWOFLUID_NS_MAX = 200.0        #: twofluid_step ns/particle-step, N = 1e4, 1 thread
DENSITY_OVER_C_MAX = 1.3       #: Numba/C time of the density sweep, 1 thread, N = 1e5
SPEEDUP_MIN = 1.8              #: 2 threads vs 1, every N >= 1e5
#: Full-core rounds (``host_full_core_rounds``) a speedup target needs to be judged on them
#: (with fewer, the host did not give the threads a core each long enough: "host-limited"),
#: for results whose ``settings`` do not say how many the run waited for
#: (``full_core_rounds``).
FULL_CORE_ROUNDS_MIN = 3
FLAT_MAX = 1.10                #: max/min of ns/particle-step over the N range
MEMORY_MAX = 2048.0            #: peak bytes per particle
WARM_START_MAX = 2.0           #: s, warm Numba cache (strictly less)
SEED_WALL_MAX = 120.0          #: s, the seed run end to end (strictly less)
SEED_ALFVEN_MIN = 100.0        #: ion-Alfven (eq. 33) step estimate / steps taken
SEED_STS_MIN = 5.0             #: explicit ambipolar-diffusion steps / steps taken with sts

#: The sizes the full suite measures: a target whose N range is only partly measured and
#: that passes on the part is "incomplete" (one that fails on the part fails).
HYDRO_SIZES = (10_000, 100_000, 1_000_000)
TWOFLUID_SIZES = (10_000, 100_000)

#: Reference points of the issue: (what, low ns, high ns, compared with).
C_FLOOR_NS = 9.0
REFERENCES = (
    ("SWIFT 1D SPH, per particle-update, 1 thread", 1000.0, 2000.0, "step"),
    ("PySPH 1D shock tube, per particle-step", 4000.0, 4000.0, "step"),
    ("untuned straightforward Numba 1D SPH step", 110.0, 150.0, "step"),
    ("plain C density loop, per particle per sweep at 5 neighbours (the floor)", C_FLOOR_NS, C_FLOOR_NS, "walk"),
)


# ---------------------------------------------------------------------------------------
# access to the results
# ---------------------------------------------------------------------------------------

def load_results(path) -> dict:
    with open(path) as fh:
        return _doc(json.load(fh))


def _doc(results) -> dict:
    """The results document; a bare list of records is accepted too."""
    if isinstance(results, list):
        return {"results": results}
    return results if isinstance(results, dict) else {"results": []}


def _records(results, case=None) -> list[dict]:
    recs = [r for r in (_doc(results).get("results") or []) if isinstance(r, dict)]
    return [r for r in recs if case is None or r.get("case") == case]


def _status(r: dict) -> str:
    s = r.get("status")
    if s is None:  # an older record without a status: measured if it has a time
        return "ok" if _num(r.get("wall_s")) is not None else "error"
    return str(s)


def _ok(recs, **match) -> list[dict]:
    out = []
    for r in recs:
        if _status(r) != "ok":
            continue
        if all(r.get(k) == v for k, v in match.items()):
            out.append(r)
    return out


def _num(x):
    """``x`` as a finite float, else None (bools are not numbers)."""
    if isinstance(x, bool) or x is None:
        return None
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _ns(r: dict):
    """ns per particle and step; computed from the wall time only for a record without the key
    (an explicit null is a fixed cost: startup, memory)."""
    v = _num(r.get("ns_per_particle_step"))
    if v is None and "ns_per_particle_step" not in r:
        wall, n, steps = _num(r.get("wall_s")), _num(r.get("n")), _num(r.get("steps")) or 1
        if wall is not None and n:
            v = wall * 1e9 / (n * steps)
    return v


def _ns_min(r: dict):
    wmin, n, steps = _num(r.get("wall_min_s")), _num(r.get("n")), _num(r.get("steps")) or 1
    return wmin * 1e9 / (n * steps) if wmin is not None and n else None


def _int(x):
    v = _num(x)
    return int(v) if v is not None else None


def _by_n_threads(recs) -> dict:
    """``{(n, threads): record}`` of the ok records (the first of duplicates wins)."""
    out = {}
    for r in _ok(recs):
        key = (_int(r.get("n")), _int(r.get("threads")))
        out.setdefault(key, r)
    return out


def _walks(r: dict):
    """Neighbour walks (kernel sums) per particle of a density-sweep record."""
    return _num(r.get("kernel_sums_per_particle"))


# ---------------------------------------------------------------------------------------
# formatting
# ---------------------------------------------------------------------------------------

def fmt_n(n) -> str:
    v = _int(n)
    if v is None:
        return "-"
    if v >= 1000:
        k = round(math.log10(v))
        if 10 ** k == v:
            return f"1e{k}"
    return f"{v:,}"


def fmt_ns(x) -> str:
    v = _num(x)
    return "-" if v is None else f"{v:.1f}"


def fmt_ratio(x) -> str:
    v = _num(x)
    return "-" if v is None else f"{v:.2f}"


def fmt_pairs(x) -> str:
    """Pairs per second in millions: ``18.4 M``."""
    v = _num(x)
    return "-" if v is None else f"{v / 1e6:.1f} M"


def fmt_s(x) -> str:
    v = _num(x)
    if v is None:
        return "-"
    return f"{v:.2f}" if v < 100 else f"{v:.0f}"


def fmt_int(x) -> str:
    v = _int(x)
    return "-" if v is None else f"{v:,}"


def fmt_g(x, digits=3) -> str:
    v = _num(x)
    return "-" if v is None else f"{v:.{digits}g}"


def _table(head, rows) -> list[str]:
    def cell(c):
        return str(c).replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    lines += ["| " + " | ".join(cell(c) for c in row) + " |" for row in rows]
    return lines


def _where(r: dict) -> str:
    bits = []
    if r.get("variant"):
        bits.append(str(r["variant"]))
    if r.get("n") is not None:
        bits.append(f"N = {fmt_n(r['n'])}")
    if r.get("threads") is not None:
        bits.append(f"{r['threads']} thread{'s' if r['threads'] != 1 else ''}")
    return ", ".join(bits)


def _problems(recs) -> list[str]:
    """One bullet per record that did not measure, with its reason."""
    lines = []
    for r in recs:
        s = _status(r)
        if s == "ok":
            continue
        where = _where(r)
        reason = str(r.get("reason") or "no reason recorded").strip().replace("\n", " ")
        extra = ""
        if r.get("t_reached") is not None:
            extra = f" (reached t = {fmt_g(r['t_reached'], 4)}"
            if r.get("steps_reached") is not None:
                extra += f" after {fmt_int(r['steps_reached'])} steps"
            if r.get("wall_until_failure_s") is not None:
                extra += f", {fmt_s(r['wall_until_failure_s'])} s"
            extra += ")"
        lines.append(f"- **{s}**{' (' + where + ')' if where else ''}: {reason}{extra}")
    return lines


def _section(title: str, recs: list[dict], body) -> list[str]:
    """A case section: 'not run' without records, else the body's table and the problems."""
    lines = [f"### {title}", ""]
    if not recs:
        return lines + ["not run", ""]
    table = body(recs) if _ok(recs) else []
    if table:
        lines += table + [""]
    probs = _problems(recs)
    if probs:
        lines += probs + [""]
    return lines


# ---------------------------------------------------------------------------------------
# per-case tables
# ---------------------------------------------------------------------------------------

_DENSITY_ORDER = {"density_h_kernel": 0, "NeutralHydro.density": 1}


def _density_table(recs) -> list[str]:
    ok = sorted(_ok(recs), key=lambda r: (_DENSITY_ORDER.get(r.get("variant"), 9), str(r.get("variant")),
                                          _int(r.get("n")) or 0, _int(r.get("threads")) or 0))
    rows = []
    for r in ok:
        ns, walks = _ns(r), _walks(r)
        rows.append((fmt_n(r.get("n")), r.get("threads", "-"), f"`{r.get('variant', '-')}`", fmt_ns(ns),
                     fmt_ns(_ns_min(r)), fmt_pairs(r.get("pairs_per_s")), fmt_ratio(r.get("newton_iterations_mean")),
                     fmt_ratio(walks), fmt_ns(ns / walks if ns is not None and walks else None)))
    return (["One density sweep (h-rho Halley iteration, grad-h, div v). Walks = neighbour "
             "walks (kernel sums) per particle; ns/walk = ns/particle / walks.", ""]
            + _table(("N", "threads", "variant", "ns/particle (median)", "ns/particle (min)", "pairs/s",
                      "h iterations", "walks/particle", "ns/walk"), rows))


def _c_walks(results, r: dict):
    """Walks per particle of the C sweep: its own key, else the Numba kernel's at the same N
    (the C code takes the same iterations: ``newton_iterations_equal``)."""
    w = _walks(r)
    if w is not None:
        return w
    same = _ok(_records(results, "density"), variant="density_h_kernel", n=r.get("n"))
    same.sort(key=lambda x: _int(x.get("threads")) or 0)
    for d in same:
        if _walks(d) is not None:
            return _walks(d)
    return None


def _max_diff(r: dict):
    d = r.get("max_rel_diff")
    if isinstance(d, dict):
        vals = [_num(v) for v in d.values() if _num(v) is not None]
        return max(vals) if vals else None
    return _num(d)


def _thread_ratios(r: dict) -> str:
    out = []
    for k, v in r.items():
        m = re.fullmatch(r"numba_over_c_(\d+)threads", k)
        if m and _num(v) is not None:
            out.append(f"{fmt_ratio(v)} ({m.group(1)} threads)")
    return ", ".join(out) or "-"


def _c_reference_table(recs, results=None) -> list[str]:
    rows = []
    for r in _ok(recs):
        ns = _ns(r)
        walks = _c_walks(results, r)
        d = r.get("max_rel_diff")
        diff = fmt_g(_max_diff(r), 2)
        if isinstance(d, dict) and d:
            worst = max(d, key=lambda k: _num(d[k]) or -1)
            diff += f" ({worst})"
        rows.append((fmt_n(r.get("n")), fmt_ns(ns), fmt_ns(ns / walks if ns is not None and walks else None),
                     fmt_ratio(r.get("numba_over_c_1thread")), fmt_ratio(r.get("numba_over_c_1thread_min")),
                     fmt_pairs(r.get("pairs_per_s")), fmt_pairs(r.get("numba_pairs_per_s_1thread")),
                     _thread_ratios(r), diff))
    compilers = sorted({f"{r.get('compiler_version') or r.get('compiler')} {' '.join(r.get('cflags') or [])}".strip()
                        for r in _ok(recs) if r.get("compiler_version") or r.get("compiler")})
    head = (["The density sweep as plain serial C (`benchmarks/cref/density.c`) on the same particles; "
             "Numba/C = wall-time ratio of the Numba kernel (1 thread) to C, from the medians and from "
             "the fastest samples."] + ([f"Compiler: {', '.join(compilers)}."] if compilers else []) + [""])
    return head + _table(("N", "C ns/particle", "C ns/walk", "Numba/C 1 thread (median)",
                          "Numba/C 1 thread (min-of-samples)", "C pairs/s", "Numba pairs/s (1 thread)",
                          "Numba/C more threads", "max rel diff"), rows)


def _speedups(recs) -> dict:
    """``{(n, threads): ns(1 thread) / ns(threads)}`` for threads > 1."""
    by = _by_n_threads(recs)
    out = {}
    for (n, t), r in by.items():
        base = by.get((n, 1))
        if t and t > 1 and base is not None:
            a, b = _ns(base), _ns(r)
            if a is not None and b:
                out[(n, t)] = a / b
    return out


def _step_table(recs) -> list[str]:
    sp = _speedups(recs)
    by = _by_n_threads(recs)
    with_rounds = any(_full_core(r) is not None for r in by.values())
    rows = []
    for (n, t), r in sorted(by.items(), key=lambda kv: (kv[0][0] or 0, kv[0][1] or 0)):
        row = (fmt_n(n), t if t is not None else "-",
               fmt_g(_num(r.get("wall_s")) * 1e3 if _num(r.get("wall_s")) is not None else None, 4),
               fmt_ns(_ns(r)), fmt_ns(_ns_min(r)),
               fmt_ratio(sp.get((n, t))) if t and t > 1 else "-")
        if with_rounds:
            f = _full_core(r)
            row += ((f"{fmt_ratio(f[2])} ({f[0]} of {f[1]})" if f[2] is not None else f"- (0 of {f[1]})")
                    if f is not None else "-",)
        rows.append(row)
    head = ("N", "threads", "wall/step (ms, median)", "ns/particle-step (median)",
            "ns/particle-step (min)", "speedup vs 1 thread")
    if with_rounds:
        head += ("speedup in full-core rounds (rounds)",)
    return _table(head, rows)


def _probe_text(r: dict) -> str:
    """``compute 1.97, memory 1.45``: the record's probe speedups (empty if none)."""
    got = r.get("host_probe_speedups")
    if not isinstance(got, dict):
        return ""
    return ", ".join(f"{k} {fmt_ratio(_num(v))}" for k, v in got.items() if _num(v) is not None)


def _probe_lines(recs) -> list[str]:
    """The probes' speedups in the minutes of these records, if measured."""
    by_t = {_int(r.get("threads")): _probe_text(r) for r in _ok(recs) if _probe_text(r)}
    if not by_t:
        return []
    shown = "; ".join(f"{t} threads: {text}" for t, text in sorted(by_t.items()))
    fractions = {_num(r.get("full_core_fraction")) for r in _ok(recs)} - {None}
    rounds = ("" if not fractions else " A *full-core round* is a round of blocks that the "
              "throughput probe opened and closed with a speedup of at least "
              f"{fmt_g(min(fractions))} per thread.")
    return ["", f"Host probes, timed in the same interleaved blocks as these steps, speedup over 1 "
            f"thread ({shown}): `compute`, chains of dependent multiply-adds with no memory "
            "traffic, reaches the thread count unless the host takes a vCPU away; `throughput`, "
            "independent vectorised multiply-adds that keep a core's floating-point pipes busy, "
            "also falls when two vCPUs are the two hardware threads of one core; `memory`, the "
            "STREAM triad over arrays larger than the L3 cache, falls when other tenants load the "
            "shared cache and memory." + rounds]


def _hydro_table(recs) -> list[str]:
    return (["One `Simulation.step()` of a periodic uniform box (soundwave, 1% jitter).", ""]
            + _step_table(recs) + _probe_lines(recs))


def _twofluid_table(recs) -> list[str]:
    return (["One `Simulation.step()` of `configs/seed_paper.toml`, N = neutrals + ions "
             "(half each).", ""] + _step_table(recs) + _probe_lines(recs))


def _startup_table(recs) -> list[str]:
    rows = []
    for r in _ok(recs):
        samples = r.get("samples_s")
        samples = ", ".join(fmt_s(s) for s in samples) if isinstance(samples, list) else "-"
        rows.append((r.get("variant", "-"), fmt_s(r.get("wall_s")), samples, fmt_s(r.get("compile_s")),
                     fmt_s(r.get("warm_overhead_s")), fmt_s(r.get("import_s"))))
    cfg = next((r.get("config") for r in _ok(recs) if r.get("config")), None)
    return ([f"`python -m slabsph.cli run` of a tiny Sod tube{' (' + cfg + ')' if cfg else ''} in a fresh "
             "interpreter; compile = cold - warm, overhead = the warm wall time.", ""]
            + _table(("variant", "wall s (median)", "samples s", "compile s", "warm overhead s", "import s"), rows))


def _memory_table(recs) -> list[str]:
    rows = []
    for r in _ok(recs):
        peak, base = _num(r.get("peak_rss_bytes")), _num(r.get("baseline_rss_bytes"))
        rows.append((r.get("variant", "-"), fmt_n(r.get("n")), r.get("threads", "-"),
                     f"{_num(r['bytes_per_particle']):.0f}" if _num(r.get("bytes_per_particle")) is not None else "-",
                     f"{_num(r['marginal_bytes_per_particle']):.0f}"
                     if _num(r.get("marginal_bytes_per_particle")) is not None else "-",
                     f"{peak / 2**20:.0f}" if peak is not None else "-",
                     f"{base / 2**20:.0f}" if base is not None else "-", r.get("peak_source", "-")))
    return (["Peak resident memory of set-up + one step in a fresh interpreter minus an idle one "
             "that imported slabsph, per particle; marginal = against the same run at small N.", ""]
            + _table(("variant", "N", "threads", "B/particle", "marginal B/particle", "peak MiB",
                      "baseline MiB", "peak from"), rows))


def _seed_parts(results) -> dict:
    """The seed_run records: ``run`` (as configured), ``run_failed``, ``alfven`` (extrapolated)."""
    recs = _records(results, "seed_run")
    out = {"run": None, "run_failed": None, "alfven": None}
    for r in recs:
        if r.get("extrapolated"):
            if _status(r) == "ok" and out["alfven"] is None:
                out["alfven"] = r
        elif _status(r) == "ok":
            out["run"] = out["run"] or r
        elif _status(r) in ("error", "failed") and "variant" in r:
            out["run_failed"] = out["run_failed"] or r
    return out


_EXPLICIT_STEPS = re.compile(r"explicit")
_NOT_STEPS = re.compile(r"(^|_)dt|wall|ratio|_over_|_s$|basis|note")


def ad_explicit_estimate(results):
    """``(explicit ambipolar-diffusion step count, where it came from)`` or None.

    Looked for, in the seed_run records: a number under a key naming both "explicit" and
    "step" (e.g. ``ad_explicit_steps``, ``steps_explicit_ad``), or a record whose variant or
    ``ad_integrator`` says "explicit" (its ``steps``). No record of the suite has it yet.
    """
    for r in _ok(_records(results, "seed_run")):
        for k, v in r.items():
            if _EXPLICIT_STEPS.search(k) and "step" in k and not _NOT_STEPS.search(k) and _num(v):
                return _num(v), f"`{k}` of the seed_run record {r.get('variant', '')}".strip()
    for r in _ok(_records(results, "seed_run")):
        label = f"{r.get('variant', '')} {r.get('ad_integrator', '')}"
        if "explicit" in label.lower() and _num(r.get("steps")):
            return _num(r["steps"]), f"`steps` of the seed_run record {r.get('variant', '')}"
    return None


def _seed_table(recs, results=None) -> list[str]:
    rows = []
    for r in recs:
        s = _status(r)
        extrap = bool(r.get("extrapolated"))
        wall = fmt_s(r.get("wall_s")) if s == "ok" else "-"
        if extrap and wall != "-":
            wall = f"≈ {wall} (extrapolated)"
        steps = fmt_int(r.get("steps")) if s == "ok" else "-"
        if extrap and steps != "-":
            steps = f"≈ {steps}"
        warm = fmt_s(r.get("warmup_s")) if _num(r.get("warmup_s")) is not None else "-"
        rows.append((r.get("variant", "-"), s, fmt_n(r.get("n")), r.get("threads", "-"), wall, steps,
                     fmt_g(r.get("mean_dt"), 3), fmt_g(r.get("t_end"), 4), warm))
    lines = (["`configs/seed_paper.toml` end to end, and (extrapolated) the step count and wall time "
              "the paper's eq. (33) criteria (ion Alfvén speed) would need. Each timed run "
              "follows an untimed warm-up of its integrator to t = 0.2 (warm-up s: its wall "
              "time, with the compiling of the kernels the step cases did not use).", ""]
             + _table(("variant", "status", "N", "threads", "wall s", "steps", "mean dt", "t_end",
                       "warm-up s"), rows) + [""])
    parts = _seed_parts(results if results is not None else recs)
    run, alf = parts["run"], parts["alfven"]
    if alf is not None:
        line = (f"- Ion-Alfvén (eq. 33) step estimate: ≈ {fmt_int(alf.get('steps'))} steps, "
                f"≈ {fmt_s(alf.get('wall_s'))} s")
        if alf.get("interval_steps") is not None:
            line += f" (from the first {fmt_int(alf['interval_steps'])} steps)"
        ratio, basis = _alfven_ratio(parts)
        if ratio is not None:
            line += f"; ratio to the steps taken ≈ {fmt_g(ratio, 3)} ({basis})"
        lines.append(line)
    else:
        lines.append("- Ion-Alfvén (eq. 33) step estimate: not measured")
    est = ad_explicit_estimate(results if results is not None else recs)
    if est is not None:
        line = f"- Explicit ambipolar-diffusion step estimate: ≈ {fmt_int(est[0])} steps ({est[1]})"
        if run is not None and _num(run.get("steps")):
            line += f"; / steps taken = {fmt_g(est[0] / _num(run['steps']), 3)}"
        lines.append(line)
    else:
        lines.append("- Explicit ambipolar-diffusion step estimate: not measured (no record has it)")
    return lines


def _alfven_ratio(parts):
    """(ion-Alfven steps / steps taken, basis) or (None, why)."""
    run, alf = parts["run"], parts["alfven"]
    if alf is None:
        return None, "no extrapolated eq. (33) record"
    if run is not None and _num(run.get("steps")) and _num(alf.get("steps")):
        return _num(alf["steps"]) / _num(run["steps"]), "the full run's step count"
    r = _num(alf.get("dt_ratio_default_over_paper"))
    if r is not None:
        return r, (f"mean dt ratio over the first {fmt_int(alf.get('interval_steps'))} steps; "
                   "the run as configured did not finish")
    return None, "the run as configured did not finish"


# ---------------------------------------------------------------------------------------
# targets
# ---------------------------------------------------------------------------------------

def _target(tid, text, measured, value, passed, complete=True, note="", host_limited=False) -> dict:
    if measured is None and passed is None:
        status = "not measured"
    elif not passed:
        status = "FAIL"
    elif host_limited:
        status = "host-limited"
    elif not complete:
        status = "incomplete"
    else:
        status = "PASS"
    return {"id": tid, "target": text, "measured": measured, "value": value, "status": status, "note": note}


def _missing(want, have) -> str:
    miss = [n for n in want if n not in have]
    return ("not measured at N = " + ", ".join(fmt_n(n) for n in miss)) if miss else ""


def _worst_ns_target(tid, text, recs, limit, sizes):
    ok = {n: _ns(r) for (n, t), r in _by_n_threads(recs).items() if t == 1 and n and n >= sizes[0] and _ns(r)}
    if not ok:
        return _target(tid, text, None, "-", None, note="no 1-thread record at N >= " + fmt_n(sizes[0]))
    n_worst = max(ok, key=ok.get)
    v = ok[n_worst]
    return _target(tid, text, v, f"{fmt_ns(v)} ns (worst: N = {fmt_n(n_worst)})", v <= limit,
                   complete=all(n in ok for n in sizes), note=_missing(sizes, ok))


def _full_core(r: dict):
    """``(full, of, speedup)`` of a multi-thread step record's full-core rounds, or None
    without them (records from before the throughput probe, or without 1 thread)."""
    rounds = r.get("host_full_core_rounds")
    if not isinstance(rounds, (list, tuple)) or len(rounds) != 2:
        return None
    return _int(rounds[0]), _int(rounds[1]), _num(r.get("speedup_full_core_rounds"))


def _speedup_target(tid, text, recs, sizes, rounds_min=FULL_CORE_ROUNDS_MIN):
    """The 2-thread speedup at every N of ``sizes``. Where the records have them, it is
    judged on the full-core rounds (those in which the throughput probe, timed at the start
    and end of the round, showed each thread a core of its own): the target is about two
    cores, and in the other rounds a perfectly parallel loop falls short of it too. With
    fewer than ``rounds_min`` such rounds at some N, and no failure elsewhere, the status is
    "host-limited". The speedup over all rounds, that of the fastest samples and the
    probes' are shown either way."""
    sp = {n: s for (n, t), s in _speedups(recs).items() if t == 2 and n and n >= sizes[0]}
    if not sp:
        return _target(tid, text, None, "-", None, note=f"no 1- and 2-thread pair at N >= {fmt_n(sizes[0])}")
    by = _by_n_threads(recs)
    full = {n: _full_core(by[n, 2]) for n in sp}
    scored, limited = {}, []       # the speedup that decides, by N; the N with too few rounds
    for n, f in full.items():
        if f is None:              # (no probe in the run: all its rounds)
            scored[n] = sp[n]
        elif f[0] is not None and f[0] >= rounds_min and f[2] is not None:
            scored[n] = f[2]
        else:
            limited.append(n)
    n_worst = min(scored, key=scored.get) if scored else min(sp, key=sp.get)
    v = scored.get(n_worst)
    f = full[n_worst]
    if f is None:
        shown = f"{fmt_ratio(sp[n_worst])} (worst: N = {fmt_n(n_worst)})"
    elif v is not None:
        shown = (f"{fmt_ratio(v)} in the full-core rounds (worst: N = {fmt_n(n_worst)}, "
                 f"{f[0]} of {f[1]} rounds), all rounds {fmt_ratio(sp[n_worst])}")
    else:
        shown = f"{fmt_ratio(sp[n_worst])} in all rounds (worst: N = {fmt_n(n_worst)})"
    # the same ratio of the fastest samples (the status ignores it)
    fast = [_ns_min(by[n_worst, t]) for t in (1, 2)]
    if all(fast):
        shown += f", min-of-samples {fmt_ratio(fast[0] / fast[1])}"
    notes = [_missing(sizes, sp)]
    if limited:
        notes.append("host-limited: the throughput probe showed each thread a core of its own in "
                     + ", ".join(f"{full[n][0]} of {full[n][1]} rounds at N = {fmt_n(n)}" for n in limited)
                     + f" (fewer than {rounds_min}); all rounds "
                     + ", ".join(f"{fmt_ratio(sp[n])}" for n in limited))
    probes = _probe_text(by[n_worst, 2])
    if probes:
        notes.append(f"host probes {probes}")
    measured = v if v is not None else sp[n_worst]
    return _target(tid, text, measured, shown, (v is None or v >= SPEEDUP_MIN),
                   complete=all(n in sp for n in sizes), note="; ".join(x for x in notes if x),
                   host_limited=bool(limited))


def _flat_target(tid, text, recs, sizes):
    ok = {n: _ns(r) for (n, t), r in _by_n_threads(recs).items()
          if t == 1 and n and sizes[0] <= n <= sizes[-1] and _ns(r)}
    if len(ok) < 2:
        return _target(tid, text, None, "-", None,
                       note=f"needs 1-thread records at >= 2 N in {fmt_n(sizes[0])}..{fmt_n(sizes[-1])}"
                       + (f" (only N = {', '.join(fmt_n(n) for n in sorted(ok))})" if ok else ""))
    v = max(ok.values()) / min(ok.values())
    return _target(tid, text, v, f"{fmt_ratio(v)} ({fmt_ns(min(ok.values()))}..{fmt_ns(max(ok.values()))} ns)",
                   v <= FLAT_MAX, complete=all(n in ok for n in sizes), note=_missing(sizes, ok))


def targets(results) -> list[dict]:
    """The issue's targets, each ``{"id", "target", "measured", "value", "status", "note"}``.

    ``status``: ``PASS``, ``FAIL``, ``not measured`` (no record has the value), ``host-limited``
    (a speedup judged on too few full-core rounds, :func:`_speedup_target`) or ``incomplete``
    (passes on the sizes measured, but some the target covers were not run, e.g. ``--quick``).
    ``measured`` is the number compared with the target (None if not measured).
    """
    doc = _doc(results)
    hydro, two = _records(doc, "hydro_step"), _records(doc, "twofluid_step")
    out = [_worst_ns_target("hydro_ns", f"hydro_step <= {HYDRO_NS_MAX:g} ns/particle-step, 1 thread, "
                            "every N >= 1e4", hydro, HYDRO_NS_MAX, HYDRO_SIZES)]

    # density vs C: the Numba/C wall-time ratio at 1 thread (the same pairs, so the pairs/s ratio)
    text = (f"density within {DENSITY_OVER_C_MAX:g}x of the C reference in pairs/s at N = 1e5 "
            "(Numba/C time, 1 thread)")
    cref = [r for r in _ok(_records(doc, "c_reference")) if _num(r.get("numba_over_c_1thread")) is not None]
    if cref:
        cref.sort(key=lambda r: (_int(r.get("n")) != 100_000, -(_int(r.get("n")) or 0)))
        r = cref[0]
        v = _num(r["numba_over_c_1thread"])
        vmin = _num(r.get("numba_over_c_1thread_min"))
        val = f"{fmt_ratio(v)}" + (f" (min-of-samples {fmt_ratio(vmin)})" if vmin is not None else "")
        at = _int(r.get("n"))
        out.append(_target("density_vs_c", text, v, val, v <= DENSITY_OVER_C_MAX, complete=at == 100_000,
                           note="" if at == 100_000 else f"measured at N = {fmt_n(at)}"))
    else:
        why = next((str(r.get("reason")) for r in _records(doc, "c_reference") if r.get("reason")), "not run")
        out.append(_target("density_vs_c", text, None, "-", None, note=why))

    text = f"twofluid_step <= {TWOFLUID_NS_MAX:g} ns/particle-step at N = 1e4, 1 thread"
    r = _by_n_threads(two).get((10_000, 1))
    if r is not None and _ns(r) is not None:
        out.append(_target("twofluid_ns", text, _ns(r), f"{fmt_ns(_ns(r))} ns", _ns(r) <= TWOFLUID_NS_MAX))
    else:
        out.append(_target("twofluid_ns", text, None, "-", None, note=_why_missing(two)))

    rounds_min = max(1, _int((doc.get("settings") or {}).get("full_core_rounds")) or FULL_CORE_ROUNDS_MIN)
    out.append(_speedup_target("hydro_speedup", f"hydro_step 2-thread speedup >= {SPEEDUP_MIN:g}, every N >= 1e5",
                               hydro, HYDRO_SIZES[1:], rounds_min))
    out.append(_speedup_target("twofluid_speedup", f"twofluid_step 2-thread speedup >= {SPEEDUP_MIN:g}, "
                               "every N >= 1e5", two, TWOFLUID_SIZES[1:], rounds_min))
    out.append(_flat_target("hydro_flat", "hydro_step cost flat within 10% from N = 1e4 to 1e6 "
                            "(1 thread, max/min ns)", hydro, HYDRO_SIZES))
    out.append(_flat_target("twofluid_flat", "twofluid_step cost flat within 10% from N = 1e4 to 1e5 "
                            "(1 thread, max/min ns)", two, TWOFLUID_SIZES))

    mem = [r for r in _ok(_records(doc, "memory")) if _num(r.get("bytes_per_particle")) is not None]
    text = f"peak memory <= {MEMORY_MAX:g} B/particle"
    for r in mem:
        v = _num(r["bytes_per_particle"])
        out.append(_target("memory", f"{text}: {r.get('variant', 'memory')}", v,
                           f"{v:.0f} B/particle (N = {fmt_n(r.get('n'))})", v <= MEMORY_MAX))
    if not mem:
        out.append(_target("memory", text, None, "-", None, note=_why_missing(_records(doc, "memory"))))

    text = f"warm start overhead < {WARM_START_MAX:g} s"
    warm = [r for r in _ok(_records(doc, "startup")) if _num(r.get("warm_overhead_s")) is not None]
    if warm:
        v = _num(warm[0]["warm_overhead_s"])
        out.append(_target("warm_start", text, v, f"{fmt_s(v)} s", v < WARM_START_MAX))
    else:
        out.append(_target("warm_start", text, None, "-", None, note=_why_missing(_records(doc, "startup"))))

    out += _seed_targets(doc)
    return out


def _why_missing(recs) -> str:
    if not recs:
        return "not run"
    reasons = sorted({str(r.get("reason")) for r in recs if _status(r) != "ok" and r.get("reason")})
    return "; ".join(reasons) if reasons else "no record at the target's N and threads"


def _seed_targets(doc) -> list[dict]:
    parts = _seed_parts(doc)
    run, failed_run = parts["run"], parts["run_failed"]
    recs = _records(doc, "seed_run")
    out = []
    text = f"seed run < {SEED_WALL_MAX:g} s"
    if run is not None and _num(run.get("wall_s")) is not None:
        v = _num(run["wall_s"])
        out.append(_target("seed_wall", text, v, f"{fmt_s(v)} s ({fmt_int(run.get('steps'))} steps)",
                           v < SEED_WALL_MAX))
    elif failed_run is not None:
        out.append({"id": "seed_wall", "target": text, "measured": None, "value": "run failed",
                    "status": "FAIL", "note": str(failed_run.get("reason", ""))})
    else:
        out.append(_target("seed_wall", text, None, "-", None, note=_why_missing(recs)))

    text = f"seed run takes >= {SEED_ALFVEN_MIN:g}x fewer steps than the ion-Alfvén (eq. 33) estimate"
    ratio, basis = _alfven_ratio(parts)
    if ratio is not None:
        out.append(_target("seed_vs_alfven", text, ratio, f"{fmt_g(ratio, 3)}x", ratio >= SEED_ALFVEN_MIN,
                           complete=run is not None, note=basis))
    else:
        out.append(_target("seed_vs_alfven", text, None, "-", None,
                           note=basis if recs else "not run"))

    text = f"with sts >= {SEED_STS_MIN:g}x fewer steps than the explicit ambipolar-diffusion limit"
    est = ad_explicit_estimate(doc)
    if est is not None and run is not None and _num(run.get("steps")):
        v = est[0] / _num(run["steps"])
        out.append(_target("seed_sts", text, v, f"{fmt_g(v, 3)}x", v >= SEED_STS_MIN, note=est[1]))
    else:
        note = ("no record has the explicit AD step count" if est is None
                else "the run as configured did not finish")
        out.append(_target("seed_sts", text, None, "-", None, note=note))
    return out


def _targets_table(tlist) -> list[str]:
    rows = [(t["target"], t["value"], f"**{t['status']}**" if t["status"] in ("PASS", "FAIL") else t["status"],
             t["note"] or "") for t in tlist]
    counts = {}
    for t in tlist:
        counts[t["status"]] = counts.get(t["status"], 0) + 1
    summary = ", ".join(f"{counts[s]} {s}" for s in ("PASS", "FAIL", "host-limited", "incomplete",
                                                    "not measured") if s in counts)
    return ([f"{summary}. *incomplete*: passes on the sizes measured, but not all the target's sizes "
             "were run. *host-limited*: a speedup that fails in none of the rounds in which the host "
             f"gave each thread a core of its own, but had fewer than {FULL_CORE_ROUNDS_MIN} such "
             "rounds."] + [""] + _table(("target", "measured", "status", "note"), rows))


# ---------------------------------------------------------------------------------------
# comparison with other codes
# ---------------------------------------------------------------------------------------

def _density_per_walk(doc, n):
    for r in _ok(_records(doc, "density"), variant="density_h_kernel", n=n, threads=1):
        ns, w = _ns(r), _walks(r)
        if ns is not None and w:
            return ns / w
    return None


def _c_per_walk(doc):
    """(C ns per walk, N) of the c_reference record, or (None, None)."""
    for r in _ok(_records(doc, "c_reference")):
        ns, w = _ns(r), _c_walks(doc, r)
        if ns is not None and w:
            return ns / w, _int(r.get("n"))
    return None, None


def _vs(ours, lo, hi) -> str:
    if ours is None:
        return "-"
    if lo == hi:
        return f"{fmt_ns(ours)} ({ours / lo:.2g}×)"
    return f"{fmt_ns(ours)} ({ours / hi:.2g}–{ours / lo:.2g}×)"


def _comparison_table(doc) -> list[str]:
    hydro = _by_n_threads(_records(doc, "hydro_step"))
    step = {n: _ns(hydro[(n, 1)]) if (n, 1) in hydro else None for n in (10_000, 100_000)}
    walk = {n: _density_per_walk(doc, n) for n in (10_000, 100_000)}
    rows = []
    for what, lo, hi, kind in REFERENCES:
        ours = step if kind == "step" else walk
        ref = f"{lo:g}" if lo == hi else f"{lo:g}–{hi:g}"
        mine = ("hydro_step, ns/particle-step" if kind == "step"
                else "density_h_kernel, ns/particle per neighbour walk")
        rows.append((what, ref, mine, _vs(ours[10_000], lo, hi), _vs(ours[100_000], lo, hi)))
    c_walk, c_n = _c_per_walk(doc)
    if c_walk is not None:
        rows.append((f"this machine's C reference (`cref/density.c`, N = {fmt_n(c_n)}), per walk",
                     fmt_ns(c_walk), "density_h_kernel, ns/particle per neighbour walk",
                     _vs(walk[10_000], c_walk, c_walk), _vs(walk[100_000], c_walk, c_walk)))
    return (["The reference points are the issue's (other codes, other machines): an order of "
             "magnitude only. slabsph at 1 thread; in brackets slabsph / reference (< 1: faster).", ""]
            + _table(("reference", "reference ns", "slabsph measure", "slabsph N = 1e4", "slabsph N = 1e5"), rows))


# ---------------------------------------------------------------------------------------
# the markdown
# ---------------------------------------------------------------------------------------

def machine_line(results) -> str:
    doc = _doc(results)
    m = doc.get("machine") or {}
    bits = []
    cpu = m.get("cpu_model") or "unknown CPU"
    cores = m.get("cores")
    usable = m.get("cores_usable")
    core_txt = f"{cores} cores" if cores is not None else "? cores"
    if usable is not None and usable != cores:
        core_txt += f" ({usable} usable)"
    bits.append(f"{cpu}, {core_txt}")
    for key, label in (("python", "Python"), ("numpy", "numpy"), ("numba", "numba")):
        bits.append(f"{label} {m.get(key) or '?'}")
    layer = m.get("numba_threading_layer")
    if layer:
        bits[-1] += f" ({layer} threading layer)"
    rev = m.get("git_revision")
    bits.append(f"git {str(rev)[:12]}" if rev else "git revision unknown")
    bits.append(str(doc.get("created_utc") or "date unknown"))
    la0, la1 = m.get("load_average_start"), m.get("load_average_end")
    if la0 or la1:
        f = (lambda la: "/".join(f"{x:.2f}" for x in la) if isinstance(la, list) else "?")
        bits.append(f"load average {f(la0)} at the start, {f(la1)} at the end (1/5/15 min)")
    return "**Machine:** " + ", ".join(bits) + "."


def _load_warning(doc) -> str | None:
    m = doc.get("machine") or {}
    cores = m.get("cores_usable") or m.get("cores") or 1
    loads = [la[0] for la in (m.get("load_average_start"), m.get("load_average_end"))
             if isinstance(la, list) and la and _num(la[0]) is not None]
    if loads and max(loads) > 0.5 * cores:
        return (f"**Warning:** load average up to {max(loads):.2f} on {cores} cores during the run: other "
                "processes competed for the CPU, so the timings (the multi-thread ones in particular) "
                "are pessimistic.")
    return None


def render_markdown(results, source: str | None = None, figure: str | None = None) -> str:
    """The generated part of ``docs/performance.md`` (without the markers).

    ``source`` names the results file, ``figure`` is the figure's path relative to the
    document (an image link is added when given).
    """
    doc = _doc(results)
    lines = [f"<!-- generated by `python -m benchmarks.report`{' from ' + source if source else ''}: "
             "edits between the markers are overwritten -->", ""]
    run_kind = "`--quick` run" if doc.get("quick") else "full suite"
    cmd = doc.get("command")
    head = f"Results of the {run_kind}" + (f" (`{source}`)" if source else "")
    if isinstance(cmd, list) and cmd:
        head += f", command `{' '.join(['python'] + [str(c) for c in cmd[1:]])}`"
    settings = doc.get("settings") or {}
    if settings.get("threads"):
        head += f", threads {settings['threads']}"
    if _num(doc.get("total_wall_s")) is not None:
        head += f", {fmt_s(doc['total_wall_s'])} s in all"
    lines += [head + ".", "", machine_line(doc), ""]
    if doc.get("schema") not in (None, SCHEMA):
        lines += [f"**Note:** results schema {doc.get('schema')!r}; this report reads schema {SCHEMA}.", ""]
    warn = _load_warning(doc)
    if warn:
        lines += [warn, ""]
    if doc.get("quick"):
        lines += ["**Note:** a `--quick` run (N <= 1e4, short repeats, no seed run): the targets at "
                  "larger N are not measured.", ""]

    lines += ["## Targets", ""] + _targets_table(targets(doc)) + [""]
    lines += ["## Comparison with other codes", ""] + _comparison_table(doc) + [""]
    if figure:
        lines += ["## Scaling", "", f"![cost per particle against N]({figure})", ""]
    lines += ["## Results by case", ""]
    bodies = {
        "density": _density_table,
        "c_reference": lambda recs: _c_reference_table(recs, doc),
        "hydro_step": _hydro_table,
        "twofluid_step": _twofluid_table,
        "startup": _startup_table,
        "memory": _memory_table,
        "seed_run": lambda recs: _seed_table(recs, doc),
    }
    for case in CASES:
        lines += _section(f"`{case}`", _records(doc, case), bodies[case])
    others = sorted({str(r.get("case")) for r in _records(doc)} - set(CASES))
    for case in others:
        recs = _records(doc, case)
        lines += _section(f"`{case}` (not known to the report)", recs,
                          lambda rs: _table(("variant", "N", "threads", "ns/particle-step"),
                                            [(r.get("variant", "-"), fmt_n(r.get("n")), r.get("threads", "-"),
                                              fmt_ns(_ns(r))) for r in _ok(rs)]))
    while lines and not lines[-1]:
        lines.pop()
    return "\n".join(lines) + "\n"


DOC_HEADER = """# Performance

Cost of slabsph on one machine: the benchmark suite (`python -m benchmarks`, see
`benchmarks/README.md`) against the performance targets, and against other codes. The
part between the markers is generated by `python -m benchmarks.report`; the text around
it is hand-written and kept when the report is regenerated.

"""

DOC_FOOTER = """

## Discussion

_To be written: what the numbers mean, where the time goes, what is left to do._
"""


def update_document(path, generated: str) -> str:
    """Put ``generated`` between the markers of ``path`` (created if missing); returns the text.

    A file without the markers gets the generated block appended at its end; a file with
    only one of them, or with them in the wrong order, is an error (nothing is written).
    """
    path = Path(path)
    block = f"{BEGIN}\n{generated.rstrip()}\n{END}"
    if not path.exists():
        text = DOC_HEADER + block + DOC_FOOTER
    else:
        old = path.read_text()
        i, j = old.find(BEGIN), old.find(END)
        if i < 0 and j < 0:
            text = old.rstrip("\n") + "\n\n" + block + "\n"
        elif i < 0 or j < 0 or j < i or old.count(BEGIN) > 1 or old.count(END) > 1:
            raise ValueError(f"{path}: expected one {BEGIN} followed by one {END}")
        else:
            text = old[:i] + block + old[j + len(END):]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)
    return text


# ---------------------------------------------------------------------------------------
# the figure
# ---------------------------------------------------------------------------------------

def _series(recs, threads, variant=None):
    pts = []
    for (n, t), r in _by_n_threads([r for r in recs if variant is None or r.get("variant") == variant]).items():
        if t == threads and n and _ns(r):
            pts.append((n, _ns(r)))
    return sorted(pts)


def plot_scaling(results, path, dpi: int = 150):
    """Log-log ns per particle(-step) against N; writes ``path`` (PNG) and returns it."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    doc = _doc(results)
    fig = Figure(figsize=(10.5, 6.0))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ys = []
    styles = [
        ("hydro_step", 1, None, "hydro_step, 1 thread", dict(color="tab:blue", marker="o")),
        ("hydro_step", 2, None, "hydro_step, 2 threads", dict(color="tab:cyan", marker="s", mfc="none")),
        ("twofluid_step", 1, None, "twofluid_step, 1 thread", dict(color="tab:red", marker="^")),
        ("twofluid_step", 2, None, "twofluid_step, 2 threads", dict(color="tab:orange", marker="v", mfc="none")),
        ("density", 1, "density_h_kernel", "density sweep (density_h_kernel), 1 thread, per particle",
         dict(color="tab:green", marker="D")),
    ]
    for case, t, variant, label, st in styles:
        pts = _series(_records(doc, case), t, variant)
        if pts:
            x, y = zip(*pts)
            ax.plot(x, y, ls="-", lw=1.6, ms=7, label=label, **st)
            ys += y
    # the C reference: whole sweep per particle (a point) and per walk (the floor)
    c_walk, c_n = _c_per_walk(doc)
    for r in _ok(_records(doc, "c_reference")):
        if _ns(r) and _int(r.get("n")):
            ax.plot([_int(r["n"])], [_ns(r)], ls="none", marker="*", ms=14, color="black",
                    label=f"C reference sweep, per particle (N = {fmt_n(r['n'])})")
            ys.append(_ns(r))
            break
    if c_walk is not None:
        ax.axhline(c_walk, color="dimgray", lw=1.4, ls="-",
                   label=f"C reference per neighbour walk (measured): {fmt_ns(c_walk)} ns")
        ax.axhspan(min(C_FLOOR_NS, c_walk), max(C_FLOOR_NS, c_walk), color="gray", alpha=0.12, lw=0,
                   label="C floor band: issue's figure to the measured C walk")
        ys.append(c_walk)
    ax.axhline(C_FLOOR_NS, color="black", lw=1.2, ls=":",
               label=f"plain C density loop, 5 neighbours (issue): {C_FLOOR_NS:g} ns per sweep")
    ax.axhline(HYDRO_NS_MAX, color="tab:blue", lw=1.4, ls="--",
               label=f"target: hydro_step {HYDRO_NS_MAX:g} ns/particle-step")
    ax.axhline(TWOFLUID_NS_MAX, color="tab:red", lw=1.4, ls="--",
               label=f"target: twofluid_step {TWOFLUID_NS_MAX:g} ns/particle-step")
    ys += [C_FLOOR_NS, HYDRO_NS_MAX, TWOFLUID_NS_MAX]
    ax.set_xscale("log")
    ax.set_yscale("log")
    ns_all = [n for case in ("hydro_step", "twofluid_step", "density", "c_reference")
              for n in (_int(r.get("n")) for r in _ok(_records(doc, case))) if n]
    if ns_all:
        ax.set_xlim(min(ns_all) / 2, max(ns_all) * 2)
    else:
        ax.set_xlim(5e2, 2e6)
        ax.text(0.5, 0.5, "no timed records", transform=ax.transAxes, ha="center", va="center", fontsize=14)
    ax.set_ylim(min(ys) / 2, max(ys) * 2)
    ax.set_xlabel("N (particles, all species)")
    ax.set_ylabel("wall time per particle per step or sweep [ns]")
    m = doc.get("machine") or {}
    title = "slabsph: cost per particle against N"
    sub = [m.get("cpu_model") or "", f"{m['cores']} cores" if m.get("cores") else "",
           f"git {str(m['git_revision'])[:10]}" if m.get("git_revision") else "",
           str(doc.get("created_utc") or "")[:10], "--quick" if doc.get("quick") else ""]
    sub = ", ".join(s for s in sub if s)
    warn = _load_warning(doc)
    if warn:
        loads = [la[0] for la in (m.get("load_average_start"), m.get("load_average_end")) if isinstance(la, list) and la]
        sub += f"\nload average up to {max(loads):.1f}: multi-thread timings unreliable"
    ax.set_title(title + ("\n" + sub if sub else ""), fontsize=11)
    ax.grid(True, which="major", alpha=0.4)
    ax.grid(True, which="minor", alpha=0.12)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8.5, frameon=False)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path


# ---------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------

def _display(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(REPO))
    except ValueError:
        return str(path)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.report", description=__doc__.split("\n\n")[0])
    p.add_argument("results", nargs="?", default=str(DEFAULT_JSON), metavar="RESULTS.json",
                   help=f"benchmark results (default: {_display(DEFAULT_JSON)})")
    p.add_argument("--out", default=str(DEFAULT_OUT), help=f"markdown document (default: {_display(DEFAULT_OUT)})")
    p.add_argument("--figure", default=str(DEFAULT_FIGURE),
                   help=f"PNG figure (default: {_display(DEFAULT_FIGURE)})")
    p.add_argument("--no-figure", action="store_true", help="do not draw (nor link) the figure")
    args = p.parse_args(sys.argv[1:] if argv is None else argv)

    src = Path(args.results)
    try:
        doc = load_results(src)
    except (OSError, json.JSONDecodeError) as exc:
        print(f"cannot read {src}: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    link = None
    if not args.no_figure:
        fig = plot_scaling(doc, args.figure)
        link = Path(os.path.relpath(Path(fig).resolve(), out.resolve().parent)).as_posix()
        print(f"figure: {fig}")
    text = render_markdown(doc, source=_display(src), figure=link)
    try:
        update_document(out, text)
    except ValueError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    print(f"report: {out}")
    for t in targets(doc):
        print(f"  {t['status']:<12} {t['target']}: {t['value']}" + (f"  [{t['note']}]" if t["note"] else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
