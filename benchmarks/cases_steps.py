"""Whole-step cases: ``hydro_step``, ``twofluid_step`` and the end-to-end ``seed_run``.

A sample is one call of :meth:`slabsph.Simulation.step` (both species' sorts, ghosts,
densities, forces, the integrator and the next time step), timed after one warm-up step.
The step cases keep one simulation per size and thread count and alternate their steps
(:func:`benchmarks.common.time_interleaved`), so that the 2-thread speedup and the
flatness of the cost in N compare samples taken in the same minutes; the blocks also time
three parallel probes (:func:`benchmarks.common.parallel_probes`), whose speedups the records
carry as ``host_probe_speedups``. The throughput probe opens and closes each round of
blocks: the multi-thread records also carry the speedup over the rounds in which it showed
every thread a core of its own (``speedup_full_core_rounds``, in ``host_full_core_rounds``
``[full, of]`` rounds; :func:`benchmarks.common.full_core_rounds`).
"""

from __future__ import annotations

import shutil
import tempfile
import time

import numba

from .common import (SEED_CONFIG, Settings, count_force_pairs, failed, full_core_rounds,
                     full_core_speedup, jittered_lattice, log, probe_speedups, record, skipped,
                     summarise, time_interleaved, toml_string, with_probes)

MISSING_SEED = (f"{SEED_CONFIG.relative_to(SEED_CONFIG.parents[1])} does not exist yet "
                "(the case runs once it does)")


def soundwave_dict(n: int, threads: int, outdir: str) -> dict:
    """A periodic uniform box (the soundwave problem with a 1e-6 amplitude), ``n`` neutrals."""
    return {
        "run": {"problem": "soundwave", "t_end": 1.0, "threads": int(threads)},
        "output": {"dir": str(outdir), "times": [0.0]},
        "particles": {"n_neutral": int(n)},
        "eos": {"model": "gamma", "gamma": 5.0 / 3.0},
        "boundary": {"kind": "periodic", "zmin": 0.0, "zmax": 1.0},
        "soundwave": {"rho0": 1.0, "p0": 0.6, "amplitude": 1.0e-6, "wavelengths": 1},
    }


def hydro_simulation(n: int, threads: int, outdir: str):
    """The hydro_step fixture: soundwave box with the lattice jittered by 1%, rates re-evaluated."""
    import slabsph

    sim = slabsph.Simulation(slabsph.load_config(soundwave_dict(n, threads, outdir)))
    ps = sim.neutrals
    z, _ = jittered_lattice(n)
    ps.z[:] = z
    sim.evaluate(ps)
    sim.clock.dt = sim.timestep()
    return sim


def seed_overrides(n_total: int | None, threads: int, outdir: str, t_end: float | None = None,
                   ad_integrator: str | None = None) -> list[str]:
    out = [f"run.threads={int(threads)}", f"output.dir={toml_string(outdir)}"]
    if ad_integrator is not None:
        out.append(f"timestep.ad_integrator={toml_string(ad_integrator)}")
    if n_total is not None:
        out += [f"particles.n_neutral={n_total // 2}", f"particles.n_ion={n_total - n_total // 2}"]
    if t_end is not None:
        out += [f"run.t_end={t_end!r}", f"output.times=[0.0, {t_end!r}]"]
    return out


class _Stepper:
    """The timed call of one size and thread count: a step of its simulation, which is set
    up again (untimed, before a block) once it has taken ``restart_after`` steps."""

    def __init__(self, make, n: int, threads: int, restart_after: int | None):
        self.make, self.n, self.threads, self.restart_after = make, n, threads, restart_after
        self.sim = make(n, threads)
        self.steps_before = 0          # steps of the simulations it has replaced
        self.restarts = 0

    def __call__(self):
        self.sim.step()

    def prepare(self):
        if self.restart_after is not None and self.sim.clock.step >= self.restart_after:
            self.steps_before += self.sim.clock.step
            self.restarts += 1
            self.sim = self.make(self.n, self.threads)

    @property
    def steps_taken(self) -> int:
        return self.steps_before + self.sim.clock.step


