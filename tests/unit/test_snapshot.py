"""Snapshot and .ev I/O (SPEC section 8): layout, metadata, round trips, damaged files.

One short Sod run (90 particles to t = 0.02, snapshots at 0, 0.01, 0.02) is shared by
the module; every test that alters a file works on a copy.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import sys
from pathlib import Path
from types import SimpleNamespace

import h5py
import numpy as np
import pytest

import slabsph
from slabsph import output
from slabsph.diagnostics import EV_COLUMNS
from slabsph.output import NEUTRAL_OUTPUT, OutputField, SnapshotError
from slabsph.simulation import Simulation
from slabsph.state import ParticleSet

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

REPO = Path(__file__).parents[2]
SOD = REPO / "configs" / "sod.toml"
N_NEUTRAL = 90
T_END = 0.02
OUTPUT_TIMES = (0.0, 0.01, 0.02)

#: Unit attributes every particle dataset must carry (SWIFT convention).
UNIT_ATTRS = ("U_M exponent", "U_L exponent", "U_t exponent", "U_I exponent", "U_T exponent",
              "Conversion factor to CGS (not including cosmological corrections)")

# --- the code units from first principles (SPEC section 1), CGS -------------------------
AU_CM = 1.495978707e13
YEAR_S = 3.0e7
G_CGS = 6.674e-8
MU0_SI = 4.0e-7 * math.pi
L_CGS = 200.0 * AU_CM
T_CGS = 1.0e3 * YEAR_S
M_CGS = L_CGS**3 / (G_CGS * T_CGS**2)
#: [I] so that mu0 = 1: charge sqrt([m][l]/mu0) in SI (kg, m), per [t]; in amperes.
I_A = math.sqrt((M_CGS * 1e-3) * (L_CGS * 1e-2) / MU0_SI) / T_CGS
#: Products of a few doubles computed in a different order than the package does.
UNIT_REL_TOL = 1e-12


def sod_config(outdir, *extra):
    return slabsph.load_config(SOD, [f"particles.n_neutral={N_NEUTRAL}", f"run.t_end={T_END}",
                                     "output.times=[" + ",".join(map(repr, OUTPUT_TIMES)) + "]",
                                     f"output.dir={outdir}", *extra])


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    outdir = tmp_path_factory.mktemp("sod_run")
    cfg = sod_config(outdir)
    sim = Simulation(cfg)
    summary = sim.run()
    return SimpleNamespace(cfg=cfg, sim=sim, summary=summary, outdir=outdir,
                           snapshots=[Path(p) for p in summary["snapshots"]])


# --------------------------------------------------------------------------------------
# a recursive, bitwise HDF5 comparer
# --------------------------------------------------------------------------------------

def _attr_value_diff(va, vb) -> bool:
    if type(va) is not type(vb):
        return True
    if isinstance(va, (np.ndarray, np.generic)):
        va, vb = np.asarray(va), np.asarray(vb)
        return va.dtype != vb.dtype or va.shape != vb.shape or va.tobytes() != vb.tobytes()
    return va != vb


def _compare_attrs(a, b, where, diffs):
    ka, kb = list(a.attrs.keys()), list(b.attrs.keys())
    if ka != kb:
        diffs.append(f"{where}: attribute names/order differ: {ka} vs {kb}")
    for k in (x for x in ka if x in kb):
        ia, ib = a.attrs.get_id(k), b.attrs.get_id(k)
        if ia.dtype != ib.dtype or ia.shape != ib.shape:
            diffs.append(f"{where} @{k}: HDF5 type/shape {ia.dtype}{ia.shape} vs {ib.dtype}{ib.shape}")
        va, vb = a.attrs[k], b.attrs[k]
        if _attr_value_diff(va, vb):
            diffs.append(f"{where} @{k}: {va!r} vs {vb!r}")


_DATASET_PROPS = ("dtype", "shape", "maxshape", "chunks", "compression", "compression_opts",
                  "shuffle", "fletcher32", "scaleoffset")


def h5_differences(path_a, path_b) -> list[str]:
    """Every difference between two HDF5 files: groups, links, datasets (values, dtype,
    shape, storage filters) and attributes (names, order, HDF5 types, values), bitwise."""
    diffs: list[str] = []

    def walk(a, b, where):
        _compare_attrs(a, b, where, diffs)
        if isinstance(a, h5py.Dataset) != isinstance(b, h5py.Dataset):
            diffs.append(f"{where}: dataset vs group")
            return
        if isinstance(a, h5py.Dataset):
            for prop in _DATASET_PROPS:
                pa, pb = getattr(a, prop), getattr(b, prop)
                if pa != pb:
                    diffs.append(f"{where}: {prop} {pa!r} vs {pb!r}")
            if a.dtype == b.dtype and a.shape == b.shape:
                da, db = a[()], b[()]
                if np.asarray(da).tobytes() != np.asarray(db).tobytes():
                    diffs.append(f"{where}: values differ")
            return
        na, nb = list(a.keys()), list(b.keys())
        if na != nb:
            diffs.append(f"{where}: members/order differ: {na} vs {nb}")
        for name in (x for x in na if x in nb):
            la, lb = a.get(name, getlink=True), b.get(name, getlink=True)
            child = f"{where.rstrip('/')}/{name}"
            if type(la) is not type(lb):
                diffs.append(f"{child}: link kinds {type(la).__name__} vs {type(lb).__name__}")
            elif isinstance(la, h5py.SoftLink):
                if la.path != lb.path:
                    diffs.append(f"{child}: soft link to {la.path} vs {lb.path}")
            elif isinstance(la, h5py.ExternalLink):
                if (la.filename, la.path) != (lb.filename, lb.path):
                    diffs.append(f"{child}: external link differs")
            else:
                walk(a[name], b[name], child)

    with h5py.File(path_a, "r") as fa, h5py.File(path_b, "r") as fb:
        walk(fa, fb, "/")
    return diffs


def test_comparer_sees_differences(run, tmp_path):
    """The comparer itself: identical copy -> no differences; each kind of change -> found."""
    src = run.snapshots[1]
    assert h5_differences(src, src) == []
    edits = {
        "value": lambda f: f["PartType0/Densities"].__setitem__(0, np.nextafter(f["PartType0/Densities"][0], 9.0)),
        "attr": lambda f: f["Header"].attrs.__setitem__("Time", np.array([0.010000000000000002])),
        "attr_dtype": lambda f: f["Header"].attrs.__setitem__("Step", np.array([f["Header"].attrs["Step"][0]], dtype=np.int32)),
        "new_attr": lambda f: f["Code"].attrs.__setitem__("Extra", 1),
        "link": lambda f: (f.__delitem__("NeutralParticles"),
                           f.__setitem__("NeutralParticles", h5py.SoftLink("/Header"))),
        "new_group": lambda f: f.create_group("Extra"),
    }
    for name, edit in edits.items():
        dst = tmp_path / f"{name}.h5"
        shutil.copyfile(src, dst)
        with h5py.File(dst, "r+") as fh:
            edit(fh)
        assert h5_differences(src, dst), f"comparer missed a change of kind {name!r}"


# --------------------------------------------------------------------------------------
# round trips
# --------------------------------------------------------------------------------------

def _particles_from_snapshot(snap) -> ParticleSet:
    return ParticleSet.from_arrays(**{k: v for k, v in snap.neutrals.items() if k in ParticleSet.fields})


@pytest.mark.parametrize("index", range(len(OUTPUT_TIMES)))
def test_write_read_write_identical(run, tmp_path, index):
    """read_snapshot -> ParticleSet.from_arrays -> write_snapshot reproduces the file bit for bit.

    The second file is written from the arrays read, without any derivative evaluation,
    so that it is the I/O round trip that is tested (see the from_snapshot tests below).
    """
    original = run.snapshots[index]
    snap = slabsph.read_snapshot(original)
    assert snap.time == OUTPUT_TIMES[index]
    assert snap.config.to_dict() == run.cfg.to_dict()
    assert int(snap.header["OutputIndex"]) == index
    ps = _particles_from_snapshot(snap)
    # the extra header entries Simulation._write_snapshot adds, as read back by read_snapshot
    extra = {k: v for k, v in snap.header.items() if k not in _baseline_header_keys(run, tmp_path)}
    assert "OutputIndex" in extra
    again = tmp_path / original.name
    output.write_snapshot(again, run.cfg, snap.time, snap.step, snap.dt, ps, run.sim.eos,
                          extra_header=extra)
    assert h5_differences(original, again) == []


def _baseline_header_keys(run, tmp_path) -> set:
    """The /Header attributes write_snapshot writes by itself (no extra_header)."""
    probe = tmp_path / "probe.h5"
    output.write_snapshot(probe, run.cfg, 0.0, 0, 1.0, run.sim.neutrals, run.sim.eos)
    with h5py.File(probe, "r") as fh:
        keys = set(fh["Header"].attrs)
    probe.unlink()
    return keys


def test_last_snapshot_holds_the_final_state(run):
    """The snapshot at t_end is the simulation's state at the end of the run, exactly."""
    snap = slabsph.read_snapshot(run.snapshots[-1])
    sim = run.sim
    assert (snap.time, snap.step, snap.dt) == (sim.clock.t, sim.clock.step, sim.clock.dt)
    for attr in output.RESTART_ATTRS:
        ref = getattr(sim.neutrals, attr)
        assert snap.neutrals[attr].dtype == ref.dtype, attr
        assert np.array_equal(snap.neutrals[attr], ref), attr
    assert np.array_equal(snap.neutrals["temperature"], sim.eos.temperature(sim.neutrals.u))


