"""Steady perpendicular C-shock (SPEC section 7; Wardle 1991, Mac Low et al. 1995).

Physics
-------
A weakly ionised, isothermal gas with a transverse field frozen into the ions flows into
a shock faster than the neutral sound speed but slower than... no: faster than the
Alfven speed, ``A = v_s / v_A > 1``, with ``M = v_s / c_s``. When the ion magnetosonic
speed exceeds ``v_s`` the field "feels" the shock ahead of the neutrals: the ions are
decelerated in a magnetic precursor and drag the neutrals smoothly to the downstream
state, with no viscous jump when the neutral flow stays supersonic (``D < M``), a
C-type shock (Draine 1980; Wardle 1991, MNRAS 250, 523; Mac Low, Norman, Konigl &
Wardle 1995, ApJ 442, 726). In the shock frame, with ``D = rho/rho0``, ``b = B/B0``,
``xi = x/L`` and ``L = v_A/(gamma_AD rho_i0)``, momentum conservation gives
``b^2 = 1 + 2 A^2 (D-1)(1/D - 1/M^2)`` and the neutral momentum equation with the drag
``dD/dxi = D^nu (b - D) / (A b (1/D^2 - 1/M^2))`` for ``rho_i = rho_i0 D^nu``. The
downstream state is ``b = D = D2`` with ``D2^2 + (1 + 2A^2/M^2) D2 - 2A^2 = 0``
(``D2 = 6.5794`` for ``A = 5``, ``M = 50``).

Set-up (lab frame, the shock moving towards +z)
-------------------------------------------------
``[cshock] rho0``, ``alfven_mach`` (A), ``sonic_mach`` (M) and ``[eos] sound_speed``
(c_s) fix ``v_s = M c_s``, ``v_A = v_s / A`` and ``B0 = v_A sqrt(mu0 rho0)``. The
shock-frame flow is seen from the frame of the downstream gas, which is at rest: a
reflecting wall at ``zmin`` holds it, and the shock moves away from the wall at
``u_sh = v_s / D2``, so the upstream gas arrives at ``-v0``, ``v0 = v_s (1 - 1/D2)``.

Instead of slamming the uniform upstream flow into the bare wall (the classical way to
drive the shock, and the one suggested first), the run starts from the Rankine-Hugoniot
jump already in place, smoothed over a width unrelated to the answer:

* ``D(z) = 1 + (D2 - 1) (1 - tanh((z - z_s0)/w0)) / 2`` with ``w0 = 2 L`` (10-90 width
  ``4.39 L``, between the steady widths of ``rho_i`` constant, 5.66 L, and
  ``rho_i ~ rho^0.5``, 3.25 L: one case must broaden, the other steepen) and the midpoint
  ``z_s0 = zmin + 10 L``;
* the shock-frame mass flux is constant, ``v = u_sh - v_s / D`` (downstream at rest,
  upstream at ``-v0``), and the field follows the momentum integral ``b(D)`` above, so the
  total momentum flux is initially uniform and only the shape of the profile relaxes.

Why: a cold (M = 50) flow hitting a wall first makes a gas-dynamic J-shock with the
isothermal compression ``~(v0/c_s)^2 ~ 1800`` before the field can spread ahead of it;
that spike costs thousands of tiny (ambipolar-diffusion limited) steps and leaves a
dense layer against the wall that only slowly diffuses away. Starting from the jump with
the right end states removes that transient, keeps the wall region at rest (its mirror
ghosts then see a uniform state), and the shock still has to find its own width and
shape (the test measures it against the Wardle ODE after the relaxation, and checks
that the profile has become steady and moves at ``u_sh``).

The far end: with reflect ghosts at ``zmax`` gas moving away from the wall would open a
vacuum gap (a free SPH edge, and ions with no neutral neighbours). The upstream velocity
is therefore brought smoothly to rest (a C1 ramp) over the last ``RAMP_LENGTH_L`` * L of the
domain. The ramp expands, and its rarefaction runs back into the upstream at about
``v0 + v_A`` in the lab frame; the domain must be long enough that it stays ahead of
the shock and its precursor until ``t_end`` (checked here; a too short domain is an
error).

Particles: equal-mass neutrals at the equal-mass points of ``D(z)``; ions carry equal
fluxes ``phi`` at the equal-flux points of ``b(z)`` (so ``n_ion`` fixes the ion
resolution independently), with masses from the ionisation law.
"""

