"""The paper's controllers on the controller interface (`quadctl.control.interface`): their
parameters (the keys of a scenario's [controller] section) and their flat vectors for the
compiled step."""

from __future__ import annotations

import math
from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import Field

from quadctl.control import feedback_linearization as fl
from quadctl.control import sliding_mode as sm
from quadctl.control.interface import Controller
from quadctl.control.lqr import fl_gains
from quadctl.control.registry import register
from quadctl._params import MaybeInfinite
from quadctl.plant.params import ModelParams

Pos = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]


class FLParams(Controller):
    """Feedback linearization, section 3 (SPEC section 3).

    Attributes
    ----------
    kind : str
        "fl".
    Q : tuple of 4 floats
        LQR state weights on (e, e', e'', e^(3)), eq. (46): diag(1, 10, 5, 1).
    R : float
        LQR input weight, eq. (46): 0.01.
    gains : tuple of 4 floats or None
        Explicit gains on (e, e', e'', e^(3)); None computes them by LQR at run time.
    k_psi1 : float
        Derivative gain of the yaw PD law (25); SPEC default 10.
    k_psi2 : float
        Proportional gain of (25); SPEC default 25.
    u1_min : float
        Lower guard on u1 inside D, whose determinant is l^2 u1^2 (1 - sin^2 phi sin^2 theta)
        [m/s^2]; SPEC default 0.5.
    literal : bool
        Use the law exactly as printed in (22)-(24), errata included.
    """

    kind: Literal["fl"] = "fl"
    Q: tuple[NonNeg, NonNeg, NonNeg, NonNeg] = (1.0, 10.0, 5.0, 1.0)
    R: Pos = 0.01
    gains: tuple[float, float, float, float] | None = None
    k_psi1: NonNeg = 10.0
    k_psi2: NonNeg = 25.0
    u1_min: Pos = 0.5
    literal: bool = False

    step: ClassVar = fl.fl_step
    step_lanes: ClassVar = fl.fl_step_lanes
    internals: ClassVar[tuple] = fl.FL_INTERNALS

    @property
    def name(self) -> str:
        return "fl-literal" if self.literal else "fl"

    def gain_vector(self) -> np.ndarray:
        if self.gains is not None:
            return np.asarray(self.gains, dtype=float)
        return fl_gains(self.Q, self.R)

    def init(self, model: ModelParams, control_period: float, x0: np.ndarray):
        cp = np.zeros(fl.N_FL_PARAMS)
        cp[fl.FL_K:fl.FL_K + 4] = self.gain_vector()
        cp[fl.FL_KPSI_D] = self.k_psi1
        cp[fl.FL_KPSI_P] = self.k_psi2
        cp[fl.FL_L] = model.l
        cp[fl.FL_G] = model.g
        cp[fl.FL_U1MIN] = self.u1_min
        cp[fl.FL_LITERAL] = 1.0 if self.literal else 0.0
        cp[fl.FL_T] = control_period
        cs = np.zeros(fl.N_FL_STATE)
        cs[fl.FL_S_U1] = model.g / (math.cos(x0[3]) * math.cos(x0[4]))   # u1(0), SPEC section 3
        cs[fl.FL_S_DU1] = 0.0
        return cp, cs


