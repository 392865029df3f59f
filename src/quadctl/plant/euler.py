"""The paper's plant (5)-(10) with ground effect (3) on the plant interface
(`quadctl.plant.interface`): the engine's "euler" plant.

Its state is the paper's 12-state itself, integrated by classic RK4 with the input held over
each plant step; its actuator chain is the optional per-rotor force limit through the mixer
(eq. (4) and its inverse). A controller that outputs a body wrench or rotor thrusts
(`quadctl.control.Controller.output`) is flown too: its output is mapped to u through the
controller's model (eq. (4) and eqs. (8)-(10)) and then takes the same chain.
"""

from __future__ import annotations

from quadctl._jit import fixed_tuple, flat, hot, lane12
from quadctl._jit import lane as at
from quadctl.plant.interface import register_plant
from quadctl.plant.model import (
    attitude_trig, attitude_trig_lanes, derivative_trig, ground_effect, limit_rotor_forces,
    shifted_trig, shifted_trig_lanes,
)
from quadctl.plant.params import (
    N_PLANT_PARAMS, PP_A, PP_ALLOC, PP_FMAX, PP_FMIN, PP_GE, PP_MIX, PP_MODEL, PP_S1, PP_S2, PP_S3,
    PP_S4, PP_Z0, PP_ZCG, PlantParams,
)


@hot
def _axpy(x, a, k):
    """x + a k on 12-tuples."""
    return (x[0] + a * k[0], x[1] + a * k[1], x[2] + a * k[2], x[3] + a * k[3],
            x[4] + a * k[4], x[5] + a * k[5], x[6] + a * k[6], x[7] + a * k[7],
            x[8] + a * k[8], x[9] + a * k[9], x[10] + a * k[10], x[11] + a * k[11])


@hot
def _rk4_sum(x, c, k1, k2, k3, k4):
    """x + c (k1 + 2 k2 + 2 k3 + k4) on 12-tuples."""
    return (x[0] + c * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
            x[1] + c * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
            x[2] + c * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
            x[3] + c * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
            x[4] + c * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]),
            x[5] + c * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]),
            x[6] + c * (k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6]),
            x[7] + c * (k1[7] + 2.0 * k2[7] + 2.0 * k3[7] + k4[7]),
            x[8] + c * (k1[8] + 2.0 * k2[8] + 2.0 * k3[8] + k4[8]),
            x[9] + c * (k1[9] + 2.0 * k2[9] + 2.0 * k3[9] + k4[9]),
            x[10] + c * (k1[10] + 2.0 * k2[10] + 2.0 * k3[10] + k4[10]),
            x[11] + c * (k1[11] + 2.0 * k2[11] + 2.0 * k3[11] + k4[11]))


@hot
def _rk4(trig, shift, x, u, p, h):
    """One classic RK4 step of eqs. (5)-(10) with u held. The attitude's sines and cosines are
    `trig` of the step's start; the stages' angles differ from it by h/2 or h times a rate, and
    theirs follow by the addition theorem (`shift`). (`trig`, `shift`) are (`attitude_trig`,
    `shifted_trig`) or their lane forms, which give the same bits or NaN."""
    a = 0.5 * h
    tr = trig(x)
    k1 = derivative_trig(x, tr, u, p)
    x2 = _axpy(x, a, k1)
    k2 = derivative_trig(x2, shift(tr, x2, a * k1[3], a * k1[4], a * k1[5]), u, p)
    x3 = _axpy(x, a, k2)
    k3 = derivative_trig(x3, shift(tr, x3, a * k2[3], a * k2[4], a * k2[5]), u, p)
    x4 = _axpy(x, h, k3)
    k4 = derivative_trig(x4, shift(tr, x4, h * k3[3], h * k3[4], h * k3[5]), u, p)
    return _rk4_sum(x, h / 6.0, k1, k2, k3, k4)


@hot
def rk4_step(t, x, u, p, h):
    """One classic RK4 step of the plant from t to t + h with u held; returns the new state.

    The state is a 12-tuple (an array is accepted too) so that LLVM keeps it in registers: with
    arrays for the stages it must assume they alias and goes through memory (~40 % slower).
    The sines and cosines of the attitude are `quadctl._vecmath.sincos` (a polynomial; libm
    beyond 1e5 rad) at the step's start; the stages' follow by the addition theorem
    (`quadctl.plant.model.shifted_trig`). libm's sincos was ~35 % of a control step. The lane
    engine evaluates the same formula in SIMD lanes (`rk4_step_lanes`), so that a run gives the
    same bits in a lane as alone.
    """
    return _rk4(attitude_trig, shifted_trig, x, u, p, h)


