"""OpenBLAS's spinning threads beside the runs: ``python benchmarks/blas_spin.py``.

A batch sets its runs up with a little linear algebra (`quadctl.sim.engine.kernel_inputs`:
the sliding-mode command filter's matrix exponential, LQR gains, inverses); OpenBLAS's worker
threads then spin for ~0.1 s on the cores the batch's own threads run on. quadctl does that
setup on one BLAS thread (`quadctl._blas.one_blas_thread`). This measures, in one process,
batches of paper-asmc-noise (256 runs of 10 s by default) one after the other, alternating
between the setup as shipped and the setup with BLAS left at its own thread count (the
baseline), on one thread and on all of them:

- wall throughput, in vehicle-steps per second;
- the process's CPU time per vehicle-step (every thread of the process, OpenBLAS's included);
- on one thread, the process's CPU time per second of the calling thread's (1.00 when nothing
  else in the process burns CPU).

Writes benchmarks/blas_spin.json.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import time
from pathlib import Path

import numba

import quadctl
from quadctl.sim import engine
from quadctl.sim.batch import run_batch

HERE = Path(__file__).resolve().parent


def measure(sc, runs, threads, one_thread: bool):
    shipped = engine.one_blas_thread
    if not one_thread:
        engine.one_blas_thread = contextlib.nullcontext
    try:
        w, c, t = time.perf_counter(), time.process_time(), time.thread_time()
        b = run_batch(sc, range(runs), threads=threads)
        w, c, t = time.perf_counter() - w, time.process_time() - c, time.thread_time() - t
    finally:
        engine.one_blas_thread = shipped
    steps = int(((b.rows - 1).clip(min=0) * sc.sim.substeps).sum())
    return {"Msteps_s": steps / w / 1e6, "cpu_ns_per_step": c / steps * 1e9,
            "process_cpu_per_thread_cpu": c / t if threads == 1 else None, "wall_s": w}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=256)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    sc = quadctl.load_scenario("paper-asmc-noise", {"sim.duration": args.duration})
    run_batch(sc, range(64))                      # compile (or load) the loops
    out = {"runs": args.runs, "duration_s": args.duration, "rows": []}
    for threads in (1, numba.get_num_threads()):
        got = {True: [], False: []}
        for _ in range(args.repeats):
            for one in (False, True):
                got[one].append(measure(sc, args.runs, threads, one))
        for one in (False, True):
            best = max(got[one], key=lambda m: m["Msteps_s"])
            row = {"threads": threads, "setup": "one BLAS thread" if one else "BLAS default",
                   "best_Msteps_s": round(best["Msteps_s"], 2),
                   "all_Msteps_s": [round(m["Msteps_s"], 2) for m in got[one]],
                   "cpu_ns_per_step": [round(m["cpu_ns_per_step"], 1) for m in got[one]]}
            if threads == 1:
                row["process_cpu_per_thread_cpu"] = [
                    round(m["process_cpu_per_thread_cpu"], 2) for m in got[one]]
            out["rows"].append(row)
            print(json.dumps(row))
    (HERE / "blas_spin.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
