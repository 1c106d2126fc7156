"""Run configuration: TOML -> defaults merged -> validated -> frozen dataclasses.

Every key slabsph understands is declared once, in :data:`SCHEMA`, with its default,
type, allowed range, unit and meaning. :func:`load_config` parses a TOML file (or a
dict), applies ``--set`` overrides, rejects unknown keys (suggesting the closest
valid one), wrong types, out-of-range values and inconsistent combinations with a
:class:`ConfigError` that names the key and the file, and returns a :class:`Config`
of frozen per-section dataclasses. Physics code only ever sees the resolved values.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import sys
from dataclasses import dataclass, field
from typing import Any, Mapping

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


class ConfigError(ValueError):
    """A user error in a run configuration; the message names the key and the file."""


@dataclass(frozen=True)
class Param:
    """Declaration of one configuration key."""

    default: Any
    kind: str  # "float", "int", "str", "bool", "floats" (list of float), "float3", "strings"
    doc: str
    unit: str = ""
    choices: tuple = ()
    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False
    required: bool = False


def _p(default, kind, doc, unit="", **kw):
    return Param(default, kind, doc, unit, **kw)


#: The problems slabsph can set up; each has a section of its own below.
PROBLEMS = ("sod", "soundwave", "slab", "jeans", "ad_diffusion", "ad_wave", "cshock",
            "cooling_box", "thermal_instability")

#: The one documented place for every key, its default, meaning and unit.
SCHEMA: dict[str, dict[str, Param]] = {
    "run": {
        "problem": _p("sod", "str", "initial-condition problem to set up", choices=PROBLEMS),
        "t_end": _p(None, "float", "end time of the run", "[t]", min=0.0, required=True),
        "integrator": _p("leapfrog", "str",
                         "time integrator: kick-drift-kick 'leapfrog' (2nd order) or the paper's 'euler'",
                         choices=("leapfrog", "euler")),
        "threads": _p(0, "int", "Numba threads; 0 = automatic: one thread below 20000 particles "
                      "(where a parallel region costs more than it saves), else all cores", min=0),
        "max_steps": _p(10_000_000, "int", "stop with an error after this many steps", min=1),
        "seed": _p(12345, "int", "random seed for any random initial perturbation", min=0),
    },
    "output": {
        "dir": _p(None, "str", "output directory (snapshots, time series, resolved config)",
                  required=True),
        "times": _p(None, "floats", "output times, strictly increasing, within [0, t_end]", "[t]",
                    required=True),
        "ev_every": _p(1, "int", "write a line of the .ev time series every this many steps", min=1),
        "prefix": _p("snapshot", "str", "snapshot file name prefix (prefix_NNNN.h5)"),
        "checkpoint_minutes": _p(0.0, "float", "write checkpoint.h5 every this many minutes of wall "
                                 "time (0: only on a stop request)", "min", min=0.0),
        "energy_drift_warn": _p(1e-2, "float", "warn once when the energy budget drifts by more than "
                                "this fraction of its initial value (0: never)", min=0.0),
        "energy_drift_stop": _p(0.0, "float", "stop the run when the energy budget drifts by more "
                                "than this fraction (0: never)", min=0.0),
    },
    "particles": {
        "n_neutral": _p(None, "int", "number of neutral particles", min=2, required=True),
        "n_ion": _p(0, "int", "number of ion particles (0: single-fluid run)", min=0),
        "eta": _p(1.2, "float", "smoothing length factor, h = eta m / rho", min=0.8, max=3.0),
        "h_tolerance": _p(1.0e-8, "float",
                          "relative tolerance of the h-rho Newton iteration", min=1e-14, max=1e-2),
        "h_max_iterations": _p(50, "int", "iteration cap of the h-rho solve", min=1),
        "freeze_neutrals": _p(False, "bool", "hold the neutrals fixed (the ad_diffusion test)"),
    },
    "eos": {
        "model": _p("gamma", "str",
                    "equation of state: 'seed' (paper eqs. 18-19), 'gamma' (ideal gas), 'isothermal'",
                    choices=("seed", "gamma", "isothermal")),
        "gamma": _p(1.4, "float", "adiabatic index of the 'gamma' model", min=1.0, min_exclusive=True),
        "sound_speed": _p(1.0, "float", "sound speed of the 'isothermal' model", "[v]",
                          min=0.0, min_exclusive=True),
        "X": _p(0.75, "float", "hydrogen mass fraction of the 'seed' gas", min=0.0, max=1.0),
        "Y": _p(0.25, "float", "helium mass fraction of the 'seed' gas", min=0.0, max=1.0),
    },
    "viscosity": {
        "switch": _p("cullen_dehnen", "str",
                     "artificial-viscosity switch: 'cullen_dehnen' (2010), 'morris_monaghan' (1997), "
                     "or 'constant' (the paper's alpha, beta)",
                     choices=("cullen_dehnen", "morris_monaghan", "constant")),
        "alpha": _p(1.0, "float", "linear coefficient (the maximum when a switch is used)", min=0.0),
        "beta": _p(2.0, "float", "quadratic coefficient at alpha (scaled by alpha_i/alpha with a switch)",
                   min=0.0),
        "alpha_min": _p(0.0, "float", "floor of alpha with a switch", min=0.0, max=0.05),
        "decay": _p(0.1, "float", "decay constant of the switch, tau = h / (decay c_s)",
                    min=0.0, min_exclusive=True),
        "softening": _p(0.01, "float", "epsilon of eq. 9 (mu_ab denominator r^2/h^2 + epsilon)",
                        min=0.0, min_exclusive=True),
    },
    "timestep": {
        "criteria": _p("physical", "str",
                       "'physical' (signal speed, acceleration) or 'paper' (eq. 33)",
                       choices=("physical", "paper")),
        "courant": _p(0.3, "float", "Courant number C_cour of eq. 33 (above 1 the schemes are "
                      "unstable; allowed up to 100 to exercise the numerical guards)", min=0.0,
                      max=100.0, min_exclusive=True),
        "dt_max": _p(math.inf, "float", "upper bound of the time step", "[t]", min=0.0,
                     min_exclusive=True),
        "ad_integrator": _p("explicit", "str",
                            "ambipolar drift of the ions (two_fluid): 'explicit' (in the step, "
                            "which the diffusion limit h^2/eta_AD then bounds) or 'sts' (RKL2 "
                            "super-time-stepping, Meyer et al. 2014: the step keeps its other "
                            "limits, and the drift through the frozen neutrals is integrated by "
                            "super steps over each half of it, Strang split; needs [magnetic] "
                            "model = 'two_fluid')", choices=("explicit", "sts")),
        "sts_max_stages": _p(64, "int", "most RKL2 stages of one super step ('sts'); a half step "
                             "longer than (s^2 + s - 2)/4 explicit diffusion limits is covered by "
                             "several super steps", min=2),
    },
    "boundary": {
        "kind": _p("periodic", "str",
                   "'periodic' or 'reflect' (ghost particles) at zmin and zmax; for the free slab "
                   "'extrapolate' (the paper's boundary particles) or 'pressure' (constant P_ext)",
                   choices=("periodic", "reflect", "extrapolate", "pressure")),
        "zmin": _p(-0.5, "float", "lower edge of the domain (periodic, reflect)", "[l]"),
        "zmax": _p(0.5, "float", "upper edge of the domain (periodic, reflect)", "[l]"),
        "p_ext": _p("auto", "float_auto",
                    "external total pressure of the 'pressure' boundary; 'auto' = the initial "
                    "surface value of p + B^2/(2 mu0)", "code units", min=0.0),
        "band": _p(4.0, "float", "width of the 'extrapolate' boundary band, in smoothing lengths",
                   min=0.0, min_exclusive=True),
        "fit_particles": _p(8, "int", "inner particles of the linear extrapolation fit", min=2),
    },
    "gravity": {
        "enabled": _p(False, "bool", "self-gravity of the slab (eq. 17); periodic boxes subtract "
                      "the mean density (Jeans swindle)"),
        "G": _p(1.0, "float", "Newton's constant (1 in the paper's code units)",
                "[l]^3 [m]^-1 [t]^-2", min=0.0, min_exclusive=True),
    },
    "magnetic": {
        "model": _p("none", "str", "'none'; 'ideal': flux frozen into the neutrals (B/rho "
                    "constant per particle), acting through the magnetic pressure; 'two_fluid': "
                    "the field is carried by ion particles that drift through the neutrals",
                    choices=("none", "ideal", "two_fluid")),
    },
    "ambipolar": {
        "gamma_ad": _p(1.8e10, "float", "ion-neutral drag coefficient gamma_AD",
                       "[l]^3 [m]^-1 [t]^-1", min=0.0, min_exclusive=True),
        "drift_form": _p("eq10", "str", "SPH drift velocity: 'eq10' (density inside the operator) "
                         "or 'eq7' (Hosking & Whitworth 2004)", choices=("eq10", "eq7")),
        "neutral_drift": _p("neville", "str", "drift at the neutrals: 'neville' polynomial through "
                            "the nearest ions (the paper's) or 'sph' interpolation",
                            choices=("neville", "sph")),
        "neville_points": _p(4, "int", "ions in the Neville interpolation (polynomial degree + 1)",
                             min=2, max=8),
        "alpha_star": _p(1.0, "float", "linear coefficient of the ion viscosity (eq. 8)", min=0.0),
        "beta_star": _p(2.0, "float", "quadratic coefficient of the ion viscosity (eq. 8)", min=0.0),
        "softening": _p(0.01, "float", "epsilon in eq. 9 for the ions (the paper prints 0.001)",
                        min=0.0, min_exclusive=True),
        "viscosity_velocity": _p("drift", "str", "velocity differences the ion viscosity (eq. 8) acts "
                                 "on: 'drift' (ion velocity relative to the neutral flow, so it "
                                 "vanishes where ions move with the neutrals) or 'ion' (the full "
                                 "ion velocity of eq. 13, which damps waves of the coupled fluid)",
                                 choices=("drift", "ion")),
        "induction": _p("flux", "str", "'flux': each ion carries a constant magnetic flux "
                        "(conservative form of eq. 24 following the ions); 'eq14': integrate "
                        "dB/dt of eq. 14", choices=("flux", "eq14")),
        "gradient_correction": _p(True, "bool", "normalise the magnetic-pressure gradient of the "
                                  "drift (eqs. 7/10) and eq. 14 by their discrete first moment, "
                                  "exact for linear fields (the plain M4 sum is 2.2% steep at eta = 1.2)"),
    },
    "cooling": {
        "model": _p("none", "str", "net cooling of the energy equation (eq. 20): 'none', or 'seed' = "
                    "Lambda(rho) (T/10 K)^beta(rho) - Gamma_CR - Gamma_AD (eqs. 21, 28-30)",
                    choices=("none", "seed")),
        "log_lambda": _p([-4.48, -0.87, -0.14], "floats", "coefficients of log10 Lambda in powers of "
                         "x = log10(rho / rho_ref) (eq. 29)", "log10([u]/[t])"),
        "beta": _p([3.07, -0.11, -0.13], "floats", "coefficients of beta in powers of x (eq. 30)"),
        "rho_ref": _p(2.24e-4, "float", "reference density of eqs. 29-30", "[rho]", min=0.0,
                      min_exclusive=True),
        "T_ref": _p(10.0, "float", "reference temperature of eq. 21", "K", min=0.0, min_exclusive=True),
        "gamma_cr": _p(1.1e-3, "float", "cosmic-ray heating per unit mass Gamma_CR", "[u]/[t]", min=0.0),
        "ad_heating": _p(True, "bool", "include the ambipolar drift heating Gamma_AD (eq. 28)"),
        "courant": _p(0.3, "float", "cooling time-step factor, dt <= courant u / |du/dt|",
                      min=0.0, min_exclusive=True, max=1.0),
    },
    "thermal_map": {
        "criteria": _p(["profile", "isothermal_local", "field_isobaric", "isochoric"], "strings",
                       "instability criteria flagged in every snapshot and ti_map.h5 (SPEC 6)",
                       choices=("profile", "isothermal_local", "field_isobaric", "isochoric")),
        "undefined_slope": _p(1e-3, "float", "'profile' is undefined where |drho/dz| is below this "
                              "fraction of its maximum", min=0.0, max=1.0),
        "map_every": _p(10, "int", "steps between rows of the space-time map ti_map.h5", min=1),
        "map_bins": _p(200, "int", "z bins of the space-time map", min=4),
    },
    "ionisation": {
        "law": _p("seed", "str", "'seed' (eq. 4), 'constant' (rho_i = C) or 'power' (C rho^nu)",
                  choices=("seed", "constant", "power")),
        "epsilon": _p(1.8e-9, "float", "epsilon of eq. 4", "[l]^-3/2 [m]^1/2", min=0.0),
        "epsilon_prime": _p(3.5e-17, "float", "epsilon' of eq. 4", "[l]^-15/2 [m]^5/2", min=0.0),
        "C": _p(1.0, "float", "coefficient of the 'constant' and 'power' laws", "code units",
                min=0.0, min_exclusive=True),
        "nu": _p(0.5, "float", "exponent of the 'power' law", min=0.0),
    },
    "sod": {
        "left": _p([1.0, 0.0, 1.0], "float3", "left state (rho, v, p)", "code units"),
        "right": _p([0.125, 0.0, 0.1], "float3", "right state (rho, v, p)", "code units"),
        "z_interface": _p(0.0, "float", "initial position of the discontinuity", "[l]"),
    },
    "soundwave": {
        "rho0": _p(1.0, "float", "background density", "[rho]", min=0.0, min_exclusive=True),
        "p0": _p(0.6, "float", "background pressure", "code units", min=0.0, min_exclusive=True),
        "amplitude": _p(1.0e-5, "float", "relative density amplitude of the wave", min=0.0, max=0.1),
        "wavelengths": _p(1, "int", "number of wavelengths in the periodic box", min=1),
    },
    "slab": {
        "rho0": _p(2.24e-4, "float", "central density of the sech^2 layer", "[rho]",
                   min=0.0, min_exclusive=True),
        "T0": _p(50.0, "float", "initial uniform temperature", "K", min=0.0, min_exclusive=True),
        "alpha0": _p(1.0, "float", "ratio of magnetic to gas pressure, B^2/(2 mu0) = alpha0 p",
                     min=0.0),
        "z_edge": _p(93.2, "float", "half thickness of the slab", "[l]", min=0.0, min_exclusive=True),
        "spacing_exponent": _p(1.0, "float",
                               "particles spaced uniformly in int rho^q dz: q = 1 equal masses, "
                               "q < 1 graded masses resolving the outer layers", min=0.0, max=1.0),
    },
    "ad_diffusion": {
        "rho0": _p(1.0, "float", "uniform neutral density (held fixed)", "[rho]", min=0.0,
                   min_exclusive=True),
        "B0": _p(1.0, "float", "mean field", "[B]", min=0.0, min_exclusive=True),
        "amplitude": _p(0.01, "float", "field perturbation d / B0", min=0.0, max=0.2),
        "wavelengths": _p(1, "int", "number of wavelengths in the box", min=1),
    },
    "ad_wave": {
        "rho0": _p(1.0, "float", "mean neutral density", "[rho]", min=0.0, min_exclusive=True),
        "B0": _p(1.0, "float", "mean field (v_A = B0 / sqrt(rho0))", "[B]", min=0.0,
                 min_exclusive=True),
        "amplitude": _p(1.0e-4, "float", "relative amplitude of the eigenmode", min=0.0, max=0.1),
        "wavelengths": _p(1, "int", "number of wavelengths in the box", min=1),
    },
    "cshock": {
        "rho0": _p(1.0, "float", "upstream neutral density", "[rho]", min=0.0, min_exclusive=True),
        "alfven_mach": _p(5.0, "float", "A = v_s / v_A in the shock frame", min=1.0,
                          min_exclusive=True),
        "sonic_mach": _p(50.0, "float", "M = v_s / c_s in the shock frame (c_s from [eos] sound_speed)",
                         min=1.0, min_exclusive=True),
    },
    "cooling_box": {
        "rho0": _p(2.24e-4, "float", "uniform density", "[rho]", min=0.0, min_exclusive=True),
        "T0": _p(50.0, "float", "initial temperature", "K", min=0.0, min_exclusive=True),
    },
    "thermal_instability": {
        "rho0": _p(2.24e-4, "float", "uniform density", "[rho]", min=0.0, min_exclusive=True),
        "T0": _p(50.0, "float", "equilibrium temperature; Gamma_CR is set so Omega(rho0, T0) = 0", "K",
                 min=0.0, min_exclusive=True),
        "amplitude": _p(1.0e-3, "float", "relative isobaric density perturbation", min=0.0, max=0.1),
        "wavelengths": _p(1, "int", "number of wavelengths in the box", min=1),
    },
    "jeans": {
        "rho0": _p(1.0, "float", "mean density", "[rho]", min=0.0, min_exclusive=True),
        "p0": _p(1.0, "float", "mean pressure (adiabatic gas; isothermal uses [eos] sound_speed)",
                 "code units", min=0.0, min_exclusive=True),
        "B0": _p(0.0, "float", "uniform magnetic field (needs [magnetic] model = 'ideal')", "[B]",
                 min=0.0),
        "amplitude": _p(1.0e-4, "float", "relative density amplitude", min=0.0, max=0.1),
        "wavelengths": _p(1, "int", "number of wavelengths in the box", min=1),
    },
}

#: Sections that only apply when their problem is the active one.
PROBLEM_SECTIONS = frozenset(PROBLEMS)


def _section_class(name: str, params: Mapping[str, Param]):
    fields = [(key, Any, field(default=None)) for key in params]
    return dataclasses.make_dataclass(name.capitalize() + "Config", fields, frozen=True)


_SECTION_CLASSES = {name: _section_class(name, params) for name, params in SCHEMA.items()}


@dataclass(frozen=True)
class Config:
    """A validated run configuration. Section attributes are frozen dataclasses."""

    run: Any
    output: Any
    particles: Any
    eos: Any
    viscosity: Any
    timestep: Any
    boundary: Any
    gravity: Any
    magnetic: Any
    ambipolar: Any
    ionisation: Any
    cooling: Any
    thermal_map: Any
    problem: Any  # the active problem's section
    source: str = "<dict>"

    def to_dict(self) -> dict:
        """The full resolved configuration as nested plain Python values."""
        out = {}
        for sec in SCHEMA:
            if sec in PROBLEM_SECTIONS:
                continue
            out[sec] = _plain(dataclasses.asdict(getattr(self, sec)))
        out[self.run.problem] = _plain(dataclasses.asdict(self.problem))
        return out

    def replace(self, **sections_and_keys) -> "Config":
        """Return a copy with ``section={key: value}`` overrides applied and re-validated."""
        data = self.to_dict()
        for sec, values in sections_and_keys.items():
            data.setdefault(sec, {}).update(values)
        return load_config(data, name=self.source)


def _plain(section: dict) -> dict:
    """Section values as TOML-ready plain values (tuples become lists)."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in section.items()}


