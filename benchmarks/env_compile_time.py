"""Compile time of the Gymnasium environment's step (`quadctl.envs.kernel.env_step`, with
`env_reset`) from an empty kernel cache, source trees side by side.

Each measurement is a fresh process with an empty kernel cache of its own that builds the
environment's core (`quadctl.envs.env._Core` of paper-asmc-noise for 2 environments, which
compiles `env_reset` and `env_step` for the plant and the action mode), for one case:
``paper:u`` (the paper's plant, action "u") or ``rigid-body:rotor`` (the Crazyflie rigid body,
action "rotor"). The trees of one case and round run at the same time, one process each
(numba compiles in one thread: with two trees on two cores each has a core, under the same
load); the order of the trees alternates from round to round. Reported: wall time and the
process's CPU time (user + system); the ratio of CPU times is the gain.

    python benchmarks/env_compile_time.py --tree 0.7.4=../b074/src --tree 0.7.5=src \\
        [--cases paper:u,rigid-body:rotor] [--rounds 1] [--out benchmarks/env_compile_time.json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _ab import parse_trees  # noqa: E402

HERE = Path(__file__).resolve().parent
CASES = ("paper:u", "rigid-body:rotor")
RIGID = {"plant.kind": "rigid-body", "plant.preset": "crazyflie", "plant.ground_effect": False}

CHILD = """
import json, resource, sys, time
plant, action, rigid = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
t0 = time.perf_counter()
import quadctl
from quadctl.envs.env import _Core
_Core("paper-asmc-noise", 2, action=action, overrides=rigid if plant == "rigid-body" else None)
ru = resource.getrusage(resource.RUSAGE_SELF)
print(json.dumps({"version": quadctl.__version__, "wall_s": round(time.perf_counter() - t0, 2),
                  "cpu_s": round(ru.ru_utime + ru.ru_stime, 2)}))
"""


def side_by_side(case: str, trees) -> dict:
    """One compile of `case` per tree, all at once, each in a fresh process and cache."""
    plant, action = case.split(":")
    procs = []
    with tempfile.TemporaryDirectory(prefix="quadctl-envc-") as tmp:
        for label, src in trees:
            env = dict(os.environ, PYTHONPATH=src, QUADCTL_CACHE_DIR=os.path.join(tmp, label))
            env.pop("NUMBA_CACHE_DIR", None)
            procs.append((label, subprocess.Popen(
                [sys.executable, "-c", CHILD, plant, action, json.dumps(RIGID)], env=env,
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)))
        out = {}
        for label, p in procs:
            stdout, stderr = p.communicate()
            if p.returncode != 0:
                last = (stderr.strip().splitlines() or ["(no message)"])[-1]
                sys.exit(f"env_compile_time: tree {label}, case {case}: {last}")
            out[label] = json.loads(stdout.strip().splitlines()[-1])
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", action="append", default=[], metavar="LABEL=SRC",
                    help="a quadctl source tree to measure (repeatable; default: the installed "
                         "quadctl)")
    ap.add_argument("--cases", default=",".join(CASES),
                    help=f"comma-separated PLANT:ACTION cases, of {', '.join(CASES)}")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--out", type=Path, default=HERE / "env_compile_time.json")
    args = ap.parse_args(argv)
    trees = parse_trees(ap, args.tree) or [("installed", "")]
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    for c in cases:
        if c not in CASES:
            ap.error(f"--cases: unknown case {c!r}; allowed: {', '.join(CASES)}")
    if args.rounds < 1:
        ap.error(f"--rounds {args.rounds}: must be at least 1")
    runs = []
    t0 = time.perf_counter()
    for r in range(args.rounds):
        order = trees if r % 2 == 0 else trees[::-1]
        for c in cases:
            for label, res in side_by_side(c, order).items():
                runs.append({"case": c, "tree": label, "round": r} | res)
                print(json.dumps(runs[-1]), flush=True)
    summary = {}
    for c in cases:
        best = {label: min(x["cpu_s"] for x in runs if x["case"] == c and x["tree"] == label)
                for label, _ in trees}
        summary[c] = {"best_cpu_s": best}
        if len(trees) > 1:
            first = trees[0][0]
            summary[c]["cpu_ratio_to_" + first] = {
                label: round(best[first] / best[label], 2) for label, _ in trees[1:]}
    print(json.dumps(summary, indent=1))
    args.out.write_text(json.dumps({"summary": summary, "runs": runs,
                                    "elapsed_s": round(time.perf_counter() - t0, 1)},
                                   indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
