"""The lane engine against the scalar loop, in one process (docs/engine.md).

Run: python benchmarks/lanes.py [--runs N] [--duration S]. Prints markdown tables and writes
benchmarks/lanes.json:

- throughput of `run_batch` in lanes and run by run (``lanes=False``), on 1 and on all threads,
  for paper-asmc-noise, paper-asmc, paper-fl-noise and paper-smc-noise (and a rigid-body and a
  baseline scenario, which take the scalar loop), in vehicle-steps per second;
- the cost per vehicle of the plant's lane loop and of the sliding-mode lane step against their
  scalar forms, for 1 to 32 active lanes (throughput against lane width);
- CPU seconds (process time) as well as wall seconds: on a shared machine the CPU time of this
  process is the steadier measure.

Every ratio compares numbers taken in this run.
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

import quadctl
from quadctl._jit import ERROR_MODEL, LANES, borrow
from quadctl.control.sliding_mode import smc_step, smc_step_lanes
from quadctl.plant.euler import euler_advance_lanes, rk4_step
from quadctl.sim import engine
from quadctl.sim.batch import run_batch

HERE = Path(__file__).resolve().parent


def _best(fn, repeats):
    walls, cpus = [], []
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return min(walls), min(cpus)


def batch_table(runs, duration, repeats):
    rows = []
    cases = [("paper-asmc-noise", {}), ("paper-asmc", {}), ("paper-fl-noise", {}),
             ("paper-smc-noise", {}), ("paper-lqr-noise", {}),
             ("paper-asmc-noise", {"plant.kind": "rigid-body"})]
    for name, ov in cases:
        sc = quadctl.load_scenario(name, {"sim.duration": duration, **ov})
        steps = runs * int(round(duration / sc.sim.control_period))
        run_batch(sc, range(2 * LANES))                       # compile both paths
        run_batch(sc, range(4), lanes=False)
        row = {"scenario": name + (" (rigid-body)" if ov else ""), "runs": runs,
               "duration": duration}
        for label, kw in [("lanes_1t", dict(threads=1)),
                          ("scalar_1t", dict(threads=1, lanes=False)),
                          ("lanes", {}), ("scalar", dict(lanes=False))]:
            wall, cpu = _best(lambda kw=kw, sc=sc: run_batch(sc, range(runs), **kw), repeats)
            row[label] = {"wall": wall, "cpu": cpu, "msteps_per_s": steps / wall / 1e6,
                          "ns_per_step_cpu": cpu / steps * 1e9}
        rows.append(row)
    return rows


@njit(error_model=ERROR_MODEL)
def _plant_lanes(X, XN, CMD, WIND, p, reps, n):
    X, XN, CMD, WIND, p = borrow(X), borrow(XN), borrow(CMD), borrow(WIND), borrow(p)
    for _ in range(reps):
        euler_advance_lanes(0.0, X, XN, CMD, WIND, p, 1e-3, n)
        euler_advance_lanes(0.0, XN, X, CMD, WIND, p, 1e-3, n)


@njit(error_model=ERROR_MODEL)
def _plant_scalar(X, CMD, p, reps, n):
    X, CMD, p = borrow(X), borrow(CMD), borrow(p)
    for _ in range(reps):
        for lane in range(n):
            x = rk4_step(0.0, X[:, lane], CMD[:, lane], p, 1e-3)
            x = rk4_step(0.0, x, CMD[:, lane], p, 1e-3)
            for i in range(12):
                X[i, lane] = x[i]


@njit(error_model=ERROR_MODEL)
def _smc_lanes(cp, CS, Y, r, U, INT, W, reps, n):
    cp, CS, Y, r, U, INT, W = (borrow(cp), borrow(CS), borrow(Y), borrow(r), borrow(U),
                               borrow(INT), borrow(W))
    for _ in range(reps):
        smc_step_lanes(cp, CS, 0.0, Y, r, U, INT, W, n)


@njit(error_model=ERROR_MODEL)
def _smc_scalar(cp, CS, Y, r, U, INT, W, reps, n):
    cp, CS, Y, r, U, INT, W = (borrow(cp), borrow(CS), borrow(Y), borrow(r), borrow(U),
                               borrow(INT), borrow(W))
    for _ in range(reps):
        for lane in range(n):
            smc_step(cp, CS[:, lane], 0.0, Y[:, lane], r, U[:, lane], INT[:, lane], W[:, lane])


def stage_table(repeats):
    ki = engine.kernel_inputs(quadctl.load_scenario("paper-asmc-noise"))
    rng = np.random.default_rng(0)
    X = np.repeat(ki.x0[:, None], LANES, 1).copy()
    X[3:6] += rng.normal(0, 0.1, (3, LANES))
    XN = X.copy()
    CMD = np.zeros((4, LANES))
    CMD[0] = 9.81
    WIND = np.zeros((3, LANES))
    Y = np.zeros((24, LANES))
    Y[:12] = X[:12]
    CS = np.zeros((7, LANES))
    U = np.zeros((4, LANES))
    INT = np.zeros((17, LANES))
    W = np.zeros((1, LANES))
    r = np.zeros(18)
    _plant_lanes(X, XN, CMD, WIND, ki.plant_p, 1, LANES)
    _plant_scalar(X.copy(), CMD, ki.plant_p, 1, LANES)
    _smc_lanes(ki.ctrl_p, CS, Y, r, U, INT, W, 1, LANES)
    _smc_scalar(ki.ctrl_p, CS, Y, r, U, INT, W, 1, LANES)
    out = []
    for n in (1, 2, 4, 8, 16, 32):
        reps = max(200000 // n, 1000)
        pl = _best(lambda reps=reps, n=n: _plant_lanes(X, XN, CMD, WIND, ki.plant_p, reps, n),
                   repeats)[1]
        ps = _best(lambda reps=reps, n=n: _plant_scalar(X.copy(), CMD, ki.plant_p, reps, n),
                   repeats)[1]
        cl = _best(lambda reps=reps, n=n: _smc_lanes(ki.ctrl_p, CS, Y, r, U, INT, W, reps, n),
                   repeats)[1]
        cs = _best(lambda reps=reps, n=n: _smc_scalar(ki.ctrl_p, CS, Y, r, U, INT, W, reps, n),
                   repeats)[1]
        out.append({"lanes": n,
                    "plant_lanes_ns": pl / (2 * reps * n) * 1e9,
                    "plant_scalar_ns": ps / (2 * reps * n) * 1e9,
                    "smc_lanes_ns": cl / (reps * n) * 1e9,
                    "smc_scalar_ns": cs / (reps * n) * 1e9})
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=512)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    t0 = time.perf_counter()
    res = {
        "machine": {"cpu": platform.processor() or platform.machine(),
                    "cores": len(os.sched_getaffinity(0)), "numba": numba.__version__,
                    "cpu_features_512": "-prefer-256-bit" in (numba.config.CPU_FEATURES or ""),
                    "load_start": os.getloadavg()},
        "stages": stage_table(args.repeats),
        "batches": batch_table(args.runs, args.duration, args.repeats),
    }
    res["machine"]["load_end"] = os.getloadavg()
    res["seconds"] = time.perf_counter() - t0
    (HERE / "lanes.json").write_text(json.dumps(res, indent=1))
    print(f"load average at start {res['machine']['load_start']}, end {res['machine']['load_end']}")
    print("\n| active lanes | plant lanes [ns/vehicle] | plant scalar | ratio | smc lanes "
          "[ns/vehicle] | smc scalar | ratio |\n|---|---|---|---|---|---|---|")
    for s in res["stages"]:
        print(f"| {s['lanes']} | {s['plant_lanes_ns']:.1f} | {s['plant_scalar_ns']:.1f} | "
              f"{s['plant_scalar_ns'] / s['plant_lanes_ns']:.2f} | {s['smc_lanes_ns']:.1f} | "
              f"{s['smc_scalar_ns']:.1f} | {s['smc_scalar_ns'] / s['smc_lanes_ns']:.2f} |")
    print(f"\n{args.runs} runs x {args.duration} s; M vehicle-steps/s (wall), CPU ns per step\n")
    print("| scenario | lanes, 1 thread | scalar, 1 thread | ratio (CPU) | lanes, all threads | "
          "scalar, all threads | ratio (wall) |\n|---|---|---|---|---|---|---|")
    for b in res["batches"]:
        l1, s1, la, sa = b["lanes_1t"], b["scalar_1t"], b["lanes"], b["scalar"]
        print(f"| {b['scenario']} | {l1['msteps_per_s']:.2f} ({l1['ns_per_step_cpu']:.0f} ns) | "
              f"{s1['msteps_per_s']:.2f} ({s1['ns_per_step_cpu']:.0f} ns) | "
              f"{s1['cpu'] / l1['cpu']:.2f} | {la['msteps_per_s']:.2f} | "
              f"{sa['msteps_per_s']:.2f} | {sa['wall'] / la['wall']:.2f} |")


if __name__ == "__main__":
    main()
