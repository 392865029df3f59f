"""A rigid-body quadrotor with rotors, motors, aerodynamics and wind (issue #10).

The plant of Lee, Kim & Sastry (2009) takes its inputs u1..u4 of eq. (4) as accelerations. This
module is a vehicle that could be built: Newton-Euler equations of a rigid body with the full
inertia matrix, four rotors whose thrust and drag torque grow with the square of their speed,
first-order motor lag toward a commanded rotor speed clipped to the motor's range, and the
aerodynamic model of RotorPy 3.0's ``rotorpy.vehicles.multirotor.Multirotor`` (parasitic drag,
rotor drag, induced inflow, translational lift, flapping moment) on the airspeed relative to the
wind. Every term is written here from its equation and checked against RotorPy's vector field and
trajectories (``tests/test_rigid_body.py``); ``docs/vehicles.md`` lists the terms side by side.

Frames and conventions
----------------------
* World frame: x, y horizontal, z up (gravity along -z), as eq. (1) of the paper and RotorPy.
* Body frame: x forward, y left, z up along the rotor axes; the thrust of every rotor is along
  the body +z axis.
* Attitude: unit quaternion q = (qw, qx, qy, qz), scalar first, Hamilton product, rotating body
  vectors into the world frame: v_world = R(q) v_body. R(q) is the paper's R of eq. (1) when q
  is built from the Z-Y-X Euler angles (psi, theta, phi) (`quat_from_euler`). RotorPy stores the
  same quaternion scalar last, [qx, qy, qz, qw].
* Body angular velocity omega = (wx, wy, wz) [rad/s], in body axes.

State (17 floats, `N_RB_STATE`): position [m] (world), velocity [m/s] (world), quaternion (4),
body rates [rad/s], rotor speeds w1..w4 [rad/s]; index constants `X_POS`, `X_VEL`, `X_QUAT`,
`X_OMEGA`, `X_ROTOR`, names in `RB_STATE_NAMES`.

The compiled functions take the flat parameter vector of `RigidBodyParams.to_array` (index
constants ``RB_*``) and return tuples, so that the compiled loop keeps the state in registers.
Those that take the parameter array, and the vector field's helpers, are ``quadctl._jit.hot``
(inlined into their caller at numba's IR level); `rb_derivative_outlined`, which the scalar RK4
stages call, and the allocation's `_yaw_window` are compiled on their own (see there). The lane
engine's form of the RK4 step, `rb_rk4_step_lanes`, is the same formula with the vector field
inlined, for a loop over lanes that LLVM vectorises.
"""

from __future__ import annotations

import math
from typing import Annotated

import numba
import numpy as np
from numba import njit, types
from numba.extending import intrinsic
from pydantic import ConfigDict, Field, field_validator, model_validator

from quadctl._jit import ERROR_MODEL, fixed_tuple, hot
from quadctl._params import Params
from quadctl._vecmath import clip
from quadctl.plant.model import ground_effect

# --- state layout ---------------------------------------------------------------------------

X_POS = 0        # x, y, z: position of the centre of mass, world frame [m]
X_VEL = 3        # vx, vy, vz: its velocity, world frame [m/s]
X_QUAT = 6       # qw, qx, qy, qz: attitude, unit quaternion, scalar first, body -> world
X_OMEGA = 10     # wx, wy, wz: body angular velocity, body frame [rad/s]
X_ROTOR = 13     # w1..w4: rotor speeds [rad/s]
N_RB_STATE = 17
RB_STATE_NAMES = ("x", "y", "z", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "wx", "wy", "wz",
                  "w1", "w2", "w3", "w4")

# --- flat parameter vector ------------------------------------------------------------------

RB_MASS = 0       # mass m [kg]
RB_G = 1          # gravity g [m/s^2]
RB_J = 2          # inertia matrix J [kg m^2], row-major 3x3: p[2:11]
RB_JINV = 11      # its inverse [1/(kg m^2)], row-major 3x3: p[11:20]
RB_RPOS = 20      # rotor positions r_i [m], body frame, x, y, z of rotor i at p[20 + 3 i]
RB_DIR = 32       # rotor directions d_i (+1 or -1; sign of the drag torque about body z): p[32:36]
RB_KETA = 36      # thrust coefficient k_eta [N/(rad/s)^2]
RB_KM = 37        # drag torque coefficient k_m [N m/(rad/s)^2]
RB_TAU = 38       # motor time constant tau_m [s]
RB_INV_TAU = 39   # 1 / tau_m [1/s]
RB_WMIN = 40      # rotor speed range [rad/s]
RB_WMAX = 41
RB_AERO = 42      # 1.0 if the aerodynamic terms are on, else 0.0
RB_CDX = 43       # parasitic drag coefficients along body x, y, z [N/(m/s)^2]
RB_CDY = 44
RB_CDZ = 45
RB_KD = 46        # rotor drag coefficient k_d [N/(rad/s)/(m/s)]
RB_KZ = 47        # induced inflow coefficient k_z [N/(rad/s)/(m/s)]
RB_KH = 48        # translational lift coefficient k_h [N/(m/s)^2]
RB_KFLAP = 49     # flapping moment coefficient k_flap [N m/(rad/s)/(m/s)]
RB_GE = 50        # 1.0 if the paper's ground effect (3) is on, else 0.0
RB_A = 51         # ground-effect constant A of eq. (3) [m^3/s^2]
RB_Z0 = 52        # ground-effect ceiling z0 [m]
RB_ZCG = 53       # z_cg of eq. (3) [m]
N_RB_FIELD = RB_ZCG + 1    # the entries `rb_derivative` reads (`rb_field_params`)
RB_ALLOC = 54     # allocation (T, Mx, My, Mz) = ALLOC f, row-major 4x4: p[54:70]
RB_MIX = 70       # its inverse f = MIX (T, Mx, My, Mz), row-major 4x4: p[70:86]
RB_FMIN = 86      # rotor thrust range [k_eta w_min^2, k_eta w_max^2] [N]
RB_FMAX = 87
RB_TMIN = 88      # collective thrust range reachable with zero moments [N]
RB_TMAX = 89
N_RB_PARAMS = 90

Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]
Vec3 = tuple[float, float, float]

# Rotor layouts (body frame, arm length 1 m; multiply by the arm length). "+": the paper's, rotor
# 1 on +x, 2 on +y, 3 on -x, 4 on -y. "x": RotorPy's, front-left, front-right, back-right,
# back-left, with 1/sqrt(2) written as in its hummingbird_params.py and crazyflie_params.py.
PLUS_LAYOUT = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (-1.0, 0.0, 0.0), (0.0, -1.0, 0.0))
_S = 0.70710678118
X_LAYOUT = ((_S, _S, 0.0), (_S, -_S, 0.0), (-_S, -_S, 0.0), (-_S, _S, 0.0))

