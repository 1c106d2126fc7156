"""The ``slabsph`` command line: parse, call, report. No physics here.

User errors (bad config, unwritable output, unreadable snapshot) are printed as one
line ``slabsph: error: ...`` with exit status 2 and no traceback.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import click

from . import __version__

EXIT_USER_ERROR = 2


def _user_error(message: str):
    click.echo(f"slabsph: error: {message}", err=True)
    sys.exit(EXIT_USER_ERROR)


class _ProgressPrinter:
    """Progress on stderr at most every ``interval`` seconds: time, steps, steps/s, ETA."""

    def __init__(self, interval: float = 2.0):
        self.interval = interval
        self._last = time.perf_counter()
        self._t_start = None
        self._step_start = None

    def __call__(self, p):
        if self._t_start is None:
            self._t_start, self._step_start = p.t, p.step - 1
        now = time.perf_counter()
        if now - self._last < self.interval:
            return
        self._last = now
        frac = (p.t - self._t_start) / max(p.t_end - self._t_start, 1e-300)
        rate = (p.step - self._step_start) / max(p.wall_s, 1e-9)
        eta = p.wall_s * (1.0 - frac) / frac if frac > 0 else float("inf")
        click.echo(f"  t = {p.t:.5g} / {p.t_end:.5g} [t] ({100 * frac:5.1f}%)  step {p.step}  "
                   f"dt = {p.dt:.3g}  {rate:.0f} steps/s  ETA {eta:.1f} s", err=True)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="slabsph")
def main():
    """Two-fluid SPH of ambipolar diffusion and thermal phases in a 1D molecular-cloud slab."""
    import warnings

    warnings.formatwarning = lambda message, *args, **kwargs: f"slabsph: warning: {message}\n"


@main.command()
@click.argument("config", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--output", "-o", "outdir", type=click.Path(file_okay=False, path_type=Path),
              help="Output directory (overrides [output] dir).")
@click.option("--set", "overrides", multiple=True, metavar="SECTION.KEY=VALUE",
              help="Override a config key (repeatable), e.g. --set run.t_end=0.1")
@click.option("--restart", "restart", type=click.Path(dir_okay=False, path_type=Path),
              help="Continue from this snapshot or checkpoint (bitwise like an uninterrupted run).")
@click.option("--resume", "resume_dir", type=click.Path(file_okay=False, path_type=Path),
              help="Continue from the latest complete snapshot or checkpoint in this directory.")
@click.option("--dry-run", is_flag=True, help="Validate the config and initial conditions, "
              "report sizes and estimates, write nothing.")
@click.option("--quiet", "-q", is_flag=True, help="No progress lines, no summary.")
def run(config, outdir, overrides, restart, resume_dir, dry_run, quiet):
    """Run the simulation described by CONFIG (a TOML file).

    SIGINT, SIGTERM or a file named 'stop' in the output directory write checkpoint.h5
    and end the run cleanly; continue it with --resume OUTPUT_DIR.
    """
    import signal

    from .config import ConfigError, load_config
    from .errors import SimulationError
    from .output import SnapshotError, latest_restart_file, toml_value
    from .simulation import OutputDirectoryError, Simulation, _prepare_outdir

    overrides = list(overrides)
    if restart is not None and resume_dir is not None:
        _user_error("--restart and --resume exclude each other")
    if resume_dir is not None and outdir is None:
        outdir = resume_dir
    if outdir is not None:
        overrides.append("output.dir=" + toml_value(str(outdir)))
    try:
        cfg = load_config(config, overrides)
        if resume_dir is not None:
            restart = latest_restart_file(resume_dir)
        if restart is not None:
            sim = Simulation.from_snapshot(restart, cfg)
        else:
            sim = Simulation(cfg)
        if dry_run:
            _report_dry_run(sim, cfg)
            return
        _prepare_outdir(Path(cfg.output.dir))  # a user error must come before any other output
        if not quiet:
            start = f", restarting from {restart} at t = {sim.clock.t:.6g}" if restart else ""
            click.echo(f"slabsph {__version__}: {cfg.run.problem}, {cfg.particles.n_neutral} neutrals"
                       f"{f' + {cfg.particles.n_ion} ions' if cfg.particles.n_ion else ''}, "
                       f"t_end = {cfg.run.t_end:g} [t], output in {cfg.output.dir}{start}", err=True)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda signum, frame: sim.request_stop(signal.Signals(signum).name))
        summary = sim.run(progress=None if quiet else _ProgressPrinter(), resume=restart is not None)
    except (ConfigError, OutputDirectoryError, SnapshotError) as exc:
        _user_error(str(exc))
    except ValueError as exc:  # bad initial conditions from consistent-looking input
        _user_error(f"{config}: cannot set up the run: {exc}")
    except SimulationError as exc:
        click.echo(f"slabsph: run stopped: {exc}", err=True)
        sys.exit(1)
    except OSError as exc:
        click.echo(f"slabsph: run stopped: cannot write output ({exc.strerror or exc}); "
                   f"earlier outputs are intact", err=True)
        sys.exit(1)
    if summary["stopped"]:
        click.echo(f"slabsph: {summary['stopped']}: checkpoint written at t = {summary['t']:.6g}; "
                   f"continue with: slabsph run {config} --resume {summary['outdir']}", err=True)
        return
    if not quiet:
        rate = summary["steps"] / max(summary["wall_s"], 1e-9)
        stages = summary.get("ad_stages") or 0
        drift = f" (+ {stages} super-step drift stages)" if stages else ""
        click.echo(f"done: t = {summary['t']:.6g} [t] in {summary['steps']} steps{drift}, "
                   f"{summary['wall_s']:.2f} s ({rate:.0f} steps/s); "
                   f"{len(summary['snapshots'])} snapshots in {summary['outdir']}", err=True)


def _report_dry_run(sim, cfg) -> None:
    """What a run would do: sizes, memory, first time step, an estimate of the run time."""
    import time as _time

    n = sim.neutrals.n + (sim.ions.n if sim.ions is not None else 0)
    nbytes = sum(getattr(sim.neutrals, f).nbytes for f in sim.neutrals.fields)
    if sim.ions is not None:
        nbytes += sum(getattr(sim.ions, f).nbytes for f in sim.ions.fields)
    n_ion = sim.ions.n if sim.ions is not None else 0
    t0 = _time.perf_counter()
    sim.evaluate(sim.neutrals)       # one rate evaluation, the cost of a step
    per_step = _time.perf_counter() - t0
    steps = (cfg.run.t_end - sim.clock.t) / sim.clock.dt if sim.clock.dt > 0 else float("inf")
    click.echo(f"dry run of {cfg.source}: problem {cfg.run.problem}; {sim.neutrals.n} neutrals, "
               f"{n_ion} ions; particle arrays {nbytes / 2**20:.1f} MiB "
               f"({nbytes / max(n, 1):.0f} B per particle); first time step {sim.clock.dt:.4g} [t]; "
               f"about {steps:.3g} steps to t_end = {cfg.run.t_end:g} at that step, "
               f"{steps * per_step:.3g} s at {per_step * 1e3:.2f} ms per step; nothing written.")


@main.command()
@click.argument("snapshot", type=click.Path(dir_okay=False, path_type=Path))
def info(snapshot):
    """Print a snapshot's metadata: code version, git revision, time, step, particles, parameters."""
    import h5py

    from .output import SnapshotError, read_snapshot

    try:
        snap = read_snapshot(snapshot)
        with h5py.File(snapshot, "r") as fh:
            code = dict(fh["Code"].attrs) if "Code" in fh else {}
    except SnapshotError as exc:
        _user_error(str(exc))
    n_ion = len(snap.ions["z"]) if snap.ions is not None else 0
    click.echo(f"{snapshot}")
    click.echo(f"  code         {code.get('Code', '?')} {code.get('Code Version', '?')} "
               f"(git {code.get('Git Revision', '?')})")
    click.echo(f"  time         {snap.time:.10g} [t]   step {snap.step}   dt {snap.dt:.6g} [t]")
    click.echo(f"  particles    {len(snap.neutrals['z'])} neutrals, {n_ion} ions")
    click.echo(f"  problem      {snap.config.run.problem}")
    click.echo("  parameters")
    for sec, body in snap.config.to_dict().items():
        for key, val in body.items():
            click.echo(f"    {sec}.{key} = {val!r}")


