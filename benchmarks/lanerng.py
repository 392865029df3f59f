"""The lane generator (`quadctl.sensors.lanerng`) against numba's and numpy's standard normals,
in one process.

Run: python benchmarks/lanerng.py [--steps N] [--repeats R] [--json PATH]. Prints a markdown
table and writes benchmarks/lanerng.json (or PATH):

- ns per normal per lane (CPU time of this process, best of R) for `normals_block` (the
  engine's (6, LANES) noise block per control step, in the form `VECTOR_DRAWS` picks for this
  CPU) and for six `normals_lanes` calls per step, at 32 active lanes (and at 8 and 16, and
  with half the lanes active), and for each of its two forms (`_normals_in_vectors`, the
  vector passes; `_normals_by_lane`, lane by lane, 0.7.6) at 32 lanes, all and half active;
- the baselines: numba's ``rng.standard_normal()`` on each lane's own Generator in a compiled
  loop, the same through the sensor's `draw_sample` on each lane's column of E (how the lane
  engine draws its noise today), and numpy's bulk ``standard_normal(out=...)``;
- whether the lane loop vectorised: LLVM's loop-vectorize remarks while each kernel compiles,
  and the 512-bit (zmm) / 256-bit (ymm) registers, packed multiplies and gathers in its code.

All kernels draw the same streams (checked here against numpy), so the ratios compare equal
work. Every ratio compares numbers taken in this run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import tempfile
import time
from pathlib import Path

import llvmlite.binding as llvm
import numba
import numpy as np
from numba import njit

from quadctl._jit import ERROR_MODEL, LANES, borrow
from quadctl.sensors import SensorParams
from quadctl.sensors.estimation import draw_sample
from quadctl.sensors.lanerng import (
    VECTOR_DRAWS, _normals_by_lane, _normals_in_vectors, normals_block, normals_lanes, pcg_lanes,
)

HERE = Path(__file__).resolve().parent
ROWS = 6                        # normals per lane per control step (the measurement noise)

llvm.set_option("", "-pass-remarks=loop-vectorize")
llvm.set_option("", "-pass-remarks-missed=loop-vectorize")


@njit(error_model=ERROR_MODEL)
def _block(P, active, E, steps, n):
    for _ in range(steps):
        normals_block(P, active, E, ROWS, n)


@njit(error_model=ERROR_MODEL)
def _in_vectors(P, active, E, steps, n):
    for _ in range(steps):
        _normals_in_vectors(P, active, E, ROWS, n)


@njit(error_model=ERROR_MODEL)
def _by_lane(P, active, E, steps, n):
    for _ in range(steps):
        _normals_by_lane(P, active, E, ROWS, n)


@njit(error_model=ERROR_MODEL)
def _lanes(P, active, E, steps, n):
    for _ in range(steps):
        for i in range(ROWS):
            normals_lanes(P, active, E[i], n)


# The kernels that draw from lane-generator states (`pcg_lanes`), by the name the JSON gives them.
LANE_KERNELS = {"normals_block": _block, "normals_lanes": _lanes, "in_vectors": _in_vectors,
                "by_lane": _by_lane}


@njit(error_model=ERROR_MODEL)
def _numba_rng(rngs, active, E, steps, n):
    """The baseline: each lane's own Generator, one ``standard_normal()`` call per draw."""
    rngs = borrow(rngs)
    for _ in range(steps):
        for lane in range(n):
            if active[lane]:
                for i in range(ROWS):
                    E[i, lane] = rngs[lane].standard_normal()


@njit(error_model=ERROR_MODEL)
def _engine_rng(rngs, active, E, steps, n, sensor_p):
    """As the lane engine draws today (`quadctl.sim.lanes`): the sensor's `draw_sample` on each
    lane's Generator and column of E (six normals times their standard deviations, here 1)."""
    rngs = borrow(rngs)
    for _ in range(steps):
        for lane in range(n):
            if active[lane]:
                draw_sample(rngs[lane], sensor_p, E[:, lane])


def _compile_with_remarks(fn, *args):
    """Call fn once (compiling it) with LLVM's stderr captured: its loop-vectorize remarks."""
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        saved = os.dup(2)
        os.dup2(tmp.fileno(), 2)
        try:
            fn(*args)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        tmp.seek(0)
        text = tmp.read().decode(errors="replace")
    remarks = [line.split("remark: <unknown>:0:0: ")[-1] for line in text.splitlines()
               if "remark" in line]
    return remarks


def _asm_counts(fn):
    asm = fn.inspect_asm(fn.signatures[0])
    return {"zmm_instructions": len(re.findall(r"^\s+v\w+\s.*%zmm", asm, flags=re.M)),
            "ymm_instructions": len(re.findall(r"^\s+v\w+\s.*%ymm", asm, flags=re.M)),
            "gathers": len(re.findall(r"^\s+v\w*gather\w*", asm, flags=re.M)),
            "vpmuludq": asm.count("vpmuludq"), "vpmullq": asm.count("vpmullq")}


def _best(fn, repeats):
    cpus = []
    for _ in range(repeats):
        c0 = time.process_time()
        fn()
        cpus.append(time.process_time() - c0)
    return min(cpus)