# Scalar-only kernels (no array arguments, so no reference counting) are compiled on their own
# and left to LLVM to inline: numba's IR-level inlining (`hot`) of the large vector field into
# each RK4 stage costs many seconds of compile time for no speed gain. The vector field's own
# small helpers are `hot` all the same: the lane form of the RK4 (`rb_rk4_step_lanes`) inlines
# the vector field into its loop over lanes, and a helper that LLVM has not inlined by the time
# it vectorises (a call, or a tuple returned through memory) keeps the loop scalar.
scalar = njit(cache=True, error_model=ERROR_MODEL)


def _select_py(c, a, b):
    return a if c else b


@intrinsic
def _select_ir(typingctx, c, a, b):
    """`a if c else b` for a bool c and floats a, b, as one LLVM ``select`` of the two values.

    Written as a conditional expression, the arms of a switch stay a branch: LLVM sinks the
    arithmetic that only one arm uses into that arm, and the branch it then keeps (too much
    to speculate) stops the vectorisation of a lane loop (`rb_rk4_step_lanes`). A select
    gives the same value, both arms having been computed."""
    if not (isinstance(c, types.Boolean) and isinstance(a, types.Float)
            and isinstance(b, types.Float)):
        return None

    def codegen(context, builder, sig, args):
        x = context.cast(builder, args[1], sig.args[1], types.float64)
        y = context.cast(builder, args[2], sig.args[2], types.float64)
        return builder.select(args[0], x, y)

    return types.float64(c, a, b), codegen


# select(c, a, b): `a if c else b` without a branch; under NUMBA_DISABLE_JIT, the expression.
select = _select_py if numba.config.DISABLE_JIT else _select_ir

# An allocation matrix whose condition number exceeds this is singular for our purposes.
_ALLOC_MAX_COND = 1e10


