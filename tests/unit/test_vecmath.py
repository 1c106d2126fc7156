"""The vectorisable ``exp``/``log`` of :mod:`slabsph.vecmath` against NumPy's libm: error in
ulp over the whole double range, the special values, and that a loop calling them does
vectorise (the reason they exist); the order keys of float minima and maxima. Every check runs twice: compiled plainly, and with
``vecmath.CALLER_FASTMATH``, the flags the kernels that call them are compiled with."""

import numpy as np
import pytest
from numba import njit

from slabsph import vecmath


def _applier(**flags):
    @njit(cache=False, **flags)             # (closures of different flags must not share a cache)
    def apply(which, x, out):
        for i in range(x.shape[0]):
            if which == 0:
                out[i] = vecmath.exp(x[i])
            elif which == 1:
                out[i] = vecmath.log(x[i])
            else:
                out[i] = vecmath.log10(x[i])
    return apply


_APPLY = {"plain": _applier(), "fastmath": _applier(fastmath=set(vecmath.CALLER_FASTMATH))}
FLAGS = pytest.mark.parametrize("flags", sorted(_APPLY))


@njit(cache=False, error_model="numpy")      # inspect_llvm needs code compiled here
def _exp_loop(x, out):
    for i in range(x.shape[0]):
        out[i] = vecmath.exp(x[i])


@njit(cache=False, error_model="numpy")      # (the Python error model's division check
def _log_loop(x, out):                         #  would keep log's loop scalar)
    for i in range(x.shape[0]):
        out[i] = vecmath.log(x[i])


def _ulp_error(got, want):
    return np.abs(got - want) / np.spacing(np.abs(want))


def _run(which, x, flags):
    out = np.empty_like(x)
    _APPLY[flags](which, x, out)
    return out


@FLAGS
def test_exp_within_one_ulp(flags):
    rng = np.random.default_rng(11)
    x = np.concatenate([rng.uniform(-708.0, 709.78, 400_000), rng.uniform(-1.0, 1.0, 200_000),
                        rng.uniform(-1e-8, 1e-8, 50_000), np.arange(-700.0, 700.0, 0.5)])
    err = _ulp_error(_run(0, x, flags), np.exp(x))
    assert err.max() <= 1.0, f"exp: max error {err.max():.2f} ulp at x = {x[np.argmax(err)]!r}"


@FLAGS
def test_exp_extremes_and_specials(flags):
    x = np.array([-745.2, -746.0, -1e300, 709.79, 1e300, np.inf, -np.inf, 0.0, -0.0])
    with np.errstate(over="ignore"):
        want = np.exp(x)
    got = _run(0, x, flags)
    assert np.array_equal(got, want), f"exp{tuple(x)} = {got}, NumPy {want}"
    assert np.isnan(_run(0, np.array([np.nan]), flags)[0])
    sub = np.linspace(-745.0, -708.5, 2001)    # subnormal results: 52 - k bits of precision
    rel = np.abs(_run(0, sub, flags) - np.exp(sub)) / np.exp(sub)
    assert rel.max() < 1e-12, f"exp of subnormal results: relative error {rel.max():.2e}"


@pytest.mark.parametrize("which, tol", [(1, 2.0), (2, 4.0)])
@FLAGS
def test_log_and_log10_within_their_ulp_bounds(which, tol, flags):
    rng = np.random.default_rng(12)
    specials = [np.finfo(float).max, 5e-324, 0.7071067811865476, 1.4142135623730951]
    x = np.concatenate([np.exp(rng.uniform(-700.0, 700.0, 400_000)), rng.uniform(0.5, 2.0, 200_000),
                        1.0 + rng.uniform(-1e-6, 1e-6, 100_000),
                        rng.uniform(1e-320, 2.3e-308, 10_000), np.array(specials)])
    want = np.log(x) if which == 1 else np.log10(x)
    keep = want != 0.0
    err = _ulp_error(_run(which, x, flags)[keep], want[keep])
    name = "log" if which == 1 else "log10"
    worst = x[keep][np.argmax(err)]
    assert err.max() <= tol, f"{name}: max error {err.max():.2f} ulp at x = {worst!r}"
    assert _run(which, np.array([1.0]), flags)[0] == 0.0


@FLAGS
def test_log_specials(flags):
    x = np.array([0.0, -0.0, np.inf, 1.0])
    with np.errstate(divide="ignore"):
        want = np.log(x)
    got = _run(1, x, flags)
    assert np.array_equal(got, want), f"log{tuple(x)} = {got}, NumPy {want}"
    got = _run(1, np.array([-1.0, np.nan, -np.inf]), flags)
    assert np.all(np.isnan(got)), f"log of negative or NaN must be NaN, got {got}"


@pytest.mark.parametrize("loop", [_exp_loop, _log_loop])
def test_loops_vectorise(loop):
    x = np.linspace(0.5, 2.0, 64)
    loop(x, np.empty_like(x))
    ir = "".join(loop.inspect_llvm().values())
    assert "x double>" in ir, f"{loop.__name__} did not vectorise (no vector of doubles in its IR)"
    assert "@llvm.exp.f64" not in ir and "@llvm.log.f64" not in ir, "a libm call survived"


@njit(cache=False)
def _keys(x, out):
    for i in range(x.shape[0]):
        out[i] = vecmath.order_key(x[i])


@njit(cache=False)
def _from_keys(k, out):
    for i in range(k.shape[0]):
        out[i] = vecmath.from_order_key(k[i])


@njit(cache=False)
def _key_minimum(x):
    best = vecmath.order_key(np.inf)
    for i in range(x.shape[0]):
        best = min(best, vecmath.order_key(x[np.uintp(i)]))
    return best


def test_order_keys_order_like_the_values_and_turn_back():
    rng = np.random.default_rng(7)
    x = np.concatenate([rng.normal(size=2000) * 10.0 ** rng.integers(-300, 300, 2000),
                        [0.0, -0.0, np.inf, -np.inf, 5e-324, -5e-324, 1.0, -1.0]])
    keys = np.empty(x.shape[0], dtype=np.int64)
    _keys(x, keys)
    order = np.argsort(keys, kind="stable")
    assert np.all(np.diff(x[order]) >= 0.0), "sorting by order key does not sort the values"
    back = np.empty_like(x)
    _from_keys(keys, back)
    assert np.array_equal(back.view(np.int64), x.view(np.int64)), "from_order_key is not exact"
    k0, km0 = keys[-8], keys[-7]
    assert km0 < k0, "-0.0 must come just below +0.0"


def test_integer_minimum_of_keys_is_the_minimum_and_vectorises():
    rng = np.random.default_rng(8)
    x = rng.uniform(-5.0, 5.0, 1001)
    out = np.empty(1, dtype=np.float64)
    _from_keys(np.array([_key_minimum(x)]), out)
    assert out[0] == np.min(x), f"minimum by keys {out[0]}, NumPy {np.min(x)}"
    ir = "".join(_key_minimum.inspect_llvm().values())
    assert "x i64>" in ir, "the minimum over order keys did not vectorise (no vector of i64s)"
