"""Summation density (eq. 3) with h solved self-consistently, on uniform periodic lattices."""

import numpy as np
import pytest

import slabsph
from slabsph.physics.hydro import density_at

#: With h equal to the spacing the M4 lattice sum is exact; only round-off remains.
EXACT_TOL = 1e-10
#: SPEC section 7: the M4 lattice sum is 0.176% high with h = 1.2 m/rho solved with it,
#: and 0.180% high with h = 1.2 dx fixed. Quoted to three digits.
BIAS_TOL = 0.00001


def _uniform(n, eta, rho0=2.0):
    cfg = slabsph.load_config({
        "run": {"problem": "soundwave", "t_end": 0.0},
        "output": {"dir": "unused", "times": [0.0]},
        "particles": {"n_neutral": n, "eta": eta},
        "boundary": {"kind": "periodic", "zmin": 0.0, "zmax": 1.0},
        "soundwave": {"rho0": rho0, "amplitude": 0.0},
    })
    return slabsph.Simulation(cfg)


@pytest.mark.parametrize("n", [50, 64, 333])
def test_exact_when_h_equals_spacing(n):
    sim = _uniform(n, eta=1.0)
    ps = sim.neutrals
    err = np.max(np.abs(ps.rho / 2.0 - 1.0))
    assert err < EXACT_TOL, f"max relative density error {err:.3e} with h = dx"
    assert np.max(np.abs(ps.h * n - 1.0)) < EXACT_TOL, "h should converge to the spacing"


def test_bias_at_default_eta_self_consistent():
    sim = _uniform(100, eta=1.2)
    bias = float(np.mean(sim.neutrals.rho) / 2.0 - 1.0)
    assert abs(bias - 0.00176) < BIAS_TOL, f"density bias {100 * bias:.4f}% vs 0.176% (SPEC)"


