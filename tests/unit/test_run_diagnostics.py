"""What the run loop computes every step, against straightforward NumPy evaluations: the
``.ev`` row (:func:`slabsph.diagnostics.global_quantities`), the thermal-instability flags
(:func:`slabsph.thermal_map.criterion_flags`), the rows of the space-time map, and the
reused copy of the state (:meth:`slabsph.state.ParticleSet.copy`)."""

import numpy as np
import pytest

from slabsph.diagnostics import _SUM_CHUNK, global_quantities
from slabsph.physics.cooling import CoolingModel
from slabsph.physics.ionisation import IonisationLaw, ion_density_log_slope_at
from slabsph.state import Clock, IonSet, ParticleSet
from slabsph.thermal_map import CRITERIA, SpaceTimeMap, criterion_flags

LN10 = np.log(10.0)
#: the seed cooling of configs/seed_paper.toml (eqs. 29-30 in code units)
SEED_COOLING = CoolingModel(a0=-4.48, a1=-0.87, a2=-0.14, b0=3.07, b1=-0.11, b2=-0.13,
                            rho_ref=2.24e-4, T_ref=10.0, gamma_cr=1.1e-3, ad_heating=True)


def _particles(n, seed=0):
    rng = np.random.default_rng(seed)
    ps = ParticleSet(n)
    for name in ("m", "u", "rho", "alpha", "h", "heat_ad"):
        getattr(ps, name)[:] = rng.uniform(0.5, 2.0, size=n)
    ps.v[:] = rng.normal(size=n)
    ps.B[:] = rng.normal(size=n)
    ps.z[:] = np.sort(rng.uniform(-1.0, 1.0, size=n))
    return ps


@pytest.mark.parametrize("n", [1, 1000, 2 * _SUM_CHUNK + 17])
def test_ev_row_matches_numpy(n):
    ps = _particles(n)
    ions = IonSet(n)
    rng = np.random.default_rng(5)
    for name in ("m", "rho_i"):
        getattr(ions, name)[:] = rng.uniform(0.5, 2.0, size=n)
    ions.B[:] = rng.normal(size=n)
    ions.v_d[:] = rng.normal(size=n)
    clock = Clock(t=1.5, step=7, dt=0.01, e_rad=0.2, e_cr=0.1)
    for with_ions in (False, True):
        row = global_quantities(clock, ps, p_ext=0.3, ions=ions if with_ions else None)
        m, v = ps.m, ps.v
        emag = (np.sum(0.5 * (ions.m / ions.rho_i) * ions.B**2) if with_ions
                else np.sum(0.5 * m * ps.B**2 / ps.rho))
        epext = 0.3 * np.sum(m / ps.rho)
        want = {"mass": np.sum(m), "momentum": np.sum(m * v), "ekin": np.sum(0.5 * m * v**2),
                "etherm": np.sum(m * ps.u), "emag": emag, "epext": epext,
                "etot": np.sum(0.5 * m * v**2) + np.sum(m * ps.u) + emag + epext,
                "rhomax": np.max(ps.rho), "vmax": np.max(np.abs(v)), "alphamax": np.max(ps.alpha),
                "hmin": np.min(ps.h), "eheatad": np.sum(m * ps.heat_ad),
                "flux": np.sum(ions.m / ions.rho_i * ions.B) if with_ions else 0.0,
                "ionmass": np.sum(ions.m) if with_ions else 0.0,
                "vdmax": np.max(np.abs(ions.v_d)) if with_ions else 0.0}
        want["ebudget"] = want["etot"] + 0.2 - 0.1
        for key, value in want.items():
            assert row[key] == pytest.approx(value, rel=1e-12, abs=1e-14), \
                f"{key} (n = {n}, ions: {with_ions}): {row[key]!r}, NumPy {value!r}"


def test_ev_row_keeps_a_nan():
    ps = _particles(3 * _SUM_CHUNK)
    ps.rho[2 * _SUM_CHUNK + 3] = np.nan          # in the third chunk
    row = global_quantities(Clock(), ps)
    assert np.isnan(row["rhomax"]) and np.isnan(row["emag"]), row


def _numpy_flags(z, rho, T, cooling, heat_ad, law, undefined_slope):
    """The criteria of SPEC section 6 with NumPy: ``np.gradient`` along z, the slope of the
    ionisation law by a central difference in ln rho."""
    c = cooling
    x = np.log10(rho / c.rho_ref)
    beta = c.b0 + c.b1 * x + c.b2 * x * x
    lam = 10.0 ** (c.a0 + c.a1 * x + c.a2 * x * x) * (T / c.T_ref) ** beta
    drho = np.gradient(rho, z)
    dnet = np.gradient(lam - c.gamma_cr - heat_ad, z)
    small = np.abs(drho) <= undefined_slope * np.max(np.abs(drho))
    profile = np.where(small, -1, (dnet / np.where(drho == 0, 1.0, drho) > 0).astype(int))
    dlam = lam * (LN10 * (c.a1 + 2 * c.a2 * x) + np.log(T / c.T_ref) * (c.b1 + 2 * c.b2 * x)) / (LN10 * rho)
    eps = 1e-6
    dlaw = (np.log(law(rho * (1 + eps))) - np.log(law(rho * (1 - eps)))) / (2 * eps * rho)
    domega_drho = dlam + heat_ad * (dlaw + 2.0 / rho)
    domega_dT = beta * lam / T
    return {"profile": profile, "isothermal_local": (domega_drho > 0).astype(int),
            "field_isobaric": (domega_drho - T / rho * domega_dT > 0).astype(int),
            "isochoric": (domega_dT < 0).astype(int)}


