"""`quadctl reproduce`: run every scenario of the paper's study and evaluate its claims.

Noise-free scenarios are deterministic and run once; scenarios with sensor noise run for seeds
0 .. n_seeds - 1. Every scenario is a named one (`quadctl scenarios`), so each run of the report
can be rerun alone with `quadctl simulate NAME --seed S` (`rerun_command`). The first seed's full
Result is kept for the figures; every run keeps its summary (`run_summary`: the numbers of
summary.json and the metrics of its recorded time series), which is all the claims read.

The runs are independent, so they are shared out to worker processes, one per core, forked
from this one (each run's own seed fixes its noise: the study is the same as run one by one);
where forking is not safe (`quadctl.plotting.render.fork_map`) they run one after the other
here.
"""

from __future__ import annotations

import shlex
from collections.abc import Callable
from dataclasses import dataclass, field

from quadctl._blas import one_blas_thread
from quadctl.analysis.claims import required_scenarios
from quadctl.analysis.metrics import series_metrics
from quadctl.experiments.loader import load_scenario
from quadctl.plotting.render import fork_map
from quadctl.sim.batch import run_batch
from quadctl.sim.engine import simulate

# Scenarios shown in the report beyond those the claims need.
EXTRA_SCENARIOS = ("paper-fl-noise",)
# The control-rate study (docs/choices.md, "rates"): ASMC under noise at these rates, and at
# 100 Hz these rate filters.
RATE_STUDY_HZ = (1000.0, 500.0, 250.0, 200.0, 100.0)
FILTER_STUDY_TAU = (0.01, 0.02, 0.05, 0.1, 0.2, "raw")
RATE_STUDY_BASE = "paper-asmc-noise"
FILTER_STUDY_BASE = "paper-asmc-noise-100hz"


@dataclass
class Study:
    """All runs of a reproduction: summaries per scenario, and the first seed's Result."""

    n_seeds: int
    summaries: dict = field(default_factory=dict)   # name -> [run_summary per seed]
    results: dict = field(default_factory=dict)     # name -> Result of the first seed
    scenarios: dict = field(default_factory=dict)   # name -> Scenario
    rate_study: list = field(default_factory=list)   # rows of the control-rate study
    filter_study: list = field(default_factory=list)  # rows of the 100 Hz filter study
    league: object = None     # `quadctl.experiments.compare.League` of the paper's and baselines


def run_summary(result) -> dict:
    """`result.summary()` with the metrics of its recorded time series under "series"
    (`quadctl.analysis.metrics.series_metrics`): what the claims read of one run."""
    out = result.summary()
    out["series"] = series_metrics(result)
    return out


def rerun_command(name: str, overrides: dict | None = None, seed: int | None = None) -> str:
    """The `quadctl simulate` command that reruns scenario `name` with `overrides` (and `seed`),
    e.g. ``quadctl simulate paper-asmc-noise --set sim.control_rate_hz=500.0 --seed 3``."""
    from quadctl.experiments.vary import toml_literal

    parts = ["quadctl", "simulate", name]
    for key, value in (overrides or {}).items():
        parts += ["--set", f"{key}={toml_literal(value)}"]
    if seed is not None:
        parts += ["--seed", str(int(seed))]
    return " ".join(shlex.quote(p) for p in parts)


def study_scenarios() -> list[str]:
    names = required_scenarios()
    return names + [n for n in EXTRA_SCENARIOS if n not in names]


def _seeds(scenario, n_seeds: int) -> range:
    return range(n_seeds) if scenario.sensor.noisy else range(1)


def _mean_summary(name, scenario, n_seeds, extra, rows) -> dict:
    """The row of the rate or filter study: `rows` are the runs' `Result.summary()`."""
    import numpy as np

    seeds = _seeds(scenario, n_seeds)
    keys = ("final_position_error_m", "max_tilt_deg_after_5s", "u1_rms_minus_g")
    out = {"label": name, **extra, "seeds": list(seeds),
           "completed": sum(r["status"] == "completed" for r in rows), "runs": len(rows)}
    for k in keys:
        vals = np.array([np.nan if r["metrics"][k] is None else r["metrics"][k] for r in rows])
        out[k] = float(np.nanmean(vals)) if np.isfinite(vals).any() else float("nan")
    return out


def run_study(n_seeds: int = 5, progress: Callable[[int, int, str], None] | None = None, *,
              league: bool = True, workers: int | None = None,
              meanwhile: Callable[[], object] | None = None) -> Study:
    """Run the whole study. `progress(done, total, what)` is called before each scenario's runs
    are taken in. `league` adds `quadctl compare`'s league of the paper's controllers and the
    baselines (the report's "Beyond the paper" section). `workers`: processes the runs are
    shared out to (default: the cores available; 1 runs them all in this process).
    `meanwhile()` is called in this process while the workers fly the runs (e.g.
    `quadctl.analysis.report.prepare_report`, as `quadctl reproduce` does)."""
    if n_seeds < 1:
        raise ValueError(f"n_seeds = {n_seeds}: must be at least 1")
    with one_blas_thread():    # no BLAS threads spinning beside the runs (see quadctl._blas)
        return _run_study(n_seeds, progress, league=league, workers=workers,
                          meanwhile=meanwhile)