def test_bias_at_fixed_h():
    n = 100
    dx = 1.0 / n
    z = (np.arange(-10, n + 10) + 0.5) * dx   # a lattice with periodic images on both sides
    m = np.full(z.shape, 2.0 * dx)
    rho, _, _ = density_at(10 + n // 2, z, m, np.zeros_like(z), 1.2 * dx)
    bias = rho / 2.0 - 1.0
    assert abs(bias - 0.00180) < BIAS_TOL, f"fixed-h density bias {100 * bias:.4f}% vs 0.180% (SPEC)"


#: Particles at each end of the array that are inputs only (ghosts).
GHOSTS = 8


def _solve_random_set(n, seed=5):
    """A jittered set with varying masses and velocities. The guesses are the solution (of a
    first solve) 1e-4 off, as the drift predicts them, so that the vectorised pass accepts
    them, except for a few 30x too wide, whose chunks walk."""
    from slabsph.physics.hydro import SWEEP_CHUNK, density_h_kernel

    rng = np.random.default_rng(seed)
    z = np.sort(np.arange(n) + rng.uniform(-0.3, 0.3, n))
    m = 1.0 + 0.3 * np.sin(z / 40.0)
    v = rng.normal(0.0, 0.3, n)
    out = np.empty(n - 2 * GHOSTS), np.empty(n - 2 * GHOSTS), np.empty(n - 2 * GHOSTS)
    n_iter = np.empty(n - 2 * GHOSTS, dtype=np.int64)
    h = np.full(n - 2 * GHOSTS, 1.2)
    density_h_kernel(z, m, v, GHOSTS, n - GHOSTS, 1.2, 1e-12, 60, h, *out, n_iter)
    h *= 1.0 + 1e-4 * rng.uniform(-1.0, 1.0, h.shape[0])
    for k in (SWEEP_CHUNK + 3, 3 * SWEEP_CHUNK - 1):
        h[k] *= 30.0
    guess = h.copy()
    failed, h_max = density_h_kernel(z, m, v, GHOSTS, n - GHOSTS, 1.2, 1e-8, 60, h, *out, n_iter)
    assert h_max == np.max(h), f"returned h_max {h_max!r}, np.max(h) {np.max(h)!r}"
    return z, m, v, guess, h, out, n_iter, failed


def test_vectorised_and_walked_solves_satisfy_eq3():
    from numba import njit

    from slabsph.physics.hydro import SWEEP_CHUNK, _offset_range

    n = 5 * SWEEP_CHUNK + 2 * GHOSTS
    z, m, v, guess, h, (rho, omega, divv), n_iter, failed = _solve_random_set(n)
    assert failed == 0

    @njit
    def widths(z, guess):
        out = []
        for i0 in range(GHOSTS, n - GHOSTS, SWEEP_CHUNK):
            out.append(_offset_range(z, guess, GHOSTS, i0, min(i0 + SWEEP_CHUNK, n - GHOSTS), False, z, z)[2])
        return out

    w = widths(z, guess)
    assert 0 in w and any(x > 0 for x in w), f"chunk offset widths {w}"
    assert np.mean(n_iter == 1) > 0.5, f"walks per particle {np.bincount(n_iter)}"
    worst = dict(rho=0.0, h=0.0, omega=0.0, divv=0.0)
    scale_divv = float(np.max(np.abs(divv)))
    for k in range(h.shape[0]):
        i = k + GHOSTS
        rho_d, drho_d, s_d = density_at(i, z, m, v, h[k])
        omega_d = 1.0 + h[k] / rho_d * drho_d
        worst["rho"] = max(worst["rho"], abs(rho[k] / rho_d - 1.0))
        worst["h"] = max(worst["h"], abs(h[k] * rho_d / (1.2 * m[i]) - 1.0))
        worst["omega"] = max(worst["omega"], abs(omega[k] / omega_d - 1.0))
        worst["divv"] = max(worst["divv"], abs(divv[k] + s_d / (omega_d * rho_d)) / scale_divv)
    for name, err in worst.items():
        assert err < 1e-8, f"{name}: largest error against a direct sum at the solved h {err:.2e}"


@pytest.mark.parametrize("isothermal", [False, True])
@pytest.mark.parametrize("case", ["plain", "external_pressure", "ideal_mhd"])
def test_pressure_terms_in_the_density_sweep(case, isothermal):
    """The equation of state and the force sweep's pressure terms, computed chunk by chunk
    inside the density sweep (``pressure=``), against NumPy formulas of the solved density:
    each of the six loops the sweep compiles (three cases, two equations of state), over
    chunks that take the vectorised pass and chunks that walk, with the same ``h, rho``
    as the solve without them."""
    from slabsph.physics.hydro import SWEEP_CHUNK, density_h_kernel

    n = 5 * SWEEP_CHUNK + 2 * GHOSTS
    z, m, v, guess, h_ref, (rho_ref, _, _), _, _ = _solve_random_set(n)
    k = n - 2 * GHOSTS
    rng = np.random.default_rng(11)
    u = rng.uniform(0.5, 2.0, k)
    b_per_rho = rng.uniform(0.1, 1.0, k)
    gamma, cs2_iso = 1.4, 0.7
    p_ext = 0.0 if case == "plain" else 0.3
    ideal_mhd, gas_term = case == "ideal_mhd", case != "plain"
    h, rho, omega, divv = guess.copy(), np.empty(k), np.empty(k), np.empty(k)
    n_iter = np.empty(k, dtype=np.int64)
    B, p, c, p_force, p_gas, hinv = (np.full(k, np.nan) for _ in range(6))
    B_before = B.copy()
    pressure = (u, gamma, isothermal, cs2_iso, ideal_mhd, b_per_rho, B, p_ext, p, c, p_force,
                p_gas if gas_term else np.empty(0), hinv, gas_term)
    failed, _ = density_h_kernel(z, m, v, GHOSTS, n - GHOSTS, 1.2, 1e-8, 60, h, rho, omega,
                                 divv, n_iter, pressure=pressure)
    assert failed == 0
    assert np.array_equal(h, h_ref) and np.array_equal(rho, rho_ref), \
        "the density solve changed with the pressure terms"
    p_want = cs2_iso * rho if isothermal else (gamma - 1.0) * rho * u
    c_want = np.full(k, np.sqrt(cs2_iso)) if isothermal else np.sqrt(gamma * (gamma - 1.0) * u)
    B_want = b_per_rho * rho if ideal_mhd else B_before
    p_mag = 0.5 * B_want ** 2 if ideal_mhd else 0.0
    inv = 1.0 / (omega * rho * rho)
    checks = {"p": (p, p_want), "c": (c, c_want), "1/h": (hinv, 1.0 / h),
              "momentum term": (p_force, (p_want + p_mag - p_ext) * inv)}
    if gas_term:
        checks["first-law term"] = (p_gas, p_want * inv)
    for name, (got, want) in checks.items():
        err = np.max(np.abs(got / want - 1.0))
        assert err < 1e-14, f"{name}: largest relative error {err:.2e} ({case}, isothermal {isothermal})"
    if ideal_mhd:
        err = np.max(np.abs(B / B_want - 1.0))
        assert err < 1e-14, f"B: largest relative error {err:.2e}"
    else:
        assert np.all(np.isnan(B)), "B written without ideal MHD"
    if not gas_term:
        assert np.all(np.isnan(p_gas)), "the first-law term written where it is the momentum one"


def test_guess_advanced_inside_the_sweep():
    """``guess_dt``: each chunk advances its guesses by ``h (1 + dt div v)`` (clipped to a
    factor of 2, so that the chunks that walk see a guess 2x too wide) before it solves;
    the solution is the same bits as the solve of the guesses advanced with NumPy, and
    ``guess_dt = 0`` leaves the guesses as given (even with a NaN ``div v`` on entry)."""
    from slabsph.physics.hydro import SWEEP_CHUNK, density_h_kernel

    n = 5 * SWEEP_CHUNK + 2 * GHOSTS
    z, m, v, guess, _, _, _, _ = _solve_random_set(n)
    k = n - 2 * GHOSTS
    dt = 0.05
    divv_in = np.random.default_rng(3).normal(0.0, 1e-3, k)
    divv_in[SWEEP_CHUNK + 3] = 100.0              # clipped: the guess doubles, and walks
    advanced = guess * np.clip(1.0 + dt * divv_in, 0.5, 2.0)
    runs = {}
    for name, h0, divv0, gdt in (("in the sweep", guess, divv_in, dt),
                                 ("advanced with NumPy", advanced, np.full(k, np.nan), 0.0)):
        h, out = h0.copy(), (np.empty(k), np.empty(k), divv0.copy())
        n_iter = np.empty(k, dtype=np.int64)
        failed, _ = density_h_kernel(z, m, v, GHOSTS, n - GHOSTS, 1.2, 1e-8, 60, h, *out,
                                     n_iter, gdt)
        assert failed == 0, f"{name}: {failed} particles failed"
        runs[name] = (h, *out, n_iter)
    for label, a, b in zip(("h", "rho", "omega", "div v", "walks"), *runs.values()):
        assert np.array_equal(a, b), \
            f"{label}: largest difference {np.max(np.abs(a - b)):.3e} between the two guesses"
    walks = runs["in the sweep"][4]
    assert walks[SWEEP_CHUNK + 3] >= 2, f"the doubled guess took {walks[SWEEP_CHUNK + 3]} walks"


@pytest.mark.parametrize("frozen", [False, True])
def test_the_step_passes_its_dt_to_the_guess(monkeypatch, frozen):
    """The solve of a step starts from guesses advanced over that step's ``dt`` (the
    neutrals have just moved by it); the evaluation between steps, and every step with
    frozen neutrals, from the stored ``h`` (``guess_dt = 0``)."""
    import slabsph.physics.hydro as hydro

    cfg = slabsph.load_config({
        "run": {"problem": "soundwave", "t_end": 1.0},
        "output": {"dir": "unused", "times": [0.0]},
        "particles": {"n_neutral": 64, "freeze_neutrals": frozen},
        "boundary": {"kind": "periodic", "zmin": 0.0, "zmax": 1.0},
    })
    sim = slabsph.Simulation(cfg)
    seen = []
    real = hydro.density_h_kernel

    def spy(*args):
        seen.append(args[13])          # guess_dt
        return real(*args)

    monkeypatch.setattr(hydro, "density_h_kernel", spy)
    steps = [sim.step() for _ in range(3)]
    want = [0.0] * 3 if frozen else steps
    assert seen == want, f"guess_dt of the solves {seen}, the steps' dt {steps} (frozen {frozen})"
    seen.clear()
    sim.evaluate(sim.neutrals)
    assert seen == [0.0], f"guess_dt between steps {seen}"
