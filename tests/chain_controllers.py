"""User-style controllers for the tests of the actuator chain (tests/test_engine.py,
tests/test_baselines.py), reached as a user's are: ``kind = "<this file>:<Class>"``.

- `OpenLoop`: an output that is a known function of the step index, u(tau) with tau = (k -
  shift) T, and the hover input before tau = 0: a delay of n steps must give the run of shift n.
- `GeometricViaU`: the law of ``geometric-wrench`` with its wrench converted to the paper's u
  through the controller's model (the inverse of the rigid body's `paper_input_to_wrench`).
- `GeometricViaThrusts`: the same wrench as rotor thrusts F = MIX (T, Mx, My, Mz) of the "+"
  layout with the model's arm l and the vehicle's rho = k_m / k_eta.
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np

from quadctl.control import Controller, compiled
from quadctl.control.baselines.geometric import (
    GE_J, GE_L, GE_M, N_GE_PARAMS, GeometricParams, geometric_wrench_step,
)

OL_G, OL_T, OL_SHIFT, OL_A, OL_B, OL_C, OL_W = range(7)


@compiled
def open_loop_step(cp, cs, t, y, r, u, internals, work):
    """u = (g + a, b sin(w tau), b (cos(w tau) - 1), c sin(2 w tau)) at tau = (k - shift) T,
    k = t / T the step index; (g, 0, 0, 0) for tau < 0."""
    j = round(t / cp[OL_T]) - cp[OL_SHIFT]
    if j < 0.0:
        u[0] = cp[OL_G]
        u[1] = 0.0
        u[2] = 0.0
        u[3] = 0.0
        return
    tau = j * cp[OL_T]
    wt = cp[OL_W] * tau
    u[0] = cp[OL_G] + cp[OL_A]
    u[1] = cp[OL_B] * math.sin(wt)
    u[2] = cp[OL_B] * (math.cos(wt) - 1.0)
    u[3] = cp[OL_C] * math.sin(2.0 * wt)


class OpenLoop(Controller):
    """Open loop: the output is a known function of time (`open_loop_step`)."""

    kind: Literal["open-loop"] = "open-loop"
    shift: int = 0
    a: float = 0.0
    b: float = 0.0
    c: float = 0.0
    w: float = 1.0

    step: ClassVar = open_loop_step

    def init(self, model, control_period, x0):
        return np.array([model.g, control_period, float(self.shift), self.a, self.b, self.c,
                         self.w]), np.zeros(0)


@compiled
def via_u_step(cp, cs, t, y, r, u, internals, work):
    """The wrench of `geometric_wrench_step` as u = (T / m, Mx / (J1 l), My / (J2 l), Mz / J3)."""
    geometric_wrench_step(cp, cs, t, y, r, u, internals, work)
    u[0] = u[0] / cp[GE_M]
    u[1] = u[1] / (cp[GE_J] * cp[GE_L])
    u[2] = u[2] / (cp[GE_J + 1] * cp[GE_L])
    u[3] = u[3] / cp[GE_J + 2]


class GeometricViaU(GeometricParams):
    """``geometric-wrench`` entering the chain as the paper's u."""

    kind: Literal["geometric-via-u"] = "geometric-via-u"

    step: ClassVar = via_u_step
    output: ClassVar[str] = "u"


@compiled
def via_thrusts_step(cp, cs, t, y, r, u, internals, work):
    """The wrench of `geometric_wrench_step` as rotor thrusts F = MIX w (MIX in cp after the
    geometric law's parameters)."""
    geometric_wrench_step(cp, cs, t, y, r, u, internals, work)
    w0 = u[0]
    w1 = u[1]
    w2 = u[2]
    w3 = u[3]
    for i in range(4):
        a = N_GE_PARAMS + 4 * i
        u[i] = cp[a] * w0 + cp[a + 1] * w1 + cp[a + 2] * w2 + cp[a + 3] * w3


class GeometricViaThrusts(GeometricParams):
    """``geometric-wrench`` entering the chain as rotor thrusts."""

    kind: Literal["geometric-via-thrusts"] = "geometric-via-thrusts"
    rho: float = 0.05

    step: ClassVar = via_thrusts_step
    output: ClassVar[str] = "thrusts"

    def init(self, model, control_period, x0):
        cp, cs = super().init(model, control_period, x0)
        l, rho = model.l, self.rho
        alloc = np.array([[1.0, 1.0, 1.0, 1.0], [0.0, l, 0.0, -l], [-l, 0.0, l, 0.0],
                          [rho, -rho, rho, -rho]])
        return np.concatenate([cp, np.linalg.inv(alloc).ravel()]), cs
