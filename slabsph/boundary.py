"""Boundaries of the domain ``[zmin, zmax]`` (SPEC section 4).

``periodic`` and ``reflect`` are realised with ghost particles: copies of the real
particles within a layer of the given width of each end, placed as periodic images
(``z +- L``) or mirror images (``2 z_wall - z``, velocity reversed). The slab
boundaries (``extrapolate``, ``pressure``) come with the slab physics.

The ghosts are described by three arrays over the *extended* particle list
(left ghosts, the real particles, right ghosts, in increasing ``z``): the index of the
real particle each slot copies, the sign applied to its position and velocity, and
the shift added to its position.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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

    @classmethod
    def from_config(cls, bcfg) -> "Boundary":
        return cls(bcfg.kind, bcfg.zmin, bcfg.zmax)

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