class RigidBodyParams(Params):
    """The rigid-body vehicle: inertia, rotors, motors, aerodynamics, gravity, ground effect.

    The defaults are the `paper` preset of `quadctl.plant.vehicles` (the paper's mass and
    inertia, its "+" layout with 1 m arms and rho = k_m / k_eta = 0.05 m, rotor constants chosen
    so that the vehicle hovers at half its top rotor speed; see ``docs/vehicles.md``). The names
    follow RotorPy 3.0's parameter dictionaries (``rotorpy/vehicles/hummingbird_params.py``).
    Numbers are strict: a bool or a string is not a number. Arrays may be lists or tuples.

    Attributes
    ----------
    mass : float
        Vehicle mass m [kg]. Paper, eq. (45) block: 2.5.
    Ixx, Iyy, Izz : float
        Diagonal of the inertia matrix J about the centre of mass, body axes [kg m^2]. Paper
        (J1, J2, J3), eq. (45) block: 2, 2, 3.
    Ixy, Ixz, Iyz : float
        Off-diagonal entries of J [kg m^2], entered as RotorPy does: J = [[Ixx, Ixy, Ixz],
        [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]] (so Ixy is the matrix entry, minus the product of
        inertia integral of x y dm). Paper: 0 (symmetric vehicle). J must be positive definite.
    rotor_positions : 4 x (x, y, z)
        Rotor hub positions relative to the centre of mass, body frame [m]; any layout. Paper:
        the "+" layout with l = 1 m, rotor 1 on +x, 2 on +y, 3 on -x, 4 on -y (so that eq. (2)
        reads phi'' = l (F2 - F4) / J1 and theta'' = l (F3 - F1) / J2).
    rotor_directions : 4 ints, +1 or -1
        Sign of each rotor's drag torque on the body about body +z (RotorPy's
        `rotor_directions`): +1 for a rotor that spins clockwise seen from above. Paper: (1, -1,
        1, -1), eq. (2): psi'' = rho (F1 - F2 + F3 - F4) / J3.
    k_eta : float
        Thrust coefficient [N/(rad/s)^2]: rotor thrust k_eta w^2 along body +z. Paper preset:
        m g / (4 w_hover^2) with w_hover = 500 rad/s (hover at half the top speed).
    k_m : float
        Drag torque coefficient [N m/(rad/s)^2]: drag torque d_i k_m w^2 about body z. Paper
        preset: rho k_eta with rho = 0.05 m (SPEC default of the paper's rho).
    tau_m : float
        Motor time constant [s] of the first-order lag of the rotor speed toward its command.
        Paper preset: 0.02 (our choice; the paper has no motors).
    rotor_speed_min, rotor_speed_max : float
        Rotor speed range [rad/s]; commands are clipped to it. rotor_speed_min >= 0 (RotorPy's
        thrust k_eta w^2 does not reverse with the spin). Paper preset: 0, 1000.
    aero : bool
        Whether the aerodynamic terms (parasitic drag, rotor drag, induced inflow,
        translational lift, flapping moment) act, as RotorPy's `Multirotor(aero=...)`. Paper
        preset: False (eq. (1): "without consideration of air drag").
    c_Dx, c_Dy, c_Dz : float
        Parasitic (frame) drag coefficients along the body axes [N/(m/s)^2]: drag force
        -|v_a| diag(c_D) v_a at the centre of mass, v_a the body airspeed. Paper preset: the
        Hummingbird's scaled by the weight ratio (5x): 0.025, 0.025, 0.05.
    k_d : float
        Rotor drag ("H-force") coefficient [N/(rad/s)/(m/s)]: -w k_d times the in-plane airspeed
        of the hub. Paper preset: Hummingbird-similar, 5.58e-4 (docs/vehicles.md).
    k_z : float
        Induced inflow coefficient [N/(rad/s)/(m/s)]: thrust change -w k_z times the axial
        airspeed of the hub. Paper preset: Hummingbird-similar, 1.09e-3.
    k_h : float
        Translational lift coefficient [N/(m/s)^2]: thrust gain k_h times the square of the
        in-plane airspeed of the hub. Paper preset: Hummingbird-similar, 1.70e-2.
    k_flap : float
        Flapping moment coefficient [N m/(rad/s)/(m/s)], with RotorPy's sign: moment
        -k_flap w (v_hub x e3). Paper preset: 0 (as both RotorPy presets).
    g : float
        Gravity [m/s^2]. Paper, eq. (45) block: 9.81 (RotorPy hard-codes 9.81).
    ground_effect : bool
        Whether the paper's ground effect g_r(z) of eq. (3) acts: a world-vertical acceleration
        g_r(z) added to z'' as in eq. (1). Off by default.
    A, z0, z_cg : float
        Constants of eq. (3), as in `quadctl.plant.PlantParams`: A [m^3/s^2] (0.4668), z0 [m]
        (2), z_cg [m] (SPEC default 0.5).
    """

    model_config = ConfigDict(strict=True)

    mass: Positive = 2.5
    Ixx: Positive = 2.0
    Iyy: Positive = 2.0
    Izz: Positive = 3.0
    Ixy: float = 0.0
    Ixz: float = 0.0
    Iyz: float = 0.0
    rotor_positions: tuple[Vec3, Vec3, Vec3, Vec3] = PLUS_LAYOUT
    rotor_directions: tuple[int, int, int, int] = (1, -1, 1, -1)
    k_eta: Positive = 2.4525e-5
    k_m: NonNegative = 1.22625e-6
    tau_m: Positive = 0.02
    rotor_speed_min: NonNegative = 0.0
    rotor_speed_max: Positive = 1000.0
    aero: bool = False
    c_Dx: NonNegative = 0.025
    c_Dy: NonNegative = 0.025
    c_Dz: NonNegative = 0.05
    k_d: NonNegative = 5.58e-4
    k_z: NonNegative = 1.09e-3
    k_h: NonNegative = 1.70e-2
    k_flap: float = 0.0
    g: NonNegative = 9.81
    ground_effect: bool = False
    A: NonNegative = 0.4668
    z0: Positive = 2.0
    z_cg: Positive = 0.5

    @field_validator("rotor_positions", "rotor_directions", mode="before")
    @classmethod
    def _arrays_as_tuples(cls, value):
        """Lists (TOML arrays, numpy arrays) are taken as the tuples they describe; the numbers
        inside stay strict."""
        if isinstance(value, np.ndarray):
            value = value.tolist()
        if isinstance(value, list):
            return tuple(tuple(v) if isinstance(v, (list, np.ndarray)) else v for v in value)
        return value

    @field_validator("rotor_directions")
    @classmethod
    def _unit_directions(cls, value):
        if any(d not in (-1, 1) for d in value):
            raise ValueError(f"rotor_directions = {list(value)}: each direction must be +1 or -1")
        return value

    @model_validator(mode="after")
    def _physical(self):
        eig = np.linalg.eigvalsh(self.inertia())
        if not eig[0] > 0.0:
            raise ValueError(
                f"inertia (Ixx, Iyy, Izz, Ixy, Ixz, Iyz) = ({self.Ixx:g}, {self.Iyy:g}, "
                f"{self.Izz:g}, {self.Ixy:g}, {self.Ixz:g}, {self.Iyz:g}): the inertia matrix "
                f"must be positive definite (its smallest eigenvalue is {eig[0]:.3g} kg m^2)")
        if not self.rotor_speed_min < self.rotor_speed_max:
            raise ValueError(
                f"rotor_speed_min = {self.rotor_speed_min:g} >= rotor_speed_max = "
                f"{self.rotor_speed_max:g}: rotor_speed_min must be below rotor_speed_max")
        alloc = self.allocation_matrix()
        if not np.linalg.cond(alloc) < _ALLOC_MAX_COND:
            rank = np.linalg.matrix_rank(alloc)
            if not np.any(alloc[3]):
                culprit = f"k_m = {self.k_m:g}: the rotors make no yaw moment; k_m must be > 0"
            elif abs(sum(self.rotor_directions)) == 4:
                culprit = (f"rotor_directions = {list(self.rotor_directions)}: all rotors turn "
                           "the same way; the yaw moment needs both directions")
            else:
                culprit = (f"rotor_positions = {[list(r) for r in self.rotor_positions]}: this "
                           "layout cannot make every combination of thrust and moments; the "
                           "rotors must not be collinear and must not pair up their yaw and "
                           "roll/pitch moments")
            raise ValueError(f"{culprit} (the allocation matrix from the 4 rotor thrusts to "
                             f"collective thrust and 3 moments is singular, rank {rank})")
        lo, hi = self.collective_range()
        if not lo <= hi:
            raise ValueError(
                f"rotor_positions = {[list(r) for r in self.rotor_positions]}: no collective "
                "thrust keeps every rotor within [k_eta rotor_speed_min^2, k_eta "
                "rotor_speed_max^2] at zero moments; move the rotors around the centre of mass")
        return self

    def inertia(self) -> np.ndarray:
        """The inertia matrix J [kg m^2] (RotorPy's layout of the off-diagonal entries)."""
        return np.array([[self.Ixx, self.Ixy, self.Ixz],
                         [self.Ixy, self.Iyy, self.Iyz],
                         [self.Ixz, self.Iyz, self.Izz]])

    def allocation_matrix(self) -> np.ndarray:
        """ALLOC with (T, Mx, My, Mz) = ALLOC f for rotor thrusts f (4) along body +z.

        Row 1 is the collective thrust T = sum f_i [N]; rows 2-3 the moments of the thrusts
        about body x and y, r_i x (f_i e3) = (y_i f_i, -x_i f_i, 0) [N m]; row 4 the drag
        torques d_i k_m w_i^2 = d_i (k_m / k_eta) f_i [N m]. RotorPy's ``Multirotor.f_to_TM``
        is the same matrix. Without aerodynamics this is exact: the rotors' wrench on the body.
        """
        r = np.asarray(self.rotor_positions, dtype=float)
        return np.vstack([np.ones(4), r[:, 1], -r[:, 0],
                          np.asarray(self.rotor_directions, dtype=float) * self.k_m / self.k_eta])

    def thrust_range(self) -> tuple[float, float]:
        """Range of one rotor's thrust [N]: [k_eta w_min^2, k_eta w_max^2]."""
        return self.k_eta * self.rotor_speed_min ** 2, self.k_eta * self.rotor_speed_max ** 2

    def collective_range(self) -> tuple[float, float]:
        """Range of the collective thrust T [N] for which the zero-moment thrusts
        f = T MIX[:, 0] are all within `thrust_range` (for a symmetric layout, 4 f_min to
        4 f_max)."""
        fmin, fmax = self.thrust_range()
        col = np.linalg.inv(self.allocation_matrix())[:, 0]
        lo, hi = -np.inf, np.inf
        for c in col:
            if c > 0.0:
                lo, hi = max(lo, fmin / c), min(hi, fmax / c)
            elif c < 0.0:
                lo, hi = max(lo, fmax / c), min(hi, fmin / c)
            elif not fmin <= 0.0:
                lo, hi = np.inf, -np.inf
        return lo, hi

    def hover_speed(self) -> float:
        """Rotor speed [rad/s] at which four equal rotors carry the weight: sqrt(m g / (4 k_eta))
        (the hover of a symmetric layout)."""
        return math.sqrt(self.mass * self.g / (4.0 * self.k_eta))

    def to_array(self) -> np.ndarray:
        """The flat float64 vector read by the compiled functions (layout ``RB_*``), with the
        inverse inertia, the allocation matrix, its inverse and the thrust ranges precomputed."""
        p = np.zeros(N_RB_PARAMS)
        p[RB_MASS] = self.mass
        p[RB_G] = self.g
        J = self.inertia()
        p[RB_J:RB_J + 9] = J.ravel()
        p[RB_JINV:RB_JINV + 9] = np.linalg.inv(J).ravel()
        p[RB_RPOS:RB_RPOS + 12] = np.asarray(self.rotor_positions, dtype=float).ravel()
        p[RB_DIR:RB_DIR + 4] = self.rotor_directions
        p[RB_KETA] = self.k_eta
        p[RB_KM] = self.k_m
        p[RB_TAU] = self.tau_m
        p[RB_INV_TAU] = 1.0 / self.tau_m
        p[RB_WMIN] = self.rotor_speed_min
        p[RB_WMAX] = self.rotor_speed_max
        p[RB_AERO] = 1.0 if self.aero else 0.0
        p[RB_CDX], p[RB_CDY], p[RB_CDZ] = self.c_Dx, self.c_Dy, self.c_Dz
        p[RB_KD], p[RB_KZ], p[RB_KH], p[RB_KFLAP] = self.k_d, self.k_z, self.k_h, self.k_flap
        p[RB_GE] = 1.0 if self.ground_effect else 0.0
        p[RB_A], p[RB_Z0], p[RB_ZCG] = self.A, self.z0, self.z_cg
        alloc = self.allocation_matrix()
        p[RB_ALLOC:RB_ALLOC + 16] = alloc.ravel()
        p[RB_MIX:RB_MIX + 16] = np.linalg.inv(alloc).ravel()
        p[RB_FMIN], p[RB_FMAX] = self.thrust_range()
        p[RB_TMIN], p[RB_TMAX] = self.collective_range()
        return p


