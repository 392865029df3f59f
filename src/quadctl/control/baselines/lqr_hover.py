"""LQR about hover on the 12-state linearisation of eqs. (5)-(10) of Lee, Kim & Sastry (2009).

Linearised at hover (phi = theta = 0, u1 = g) with the yaw at psi_0, in horizontal coordinates
rotated by -psi_0 (the heading frame, h), the plant is

    x_h'' = g theta,   y_h'' = -g phi,   z'' = du1,   phi'' = l u2,   theta'' = l u3,
    psi'' = u4,

the same for every psi_0, so one gain K (4 x 12, u = -K x) serves every heading. The law
linearises about the reference's yaw psi_d (constant on the paper's mission): the position and
velocity errors are rotated into its heading frame, and

    u = u_hover + u_ff - K (x - x_ref),    u_hover = [g, 0, 0, 0],

with the reference state x_ref and input u_ff of the linear model's flat outputs (the reference
acceleration, jerk and snap a_h, j_h, s_h in the heading frame):

    phi_ref = -a_hy / g,  theta_ref = a_hx / g,  phi_ref' = -j_hy / g,  theta_ref' = j_hx / g,
    u_ff = [a_z, -s_hy / (g l), s_hx / (g l), psi_d''],

and psi_ref = psi_d, psi_ref' = psi_d' (the yaw error wrapped to [-pi, pi)).

Gain design (`hover_gain`): by default the discrete-time Riccati equation (scipy
``solve_discrete_are``) of the exact zero-order-hold discretisation of (A, B) at the control
period, with weights Q T and R T, because the controller is a sampled-data system whose input is
held over the control period: that gain is optimal and stabilising for the loop as it runs, at
any control rate, and tends to the continuous one as T -> 0 (at 1 kHz they differ by < 1 %).
``riccati = "continuous"`` uses ``solve_continuous_are`` instead (K = R^-1 B^T P).

Compiled with numba (`quadctl.control.compiled`); the gain is computed once in `init` (Python).
The law is written once, on values (`lqr_law`): `lqr_step` applies it to one vehicle,
`lqr_step_lanes` to the columns of a lane group (`quadctl.sim.lanes`), in a loop that LLVM
vectorises (the one sine and cosine, of psi_d, is shared by the lanes).
"""

from __future__ import annotations

import math
from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import Field
from scipy.linalg import expm, solve_continuous_are, solve_discrete_are

from quadctl._jit import fixed_tuple, flat, lane12
from quadctl._jit import lane as at
from quadctl._vecmath import clip
from quadctl.reference.smoothstep import N_REF
from quadctl.control.interface import (
    R_ACC, R_DDPSI, R_DPSI, R_JERK, R_POS, R_PSI, R_SNAP, R_VEL, Y_EULER, Y_EULER_RATES, Y_POS,
    Y_VEL, Controller, compiled,
)

Pos = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]

# Parameter vector.
LQ_K = 0          # K, row-major 4 x 12: cp[0:48]
LQ_G = 48         # model gravity [m/s^2]
LQ_L = 49         # model arm length l [m]
LQ_U1MIN = 50     # clip of u1 [m/s^2]
LQ_U1MAX = 51
N_LQ_PARAMS = 52
LQ_INTERNALS = ("phi_ref", "theta_ref")

TWO_PI = 2.0 * math.pi


