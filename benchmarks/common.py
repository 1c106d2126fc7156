"""Shared pieces of the benchmark cases: settings, the timer, records, particle fixtures."""

from __future__ import annotations

import json
import statistics
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numba
import numpy as np

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"
SEED_CONFIG = CONFIGS / "seed_paper.toml"

#: Smoothing-length factor of every fixture (the package default, h = eta m / rho).
ETA = 1.2
#: Relative amplitude (in units of the lattice spacing) of the uniform random jitter.
JITTER = 0.01
#: Seed of the jitter (the same particle set for every thread count and for the C code).
SEED = 20240601


@dataclass
class Settings:
    """What the command line asked for."""

    quick: bool
    threads: list[int]
    min_time: float          #: a timed case repeats until this much wall time is spent
    min_repeats: int = 3     #: ... and at least this many samples
    seed_threads: int = 1    #: Numba threads of the end-to-end seed run
    notes: list = field(default_factory=list)

    @property
    def full_core_rounds(self) -> int:
        """Full-core rounds (:func:`full_core_rounds`) the step cases keep interleaving for,
        beyond ``min_time``, until :attr:`max_rounds_s` (none with ``--quick``)."""
        return 0 if self.quick else 3

    #: Wall-time cap (seconds) of a step case's rounds while it waits for full-core rounds.
    max_rounds_s: float = 120.0

    @property
    def sizes(self) -> list[int]:
        """N of the density and hydro_step cases."""
        return [1_000, 10_000] if self.quick else [1_000, 10_000, 100_000, 1_000_000]

    @property
    def twofluid_sizes(self) -> list[int]:
        return [1_000, 10_000] if self.quick else [1_000, 10_000, 100_000]


# --------------------------------------------------------------------------------------
# timing
# --------------------------------------------------------------------------------------

def time_samples(fn: Callable[[], object], settings: Settings, setup: Callable[[], object] | None = None,
                 warmup: int = 1, max_samples: int = 100_000) -> list[float]:
    """Wall times of repeated calls of ``fn`` (``setup`` runs untimed before each call).

    Calls ``fn`` ``warmup`` times untimed (JIT loading, first-touch of the arrays), then
    until at least ``settings.min_time`` seconds of timed calls and ``settings.min_repeats``
    samples have accumulated.
    """
    for _ in range(warmup):
        if setup is not None:
            setup()
        fn()
    samples: list[float] = []
    total = 0.0
    while (total < settings.min_time or len(samples) < settings.min_repeats) and len(samples) < max_samples:
        if setup is not None:
            setup()
        t0 = time.perf_counter()
        fn()
        dt = time.perf_counter() - t0
        samples.append(dt)
        total += dt
    return samples


#: Wall time of one block of calls of :func:`time_interleaved` (seconds).
INTERLEAVE_BLOCK_S = 0.15


def time_interleaved(fns: dict, settings: Settings, warmup: int = 1,
                     rounds: dict | None = None, until: Callable[[dict, dict], bool] | None = None,
                     max_s: float = float("inf")) -> dict:
    """:func:`time_samples` of several configurations at once: ``fns[key] = (threads, call)``
    or ``(threads, call, prepare)``, a call to time with that many Numba threads (the keys
    are, for example, particle number and thread count), and what to run untimed before each
    of its blocks. Rounds of blocks of calls (about :data:`INTERLEAVE_BLOCK_S`
    each, after one untimed call that wakes the threads), one block of every configuration
    in the order of ``fns``, repeat until each has its ``settings.min_time`` and
    ``settings.min_repeats``. On a shared machine whose speed drifts from minute to minute
    all series then see the same phases, so that their ratios (the speedup of the threads,
    the flatness of the cost in N) are not biased by the drift. ``rounds``, if given, gets
    the round of each sample (``rounds[key][i]`` that of ``samples[key][i]``). ``until``:
    more rounds, after those, until ``until(samples, rounds)`` holds or ``max_s`` seconds
    have passed since the first."""
    fns = {key: (spec[0], spec[1], spec[2] if len(spec) > 2 else None) for key, spec in fns.items()}
    for threads, fn, _ in fns.values():
        numba.set_num_threads(threads)
        for _ in range(warmup):
            fn()
    samples = {key: [] for key in fns}
    in_round = {key: [] for key in fns}
    totals = dict.fromkeys(fns, 0.0)

    def pending():
        return [k for k in fns if totals[k] < settings.min_time or len(samples[k]) < settings.min_repeats]

    def more():
        if pending():
            return True
        return until is not None and time.perf_counter() - start < max_s and not until(samples, in_round)

    n_round = 0
    start = time.perf_counter()
    while more():
        for key, (threads, fn, prepare) in fns.items():
            numba.set_num_threads(threads)
            if prepare is not None:
                prepare()
            fn()
            block = 0.0
            while block < INTERLEAVE_BLOCK_S:
                t0 = time.perf_counter()
                fn()
                dt = time.perf_counter() - t0
                samples[key].append(dt)
                in_round[key].append(n_round)
                block += dt
            totals[key] += block
        n_round += 1
    if rounds is not None:
        rounds.update(in_round)
    return samples