def _generators(n):
    return tuple(np.random.default_rng(1000 + lane) for lane in range(n))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=20000, help="control steps per measurement")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--json", default=str(HERE / "lanerng.json"))
    args = ap.parse_args()
    if args.steps < 1 or args.repeats < 1:
        raise SystemExit(f"lanerng: --steps and --repeats must be at least 1 "
                         f"(got {args.steps}, {args.repeats})")
    if not Path(args.json).parent.is_dir():
        raise SystemExit(f"lanerng: --json {args.json}: its folder does not exist")
    steps, repeats = args.steps, args.repeats
    load_start = os.getloadavg()

    # Compile each kernel once (with its remarks), and check that all draw numpy's streams.
    E = np.zeros((ROWS, LANES))
    every = np.ones(LANES, dtype=np.bool_)
    remarks = {}
    first = {}
    for name, fn in LANE_KERNELS.items():
        P = pcg_lanes(_generators(LANES))
        remarks[name] = _compile_with_remarks(fn, P, every, E, 1, LANES)
        first[name] = E.copy()
    rngs = _generators(LANES)
    remarks["numba_rng"] = _compile_with_remarks(_numba_rng, rngs, every, E, 1, LANES)
    first["numba_rng"] = E.copy()
    sensor_p = SensorParams(sigma_position=1.0, sigma_angle=1.0).to_array(0.01)

    def engine(rngs, active, E, steps, n):
        _engine_rng(rngs, active, E, steps, n, sensor_p)

    remarks["engine_draw_sample"] = _compile_with_remarks(engine, _generators(LANES), every, E,
                                                          1, LANES)
    first["engine_draw_sample"] = E.copy()
    ref = np.stack([g.standard_normal(ROWS) for g in _generators(LANES)], axis=1)
    for name, got in first.items():
        assert np.array_equal(got, ref), f"{name} does not draw numpy's streams"

    half = np.zeros(LANES, dtype=np.bool_)
    half[::2] = True
    cases = [("normals_block", _block, LANES, every), ("normals_lanes", _lanes, LANES, every),
             ("numba_rng", _numba_rng, LANES, every),
             ("engine_draw_sample", engine, LANES, every),
             ("normals_block", _block, 16, every), ("numba_rng", _numba_rng, 16, every),
             ("normals_block", _block, 8, every), ("numba_rng", _numba_rng, 8, every),
             ("normals_block", _block, LANES, half), ("numba_rng", _numba_rng, LANES, half),
             ("in_vectors", _in_vectors, LANES, every), ("by_lane", _by_lane, LANES, every),
             ("in_vectors", _in_vectors, LANES, half), ("by_lane", _by_lane, LANES, half)]
    rows = []
    for name, fn, n, active in cases:
        state = (pcg_lanes(_generators(LANES)) if name in LANE_KERNELS
                 else _generators(LANES))
        draws = steps * ROWS * int(active[:n].sum())
        cpu = _best(lambda fn=fn, state=state, n=n, active=active:
                    fn(state, active, E, steps, n), repeats)
        rows.append({"kernel": name, "lanes": n, "active": int(active[:n].sum()),
                     "ns_per_normal": cpu / draws * 1e9})

    bulk_n = steps * ROWS
    gens = _generators(LANES)
    buf = np.empty(bulk_n)
    cpu = _best(lambda: [g.standard_normal(out=buf) for g in gens], repeats)
    bulk_ns = cpu / (bulk_n * LANES) * 1e9

    base = {(r["lanes"], r["active"]): r["ns_per_normal"] for r in rows
            if r["kernel"] == "numba_rng"}
    engine_ns = next(r["ns_per_normal"] for r in rows if r["kernel"] == "engine_draw_sample")
    for r in rows:
        r["speedup_vs_numba_rng"] = base[(r["lanes"], r["active"])] / r["ns_per_normal"]
        r["speedup_vs_engine_draw_sample"] = engine_ns / r["ns_per_normal"]
        r["speedup_vs_numpy_bulk"] = bulk_ns / r["ns_per_normal"]

    vectorised = {name: {"llvm_remarks": remarks[name], **_asm_counts(fn)}
                  for name, fn in (*LANE_KERNELS.items(), ("numba_rng", _numba_rng),
                                   ("engine_draw_sample", _engine_rng))}
    res = {
        "machine": {"cpu": llvm.get_host_cpu_name(), "platform": platform.platform(),
                    "cores": os.cpu_count(), "numba": numba.__version__,
                    "numpy": np.__version__,
                    "cpu_features_512": "-prefer-256-bit" in (numba.config.CPU_FEATURES or ""),
                    "load_start": load_start, "load_end": os.getloadavg(),
                    "vector_draws": VECTOR_DRAWS},
        "steps": steps, "rows": ROWS, "repeats": repeats, "timer": "time.process_time, best",
        "cases": rows, "numpy_bulk_ns_per_normal": bulk_ns, "vectorisation": vectorised,
    }
    Path(args.json).write_text(json.dumps(res, indent=1))

    print(f"{steps} steps x {ROWS} normals per lane; CPU ns per normal per lane, best of "
          f"{repeats}; load {load_start[0]:.2f} -> {res['machine']['load_end'][0]:.2f}\n")
    print("| kernel | lanes | active | ns per normal | vs numba rng (same lanes) | "
          "vs engine draw_sample (32) | vs numpy bulk |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['kernel']} | {r['lanes']} | {r['active']} | {r['ns_per_normal']:.2f} | "
              f"{r['speedup_vs_numba_rng']:.2f}x | {r['speedup_vs_engine_draw_sample']:.2f}x | "
              f"{r['speedup_vs_numpy_bulk']:.2f}x |")
    print(f"| numpy standard_normal(out=...) | - | - | {bulk_ns:.2f} | - | - | 1.00x |")
    print("\nvectorisation (LLVM loop-vectorize remarks while compiling; instructions in the "
          "kernel's code):")
    for name, v in vectorised.items():
        done = [m for m in v["llvm_remarks"] if m.startswith("vectorized loop")]
        print(f"- {name}: {done or 'no loop vectorised'}; {v['zmm_instructions']} zmm / "
              f"{v['ymm_instructions']} ymm instructions, {v['gathers']} gathers, "
              f"{v['vpmuludq']} vpmuludq, {v['vpmullq']} vpmullq")


if __name__ == "__main__":
    main()
