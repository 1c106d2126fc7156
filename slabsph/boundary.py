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

The ghosts make an *extended* particle list (left ghosts, the real particles, right
ghosts, in increasing ``z``). As the real particles are sorted, a :class:`GhostLayout`
is just the number of ghosts on each side and the kind of image. Filling the extended
copies of any number of fields is a contiguous copy of the real slots
(:func:`copy_real_slots`) and one short pass over the ghost slots (:func:`fill_ghost_slots`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from .arrays import (_SCAN_CHUNK, SERIAL_BELOW, balanced_chunks, chunk_bounds, count_descents,
                     padded_view, range_max)
from .kernels import SUPPORT


#: How :func:`fill_ghost_slots` copies a field into a ghost slot.
SCALAR, VECTOR, POSITION = 0, 1, 2


@njit(cache=True, inline="always")
def _slot_source(k, n_left, n, mirror, zmin, zmax):
    """``(src, sign, shift)`` of extended slot ``k``: it holds real particle ``src``, its
    vectors times ``sign`` and its position times ``sign`` plus ``shift``."""
    if k < n_left:
        if mirror:
            return n_left - 1 - k, -1.0, 2.0 * zmin
        return n - n_left + k, 1.0, -(zmax - zmin)
    if k < n_left + n:
        return k - n_left, 1.0, 0.0
    r = k - n_left - n
    if mirror:
        return n - 1 - r, -1.0, 2.0 * zmax
    return r, 1.0, zmax - zmin


@njit(cache=True, inline="always")
def _imaged(x, parity, sign, shift):
    if parity == VECTOR:
        return sign * x
    if parity == POSITION:
        return sign * x + shift
    return x


#: Slots per parallel chunk of :func:`copy_real_slots`.
_COPY_CHUNK = 4096


@njit(cache=True, parallel=True)
def copy_real_slots(reals, offset, outs):
    """``outs[f][offset + i] = reals[f][i]`` for every field ``f``: the real slots of extended
    arrays, in parallel chunks of contiguous (vectorised) copies."""
    n = reals[0].shape[0]
    n_fields = len(reals)
    n_chunks = balanced_chunks(n, _COPY_CHUNK)
    for ch in prange(n_chunks):
        lo, hi = chunk_bounds(ch, n_chunks, n)
        for f in range(n_fields):
            outs[f][offset + lo:offset + hi] = reals[f][lo:hi]


@njit(cache=True)
def fill_ghost_slots(exts, parity, n_left, n, n_right, mirror, zmin, zmax):
    """The ghost slots of extended arrays (left ghosts, real particles, right ghosts) whose
    real slots are already filled (serial: the ghosts are few).

    Periodic images (``mirror`` false) copy the last ``n_left`` particles to the left
    (``z - L``) and the first ``n_right`` to the right (``z + L``); mirrors reflect the
    particles next to each wall in reverse order (``2 z_wall - z``, velocity reversed).
    ``parity[f]``: :data:`SCALAR` copied, :data:`VECTOR` sign-flipped by a mirror,
    :data:`POSITION` also shifted.
    """
    n_fields = len(exts)
    for k in range(n_left):
        src, sign, shift = _slot_source(k, n_left, n, mirror, zmin, zmax)
        for f in range(n_fields):
            exts[f][k] = _imaged(exts[f][n_left + src], parity[f], sign, shift)
    for k in range(n_left + n, n_left + n + n_right):
        src, sign, shift = _slot_source(k, n_left, n, mirror, zmin, zmax)
        for f in range(n_fields):
            exts[f][k] = _imaged(exts[f][n_left + src], parity[f], sign, shift)


class GhostLayout:
    """Extended particle list: ``n_left`` ghosts, the ``n`` real particles, ``n_right`` ghosts.

    Real particle ``i`` sits in slot ``first + i``; the ghost slots hold periodic images or
    mirror images of the particles next to the walls (see :func:`fill_ghost_slots`).
    """

    __slots__ = ("n", "n_left", "n_right", "mirror", "zmin", "zmax", "width")

    def __init__(self, n, n_left=0, n_right=0, mirror=False, zmin=0.0, zmax=0.0, width=0.0):
        self.n, self.n_left, self.n_right = int(n), int(n_left), int(n_right)
        self.mirror, self.zmin, self.zmax, self.width = bool(mirror), float(zmin), float(zmax), float(width)

    @property
    def first(self) -> int:
        """First real slot."""
        return self.n_left

    @property
    def last(self) -> int:
        """One past the last real slot."""
        return self.n_left + self.n

    @property
    def n_ext(self) -> int:
        return self.n_left + self.n + self.n_right

    @property
    def is_identity(self) -> bool:
        """No ghosts: the extended list is the real particles themselves."""
        return self.n_left == 0 and self.n_right == 0

    @property
    def slots(self) -> tuple:
        """``(n_left, n, n_right, mirror, zmin, zmax)``: the layout as compiled code takes it
        (:func:`extend_field`, :func:`collect_field`)."""
        return (self.n_left, self.n, self.n_right, self.mirror, self.zmin, self.zmax)

    def fill(self, reals, parity, outs, also=()) -> None:
        """Extend several fields at once into preallocated arrays (``outs[f][:n_ext]``);
        the ghost slots of the scalar extended arrays ``also`` (real slots already filled)
        in the same pass."""
        if self.is_identity:            # plain copies; a Numba call costs ~10 us to dispatch
            for real, out in zip(reals, outs):
                out[:self.n] = real
            return
        outs = tuple(outs)
        copy_real_slots(tuple(reals), self.n_left, outs)
        self.fill_ghosts(outs + tuple(also), tuple(parity) + (SCALAR,) * len(also))

    def fill_ghosts(self, exts, parity) -> None:
        """Fill the ghost slots of extended arrays whose real slots ``[first, last)`` already
        hold the values (written there directly by a kernel)."""
        if not self.is_identity:
            fill_ghost_slots(tuple(exts), tuple(parity), self.n_left, self.n,
                             self.n_right, self.mirror, self.zmin, self.zmax)

    def extended(self, reals, parity, outs, also=()) -> tuple[np.ndarray, ...]:
        """The extended fields, to be read only: the real arrays themselves when there are
        no ghosts; where each real array's buffer has room for the ghosts on either side
        (:func:`slabsph.arrays.padded_view`, particle arrays do), views of those buffers with
        only their ghost slots filled (no copy of the real slots: some 14 passes over memory
        per hydro step of a periodic box); else ``outs`` filled by :meth:`fill`. ``also``:
        scalar extended arrays whose real slots are filled already (by a kernel): their
        ghost slots are filled in the same call (:meth:`fill_ghosts`).

        A view's real slots are the real arrays: they change with them, while its ghost
        slots keep the values of this call until the next."""
        if self.is_identity:
            return tuple(reals)
        views = tuple([padded_view(real, self.n_left, self.n_right) for real in reals])
        for view in views:
            if view is None:
                self.fill(reals, parity, outs, also)
                return tuple(outs)
        self.fill_ghosts(views + tuple(also), tuple(parity) + (SCALAR,) * len(also))
        return views

    def output(self, real, scratch) -> np.ndarray:
        """An extended array for a kernel to write the real particles' values into (slots
        ``[first, last)``): ``real`` itself without ghosts, a view of its padded buffer where
        there is room (:func:`slabsph.arrays.padded_view`), else ``scratch``. Follow the
        kernel with :meth:`collect`."""
        if self.is_identity:
            return real
        view = padded_view(real, self.n_left, self.n_right)
        return scratch if view is None else view

    def collect(self, ext, real) -> None:
        """The real slots of ``ext`` (from :meth:`output`) into ``real``, unless they are
        ``real`` already: ``real`` itself, or a view of its buffer (which :meth:`output`
        makes only with ``real`` in the real slots)."""
        if ext is real or (real.base is not None and ext.base is real.base):
            return
        real[:] = ext[self.first:self.last]

    def _extend_one(self, real, parity) -> np.ndarray:
        real = np.ascontiguousarray(real, dtype=np.float64)
        if self.n_left == 0 and self.n_right == 0:
            return real.copy()
        out = np.empty(self.n_ext)
        self.fill((real,), (parity,), (out,))
        return out

    def extend(self, real: np.ndarray) -> np.ndarray:
        """Scalar field of the real particles copied to every slot (density, h, ...)."""
        return self._extend_one(real, SCALAR)

    def extend_position(self, z: np.ndarray) -> np.ndarray:
        return self._extend_one(z, POSITION)

    def extend_velocity(self, v: np.ndarray) -> np.ndarray:
        return self._extend_one(v, VECTOR)


@njit(cache=True, inline="always")
def _shares_real_slots(real, ext, n_left):
    """Whether the real slots of ``ext`` are the memory of ``real`` (``ext`` is ``real``, or
    a padded view of its buffer, :func:`slabsph.arrays.padded_view`)."""
    return ext.ctypes.data + n_left * ext.itemsize == real.ctypes.data


@njit(cache=True)
def extend_field(real, ext, slots, parity):
    """:meth:`GhostLayout.extended` of one field, for compiled code (``slots``:
    :attr:`GhostLayout.slots`). ``ext`` is what :meth:`GhostLayout.output` gave: ``real``
    itself without ghosts (nothing to do), a padded view of ``real``'s buffer (its ghost
    slots are filled) or a scratch array (the real slots are copied first)."""
    n_left, n, n_right, mirror, zmin, zmax = slots
    if n_left == 0 and n_right == 0:
        return
    if not _shares_real_slots(real, ext, n_left):
        ext[n_left:n_left + n] = real
    fill_ghost_slots((ext,), (parity,), n_left, n, n_right, mirror, zmin, zmax)


@njit(cache=True)
def collect_field(ext, real, slots):
    """:meth:`GhostLayout.collect` for compiled code: the real slots of ``ext`` into ``real``
    unless they are its memory."""
    n_left, n = slots[0], slots[1]
    if not _shares_real_slots(real, ext, n_left):
        real[:] = ext[n_left:n_left + n]


@njit(cache=True, inline="always")
def _wrap_range(z, lo, hi, zmin, zmax):
    """Shift ``z[lo:hi]`` by whole periods into ``[zmin, zmax)`` (a loop with ``np.mod`` in
    it measured 30x slower, even where nothing needs wrapping)."""
    length = zmax - zmin
    for i in range(lo, hi):
        x = z[i]
        if x < zmin or x >= zmax:
            x -= length * np.floor((x - zmin) / length)
            z[i] = zmin if x >= zmax else x     # x just below zmin can round up to zmax


@njit(cache=True, inline="always")
def _count_outside(z, lo, hi, zmin, zmax) -> int:
    """How many of ``z[lo:hi]`` lie outside ``[zmin, zmax)`` (a loop that vectorises, where
    :func:`_wrap_range`'s conditional store does not)."""
    count = 0
    for i in range(lo, hi):
        x = z[np.uintp(i)]
        count += 1 if (x < zmin) | (x >= zmax) else 0
    return count


#: The ``supports`` of :func:`_wrap_and_scan` where there are none (no layer to size).
_NO_SUPPORTS = (np.empty(0),)


@njit(cache=True, inline="always")
def _wrap_and_scan_chunk(z, ch, n_chunks, periodic, zmin, zmax, supports, descents, widest):
    """Chunk ``ch`` of :func:`_wrap_and_scan`: wrap, count its descents into
    ``descents[ch]`` and its largest support into ``widest[ch]``."""
    n = z.shape[0]
    lo, hi = chunk_bounds(ch, n_chunks, n)
    if periodic and _count_outside(z, lo, hi, zmin, zmax) > 0:
        _wrap_range(z, lo, hi, zmin, zmax)   # (rare: a particle crossed the period)
    descents[ch] = count_descents(z, lo + 1, hi)
    best = -np.inf
    for k in range(len(supports)):
        a = supports[k]
        a_lo, a_hi = chunk_bounds(ch, n_chunks, a.shape[0])
        top = range_max(a, a_lo, a_hi)
        best = top if top != top else max(best, top)     # (a NaN is kept)
        if best != best:
            break
    widest[ch] = best


@njit(cache=True, parallel=True, error_model="numpy")
def _wrap_and_scan(z, periodic, zmin, zmax, supports):
    """:func:`_wrap_range` (if ``periodic``), :func:`slabsph.arrays.is_sorted` of the
    wrapped ``z`` and :func:`slabsph.arrays.largest` of the tuple of arrays ``supports`` (of
    any lengths), in one parallel region: chunk ``k`` of ``z`` and the ``k``-th of as many
    chunks of each support array. A chunk counts the descents within itself; the pair
    across each chunk's lower edge is compared after the region, once every chunk is
    wrapped (inside it, the element before the edge may be another thread's, not yet
    wrapped)."""
    n = z.shape[0]
    n_chunks = balanced_chunks(n, _SCAN_CHUNK)
    descents = np.empty(n_chunks, dtype=np.int64)
    widest = np.empty(n_chunks)
    if n < SERIAL_BELOW:
        for ch in range(n_chunks):
            _wrap_and_scan_chunk(z, ch, n_chunks, periodic, zmin, zmax, supports, descents, widest)
    else:
        for ch in prange(n_chunks):
            _wrap_and_scan_chunk(z, ch, n_chunks, periodic, zmin, zmax, supports, descents, widest)
    total = 0
    for ch in range(1, n_chunks):   # the first pair of each chunk, across its lower edge
        i = chunk_bounds(ch, n_chunks, n)[0]
        if 0 < i < n:
            total += 1 if z[i] < z[i - 1] else 0
    for ch in range(n_chunks):
        total += descents[ch]
    return total == 0, range_max(widest, 0, n_chunks)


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

    def wrap_and_scan(self, z: np.ndarray, supports: tuple) -> tuple[bool, float]:
        """Bring periodic positions ``z`` back into ``[zmin, zmax)`` in place, and return
        whether they are sorted and the largest element of the arrays ``supports`` (NaN if
        any is NaN, ``-inf`` if there are none): the scans before a density solve, in one
        pass over memory and one parallel region (:func:`_wrap_and_scan`)."""
        in_order, widest = _wrap_and_scan(z, self.kind == "periodic", self.zmin, self.zmax,
                                          tuple(supports) or _NO_SUPPORTS)
        return bool(in_order), float(widest)

    def ghosts(self, z_sorted: np.ndarray, width: float) -> GhostLayout:
        """Ghost layout for real particles sorted by ``z`` and a layer ``width``."""
        n = z_sorted.shape[0]
        if not self.has_ghosts:
            return GhostLayout(n)
        if width >= self.length:
            raise ValueError(
                f"ghost layer of width {width:.4g} exceeds the domain length {self.length:.4g}: "
                "too few particles for the smoothing length")
        # (the method, not np.searchsorted: a microsecond less of wrapper per call)
        n_lo = int(z_sorted.searchsorted(self.zmin + width, side="left"))
        n_hi = n - int(z_sorted.searchsorted(self.zmax - width, side="right"))
        if self.kind == "periodic":
            n_left, n_right = n_hi, n_lo
        elif self.kind == "reflect":
            n_left, n_right = n_lo, n_hi
        else:  # pragma: no cover - validated by the config
            raise ValueError(self.kind)
        return GhostLayout(n, n_left, n_right, self.kind == "reflect", self.zmin, self.zmax, width)


@njit(cache=True)
def band_size(z, h, h_max, band, upper):
    """Particles (counted from the surface) whose rates need replacing, at the lower surface
    ``z[0]`` of the z-sorted particles or, with ``upper``, at the upper one ``z[-1]``.

    A particle is in the band if it lies within ``band * h`` of the surface (the paper's
    ``4h``), or if its SPH sums see a particle whose own kernel reaches past the surface
    (a truncated density), i.e. a pair with ``|dz| < 2 max(h_i, h_j)``. With uniform h
    both rules give 4h; with h growing outwards the second one is the stricter.

    The depths grow away from the surface, so each pass stops where no deeper particle can
    satisfy its test any more (depth beyond the largest reach ``max(band, 2) h_max``, with
    ``h_max`` the largest ``h``, which the caller has): the cost is that of the bands, not
    of the whole slab.
    """
    n = z.shape[0]
    deepest = -np.inf        # deepest particle whose own kernel reaches past the surface
    reach = -np.inf          # farthest such a particle's kernel reaches inwards
    for k in range(n):
        i = n - 1 - k if upper else k
        depth = z[n - 1] - z[i] if upper else z[i] - z[0]
        if depth >= SUPPORT * h_max:
            break
        if depth < SUPPORT * h[i]:
            deepest = max(deepest, depth)
            reach = max(reach, depth + SUPPORT * h[i])
    limit = max(band * h_max, reach, deepest + SUPPORT * h_max)
    size = 0
    for k in range(n):
        i = n - 1 - k if upper else k
        depth = z[n - 1] - z[i] if upper else z[i] - z[0]
        if depth >= limit:
            break
        if deepest == -np.inf:
            size += depth < band * h[i]
        elif depth < band * h[i] or depth < reach or depth - SUPPORT * h[i] < deepest:
            size = k + 1
    return size


def band_sizes(z, h, h_max: float, band: float, n_fit: int) -> tuple[int, int]:
    """``(n_lo, n_hi)``: the particles of the lower and the upper surface band of a free
    slab (:func:`band_size`; ``h_max`` the largest ``h``), counted from each surface of the
    z-sorted particles, checked to leave ``n_fit`` fit particles inside each, whose rates
    are complete SPH sums."""
    n = z.shape[0]
    n_lo = band_size(z, h, h_max, band, False)
    n_hi = band_size(z, h, h_max, band, True)
    if n_lo + n_hi + 2 * n_fit > n:
        raise ValueError(f"too few particles ({n}) for boundary bands of {n_lo} + {n_hi} particles "
                         f"and {n_fit} fit particles on each side")
    return n_lo, n_hi


@njit(cache=True)
def surface_column_mass(m, n_lower, n_upper, out):
    """Column mass of the particles near both surfaces of a z-sorted slab, the abscissa of
    the band extrapolation (:func:`extrapolate_linear`): ``sigma_k = sum_{j<k} m_j + m_k/2``
    for the first ``n_lower`` particles, and for the last ``n_upper`` the same measured
    from the upper surface, ``sigma_k - M``. A line fitted and evaluated in ``sigma`` does
    not see that constant, and the cost is that of the bands, not of the slab. The other
    entries of ``out`` are left as they are."""
    n = m.shape[0]
    run = 0.0
    for k in range(min(n_lower, n)):
        run += m[k]
        out[k] = run - 0.5 * m[k]
    run = 0.0
    for k in range(n - 1, max(n - n_upper, 0) - 1, -1):
        run += m[k]
        out[k] = 0.5 * m[k] - run


@njit(cache=True)
def extrapolate_linear(x, values, band_idx, fit_idx):
    """Replace ``values[band_idx]`` by the least-squares line through ``(x, values)[fit_idx]``.

    Limited: a band value may not differ from the line's value at the nearest fit
    particle by more than the line varies across the fit particles. The limiter is
    inactive for smooth rates (the band is thinner than the fit set, so an equilibrium's
    linear rates extrapolate exactly) and stops the overshoot that a steep front next
    to the surface would otherwise drive into the boundary particles.
    """
    if band_idx.size == 0:
        return
    n_fit = fit_idx.size
    xc = 0.0
    vc = 0.0
    for f in fit_idx:
        xc += x[f]
        vc += values[f]
    xc /= n_fit
    vc /= n_fit
    sxx = 0.0
    sxv = 0.0
    x_lo = np.inf
    x_hi = -np.inf
    for f in fit_idx:
        dx = x[f] - xc
        sxx += dx * dx
        sxv += dx * (values[f] - vc)
        x_lo = min(x_lo, x[f])
        x_hi = max(x_hi, x[f])
    slope = sxv / max(sxx, 1e-300)
    nearest = fit_idx[0]
    best = np.inf
    for f in fit_idx:
        for b in band_idx:
            d = abs(x[f] - x[b])
            if d < best:
                best = d
                nearest = f
    v_near = vc + slope * (x[nearest] - xc)
    spread = abs(slope) * (x_hi - x_lo)
    for b in band_idx:
        line = vc + slope * (x[b] - xc)
        values[b] = min(max(line, v_near - spread), v_near + spread)


@njit(cache=True)
def extrapolate_bands(m, n_lo, n_hi, n_fit, sigma, rates):
    """The paper's boundary particles on both surfaces of a z-sorted slab: each array of the
    tuple ``rates`` has its first ``n_lo`` and last ``n_hi`` entries replaced by
    :func:`extrapolate_linear` over the next ``n_fit`` particles inwards, in the column-mass
    coordinate (:func:`surface_column_mass`, into the work array ``sigma``)."""
    n = m.shape[0]
    surface_column_mass(m, n_lo + n_fit, n_hi + n_fit, sigma)
    lower_band = np.arange(n_lo)
    lower_fit = np.arange(n_lo, n_lo + n_fit)
    upper_band = np.arange(n - n_hi, n)
    upper_fit = np.arange(n - n_hi - n_fit, n - n_hi)
    for rate in rates:
        extrapolate_linear(sigma, rate, lower_band, lower_fit)
        extrapolate_linear(sigma, rate, upper_band, upper_fit)
