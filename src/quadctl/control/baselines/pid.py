"""A cascaded PID controller with the structure of the PX4 multicopter stack, flown on the plant of
Lee, Kim & Sastry (2009).

Source: PX4 Autopilot documentation, "Controller Diagrams", Multicopter Control Architecture
(https://docs.px4.io/main/en/flight_stack/controller_diagrams.html), and the modules it
describes: mc_pos_control (position P -> velocity PID -> acceleration to thrust and attitude
setpoint with a tilt limit), mc_att_control (quaternion attitude P with the reduced attitude,
D. Brescianini, M. Hehn, R. D'Andrea, "Nonlinear quadrocopter attitude control", ETH Zurich
technical report, 2013) and mc_rate_control (body-rate PID, integrator limited against wind-up).
The loops, from the outside in (inertial frame, z up; e3 = [0, 0, 1]):

1. Position P, reference velocity as feed-forward:
   v_sp = v_d + K_p (p_d - p), |v_sp,xy| <= v_max,xy, -v_max,down <= v_sp,z <= v_max,up.
2. Velocity PID, reference acceleration as feed-forward:
   a_sp = a_d + K_v (v_sp - v) + I_v - K_dv (a - a_d), I_v' = K_iv (v_sp - v) with clamping
   anti-windup (no integration of an axis pushing a saturated output further, |I_v| <= I_max).
   The acceleration a is the model's a = u1_prev R e3 - g e3 (last thrust, measured attitude),
   standing in for PX4's accelerometer-based estimate.
3. Acceleration to thrust and attitude (PositionControl::_accelerationControl):
   b_z = normalize(a_sp,x, a_sp,y, g) (PX4's decoupled default; `couple_vertical` adds a_sp,z),
   tilted back to tilt_max if beyond it; u1 = (g + a_sp,z) / (b_z . e3) clipped to
   [u1_min, u1_max]; R_sp = [b_x, b_y, b_z] with b_x = normalize([-sin psi_d, cos psi_d, 0] x b_z)
   (ControlMath::bodyzToAttitude).
4. Attitude P on quaternions (AttitudeControl::update): the reduced attitude q_red turns the
   measured thrust axis onto b_z by the shortest arc; the yaw about b_z is then scaled by the
   yaw weight w; q_e = q^-1 q_d, Omega_sp = K_att 2 vec(q_e) (yaw gain K_att,psi / w) +
   psi_d' R^T e3, each component clipped to the rate limit.
5. Body-rate PID (RateControl::update): Omega_sp' = K_r (Omega_sp - Omega) + I_r - K_dr alpha,
   alpha the derivative of the measured body rate through a first-order low-pass (PX4's
   IMU_DGYRO_CUTOFF), I_r' = f_i K_ir (Omega_sp - Omega), f_i = max(0, 1 - (e / 400 deg/s)^2),
   |I_r| <= I_r,max.
6. The paper's inputs: eta'' = W^-1 (Omega_sp' - W' eta') (`euler_accelerations`), u2 = phi''/l,
   u3 = theta''/l, u4 = psi''.

State (advanced in place every control step): velocity integrators (3), rate integrators (3),
the previous body rate (3), the filtered angular acceleration (3), the previous thrust u1.
Compiled with numba (`quadctl.control.compiled`): scalar code, no arrays allocated. It has no
lane step (`Controller.step_lanes`): the yaw weighting of the attitude P takes acos and asin of
each vehicle's quaternion error (and the cosine and sine of the results): libm calls, which
stop a loop over lanes from vectorising (quadctl has vectorisable forms of sin and cos only,
`quadctl._vecmath`). The lane engine calls `pid_step` lane by lane.
"""

from __future__ import annotations

import math
from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import Field

from quadctl._vecmath import clip
from quadctl.control.baselines.geometric import _cross, euler_accelerations
from quadctl.control.interface import (
    R_ACC, R_DPSI, R_POS, R_PSI, R_VEL, Y_EULER, Y_EULER_RATES, Y_OMEGA, Y_POS, Y_R, Y_VEL,
    Controller, compiled,
)

