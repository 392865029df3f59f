"""The scenario: everything one run needs, validated (pydantic) and immutable.

A scenario is a TOML file with the sections [plant], [model], [mission], [sensor], [sim] and
[controller] (whose `kind` selects "fl", "asmc" or "smc"). Every key is optional and defaults to
the paper's value or the SPEC default; unknown keys are errors.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from quadctl._params import Params
from quadctl.control.params import FLParams, SMCParams
from quadctl.plant.params import ModelParams, PlantParams
from quadctl.reference.smoothstep import Mission
from quadctl.sensors.estimation import SensorParams
from quadctl.sim.params import SimParams

ControllerParams = Annotated[FLParams | SMCParams, Field(discriminator="kind")]

MAX_PLANT_STEPS = 200_000_000   # ~1 min of compute per run: a guard against a typo in dt
MAX_CONTROL_ROWS = 10_000_000   # recorded rows of one run (~5 GB of time series)


class Scenario(Params):
    """One experiment: vehicle, controller's model, mission, sensor, simulation and controller.

    Attributes
    ----------
    name : str
        Short identifier (named scenarios use their file name).
    description : str
        One line saying what the scenario shows.
    figures : str
        Which set of figures `quadctl simulate` writes: "fl" (Figs. 3-5 layout), "smc"
        (Figs. 6-13 layout) or "auto" (by controller kind).
    """

    name: str = "custom"
    description: str = ""
    figures: Literal["auto", "fl", "smc"] = "auto"
    plant: PlantParams = PlantParams()
    model: ModelParams = ModelParams()
    mission: Mission = Mission()
    sensor: SensorParams = SensorParams()
    sim: SimParams = SimParams()
    controller: ControllerParams = FLParams()

    @property
    def duration(self) -> float:
        return self.sim.duration if self.sim.duration is not None else self.mission.duration

    @model_validator(mode="after")
    def _bounded_run(self):
        steps = self.duration / self.sim.dt
        rows = self.duration * self.sim.control_rate_hz
        if steps > MAX_PLANT_STEPS or rows > MAX_CONTROL_ROWS:
            raise ValueError(
                f"duration {self.duration:g} s at dt = {self.sim.dt:g} s and "
                f"{self.sim.control_rate_hz:g} Hz is {steps:.3g} plant steps and {rows:.3g} "
                f"control steps; at most {MAX_PLANT_STEPS:.0e} and {MAX_CONTROL_ROWS:.0e} allowed")
        return self
