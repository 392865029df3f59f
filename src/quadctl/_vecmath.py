"""Sine and cosine that the compiler can vectorise across lanes (`quadctl.sim.lanes`).

numba's vector math library path (SVML) is not available with the llvmlite wheels, and a call
to libm's `sin` inside a loop stops LLVM from vectorising that loop. `sincos_lanes` is written
with arithmetic, `floor` and selects only, so a loop over lanes that calls it compiles to SIMD
instructions; `sincos` is the same formula with libm as the fall-back outside its range, for
scalar code. Both give the same bits wherever the formula applies (|x| <= SINCOS_MAX), so that a
run computed in a lane and the same run computed alone agree exactly.

The formula (Cody & Waite 1980; the constants of fdlibm's `__ieee754_rem_pio2`):

    q = round(x 2/pi),  r = ((x - q P1) - q P2) - q P3,   |r| <= pi/4,

with pi/2 = P1 + P2 + P3 split so that q P1 and q P2 are exact for |q| < 2^20; then the Taylor
series of sin r to r^15 and of cos r to r^16 (the first omitted terms are below 5e-17 and
3e-18 on |r| <= pi/4), and the quadrant q mod 4 picks (sin, cos) among (s, c), (c, -s), (-s, -c),
(-c, s). Tested against libm to within 2 ulp of |x| on [-SINCOS_MAX, SINCOS_MAX]
(tests/test_vecmath.py).
"""

from __future__ import annotations

import math

import numpy as np

from quadctl._jit import hot

# Largest |x| the reduction is used for (q < 2^17 here, far inside its exact range 2^20);
# beyond it `sincos` calls libm and `sincos_lanes` returns NaN (the caller recomputes the lane
# with the scalar code: `quadctl.sim.lanes`).
SINCOS_MAX = 1.0e5

_TWO_OVER_PI = 6.36619772367581382433e-01
_P1 = 1.57079632673412561417e+00   # first 33 bits of pi/2
_P2 = 6.07710050630396597660e-11   # next 33 bits
_P3 = 2.02226624871116645580e-21   # pi/2 - P1 - P2

# Taylor coefficients (-1)^k / (2k+1)! and (-1)^k / (2k)!.
_S3 = -1.0 / 6.0
_S5 = 1.0 / 120.0
_S7 = -1.0 / 5040.0
_S9 = 1.0 / 362880.0
_S11 = -1.0 / 39916800.0
_S13 = 1.0 / 6227020800.0
_S15 = -1.0 / 1307674368000.0
_C2 = -0.5
_C4 = 1.0 / 24.0
_C6 = -1.0 / 720.0
_C8 = 1.0 / 40320.0
_C10 = -1.0 / 3628800.0
_C12 = 1.0 / 479001600.0
_C14 = -1.0 / 87178291200.0
_C16 = 1.0 / 20922789888000.0


@hot
def _sincos_reduced(x):
    """(sin x, cos x) by the reduction and series above, without a range check.

    The floors are numpy's, floats: numba's `math.floor` returns an int64 (Python's int), and
    AVX2 has no vector conversion between double and int64 (AVX-512DQ has), so with it LLVM's
    cost model kept every lane loop that calls this scalar on CPUs without AVX-512 (0.7.2;
    the same values: q is an integer far below 2^53)."""
    q = np.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - q * _P1) - q * _P2) - q * _P3
    r2 = r * r
    s = r + r * r2 * (_S3 + r2 * (_S5 + r2 * (_S7 + r2 * (_S9 + r2 * (_S11 + r2 * (
        _S13 + r2 * _S15))))))
    c = 1.0 + r2 * (_C2 + r2 * (_C4 + r2 * (_C6 + r2 * (_C8 + r2 * (_C10 + r2 * (
        _C12 + r2 * (_C14 + r2 * _C16)))))))
    n = q - 4.0 * np.floor(0.25 * q)         # the quadrant, 0..3
    sin_x = s if n == 0.0 else (c if n == 1.0 else (-s if n == 2.0 else -c))
    cos_x = c if n == 0.0 else (-s if n == 1.0 else (-c if n == 2.0 else s))
    return sin_x, cos_x


@hot
def sincos(x):
    """(sin x, cos x): the vectorisable formula for |x| <= SINCOS_MAX, else libm."""
    if abs(x) <= SINCOS_MAX:
        return _sincos_reduced(x)
    return math.sin(x), math.cos(x)


@hot
def sincos_lanes(x):
    """(sin x, cos x) for |x| <= SINCOS_MAX, else (nan, nan): branch-free, for loops over lanes.
    A NaN marks the lane for recomputation by the scalar code (`sincos`)."""
    s, c = _sincos_reduced(x)
    inside = abs(x) <= SINCOS_MAX
    return (s if inside else math.nan), (c if inside else math.nan)


@hot
def sincos2(a, b):
    """(sin a, cos a, sin b, cos b) by `sincos`: the sines and cosines of a measured roll and
    pitch, as FL's and the geometric law's steps (and the PID cascade's Euler kinematics) take
    them, in the formula their lane steps vectorise (`sincos2_lanes`)."""
    sa, ca = sincos(a)
    sb, cb = sincos(b)
    return sa, ca, sb, cb


@hot
def sincos2_lanes(a, b):
    """`sincos2` without a branch, for loops over lanes: NaN beyond SINCOS_MAX
    (`sincos_lanes`), where the lane then takes the scalar step."""
    sa, ca = sincos_lanes(a)
    sb, cb = sincos_lanes(b)
    return sa, ca, sb, cb


@hot
def vmax(a, b):
    """max(a, b) as numba's builtin computes it (b if b > a else a; a NaN `a` stays NaN), as one
    select: the builtin is a call, which keeps a loop over lanes from vectorising (measured:
    FL's lane step went from scalar to 8-wide when its guard's `max` became this)."""
    return b if b > a else a


@hot
def vmin(a, b):
    """min(a, b) as numba's builtin computes it (b if b < a else a), as one select."""
    return b if b < a else a


@hot
def clip(value, lo, hi):
    """min(max(value, lo), hi) with the builtins' bits (`vmax`, `vmin`): two selects."""
    return vmin(vmax(value, lo), hi)
