"""The quadrotor vector field, eqs. (5)-(10) with the ground effect (3) of Lee, Kim & Sastry (2009).

State order: ``[x, y, z, phi, theta, psi, dx, dy, dz, dphi, dtheta, dpsi]``; input
``u = [u1, u2, u3, u4]`` of eq. (4). The functions here are pure and compiled with numba so that
the simulator's hot loop can call them; they also run from plain Python.
"""

from __future__ import annotations

import math

import numpy as np
from quadctl._jit import hot
from quadctl._vecmath import clip, sincos, sincos_lanes

from quadctl.plant.params import (
    PP_A, PP_ALLOC, PP_DX, PP_DY, PP_DZ, PP_FMAX, PP_FMIN, PP_G, PP_GE, PP_L, PP_MIX, PP_S1,
    PP_S2, PP_S3, PP_S4, PP_Z0, PP_ZCG,
)

N_STATE = 12
N_INPUT = 4
STATE_NAMES = ("x", "y", "z", "phi", "theta", "psi", "dx", "dy", "dz", "dphi", "dtheta", "dpsi")
INPUT_NAMES = ("u1", "u2", "u3", "u4")


@hot
def ground_effect(z, A, z_cg, z0):
    """Ground-effect acceleration g_r(z) of eq. (3) [m/s^2]; zero outside 0 < z <= z0."""
    if z > 0.0 and z <= z0:
        return A / ((z + z_cg) * (z + z_cg)) - A / ((z0 + z_cg) * (z0 + z_cg))
    return 0.0


def ground_effect_array(z, A, z_cg, z0):
    """`ground_effect` of every height in the array `z`, with the same IEEE operations in the
    same order (numpy's float64 arithmetic), so the same bits as calling it on each."""
    z = np.asarray(z, dtype=float)
    inside = (z > 0.0) & (z <= z0)
    with np.errstate(divide="ignore", invalid="ignore"):
        g = A / ((z + z_cg) * (z + z_cg)) - A / ((z0 + z_cg) * (z0 + z_cg))
    return np.where(inside, g, 0.0)


@hot
def attitude_trig(x):
    """(sin phi, cos phi, sin theta, cos theta, sin psi, cos psi) of the state x
    (`quadctl._vecmath.sincos`)."""
    sph, cph = sincos(x[3])
    sth, cth = sincos(x[4])
    sps, cps = sincos(x[5])
    return (sph, cph, sth, cth, sps, cps)


@hot
def attitude_trig_lanes(x):
    """`attitude_trig` for a loop over lanes: the same bits, or NaNs where an angle is beyond
    `quadctl._vecmath.SINCOS_MAX` (the lane is then recomputed with `attitude_trig`)."""
    sph, cph = sincos_lanes(x[3])
    sth, cth = sincos_lanes(x[4])
    sps, cps = sincos_lanes(x[5])
    return (sph, cph, sth, cth, sps, cps)


# Largest angle increment for which `shifted_trig` uses the series; beyond it, `sincos` of the
# angle itself. On |d| <= 1/16 the first omitted terms, d^11/11! of sin d and d^12/12! of
# cos d - 1, are below 3e-20 relative to the series' values: far under one ulp.
SHIFT_MAX = 0.0625


@hot
def _shift_series(s0, c0, d):
    """(sin, cos) of a0 + d from s0 = sin a0, c0 = cos a0 by the addition theorem, sin d and
    cos d - 1 from their Taylor series (Horner in d^2), written as corrections to s0 and c0 so
    that nothing cancels."""
    d2 = d * d
    sd = d * (1.0 + d2 * (-1.0 / 6.0 + d2 * (1.0 / 120.0 + d2 * (-1.0 / 5040.0
                                                             + d2 * (1.0 / 362880.0)))))
    cm1 = d2 * (-0.5 + d2 * (1.0 / 24.0 + d2 * (-1.0 / 720.0 + d2 * (1.0 / 40320.0
                                                               + d2 * (-1.0 / 3628800.0)))))
    return s0 + (s0 * cm1 + c0 * sd), c0 + (c0 * cm1 - s0 * sd)


@hot
def _shift(s0, c0, d, angle):
    """(sin, cos) of `angle` = a0 + d: `_shift_series` for |d| <= SHIFT_MAX, else (or for a
    non-finite d) `sincos(angle)`. Within half an ulp of the exact sin and cos of a0 + d; it
    agrees with libm on the rounded sum `angle` to a few ulp for |angle| up to about pi
    (tested), and further out the difference is the rounding of a0 + d, not this formula's."""
    if not abs(d) <= SHIFT_MAX:
        return sincos(angle)
    return _shift_series(s0, c0, d)


@hot
def _shift_lanes(s0, c0, d, angle):
    """`_shift` without a branch: NaN where |d| > SHIFT_MAX (the lane is recomputed)."""
    s, c = _shift_series(s0, c0, d)
    inside = abs(d) <= SHIFT_MAX
    return (s if inside else math.nan), (c if inside else math.nan)


