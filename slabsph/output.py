"""All file I/O: HDF5 snapshots (SWIFT layout), the ``.ev`` time series (Phantom layout),
and the resolved run configuration (TOML).

Every snapshot dataset is declared once in :data:`NEUTRAL_OUTPUT` with its unit
exponents and a description; the writer refuses a field without them. Files are
written to a temporary name and renamed into place, so a reader never sees a
half-written snapshot; datasets carry Fletcher-32 checksums.
"""

from __future__ import annotations

import os
import subprocess
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from . import __version__, units
from .config import Config, load_config
from .thermal_map import DATASET_NAMES

# --------------------------------------------------------------------------------------
# the output field table
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class OutputField:
    """A snapshot dataset: HDF5 name, particle attribute, CGS unit exponents, meaning."""

    name: str
    attr: str
    exponents: tuple  # (U_M, U_L, U_t, U_I, U_T)
    description: str
    vector: bool = False

    def __post_init__(self):
        if not self.description or len(self.exponents) != 5:
            raise ValueError(f"output field {self.name} needs a description and unit exponents")

    @property
    def cgs_factor(self) -> float:
        m, l, t, i, T = self.exponents
        return (units.UNIT_MASS_CGS**m * units.UNIT_LENGTH_CGS**l * units.UNIT_TIME_CGS**t
                * units.UNIT_CURRENT_CGS**i * units.UNIT_TEMPERATURE_CGS**T)


_LEN = (0, 1, 0, 0, 0)
_VEL = (0, 1, -1, 0, 0)
_ACC = (0, 1, -2, 0, 0)
_NONE = (0, 0, 0, 0, 0)
_U = (0, 2, -2, 0, 0)
_RHO = (1, -3, 0, 0, 0)

#: Neutral (PartType0) datasets. Particle masses are column densities in a 1D slab.
NEUTRAL_OUTPUT = (
    OutputField("Coordinates", "z", _LEN, "Particle positions; z in column 0 (1D slab)", True),
    OutputField("Velocities", "v", _VEL, "Particle velocities along z in column 0", True),
    OutputField("Masses", "m", (1, -2, 0, 0, 0), "Particle masses (column densities of the slab)"),
    OutputField("Densities", "rho", (1, -3, 0, 0, 0), "SPH summation densities (eq. 3)"),
    OutputField("SmoothingLengths", "h", _LEN, "Smoothing lengths h = eta m / rho"),
    OutputField("InternalEnergies", "u", _U, "Internal energies per unit mass"),
    OutputField("Temperatures", "temperature", (0, 0, 0, 0, 1), "Gas temperatures (eq. 19)"),
    OutputField("ParticleIDs", "ids", _NONE, "Unique particle identifiers (>= 1)"),
    OutputField("Pressures", "p", (1, -1, -2, 0, 0), "Gas pressures (eq. 18)"),
    OutputField("SoundSpeeds", "c", _VEL, "Sound speeds"),
    OutputField("ViscosityParameters", "alpha", _NONE, "Artificial-viscosity alpha of the switch"),
    OutputField("VelocityDivergences", "divv", (0, 0, -1, 0, 0), "SPH velocity divergence dv/dz"),
    OutputField("VelocityDivergencesPrevious", "divv_old", (0, 0, -1, 0, 0),
                "Velocity divergence at the previous step (viscosity-switch history)"),
    OutputField("Accelerations", "acc", _ACC, "Total accelerations dv/dt"),
    OutputField("InternalEnergyRates", "dudt", (0, 2, -3, 0, 0), "Rates du/dt"),
    OutputField("GradHTerms", "omega", _NONE, "Grad-h correction factors Omega (Price 2012)"),
    OutputField("MagneticFluxDensities", "B", (1, 0, -2, -1, 0),
                "Magnetic flux density carried by the neutrals (ideal-MHD limit; 0 otherwise)"),
    OutputField("MagneticFluxPerMass", "b_per_rho", (0, 3, -2, -1, 0),
                "B / rho, frozen per particle in the ideal-MHD limit"),
    OutputField("GravitationalAccelerations", "grav", _ACC, "Slab self-gravity g (eq. 17)"),
    OutputField("SmoothingLengthsIon", "h_x", _LEN, "Smoothing lengths for ion neighbours"),
    OutputField("SmoothingLengthsIonRates", "h_x_rate", _VEL,
                "Rate of change of SmoothingLengthsIon over the last step (the next guess)"),
    OutputField("IonDensities", "rho_i", _RHO, "Ion density at the neutrals, ionisation law (eq. 4)"),
    OutputField("DriftVelocities", "v_d", _VEL, "Drift velocity v_i - v_n interpolated from the ions"),
    OutputField("DragAccelerations", "a_drag", _ACC, "Ion-neutral drag gamma_AD rho_i v_d (eq. 11)"),
    OutputField("AmbipolarHeatingRates", "heat_ad", (0, 2, -3, 0, 0),
                "Ambipolar drift heating gamma_AD rho_i v_d^2 per unit mass (eq. 28)"),
    OutputField("CoolingRates", "cool", (0, 2, -3, 0, 0),
                "Radiative cooling Lambda(rho) (T/10 K)^beta(rho) per unit mass (eqs. 21, 29-30)"),
    OutputField("CosmicRayHeatingRates", "heat_cr", (0, 2, -3, 0, 0),
                "Cosmic-ray heating Gamma_CR per unit mass"),
)

