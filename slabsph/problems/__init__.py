"""Initial conditions, one module per problem (SPEC section 7).

Each module exposes ``setup(cfg, eos) -> dict`` of neutral arrays ``z, v, m, u`` and an
initial smoothing-length guess ``h``; the density and h are then solved by the SPH core.
"""

from __future__ import annotations

from . import ad_diffusion, ad_wave, cooling_box, cshock, jeans, slab, sod, soundwave, thermal_instability

_SETUPS = {
    "sod": sod.setup,
    "soundwave": soundwave.setup,
    "slab": slab.setup,
    "jeans": jeans.setup,
    "ad_diffusion": ad_diffusion.setup,
    "ad_wave": ad_wave.setup,
    "cshock": cshock.setup,
    "cooling_box": cooling_box.setup,
    "thermal_instability": thermal_instability.setup,
}


def initial_conditions(cfg, eos) -> dict:
    """Arrays of the neutral particles for the configured problem."""
    return _SETUPS[cfg.run.problem](cfg, eos)


def heating_override(cfg, eos):
    """Problem-imposed cosmic-ray heating (thermal equilibrium set-ups), else None."""
    if cfg.run.problem == "thermal_instability":
        return thermal_instability.equilibrium_heating(cfg, eos)
    return None
