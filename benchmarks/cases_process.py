"""Cases that need a fresh interpreter: ``startup`` (Numba cache cold/warm) and ``memory``."""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .common import CONFIGS, REPO, SEED_CONFIG, Settings, failed, log, record, skipped

#: The tiny sod run of the startup case (a reflecting tube, 90 particles, a few steps).
SOD_N = 90
SOD_T_END = 0.005
SUBPROCESS_TIMEOUT = 600


def _env(**extra) -> dict:
    env = dict(os.environ)
    env.update({k: str(v) for k, v in extra.items()})
    return env


def _timed(cmd, env, cwd=REPO) -> tuple[float, subprocess.CompletedProcess]:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True,
                          timeout=SUBPROCESS_TIMEOUT)
    return time.perf_counter() - t0, proc


def _start(cmd, env) -> subprocess.Popen:
    return subprocess.Popen(cmd, env=env, cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _wait(proc: subprocess.Popen) -> subprocess.CompletedProcess:
    """The finished ``proc`` (started by :func:`_start`); killed, and TimeoutExpired
    raised, if it runs past :data:`SUBPROCESS_TIMEOUT`."""
    try:
        stdout, stderr = proc.communicate(timeout=SUBPROCESS_TIMEOUT)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)


def _check(proc, what):
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout or "").strip().splitlines()[-6:]
        raise RuntimeError(f"{what} exited with status {proc.returncode}: " + " | ".join(tail))


def _ev_steps(outdir: Path) -> int | None:
    ev = outdir / "timeseries.ev"
    try:
        lines = [ln for ln in ev.read_text().splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    except OSError:
        return None
    return max(len(lines) - 1, 0)  # one line at t = 0, then one per step (ev_every = 1)


_STARTUP_CONFIG = CONFIGS / "sod.toml"


def _startup_cmd(outdir: Path) -> list[str]:
    return [sys.executable, "-m", "slabsph.cli", "run", str(_STARTUP_CONFIG), "--quiet",
            "--set", f"particles.n_neutral={SOD_N}", "--set", f"run.t_end={SOD_T_END}",
            "--set", f"output.times=[{SOD_T_END}]", "--output", str(outdir)]


def run_startup(settings: Settings) -> list[dict]:
    """Wall time of ``slabsph run`` on the tiny sod config, with a cold Numba cache (a fresh
    cache directory per sample) and with a warm one (the first cold sample's directory).

    ``--quick`` leaves the cold start out (its compile alone is about a minute on 2 cores,
    the whole budget of ``--quick``) and times the warm start against the default cache,
    after one untimed run that fills whatever that cache still lacks."""
    cfg = _STARTUP_CONFIG
    if not cfg.exists():
        return [skipped("startup", f"{cfg} is missing")]
    tmp = Path(tempfile.mkdtemp(prefix="slabsph_startup_"))
    n_cold = 0 if settings.quick else 2
    n_warm = 1 if settings.quick else 3
    n_import = 1 if settings.quick else 3
    try:
        def cli(env: dict, tag: str):
            outdir = tmp / f"out_{tag}"
            wall, proc = _timed(_startup_cmd(outdir), env)
            _check(proc, "slabsph run")
            return wall, _ev_steps(outdir)

        cold, warm, steps = [], [], None
        for k in range(n_cold):
            cache = tmp / f"numba_cache_{k}"
            cache.mkdir()
            wall, steps = cli(_env(NUMBA_CACHE_DIR=cache), f"cold{k}")
            cold.append(wall)
        if n_cold:
            warm_env = _env(NUMBA_CACHE_DIR=tmp / "numba_cache_0")  # everything is cached now
        else:
            warm_env = _env()
            cli(warm_env, "fill")
        for k in range(n_warm):
            wall, steps = cli(warm_env, f"warm{k}")
            warm.append(wall)
        imports = []
        for _ in range(n_import):
            wall, proc = _timed([sys.executable, "-c", "import slabsph, slabsph.cli"], warm_env)
            _check(proc, "python -c 'import slabsph'")
            imports.append(wall)
        warm_s, import_s = statistics.median(warm), statistics.median(imports)
        common = {"config": f"configs/sod.toml with n_neutral={SOD_N}, t_end={SOD_T_END}",
                  "run_steps": steps, "import_s": import_s}
        warm_rec = record("startup", SOD_N, 0, warm_s, 1, variant="warm Numba cache", samples_s=warm,
                          warm_overhead_s=warm_s, warm_minus_import_s=warm_s - import_s, **common)
        if cold:
            cold_s = statistics.median(cold)
            recs = [record("startup", SOD_N, 0, cold_s, 1, variant="cold Numba cache", samples_s=cold,
                           compile_s=cold_s - warm_s, **common), warm_rec]
            summary = f"cold {cold_s:.2f} s, warm {warm_s:.2f} s: compile {cold_s - warm_s:.2f} s, "
        else:
            warm_rec["cache"] = "the default Numba cache, filled by one untimed run"
            recs = [skipped("startup", "--quick: the cold-cache start (about a minute of compiling "
                            "on 2 cores) is measured by the full run only", variant="cold Numba cache"),
                    warm_rec]
            summary = "cold skipped (--quick), "
        for r in recs:
            r["ns_per_particle_step"] = None  # a fixed cost, not a per-particle rate
            r["threads"] = _default_threads()
        log(f"  startup       {summary}warm overhead {warm_s:.2f} s (import alone {import_s:.2f} s)")
        return recs
    except Exception as exc:  # noqa: BLE001
        return [failed("startup", exc)]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _default_threads() -> int:
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)


