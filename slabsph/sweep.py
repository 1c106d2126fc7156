"""Parameter sweeps: many independent runs of one base configuration (``slabsph sweep``).

A sweep file (TOML, see ``docs/sweeps.md``) names a base run config, overrides applied to
every member, and the parameters to vary::

    [sweep]
    base = "seed_paper.toml"          # relative to the sweep file
    output = "output/sweep_alpha0"    # the sweep directory (relative to the working directory)
    mode = "grid"                     # every combination; "zip": the i-th values together

    [set]                             # the same for every member
    particles.n_neutral = 200

    [vary]                            # lists, or {linspace = [a, b, n]} / {logspace = [a, b, n]}
    slab.alpha0 = [0.5, 1.0, 2.0]
    slab.T0 = {linspace = [30.0, 70.0, 3]}

Each member runs in ``OUTPUT/<name>/`` (the name is made from its parameter values) exactly
like ``slabsph run`` would: same ``config_resolved.toml``, snapshots, ``.ev`` series and
``ti_map.h5``, plus ``sweep_member.json``, written last, that marks it finished. The sweep
writes ``OUTPUT/manifest.json`` (every member's parameters, status, wall time, error) and
``OUTPUT/summary.csv`` (parameters and scalar results, :func:`run_results`).

Members run on ``dask.distributed`` (a local cluster of one single-threaded worker per
core, or an existing scheduler), or with ``concurrent.futures`` processes. A rerun skips
members already finished (never rewriting them) and reruns the others.
"""

from __future__ import annotations

import copy
import csv
import difflib
import hashlib
import io
import itertools
import json
import math
import os
import re
import shutil
import socket
import sys
import time
import warnings
from collections import deque
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from . import __version__, units
from .config import PROBLEM_SECTIONS, SCHEMA, ConfigError, _check_range, _coerce, load_config, read_toml
from .output import _atomic_write_bytes, read_snapshot, snapshot_path, toml_value

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: Files of a sweep directory and of a member directory.
MANIFEST_NAME = "manifest.json"
SUMMARY_NAME = "summary.csv"
COMPLETION_NAME = "sweep_member.json"
LOCK_NAME = ".sweep.lock"

MODES = ("grid", "zip")
RANGES = ("linspace", "logspace")
STATUSES = ("pending", "running", "done", "failed")
EXECUTORS = ("dask", "processes")
#: The instability criterion of the summary columns (SPEC 6: the default, the paper's Fig. 2).
SUMMARY_CRITERION = "profile"
#: Keys a sweep may not vary or set: the sweep owns the output directory, and one sweep is
#: one problem (its sections differ from problem to problem).
_FORBIDDEN = {"output.dir": "the sweep sets each member's output directory",
              "run.problem": "a sweep runs one problem; make one sweep per problem"}
_TOP_TABLES = ("sweep", "set", "vary")
_SWEEP_KEYS = ("base", "output", "mode")
#: Longest member directory name before it is shortened with a hash (file systems allow 255).
MAX_NAME = 120
#: Seconds to wait for an external scheduler to answer, and for a first worker to join it.
CONNECT_TIMEOUT_S = 30
WORKER_WAIT_S = 120


class SweepError(ConfigError):
    """A user error in a sweep file or a sweep invocation (``slabsph sweep`` exits with 2)."""


@dataclass(frozen=True)
class Member:
    """One run of a sweep: its position, directory name and swept values (``section.key``)."""

    index: int
    name: str
    params: dict


@dataclass(frozen=True)
class Sweep:
    """A parsed and validated sweep file."""

    path: Path            # the sweep file
    base: Path            # the base run config
    outdir: Path          # the sweep directory (absolute)
    mode: str
    fixed: dict           # section.key -> value, for every member
    keys: tuple           # the swept section.key, in the file's order
    members: tuple
    base_data: dict       # the base config as read

    def member_dir(self, member: Member) -> Path:
        return self.outdir / member.name

    def member_data(self, member: Member) -> dict:
        """The member's run configuration as a dict: base, [set], its values, its directory."""
        data = copy.deepcopy(self.base_data)
        for dotted, value in itertools.chain(self.fixed.items(), member.params.items()):
            sec, key = dotted.split(".")
            body = data.setdefault(sec, {})
            if isinstance(body, dict):
                body[key] = copy.deepcopy(value)
        if isinstance(data.setdefault("output", {}), dict):
            data["output"]["dir"] = str(self.member_dir(member))
        return data

    def resolve(self, member: Member):
        """The member's validated :class:`~slabsph.config.Config` (ConfigError if invalid)."""
        return load_config(self.member_data(member), name=f"{self.path} member {member.name}")


# --------------------------------------------------------------------------------------
# the sweep file
# --------------------------------------------------------------------------------------

def _fail(source, where: str, msg: str):
    raise SweepError(f"{source}: {where}: {msg}")


def _suggest(word: str, options) -> str:
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _read_sweep_toml(path: Path) -> dict:
    return read_toml(path, kind="sweep", error=SweepError)


