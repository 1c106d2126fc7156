"""Third-party readers on slabsph output (SPEC section 8): swiftsimio for snapshots,
sarracen for the Phantom-layout ``.ev`` time series."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import h5py
import numpy as np
import pytest

import slabsph
from slabsph.diagnostics import EV_COLUMNS
from slabsph.simulation import Simulation

swiftsimio = pytest.importorskip("swiftsimio")
sarracen = pytest.importorskip("sarracen")
unyt = pytest.importorskip("unyt")

REPO = Path(__file__).parents[2]
SOD = REPO / "configs" / "sod.toml"

# --- the code units from first principles (SPEC section 1), CGS -------------------------
AU_CM = 1.495978707e13
YEAR_S = 3.0e7
G_CGS = 6.674e-8
L_CGS = 200.0 * AU_CM                    #: [l] = 200 AU
T_CGS = 1.0e3 * YEAR_S                   #: [t] = 1e3 yr
M_CGS = L_CGS**3 / (G_CGS * T_CGS**2)    #: [m] so that G = 1
RHO_CGS = M_CGS / L_CGS**3               #: [rho]

#: Exact conversions: only the rounding of a few double products separates them.
EXACT_REL_TOL = 1e-10
#: swiftsimio rounds every base unit to 5 significant figures of the nearest unyt unit
#: (swiftsimio.metadata.unit.unit_types.find_nearest_base_unit), so each base unit is off
#: by up to 5e-5 relative: length and time by one such rounding, density by four ([m] / [l]^3).
SWIFTSIMIO_ROUNDING = 5e-5
SWIFTSIMIO_LENGTH_TOL = SWIFTSIMIO_ROUNDING
SWIFTSIMIO_TIME_TOL = SWIFTSIMIO_ROUNDING
SWIFTSIMIO_DENSITY_TOL = 4 * SWIFTSIMIO_ROUNDING
#: The .ev file is written with 17 significant digits: both readers parse the same text.
EV_REL_TOL = 1e-12


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    outdir = tmp_path_factory.mktemp("sod_interop")
    cfg = slabsph.load_config(SOD, ["particles.n_neutral=90", "run.t_end=0.02",
                                    "output.times=[0.0,0.01,0.02]", f"output.dir={outdir}"])
    summary = Simulation(cfg).run()
    snap_path = Path(summary["snapshots"][1])
    return SimpleNamespace(cfg=cfg, outdir=outdir, snap_path=snap_path,
                           snap=slabsph.read_snapshot(snap_path), ev=outdir / "timeseries.ev")


@pytest.fixture(scope="module")
def swift(run):
    return swiftsimio.load(str(run.snap_path))


def _rel_err(got, want):
    """Largest relative error; where ``want`` is 0, ``got`` must be 0 too."""
    got, want = np.broadcast_arrays(np.asarray(got, dtype=float), np.asarray(want, dtype=float))
    zero = want == 0.0
    if np.any(got[zero] != 0.0):
        return math.inf
    return float(np.max(np.abs(got[~zero] - want[~zero]) / np.abs(want[~zero]), initial=0.0))


def test_swiftsimio_reads_the_code_values_and_dimensions(run, swift):
    """What swiftsimio reads is slabsph's arrays exactly, tagged with the right dimensions."""
    coords, rho = swift.gas.coordinates, swift.gas.densities
    assert coords.shape == (run.snap.z.size, 3)
    assert np.array_equal(np.asarray(coords.value)[:, 0], run.snap.z)
    assert np.array_equal(np.asarray(rho.value), run.snap.neutrals["rho"])
    assert coords.units.dimensions == unyt.dimensions.length
    assert rho.units.dimensions == unyt.dimensions.mass / unyt.dimensions.length**3
    assert swift.metadata.time.units.dimensions == unyt.dimensions.time
    assert float(swift.metadata.time.value) == run.snap.time


def test_swiftsimio_physical_units_within_its_unit_rounding(run, swift):
    z_cm = swift.gas.coordinates.to("cm").value[:, 0]
    rho_cgs = swift.gas.densities.to("g/cm**3").value
    t_s = float(swift.metadata.time.to("s").value)
    assert _rel_err(z_cm, run.snap.z * L_CGS) < SWIFTSIMIO_LENGTH_TOL
    assert _rel_err(rho_cgs, run.snap.neutrals["rho"] * RHO_CGS) < SWIFTSIMIO_DENSITY_TOL
    assert _rel_err(t_s, run.snap.time * T_CGS) < SWIFTSIMIO_TIME_TOL


def test_snapshot_unit_metadata_is_exact(run):
    """The SWIFT unit metadata a reader can use exactly: /Units and each dataset's
    'Conversion factor to CGS', checked against the units from first principles."""
    key = "Conversion factor to CGS (not including cosmological corrections)"
    with h5py.File(run.snap_path, "r") as fh:
        units = fh["Units"].attrs
        assert _rel_err(units["Unit length in cgs (U_L)"], L_CGS) < EXACT_REL_TOL
        assert _rel_err(units["Unit time in cgs (U_t)"], T_CGS) < EXACT_REL_TOL
        assert _rel_err(units["Unit mass in cgs (U_M)"], M_CGS) < EXACT_REL_TOL
        z_cm = fh["PartType0/Coordinates"][:, 0] * fh["PartType0/Coordinates"].attrs[key][0]
        rho_cgs = fh["PartType0/Densities"][()] * fh["PartType0/Densities"].attrs[key][0]
        t_s = fh["Header"].attrs["Time"][0] * units["Unit time in cgs (U_t)"][0]
    assert _rel_err(z_cm, run.snap.z * L_CGS) < EXACT_REL_TOL
    assert _rel_err(rho_cgs, run.snap.neutrals["rho"] * RHO_CGS) < EXACT_REL_TOL
    assert _rel_err(t_s, run.snap.time * 3.0e10) < EXACT_REL_TOL


def test_sarracen_reads_the_ev_file(run):
    df = sarracen.read_phantom_ev(str(run.ev))
    assert list(df.columns) == list(EV_COLUMNS)
    ours = slabsph.read_ev(run.ev)
    assert len(df) == len(ours["time"]) > 1
    for name in EV_COLUMNS:
        np.testing.assert_allclose(df[name].to_numpy(dtype=float), ours[name],
                                   rtol=EV_REL_TOL, atol=0.0, err_msg=name)
    assert math.isclose(df["time"].iloc[-1], run.cfg.run.t_end, rel_tol=EV_REL_TOL)
