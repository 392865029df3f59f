"""Geometric tracking control on SE(3): T. Lee, M. Leok, N. H. McClamroch, "Geometric tracking
control of a quadrotor UAV on SE(3)", 49th IEEE Conference on Decision and Control (CDC), 2010,
pp. 5420-5425 (its eqs. (11)-(20)), flown on the plant of Lee, Kim & Sastry (2009).

With e_x = p - p_d, e_v = v - v_d (inertial frame, z up, so the gravity term changes sign from
the CDC paper's z-down one):

    A    = -k_x e_x - k_v e_v + m g e3 + m p_d''            (the desired force)
    b3d  = A / |A|,   b1c = [cos psi_d, sin psi_d, 0]
    b2d  = b3d x b1c / |b3d x b1c|,   R_d = [b2d x b3d, b2d, b3d]
    f    = A . R e3                                          (collective thrust)
    e_R  = vee(R_d^T R - R^T R_d) / 2,   e_Omega = Omega - R^T R_d Omega_d
    M    = -k_R e_R - k_Omega e_Omega + Omega x J Omega
           - J (hat(Omega) R^T R_d Omega_d - R^T R_d Omega_d')

Omega_d is computed from the reference (``feedforward = "jerk"``): differentiating R_d with
A' = m p_d''' (the feed-forward part of A; the derivatives of the feedback terms are left out,
since they would differentiate the noisy velocity estimate) and psi_d', Omega_d = vee(R_d^T R_d').
Omega_d' is taken as zero. ``feedforward = "zero"`` sets Omega_d = 0 as well.

Two kinds: ``geometric`` outputs the paper's u (below), ``geometric-wrench`` the wrench (f, M)
itself (`Controller.output = "wrench"`), which enters a rigid body's actuator chain at the
allocation (docs/vehicles.md, "The actuator chain").

The paper's plant (5)-(10) takes Euler-angle accelerations, not moments: its attitude obeys
phi'' = l u2, theta'' = l u3, psi'' = u4. The moment M asks for the body angular acceleration
Omega' = J^-1 (M - Omega x J Omega); since Omega = W(eta) eta' for the Z-Y-X angles eta, the
Euler accelerations that realise it are eta'' = W^-1 (Omega' - W' eta') (`euler_accelerations`),
and u2 = phi'' / l, u3 = theta'' / l, u4 = psi''. u1 = f / m in the paper's normalisation of (4).
The Omega x J Omega of M cancels in Omega': the paper's plant has no gyroscopic coupling.

Compiled with numba (`quadctl.control.compiled`): scalar code on local values, no arrays
allocated. R and Omega come from the measurement (``uses_rotation``). The law is written once,
on values (`geometric_law`, `geometric_u_law`, `geometric_wrench_law`), with the feed-forward
switch as a select: the steps apply it to one vehicle, the lane steps (`geometric_step_lanes`,
`geometric_wrench_step_lanes`) to the columns of a lane group (`quadctl.sim.lanes`) in a loop
that LLVM vectorises (square roots are instructions; the sines and cosines of the measured
angles that `euler_accelerations` needs are libm's, taken in a loop of their own before it).
"""

from __future__ import annotations

import math
from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import Field

from quadctl._jit import fixed_tuple, flat
from quadctl._jit import lane as at
from quadctl._vecmath import clip, sincos2, sincos2_lanes
from quadctl.reference.smoothstep import N_REF
from quadctl.control.interface import (
    R_ACC, R_DPSI, R_JERK, R_POS, R_PSI, R_VEL, Y_EULER, Y_EULER_RATES, Y_OMEGA, Y_POS, Y_R,
    Y_VEL, Controller, compiled,
)

Pos = Annotated[float, Field(gt=0)]