def _flatten(table: dict, where: str, source, is_range) -> list:
    """``section.key`` entries of a [set] or [vary] table, written either as quoted dotted
    keys, bare dotted keys (nested tables in TOML) or [table.section] sub-tables."""
    out = []
    for name, value in table.items():
        if "." in name:
            parts = name.split(".")
            if len(parts) != 2 or not all(parts):
                _fail(source, f"[{where}] {name}", "write a parameter as section.key, e.g. slab.alpha0")
            out.append((parts[0], parts[1], value))
        elif isinstance(value, dict) and not is_range(value):
            for key, val in value.items():
                out.append((name, key, val))
        else:
            _fail(source, f"[{where}] {name}", "write a parameter as section.key, e.g. slab.alpha0")
    return out


def _check_key(sec: str, key: str, where: str, source, problem: str) -> str:
    dotted = f"{sec}.{key}"
    if sec not in SCHEMA:
        _fail(source, f"[{where}] {dotted}", f"unknown section '{sec}'" + _suggest(sec, SCHEMA))
    if key not in SCHEMA[sec]:
        _fail(source, f"[{where}] {dotted}", f"unknown key '{key}' of [{sec}]" + _suggest(key, SCHEMA[sec]))
    if sec in PROBLEM_SECTIONS and sec != problem:
        _fail(source, f"[{where}] {dotted}", f"section [{sec}] belongs to problem '{sec}', but the "
              f"base config runs problem '{problem}'")
    if dotted in _FORBIDDEN:
        _fail(source, f"[{where}] {dotted}", _FORBIDDEN[dotted])
    return dotted


def _is_range(value) -> bool:
    return isinstance(value, dict) and len(value) == 1 and next(iter(value)) in RANGES


def _as_int_if_int_key(dotted: str, value):
    """Integer-valued floats (from linspace, or 200.0) for integer keys become ints."""
    sec, key = dotted.split(".")
    if SCHEMA[sec][key].kind == "int" and isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def _expand(dotted: str, spec, source) -> list:
    """The values of one swept parameter: a list, or a linspace/logspace table."""
    where = f"[vary] {dotted}"
    if isinstance(spec, list):
        if not spec:
            _fail(source, where, "needs at least one value")
        values = spec
    elif isinstance(spec, dict):
        if not _is_range(spec):
            _fail(source, where, f"expected a list of values, {{linspace = [a, b, n]}} or "
                  f"{{logspace = [a, b, n]}}, got {spec!r}" + (
                      _suggest(next(iter(spec)), RANGES) if len(spec) == 1 else ""))
        kind, args = next(iter(spec.items()))
        if (not isinstance(args, list) or len(args) != 3
                or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in args)):
            _fail(source, where, f"{kind} takes [start, stop, count], got {args!r}")
        a, b, n = args
        if not isinstance(n, int) or n < 1:
            _fail(source, where, f"{kind}: the count must be a whole number >= 1, got {n!r}")
        if not (math.isfinite(a) and math.isfinite(b)):
            _fail(source, where, f"{kind}: the end points must be finite, got {a!r}, {b!r}")
        if kind == "logspace":
            if a <= 0 or b <= 0:
                _fail(source, where, f"logspace: the end points are values (not exponents) and "
                      f"must be > 0, got {a!r}, {b!r}")
            arr = np.geomspace(float(a), float(b), n)
        else:
            arr = np.linspace(float(a), float(b), n)
        values = [float(v) for v in arr]
    else:
        _fail(source, where, f"expected a list of values or a linspace/logspace table, got "
              f"{type(spec).__name__} {spec!r} (a single value belongs in [set])")
    return [_as_int_if_int_key(dotted, v) for v in values]


def _format_value(value, exact: bool) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if exact else format(value, ".6g")
    if isinstance(value, (list, tuple)):
        return ",".join(_format_value(v, exact) for v in value)
    return str(value)


_UNSAFE = re.compile(r"[^A-Za-z0-9._+=,-]")


def member_names(keys, combos) -> list:
    """Directory names of the members: ``key=value`` joined by ``_`` (filesystem-safe,
    deterministic). Values are written with 6 significant digits unless that would make two
    values of a key look alike (then exactly); keys are short (``alpha0``) unless two swept
    keys share the short name (then ``section.key``)."""
    short = [k.split(".")[1] for k in keys]
    labels = [k if short.count(s) > 1 else s for k, s in zip(keys, short)]
    exact = []
    for j in range(len(keys)):
        distinct = {repr(c[j]) for c in combos}
        shown = {_format_value(c[j], False) for c in combos}
        exact.append(len(shown) < len(distinct))
    names = []
    for combo in combos:
        name = "_".join(f"{lab}={_format_value(v, ex)}" for lab, v, ex in zip(labels, combo, exact))
        name = _UNSAFE.sub("_", name)
        if len(name) > MAX_NAME:
            digest = hashlib.sha1(repr(combo).encode()).hexdigest()[:10]
            name = name[:MAX_NAME - 11] + "~" + digest
        names.append(name)
    seen = {}
    for k, name in enumerate(names):
        seen.setdefault(name, []).append(k)
    for name, where in seen.items():
        if len(where) > 1:   # distinct values that sanitise alike: make them unique by a hash
            for k in where:
                names[k] = name[:MAX_NAME - 11] + "~" + hashlib.sha1(repr(combos[k]).encode()).hexdigest()[:10]
    return names


