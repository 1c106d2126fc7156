"""The ion drift, induction and summation-density sums (``ambipolar.drift_kernel``,
``induction_kernel``, ``gather_sum``) against direct sums over all pairs.

The reference is written from the docstrings' equations, independently of the kernels:
for every ion it loops over all others, keeps the pairs with ``|z_ab| < 2 max(h_a, h_b)``
and adds eq. (10)'s (or eq. (7)'s) magnetic and viscous terms, the viscous self
coefficient, the gradient's first moment and eq. (14)'s induction sum, with the
symmetrised M4 gradient and Monaghan's viscosity (eqs. 8-9). The ion set has two ions with
25x wider smoothing lengths: their chunks take the range sums, the others the vectorised
fixed-offset pass.
"""

import numpy as np
import pytest

from slabsph.neighbours import pair_ranges
from slabsph.physics.ambipolar import drift_kernel, gather_sum, induction_kernel
from slabsph.physics.hydro import SWEEP_CHUNK
from tests.helpers.analytic import m4_dwdr, m4_w

ALPHA, BETA, EPS = 1.0, 2.0, 0.01


def _ions(n=4 * SWEEP_CHUNK + 3, seed=11):
    rng = np.random.default_rng(seed)
    z = np.sort(np.arange(n) + rng.uniform(-0.2, 0.2, n))
    h = 1.2 * (1.0 + 0.05 * np.sin(z / 30.0))
    h[[SWEEP_CHUNK + 10, 3 * SWEEP_CHUNK - 4]] *= 25.0
    m = 1.0 + 0.2 * rng.uniform(size=n)
    rho = 1.0 + 0.3 * rng.uniform(size=n)
    B = 1.0 + 0.5 * np.cos(z / 17.0)
    v = rng.normal(0.0, 0.5, n)
    c = 1.0 + 0.1 * rng.uniform(size=n)
    return z, h, m, rho, B, v, c


def _reference(z, h, m, rho, B, v, c, form, correct):
    n = z.shape[0]
    vol = m / rho
    out = {k: np.zeros(n) for k in ("mag", "visc", "diag", "dbdt")}
    for a in range(n):
        mag = visc = diag = moment = ind = 0.0
        for b in range(n):
            dz = z[a] - z[b]
            r = abs(dz)
            if b == a or r >= 2.0 * max(h[a], h[b]):
                continue
            dw = 0.5 * (m4_dwdr(r, h[a]) + m4_dwdr(r, h[b])) * np.sign(dz)
            hbar, cbar, rhobar = 0.5 * (h[a] + h[b]), 0.5 * (c[a] + c[b]), 0.5 * (rho[a] + rho[b])
            dv = v[a] - v[b]
            denom = dz * dz + EPS * hbar * hbar
            mu = hbar * dv * dz / denom if dv * dz < 0.0 else 0.0
            pi = (-ALPHA * cbar * mu + BETA * mu * mu) / rhobar
            # d Pi / d v_a: d mu / d v_a = hbar dz / denom (approaching pairs only)
            dpi = (-ALPHA * cbar + 2.0 * BETA * mu) / rhobar * hbar * dz / denom if dv * dz < 0.0 else 0.0
            moment -= vol[b] * dz * dw
            ind += vol[b] * dv * dw
            if form == 10:
                mag += vol[b] * (B[b] ** 2 - B[a] ** 2) * dw
                visc += vol[b] * pi * dw
                diag += vol[b] * dpi * dw
            else:
                mag += vol[b] * B[b] * B[a] * dw
                visc += m[b] * pi * dw
                diag += m[b] * dpi * dw
        if correct and moment > 0.0:
            mag /= moment
            ind /= moment
        if form == 10:
            out["mag"][a] = -0.5 * mag / rho[a]
            out["visc"][a], out["diag"][a] = -rho[a] * visc, rho[a] * diag
        else:
            out["mag"][a] = -mag / rho[a]
            out["visc"][a], out["diag"][a] = -visc, diag
        out["dbdt"][a] = B[a] * ind
    return out


