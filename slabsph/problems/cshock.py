"""Steady perpendicular C-shock (SPEC section 7; Wardle 1991; Mac Low et al. 1995).

Physics
-------
A weakly ionised isothermal gas, with a transverse field frozen into the ions, meets a
shock at ``v_s``, with Alfven Mach number ``A = v_s / v_A > 1`` and sonic Mach number
``M = v_s / c_s``. The (massless) ions carry the field ahead of the neutrals: the field
is compressed in a magnetic precursor and the ion-neutral drag decelerates the neutrals
smoothly to the downstream state, with no viscous jump as long as the neutral flow stays
supersonic (``D < M``): a C-type shock (Draine 1980; Wardle 1991, MNRAS 250, 523;
Mac Low, Norman, Konigl & Wardle 1995, ApJ 442, 726). In the shock frame, with
``D = rho/rho0``, ``b = B/B0``, ``xi = x/L`` and ``L = v_A / (gamma_AD rho_i0)``,
conservation of mass, flux and total momentum give
``b^2 = 1 + 2 A^2 (D-1)(1/D - 1/M^2)``, and the neutral momentum equation with the
drag gives ``dD/dxi = (rho_i/rho_i0) (b - D) / (A b (1/D^2 - 1/M^2))``
(``rho_i/rho_i0 = D^nu`` for ``rho_i = C rho^nu``). Downstream the fluids comove,
``b = D = D2`` with ``D2^2 + (1 + 2A^2/M^2) D2 - 2A^2 = 0`` (``D2 = 6.5794`` for
``A = 5``, ``M = 50``).

Set-up (lab frame = frame of the downstream gas)
------------------------------------------------
``[cshock] rho0``, ``alfven_mach`` (A), ``sonic_mach`` (M) and ``[eos] sound_speed``
(c_s) give ``v_s = M c_s``, ``v_A = v_s / A``, ``B0 = v_A sqrt(mu0 rho0)``, and the
ionisation law with ``[ambipolar] gamma_ad`` gives ``L``. The downstream gas is at rest
against a reflecting wall at ``zmin``; the shock moves away from it (towards +z) at
``u_sh = v_s / D2`` and the upstream gas arrives at ``-v0``, ``v0 = v_s (1 - 1/D2)``.

The particles start on the steady profile itself: ``D(z)`` from a 4th-order Runge-Kutta
integration of the ODE above (for the configured ionisation law), its midpoint
``D = (1 + D2)/2`` at ``z_s0 = zmin + SHOCK_OFFSET_L * L``, upstream ``D = 1`` and
downstream ``D = D2``; the lab velocity from the constant shock-frame mass flux,
``v = u_sh - v_s / D``; the field from the momentum integral ``b(D)``. The run then
tests that the two-fluid SPH holds this structure, moves it at ``u_sh`` and keeps the
downstream state (the verification test compares it with an independent integration of
the ODE, ``tests/helpers/analytic.py``, after about one flow time of the gas through
the shock, 30 ``L/v_s``, or six ion-neutral coupling times ``L/v_A``). The test is decisive: with a 25% error in the
drag coefficient, within 30 ``L/v_s`` the downstream density falls 9% short, the
profile is 5-10% (L1) off the reference and the structure is 10% unsteady.

Why not the classical start (uniform upstream flow slammed into the bare wall, or a
smoothed Rankine-Hugoniot jump)? With M = 50 the neutrals first make a gas-dynamic
J-shock, compressed ~(v0/c_s)^2 ~ 1800 times before the field spreads ahead of them.
In cold gas with a uniform field nothing but the tiny thermal pressure restores a
neutral density perturbation at rest, so every transient of the shock's formation stays
imprinted in the downstream gas (tried: a tanh jump of width 2 L leaves a 2.7x density
spike, 4 L a 40% hole, a 1.4x stretched steady profile a ~15% L1 error after 30 L/v_s).
Waiting for a clean downstream layer several L thick costs ~100 L/v_s of explicit
ambipolar-diffusion-limited steps, far beyond a test budget.

The far end: with reflect ghosts at ``zmax``, gas moving away from the wall would open a
vacuum gap (a free SPH edge, and ions with no neutral neighbours). The upstream velocity
is therefore brought smoothly to rest (a C1 ramp) over the last ``RAMP_LENGTH_L * L`` of
the domain. The ramp expands, and its rarefaction runs back into the upstream at about
``v0 + v_A`` in the lab, its head smeared ahead by ambipolar diffusion
(:func:`rarefaction_front`); ``setup`` rejects (ValueError) a domain too short for it to
stay ``PRECURSOR_L * L`` ahead of the shock midpoint until ``t_end``.

Particles: equal-mass neutrals at the equal-mass points of ``D(z)``; ions at the equal
shares of ``int b^q dz`` (``q = ION_SPACING_EXPONENT``), each carrying the flux of its
spacing, ``phi = B dz``, with its mass from the ionisation law at the local neutral density
(the two-fluid step then sets them by eq. 5). ``q = 1`` (equal fluxes, the steady state's own ion
distribution) leaves the precursor foot, where b ~ 1, resolved by the fewest ions; the
ion drift there is then 10-15% off the steady one at t = 0, and the start-up transient it
launches is frozen into the cold neutrals. ``q = 1/2`` halves the foot's ion spacing for
the same number of ions.
"""

