"""One run's scalar loop in source trees side by side: ``python benchmarks/simulate_ab.py --tree
OLD=path/to/old/src --tree NEW=src``.

For each scenario, one fresh process per tree (the tree first on PYTHONPATH) flies the run of
seed 0 ``--repeats`` times in two ways: `quadctl.simulate` (the record of every control step
into new arrays, the `Result` built) and the compiled loop alone unrecorded
(`quadctl.sim.engine.run_kernel` with ``record=False``, the kernel's inputs made once before),
the kernels compiled or loaded first and not counted. The trees take turns, scenario by
scenario and round by round, so that they see the same load on a shared machine. Prints the
best process CPU ns per control step of each way and tree, and the ratios between the first
and the last tree; ``--json PATH`` also writes them.
"""

from __future__ import annotations

import argparse
import json

from _ab import best_table, in_turns, parse_trees

CHILD = r"""
import json, resource, sys
import numpy as np
import quadctl
from quadctl.sim import kernel
from quadctl.sim.engine import kernel_inputs, run_kernel
name, repeats = sys.argv[1], int(sys.argv[2])
sc = quadctl.load_scenario(name)
ki = kernel_inputs(sc)


def cpu():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def bare():
    return run_kernel(ki, 0, record=False, metrics=np.zeros(kernel.N_METRICS),
                      final_x=np.full(12, np.nan), final_u=np.full(4, np.nan),
                      final_int=np.full(max(ki.n_int, 1), np.nan))


bare()
quadctl.simulate(sc, seed=0)
out = []
for _ in range(repeats):
    t = cpu()
    _, rows = bare()
    t_bare = cpu() - t
    t = cpu()
    quadctl.simulate(sc, seed=0)
    t_sim = cpu() - t
    out.append({"simulate_ns": t_sim / rows * 1e9, "unrecorded_ns": t_bare / rows * 1e9})
print(json.dumps({"version": quadctl.__version__, "runs": out}))
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", action="append", required=True, metavar="LABEL=SRC")
    ap.add_argument("--scenario", action="append", metavar="NAME")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", metavar="PATH")
    args = ap.parse_args()
    trees = parse_trees(ap, args.tree)
    scenarios = args.scenario or ["paper-asmc-noise", "paper-fl-noise", "paper-smc-noise",
                                  "paper-asmc"]
    got, versions = in_turns(
        "simulate_ab", CHILD, trees, scenarios, args.rounds,
        lambda s: [s, str(args.repeats)],
        lambda runs: [(round(x["simulate_ns"]), round(x["unrecorded_ns"])) for x in runs])
    rows = [{"scenario": s, "ns_per_control_step": best, "ratio": ratio}
            for s, best, ratio in best_table(
                got, trees, scenarios,
                {"simulate_ns": "simulate ns", "unrecorded_ns": "unrecorded ns"}, "scenario")]
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"repeats": args.repeats, "rounds": args.rounds, "versions": versions,
                       "scenarios": rows,
                       "raw": {f"{s}/{lb}": v for (s, lb), v in got.items()}}, f, indent=1)


if __name__ == "__main__":
    main()
