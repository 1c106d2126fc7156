"""The sweep summary (issue 8): scalar results of a run directory, the CSV that reads back
exactly, and ``slabsph plot SUMMARY.csv``."""

from __future__ import annotations

import math

import numpy as np
import pytest

import slabsph
from slabsph import sweep as sweeps
from slabsph import units

from .common import BASE, EXIT_USER_ERROR, TINY_SET, run_cli

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: A one-panel line plot is ~30 kB; an empty or broken figure is far smaller.
MIN_FIGURE_BYTES = 10_000


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """One tiny seed-slab run written in-process, like a member or a `slabsph run`."""
    out = tmp_path_factory.mktemp("tiny") / "run"
    overrides = [f"{k}={slabsph.output.toml_value(v)}" for k, v in TINY_SET.items()]
    cfg = slabsph.load_config(BASE, [*overrides, "slab.alpha0=2.0", "slab.T0=70.0",
                                     f"output.dir={slabsph.output.toml_value(str(out))}"])
    slabsph.Simulation(cfg).run()
    return out


def test_results_columns_in_physical_units(tiny_run):
    res = sweeps.run_results(tiny_run)
    assert list(res) == ["unstable_mass_fraction_t0yr", "unstable_inner_z_AU_t0yr",
                         "unstable_mass_fraction_t1750yr", "unstable_inner_z_AU_t1750yr",
                         "unstable_mass_fraction_t3500yr", "unstable_inner_z_AU_t3500yr",
                         "T_center_final_K"]
    assert all(isinstance(v, float) for v in res.values())


def test_results_are_computed_from_the_snapshots(tiny_run):
    res = sweeps.run_results(tiny_run)
    for k, label in enumerate(["t0yr", "t1750yr", "t3500yr"]):
        nt = slabsph.read_snapshot(tiny_run / f"snapshot_{k:04d}.h5").neutrals
        unstable = nt["ti_profile"] == 1
        frac = np.sum(nt["m"][unstable]) / np.sum(nt["m"])
        assert res[f"unstable_mass_fraction_{label}"] == frac
        assert 0.0 < frac < 1.0, f"the tiny run should have an unstable region at {label}: {frac}"
        edge_au = res[f"unstable_inner_z_AU_{label}"]
        innermost = units.length_au(np.min(np.abs(nt["z"][unstable])))
        assert 0.0 < edge_au <= innermost, (edge_au, innermost)
    last = slabsph.read_snapshot(tiny_run / "snapshot_0002.h5").neutrals
    order = np.argsort(last["z"])
    assert res["T_center_final_K"] == np.interp(0.0, last["z"][order], last["temperature"][order])
    assert 40.0 < res["T_center_final_K"] <= 70.0          # cooled from T0 = 70 K


def test_inner_edge_definition():
    z = np.array([-4.0, -3.0, -2.0, -1.0, 1.0, 2.0, 3.0, 4.0])
    assert math.isnan(sweeps._inner_edge(z, np.zeros(8, dtype=np.int8)))
    outer = np.array([1, 1, 0, 0, 0, 0, 1, 1], dtype=np.int8)
    assert sweeps._inner_edge(z, outer) == 2.5          # midpoint towards the centre
    one_side = np.array([0, 0, 0, 0, 0, 1, 1, 0], dtype=np.int8)
    assert sweeps._inner_edge(z, one_side) == 1.5
    centre = np.array([0, 0, 0, 1, 0, 0, 0, 0], dtype=np.int8)
    assert sweeps._inner_edge(z, centre) == 0.0        # the region spans z = 0
    shuffled = np.array([3, 0, 7, 1, 6, 2, 5, 4])
    assert sweeps._inner_edge(z[shuffled], outer[shuffled]) == 2.5


def test_time_labels_in_years():
    assert sweeps._yr_labels([0.0, 3.5, 17.2]) == ["t0yr", "t3500yr", "t17200yr"]
    assert sweeps._yr_labels([1.0, 1.0000000001]) == ["t1000.0yr", "t1000.0000001yr"]


@pytest.mark.parametrize("value", [0.1 + 0.2, 1e-300, 2.0**0.5 * 1e10, -0.0, math.inf, 7, True,
                                   "cullen_dehnen", [0.0, 1.75, 3.5]])
def test_csv_cells_read_back_exactly(value):
    back = sweeps._parse_cell(sweeps.format_cell(value))
    assert back == value and type(back) is type(value)
    assert math.isnan(sweeps._parse_cell(sweeps.format_cell(math.nan)))
    assert sweeps._parse_cell(sweeps.format_cell(None)) is None


def synthetic_summary(path):
    path.write_text(
        "member,slab.alpha0,slab.T0,status,wall_s,unstable_mass_fraction_t0yr,"
        "unstable_mass_fraction_t3500yr,unstable_inner_z_AU_t3500yr,T_center_final_K\n"
        "a,0.5,30.0,done,1.0,0.01,0.02,5000.0,29.5\n"
        "b,1.0,30.0,done,1.0,0.02,0.04,4000.0,29.0\n"
        "c,2.0,30.0,failed,0.1,,,,\n"
        "d,0.5,70.0,done,1.0,0.03,0.1,nan,60.0\n"
        "e,1.0,70.0,done,1.0,0.05,0.2,3000.0,58.0\n")
    return path


def test_read_summary(tmp_path):
    table = sweeps.read_summary(synthetic_summary(tmp_path / "summary.csv"))
    assert table["parameters"] == ["slab.alpha0", "slab.T0"]
    assert table["rows"][0]["slab.alpha0"] == 0.5 and table["rows"][2]["status"] == "failed"
    assert table["rows"][2]["T_center_final_K"] is None and math.isnan(table["rows"][3]["unstable_inner_z_AU_t3500yr"])


def test_plot_summary_through_the_cli(tmp_path):
    csv = synthetic_summary(tmp_path / "summary.csv")
    for args, name in ((["--x", "slab.alpha0"], "default_y.png"),
                       (["--x", "slab.T0", "--y", "T_center_final_K"], "temperature.png")):
        fig = tmp_path / name
        proc = run_cli("plot", csv, *args, "--out", fig, cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
        data = fig.read_bytes()
        assert data[:8] == PNG_SIGNATURE and len(data) > MIN_FIGURE_BYTES, (name, len(data))


def test_plot_summary_axis_labels_carry_physical_units():
    from slabsph.plot import _sweep_axis

    assert _sweep_axis("slab.T0") == (1.0, "slab.T0 [K]")
    factor, label = _sweep_axis("slab.rho0")
    assert label == r"slab.rho0 [g cm$^{-3}$]" and factor == pytest.approx(units.density_cgs(1.0))
    assert _sweep_axis("slab.alpha0") == (1.0, "slab.alpha0")
    assert _sweep_axis("unstable_inner_z_AU_t3500yr")[1] == \
        "inner edge |z| of the unstable region [AU] at t = 3500 yr"
    assert _sweep_axis("T_center_final_K")[1] == "final central temperature [K]"


def test_plot_summary_unknown_column_is_a_user_error(tmp_path):
    csv = synthetic_summary(tmp_path / "summary.csv")
    proc = run_cli("plot", csv, "--y", "T_centre_final_K", "--out", tmp_path / "f.png", cwd=tmp_path)
    assert proc.returncode == EXIT_USER_ERROR, proc.stderr
    line = proc.stderr.strip()
    assert "\n" not in line and line.startswith("slabsph: error: ") and "Traceback" not in line
    assert "--y T_centre_final_K" in line and "did you mean 'T_center_final_K'" in line