def load_sweep(path, outdir=None) -> Sweep:
    """Parse and validate a sweep file; ``outdir`` overrides its ``[sweep] output``.

    Raises :class:`SweepError` (a ConfigError) naming the file and the key. Values of the
    swept parameters are checked when each member's config is resolved: a bad one fails
    that member only.
    """
    path = Path(path)
    data = _read_sweep_toml(path)
    if "sweep" not in data:
        if any(name in SCHEMA for name in data):
            _fail(path, "[sweep]", "missing: this looks like a run config, not a sweep file (run it "
                  "with slabsph run, or name it in a sweep file's [sweep] base)")
        _fail(path, "[sweep]", "missing: a sweep file names its base run config in [sweep] base")
    for name, body in data.items():
        if name not in _TOP_TABLES:
            _fail(path, f"[{name}]", "unknown table (a sweep file has [sweep], [set] and [vary])"
                  + _suggest(name, _TOP_TABLES))
        if not isinstance(body, dict):
            _fail(path, name, "expected a [table], got a value")
    head = data["sweep"]
    for key in head:
        if key not in _SWEEP_KEYS:
            _fail(path, f"[sweep] {key}", "unknown key" + _suggest(key, _SWEEP_KEYS))
    base = head.get("base")
    if not isinstance(base, str) or not base:
        _fail(path, "[sweep] base", "the base run config (a path relative to the sweep file) is "
              "required" if base is None else f"expected a path string, got {base!r}")
    base_path = Path(base) if Path(base).is_absolute() else path.resolve().parent / base
    try:
        base_data = read_toml(base_path)
    except ConfigError as exc:
        raise SweepError(f"{path}: [sweep] base: {exc}") from None
    if "sweep" in base_data:
        _fail(path, "[sweep] base", f"{base_path} is a sweep file, not a run config")
    mode = head.get("mode", "grid")
    if mode not in MODES:
        _fail(path, "[sweep] mode", f"{mode!r} is not one of 'grid', 'zip'"
              + (_suggest(mode, MODES) if isinstance(mode, str) else ""))
    if outdir is None:
        outdir = head.get("output", f"output/{path.stem}")
        if not isinstance(outdir, str) or not outdir:
            _fail(path, "[sweep] output", f"expected a directory path string, got {outdir!r}")
    outdir = Path(outdir).absolute()

    run_body = base_data.get("run", {}) if isinstance(base_data.get("run"), dict) else {}
    problem = run_body.get("problem", SCHEMA["run"]["problem"].default)
    fixed = {}
    for sec, key, value in _flatten(data.get("set", {}), "set", path, lambda v: False):
        dotted = _check_key(sec, key, "set", path, problem)
        if dotted in fixed:
            _fail(path, f"[set] {dotted}", "given twice")
        if isinstance(value, dict):
            _fail(path, f"[set] {dotted}", "expected a value, got a table")
        p = SCHEMA[sec][key]
        where = f"[set] {dotted}"
        try:
            _check_range(_coerce(value, p, str(path), where), p, str(path), where)
        except SweepError:
            raise
        except ConfigError as exc:
            raise SweepError(str(exc)) from None
        fixed[dotted] = value

    vary = data.get("vary", {})
    if not vary:
        _fail(path, "[vary]", "no parameters to vary (e.g. slab.alpha0 = [0.5, 1.0, 2.0])")
    values = {}
    for sec, key, spec in _flatten(vary, "vary", path, _is_range):
        dotted = _check_key(sec, key, "vary", path, problem)
        if dotted in values:
            _fail(path, f"[vary] {dotted}", "given twice")
        if dotted in fixed:
            _fail(path, f"[vary] {dotted}", "is also in [set]; keep it in one of them")
        values[dotted] = _expand(dotted, spec, path)
    keys = tuple(values)
    if mode == "zip":
        lengths = {k: len(v) for k, v in values.items()}
        if len(set(lengths.values())) > 1:
            _fail(path, "[vary]", "mode = 'zip' needs lists of equal length, got "
                  + ", ".join(f"{k}: {n}" for k, n in lengths.items()))
        combos = list(zip(*values.values()))
    else:
        combos = list(itertools.product(*values.values()))
    seen = {}
    for k, combo in enumerate(combos):
        key = tuple(json.dumps(v, sort_keys=True) if isinstance(v, (list, dict)) else v for v in combo)
        if key in seen:
            _fail(path, "[vary]", f"members {seen[key] + 1} and {k + 1} have the same values "
                  f"({', '.join(f'{a} = {b!r}' for a, b in zip(keys, combo))})")
        seen[key] = k
    names = member_names(keys, combos)
    members = tuple(Member(k, name, dict(zip(keys, combo)))
                    for k, (name, combo) in enumerate(zip(names, combos)))
    return Sweep(path, base_path, outdir, mode, fixed, keys, members, base_data)


# --------------------------------------------------------------------------------------
# one member, in a worker process
# --------------------------------------------------------------------------------------

def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def read_completion(member_dir) -> dict | None:
    """The completion record of a finished member, or None if it has not finished."""
    path = Path(member_dir) / COMPLETION_NAME
    try:
        with open(path) as fh:
            doc = json.load(fh)
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get("status") != "done" or \
            not (Path(member_dir) / "config_resolved.toml").is_file():
        return None
    return doc