@hot
def rk4_step_lanes(t, x, u, p, h):
    """`rk4_step` without branches or libm calls, for a loop over lanes that LLVM vectorises:
    the same bits, or NaN where an angle passes `quadctl._vecmath.SINCOS_MAX` or a stage's
    increment `quadctl.plant.model.SHIFT_MAX` (that lane is then recomputed with `rk4_step`)."""
    return _rk4(attitude_trig_lanes, shifted_trig_lanes, x, u, p, h)


@hot
def _as_state(a):
    """The 12-tuple of a state array."""
    return (a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9], a[10], a[11])


@hot
def euler_config(x, p):
    """The state is the paper's 12-state."""
    return x


@hot
def rotor_forces_check(u, p):
    """(max |F_i|, whether a limit clips one) of the forces F = MIX u (eq. (4)) clipped to the
    rotors' range [p[PP_FMIN], p[PP_FMAX]]: a select per rotor, no branch (for the lane loop)."""
    return _forces_check(u, p, p[PP_FMIN], p[PP_FMAX])


@hot
def _forces_check(u, p, lo, hi):
    """`rotor_forces_check` with the range [lo, hi] given: the lane loop reads it before the
    loop, so that the clip selects values, not two addresses to load from (a gather, which
    kept the loop scalar on CPUs without fast gathers; 0.7.2)."""
    f_max = 0.0
    saturated = False
    for i in range(4):
        a = PP_MIX + 4 * i
        f_i = p[a] * u[0] + p[a + 1] * u[1] + p[a + 2] * u[2] + p[a + 3] * u[3]
        clip = f_i < lo or f_i > hi
        f_i = lo if f_i < lo else (hi if f_i > hi else f_i)
        saturated = saturated or clip
        f_max = abs(f_i) if abs(f_i) > f_max else f_max
    return f_max, saturated


@hot
def euler_actuate(u, x, p, cmd):
    """u <- what the rotors produce under the per-rotor force limits (nothing when unlimited);
    cmd = u. Returns (max |F_i| of the forces the rotors produce, by the mixer of the
    controller's model, and whether a limit clipped one of them)."""
    f_max, saturated = rotor_forces_check(u, p)
    if saturated:
        limit_rotor_forces(u, p)
    for i in range(4):
        cmd[i] = u[i]
    return f_max, saturated


@hot
def euler_actuate_lanes(U, CMD, p, FM, SAT, active, n):
    """`euler_actuate` for lanes 0..n-1 (`quadctl.plant.interface`): the limit check in one
    loop over the lanes (vectorised), the clipped lanes' u replaced lane by lane (rare), then
    CMD = U. FM[l], SAT[l] (1.0 / 0.0) receive lane l's results."""
    us = flat(U)
    cs = flat(CMD)
    lo = p[PP_FMIN]
    hi = p[PP_FMAX]
    for i in range(n):
        f_max, saturated = _forces_check(
            (us[at(0, i)], us[at(1, i)], us[at(2, i)], us[at(3, i)]), p, lo, hi)
        FM[i] = f_max
        SAT[i] = 1.0 if saturated else 0.0
    for i in range(n):
        if SAT[i] != 0.0 and active[i]:
            limit_rotor_forces(U[:, i], p)
    for j in range(4):
        for i in range(n):
            cs[at(j, i)] = us[at(j, i)]


@hot
def euler_config_lanes(xs, i, p):
    """`euler_config` of lane i, read from the flat view xs of the lane group's states."""
    return lane12(xs, i)


@hot
def euler_actuate_wrench(w, x, p, cmd):
    """A body wrench w = [T, Mx, My, Mz] [N, N m] as the paper's u through the controller's
    model (m, J1, J2, J3, l), the inverse of `quadctl.plant.rigid_body.paper_input_to_wrench`:
    u1 = T / m (eq. (4)), u2 = Mx / (J1 l), u3 = My / (J2 l) (phi'' = l u2 = Mx / J1, theta'' =
    l u3 = My / J2, eqs. (8)-(9)), u4 = Mz / J3 (psi'' = u4, eq. (10)); then `euler_actuate`.
    The paper's plant has no gyroscopic term: a wrench meant for a rigid body (with its
    omega x J omega) acts here as Euler-angle accelerations."""
    m = PP_MODEL
    w[0] = w[0] / p[m]
    w[1] = w[1] / (p[m + 1] * p[m + 4])
    w[2] = w[2] / (p[m + 2] * p[m + 4])
    w[3] = w[3] / p[m + 3]
    return euler_actuate(w, x, p, cmd)