def hover_linearization(g: float = 9.81, l: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of (5)-(10) linearised at hover with psi = 0: state [x, y, z, phi, theta, psi,
    dx, dy, dz, dphi, dtheta, dpsi], input [u1 - g, u2, u3, u4]."""
    A = np.zeros((12, 12))
    A[0:6, 6:12] = np.eye(6)
    A[6, 4] = g          # x'' = g theta                  (5)
    A[7, 3] = -g         # y'' = -g phi                   (6)
    B = np.zeros((12, 4))
    B[8, 0] = 1.0        # z'' = u1 - g                   (7)
    B[9, 1] = l          # phi'' = l u2                   (8)
    B[10, 2] = l         # theta'' = l u3                 (9)
    B[11, 3] = 1.0       # psi'' = u4                     (10)
    return A, B


def zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation (A_d, B_d) of x' = A x + B u over a period T."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * T)
    return E[:n, :n], E[:n, n:]


def hover_gain(Q, R, *, g: float = 9.81, l: float = 1.0, control_period: float = 1e-3,
               riccati: str = "discrete") -> tuple[np.ndarray, np.ndarray]:
    """The LQR gain K (4 x 12, u = -K x) and Riccati solution P about hover.

    Parameters
    ----------
    Q : sequence of 12 floats
        Diagonal state weights.
    R : sequence of 4 floats
        Diagonal input weights.
    g, l : float
        The model's gravity [m/s^2] and arm length [m].
    control_period : float
        Sampling period T [s] of the discrete design.
    riccati : str
        "discrete": solve_discrete_are on the ZOH discretisation with weights Q T, R T,
        K = (R T + B_d^T P B_d)^-1 B_d^T P A_d; "continuous": solve_continuous_are,
        K = R^-1 B^T P.
    """
    A, B = hover_linearization(g, l)
    Qm = np.diag(np.asarray(Q, dtype=float))
    Rm = np.diag(np.asarray(R, dtype=float))
    if riccati == "continuous":
        P = solve_continuous_are(A, B, Qm, Rm)
        K = np.linalg.solve(Rm, B.T @ P)
    elif riccati == "discrete":
        T = control_period
        Ad, Bd = zoh(A, B, T)
        P = solve_discrete_are(Ad, Bd, Qm * T, Rm * T)
        K = np.linalg.solve(Rm * T + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    else:
        raise ValueError(f"riccati = {riccati!r}: expected 'discrete' or 'continuous'")
    return K, P


@compiled
def _krow(cp, i, e0, e1, e2, e3, e4, e5, e6, e7, e8, e9, e10, e11):
    """Row i of K times the error vector."""
    o = LQ_K + 12 * i
    return (cp[o] * e0 + cp[o + 1] * e1 + cp[o + 2] * e2 + cp[o + 3] * e3 + cp[o + 4] * e4
            + cp[o + 5] * e5 + cp[o + 6] * e6 + cp[o + 7] * e7 + cp[o + 8] * e8
            + cp[o + 9] * e9 + cp[o + 10] * e10 + cp[o + 11] * e11)


@compiled
def wrap_angle(a):
    """a wrapped to [-pi, pi). The floor is numpy's, a float (numba's `math.floor` is an int64,
    and without AVX-512 there is no vector conversion between the two: a lane loop with it
    stays scalar; `quadctl._vecmath`)."""
    return a - TWO_PI * np.floor((a + math.pi) / TWO_PI)


@compiled
def lqr_law(cp, y, r, c, s):
    """u = u_hover + u_ff - K (x - x_ref) (module docstring) on values: `y` the measurement's
    first 12 and `r` the reference (N_R), as tuples or arrays; (c, s) = (cos psi_d, sin psi_d),
    which the lanes of a group share. Returns (u, internals) as tuples. `lqr_step` and
    `lqr_step_lanes` are this law for one vehicle and for the lanes of a group: the same bits."""
    g = cp[LQ_G]
    l = cp[LQ_L]
    # Errors in the heading frame of psi_d.
    ex = y[Y_POS] - r[R_POS]
    ey = y[Y_POS + 1] - r[R_POS + 1]
    evx = y[Y_VEL] - r[R_VEL]
    evy = y[Y_VEL + 1] - r[R_VEL + 1]
    # Flat reference of the linear model: tilt from acceleration, its rate from jerk, input
    # from snap (all in the heading frame).
    ahx = c * r[R_ACC] + s * r[R_ACC + 1]
    ahy = -s * r[R_ACC] + c * r[R_ACC + 1]
    jhx = c * r[R_JERK] + s * r[R_JERK + 1]
    jhy = -s * r[R_JERK] + c * r[R_JERK + 1]
    shx = c * r[R_SNAP] + s * r[R_SNAP + 1]
    shy = -s * r[R_SNAP] + c * r[R_SNAP + 1]
    phi_ref = -ahy / g
    theta_ref = ahx / g
    e0 = c * ex + s * ey
    e1 = -s * ex + c * ey
    e2 = y[Y_POS + 2] - r[R_POS + 2]
    e3 = y[Y_EULER] - phi_ref
    e4 = y[Y_EULER + 1] - theta_ref
    e5 = wrap_angle(y[Y_EULER + 2] - r[R_PSI])
    e6 = c * evx + s * evy
    e7 = -s * evx + c * evy
    e8 = y[Y_VEL + 2] - r[R_VEL + 2]
    e9 = y[Y_EULER_RATES] + jhy / g
    e10 = y[Y_EULER_RATES + 1] - jhx / g
    e11 = y[Y_EULER_RATES + 2] - r[R_DPSI]
    u1 = g + r[R_ACC + 2] - _krow(cp, 0, e0, e1, e2, e3, e4, e5, e6, e7, e8, e9, e10, e11)
    u = (clip(u1, cp[LQ_U1MIN], cp[LQ_U1MAX]),
         -shy / (g * l) - _krow(cp, 1, e0, e1, e2, e3, e4, e5, e6, e7, e8, e9, e10, e11),
         shx / (g * l) - _krow(cp, 2, e0, e1, e2, e3, e4, e5, e6, e7, e8, e9, e10, e11),
         r[R_DDPSI] - _krow(cp, 3, e0, e1, e2, e3, e4, e5, e6, e7, e8, e9, e10, e11))
    return u, (phi_ref, theta_ref)


@compiled
def lqr_step(cp, cs, t, y, r, u, internals, work):
    """One control step of u = u_hover + u_ff - K (x - x_ref) (module docstring): `lqr_law` on
    the arrays of one vehicle (read where the law uses them: as tuples loaded up front they
    cost ~3 ns more here, in spilled registers). Stateless."""
    uu, it = lqr_law(cp, y, r, math.cos(r[R_PSI]), math.sin(r[R_PSI]))
    u[0] = uu[0]
    u[1] = uu[1]
    u[2] = uu[2]
    u[3] = uu[3]
    internals[0] = it[0]
    internals[1] = it[1]


@compiled
def lqr_step_lanes(cp, CS, t, Y, r, U, INT, W, n):
    """`lqr_step` for lanes 0..n-1 of a lane group (`quadctl.control.interface`): column l of
    Y, U, INT is lane l's. The sine and cosine of psi_d (libm, as `lqr_step` takes them) are
    taken once for the group, since the lanes share the reference; the loop over the lanes is
    `lqr_law` (arithmetic and `floor` only), which LLVM vectorises. Every lane gets
    `lqr_step`'s bits, so none needs the engine's scalar fall-back."""
    rt = fixed_tuple(r, N_REF)
    c = math.cos(rt[R_PSI])
    s = math.sin(rt[R_PSI])
    ys = flat(Y)
    us = flat(U)
    it = flat(INT)
    for i in range(n):
        yt = lane12(ys, i)
        uu, iv = lqr_law(cp, yt, rt, c, s)
        us[at(0, i)] = uu[0]
        us[at(1, i)] = uu[1]
        us[at(2, i)] = uu[2]
        us[at(3, i)] = uu[3]
        it[at(0, i)] = iv[0]
        it[at(1, i)] = iv[1]


class LQRParams(Controller):
    """LQR about hover on the 12-state linearisation of (5)-(10), with reference feed-forward;
    see docs/baselines.md.

    Attributes
    ----------
    kind : str
        "lqr".
    Q : tuple of 12 floats
        Diagonal state weights on [x, y, z, phi, theta, psi, dx, dy, dz, dphi, dtheta, dpsi]
        (errors in m, rad, m/s, rad/s). Default (5000, 5000, 150, 3000, 3000, 3000, 1, 1, 1,
        1, 1, 1), tuned on the paper's mission (docs/baselines.md).
    R : tuple of 4 floats
        Diagonal input weights on [u1 - g, u2, u3, u4] ([m/s^2], [rad/s^2 per m], [rad/s^2]).
        Default (1, 1, 1, 1).
    riccati : str
        "discrete" (default): solve_discrete_are on the zero-order-hold discretisation at the
        control period, weights Q T and R T; "continuous": solve_continuous_are.
    u1_min_g, u1_max_g : float
        Clip of u1 in units of g; defaults 0 and 2.5 (as the sliding mode controller's).
    """

    kind: Literal["lqr"] = "lqr"
    Q: tuple[NonNeg, NonNeg, NonNeg, NonNeg, NonNeg, NonNeg, NonNeg, NonNeg, NonNeg, NonNeg,
             NonNeg, NonNeg] = (5000.0, 5000.0, 150.0, 3000.0, 3000.0, 3000.0,
                                1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    R: tuple[Pos, Pos, Pos, Pos] = (1.0, 1.0, 1.0, 1.0)
    riccati: Literal["discrete", "continuous"] = "discrete"
    u1_min_g: float = 0.0
    u1_max_g: Pos = 2.5

    step: ClassVar = lqr_step
    step_lanes: ClassVar = lqr_step_lanes
    internals: ClassVar[tuple] = LQ_INTERNALS

    def gain(self, model, control_period: float) -> np.ndarray:
        """K (4 x 12) for the model's g and l at this control period."""
        K, _ = hover_gain(self.Q, self.R, g=model.g, l=model.l, control_period=control_period,
                          riccati=self.riccati)
        return K

    def init(self, model, control_period: float, x0: np.ndarray):
        """The gain (by scipy, once) and the model's g, l; no state."""
        cp = np.zeros(N_LQ_PARAMS)
        cp[LQ_K:LQ_K + 48] = self.gain(model, control_period).ravel()
        cp[LQ_G] = model.g
        cp[LQ_L] = model.l
        cp[LQ_U1MIN] = self.u1_min_g * model.g
        cp[LQ_U1MAX] = self.u1_max_g * model.g
        return cp, np.zeros(0)
