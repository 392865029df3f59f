"""Source trees side by side, for the A/B benchmarks (batch_ab.py, envs_ab.py, simulate_ab.py,
env_reset_ab.py).

Each measurement is a fresh Python process running a benchmark's child script with one source
tree first on PYTHONPATH; the trees take turns, case by case and round by round, so that they
see the same load on a shared machine. The child prints one JSON line last:
``{"version": ..., "runs": [...]}``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys


def parse_trees(parser, specs: list[str]) -> list[tuple[str, str]]:
    """(label, source directory) of each ``--tree LABEL=SRC``; a malformed one is refused by
    `parser` in one line."""
    trees = []
    for spec in specs:
        label, sep, src = spec.partition("=")
        if not sep or not label or not os.path.isdir(src):
            parser.error(f"--tree {spec!r}: expected LABEL=SRC with SRC a directory")
        trees.append((label, os.path.abspath(src)))
    return trees


def in_turns(name: str, child: str, trees, cases, rounds: int, argv_of, show):
    """Run `child` for each case, `rounds` times each tree in turn; returns ({(case, label):
    runs}, {label: quadctl version}). ``argv_of(case)`` are the child's arguments; ``show(runs)``
    what is printed of one process's runs. A failing child ends the benchmark in one line."""
    got = {(c, label): [] for c in cases for label, _ in trees}
    versions = {}
    for c in cases:
        for _ in range(rounds):
            for label, src in trees:
                env = dict(os.environ, PYTHONPATH=src)
                res = subprocess.run([sys.executable, "-c", child, *argv_of(c)], env=env,
                                     capture_output=True, text=True)
                if res.returncode != 0:
                    last = (res.stderr.strip().splitlines() or ["(no message)"])[-1]
                    sys.exit(f"{name}: tree {label} ({src}), case {c}: {last}")
                r = json.loads(res.stdout.strip().splitlines()[-1])
                versions[label] = r["version"]
                got[(c, label)] += r["runs"]
                print(c, label, show(r["runs"]), flush=True)
    return got, versions


def best_table(got, trees, cases, keys: dict[str, str], what: str, digits: int = 0):
    """Print a Markdown table of the best (smallest) value of each of `keys` per case and tree,
    and the first tree's over the last tree's; returns [(case, {label: {key: best}}, {key:
    ratio})]. `keys` maps each run's key to its column name, `what` names the case column."""
    base, last = trees[0][0], trees[-1][0]
    names = " / ".join(keys.values())
    print(f"\n| {what} | {' | '.join(f'{lb} {names}' for lb, _ in trees)} | "
          f"{' | '.join(f'{n} ratio' for n in keys.values())} |")
    print("|---" * (len(trees) + len(keys) + 1) + "|")
    out = []
    for c in cases:
        best = {lb: {k: min(x[k] for x in got[(c, lb)]) for k in keys} for lb, _ in trees}
        ratio = {k: best[base][k] / best[last][k] for k in keys}
        cells = " | ".join(" / ".join(f"{best[lb][k]:.{digits}f}" for k in keys)
                           for lb, _ in trees)
        print(f"| {c} | {cells} | {' | '.join(f'{ratio[k]:.2f}' for k in keys)} |")
        out.append((c, best, ratio))
    return out