def _write_json(path: Path, doc) -> None:
    _atomic_write_bytes(Path(path), (json.dumps(doc, indent=1) + "\n").encode())


def _single_thread():
    import numba

    numba.set_num_threads(1)


def run_member(task: dict) -> dict:
    """Run one member with the library in this process (a Dask or pool worker), on one
    Numba thread, into ``task['dir']``; write ``sweep_member.json`` last. Never raises:
    a failure is returned as ``status = 'failed'`` with the exception's type and message.
    A member that has already finished is not run again (its files are never rewritten)."""
    t0 = time.perf_counter()
    outdir = Path(task["dir"])
    info = {"name": task["name"], "host": socket.gethostname(), "pid": os.getpid(),
            "started": _now()}
    caught = []
    try:
        done = read_completion(outdir)
        if done is not None:
            return {**info, "status": "done", "wall_s": done.get("wall_s"), "already_done": True,
                    "finished": done.get("finished")}
        from .simulation import Simulation

        if outdir.exists():
            shutil.rmtree(outdir)         # an interrupted or failed attempt: start afresh
        _single_thread()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("default")
            cfg = load_config(task["config"], name=task["source"])
            sim = Simulation(cfg)        # sets the configured/automatic thread count ...
            _single_thread()             # ... one thread per worker: no oversubscription
            summary = sim.run(outdir)
        if summary["stopped"]:
            raise RuntimeError(f"run stopped ({summary['stopped']}); checkpoint in {outdir}")
        wall = time.perf_counter() - t0
        record = {"status": "done", "name": task["name"], "parameters": task["params"],
                  "wall_s": wall, "steps": summary["steps"], "t": summary["t"],
                  "started": info["started"], "finished": _now(), "host": info["host"],
                  "pid": info["pid"], "slabsph_version": __version__,
                  "warnings": _warning_texts(caught)}
        _write_json(outdir / COMPLETION_NAME, record)    # last: the member is finished
        return {**info, "status": "done", "wall_s": wall, "finished": record["finished"],
                "warnings": record["warnings"]}
    except Exception as exc:  # noqa: BLE001 -- every failure is recorded, none stops the sweep
        return {**info, "status": "failed", "wall_s": time.perf_counter() - t0, "finished": _now(),
                "error": {"type": type(exc).__name__, "message": str(exc) or repr(exc)},
                "warnings": _warning_texts(caught)}


def _warning_texts(caught, limit: int = 10) -> list:
    out = []
    for w in caught or ():
        text = f"{w.category.__name__}: {w.message}"
        if text not in out:
            out.append(text)
    return out[:limit]


def warm_up(config: dict) -> float:
    """Compile (or load from the Numba cache) the kernels a member needs: set up its
    Simulation and take one step, writing nothing. Returns the wall time."""
    t0 = time.perf_counter()
    from .simulation import Simulation

    _single_thread()
    sim = Simulation(load_config(config, name="numba warm-up"))
    _single_thread()
    sim.step()
    sim.check_state()
    sim.diagnostics()
    sim.instability_flags()
    return time.perf_counter() - t0


def _warm_up_quietly(config: dict):
    try:
        return warm_up(config)
    except Exception:  # noqa: BLE001 -- best effort: the member reports its own failure
        return None


# --------------------------------------------------------------------------------------
# executors
# --------------------------------------------------------------------------------------

def local_cores() -> int:
    """The cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover
        return os.cpu_count() or 1


def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise SweepError("the 'dask' executor needs dask.distributed, which is not installed: "
                         "pip install 'slabsph[sweep]' (or run locally without it: "
                         "slabsph sweep --executor processes)") from None
    return distributed


class ProcessExecutor:
    """Local worker processes from the standard library (``concurrent.futures``)."""

    def __init__(self, workers: int):
        self.workers = workers
        self._pool = self._new_pool()

    def _new_pool(self):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        # spawn, not fork: the parent has started Numba's thread pool (warm-up)
        return ProcessPoolExecutor(max_workers=self.workers, initializer=_init_pool_worker,
                                   mp_context=multiprocessing.get_context("spawn"))

    def describe(self) -> str:
        return f"{self.workers} local process{'es' if self.workers > 1 else ''} (standard library)"

    def slots(self) -> int:
        return self.workers

    def submit(self, fn, arg, name: str):
        return self._pool.submit(fn, arg)

    def wait_any(self, futures):
        from concurrent.futures import FIRST_COMPLETED, wait

        return wait(futures, return_when=FIRST_COMPLETED).done

    def failed(self, exc) -> None:
        from concurrent.futures.process import BrokenProcessPool

        # a worker process died: every member in flight fails with BrokenProcessPool;
        # carry on with a new pool (once)
        if isinstance(exc, BrokenProcessPool) and getattr(self._pool, "_broken", True):
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = self._new_pool()

    def warm_up(self, configs) -> None:
        """Nothing: the workers share this machine's Numba cache, warmed by the parent."""

    def close(self, cancel: bool = False) -> None:
        if cancel:
            for proc in list((getattr(self._pool, "_processes", None) or {}).values()):
                proc.terminate()
        self._pool.shutdown(wait=True, cancel_futures=cancel)


def _init_pool_worker():
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C is the parent's to handle
    _single_thread()


