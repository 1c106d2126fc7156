"""The force sweep (``hydro.force_kernel``) against a direct all-pairs sum.

The reference below is written independently of the kernel: for every particle it loops
over all others, keeps the pairs with ``|z_ij| < 2 max(h_i, h_j)``, and adds eq. (12)'s
grad-h pressure force, Monaghan's viscosity (eqs. 8-9) and the energy equation's terms,
each from its own side. The particle set has a few particles with 40x the smoothing length
of their neighbours: their chunks (and those their supports reach) take the neighbour walk,
the others the vectorised fixed-offset pass, and the walk's stopping rule is tested where
one side's support is much wider.
"""

import numba
import numpy as np
import pytest

from numba import njit

from slabsph.neighbours import support_reach, supports_in_order
from slabsph.physics.hydro import SWEEP_CHUNK, _offset_range, force_kernel
from tests.helpers.analytic import m4_dwdr

BETA_OVER_ALPHA = 2.0
EPS = 0.01


def _reference(z, v, m, h, rho, c, alpha, p_force, p_gas):
    n = z.shape[0]
    acc, dudt, mu_max = np.zeros(n), np.zeros(n), np.zeros(n)
    for i in range(n):
        for j in range(n):
            dz = z[i] - z[j]
            r = abs(dz)
            if j == i or r >= 2.0 * max(h[i], h[j]):
                continue
            s = np.sign(dz)
            fi, fj = m4_dwdr(r, h[i]), m4_dwdr(r, h[j])
            dv = v[i] - v[j]
            hbar, cbar, rhobar = 0.5 * (h[i] + h[j]), 0.5 * (c[i] + c[j]), 0.5 * (rho[i] + rho[j])
            a_ij = 0.5 * (alpha[i] + alpha[j])
            mu = hbar * min(dv * dz, 0.0) / (dz * dz + EPS * hbar * hbar)
            visc = (-a_ij * cbar * mu + BETA_OVER_ALPHA * a_ij * mu * mu) / rhobar
            fbar = 0.5 * (fi + fj)
            acc[i] -= m[j] * s * (p_force[i] * fi + p_force[j] * fj + visc * fbar)
            dudt[i] += m[j] * s * dv * (p_gas[i] * fi + 0.5 * visc * fbar)
            mu_max[i] = max(mu_max[i], -mu)
    return acc, dudt, mu_max


def _particles(n, seed=3, wide=True):
    rng = np.random.default_rng(seed)
    z = np.sort(np.arange(n) + rng.uniform(-0.3, 0.3, n))
    h = 1.2 * (1.0 + 0.3 * np.sin(z / 50.0))
    for k in (SWEEP_CHUNK - 3, 2 * SWEEP_CHUNK + 1, n - 5) if wide else ():
        h[k] *= 40.0          # wide supports across chunk ends
    v = rng.normal(0.0, 0.3, n)
    m = 1.0 + 0.1 * rng.uniform(size=n)
    rho = 1.0 + 0.2 * rng.uniform(size=n)
    c = 1.0 + 0.1 * rng.uniform(size=n)
    alpha = rng.uniform(0.1, 1.0, n)
    p_force = rng.uniform(0.5, 1.5, n)
    p_gas = rng.uniform(0.5, 1.5, n)
    return z, v, m, h, rho, c, alpha, p_force, p_gas


#: Particles at each end treated as ghosts (inputs only), as the extended arrays have them.
GHOSTS = 7


def _reaches(z, h):
    right, left = np.empty_like(z), np.empty_like(z)
    support_reach(z, h, right, left)
    return right, left


def _sweep(fields, first=GHOSTS, own_reach=False):
    z, v, m, h, rho, c, alpha, p_force, p_gas = fields
    n = z.shape[0]
    out = np.empty(n - 2 * first), np.empty(n - 2 * first), np.empty(n - 2 * first)
    reaches = (np.full(n, np.nan), np.full(n, np.nan)) if own_reach else _reaches(z, h)
    force_kernel(z, v, m, h, 1.0 / h, rho, c, alpha, p_force, p_gas, *reaches, own_reach,
                 BETA_OVER_ALPHA, EPS, first, n - first, *out)
    return out


@njit
def _chunk_widths(z, h, right, left, first, last):
    widths = []
    for i0 in range(first, last, SWEEP_CHUNK):
        widths.append(_offset_range(z, h, 0, i0, min(i0 + SWEEP_CHUNK, last), True, right, left)[2])
    return widths


@pytest.fixture(scope="module")
def fields():
    return _particles(6 * SWEEP_CHUNK + 100)


def test_both_paths_are_exercised(fields):
    z, h = fields[0], fields[3]
    widths = _chunk_widths(z, h, *_reaches(z, h), GHOSTS, z.shape[0] - GHOSTS)
    # walks, and the vectorised pass at width 3 (where the spacing varies)
    assert {0, 3} <= set(widths), f"chunk offset widths {widths}"


def test_sweep_matches_all_pairs(fields):
    ref = _reference(*fields)
    for name, got, want in zip(("acc", "dudt", "mu_max"), _sweep(fields), ref):
        want = want[GHOSTS:-GHOSTS]
        err = float(np.max(np.abs(got - want)) / np.max(np.abs(want)))
        assert err < 1e-12, f"{name}: sweep differs from the all-pairs sum by {err:.2e}"


def test_supports_in_order_read_no_reach_arrays():
    """Without the wide supports every support's ends are in order, and the sweep told so
    reads them from ``z`` and ``h`` (its reach arrays hold NaN here): the all-pairs rates,
    and those of the sweep with the reach arrays, to the bit; with the wide supports the
    check says no."""
    smooth = _particles(6 * SWEEP_CHUNK + 100, wide=False)
    z, h = smooth[0], smooth[3]
    assert supports_in_order(z, h), "a smooth h profile has its supports' ends in order"
    assert not supports_in_order(_particles(6 * SWEEP_CHUNK + 100)[0],
                                 _particles(6 * SWEEP_CHUNK + 100)[3])
    own, arrays = _sweep(smooth, own_reach=True), _sweep(smooth)
    for name, got, want, ref in zip(("acc", "dudt", "mu_max"), own, arrays, _reference(*smooth)):
        assert np.array_equal(got, want), f"{name}: own reaches differ from the reach arrays"
        ref = ref[GHOSTS:-GHOSTS]
        err = float(np.max(np.abs(got - ref)) / np.max(np.abs(ref)))
        assert err < 1e-12, f"{name}: sweep differs from the all-pairs sum by {err:.2e}"


def test_momentum_is_conserved_to_round_off(fields):
    acc = _sweep(fields, first=0)[0]
    m = fields[2]
    total = float(abs(np.sum(m * acc)) / np.sum(m * np.abs(acc)))
    assert total < 1e-14, f"sum m a / sum m |a| = {total:.2e}"


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 Numba threads")
def test_sweep_is_the_same_on_one_and_two_threads(fields):
    results = {}
    for threads in (1, 2):
        numba.set_num_threads(threads)
        results[threads] = _sweep(fields)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    for name, a, b in zip(("acc", "dudt", "mu_max"), results[1], results[2]):
        assert np.array_equal(a, b), f"{name}: 1 and 2 threads differ"
