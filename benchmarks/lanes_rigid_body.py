"""The rigid-body plant in lane groups against run by run, in one process (docs/engine.md,
docs/vehicles.md).

Run: python benchmarks/lanes_rigid_body.py [--runs N] [--duration S] [--repeats R]. Prints
markdown tables and writes benchmarks/lanes_rigid_body.json:

- the plant step alone, per vehicle: `rb_advance_lanes` (the lane loop) against the scalar
  `rb_rk4_step` lane by lane, for 1 to 32 active lanes, aerodynamics off and on;
- whole batches (`run_batch`, rigid-body vehicles of the vehicles study, `cell_scenario`), in
  lanes and run by run (``lanes=False``), on one thread: CPU ns per vehicle-step, a
  vehicle-step being one control period of one run that was flown (runs that end early count
  the steps they flew).

CPU time of this process (best of `repeats`): on a shared machine the steadier measure. Every
ratio compares numbers taken in this run. Nothing here is asserted.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numba
import numpy as np
from numba import njit

from quadctl._jit import ERROR_MODEL, LANES, borrow
from quadctl.experiments.study_vehicles import RETUNED, cell_scenario
from quadctl.plant.rigid_body import N_RB_STATE, rb_rk4_step
from quadctl.plant.rigid_body_plant import rb_advance_lanes
from quadctl.sim import engine
from quadctl.sim.batch import run_batch

HERE = Path(__file__).resolve().parent

# (controller kind, vehicle, condition, gains): cells of the vehicles study that fly (mostly)
# to the end; every controller here has a lane step.
CASES = [("lqr", "paper", "motors+noise", "retuned"),
         ("asmc", "crazyflie", "motors+noise", "retuned"),
         ("asmc", "crazyflie", "motors+noise+wind", "retuned"),
         ("geometric", "hummingbird", "motors+noise", "printed")]


def _best_cpu(fn, repeats):
    cpus = []
    for _ in range(repeats):
        c0 = time.process_time()
        fn()
        cpus.append(time.process_time() - c0)
    return min(cpus)


@njit(error_model=ERROR_MODEL)
def _plant_lanes(X, XN, CMD, WIND, p, reps, n):
    X, XN, CMD, WIND, p = borrow(X), borrow(XN), borrow(CMD), borrow(WIND), borrow(p)
    for _ in range(reps):
        rb_advance_lanes(0.0, X, XN, CMD, WIND, p, 1e-3, n)
        rb_advance_lanes(0.0, XN, X, CMD, WIND, p, 1e-3, n)


@njit(error_model=ERROR_MODEL)
def _plant_scalar(X, CMD, WIND, p, reps, n):
    X, CMD, WIND, p = borrow(X), borrow(CMD), borrow(WIND), borrow(p)
    for _ in range(reps):
        for lane in range(n):
            wind = (WIND[0, lane], WIND[1, lane], WIND[2, lane])
            x = rb_rk4_step(X[:, lane], CMD[:, lane], wind, p, 1e-3)
            x = rb_rk4_step(x, CMD[:, lane], wind, p, 1e-3)
            for i in range(N_RB_STATE):
                X[i, lane] = x[i]


def _plant_rows(aero, repeats):
    """The plant step alone on the crazyflie near hover (rates, commands and winds a little
    apart from lane to lane), for 1 to 32 active lanes."""
    sc = cell_scenario("asmc", "crazyflie", "motors+noise", sets={"plant.aero": aero})
    p = engine.kernel_inputs(sc).plant_p
    x0 = engine.kernel_inputs(sc).x0
    rng = np.random.default_rng(0)
    X = np.repeat(x0[:, None], LANES, 1).copy()
    X[10:13] += rng.normal(0.0, 0.1, (3, LANES))
    XN = X.copy()
    CMD = np.repeat(X[13:17, :1], LANES, 1) * (1.0 + rng.normal(0.0, 0.01, (4, LANES)))
    WIND = rng.normal(0.0, 1.0, (3, LANES))
    _plant_lanes(X.copy(), XN, CMD, WIND, p, 1, LANES)
    _plant_scalar(X.copy(), CMD, WIND, p, 1, LANES)
    out = []
    for n in (1, 4, 8, 16, 32):
        reps = max(40000 // n, 500)
        pl = _best_cpu(lambda reps=reps, n=n: _plant_lanes(X.copy(), XN, CMD, WIND, p, reps, n),
                       repeats)
        ps = _best_cpu(lambda reps=reps, n=n: _plant_scalar(X.copy(), CMD, WIND, p, reps, n),
                       repeats)
        out.append({"aero": aero, "lanes": n,
                    "plant_lanes_ns": pl / (2 * reps * n) * 1e9,
                    "plant_scalar_ns": ps / (2 * reps * n) * 1e9})
    return out


def plant_table(repeats):
    return _plant_rows(False, repeats) + _plant_rows(True, repeats)


def batch_table(runs, duration, repeats):
    rows = []
    for kind, vehicle, condition, gains in CASES:
        controller = RETUNED[vehicle][kind] if gains == "retuned" else None
        sc = cell_scenario(kind, vehicle, condition, controller=controller,
                           sets={"sim.duration": duration})
        run_batch(sc, range(2 * LANES), threads=1)               # compile both paths
        run_batch(sc, range(4), threads=1, lanes=False)
        row = {"controller": kind, "vehicle": vehicle, "condition": condition, "gains": gains,
               "runs": runs, "duration": duration}
        for label, lanes in (("lanes", True), ("scalar", False)):
            result = run_batch(sc, range(runs), threads=1, lanes=lanes)
            steps = int(result.rows.sum())
            cpu = _best_cpu(lambda lanes=lanes, sc=sc: run_batch(sc, range(runs), threads=1,
                                                                 lanes=lanes), repeats)
            row[label] = {"cpu": cpu, "vehicle_steps": steps,
                          "completed": int((result.status_code == 0).sum()),
                          "ns_per_step_cpu": cpu / steps * 1e9}
        rows.append(row)
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=256)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    t0 = time.perf_counter()
    res = {
        "machine": {"cpu": platform.processor() or platform.machine(),
                    "cores": len(os.sched_getaffinity(0)), "numba": numba.__version__,
                    "cpu_features_512": "-prefer-256-bit" in (numba.config.CPU_FEATURES or ""),
                    "load_start": os.getloadavg()},
        "plant": plant_table(args.repeats),
        "batches": batch_table(args.runs, args.duration, args.repeats),
    }
    res["machine"]["load_end"] = os.getloadavg()
    res["seconds"] = time.perf_counter() - t0
    (HERE / "lanes_rigid_body.json").write_text(json.dumps(res, indent=1))
    print(f"load average at start {res['machine']['load_start']}, end {res['machine']['load_end']}")
    print("\nThe plant step (one RK4 step of the rigid body), CPU ns per vehicle\n")
    print("| aero | active lanes | lane loop | scalar `rb_rk4_step` | ratio |\n"
          "|---|---|---|---|---|")
    for s in res["plant"]:
        print(f"| {'on' if s['aero'] else 'off'} | {s['lanes']} | {s['plant_lanes_ns']:.1f} | "
              f"{s['plant_scalar_ns']:.1f} | {s['plant_scalar_ns'] / s['plant_lanes_ns']:.2f} |")
    print(f"\n{args.runs} runs x {args.duration} s, one thread: CPU ns per vehicle-step\n")
    print("| controller | vehicle | condition | gains | completed | lanes | run by run | ratio |"
          "\n|---|---|---|---|---|---|---|---|")
    for b in res["batches"]:
        la, sa = b["lanes"], b["scalar"]
        print(f"| {b['controller']} | {b['vehicle']} | {b['condition']} | {b['gains']} | "
              f"{la['completed']}/{b['runs']} | {la['ns_per_step_cpu']:.0f} | "
              f"{sa['ns_per_step_cpu']:.0f} | "
              f"{sa['ns_per_step_cpu'] / la['ns_per_step_cpu']:.2f} |")


if __name__ == "__main__":
    main()