# Parameter vector.
GE_KX = 0        # k_x [N/m]
GE_KV = 1        # k_v [N s/m]
GE_KR = 2        # k_R [N m/rad]
GE_KW = 3        # k_Omega [N m s/rad]
GE_M = 4         # model mass [kg]
GE_J = 5         # model J1, J2, J3 [kg m^2]: cp[5:8]
GE_L = 8         # model arm length l [m]
GE_G = 9         # model gravity [m/s^2]
GE_FF = 10       # 1.0: Omega_d from the reference's jerk; 0.0: Omega_d = 0
GE_U1MIN = 11    # clip of u1 = f/m [m/s^2]
GE_U1MAX = 12
N_GE_PARAMS = 13
GE_INTERNALS = ("e_R_x", "e_R_y", "e_R_z", "e_Omega_x", "e_Omega_y", "e_Omega_z", "Psi_R",
                "Omega_d_x", "Omega_d_y", "Omega_d_z")


@compiled
def euler_accelerations_trig(sph, cph, sth, cth, dphi, dtheta, dpsi, ap, aq, ar):
    """`euler_accelerations` from the sines and cosines of phi and theta (sph, cph, sth, cth)
    instead of the angles."""
    # W' eta'
    w0 = -cth * dtheta * dpsi
    w1 = -sph * dphi * dtheta + (cph * cth * dphi - sph * sth * dtheta) * dpsi
    w2 = -cph * dphi * dtheta - (sph * cth * dphi + cph * sth * dtheta) * dpsi
    b0 = ap - w0
    b1 = aq - w1
    b2 = ar - w2
    # W^-1 = [[1, s ph t th, c ph t th], [0, c ph, -s ph], [0, s ph / c th, c ph / c th]]
    inv_c = 1.0 / cth
    ddphi = b0 + (sph * b1 + cph * b2) * sth * inv_c
    ddtheta = cph * b1 - sph * b2
    ddpsi = (sph * b1 + cph * b2) * inv_c
    return ddphi, ddtheta, ddpsi


@compiled
def euler_accelerations(phi, theta, dphi, dtheta, dpsi, ap, aq, ar):
    """Z-Y-X Euler-angle accelerations (phi'', theta'', psi'') that give the body angular
    acceleration (ap, aq, ar): eta'' = W^-1 (Omega' - W' eta'), where Omega = W(eta) eta',

        W = [[1, 0, -sin th], [0, cos ph, sin ph cos th], [0, -sin ph, cos ph cos th]],

    the body rates of `quadctl.sensors.estimation.complete_measurement`. Singular at
    cos theta = 0 (the engine stops a run at |theta| = 90 deg). The sines and cosines are
    `quadctl._vecmath.sincos2`'s."""
    sph, cph, sth, cth = sincos2(phi, theta)
    return euler_accelerations_trig(sph, cph, sth, cth, dphi, dtheta, dpsi, ap, aq, ar)


@compiled
def _cross(ax, ay, az, bx, by, bz):
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@compiled
def _omega_d(cp, r, cps, sps, b3x, b3y, b3z, nA, b1x, b1y, b1z, b2x, b2y, b2z, nC):
    """Omega_d = vee(R_d^T R_d') from the reference's jerk and psi_d' (module docstring), for
    R_d = [b1d, b2d, b3d] with |A| = nA and |b3d x b1c| = nC."""
    m = cp[GE_M]
    dAx = m * r[R_JERK]
    dAy = m * r[R_JERK + 1]
    dAz = m * r[R_JERK + 2]
    p3 = b3x * dAx + b3y * dAy + b3z * dAz
    db3x = (dAx - p3 * b3x) / nA
    db3y = (dAy - p3 * b3y) / nA
    db3z = (dAz - p3 * b3z) / nA
    dpsi = r[R_DPSI]
    t1x, t1y, t1z = _cross(db3x, db3y, db3z, cps, sps, 0.0)
    t2x, t2y, t2z = _cross(b3x, b3y, b3z, -sps * dpsi, cps * dpsi, 0.0)
    dCx = t1x + t2x
    dCy = t1y + t2y
    dCz = t1z + t2z
    p2 = b2x * dCx + b2y * dCy + b2z * dCz
    db2x = (dCx - p2 * b2x) / nC
    db2y = (dCy - p2 * b2y) / nC
    db2z = (dCz - p2 * b2z) / nC
    s1x, s1y, s1z = _cross(db2x, db2y, db2z, b3x, b3y, b3z)
    s2x, s2y, s2z = _cross(b2x, b2y, b2z, db3x, db3y, db3z)
    return (b3x * db2x + b3y * db2y + b3z * db2z,
            b1x * db3x + b1y * db3y + b1z * db3z,
            b2x * (s1x + s2x) + b2y * (s1y + s2y) + b2z * (s1z + s2z))