def test_config_round_trips_through_snapshot(run):
    snap = slabsph.read_snapshot(run.snapshots[0])
    assert snap.config.to_dict() == run.cfg.to_dict()
    assert snap.config.run.t_end == T_END
    assert list(snap.config.output.times) == list(OUTPUT_TIMES)


def test_from_snapshot_restores_the_snapshot_state_bitwise(run):
    path = run.snapshots[1]
    snap = slabsph.read_snapshot(path)
    sim = Simulation.from_snapshot(path)
    changed = [a for a in output.RESTART_ATTRS
               if not np.array_equal(getattr(sim.neutrals, a), snap.neutrals[a])]
    changed += [name for name, got, want in (("t", sim.clock.t, snap.time), ("step", sim.clock.step, snap.step),
                                             ("dt", sim.clock.dt, snap.dt)) if got != want]
    assert changed == []


def test_restart_from_snapshot_reproduces_the_uninterrupted_run(run, tmp_path):
    sim = Simulation.from_snapshot(run.snapshots[1])
    summary = sim.run(outdir=tmp_path)
    assert Path(summary["snapshots"][-1]).name == run.snapshots[-1].name
    a = slabsph.read_snapshot(run.snapshots[-1])
    b = slabsph.read_snapshot(summary["snapshots"][-1])
    assert (a.step, a.dt) == (b.step, b.dt)
    assert [k for k in a.neutrals if not np.array_equal(a.neutrals[k], b.neutrals[k])] == []


