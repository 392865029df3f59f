"""`quadctl reproduce`: run every scenario of the paper's study and evaluate its claims.

Noise-free scenarios are deterministic and run once; scenarios with sensor noise run for seeds
0 .. n_seeds - 1. The first seed's full Result is kept for the figures; the others keep their
summaries only (the numbers of summary.json), which is all the claims read.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from collections.abc import Callable

from quadctl.analysis.claims import DERIVED_SCENARIOS, required_scenarios
from quadctl.experiments.loader import load_scenario
from quadctl.sim.engine import simulate

# Scenarios shown in the report beyond those the claims need.
EXTRA_SCENARIOS = ("paper-fl-noise",)
# The control-rate study (SPEC 5): ASMC under noise at these rates, and at 100 Hz these filters.
RATE_STUDY_HZ = (1000.0, 500.0, 250.0, 200.0, 100.0)
FILTER_STUDY_TAU = (0.01, 0.02, 0.05, 0.1, 0.2, "raw")


@dataclass
class Study:
    """All runs of a reproduction: summaries per scenario, and the first seed's Result."""

    n_seeds: int
    summaries: dict = field(default_factory=dict)   # name -> [summary dict per seed]
    results: dict = field(default_factory=dict)     # name -> Result of the first seed
    scenarios: dict = field(default_factory=dict)   # name -> Scenario
    rate_study: list = field(default_factory=list)   # rows of the control-rate study
    filter_study: list = field(default_factory=list)  # rows of the 100 Hz filter study


def _scenario(name: str):
    if name in DERIVED_SCENARIOS:
        base, over = DERIVED_SCENARIOS[name]
        return load_scenario(base, {**over, "name": name})
    return load_scenario(name)


def study_scenarios() -> list[str]:
    names = required_scenarios()
    return names + [n for n in EXTRA_SCENARIOS if n not in names]


def _seeds(scenario, n_seeds: int) -> range:
    return range(n_seeds) if scenario.sensor.noisy else range(1)


def _mean_summary(name, scenario, n_seeds, extra) -> dict:
    import numpy as np

    rows = [simulate(scenario, seed=s).summary() for s in _seeds(scenario, n_seeds)]
    keys = ("final_position_error_m", "max_tilt_deg_after_5s", "u1_rms_minus_g")
    out = {"label": name, **extra,
           "completed": sum(r["status"] == "completed" for r in rows), "runs": len(rows)}
    for k in keys:
        vals = np.array([np.nan if r["metrics"][k] is None else r["metrics"][k] for r in rows])
        out[k] = float(np.nanmean(vals)) if np.isfinite(vals).any() else float("nan")
    return out


def run_study(n_seeds: int = 5, progress: Callable[[int, int, str], None] | None = None) -> Study:
    """Run the whole study. `progress(done, total, what)` is called before each scenario."""
    if n_seeds < 1:
        raise ValueError(f"n_seeds = {n_seeds}: must be at least 1")
    study = Study(n_seeds=n_seeds)
    names = study_scenarios()
    total = len(names) + len(RATE_STUDY_HZ) + len(FILTER_STUDY_TAU)
    done = 0
    for name in names:
        sc = _scenario(name)
        seeds = _seeds(sc, n_seeds)
        if progress:
            progress(done, total, f"{name} ({len(seeds)} seed{'s' if len(seeds) > 1 else ''})")
        study.scenarios[name] = sc
        study.summaries[name] = []
        for s in seeds:
            r = simulate(sc, seed=s)
            study.summaries[name].append(r.summary())
            if s == seeds[0]:
                study.results[name] = r
        done += 1
    base = "paper-asmc-noise"
    for hz in RATE_STUDY_HZ:
        if progress:
            progress(done, total, f"control-rate study: {base} at {hz:g} Hz")
        sc = load_scenario(base, {"sim.control_rate_hz": hz})
        study.rate_study.append(_mean_summary(f"{hz:g} Hz", sc, n_seeds, {"rate_hz": hz}))
        done += 1
    for tau in FILTER_STUDY_TAU:
        if progress:
            progress(done, total, f"filter study at 100 Hz: tau_v = {tau}")
        over = {"sensor.rates": "raw"} if tau == "raw" else {"sensor.tau_v": tau}
        sc = load_scenario("paper-asmc-noise-100hz", over)
        label = "raw difference" if tau == "raw" else f"tau_v = {tau:g} s"
        study.filter_study.append(_mean_summary(label, sc, n_seeds, {"tau_v": str(tau)}))
        done += 1
    if progress:
        progress(done, total, "done")
    return study
