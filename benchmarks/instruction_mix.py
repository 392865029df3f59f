"""What a vehicle-step executes, counted, and the machine's ceiling it implies:
``python benchmarks/instruction_mix.py``.

Wall-clock times on this shared machine swing by 2x from minute to minute; instruction counts do
not. For each source tree (``--tree LABEL=SRC``, default: this checkout's ``src``) and scenario,
a batch of one lane group (32 runs) is flown twice under valgrind's callgrind, with missions of
1 s and 3 s, in fresh processes whose kernels come from the cache (warm it first: the batch is
flown natively once). Each process's executed instructions in the compiled code are classed
(each address disassembled with ``objdump`` from that process's own memory, dumped at its end),
and the difference of the two processes' sums, over the 64 000 vehicle-steps that separate
them, is what one vehicle-step of the lane loop executes; setup, import and exit cancel:

- ``in_compiled_code``: instructions in numba's compiled code (the lane loop and what it calls);
- ``fp_arith_packed`` / ``fp_arith_scalar``: floating-point add, sub, mul, div, sqrt, min, max
  (and FMAs), on vectors / on one double;
- ``flops``: the double-precision operations those perform (a 256-bit ``vmulpd`` is 4, an FMA
  twice its width);
- ``ymm_instructions``: instructions on 256-bit registers;
- ``unmatched``: instructions executed in the dumped code at an address objdump's linear sweep
  did not decode as an instruction start (it should be 0; if not, the classes undercount).

The machine's ceiling for this work, as issue #14 defines it, is then dgemm's rate on the two
cores (measured here, in this process) over the flops of one vehicle-step. Writes
benchmarks/instruction_mix.json.

The child processes are started with NUMBA_CPU_NAME and NUMBA_CPU_FEATURES set to the host's
own values (the same code as without them): valgrind's virtual CPU reports other features, and
numba would otherwise miss its cache and compile the kernel under valgrind (hours).
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RUNS = 32
DURATIONS = (1.0, 3.0)

CHILD = r"""
import ctypes, json, sys
import numpy as np
import quadctl
from quadctl.sim.batch import run_batch
name, duration, dump, runs = sys.argv[1], float(sys.argv[2]), sys.argv[3], int(sys.argv[4])
sc = quadctl.load_scenario(name, {"sim.duration": duration})
b = run_batch(sc, list(range(runs)), parallel=False)
meta = []
with open(dump, "wb") as f:
    for line in open("/proc/self/maps"):
        parts = line.split()
        lo, hi = (int(x, 16) for x in parts[0].split("-"))
        # Anonymous executable mappings: numba's compiled code (and small trampolines).
        if "x" in parts[1] and len(parts) < 6 and hi - lo <= (64 << 20):
            meta.append((lo, hi, f.tell()))
            f.write(ctypes.string_at(lo, hi - lo))
json.dump({"regions": meta, "steps": int(np.sum(b.rows))}, open(dump + ".json", "w"))
"""

ARITH = re.compile(r"^v(add|sub|mul|div|sqrt|min|max)([ps])d$")
FMA = re.compile(r"^vf(n)?m(add|sub)\d*([ps])d$")


def host_target() -> tuple[str, str]:
    """numba's CPU name and feature string for this host."""
    from numba.core.registry import cpu_target
    _, name, features = cpu_target.target_context.codegen().magic_tuple()
    return name, features


def dgemm_gflops(threads: int, n: int = 2000, repeats: int = 5) -> float:
    """Best GFLOP/s of an n x n matrix product on `threads` BLAS threads."""
    from threadpoolctl import threadpool_limits
    rng = np.random.default_rng(0)
    a, b = rng.random((n, n)), rng.random((n, n))
    best = float("inf")
    with threadpool_limits(threads):
        for _ in range(repeats):
            t = time.perf_counter()
            a @ b
            best = min(best, time.perf_counter() - t)
    return 2.0 * n ** 3 / best / 1e9


def _counts(path: Path) -> collections.Counter:
    """Executed instructions per address of a callgrind file written with --dump-instr=yes,
    --dump-line=no, --compress-pos=no (a cost line after calls= is a call's inclusive cost)."""
    c: collections.Counter = collections.Counter()
    skip = False
    with open(path) as f:
        for line in f:
            if line.startswith("calls="):
                skip = True
            elif line[:2] == "0x":
                if skip:
                    skip = False
                    continue
                addr, n = line.split()[:2]
                c[int(addr, 16)] += int(n)
    return c


def _disassemble(dump: Path, executed) -> dict:
    """address -> (mnemonic, operands) in the dumped code regions that hold an executed
    address."""
    executed = sorted(executed)
    spans = []
    meta = json.loads(dump.with_name(dump.name + ".json").read_text())
    data = dump.read_bytes()
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        region = Path(tmp) / "region.bin"
        for lo, hi, off in meta["regions"]:
            i = np.searchsorted(executed, lo)
            if i == len(executed) or executed[i] >= hi:
                continue
            spans.append((lo, hi))
            region.write_bytes(data[off:off + hi - lo])
            text = subprocess.run(["objdump", "-D", "-b", "binary", "-mi386:x86-64",
                                   "--no-show-raw-insn", f"--adjust-vma={lo}", str(region)],
                                  capture_output=True, text=True, check=True).stdout
            for line in text.splitlines():
                m = re.match(r"\s*([0-9a-f]+):\s+(\S+)\s*(.*)", line)
                if m:
                    out[int(m.group(1), 16)] = (m.group(2), m.group(3))
    return out, spans