# --------------------------------------------------------------------------------------
# layout and metadata (SPEC section 8)
# --------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def snapfile(run):
    with h5py.File(run.snapshots[1], "r") as fh:
        yield fh


def _datasets(group):
    """(name, dataset) of the hard-linked datasets of a group (soft-link aliases skipped)."""
    return [(name, group[name]) for name in group
            if not isinstance(group.get(name, getlink=True), h5py.SoftLink)
            and isinstance(group[name], h5py.Dataset)]


def test_every_declared_field_is_written(snapfile):
    grp = snapfile["PartType0"]
    names = [name for name, _ in _datasets(grp)]
    assert sorted(names) == sorted(f.name for f in NEUTRAL_OUTPUT)
    for required in ("Coordinates", "Velocities", "Masses", "Densities", "SmoothingLengths",
                     "InternalEnergies", "Temperatures", "ParticleIDs"):
        assert required in grp
    for f in NEUTRAL_OUTPUT:
        ds = grp[f.name]
        assert ds.shape == ((N_NEUTRAL, 3) if f.vector else (N_NEUTRAL,)), f.name
        if f.vector:  # 1D slab: z in column 0, the rest zero
            assert np.all(ds[:, 1:] == 0.0), f.name
    assert grp["ParticleIDs"].dtype.kind == "i"
    assert sorted(grp["ParticleIDs"][()]) == list(range(1, N_NEUTRAL + 1))