from __future__ import annotations

import numpy as np

#: Initial tanh half width of the jump, in units of L.
TANH_WIDTH_L = 2.0
#: Initial midpoint of the jump above the wall, in units of L.
SHOCK_OFFSET_L = 10.0
#: Length of the velocity ramp at zmax, in units of L.
RAMP_LENGTH_L = 10.0
#: Extent of the steady precursor ahead of the midpoint (D - 1 < 1e-3 beyond), in L.
PRECURSOR_L = 10.0


def downstream_compression(A: float, M: float) -> float:
    """``D2``: positive root of ``D^2 + (1 + 2A^2/M^2) D - 2A^2 = 0``."""
    c1 = 1.0 + 2.0 * A * A / (M * M)
    return 4.0 * A * A / (c1 + np.sqrt(c1 * c1 + 8.0 * A * A))


def field_of_density(D, A: float, M: float):
    """Momentum integral ``b(D) = sqrt(1 + 2 A^2 (D-1)(1/D - 1/M^2))``."""
    return np.sqrt(1.0 + 2.0 * A * A * (D - 1.0) * (1.0 / D - 1.0 / (M * M)))


def parameters(cfg) -> dict:
    """Derived numbers of the configured shock (all code units)."""
    from ..physics.ionisation import IonisationLaw

    prm = cfg.problem
    A, M = prm.alfven_mach, prm.sonic_mach
    cs = cfg.eos.sound_speed
    vs = M * cs
    va = vs / A
    rho_i0 = float(IonisationLaw.from_config(cfg.ionisation)(np.array([prm.rho0]))[0])
    D2 = downstream_compression(A, M)
    L = va / (cfg.ambipolar.gamma_ad * rho_i0)
    return {"A": A, "M": M, "c_s": cs, "v_s": vs, "v_A": va, "B0": va * np.sqrt(prm.rho0),
            "rho0": prm.rho0, "rho_i0": rho_i0, "D2": D2, "L": L, "u_shock": vs / D2,
            "v0": vs * (1.0 - 1.0 / D2), "z_shock0": cfg.boundary.zmin + SHOCK_OFFSET_L * L,
            "w0": TANH_WIDTH_L * L, "z_ramp": cfg.boundary.zmax - RAMP_LENGTH_L * L}


def shock_position(par, t: float) -> float:
    """Where the initial midpoint would be at time ``t`` moving at ``u_sh``."""
    return par["z_shock0"] + par["u_shock"] * t


STRETCH = 1.0
SHAPE = "ode"


def steady_profile(A, M, ion_ratio, D_tol=1e-7, dxi=0.005):
    """Steady C-shock ``(xi, D)`` by RK4 of ``dD/dxi``, ``xi = 0`` at ``D = (1 + D2)/2``.

    ``ion_ratio(D)`` is ``rho_i(D rho0) / rho_i0`` (``D^nu`` for the power laws).
    """
    D2 = downstream_compression(A, M)

    def rhs(D):
        b = field_of_density(D, A, M)
        # b - D without cancellation: b^2 - D^2 = -(D-1)(D-D2)(D-D2m)/D
        D2m = -(1.0 + 2.0 * A * A / (M * M)) - D2
        bmd = -(D - 1.0) * (D - D2) * (D - D2m) / (D * (b + D))
        return ion_ratio(D) * bmd / (A * b * (1.0 / D**2 - 1.0 / M**2))

    D = 1.0 + D_tol * (D2 - 1.0)
    out = [D]
    while D < D2 - D_tol * (D2 - 1.0):
        k1 = rhs(D)
        k2 = rhs(D + 0.5 * dxi * k1)
        k3 = rhs(D + 0.5 * dxi * k2)
        k4 = rhs(D + dxi * k3)
        D = D + dxi * (k1 + 2 * k2 + 2 * k3 + k4) / 6.0
        out.append(D)
        if len(out) > 10_000_000:  # pragma: no cover
            raise RuntimeError("steady C-shock integration did not converge")
    Ds = np.array(out)
    xi = dxi * np.arange(Ds.size)
    xi -= np.interp(0.5 * (1.0 + D2), Ds, xi)
    return xi, Ds