# --------------------------------------------------------------------------------------
# parsing and validation
# --------------------------------------------------------------------------------------

def _suggest(word: str, options) -> str:
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _fail(source: str, where: str, msg: str):
    raise ConfigError(f"{source}: {where}: {msg}")


def _coerce(value, p: Param, source: str, where: str):
    kind = p.kind
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            _fail(source, where, f"expected a number, got {type(value).__name__} {value!r}")
        value = float(value)
        if math.isnan(value):
            _fail(source, where, "NaN is not allowed")
        return value
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            _fail(source, where, f"expected an integer, got {type(value).__name__} {value!r}")
        return value
    if kind == "str":
        if not isinstance(value, str):
            _fail(source, where, f"expected a string, got {type(value).__name__} {value!r}")
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            _fail(source, where, f"expected true or false, got {value!r}")
        return value
    if kind == "float_auto":
        if value == "auto":
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(float(value)):
            _fail(source, where, f"expected a number or \"auto\", got {value!r}")
        return float(value)
    if kind == "strings":
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, (list, tuple)) or not all(isinstance(x, str) for x in value):
            _fail(source, where, f"expected a list of strings, got {value!r}")
        return tuple(value)
    if kind in ("floats", "float3"):
        if isinstance(value, (int, float)) and not isinstance(value, bool) and kind == "floats":
            value = [value]
        if not isinstance(value, (list, tuple)):
            _fail(source, where, f"expected a list of numbers, got {type(value).__name__} {value!r}")
        out = []
        for k, x in enumerate(value):
            if isinstance(x, bool) or not isinstance(x, (int, float)) or math.isnan(float(x)):
                _fail(source, where, f"element {k} is not a number: {x!r}")
            out.append(float(x))
        if kind == "float3" and len(out) != 3:
            _fail(source, where, f"expected 3 numbers, got {len(out)}")
        return tuple(out)
    raise AssertionError(kind)  # pragma: no cover