Pos = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]

# Parameter vector.
PI_KP_XY = 0        # position P [1/s]
PI_KP_Z = 1
PI_KV_XY = 2        # velocity P [1/s]
PI_KV_Z = 3
PI_KIV_XY = 4       # velocity I [1/s^2]
PI_KIV_Z = 5
PI_KDV_XY = 6       # velocity D [-]
PI_KDV_Z = 7
PI_IV_MAX = 8       # |velocity integrator| limit [m/s^2]
PI_V_XY = 9         # velocity setpoint limits [m/s]
PI_V_UP = 10
PI_V_DOWN = 11
PI_COS_TILT = 12    # cos(tilt_max), sin(tilt_max)
PI_SIN_TILT = 13
PI_COUPLE = 14      # 1.0: b_z includes a_sp,z
PI_U1MIN = 15       # thrust clip [m/s^2]
PI_U1MAX = 16
PI_KATT = 17        # attitude P [1/s]: roll, pitch, yaw (yaw already divided by the weight)
PI_YAW_W = 20       # yaw weight w
PI_RATE_MAX = 21    # body-rate limits [rad/s]: cp[21:24]
PI_KR = 24          # rate P [1/s]: cp[24:27]
PI_KIR = 27         # rate I [1/s^2]: cp[27:30]
PI_KDR = 30         # rate D [-]: cp[30:33]
PI_IR_MAX = 33      # |rate integrator| limit [rad/s^2]
PI_LP = 34          # low-pass coefficient of the angular acceleration, 1 - exp(-2 pi f_c T)
PI_G = 35
PI_L = 36
PI_T = 37           # control period [s]
N_PI_PARAMS = 38
# State.
PS_IV = 0           # velocity integrators x, y, z [m/s^2]
PS_IR = 3           # rate integrators p, q, r [rad/s^2]
PS_W = 6            # previous measured body rate [rad/s]
PS_ALPHA = 9        # filtered angular acceleration [rad/s^2]
PS_U1 = 12          # previous thrust [m/s^2]
N_PI_STATE = 13
PI_INTERNALS = ("vel_sp_x", "vel_sp_y", "vel_sp_z", "acc_sp_x", "acc_sp_y", "acc_sp_z",
                "rate_sp_p", "rate_sp_q", "rate_sp_r", "int_vx", "int_vy", "int_vz",
                "int_p", "int_q", "int_r")
# PX4 RateControl: the I gain fades with the rate error, f_i = max(0, 1 - (e / 400 deg/s)^2).
I_FACTOR_RATE = math.radians(400.0)


@compiled
def quat_mul(a0, a1, a2, a3, b0, b1, b2, b3):
    """Hamilton product a b of quaternions (w, x, y, z)."""
    return (a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)


@compiled
def quat_from_dcm(r00, r01, r02, r10, r11, r12, r20, r21, r22):
    """Unit quaternion (w, x, y, z) of the rotation matrix R (body to world), w >= 0
    (Shepperd's method, as PX4's matrix library)."""
    tr = r00 + r11 + r22
    if tr > 0.0:
        s = math.sqrt(tr + 1.0)
        w = 0.5 * s
        s = 0.5 / s
        return w, (r21 - r12) * s, (r02 - r20) * s, (r10 - r01) * s
    if r00 >= r11 and r00 >= r22:
        s = math.sqrt(1.0 + r00 - r11 - r22)
        x = 0.5 * s
        s = 0.5 / s
        q = ((r21 - r12) * s, x, (r01 + r10) * s, (r02 + r20) * s)
    elif r11 >= r22:
        s = math.sqrt(1.0 + r11 - r00 - r22)
        yy = 0.5 * s
        s = 0.5 / s
        q = ((r02 - r20) * s, (r01 + r10) * s, yy, (r12 + r21) * s)
    else:
        s = math.sqrt(1.0 + r22 - r00 - r11)
        z = 0.5 * s
        s = 0.5 / s
        q = ((r10 - r01) * s, (r02 + r20) * s, (r12 + r21) * s, z)
    if q[0] < 0.0:
        return -q[0], -q[1], -q[2], -q[3]
    return q


