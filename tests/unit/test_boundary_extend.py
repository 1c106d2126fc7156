"""The ghost slots filled from compiled code (:func:`slabsph.boundary.extend_field`,
:func:`slabsph.boundary.collect_field`, used by :func:`slabsph.physics.twofluid.ion_rates`)
against the periodic and mirror images written out in NumPy (and the Python layout's
:meth:`GhostLayout.extended` and :meth:`GhostLayout.collect`), for the three kinds of
extended array :meth:`GhostLayout.output` hands out."""

import numpy as np
import pytest

from slabsph import arrays
from slabsph.boundary import POSITION, SCALAR, VECTOR, Boundary, collect_field, extend_field


def _layout(kind, z):
    return Boundary(kind, 0.0, 1.0).ghosts(z, 0.2)


def _images(real, lay, kind, parity):
    """The extended field written out from the definitions of the images: periodic copies
    of the last and first particles shifted by -+L, or mirror images about the walls
    (positions 2 z_wall - z, vectors reversed), in increasing z."""
    nl, nr, length = lay.n_left, lay.n_right, 1.0
    if kind == "periodic":
        left, right = real[len(real) - nl:].copy(), real[:nr].copy()
        if parity == POSITION:
            left, right = left - length, right + length
    else:
        left, right = real[:nl][::-1].copy(), real[len(real) - nr:][::-1].copy()
        if parity == POSITION:
            left, right = 2.0 * 0.0 - left, 2.0 * 1.0 - right
        elif parity == VECTOR:
            left, right = -left, -right
    return np.concatenate([left, real, right])


def _particles(n, seed):
    rng = np.random.default_rng(seed)
    z = arrays.empty(n)
    z[:] = np.sort(rng.uniform(0.0, 1.0, n))
    f = arrays.empty(n)
    f[:] = rng.normal(size=n)
    return z, f


@pytest.mark.parametrize("kind", ["periodic", "reflect"])
@pytest.mark.parametrize("parity", [SCALAR, VECTOR, POSITION])
@pytest.mark.parametrize("room", ["padded view", "scratch"])
def test_extend_field_matches_the_layout(kind, parity, room):
    z, f = _particles(40, 7)
    real = z if parity == POSITION else f
    lay = _layout(kind, z)
    assert not lay.is_identity, "the test needs ghosts on both sides"
    want = _images(real, lay, kind, parity)
    assert np.array_equal(lay.extended((real.copy(),), (parity,), (np.empty(lay.n_ext),))[0],
                          want), "the reference disagrees with GhostLayout.extended"
    scratch = np.full(lay.n_ext, np.nan)                 # no padding: never a view
    ext = lay.output(real, scratch) if room == "padded view" else scratch
    assert (ext is scratch) == (room == "scratch"), "output() should give a view of the padding"
    extend_field(real, ext, lay.slots, parity)
    assert np.array_equal(ext, want), (
        f"{kind}, parity {parity}, {room}: max difference {np.nanmax(np.abs(ext - want)):.3g}")


def test_extend_field_without_ghosts_leaves_the_array_alone():
    z, f = _particles(30, 3)
    lay = _layout("extrapolate", z)
    assert lay.is_identity
    before = f.copy()
    extend_field(f, f, lay.slots, VECTOR)
    collect_field(f, f, lay.slots)
    assert np.array_equal(f, before), "an identity layout must not touch the array"


@pytest.mark.parametrize("room", ["padded view", "scratch"])
def test_collect_field_matches_the_layout(room):
    z, f = _particles(40, 11)
    lay = _layout("periodic", z)
    scratch = np.empty(lay.n_ext)
    ext = lay.output(f, scratch) if room == "padded view" else scratch
    values = np.random.default_rng(5).normal(size=lay.n)
    ext[lay.first:lay.last] = values                      # what a kernel writes
    want = f.copy()
    lay.collect(ext, want)
    collect_field(ext, f, lay.slots)
    assert np.array_equal(f, values), f"{room}: real slots not collected"
    assert np.array_equal(f, want), f"{room}: differs from GhostLayout.collect"