def test_particle_datasets_have_description_and_units(snapfile):
    units = snapfile["Units"].attrs
    base = [units[k][0] for k in ("Unit mass in cgs (U_M)", "Unit length in cgs (U_L)",
                                  "Unit time in cgs (U_t)", "Unit current in cgs (U_I)",
                                  "Unit temperature in cgs (U_T)")]
    declared = {f.name: f for f in NEUTRAL_OUTPUT}
    datasets = _datasets(snapfile["PartType0"])
    assert datasets
    for name, ds in datasets:
        desc = ds.attrs.get("Description")
        assert isinstance(desc, str) and desc.strip(), f"{name}: no Description"
        for attr in UNIT_ATTRS:
            assert attr in ds.attrs, f"{name}: no {attr!r}"
            assert np.shape(ds.attrs[attr]) == (1,), f"{name}: {attr!r} is not a length-1 array"
        exps = [float(ds.attrs[a][0]) for a in UNIT_ATTRS[:5]]
        assert tuple(exps) == tuple(float(e) for e in declared[name].exponents), name
        factor = math.prod(u**e for u, e in zip(base, exps))
        got = ds.attrs[UNIT_ATTRS[5]][0]
        assert got == pytest.approx(factor, rel=UNIT_REL_TOL), name


def test_aliases_resolve_to_the_same_datasets(snapfile):
    link = snapfile.get("NeutralParticles", getlink=True)
    assert isinstance(link, h5py.SoftLink) and link.path == "/PartType0"
    assert snapfile["NeutralParticles"] == snapfile["PartType0"]
    assert list(snapfile["NeutralParticles"].keys()) == list(snapfile["PartType0"].keys())
    assert np.array_equal(snapfile["NeutralParticles/Densities"][()], snapfile["PartType0/Densities"][()])


def test_datasets_have_fletcher32(snapfile):
    seen = []

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            seen.append(name)
            assert obj.fletcher32, f"{name}: no Fletcher-32 checksum"

    snapfile.visititems(visit)
    assert len(seen) >= len(NEUTRAL_OUTPUT)


def test_header(run, snapfile):
    hdr = snapfile["Header"].attrs
    assert hdr["Time"].tolist() == [OUTPUT_TIMES[1]]
    snap = slabsph.read_snapshot(run.snapshots[1])
    assert hdr["Step"].tolist() == [snap.step] and snap.step > 0
    assert hdr["Dimension"].tolist() == [1]
    numpart = hdr["NumPart_ThisFile"].tolist()
    assert numpart[0] == N_NEUTRAL and all(n == 0 for n in numpart[1:])


def test_code_group(snapfile):
    code = snapfile["Code"].attrs
    assert code["Code Version"] == slabsph.__version__
    rev = code["Git Revision"]
    assert isinstance(rev, str) and rev
    assert rev == "unknown" or re.fullmatch(r"[0-9a-f]{40}", rev), rev


def test_parameters_hold_the_full_resolved_config(run, snapfile):
    par = snapfile["Parameters"].attrs
    expected = run.cfg.to_dict()
    keys = {f"{sec}:{key}" for sec, body in expected.items() for key in body}
    assert set(par.keys()) == keys | {"ResolvedConfigTOML"}
    for sec, body in expected.items():
        for key, val in body.items():
            got = par[f"{sec}:{key}"]
            got = got.tolist() if isinstance(got, np.ndarray) else got
            got = got.item() if isinstance(got, np.generic) else got
            if isinstance(val, list) and val and isinstance(val[0], str):
                val = ", ".join(val)   # lists of names are written as one string
            assert got == val and type(got) is type(val), f"{sec}:{key}: {got!r} != {val!r}"
    reloaded = slabsph.load_config(tomllib.loads(par["ResolvedConfigTOML"]))
    assert reloaded.to_dict() == expected


