"""The vectorisable sine and cosine (`quadctl._vecmath`) against libm, over their whole range."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest
from numba import njit

from quadctl._jit import ERROR_MODEL
from quadctl._vecmath import SINCOS_MAX, clip, sincos, sincos_lanes, vmax, vmin

ULP1 = np.finfo(float).eps          # one ulp of 1.0


@njit(error_model=ERROR_MODEL)
def _table(xs, lanes):
    out = np.empty((2, xs.size))
    for i in range(xs.size):
        if lanes:
            out[0, i], out[1, i] = sincos_lanes(xs[i])
        else:
            out[0, i], out[1, i] = sincos(xs[i])
    return out


def _points(rng):
    """Random angles over the whole range, dense near 0, and next to multiples of pi/2 (where
    the reduction cancels most)."""
    k = rng.integers(-int(SINCOS_MAX / (math.pi / 2)), int(SINCOS_MAX / (math.pi / 2)), 20000)
    near = k * (math.pi / 2) + rng.uniform(-1e-6, 1e-6, k.size)
    return np.concatenate([
        rng.uniform(-SINCOS_MAX, SINCOS_MAX, 100000),
        rng.uniform(-4.0, 4.0, 100000),
        rng.normal(0.0, 1e-3, 10000),
        near,
        np.array([0.0, -0.0, math.pi, -math.pi, math.pi / 2, SINCOS_MAX, -SINCOS_MAX]),
    ])


def test_sincos_is_libm_to_an_ulp_over_its_range():
    xs = _points(np.random.default_rng(3))
    got = _table(xs, False)
    err = np.abs(got - np.vstack([np.sin(xs), np.cos(xs)]))
    # Absolute error below 2 ulp of 1 (libm is itself correctly rounded to within an ulp).
    assert err.max() <= 2 * ULP1, err.max()
    small = np.abs(xs) <= 4.0
    assert err[:, small].max() <= ULP1
    # Near zero, the relative error of sin is an ulp too.
    tiny = (np.abs(xs) < 1e-2) & (xs != 0)
    rel = np.abs(got[0, tiny] - np.sin(xs[tiny])) / np.abs(np.sin(xs[tiny]))
    assert rel.max() <= ULP1


def test_outside_its_range_sincos_is_libm_and_the_lane_form_nan():
    xs = np.array([SINCOS_MAX * (1 + 1e-12), -2e5, 1e9, 1e300, np.inf, -np.inf, np.nan])
    got = _table(xs, False)
    with np.errstate(invalid="ignore"):
        libm = np.vstack([np.sin(xs), np.cos(xs)])
    assert np.array_equal(got, libm, equal_nan=True)
    assert np.isnan(_table(xs, True)).all()


def test_lane_form_is_the_same_bits_inside_the_range():
    xs = _points(np.random.default_rng(4))
    assert np.array_equal(_table(xs, True), _table(xs, False))


def test_compiled_is_its_own_python_source():
    xs = _points(np.random.default_rng(5))[::50]
    py = np.array([_py_sincos(x) for x in xs]).T
    assert np.array_equal(_table(xs, False), py)


def _py_sincos(x):
    from quadctl import _vecmath

    if abs(x) <= SINCOS_MAX:
        return _vecmath._sincos_reduced.py_func(x)
    return math.sin(x), math.cos(x)


@pytest.mark.skipif(numba.config.DISABLE_JIT, reason="pure Python: nothing is compiled")
def test_a_loop_over_lanes_of_it_is_vectorised():
    """The point of the formula: LLVM turns a loop of it into packed SIMD instructions."""
    @njit(error_model=ERROR_MODEL)
    def loop(xs, s, c):
        for i in range(xs.size):
            s[i], c[i] = sincos_lanes(xs[i])

    xs = np.linspace(-3, 3, 64)
    s, c = np.empty(64), np.empty(64)
    loop(xs, s, c)
    asm = next(iter(loop.inspect_asm().values()))
    # Packed multiplies and a packed floor (vroundpd; vrndscalepd with AVX-512).
    assert "mulpd" in asm and ("roundpd" in asm or "rndscalepd" in asm)
    assert np.array_equal(np.vstack([s, c]), _table(xs, True))


@njit(error_model=ERROR_MODEL)
def _minmax(a, b, lo, hi):
    out = np.empty((6, a.size))
    for i in range(a.size):
        out[0, i] = max(a[i], b[i])
        out[1, i] = vmax(a[i], b[i])
        out[2, i] = min(a[i], b[i])
        out[3, i] = vmin(a[i], b[i])
        out[4, i] = min(max(a[i], lo), hi)
        out[5, i] = clip(a[i], lo, hi)
    return out


def test_vmax_vmin_clip_are_the_builtins_bits():
    """vmax, vmin and clip give what numba's max, min and min(max()) give, bit for bit, on
    every pair of special and random values (NaN on either side, signed zeros, infinities)."""
    special = np.array([math.nan, -math.inf, -1.0, -0.0, 0.0, 1.0, math.inf, 5e-324])
    a, b = np.meshgrid(special, special)
    rng = np.random.default_rng(3)
    a = np.concatenate([a.ravel(), rng.normal(0.0, 2.0, 1000)])
    b = np.concatenate([b.ravel(), rng.normal(0.0, 2.0, 1000)])
    for lo, hi in [(-1.0, 1.0), (0.0, 0.0), (-0.0, 0.0), (-math.inf, 2.0)]:
        out = _minmax(a, b, lo, hi).view(np.int64)
        assert np.array_equal(out[0], out[1])
        assert np.array_equal(out[2], out[3])
        assert np.array_equal(out[4], out[5])


def test_a_loop_of_clip_is_vectorised():
    """The point of vmax and clip: one select each, which a loop over lanes packs."""
    @njit(error_model=ERROR_MODEL)
    def loop(xs, out):
        for i in range(xs.size):
            out[i] = clip(xs[i] * 1.5, -1.0, 1.0)

    xs = np.linspace(-3, 3, 64)
    out = np.empty(64)
    loop(xs, out)
    asm = next(iter(loop.inspect_asm().values()))
    assert "mulpd" in asm
    assert np.array_equal(out, np.clip(xs * 1.5, -1.0, 1.0))


def test_sincos2_is_sincos_of_each_angle_and_nan_beyond_the_range_in_lanes():
    """The pair FL's and the geometric law's steps take: (sin a, cos a, sin b, cos b), the bits
    of `sincos` of each; the lane form NaN where an angle is beyond SINCOS_MAX."""
    from quadctl._vecmath import sincos2, sincos2_lanes

    rng = np.random.default_rng(5)
    for a, b in zip(rng.uniform(-4, 4, 200), rng.uniform(-4, 4, 200)):
        want = (*sincos(a), *sincos(b))
        assert np.array(sincos2(a, b)).tobytes() == np.array(want).tobytes()
        assert np.array(sincos2_lanes(a, b)).tobytes() == np.array(want).tobytes()
    big = 2.0 * SINCOS_MAX
    lanes = sincos2_lanes(0.3, big)
    assert lanes[:2] == sincos(0.3) and all(np.isnan(lanes[2:]))
    assert sincos2(0.3, big)[2:] == (math.sin(big), math.cos(big))