# --- kinematics -----------------------------------------------------------------------------


@hot
def rotation(qw, qx, qy, qz):
    """Rotation matrix R(q) (body -> world) of the quaternion q, row-major 9-tuple.

    Written in the homogeneous form R = I + (2 / |q|^2) (...), which is the rotation of q / |q|
    for any non-zero q (as scipy's ``Rotation.from_quat``, which RotorPy uses, normalises
    first): the RK4 stages see a proper rotation although their quaternions drift off unit norm.
    """
    s = 2.0 / (qw * qw + qx * qx + qy * qy + qz * qz)
    return (1.0 - s * (qy * qy + qz * qz), s * (qx * qy - qw * qz), s * (qx * qz + qw * qy),
            s * (qx * qy + qw * qz), 1.0 - s * (qx * qx + qz * qz), s * (qy * qz - qw * qx),
            s * (qx * qz - qw * qy), s * (qy * qz + qw * qx), 1.0 - s * (qx * qx + qy * qy))


@hot
def quat_derivative(qw, qx, qy, qz, wx, wy, wz):
    """q' = q (x) (0, omega) / 2 for the body rates omega (Hamilton product), as (qw', qx',
    qy', qz'). RotorPy's ``quat_dot`` is the same map on its scalar-last quaternion ("Quaternions
    and Dynamics", B. Graf), also without a norm-keeping penalty term."""
    return (-0.5 * (qx * wx + qy * wy + qz * wz),
            0.5 * (qw * wx + qy * wz - qz * wy),
            0.5 * (qw * wy + qz * wx - qx * wz),
            0.5 * (qw * wz + qx * wy - qy * wx))


@hot
def euler_zyx(q):
    """Z-Y-X Euler angles (phi, theta, psi) [rad] of the quaternion q = (qw, qx, qy, qz).

    They are the roll, pitch and yaw of the paper's R of eq. (1), R = Rz(psi) Ry(theta)
    Rx(phi), read from R's entries R32 = s(phi) c(theta), R33 = c(phi) c(theta), R31 = -s(theta),
    R21 = c(theta) s(psi), R11 = c(theta) c(psi) (all scaled by |q|^2, which atan2 ignores, so q
    need not be unit). theta by atan2 against cos(theta) keeps full accuracy near +-90 deg;
    phi and psi are in (-pi, pi] (see `unwrap_angle`).
    """
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    r11 = qw * qw + qx * qx - qy * qy - qz * qz
    r21 = 2.0 * (qx * qy + qw * qz)
    r31 = 2.0 * (qx * qz - qw * qy)
    r32 = 2.0 * (qy * qz + qw * qx)
    r33 = qw * qw - qx * qx - qy * qy + qz * qz
    phi = math.atan2(r32, r33)
    theta = math.atan2(-r31, math.sqrt(r11 * r11 + r21 * r21))
    psi = math.atan2(r21, r11)
    return (phi, theta, psi)


