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


@main.command()
@click.argument("config", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--output", "-o", "outdir", type=click.Path(file_okay=False, path_type=Path),
              help="Output directory (overrides [output] dir).")
@click.option("--set", "overrides", multiple=True, metavar="SECTION.KEY=VALUE",
              help="Override a config key (repeatable), e.g. --set run.t_end=0.1")
@click.option("--quiet", "-q", is_flag=True, help="No progress lines, no summary.")
def run(config, outdir, overrides, quiet):
    """Run the simulation described by CONFIG (a TOML file)."""
    from .config import ConfigError, load_config
    from .errors import SimulationError
    from .output import SnapshotError, toml_value
    from .simulation import OutputDirectoryError, Simulation, _prepare_outdir

    overrides = list(overrides)
    if outdir is not None:
        overrides.append("output.dir=" + toml_value(str(outdir)))
    try:
        cfg = load_config(config, overrides)
        sim = Simulation(cfg)
        _prepare_outdir(Path(cfg.output.dir))  # a user error must come before any other output
        if not quiet:
            click.echo(f"slabsph {__version__}: {cfg.run.problem}, {cfg.particles.n_neutral} neutrals, "
                       f"t_end = {cfg.run.t_end:g} [t], output in {cfg.output.dir}", err=True)
        summary = sim.run(progress=None if quiet else _ProgressPrinter())
    except (ConfigError, OutputDirectoryError, SnapshotError) as exc:
        _user_error(str(exc))
    except ValueError as exc:  # bad initial conditions from consistent-looking input
        _user_error(f"{config}: cannot set up the run: {exc}")
    except SimulationError as exc:
        click.echo(f"slabsph: run stopped: {exc}", err=True)
        sys.exit(1)
    if not quiet:
        rate = summary["steps"] / max(summary["wall_s"], 1e-9)
        click.echo(f"done: t = {summary['t']:.6g} [t] in {summary['steps']} steps, "
                   f"{summary['wall_s']:.2f} s ({rate:.0f} steps/s); "
                   f"{len(summary['snapshots'])} snapshots in {summary['outdir']}", err=True)


@main.command()
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", "-o", "out", type=click.Path(dir_okay=False, path_type=Path),
              help="Figure file (.png or .pdf); default: next to the first input.")
@click.option("--criterion", "-c", default="profile", show_default=True,
              type=click.Choice(["profile", "isothermal_local", "field_isobaric", "isochoric"]),
              help="Thermal-instability criterion shaded in the slab figures.")
@click.option("--exact/--no-exact", default=True,
              help="Overlay the exact solution where one exists (sod).")
def plot(files, out, criterion, exact):
    """Plot snapshots (overlaid), or the space-time map of a ti_map.h5 file.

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
        if is_ti_map(files[0]):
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


if __name__ == "__main__":  # pragma: no cover
    main()