class DaskExecutor:
    """``dask.distributed``: a local cluster of single-threaded workers, or an existing one."""

    def __init__(self, workers: int | None = None, address: str | None = None,
                 scheduler_file: Path | None = None):
        distributed = _import_distributed()
        import logging

        self._wait = distributed.wait
        self.cluster = None
        self.external = address is not None or scheduler_file is not None
        if scheduler_file is not None:
            where = f"scheduler file {scheduler_file}"
            kwargs = {"scheduler_file": str(scheduler_file)}
        elif address is not None:
            where = f"scheduler {address}"
            kwargs = {"address": address}
        if self.external:
            try:
                self.client = distributed.Client(timeout=CONNECT_TIMEOUT_S, set_as_default=False,
                                                 **kwargs)
            except (OSError, ValueError, TypeError) as exc:
                raise SweepError(f"cannot connect to the Dask {where}: {exc}") from None
            try:
                self.client.wait_for_workers(1, timeout=WORKER_WAIT_S)
            except (TimeoutError, OSError) as exc:
                self.client.close()
                raise SweepError(f"no Dask worker joined the {where} within {WORKER_WAIT_S} s "
                                 f"({type(exc).__name__})") from None
            self._where = where
        else:
            import signal

            # the worker processes inherit an ignored SIGINT: Ctrl-C is for this process,
            # which then closes the cluster (else every worker prints its KeyboardInterrupt)
            previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
            try:
                self.cluster = distributed.LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True,
                    dashboard_address=None, silence_logs=logging.ERROR, memory_limit=0)
            finally:
                signal.signal(signal.SIGINT, previous)
            self.client = distributed.Client(self.cluster, set_as_default=False)
            self._where = "local cluster"

    def describe(self) -> str:
        n = len(self.client.nthreads())
        return f"dask {self._where}, {n} worker{'s' if n != 1 else ''}"

    def slots(self) -> int:
        return max(1, sum(self.client.nthreads().values()))

    def submit(self, fn, arg, name: str):
        token = os.urandom(4).hex()
        return self.client.submit(fn, arg, key=f"slabsph-{fn.__name__}-{name}-{token}", pure=False)

    def wait_any(self, futures):
        with self.client.as_current():
            return set(self._wait(list(futures), return_when="FIRST_COMPLETED").done)

    def failed(self, exc) -> None:
        """Dask reschedules the tasks of a lost worker by itself."""

    def warm_up(self, configs) -> None:
        """Warm the Numba cache on one worker of each host in turn, so that the workers of
        a host (or of a shared file system) do not compile into the same cache at once."""
        if not self.external:
            return                      # local workers share the parent's (warm) cache
        from distributed.comm import get_address_host

        hosts = {}
        for addr in self.client.nthreads():
            hosts.setdefault(get_address_host(addr), addr)
        for addr in hosts.values():
            for config in configs:
                fut = self.client.submit(_warm_up_quietly, config, workers=[addr],
                                         allow_other_workers=False, pure=False,
                                         key=f"slabsph-warm-up-{os.urandom(4).hex()}")
                try:
                    fut.result()
                except Exception as exc:  # noqa: BLE001 -- e.g. slabsph missing on the worker
                    raise SweepError(f"Dask worker {addr} cannot run slabsph members "
                                     f"({type(exc).__name__}: {exc}); the workers need the same "
                                     f"slabsph installed") from None

    def close(self, cancel: bool = False) -> None:
        try:
            self.client.close()
        finally:
            if self.cluster is not None:
                self.cluster.close()


def executor_options(kind: str = "dask", workers: int | None = None, scheduler: str | None = None,
                     scheduler_file=None) -> dict:
    """Check an executor choice before anything runs or is written: ``dask`` (a local
    cluster, or the scheduler at ``scheduler`` / in ``scheduler_file`` / in
    ``$DASK_SCHEDULER_ADDRESS``) or ``processes`` (standard library). Raises SweepError."""
    if kind not in EXECUTORS:
        raise SweepError(f"--executor {kind!r}: expected 'dask' or 'processes'")
    if scheduler is not None and scheduler_file is not None:
        raise SweepError("--scheduler and --scheduler-file exclude each other")
    if kind == "processes":
        if scheduler is not None or scheduler_file is not None:
            raise SweepError("--scheduler and --scheduler-file need --executor dask")
    else:
        _import_distributed()
        if scheduler is None and scheduler_file is None:
            scheduler = os.environ.get("DASK_SCHEDULER_ADDRESS") or None
    if scheduler_file is not None and not Path(scheduler_file).is_file():
        raise SweepError(f"--scheduler-file {scheduler_file}: no such file")
    if (scheduler is not None or scheduler_file is not None) and workers is not None:
        raise SweepError("--workers sizes a local cluster; an existing Dask cluster has its own workers")
    return {"kind": kind, "workers": workers, "scheduler": scheduler, "scheduler_file": scheduler_file}


def make_executor(kind: str = "dask", workers: int | None = None, scheduler: str | None = None,
                  scheduler_file=None, n_tasks: int | None = None):
    """The executor (see :func:`executor_options`); local ones get ``workers`` processes
    (default: one per core, at most ``n_tasks``)."""
    opts = executor_options(kind, workers, scheduler, scheduler_file)
    if opts["scheduler"] is not None or opts["scheduler_file"] is not None:
        return DaskExecutor(address=opts["scheduler"], scheduler_file=opts["scheduler_file"])
    n = workers or local_cores()
    if n_tasks is not None:
        n = max(1, min(n, n_tasks))
    return ProcessExecutor(n) if kind == "processes" else DaskExecutor(workers=n)