@compiled
def geometric_law(cp, y, r, cps, sps):
    """The part of the geometric tracking law (Lee, Leok & McClamroch 2010, (11)-(20)) that
    both outputs share, on values: `y` the measurement (N_Y) and `r` the reference (N_R), as
    tuples or arrays, (cps, sps) = (cos psi_d, sin psi_d), which the lanes of a group share. Returns
    ((f, n, c), internals): f = A . R e3 the collective thrust [N] before its clip,
    n = -k_R e_R - k_Omega e_Omega [N m] (3) and c = Omega x (R^T R_d Omega_d) [rad/s^2] (3),
    so that the moment of (16) with Omega_d' = 0 is M = n + Omega x J Omega - J c; the
    internals as a tuple (GE_INTERNALS). No branches (the feed-forward switch is a select),
    so that the lane steps vectorise it."""
    m = cp[GE_M]
    g = cp[GE_G]
    kx = cp[GE_KX]
    kv = cp[GE_KV]
    # Position loop: the desired force A and the thrust direction b3d.
    Ax = -kx * (y[Y_POS] - r[R_POS]) - kv * (y[Y_VEL] - r[R_VEL]) + m * r[R_ACC]
    Ay = (-kx * (y[Y_POS + 1] - r[R_POS + 1]) - kv * (y[Y_VEL + 1] - r[R_VEL + 1])
          + m * r[R_ACC + 1])
    Az = (-kx * (y[Y_POS + 2] - r[R_POS + 2]) - kv * (y[Y_VEL + 2] - r[R_VEL + 2])
          + m * (g + r[R_ACC + 2]))
    nA = math.sqrt(Ax * Ax + Ay * Ay + Az * Az)
    b3x = Ax / nA
    b3y = Ay / nA
    b3z = Az / nA
    # R_d = [b1d, b2d, b3d] from b3d and the heading b1c of psi_d.
    Cx, Cy, Cz = _cross(b3x, b3y, b3z, cps, sps, 0.0)
    nC = math.sqrt(Cx * Cx + Cy * Cy + Cz * Cz)
    b2x = Cx / nC
    b2y = Cy / nC
    b2z = Cz / nC
    b1x, b1y, b1z = _cross(b2x, b2y, b2z, b3x, b3y, b3z)
    # Omega_d from the reference's jerk and psi_d' (Omega_d' = 0), or zero.
    ff = cp[GE_FF] != 0.0
    wfx, wfy, wfz = _omega_d(cp, r, cps, sps, b3x, b3y, b3z, nA, b1x, b1y, b1z, b2x, b2y, b2z,
                             nC)
    wdx = wfx if ff else 0.0
    wdy = wfy if ff else 0.0
    wdz = wfz if ff else 0.0
    # Measured attitude: the columns of R (row-major in y[Y_R:Y_R + 9]).
    r00 = y[Y_R]
    r01 = y[Y_R + 1]
    r02 = y[Y_R + 2]
    r10 = y[Y_R + 3]
    r11 = y[Y_R + 4]
    r12 = y[Y_R + 5]
    r20 = y[Y_R + 6]
    r21 = y[Y_R + 7]
    r22 = y[Y_R + 8]
    # E = R_d^T R: E_ij = b_i . (column j of R).
    e00 = b1x * r00 + b1y * r10 + b1z * r20
    e01 = b1x * r01 + b1y * r11 + b1z * r21
    e02 = b1x * r02 + b1y * r12 + b1z * r22
    e10 = b2x * r00 + b2y * r10 + b2z * r20
    e11 = b2x * r01 + b2y * r11 + b2z * r21
    e12 = b2x * r02 + b2y * r12 + b2z * r22
    e20 = b3x * r00 + b3y * r10 + b3z * r20
    e21 = b3x * r01 + b3y * r11 + b3z * r21
    e22 = b3x * r02 + b3y * r12 + b3z * r22
    eRx = 0.5 * (e21 - e12)
    eRy = 0.5 * (e02 - e20)
    eRz = 0.5 * (e10 - e01)
    psi_R = 0.5 * (3.0 - e00 - e11 - e22)
    # R^T R_d Omega_d = E^T Omega_d, and e_Omega.
    wcx = e00 * wdx + e10 * wdy + e20 * wdz
    wcy = e01 * wdx + e11 * wdy + e21 * wdz
    wcz = e02 * wdx + e12 * wdy + e22 * wdz
    Wx = y[Y_OMEGA]
    Wy = y[Y_OMEGA + 1]
    Wz = y[Y_OMEGA + 2]
    eWx = Wx - wcx
    eWy = Wy - wcy
    eWz = Wz - wcz
    kR = cp[GE_KR]
    kW = cp[GE_KW]
    cx, cy, cz = _cross(Wx, Wy, Wz, wcx, wcy, wcz)
    f = Ax * r02 + Ay * r12 + Az * r22
    out = (f, -kR * eRx - kW * eWx, -kR * eRy - kW * eWy, -kR * eRz - kW * eWz, cx, cy, cz)
    return out, (eRx, eRy, eRz, eWx, eWy, eWz, psi_R, wdx, wdy, wdz)


