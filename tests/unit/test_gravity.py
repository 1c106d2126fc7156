"""Slab self-gravity (eq. 17) from sorted cumulative mass, against the O(N^2) sum and analytics."""

import numpy as np
import pytest

import slabsph
from slabsph.physics.gravity import direct_sum_gravity, slab_gravity, slab_potential_energy
from slabsph.problems import slab
from tests.helpers.analytic import slab_field_by_cumsum

#: Issue 3: O(N) slab gravity equals the direct sum to 1e-12 relative.
DIRECT_TOL = 1e-12
#: Issue 3: on the initial sech^2 layer it equals -4 pi G rho0 z_inf tanh(z/z_inf) to 1e-3.
ANALYTIC_TOL = 1e-3


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_equals_direct_sum_on_random_sets(seed):
    rng = np.random.default_rng(seed)
    n = 500
    z = np.sort(rng.normal(0.0, 3.0, n) * rng.uniform(0.1, 2.0, n))
    m = rng.uniform(0.1, 10.0, n)
    g = np.empty(n)
    slab_gravity(z, m, 1.0, False, 0.0, g)
    ref = direct_sum_gravity(z, m, 1.0)
    err = np.max(np.abs(g - ref)) / np.max(np.abs(ref))
    assert err < DIRECT_TOL, f"O(N) slab gravity differs from the direct sum by {err:.2e}"


def test_equals_analytic_field_of_the_layer():
    cfg = slabsph.load_config(slabsph_config(), ["slab.spacing_exponent=0.25", "particles.n_neutral=800"])
    sim = slabsph.Simulation(cfg)
    ps = sim.neutrals
    zi = slab.z_inf(cfg, sim.eos)
    # the layer is truncated at z_edge: the analytic field of the truncated layer
    ref = -4 * np.pi * cfg.problem.rho0 * zi * np.tanh(ps.z / zi)
    err = np.max(np.abs(ps.grav - ref)) / np.max(np.abs(ref))
    assert err < ANALYTIC_TOL, f"slab gravity vs -4 pi G rho0 z_inf tanh(z/z_inf): {err:.2e}"


def slabsph_config():
    from tests.helpers.runs import CONFIGS
    return CONFIGS / "spitzer.toml"


@pytest.mark.parametrize("periodic", [False, True])
def test_potential_energy_gradient_is_minus_mass_times_g(periodic):
    rng = np.random.default_rng(5)
    n, length = 60, 10.0
    z = np.sort(rng.uniform(0.0, length, n))
    m = rng.uniform(0.5, 2.0, n)
    g = np.empty(n)
    slab_gravity(z, m, 1.0, periodic, length, g)
    k, eps = 17, 1e-6
    zp, zm = z.copy(), z.copy()
    zp[k] += eps
    zm[k] -= eps
    dW = (slab_potential_energy(zp, m, 1.0, periodic, length)
          - slab_potential_energy(zm, m, 1.0, periodic, length)) / (2 * eps)
    assert abs(dW + m[k] * g[k]) < 1e-6 * abs(m[k] * g[k]), f"dW/dz_k = {dW}, -m_k g_k = {-m[k] * g[k]}"


def test_jeans_swindle_uniform_lattice_feels_no_force():
    n, length = 100, 3.0
    z = (np.arange(n) + 0.5) * length / n
    m = np.full(n, length / n)
    g = np.empty(n)
    slab_gravity(z, m, 1.0, True, length, g)
    assert np.max(np.abs(g)) < 1e-12, f"uniform periodic medium has |g| up to {np.max(np.abs(g)):.2e}"
    rng = np.random.default_rng(3)
    zr = np.sort(rng.uniform(0, length, n))
    slab_gravity(zr, m, 1.0, True, length, g)
    assert abs(np.sum(m * g)) < 1e-12, "periodic gravity exerts a net force"


@pytest.mark.parametrize("periodic", [False, True])
def test_parallel_prefix_sum_across_chunks(periodic):
    """Several chunks of the parallel prefix sum: against the formula of eq. (17) summed
    with NumPy's serial cumulative sum (and the Jeans swindle's mean subtracted)."""
    from slabsph.physics.gravity import _SCAN_CHUNK

    rng = np.random.default_rng(5)
    n = 2 * _SCAN_CHUNK + 77
    length = 10.0
    z = np.sort(rng.uniform(0.0, length, n))
    m = rng.uniform(0.1, 10.0, n)
    g = np.empty(n)
    slab_gravity(z, m, 1.0, periodic, length, g)
    ref = slab_field_by_cumsum(z, m, periodic, length)
    err = np.max(np.abs(g - ref)) / np.max(np.abs(ref))
    assert err < DIRECT_TOL, f"chunked slab gravity differs from the serial sum by {err:.2e}"


@pytest.mark.parametrize("periodic", [False, True])
def test_adds_the_field_to_an_acceleration_in_the_same_pass(periodic):
    """``slab_gravity(..., acc)`` gives the same field and adds it to ``acc`` (several
    parallel chunks: the periodic mean is subtracted before the field is added)."""
    rng = np.random.default_rng(7)
    n, length = 40_000, 50.0
    z = np.sort(rng.uniform(0.0, length, n))
    m = rng.uniform(0.5, 2.0, n)
    alone, with_acc = np.empty(n), np.empty(n)
    slab_gravity(z, m, 1.0, periodic, length, alone)
    acc0 = rng.normal(size=n)
    acc = acc0.copy()
    slab_gravity(z, m, 1.0, periodic, length, with_acc, acc)
    assert np.array_equal(with_acc, alone), "the field must not depend on the acc argument"
    err = np.max(np.abs(acc - (acc0 + alone)))
    assert err == 0.0, f"acc must gain exactly the field: largest difference {err:.2e}"
