"""The scenario: everything one run needs, validated (pydantic) and immutable.

A scenario is a TOML file with the sections [plant], [model], [mission], [sensor], [sim] and
[controller] (whose `kind` selects a registered controller: "fl", "asmc", "smc", the baselines,
or a user's, see `quadctl.control.registry`). Every key is optional and defaults to the paper's
value or the SPEC default; unknown keys are errors.
"""

from __future__ import annotations

from typing import Literal

from pydantic import SerializeAsAny, ValidationInfo, field_validator, model_validator

from quadctl._params import Params
from quadctl.control.interface import Controller
from quadctl.control.params import FLParams
from quadctl.plant.interface import Plant
from quadctl.plant.params import ModelParams, PlantParams
from quadctl.reference.smoothstep import Mission
from quadctl.sensors.estimation import SensorParams
from quadctl.sim.params import SimParams
from quadctl.wind.models import WindParams

MISSING_KIND = "a [controller] section needs its kind (see `quadctl controllers`)"
MAX_PLANT_STEPS = 200_000_000   # ~1 min of compute per run: a guard against a typo in dt
MAX_CONTROL_ROWS = 10_000_000   # recorded rows of one run (~5 GB of time series)


_OUTPUT_WORDS = {"u": "the paper's u1..u4", "wrench": "a body wrench",
                 "thrusts": "rotor thrusts"}

MAX_NAME_LENGTH = 100
_NAME_FORBIDDEN = '/\\:*?"<>|'


def name_problem(name: str) -> str | None:
    """Why `name` cannot be a scenario name (one folder name, the same on every system), or
    None."""
    if not name:
        return "empty"
    if len(name) > MAX_NAME_LENGTH:
        return f"{len(name)} characters, at most {MAX_NAME_LENGTH}"
    if any(c in _NAME_FORBIDDEN for c in name):
        return "contains a path separator or one of " + " ".join(_NAME_FORBIDDEN)
    if not name.isprintable():
        return "contains a control character"
    if name.startswith(".") or name.startswith("-"):
        return "starts with '.' or '-'"
    if name != name.strip():
        return "starts or ends with a space"
    return None


def safe_name(text: str) -> str:
    """`text` (a file's stem) made a valid scenario name: forbidden and control characters
    become '-', leading '.', '-' and spaces go, long names are cut; "custom" if nothing is
    left."""
    out = "".join("-" if (c in _NAME_FORBIDDEN or not c.isprintable()) else c for c in text)
    out = out.strip().lstrip(".-").strip()[:MAX_NAME_LENGTH].rstrip()
    return out or "custom"


class Scenario(Params):
    """One experiment: vehicle, controller's model, mission, sensor, simulation and controller.

    Attributes
    ----------
    name : str
        Short identifier (named scenarios use their file name; a user's file without a name
        its stem, made safe by `safe_name`). It names output folders (runs/<name>-<seed>/), so
        it is one folder name: no path separators, no leading "." or "-", no control
        characters, at most 100 characters.
    description : str
        One line saying what the scenario shows.
    figures : str
        Which set of figures `quadctl simulate` writes: "fl" (Figs. 3-5 layout), "smc"
        (Figs. 6-13 layout) or "auto" (by controller kind).
    """

    name: str = "custom"
    description: str = ""
    figures: Literal["auto", "fl", "smc"] = "auto"
    plant: SerializeAsAny[Plant] = PlantParams()
    model: ModelParams = ModelParams()
    mission: Mission = Mission()
    sensor: SensorParams = SensorParams()
    wind: WindParams = WindParams()
    sim: SimParams = SimParams()
    controller: SerializeAsAny[Controller] = FLParams()

    @model_validator(mode="before")
    @classmethod
    def _model_of_the_vehicle(cls, data):
        """Without a [model] section the controller's model is the vehicle's nominal one: the
        paper's for the paper's plant, the preset's for a rigid body (whose other [plant] keys
        then change the true vehicle only, as for the paper's plant)."""
        if isinstance(data, dict) and "model" not in data and isinstance(data.get("plant"),
                                                                         dict):
            plant = data["plant"]
            if plant.get("kind") == "rigid-body":
                from quadctl.plant.interface import plant_class

                cls_ = plant_class("rigid-body")
                base = cls_.model_validate({"preset": plant.get("preset", "paper")})
                data = {**data, "model": base.nominal_model().model_dump()}
        return data

    @field_validator("plant", mode="before")
    @classmethod
    def _plant_of_its_kind(cls, value, info: ValidationInfo):
        """A [plant] table is validated by the class its `kind` selects ("euler", the paper's
        plant, by default; "rigid-body")."""
        if not isinstance(value, dict):
            return value
        from quadctl.plant.interface import plant_class, plant_kinds

        kind = value.get("kind", "euler")
        if kind not in plant_kinds():
            raise ValueError(f"unknown plant kind {kind!r}; allowed: {', '.join(plant_kinds())}")
        strict = bool((info.context or {}).get("strict", False))
        return plant_class(kind).model_validate({**value, "kind": kind}, strict=strict)

    @model_validator(mode="after")
    def _wind_needs_its_plant(self):
        if self.wind.kind != "none" and self.plant.kind != "rigid-body":
            raise ValueError(f"wind.kind = {self.wind.kind!r} needs plant.kind = \"rigid-body\" "
                             f"(the paper's plant, kind {self.plant.kind!r}, has no aerodynamics)")
        return self

    @model_validator(mode="after")
    def _plant_takes_the_controllers_output(self):
        output = type(self.controller).output
        if not type(self.plant).accepts(output):
            takes = " or ".join(f"{_OUTPUT_WORDS[o]} (output = {o!r})" for o in _OUTPUT_WORDS
                                if type(self.plant).accepts(o))
            raise ValueError(
                f"controller kind {self.controller.kind!r} outputs {_OUTPUT_WORDS[output]} "
                f"(output = {output!r}); plant kind {self.plant.kind!r} takes only {takes}")
        return self

    @field_validator("name")
    @classmethod
    def _a_folder_name(cls, name: str) -> str:
        problem = name_problem(name)
        if problem:
            raise ValueError(f"{problem}; a scenario name becomes a folder name "
                             "(runs/<name>-<seed>/): use letters, digits, '-', '_', '.'")
        return name

    @field_validator("controller", mode="before")
    @classmethod
    def _controller_of_its_kind(cls, value, info: ValidationInfo):
        """A [controller] table is validated by the class its `kind` selects (the registry)."""
        if not isinstance(value, dict):
            return value
        from quadctl.control.registry import controller_class, registered_canonical

        if "kind" not in value:
            raise ValueError(MISSING_KIND)
        ctrl = controller_class(value["kind"])
        strict = bool((info.context or {}).get("strict", False))
        return ctrl.model_validate(registered_canonical(ctrl, value), strict=strict)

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