@compiled
def _normalize(x, y, z):
    n = math.sqrt(x * x + y * y + z * z)
    return x / n, y / n, z / n


@compiled
def _qnormalize(a0, a1, a2, a3):
    n = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2 + a3 * a3)
    return a0 / n, a1 / n, a2 / n, a3 / n


@compiled
def attitude_p(cp, R, bx, by, bz):
    """Body-rate setpoint of PX4's quaternion attitude P (AttitudeControl::update) for the
    attitude setpoint R_sp = [bx, by, bz] (tuples of its columns) and the measured R (a tuple of
    the 9 row-major entries); without the yaw-rate feed-forward and the rate limit."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    q0, q1, q2, q3 = quat_from_dcm(r00, r01, r02, r10, r11, r12, r20, r21, r22)
    d0, d1, d2, d3 = quat_from_dcm(bx[0], by[0], bz[0], bx[1], by[1], bz[1],
                                   bx[2], by[2], bz[2])
    # Reduced attitude: the shortest arc from the measured thrust axis e_z to the desired b_z.
    ezx = r02
    ezy = r12
    ezz = r22
    cx, cy, cz = _cross(ezx, ezy, ezz, bz[0], bz[1], bz[2])
    dot = ezx * bz[0] + ezy * bz[1] + ezz * bz[2]
    a0, a1, a2, a3 = _qnormalize(dot + 1.0, cx, cy, cz)
    if abs(a1) > 1.0 - 1e-5 or abs(a2) > 1.0 - 1e-5:
        red0, red1, red2, red3 = d0, d1, d2, d3      # thrust axes opposite: full attitude
    else:
        red0, red1, red2, red3 = quat_mul(a0, a1, a2, a3, q0, q1, q2, q3)
    # Mix: q_mix = q_red^-1 q_d is a rotation about z; keep the fraction w of its angle.
    m0, m1, m2, m3 = quat_mul(red0, -red1, -red2, -red3, d0, d1, d2, d3)
    if m0 < 0.0:
        m0 = -m0
        m3 = -m3
    m0 = clip(m0, -1.0, 1.0)
    m3 = clip(m3, -1.0, 1.0)
    w = cp[PI_YAW_W]
    e0, e1, e2, e3 = quat_mul(red0, red1, red2, red3, math.cos(w * math.acos(m0)), 0.0, 0.0,
                              math.sin(w * math.asin(m3)))
    # Error q_e = q^-1 q_d, its vector part (sin of half the angle times the axis) times 2.
    f0, f1, f2, f3 = quat_mul(q0, -q1, -q2, -q3, e0, e1, e2, e3)
    if f0 < 0.0:
        f1 = -f1
        f2 = -f2
        f3 = -f3
    return (2.0 * f1 * cp[PI_KATT], 2.0 * f2 * cp[PI_KATT + 1], 2.0 * f3 * cp[PI_KATT + 2])


@compiled
def pid_step(cp, cs, t, y, r, u, internals, work):
    """One control step of the PX4-structured cascade (module docstring, steps 1-6)."""
    g = cp[PI_G]
    T = cp[PI_T]
    # 1. Position P -> velocity setpoint, with the reference velocity as feed-forward.
    vsx = r[R_VEL] + cp[PI_KP_XY] * (r[R_POS] - y[Y_POS])
    vsy = r[R_VEL + 1] + cp[PI_KP_XY] * (r[R_POS + 1] - y[Y_POS + 1])
    vsz = r[R_VEL + 2] + cp[PI_KP_Z] * (r[R_POS + 2] - y[Y_POS + 2])
    vh = math.sqrt(vsx * vsx + vsy * vsy)
    if vh > cp[PI_V_XY]:
        vsx *= cp[PI_V_XY] / vh
        vsy *= cp[PI_V_XY] / vh
    vsz = clip(vsz, -cp[PI_V_DOWN], cp[PI_V_UP])
    # 2. Velocity PID -> acceleration setpoint, with the reference acceleration as
    # feed-forward; D on the model's acceleration from the last thrust and the measured R.
    u1p = cs[PS_U1]
    evx = vsx - y[Y_VEL]
    evy = vsy - y[Y_VEL + 1]
    evz = vsz - y[Y_VEL + 2]
    r02 = y[Y_R + 2]
    r12 = y[Y_R + 5]
    r22 = y[Y_R + 8]
    asx = (r[R_ACC] + cp[PI_KV_XY] * evx + cs[PS_IV]
           - cp[PI_KDV_XY] * (u1p * r02 - r[R_ACC]))
    asy = (r[R_ACC + 1] + cp[PI_KV_XY] * evy + cs[PS_IV + 1]
           - cp[PI_KDV_XY] * (u1p * r12 - r[R_ACC + 1]))
    asz = (r[R_ACC + 2] + cp[PI_KV_Z] * evz + cs[PS_IV + 2]
           - cp[PI_KDV_Z] * (u1p * r22 - g - r[R_ACC + 2]))
    # 3. Acceleration -> thrust axis (tilt-limited) and collective thrust.
    zf = g + asz if cp[PI_COUPLE] != 0.0 else g
    if zf < 1e-3 * g:
        zf = 1e-3 * g
    bzx, bzy, bzz = _normalize(asx, asy, zf)
    tilt_limited = False
    if bzz < cp[PI_COS_TILT]:
        h = math.sqrt(bzx * bzx + bzy * bzy)
        bzx *= cp[PI_SIN_TILT] / h
        bzy *= cp[PI_SIN_TILT] / h
        bzz = cp[PI_COS_TILT]
        tilt_limited = True
    u1 = (g + asz) / bzz
    sat_hi = u1 >= cp[PI_U1MAX]
    sat_lo = u1 <= cp[PI_U1MIN]
    u1 = clip(u1, cp[PI_U1MIN], cp[PI_U1MAX])
    # Clamping anti-windup of the velocity integrators.
    ki = cp[PI_KIV_XY] * T
    lim = cp[PI_IV_MAX]
    if not (tilt_limited and evx * asx + evy * asy > 0.0):
        cs[PS_IV] = clip(cs[PS_IV] + ki * evx, -lim, lim)
        cs[PS_IV + 1] = clip(cs[PS_IV + 1] + ki * evy, -lim, lim)
    if not ((sat_hi and evz > 0.0) or (sat_lo and evz < 0.0)):
        cs[PS_IV + 2] = clip(cs[PS_IV + 2] + cp[PI_KIV_Z] * T * evz, -lim, lim)
    # Attitude setpoint from the thrust axis and psi_d (ControlMath::bodyzToAttitude).
    cps = math.cos(r[R_PSI])
    sps = math.sin(r[R_PSI])
    bxx, bxy, bxz = _cross(-sps, cps, 0.0, bzx, bzy, bzz)
    bxx, bxy, bxz = _normalize(bxx, bxy, bxz)
    byx, byy, byz = _cross(bzx, bzy, bzz, bxx, bxy, bxz)
    # 4. Attitude P -> body-rate setpoint (+ yaw-rate feed-forward about the world z axis).
    R = (y[Y_R], y[Y_R + 1], r02, y[Y_R + 3], y[Y_R + 4], r12, y[Y_R + 6], y[Y_R + 7], r22)
    wsp, wsq, wsr = attitude_p(cp, R, (bxx, bxy, bxz), (byx, byy, byz), (bzx, bzy, bzz))
    dpsi_d = r[R_DPSI]
    wsp = clip(wsp + y[Y_R + 6] * dpsi_d, -cp[PI_RATE_MAX], cp[PI_RATE_MAX])
    wsq = clip(wsq + y[Y_R + 7] * dpsi_d, -cp[PI_RATE_MAX + 1], cp[PI_RATE_MAX + 1])
    wsr = clip(wsr + r22 * dpsi_d, -cp[PI_RATE_MAX + 2], cp[PI_RATE_MAX + 2])
    # 5. Body-rate PID -> body angular acceleration; D on the low-passed derivative of the
    # measured rate.
    Wp = y[Y_OMEGA]
    Wq = y[Y_OMEGA + 1]
    Wr = y[Y_OMEGA + 2]
    c = cp[PI_LP]
    alp = cs[PS_ALPHA] + c * ((Wp - cs[PS_W]) / T - cs[PS_ALPHA])
    alq = cs[PS_ALPHA + 1] + c * ((Wq - cs[PS_W + 1]) / T - cs[PS_ALPHA + 1])
    alr = cs[PS_ALPHA + 2] + c * ((Wr - cs[PS_W + 2]) / T - cs[PS_ALPHA + 2])
    ep = wsp - Wp
    eq = wsq - Wq
    er = wsr - Wr
    ap = cp[PI_KR] * ep + cs[PS_IR] - cp[PI_KDR] * alp
    aq = cp[PI_KR + 1] * eq + cs[PS_IR + 1] - cp[PI_KDR + 1] * alq
    ar = cp[PI_KR + 2] * er + cs[PS_IR + 2] - cp[PI_KDR + 2] * alr
    ilim = cp[PI_IR_MAX]
    fp = max(0.0, 1.0 - (ep / I_FACTOR_RATE) ** 2)
    fq = max(0.0, 1.0 - (eq / I_FACTOR_RATE) ** 2)
    fr = max(0.0, 1.0 - (er / I_FACTOR_RATE) ** 2)
    cs[PS_IR] = clip(cs[PS_IR] + fp * cp[PI_KIR] * ep * T, -ilim, ilim)
    cs[PS_IR + 1] = clip(cs[PS_IR + 1] + fq * cp[PI_KIR + 1] * eq * T, -ilim, ilim)
    cs[PS_IR + 2] = clip(cs[PS_IR + 2] + fr * cp[PI_KIR + 2] * er * T, -ilim, ilim)
    cs[PS_W] = Wp
    cs[PS_W + 1] = Wq
    cs[PS_W + 2] = Wr
    cs[PS_ALPHA] = alp
    cs[PS_ALPHA + 1] = alq
    cs[PS_ALPHA + 2] = alr
    cs[PS_U1] = u1
    # 6. The paper's inputs.
    ddphi, ddtheta, ddpsi = euler_accelerations(
        y[Y_EULER], y[Y_EULER + 1], y[Y_EULER_RATES], y[Y_EULER_RATES + 1],
        y[Y_EULER_RATES + 2], ap, aq, ar)
    u[0] = u1
    u[1] = ddphi / cp[PI_L]
    u[2] = ddtheta / cp[PI_L]
    u[3] = ddpsi
    internals[0] = vsx
    internals[1] = vsy
    internals[2] = vsz
    internals[3] = asx
    internals[4] = asy
    internals[5] = asz
    internals[6] = wsp
    internals[7] = wsq
    internals[8] = wsr
    for i in range(3):
        internals[9 + i] = cs[PS_IV + i]
        internals[12 + i] = cs[PS_IR + i]


class PIDParams(Controller):
    """Cascaded PID with the structure of PX4's multicopter controllers (position P, velocity
    PID, acceleration to thrust and tilt, quaternion attitude P, body-rate PID); see
    docs/baselines.md for the sources and the tuning. Gains act on the paper's normalised
    inputs (accelerations), so the position and velocity gains are PX4's in its own units
    (MPC_*_P, MPC_*_VEL_*_ACC) before tuning.

    Attributes
    ----------
    kind : str
        "pid".
    kp_xy, kp_z : float
        Position P gains [1/s] (PX4 MPC_XY_P 0.95, MPC_Z_P 1.0). Defaults 0.95, 1.0.
    kv_xy, kv_z : float
        Velocity P gains [1/s] (MPC_XY_VEL_P_ACC 1.8, MPC_Z_VEL_P_ACC 4.0). Defaults 1.8, 4.0.
    kiv_xy, kiv_z : float
        Velocity I gains [1/s^2] (MPC_XY_VEL_I_ACC 0.4, MPC_Z_VEL_I_ACC 2.0). Defaults 0.4, 2.0.
    kdv_xy, kdv_z : float
        Velocity D gains on the acceleration error [-] (MPC_XY_VEL_D_ACC 0.2,
        MPC_Z_VEL_D_ACC 0). Defaults 0, 0 (0.2 was tried: docs/baselines.md).
    vel_int_limit : float
        Bound of each velocity integrator [m/s^2]. Default 5.
    vel_max_xy, vel_max_up, vel_max_down : float
        Velocity setpoint limits [m/s] (MPC_XY_VEL_MAX 12, MPC_Z_VEL_MAX_UP 3; PX4's
        MPC_Z_VEL_MAX_DN 1.5 is below the mission's 1.64 m/s descent, so 3). Defaults 12, 3, 3.
    tilt_max_deg : float
        Tilt limit of the thrust axis [deg] (MPC_TILTMAX_AIR 45). Default 45.
    couple_vertical : bool
        Include a_sp,z in the thrust axis (PX4's MPC_ACC_DECOUPLE = 0). Default False.
    k_att : tuple of 3 floats
        Attitude P gains roll, pitch, yaw [1/s] (MC_ROLL_P 6.5, MC_PITCH_P 6.5, MC_YAW_P 2.8).
        Defaults (15, 15, 6.5): PX4's scaled by 15/6.5, tuned (docs/baselines.md).
    yaw_weight : float
        Weight of yaw in the attitude error, in (0, 1] (MC_YAW_WEIGHT 0.4). Default 0.4.
    rate_max_deg : tuple of 3 floats
        Body-rate setpoint limits [deg/s] (MC_ROLLRATE_MAX 220, MC_PITCHRATE_MAX 220,
        MC_YAWRATE_MAX 200). Defaults (220, 220, 200).
    k_rate : tuple of 3 floats
        Rate P gains [1/s] (PX4's are on normalised torque; here on angular acceleration).
        Defaults (60, 60, 60), tuned.
    ki_rate : tuple of 3 floats
        Rate I gains [1/s^2]: PX4's ratios I/P (MC_ROLLRATE_I / _P = 0.2 / 0.15,
        MC_YAWRATE_I / _P = 0.1 / 0.2) times k_rate. Defaults (80, 80, 30).
    kd_rate : tuple of 3 floats
        Rate D gains [s] on the filtered angular acceleration: PX4's ratio D/P
        (MC_ROLLRATE_D / _P = 0.003 / 0.15 s; MC_YAWRATE_D = 0) times k_rate. Defaults
        (1.2, 1.2, 0).
    rate_int_limit : float
        Bound of each rate integrator [rad/s^2]. Default 5.
    dgyro_cutoff_hz : float
        Cut-off of the low-pass on the derivative of the body rate [Hz] (IMU_DGYRO_CUTOFF 30).
        Default 30.
    u1_min_g, u1_max_g : float
        Thrust clip in units of g; defaults 0 and 2.5 (as the sliding mode controller's).
    """

    kind: Literal["pid"] = "pid"
    kp_xy: NonNeg = 0.95
    kp_z: NonNeg = 1.0
    kv_xy: NonNeg = 1.8
    kv_z: NonNeg = 4.0
    kiv_xy: NonNeg = 0.4
    kiv_z: NonNeg = 2.0
    kdv_xy: NonNeg = 0.0
    kdv_z: NonNeg = 0.0
    vel_int_limit: Pos = 5.0
    vel_max_xy: Pos = 12.0
    vel_max_up: Pos = 3.0
    vel_max_down: Pos = 3.0
    tilt_max_deg: Annotated[float, Field(gt=0, lt=90)] = 45.0
    couple_vertical: bool = False
    k_att: tuple[NonNeg, NonNeg, NonNeg] = (15.0, 15.0, 6.5)
    yaw_weight: Annotated[float, Field(gt=0, le=1)] = 0.4
    rate_max_deg: tuple[Pos, Pos, Pos] = (220.0, 220.0, 200.0)
    k_rate: tuple[NonNeg, NonNeg, NonNeg] = (60.0, 60.0, 60.0)
    ki_rate: tuple[NonNeg, NonNeg, NonNeg] = (80.0, 80.0, 30.0)
    kd_rate: tuple[NonNeg, NonNeg, NonNeg] = (1.2, 1.2, 0.0)
    rate_int_limit: Pos = 5.0
    dgyro_cutoff_hz: Pos = 30.0
    u1_min_g: float = 0.0
    u1_max_g: Pos = 2.5

    step: ClassVar = pid_step
    internals: ClassVar[tuple] = PI_INTERNALS
    uses_rotation: ClassVar[bool] = True

    def init(self, model, control_period: float, x0: np.ndarray):
        """Gains, limits and the model's g, l; the state starts with zero integrators, the
        initial body rate, zero angular acceleration and u1 = g."""
        T = control_period
        cp = np.zeros(N_PI_PARAMS)
        cp[PI_KP_XY] = self.kp_xy
        cp[PI_KP_Z] = self.kp_z
        cp[PI_KV_XY] = self.kv_xy
        cp[PI_KV_Z] = self.kv_z
        cp[PI_KIV_XY] = self.kiv_xy
        cp[PI_KIV_Z] = self.kiv_z
        cp[PI_KDV_XY] = self.kdv_xy
        cp[PI_KDV_Z] = self.kdv_z
        cp[PI_IV_MAX] = self.vel_int_limit
        cp[PI_V_XY] = self.vel_max_xy
        cp[PI_V_UP] = self.vel_max_up
        cp[PI_V_DOWN] = self.vel_max_down
        cp[PI_COS_TILT] = math.cos(math.radians(self.tilt_max_deg))
        cp[PI_SIN_TILT] = math.sin(math.radians(self.tilt_max_deg))
        cp[PI_COUPLE] = 1.0 if self.couple_vertical else 0.0
        cp[PI_U1MIN] = self.u1_min_g * model.g
        cp[PI_U1MAX] = self.u1_max_g * model.g
        cp[PI_KATT:PI_KATT + 3] = self.k_att
        cp[PI_KATT + 2] = self.k_att[2] / self.yaw_weight   # PX4 setProportionalGain
        cp[PI_YAW_W] = self.yaw_weight
        cp[PI_RATE_MAX:PI_RATE_MAX + 3] = np.radians(self.rate_max_deg)
        cp[PI_KR:PI_KR + 3] = self.k_rate
        cp[PI_KIR:PI_KIR + 3] = self.ki_rate
        cp[PI_KDR:PI_KDR + 3] = self.kd_rate
        cp[PI_IR_MAX] = self.rate_int_limit
        cp[PI_LP] = 1.0 - math.exp(-2.0 * math.pi * self.dgyro_cutoff_hz * T)
        cp[PI_G] = model.g
        cp[PI_L] = model.l
        cp[PI_T] = T
        cs = np.zeros(N_PI_STATE)
        phi, theta = x0[3], x0[4]
        dphi, dtheta, dpsi = x0[9], x0[10], x0[11]
        cs[PS_W:PS_W + 3] = body_rates(phi, theta, dphi, dtheta, dpsi)
        cs[PS_U1] = model.g
        return cp, cs


def body_rates(phi, theta, dphi, dtheta, dpsi) -> np.ndarray:
    """Body angular velocity W(eta) eta' of the Z-Y-X Euler rates (as the measurement's)."""
    return np.array([dphi - math.sin(theta) * dpsi,
                     math.cos(phi) * dtheta + math.sin(phi) * math.cos(theta) * dpsi,
                     -math.sin(phi) * dtheta + math.cos(phi) * math.cos(theta) * dpsi])
