"""Two-fluid ambipolar diffusion against linear theory (issue 4, SPEC section 7)."""

import numba
import numpy as np
import pytest

import slabsph
from tests.helpers.analytic import ad_wave_roots
from tests.helpers.runs import CONFIGS, field_mode_amplitude

#: Issue 4: AD decay rate within 1% with >= 64 ions per wavelength.
DIFFUSION_TOL = 0.01
#: Issue 4: ad_wave frequency within 1% and damping within 5% of the cubic's root.
FREQ_TOL, DAMP_TOL = 0.01, 0.05
#: Flux is carried by the ions: conserved to round-off on periodic problems.
FLUX_TOL = 1e-10


def _diffusion_rate(n, extra=()):
    cfg = slabsph.load_config(CONFIGS / "ad_diffusion.toml",
                              [f"particles.n_neutral={n}", f"particles.n_ion={n}", *extra])
    sim = slabsph.Simulation(cfg)
    k = 2 * np.pi * cfg.problem.wavelengths / (cfg.boundary.zmax - cfg.boundary.zmin)

    def amplitude():
        return field_mode_amplitude(sim.ions, k)

    flux0 = sim.diagnostics()["flux"]
    ts, amps = [0.0], [amplitude()]
    while sim.clock.t < cfg.run.t_end - 1e-12:
        sim.step()
        ts.append(sim.clock.t)
        amps.append(amplitude())
    rate = -np.polyfit(ts, np.log(np.abs(amps)), 1)[0]
    eta = cfg.problem.B0**2 / (cfg.ambipolar.gamma_ad * cfg.ionisation.C * cfg.problem.rho0)
    return rate / (eta * k * k) - 1.0, abs(sim.diagnostics()["flux"] / flux0 - 1.0), sim


@pytest.fixture(scope="module")
def diffusion():
    return {n: _diffusion_rate(n) for n in (64, 128, 256)}


def test_ad_diffusion_decay_rate(diffusion):
    for n, (err, _, _) in diffusion.items():
        assert abs(err) < DIFFUSION_TOL, f"N = {n} ions/wavelength: decay rate off by {err:+.3%}"


def test_ad_diffusion_converges(diffusion):
    """The error settles (Cauchy): successive refinements change it less and less."""
    e = [diffusion[n][0] for n in (64, 128, 256)]
    assert abs(e[2] - e[1]) < abs(e[1] - e[0]), f"errors {e} do not settle with resolution"


def test_flux_conserved_and_ion_mass_follows_the_law(diffusion):
    for n, (_, dflux, sim) in diffusion.items():
        assert dflux < FLUX_TOL, f"N = {n}: magnetic flux changed by {dflux:.2e}"
        io = sim.ions
        # eq. 5 drives the ion summation density to the ionisation law (eq. 4)
        mismatch = np.max(np.abs(io.rho_sum / io.rho_i - 1.0))
        assert mismatch < 2e-3, f"N = {n}: ion summation density vs eq. 4 off by {mismatch:.2e}"


def test_eq14_induction_agrees():
    err, _, _ = _diffusion_rate(64, ["ambipolar.induction=eq14"])
    assert abs(err) < DIFFUSION_TOL, f"eq. 14 induction: decay rate off by {err:+.3%}"


def _wave(gamma_ad, extra=()):
    cfg = slabsph.load_config(CONFIGS / "ad_wave.toml", [f"ambipolar.gamma_ad={gamma_ad}", *extra])
    sim = slabsph.Simulation(cfg)
    k = 2 * np.pi
    eta = cfg.problem.B0**2 / cfg.problem.rho0 / (gamma_ad * cfg.ionisation.C)
    roots = ad_wave_roots(k, cfg.problem.rho0, cfg.eos.sound_speed,
                          cfg.problem.B0 / np.sqrt(cfg.problem.rho0), eta, G=0.0)
    omega = roots[np.argmax(roots.real)]
    ts, amps = [0.0], [2 * np.mean(sim.neutrals.v * np.exp(-1j * k * sim.neutrals.z))]
    while sim.clock.t < 3 * 2 * np.pi / omega.real:
        sim.step()
        ts.append(sim.clock.t)
        amps.append(2 * np.mean(sim.neutrals.v * np.exp(-1j * k * sim.neutrals.z)))
    ts, amps = np.array(ts), np.array(amps)
    w_re = -np.polyfit(ts, np.unwrap(np.angle(amps)), 1)[0]
    w_im = np.polyfit(ts, np.log(np.abs(amps)), 1)[0]
    return omega, w_re, w_im, eta * k * k / (k * np.sqrt(cfg.eos.sound_speed**2 + 1.0))


@pytest.mark.parametrize("gamma_ad,coupling", [(2.81e5, 0.002), (2.81e4, 0.02), (1.0e3, 0.56)])
def test_ad_wave_dispersion(gamma_ad, coupling):
    omega, w_re, w_im, ratio = _wave(gamma_ad)
    assert abs(ratio - coupling) < 0.01 * coupling + 1e-4, f"set-up: eta k^2 / k v_f = {ratio:.4f}"
    err_re = w_re / omega.real - 1.0
    err_im = w_im / omega.imag - 1.0
    assert abs(err_re) < FREQ_TOL, f"eta k^2/(k v_f) = {ratio:.3f}: frequency {w_re:.5f} vs {omega.real:.5f}"
    assert abs(err_im) < DAMP_TOL, (f"eta k^2/(k v_f) = {ratio:.3f}: damping {w_im:.5f} vs "
                                    f"{omega.imag:.5f} ({err_im:+.1%})")


def test_spec_reference_case():
    """SPEC's numbers: rho0 = 1, c_s = 0.5, v_A = 1, k = 2 pi, eta = 0.01 (gamma_AD rho_i = 100)."""
    omega, w_re, w_im, _ = _wave(1.0e4)
    assert abs(omega.real - 7.02126) < 1e-4 and abs(omega.imag + 0.15789) < 1e-4
    assert abs(w_re / omega.real - 1) < FREQ_TOL, f"frequency {w_re:.5f} vs 7.02126"
    assert abs(w_im / omega.imag - 1) < DAMP_TOL, f"damping {w_im:.5f} vs -0.15789"


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 Numba threads")
def test_two_fluid_one_and_two_threads_agree():
    out = {}
    for threads in (1, 2):
        cfg = slabsph.load_config(CONFIGS / "ad_wave.toml", [f"run.threads={threads}"])
        sim = slabsph.Simulation(cfg)
        for _ in range(20):
            sim.step()
        out[threads] = (sim.neutrals.v.copy(), sim.ions.z.copy(), sim.ions.B.copy())
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    for a, b in zip(out[1], out[2]):
        assert np.max(np.abs(a - b)) <= 1e-14 * np.max(np.abs(a)), "1 and 2 threads differ"