#: Thermal-instability flags, written when a cooling model is on (1 unstable, 0 stable,
#: -1 undefined); see :mod:`slabsph.thermal_map`.
TI_FLAG_DESCRIPTIONS = {
    "profile": "Unstable by the slopes along the slab, d(Lambda - Gamma)/dz / (drho/dz) > 0 (eq. 32)",
    "isothermal_local": "Unstable by dOmega/drho at fixed T > 0 (Gamma_AD at fixed field gradient)",
    "field_isobaric": "Unstable by Field's isobaric criterion (dOmega/drho)_p > 0",
    "isochoric": "Unstable by Field's isochoric criterion (dOmega/dT)_rho < 0",
}

#: Ion (PartType1) datasets.
ION_OUTPUT = (
    OutputField("Coordinates", "z", _LEN, "Ion positions; z in column 0 (1D slab)", True),
    OutputField("Velocities", "v", _VEL, "Ion velocities, eq. 13 (neutral velocity + drift)", True),
    OutputField("Masses", "m", (1, -2, 0, 0, 0), "Ion masses (column densities), updated by eq. 5"),
    OutputField("Densities", "rho_i", _RHO, "Ion densities from the ionisation law (eq. 4)"),
    OutputField("SummationDensities", "rho_sum", _RHO, "Ion summation densities (eq. 6)"),
    OutputField("NeutralDensities", "rho_n", _RHO, "Neutral density at the ions (SPH interpolation)"),
    OutputField("SmoothingLengths", "h", _LEN, "Smoothing lengths for ion neighbours"),
    OutputField("SmoothingLengthsNeutral", "h_x", _LEN, "Smoothing lengths for neutral neighbours"),
    OutputField("SmoothingLengthsNeutralRates", "h_x_rate", _VEL,
                "Rate of change of SmoothingLengthsNeutral over the last step (the next guess)"),
    OutputField("MagneticFluxDensities", "B", (1, 0, -2, -1, 0), "Magnetic flux density"),
    OutputField("MagneticFluxes", "phi", (1, 1, -2, -1, 0),
                "Magnetic flux carried per ion, m B / rho_i (per unit length along the field)"),
    OutputField("DriftVelocities", "v_d", _VEL, "Drift velocity v_i - v_n (eq. 10 or 7)"),
    OutputField("NeutralVelocities", "v_n", _VEL, "Neutral velocity at the ions (SPH interpolation)"),
    OutputField("SoundSpeeds", "c", _VEL, "Sound speed at the ions"),
    OutputField("InductionRates", "dBdt", (1, 0, -3, -1, 0), "dB/dt of eq. 14"),
    OutputField("ParticleIDs", "ids", _NONE, "Unique ion identifiers (>= 1)"),
    OutputField("BaredFlags", "bared", _NONE, "1 for ions with no neutral neighbour (boundary)"),
)

