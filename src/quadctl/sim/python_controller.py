"""Prototyping in plain Python: fly a Python object as the controller, on the same loop.

``quadctl.simulate(scenario, controller=obj)`` accepts any object with

``reset(*, model, control_period, x0)``
    called once before the run: the controller's nominal model of the vehicle
    (`quadctl.plant.params.ModelParams`), the control period [s] and the initial true state
    (12 floats, the paper's state order);
``step(t, measurement, reference) -> u``
    called at every control step with the time [s], the measurement (a float array laid out as
    `quadctl.control.interface.Y_*`: measured position and angles, their estimated rates, R of
    eq. (1) and the body rates) and the reference (`R_*`: the desired position with four
    derivatives, psi_d, psi_d', psi_d''); returns the input u = [u1, u2, u3, u4] of eq. (4),
    held over the next control period.

The run is the engine's own loop (`quadctl.sim.kernel._mission`) executed by the Python
interpreter instead of compiled: its plant, sensor and reference calls still go to their
compiled functions, and the controller is the object. So the plant, the noise (drawn from the
run's Generator), the divergence rules, the outputs and the metrics are exactly those of a
compiled run; only the speed differs (see benchmarks/RESULTS.md for the cost per step).
"""

from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np

from quadctl.control.interface import N_Y, Controller, ControllerInterfaceError
from quadctl.reference.smoothstep import N_REF
from quadctl.sensors.estimation import N_SENSOR_STATE
from quadctl.wind.models import N_WIND_STATE


class PythonController(Controller):
    """The [controller] a run flown by a Python object records (it has no compiled step)."""

    kind: Literal["python"] = "python"
    label: str = "python"

    internals: ClassVar[tuple] = ()
    uses_rotation: ClassVar[bool] = True

    @property
    def name(self) -> str:
        return self.label

    def init(self, model, control_period, x0):
        return np.zeros(1), np.zeros(0)


class PythonStep:
    """The callable that the uncompiled loop's `controller_step` calls for a Python object."""

    def __init__(self, obj, name: str):
        self.obj = obj
        self.name = name

    def __call__(self, t, y, r, u):
        out = self.obj.step(float(t), y.copy(), r.copy())
        try:
            a = np.asarray(out, dtype=np.float64)
        except (TypeError, ValueError):
            raise ControllerInterfaceError(
                f"controller {self.name}: step() returned {type(out).__name__}; expected 4 "
                "numbers [u1, u2, u3, u4]") from None
        if a.shape != (4,):
            raise ControllerInterfaceError(
                f"controller {self.name}: step() returned shape {a.shape}; expected (4,): "
                "[u1, u2, u3, u4]")
        u[:] = a


def python_run(scenario, obj):
    """The scenario as recorded for a run flown by `obj`, and the runner to pass to it."""
    for method in ("reset", "step"):
        if not callable(getattr(obj, method, None)):
            raise ControllerInterfaceError(
                f"controller {type(obj).__name__}: a Python controller needs a method "
                f"{method}(); see quadctl.sim.python_controller")
    name = str(getattr(obj, "name", type(obj).__name__))
    scenario = scenario.model_copy(update={"controller": PythonController(label=name)})
    sim = scenario.sim
    obj.reset(model=scenario.model, control_period=sim.control_period,
              x0=scenario.mission.initial_state())
    step = PythonStep(obj, name)

    def run(plant_key, x0, plant_p, waypoints, knots, psi_d, sensor_p, rng, wind_p, wind_rng,
            ctrl_key, ctrl_p, ctrl_s, n_work, sim_p, record, out_x, out_ref, out_meas, out_u,
            out_int, out_extra, metrics, final_x, final_u, final_int):
        from quadctl.sim import kernel

        sim_p = sim_p.copy()
        sim_p[kernel.SP_FULL] = 1.0          # a Python controller gets R and the body rates
        return kernel._mission.py_func(
            plant_key, x0, plant_p, waypoints, knots, float(psi_d), sensor_p, rng, wind_p,
            wind_rng, step, ctrl_p, ctrl_s, sim_p, record, out_x, out_ref, out_meas, out_u,
            out_int, out_extra, metrics, final_x, final_u, final_int, np.zeros(N_REF),
            np.zeros(N_Y), np.zeros(N_SENSOR_STATE), np.zeros(4), np.zeros(4), np.zeros(6),
            np.zeros(max(int(sim_p[kernel.SP_NINT]), 1)), np.zeros(max(n_work, 1)),
            np.zeros(N_WIND_STATE), np.zeros(4 * max(int(sim_p[kernel.SP_DELAY]), 1)))

    return scenario, run