@pytest.fixture(scope="module")
def ions():
    z, h, m, rho, B, v, c = fields = _ions()
    lo, hi = np.empty(z.shape[0], np.int64), np.empty(z.shape[0], np.int64)
    pair_ranges(z, h, z, h, lo, hi, np.empty(z.size), np.empty(z.size))
    return fields, lo, hi


def _err(got, want):
    return float(np.max(np.abs(got - want)) / np.max(np.abs(want)))


@pytest.mark.parametrize("form", [10, 7])
@pytest.mark.parametrize("correct", [True, False])
def test_drift_sums_match_all_pairs(ions, form, correct):
    (z, h, m, rho, B, v, c), lo, hi = ions
    n = z.shape[0]
    ref = _reference(z, h, m, rho, B, v, c, form, correct)
    mag, visc, diag = np.zeros(n), np.zeros(n), np.zeros(n)
    args = (z, h, 1.0 / h, m / rho, m, rho, B, v, c, lo, hi, 0, n, form)
    drift_kernel(*args, 0.0, 0.0, EPS, correct, True, mag, visc, diag)       # magnetic pass
    err = _err(mag, ref["mag"])
    assert err < 1e-12, f"magnetic drift force differs from the all-pairs sum by {err:.2e}"
    drift_kernel(*args, ALPHA, BETA, EPS, correct, False, mag, visc, diag)  # viscous pass
    for name, got in (("visc", visc), ("diag", diag)):
        err = _err(got, ref[name])
        assert err < 1e-12, f"{name} differs from the all-pairs sum by {err:.2e}"


@pytest.mark.parametrize("correct", [True, False])
def test_induction_matches_all_pairs(ions, correct):
    (z, h, m, rho, B, v, c), lo, hi = ions
    n = z.shape[0]
    ref = _reference(z, h, m, rho, B, v, c, 10, correct)
    out = np.zeros(n)
    induction_kernel(z, 1.0 / h, m / rho, B, v, lo, hi, 0, n, correct, out)
    err = _err(out, ref["dbdt"])
    assert err < 1e-12, f"induction rate differs from the all-pairs sum by {err:.2e}"


def test_summation_density_matches_all_pairs(ions):
    """Eq. (6), ``sum_b m_b W(|z_ab|, h_a)``, by ``gather_sum`` (vectorised fixed offsets
    and range sums) against the sum over all ions."""
    (z, h, m, rho, B, v, c), lo, hi = ions
    n = z.shape[0]
    want = np.array([np.sum(m * m4_w(np.abs(z[a] - z), h[a])) for a in range(n)])
    got = np.zeros(n)
    gather_sum(z, h, 0, n, m, lo, hi, got)
    err = _err(got, want)
    assert err < 1e-13, f"summation density differs from the all-pairs sum by {err:.2e}"


@pytest.mark.parametrize("npts, alternating", [(3, False), (4, False), (5, False), (4, True)])
def test_neville_is_exact_for_polynomials_of_its_degree(npts, alternating):
    """Neville interpolation through ``npts`` points reproduces a polynomial of degree
    ``npts - 1`` exactly (to round-off), at queries between and beyond the sources (the
    window shifted inwards at the ends); several chunks, and both the written-out 4-point
    pass and the general tableau. ``alternating`` queries (one between each two sources,
    as the neutrals among the ions of the seed slab) take the pass's contiguous form in the
    inner chunks."""
    from slabsph.neighbours import NO_SHIFT, start_shift
    from slabsph.physics.ambipolar import _NEVILLE_CHUNK, neville_interpolate

    rng = np.random.default_rng(npts)
    ns = 3 * _NEVILLE_CHUNK
    zs = np.sort(np.arange(ns) + rng.uniform(-0.3, 0.3, ns)) / ns
    coeffs = rng.uniform(-1.0, 1.0, npts)
    fs = np.polyval(coeffs, zs)
    zq = np.sort(rng.uniform(-0.01, 1.01, 2 * _NEVILLE_CHUNK + 31))
    if alternating:
        zq = np.concatenate([[-0.01], 0.5 * (zs[:-1] + zs[1:]), [1.01]])
    out = np.empty(zq.size)
    start = np.empty(zq.size, np.int64)
    neville_interpolate(zq, zs, fs, npts, out, start)
    if alternating:
        assert start_shift(start, _NEVILLE_CHUNK, 2 * _NEVILLE_CHUNK) != NO_SHIFT, "inner chunk not contiguous"
    err = np.max(np.abs(out - np.polyval(coeffs, zq)))
    assert err < 1e-10, f"Neville through {npts} points off by {err:.2e} on a degree-{npts - 1} polynomial"


