"""Time-step criteria (SPEC section 5, paper eq. 33).

``paper``: ``dt = C min_i(h_i/|v_i|, h_i/v_A,i, sqrt(h_i/|a_i|))`` with the ion Alfven speed
when ions exist. ``physical``: ``dt = C min_i(h_i / (c_s + v_A,n + |v| + 1.2 (alpha c_s +
beta mu_max)), sqrt(h_i/|a_i|))``; the viscous part is Monaghan's (1989) limit that keeps
shocks stable. Pure functions of the particle arrays.
"""

from __future__ import annotations

import numpy as np

_TINY = 1e-300


def neutral_timestep(criteria: str, courant: float, h, v, c, acc, alpha, beta_over_alpha,
                     mu_max, v_alfven=None) -> float:
    """Smallest per-particle time step of the neutrals (infinite if nothing limits it)."""
    accel = np.min(np.sqrt(h / np.maximum(np.abs(acc), _TINY)))
    if criteria == "paper":
        advect = np.min(h / np.maximum(np.abs(v), _TINY))
        return courant * min(advect, accel)
    signal = c + np.abs(v) + 1.2 * (alpha * c + beta_over_alpha * alpha * mu_max)
    if v_alfven is not None:
        signal = signal + v_alfven
    cour = np.min(h / np.maximum(signal, _TINY))
    return courant * min(cour, accel)
