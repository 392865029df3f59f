"""Compile time of the simulation kernels with numba's inliner copying as numba does and with one
memo per inlined call (`quadctl._inline_copy`), in the same source tree, taking turns.

Each measurement is a fresh process with a fresh kernel cache running ``quadctl warmup
--controllers KINDS`` (each kind's scalar loop and lane loop, on the paper's plant), with
``QUADCTL_INLINE_MEMO`` set to 0 or 1. Reported: wall time and the process's CPU time (user +
system), whose ratio is the speed-up; the compile is single-threaded, so CPU time is the
steadier of the two on a shared machine.

    python benchmarks/compile_time.py [--kinds fl] [--rounds 1] [--out benchmarks/compile_time.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def one(kinds: str, memo: bool) -> dict:
    """One warm-up from an empty cache; wall and CPU seconds."""
    with tempfile.TemporaryDirectory(prefix="quadctl-compile-") as cache:
        env = dict(os.environ, QUADCTL_CACHE_DIR=cache, QUADCTL_INLINE_MEMO="1" if memo else "0")
        env.pop("NUMBA_CACHE_DIR", None)
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "quadctl.cli", "warmup", "--controllers",
                               kinds], env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["(no message)"])[-1]
        raise SystemExit(f"compile_time: warmup failed ({'memo' if memo else 'numba'}): {last}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"memo": memo, "wall_s": round(wall, 2), "cpu_s": round(cpu, 2)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kinds", default="fl", help="controller kinds to warm up (default fl)")
    ap.add_argument("--rounds", type=int, default=1, help="rounds of (numba's copy, one memo)")
    ap.add_argument("--out", type=Path, default=HERE / "compile_time.json")
    args = ap.parse_args(argv)
    if args.rounds < 1:
        ap.error(f"--rounds {args.rounds}: must be at least 1")
    runs = []
    for r in range(args.rounds):
        for memo in ((False, True) if r % 2 == 0 else (True, False)):
            runs.append(one(args.kinds, memo) | {"round": r})
            print(json.dumps(runs[-1]), flush=True)

    def best(memo, key):
        return min(x[key] for x in runs if x["memo"] == memo)

    summary = {
        "kinds": args.kinds,
        "cpu": platform.processor() or platform.machine(),
        "best_cpu_s": {"numba_copy": best(False, "cpu_s"), "one_memo": best(True, "cpu_s")},
        "best_wall_s": {"numba_copy": best(False, "wall_s"), "one_memo": best(True, "wall_s")},
    }
    summary["cpu_ratio"] = round(summary["best_cpu_s"]["numba_copy"]
                                 / summary["best_cpu_s"]["one_memo"], 2)
    print(json.dumps(summary, indent=1))
    args.out.write_text(json.dumps({"summary": summary, "runs": runs}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