from __future__ import annotations

import numpy as np

#: Initial midpoint of the shock above the wall, in units of L.
SHOCK_OFFSET_L = 10.0
#: Length of the velocity ramp at zmax, in units of L.
RAMP_LENGTH_L = 10.0
#: Room kept between the shock midpoint and the far-end rarefaction, in units of L (for
#: A = 5, M = 50 the steady precursor has D - 1 < 1e-5 (D2 - 1) beyond 8 L ahead).
PRECURSOR_L = 8.0
#: The rarefaction's head spreads ahead of its fast-wave front by this many diffusion
#: lengths sqrt(eta_AD t), eta_AD = v_A L upstream (the ions decouple on scales < L).
_DIFFUSION_LENGTHS = 3.0
#: Initial ion spacing ~ b^-q (q = 1: equal fluxes). 0.5 resolves the precursor foot
#: (b ~ 1) about twice as finely as equal fluxes for the same number of ions, and keeps
#: the ions >= 2 neutral spacings apart in the shock at the start (n_ion = n_neutral / 4).
ION_SPACING_EXPONENT = 0.5
#: Step of the Runge-Kutta integration of the steady profile, in units of L.
_RK_STEP = 0.005
#: The integration starts and stops this fraction of (D2 - 1) from the fixed points.
_RK_TOL = 1e-7


def downstream_compression(A: float, M: float) -> float:
    """``D2``: the positive root of ``D^2 + (1 + 2A^2/M^2) D - 2A^2 = 0``."""
    c1 = 1.0 + 2.0 * A * A / (M * M)
    return 4.0 * A * A / (c1 + np.sqrt(c1 * c1 + 8.0 * A * A))


def field_of_density(D, A: float, M: float):
    """Momentum integral ``b(D) = sqrt(1 + 2 A^2 (D-1)(1/D - 1/M^2))``."""
    return np.sqrt(1.0 + 2.0 * A * A * (D - 1.0) * (1.0 / D - 1.0 / (M * M)))


def steady_profile(A: float, M: float, ion_ratio, dxi: float = _RK_STEP, tol: float = _RK_TOL):
    """Steady C-shock ``(xi, D)`` on a uniform grid, ``xi = 0`` where ``D = (1 + D2)/2``.

    Classical RK4 of ``dD/dxi`` from ``D = 1 + tol (D2 - 1)`` until ``D2 - tol (D2 - 1)``
    (both ends are fixed points, approached exponentially). ``ion_ratio(D)`` is
    ``rho_i(D rho0) / rho_i0`` (``D**nu`` for the power laws).
    """
    D2 = downstream_compression(A, M)
    if D2 >= M:
        raise ValueError(f"A = {A:g}, M = {M:g}: the neutral flow turns subsonic inside the shock "
                         f"(D2 = {D2:.4g} >= M), a J-front forms and there is no smooth C-shock")
    D2m = -(1.0 + 2.0 * A * A / (M * M)) - D2

    def rhs(D):
        b = field_of_density(D, A, M)
        # b - D without cancellation: b^2 - D^2 = -(D - 1)(D - D2)(D - D2m) / D
        b_minus_D = -(D - 1.0) * (D - D2) * (D - D2m) / (D * (b + D))
        return ion_ratio(D) * b_minus_D / (A * b * (1.0 / D**2 - 1.0 / M**2))

    D = 1.0 + tol * (D2 - 1.0)
    D_end = D2 - tol * (D2 - 1.0)
    out = [D]
    while D < D_end:
        k1 = rhs(D)
        k2 = rhs(D + 0.5 * dxi * k1)
        k3 = rhs(D + 0.5 * dxi * k2)
        k4 = rhs(D + dxi * k3)
        D = D + dxi * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
        out.append(D)
        if len(out) > 10_000_000:  # pragma: no cover - the fixed point is always reached
            raise RuntimeError("the steady C-shock integration did not reach D2")
    D_s = np.array(out)
    xi = dxi * np.arange(D_s.size)
    return xi - np.interp(0.5 * (1.0 + D2), D_s, xi), D_s


