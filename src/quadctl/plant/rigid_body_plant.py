"""The rigid-body vehicle (`quadctl.plant.rigid_body`) on the plant interface: kind
"rigid-body", with a vehicle preset (`quadctl.plant.vehicles`).

The actuator chain from a controller's input u (the paper's normalised inputs of eq. (4), in
the controller's model) to the rotors:

    u --(paper_input_to_wrench, the controller's model m, J1, J2, J3, l)--> (T, Mx, My, Mz)
      --(saturate_thrusts: collective, then roll/pitch, then yaw)--> rotor thrusts f_i
      --(thrusts_to_speeds)--> rotor speed commands, held over the control period
      --(motor lag tau_m, in the vector field)--> rotor speeds.

A controller whose output is a body wrench (``output = "wrench"``) enters at
saturate_thrusts, one whose output is rotor thrusts (``"thrusts"``) after it (its thrusts are
saturated with the same priority only when one is out of range).

The logged u is then what the saturated thrusts realise, mapped back through the controller's
model (equal to the command while no rotor saturates), as for the paper's plant with rotor
force limits, whatever the controller outputs. The measured configuration is the paper's
12-state of the rigid body: position, Z-Y-X Euler angles of R(q) (the paper's R of eq. (1)),
velocity and Euler rates.
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np
from pydantic import model_validator

from quadctl._jit import flat, hot
from quadctl._jit import lane as at
from quadctl.plant.interface import Plant, register_plant
from quadctl.plant.model import ground_effect
from quadctl.plant.params import ModelParams
from quadctl.plant.rigid_body import (
    N_RB_PARAMS, RB_A, RB_FMAX, RB_FMIN, RB_GE, RB_Z0, RB_ZCG, RigidBodyParams, as_state,
    initial_state,
    paper_input_to_wrench, paper_state, rb_field_params, rb_rk4_step, rb_rk4_step_lanes,
    saturate_thrusts, thrusts_to_speeds, thrusts_to_wrench,
)
from quadctl.plant.vehicles import PRESET_NAMES, preset

# The controller's model appended to the rigid body's parameter vector (`to_array(model)`).
RBX_MODEL = N_RB_PARAMS     # m, J1, J2, J3, l of the controller's model: p[RBX_MODEL:+5]
RBX_SCALE = N_RB_PARAMS + 5  # model / true: m, J1/Ixx, J2/Iyy, J3/Izz (realised inputs)
N_RBX_PARAMS = N_RB_PARAMS + 9

EXTRA_NAMES = ("qw", "qx", "qy", "qz", "wx", "wy", "wz", "rotor_speed_1", "rotor_speed_2",
               "rotor_speed_3", "rotor_speed_4", "rotor_speed_cmd_1", "rotor_speed_cmd_2",
               "rotor_speed_cmd_3", "rotor_speed_cmd_4", "wind_x", "wind_y", "wind_z")


class RigidBodyPlant(RigidBodyParams, Plant):
    """A vehicle with rotors, motors, aerodynamics and wind (``[plant] kind = "rigid-body"``).

    Attributes
    ----------
    kind : str
        "rigid-body".
    preset : str
        The vehicle whose values are the defaults of every other key: "paper", "hummingbird"
        or "crazyflie" (`quadctl.plant.vehicles`, docs/vehicles.md); default "paper".
    (the rest)
        As `quadctl.plant.rigid_body.RigidBodyParams`.
    """

    kind: Literal["rigid-body"] = "rigid-body"
    preset: Literal["paper", "hummingbird", "crazyflie"] = "paper"

    extra_names: ClassVar[tuple] = EXTRA_NAMES

    @model_validator(mode="before")
    @classmethod
    def _preset_defaults(cls, data):
        if isinstance(data, dict):
            name = data.get("preset", "paper")
            if name not in PRESET_NAMES:
                raise ValueError(f"preset = {name!r}: unknown vehicle; allowed: "
                                 f"{', '.join(PRESET_NAMES)}")
            return {**preset(name), **data}
        return data

    @property
    def arm_length(self) -> float:
        """Mean distance of the rotors from the body z axis [m] (the model's l)."""
        return float(np.mean([math.hypot(r[0], r[1]) for r in self.rotor_positions]))

    def nominal_model(self) -> ModelParams:
        """The controller's default model: this vehicle's mass, inertia diagonal, arm and g."""
        return ModelParams(mass=self.mass, J1=self.Ixx, J2=self.Iyy, J3=self.Izz,
                           l=self.arm_length, g=self.g)

    def initial_state(self, x0: np.ndarray) -> np.ndarray:
        """The rigid-body state of the paper's 12-state x0, rotors at the hover speed."""
        w = min(max(self.hover_speed(), self.rotor_speed_min), self.rotor_speed_max)
        return initial_state(position=x0[0:3], velocity=x0[6:9], euler=x0[3:6],
                             euler_rates=x0[9:12], rotor_speeds=(w, w, w, w))

    def to_array(self, model: ModelParams | None = None) -> np.ndarray:
        model = model or self.nominal_model()
        p = np.zeros(N_RBX_PARAMS)
        p[:N_RB_PARAMS] = RigidBodyParams.to_array(self)
        p[RBX_MODEL:RBX_MODEL + 5] = (model.mass, model.J1, model.J2, model.J3, model.l)
        p[RBX_SCALE:RBX_SCALE + 4] = (model.mass / self.mass, model.J1 / self.Ixx,
                                      model.J2 / self.Iyy, model.J3 / self.Izz)
        return p


@hot
def rb_config(x, p):
    return paper_state(x)


@hot
def rb_actuate(u, x, p, cmd):
    """u -> wrench (controller's model) -> saturated thrusts -> speed commands in cmd; u <- the
    realised wrench in the controller's units; returns the largest thrust [N] and whether a
    rotor is at a limit of its range."""
    m = RBX_MODEL
    T, Mx, My, Mz = paper_input_to_wrench(u[0], u[1], u[2], u[3], p[m], p[m + 1], p[m + 2],
                                          p[m + 3], p[m + 4])
    f1, f2, f3, f4 = saturate_thrusts(T, Mx, My, Mz, p)
    return _command_thrusts(f1, f2, f3, f4, u, p, cmd)


@hot
def rb_actuate_wrench(w, x, p, cmd):
    """The chain entered with a body wrench w = [T, Mx, My, Mz] [N, N m] (a controller with
    ``output = "wrench"``): saturated thrusts -> speed commands in cmd; w <- the realised
    wrench as the paper's u of the controller's model (the record's units, as `rb_actuate`)."""
    f1, f2, f3, f4 = saturate_thrusts(w[0], w[1], w[2], w[3], p)
    return _command_thrusts(f1, f2, f3, f4, w, p, cmd)


@hot
def rb_actuate_thrusts(f, x, p, cmd):
    """The chain entered with rotor thrusts f = [F1..F4] [N] (``output = "thrusts"``): thrusts
    within every rotor's range are commanded as they are; otherwise their wrench ALLOC f is
    saturated with the chain's priority (`saturate_thrusts`: collective, roll/pitch, yaw) rather
    than each thrust clipped alone. Then as `rb_actuate_wrench`."""
    f1, f2, f3, f4 = f[0], f[1], f[2], f[3]
    lo = p[RB_FMIN]
    hi = p[RB_FMAX]
    if not (lo <= f1 <= hi and lo <= f2 <= hi and lo <= f3 <= hi and lo <= f4 <= hi):
        T, Mx, My, Mz = thrusts_to_wrench(f1, f2, f3, f4, p)
        f1, f2, f3, f4 = saturate_thrusts(T, Mx, My, Mz, p)
    return _command_thrusts(f1, f2, f3, f4, f, p, cmd)


@hot
def _command_thrusts(f1, f2, f3, f4, u, p, cmd):
    """The end of the chain from rotor thrusts within range: speed commands in cmd, u <- their
    wrench in the paper's u of the controller's model; returns the largest thrust [N] and
    whether a rotor is at a limit of its range."""
    m = RBX_MODEL
    w1, w2, w3, w4 = thrusts_to_speeds(f1, f2, f3, f4, p)
    cmd[0] = w1
    cmd[1] = w2
    cmd[2] = w3
    cmd[3] = w4
    Tr, Mxr, Myr, Mzr = thrusts_to_wrench(f1, f2, f3, f4, p)
    u[0] = Tr / p[m]
    u[1] = Mxr / (p[m + 1] * p[m + 4])
    u[2] = Myr / (p[m + 2] * p[m + 4])
    u[3] = Mzr / p[m + 3]
    lo = p[RB_FMIN]
    hi = p[RB_FMAX]
    saturated = (f1 <= lo or f1 >= hi or f2 <= lo or f2 >= hi or f3 <= lo or f3 >= hi
                 or f4 <= lo or f4 >= hi)
    return max(max(abs(f1), abs(f2)), max(abs(f3), abs(f4))), saturated


@hot
def rb_advance(t, x, cmd, wind, p, h):
    return rb_rk4_step(x, cmd, wind, p, h)


@hot
def _lane17(xs, i):
    """The 17-state of lane i from the flat view xs of a lane group's states (constant
    indices, so that a lane loop reading it vectorises)."""
    return (xs[at(0, i)], xs[at(1, i)], xs[at(2, i)], xs[at(3, i)], xs[at(4, i)], xs[at(5, i)],
            xs[at(6, i)], xs[at(7, i)], xs[at(8, i)], xs[at(9, i)], xs[at(10, i)],
            xs[at(11, i)], xs[at(12, i)], xs[at(13, i)], xs[at(14, i)], xs[at(15, i)],
            xs[at(16, i)])


@hot
def rb_advance_lanes(t, X, XN, CMD, WIND, p, h, n):
    """`rb_advance` for lanes 0..n-1 (`quadctl.plant.interface`): one loop over the lanes whose
    body, `rb_rk4_step_lanes` (the RK4 of `rb_rk4_step` with the vector field inlined), LLVM
    compiles to SIMD instructions. The arrays are read through flat views with the constant
    row length LANES (`quadctl._jit.lane`), the parameters as a tuple taken before the loop
    (`rb_field_params`; docs/engine.md). Every lane gets `rb_advance`'s bits: the step has no
    libm call and no per-lane branch, so no lane needs the engine's scalar fall-back (a
    non-finite state, command or wind gives a non-finite result, which the engine recomputes
    to the same non-finite state)."""
    xs = flat(X)
    xn = flat(XN)
    cs = flat(CMD)
    ws = flat(WIND)
    pt = rb_field_params(p)
    for i in range(n):
        y = rb_rk4_step_lanes(_lane17(xs, i),
                              (cs[at(0, i)], cs[at(1, i)], cs[at(2, i)], cs[at(3, i)]),
                              (ws[at(0, i)], ws[at(1, i)], ws[at(2, i)]), pt, h)
        xn[at(0, i)] = y[0]
        xn[at(1, i)] = y[1]
        xn[at(2, i)] = y[2]
        xn[at(3, i)] = y[3]
        xn[at(4, i)] = y[4]
        xn[at(5, i)] = y[5]
        xn[at(6, i)] = y[6]
        xn[at(7, i)] = y[7]
        xn[at(8, i)] = y[8]
        xn[at(9, i)] = y[9]
        xn[at(10, i)] = y[10]
        xn[at(11, i)] = y[11]
        xn[at(12, i)] = y[12]
        xn[at(13, i)] = y[13]
        xn[at(14, i)] = y[14]
        xn[at(15, i)] = y[15]
        xn[at(16, i)] = y[16]


@hot
def rb_realised(u, cmd, p):
    s = RBX_SCALE
    return (u[0] * p[s], u[1] * p[s + 1], u[2] * p[s + 2], u[3] * p[s + 3])


@hot
def rb_ground(z, p):
    if p[RB_GE] != 0.0:
        return ground_effect(z, p[RB_A], p[RB_ZCG], p[RB_Z0])
    return 0.0


@hot
def rb_extras(x, cmd, wind, p, out, k):
    for i in range(7):
        out[k, i] = x[6 + i]          # qw, qx, qy, qz, wx, wy, wz
    for i in range(4):
        out[k, 7 + i] = x[13 + i]     # rotor speeds
        out[k, 11 + i] = cmd[i]       # rotor speed commands (after saturation)
    for i in range(3):
        out[k, 15 + i] = wind[i]


RigidBodyPlant.state = as_state
RigidBodyPlant.config = rb_config
RigidBodyPlant.actuate = rb_actuate
RigidBodyPlant.actuate_wrench = rb_actuate_wrench
RigidBodyPlant.actuate_thrusts = rb_actuate_thrusts
RigidBodyPlant.advance = rb_advance
RigidBodyPlant.advance_lanes = rb_advance_lanes
RigidBodyPlant.env_lanes = True        # its 17-state RK4 pays for a lane group (interface)
RigidBodyPlant.realised = rb_realised
RigidBodyPlant.ground = rb_ground
RigidBodyPlant.extras = rb_extras
register_plant(RigidBodyPlant)
