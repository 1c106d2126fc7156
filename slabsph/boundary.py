"""Boundaries of the domain ``[zmin, zmax]`` (SPEC section 4).

``periodic`` and ``reflect`` are realised with ghost particles: copies of the real
particles within a layer of the given width of each end, placed as periodic images
(``z +- L``) or mirror images (``2 z_wall - z``, velocity reversed).

The free slab has no ghosts. ``extrapolate`` (the paper's boundary particles): the
particles within ``band`` smoothing lengths of each surface get their hydrodynamic
rates (pressure acceleration, du/dt, ...) by a least-squares linear fit in z to the
next ``fit_particles`` inner particles, not from SPH sums over a truncated
neighbourhood. ``pressure``: a free surface held by a constant external total
pressure ``P_ext``, subtracted in the pressure terms (see :mod:`slabsph.physics.neutral`).

The ghosts are described by three arrays over the *extended* particle list
(left ghosts, the real particles, right ghosts, in increasing ``z``): the index of the
real particle each slot copies, the sign applied to its position and velocity, and
the shift added to its position.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kernels import SUPPORT


@dataclass(frozen=True)
class GhostLayout:
    """Extended particle list: ``z_ext = sign * z[src] + shift``, ``v_ext = sign * v[src]``."""

    src: np.ndarray      #: int64, index of the real particle copied into each slot
    sign: np.ndarray     #: float64, +1 (image) or -1 (mirror)
    shift: np.ndarray    #: float64, position offset
    first: int           #: first real slot
    last: int            #: one past the last real slot
    width: float         #: ghost-layer width used

    @property
    def n_ext(self) -> int:
        return self.src.shape[0]

    def extend(self, real: np.ndarray) -> np.ndarray:
        """Scalar field of the real particles copied to every slot (density, h, ...)."""
        return real[self.src]

    def extend_position(self, z: np.ndarray) -> np.ndarray:
        return self.sign * z[self.src] + self.shift

    def extend_velocity(self, v: np.ndarray) -> np.ndarray:
        return self.sign * v[self.src]


@dataclass(frozen=True)
class Boundary:
    kind: str
    zmin: float
    zmax: float
    band: float = 4.0
    fit_particles: int = 8

    @classmethod
    def from_config(cls, bcfg) -> "Boundary":
        return cls(bcfg.kind, bcfg.zmin, bcfg.zmax, bcfg.band, bcfg.fit_particles)

    @property
    def has_ghosts(self) -> bool:
        return self.kind in ("periodic", "reflect")

    @property
    def periodic(self) -> bool:
        return self.kind == "periodic"

    @property
    def length(self) -> float:
        return self.zmax - self.zmin

    def wrap(self, z: np.ndarray) -> None:
        """Bring periodic positions back into ``[zmin, zmax)`` in place."""
        if self.kind == "periodic":
            np.subtract(z, self.zmin, out=z)
            np.mod(z, self.length, out=z)
            np.add(z, self.zmin, out=z)

    def ghosts(self, z_sorted: np.ndarray, width: float) -> GhostLayout:
        """Ghost layout for real particles sorted by ``z`` and a layer ``width``."""
        n = z_sorted.shape[0]
        if not self.has_ghosts:
            return GhostLayout(np.arange(n, dtype=np.int64), np.ones(n), np.zeros(n), 0, n, 0.0)
        if width >= self.length:
            raise ValueError(
                f"ghost layer of width {width:.4g} exceeds the domain length {self.length:.4g}: "
                "too few particles for the smoothing length")
        lo_band = np.nonzero(z_sorted < self.zmin + width)[0]
        hi_band = np.nonzero(z_sorted > self.zmax - width)[0]
        if self.kind == "periodic":
            left_src, left_sign, left_shift = hi_band, 1.0, -self.length
            right_src, right_sign, right_shift = lo_band, 1.0, self.length
        elif self.kind == "reflect":
            left_src, left_sign, left_shift = lo_band[::-1], -1.0, 2.0 * self.zmin
            right_src, right_sign, right_shift = hi_band[::-1], -1.0, 2.0 * self.zmax
        else:  # pragma: no cover - validated by the config
            raise ValueError(self.kind)
        nl, nr = left_src.shape[0], right_src.shape[0]
        src = np.concatenate([left_src, np.arange(n), right_src]).astype(np.int64)
        sign = np.concatenate([np.full(nl, left_sign), np.ones(n), np.full(nr, right_sign)])
        shift = np.concatenate([np.full(nl, left_shift), np.zeros(n), np.full(nr, right_shift)])
        return GhostLayout(src, sign, shift, nl, nl + n, width)


def band_size(depth, h, band: float) -> int:
    """Particles (counted from the surface, ``depth`` increasing) whose rates need replacing.

    A particle is in the band if it lies within ``band * h`` of the surface (the paper's
    ``4h``), or if its SPH sums see a particle whose own kernel reaches past the surface
    (a truncated density), i.e. a pair with ``|dz| < 2 max(h_i, h_j)``. With uniform h
    both rules give 4h; with h growing outwards the second one is the stricter.
    """
    truncated = depth < SUPPORT * h
    if not truncated.any():
        return int(np.count_nonzero(depth < band * h))
    deepest = float(depth[truncated].max())
    reach = float((depth + SUPPORT * h)[truncated].max())
    in_band = (depth < band * h) | (depth < reach) | (depth - SUPPORT * h < deepest)
    return int(np.nonzero(in_band)[0].max()) + 1


def boundary_bands(z, h, band: float, n_fit: int):
    """Index ranges of the two surface bands of a free slab and their fit particles.

    Returns ``((lower_band, lower_fit), (upper_band, upper_fit))`` as index arrays into the
    z-sorted particles: the band (see :func:`band_size`) and the next ``n_fit`` particles
    inwards, whose rates are complete SPH sums.
    """
    n = z.shape[0]
    n_lo = band_size(z - z[0], h, band)
    n_hi = band_size((z[-1] - z)[::-1], h[::-1], band)
    if n_lo + n_hi + 2 * n_fit > n:
        raise ValueError(f"too few particles ({n}) for boundary bands of {n_lo} + {n_hi} particles "
                         f"and {n_fit} fit particles on each side")
    lower_band = np.arange(n_lo)
    upper_band = np.arange(n - n_hi, n)
    return ((lower_band, np.arange(n_lo, n_lo + n_fit)),
            (upper_band, np.arange(n - n_hi - n_fit, n - n_hi)))


def extrapolate_linear(x, values, band_idx, fit_idx) -> None:
    """Replace ``values[band_idx]`` by the least-squares line through ``(x, values)[fit_idx]``.

    Limited: a band value may not differ from the line's value at the nearest fit
    particle by more than the line varies across the fit particles. The limiter is
    inactive for smooth rates (the band is thinner than the fit set, so an equilibrium's
    linear rates extrapolate exactly) and stops the overshoot that a steep front next
    to the surface would otherwise drive into the boundary particles.
    """
    if band_idx.size == 0:
        return
    xf = x[fit_idx]
    xc = xf.mean()
    dx = xf - xc
    slope = np.dot(dx, values[fit_idx] - values[fit_idx].mean()) / max(np.dot(dx, dx), 1e-300)
    line = values[fit_idx].mean() + slope * (x[band_idx] - xc)
    nearest = fit_idx[np.argmin(np.abs(xf[:, None] - x[band_idx][None, :]).min(axis=1))]
    v_near = values[fit_idx].mean() + slope * (x[nearest] - xc)
    spread = abs(slope) * (xf.max() - xf.min())
    values[band_idx] = np.clip(line, v_near - spread, v_near + spread)