def _time_all_sizes(case: str, settings: Settings, sizes, make,
                    restart_after: int | None = None) -> tuple[dict, dict, dict, list]:
    """Simulations ``make(n, threads)`` for every size and thread count, their steps timed
    in interleaved blocks (:func:`benchmarks.common.time_interleaved`), so that the cost per
    particle at different N and the 2-thread speedup compare samples from the same minutes.
    The rounds go on until each thread count > 1 has ``settings.full_core_rounds``
    full-core rounds (:func:`benchmarks.common.full_core_rounds`), for at most
    ``settings.max_rounds_s``; a simulation that has taken ``restart_after`` steps (if
    given) starts again before its next block. Returns the :class:`_Stepper` of each
    ``(n, threads)``, the samples by ``(n, threads)`` (and the probes'), the round of each
    sample, and failure records of the sizes that could not be set up."""
    steppers, failures = {}, []
    for n in sizes:
        try:
            for threads in settings.threads:
                steppers[n, threads] = _Stepper(make, n, threads, restart_after)
        except Exception as exc:  # noqa: BLE001
            failures.append(failed(case, exc, n=n))
            for threads in settings.threads:
                steppers.pop((n, threads), None)
    multi = [t for t in settings.threads if t > 1]

    def enough(samples, rounds):
        return all(len(full_core_rounds(samples, rounds, t)[0]) >= settings.full_core_rounds
                   for t in multi)

    rounds: dict = {}
    fns = with_probes({key: (key[1], st, st.prepare) for key, st in steppers.items()}, settings)
    samples = time_interleaved(fns, settings, rounds=rounds,
                               until=enough if multi and 1 in settings.threads
                               and settings.full_core_rounds else None,
                               max_s=settings.max_rounds_s)
    return steppers, samples, rounds, failures


_INTERLEAVED = "interleaved with the other thread counts and sizes"

#: Steps after which a seed slab of ``twofluid_step`` starts again: that of N = 1e3 (some
#: 500 steps a block) reaches t = 35 in 10 000 steps (the paper's run ends at 17.2); left to
#: run on, it evolved into a state whose density solve failed at step 19 825 (t = 247).
SLAB_RESTART_STEPS = 10_000


def _probes(speedups: dict, samples: dict, rounds: dict, n: int, threads: int) -> dict:
    """The record fields of the probes timed in the same blocks as the steps of ``n`` on
    ``threads``: their speedups by kind (:func:`benchmarks.common.probe_speedups`), and
    the steps' speedup in the full-core rounds (:func:`benchmarks.common.full_core_speedup`)."""
    if threads not in speedups:
        return {}
    return {"host_probe_speedups": speedups[threads],
            **full_core_speedup(samples, rounds, (n, 1), (n, threads), threads)}


def run_hydro_step(settings: Settings) -> list[dict]:
    out = []
    tmp = tempfile.mkdtemp(prefix="slabsph_bench_")
    try:
        try:
            steppers, samples, rounds, out = _time_all_sizes(
                "hydro_step", settings, settings.sizes,
                lambda n, threads: hydro_simulation(n, threads, f"{tmp}/{n}_{threads}"))
        except Exception as exc:  # noqa: BLE001
            return [failed("hydro_step", exc)]
        probes = probe_speedups(samples)
        for (n, threads), st in steppers.items():
            sim = st.sim
            s = summarise(samples[n, threads])
            lay = sim.hydro.layout
            zext = lay.extend_position(sim.neutrals.z)
            pairs = count_force_pairs(zext, lay.extend(sim.neutrals.h), lay.first, lay.last)
            rec = record("hydro_step", n, threads, s.pop("wall_s"), 1,
                         variant="soundwave box, 1% jitter", force_pairs=pairs,
                         evaluations_per_step=1, steps_taken=st.steps_taken, timing=_INTERLEAVED,
                         **_probes(probes, samples, rounds, n, threads), **s)
            out.append(rec)
            log(_line(rec))
        del steppers
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        numba.set_num_threads(max(settings.threads))
    return out