_PART_GROUPS = {"PartType0": "NeutralParticles", "PartType1": "IonParticles"}

#: The arrays a snapshot restores exactly (the rest is recomputed from them).
RESTART_ATTRS = tuple(f.attr for f in NEUTRAL_OUTPUT if f.attr != "temperature")


def git_revision() -> str:
    """Git revision of the source tree, or 'unknown' outside a checkout."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=5, check=True)
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


_GIT_REVISION = None


def _revision() -> str:
    global _GIT_REVISION
    if _GIT_REVISION is None:
        _GIT_REVISION = git_revision()
    return _GIT_REVISION


# --------------------------------------------------------------------------------------
# TOML of the resolved configuration
# --------------------------------------------------------------------------------------

def toml_value(v) -> str:
    """One value in TOML syntax (strings escaped, including control characters)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if v == float("inf"):
            return "inf"
        if v == float("-inf"):
            return "-inf"
        return repr(v)
    if isinstance(v, str):
        out = []
        for ch in v:
            if ch in '"\\':
                out.append("\\" + ch)
            elif ord(ch) < 0x20 or ord(ch) == 0x7F:
                out.append(f"\\u{ord(ch):04x}")
            else:
                out.append(ch)
        return '"' + "".join(out) + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def config_to_toml(cfg: Config) -> str:
    """The fully resolved configuration as TOML text (loads back to the same Config)."""
    lines = [f"# resolved configuration written by slabsph {__version__}"]
    for sec, body in cfg.to_dict().items():
        lines.append(f"\n[{sec}]")
        lines += [f"{key} = {toml_value(val)}" for key, val in body.items()]
    return "\n".join(lines) + "\n"


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def write_resolved_config(cfg: Config, outdir: Path) -> Path:
    path = Path(outdir) / "config_resolved.toml"
    _atomic_write_bytes(path, config_to_toml(cfg).encode())
    return path


# --------------------------------------------------------------------------------------
# snapshots
# --------------------------------------------------------------------------------------

def snapshot_path(outdir, prefix: str, index: int) -> Path:
    return Path(outdir) / f"{prefix}_{index:04d}.h5"


def _write_units(grp) -> None:
    grp.attrs["Unit mass in cgs (U_M)"] = np.array([units.UNIT_MASS_CGS])
    grp.attrs["Unit length in cgs (U_L)"] = np.array([units.UNIT_LENGTH_CGS])
    grp.attrs["Unit time in cgs (U_t)"] = np.array([units.UNIT_TIME_CGS])
    grp.attrs["Unit current in cgs (U_I)"] = np.array([units.UNIT_CURRENT_CGS])
    grp.attrs["Unit temperature in cgs (U_T)"] = np.array([units.UNIT_TEMPERATURE_CGS])


def _write_parameters(grp, cfg: Config) -> None:
    for sec, body in cfg.to_dict().items():
        for key, val in body.items():
            if isinstance(val, list) and val and isinstance(val[0], str):
                val = ", ".join(val)
            elif isinstance(val, list):
                val = np.array(val, dtype=float)
            grp.attrs[f"{sec}:{key}"] = val
    grp.attrs["ResolvedConfigTOML"] = config_to_toml(cfg)