def _check_neutrals_at_targets(zt, ht, zs, hs, m, rho, v, c, start, what):
    """:func:`neutrals_at_targets` against all-pairs sums of the symmetrised kernel (1e-12)."""
    from slabsph.physics.ambipolar import neutrals_at_targets
    from tests.helpers.analytic import m4_w

    ns = zs.size
    out = [np.empty(zt.size) for _ in range(3)]
    neutrals_at_targets(zt, ht, 0, zt.size, zs, hs, 1.0 / hs, m, m / rho, v, c, start,
                        np.empty(ns), np.empty(ns), np.empty(zt.size, np.int64),
                        np.empty(zt.size, np.int64), *out)
    r = np.abs(zt[:, None] - zs[None, :])
    w = 0.5 * (m4_w(r, ht[:, None]) + m4_w(r, hs[None, :]))
    wv = w * (m / rho)[None, :]
    want = (w @ m, (wv @ v) / wv.sum(axis=1), (wv @ c) / wv.sum(axis=1))
    for name, got, ref in zip(("rho_n", "v_n", "c_n"), out, want):
        err = np.max(np.abs(got - ref)) / np.max(np.abs(ref))
        assert err < 1e-12, f"{name} at the ions off by {err:.2e} ({what})"


@pytest.mark.parametrize("clustered, alternating", [(False, False), (True, False), (False, True)])
def test_neutrals_at_targets_against_all_pairs(clustered, alternating):
    """Density, velocity and sound speed of the neutrals at the ions against all-pairs sums
    of the symmetrised kernel: on jittered lattices of the same spacing the chunks take the
    fixed-window pass (checked), and a 3x denser stretch sends some chunks through the
    searched pair ranges. With ``alternating`` ions and neutrals (each ion's first neutral
    on its right one place further along, as in the seed slab) the pass runs over the ions
    with contiguous loads."""
    from slabsph.neighbours import NO_SHIFT, start_shift, support_reach, window_run
    from slabsph.physics.ambipolar import TARGET_WINDOW, _TARGET_CHUNK

    rng = np.random.default_rng(17 + clustered)
    ns = 3 * _TARGET_CHUNK
    spacing = np.ones(ns)
    if clustered:
        spacing[ns // 3:ns // 2] = 0.3
    zs = np.cumsum(spacing) + 0.2 * spacing * rng.uniform(-0.5, 0.5, ns)
    hs = 1.2 * spacing * rng.uniform(0.97, 1.03, ns)
    zt = np.sort(rng.uniform(zs[3], zs[-4], ns - 20))
    if alternating:
        zt = 0.5 * (zs[5:-5] + zs[6:-4]) + 0.05 * rng.uniform(-1.0, 1.0, ns - 10)
    ht = np.interp(zt, zs, hs) * rng.uniform(0.97, 1.03, zt.size)
    m = rng.uniform(0.8, 1.2, ns)
    rho = rng.uniform(0.9, 1.1, ns)
    v = np.sin(zs / 40.0)
    c = 1.0 + 0.2 * np.cos(zs / 25.0)
    start = np.searchsorted(zs, zt, side="left")
    _check_neutrals_at_targets(zt, ht, zs, hs, m, rho, v, c, start,
                               f"clustered={clustered}, alternating={alternating}")
    right, left = np.empty(ns), np.empty(ns)
    support_reach(zs, hs, right, left)
    chunks = [(t0, min(t0 + _TARGET_CHUNK, zt.size)) for t0 in range(0, zt.size, _TARGET_CHUNK)]
    fits = [window_run(zt, ht, zs, right, left, start, t0, t1, TARGET_WINDOW - 1,
                       TARGET_WINDOW)[:2] == (t0, t1) for t0, t1 in chunks]
    # every chunk on the regular lattice; around the denser stretch some chunks but not all
    assert (any(fits) and not all(fits)) if clustered else all(fits), fits
    shifted = [start_shift(start, t0, t1) != NO_SHIFT for t0, t1 in chunks]
    assert all(shifted) if alternating else not any(shifted), shifted


def test_neutrals_at_targets_at_free_ends_against_all_pairs():
    """Targets out to the ends of the sources (the ions of a free slab): the end chunks sum
    the fixed window for all but their outer targets (:func:`slabsph.neighbours.window_run`,
    checked), which search their ranges; all against all-pairs sums."""
    from slabsph.neighbours import support_reach, window_run
    from slabsph.physics.ambipolar import TARGET_WINDOW, _TARGET_CHUNK

    rng = np.random.default_rng(23)
    ns = 3 * _TARGET_CHUNK
    zs = np.arange(ns) + 0.2 * rng.uniform(-0.5, 0.5, ns)
    hs = 1.2 * rng.uniform(0.97, 1.03, ns)
    zt = np.sort(rng.uniform(zs[0] - 0.3, zs[-1] + 0.3, ns))
    ht = 1.2 * rng.uniform(0.97, 1.03, zt.size)
    m, rho = rng.uniform(0.8, 1.2, ns), rng.uniform(0.9, 1.1, ns)
    v, c = np.sin(zs / 40.0), 1.0 + 0.2 * np.cos(zs / 25.0)
    start = np.searchsorted(zs, zt, side="left")
    _check_neutrals_at_targets(zt, ht, zs, hs, m, rho, v, c, start, "free ends")
    right, left = np.empty(ns), np.empty(ns)
    support_reach(zs, hs, right, left)
    first, last = (window_run(zt, ht, zs, right, left, start, t0, t0 + _TARGET_CHUNK,
                              TARGET_WINDOW - 1, TARGET_WINDOW)
                   for t0 in (0, zt.size - _TARGET_CHUNK))
    assert first[2] > 0 and 0 < first[0] and first[1] == _TARGET_CHUNK, f"first chunk's run {first}"
    assert last[2] > 0 and last[1] < zt.size, f"last chunk's run {last}"


def test_neutral_window_pass_vectorises():
    """The window pass of the neutral state at the ions is written so that LLVM vectorises
    its loop over the 8 sources (the reason for its form): compiled afresh with the same
    options, its IR holds vectors of doubles."""
    import re

    from numba import njit

    from slabsph.physics.ambipolar import _neutral_window_pass

    options = {k: v for k, v in _neutral_window_pass.targetoptions.items()
               if k not in ("cache", "nopython")}
    fresh = njit(**options)(_neutral_window_pass.py_func)
    n = 64
    x = np.linspace(0.0, 1.0, n)
    start = np.clip(np.arange(n), 4, n - 4)
    out = [np.empty(n) for _ in range(3)]
    fresh(x, x, 8, n - 8, x, x, x, x, x, x, start, *out)
    vectors = set(re.findall(r"<\d+ x double>", "".join(fresh.inspect_llvm().values())))
    assert vectors, "the window pass no longer vectorises"