def run_twofluid_step(settings: Settings) -> list[dict]:
    if not SEED_CONFIG.exists():
        return [skipped("twofluid_step", MISSING_SEED)]
    import slabsph

    def make(n, threads):
        # one step of the physics: the drift inside the step (with "sts" a step holds a
        # variable number of drift stages; seed_run measures that)
        cfg = slabsph.load_config(SEED_CONFIG, seed_overrides(
            n, threads, f"{tmp}/{n}_{threads}", t_end=0.01, ad_integrator="explicit"))
        return slabsph.Simulation(cfg)

    tmp = tempfile.mkdtemp(prefix="slabsph_bench_")
    try:
        try:
            steppers, samples, rounds, out = _time_all_sizes(
                "twofluid_step", settings, settings.twofluid_sizes, make,
                restart_after=SLAB_RESTART_STEPS)
        except Exception as exc:  # noqa: BLE001
            return [failed("twofluid_step", exc)]
        probes = probe_speedups(samples)
        for (n, threads), st in steppers.items():
            sim = st.sim
            n_all = sim.neutrals.n + (sim.ions.n if sim.ions is not None else 0)
            s = summarise(samples[n, threads])
            rec = record("twofluid_step", n_all, threads, s.pop("wall_s"), 1,
                         variant="seed_paper.toml, explicit AD", ad_integrator="explicit",
                         n_neutral=sim.neutrals.n,
                         n_ion=sim.ions.n if sim.ions is not None else 0,
                         steps_taken=st.steps_taken, restarts=st.restarts, timing=_INTERLEAVED,
                         **_probes(probes, samples, rounds, n, threads), **s)
            out.append(rec)
            log(_line(rec))
        del steppers
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        numba.set_num_threads(max(settings.threads))
    return out


def run_seed_run(settings: Settings) -> list[dict]:
    if not SEED_CONFIG.exists():
        return [skipped("seed_run", MISSING_SEED)]
    if settings.quick:
        return [skipped("seed_run", "--quick: the end-to-end seed run and its extrapolation "
                        "are only part of the full suite")]
    import slabsph

    # The paper's N (1600) is far too small for threads to pay (see twofluid_step at 1e3),
    # and on a shared machine extra OpenMP threads stall: one thread unless asked otherwise.
    threads = settings.seed_threads
    out = []
    tmp = tempfile.mkdtemp(prefix="slabsph_seed_")
    try:
        # 1. the run as configured (default time-step criteria), snapshots written
        cfg = slabsph.load_config(SEED_CONFIG, seed_overrides(None, threads, tmp + "/run"))
        # (first, untimed: compile whatever the step cases left out, the run loop's kernels
        # and the super steps, for this run and its explicit twin, so that the timed runs
        # measure running, not compiling; the cold start is the startup case's)
        warmup_s = {name: _warm_up(slabsph, threads, tmp, name)
                    for name in dict.fromkeys((cfg.timestep.ad_integrator, "explicit"))}
        default_criteria = cfg.timestep.criteria
        full = None
        sim = None
        t0 = time.perf_counter()
        try:
            sim = slabsph.Simulation(cfg)
            setup_s = time.perf_counter() - t0
            summary = sim.run(progress=_Progress())
            n_all = sim.neutrals.n + (sim.ions.n if sim.ions is not None else 0)
            full = record("seed_run", n_all, threads, summary["wall_s"], max(summary["steps"], 1),
                          variant=f"criteria={default_criteria}, ad_integrator={cfg.timestep.ad_integrator}",
                          ad_integrator=cfg.timestep.ad_integrator, ad_stages=summary.get("ad_stages"),
                          extrapolated=False, t_end=cfg.run.t_end, setup_s=setup_s,
                          mean_dt=cfg.run.t_end / max(summary["steps"], 1),
                          snapshots=len(summary["snapshots"]),
                          warmup_s=warmup_s.get(cfg.timestep.ad_integrator),
                          warmup_t_end=WARMUP_T_END)
            out.append(full)
            log(_line(full))
            if cfg.timestep.ad_integrator != "explicit":
                out.append(_explicit_twin(slabsph, threads, tmp, full, warmup_s["explicit"]))
                log(_line(out[-1]))
        except Exception as exc:  # noqa: BLE001
            extra = {"variant": f"criteria={default_criteria}", "threads": threads,
                     "wall_until_failure_s": time.perf_counter() - t0}
            if sim is not None:
                extra.update(t_reached=sim.clock.t, steps_reached=sim.clock.step,
                             n=sim.neutrals.n + (sim.ions.n if sim.ions is not None else 0))
            out.append(failed("seed_run", exc, **extra))
        # 2. the paper's eq. (33) with the ion Alfven speed, over a short interval
        try:
            ref_steps, ref_note = None, None
            if full is not None:
                ref_steps, ref_note = full["steps"], "the full run's step count"
            elif out and out[-1].get("t_reached"):
                fail = out[-1]
                ref_steps = fail["steps_reached"] * cfg.run.t_end / fail["t_reached"]
                ref_note = (f"the failed run's {fail['steps_reached']} steps to t = {fail['t_reached']:.4g}, "
                            "scaled to t_end")
            out.append(_extrapolate(slabsph, threads, tmp, ref_steps, ref_note, default_criteria))
            log(_line(out[-1]) + "  (extrapolated)")
        except Exception as exc:  # noqa: BLE001
            out.append(failed("seed_run", exc, variant="criteria=paper", extrapolated=True))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


