"""The main commands end to end, as a user runs them: ``python benchmarks/pipeline.py``.

Every number is the wall time of a fresh process (start-up, runs, files, figures), the best of
``--repeat`` runs, with the numba kernels already compiled (a warm-up run of each command comes
first and is not counted); ``cpu_s`` is its CPU time (user and system, worker processes
included), which a machine shared with other work inflates less than the wall time. What it
measures (issue #14, "the main commands in seconds"):

- ``quadctl --help``: start-up alone;
- ``quadctl sweep paper-asmc-noise --runs 1000``: 1000 noisy 45 s missions, Parquet and CSV
  tables, summary, histograms;
- short missions, ``--runs 20000 --set sim.duration=5``: the kernel alone (`run_batch` on the
  same runs, in a fresh process) against the whole sweep (`run_sweep` without figures, as
  benchmarks/run.py measures it), in vehicle-steps per second, and the sweep's peak memory;
- ``quadctl reproduce``: the paper's whole study and its report into a new directory
  ("cold": every figure drawn), and again into the same one ("warm": unchanged figures are
  copied from the report being replaced).

``--tree LABEL=SRC`` (repeatable) measures the quadctl source tree SRC (put first on
PYTHONPATH) under the name LABEL, e.g. a checkout before and after a change; the trees are
measured in turn within every repeat, so that they see the same load on a shared machine.
Without it, the installed quadctl is measured. ``--quick`` runs smaller versions of each
command (a smoke test); ``--only NAME,...`` selects measurements (help, sweep, short,
reproduce); ``--json PATH`` also writes the numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CLI = "import sys; from quadctl.cli import main; sys.exit(main())"

# The batch kernel alone: `run_batch` of runs x duration s of a scenario (paper-asmc-noise by
# default) on a number of threads (default: all), its kernels loaded first by a batch of 64
# runs: two lane groups (a batch below `batch.MIN_GROUP` runs takes only the scalar loop, and
# the lane loop would be loaded from the cache inside the timed batch).
KERNEL = """
import json, sys, time
import quadctl
from quadctl.sim.batch import run_batch
runs, duration = int(sys.argv[1]), float(sys.argv[2])
name = sys.argv[3] if len(sys.argv) > 3 else "paper-asmc-noise"
threads = int(sys.argv[4]) if len(sys.argv) > 4 else None
sc = quadctl.load_scenario(name, {"sim.duration": duration})
run_batch(sc, range(64), threads=threads)
t0 = time.perf_counter()
b = run_batch(sc, range(runs), threads=threads)
wall = time.perf_counter() - t0
steps = int(((b.rows - 1).clip(min=0) * sc.sim.substeps).sum())
print(json.dumps({"wall_s": wall, "steps": steps, "Msteps_s": steps / wall / 1e6}))
"""

SWEEP = """
import json, resource, sys, tempfile, time
from pathlib import Path
from quadctl.experiments.sweep import plan_sweep, run_sweep
runs, duration = int(sys.argv[1]), float(sys.argv[2])
plan = plan_sweep("paper-asmc-noise", runs, sets={"sim.duration": duration})
with tempfile.TemporaryDirectory() as tmp:
    t0 = time.perf_counter()
    res = run_sweep(plan, Path(tmp) / "s", progress=False, figures=False)
    wall = time.perf_counter() - t0
