"""Cost of starting the vector environment's episodes in source trees side by side:
``python benchmarks/env_reset_ab.py --tree OLD=path/to/old/src --tree NEW=src``.

One fresh process per tree (the tree first on PYTHONPATH) builds a `QuadrotorVectorEnv` of
``--envs`` environments of a scenario on one thread and, ``--repeats`` times, prepares every row
(`_Core.prepare`: the row's Generators, their addresses and its start state) and then resets
the whole vector (`reset(seed=0)`: the same plus the compiled start of every row); the trees take
turns round by round. Two numbers per tree, the best of all repeats of the calling thread's CPU
time: us per prepared row and ms per vector reset. ``--json PATH`` also writes them.
"""

from __future__ import annotations

import argparse
import json

from _ab import best_table, in_turns, parse_trees

CHILD = r"""
import json, sys, time
import numpy as np
import quadctl
import quadctl.envs as qe
scenario, n, repeats = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
vec = qe.QuadrotorVectorEnv(n, scenario, threads=1)
core = vec._core
bounds = np.zeros(12)
vec.reset(seed=0)
out = []
for _ in range(repeats):
    t = time.thread_time()
    for i in range(n):
        core.prepare(i, 1000 + i, bounds)
    t_prep = time.thread_time() - t
    t = time.thread_time()
    vec.reset(seed=0)
    t_reset = time.thread_time() - t
    out.append({"prepare_us_per_row": t_prep / n * 1e6, "reset_ms": t_reset * 1e3})
print(json.dumps({"version": quadctl.__version__, "runs": out}))
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", action="append", required=True, metavar="LABEL=SRC")
    ap.add_argument("--scenario", action="append", metavar="NAME")
    ap.add_argument("--envs", type=int, default=1024)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--json", metavar="PATH")
    args = ap.parse_args()
    trees = parse_trees(ap, args.tree)
    cases = args.scenario or ["paper-asmc-noise"]
    got, versions = in_turns(
        "env_reset_ab", CHILD, trees, cases, args.rounds,
        lambda c: [c, str(args.envs), str(args.repeats)],
        lambda runs: [(round(x["prepare_us_per_row"], 1), round(x["reset_ms"], 1))
                      for x in runs])
    rows = []
    for c, best, ratio in best_table(
            got, trees, cases, {"prepare_us_per_row": "prepare us", "reset_ms": "reset ms"},
            "scenario", digits=1):
        rows.append({"scenario": c,
                     "prepare_us_per_row": {lb: v["prepare_us_per_row"] for lb, v in best.items()},
                     "reset_ms": {lb: v["reset_ms"] for lb, v in best.items()},
                     "prepare_ratio": ratio["prepare_us_per_row"],
                     "reset_ratio": ratio["reset_ms"]})
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"envs": args.envs, "versions": versions, "cases": rows,
                       "raw": {f"{c}/{lb}": v for (c, lb), v in got.items()}}, f, indent=1)


if __name__ == "__main__":
    main()