@hot
def shifted_trig(tr, x, d_phi, d_theta, d_psi):
    """`attitude_trig(x)` for a state x whose angles are those of `tr` plus (d_phi, d_theta,
    d_psi): the RK4 stages, whose angles move by h/2 or h times a rate within a step."""
    sph, cph = _shift(tr[0], tr[1], d_phi, x[3])
    sth, cth = _shift(tr[2], tr[3], d_theta, x[4])
    sps, cps = _shift(tr[4], tr[5], d_psi, x[5])
    return (sph, cph, sth, cth, sps, cps)


@hot
def shifted_trig_lanes(tr, x, d_phi, d_theta, d_psi):
    """`shifted_trig` for a loop over lanes: the same bits where the series applies, else NaN."""
    sph, cph = _shift_lanes(tr[0], tr[1], d_phi, x[3])
    sth, cth = _shift_lanes(tr[2], tr[3], d_theta, x[4])
    sps, cps = _shift_lanes(tr[4], tr[5], d_psi, x[5])
    return (sph, cph, sth, cth, sps, cps)


@hot
def derivative_trig(x, tr, u, p):
    """dx/dt of eqs. (5)-(10) as a 12-tuple, given the attitude's sines and cosines `tr`
    (`attitude_trig(x)`); `x` is a 12-tuple or array.

    `p` is the flat vector of `PlantParams.to_array`; the input scales p[PP_S1..PP_S4] model a
    controller whose nominal mass/inertia differ from the vehicle's (1.0 by default), and
    p[PP_DX..PP_DZ] are constant disturbance accelerations (zero by default). Returning a tuple
    lets the compiled RK4 keep the state in registers.
    """
    sph, cph, sth, cth, sps, cps = tr
    u1 = u[0] * p[PP_S1]
    gr = 0.0
    if p[PP_GE] != 0.0:
        gr = ground_effect(x[2], p[PP_A], p[PP_ZCG], p[PP_Z0])
    return (
        x[6], x[7], x[8], x[9], x[10], x[11],
        u1 * (cph * sth * cps + sph * sps) + p[PP_DX],   # (5)
        u1 * (cph * sth * sps - sph * cps) + p[PP_DY],   # (6)
        u1 * cph * cth - p[PP_G] + gr + p[PP_DZ],        # (7)
        u[1] * p[PP_S2] * p[PP_L],                       # (8)
        u[2] * p[PP_S3] * p[PP_L],                       # (9)
        u[3] * p[PP_S4],                                 # (10)
    )


@hot
def derivative(t, x, u, p):
    """dx/dt of eqs. (5)-(10) as a 12-tuple; `x` is a 12-tuple or array (the pure vector field).
    See `derivative_trig` for `p`."""
    return derivative_trig(x, attitude_trig(x), u, p)


@hot
def vector_field(t, x, u, p, xdot):
    """`derivative` written into the array `xdot`."""
    d = derivative(t, x, u, p)
    for i in range(N_STATE):
        xdot[i] = d[i]


@hot
def _clipped_force(p, i, u):
    """Rotor force F_i = (MIX u)_i of the mixer, clipped to the rotor's range."""
    F = (p[PP_MIX + 4 * i] * u[0] + p[PP_MIX + 4 * i + 1] * u[1]
         + p[PP_MIX + 4 * i + 2] * u[2] + p[PP_MIX + 4 * i + 3] * u[3])
    return clip(F, p[PP_FMIN], p[PP_FMAX])


@hot
def limit_rotor_forces(u, p):
    """Replace u by what the rotors produce when each force of the mixer is clipped to
    [p[PP_FMIN], p[PP_FMAX]]: u <- ALLOC clip(MIX u), eq. (4). Does nothing when unlimited."""
    if p[PP_FMIN] == -np.inf and p[PP_FMAX] == np.inf:
        return
    F0 = _clipped_force(p, 0, u)
    F1 = _clipped_force(p, 1, u)
    F2 = _clipped_force(p, 2, u)
    F3 = _clipped_force(p, 3, u)
    for i in range(4):
        a = PP_ALLOC + 4 * i
        u[i] = p[a] * F0 + p[a + 1] * F1 + p[a + 2] * F2 + p[a + 3] * F3


def f(t, x, u, p):
    """Allocating convenience form of `vector_field`: returns dx/dt (for scipy and tests)."""
    xdot = np.empty(N_STATE)
    vector_field(t, np.asarray(x, dtype=np.float64), np.asarray(u, dtype=np.float64),
                 np.asarray(p, dtype=np.float64), xdot)
    return xdot


def small_angle_accelerations(x, u, g=9.81, l=1.0):
    """Design model (14)-(19): the small-angle, ground-effect-free accelerations used by FL."""
    phi, theta = x[3], x[4]
    u1, u2, u3, u4 = u
    return np.array([
        u1 * np.sin(theta),                       # (14)
        -u1 * np.sin(phi),                        # (15)
        u1 * np.cos(phi) * np.cos(theta) - g,     # (16)
        u2 * l,                                   # (17)
        u3 * l,                                   # (18)
        u4,                                       # (19)
    ])