def test_units_group_is_cgs(snapfile):
    units = snapfile["Units"].attrs
    expected = {
        "Unit mass in cgs (U_M)": M_CGS,
        "Unit length in cgs (U_L)": L_CGS,
        "Unit time in cgs (U_t)": T_CGS,
        "Unit current in cgs (U_I)": I_A,
        "Unit temperature in cgs (U_T)": 1.0,
    }
    assert set(units.keys()) == set(expected)
    for key, val in expected.items():
        assert np.shape(units[key]) == (1,)
        assert units[key][0] == pytest.approx(val, rel=UNIT_REL_TOL), key


def test_output_field_without_description_is_refused():
    for bad in ("", None):
        with pytest.raises(ValueError, match="description"):
            OutputField("Foo", "rho", (1, -3, 0, 0, 0), bad)
    with pytest.raises(ValueError):
        OutputField("Foo", "rho", (1, -3, 0, 0), "four exponents only")
    OutputField("Foo", "rho", (1, -3, 0, 0, 0), "fine")  # the control


# --------------------------------------------------------------------------------------
# atomic writes
# --------------------------------------------------------------------------------------

def test_no_temporary_files_after_a_run(run):
    names = sorted(os.listdir(run.outdir))
    assert not [n for n in names if n.endswith(".tmp")], names
    expected = [f"snapshot_{k:04d}.h5" for k in range(len(OUTPUT_TIMES))]
    assert [p.name for p in run.snapshots] == expected
    assert set(expected) | {"timeseries.ev", "config_resolved.toml"} == set(names)