#: Model time of the untimed warm-up runs of the seed config before its timed run (some 8
#: steps with sts, 180 explicit: every kernel of the run loop, one snapshot and map row).
WARMUP_T_END = 0.2


def _warm_up(slabsph, threads, tmp, ad_integrator: str) -> float:
    """Run the seed config with ``ad_integrator`` to :data:`WARMUP_T_END`, untimed by the
    case, so that the kernels only its run uses are compiled (or loaded from the cache)
    before the timed run: in a fresh checkout the first timed run took 9.7 s against 3.0 s
    for the second. Returns the warm-up's wall time (compiling included), None if it
    failed (the timed run then reports why)."""
    overrides = seed_overrides(None, threads, tmp + f"/warmup_{ad_integrator}",
                               t_end=WARMUP_T_END, ad_integrator=ad_integrator)
    t0 = time.perf_counter()
    try:
        slabsph.Simulation(slabsph.load_config(SEED_CONFIG, overrides)).run()
    except Exception:  # noqa: BLE001
        return None
    return time.perf_counter() - t0


def _explicit_twin(slabsph, threads, tmp, sts_record, warmup_s=None) -> dict:
    """The same seed run with the drift inside the step (bound by the explicit AD limit),
    end to end: the reference of the super-time-stepping's step saving."""
    cfg = slabsph.load_config(SEED_CONFIG, seed_overrides(None, threads, tmp + "/explicit",
                                                          ad_integrator="explicit"))
    try:
        summary = slabsph.Simulation(cfg).run(progress=_Progress())
    except Exception as exc:  # noqa: BLE001
        return failed("seed_run", exc, variant="ad_integrator=explicit", ad_integrator="explicit")
    steps = max(summary["steps"], 1)
    rec = record("seed_run", sts_record["n"], threads, summary["wall_s"], steps,
                 variant=f"criteria={cfg.timestep.criteria}, ad_integrator=explicit",
                 ad_integrator="explicit", extrapolated=False, t_end=cfg.run.t_end,
                 mean_dt=cfg.run.t_end / steps, warmup_s=warmup_s, warmup_t_end=WARMUP_T_END)
    sts_record["ad_explicit_steps"] = steps
    sts_record["explicit_over_sts_steps"] = steps / sts_record["steps"]
    return rec