def summarise(samples: list[float]) -> dict:
    """Median and spread of timing samples (seconds)."""
    return {
        "wall_s": statistics.median(samples),
        "wall_min_s": min(samples),
        "wall_max_s": max(samples),
        "repeats": len(samples),
        "timed_total_s": sum(samples),
    }


# --------------------------------------------------------------------------------------
# what the host allowed: probes timed with the step cases
# --------------------------------------------------------------------------------------

#: 1-thread wall time of one call of the compute and throughput probes (seconds): some
#: steps of the step cases at N = 1e5.
PROBE_S = 0.005
#: Equal chains of the compute probe, and groups of lanes of the throughput probe: a
#: multiple of 24 (an equal share for 1, 2, 3, 4, .. threads).
_PROBE_CHAINS = 48
#: Independent lanes of each group of the throughput probe: 12 AVX2 registers of 4, enough
#: multiply-add chains in flight to keep every floating-point pipe of a core busy.
_PROBE_LANES = 48
#: Elements of each of the memory probe's three arrays: 3 x 32 MiB, three times the L3
#: cache of this kind of machine (about 5 ms a call on 1 thread).
_PROBE_STREAM = 4 * 1024 * 1024
#: First element of the keys of the probes' samples among a case's (:func:`with_probes`).
PROBE = "probe"
#: The probes, in the order the report shows them.
PROBE_KINDS = ("compute", "throughput", "memory")
#: Last element of the key of the throughput probe's second block in each round
#: (:func:`with_probes`): the first opens the round, the second closes it.
ROUND_END = "end"
#: A round of the interleaved blocks is a *full-core round* on ``threads`` threads when the
#: throughput probe reached at least this fraction of ``threads`` in both its blocks
#: (:func:`full_core_rounds`).
FULL_CORE_FRACTION = 0.9


@numba.njit(parallel=True, cache=True)
def _probe_chains(out, reps):
    """``out[k]``: ``reps`` dependent multiply-adds from ``1 + k 1e-3`` (no memory traffic,
    no vectorisation: each chain waits on its own previous result)."""
    for k in numba.prange(out.shape[0]):
        x = 1.0 + 1e-3 * k
        for _ in range(reps):
            x = x * 0.999999 + 1e-6
        out[k] = x


