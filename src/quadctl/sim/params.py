"""Simulation settings (SPEC section 7)."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field, model_validator

from quadctl._params import Params

MAX_DELAY_STEPS = 100_000   # the ring buffer of pending commands: 4 floats per step of delay


class SimParams(Params):
    """Fixed-step simulation settings.

    Attributes
    ----------
    dt : float
        Plant RK4 step [s]; SPEC default 0.001.
    control_rate_hz : float
        Controller and sensor rate [Hz]; SPEC default 1000. The control period must be an
        integer multiple of dt; inputs are held between control steps.
    duration : float or None
        Simulated time [s]; None runs the whole mission (legs plus hold).
    seed : int
        Seed of the one random generator of the run (sensor noise).
    position_error_limit : float
        A run whose position error exceeds this is ended as "diverged" [m]; SPEC: 100.
    tilt_metric_from : float
        Start of the window of the max-tilt metric [s]; SPEC section 8: 5 (after the initial
        30 deg attitude has been removed).
    estimate_window : float
        Length of the final window over which the ground-effect estimate error is averaged [s].
    record_every : int
        Keep every N-th control step in the recorded time series (timeseries.csv, the Result's
        arrays, the figures), and always the last one; default 1 (every step). The metrics are
        computed on every step whatever N is.
    delay_steps : int
        Computation delay n >= 0 in control periods: the command the controller computes at
        control step k (t = k T) reaches the actuator chain at step k + n, and is held there
        over one control period as without a delay. Before the first command arrives (steps
        0 .. n-1) the actuators receive the hover command of the controller's model
        (`quadctl.control.Controller.hover_output`: u = (g, 0, 0, 0), or its wrench or rotor
        thrusts). The recorded input (the ``u1..u4`` columns) is what reaches the actuator
        chain, as realised. Default 0: no delay (the loop then runs exactly as without this
        setting). At most 100000 (the loop keeps the n pending commands in a ring buffer).
    """

    dt: Annotated[float, Field(gt=0, le=0.1)] = 0.001
    control_rate_hz: Annotated[float, Field(gt=0, le=100000)] = 1000.0
    duration: Annotated[float, Field(gt=0)] | None = None
    seed: Annotated[int, Field(ge=0)] = 0
    position_error_limit: Annotated[float, Field(gt=0)] = 100.0
    tilt_metric_from: Annotated[float, Field(ge=0)] = 5.0
    estimate_window: Annotated[float, Field(gt=0)] = 5.0
    record_every: Annotated[int, Field(ge=1)] = 1
    delay_steps: Annotated[int, Field(ge=0, le=MAX_DELAY_STEPS)] = 0

    @property
    def substeps(self) -> int:
        """Plant steps per control period."""
        return int(round(1.0 / (self.control_rate_hz * self.dt)))

    @property
    def control_period(self) -> float:
        return self.substeps * self.dt

    @model_validator(mode="after")
    def _integer_multiple(self):
        ratio = 1.0 / (self.control_rate_hz * self.dt)
        if ratio < 0.999999 or abs(ratio - round(ratio)) > 1e-6 * ratio:
            raise ValueError(
                f"control period 1/control_rate_hz = {1.0 / self.control_rate_hz:g} s must be an "
                f"integer multiple (>= 1) of dt = {self.dt:g} s")
        return self