steps = int(round((res.table["t_end"].to_numpy() / 1e-3).sum()))
print(json.dumps({"wall_s": wall, "steps": steps,
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def _env(src: str | None, cache: Path | None = None) -> dict:
    env = dict(os.environ)
    if src:
        env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH")
                                   else "")
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = str(cache)
    return env


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _timed(cmd, env, cwd) -> tuple[float, float]:
    """Wall time and CPU time (user + system, with the processes it waited for) of `cmd`."""
    c0, t0 = _children_cpu(), time.perf_counter()
    subprocess.run(cmd, env=env, cwd=cwd, check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.PIPE)
    return time.perf_counter() - t0, _children_cpu() - c0


def _json(code, args, env, cwd) -> dict:
    out = subprocess.run([sys.executable, "-c", code, *map(str, args)], env=env, cwd=cwd,
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def measurements(quick: bool) -> dict:
    """name -> (label, function(env, work_dir) -> {field: value}), in report order."""
    sweep_runs = 100 if quick else 1000
    short_runs, short_s = (2000, 2.0) if quick else (20000, 5.0)
    seeds = 2 if quick else 5
    py = [sys.executable, "-c", CLI]

    def help_(env, d):
        wall, cpu = _timed(py + ["--help"], env, d)
        return {"wall_s": wall, "cpu_s": cpu}

    def sweep(env, d):
        out = d / "sweep"
        shutil.rmtree(out, ignore_errors=True)
        wall, cpu = _timed(py + ["sweep", "paper-asmc-noise", "--runs", str(sweep_runs),
                                 "--out", str(out), "-q"], env, d)
        return {"wall_s": wall, "cpu_s": cpu}

    def short(env, d):
        k = _json(KERNEL, [short_runs, short_s], env, d)
        s = _json(SWEEP, [short_runs, short_s], env, d)
        return {"kernel_Msteps_s": k["steps"] / k["wall_s"] / 1e6,
                "sweep_Msteps_s": s["steps"] / s["wall_s"] / 1e6,
                "sweep_over_kernel": (s["steps"] / s["wall_s"]) / (k["steps"] / k["wall_s"]),
                "kernel_wall_s": k["wall_s"], "sweep_wall_s": s["wall_s"],
                "peak_rss_mb": s["peak_rss_mb"]}

    def reproduce(env, d):
        out = d / "report"
        shutil.rmtree(out, ignore_errors=True)
        cmd = py + ["reproduce", "--out", str(out), "--seeds", str(seeds)]
        cold, cold_cpu = _timed(cmd, env, d)
        warm, warm_cpu = _timed(cmd, env, d)
        return {"cold_wall_s": cold, "warm_wall_s": warm, "cold_cpu_s": cold_cpu,
                "warm_cpu_s": warm_cpu}

    return {
        "help": ("quadctl --help", help_),
        "sweep": (f"quadctl sweep paper-asmc-noise --runs {sweep_runs}", sweep),
        "short": (f"sweep of {short_runs} x {short_s:g} s vs the kernel", short),
        "reproduce": (f"quadctl reproduce --seeds {seeds}", reproduce),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--tree", action="append", default=[], metavar="LABEL=SRC")
    ap.add_argument("--only", default=None, metavar="NAME,...")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--numba-cache-root", type=Path, default=None, metavar="DIR",
                    help="compiled kernels of tree LABEL in DIR/LABEL (trees whose sources "
                         "differ only outside the kernels then share nothing and evict "
                         "nothing)")
    args = ap.parse_args(argv)
    trees = [tuple(t.split("=", 1)) for t in args.tree] or [("installed", None)]
    root = args.numba_cache_root
    envs = {label: _env(src, None if root is None else root / label) for label, src in trees}
    todo = measurements(args.quick)
    if args.only:
        todo = {k: v for k, v in todo.items() if k in args.only.split(",")}
    results: dict = {name: {label: [] for label, _ in trees} for name in todo}
    warm = measurements(quick=True)
    with tempfile.TemporaryDirectory() as tmp:
        for label in envs:      # warm-up, small: compile (or load) every kernel the runs use
            d = Path(tmp) / label
            d.mkdir()
            for name in todo:
                print(f"warm-up {label}: {name}", file=sys.stderr, flush=True)
                warm[name][1](envs[label], d)
        for r in range(args.repeat):
            for name, (_, fn) in todo.items():
                for label in envs:
                    got = fn(envs[label], Path(tmp) / label)
                    results[name][label].append(got)
                    print(f"[{r + 1}/{args.repeat}] {name} {label}: "
                          + ", ".join(f"{k} {v:.3g}" for k, v in got.items()),
                          file=sys.stderr, flush=True)
    print(report(todo, trees, results, args.repeat))
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    return 0


def _best(rows: list, field: str) -> float:
    """Fastest wall, highest throughput, largest peak memory over the repeats."""
    vals = [r[field] for r in rows]
    return max(vals) if field.endswith(("Msteps_s", "rss_mb")) else min(vals)


def report(todo, trees, results, repeat) -> str:
    labels = [label for label, _ in trees]
    lines = [f"best of {repeat} runs of each (fastest wall time, highest throughput; the "
             "largest peak memory)", "",
             "| command | measure | " + " | ".join(labels) + " |",
             "|---|---|" + "---|" * len(labels)]
    for name, (title, _) in todo.items():
        fields = [f for f in results[name][labels[0]][0] if f != "sweep_over_kernel"]
        best = {label: {f: _best(results[name][label], f) for f in fields} for label in labels}
        if name == "short":
            fields.append("sweep_over_kernel")
            for b in best.values():
                b["sweep_over_kernel"] = b["sweep_Msteps_s"] / b["kernel_Msteps_s"]
        for f in fields:
            lines.append(f"| {title} | {f} | "
                         + " | ".join(f"{best[label][f]:.2f}" for label in labels) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
