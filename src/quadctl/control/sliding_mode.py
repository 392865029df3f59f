"""Adaptive sliding mode control with input augmentation, section 4 of Lee, Kim & Sastry (2009).

The six outputs x, y, z, phi, theta, psi share the sliding surface S = e' + K e (eq. 28). The
underactuated g(x) of (11) is squared up with the slack inputs u5, u6 (eqs. 26-27), and the
augmented input (31) is, row by row (SPEC section 4),

    r1 = u5_hat + x_d''  - k1 e'_x     - c1 sigma(s1)
    r2 = u6_hat + y_d''  - k2 e'_y     - c2 sigma(s2)
    r3 = g - g_r_hat + z_d'' - k3 e'_z - c3 sigma(s3)
    r4 = phi_d''   - k4 e'_phi   - c4 sigma(s4)
    r5 = theta_d'' - k5 e'_theta - c5 sigma(s5)
    r6 = psi_d''   - k6 e'_psi   - c6 sigma(s6)

with U = G^-1 r: u1 = r3 / (cos phi cos theta) (exact inverse; r3 for the paper's small-angle
G^-1), u2 = r4 / l, u3 = r5 / l, u4 = r6. Rows 1-2 only define the slack values u5 = r1 - a_x u1,
u6 = r2 - a_y u1: they never reach the rotors, and u5_hat, u6_hat are estimates to log and plot
(Fig. 12), not actuators. The adaptation laws (33)-(34) are d(u5_hat)/dt = -gamma1 s1,
d(u6_hat)/dt = -gamma2 s2, d(g_r_hat)/dt = +omega s3, integrated at the control rate.

x and y are steered by the outer loop (36)-(37): phi_c = sat(e'_y + k_phi e_y) and
theta_c = sat(-(e'_x + k_theta e_x)). Erratum (37): the paper prints theta_d = e'_x + k_theta e_x;
since x'' ~ g theta that sign drives x away (kept as `literal37`). The commands pass through a
critically damped second-order filter (natural frequency omega_f, discretised exactly) that
supplies phi_d, phi_d', phi_d'' and theta's.

The non-adaptive SMC of section 4.2 is this same law with gamma1 = gamma2 = omega = 0, so that the
estimates stay at zero.
"""

from __future__ import annotations


import numpy as np
from quadctl._jit import fixed_tuple, flat, hot, lane12
from quadctl._jit import lane as at
from quadctl.reference.smoothstep import N_REF
from quadctl._vecmath import sincos, sincos_lanes
from scipy.linalg import expm

SIGMA_LINEAR = 0
SIGMA_SIGN = 1
SIGMA_SAT = 2
SIGMA_MODES = {"linear": SIGMA_LINEAR, "sign": SIGMA_SIGN, "sat": SIGMA_SAT}

# Controller parameter vector.
SM_K = 0            # K = diag(k1..k6): cp[0:6]
SM_C = 6            # C = (c1..c6): cp[6:12]
SM_KPHI = 12
SM_KTHETA = 13
SM_SIGMA = 14       # one of SIGMA_MODES
SM_PHI = 15         # boundary-layer width Phi for sat(S/Phi)
SM_EXACT = 16       # 1.0: exact G^-1 (u1 = r3 / (c phi c theta)); 0.0: the paper's small-angle G^-1
SM_LIT37 = 17       # 1.0: the printed sign of (37)
SM_ANGLE_MAX = 18   # saturation of phi_c, theta_c [rad]
SM_U1MAX = 19       # upper clip of u1 [m/s^2]
SM_GAMMA1 = 20      # adaptation gains of (33)-(34): Gamma = diag(gamma1, gamma2, 0, ...), Omega
SM_GAMMA2 = 21
SM_OMEGA = 22
SM_G = 23           # model gravity
SM_L = 24           # model arm length
SM_AD = 25          # command filter transition matrix (row-major 2x2): cp[25:29]
SM_BD = 29          # command filter input vector: cp[29:31]
SM_WF = 31          # command filter natural frequency omega_f [rad/s]
SM_T = 32           # control period [s]
SM_U1MIN = 33       # lower clip of u1 [m/s^2]
N_SM_PARAMS = 34
# Controller state.
SM_S_U5 = 0
SM_S_U6 = 1
SM_S_GR = 2
SM_S_PHID = 3       # phi_d, phi_d'
SM_S_THETAD = 5     # theta_d, theta_d'
N_SM_STATE = 7
SM_INTERNALS = ("s1", "s2", "s3", "s4", "s5", "s6", "r1", "r2", "u5_hat", "u6_hat", "g_r_hat",
                "phi_d", "theta_d", "phi_c", "theta_c", "dphi_d", "dtheta_d")
SM_GR_HAT_INDEX = SM_INTERNALS.index("g_r_hat")