# --------------------------------------------------------------------------------------
# the manifest and the sweep loop
# --------------------------------------------------------------------------------------

def read_manifest(outdir) -> dict | None:
    """The manifest of a sweep directory (None if there is none)."""
    try:
        with open(Path(outdir) / MANIFEST_NAME) as fh:
            doc = json.load(fh)
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def _config_difference(expected: dict, stored: dict) -> str | None:
    """The first resolved value that differs (ignoring [output] dir and keys the stored
    config does not have, e.g. keys added to slabsph since)."""
    for sec, body in expected.items():
        old = stored.get(sec)
        if not isinstance(old, dict):
            continue
        for key, value in body.items():
            if (sec, key) == ("output", "dir") or key not in old:
                continue
            if old[key] != value:
                return f"[{sec}] {key} = {old[key]!r} there, {value!r} now"
    return None


class _Lock:
    """One sweep at a time in a sweep directory (a stale lock of a dead process is taken over)."""

    def __init__(self, outdir: Path):
        self.path = outdir / LOCK_NAME
        self.owner = {"host": socket.gethostname(), "pid": os.getpid(), "since": _now()}

    def __enter__(self):
        try:
            with open(self.path) as fh:
                other = json.load(fh)
        except (OSError, ValueError):
            other = None
        if isinstance(other, dict) and other.get("pid") != os.getpid():
            alive = True
            if other.get("host") == self.owner["host"]:
                try:
                    os.kill(int(other["pid"]), 0)
                except ProcessLookupError:
                    alive = False
                except (PermissionError, KeyError, TypeError, ValueError):
                    pass
            if alive:
                raise SweepError(f"{self.path.parent}: another slabsph sweep (pid {other.get('pid')} "
                                 f"on {other.get('host')}) is running there; if it is not, remove "
                                 f"{self.path}")
        _write_json(self.path, self.owner)
        return self

    def __exit__(self, *exc):
        try:
            self.path.unlink()
        except OSError:
            pass


class _Manifest:
    def __init__(self, sweep: Sweep, entries: list):
        self.sweep = sweep
        self.entries = entries
        self.path = sweep.outdir / MANIFEST_NAME
        self.created = _now()

    def counts(self) -> dict:
        out = {s: 0 for s in STATUSES}
        for e in self.entries:
            out[e["status"]] += 1
        return out

    def write(self) -> None:
        sw = self.sweep
        doc = {"format": "slabsph sweep manifest", "version": 1, "slabsph_version": __version__,
               "sweep_file": str(sw.path.absolute()), "base_config": str(sw.base),
               "output": str(sw.outdir), "mode": sw.mode, "parameters": list(sw.keys),
               "set": sw.fixed, "updated": _now(), "counts": self.counts(), "members": self.entries}
        _write_json(self.path, doc)


def _new_entry(member: Member, previous: dict | None) -> dict:
    return {"name": member.name, "index": member.index, "dir": member.name,
            "parameters": member.params, "status": "pending", "wall_s": None, "error": None,
            "attempts": int((previous or {}).get("attempts") or 0), "started": None,
            "finished": None}


def plan(sweep: Sweep) -> tuple:
    """Each member's manifest entry and, for those to run, its task (for the workers).

    Finished members (``sweep_member.json`` present) are ``done``; a finished member whose
    resolved config differs from the sweep's is an error (it would otherwise be mixed in
    or rewritten). Members whose config does not validate are ``failed`` without running.
    """
    old = read_manifest(sweep.outdir) or {}
    previous = {e.get("name"): e for e in old.get("members", []) if isinstance(e, dict)}
    entries, tasks = [], []
    for member in sweep.members:
        entry = _new_entry(member, previous.get(member.name))
        entries.append(entry)
        mdir = sweep.member_dir(member)
        try:
            cfg = sweep.resolve(member)
        except ConfigError as exc:
            cfg, error = None, exc
        done = read_completion(mdir)
        if done is not None:
            try:
                stored = read_toml(mdir / "config_resolved.toml")
            except ConfigError:
                stored = {}
            diff = _config_difference(cfg.to_dict(), stored) if cfg is not None else "invalid now"
            if diff:
                raise SweepError(f"{mdir}: this member finished with a different configuration "
                                 f"({diff}); use another --output directory or remove it")
            entry.update(status="done", wall_s=done.get("wall_s"), started=done.get("started"),
                         finished=done.get("finished"))
            if done.get("host"):
                entry["worker"] = f"{done['host']}:{done.get('pid')}"
            if done.get("warnings"):
                entry["warnings"] = done["warnings"]
            continue
        if cfg is None:
            entry.update(status="failed", attempts=entry["attempts"] + 1, finished=_now(), wall_s=0.0,
                         error={"type": type(error).__name__, "message": str(error)})
            continue
        tasks.append({"name": member.name, "index": member.index, "dir": str(mdir),
                      "params": member.params, "config": cfg.to_dict(),
                      "source": f"{sweep.path} member {member.name}"})
    return entries, tasks


