"""Command line of the benchmark suite: ``python -m benchmarks [--quick] [--threads 1,2] [--json FILE]``."""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

from . import SCHEMA_VERSION
from .common import REPO, Settings, failed, log

DEFAULT_JSON = REPO / "benchmarks" / "results" / "latest.json"

#: Every case, in the order they run (the density kernel first: it JIT-loads the core).
CASES = ("density", "c_reference", "hydro_step", "twofluid_step", "memory", "startup", "seed_run")


def _runner(name):
    from . import cases_density, cases_process, cases_steps

    return {
        "density": cases_density.run_density,
        "c_reference": cases_density.run_c_reference,
        "hydro_step": cases_steps.run_hydro_step,
        "twofluid_step": cases_steps.run_twofluid_step,
        "memory": cases_process.run_memory,
        "startup": cases_process.run_startup,
        "seed_run": cases_steps.run_seed_run,
    }[name]


def parse_args(argv):
    p = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__)
    p.add_argument("--quick", action="store_true",
                   help="small N, short repeats, no 1e6 cases and no seed run (under a minute)")
    p.add_argument("--threads", default=None,
                   help="comma-separated Numba thread counts (default: 1 and all available)")
    p.add_argument("--json", default=str(DEFAULT_JSON), metavar="FILE",
                   help=f"where to write the results (default: {DEFAULT_JSON.relative_to(REPO)})")
    p.add_argument("--cases", default=None,
                   help=f"comma-separated subset of: {', '.join(CASES)}")
    p.add_argument("--seed-threads", type=int, default=1,
                   help="Numba threads of the end-to-end seed_run (default 1: the paper's N is small)")
    p.add_argument("--min-time", type=float, default=None,
                   help="seconds each timed case repeats for (default 1, --quick 0.1)")
    return p.parse_args(argv)


def thread_counts(spec: str | None, available: int) -> tuple[list[int], list[str]]:
    notes = []
    if spec is None:
        return sorted({1, available}), notes
    try:
        wanted = [int(x) for x in spec.split(",") if x.strip()]
    except ValueError:
        raise SystemExit(f"--threads {spec!r}: expected comma-separated integers, e.g. 1,2") from None
    if not wanted or min(wanted) < 1:
        raise SystemExit(f"--threads {spec!r}: thread counts must be >= 1")
    kept = []
    for t in wanted:
        if t > available:
            notes.append(f"--threads {t} dropped: Numba has only {available} threads "
                         "(NUMBA_NUM_THREADS)")
        elif t not in kept:
            kept.append(t)
    if not kept:
        raise SystemExit(f"--threads {spec!r}: none is available (NUMBA_NUM_THREADS = {available})")
    return kept, notes


# --------------------------------------------------------------------------------------
# machine description
# --------------------------------------------------------------------------------------

def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.lower().startswith(("model name", "hardware", "cpu model")):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _mem_total() -> int | None:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemTotal:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError):
        pass
    return None


def git_revision() -> str | None:
    try:
        proc = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True,
                              text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return proc.stdout.strip() or None if proc.returncode == 0 else None


