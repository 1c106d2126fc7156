"""The ``density`` case (Numba) and its plain-C twin ``c_reference``.

Both time one summation-density sweep with the smoothing-length (Newton) iteration on a
periodic unit box: N equal-mass particles on a lattice with 1% uniform random jitter,
eta = 1.2, initial guesses ``h = eta dz`` (so each particle needs ~3 Newton steps, like
a time step whose h has moved a little; Halley's iteration needs 3 walks). The sweep also
computes the grad-h factor and div v, as :func:`slabsph.physics.hydro.density_h_kernel`
does, in the same walks.

``pairs`` is the number of interacting neighbour pairs of one sweep at the converged h,
``sum_i #{j != i : |z_i - z_j| < 2 h_i}`` (4 per particle here); ``pairs_per_s`` divides
it by the wall time of the whole sweep (which evaluates each pair once per walk).
``kernel_sums_per_particle`` says how many walks.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

from .common import ETA, Settings, count_gather_pairs, failed, log, periodic_set, record, skipped, summarise, time_samples

H_TOL = 1e-8        # the package defaults of [particles] h_tolerance, h_max_iterations
H_MAX_ITER = 50
C_SOURCE = Path(__file__).resolve().parent / "cref" / "density.c"


class _NumbaSweep:
    """Work arrays and the call of ``density_h_kernel`` on a :class:`PeriodicSet`."""

    def __init__(self, ps):
        from slabsph.physics.hydro import density_h_kernel

        self.kernel = density_h_kernel
        self.ps = ps
        n = ps.last - ps.first          # outputs are indexed by real particle
        self.h = ps.h0[ps.first:ps.last].copy()
        self.rho = np.empty(n)
        self.omega = np.empty(n)
        self.divv = np.empty(n)
        self.n_iter = np.zeros(n, dtype=np.int64)

    def reset(self):
        self.h[:] = self.ps.h0[self.ps.first:self.ps.last]

    def __call__(self):
        ps = self.ps
        self.kernel(ps.z, ps.m, ps.v, ps.first, ps.last, ETA, H_TOL, H_MAX_ITER,
                    self.h, self.rho, self.omega, self.divv, self.n_iter)

    def h_ext(self):
        """The converged h on the extended array (ghost slots keep the guesses), for counting pairs."""
        h = self.ps.h0.copy()
        h[self.ps.first:self.ps.last] = self.h
        return h

    def check(self):
        ps = self.ps
        if np.any(self.n_iter < 0):
            raise RuntimeError("density_h_kernel: the h iteration did not converge")
        if 2.0 * np.max(self.h) >= ps.width:
            raise RuntimeError("converged h outgrew the ghost layer of the fixture")


def _wrapper_fixture(n: int, threads: int):
    """A Simulation of a periodic uniform box whose neutrals are replaced by the jittered set."""
    import slabsph

    from .common import jittered_lattice
    from .cases_steps import soundwave_dict

    cfg = slabsph.load_config(soundwave_dict(n, threads, tempfile.gettempdir()))
    sim = slabsph.Simulation(cfg)
    ps = sim.neutrals
    z, dz = jittered_lattice(n)
    ps.z[:] = z
    ps.v[:] = 1e-3 * np.random.default_rng(1).standard_normal(n)
    h0 = np.full(n, ETA * dz)
    return sim, ps, h0


def run_density(settings: Settings) -> list[dict]:
    out = []
    for n in settings.sizes:
        try:
            ps = periodic_set(n)
            sweep = _NumbaSweep(ps)
        except Exception as exc:  # noqa: BLE001 - report and go on
            out.append(failed("density", exc, n=n))
            continue
        for threads in settings.threads:
            try:
                numba.set_num_threads(threads)
                samples = time_samples(sweep, settings, setup=sweep.reset)
                sweep.check()
                pairs = count_gather_pairs(ps.z, sweep.h_ext(), ps.first, ps.last)
                it = float(np.mean(sweep.n_iter))
                s = summarise(samples)
                rec = record("density", n, threads, s.pop("wall_s"), 1, pairs=pairs,
                             variant="density_h_kernel", newton_iterations_mean=it,
                             kernel_sums_per_particle=it, pairs_per_particle=pairs / n,
                             rho_mean_minus_1=float(np.mean(sweep.rho) - 1.0), **s)
                out.append(rec)
                log(_line(rec))
            except Exception as exc:  # noqa: BLE001
                out.append(failed("density", exc, n=n, threads=threads, variant="density_h_kernel"))
        # the same sweep through the package's wrapper (sort, ghosts, copies, EOS)
        for threads in settings.threads:
            try:
                sim, nps, h0 = _wrapper_fixture(n, threads)
                numba.set_num_threads(threads)

                def reset():
                    nps.h[:] = h0
                    nps.h_x[:] = h0

                samples = time_samples(lambda: sim.hydro.density(nps), settings, setup=reset)
                lay = sim.hydro.layout
                zext = lay.extend_position(nps.z)
                hext = lay.extend(nps.h)
                pairs = count_gather_pairs(zext, hext, lay.first, lay.last)
                s = summarise(samples)
                rec = record("density", n, threads, s.pop("wall_s"), 1, pairs=pairs,
                             variant="NeutralHydro.density",
                             newton_iterations_mean=float(np.mean(nps.h_iter)), **s)
                out.append(rec)
                log(_line(rec))
                sim = nps = None  # free this N's fixture before the next one
            except Exception as exc:  # noqa: BLE001
                out.append(failed("density", exc, n=n, threads=threads, variant="NeutralHydro.density"))
    numba.set_num_threads(max(settings.threads))
    return out


# --------------------------------------------------------------------------------------
# the C reference
# --------------------------------------------------------------------------------------

def find_compiler() -> str | None:
    for cand in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cand and shutil.which(cand):
            return shutil.which(cand)
    return None


def build_c_library(cc: str, outdir: Path) -> tuple[Path, list[str]]:
    """Compile ``cref/density.c`` with ``-O3 -march=native -shared -fPIC``; returns (lib, flags)."""
    lib = outdir / "libslabsph_cref_density.so"
    flags = ["-O3", "-march=native", "-shared", "-fPIC"]
    cmd = [cc, *flags, str(C_SOURCE), "-o", str(lib), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:  # e.g. a compiler without -march=native on this architecture
        flags = ["-O3", "-shared", "-fPIC"]
        proc2 = subprocess.run([cc, *flags, str(C_SOURCE), "-o", str(lib), "-lm"],
                               capture_output=True, text=True)
        if proc2.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-1500:]}")
    return lib, flags


def load_c_library(lib: Path):
    dll = ctypes.CDLL(str(lib))
    fn = dll.density_h_sweep
    dp = ctypes.POINTER(ctypes.c_double)
    lp = ctypes.POINTER(ctypes.c_int64)
    fn.argtypes = [dp, dp, dp, ctypes.c_int64, ctypes.c_int64, ctypes.c_int64,
                   ctypes.c_double, ctypes.c_double, ctypes.c_int64, dp, dp, dp, dp, lp]
    fn.restype = ctypes.c_int64
    return fn


class _CSweep:
    def __init__(self, fn, ps):
        self.fn = fn
        self.ps = ps
        n = ps.last - ps.first
        self.h = ps.h0[ps.first:ps.last].copy()
        self.rho = np.zeros(n)
        self.omega = np.zeros(n)
        self.divv = np.zeros(n)
        self.n_iter = np.zeros(n, dtype=np.int64)
        dp = ctypes.POINTER(ctypes.c_double)
        lp = ctypes.POINTER(ctypes.c_int64)
        self.args = (ps.z.ctypes.data_as(dp), ps.m.ctypes.data_as(dp), ps.v.ctypes.data_as(dp),
                     ps.n_ext, ps.first, ps.last, ETA, H_TOL, H_MAX_ITER, self.h.ctypes.data_as(dp),
                     self.rho.ctypes.data_as(dp), self.omega.ctypes.data_as(dp),
                     self.divv.ctypes.data_as(dp), self.n_iter.ctypes.data_as(lp))

    def reset(self):
        self.h[:] = self.ps.h0[self.ps.first:self.ps.last]

    def __call__(self):
        self.fn(*self.args)


def _interleaved(a, b, settings: Settings) -> tuple[list[float], list[float]]:
    """Alternate samples of two sweeps (after one warm-up call each) until both have run
    ``settings.min_time`` seconds and ``settings.min_repeats`` times."""

    for f in (a, b):
        f.reset()
        f()
    ta, tb = [], []
    while min(sum(ta), sum(tb)) < settings.min_time or min(len(ta), len(tb)) < settings.min_repeats:
        for f, acc in ((a, ta), (b, tb)):
            f.reset()
            t0 = time.perf_counter()
            f()
            acc.append(time.perf_counter() - t0)
    return ta, tb


def _rel(a, b, scale=None):
    scale = np.abs(b) if scale is None else scale
    return float(np.max(np.abs(a - b) / np.maximum(scale, 1e-300)))


def run_c_reference(settings: Settings) -> list[dict]:
    cc = find_compiler()
    if cc is None:
        return [skipped("c_reference", "no C compiler found (tried $CC, cc, gcc, clang)")]
    n = 10_000 if settings.quick else 100_000
    tmp = Path(tempfile.mkdtemp(prefix="slabsph_cref_"))
    try:
        lib, flags = build_c_library(cc, tmp)
        fn = load_c_library(lib)
        version = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout.splitlines()
        ps = periodic_set(n)
        csweep = _CSweep(fn, ps)
        nsweep = _NumbaSweep(ps)
        # C and Numba samples alternate, so that both see the same machine load
        timings = {}
        c_samples = []
        for threads in sorted(set([1, max(settings.threads)])):
            numba.set_num_threads(threads)
            cs, ns = _interleaved(csweep, nsweep, settings)
            c_samples += cs
            timings[threads] = summarise(ns)
        numba.set_num_threads(max(settings.threads))
        nsweep.check()
        if np.any(csweep.n_iter < 0):
            raise RuntimeError("C sweep: h iteration did not converge")
        diffs = {
            "rho": _rel(csweep.rho, nsweep.rho),
            "h": _rel(csweep.h, nsweep.h),
            "omega": _rel(csweep.omega, nsweep.omega),
            "divv": _rel(csweep.divv, nsweep.divv,
                         scale=np.full(ps.n, np.max(np.abs(nsweep.divv)))),
        }
        iters_equal = bool(np.array_equal(csweep.n_iter, nsweep.n_iter))
        pairs = count_gather_pairs(ps.z, nsweep.h_ext(), ps.first, ps.last)
        s = summarise(c_samples)
        c_wall = s.pop("wall_s")
        nb1 = timings[1]["wall_s"]
        rec = record("c_reference", n, 1, c_wall, 1, pairs=pairs, variant="C -O3 serial",
                     compiler=cc, compiler_version=version[0] if version else "", cflags=flags,
                     numba_wall_s_1thread=nb1, numba_over_c_1thread=nb1 / c_wall,
                     numba_over_c_1thread_min=timings[1]["wall_min_s"] / s["wall_min_s"],
                     numba_pairs_per_s_1thread=pairs / nb1,
                     max_rel_diff=diffs, newton_iterations_equal=iters_equal,
                     agrees_1e12=diffs["rho"] <= 1e-12, **s)
        if max(settings.threads) > 1:
            t = max(settings.threads)
            rec[f"numba_wall_s_{t}threads"] = timings[t]["wall_s"]
            rec[f"numba_over_c_{t}threads"] = timings[t]["wall_s"] / c_wall
        if diffs["rho"] > 1e-12:
            rec["status"] = "error"
            rec["reason"] = f"C and Numba densities differ by {diffs['rho']:.3g} (relative) > 1e-12"
        log(_line(rec) + f"  Numba(1 thread)/C = {rec['numba_over_c_1thread']:.2f}, "
            f"max rel diff rho {diffs['rho']:.1e}")
        return [rec]
    except Exception as exc:  # noqa: BLE001
        return [failed("c_reference", exc, n=n)]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _line(rec: dict) -> str:
    pps = rec.get("pairs_per_s")
    return (f"  {rec['case']:<13} {rec.get('variant', ''):<22} N={rec['n']:>8} T={rec['threads']} "
            f"{rec['wall_s'] * 1e3:10.3f} ms  {rec['ns_per_particle_step']:8.1f} ns/particle"
            + (f"  {pps:.3g} pairs/s" if pps else ""))