@compiled
def geometric_u_law(cp, y, r, cps, sps, trig):
    """The geometric law with its moment mapped to the paper's inputs u1..u4 (module
    docstring), on values as `geometric_law`; `trig` = `quadctl._vecmath.sincos2` of the
    measured phi and theta. Returns (u, internals) as tuples."""
    (f, nx, ny, nz, cx, cy, cz), internals = geometric_law(cp, y, r, cps, sps)
    # Omega' = J^-1 (M - Omega x J Omega)
    #        = J^-1 (-k_R e_R - k_Omega e_Omega) - Omega x (E^T Omega_d)
    ap = nx / cp[GE_J] - cx
    aq = ny / cp[GE_J + 1] - cy
    ar = nz / cp[GE_J + 2] - cz
    sph, cph, sth, cth = trig
    ddphi, ddtheta, ddpsi = euler_accelerations_trig(
        sph, cph, sth, cth, y[Y_EULER_RATES], y[Y_EULER_RATES + 1], y[Y_EULER_RATES + 2],
        ap, aq, ar)
    u = (clip(f / cp[GE_M], cp[GE_U1MIN], cp[GE_U1MAX]), ddphi / cp[GE_L], ddtheta / cp[GE_L],
         ddpsi)
    return u, internals


@compiled
def geometric_wrench_law(cp, y, r, cps, sps):
    """The geometric law with its body wrench as the output, on values as `geometric_law`:
    u = [f, M] with the thrust f = A . R e3 [N] (clipped to m times the u1 clip) and the
    moment of eq. (16) with Omega_d' = 0 [N m],

        M = -k_R e_R - k_Omega e_Omega + Omega x J Omega - J (Omega x R^T R_d Omega_d),

    J the model's diag(J1, J2, J3). Returns (u, internals) as tuples."""
    (f, nx, ny, nz, cx, cy, cz), internals = geometric_law(cp, y, r, cps, sps)
    m = cp[GE_M]
    J1 = cp[GE_J]
    J2 = cp[GE_J + 1]
    J3 = cp[GE_J + 2]
    Wx = y[Y_OMEGA]
    Wy = y[Y_OMEGA + 1]
    Wz = y[Y_OMEGA + 2]
    gx, gy, gz = _cross(Wx, Wy, Wz, J1 * Wx, J2 * Wy, J3 * Wz)
    u = (m * clip(f / m, cp[GE_U1MIN], cp[GE_U1MAX]), nx + gx - J1 * cx, ny + gy - J2 * cy,
         nz + gz - J3 * cz)
    return u, internals