@numba.njit(parallel=True, cache=True)
def _probe_lanes(out, reps):
    """``out`` in groups of :data:`_PROBE_LANES`: each lane ``reps`` multiply-adds, the lanes
    of a group independent and vectorised (no memory traffic beyond the core's L1: bound
    by the throughput of its floating-point pipes, which two hardware threads of one core
    share)."""
    lanes = _PROBE_LANES
    for g in numba.prange(out.shape[0] // lanes):
        acc = np.empty(lanes)
        for j in range(lanes):
            acc[j] = 1.0 + 1e-3 * (g * lanes + j)
        for _ in range(reps):
            for j in range(lanes):
                acc[j] = acc[j] * 0.999999 + 1e-6
        for j in range(lanes):
            out[g * lanes + j] = acc[j]


@numba.njit(parallel=True, cache=True)
def _probe_triad(a, b, c, s):
    """The STREAM triad ``a = b + s c``: bound by the memory's bandwidth."""
    for i in numba.prange(a.shape[0]):
        a[i] = b[i] + s * c[i]


def _calibrated_reps(fn, reps: int = 2_000) -> int:
    """Repetitions that make ``fn(reps)`` last about :data:`PROBE_S` on the current threads
    (after one untimed call that compiles or loads it)."""
    fn(reps)
    t0 = time.perf_counter()
    fn(reps)
    return max(100, int(reps * PROBE_S / max(time.perf_counter() - t0, 1e-6)))


def parallel_probes() -> dict:
    """Three perfectly parallel calls, by kind, timed in the same interleaved blocks as a
    case: their speedups on more threads say what the machine allowed in those minutes.

    * ``compute``: :data:`_PROBE_CHAINS` chains of dependent multiply-adds (bound by the
      latency of one operation, no memory traffic), about :data:`PROBE_S` on 1 thread
      (calibrated here). Its speedup falls below the thread count when the host takes a
      vCPU away.
    * ``throughput``: as many groups of :data:`_PROBE_LANES` independent, vectorised
      multiply-add chains, which keep every floating-point pipe of a core busy (as the
      SPH sums do), about :data:`PROBE_S` on 1 thread. Its speedup also falls when two
      vCPUs are the two hardware threads of one physical core, which then share its pipes;
      the latency-bound ``compute`` probe does not see that.
    * ``memory``: the STREAM triad over three arrays of :data:`_PROBE_STREAM` elements
      (below the thread count even on an idle machine; lower when other tenants load the
      shared cache and memory).
    """
    chains, lanes = np.empty(_PROBE_CHAINS), np.empty(_PROBE_CHAINS * _PROBE_LANES)
    a, b, c = np.zeros(_PROBE_STREAM), np.ones(_PROBE_STREAM), np.ones(_PROBE_STREAM)
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        chain_reps = _calibrated_reps(lambda r: _probe_chains(chains, r), 20_000)
        lane_reps = _calibrated_reps(lambda r: _probe_lanes(lanes, r))
        _probe_triad(a, b, c, 0.5)                # compile or load, and first touch, untimed
    finally:
        numba.set_num_threads(before)
    return {"compute": lambda: _probe_chains(chains, chain_reps),
            "throughput": lambda: _probe_lanes(lanes, lane_reps),
            "memory": lambda: _probe_triad(a, b, c, 0.5)}


def with_probes(fns: dict, settings: Settings) -> dict:
    """``fns`` of :func:`time_interleaved` plus each probe on each thread count, keyed
    ``(PROBE, kind, threads)``, when 1 thread and more are timed. The throughput probe
    opens each round and, keyed ``(PROBE, "throughput", threads, ROUND_END)``, closes it,
    so that :func:`full_core_rounds` can tell the rounds in which the host gave every
    thread a core of its own from start to end."""
    if 1 not in settings.threads or max(settings.threads) < 2:
        return fns
    probes = parallel_probes()
    threads = settings.threads
    return {**{(PROBE, "throughput", t): (t, probes["throughput"]) for t in threads},
            **fns,
            **{(PROBE, kind, t): (t, probes[kind]) for kind in ("compute", "memory") for t in threads},
            **{(PROBE, "throughput", t, ROUND_END): (t, probes["throughput"]) for t in threads}}


def _probe_samples(samples: dict, kind: str, threads: int) -> list[float]:
    """Every sample of the probe ``kind`` on ``threads`` (both blocks of a round, for the
    throughput probe)."""
    return [x for key, s in samples.items()
            if isinstance(key, tuple) and len(key) >= 3 and key[:3] == (PROBE, kind, threads)
            for x in s]


def probe_speedups(samples: dict) -> dict:
    """``{threads: {kind: median 1-thread time / median time on threads}}`` of the probes'
    samples in ``samples`` (from :func:`time_interleaved` of :func:`with_probes`), for
    threads > 1, kinds in the order of :data:`PROBE_KINDS`."""
    multi = sorted({key[2] for key in samples
                    if isinstance(key, tuple) and len(key) >= 3 and key[0] == PROBE and key[2] > 1})
    out: dict = {}
    for t in multi:
        for kind in PROBE_KINDS:
            one, many = _probe_samples(samples, kind, 1), _probe_samples(samples, kind, t)
            if one and many:
                out.setdefault(t, {})[kind] = statistics.median(one) / statistics.median(many)
    return out


def _in_rounds(samples: list[float], rounds: list[int], keep) -> list[float]:
    return [x for x, r in zip(samples, rounds) if r in keep]


def full_core_rounds(samples: dict, rounds: dict, threads: int) -> tuple[list[int], int]:
    """``(full, n_rounds)``: the rounds of :func:`time_interleaved` (``rounds`` as it
    returns them) in which the throughput probe's speedup on ``threads`` reached
    :data:`FULL_CORE_FRACTION` of ``threads`` in the block that opens the round and in the
    one that closes it (medians of each block), and how many rounds there were. In the
    other rounds the host gave the threads less than a core each: two vCPUs that are the
    hardware threads of one core, or a vCPU taken away."""
    n_rounds = 1 + max((max(r) for r in rounds.values() if r), default=-1)
    full = []
    for r in range(n_rounds):
        ok = True
        for place in ((), (ROUND_END,)):
            one = _in_rounds(samples.get((PROBE, "throughput", 1, *place), []),
                             rounds.get((PROBE, "throughput", 1, *place), []), {r})
            many = _in_rounds(samples.get((PROBE, "throughput", threads, *place), []),
                              rounds.get((PROBE, "throughput", threads, *place), []), {r})
            if not one or not many or (statistics.median(one) / statistics.median(many)
                                        < FULL_CORE_FRACTION * threads):
                ok = False
                break
        if ok:
            full.append(r)
    return full, n_rounds


def full_core_speedup(samples: dict, rounds: dict, one_key, many_key, threads: int) -> dict:
    """The record fields of the speedup of ``many_key`` (on ``threads``) over ``one_key``
    (1 thread) in the full-core rounds (:func:`full_core_rounds`):
    ``host_full_core_rounds`` ``[full, of]`` and ``speedup_full_core_rounds``, the median
    1-thread time over the median ``threads`` time of the samples in those rounds (None if
    there are none), with the criterion's ``full_core_fraction``. Empty without the
    probes' blocks."""
    if (PROBE, "throughput", threads) not in samples or one_key not in samples:
        return {}
    full, n_rounds = full_core_rounds(samples, rounds, threads)
    keep = set(full)
    one = _in_rounds(samples[one_key], rounds[one_key], keep)
    many = _in_rounds(samples[many_key], rounds[many_key], keep)
    speedup = statistics.median(one) / statistics.median(many) if one and many else None
    return {"host_full_core_rounds": [len(full), n_rounds], "speedup_full_core_rounds": speedup,
            "full_core_fraction": FULL_CORE_FRACTION}


# --------------------------------------------------------------------------------------
# records
# --------------------------------------------------------------------------------------

def record(case: str, n: int, threads: int, wall_s: float, steps: int, pairs: float | None = None,
           **extra) -> dict:
    """A successful measurement. ``wall_s`` is the (median) wall time of ``steps`` steps."""
    rec = {
        "case": case,
        "status": "ok",
        "n": int(n),
        "threads": int(threads),
        "wall_s": float(wall_s),
        "steps": int(steps),
        "ns_per_particle_step": float(wall_s) * 1e9 / (n * steps) if n and steps else None,
        "pairs": float(pairs) if pairs is not None else None,
        "pairs_per_s": float(pairs) / float(wall_s) if pairs is not None and wall_s > 0 else None,
    }
    rec.update(extra)
    return rec


def skipped(case: str, reason: str, **extra) -> dict:
    rec = {"case": case, "status": "skipped", "reason": reason, "n": None, "threads": None,
           "wall_s": None, "steps": None, "ns_per_particle_step": None, "pairs_per_s": None}
    rec.update(extra)
    return rec


def failed(case: str, exc: BaseException | str, **extra) -> dict:
    """A case that raised: recorded (with the reason) instead of aborting the suite."""
    if isinstance(exc, BaseException):
        reason = f"{type(exc).__name__}: {exc}"
        tb = traceback.format_exception(type(exc), exc, exc.__traceback__)
        extra.setdefault("traceback_tail", "".join(tb[-3:])[-2000:])
    else:
        reason = str(exc)
    rec = {"case": case, "status": "error", "reason": reason, "n": None, "threads": None,
           "wall_s": None, "steps": None, "ns_per_particle_step": None, "pairs_per_s": None}
    rec.update(extra)
    return rec


def log(msg: str) -> None:
    print(msg, flush=True)


def toml_string(s: str) -> str:
    """A Python string as a TOML basic string (for ``--set key=...`` overrides)."""
    return json.dumps(str(s))


# --------------------------------------------------------------------------------------
# particle fixtures
# --------------------------------------------------------------------------------------

def jittered_lattice(n: int, zmin: float = 0.0, zmax: float = 1.0, jitter: float = JITTER,
                     seed: int = SEED) -> tuple[np.ndarray, float]:
    """``n`` cell-centred lattice positions, each moved by a uniform ``+-jitter`` spacing.

    With ``jitter < 0.5`` the order is preserved, so the set stays sorted.
    """
    dz = (zmax - zmin) / n
    rng = np.random.default_rng(seed)
    z = zmin + (np.arange(n) + 0.5 + rng.uniform(-jitter, jitter, n)) * dz
    return z, dz


@dataclass
class PeriodicSet:
    """Extended (ghost-padded) arrays of a periodic jittered lattice for the density kernel."""

    z: np.ndarray
    m: np.ndarray
    v: np.ndarray
    h0: np.ndarray       #: initial smoothing-length guesses (eta * spacing)
    first: int
    last: int
    width: float

    @property
    def n(self) -> int:
        return self.last - self.first

    @property
    def n_ext(self) -> int:
        return self.z.shape[0]


def periodic_set(n: int, eta: float = ETA, seed: int = SEED) -> PeriodicSet:
    """Unit box, rho0 = 1, 1% jitter, small random velocities, periodic ghost images.

    The ghost layer is ``1.25 * 2 * eta * dz`` wide, as the package's first attempt in
    ``NeutralHydro.density``; with 1% jitter the converged ``h`` stays well inside it.
    """
    z, dz = jittered_lattice(n, seed=seed)
    rng = np.random.default_rng(seed + 1)
    v = 1e-3 * rng.standard_normal(n)
    m = np.full(n, dz)  # rho0 = 1
    width = 1.25 * 2.0 * eta * dz
    lo = np.nonzero(z < width)[0]
    hi = np.nonzero(z > 1.0 - width)[0]
    src = np.concatenate([hi, np.arange(n), lo])
    shift = np.concatenate([np.full(hi.size, -1.0), np.zeros(n), np.full(lo.size, 1.0)])
    zext = np.ascontiguousarray(z[src] + shift)
    return PeriodicSet(z=zext, m=np.ascontiguousarray(m[src]), v=np.ascontiguousarray(v[src]),
                       h0=np.full(zext.shape[0], eta * dz), first=int(hi.size),
                       last=int(hi.size + n), width=width)


def count_gather_pairs(z: np.ndarray, h: np.ndarray, first: int, last: int, support: float = 2.0) -> int:
    """Interacting neighbour pairs of one density sweep: ``sum_i #{j != i: |z_i - z_j| < 2 h_i}``."""
    zi = z[first:last]
    hi = h[first:last]
    lo = np.searchsorted(z, zi - support * hi, side="right")
    up = np.searchsorted(z, zi + support * hi, side="left")
    return int(np.sum(up - lo - 1))


def count_force_pairs(z: np.ndarray, h: np.ndarray, first: int, last: int, support: float = 2.0) -> int:
    """Pairs of the force sweep: ``sum_i #{j != i: |z_i - z_j| < 2 max(h_i, h_j)}`` (O(N k))."""
    zi = z[first:last]
    hmax = float(np.max(h))
    lo = np.searchsorted(z, zi - support * hmax, side="right")
    up = np.searchsorted(z, zi + support * hmax, side="left")
    total = 0
    width = int(np.max(up - lo))
    idx = np.arange(first, last)
    for k in range(-width, width + 1):
        if k == 0:
            continue
        j = idx + k
        ok = (j >= 0) & (j < z.shape[0])
        jj = j[ok]
        ii = idx[ok]
        r = np.abs(z[ii] - z[jj])
        total += int(np.count_nonzero((r < support * h[ii]) | (r < support * h[jj])))
    return total
