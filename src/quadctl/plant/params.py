"""Physical parameters of the quadrotor of Lee, Kim & Sastry (2009).

Every number cites where it comes from: the paper's parameter block under eq. (45), or a
default settled in ``SPEC.md`` section 1 where the paper is silent.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_validator

from quadctl._params import MaybeInfinite, Params
from quadctl.plant.interface import Plant

Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]

# Layout of the flat float64 parameter vector read by the compiled plant (`plant.model`).
PP_G = 0          # gravity [m/s^2]
PP_L = 1          # arm length l [m]
PP_A = 2          # ground-effect constant A [m^3/s^2]
PP_ZCG = 3        # z_cg [m]
PP_Z0 = 4         # ground-effect ceiling z0 [m]
PP_GE = 5         # 1.0 if the ground effect (3) is on, else 0.0
PP_S1 = 6         # input scales: model value / true value, for u1..u4 (1.0 when the
PP_S2 = 7         # controller's model is exact; see `input_scales`)
PP_S3 = 8
PP_S4 = 9
PP_DX = 10        # constant disturbance accelerations [m/s^2] on x, y, z (not in the paper)
PP_DY = 11
PP_DZ = 12
PP_FMIN = 13      # per-rotor force limits [N] (-inf, inf: unlimited)
PP_FMAX = 14
PP_MIX = 15       # mixer F = MIX u of the controller's model, row-major 4x4: p[15:31]
PP_ALLOC = 31     # allocation u = ALLOC F, eq. (4), row-major 4x4: p[31:47]
PP_MODEL = 47     # the controller's model m, J1, J2, J3, l: p[47:52] (a wrench's u)
N_PLANT_PARAMS = 52


class PlantParams(Plant):
    """The true vehicle that the simulator integrates: the paper's plant (5)-(10), kind
    "euler" (compiled functions in `quadctl.plant.euler`).

    Attributes
    ----------
    kind : str
        "euler": the paper's model, inputs u1..u4 as accelerations (eq. (4)).
    mass : float
        Vehicle mass m [kg]; eq. (45) block: 2.5.
    J1, J2, J3 : float
        Moments of inertia about the body x, y, z axes [N s^2/rad]; eq. (45) block: 2, 2, 3.
    l : float
        Arm length, centre to rotor [m]; eq. (45) block: 1.
    g : float
        Gravity [m/s^2]; eq. (45) block: 9.81.
    A : float
        Ground-effect constant of eq. (3); eq. (45) block: 0.4668.
    z0 : float
        Altitude below which the ground effect acts [m]; eq. (45) block: 2.
    z_cg : float
        z component of the centre of gravity in eq. (3) [m]; not in the paper. SPEC default 0.5,
        which gives g_r(0+) = 1.79 m/s^2 (z_cg = 0.1 would give an absurd 46.6 m/s^2).
    rho : float
        Force-to-moment scaling factor of eqs. (2), (4) [m]; not in the paper, SPEC default 0.05.
        Used only to map u to rotor forces (the mixer).
    ground_effect : bool
        Whether the ground-effect term g_r(z) of eq. (3) enters eq. (7).
    disturbance : tuple of 3 floats
        Constant disturbance accelerations added to (5)-(7) [m/s^2]; not in the paper
        (default zero). A known constant lets tests check the adaptation laws (33)-(34).
    rotor_force_limits : tuple of 2 floats
        Range of each rotor's force F_i [N]; default unlimited. When set, the commanded u is
        mapped to rotor forces by the mixer (inverse of eq. (4), with the controller's nominal
        mass and inertia), each force is clipped, and the clipped forces are applied: the
        logged u is then the input the rotors really produce. -inf and inf mean no limit.
    """

    kind: Literal["euler"] = "euler"
    mass: Positive = 2.5
    J1: Positive = 2.0
    J2: Positive = 2.0
    J3: Positive = 3.0
    l: Positive = 1.0
    g: NonNegative = 9.81
    A: NonNegative = 0.4668
    z0: Positive = 2.0
    z_cg: Positive = 0.5
    rho: Positive = 0.05
    ground_effect: bool = False
    disturbance: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotor_force_limits: tuple[MaybeInfinite("-inf: no lower limit"),
                              MaybeInfinite("inf: no upper limit")] = (-math.inf, math.inf)

    @model_validator(mode="after")
    def _ordered_limits(self):
        lo, hi = self.rotor_force_limits
        if not lo < hi:
            raise ValueError(f"rotor_force_limits = ({lo}, {hi}): the lower limit must be below "
                             "the upper")
        return self

    def initial_state(self, x0: np.ndarray) -> np.ndarray:
        """The paper's 12-state is this plant's state."""
        return np.array(x0, dtype=np.float64)

    def nominal_model(self) -> ModelParams:
        """The paper's model of the vehicle (the scenario's [model] defaults)."""
        return ModelParams()

    def nominal(self, model: ModelParams | None = None) -> PlantParams:
        """This vehicle as the controller's `model` describes it (its mass, inertia, l, g),
        keeping rho and the rest: the vehicle whose mixer turns u into rotor forces."""
        return self.model_copy(update=(model or ModelParams.from_plant(self)).model_dump())

    def to_array(self, model: ModelParams | None = None) -> np.ndarray:
        """Flat vector for the compiled plant; `model` is what the controller believes."""
        p = np.zeros(N_PLANT_PARAMS)
        p[PP_G] = self.g
        p[PP_L] = self.l
        p[PP_A] = self.A
        p[PP_ZCG] = self.z_cg
        p[PP_Z0] = self.z0
        p[PP_GE] = 1.0 if self.ground_effect else 0.0
        p[PP_S1:PP_S4 + 1] = input_scales(self, model or ModelParams.from_plant(self))
        p[PP_DX:PP_DZ + 1] = self.disturbance
        from quadctl.plant.mixer import allocation_matrix

        alloc = allocation_matrix(self.nominal(model))
        p[PP_FMIN], p[PP_FMAX] = self.rotor_force_limits
        p[PP_MIX:PP_MIX + 16] = np.linalg.inv(alloc).ravel()
        p[PP_ALLOC:PP_ALLOC + 16] = alloc.ravel()
        m = model or ModelParams.from_plant(self)
        p[PP_MODEL:PP_MODEL + 5] = (m.mass, m.J1, m.J2, m.J3, m.l)
        return p


class ModelParams(Params):
    """What the controller knows of the vehicle (its nominal model).

    The inputs u of eq. (4) are normalised by m and J. A controller computes u with its nominal
    m, J, l; the rotors then produce forces from that nominal model, and the true vehicle responds
    with its own m, J, l. By default the model equals the paper's vehicle exactly.
    """

    mass: Positive = 2.5
    J1: Positive = 2.0
    J2: Positive = 2.0
    J3: Positive = 3.0
    l: Positive = 1.0
    g: NonNegative = 9.81

    @classmethod
    def from_plant(cls, plant: PlantParams) -> ModelParams:
        return cls(mass=plant.mass, J1=plant.J1, J2=plant.J2, J3=plant.J3, l=plant.l, g=plant.g)


def input_scales(plant: PlantParams, model: ModelParams) -> np.ndarray:
    """Factors by which the true vehicle's response to u differs from the model's.

    With forces F = mixer_model(u), the true eq. (4) gives u_true = (m_model/m) u1, ... so that
    xdd = u1_true (...) and phidd = l_true u2_true. Exactly 1.0 when model == plant.
    """
    return np.array(
        [
            model.mass / plant.mass,
            model.J1 / plant.J1,
            model.J2 / plant.J2,
            model.J3 / plant.J3,
        ]
    )