def parameters(cfg) -> dict:
    """Derived numbers of the configured shock (code units), and its steady profile."""
    from ..physics.ionisation import IonisationLaw

    prm = cfg.problem
    A, M = prm.alfven_mach, prm.sonic_mach
    law = IonisationLaw.from_config(cfg.ionisation)
    rho_i0 = float(law(np.array([prm.rho0]))[0])
    vs = M * cfg.eos.sound_speed
    va = vs / A
    D2 = downstream_compression(A, M)
    L = va / (cfg.ambipolar.gamma_ad * rho_i0)
    xi, D = steady_profile(A, M, lambda d: float(law(np.array([d * prm.rho0]))[0]) / rho_i0)
    return {"A": A, "M": M, "c_s": cfg.eos.sound_speed, "v_s": vs, "v_A": va,
            "B0": va * np.sqrt(prm.rho0), "rho0": prm.rho0, "rho_i0": rho_i0, "D2": D2, "L": L,
            "u_shock": vs / D2, "v0": vs * (1.0 - 1.0 / D2),
            "z_shock0": cfg.boundary.zmin + SHOCK_OFFSET_L * L,
            "z_ramp": cfg.boundary.zmax - RAMP_LENGTH_L * L, "xi": xi, "D": D}


def shock_position(par, t: float) -> float:
    """Midpoint of the steady shock at time ``t`` (it moves at ``u_sh``)."""
    return par["z_shock0"] + par["u_shock"] * t


def rarefaction_front(par, t: float) -> float:
    """Lowest z the far-end rarefaction can have disturbed by time ``t``.

    Its head moves into the upstream at the fast speed ``sqrt(v_A^2 + c_s^2)`` relative
    to the gas (``-v0`` in the lab), preceded by the ambipolar diffusion of the field.
    """
    v_fast = np.hypot(par["v_A"], par["c_s"])
    spread = _DIFFUSION_LENGTHS * np.sqrt(par["v_A"] * par["L"] * t)
    return par["z_ramp"] - (par["v0"] + v_fast) * t - spread


def profiles(par, z):
    """Initial ``D, b, v`` at positions ``z``."""
    xi = -(np.asarray(z, dtype=float) - par["z_shock0"]) / par["L"]   # upstream is +z
    D = np.interp(xi, par["xi"], par["D"], left=1.0, right=par["D2"])
    b = field_of_density(D, par["A"], par["M"])
    v = par["u_shock"] - par["v_s"] / D
    s = np.clip((z - par["z_ramp"]) / (RAMP_LENGTH_L * par["L"]), 0.0, 1.0)
    return D, b, v * (1.0 - s * s * (3.0 - 2.0 * s))


def _equal_share_points(zgrid, density, n):
    """``n`` points at the centres of equal shares of ``int density dz``, and the total."""
    cum = np.concatenate(([0.0], np.cumsum(0.5 * (density[1:] + density[:-1]) * np.diff(zgrid))))
    return np.interp((np.arange(n) + 0.5) * cum[-1] / n, cum, zgrid), cum[-1]


def setup(cfg, eos) -> dict:
    from ..physics.ionisation import IonisationLaw

    if cfg.boundary.kind != "reflect":
        raise ValueError("the cshock problem needs [boundary] kind = 'reflect' (a wall at zmin)")
    par = parameters(cfg)
    zmin, zmax = cfg.boundary.zmin, cfg.boundary.zmax
    L, t_end = par["L"], cfg.run.t_end
    # the ramp's rarefaction must stay ahead of the precursor until t_end
    front = rarefaction_front(par, t_end)
    need = shock_position(par, t_end) + PRECURSOR_L * L
    if front < need:
        raise ValueError(
            f"[boundary] zmax = {zmax:g} is too small for t_end = {t_end:g}: the far-end "
            f"rarefaction reaches z = {front:.4g} < {need:.4g} (shock + precursor); "
            f"need zmax >= {zmax + need - front:.4g} (L = {L:.4g})")

    n, ni = cfg.particles.n_neutral, cfg.particles.n_ion
    zgrid = np.linspace(zmin, zmax, 200_001)
    D, b, _ = profiles(par, zgrid)
    z, mass = _equal_share_points(zgrid, par["rho0"] * D, n)
    _, _, v = profiles(par, z)
    h = cfg.particles.eta * (mass / n) / (par["rho0"] * np.interp(z, zgrid, D))

    weight = b**ION_SPACING_EXPONENT
    zi, total = _equal_share_points(zgrid, weight, ni)
    b_i = np.interp(zi, zgrid, b)
    dzi = (total / ni) / b_i**ION_SPACING_EXPONENT     # local ion spacing
    B_i = par["B0"] * b_i
    law = IonisationLaw.from_config(cfg.ionisation)
    ions = {"z": zi, "phi": B_i * dzi, "m": law(par["rho0"] * np.interp(zi, zgrid, D)) * dzi,
            "B": B_i, "h": cfg.particles.eta * dzi}
    u = np.full(n, eos.cs2_iso / (eos.gamma - 1.0))
    return {"z": z, "v": v, "m": np.full(n, mass / n), "u": u, "h": h, "ions": ions}