def _write_field(grp, f: OutputField, values: np.ndarray) -> None:
    if f.vector:
        data = np.zeros((values.shape[0], 3))
        data[:, 0] = values
    else:
        data = values
    ds = grp.create_dataset(f.name, data=data, fletcher32=True, track_times=False,
                            chunks=True if data.size else None)
    m, l, t, i, T = f.exponents
    ds.attrs["Description"] = f.description
    ds.attrs["U_M exponent"] = np.array([float(m)])
    ds.attrs["U_L exponent"] = np.array([float(l)])
    ds.attrs["U_t exponent"] = np.array([float(t)])
    ds.attrs["U_I exponent"] = np.array([float(i)])
    ds.attrs["U_T exponent"] = np.array([float(T)])
    ds.attrs["a-scale exponent"] = np.array([0.0])
    ds.attrs["h-scale exponent"] = np.array([0.0])
    fac = np.array([f.cgs_factor])
    ds.attrs["Conversion factor to CGS (not including cosmological corrections)"] = fac
    ds.attrs["Conversion factor to physical CGS (including cosmological corrections)"] = fac


def write_snapshot(path, cfg: Config, t: float, step: int, dt: float, neutrals, eos,
                   ions=None, extra_header: dict | None = None, ti_flags: dict | None = None) -> Path:
    """Write one snapshot atomically (temporary name, then rename)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    arrays = {a: getattr(neutrals, a) for a in RESTART_ATTRS}
    arrays["temperature"] = eos.temperature(neutrals.u)
    n0 = neutrals.n
    n1 = ions.n if ions is not None else 0
    box = cfg.boundary.zmax - cfg.boundary.zmin
    with h5py.File(tmp, "w", track_order=True) as fh:
        hdr = fh.create_group("Header")
        hdr.attrs["Time"] = np.array([t])
        hdr.attrs["Step"] = np.array([step], dtype=np.int64)
        hdr.attrs["TimeStep"] = np.array([dt])
        hdr.attrs["Dimension"] = np.array([1], dtype=np.int32)
        hdr.attrs["BoxSize"] = np.array([box])
        hdr.attrs["BoxLower"] = np.array([cfg.boundary.zmin])
        hdr.attrs["NumPart_ThisFile"] = np.array([n0, n1, 0, 0, 0, 0, 0], dtype=np.int64)
        hdr.attrs["NumPart_Total"] = np.array([n0, n1, 0, 0, 0, 0, 0], dtype=np.int64)
        hdr.attrs["NumPart_Total_HighWord"] = np.zeros(7, dtype=np.int64)
        hdr.attrs["MassTable"] = np.zeros(7)
        hdr.attrs["NumFilesPerSnapshot"] = np.array([1], dtype=np.int32)
        hdr.attrs["Scale-factor"] = np.array([1.0])
        hdr.attrs["Redshift"] = np.array([0.0])
        hdr.attrs["Flag_Entropy_ICs"] = np.array([0], dtype=np.int32)
        hdr.attrs["RunName"] = cfg.source
        hdr.attrs["Problem"] = cfg.run.problem
        for key, val in (extra_header or {}).items():
            hdr.attrs[key] = val
        code = fh.create_group("Code")
        code.attrs["Code"] = "slabsph"
        code.attrs["Code Version"] = __version__
        code.attrs["Git Revision"] = _revision()
        _write_units(fh.create_group("Units"))
        _write_units(fh.create_group("InternalCodeUnits"))
        _write_parameters(fh.create_group("Parameters"), cfg)
        hydro = fh.create_group("HydroScheme")
        hydro.attrs["Scheme"] = "grad-h SPH, M4 kernel, Monaghan viscosity"
        hydro.attrs["Adiabatic index"] = np.array([eos.gamma])
        grp = fh.create_group("PartType0")
        for f in NEUTRAL_OUTPUT:
            _write_field(grp, f, np.asarray(arrays[f.attr]))
        for crit, flags in (ti_flags or {}).items():
            _write_field(grp, OutputField(DATASET_NAMES[crit], crit, _NONE, TI_FLAG_DESCRIPTIONS[crit]),
                         np.asarray(flags, dtype=np.int8))
        grp["InternalEnergy"] = h5py.SoftLink("/PartType0/InternalEnergies")
        grp["SmoothingLength"] = h5py.SoftLink("/PartType0/SmoothingLengths")
        if ions is not None:
            igrp = fh.create_group("PartType1")
            for f in ION_OUTPUT:
                _write_field(igrp, f, np.asarray(getattr(ions, f.attr)))
        for alias_of, alias in _PART_GROUPS.items():
            if alias_of in fh:
                fh[alias] = h5py.SoftLink("/" + alias_of)
    os.replace(tmp, path)
    return path


class SnapshotError(ValueError):
    """A file that is not a readable slabsph snapshot."""


@dataclass
class Snapshot:
    """A snapshot read back into arrays (code units)."""

    path: Path
    time: float
    step: int
    dt: float
    config: Config
    neutrals: dict
    header: dict
    ions: dict | None = None

    @property
    def z(self):
        return self.neutrals["z"]


def read_snapshot(path) -> Snapshot:
    """Read a snapshot written by :func:`write_snapshot`."""
    path = Path(path)
    try:
        fh = h5py.File(path, "r")
    except FileNotFoundError:
        raise SnapshotError(f"{path}: no such file") from None
    except OSError as exc:
        raise SnapshotError(f"{path}: not a readable HDF5 file ({exc})") from None
    from .config import tomllib  # noqa: PLC0415  (tomllib, or tomli before py 3.11)

    try:
        with fh:
            if "Header" not in fh or "PartType0" not in fh or "Parameters" not in fh:
                raise SnapshotError(f"{path}: not a slabsph snapshot (missing Header, Parameters or PartType0)")
            hdr = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in fh["Header"].attrs.items()}
            toml_text = fh["Parameters"].attrs["ResolvedConfigTOML"]
            neutrals = _read_group(fh["PartType0"], NEUTRAL_OUTPUT)
            ions = _read_group(fh["PartType1"], ION_OUTPUT) if "PartType1" in fh else None
        cfg = load_config(tomllib.loads(toml_text), name=str(path))
        time, step, dt = float(hdr["Time"][0]), int(hdr["Step"][0]), float(hdr["TimeStep"][0])
    except SnapshotError:
        raise
    except (KeyError, OSError, RuntimeError, ValueError, TypeError, IndexError) as exc:
        # h5py reports damaged metadata as KeyError/RuntimeError/OSError; a damaged embedded
        # config as TOMLDecodeError/ConfigError (ValueErrors); a missing header attribute as KeyError
        raise SnapshotError(f"{path}: damaged or incomplete snapshot ({type(exc).__name__}: {exc})") from None
    return Snapshot(path, time, step, dt, cfg, neutrals, hdr, ions)


def _read_group(grp, table) -> dict:
    out = {}
    for f in table:
        data = grp[f.name][...]
        out[f.attr] = data[:, 0].copy() if f.vector else data
    for crit, name in DATASET_NAMES.items():
        if name in grp:
            out["ti_" + crit] = grp[name][...]
    return out


def write_ti_map(path, tmap, t_unit_yr: float, l_unit_au: float) -> Path:
    """Write the space-time thermal-instability map atomically (SPEC section 6)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with h5py.File(tmp, "w") as fh:
        fh.attrs["Description"] = ("Space-time map of thermal instability: per z bin, the fraction "
                                   "of neutrals flagged unstable by each criterion (NaN: no data)")
        fh.attrs["Code"] = "slabsph"
        fh.attrs["Code Version"] = __version__
        ds = fh.create_dataset("Times", data=np.asarray(tmap.times, dtype=float))
        ds.attrs["Description"], ds.attrs["Unit"] = "Times of the rows", "[t]"
        ds.attrs["Conversion to yr"] = t_unit_yr
        ds = fh.create_dataset("ZEdges", data=tmap.z_edges)
        ds.attrs["Description"], ds.attrs["Unit"] = "Edges of the z bins", "[l]"
        ds.attrs["Conversion to AU"] = l_unit_au
        grp = fh.create_group("UnstableFraction")
        for crit, arr in tmap.arrays().items():
            d = grp.create_dataset(crit, data=arr.reshape(len(tmap.times), tmap.z_edges.size - 1))
            d.attrs["Description"] = TI_FLAG_DESCRIPTIONS[crit]
    os.replace(tmp, path)
    return path