@hot
def quat_from_euler(phi, theta, psi):
    """The unit quaternion (qw, qx, qy, qz) of R = Rz(psi) Ry(theta) Rx(phi), eq. (1):
    q = q_z(psi) (x) q_y(theta) (x) q_x(phi)."""
    cr, sr = math.cos(0.5 * phi), math.sin(0.5 * phi)
    cp, sp = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cy, sy = math.cos(0.5 * psi), math.sin(0.5 * psi)
    return (cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


@hot
def euler_rates(phi, theta, omega):
    """Euler angle rates (phi', theta', psi') [rad/s] from the body rates omega (3) for the
    Z-Y-X angles of eq. (1): phi' = p + (q s(phi) + r c(phi)) t(theta), theta' = q c(phi) -
    r s(phi), psi' = (q s(phi) + r c(phi)) / c(theta). Singular at theta = +-90 deg."""
    p, q, r = omega[0], omega[1], omega[2]
    sph, cph = math.sin(phi), math.cos(phi)
    cth = math.cos(theta)
    a = (q * sph + r * cph) / cth
    return (p + a * math.sin(theta), q * cph - r * sph, a)


@hot
def body_rates_from_euler_rates(phi, theta, dphi, dtheta, dpsi):
    """Body rates (p, q, r) [rad/s] of the Euler angle rates of eq. (1) (inverse of
    `euler_rates`): p = phi' - s(theta) psi', q = c(phi) theta' + s(phi) c(theta) psi',
    r = -s(phi) theta' + c(phi) c(theta) psi'."""
    sph, cph = math.sin(phi), math.cos(phi)
    sth, cth = math.sin(theta), math.cos(theta)
    return (dphi - sth * dpsi, cph * dtheta + sph * cth * dpsi, -sph * dtheta + cph * cth * dpsi)


@hot
def unwrap_angle(angle, reference):
    """`angle` plus the multiple of 2 pi that brings it closest to `reference` [rad]: a yaw
    from `euler_zyx` made continuous along a run (pass the previous sample's yaw)."""
    two_pi = 2.0 * math.pi
    return angle + two_pi * math.floor((reference - angle) / two_pi + 0.5)


@hot
def paper_state(x):
    """The paper's 12-state (x, y, z, phi, theta, psi, x', y', z', phi', theta', psi') of the
    rigid-body state x: position, Z-Y-X Euler angles of R(q) (`euler_zyx`), world velocity and
    Euler rates by the kinematics (`euler_rates`). psi is in (-pi, pi]."""
    phi, theta, psi = euler_zyx((x[6], x[7], x[8], x[9]))
    dphi, dtheta, dpsi = euler_rates(phi, theta, (x[10], x[11], x[12]))
    return (x[0], x[1], x[2], phi, theta, psi, x[3], x[4], x[5], dphi, dtheta, dpsi)


def initial_state(position=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0), euler=(0.0, 0.0, 0.0),
                  euler_rates=(0.0, 0.0, 0.0), rotor_speeds=(0.0, 0.0, 0.0, 0.0)) -> np.ndarray:
    """A rigid-body state (17) from the paper's description of an initial condition: position
    [m], velocity [m/s] (world), Z-Y-X Euler angles (phi, theta, psi) [rad], their rates
    [rad/s] and the rotor speeds [rad/s]."""
    phi, theta, psi = (float(a) for a in euler)
    x = np.empty(N_RB_STATE)
    x[X_POS:X_POS + 3] = position
    x[X_VEL:X_VEL + 3] = velocity
    x[X_QUAT:X_QUAT + 4] = quat_from_euler(phi, theta, psi)
    x[X_OMEGA:X_OMEGA + 3] = body_rates_from_euler_rates(phi, theta, *(float(r) for r in
                                                                     euler_rates))
    x[X_ROTOR:X_ROTOR + 4] = rotor_speeds
    return x


# --- the vector field -----------------------------------------------------------------------


@hot
def _rotor_wrench(rx, ry, rz, d, w, ax, ay, az, wx, wy, wz, k_eta, k_m, k_d, k_z, k_h, k_flap,
                  aero):
    """Force (fx, fy, fz) [N] and moment about the centre of mass (mx, my, mz) [N m] of the
    rotor at r = (rx, ry, rz) [m] with direction d, spinning at w [rad/s], body frame; (ax, ay,
    az) is the body airspeed of the centre of mass [m/s], (wx, wy, wz) the body rates. As
    ``Multirotor.compute_body_wrench`` (RotorPy 3.0):

    * hub airspeed v_i = v_a + omega x r_i;
    * thrust T_i = k_eta w^2 e3;
    * with aerodynamics, rotor drag and induced inflow H_i = -w diag(k_d, k_d, k_z) v_i, and
      translational lift k_h (v_ix^2 + v_iy^2) e3 added to the thrust;
    * moment r_i x (T_i + H_i) + d_i k_m w^2 e3, and with aerodynamics the flapping moment
      -k_flap w (v_i x e3) = -k_flap w (v_iy, -v_ix, 0).
    """
    vx = ax + (wy * rz - wz * ry)
    vy = ay + (wz * rx - wx * rz)
    vz = az + (wx * ry - wy * rx)
    # The aerodynamic terms are computed either way and selected by `aero` (`select`: the
    # values of an `if aero:` block, without its branch, so that the lane loop of
    # `rb_rk4_step_lanes` vectorises).
    thrust = k_eta * w * w
    fx = select(aero, -w * k_d * vx, 0.0)
    fy = select(aero, -w * k_d * vy, 0.0)
    fz = select(aero, thrust + (k_h * (vx * vx + vy * vy) - w * k_z * vz), thrust)
    flap_x = select(aero, -k_flap * w * vy, 0.0)
    flap_y = select(aero, k_flap * w * vx, 0.0)
    mx = ry * fz - rz * fy + flap_x
    my = rz * fx - rx * fz + flap_y
    mz = rx * fy - ry * fx + d * k_m * w * w
    return (fx, fy, fz, mx, my, mz)


