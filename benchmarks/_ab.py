"""Source trees side by side, for the A/B benchmarks (batch_ab.py, envs_ab.py).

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
