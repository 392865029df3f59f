"""Speed of the vector environment's compiled step in source trees side by side:
``python benchmarks/envs_ab.py --tree OLD=path/to/old/src --tree NEW=src``.

For each case (the paper's plant with action "u", the rigid body with action "rotor"), one
fresh process per tree (the tree first on PYTHONPATH) builds a `QuadrotorVectorEnv` of
``--envs`` environments on one thread, starts their episodes and steps them ``--steps`` times
near hover (the kernels compiled or loaded first, not counted), ``--repeats`` times; the trees
take turns, case by case and round by round, so that they see the same load on a shared
machine. Two numbers per tree: the compiled step alone (`_Core.step_rows` over all rows: the
engine's share) and the whole Gymnasium `step` (actions in, observations, rewards, flags and
infos out), both in ns per environment-step (the calling thread's CPU time) and the best of
all repeats; their ratio between the first and the last tree. ``--json PATH`` also writes them.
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
case, n, steps, repeats = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
over = {"sim.duration": 45.0, "mission.start_attitude_deg": [0.0, 0.0, 0.0]}
if case == "rigid-body":
    over |= {"plant.kind": "rigid-body", "plant.preset": "crazyflie",
             "plant.ground_effect": False}
vec = qe.QuadrotorVectorEnv(n, "paper-asmc-noise", overrides=over,
                            action="u" if case == "paper" else "rotor", threads=1)
if case == "paper":
    hover = np.array([9.81, 0.0, 0.0, 0.0])
else:
    v = vec._core.vehicle
    hover = 2.0 * (v.hover_forces - v.f_low) / (v.f_high - v.f_low) - 1.0
rng = np.random.default_rng(0)
a = hover + rng.normal(0.0, 0.01, (n, 4))
vec.reset(seed=0)
core = vec._core
core.A[:] = a
vec.step(a)
core.step_rows(0, n)
out = []
for _ in range(repeats):
    vec.reset(seed=0)
    t = time.thread_time()
    for _ in range(steps):
        core.step_rows(0, n)
    t_kernel = time.thread_time() - t
    vec.reset(seed=0)
    t = time.thread_time()
    for _ in range(steps):
        vec.step(a)
    t_api = time.thread_time() - t
    out.append({"kernel_ns": t_kernel / (n * steps) * 1e9, "api_ns": t_api / (n * steps) * 1e9})
print(json.dumps({"version": quadctl.__version__, "runs": out}))
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", action="append", required=True, metavar="LABEL=SRC")
    ap.add_argument("--case", action="append", choices=["paper", "rigid-body"])
    ap.add_argument("--envs", type=int, default=1024)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--json", metavar="PATH")
    args = ap.parse_args()
    trees = parse_trees(ap, args.tree)
    cases = args.case or ["paper", "rigid-body"]
    got, versions = in_turns(
        "envs_ab", CHILD, trees, cases, args.rounds,
        lambda c: [c, str(args.envs), str(args.steps), str(args.repeats)],
        lambda runs: [(round(x["kernel_ns"]), round(x["api_ns"])) for x in runs])
    rows = []
    for c, best, ratio in best_table(got, trees, cases,
                                     {"kernel_ns": "kernel ns", "api_ns": "API ns"}, "case"):
        rows.append({"case": c,
                     "kernel_ns_per_env_step": {lb: v["kernel_ns"] for lb, v in best.items()},
                     "api_ns_per_env_step": {lb: v["api_ns"] for lb, v in best.items()},
                     "kernel_ratio": ratio["kernel_ns"], "api_ratio": ratio["api_ns"]})
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"envs": args.envs, "steps": args.steps, "versions": versions,
                       "cases": rows, "raw": {f"{c}/{lb}": v for (c, lb), v in got.items()}},
                      f, indent=1)


if __name__ == "__main__":
    main()