def _warm_up_configs(tasks) -> list:
    """One config per distinct set of model choices (strings and switches) among the tasks."""
    groups = {}
    for task in tasks:
        sig = tuple((sec, key, repr(v)) for sec, body in task["config"].items()
                    for key, v in body.items()
                    if isinstance(v, (str, bool)) and (sec, key) != ("output", "dir")
                    and sec != "output")
        groups.setdefault(sig, task["config"])
    return list(groups.values())


def run_sweep(sweep: Sweep, executor: str = "dask", workers: int | None = None,
              scheduler: str | None = None, scheduler_file=None, report=None) -> dict:
    """Run the members of ``sweep`` not yet finished; write the manifest and the summary.

    ``report`` (a callable taking one line) is told the plan, each member as it finishes
    and the tally. Returns counts and paths. A failing member does not stop the others;
    an interrupt (KeyboardInterrupt) leaves the unfinished members ``pending``.
    """
    from .simulation import _prepare_outdir

    say = report or (lambda line: None)
    t_start = time.perf_counter()
    opts = executor_options(executor, workers, scheduler, scheduler_file)
    _prepare_outdir(sweep.outdir)
    with _Lock(sweep.outdir):
        entries, tasks = plan(sweep)
        manifest = _Manifest(sweep, entries)
        manifest.write()
        by_name = {e["name"]: e for e in entries}
        n_done0 = manifest.counts()["done"]
        invalid = [e for e in entries if e["status"] == "failed"]
        say(f"slabsph sweep: {len(entries)} members ({sweep.mode} of {' x '.join(sweep.keys)}) "
            f"in {sweep.outdir}; {n_done0} already done, {len(invalid)} with an invalid "
            f"config, {len(tasks)} to run")
        for e in invalid:
            say(f"  {e['name']}  failed  {e['error']['type']}: {e['error']['message']}")
        ex = None
        interrupted = False
        inflight = {}
        try:
            if tasks:
                ex = make_executor(**opts, n_tasks=len(tasks))
                configs = _warm_up_configs(tasks)
                t0 = time.perf_counter()
                for config in configs:
                    _warm_up_quietly(config)
                ex.warm_up(configs)
                say(f"  {ex.describe()}; Numba cache warm ({time.perf_counter() - t0:.1f} s)")
            queue = deque(tasks)
            finished = 0
            while queue or inflight:
                submitted = False
                while queue and len(inflight) < ex.slots():
                    task = queue.popleft()
                    entry = by_name[task["name"]]
                    entry.update(status="running", started=_now(), finished=None, wall_s=None,
                                 error=None, attempts=entry["attempts"] + 1)
                    inflight[ex.submit(run_member, task, task["name"])] = entry
                    submitted = True
                if submitted:
                    manifest.write()
                for fut in ex.wait_any(list(inflight)):
                    entry = inflight.pop(fut)
                    try:
                        res = fut.result()
                    except Exception as exc:  # noqa: BLE001 -- lost worker, broken pool, ...
                        ex.failed(exc)
                        res = {"status": "failed", "wall_s": None, "finished": _now(),
                               "error": {"type": type(exc).__name__,
                                         "message": str(exc) or "the worker running it was lost"}}
                    entry.update(status=res["status"], wall_s=res.get("wall_s"),
                                 finished=res.get("finished"), error=res.get("error"))
                    if res.get("warnings"):
                        entry["warnings"] = res["warnings"]
                    if res.get("host"):
                        entry["worker"] = f"{res['host']}:{res.get('pid')}"
                    finished += 1
                    wall = f"{entry['wall_s']:.2f} s" if entry["wall_s"] is not None else "-"
                    err = f"  {entry['error']['type']}: {entry['error']['message']}" \
                        if entry["error"] else ""
                    say(f"  [{finished}/{len(tasks)}] {entry['name']}  {entry['status']}  {wall}{err}")
                manifest.write()
        except BaseException:
            interrupted = True
            for entry in inflight.values():
                entry.update(status="pending", started=None)
            raise
        finally:
            if ex is not None:
                ex.close(cancel=interrupted)
            manifest.write()
            summary_path = None
            try:
                summary_path = write_summary(sweep, entries)
            except Exception as exc:  # noqa: BLE001 -- the runs are safe; say why there is no table
                say(f"  no summary: {type(exc).__name__}: {exc}")
    counts = manifest.counts()
    result = {**counts, "skipped": n_done0, "ran": len(tasks), "wall_s": time.perf_counter() - t_start,
              "manifest": str(manifest.path), "summary": str(summary_path) if summary_path else None}
    say(f"sweep: {counts['done']} done, {counts['failed']} failed, {counts['pending']} pending "
        f"({n_done0} were already done) in {result['wall_s']:.1f} s; manifest {manifest.path}"
        + (f", summary {summary_path}" if summary_path else ""))
    return result


# --------------------------------------------------------------------------------------
# results and the summary table
# --------------------------------------------------------------------------------------

def _yr_labels(times) -> list:
    """Column suffixes ``t<time in yr>yr`` of the output times (6 digits, exact if needed)."""
    yrs = [units.time_yr(t) for t in times]
    labels = [format(y, ".6g") for y in yrs]
    if len(set(labels)) < len(labels):
        labels = [repr(float(y)) for y in yrs]
    return [f"t{lab}yr" for lab in labels]


