"""What one control step of a lane group costs, stage by stage: ``python benchmarks/stages.py``.

For paper-asmc-noise (and, with --scenario, any scenario of the paper's plant) at 32 lanes, the
CPU time per vehicle of each stage of the lock-step loop, in two forms measured in this one
process:

- **lane by lane**: the stage functions of the scalar loop (`kernel.sense` with the run's
  numpy Generator, the controller's `step`, `kernel.apply`, the plant's RK4 step) called for
  each lane of the group in turn, which is how the lane engine of 0.4.0 took every stage but
  the plant and the sliding mode step, and how a batch run by run takes them all;
- **in lanes**: the loops of the lane engine of 0.5.0 (`quadctl.sim.lanes`): the termination
  check, the lane generator's normals (`quadctl.sensors.lanerng`), the sensor filter, the
  controller's `step_lanes`, the actuator chain and the metrics, the plant's `advance_lanes`
  and the check of its result.

Then the whole group (`run_lanes`, 10 s missions) in ns per vehicle-step, and that against the
machine's ceiling for this work on one core (`_ceiling`): a vehicle-step's flops as
`benchmarks/instruction_mix.py` counted them over dgemm's rate on one thread, measured in this
run. Writes benchmarks/stages.json.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

import numpy as np
from numba import njit

import quadctl
from quadctl._jit import ERROR_MODEL, LANES, borrow, column, fixed_tuple, flat
from quadctl._jit import lane as at
from quadctl.plant.interface import (
    plant_actuate_lanes, plant_advance, plant_advance_lanes, plant_config_lane, plant_ground,
    plant_realised, plant_state,
)
from quadctl.reference.smoothstep import N_REF, reference_at
from quadctl.sensors.estimation import N_SENSOR_PARAMS, SP_SIGMA, measure_row
from quadctl.sensors.lanerng import normals_block, pcg_lanes, pcg_seeded
from quadctl.sim.engine import kernel_inputs
from quadctl.sim.kernel import (
    N_METRICS, N_SIM_PARAMS, apply, controller_output, controller_step, metrics_init, sense,
    terminate, update_metrics,
)
from quadctl.sim.lanes import _put_final, controller_step_lanes, run_lanes
from quadctl.wind.models import WIND_SPAWN_KEY

from _ceiling import counted_flops, dgemm_gflops

HERE = Path(__file__).resolve().parent


def ceiling_ns() -> float:
    """ns per vehicle-step on one core at the ceiling: the flops of a paper-asmc-noise
    vehicle-step counted by instruction_mix.py over dgemm's rate on one thread, measured now
    (`_ceiling`)."""
    return counted_flops()[0] / dgemm_gflops(1)


@njit(error_model=ERROR_MODEL)
def _by_lane(stage, plant_key, ctrl_key, X, plant_p, sensor_p, rngs, sim_p, ctrl_p, CS, Y, S, E,
             U, INT, W, CMD, m, fx, fu, fi, empty, waypoints, knots, psi_d, r, reps, n):
    """Stage `stage` lane by lane: 0 reference (once per group), 1 sense, 2 controller, 3
    apply, 4 plant."""
    X, plant_p, sensor_p, sim_p, ctrl_p = (borrow(X), borrow(plant_p), borrow(sensor_p),
                                           borrow(sim_p), borrow(ctrl_p))
    CS, Y, S, E, U, INT, W, CMD, m = (borrow(CS), borrow(Y), borrow(S), borrow(E), borrow(U),
                                      borrow(INT), borrow(W), borrow(CMD), borrow(m))
    rngs = borrow(rngs)
    output = controller_output(ctrl_key)
    acc = 0.0
    for k in range(reps):
        kk = 1 + k % 1000
        if stage == 0:
            reference_at(kk * 1e-3, waypoints, knots, psi_d, r)
        elif stage == 1:
            for lane in range(n):
                acc += sense(plant_key, kk, plant_state(plant_key, X[:, lane]), plant_p,
                             sensor_p, rngs[lane], S[:, lane], E[:, lane], Y[:, lane], r, sim_p)
        elif stage == 2:
            for lane in range(n):
                controller_step(ctrl_key, ctrl_p, CS[:, lane], 0.0, Y[:, lane], r, U[:, lane],
                                INT[:, lane], W[:, lane])
        elif stage == 3:
            for lane in range(n):
                acc += apply(plant_key, output, kk, plant_state(plant_key, X[:, lane]),
                             U[:, lane], CMD[:, lane], (0.0, 0.0, 0.0), plant_p, r, Y[:, lane],
                             INT[:, lane], sim_p, False, empty, empty, empty, empty, empty,
                             empty, m[lane], fx[lane], fu[lane], fi[lane])
        else:
            for lane in range(n):
                x = plant_advance(plant_key, 0.0, plant_state(plant_key, X[:, lane]),
                                  CMD[:, lane], (0.0, 0.0, 0.0), plant_p, 1e-3)
                acc += x[0]
    return acc


@njit(error_model=ERROR_MODEL)
def _in_lanes(stage, plant_key, ctrl_key, X, XN, plant_p, sensor_p, pcg, sim_p, ctrl_p, CS, Y,
              S, E, U, INT, W, CMD, WIND, M, FX, FU, F, active, r, reps, n):
    """Stage `stage` as the lane loop takes it: 1 termination check, 2 noise, 3 sensor filter,
    4 controller, 5 actuator chain, 6 metrics and final row, 7 plant, 8 the check of the plant's
    result (the lane loop then swaps the arrays)."""
    X, XN, plant_p, sensor_p, sim_p, ctrl_p = (borrow(X), borrow(XN), borrow(plant_p),
                                               borrow(sensor_p), borrow(sim_p), borrow(ctrl_p))
    CS, Y, S, E, U, INT, W, CMD, WIND = (borrow(CS), borrow(Y), borrow(S), borrow(E), borrow(U),
                                         borrow(INT), borrow(W), borrow(CMD), borrow(WIND))
    pcg, M, FX, FU, F, active = (borrow(pcg), borrow(M), borrow(FX), borrow(FU), borrow(F),
                                 borrow(active))
    xs, xn, ys, ss, es, us, cs = flat(X), flat(XN), flat(Y), flat(S), flat(E), flat(U), flat(CMD)
    its, ms, fxs, fus, fs = flat(INT), flat(M), flat(FX), flat(FU), flat(F)
    sim_t = fixed_tuple(sim_p, N_SIM_PARAMS)
    sensor_t = fixed_tuple(sensor_p, N_SENSOR_PARAMS)
    output = controller_output(ctrl_key)
    for k in range(reps):
        kk = 1 + k % 1000
        if stage == 1:
            for i in range(n):
                fs[at(0, i)] = terminate(plant_config_lane(plant_key, X, xs, i, plant_p), r,
                                         sim_t)
        elif stage == 2:
            normals_block(pcg, active, E, 6, n)
            for j in range(6):
                sigma = sensor_t[SP_SIGMA + j]
                for i in range(n):
                    es[at(j, i)] = es[at(j, i)] * sigma if active[i] else es[at(j, i)]
        elif stage == 3:
            for i in range(n):
                measure_row(plant_config_lane(plant_key, X, xs, i, plant_p),
                            (es[at(0, i)], es[at(1, i)], es[at(2, i)], es[at(3, i)],
                             es[at(4, i)], es[at(5, i)]),
                            sensor_t, ss, ys, column(i, True), False)
        elif stage == 4:
            controller_step_lanes(ctrl_key, ctrl_p, CS, 0.0, Y, r, U, INT, W, n)
        elif stage == 5:
            plant_actuate_lanes(plant_key, output, X, U, CMD, plant_p, F[4], F[5], active, n)
        elif stage == 6:
            for i in range(n):
                u = (us[at(0, i)], us[at(1, i)], us[at(2, i)], us[at(3, i)])
                c = plant_config_lane(plant_key, X, xs, i, plant_p)
                update_metrics(ms, column(i, active[i]), kk, c, r,
                               plant_realised(plant_key, u, (cs[at(0, i)], cs[at(1, i)],
                                                             cs[at(2, i)], cs[at(3, i)]),
                                              plant_p),
                               fs[at(4, i)], fs[at(5, i)] != 0.0,
                               plant_ground(plant_key, c[2], plant_p) - its[at(0, i)], sim_t)
                _put_final(fxs, fus, column(i, active[i]), c, u)
        elif stage == 7:
            plant_advance_lanes(plant_key, 0.0, X, XN, CMD, WIND, plant_p, 1e-3, n)
        else:
            for i in range(n):
                fs[at(3, i)] = 1.0
            for j in range(X.shape[0]):
                for i in range(n):
                    ok = math.isfinite(xn[at(j, i)])
                    fs[at(3, i)] = fs[at(3, i)] if ok else 0.0


def _cpu(fn, repeats):
    best = math.inf
    for _ in range(repeats):
        c0 = time.process_time()
        fn()
        best = min(best, time.process_time() - c0)
    return best


def stage_costs(name, repeats, reps=20000):
    ki = kernel_inputs(quadctl.load_scenario(name))
    n = LANES
    rng = np.random.default_rng(1)
    X = np.repeat(ki.x0[:, None], LANES, 1).copy()
    X[3:6] += rng.normal(0.0, 0.05, (3, LANES))
    XN = X.copy()
    rngs = tuple(np.random.default_rng(s) for s in range(LANES))
    pcg = pcg_lanes(rngs)
    CS = np.repeat(ki.ctrl_s0[:, None], LANES, 1).copy()
    Y = np.zeros((24, LANES))
    Y[:12] = X[:12]
    S = np.zeros((12, LANES))
    E = np.zeros((6, LANES))
    U = np.zeros((4, LANES))
    U[0] = 9.81
    n_int = max(int(ki.sim_p[9]), 1)
    INT = np.zeros((n_int, LANES))
    W = np.zeros((max(ki.n_work, 1), LANES))
    CMD = U.copy()
    WIND = np.zeros((3, LANES))
    m = np.zeros((n, N_METRICS))
    for lane in range(n):
        metrics_init(m[lane])
    M = np.ascontiguousarray(m.T)
    fx, fu, fi = np.zeros((n, 12)), np.zeros((n, 4)), np.zeros((n, n_int))
    FX, FU, F = np.zeros((12, LANES)), np.zeros((4, LANES)), np.zeros((6, LANES))
    active = np.ones(LANES, dtype=np.bool_)
    empty = np.zeros((0, 0))
    r = np.zeros(N_REF)
    reference_at(0.0, ki.waypoints, ki.knots, ki.psi_d, r)

    def by_lane(stage, k):
        return _by_lane(stage, ki.plant_key, ki.ctrl_key, X, ki.plant_p, ki.sensor_p, rngs,
                        ki.sim_p, ki.ctrl_p, CS, Y, S, E, U, INT, W, CMD, m, fx, fu, fi, empty,
                        ki.waypoints, ki.knots, ki.psi_d, r, k, n)

    def in_lanes(stage, k):
        return _in_lanes(stage, ki.plant_key, ki.ctrl_key, X, XN, ki.plant_p, ki.sensor_p, pcg,
                         ki.sim_p, ki.ctrl_p, CS, Y, S, E, U, INT, W, CMD, WIND, M, FX, FU, F,
                         active, r, k, n)

    per = lambda t, k=reps: t / (k * n) * 1e9          # noqa: E731  ns per vehicle
    by = {}
    for stage, label in [(0, "reference"), (1, "sense"), (2, "controller"), (3, "apply"),
                         (4, "plant")]:
        by_lane(stage, 1)
        by[label] = per(_cpu(lambda s=stage: by_lane(s, reps), repeats))
    lanes = {}
    for stage, label in [(1, "termination"), (2, "noise"), (3, "sensor"), (4, "controller"),
                         (5, "actuator"), (6, "metrics"), (7, "plant"), (8, "plant_check")]:
        in_lanes(stage, 1)
        lanes[label] = per(_cpu(lambda s=stage: in_lanes(s, reps), repeats))
    lanes["reference"] = by["reference"]
    return {"by_lane": by, "in_lanes": lanes}


def group_cost(name, repeats, duration=10.0):
    """ns per vehicle-step of one full group (run_lanes) on a mission of `duration` s."""
    sc = quadctl.load_scenario(name, {"sim.duration": duration})
    ki = kernel_inputs(sc)
    n = LANES
    steps = n * int(round(duration / sc.sim.control_period)) * sc.sim.substeps

    def once():
        st, rw = np.zeros(n, np.int64), np.zeros(n, np.int64)
        mm = np.zeros((n, N_METRICS))
        fx, fu = np.full((n, 12), np.nan), np.full((n, 4), np.nan)
        fi = np.full((n, max(ki.n_int, 1)), np.nan)
        run_lanes(ki.plant_key, ki.x0, ki.plant_p, ki.waypoints, ki.knots, ki.psi_d,
                  ki.sensor_p, pcg_seeded(range(n)), pcg_seeded(range(n), spawn=WIND_SPAWN_KEY),
                  ki.wind_p, ki.ctrl_key, ki.ctrl_p, ki.ctrl_s0, ki.n_work, ki.sim_p, n, st, rw,
                  mm, fx, fu, fi)

    once()
    return _cpu(once, repeats) / steps * 1e9


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="paper-asmc-noise")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    load0 = os.getloadavg()
    costs = stage_costs(args.scenario, args.repeats)
    groups = {name: group_cost(name, args.repeats)
              for name in (args.scenario, "paper-asmc", "paper-fl-noise", "paper-lqr-noise")}
    res = {"scenario": args.scenario, "lanes": LANES, "load": [load0, os.getloadavg()],
           "stages_ns_per_vehicle": costs, "group_ns_per_vehicle_step": groups,
           "ceiling_ns_per_vehicle_step_one_core": ceiling_ns()}
    (HERE / "stages.json").write_text(json.dumps(res, indent=1))
    b, l = costs["by_lane"], costs["in_lanes"]
    print(f"{args.scenario}, {LANES} lanes, CPU ns per vehicle (load {load0[0]:.1f})\n")
    print("| stage | lane by lane | in lanes |\n|---|---|---|")
    print(f"| reference (once per group) | {b['reference']:.1f} | {l['reference']:.1f} |")
    print(f"| termination check, noise, sensor | {b['sense']:.1f} | {l['termination']:.1f} + "
          f"{l['noise']:.1f} + {l['sensor']:.1f} |")
    print(f"| controller | {b['controller']:.1f} | {l['controller']:.1f} |")
    print(f"| actuator chain, metrics | {b['apply']:.1f} | {l['actuator']:.1f} + "
          f"{l['metrics']:.1f} |")
    print(f"| plant | {b['plant']:.1f} | {l['plant']:.1f} + {l['plant_check']:.1f} |")
    print(f"| sum | {sum(b.values()):.1f} | {sum(l.values()):.1f} |")
    print("\nwhole group (run_lanes, 32 x 10 s), CPU ns per vehicle-step; fraction of the "
          f"ceiling ({res['ceiling_ns_per_vehicle_step_one_core']:.1f} ns on one core):\n")
    for name, ns in groups.items():
        print(f"- {name}: {ns:.1f} ns ({1e3 / ns:.1f} M vehicle-steps/s per core; "
              f"{res['ceiling_ns_per_vehicle_step_one_core'] / ns:.0%} of the ceiling)")


if __name__ == "__main__":
    main()