@compiled
def _y_lane(ys, i):
    """Column i of a lane group's (N_Y, LANES) measurement (its flat view) as a tuple, with
    constant indices."""
    return (ys[at(0, i)], ys[at(1, i)], ys[at(2, i)], ys[at(3, i)], ys[at(4, i)],
            ys[at(5, i)], ys[at(6, i)], ys[at(7, i)], ys[at(8, i)], ys[at(9, i)],
            ys[at(10, i)], ys[at(11, i)], ys[at(12, i)], ys[at(13, i)], ys[at(14, i)],
            ys[at(15, i)], ys[at(16, i)], ys[at(17, i)], ys[at(18, i)], ys[at(19, i)],
            ys[at(20, i)], ys[at(21, i)], ys[at(22, i)], ys[at(23, i)])


@compiled
def _store(a, v):
    """a[:len(v)] = the tuple v."""
    for i in range(len(v)):
        a[i] = v[i]


@compiled
def _put_lane(us, it, i, u, internals):
    """Column i of a lane group's output U (4 rows) and internals (10 rows), flat views, <- u,
    internals, with constant indices."""
    us[at(0, i)] = u[0]
    us[at(1, i)] = u[1]
    us[at(2, i)] = u[2]
    us[at(3, i)] = u[3]
    it[at(0, i)] = internals[0]
    it[at(1, i)] = internals[1]
    it[at(2, i)] = internals[2]
    it[at(3, i)] = internals[3]
    it[at(4, i)] = internals[4]
    it[at(5, i)] = internals[5]
    it[at(6, i)] = internals[6]
    it[at(7, i)] = internals[7]
    it[at(8, i)] = internals[8]
    it[at(9, i)] = internals[9]


@compiled
def geometric_step(cp, cs, t, y, r, u, internals, work):
    """One control step of the geometric tracking law (Lee, Leok & McClamroch 2010, (11)-(20)),
    its moment mapped to the paper's inputs u1..u4 (see the module docstring): `geometric_u_law`
    on the arrays of one vehicle (read where the law uses them), with libm's sines and
    cosines. Stateless."""
    uu, it = geometric_u_law(cp, y, r, math.cos(r[R_PSI]), math.sin(r[R_PSI]),
                             sincos2(y[Y_EULER], y[Y_EULER + 1]))
    _store(u, uu)
    _store(internals, it)


@compiled
def geometric_step_lanes(cp, CS, t, Y, r, U, INT, W, n):
    """`geometric_step` for lanes 0..n-1 of a lane group (`quadctl.control.interface`): column
    l of Y, U, INT, W is lane l's. cos psi_d, sin psi_d are taken once (the lanes share the
    reference); then one loop over the lanes, `geometric_u_law` with the branch-free sines and
    cosines of each lane's measured phi and theta (`sincos2_lanes`), which LLVM vectorises.
    Every lane gets `geometric_step`'s bits; a lane beyond SINCOS_MAX comes out NaN and takes
    the engine's scalar fall-back, `geometric_step` itself. Until 0.6 the sines and cosines
    were libm's, in a loop of their own that LLVM could not vectorise."""
    rt = fixed_tuple(r, N_REF)
    cps = math.cos(rt[R_PSI])
    sps = math.sin(rt[R_PSI])
    ys = flat(Y)
    us = flat(U)
    it = flat(INT)
    for i in range(n):
        trig = sincos2_lanes(ys[at(Y_EULER, i)], ys[at(Y_EULER + 1, i)])
        uu, iv = geometric_u_law(cp, _y_lane(ys, i), rt, cps, sps, trig)
        _put_lane(us, it, i, uu, iv)


@compiled
def geometric_wrench_step(cp, cs, t, y, r, u, internals, work):
    """One control step of the geometric tracking law with its body wrench as the output
    (``output = "wrench"``): `geometric_wrench_law` on the arrays of one vehicle. Stateless."""
    uu, it = geometric_wrench_law(cp, y, r, math.cos(r[R_PSI]), math.sin(r[R_PSI]))
    _store(u, uu)
    _store(internals, it)


