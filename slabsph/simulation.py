"""The simulation driver: set-up, the step loop, output scheduling.

This is the path both the CLI and the Python API take::

    cfg = slabsph.load_config("configs/sod.toml")
    sim = slabsph.Simulation(cfg)
    sim.step()            # one step
    sim.run()             # to t_end, writing snapshots and the .ev series
"""

from __future__ import annotations

import math
import os
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numba
import numpy as np

from . import arrays, output, sts, units
from .boundary import Boundary
from .config import Config, load_config
from .errors import SimulationError
from .diagnostics import EV_COLUMNS, global_quantities, mass_weighted_sums
from .integrate import (INTEGRATORS, close_step, drift_state_rate, ion_corrector, ion_predictor,
                        ions_from_drift_state)
from .kernels import SUPPORT
from .physics.eos import EquationOfState
from .physics.cooling import CoolingModel
from .physics.ionisation import IonisationLaw
from .physics.neutral import HydroParams, NeutralHydro
from .physics.twofluid import TwoFluid, TwoFluidParams
from .problems import heating_override, initial_conditions
from .state import Clock, IonSet, ParticleSet
from .thermal_map import SpaceTimeMap, criterion_flags
from .timestep import (ad_diffusion_timestep, cooling_timestep, ion_timestep, neutral_step_size,
                       neutral_timestep)

#: Relative tolerance for "the clock has reached an output time".
_TIME_EPS = 1e-12


class OutputDirectoryError(OSError):
    """The output directory cannot be created or written."""


@dataclass
class Progress:
    """What a progress callback is told."""

    t: float
    t_end: float
    step: int
    dt: float
    wall_s: float
    #: RKL2 stages of the super-time-stepped ambipolar drift so far in this run (0: explicit)
    ad_stages: int = 0