@main.command()
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", "-o", "out", type=click.Path(dir_okay=False, path_type=Path),
              help="Figure file (.png or .pdf); default: next to the first input.")
@click.option("--criterion", "-c", default="profile", show_default=True,
              type=click.Choice(["profile", "isothermal_local", "field_isobaric", "isochoric"]),
              help="Thermal-instability criterion shaded in the slab figures.")
@click.option("--exact/--no-exact", default=True,
              help="Overlay the exact solution where one exists (sod).")
@click.option("--x", "x_col", metavar="COLUMN",
              help="Sweep summary (.csv): the column on the x axis (default: the first swept parameter).")
@click.option("--y", "y_col", metavar="COLUMN",
              help="Sweep summary (.csv): the column on the y axis (default: the unstable mass "
                   "fraction at the last output time).")
def plot(files, out, criterion, exact, x_col, y_col):
    """Plot snapshots (overlaid), the space-time map of a ti_map.h5 file, or a result of a
    sweep summary.csv against a swept parameter (--x, --y).

    Slab snapshots with cooling give the paper's Fig. 2 (cooling and heating against
    position, unstable regions shaded, one panel per snapshot) in OUT and the physical
    profiles in OUT_profiles; other problems give density, velocity, pressure and
    internal energy against z.
    """
    from . import plot as plotting
    from .output import SnapshotError, is_ti_map, read_snapshot, read_ti_map

    out = out or files[0].with_suffix(".png")
    if out.suffix.lower() not in (".png", ".pdf"):
        _user_error(f"--out {out}: the figure must be a .png or .pdf file")
    written = []
    try:
        if files[0].suffix.lower() == ".csv":
            from .sweep import read_summary

            if len(files) > 1:
                _user_error("a sweep summary (.csv) is plotted on its own")
            written.append(plotting.plot_sweep_summary(read_summary(files[0]), out, x_col, y_col))
        elif is_ti_map(files[0]):
            if len(files) > 1:
                _user_error("a ti_map.h5 file is plotted on its own")
            written.append(plotting.plot_ti_map(read_ti_map(files[0]), out, criterion))
        else:
            snaps = [read_snapshot(p) for p in files]
            if snaps[0].config.run.problem == "slab" and "cool" in snaps[0].neutrals \
                    and snaps[0].config.cooling.model != "none":
                written.append(plotting.plot_cooling_heating(snaps, out, criterion))
                written.append(plotting.plot_slab_profiles(
                    snaps, out.with_name(out.stem + "_profiles" + out.suffix)))
            elif snaps[0].config.run.problem == "slab":
                written.append(plotting.plot_slab_profiles(snaps, out))
            else:
                written.append(plotting.plot_profiles(snaps, out, exact=exact))
    except SnapshotError as exc:
        _user_error(str(exc))
    except ValueError as exc:
        _user_error(str(exc))
    except OSError as exc:
        _user_error(f"{out}: cannot write the figure ({exc.strerror or exc})")
    for path in written:
        click.echo(f"wrote {path}", err=True)


