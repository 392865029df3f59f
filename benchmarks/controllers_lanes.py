"""The controllers' lane steps against their scalar steps, in one process (docs/engine.md).

Run: python benchmarks/controllers_lanes.py [--runs N] [--duration S] [--repeats K]. Prints
markdown tables and writes benchmarks/controllers_lanes.json:

- the cost of one controller step per vehicle, `step_lanes` on a group of 8, 16 and 32 lanes
  against `step` called lane by lane, in a compiled loop (CPU time of this process, best of
  `repeats`), for every controller with a lane step (FL, LQR, geometric, geometric-wrench; ASMC
  for reference) and PID's scalar step, which has none; with the count of 512-bit (zmm)
  operands and of `<8 x double>` values in the compiled lane loop, the evidence that LLVM
  vectorised it (0.7.0: every lane step is vector code; tests/test_lanes_controllers.py
  checks the packed multiplies);
- the throughput of `run_batch` in lanes and run by run (``lanes=False``) on one thread, CPU ns
  per vehicle-step, for paper-fl-noise, paper-lqr-noise, paper-geometric-noise and
  paper-pid-noise (whose controller steps lane by lane in the lane engine).

Every ratio compares numbers taken in this run; the machine may be shared, so the CPU times
(process time) are the figures to read.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import time
from pathlib import Path

import numba
import numpy as np
from numba import njit

import quadctl
from quadctl._jit import ERROR_MODEL, LANES, borrow
from quadctl.control.registry import controller_for_key
from quadctl.sensors.estimation import complete_measurement
from quadctl.sim import engine
from quadctl.sim.batch import run_batch

HERE = Path(__file__).resolve().parent

CONTROLLERS = [
    ("fl", "paper-fl-noise", {}),
    ("lqr", "paper-lqr-noise", {}),
    ("geometric", "paper-geometric-noise", {}),
    ("geometric-wrench", "paper-geometric-noise", {"controller": {"kind": "geometric-wrench"}}),
    ("asmc", "paper-asmc-noise", {}),
    ("pid", "paper-pid-noise", {}),
]
BATCHES = ["paper-fl-noise", "paper-lqr-noise", "paper-geometric-noise", "paper-pid-noise"]


def _best_cpu(fn, repeats):
    best = float("inf")
    for _ in range(repeats):
        c0 = time.process_time()
        fn()
        best = min(best, time.process_time() - c0)
    return best


def _loops(cls):
    """Compiled loops of `reps` control steps of a group: `cls.step_lanes` on lanes 0..n-1, and
    `cls.step` lane by lane; both restore the controller state from CS0 at every step (so that
    the dynamic extension of FL does not drift over the repetitions), at the same cost."""
    step = cls.step
    step_lanes = cls.step_lanes

    @njit(error_model=ERROR_MODEL)
    def scalar(cp, CS0, CS, Y, r, U, INT, W, reps, n):
        cp, CS0, CS, Y, r, U, INT, W = (borrow(cp), borrow(CS0), borrow(CS), borrow(Y),
                                        borrow(r), borrow(U), borrow(INT), borrow(W))
        for _ in range(reps):
            for i in range(CS.shape[0]):
                for lane in range(n):
                    CS[i, lane] = CS0[i, lane]
            for lane in range(n):
                step(cp, CS[:, lane], 0.0, Y[:, lane], r, U[:, lane], INT[:, lane], W[:, lane])

    if step_lanes is None:
        return scalar, None

    @njit(error_model=ERROR_MODEL)
    def lanes(cp, CS0, CS, Y, r, U, INT, W, reps, n):
        cp, CS0, CS, Y, r, U, INT, W = (borrow(cp), borrow(CS0), borrow(CS), borrow(Y),
                                        borrow(r), borrow(U), borrow(INT), borrow(W))
        for _ in range(reps):
            for i in range(CS.shape[0]):
                for lane in range(n):
                    CS[i, lane] = CS0[i, lane]
            step_lanes(cp, CS, 0.0, Y, r, U, INT, W, n)

    return scalar, lanes


def _group_inputs(sc, cls, rng):
    """A lane group's arrays near the paper's mission start: the initial state with noise as
    the measurement (rows 12-23 completed from the angles), the reference at t = 1 s."""
    ki = engine.kernel_inputs(sc)
    Y = np.zeros((24, LANES))
    x0 = ki.x0[:12]
    for lane in range(LANES):
        y = np.zeros(24)
        y[:12] = x0 + rng.normal(0.0, 0.05, 12)
        complete_measurement(y)
        Y[:, lane] = y
    r = np.zeros(18)
    r[0:3] = x0[0:3] + 0.1
    r[3:6] = 0.2
    r[6:9] = 0.05
    CS0 = np.repeat(ki.ctrl_s0[:, None], LANES, 1).copy()
    return dict(cp=ki.ctrl_p, CS0=CS0, CS=CS0.copy(), Y=Y, r=r, U=np.zeros((4, LANES)),
                INT=np.zeros((max(len(cls.internals), 1), LANES)),
                W=np.zeros((cls.work_size, LANES)))


def _vector_evidence(fn):
    """(zmm operands in the asm, `<8 x double>` values in the optimised IR) of a compiled loop."""
    asm = next(iter(fn.inspect_asm().values()))
    ir = next(iter(fn.inspect_llvm().values()))
    return len(re.findall(r"zmm", asm)), len(re.findall(r"<8 x double>", ir))


def step_table(repeats):
    rng = np.random.default_rng(0)
    out = []
    for kind, name, ov in CONTROLLERS:
        sc = quadctl.load_scenario(name, ov)
        cls = controller_for_key(str(type(sc.controller).kernel_key()))
        a = _group_inputs(sc, cls, rng)
        scalar, lanes = _loops(cls)
        args = (a["cp"], a["CS0"], a["CS"], a["Y"], a["r"], a["U"], a["INT"], a["W"])
        scalar(*args, 1, LANES)
        row = {"controller": kind, "scenario": name, "has_step_lanes": lanes is not None}
        if lanes is not None:
            lanes(*args, 1, LANES)
            # The lane loop's outputs are the scalar loop's (the same bits).
            U_l, I_l = a["U"].copy(), a["INT"].copy()
            scalar(*args, 1, LANES)
            assert np.array_equal(U_l, a["U"]) and np.array_equal(I_l, a["INT"]), kind
            row["zmm"], row["v8f64"] = _vector_evidence(lanes)
        for n in (8, 16, 32):
            reps = 1000000 // n
            s = _best_cpu(lambda f=scalar, a=args, n=n, reps=reps: f(*a, reps, n), repeats)
            row[f"scalar_ns_{n}"] = s / (reps * n) * 1e9
            if lanes is not None:
                v = _best_cpu(lambda f=lanes, a=args, n=n, reps=reps: f(*a, reps, n), repeats)
                row[f"lanes_ns_{n}"] = v / (reps * n) * 1e9
        out.append(row)
    return out


def batch_table(runs, duration, repeats):
    rows = []
    for name in BATCHES:
        sc = quadctl.load_scenario(name, {"sim.duration": duration})
        steps = runs * int(round(duration / sc.sim.control_period))
        run_batch(sc, range(2 * LANES), threads=1)                    # compile both paths
        run_batch(sc, range(4), lanes=False, threads=1)
        cls = controller_for_key(str(type(sc.controller).kernel_key()))
        row = {"scenario": name, "runs": runs, "duration": duration,
               "controller_in_lanes": cls.step_lanes is not None}
        for label, kw in [("lanes", dict(threads=1)), ("scalar", dict(threads=1, lanes=False))]:
            cpu = _best_cpu(lambda kw=kw, sc=sc: run_batch(sc, range(runs), **kw), repeats)
            row[label] = {"cpu": cpu, "ns_per_step_cpu": cpu / steps * 1e9}
        rows.append(row)
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=256)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    t0 = time.perf_counter()
    res = {
        "machine": {"cpu": platform.processor() or platform.machine(),
                    "cores": len(os.sched_getaffinity(0)), "numba": numba.__version__,
                    "cpu_features_512": "-prefer-256-bit" in (numba.config.CPU_FEATURES or ""),
                    "load_start": os.getloadavg()},
        "steps": step_table(args.repeats),
        "batches": batch_table(args.runs, args.duration, args.repeats),
    }
    res["machine"]["load_end"] = os.getloadavg()
    res["seconds"] = time.perf_counter() - t0
    (HERE / "controllers_lanes.json").write_text(json.dumps(res, indent=1))
    print(f"load average at start {res['machine']['load_start']}, end {res['machine']['load_end']}")
    print("\nController step, CPU ns per vehicle (scalar `step` lane by lane / `step_lanes`)\n")
    print("| controller | 8 lanes | 16 lanes | 32 lanes | ratio at 32 | zmm | <8 x double> |\n"
          "|---|---|---|---|---|---|---|")
    for s in res["steps"]:
        cells = []
        for n in (8, 16, 32):
            lane = s.get(f"lanes_ns_{n}")
            cells.append(f"{s[f'scalar_ns_{n}']:.1f} / " + (f"{lane:.1f}" if lane else "-"))
        ratio = (f"{s['scalar_ns_32'] / s['lanes_ns_32']:.2f}" if s["has_step_lanes"] else "-")
        print(f"| {s['controller']} | {' | '.join(cells)} | {ratio} | {s.get('zmm', '-')} | "
              f"{s.get('v8f64', '-')} |")
    print(f"\n{args.runs} runs x {args.duration} s, one thread; CPU ns per vehicle-step\n")
    print("| scenario | controller in lanes | lanes=True | lanes=False | ratio |\n"
          "|---|---|---|---|---|")
    for b in res["batches"]:
        la, sa = b["lanes"], b["scalar"]
        print(f"| {b['scenario']} | {'yes' if b['controller_in_lanes'] else 'no'} | "
              f"{la['ns_per_step_cpu']:.0f} | {sa['ns_per_step_cpu']:.0f} | "
              f"{sa['cpu'] / la['cpu']:.2f} |")


if __name__ == "__main__":
    main()