def _check_range(value, p: Param, source: str, where: str):
    if value == "auto" and p.kind == "float_auto":
        return
    values = list(value) if isinstance(value, tuple) else [value]
    if p.kind == "strings":
        for v in values:
            if v not in p.choices:
                _fail(source, where, f"{v!r} is not one of {', '.join(map(repr, p.choices))}"
                      + _suggest(v, p.choices))
        return
    if p.choices and value not in p.choices:
        _fail(source, where, f"{value!r} is not one of {', '.join(map(repr, p.choices))}"
              + (_suggest(value, p.choices) if isinstance(value, str) else ""))
    for v in values:
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            continue
        if p.min is not None and (v < p.min or (p.min_exclusive and v == p.min)):
            rel = ">" if p.min_exclusive else ">="
            _fail(source, where, f"{v!r} is out of range (must be {rel} {p.min})")
        if p.max is not None and v > p.max:
            _fail(source, where, f"{v!r} is out of range (must be <= {p.max})")


def _cross_check(cfg: Config, source: str):
    """Consistency between keys of different sections."""
    two_fluid = cfg.magnetic.model == "two_fluid"
    if math.isinf(cfg.run.t_end):
        _fail(source, "[run] t_end", "must be finite")
    times = cfg.output.times
    if not times:
        _fail(source, "[output] times", "needs at least one output time")
    if any(b <= a for a, b in zip(times, times[1:])):
        _fail(source, "[output] times", f"must be strictly increasing, got {times}")
    if times[0] < 0.0 or times[-1] > cfg.run.t_end * (1 + 1e-12):
        _fail(source, "[output] times",
              f"must lie within [0, t_end = {cfg.run.t_end}], got {times[0]} .. {times[-1]}")
    if cfg.boundary.zmax <= cfg.boundary.zmin:
        _fail(source, "[boundary] zmax", f"must exceed zmin ({cfg.boundary.zmin}), got {cfg.boundary.zmax}")
    if cfg.eos.model == "seed" and abs(cfg.eos.X + cfg.eos.Y - 1.0) > 1e-6:
        _fail(source, "[eos] Y", f"X + Y must be 1, got X = {cfg.eos.X}, Y = {cfg.eos.Y}")
    if cfg.run.problem == "sod":
        zi = cfg.problem.z_interface
        if not cfg.boundary.zmin < zi < cfg.boundary.zmax:
            _fail(source, "[sod] z_interface", f"{zi} is outside the domain")
        for side in ("left", "right"):
            rho, _, p = getattr(cfg.problem, side)
            if rho <= 0 or p <= 0:
                _fail(source, f"[sod] {side}", "density and pressure must be positive")
        if cfg.eos.model != "gamma":
            _fail(source, "[eos] model", "the sod problem needs the 'gamma' equation of state")
    if cfg.run.problem == "soundwave" and cfg.boundary.kind != "periodic":
        _fail(source, "[boundary] kind", "the soundwave problem needs 'periodic' boundaries")
    free = cfg.boundary.kind in ("extrapolate", "pressure")
    if cfg.run.problem == "slab":
        if not free:
            _fail(source, "[boundary] kind", "the slab problem needs 'extrapolate' or 'pressure'")
        if not cfg.gravity.enabled:
            _fail(source, "[gravity] enabled", "the slab problem is self-gravitating: set it true")
        if cfg.problem.alpha0 > 0 and cfg.magnetic.model == "none":
            _fail(source, "[magnetic] model", "alpha0 > 0 needs a magnetic model ('ideal')")
        if cfg.eos.model == "isothermal":
            _fail(source, "[eos] model", "the slab problem sets a temperature: use 'seed' or 'gamma'")
    elif free:
        _fail(source, "[boundary] kind", f"'{cfg.boundary.kind}' is a slab boundary; "
              f"problem '{cfg.run.problem}' needs 'periodic' or 'reflect'")
    if cfg.cooling.model != "none" and cfg.eos.model == "isothermal":
        _fail(source, "[cooling] model", "cooling needs an adiabatic equation of state ('seed' or 'gamma')")
    if cfg.cooling.model != "none" and (len(cfg.cooling.log_lambda) != 3 or len(cfg.cooling.beta) != 3):
        _fail(source, "[cooling] log_lambda", "log_lambda and beta take 3 coefficients each")
    if cfg.run.problem in ("cooling_box", "thermal_instability"):
        if cfg.cooling.model == "none":
            _fail(source, "[cooling] model", f"the {cfg.run.problem} problem needs a cooling model")
        if cfg.boundary.kind != "periodic":
            _fail(source, "[boundary] kind", f"the {cfg.run.problem} problem needs 'periodic'")
    if cfg.run.problem == "cshock":
        if not two_fluid:
            _fail(source, "[magnetic] model", "the cshock problem needs 'two_fluid'")
        if cfg.eos.model != "isothermal":
            _fail(source, "[eos] model", "the cshock problem is isothermal")
    if cfg.run.problem == "jeans":
        if cfg.boundary.kind != "periodic":
            _fail(source, "[boundary] kind", "the jeans problem needs 'periodic' boundaries")
        if cfg.problem.B0 > 0 and cfg.magnetic.model == "none":
            _fail(source, "[magnetic] model", "B0 > 0 needs a magnetic model ('ideal')")
    if cfg.timestep.ad_integrator == "sts" and not two_fluid:
        _fail(source, "[timestep] ad_integrator", "'sts' super-time-steps the ambipolar drift of "
              "the ions: it needs [magnetic] model = 'two_fluid'")
    if two_fluid and cfg.particles.n_ion < 2:
        _fail(source, "[particles] n_ion", "the 'two_fluid' model needs at least 2 ion particles")
    if not two_fluid and cfg.particles.n_ion != 0:
        _fail(source, "[particles] n_ion", "ion particles need [magnetic] model = 'two_fluid'")
    if cfg.run.problem in ("ad_diffusion", "ad_wave", "cshock") and cfg.gravity.enabled:
        _fail(source, "[gravity] enabled", f"the {cfg.run.problem} problem has no self-gravity")
    if cfg.run.problem in ("ad_diffusion", "ad_wave"):
        if not two_fluid:
            _fail(source, "[magnetic] model", f"the {cfg.run.problem} problem needs 'two_fluid'")
        if cfg.boundary.kind != "periodic":
            _fail(source, "[boundary] kind", f"the {cfg.run.problem} problem needs 'periodic'")