def _probe_cmd(mode: str, n: int = 0, threads: int = 1) -> list[str]:
    cmd = [sys.executable, "-m", "benchmarks.memprobe", mode]
    if mode != "idle":
        cmd += [str(n), str(threads)]
    return cmd


def _run_probes(jobs: dict) -> dict:
    """Run the memory probes side by side (peak RSS is per process, so they do not disturb
    each other); returns ``{key: (result dict, wall seconds)}`` or an exception per key."""
    procs = {}
    for key, cmd in jobs.items():
        procs[key] = (time.perf_counter(), _start(cmd, _env()))
    out = {}
    for key, (t0, proc) in procs.items():
        try:
            done = _wait(proc)
        except subprocess.TimeoutExpired as exc:
            out[key] = exc
            continue
        wall = time.perf_counter() - t0
        try:
            _check(done, f"memprobe {' '.join(jobs[key][3:])}")
            line = [ln for ln in done.stdout.splitlines() if ln.startswith("{")][-1]
            out[key] = (json.loads(line), wall)
        except Exception as exc:  # noqa: BLE001
            out[key] = exc
    return out


def run_memory(settings: Settings) -> list[dict]:
    """Peak RSS per particle of set-up + one step, hydro at 1e6 and two-fluid at 1e5.

    ``--quick``: both at 1e5 and no small-N reference (no marginal cost).
    """
    threads = max(settings.threads)
    plans = [("hydro", 100_000 if settings.quick else 1_000_000)]
    if SEED_CONFIG.exists():
        plans.append(("twofluid", 100_000))
    n_small = None if settings.quick else 1_000
    jobs = {"idle": _probe_cmd("idle")}
    for mode, n in plans:
        jobs[(mode, n)] = _probe_cmd(mode, n, threads)
        if n_small:
            jobs[(mode, n_small)] = _probe_cmd(mode, n_small, threads)
    res = _run_probes(jobs)
    if isinstance(res["idle"], Exception):
        return [failed("memory", res["idle"])]
    idle = res["idle"][0]
    base = idle["peak_bytes"]
    out = []
    for mode, n in plans:
        variant = "hydro (soundwave box)" if mode == "hydro" else "two-fluid (seed_paper.toml)"
        big = res[(mode, n)]
        if isinstance(big, Exception):
            out.append(failed("memory", big, variant=variant, n=n))
            continue
        big, wall = big
        n_all, peak = big["n"], big["peak_bytes"]
        extra = {}
        small = res.get((mode, n_small)) if n_small else None
        if small is not None and not isinstance(small, Exception):
            extra = {"marginal_bytes_per_particle": (peak - small[0]["peak_bytes"]) / max(n_all - small[0]["n"], 1),
                     "small_n": small[0]["n"], "small_peak_rss_bytes": small[0]["peak_bytes"]}
        rec = record("memory", n_all, threads, wall, 1, variant=variant,
                     peak_rss_bytes=peak, baseline_rss_bytes=base,
                     bytes_per_particle=(peak - base) / n_all,
                     ru_maxrss_bytes=big["maxrss_bytes"], baseline_ru_maxrss_bytes=idle["maxrss_bytes"],
                     peak_source="VmHWM" if big.get("vmhwm_bytes") else "ru_maxrss",
                     note="peak RSS of set-up + one step in a fresh interpreter minus that of an idle "
                          "interpreter that imported slabsph (VmHWM: ru_maxrss survives fork+exec on "
                          "Linux and would include the parent's size); marginal = against the same run "
                          "at small N, i.e. without the loaded kernels; wall_s is the whole subprocess",
                     **extra)
        rec["ns_per_particle_step"] = None
        out.append(rec)
        marg = extra.get("marginal_bytes_per_particle")
        log(f"  memory        {mode:<9} N={n_all:>8}: peak {peak / 2**20:.0f} MiB, "
            f"{rec['bytes_per_particle']:.0f} B/particle over the idle baseline ({base / 2**20:.0f} MiB)"
            + (f", marginal {marg:.0f} B/particle" if marg is not None else ""))
    if not SEED_CONFIG.exists():
        out.append(skipped("memory", "two-fluid memory: configs/seed_paper.toml does not exist yet",
                           variant="two-fluid (seed_paper.toml)"))
    return out