def machine_info() -> dict:
    import llvmlite
    import numba
    import numpy

    try:
        import slabsph
        slabsph_version = slabsph.__version__
    except Exception:  # noqa: BLE001
        slabsph_version = None
    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = os.cpu_count()
    try:
        layer = numba.threading_layer()
    except ValueError:  # no parallel region has run yet
        layer = None
    return {
        "cpu_model": _cpu_model(),
        "cores": os.cpu_count(),
        "cores_usable": usable,
        "numba_num_threads": int(numba.config.NUMBA_NUM_THREADS),
        "numba_threading_layer": layer,
        "memory_bytes": _mem_total(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "python_implementation": platform.python_implementation(),
        "numpy": numpy.__version__,
        "numba": numba.__version__,
        "llvmlite": llvmlite.__version__,
        "slabsph": slabsph_version,
        "git_revision": git_revision(),
        "env": {k: os.environ[k] for k in ("NUMBA_NUM_THREADS", "NUMBA_THREADING_LAYER", "NUMBA_CACHE_DIR",
                                           "OMP_NUM_THREADS", "OMP_WAIT_POLICY", "GOMP_SPINCOUNT")
                if k in os.environ},
    }


# --------------------------------------------------------------------------------------
# the table
# --------------------------------------------------------------------------------------

def _fmt_time(s):
    if s is None:
        return "-"
    return f"{s * 1e3:.3f} ms" if s < 1.0 else f"{s:.2f} s"


def _note(r: dict) -> str:
    if r["status"] != "ok":
        return f"{r['status'].upper()}: {r.get('reason', '')}"
    c = r["case"]
    if c == "c_reference":
        s = f"Numba(1T)/C = {r['numba_over_c_1thread']:.2f} (min-of-samples {r['numba_over_c_1thread_min']:.2f})"
        for k in r:
            t = k[len("numba_over_c_"):-len("threads")] if k.endswith("threads") else ""
            if k.startswith("numba_over_c_") and t.isdigit():
                s += f", Numba({t}T)/C = {r[k]:.2f}"
        return s + f"; max rel diff rho {r['max_rel_diff']['rho']:.1e}"
    if c == "memory":
        marg = r.get("marginal_bytes_per_particle")
        return (f"{r['bytes_per_particle']:.0f} B/particle"
                + (f" (marginal {marg:.0f})" if marg is not None else "")
                + f", peak {r['peak_rss_bytes'] / 2**20:.0f} MiB")
    if c == "startup":
        if "compile_s" in r:
            return f"compile {r['compile_s']:.2f} s"
        return f"warm overhead {r['warm_overhead_s']:.2f} s (import {r['import_s']:.2f} s)"
    if c == "seed_run":
        if r.get("extrapolated"):
            return f"EXTRAPOLATED from {r['interval_steps']} steps; dt ratio {r['dt_ratio_default_over_paper']:.3g}"
        return f"t_end {r['t_end']:g}, mean dt {r['mean_dt']:.3g}"
    if c == "density":
        return f"{r.get('newton_iterations_mean', 0):.2f} Newton its"
    return ""


def format_table(results: list[dict]) -> str:
    head = ("case", "variant", "N", "thr", "wall (median)", "steps", "ns/part-step", "pairs/s", "notes")
    rows = []
    for r in results:
        ns = r.get("ns_per_particle_step")
        pps = r.get("pairs_per_s")
        rows.append((r["case"], str(r.get("variant", "")), "-" if r.get("n") is None else str(r["n"]),
                     "-" if r.get("threads") is None else str(r["threads"]), _fmt_time(r.get("wall_s")),
                     "-" if r.get("steps") is None else str(r["steps"]),
                     "-" if ns is None else f"{ns:.1f}", "-" if pps is None else f"{pps:.3g}", _note(r)))
    widths = [max(len(h), *(len(row[k]) for row in rows)) if rows else len(h) for k, h in enumerate(head)]
    widths[-1] = len(head[-1])
    lines = ["  ".join(h.ljust(w) for h, w in zip(head, widths)),
             "  ".join("-" * w for w in widths)]
    for row in rows:
        lines.append("  ".join(c.ljust(w) if k < len(row) - 1 else c for k, (c, w) in enumerate(zip(row, widths))))
    return "\n".join(lines)


# --------------------------------------------------------------------------------------
# main
# --------------------------------------------------------------------------------------

def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    wall0 = time.perf_counter()
    load_start = _loadavg()
    import numba

    threads, notes = thread_counts(args.threads, int(numba.config.NUMBA_NUM_THREADS))
    cases = CASES
    if args.cases:
        cases = tuple(c.strip() for c in args.cases.split(",") if c.strip())
        unknown = [c for c in cases if c not in CASES]
        if unknown:
            raise SystemExit(f"--cases: unknown case(s) {', '.join(unknown)}; known: {', '.join(CASES)}")
    min_time = args.min_time if args.min_time is not None else (0.1 if args.quick else 1.0)
    seed_threads = max(1, min(args.seed_threads, int(numba.config.NUMBA_NUM_THREADS)))
    settings = Settings(quick=args.quick, threads=threads, min_time=min_time, notes=notes,
                        seed_threads=seed_threads)
    for note in notes:
        log(f"note: {note}")
    log(f"slabsph benchmarks ({'quick' if args.quick else 'full'}): threads {threads}, "
        f"each timed case >= {min_time:g} s and >= {settings.min_repeats} samples (median reported)")

    results: list[dict] = []
    case_wall = {}
    for name in cases:
        log(f"[{name}]")
        t0 = time.perf_counter()
        try:
            recs = _runner(name)(settings)
        except Exception as exc:  # noqa: BLE001 - one broken case must not lose the others
            recs = [failed(name, exc)]
        for r in recs:
            if r["status"] == "skipped":
                log(f"  {name}: skipped: {r['reason']}")
            elif r["status"] == "error":
                log(f"  {name}: ERROR: {r['reason']}")
        results.extend(recs)
        case_wall[name] = time.perf_counter() - t0

    doc = {
        "schema": SCHEMA_VERSION,
        "suite": "slabsph benchmarks",
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "command": [sys.executable, "-m", "benchmarks", *(sys.argv[1:] if argv is None else argv)],
        "quick": args.quick,
        "settings": {"threads": threads, "seed_threads": seed_threads, "min_time_s": min_time, "min_repeats": settings.min_repeats,
                     "full_core_rounds": settings.full_core_rounds, "max_rounds_s": settings.max_rounds_s,
                     "cases": list(cases), "notes": notes},
        "machine": {**machine_info(), "load_average_start": load_start, "load_average_end": _loadavg()},
        "results": results,
        "case_wall_s": case_wall,
        "total_wall_s": time.perf_counter() - wall0,
    }
    out = Path(args.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1, default=_json_default) + "\n")
    tmp.replace(out)

    log("")
    log(format_table(results))
    m = doc["machine"]
    log(f"\n{m['cpu_model']}, {m['cores']} cores, Python {m['python']}, numpy {m['numpy']}, "
        f"numba {m['numba']} ({m['numba_threading_layer']}), git {str(m['git_revision'])[:12]}")
    cores = m["cores_usable"] or 1
    busy = max(load_start[0] if load_start else 0.0, (m["load_average_end"] or [0.0])[0])
    if busy > 0.5 * cores:
        log(f"WARNING: load average {busy:.2f} on {cores} cores: other processes competed for the "
            "CPU; multi-thread timings in particular are unreliable")
    log(f"total {doc['total_wall_s']:.1f} s; results in {out}")
    return 1 if any(r["status"] == "error" for r in results) else 0


def _loadavg():
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):
        return None


def _json_default(obj):
    try:
        import numpy as np

        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, np.ndarray):
            return obj.tolist()
    except ImportError:  # pragma: no cover
        pass
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