@compiled
def geometric_wrench_step_lanes(cp, CS, t, Y, r, U, INT, W, n):
    """`geometric_wrench_step` for lanes 0..n-1 of a lane group (`quadctl.control.interface`):
    cos psi_d, sin psi_d once for the group, then one loop over the lanes, with square roots
    but no libm call, which LLVM vectorises. Every lane gets `geometric_wrench_step`'s bits."""
    rt = fixed_tuple(r, N_REF)
    cps = math.cos(rt[R_PSI])
    sps = math.sin(rt[R_PSI])
    ys = flat(Y)
    us = flat(U)
    it = flat(INT)
    for i in range(n):
        uu, iv = geometric_wrench_law(cp, _y_lane(ys, i), rt, cps, sps)
        _put_lane(us, it, i, uu, iv)


class GeometricParams(Controller):
    """Geometric tracking control on SE(3) (Lee, Leok & McClamroch, CDC 2010), eqs. (11)-(20);
    see docs/baselines.md.

    Attributes
    ----------
    kind : str
        "geometric".
    k_x : float
        Position gain [N/m]. Default 15.625 = m omega_p^2 with omega_p = 2.5 rad/s for the
        paper's m = 2.5 kg (the CDC paper's example: 16 m), tuned on the paper's mission
        (docs/baselines.md).
    k_v : float
        Velocity gain [N s/m]. Default 12.5 = 2 m omega_p (critically damped position loop).
    k_R : float
        Attitude gain [N m/rad]. Default 800 = J1 omega_a^2 with omega_a = 20 rad/s for the
        paper's J = diag(2, 2, 3) kg m^2.
    k_Omega : float
        Angular-rate gain [N m s/rad]. Default 80 = 2 J1 omega_a.
    feedforward : str
        "jerk": Omega_d from the reference's jerk and yaw rate (Omega_d' = 0); "zero":
        Omega_d = Omega_d' = 0.
    u1_min_g, u1_max_g : float
        Clip of u1 = f/m in units of g; defaults 0 and 2.5 (as the sliding mode controller's).
    """

    kind: Literal["geometric"] = "geometric"
    k_x: Pos = 15.625
    k_v: Pos = 12.5
    k_R: Pos = 800.0
    k_Omega: Pos = 80.0
    feedforward: Literal["jerk", "zero"] = "jerk"
    u1_min_g: float = 0.0
    u1_max_g: Pos = 2.5

    step: ClassVar = geometric_step
    step_lanes: ClassVar = geometric_step_lanes
    internals: ClassVar[tuple] = GE_INTERNALS
    uses_rotation: ClassVar[bool] = True

    def init(self, model, control_period: float, x0: np.ndarray):
        """Gains and the model's m, J, l, g; no state."""
        cp = np.zeros(N_GE_PARAMS)
        cp[GE_KX] = self.k_x
        cp[GE_KV] = self.k_v
        cp[GE_KR] = self.k_R
        cp[GE_KW] = self.k_Omega
        cp[GE_M] = model.mass
        cp[GE_J:GE_J + 3] = (model.J1, model.J2, model.J3)
        cp[GE_L] = model.l
        cp[GE_G] = model.g
        cp[GE_FF] = 1.0 if self.feedforward == "jerk" else 0.0
        cp[GE_U1MIN] = self.u1_min_g * model.g
        cp[GE_U1MAX] = self.u1_max_g * model.g
        return cp, np.zeros(0)


class GeometricWrenchParams(GeometricParams):
    """The geometric tracking law of `GeometricParams` (the same keys and defaults) with its body
    wrench as the output (``output = "wrench"``, `geometric_wrench_step`): thrust [N] and the
    moment M of eq. (16) [N m], gyroscopic term included, which enter a rigid body's actuator
    chain at the allocation, skipping the conversion to the paper's u. On the paper's plant
    the wrench is mapped back to u through the model (eq. (4), (8)-(10)); there it differs
    from kind "geometric", whose u realises the body angular acceleration through the
    Euler-angle kinematics of that plant (module docstring).

    Attributes
    ----------
    kind : str
        "geometric-wrench".
    (the rest)
        As `GeometricParams`.
    """

    kind: Literal["geometric-wrench"] = "geometric-wrench"

    step: ClassVar = geometric_wrench_step
    step_lanes: ClassVar = geometric_wrench_step_lanes
    output: ClassVar[str] = "wrench"