@hot
def euler_actuate_thrusts(f, x, p, cmd):
    """Rotor thrusts f = [F1, F2, F3, F4] [N] as the paper's u = ALLOC F of eq. (4) (the
    controller's model: its m, J1, J2, J3 and the vehicle's rho); then `euler_actuate` (whose
    rotor limits act on MIX u = F, up to rounding)."""
    a = PP_ALLOC
    f1, f2, f3, f4 = f[0], f[1], f[2], f[3]
    for i in range(4):
        f[i] = (p[a + 4 * i] * f1 + p[a + 4 * i + 1] * f2 + p[a + 4 * i + 2] * f3
                + p[a + 4 * i + 3] * f4)
    return euler_actuate(f, x, p, cmd)


@hot
def euler_advance(t, x, cmd, wind, p, h):
    """One RK4 step (the plant has no aerodynamics: the wind does not act on it)."""
    return rk4_step(t, x, cmd, p, h)


@hot
def euler_advance_lanes(t, X, XN, CMD, WIND, p, h, n):
    """`euler_advance` for lanes 0..n-1 (`quadctl.plant.interface`): one loop over the lanes
    whose body, `rk4_step_lanes`, LLVM compiles to SIMD instructions. The arrays are read
    through flat views with the constant row length LANES (`quadctl._jit.lane`), so that LLVM
    sees unit strides and needs no overlap checks between the rows of one array
    (docs/engine.md). The parameters are a tuple read before the loop (`fixed_tuple`): read
    from the array inside it, they could change with the loop's stores (the arrays might
    alias), so the ground effect's switch stayed a branch in the loop, and LLVM's cost model
    kept the loop scalar on CPUs without AVX-512 (0.7.2). The same values, the same bits."""
    xs = flat(X)
    xn = flat(XN)
    cs = flat(CMD)
    pt = fixed_tuple(p, N_PLANT_PARAMS)
    for i in range(n):
        x = lane12(xs, i)
        u = (cs[at(0, i)], cs[at(1, i)], cs[at(2, i)], cs[at(3, i)])
        x = rk4_step_lanes(t, x, u, pt, h)
        xn[at(0, i)] = x[0]
        xn[at(1, i)] = x[1]
        xn[at(2, i)] = x[2]
        xn[at(3, i)] = x[3]
        xn[at(4, i)] = x[4]
        xn[at(5, i)] = x[5]
        xn[at(6, i)] = x[6]
        xn[at(7, i)] = x[7]
        xn[at(8, i)] = x[8]
        xn[at(9, i)] = x[9]
        xn[at(10, i)] = x[10]
        xn[at(11, i)] = x[11]


@hot
def euler_realised(u, cmd, p):
    """The input the true vehicle receives: u scaled by model / true mass and inertia
    (`quadctl.plant.params.input_scales`), as the vector field applies it."""
    return (u[0] * p[PP_S1], u[1] * p[PP_S2], u[2] * p[PP_S3], u[3] * p[PP_S4])


@hot
def euler_ground(z, p):
    """g_r(z) of eq. (3) when the ground effect is on, else 0 (branch-free: the lane loop's
    metrics read it)."""
    g = ground_effect(z, p[PP_A], p[PP_ZCG], p[PP_Z0])
    return g if p[PP_GE] != 0.0 else 0.0


@hot
def euler_extras(x, cmd, wind, p, out, k):
    """No extra columns."""


PlantParams.state = _as_state
PlantParams.config = euler_config
PlantParams.actuate = euler_actuate
PlantParams.actuate_wrench = euler_actuate_wrench
PlantParams.actuate_thrusts = euler_actuate_thrusts
PlantParams.advance = euler_advance
PlantParams.advance_lanes = euler_advance_lanes
PlantParams.config_lanes = euler_config_lanes
PlantParams.actuate_lanes = euler_actuate_lanes
PlantParams.realised = euler_realised
PlantParams.ground = euler_ground
PlantParams.extras = euler_extras
register_plant(PlantParams)