def latest_restart_file(outdir) -> Path:
    """The newest complete snapshot or checkpoint in ``outdir`` (by step), for ``--resume``."""
    outdir = Path(outdir)
    best, best_step = None, -1
    for path in sorted(outdir.glob("*.h5")):
        if path.name == "ti_map.h5":
            continue
        try:
            with h5py.File(path, "r") as fh:
                step = int(fh["Header"].attrs["Step"][0])
                complete = "PartType0" in fh and "Parameters" in fh
        except (OSError, KeyError, IndexError):
            continue
        if complete and step > best_step:
            best, best_step = path, step
    if best is None:
        raise SnapshotError(f"{outdir}: no complete snapshot or checkpoint to resume from")
    return best


def is_ti_map(path) -> bool:
    try:
        with h5py.File(path, "r") as fh:
            return "UnstableFraction" in fh and "Times" in fh
    except OSError:
        return False


def read_ti_map(path) -> dict:
    """The arrays of a ``ti_map.h5`` file: times, z edges and unstable fractions."""
    try:
        with h5py.File(path, "r") as fh:
            return {"times": fh["Times"][...], "z_edges": fh["ZEdges"][...],
                    "fractions": {k: fh["UnstableFraction"][k][...] for k in fh["UnstableFraction"]}}
    except (OSError, KeyError) as exc:
        raise SnapshotError(f"{path}: not a readable ti_map file ({exc})") from None


