"""Batch throughput of source trees side by side: ``python benchmarks/batch_ab.py --tree
OLD=path/to/old/src --tree NEW=src``.

For each scenario, one fresh process per tree (the tree first on PYTHONPATH) runs
`run_batch` of ``--runs`` runs of ``--duration`` s on ``--threads`` threads (the kernels
compiled or loaded first, not counted) ``--repeats`` times; the trees take turns, scenario by
scenario and round by round, so that they see the same load on a shared machine. Prints the
best CPU ns per vehicle-step and wall M vehicle-steps/s of each, and their ratio; ``--json
PATH`` also writes them. The CPU time is the calling thread's on one thread (the batch's
compiled runs alone: OpenBLAS's threads spinning beside them are not counted), the process's
on more.
"""

from __future__ import annotations

import argparse
import json

from _ab import in_turns, parse_trees

CHILD = r"""
import json, sys, time
import quadctl
from quadctl.sim.batch import run_batch
name, runs, duration, threads, repeats = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), \
    int(sys.argv[4]), int(sys.argv[5])
sc = quadctl.load_scenario(name, {"sim.duration": duration})
run_batch(sc, range(64), threads=threads)
out = []
for _ in range(repeats):
    w, c, t = time.perf_counter(), time.process_time(), time.thread_time()
    b = run_batch(sc, range(runs), threads=threads)
    w, c, t = time.perf_counter() - w, time.process_time() - c, time.thread_time() - t
    steps = int(((b.rows - 1).clip(min=0) * sc.sim.substeps).sum())
    out.append({"cpu_ns": c / steps * 1e9, "thread_cpu_ns": t / steps * 1e9 if threads == 1
                else None, "Msteps_s": steps / w / 1e6})
print(json.dumps({"version": quadctl.__version__, "runs": out}))
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", action="append", required=True, metavar="LABEL=SRC")
    ap.add_argument("--scenario", action="append", metavar="NAME")
    ap.add_argument("--runs", type=int, default=256)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--json", metavar="PATH")
    args = ap.parse_args()
    trees = parse_trees(ap, args.tree)
    scenarios = args.scenario or ["paper-fl-noise", "paper-fl", "paper-asmc-noise"]
    got, versions = in_turns(
        "batch_ab", CHILD, trees, scenarios, args.rounds,
        lambda s: [s, str(args.runs), str(args.duration), str(args.threads), str(args.repeats)],
        lambda runs: [round(x["thread_cpu_ns"] or x["cpu_ns"], 1) for x in runs])
    rows = []
    base = trees[0][0]
    print(f"\n| scenario | {' | '.join(f'{lb} CPU ns/step' for lb, _ in trees)} | "
          f"{' | '.join(f'{lb} wall M/s' for lb, _ in trees)} | ratio |")
    print("|---" * (2 * len(trees) + 2) + "|")
    for s in scenarios:
        key = "thread_cpu_ns" if args.threads == 1 else "cpu_ns"
        cpu = {lb: min(x[key] for x in got[(s, lb)]) for lb, _ in trees}
        wall = {lb: max(x["Msteps_s"] for x in got[(s, lb)]) for lb, _ in trees}
        ratio = cpu[base] / cpu[trees[-1][0]]
        rows.append({"scenario": s, "cpu_ns_per_step": cpu, "wall_Msteps_s": wall,
                     "cpu": "thread" if args.threads == 1 else "process",
                     "all_cpu_ns": {lb: [round(x[key], 1) for x in got[(s, lb)]]
                                    for lb, _ in trees},
                     "all_process_cpu_ns": {lb: [round(x["cpu_ns"], 1) for x in got[(s, lb)]]
                                            for lb, _ in trees},
                     f"{base}_over_{trees[-1][0]}": ratio})
        print(f"| {s} | {' | '.join(f'{cpu[lb]:.1f}' for lb, _ in trees)} | "
              f"{' | '.join(f'{wall[lb]:.2f}' for lb, _ in trees)} | {ratio:.2f} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"versions": versions, "runs": args.runs, "duration_s": args.duration,
                       "threads": args.threads, "rows": rows}, f, indent=1)
            f.write("\n")


if __name__ == "__main__":
    main()