def command_filter(omega_f: float, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation of x'' = omega_f^2 (u - x) - 2 omega_f x' over one period T."""
    A = np.array([[0.0, 1.0], [-omega_f**2, -2.0 * omega_f]])
    B = np.array([[0.0], [omega_f**2]])
    M = np.zeros((3, 3))
    M[:2, :2] = A
    M[:2, 2:] = B
    E = expm(M * T)
    return E[:2, :2], E[:2, 2]


@hot
def switching(s, mode, Phi):
    """sigma(S): S itself (the paper's simulation), sign(S), or the boundary layer sat(S/Phi);
    `mode` is one of SIGMA_MODES (an int or the float of one)."""
    if mode == SIGMA_LINEAR:
        return s
    if mode == SIGMA_SIGN:
        if s > 0.0:
            return 1.0
        if s < 0.0:
            return -1.0
        return 0.0
    v = s / Phi
    if v > 1.0:
        return 1.0
    if v < -1.0:
        return -1.0
    return v


@hot
def _sat(v, lim):
    if v > lim:
        return lim
    if v < -lim:
        return -lim
    return v


@hot
def _row(q, dq, qd, dqd, ddqd, k, c, mode, Phi):
    """Row i of (28) and of the bracket of (31): S_i = e_i' + k_i e_i and
    q_d'' - k_i e_i' - c_i sigma(S_i), with e = q - q_d."""
    e = q - qd
    de = dq - dqd
    s = de + k * e
    return s, ddqd - k * de - c * switching(s, mode, Phi)


@hot
def _clip(v, lo, hi):
    """v clipped to [lo, hi] (a NaN stays NaN)."""
    return lo if v < lo else (hi if v > hi else v)


@hot
def smc_law(cp, cs, y, r, cos_pt):
    """One control step of the (adaptive) sliding mode law (28), (31), (33)-(37) on values:
    `cs` the state (N_SM_STATE), `y` the measurement's first 12 and `r` the reference (N_REF)
    as tuples; `cos_pt` is cos(phi) cos(theta) of the measured angles (the exact G^-1).
    Returns (u, internals, next state) as tuples. `smc_step` and `smc_step_lanes` are this law
    on arrays, for one vehicle and for the lanes of a group: the same bits."""
    mode = cp[SM_SIGMA]    # compared as a float: an integer compare chain becomes a `switch`,
                           # which LLVM's loop vectoriser does not take
    Phi = cp[SM_PHI]
    amax = cp[SM_ANGLE_MAX]
    # Outer loop (36)-(37), (37) with its sign corrected unless literal37 is set.
    ex = y[0] - r[0]
    ey = y[1] - r[1]
    dex = y[6] - r[3]
    dey = y[7] - r[4]
    phi_c = _sat(dey + cp[SM_KPHI] * ey, amax)
    v37 = dex + cp[SM_KTHETA] * ex
    theta_c = _sat(v37 if cp[SM_LIT37] != 0.0 else -v37, amax)
    # Command filter: current output and its derivatives.
    wf = cp[SM_WF]
    phi_d = cs[SM_S_PHID]
    dphi_d = cs[SM_S_PHID + 1]
    theta_d = cs[SM_S_THETAD]
    dtheta_d = cs[SM_S_THETAD + 1]
    ddphi_d = wf * wf * (phi_c - phi_d) - 2.0 * wf * dphi_d
    ddtheta_d = wf * wf * (theta_c - theta_d) - 2.0 * wf * dtheta_d
    # Surface (28) and bracket of (31) for the six rows.
    s1, b1 = _row(y[0], y[6], r[0], r[3], r[6], cp[SM_K], cp[SM_C], mode, Phi)
    s2, b2 = _row(y[1], y[7], r[1], r[4], r[7], cp[SM_K + 1], cp[SM_C + 1], mode, Phi)
    s3, b3 = _row(y[2], y[8], r[2], r[5], r[8], cp[SM_K + 2], cp[SM_C + 2], mode, Phi)
    s4, b4 = _row(y[3], y[9], phi_d, dphi_d, ddphi_d, cp[SM_K + 3], cp[SM_C + 3], mode, Phi)
    s5, b5 = _row(y[4], y[10], theta_d, dtheta_d, ddtheta_d, cp[SM_K + 4], cp[SM_C + 4], mode,
                  Phi)
    s6, b6 = _row(y[5], y[11], r[15], r[16], r[17], cp[SM_K + 5], cp[SM_C + 5], mode, Phi)
    u5_hat = cs[SM_S_U5]
    u6_hat = cs[SM_S_U6]
    gr_hat = cs[SM_S_GR]
    b1 += u5_hat
    b2 += u6_hat
    b3 += cp[SM_G] - gr_hat
    # U = G^-1 r, (31).
    u1 = _clip(b3 / cos_pt if cp[SM_EXACT] != 0.0 else b3, cp[SM_U1MIN], cp[SM_U1MAX])
    u = (u1, b4 / cp[SM_L], b5 / cp[SM_L], b6)
    internals = (s1, s2, s3, s4, s5, s6, b1, b2, u5_hat, u6_hat, gr_hat, phi_d, theta_d, phi_c,
                 theta_c, dphi_d, dtheta_d)
    # Adaptation (33)-(34), explicit Euler at the control rate; the command filters advanced
    # exactly over one period with the command held.
    T = cp[SM_T]
    a00 = cp[SM_AD]
    a01 = cp[SM_AD + 1]
    a10 = cp[SM_AD + 2]
    a11 = cp[SM_AD + 3]
    f0 = cp[SM_BD]
    f1 = cp[SM_BD + 1]
    state = (u5_hat - cp[SM_GAMMA1] * s1 * T,
             u6_hat - cp[SM_GAMMA2] * s2 * T,
             gr_hat + cp[SM_OMEGA] * s3 * T,
             a00 * phi_d + a01 * dphi_d + f0 * phi_c,
             a10 * phi_d + a11 * dphi_d + f1 * phi_c,
             a00 * theta_d + a01 * dtheta_d + f0 * theta_c,
             a10 * theta_d + a11 * dtheta_d + f1 * theta_c)
    return u, internals, state


@hot
def smc_step(cp, cs, t, y, r, u, internals, work):
    """One control step of the (adaptive) sliding mode law (28), (31), (33)-(37): `smc_law` on
    the arrays of one vehicle (`quadctl.control.interface`). `work` is unused."""
    yt = (y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7], y[8], y[9], y[10], y[11])
    rt = fixed_tuple(r, N_REF)
    st = (cs[0], cs[1], cs[2], cs[3], cs[4], cs[5], cs[6])
    c = sincos(y[3])[1] * sincos(y[4])[1]
    uu, it, st = smc_law(cp, st, yt, rt, c)
    _store(u, uu)
    _store(internals, it)
    _store(cs, st)