def _run_study(n_seeds, progress, *, league, workers, meanwhile) -> Study:
    study = Study(n_seeds=n_seeds)
    names = study_scenarios()
    total = len(names) + len(RATE_STUDY_HZ) + len(FILTER_STUDY_TAU)
    # Every run of the study, in report order: (what it is part of, scenario, seed, keep).
    groups = []
    for name in names:
        sc = load_scenario(name)
        seeds = _seeds(sc, n_seeds)
        study.scenarios[name] = sc
        groups.append((f"{name} ({len(seeds)} seed{'s' if len(seeds) > 1 else ''})", sc,
                       seeds, name))
    for hz in RATE_STUDY_HZ:
        over = {"sim.control_rate_hz": hz}
        sc = load_scenario(RATE_STUDY_BASE, over)
        groups.append((f"control-rate study: {RATE_STUDY_BASE} at {hz:g} Hz", sc,
                       _seeds(sc, n_seeds), ("rate", hz, over)))
    for tau in FILTER_STUDY_TAU:
        over = {"sensor.rates": "raw"} if tau == "raw" else {"sensor.tau_v": tau}
        sc = load_scenario(FILTER_STUDY_BASE, over)
        groups.append((f"filter study at 100 Hz: tau_v = {tau}", sc, _seeds(sc, n_seeds),
                       ("filter", tau, over)))
    # The claims' runs one by one (each needs its record, for `run_summary`); the rate and
    # filter studies, which read only the summaries, a batch per group (in lanes).
    runs = []
    for _, sc, seeds, what in groups:
        if isinstance(what, str):
            runs += [(sc, s, True, s == seeds[0]) for s in seeds]
        else:
            runs.append((_BATCH, sc, tuple(seeds)))
    # The league (batches of its own) first, so that it runs beside the study's runs.
    done_runs = fork_map(_run, ([(_LEAGUE, n_seeds)] if league else []) + runs, workers,
                         meanwhile=meanwhile)
    if league:
        study.league = next(done_runs)
    for done, (text, sc, seeds, what) in enumerate(groups):
        if progress:
            progress(done, total, text)
        if isinstance(what, str):
            rows = [next(done_runs) for _ in seeds]
            study.summaries[what] = [summary for summary, _ in rows]
            study.results[what] = rows[0][1]
        elif what[0] == "rate":
            _, hz, over = what
            study.rate_study.append(_mean_summary(f"{hz:g} Hz", sc, n_seeds, {
                "rate_hz": hz, "command": rerun_command(RATE_STUDY_BASE, over)},
                next(done_runs)))
        else:
            _, tau, over = what
            label = "raw difference" if tau == "raw" else f"tau_v = {tau:g} s"
            study.filter_study.append(_mean_summary(label, sc, n_seeds, {
                "tau_v": str(tau), "command": rerun_command(FILTER_STUDY_BASE, over)},
                next(done_runs)))
    for _ in done_runs:         # none left: this ends the workers
        pass
    done = total
    if league and progress:
        from quadctl.experiments.compare import DEFAULT_CONTROLLERS

        progress(done, total, "beyond the paper: the league of " + ", ".join(DEFAULT_CONTROLLERS))
    if progress:
        progress(done, total, "done")
    return study


_LEAGUE = "league"
_BATCH = "batch"


# The kinds whose loops the study's own runs compile (smc shares asmc's loop).
_STUDY_KINDS = ("fl", "asmc", "smc")


def _run_league(n_seeds: int, controllers=None, **plan):
    """The league (`quadctl compare` of `controllers`, default the paper's controllers and the
    baselines; `plan`: more arguments of `plan_compare`), its cells flown in an order that lets
    a first run (an empty kernel cache) compile each loop once: the baselines first, so that
    the other worker, flying the study's runs, has compiled and cached fl's and asmc's loops
    meanwhile and the league loads them.
    Its rows and runs are put back in the plan's order (the cells are independent: each has
    its own seeds, so the order changes no value)."""
    from quadctl.experiments.compare import (
        DEFAULT_CONTROLLERS, League, plan_compare, run_compare,
    )

    cells = plan_compare(controllers or DEFAULT_CONTROLLERS, seeds=n_seeds, **plan)
    order = sorted(range(len(cells)), key=lambda i: cells[i].controller in _STUDY_KINDS)
    flown = run_compare([cells[i] for i in order], progress=False)
    rows = [None] * len(cells)
    for j, i in enumerate(order):
        rows[i] = flown.rows[j]
    keys = [(c.controller, c.condition) for c in cells]
    return League(controllers=list(dict.fromkeys(c.controller for c in cells)),
                  conditions=list(dict.fromkeys(c.condition for c in cells)), rows=rows,
                  runs={k: flown.runs[k] for k in keys})


def _run(item):
    """One run of the study: its `run_summary` and its Result if it is kept for the figures
    (the claims' runs); or the `summary` of each run of a batch (a group of the rate and
    filter studies: `BatchResult.summary`, the same as `Result.summary()` of each run); or the
    league (`quadctl compare` of the paper's controllers and the baselines, as many seeds)."""
    if isinstance(item, tuple) and item[0] == _LEAGUE:
        return _run_league(item[1])
    if isinstance(item, tuple) and item[0] == _BATCH:
        # In this worker's thread: the other worker has the other core.
        _, sc, seeds = item
        batch = run_batch(sc, seeds, parallel=False)
        return [batch.summary(i) for i in range(len(batch))]
    sc, seed, series, keep = item
    r = simulate(sc, seed=seed)
    return (run_summary(r) if series else r.summary()), (r if keep else None)