@hot
def rb_derivative(x, w_cmd, wind, p):
    """dx/dt of the rigid-body state x (17, tuple or array) as a 17-tuple.

    Inputs: the commanded rotor speeds w_cmd (4) [rad/s], the wind velocity (3) [m/s] (world
    frame), and the flat parameters p of `RigidBodyParams.to_array`. The equations, term by
    term as ``rotorpy.vehicles.multirotor.Multirotor._s_dot_fn`` (RotorPy 3.0):

    * position: p' = v;
    * velocity (Newton): m v' = R F_b - m g e3 (+ m g_r(z) e3 with the paper's ground effect
      (3), which RotorPy does not have), F_b = sum_i (T_i + H_i) + D the body force of
      `_rotor_wrench` and the parasitic drag D = -|v_a| diag(c_Dx, c_Dy, c_Dz) v_a, on the body
      airspeed v_a = R^T (v - wind);
    * attitude: q' = q (x) (0, omega) / 2 (`quat_derivative`);
    * body rates (Euler, full inertia, gyroscopic term): J omega' = M_b - omega x J omega;
    * rotor speeds (first-order motor lag): w_i' = (clip(w_cmd_i, w_min, w_max) - w_i) / tau_m
      (RotorPy clips the command in ``Multirotor.step`` before integrating).
    """
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    wx, wy, wz = x[10], x[11], x[12]
    R11, R12, R13, R21, R22, R23, R31, R32, R33 = rotation(qw, qx, qy, qz)
    # Airspeed: velocity relative to the wind, in body axes, v_a = R^T (v - wind).
    ux = x[3] - wind[0]
    uy = x[4] - wind[1]
    uz = x[5] - wind[2]
    ax = R11 * ux + R21 * uy + R31 * uz
    ay = R12 * ux + R22 * uy + R32 * uz
    az = R13 * ux + R23 * uy + R33 * uz
    aero = p[RB_AERO] != 0.0
    k_eta, k_m, k_d, k_z, k_h, k_flap = (p[RB_KETA], p[RB_KM], p[RB_KD], p[RB_KZ], p[RB_KH],
                                         p[RB_KFLAP])
    r = RB_RPOS
    f1 = _rotor_wrench(p[r], p[r + 1], p[r + 2], p[RB_DIR], x[13], ax, ay, az, wx, wy, wz,
                       k_eta, k_m, k_d, k_z, k_h, k_flap, aero)
    f2 = _rotor_wrench(p[r + 3], p[r + 4], p[r + 5], p[RB_DIR + 1], x[14], ax, ay, az, wx, wy,
                       wz, k_eta, k_m, k_d, k_z, k_h, k_flap, aero)
    f3 = _rotor_wrench(p[r + 6], p[r + 7], p[r + 8], p[RB_DIR + 2], x[15], ax, ay, az, wx, wy,
                       wz, k_eta, k_m, k_d, k_z, k_h, k_flap, aero)
    f4 = _rotor_wrench(p[r + 9], p[r + 10], p[r + 11], p[RB_DIR + 3], x[16], ax, ay, az, wx,
                       wy, wz, k_eta, k_m, k_d, k_z, k_h, k_flap, aero)
    Fx = f1[0] + f2[0] + f3[0] + f4[0]
    Fy = f1[1] + f2[1] + f3[1] + f4[1]
    Fz = f1[2] + f2[2] + f3[2] + f4[2]
    Mx = f1[3] + f2[3] + f3[3] + f4[3]
    My = f1[4] + f2[4] + f3[4] + f4[4]
    Mz = f1[5] + f2[5] + f3[5] + f4[5]
    # Parasitic drag at the centre of mass (with aerodynamics). The switches select between
    # values computed either way, as in `_rotor_wrench`.
    speed = math.sqrt(ax * ax + ay * ay + az * az)
    Fx = select(aero, Fx - speed * p[RB_CDX] * ax, Fx)
    Fy = select(aero, Fy - speed * p[RB_CDY] * ay, Fy)
    Fz = select(aero, Fz - speed * p[RB_CDZ] * az, Fz)
    # Newton: v' = R F_b / m - g e3 (+ g_r e3).
    inv_m = 1.0 / p[RB_MASS]
    gz = -p[RB_G]
    gz = select(p[RB_GE] != 0.0, gz + ground_effect(x[2], p[RB_A], p[RB_ZCG], p[RB_Z0]), gz)
    dvx = (R11 * Fx + R12 * Fy + R13 * Fz) * inv_m
    dvy = (R21 * Fx + R22 * Fy + R23 * Fz) * inv_m
    dvz = (R31 * Fx + R32 * Fy + R33 * Fz) * inv_m + gz
    # Euler: omega' = J^-1 (M - omega x J omega).
    hx = p[RB_J] * wx + p[RB_J + 1] * wy + p[RB_J + 2] * wz
    hy = p[RB_J + 3] * wx + p[RB_J + 4] * wy + p[RB_J + 5] * wz
    hz = p[RB_J + 6] * wx + p[RB_J + 7] * wy + p[RB_J + 8] * wz
    tx = Mx - (wy * hz - wz * hy)
    ty = My - (wz * hx - wx * hz)
    tz = Mz - (wx * hy - wy * hx)
    dwx = p[RB_JINV] * tx + p[RB_JINV + 1] * ty + p[RB_JINV + 2] * tz
    dwy = p[RB_JINV + 3] * tx + p[RB_JINV + 4] * ty + p[RB_JINV + 5] * tz
    dwz = p[RB_JINV + 6] * tx + p[RB_JINV + 7] * ty + p[RB_JINV + 8] * tz
    dqw, dqx, dqy, dqz = quat_derivative(qw, qx, qy, qz, wx, wy, wz)
    # Motor lag toward the clipped command.
    lo, hi, k = p[RB_WMIN], p[RB_WMAX], p[RB_INV_TAU]
    return (x[3], x[4], x[5], dvx, dvy, dvz, dqw, dqx, dqy, dqz, dwx, dwy, dwz,
            k * (clip(w_cmd[0], lo, hi) - x[13]), k * (clip(w_cmd[1], lo, hi) - x[14]),
            k * (clip(w_cmd[2], lo, hi) - x[15]), k * (clip(w_cmd[3], lo, hi) - x[16]))


# `rb_derivative` compiled on its own (called, not inlined): the RK4 stages and the Python
# convenience forms share this one compiled body. Inlining it into each of the four stages at
# numba's IR level made the RK4 step take 2-3x longer to compile for no measurable speed (its
# array argument p is a borrowed view inside the engine's loop, so the call costs no reference
# counting there).
rb_derivative_outlined = njit(cache=True, error_model=ERROR_MODEL)(
    getattr(rb_derivative, "py_func", rb_derivative))


@hot
def as_state(x):
    """The 17-tuple of a rigid-body state (array or tuple)."""
    return (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11], x[12],
            x[13], x[14], x[15], x[16])


@hot
def _axpy17(x, a, k):
    """x + a k on 17-tuples."""
    return (x[0] + a * k[0], x[1] + a * k[1], x[2] + a * k[2], x[3] + a * k[3],
            x[4] + a * k[4], x[5] + a * k[5], x[6] + a * k[6], x[7] + a * k[7],
            x[8] + a * k[8], x[9] + a * k[9], x[10] + a * k[10], x[11] + a * k[11],
            x[12] + a * k[12], x[13] + a * k[13], x[14] + a * k[14], x[15] + a * k[15],
            x[16] + a * k[16])


@hot
def _rk4_sum17(x, c, k1, k2, k3, k4):
    """x + c (k1 + 2 k2 + 2 k3 + k4) on 17-tuples (constant indices: no `switch` in a lane
    loop)."""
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
            x[11] + c * (k1[11] + 2.0 * k2[11] + 2.0 * k3[11] + k4[11]),
            x[12] + c * (k1[12] + 2.0 * k2[12] + 2.0 * k3[12] + k4[12]),
            x[13] + c * (k1[13] + 2.0 * k2[13] + 2.0 * k3[13] + k4[13]),
            x[14] + c * (k1[14] + 2.0 * k2[14] + 2.0 * k3[14] + k4[14]),
            x[15] + c * (k1[15] + 2.0 * k2[15] + 2.0 * k3[15] + k4[15]),
            x[16] + c * (k1[16] + 2.0 * k2[16] + 2.0 * k3[16] + k4[16]))


@hot
def _rb_rk4(f, x, w_cmd, wind, p, h):
    """One classic RK4 step of the vector field `f` (`rb_derivative` or its outlined form) over
    h with w_cmd and wind held, then q divided by its norm: the formula of `rb_rk4_step` and
    `rb_rk4_step_lanes`, written once, so that both give the same bits (x, w_cmd, wind are
    tuples)."""
    a = 0.5 * h
    k1 = f(x, w_cmd, wind, p)
    k2 = f(_axpy17(x, a, k1), w_cmd, wind, p)
    k3 = f(_axpy17(x, a, k2), w_cmd, wind, p)
    k4 = f(_axpy17(x, h, k3), w_cmd, wind, p)
    y = _rk4_sum17(x, h / 6.0, k1, k2, k3, k4)
    n = 1.0 / math.sqrt(y[6] * y[6] + y[7] * y[7] + y[8] * y[8] + y[9] * y[9])
    return (y[0], y[1], y[2], y[3], y[4], y[5], y[6] * n, y[7] * n, y[8] * n, y[9] * n,
            y[10], y[11], y[12], y[13], y[14], y[15], y[16])