class SMCParams(Controller):
    """(Adaptive) sliding mode control with input augmentation, section 4 (SPEC section 4).

    Attributes
    ----------
    kind : str
        "asmc" (adaptive, section 4.1) or "smc" (non-adaptive, section 4.2: the same law with
        the estimates held at zero).
    K : tuple of 6 floats
        Sliding-surface slopes, eq. (28); eq. (45) block: diag(1, 1, 0.7, 5, 5, 10).
    C : tuple of 6 floats
        Switching gains, eq. (31); eq. (45) block: (5, 5, 5, 1, 1, 1).
    k_phi, k_theta : float
        Outer-loop gains of (36)-(37); eq. (45) block: 5.
    sigma : str
        Switching term: "linear" (sigma(S) = S, the paper's simulation), "sign", or "sat"
        (boundary layer sat(S/Phi)).
    boundary_layer : float
        Phi of sat(S/Phi).
    inverse : str
        "exact" (u1 = r3 / (cos phi cos theta)) or "small-angle" (the paper's approximate G^-1).
    gamma : tuple of 2 floats
        Gamma = diag(gamma1, gamma2, 0, 0, 0, 0) of (29), (33); eq. (45) block: (1, 1).
    omega : float
        Omega of (29), (34) on the z row; SPEC default 1.
    angle_limit_deg : float
        Saturation of phi_c, theta_c [deg]; SPEC default 30.
    u1_min_g : float
        Lower clip of u1 in units of g; default 0 (rotors cannot push down). A negative value
        models an idealised reversible actuator (used only to compare input magnitudes); -inf
        removes the clip.
    u1_max_g : float
        Upper clip of u1 in units of g; SPEC default 2.5; inf removes the clip.
    filter_omega : float
        Natural frequency of the critically damped command filter [rad/s]; SPEC default 30.
    literal37 : bool
        Use the printed sign of (37), which drives x away.
    """

    kind: Literal["asmc", "smc"] = "asmc"
    K: tuple[Pos, Pos, Pos, Pos, Pos, Pos] = (1.0, 1.0, 0.7, 5.0, 5.0, 10.0)
    C: tuple[NonNeg, NonNeg, NonNeg, NonNeg, NonNeg, NonNeg] = (5.0, 5.0, 5.0, 1.0, 1.0, 1.0)
    k_phi: NonNeg = 5.0
    k_theta: NonNeg = 5.0
    sigma: Literal["linear", "sign", "sat"] = "linear"
    boundary_layer: Pos = 0.1
    inverse: Literal["exact", "small-angle"] = "exact"
    gamma: tuple[NonNeg, NonNeg] = (1.0, 1.0)
    omega: NonNeg = 1.0
    angle_limit_deg: Annotated[float, Field(gt=0, lt=90)] = 30.0
    u1_min_g: MaybeInfinite("-inf: no lower clip of u1") = 0.0
    u1_max_g: MaybeInfinite("inf: no upper clip of u1", gt=0) = 2.5
    filter_omega: Pos = 30.0
    literal37: bool = False

    step: ClassVar = sm.smc_step
    step_lanes: ClassVar = sm.smc_step_lanes
    internals: ClassVar[tuple] = sm.SM_INTERNALS

    @property
    def adaptive(self) -> bool:
        """kind "asmc" adapts; kind "smc" is the non-adaptive law of section 4.2."""
        return self.kind == "asmc"

    @property
    def name(self) -> str:
        return self.kind + ("-literal37" if self.literal37 else "")

    def init(self, model: ModelParams, control_period: float, x0: np.ndarray):
        cp = np.zeros(sm.N_SM_PARAMS)
        cp[sm.SM_K:sm.SM_K + 6] = self.K
        cp[sm.SM_C:sm.SM_C + 6] = self.C
        cp[sm.SM_KPHI] = self.k_phi
        cp[sm.SM_KTHETA] = self.k_theta
        cp[sm.SM_SIGMA] = sm.SIGMA_MODES[self.sigma]
        cp[sm.SM_PHI] = self.boundary_layer
        cp[sm.SM_EXACT] = 1.0 if self.inverse == "exact" else 0.0
        cp[sm.SM_LIT37] = 1.0 if self.literal37 else 0.0
        cp[sm.SM_ANGLE_MAX] = math.radians(self.angle_limit_deg)
        cp[sm.SM_U1MAX] = self.u1_max_g * model.g
        cp[sm.SM_U1MIN] = self.u1_min_g * model.g
        if self.adaptive:
            cp[sm.SM_GAMMA1], cp[sm.SM_GAMMA2] = self.gamma
            cp[sm.SM_OMEGA] = self.omega
        cp[sm.SM_G] = model.g
        cp[sm.SM_L] = model.l
        Ad, Bd = sm.command_filter(self.filter_omega, control_period)
        cp[sm.SM_AD:sm.SM_AD + 4] = Ad.ravel()
        cp[sm.SM_BD:sm.SM_BD + 2] = Bd
        cp[sm.SM_WF] = self.filter_omega
        cp[sm.SM_T] = control_period
        cs = np.zeros(sm.N_SM_STATE)
        # The command filters start at the initial attitude, at rest.
        cs[sm.SM_S_PHID] = x0[3]
        cs[sm.SM_S_THETAD] = x0[4]
        return cp, cs


register(FLParams)
register(SMCParams)            # kind "asmc"
register(SMCParams, "smc")     # the same law, non-adaptive (section 4.2)
