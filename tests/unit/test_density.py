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
