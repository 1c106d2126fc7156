"""Particle arrays of one species, and the simulation clock."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import arrays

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
    # two-fluid coupling: h for ion neighbours and its rate of change (the next step's guess),
    # ion density (eq. 4), drift interpolated from the ions, drag acceleration (eq. 11),
    # ambipolar heating rate (eq. 28)
    "h_x", "h_x_rate", "rho_i", "v_d", "a_drag", "heat_ad",
    # energy source terms per unit mass: cooling Lambda (T/10K)^beta, cosmic-ray heating,
    # and the exponent beta(rho) of the cooling law (eq. 30)
    "cool", "heat_cr", "cool_beta",
)

#: Per-particle arrays of the ions (massless in the dynamics: no inertia, eq. 13).
ION_FIELDS = (
    # evolved state: position, mass (updated by eq. 5), magnetic flux carried, B (eq14 mode)
    "z", "m", "phi", "B", "ids",
    # derived: h for ions and for neutrals (and the rate of change of the latter, the next
    # step's guess), densities, velocities, drift, induction rate
    "h", "h_x", "h_x_rate", "rho_n", "rho_i", "rho_sum", "v", "v_n", "c", "v_d", "dBdt", "bared",
    # start-of-step rates for the trapezoidal (second-order) correction of the ion update
    "v_start", "dBdt_start",
)

_INT_FIELDS = {"ids": np.int64, "h_iter": np.int64, "bared": np.int64}


class ParticleSet:
    """Structure of arrays for one particle species (the neutrals; see :class:`IonSet`)."""

    fields = NEUTRAL_FIELDS

    def __init__(self, n: int):
        for name in self.fields:
            setattr(self, name, arrays.zeros(n, dtype=_INT_FIELDS.get(name, np.float64)))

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
        """Reorder every array by ``order`` (e.g. to keep the particles sorted by z), in place
        (the arrays keep their staggered addresses, :mod:`slabsph.arrays`)."""
        for name in self.fields:
            a = getattr(self, name)
            a[:] = a[order]

    def sort_by_position(self, in_order: bool | None = None) -> None:
        """Sort by z; nearly sorted input costs O(N) with the stable (Timsort) sort.
        ``in_order``: whether z is known to be sorted already (None: check)."""
        if in_order is None:
            in_order = arrays.is_sorted(self.z)
        if not in_order:
            self.permute(np.argsort(self.z, kind="stable"))

    def copy(self, into: "ParticleSet | None" = None) -> "ParticleSet":
        """A copy of every array; ``into`` (a set of the same type and size, say the copy of
        the step before) is overwritten and returned instead of allocating a new set."""
        if into is None or type(into) is not type(self) or into.n != self.n:
            into = type(self).__new__(type(self))
            for name in self.fields:
                setattr(into, name, arrays.copy(getattr(self, name)))
            return into
        for name in self.fields:
            np.copyto(getattr(into, name), getattr(self, name))
        return into


class IonSet(ParticleSet):
    """Structure of arrays for the ions."""

    fields = ION_FIELDS


@dataclass
class Clock:
    """Simulation time, step counter and the current time step."""

    t: float = 0.0
    step: int = 0
    dt: float = 0.0
    #: cumulative energies per unit area: radiated, cosmic-ray heating, ambipolar heating
    e_rad: float = 0.0
    e_cr: float = 0.0
    e_ad: float = 0.0
