"""Particle arrays of one species, and the simulation clock."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Per-particle arrays of the neutral species: the evolved state first, then what
#: the derivative evaluation fills in. All are kept in the same (z-sorted) order.
NEUTRAL_FIELDS = (
    # evolved state
    "z", "v", "m", "u", "h", "alpha", "divv_old", "ids",
    # magnetic flux per unit mass, B / rho (constant per particle in the ideal-MHD limit)
    "b_per_rho",
    # leapfrog half-step values
    "v_half", "u_half",
    # derived by the derivative evaluation
    "rho", "omega", "p", "c", "divv", "acc", "dudt", "mu_max", "h_iter",
    "B", "grav",
)

_INT_FIELDS = {"ids": np.int64, "h_iter": np.int64}


class ParticleSet:
    """Structure of arrays for one particle species (neutrals)."""

    fields = NEUTRAL_FIELDS

    def __init__(self, n: int):
        for name in self.fields:
            setattr(self, name, np.zeros(n, dtype=_INT_FIELDS.get(name, np.float64)))

    @classmethod
    def from_arrays(cls, **arrays) -> "ParticleSet":
        n = len(arrays["z"])
        ps = cls(n)
        for name, values in arrays.items():
            if name not in cls.fields:
                raise KeyError(f"unknown particle field {name!r}")
            getattr(ps, name)[:] = values
        return ps

    @property
    def n(self) -> int:
        return self.z.shape[0]

    def permute(self, order: np.ndarray) -> None:
        """Reorder every array by ``order`` (e.g. to keep the particles sorted by z)."""
        for name in self.fields:
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[order]))

    def sort_by_position(self) -> None:
        """Sort by z; nearly sorted input costs O(N) with the stable (Timsort) sort."""
        if np.any(self.z[1:] < self.z[:-1]):
            self.permute(np.argsort(self.z, kind="stable"))

    def copy(self) -> "ParticleSet":
        new = ParticleSet.__new__(ParticleSet)
        for name in self.fields:
            setattr(new, name, getattr(self, name).copy())
        return new


@dataclass
class Clock:
    """Simulation time, step counter and the current time step."""

    t: float = 0.0
    step: int = 0
    dt: float = 0.0
