"""Convergence on smooth flow: a linear sound wave after one period (issue 2)."""

import numpy as np
import pytest

from tests.helpers.runs import run_config

#: Issue 2: the error after one period falls at order >= 1.5 from 64 to 128 to 256.
MIN_ORDER = 1.5
#: Issue 2: phase speed within 0.5% of the sound speed.
PHASE_SPEED_TOL = 0.005


def _wave(n, extra=()):
    sim = run_config("soundwave", [f"particles.n_neutral={n}", *extra])
    ps, cfg = sim.neutrals, sim.cfg
    amp, c, k, t = cfg.problem.amplitude, 1.0, 2 * np.pi, cfg.run.t_end
    v_exact = c * amp * np.sin(k * (ps.z - c * t))
    err = float(np.mean(np.abs(ps.v - v_exact)) / (c * amp))
    # phase of the wave: v = a sin(kz) + b cos(kz) = |.| sin(kz - phi)
    basis = np.vstack([np.sin(k * ps.z), np.cos(k * ps.z)]).T
    a, b = np.linalg.lstsq(basis, ps.v, rcond=None)[0]
    travelled = (np.arctan2(-b, a) + 2 * np.pi * round(c * t)) / k    # phase shift / k
    speed = travelled / t
    return err, speed


@pytest.fixture(scope="module")
def convergence():
    return {n: _wave(n) for n in (64, 128, 256)}


def test_convergence_order(convergence):
    e = [convergence[n][0] for n in (64, 128, 256)]
    orders = np.log2([e[0] / e[1], e[1] / e[2]])
    assert np.all(orders >= MIN_ORDER), f"errors {e} give orders {orders} (< {MIN_ORDER})"


def test_phase_speed(convergence):
    for n, (_, speed) in convergence.items():
        assert abs(speed - 1.0) < PHASE_SPEED_TOL, f"N = {n}: phase speed {speed:.5f} vs c_s = 1"


def test_constant_viscosity_damps_the_wave_at_first_order():
    """Control: the paper's constant alpha = 1 damps the wave far more than the switch."""
    err_switch = _wave(64)[0]
    err_const = _wave(64, ["viscosity.switch=constant"])[0]
    assert err_const > 5 * err_switch, f"constant alpha error {err_const:.4f} vs switch {err_switch:.4f}"