def test_failed_write_never_touches_the_final_name(run, tmp_path, monkeypatch):
    """A write that dies half-way leaves any existing file at the final name untouched."""
    target = tmp_path / "snapshot_0001.h5"
    shutil.copyfile(run.snapshots[1], target)
    before = target.read_bytes()
    snap = slabsph.read_snapshot(target)

    def boom(*args, **kw):
        raise RuntimeError("disk full")

    monkeypatch.setattr(output, "_write_field", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        output.write_snapshot(target, run.cfg, snap.time, snap.step, snap.dt,
                              _particles_from_snapshot(snap), run.sim.eos)
    assert target.read_bytes() == before


# --------------------------------------------------------------------------------------
# files that are not snapshots
# --------------------------------------------------------------------------------------

def _text_file(run, p):
    p.write_text("this is not an HDF5 file\n" * 20)


def _missing(run, p):
    pass


def _foreign_hdf5(run, p):
    with h5py.File(p, "w") as fh:
        fh.create_dataset("data", data=np.arange(10.0))
        fh.create_group("Other").attrs["x"] = 1


def _truncated(run, p):
    data = run.snapshots[1].read_bytes()
    p.write_bytes(data[: len(data) // 2])


def _empty_groups(run, p):
    with h5py.File(p, "w") as fh:
        for g in ("Header", "Parameters", "PartType0"):
            fh.create_group(g)


def _copy_and(edit):
    def make(run, p):
        shutil.copyfile(run.snapshots[1], p)
        with h5py.File(p, "r+") as fh:
            edit(fh)
    return make


BAD_FILES = {
    "not_hdf5": _text_file,
    "missing": _missing,
    "hdf5_without_slabsph_groups": _foreign_hdf5,
    "truncated_half": _truncated,
    "empty": lambda run, p: p.write_bytes(b""),
    "directory": lambda run, p: p.mkdir(),
    "slabsph_groups_but_empty": _empty_groups,
    "no_resolved_config": _copy_and(lambda fh: fh["Parameters"].attrs.__delitem__("ResolvedConfigTOML")),
    "garbled_config": _copy_and(lambda fh: fh["Parameters"].attrs.__setitem__("ResolvedConfigTOML", "[run\nt_end = ")),
    "invalid_config": _copy_and(lambda fh: fh["Parameters"].attrs.__setitem__("ResolvedConfigTOML", "[nosuch]\nx = 1\n")),
    "no_time": _copy_and(lambda fh: fh["Header"].attrs.__delitem__("Time")),
    "missing_dataset": _copy_and(lambda fh: fh["PartType0"].__delitem__("Densities")),
}


@pytest.mark.parametrize("kind", list(BAD_FILES))
def test_read_snapshot_refuses_non_snapshots(run, tmp_path, kind):
    path = tmp_path / f"{kind}.h5"
    BAD_FILES[kind](run, path)
    with pytest.raises(SnapshotError) as info:
        slabsph.read_snapshot(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize("fraction", [0.05, 0.25, 0.5, 0.75, 0.9, 0.99])
def test_read_snapshot_refuses_truncated_copies(run, tmp_path, fraction):
    data = run.snapshots[1].read_bytes()
    path = tmp_path / "cut.h5"
    path.write_bytes(data[: int(len(data) * fraction)])
    with pytest.raises(SnapshotError):
        slabsph.read_snapshot(path)


def _flip(data: bytes, offset: int, count: int) -> bytes:
    damaged = bytearray(data)
    for k in range(offset, min(offset + count, len(data))):
        damaged[k] ^= 0xFF
    return bytes(damaged)


def test_damaged_particle_data_is_detected(run, tmp_path):
    """One flipped byte in the middle of any particle dataset's stored chunk: the
    Fletcher-32 checksum turns it into a SnapshotError, never silently wrong data."""
    src = run.snapshots[1]
    data = src.read_bytes()
    with h5py.File(src, "r") as fh:
        chunks = {name: [ds.id.get_chunk_info(k) for k in range(ds.id.get_num_chunks())]
                  for name, ds in _datasets(fh["PartType0"])}
    path = tmp_path / "damaged.h5"
    for name, infos in chunks.items():
        assert infos, name
        for info in infos:
            path.write_bytes(_flip(data, info.byte_offset + info.size // 2, 1))
            with pytest.raises(SnapshotError):
                slabsph.read_snapshot(path)


def test_damaged_bytes_anywhere_raise_only_snapshot_error(run, tmp_path):
    """Flip 16 bytes at every 256th offset (metadata included): whatever the damage,
    read_snapshot either returns or raises SnapshotError -- no other exception escapes."""
    data = run.snapshots[1].read_bytes()
    path = tmp_path / "damaged.h5"
    errors = 0
    for offset in range(0, len(data), 256):
        path.write_bytes(_flip(data, offset, 16))
        try:
            slabsph.read_snapshot(path)
        except SnapshotError:
            errors += 1
    assert errors > 0


@pytest.mark.xfail(strict=True, reason=(
    "the /Header attributes (Time, Step, TimeStep) are not checksummed: the file is written "
    "with libver 'earliest' (v1 object headers without checksums; Fletcher-32 covers datasets "
    "only), so a damaged TimeStep is read back silently"))
def test_damaged_header_value_is_detected(run, tmp_path):
    src = run.snapshots[1]
    data = src.read_bytes()
    snap = slabsph.read_snapshot(src)
    needle = np.float64(snap.dt).tobytes()
    assert data.count(needle) == 1  # the header's TimeStep, stored nowhere else
    path = tmp_path / "damaged.h5"
    path.write_bytes(_flip(data, data.index(needle), 1))
    try:
        got = slabsph.read_snapshot(path)
    except SnapshotError:
        return
    assert got.dt == snap.dt, f"TimeStep silently read as {got.dt!r} instead of {snap.dt!r}"


# --------------------------------------------------------------------------------------
# the .ev time series
# --------------------------------------------------------------------------------------

def test_ev_time_series(run):
    ev = slabsph.read_ev(run.outdir / "timeseries.ev")
    assert list(ev) == list(EV_COLUMNS)
    steps = run.summary["steps"]
    assert steps > 0
    for name, col in ev.items():
        assert col.shape == (steps + 1,), name
    assert np.all(np.diff(ev["time"]) > 0)
    assert ev["time"][0] == 0.0
    assert ev["time"][-1] == run.cfg.run.t_end
    assert ev["step"].tolist() == list(range(steps + 1))
    last = run.sim.diagnostics()
    for name in EV_COLUMNS:
        assert ev[name][-1] == float(last[name]), name
    assert np.all(ev["mass"] == ev["mass"][0])  # particle masses never change


def test_ev_header_is_phantom_style(run):
    header = (run.outdir / "timeseries.ev").read_text().splitlines()[0]
    labels = re.findall(r"\[(\d\d)\s*([^\]]+?)\]", header)
    assert [(int(k), name) for k, name in labels] == [(k + 1, c) for k, c in enumerate(EV_COLUMNS)]
    assert header.startswith("# [01")