# --------------------------------------------------------------------------------------
# the .ev time series
# --------------------------------------------------------------------------------------

class EvWriter:
    """Append-only time series in Phantom's ``.ev`` layout (one header line of labels)."""

    def __init__(self, path, columns, resume_step: int | None = None):
        """A new file, or with ``resume_step`` the existing one cut back to the rows of steps
        up to ``resume_step`` (a restart continues it without duplicated rows)."""
        self.path = Path(path)
        self.columns = tuple(columns)
        self._line = " ".join(["% .16e"] * len(self.columns)) + "\n"   # one row's format
        if len(self.columns) > 99:
            raise ValueError("the .ev layout numbers columns with two digits")
        labels = "]   [".join(f"{k + 1:02d}{name:>12}" for k, name in enumerate(self.columns))
        header = f"# [{labels}]\n"
        if resume_step is not None and self.path.exists():
            step_col = self.columns.index("step")
            kept = [header]
            with open(self.path) as fh:
                for line in fh:
                    if line.startswith("#"):
                        continue
                    parts = line.split()
                    if len(parts) == len(self.columns) and float(parts[step_col]) <= resume_step:
                        kept.append(line)
            _atomic_write_bytes(self.path, "".join(kept).encode())
            self._fh = open(self.path, "a")
        else:
            self._fh = open(self.path, "w")
            self._fh.write(header)
        self._fh.flush()

    def write(self, row: dict) -> None:
        self._fh.write(self._line % tuple([float(row[c]) for c in self.columns]))

    def flush(self) -> None:
        self._fh.flush()

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()


def read_ev(path) -> dict:
    """Read a ``.ev`` file into a dict of column arrays."""
    with open(path) as fh:
        header = fh.readline()
    labels = [x[2:].strip() for x in header.strip()[3:-1].split("]   [")]
    data = np.loadtxt(path, comments="#", ndmin=2)
    return {name: data[:, k] for k, name in enumerate(labels)}