@hot
def rb_rk4_step(x, w_cmd, wind, p, h):
    """One classic RK4 step of `rb_derivative` over h [s] with the rotor command and the wind
    held; x is a 17-tuple or array, the new state is returned as a 17-tuple (the stages call
    `rb_derivative_outlined`, the same function compiled once).

    After the step the quaternion is divided by its norm (RK4 keeps |q| = 1 only to O(h^5) per
    step, while the exact flow keeps it exactly); RotorPy's ``Multirotor.step`` renormalises
    after each integration step the same way. The division changes q by the step's own error
    order, so the step remains fourth order (tested). The lane engine evaluates the same
    formula (`_rb_rk4`) in SIMD lanes (`rb_rk4_step_lanes`).
    """
    # Tuples throughout: one compiled specialisation of the derivative, state in registers.
    return _rb_rk4(rb_derivative_outlined, as_state(x), (w_cmd[0], w_cmd[1], w_cmd[2], w_cmd[3]),
                   (wind[0], wind[1], wind[2]), p, h)


@hot
def rb_field_params(p):
    """Entries 0..RB_ZCG of the parameter vector p (all that `rb_derivative` reads) as a tuple,
    for `rb_rk4_step_lanes`: values a lane loop knows not to change (an array might alias the
    states it stores), read once per call with constant indices (`quadctl._jit.fixed_tuple`;
    until 0.7.7 written out entry by entry here, when numba's `to_fixed_tuple` took ~5 us for
    such a tuple)."""
    return fixed_tuple(p, N_RB_FIELD)


@hot
def rb_rk4_step_lanes(x, w_cmd, wind, p, h):
    """`rb_rk4_step` for a loop over lanes that LLVM vectorises (`quadctl.sim.lanes`): the same
    formula (`_rb_rk4`) with the vector field `rb_derivative` inlined into each stage (a call
    inside the loop would keep it scalar). x, w_cmd, wind are tuples; p is the parameter vector
    as a tuple (`rb_field_params`), so that its switches (aerodynamics, ground effect) are
    values the loop knows not to change, and the loop needs no overlap checks against it. The
    vector field has no libm call, and its per-lane choices (the motor command's clip, the
    ground effect's range) are selects: every lane gets `rb_rk4_step`'s bits, with no
    fall-back."""
    return _rb_rk4(rb_derivative, x, w_cmd, wind, p, h)


# --- the actuator chain ---------------------------------------------------------------------
#
# controller u (paper units, eq. (4)) --paper_input_to_wrench--> body wrench (T, Mx, My, Mz)
#   --saturate_thrusts--> rotor thrusts in range (priority: collective, roll/pitch, yaw)
#   --thrusts_to_speeds--> rotor speed commands --motor lag (rb_derivative)--> rotor speeds.
# A controller that outputs a wrench enters at saturate_thrusts; one that outputs rotor thrusts
# enters through thrusts_to_wrench (the same saturation then applies).


@hot
def paper_input_to_wrench(u1, u2, u3, u4, model_mass, J1, J2, J3, l):
    """Collective thrust T [N] and body moments (Mx, My, Mz) [N m] of the paper's normalised
    inputs u of eq. (4), through the controller's model (mass, J1, J2, J3, arm l).

    Eq. (4) with the rotors of the "+" layout at distance l: u1 = sum F / m, so T = m u1;
    phi'' = l u2 (8) is l (F2 - F4) / J1 = Mx / J1 with Mx = l (F2 - F4), so Mx = J1 l u2;
    likewise My = l (F3 - F1) = J2 l u3 (9); and psi'' = u4 (10) = rho (F1 - F2 + F3 - F4) / J3
    = Mz / J3, so Mz = J3 u4. At hover (small angles and rates) the rigid body then answers with
    the accelerations of eqs. (7)-(10).
    """
    return (model_mass * u1, J1 * l * u2, J2 * l * u3, J3 * u4)


@hot
def wrench_to_thrusts(T, Mx, My, Mz, p):
    """Rotor thrusts f = MIX (T, Mx, My, Mz) [N] by the inverse allocation matrix (no limits)."""
    m = RB_MIX
    return (p[m] * T + p[m + 1] * Mx + p[m + 2] * My + p[m + 3] * Mz,
            p[m + 4] * T + p[m + 5] * Mx + p[m + 6] * My + p[m + 7] * Mz,
            p[m + 8] * T + p[m + 9] * Mx + p[m + 10] * My + p[m + 11] * Mz,
            p[m + 12] * T + p[m + 13] * Mx + p[m + 14] * My + p[m + 15] * Mz)


@hot
def thrusts_to_wrench(f1, f2, f3, f4, p):
    """(T, Mx, My, Mz) = ALLOC f of the rotor thrusts f [N] (see
    `RigidBodyParams.allocation_matrix`)."""
    a = RB_ALLOC
    return (p[a] * f1 + p[a + 1] * f2 + p[a + 2] * f3 + p[a + 3] * f4,
            p[a + 4] * f1 + p[a + 5] * f2 + p[a + 6] * f3 + p[a + 7] * f4,
            p[a + 8] * f1 + p[a + 9] * f2 + p[a + 10] * f3 + p[a + 11] * f4,
            p[a + 12] * f1 + p[a + 13] * f2 + p[a + 14] * f3 + p[a + 15] * f4)


_FREE = 1e300   # "no bound" for a rotor that the yaw moment does not move


@scalar
def _yaw_window(a, b, c, lo, hi):
    """The yaw fractions beta one rotor allows as a function of the roll/pitch fraction alpha,
    for its thrust a + alpha b + beta c to stay in [lo, hi]: l0 + l1 alpha <= beta <= u0 +
    u1 alpha, returned as (l0, l1, u0, u1, alpha_max). A rotor the yaw moment does not move
    (c = 0) bounds alpha alone (alpha_max), and beta not at all."""
    if c > 0.0:
        return ((lo - a) / c, -b / c, (hi - a) / c, -b / c, 1.0)
    if c < 0.0:
        return ((hi - a) / c, -b / c, (lo - a) / c, -b / c, 1.0)
    s = 1.0
    if b > 0.0:
        s = (hi - a) / b
    elif b < 0.0:
        s = (lo - a) / b
    return (-_FREE, 0.0, _FREE, 0.0, s)