@hot
def _store(a, v):
    """a[:len(v)] = the tuple v."""
    for i in range(len(v)):
        a[i] = v[i]


@hot
def _put_state(flat, lane, v):
    """Column `lane` of a lane group's (N_SM_STATE, LANES) array (its flat view) <- v, with
    constant indices (a loop over a tuple would index it with a `switch`, which LLVM's loop
    vectoriser does not take)."""
    flat[at(0, lane)] = v[0]
    flat[at(1, lane)] = v[1]
    flat[at(2, lane)] = v[2]
    flat[at(3, lane)] = v[3]
    flat[at(4, lane)] = v[4]
    flat[at(5, lane)] = v[5]
    flat[at(6, lane)] = v[6]


@hot
def _put_internals(flat, lane, v):
    """Column `lane` of a lane group's (17, LANES) internals (flat view) <- v."""
    flat[at(0, lane)] = v[0]
    flat[at(1, lane)] = v[1]
    flat[at(2, lane)] = v[2]
    flat[at(3, lane)] = v[3]
    flat[at(4, lane)] = v[4]
    flat[at(5, lane)] = v[5]
    flat[at(6, lane)] = v[6]
    flat[at(7, lane)] = v[7]
    flat[at(8, lane)] = v[8]
    flat[at(9, lane)] = v[9]
    flat[at(10, lane)] = v[10]
    flat[at(11, lane)] = v[11]
    flat[at(12, lane)] = v[12]
    flat[at(13, lane)] = v[13]
    flat[at(14, lane)] = v[14]
    flat[at(15, lane)] = v[15]
    flat[at(16, lane)] = v[16]


@hot
def smc_step_lanes(cp, CS, t, Y, r, U, INT, W, n):
    """`smc_step` for lanes 0..n-1 of a lane group (`quadctl.control.interface`): column l of
    CS, Y, U, INT is lane l's; one loop over the lanes that LLVM vectorises. A lane whose
    measured roll or pitch is beyond `quadctl._vecmath.SINCOS_MAX` gets a NaN u1 (the engine
    then takes that lane's step with `smc_step`).

    The law reads its parameters from a tuple (`fixed_tuple`), not from the array: a clip
    between two parameters (u1's) is otherwise a load from a select of two addresses, a gather
    in the vector loop, and LLVM's cost model then keeps the whole loop scalar on CPUs without
    fast gathers (AMD Zen, Intel Haswell; 0.7.2). The same values, the same bits."""
    pt = fixed_tuple(cp, N_SM_PARAMS)
    rt = fixed_tuple(r, N_REF)
    ys = flat(Y)
    ss = flat(CS)
    us = flat(U)
    it = flat(INT)
    for i in range(n):
        yt = lane12(ys, i)
        st = (ss[at(0, i)], ss[at(1, i)], ss[at(2, i)], ss[at(3, i)],
              ss[at(4, i)], ss[at(5, i)], ss[at(6, i)])
        c = sincos_lanes(yt[3])[1] * sincos_lanes(yt[4])[1]
        uu, iv, st = smc_law(pt, st, yt, rt, c)
        us[at(0, i)] = uu[0]
        us[at(1, i)] = uu[1]
        us[at(2, i)] = uu[2]
        us[at(3, i)] = uu[3]
        _put_state(ss, i, st)
        _put_internals(it, i, iv)