def _inner_edge(z, flags) -> float:
    """Smallest |z| of the unstable region (flag 1): the midpoint between an unstable neutral
    and its neighbour towards the centre, as the figures shade it; 0 if the region spans
    the centre, NaN if nothing is unstable."""
    order = np.argsort(z, kind="stable")
    z, flags = z[order], flags[order]
    idx = np.flatnonzero(flags == 1)
    if idx.size == 0:
        return math.nan
    zi = z[idx]
    j = np.where(zi < 0, idx + 1, idx - 1)          # the neighbour towards the centre
    inside = (j >= 0) & (j < z.size)
    mid = 0.5 * (zi + z[np.clip(j, 0, z.size - 1)])
    same_side = (np.sign(mid) == np.sign(zi)) & (mid != 0)
    edge = np.where(inside, np.where(same_side, np.abs(mid), 0.0), np.abs(zi))
    edge = np.where(zi == 0, 0.0, edge)
    return float(np.min(edge))


def run_results(run_dir) -> dict:
    """Scalar results of one run directory, a sweep member's or a standalone ``slabsph run``'s,
    from its own files (``config_resolved.toml`` and the snapshots), in physical units.

    For each output time ``t`` (column suffix ``t<t in yr>yr``), with the ``profile``
    thermal-instability criterion: ``unstable_mass_fraction_...`` (flagged mass over the
    slab's mass) and ``unstable_inner_z_AU_...`` (smallest |z| of the unstable region in AU,
    NaN if none); then ``T_center_final_K``, the temperature at z = 0 (linear interpolation
    between the neutrals) in the last snapshot. Criteria not in the snapshots give no columns.
    """
    run_dir = Path(run_dir)
    cfg = load_config(run_dir / "config_resolved.toml")
    out = {}
    key = "ti_" + SUMMARY_CRITERION
    snap = None
    for k, label in enumerate(_yr_labels(cfg.output.times)):
        snap = read_snapshot(snapshot_path(run_dir, cfg.output.prefix, k))
        nt = snap.neutrals
        if key in nt:
            flags, m = nt[key], nt["m"]
            out[f"unstable_mass_fraction_{label}"] = float(np.sum(m[flags == 1]) / np.sum(m))
            out[f"unstable_inner_z_AU_{label}"] = float(units.length_au(_inner_edge(nt["z"], flags)))
    if snap is not None:
        z, temp = snap.neutrals["z"], snap.neutrals["temperature"]
        order = np.argsort(z, kind="stable")
        out["T_center_final_K"] = float(np.interp(0.0, z[order], temp[order]))
    return out


def format_cell(value) -> str:
    """A CSV cell that reads back exactly: floats by repr, lists in TOML syntax, None empty."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (list, tuple)):
        return toml_value(list(value))
    return str(value)


def summary_columns(keys, results_list) -> list:
    results_cols = []
    for res in results_list:
        for col in res:
            if col not in results_cols and col != "T_center_final_K":
                results_cols.append(col)
    if any("T_center_final_K" in r for r in results_list):
        results_cols.append("T_center_final_K")
    return ["member", *keys, "status", "wall_s", *results_cols]


def write_summary(sweep: Sweep, entries: list) -> Path:
    """``summary.csv``: one row per member, in sweep order: ``member``, the swept parameters,
    ``status``, ``wall_s`` and :func:`run_results` of the finished members."""
    results = []
    for entry in entries:
        res = {}
        if entry["status"] == "done":
            try:
                res = run_results(sweep.outdir / entry["dir"])
            except (ConfigError, OSError, ValueError, KeyError) as exc:
                warnings.warn(f"{entry['name']}: no results ({exc})", RuntimeWarning, stacklevel=2)
        results.append(res)
    columns = summary_columns(sweep.keys, results)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for entry, res in zip(entries, results):
        row = {"member": entry["name"], "status": entry["status"], "wall_s": entry["wall_s"],
               **entry["parameters"], **res}
        writer.writerow([format_cell(row.get(c)) for c in columns])
    path = sweep.outdir / SUMMARY_NAME
    _atomic_write_bytes(path, buf.getvalue().encode())
    return path


def _parse_cell(text: str):
    if text == "":
        return None
    if text in ("true", "false"):
        return text == "true"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        pass
    if text.startswith("["):
        try:
            return tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            pass
    return text


def read_summary(path) -> dict:
    """A ``summary.csv``: ``columns``, ``parameters`` (the swept ones), ``rows`` (dicts of
    parsed values). Raises SweepError if the file is not a sweep summary."""
    path = Path(path)
    try:
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise SweepError(f"{path}: cannot read the sweep summary ({exc.strerror or exc})") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise SweepError(f"{path}: not a sweep summary ({exc})") from None
    if not rows or rows[0][:1] != ["member"] or "status" not in rows[0]:
        raise SweepError(f"{path}: not a sweep summary (no 'member' and 'status' columns)")
    columns = rows[0]
    params = columns[1:columns.index("status")]
    parsed = [{c: _parse_cell(v) for c, v in zip(columns, row)} for row in rows[1:] if row]
    return {"path": path, "columns": columns, "parameters": params, "rows": parsed}