class Simulation:
    """One run of a configuration: particles, physics modules, clock and outputs."""

    def __init__(self, cfg: Config, neutrals: ParticleSet | None = None, clock: Clock | None = None,
                 surface_pressure: float = 0.0, ions: IonSet | None = None):
        self.cfg = cfg
        numba.set_num_threads(_thread_count(cfg))
        self.eos = EquationOfState.from_config(cfg.eos)
        self.boundary = Boundary.from_config(cfg.boundary)
        self.hydro_params = HydroParams.from_config(cfg)
        self.p_ext = 0.0
        self.cooling = None
        if cfg.cooling.model == "seed":
            self.cooling = CoolingModel.from_config(cfg.cooling, heating_override(cfg, self.eos))
        self.hydro = NeutralHydro(self.hydro_params, self.boundary, self.eos,
                                  ideal_mhd=cfg.magnetic.model == "ideal",
                                  G=cfg.gravity.G if cfg.gravity.enabled else 0.0,
                                  cooling=self.cooling)
        self.twofluid = None
        if cfg.magnetic.model == "two_fluid":
            self.twofluid = TwoFluid(TwoFluidParams.from_config(cfg),
                                     IonisationLaw.from_config(cfg.ionisation), self.boundary)
        self._integrator = INTEGRATORS[cfg.run.integrator]
        prm = self.hydro_params
        self._switch = (prm.switch, prm.alpha, prm.alpha_min, prm.decay)
        self._limits = (cfg.timestep.criteria == "paper", prm.beta_over_alpha, self.hydro.ideal_mhd)
        # super-time-stepped ambipolar drift (RKL2): the super steps of the coming step, run
        # inside its evaluation once the neutrals have moved (see step()), and their count
        self._sts = self.twofluid is not None and cfg.timestep.ad_integrator == "sts"
        self._sts_pending = None
        #: the step the evaluation in progress ends (0 outside a step): the cross-species
        #: smoothing lengths extrapolate their guesses over it
        self._step_dt = 0.0
        self.ad_stages_last = 0
        self.ad_stages_total = 0
        self.clock = clock or Clock()
        self.ions = ions
        self._initial_evaluation = neutrals is None
        if neutrals is None:
            ic = initial_conditions(cfg, self.eos)
            surface_pressure = ic.pop("surface_pressure", 0.0)
            ion_ic = ic.pop("ions", None)
            self._set_external_pressure(surface_pressure)
            self.neutrals = ParticleSet.from_arrays(**ic, ids=np.arange(1, len(ic["z"]) + 1),
                                                    alpha=self.hydro_params.initial_alpha())
            self.neutrals.h_x[:] = self.neutrals.h
            if self.twofluid is not None:
                self.ions = IonSet.from_arrays(**ion_ic, ids=np.arange(1, len(ion_ic["z"]) + 1))
                self.ions.h_x[:] = np.interp(self.ions.z, self.neutrals.z, self.neutrals.h)
            self.evaluate(self.neutrals)
            limits = self._close_step(0.0, kick=False, have_history=False)
            self.clock.dt = self.timestep(limits)
        else:
            # a restored state carries its rates and time step: nothing is recomputed, so a
            # restarted run continues bitwise like an uninterrupted one
            self._set_external_pressure(surface_pressure)
            self.neutrals = neutrals
            if clock is None:
                self.evaluate(self.neutrals)
                self.clock.dt = self.timestep()
        self._have_history = self.clock.step > 0
        self._stop_reason = None
        self._powers = None
        self._last_good = (None, None, None)   # the run loop's copy of the state before a step

    def _set_external_pressure(self, surface_pressure: float) -> None:
        """P_ext of the 'pressure' boundary: configured, or the initial surface value."""
        bc = self.cfg.boundary
        if bc.kind == "pressure":
            self.p_ext = surface_pressure if bc.p_ext == "auto" else bc.p_ext
        self.hydro.p_ext = self.p_ext

    # -- construction from files -----------------------------------------------------
    @classmethod
    def from_config_file(cls, path, overrides=()) -> "Simulation":
        return cls(load_config(path, overrides))

    @classmethod
    def from_snapshot(cls, path, cfg: Config | None = None) -> "Simulation":
        """Continue from a snapshot (its own resolved config unless given), bitwise."""
        snap = output.read_snapshot(path)
        cfg = cfg or snap.config
        ps = ParticleSet.from_arrays(**{k: v for k, v in snap.neutrals.items() if k in ParticleSet.fields})
        ions = None
        if snap.ions is not None:
            ions = IonSet.from_arrays(**{k: v for k, v in snap.ions.items() if k in IonSet.fields})
        hdr = snap.header
        clock = Clock(snap.time, snap.step, snap.dt, *(float(hdr.get(k, [0.0])[0]) for k in
                                                        ("EnergyRadiated", "EnergyCosmicRays",
                                                         "EnergyAmbipolar")))
        return cls(cfg, neutrals=ps, clock=clock,
                   surface_pressure=float(snap.header.get("ExternalPressure", [0.0])[0]), ions=ions)

    # -- physics ---------------------------------------------------------------------
    def evaluate(self, ps: ParticleSet) -> None:
        """Every rate of both species at their current positions, velocities, energies."""
        # the neutrals have moved by the step in progress (none between steps, or frozen)
        guess_dt = 0.0 if self.cfg.particles.freeze_neutrals else self._step_dt
        if self.twofluid is None:
            self.hydro.evaluate(ps, guess_dt=guess_dt)
        else:
            self.hydro.evaluate(ps, coupling=self._couple_ions, guess_dt=guess_dt)

    def _couple_ions(self, ps, layout):
        if self._sts_pending is not None:
            pending, self._sts_pending = self._sts_pending, None
            self._drift_second_half(ps, layout, *pending)
        self.twofluid.evaluate(ps, self.ions, layout, initial=self._initial_evaluation,
                               dt=self._step_dt)
        self._initial_evaluation = False
        return ps.a_drag

    def _close_step(self, dt: float, kick: bool, have_history: bool) -> tuple[float, float]:
        """The neutrals' closing pass of a step of ``dt`` (:func:`slabsph.integrate.close_step`):
        the closing half kick (``kick``), the viscosity switch, and the time-step minima."""
        return close_step(self.neutrals, dt, kick, not self.eos.isothermal, have_history,
                          self._switch, self._limits)

    def timestep(self, neutral_limits: tuple[float, float] | None = None) -> float:
        """The next time step, from the neutrals' ``neutral_limits`` of the closing pass, or
        (``None``) from their stored state."""
        ps = self.neutrals
        tcfg = self.cfg.timestep
        if neutral_limits is not None:
            dt = neutral_step_size(tcfg.courant, neutral_limits)
        else:
            dt = neutral_timestep(tcfg.criteria, tcfg.courant, ps.h, ps.v, ps.c, ps.acc, ps.alpha,
                                  self.hydro_params.beta_over_alpha, ps.mu_max,
                                  (ps.B, ps.rho) if self.hydro.ideal_mhd else None)
        if self.ions is not None:
            dt = min(dt, ion_timestep(tcfg.criteria, tcfg.courant, self.ions, self.cfg.ambipolar.gamma_ad,
                                      diffusion_limit=not self._sts))
        if self.cooling is not None:
            dt = min(dt, cooling_timestep(self.cfg.cooling.courant, ps.u, ps.cool, ps.heat_cr,
                                          ps.heat_ad, self.cooling.ad_heating, ps.cool_beta))
        return min(dt, tcfg.dt_max)

    def _source_powers(self):
        """Radiated, cosmic-ray and ambipolar heating power per unit area."""
        ps = self.neutrals
        if self.cooling is None:
            if self.twofluid is None:          # (heat_ad comes from the ions only)
                return 0.0, 0.0, 0.0
            return 0.0, 0.0, mass_weighted_sums(ps.m, ps.heat_ad, ps.heat_ad, ps.heat_ad)[0]
        return mass_weighted_sums(ps.m, ps.cool, ps.heat_cr, ps.heat_ad)

    @property
    def t(self) -> float:
        return self.clock.t

    def step(self, dt: float | None = None) -> float:
        """Advance one step (``dt`` defaults to the time-step criteria); returns the dt taken."""
        dt = self.clock.dt if dt is None else dt
        if not math.isfinite(dt) or dt <= 0.0:
            raise SimulationError(f"invalid time step {dt!r} at t = {self.clock.t}")
        # the powers at the end of the previous step are those at the start of this one
        p_before = self._powers if self._powers is not None else self._source_powers()
        frozen = self.cfg.particles.freeze_neutrals
        ions = self.ions
        eq14 = self.cfg.ambipolar.induction == "eq14"
        try:
            if ions is not None:
                # ions have no inertia: they move with the velocity of eq. (13); predictor with
                # the start-of-step rates, corrected below with the end-of-step ones
                # (trapezoidal). With super-time-stepping the step carries them with the
                # neutral flow only, and RKL2 super steps add the drift through frozen neutrals
                # (Strang split: dt/2 here, dt/2 in the evaluation once the neutrals have moved)
                if self._sts:
                    self._drift_first_half(dt)
                ion_predictor(ions.z, ions.v_n if self._sts else ions.v, ions.v_start, ions.B,
                              ions.dBdt, ions.dBdt_start, dt, eq14)
            if not frozen:
                self._integrator.open(self.neutrals, dt, not self.eos.isothermal)
            self._step_dt = dt
            self.evaluate(self.neutrals)
        except SimulationError as exc:
            raise SimulationError(f"{exc} (in step {self.clock.step + 1}, from t = {self.clock.t:.6g})") from None
        finally:
            self._sts_pending = None
            self._step_dt = 0.0
        if ions is not None and self.cfg.run.integrator == "leapfrog" and not self._sts:
            ion_corrector(ions.z, ions.v, ions.v_start, ions.B, ions.dBdt, ions.dBdt_start, dt,
                          eq14)
        limits = self._close_step(dt, kick=not frozen and self._integrator.closing_kick,
                                  have_history=self._have_history)
        self._have_history = True
        # cumulative source energies, with the weights the integrator gives the rates
        p_after = self._powers = self._source_powers()
        w_old, w_new = (0.5, 0.5) if self.cfg.run.integrator == "leapfrog" else (1.0, 0.0)
        self.clock.e_rad += dt * (w_old * p_before[0] + w_new * p_after[0])
        self.clock.e_cr += dt * (w_old * p_before[1] + w_new * p_after[1])
        self.clock.e_ad += dt * (w_old * p_before[2] + w_new * p_after[2])
        self.clock.t += dt
        self.clock.step += 1
        self.clock.dt = self.timestep(limits)
        return dt

    # -- super-time-stepped ambipolar drift (ad_integrator = "sts") ----------------------
    # A step of dt is Strang split, D(dt/2) T(dt) D(dt/2): D is the drift of the ions through
    # frozen neutrals (RKL2 super steps), T the explicit step, in which the ions are carried by
    # the neutral flow (trapezoidal, like the explicit ions) while the neutrals take their
    # leapfrog step. The second D runs inside the step's evaluation, once the neutrals have
    # moved and their densities are known, and is followed by the full evaluation, so the
    # stored rates are those of the end-of-step state, as with the explicit drift.

    def _drift_first_half(self, dt: float) -> None:
        """First half of the super-time-stepped drift of a step of ``dt``, through the neutrals
        at the start of the step, and the plan of both halves: the stages follow from
        ``dt/2`` over the explicit diffusion limit of the stored state alone (a restart stays
        bitwise). The ions' neutral velocity (and eq. 14's transport rate) is then evaluated
        at their new positions for the transport predictor."""
        ps, ions = self.neutrals, self.ions
        dt_explicit = ad_diffusion_timestep(self.cfg.timestep.courant, ions, self.cfg.ambipolar.gamma_ad)
        cycles, stages = sts.plan(0.5 * dt / dt_explicit, self.cfg.timestep.sts_max_stages)
        # the neutrals are sorted (and wrapped) by their last evaluation; the layer is the one
        # NeutralHydro.density starts from, wide enough for every neighbour of the ions
        width = 1.25 * SUPPORT * arrays.largest((ps.h, ps.h_x))
        layout = self.boundary.ghosts(ps.z, width)
        self._super_step(ps, layout, 0.5 * dt, cycles, stages)
        self.twofluid.ion_drift(ps, ions, layout,
                                induction="neutral" if self.cfg.ambipolar.induction == "eq14" else None)
        self._sts_pending = (dt, cycles, stages)
        self.ad_stages_last = 2 * cycles * stages

    def _drift_second_half(self, ps, layout, dt: float, cycles: int, stages: int) -> None:
        """Close the transport of the ions (the trapezoidal corrector with the neutral velocity
        at the end of the step, leapfrog only) and take the second half of the drift, through
        the neutrals ``ps`` at the end of the step (``layout`` their ghosts)."""
        ions = self.ions
        if self.cfg.run.integrator == "leapfrog":
            eq14 = self.cfg.ambipolar.induction == "eq14"
            self.twofluid.ion_drift(ps, ions, layout, induction="neutral" if eq14 else None)
            ions.z += 0.5 * dt * (ions.v_n - ions.v_start)
            if eq14:
                ions.B += 0.5 * dt * (ions.dBdt - ions.dBdt_start)
        self._super_step(ps, layout, 0.5 * dt, cycles, stages)

    def _super_step(self, ps, layout, dt: float, cycles: int, stages: int) -> None:
        """The ambipolar drift of the ions over ``dt`` by ``cycles`` RKL2 super steps of
        ``stages`` stages (:mod:`slabsph.sts`): ``dz_a/dt = v_d(z)`` (and eq. 14's ``dB_a/dt``
        with ``v_d`` for ``induction = "eq14"``) through the neutrals ``ps``, held frozen."""
        ions = self.ions
        n = ions.n
        ref_ids = ions.ids.copy()
        slot = np.full(int(np.max(ref_ids)) + 1, -1, dtype=np.int64)
        slot[ref_ids] = np.arange(n)     # ion id -> index in the super step's fixed order
        z0 = ions.z.copy()
        eq14 = self.cfg.ambipolar.induction == "eq14"

        def drift(y):
            # y (fixed order): displacement since the start of the super steps [, field]
            ions_from_drift_state(ions.z, ions.B, z0, y, slot, ions.ids, eq14)
            v_d, dbdt = self.twofluid.drift_rate(ps, ions, layout)
            rate = np.empty_like(y)      # (the ions were re-sorted: their slots say where)
            drift_state_rate(rate, v_d, ions.B if dbdt is None else dbdt, slot, ions.ids, eq14)
            return rate

        y = np.zeros(2 * n if eq14 else n)
        if eq14:
            y[n:] = ions.B
        for _ in range(cycles):
            y = sts.rkl2_step(y, drift, dt / cycles, stages)
        ions_from_drift_state(ions.z, ions.B, z0, y, slot, ions.ids, eq14)
        self.ad_stages_total += cycles * stages

    def diagnostics(self) -> dict:
        row = global_quantities(self.clock, self.neutrals, G=self.hydro.G,
                                boundary=self.boundary, p_ext=self.p_ext, ions=self.ions)
        row["adstages"] = self.ad_stages_last
        return row

    # -- the run loop -----------------------------------------------------------------
    def request_stop(self, reason: str = "stop requested") -> None:
        """Ask the run loop to write a checkpoint and return after the current step
        (signal handlers call this)."""
        self._stop_reason = reason

    def check_state(self) -> None:
        """Guarded numerics: a non-finite or non-physical value stops the run (SimulationError)
        naming the quantity, the particle, its position and the step."""
        ps = self.neutrals
        checks = [("position", ps.z, False), ("velocity", ps.v, False), ("density", ps.rho, True),
                  ("smoothing length", ps.h, True), ("acceleration", ps.acc, False)]
        if not self.eos.isothermal:
            checks += [("internal energy", ps.u, True), ("du/dt", ps.dudt, False)]
        for name, arr, positive in checks:
            i = arrays.first_invalid(arr, positive)
            if i >= 0:
                raise SimulationError(
                    f"{name} of neutral id {int(ps.ids[i])} is {arr[i]!r} at z = {ps.z[i]:.6g} "
                    f"(step {self.clock.step}, t = {self.clock.t:.6g}); try a smaller "
                    f"[timestep] courant or a higher resolution")
        if self.ions is not None:
            for name, arr in (("ion position", self.ions.z), ("ion field", self.ions.B),
                              ("ion drift", self.ions.v_d)):
                i = arrays.first_invalid(arr, False)
                if i >= 0:
                    raise SimulationError(f"{name} of ion id {int(self.ions.ids[i])} is {arr[i]!r} "
                                          f"(step {self.clock.step}, t = {self.clock.t:.6g})")

    #: Above this many particles no per-step copy of the state is kept for diagnostics.
    DIAGNOSTIC_COPY_LIMIT = 200_000

    def _copy_state(self):
        """The state before a step (small runs only), for the diagnostic snapshot; copied
        into the arrays of the previous step's copy (no allocation in the run loop)."""
        n = self.neutrals.n + (self.ions.n if self.ions is not None else 0)
        if n > self.DIAGNOSTIC_COPY_LIMIT:
            return None
        neutrals, ions, _ = self._last_good
        self._last_good = (self.neutrals.copy(into=neutrals),
                           self.ions.copy(into=ions) if self.ions is not None else None,
                           Clock(**vars(self.clock)))
        return self._last_good

    def _write_diagnostic(self, outdir, state) -> Path:
        neutrals, ions, clock = state
        path = Path(outdir) / "diagnostic_last_good.h5"
        output.write_snapshot(path, self.cfg, clock.t, clock.step, clock.dt, neutrals, self.eos,
                              ions=ions, extra_header=self._header_extras(-2))
        return path

    def _check_budget(self, row: dict) -> None:
        """Conservation guard: warn (once) or stop when the energy budget drifts too far."""
        out = self.cfg.output
        scale = abs(self._budget0) or 1.0
        drift = abs(row["ebudget"] - self._budget0) / scale
        if out.energy_drift_stop > 0 and drift > out.energy_drift_stop:
            raise SimulationError(f"energy budget drifted by {drift:.3g} of its value at the start "
                                  f"of this run ([output] energy_drift_stop = {out.energy_drift_stop})")
        if out.energy_drift_warn > 0 and drift > out.energy_drift_warn and not self._warned:
            self._warned = True
            warnings.warn(f"energy budget drifted by {drift:.3g} at t = {self.clock.t:.6g} "
                          f"([output] energy_drift_warn = {out.energy_drift_warn})", RuntimeWarning,
                          stacklevel=2)

    def write_checkpoint(self, outdir) -> Path:
        """``checkpoint.h5`` (atomically; the previous one is kept as ``checkpoint_prev.h5``)."""
        outdir = Path(outdir)
        path = outdir / "checkpoint.h5"
        if path.exists():
            os.replace(path, outdir / "checkpoint_prev.h5")
        return output.write_snapshot(path, self.cfg, self.clock.t, self.clock.step, self.clock.dt,
                                     self.neutrals, self.eos, ions=self.ions,
                                     ti_flags=self.instability_flags(),
                                     extra_header=self._header_extras(-1))

    def run(self, outdir: str | Path | None = None, write: bool = True,
            progress: Callable[[Progress], None] | None = None, resume: bool = False) -> dict:
        """Advance to ``t_end`` writing snapshots at the output times and the ``.ev`` series.

        ``resume``: this simulation was restored from a snapshot or checkpoint of a run in
        ``outdir``; its ``.ev`` file is continued, not restarted. A stop request (signal,
        or a file named ``stop`` in ``outdir``) writes ``checkpoint.h5`` and returns.
        Returns a summary dict (steps, wall time, outputs written, stopped, and the RKL2
        stages of a super-time-stepped ambipolar drift, ``ad_stages``).
        """
        cfg = self.cfg
        t_end = cfg.run.t_end
        times = list(cfg.output.times)
        outdir = Path(outdir or cfg.output.dir)
        ev = None
        written = []
        if write:
            _prepare_outdir(outdir)
            output.write_resolved_config(cfg, outdir)
            ev = output.EvWriter(outdir / "timeseries.ev", EV_COLUMNS,
                                 resume_step=self.clock.step if resume else None)
        tmap = self._new_ti_map() if write else None
        if tmap is not None and resume and (outdir / "ti_map.h5").exists():
            try:
                previous = output.read_ti_map(outdir / "ti_map.h5")
            except output.SnapshotError:
                previous = None        # a damaged map is started afresh
            at_output = any(abs(t - self.clock.t) <= _TIME_EPS * max(1.0, abs(t)) for t in times)
            tmap = SpaceTimeMap.continued(tmap.criteria, tmap.z_edges, previous, self.clock.t,
                                          keep_last=not at_output)
        stop_file = outdir / "stop"
        stopped = None
        next_out = _first_pending_output(times, self.clock.t)
        wall0 = time.perf_counter()
        last_checkpoint = wall0
        steps0 = self.clock.step
        stages0 = self.ad_stages_total
        self._budget0 = self.diagnostics()["ebudget"]
        self._warned = False
        try:
            if ev is not None and not resume:
                ev.write(self.diagnostics())
                ev.flush()   # on disk before the first snapshot: a resume from it needs it
            while True:
                while next_out < len(times) and self.clock.t >= times[next_out] * (1 - _TIME_EPS) - _TIME_EPS:
                    if write:
                        written.append(self._write_snapshot(outdir, next_out))
                        if tmap is not None:
                            tmap.add(self.clock.t, self.neutrals.z, self.instability_flags())
                            output.write_ti_map(outdir / "ti_map.h5", tmap, units.time_yr(1.0),
                                                units.length_au(1.0))
                    next_out += 1
                if self.clock.t >= t_end * (1 - _TIME_EPS) - _TIME_EPS:
                    break
                if self.clock.step - steps0 >= cfg.run.max_steps:
                    raise SimulationError(f"[run] max_steps = {cfg.run.max_steps} reached at t = {self.clock.t:.6g}")
                target = times[next_out] if next_out < len(times) else t_end
                dt = self.clock.dt
                hits_target = self.clock.t + dt >= target * (1 - _TIME_EPS)
                if hits_target:
                    dt = target - self.clock.t
                elif self.clock.t + 2 * dt > target:
                    dt = 0.5 * (target - self.clock.t)  # avoid a sliver step before the output
                last_good = self._copy_state() if write else None
                try:
                    self.step(dt)
                    self.check_state()
                except SimulationError as exc:
                    if last_good is None:
                        raise
                    path = self._write_diagnostic(outdir, last_good)
                    raise SimulationError(f"{exc}; the last good state (step {last_good[2].step}) "
                                          f"is in {path}") from None
                if hits_target:
                    self.clock.t = target  # land exactly on the output time
                if ev is not None and (self.clock.step % cfg.output.ev_every == 0):
                    row = self.diagnostics()
                    ev.write(row)
                    ev.flush()   # a kill loses at most the line being written
                    self._check_budget(row)
                if write and cfg.output.checkpoint_minutes > 0 and \
                        time.perf_counter() - last_checkpoint > 60.0 * cfg.output.checkpoint_minutes:
                    self.write_checkpoint(outdir)
                    last_checkpoint = time.perf_counter()
                if tmap is not None and self.clock.step % cfg.thermal_map.map_every == 0:
                    tmap.add(self.clock.t, self.neutrals.z, self.instability_flags())
                if write and stop_file.exists():
                    stop_file.unlink()
                    self.request_stop(f"stop file {stop_file}")
                if self._stop_reason is not None and write:
                    ev.flush()
                    written.append(self.write_checkpoint(outdir))
                    stopped = self._stop_reason
                    break
                if progress is not None:
                    progress(Progress(self.clock.t, t_end, self.clock.step, dt,
                                      time.perf_counter() - wall0, self.ad_stages_total - stages0))
        finally:
            if ev is not None:
                ev.close()
            if tmap is not None and tmap.times:
                output.write_ti_map(outdir / "ti_map.h5", tmap, units.time_yr(1.0), units.length_au(1.0))
        wall = time.perf_counter() - wall0
        return {"steps": self.clock.step - steps0, "wall_s": wall, "t": self.clock.t,
                "snapshots": [str(p) for p in written], "outdir": str(outdir), "stopped": stopped,
                "ad_stages": self.ad_stages_total - stages0}

    def instability_flags(self) -> dict:
        """Thermal-instability flags of the neutrals for the configured criteria (SPEC 6)."""
        if self.cooling is None:
            return {}
        ps = self.neutrals
        tm = self.cfg.thermal_map
        law = self.twofluid.law if self.twofluid is not None else None
        return criterion_flags(ps.z, ps.rho, self.eos.temperature(ps.u), self.cooling, ps.heat_ad,
                               law, tm.criteria, tm.undefined_slope)

    def _new_ti_map(self):
        if self.cooling is None:
            return None
        if self.cfg.run.problem == "slab":
            lo, hi = -self.cfg.problem.z_edge, self.cfg.problem.z_edge
        else:
            lo, hi = self.boundary.zmin, self.boundary.zmax
        return SpaceTimeMap(self.cfg.thermal_map.criteria,
                            np.linspace(lo, hi, self.cfg.thermal_map.map_bins + 1))

    def _header_extras(self, index: int) -> dict:
        """Header state a restart needs beyond the particle arrays."""
        return {"OutputIndex": index,
                "ExternalPressure": np.array([self.p_ext]),
                "EnergyRadiated": np.array([self.clock.e_rad]),
                "EnergyCosmicRays": np.array([self.clock.e_cr]),
                "EnergyAmbipolar": np.array([self.clock.e_ad])}

    def _write_snapshot(self, outdir: Path, index: int) -> Path:
        path = output.snapshot_path(outdir, self.cfg.output.prefix, index)
        return output.write_snapshot(path, self.cfg, self.clock.t, self.clock.step, self.clock.dt,
                                     self.neutrals, self.eos, ions=self.ions,
                                     ti_flags=self.instability_flags(),
                                     extra_header=self._header_extras(index))


#: Below this many particles (all species) the automatic thread count is 1.
AUTO_SERIAL_BELOW = 20_000


def _thread_count(cfg) -> int:
    """Threads for the Numba kernels: configured, or automatic (see [run] threads)."""
    available = numba.config.NUMBA_NUM_THREADS
    if cfg.run.threads > 0:
        return min(cfg.run.threads, available)
    n = cfg.particles.n_neutral + cfg.particles.n_ion
    return 1 if n < AUTO_SERIAL_BELOW else available


def _first_pending_output(times, t) -> int:
    for k, tout in enumerate(times):
        if tout >= t * (1 - _TIME_EPS) - _TIME_EPS:
            return k
    return len(times)


def _prepare_outdir(outdir: Path) -> None:
    try:
        outdir.mkdir(parents=True, exist_ok=True)
        probe = outdir / ".slabsph_write_test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise OutputDirectoryError(f"output directory {outdir}: cannot write there ({exc.strerror or exc})") from None