def parse_override(text: str) -> tuple[str, str, Any]:
    """Parse ``section.key=value`` (value in TOML syntax; bare words are strings)."""
    if "=" not in text:
        raise ConfigError(f"--set {text!r}: expected section.key=value")
    lhs, rhs = text.split("=", 1)
    lhs = lhs.strip()
    if lhs.count(".") != 1:
        raise ConfigError(f"--set {text!r}: the key must be written section.key")
    sec, key = (s.strip() for s in lhs.split("."))
    try:
        value = tomllib.loads(f"v = {rhs.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = rhs.strip()
    return sec, key, value


def read_toml(path: str | os.PathLike, kind: str = "config", error=None) -> dict:
    """Read a TOML file; a missing, unreadable or malformed file is a ConfigError (or the
    given subclass ``error``), worded for a ``kind`` file ("config", "sweep")."""
    path = os.fspath(path)
    error = ConfigError if error is None else error
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise error(f"{path}: no such {kind} file") from None
    except IsADirectoryError:
        raise error(f"{path}: is a directory, not a {kind} file") from None
    except PermissionError:
        raise error(f"{path}: cannot read the {kind} file (permission denied)") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: malformed TOML: {exc}") from None
    except UnicodeDecodeError:
        raise error(f"{path}: not a text file") from None


def load_config(source: str | os.PathLike | Mapping, overrides: list[str] | tuple = (),
                *, name: str | None = None) -> Config:
    """Load, merge with defaults, validate and freeze a run configuration.

    ``source`` is a TOML path or a dict of sections. ``overrides`` are ``section.key=value``
    strings (the CLI's ``--set``). ``name`` labels the source in error messages.
    Raises :class:`ConfigError` on any user error.
    """
    if isinstance(source, Mapping):
        data = {k: dict(v) if isinstance(v, Mapping) else v for k, v in source.items()}
        name = name or "<dict>"
    else:
        name = name or os.fspath(source)
        data = read_toml(source)
    for text in overrides:
        sec, key, value = parse_override(text)
        if sec in data and not isinstance(data[sec], dict):
            raise ConfigError(f"{name}: --set {text}: '{sec}' is not a section")
        data.setdefault(sec, {})[key] = value
    return _validate(data, name)


def _validate(data: dict, source: str) -> Config:
    for sec, body in data.items():
        if sec not in SCHEMA:
            _fail(source, f"[{sec}]", "unknown section" + _suggest(sec, SCHEMA))
        if not isinstance(body, dict):
            _fail(source, f"{sec}", "expected a [section] table, got a value")
    problem = data.get("run", {}).get("problem", SCHEMA["run"]["problem"].default)
    resolved: dict[str, dict] = {}
    for sec, params in SCHEMA.items():
        body = data.get(sec, {})
        if sec in PROBLEM_SECTIONS and sec != problem:
            if body:
                _fail(source, f"[{sec}]", f"this section belongs to problem '{sec}', "
                      f"but [run] problem = '{problem}'")
            continue
        values = {}
        for key, value in body.items():
            if key not in params:
                _fail(source, f"[{sec}] {key}", "unknown key" + _suggest(key, params))
        for key, p in params.items():
            where = f"[{sec}] {key}"
            if key in body:
                value = _coerce(body[key], p, source, where)
                _check_range(value, p, source, where)
            elif p.required:
                _fail(source, where, "is required but missing")
            else:
                value = p.default
            values[key] = value
        resolved[sec] = values
    sections = {sec: _SECTION_CLASSES[sec](**vals) for sec, vals in resolved.items()
                if sec not in PROBLEM_SECTIONS}
    cfg = Config(problem=_SECTION_CLASSES[problem](**resolved[problem]), source=source, **sections)
    _cross_check(cfg, source)
    return cfg


def schema_markdown() -> str:
    """The parameter reference (docs/parameters.md) generated from :data:`SCHEMA`."""
    lines = ["# Run-configuration parameters", "",
             "Generated from `slabsph.config.SCHEMA` (`python -m slabsph.config`).", ""]
    for sec, params in SCHEMA.items():
        title = f"[{sec}]" + ("  (only with `[run] problem = \"%s\"`)" % sec
                              if sec in PROBLEM_SECTIONS else "")
        lines += [f"## {title}", "", "| key | default | unit | meaning |", "|---|---|---|---|"]
        for key, p in params.items():
            default = "**required**" if p.required else f"`{p.default!r}`"
            extra = f" One of {', '.join(p.choices)}." if p.choices else ""
            lines.append(f"| `{key}` | {default} | {p.unit} | {p.doc}.{extra} |")
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    print(schema_markdown())