@main.command()
@click.argument("sweep_file", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--output", "-o", "outdir", type=click.Path(file_okay=False, path_type=Path),
              help="Sweep directory (overrides [sweep] output).")
@click.option("--executor", default="dask", show_default=True, type=click.Choice(["dask", "processes"]),
              help="dask: dask.distributed (pip install 'slabsph[sweep]'), a local cluster unless "
                   "--scheduler/--scheduler-file/$DASK_SCHEDULER_ADDRESS name one; processes: local "
                   "processes of the standard library.")
@click.option("--workers", "-j", type=click.IntRange(min=1),
              help="Local workers, one Numba thread each (default: one per core).")
@click.option("--scheduler", metavar="ADDRESS",
              help="Address of a running Dask scheduler, e.g. tcp://10.0.0.5:8786 "
                   "(default: $DASK_SCHEDULER_ADDRESS).")
@click.option("--scheduler-file", type=click.Path(dir_okay=False, path_type=Path),
              help="Scheduler file of a running Dask scheduler (dask scheduler --scheduler-file).")
@click.option("--dry-run", is_flag=True, help="List the members, their directories and status; "
              "run and write nothing.")
@click.option("--quiet", "-q", is_flag=True, help="No progress lines, no tally.")
def sweep(sweep_file, outdir, executor, workers, scheduler, scheduler_file, dry_run, quiet):
    """Run the parameter sweep described by SWEEP_FILE (a TOML file; see docs/sweeps.md).

    Every member runs in OUTPUT/<name>/ like 'slabsph run'; OUTPUT/manifest.json records
    each member's parameters, status and wall time, OUTPUT/summary.csv its results. Rerun
    the same command to continue: finished members are skipped, the others rerun. Exit
    status 1 if a member failed.
    """
    from .config import ConfigError
    from .simulation import OutputDirectoryError
    from .sweep import load_sweep, plan, run_sweep

    if dry_run:
        try:
            sw = load_sweep(sweep_file, outdir)
            entries, _ = plan(sw)
        except ConfigError as exc:
            _user_error(str(exc))
        click.echo(f"{len(entries)} members ({sw.mode} of {' x '.join(sw.keys)}) in {sw.outdir}, "
                   f"base {sw.base}:")
        for e in entries:
            err = f"  ({e['error']['type']}: {e['error']['message']})" if e["status"] == "failed" else ""
            params = ", ".join(f"{k} = {v!r}" for k, v in e["parameters"].items())
            click.echo(f"  {e['name']}  {'done' if e['status'] == 'done' else 'to run'}  {params}{err}")
        return
    import signal

    def _terminate(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _terminate)
    report = None if quiet else (lambda line: click.echo(line, err=True))
    try:
        sw = load_sweep(sweep_file, outdir)
        result = run_sweep(sw, executor=executor, workers=workers, scheduler=scheduler,
                           scheduler_file=scheduler_file, report=report)
    except (ConfigError, OutputDirectoryError) as exc:
        _user_error(str(exc))
    except KeyboardInterrupt:
        click.echo("slabsph: sweep interrupted; unfinished members are pending: rerun the same "
                   "command to continue", err=True)
        sys.exit(130)
    except OSError as exc:
        click.echo(f"slabsph: sweep stopped: cannot write its files ({exc.strerror or exc}); "
                   f"finished members are intact", err=True)
        sys.exit(1)
    if result["failed"]:
        sys.exit(1)


if __name__ == "__main__":  # pragma: no cover
    main()