def _extrapolate(slabsph, threads, tmp, ref_steps, ref_note, default_criteria, max_wall=20.0,
                 max_steps=2000):
    """Step count of the paper's time-step criteria, from the mean dt of the first steps.

    Both criteria run for the same number of steps from t = 0 (the 'paper' run stops after
    ``max_steps`` steps or ``max_wall`` seconds). The estimate is ``t_end / <dt_paper>``;
    a second estimate scales the default run's step count (``ref_steps``) by
    ``<dt_default>/<dt_paper>`` over the same interval (this accounts for how dt evolves in
    the default run only).
    """
    def interval(criteria, nsteps=None):
        cfg = slabsph.load_config(SEED_CONFIG, seed_overrides(None, threads, tmp + "/x") +
                                  [f"timestep.criteria={criteria}"])
        sim = slabsph.Simulation(cfg)
        t0 = time.perf_counter()
        k = 0
        while (k < nsteps) if nsteps is not None else (k < max_steps and time.perf_counter() - t0 < max_wall):
            sim.step()
            k += 1
        return cfg, sim.clock.t, k, time.perf_counter() - t0

    cfg, t_paper, k, wall = interval("paper")
    _, t_def, _, _ = interval(default_criteria, nsteps=k)
    dt_paper = t_paper / k
    steps_needed = cfg.run.t_end / dt_paper
    ratio = (t_def / k) / dt_paper
    wall_per_step = wall / k
    n_all = cfg.particles.n_neutral + cfg.particles.n_ion
    return record("seed_run", n_all, threads, steps_needed * wall_per_step, int(round(steps_needed)),
                  variant="criteria=paper", extrapolated=True, t_end=cfg.run.t_end,
                  interval_steps=k, interval_t=t_paper, interval_wall_s=wall, mean_dt=dt_paper,
                  default_criteria=default_criteria, interval_mean_dt_default=t_def / k,
                  dt_ratio_default_over_paper=ratio,
                  steps_scaled_from_default_run=ref_steps * ratio if ref_steps else None,
                  steps_scaled_basis=ref_note,
                  note=(f"extrapolated from the first {k} steps (t = {t_paper:.3g}): "
                        f"t_end / mean dt; wall_s = steps x measured wall per step"))


class _Progress:
    """A line every ``interval`` seconds while the seed run goes (it takes minutes)."""

    def __init__(self, interval: float = 30.0):
        self.interval = interval
        self.last = time.perf_counter()

    def __call__(self, p):
        now = time.perf_counter()
        if now - self.last >= self.interval:
            self.last = now
            log(f"    seed_run: t = {p.t:.4g} / {p.t_end:g}, step {p.step}, dt = {p.dt:.3g}, "
                f"{p.wall_s:.0f} s")


def _line(rec: dict) -> str:
    return (f"  {rec['case']:<13} {rec.get('variant', ''):<26} N={rec['n']:>8} T={rec['threads']} "
            + (f"{rec['wall_s'] * 1e3:10.3f} ms" if rec["wall_s"] < 10 else f"{rec['wall_s']:10.1f} s ")
            + f" x {rec['steps']} steps  "
            f"{rec['ns_per_particle_step']:8.1f} ns/particle-step"
            + (("  (probes " + ", ".join(f"{k} {v:.2f}" for k, v in rec["host_probe_speedups"].items()) + ")")
               if "host_probe_speedups" in rec else "")
            + _full_core_text(rec))


def _full_core_text(rec: dict) -> str:
    """``  full-core rounds 5/9: speedup 1.93``, or nothing without the probes."""
    if "host_full_core_rounds" not in rec:
        return ""
    full, of = rec["host_full_core_rounds"]
    sp = rec["speedup_full_core_rounds"]
    return f"  full-core rounds {full}/{of}" + (f": speedup {sp:.2f}" if sp is not None else "")