def test_instability_flags_match_numpy():
    """A sech^2-like profile with a warm-cold temperature contrast and strong ambipolar
    heating, so that every criterion takes both values."""
    rng = np.random.default_rng(3)
    n = 2001
    z = np.sort(rng.uniform(-90.0, 90.0, size=n))
    rho = 2.24e-4 / np.cosh(z / 10.0) ** 2 * (1 + 1e-4 * rng.normal(size=n))
    T = 10.0 + 90.0 * np.exp(-(z / 40.0) ** 2) + rng.uniform(0, 2, size=n)
    heat_ad = 2e-2 * np.exp(-(z / 50.0) ** 2) * rng.uniform(0.0, 1.0, size=n)
    law = IonisationLaw(0, 1.8e-9, 3.5e-17, 0.0, 0.0)
    got = criterion_flags(z, rho, T, SEED_COOLING, heat_ad, law, undefined_slope=0.05)
    want = _numpy_flags(z, rho, T, SEED_COOLING, heat_ad, law, 0.05)
    for crit in CRITERIA:
        values = set(np.unique(want[crit]))
        assert len(values) >= 2, f"{crit}: the test profile gives only {values}"
        wrong = np.flatnonzero(got[crit] != want[crit])
        assert wrong.size == 0, f"{crit}: {wrong.size} of {n} flags differ, at z = {z[wrong][:5]}"


@pytest.mark.parametrize("law", [IonisationLaw(0, 1.8e-9, 3.5e-17, 0.0, 0.0),
                                 IonisationLaw(1, 0.0, 0.0, 3e-8, 0.0),
                                 IonisationLaw(2, 0.0, 0.0, 3e-8, 0.7)])
def test_ionisation_log_slope_matches_a_central_difference(law):
    from numba import njit

    slope = njit(lambda r, p: ion_density_log_slope_at(r, p))
    for rho in (1e-8, 3e-7, 2.24e-4, 1.0):
        eps = 1e-5
        want = (np.log(law(np.array([rho * (1 + eps)]))[0])
                - np.log(law(np.array([rho * (1 - eps)]))[0])) / (2 * eps * rho)
        got = slope(rho, law.params)
        assert got == pytest.approx(want, rel=1e-8, abs=1e-12 / rho), \
            f"d ln rho_i/d rho at rho = {rho}: {got}, central difference {want}"


def test_map_rows_match_histograms():
    rng = np.random.default_rng(4)
    edges = np.linspace(-1.0, 1.0, 41)
    z = np.sort(rng.uniform(-1.2, 1.2, size=3000))            # some beyond the end bins
    flags = {c: rng.integers(-1, 2, size=z.size).astype(np.int8) for c in CRITERIA}
    flags["isochoric"][np.abs(z) < 0.3] = -1                   # bins with no defined flag
    tmap = SpaceTimeMap(CRITERIA, edges)
    tmap.add(0.5, z, flags)
    tmap.add(0.5, z, flags)                                    # the same time: not added
    assert tmap.times == [0.5]
    zc = np.clip(z, edges[0], edges[-1] - 1e-12)
    for c in CRITERIA:
        ok = flags[c] >= 0
        count, _ = np.histogram(zc[ok], bins=edges)
        unstable, _ = np.histogram(zc[ok & (flags[c] == 1)], bins=edges)
        with np.errstate(invalid="ignore"):
            want = np.where(count > 0, unstable / count, np.nan)
        got = tmap.rows[c][0]
        assert np.array_equal(np.isnan(got), np.isnan(want)), f"{c}: empty bins differ"
        assert np.allclose(got[~np.isnan(got)], want[~np.isnan(want)], rtol=0, atol=1e-15), \
            f"{c}: largest difference {np.nanmax(np.abs(got - want))}"


def test_state_copy_reuses_the_arrays_it_is_given():
    ps = _particles(50)
    first = ps.copy()
    again = ps.copy(into=first)
    assert again is first
    ps.z[:] += 1.0
    assert not np.array_equal(first.z, ps.z), "the copy must not share memory with the state"
    ps.copy(into=first)
    for name in ParticleSet.fields:
        assert np.array_equal(getattr(first, name), getattr(ps, name)), name
    other = ps.copy(into=_particles(20).copy())                # another size: a new copy
    assert other.n == 50 and np.array_equal(other.z, ps.z)