def _flops(mnemonic: str, operands: str) -> tuple[str | None, int]:
    """('packed' | 'scalar' | None, double-precision operations) of one instruction."""
    width = 4 if "ymm" in operands else (8 if "zmm" in operands else 2)
    m = ARITH.match(mnemonic)
    if m:
        return ("packed", width) if m.group(2) == "p" else ("scalar", 1)
    m = FMA.match(mnemonic)
    if m:
        return ("packed", 2 * width) if m.group(3) == "p" else ("scalar", 2)
    return None, 0


def measure(src: str, scenario: str, work: Path, python: str) -> dict:
    name, features = host_target()
    env = dict(os.environ, PYTHONPATH=src, NUMBA_CPU_NAME=name, NUMBA_CPU_FEATURES=features)
    subprocess.run([python, "-c", CHILD, scenario, "1", str(work / "warm.bin"), str(RUNS)],
                   env=env, check=True)
    procs, files = [], []
    for d in DURATIONS:
        out, dump = work / f"cg_{d:g}.out", work / f"dump_{d:g}.bin"
        files.append((out, dump))
        procs.append(subprocess.Popen(
            ["valgrind", "--tool=callgrind", "--dump-instr=yes", "--dump-line=no",
             "--compress-pos=no", "--compress-strings=no", f"--callgrind-out-file={out}",
             python, "-c", CHILD, scenario, str(d), str(dump), str(RUNS)],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    for p in procs:
        if p.wait() != 0:
            raise SystemExit(f"instruction_mix: a callgrind run of {scenario} failed")
    (a_out, a_dump), (b_out, b_dump) = files
    steps = _steps(b_dump) - _steps(a_dump)
    # Each process is classed with its own code: the compiled code need not sit at the same
    # addresses in both.
    a, b = _tally(a_out, a_dump), _tally(b_out, b_dump)
    return {k: round((b[k] - a[k]) / steps, 1) for k in
            ("in_compiled_code", "fp_arith_packed", "fp_arith_scalar", "flops",
             "ymm_instructions", "unmatched")} | {"vehicle_steps": steps}


def _steps(dump: Path) -> int:
    return json.loads(dump.with_name(dump.name + ".json").read_text())["steps"]


def _tally(out: Path, dump: Path) -> collections.Counter:
    """The classes above, summed over one process's executed instructions in its compiled
    code."""
    counts = _counts(out)
    code, spans = _disassemble(dump, counts)
    tally: collections.Counter = collections.Counter()
    for addr, n in counts.items():
        if addr not in code:
            # Executed inside a dumped region but not at an instruction objdump found there
            # (its linear sweep out of step after data in the code): counted, to report.
            tally["unmatched"] += n if any(lo <= addr < hi for lo, hi in spans) else 0
            continue
        mnemonic, operands = code[addr]
        kind, flops = _flops(mnemonic, operands)
        tally["in_compiled_code"] += n
        tally["ymm_instructions"] += n if "ymm" in operands else 0
        if kind:
            tally[f"fp_arith_{kind}"] += n
            tally["flops"] += n * flops
    return tally


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", action="append", metavar="LABEL=SRC",
                    help="a source tree to count (default: this checkout's src)")
    ap.add_argument("--scenario", action="append", metavar="NAME",
                    help="default: paper-fl and paper-asmc-noise")
    ap.add_argument("--json", default=str(HERE / "instruction_mix.json"))
    args = ap.parse_args()
    if shutil.which("valgrind") is None or shutil.which("objdump") is None:
        raise SystemExit("instruction_mix: needs valgrind and objdump (Debian: valgrind, "
                         "binutils)")
    trees = [t.split("=", 1) for t in (args.tree or [f"src={HERE.parent / 'src'}"])]
    for t in trees:
        if len(t) != 2 or not (Path(t[1]) / "quadctl").is_dir():
            raise SystemExit(f"instruction_mix: --tree {'='.join(t)!r}: expected LABEL=SRC, "
                             "SRC a folder holding the quadctl package")
    scenarios = args.scenario or ["paper-fl", "paper-asmc-noise"]
    dgemm = {"1": round(dgemm_gflops(1), 1), "2": round(dgemm_gflops(2), 1)}
    name, features = host_target()
    print(f"host: {name}, AVX-512F: {'+avx512f' in features.split(',')}; dgemm GFLOP/s: "
          f"1 thread {dgemm['1']}, 2 threads {dgemm['2']}")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, src in trees:
            for sc in scenarios:
                work = Path(tmp) / f"{label}-{sc}"
                work.mkdir()
                r = measure(str(Path(src).resolve()), sc, work, sys.executable)
                r |= {"tree": label, "scenario": sc,
                      "ceiling_M_per_s_2_cores": round(dgemm["2"] * 1e3 / r["flops"], 1)}
                rows.append(r)
                print(json.dumps(r), flush=True)
    Path(args.json).write_text(json.dumps({"host_cpu": name, "dgemm_gflops": dgemm,
                                           "runs": RUNS, "durations_s": DURATIONS,
                                           "rows": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()
