"""Running a scenario: build the flat inputs of the compiled kernel, run it, wrap the result."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadctl._blas import one_blas_thread
from quadctl.experiments.schema import Scenario
from quadctl.reference.smoothstep import N_REF
from quadctl.sensors.estimation import N_MEAS, draw_noise
from quadctl.sim import kernel
from quadctl.sim.result import Result
from quadctl.wind.models import WIND_SPAWN_KEY


@dataclass(frozen=True)
class KernelInputs:
    """Everything `kernel.run_mission` reads, as plain arrays and numbers (no Python objects)."""

    plant_key: str
    x0: np.ndarray
    plant_p: np.ndarray
    n_extra: int
    waypoints: np.ndarray
    knots: np.ndarray
    psi_d: float
    sensor_p: np.ndarray
    wind_p: np.ndarray
    ctrl_key: str
    ctrl_p: np.ndarray
    ctrl_s0: np.ndarray
    n_int: int
    n_work: int
    sim_p: np.ndarray

    @property
    def n_ctrl(self) -> int:
        return int(self.sim_p[kernel.SP_NCTRL])


def kernel_inputs(scenario: Scenario) -> KernelInputs:
    """Flatten a scenario into the kernel's inputs (everything but the random generators).

    The controller's and the plant's setup algebra runs on one BLAS thread
    (`quadctl._blas.one_blas_thread`): OpenBLAS's threads would otherwise spin on the cores
    for ~0.1 s after it, beside the runs that follow."""
    with one_blas_thread():
        return _kernel_inputs(scenario)


def _kernel_inputs(scenario: Scenario) -> KernelInputs:
    sim = scenario.sim
    mission = scenario.mission
    plant = scenario.plant
    x0 = mission.initial_state()
    T = sim.control_period
    ctrl = scenario.controller
    cp, cs = ctrl.to_arrays(scenario.model, T, x0)
    sp = np.zeros(kernel.N_SIM_PARAMS)
    sp[kernel.SP_DT] = sim.dt
    sp[kernel.SP_NSUB] = sim.substeps
    sp[kernel.SP_NCTRL] = int(round(scenario.duration / T))
    sp[kernel.SP_POSLIM] = sim.position_error_limit
    sp[kernel.SP_TILT] = sim.tilt_metric_from
    sp[kernel.SP_TAIL] = sim.estimate_window
    sp[kernel.SP_G] = plant.g
    sp[kernel.SP_GR] = ctrl.gr_hat_index
    sp[kernel.SP_FULL] = 1.0 if ctrl.uses_rotation else 0.0
    sp[kernel.SP_NINT] = len(ctrl.internals)
    sp[kernel.SP_WIND] = 0.0 if scenario.wind.kind == "none" else 1.0
    sp[kernel.SP_Z0] = plant.z0
    sp[kernel.SP_DELAY] = sim.delay_steps
    sp[kernel.SP_HOLD:kernel.SP_HOLD + 4] = ctrl.hover_output(scenario.model)
    return KernelInputs(
        plant_key=type(plant).kernel_key(),
        x0=plant.initial_state(x0),
        plant_p=plant.to_array(scenario.model),
        n_extra=len(plant.extra_names),
        waypoints=mission.waypoint_array(),
        knots=mission.knot_array(),
        psi_d=float(mission.psi_d),
        sensor_p=scenario.sensor.to_array(T),
        wind_p=scenario.wind.to_array(T),
        ctrl_key=type(ctrl).kernel_key(),
        ctrl_p=cp,
        ctrl_s0=cs,
        n_int=len(ctrl.internals),
        n_work=int(ctrl.work_size),
        sim_p=sp,
    )


def wind_generator(seed: int) -> np.random.Generator:
    """The generator of a run's wind turbulence: a stream of its own, spawned from the run's
    seed (``SeedSequence(seed, spawn_key=(1,))``), so that the same seed gives the same gusts
    and turning the wind on leaves the measurement noise of ``default_rng(seed)`` unchanged."""
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(WIND_SPAWN_KEY,)))


# The wind Generator handed to a run without wind: never drawn from (`kernel.draw_wind` and
# `_mission` check the scenario's wind first), so one for all runs and threads, not a new one
# per run (~16 us each, 0.7.8).
_NO_WIND = np.random.default_rng(0)


def run_kernel(ki: KernelInputs, seed: int, *, record: bool, outs=None, metrics, final_x,
               final_u, final_int, run=None):
    """One call of the compiled loop (`kernel.run_mission`, or `run` with its signature) for the
    run with this seed; `outs` are the six record arrays (x, ref, meas, u, internals, extra)
    when `record` is set. Returns (status, rows)."""
    if outs is None:
        empty = np.zeros((0, 0))
        outs = (empty,) * 6
    wind = wind_generator(seed) if ki.sim_p[kernel.SP_WIND] != 0.0 else _NO_WIND
    return (run or kernel.run_mission)(
        ki.plant_key, ki.x0, ki.plant_p, ki.waypoints, ki.knots, ki.psi_d, ki.sensor_p,
        np.random.default_rng(seed), ki.wind_p, wind, ki.ctrl_key, ki.ctrl_p,
        ki.ctrl_s0.copy(), ki.n_work, ki.sim_p, record, *outs, metrics, final_x, final_u,
        final_int)


def run_noise(scenario: Scenario, seed: int, n_rows: int) -> np.ndarray:
    """The measurement noise of the first `n_rows` control steps of the run with this seed: what
    the compiled loop draws step by step from ``default_rng(seed)``, drawn here in bulk."""
    return draw_noise(np.random.default_rng(seed), n_rows, scenario.sensor)


def simulate(scenario: Scenario | str, seed: int | None = None, *, controller=None,
             **overrides) -> Result:
    """Simulate one run of a scenario.

    Parameters
    ----------
    scenario : Scenario or str
        A scenario object, a named scenario or a TOML path (see `quadctl.load_scenario`).
    seed : int, optional
        Seed of the run's random generator; defaults to the scenario's ``sim.seed``.
    controller : object, optional
        A plain Python controller to fly instead of the scenario's [controller]: an object with
        ``reset(model=, control_period=, x0=)`` and ``step(t, measurement, reference) -> u``
        (see `quadctl.sim.python_controller`). Same plant, sensor, outputs and metrics; the
        loop then runs uncompiled around it (tens of microseconds per control step).
    **overrides
        Scenario overrides (``plant__ground_effect=True``), applied when `scenario` is a name.

    Returns
    -------
    Result
        Time series, status ("completed" or "diverged"), reason, seed and metrics.
    """
    from quadctl.experiments.loader import load_scenario

    if not isinstance(scenario, Scenario) or overrides:
        scenario = load_scenario(scenario, **overrides)
    seed = scenario.sim.seed if seed is None else int(seed)
    if seed < 0:
        raise ValueError(f"seed = {seed}: must be a non-negative integer")
    run = None
    if controller is not None:
        from quadctl.sim.python_controller import python_run

        scenario, run = python_run(scenario, controller)
    ki = kernel_inputs(scenario)
    n = ki.n_ctrl + 1
    outs = (np.empty((n, 12)), np.empty((n, N_REF)), np.empty((n, N_MEAS)), np.empty((n, 4)),
            np.empty((n, max(ki.n_int, 1))), np.empty((n, max(ki.n_extra, 1))))
    metrics = np.zeros(kernel.N_METRICS)
    final_x = np.full(12, np.nan)
    final_u = np.full(4, np.nan)
    final_int = np.full(max(ki.n_int, 1), np.nan)
    status, rows = run_kernel(ki, seed, record=True, outs=outs, metrics=metrics,
                              final_x=final_x, final_u=final_u, final_int=final_int, run=run)
    out_x, out_ref, out_meas, out_u, out_int, out_extra = outs
    T = scenario.sim.control_period
    # sim.record_every: keep every N-th row and the last (the metrics saw every step).
    every = scenario.sim.record_every
    keep = slice(0, rows) if every == 1 else recorded_rows(int(rows), every)
    return Result(
        scenario=scenario,
        seed=seed,
        status_code=int(status),
        t=(np.arange(rows) if every == 1 else keep) * T,
        x=out_x[keep],
        reference=out_ref[keep],
        measurement=out_meas[keep],
        u=out_u[keep],
        internals=out_int[keep, : ki.n_int],
        kernel_metrics=metrics,
        extra=out_extra[keep, : ki.n_extra] if ki.n_extra else None,
    )


def recorded_rows(rows: int, every: int) -> np.ndarray:
    """Indices of the control steps kept in a record of `rows` steps with ``sim.record_every =
    every``: 0, N, 2N, ... and always the last step."""
    keep = np.arange(0, rows, max(int(every), 1))
    if rows and keep[-1] != rows - 1:
        keep = np.append(keep, rows - 1)
    return keep