def _profiles(par, z):
    if SHAPE == "ode":
        xi_s, D_s = par["steady"]
        D = np.interp(-(z - par["z_shock0"]) / (STRETCH * par["L"]), xi_s, D_s, left=1.0, right=par["D2"])
        D = np.where(z - par["z_shock0"] > 0, D, D)
    else:
        D = 1.0 + 0.5 * (par["D2"] - 1.0) * (1.0 - np.tanh((z - par["z_shock0"]) / par["w0"]))
    b = field_of_density(D, par["A"], par["M"])
    v = par["u_shock"] - par["v_s"] / D
    s = np.clip((z - par["z_ramp"]) / (RAMP_LENGTH_L * par["L"]), 0.0, 1.0)
    v = v * (1.0 - s * s * (3.0 - 2.0 * s))
    return D, b, v


def _equal_share_points(zgrid, density, n):
    """``n`` points at the centres of equal shares of ``int density dz`` (and the total)."""
    cum = np.concatenate(([0.0], np.cumsum(0.5 * (density[1:] + density[:-1]) * np.diff(zgrid))))
    total = cum[-1]
    targets = (np.arange(n) + 0.5) * total / n
    return np.interp(targets, cum, zgrid), total


def setup(cfg, eos) -> dict:
    from ..physics.ionisation import IonisationLaw

    par = parameters(cfg)
    law0 = IonisationLaw.from_config(cfg.ionisation)
    par["steady"] = steady_profile(par["A"], par["M"],
                                   lambda D: law0(np.atleast_1d(D * par["rho0"]))[0] / par["rho_i0"])
    zmin, zmax = cfg.boundary.zmin, cfg.boundary.zmax
    L, t_end = par["L"], cfg.run.t_end
    if cfg.boundary.kind != "reflect":
        raise ValueError("the cshock problem needs [boundary] kind = 'reflect' (a wall at zmin)")
    # the ramp's rarefaction (at ~ v0 + v_A) must stay ahead of the shock's precursor
    front = par["z_ramp"] - (par["v0"] + par["v_A"]) * t_end
    need = shock_position(par, t_end) + PRECURSOR_L * L
    if front < need:
        raise ValueError(
            f"[boundary] zmax = {zmax:g} is too small for t_end = {t_end:g}: the far-end "
            f"rarefaction reaches z = {front:.4g} < {need:.4g} (shock + precursor); "
            f"need zmax >= {zmax + need - front:.4g} (L = {L:.4g})")
    if par["z_shock0"] + 3.0 * par["w0"] > par["z_ramp"]:
        raise ValueError(f"[boundary] zmax = {zmax:g} leaves no room for the upstream (L = {L:.4g})")

    n = cfg.particles.n_neutral
    zgrid = np.linspace(zmin, zmax, 200001)
    D, b, _ = _profiles(par, zgrid)
    z, mass = _equal_share_points(zgrid, par["rho0"] * D, n)
    _, _, v = _profiles(par, z)
    D_at = np.interp(z, zgrid, D)
    h = cfg.particles.eta * mass / n / (par["rho0"] * D_at)

    ni = cfg.particles.n_ion
    zi, flux = _equal_share_points(zgrid, par["B0"] * b, ni)
    Bi = par["B0"] * np.interp(zi, zgrid, b)
    rho_n_i = par["rho0"] * np.interp(zi, zgrid, D)
    phi = flux / ni
    dzi = phi / Bi                       # local ion spacing
    law = IonisationLaw.from_config(cfg.ionisation)
    ions = {"z": zi, "phi": np.full(ni, phi), "m": law(rho_n_i) * dzi, "B": Bi,
            "h": cfg.particles.eta * dzi}
    u = np.full(n, eos.cs2_iso / (eos.gamma - 1.0))
    return {"z": z, "v": v, "m": np.full(n, mass / n), "u": u, "h": h, "ions": ions}
