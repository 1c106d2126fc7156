"""The ``slabsph run`` and ``slabsph plot`` commands end to end, as subprocesses (SPEC section 8)."""

import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import pytest

import slabsph

REPO = Path(__file__).resolve().parents[2]
SOD_TOML = REPO / "configs" / "sod.toml"
#: Shortened sod run: fast, but long enough for real steps and two snapshots.
OVERRIDES = ["run.t_end=0.05", "output.times=[0.0,0.05]"]
OUTPUT_FILES = ("snapshot_0000.h5", "snapshot_0001.h5", "timeseries.ev", "config_resolved.toml")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: A two-snapshot profile figure is ~80 kB; an empty or broken figure is far smaller.
MIN_FIGURE_BYTES = 10_000
#: Relative tolerance on snapshot times (the run lands exactly on output times).
TIME_REL_TOL = 1e-12
EXIT_USER_ERROR = 2
SUBPROCESS_TIMEOUT_S = 300


def run_cli(args, cwd):
    return subprocess.run([sys.executable, "-m", "slabsph.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT_S)


def set_args(overrides):
    return [a for o in overrides for a in ("--set", o)]


def assert_one_line_user_error(proc, *fragments):
    assert "Traceback" not in proc.stdout + proc.stderr, proc.stderr
    assert proc.returncode == EXIT_USER_ERROR, (proc.returncode, proc.stderr)
    lines = proc.stderr.rstrip("\n").split("\n")
    assert len(lines) == 1 and lines[0].startswith("slabsph: error: "), proc.stderr
    for frag in fragments:
        assert frag in lines[0], f"{frag!r} not in {lines[0]!r}"


@pytest.fixture(scope="module")
def sod_run(tmp_path_factory):
    """One shortened sod run through the CLI: (completed process, output directory)."""
    work = tmp_path_factory.mktemp("sod_cli")
    outdir = work / "out"
    proc = run_cli(["run", SOD_TOML, "--output", outdir, *set_args(OVERRIDES)], cwd=work)
    return proc, outdir


def test_run_exits_zero_and_writes_outputs(sod_run):
    proc, outdir = sod_run
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    for name in OUTPUT_FILES:
        assert (outdir / name).is_file(), f"missing {name}"
    assert not list(outdir.glob("*.tmp")), "temporary files left behind"


def test_run_reports_progress_and_summary_on_stderr(sod_run):
    proc, outdir = sod_run
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert lines[0].startswith("slabsph ") and "sod" in lines[0] and "450 neutrals" in lines[0]
    summary = lines[-1]
    assert summary.startswith("done: t = 0.05 "), summary
    assert "2 snapshots" in summary and str(outdir) in summary


def test_snapshots_are_at_the_output_times(sod_run):
    _, outdir = sod_run
    for index, t_out in enumerate([0.0, 0.05]):
        with h5py.File(outdir / f"snapshot_{index:04d}.h5", "r") as fh:
            assert fh["Header"].attrs["Time"][0] == pytest.approx(t_out, rel=TIME_REL_TOL, abs=0.0)
            assert fh["Header"].attrs["NumPart_ThisFile"][0] == 450


def test_ev_time_series_has_header_and_rows(sod_run):
    _, outdir = sod_run
    ev = slabsph.read_ev(outdir / "timeseries.ev")
    assert {"time", "dt", "mass"} <= set(ev)
    assert len(ev["time"]) >= 2 and ev["time"][0] == 0.0
    assert ev["time"][-1] == pytest.approx(0.05, rel=TIME_REL_TOL)


def test_resolved_config_loads_back_equal(sod_run):
    _, outdir = sod_run
    resolved = slabsph.load_config(outdir / "config_resolved.toml")
    direct = slabsph.load_config(SOD_TOML, [*OVERRIDES, f"output.dir='{outdir}'"])
    assert resolved.to_dict() == direct.to_dict()
    assert resolved.run.t_end == 0.05 and list(resolved.output.times) == [0.0, 0.05]


def test_quiet_prints_nothing(tmp_path):
    outdir = tmp_path / "quiet"
    proc = run_cli(["run", SOD_TOML, "--output", outdir, "--quiet", *set_args(OVERRIDES)],
                   cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "" and proc.stderr == ""
    for name in OUTPUT_FILES:
        assert (outdir / name).is_file(), f"missing {name}"


def test_output_dir_with_quote_and_backslash_is_taken_literally(tmp_path):
    """--output is passed through TOML; quotes and backslashes must not be interpreted."""
    outdir = tmp_path / 'we"ird\\tname'
    proc = run_cli(["run", SOD_TOML, "-o", outdir, "-q", "--set", "particles.n_neutral=60",
                    *set_args(["run.t_end=0.01", "output.times=[0.0,0.01]"])], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (outdir / "snapshot_0001.h5").is_file(), sorted(p.name for p in tmp_path.iterdir())
    assert slabsph.load_config(outdir / "config_resolved.toml").output.dir == str(outdir)


def test_plot_overlays_snapshots_into_png(sod_run, tmp_path):
    _, outdir = sod_run
    fig = tmp_path / "fig.png"
    proc = run_cli(["plot", outdir / "snapshot_0001.h5", outdir / "snapshot_0000.h5", "--out", fig],
                   cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    data = fig.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert len(data) > MIN_FIGURE_BYTES, len(data)


def _text_file(tmp_path, _outdir):
    path = tmp_path / "notes.h5"
    path.write_text("this is not HDF5\n")
    return path


def _missing_file(tmp_path, _outdir):
    return tmp_path / "no_such_snapshot.h5"


def _snapshot_with_bad_config(tmp_path, outdir):
    """A real snapshot whose embedded resolved config has a key this version rejects."""
    path = tmp_path / "bad_config.h5"
    shutil.copy(outdir / "snapshot_0001.h5", path)
    with h5py.File(path, "r+") as fh:
        attrs = fh["Parameters"].attrs
        attrs["ResolvedConfigTOML"] = attrs["ResolvedConfigTOML"].replace("[run]\n", "[run]\nt_ned = 1.0\n")
    return path


def _hdf5_not_a_snapshot(tmp_path, _outdir):
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as fh:
        fh["data"] = [1.0, 2.0]
    return path


def _snapshot_without_config(tmp_path, _outdir):
    """The snapshot groups exist, but the embedded resolved config does not."""
    path = tmp_path / "no_config.h5"
    with h5py.File(path, "w") as fh:
        for grp in ("Header", "Parameters", "PartType0"):
            fh.create_group(grp)
    return path


@pytest.mark.parametrize("make_path", [_text_file, _missing_file, _hdf5_not_a_snapshot,
                                       _snapshot_without_config, _snapshot_with_bad_config],
                         ids=["text-file", "missing-file", "hdf5-not-a-snapshot",
                              "snapshot-without-config", "snapshot-with-bad-config"])
def test_plot_bad_snapshot_is_one_line_user_error(sod_run, tmp_path, make_path):
    _, outdir = sod_run
    path = make_path(tmp_path, outdir)
    fig = tmp_path / "fig.png"
    proc = run_cli(["plot", path, "--out", fig], cwd=tmp_path)
    assert_one_line_user_error(proc, str(path))
    assert not fig.exists()


def test_plot_unwritable_figure_is_one_line_user_error(sod_run, tmp_path):
    _, outdir = sod_run
    blocker = tmp_path / "afile"
    blocker.write_text("a regular file\n")
    fig = blocker / "fig.png"
    proc = run_cli(["plot", outdir / "snapshot_0001.h5", "--out", fig], cwd=tmp_path)
    assert_one_line_user_error(proc, str(fig))


def test_plot_rejects_unknown_figure_format(sod_run, tmp_path):
    _, outdir = sod_run
    proc = run_cli(["plot", outdir / "snapshot_0001.h5", "--out", tmp_path / "fig.jpg"], cwd=tmp_path)
    assert_one_line_user_error(proc, "fig.jpg", ".png or .pdf")