@hot
def saturate_thrusts(T, Mx, My, Mz, p):
    """Rotor thrusts (4) [N] in [k_eta w_min^2, k_eta w_max^2] that realise the wrench
    (T, Mx, My, Mz) when it is realisable, and otherwise the nearest one in this priority:
    collective thrust first, then roll and pitch, then yaw.

    By linearity the thrusts are f = a + alpha b + beta c, with a = MIX (T', 0, 0, 0),
    b = MIX (0, Mx, My, 0), c = MIX (0, 0, 0, Mz) and, chosen in turn:

    1. T' = T clipped to the collective range at zero moments (`RigidBodyParams.
       collective_range`; 4 f_min to 4 f_max for a symmetric layout);
    2. alpha in [0, 1], the largest fraction of the roll/pitch moment for which some yaw
       fraction beta in [0, 1] keeps every rotor in range (the roll/pitch moment keeps its
       direction and is only shortened, and never for the sake of yaw);
    3. beta in [0, 1], the largest yaw fraction that then fits (yaw is reduced, never reversed
       or amplified).

    This is a lexicographic maximisation: a realisable wrench gives alpha = beta = 1 (returned
    exactly); the thrusts depend continuously on the wrench. Attitude control needs roll and
    pitch to tilt the thrust; yaw, the weakest moment of a quadrotor and the least urgent,
    gives way first; the collective is kept so that the climb rate is as commanded. Step 2 is
    a two-variable linear programme solved in closed form: each rotor bounds beta between two
    lines in alpha, and alpha stops where some lower line crosses some upper one (the bounds
    beta >= 0 and beta <= 1 are two more lines). The final clip only removes rounding.
    """
    lo, hi = p[RB_FMIN], p[RB_FMAX]
    Tc = clip(T, p[RB_TMIN], p[RB_TMAX])
    a1, a2, a3, a4 = wrench_to_thrusts(Tc, 0.0, 0.0, 0.0, p)
    b1, b2, b3, b4 = wrench_to_thrusts(0.0, Mx, My, 0.0, p)
    c1, c2, c3, c4 = wrench_to_thrusts(0.0, 0.0, 0.0, Mz, p)
    w1 = _yaw_window(a1, b1, c1, lo, hi)
    w2 = _yaw_window(a2, b2, c2, lo, hi)
    w3 = _yaw_window(a3, b3, c3, lo, hi)
    w4 = _yaw_window(a4, b4, c4, lo, hi)
    # beta >= 0 and beta <= 1 as a fifth window.
    windows = (w1, w2, w3, w4, (0.0, 0.0, 1.0, 0.0, 1.0))
    alpha = 1.0
    for j in range(5):
        alpha = min(alpha, windows[j][4])
        for k in range(5):
            # lower line j <= upper line k: (u0_k - l0_j) + (u1_k - l1_j) alpha >= 0.
            slope = windows[k][3] - windows[j][1]
            if slope < 0.0:
                alpha = min(alpha, (windows[k][2] - windows[j][0]) / -slope)
    alpha = max(alpha, 0.0)
    beta = 1.0
    for k in range(4):
        beta = min(beta, windows[k][2] + windows[k][3] * alpha)
    beta = max(beta, 0.0)
    return (clip(a1 + alpha * b1 + beta * c1, lo, hi), clip(a2 + alpha * b2 + beta * c2, lo, hi),
            clip(a3 + alpha * b3 + beta * c3, lo, hi), clip(a4 + alpha * b4 + beta * c4, lo, hi))


@hot
def thrusts_to_speeds(f1, f2, f3, f4, p):
    """Rotor speed commands w_i = sqrt(f_i / k_eta) [rad/s] of the thrusts f [N], a negative
    thrust taken as zero and the speed clipped to [w_min, w_max]."""
    k = 1.0 / p[RB_KETA]
    lo, hi = p[RB_WMIN], p[RB_WMAX]
    return (clip(math.sqrt(max(f1, 0.0) * k), lo, hi), clip(math.sqrt(max(f2, 0.0) * k), lo, hi),
            clip(math.sqrt(max(f3, 0.0) * k), lo, hi), clip(math.sqrt(max(f4, 0.0) * k), lo, hi))


@hot
def wrench_to_speed_commands(T, Mx, My, Mz, p):
    """The chain from a body wrench to rotor speed commands: `saturate_thrusts` then
    `thrusts_to_speeds`."""
    f1, f2, f3, f4 = saturate_thrusts(T, Mx, My, Mz, p)
    return thrusts_to_speeds(f1, f2, f3, f4, p)


# --- convenience forms (allocating; for scipy, tests and users) ------------------------------


def rb_f(x, w_cmd, wind, p) -> np.ndarray:
    """`rb_derivative` as an array (calls the compiled function from Python)."""
    return np.array(rb_derivative_outlined(tuple(float(v) for v in x),
                                           tuple(float(v) for v in w_cmd),
                                           tuple(float(v) for v in wind),
                                           np.ascontiguousarray(p, dtype=np.float64)))


@njit(cache=True, error_model=ERROR_MODEL)
def _open_loop(x0, w_cmds, winds, p, dt, n_sub, out):
    """Compiled body of `simulate_open_loop`."""
    x = as_state(x0)
    for i in range(N_RB_STATE):
        out[0, i] = x[i]
    for k in range(w_cmds.shape[0]):
        w = (w_cmds[k, 0], w_cmds[k, 1], w_cmds[k, 2], w_cmds[k, 3])
        v = (winds[k, 0], winds[k, 1], winds[k, 2])
        for _ in range(n_sub):
            x = rb_rk4_step(x, w, v, p, dt)
        for i in range(N_RB_STATE):
            out[k + 1, i] = x[i]


def simulate_open_loop(x0, w_cmds, winds, p, dt: float, n_sub: int) -> np.ndarray:
    """Open-loop trajectory: row k + 1 is the state after control period k, over which the
    rotor command w_cmds[k] (4) and the wind winds[k] (3) are held and `n_sub` RK4 steps of
    dt [s] are taken. Returns (len(w_cmds) + 1, 17), row 0 being x0."""
    w_cmds = np.ascontiguousarray(w_cmds, dtype=np.float64).reshape(-1, 4)
    winds = np.ascontiguousarray(np.broadcast_to(np.asarray(winds, dtype=np.float64),
                                                 (w_cmds.shape[0], 3)))
    out = np.empty((w_cmds.shape[0] + 1, N_RB_STATE))
    _open_loop(np.ascontiguousarray(x0, dtype=np.float64), w_cmds, winds,
               np.ascontiguousarray(p, dtype=np.float64), float(dt), int(n_sub), out)
    return out
