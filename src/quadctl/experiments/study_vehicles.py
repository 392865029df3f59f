"""`quadctl study vehicles`: the paper's question asked again on vehicles that exist.

Every controller flies the paper's mission (section 5 of Lee, Kim & Sastry (2009): start at
(10, 10, 20) m tilted 30 deg, via (20, -10, 10), land at the origin, hold to 45 s; unscaled: its
peak speed of ~4 m/s and accelerations below 2 m/s^2 are within every preset's reach) on each
rigid-body preset (`quadctl.plant.vehicles`), with the controller's model set to that vehicle
and the paper's ground effect (3) on throughout (the landing is the paper's test), under:

``ideal``                   rigid body, motor lag 1 ms (none at the 1 kHz control rate), rotor
                            speed range x100 (no limit in practice), no noise, no wind;
``motors``                  the preset's motor lag and rotor speed range;
``motors+noise``            plus the paper's noise (0.05 m, 0.01 rad), filtered rates;
``motors+noise+wind``       plus light Dryden turbulence (0.5, 0.5, 0.25 m/s);
``motors+noise+wind+mass``  plus a true mass 10 % above the controller's model.

Noisy conditions run over `seeds` seeds on the batch engine. A run succeeds when it completes
and lands within 0.1 m horizontally with 0 <= z <= 0.15 m.

Each controller flies its printed gains (the paper's for fl, asmc, smc; the documented defaults
of the baselines) and, on a vehicle where they fail under ``motors+noise`` and a search found a
set that flies, a retuned set (`RETUNED`, found once by `quadctl.experiments.retune` and written
down here; the column ``gains`` of results.csv says which). Issue #10, section 4: "Where a
controller needs retuning to fly a vehicle at all, report both".
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np

from quadctl.experiments.compare import CompareError
from quadctl.experiments.loader import apply_override, validate_scenario

VEHICLES = ("paper", "hummingbird", "crazyflie")
CONDITIONS = {
    "ideal": "rigid body, motor lag 1 ms, rotor speed range x100, no noise, no wind",
    "motors": "the preset's motor lag and rotor speed range",
    "motors+noise": "plus the paper's noise (0.05 m, 0.01 rad), filtered rates",
    "motors+noise+wind": "plus light Dryden turbulence (0.5, 0.5, 0.25 m/s)",
    "motors+noise+wind+mass": "plus a true mass 10 % above the controller's model",
}
DEFAULT_CONTROLLERS = ("fl", "asmc", "smc", "pid", "lqr", "geometric")
SUCCESS_XY_M = 0.1
SUCCESS_Z_M = (0.0, 0.15)
RESULT_COLUMNS = ("controller", "vehicle", "condition", "runs", "success_rate",
                  "landing_error_p50_m", "landing_error_p95_m", "rms_tracking_error_m",
                  "peak_rotor_speed_frac", "time_at_saturation_frac", "completed", "gains")
GAIN_SETS = ("printed", "retuned")

# --- Retuned gains --------------------------------------------------------------------------
# Found on 2026-12-16 by `python -m quadctl.experiments.retune` (quadctl 0.3.0): for each
# (vehicle, kind), a grid over 2-4 scale factors of the printed gains
# (`quadctl.experiments.retune.SPACES`), flown once in each noise-free condition (ideal,
# motors) and under motors+noise on the search seeds 1000-1011 (disjoint from the study's seeds
# 0..N-1); the best grid point by the number of noise-free conditions it succeeds in, then the
# noisy success rate, then the smaller mean rms tracking error; written down when it succeeds
# in both noise-free conditions and on at least half of the noisy runs, and beats the printed
# gains. The study flies these values and never searches. Each entry holds the controller keys
# that the kind's search space sets (the rest of its keys printed).
RETUNED: dict = {
    "paper": {
        "pid": {"kp_xy": 0.475, "kp_z": 0.5, "kv_xy": 0.9, "kv_z": 2.0, "kiv_xy": 0.1,
                "kiv_z": 0.5, "k_att": [7.5, 7.5, 3.25], "k_rate": [30.0, 30.0, 30.0],
                "ki_rate": [20.0, 20.0, 7.5]},
        "lqr": {"Q": [50.0, 50.0, 150.0, 0.3, 0.3, 0.3, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0],
                "R": [1.0, 100.0, 100.0, 100.0]},
    },
    "hummingbird": {
        "fl": {"Q": [1000000.0, 10.0, 5.0, 1.0], "R": 1.0},
        "asmc": {"filter_omega": 8.0, "k_phi": 2.5, "k_theta": 2.5,
                 "K": [1.0, 1.0, 0.7, 10.0, 10.0, 20.0], "C": [5.0, 5.0, 5.0, 2.0, 2.0, 2.0]},
        "pid": {"kp_xy": 0.95, "kp_z": 1.0, "kv_xy": 1.8, "kv_z": 4.0, "kiv_xy": 0.4,
                "kiv_z": 2.0, "k_att": [15.0, 15.0, 6.5], "k_rate": [15.0, 15.0, 15.0],
                "ki_rate": [5.0, 5.0, 1.875]},
    },
    "crazyflie": {
        "asmc": {"filter_omega": 8.0, "k_phi": 1.0, "k_theta": 1.0,
                 "K": [1.0, 1.0, 0.7, 10.0, 10.0, 20.0], "C": [5.0, 5.0, 5.0, 2.0, 2.0, 2.0]},
        "pid": {"kp_xy": 1.9, "kp_z": 2.0, "kv_xy": 3.6, "kv_z": 8.0, "kiv_xy": 1.6,
                "kiv_z": 8.0, "k_att": [7.5, 7.5, 3.25], "k_rate": [30.0, 30.0, 30.0],
                "ki_rate": [20.0, 20.0, 7.5]},
    },
}
# The search's record of each entry: the grid point (`SPACES[kind].factors` -> value), then
# (noise-free conditions succeeded of 2, success rate on the 12 noisy search runs) of the
# printed gains and of the retuned set.
RETUNED_SEARCH: dict = {
    "paper": {
        "pid": ({"outer": 0.5, "att": 0.5, "rate": 0.5}, (0, 0.0), (2, 1.0)),
        "lqr": ({"pos": 0.01, "att": 1e-4, "r": 100.0}, (0, 0.0), (2, 1.0)),
    },
    "hummingbird": {
        "fl": ({"q": 1e6, "r": 100.0}, (0, 0.0), (2, 1.0)),
        "asmc": ({"wf": 8.0, "outer": 0.5, "att": 2.0, "z": 1.0}, (2, 0.0), (2, 1.0)),
        "pid": ({"outer": 1.0, "att": 1.0, "rate": 0.25}, (2, 4 / 12), (2, 1.0)),
    },
    "crazyflie": {
        "asmc": ({"wf": 8.0, "outer": 0.2, "att": 2.0, "z": 1.0}, (1, 0.0), (2, 10 / 12)),
        "pid": ({"outer": 2.0, "att": 0.5, "rate": 0.5}, (2, 0.0), (2, 1.0)),
    },
}
# The (vehicle, kind) pairs of the default study without a retuned set, and why (the best grid
# point by the criterion, flown on the search runs).
NOT_RETUNED: dict = {
    "paper": {
        "fl": "no grid point lands, with or without noise; under noise the best settles 1.2 m "
              "below the landing point",
        "asmc": "the grid points that land without noise miss by 0.3-1 m horizontally under "
                "it, and the best of those that land under noise misses by 0.34-0.39 m "
                "without it",
        "smc": "no grid point lands under noise: the best settles 0.7 m below and 2-7 m to the "
               "side of the landing point",
        "geometric": "no grid point lands, with or without noise; under noise the best settles "
                     "0.8 m below the landing point",
    },
    "hummingbird": {
        "smc": "no grid point that lands without noise lands under it: the best settles 0.4 m "
               "below the landing point",
        "lqr": "the printed gains succeed in every search run",
        "geometric": "no grid point that lands without noise lands under it: the best settles "
                     "0.14 m below the landing point",
    },
    "crazyflie": {
        "fl": "no grid point that lands without noise survives it (the best diverges within "
              "1.2 s); those that survive hover about 0.2 m up, the ground effect",
        "smc": "no grid point that lands without noise lands under it: the best settles 0.6 m "
               "below the landing point",
        "lqr": "the printed gains succeed in every search run",
        "geometric": "no grid point that lands without noise lands under it: the best settles "
                     "0.15-0.26 m below the landing point",
    },
}
RETUNED_HOW = (
    "Where the printed gains fail in a noise-free condition or under motors+noise, a retuned "
    "set was searched for once (`python -m quadctl.experiments.retune`, 2026-12-16): a coarse "
    "grid over 2-4 scale factors of the printed gains per controller kind, flown once in each "
    "noise-free condition (ideal, motors) and under motors+noise on the seeds 1000-1011 (not "
    "the study's); best by the noise-free conditions it succeeds in, then the noisy success "
    "rate, then the rms tracking error; kept when it lands in both noise-free conditions and "
    "on at least half of the noisy runs. The study flies the values below; docs/vehicles.md "
    "gives the search spaces and why the other controllers are not retuned.")


class Cell(NamedTuple):
    """One (controller, vehicle, condition, gain set) of the study: its scenario and seeds."""

    controller: str
    vehicle: str
    condition: str
    scenario: object
    seeds: tuple
    gains: str = "printed"


@dataclass
class VehicleStudy:
    """The study's rows (dicts with the keys of RESULT_COLUMNS), in the order flown."""

    controllers: list
    vehicles: list
    conditions: list
    rows: list = field(default_factory=list)

    def row(self, controller, vehicle, condition, gains: str = "printed") -> dict | None:
        """The row of a cell, or None if the study has no such cell (e.g. no retuned set)."""
        return next((r for r in self.rows
                     if (r["controller"], r["vehicle"], r["condition"], r["gains"])
                     == (controller, vehicle, condition, gains)), None)


def condition_overrides(condition: str, vehicle) -> dict:
    """Dotted overrides of `condition` on the rigid body `vehicle` (its preset values)."""
    over = {"plant.ground_effect": True}
    if condition == "ideal":
        over.update({"plant.tau_m": 0.001,
                     "plant.rotor_speed_max": 100.0 * vehicle.rotor_speed_max})
        return over
    if condition not in CONDITIONS:
        raise CompareError(f"unknown condition {condition!r}; allowed: {', '.join(CONDITIONS)}")
    if "noise" in condition:
        over.update({"sensor.sigma_position": 0.05, "sensor.sigma_angle": 0.01,
                     "sensor.rates": "filtered"})
    if "wind" in condition:
        over.update({"wind.kind": "dryden", "wind.intensities": [0.5, 0.5, 0.25]})
    if "mass" in condition:
        over["plant.mass"] = 1.1 * vehicle.mass
    return over


def cell_scenario(kind: str, vehicle: str, condition: str, *, controller: dict | None = None,
                  sets: dict | None = None):
    """The scenario of one cell: `kind` on the preset `vehicle` under `condition`.

    `controller` holds controller keys (a retuned set, `RETUNED`) laid over the kind's defaults;
    then the dotted overrides `sets` (the study's --set), then the condition's own."""
    from quadctl.plant.rigid_body_plant import RigidBodyPlant

    data = {"name": f"{kind}-{vehicle}-{condition}".replace(":", "_").replace("/", "_")[-90:],
            "plant": {"kind": "rigid-body", "preset": vehicle},
            "controller": {"kind": kind, **copy.deepcopy(controller or {})}}
    for key, value in (sets or {}).items():
        apply_override(data, key, copy.deepcopy(value))
    for key, value in condition_overrides(condition, RigidBodyPlant(preset=vehicle)).items():
        apply_override(data, key, value)
    return validate_scenario(data, f"controller '{kind}', vehicle '{vehicle}', "
                                   f"condition '{condition}'")


def plan_study(controllers=DEFAULT_CONTROLLERS, vehicles=VEHICLES, conditions=tuple(CONDITIONS),
               seeds: int = 100, sets: dict | None = None, gains=GAIN_SETS) -> list[Cell]:
    """The cells of the study (one-line errors on bad input).

    `gains` names the gain sets flown: "printed" (each kind's defaults: the paper's values for
    fl, asmc, smc, the documented defaults of the baselines) and "retuned" (the set of
    `RETUNED` for the (vehicle, kind), where one exists; no cell where none does)."""
    from quadctl.plant.vehicles import PRESET_NAMES

    if seeds < 1:
        raise CompareError(f"--seeds {seeds}: must be at least 1")
    for v in vehicles:
        if v not in PRESET_NAMES:
            raise CompareError(f"unknown vehicle {v!r}; allowed: {', '.join(PRESET_NAMES)}")
    for c in conditions:
        if c not in CONDITIONS:
            raise CompareError(f"unknown condition {c!r}; allowed: {', '.join(CONDITIONS)}")
    for g in gains:
        if g not in GAIN_SETS:
            raise CompareError(f"unknown gain set {g!r}; allowed: {', '.join(GAIN_SETS)}")
    cells = []
    for kind in controllers:
        for v in vehicles:
            for gain_set in gains:
                over = {} if gain_set == "printed" else RETUNED.get(v, {}).get(kind)
                if over is None:
                    continue
                for cond in conditions:
                    sc = cell_scenario(kind, v, cond, controller=over, sets=sets)
                    cells.append(Cell(sc.controller.name, v, cond, sc,
                                      tuple(range(seeds)) if sc.sensor.noisy else (0,),
                                      gain_set))
    return cells


def run_study(cells, *, progress: bool | None = None, threads: int | None = None
              ) -> VehicleStudy:
    """Fly every cell of `plan_study` on the batch engine; one row per cell."""
    from quadctl.experiments.sweep import _progress
    from quadctl.sim.batch import run_batch

    cells = [c if isinstance(c, Cell) else Cell(*c) for c in cells]
    study = VehicleStudy(controllers=list(dict.fromkeys(c.controller for c in cells)),
                         vehicles=list(dict.fromkeys(c.vehicle for c in cells)),
                         conditions=list(dict.fromkeys(c.condition for c in cells)))
    bar = _progress(sum(len(c.seeds) for c in cells), 0, progress, "study vehicles")
    try:
        for c in cells:
            b = run_batch(c.scenario, c.seeds, threads=threads)
            runs = [{"status": b.status(i), **b.metrics(i)} for i in range(len(c.seeds))]
            study.rows.append(study_row(c.controller, c.vehicle, c.condition, c.scenario, runs,
                                        gains=c.gains))
            bar.update(len(c.seeds))
    finally:
        bar.close()
    return study


def success(run: dict) -> bool:
    """Completed, and landed within 0.1 m horizontally with 0 <= z <= 0.15 m."""
    return (run["status"] == "completed"
            and math.hypot(run["final_x_m"], run["final_y_m"]) <= SUCCESS_XY_M
            and SUCCESS_Z_M[0] <= run["final_z_m"] <= SUCCESS_Z_M[1])


def study_row(controller, vehicle, condition, scenario, runs, *, gains: str = "printed") -> dict:
    """The row of results.csv of one cell from its runs' summaries (`status` and metrics)."""
    done = [r for r in runs if r["status"] == "completed"]
    p = scenario.plant

    def stat(vals, q):
        return float(np.percentile(vals, q)) if vals else None

    land = [r["final_position_error_m"] for r in done]
    rms = [math.sqrt(r["rms_error_x_m"] ** 2 + r["rms_error_y_m"] ** 2 + r["rms_error_z_m"] ** 2)
           for r in done]
    # Peak rotor speed: the largest thrust the chain asked for is k_eta w^2 of its command.
    peak = [math.sqrt(r["max_rotor_force_N"] / p.k_eta) / p.rotor_speed_max for r in done]
    sat = [r["saturated_fraction"] for r in done]
    return {"controller": controller, "vehicle": vehicle, "condition": condition,
            "runs": len(runs), "success_rate": sum(success(r) for r in runs) / len(runs),
            "landing_error_p50_m": stat(land, 50), "landing_error_p95_m": stat(land, 95),
            "rms_tracking_error_m": float(np.mean(rms)) if rms else None,
            "peak_rotor_speed_frac": float(np.mean(peak)) if peak else None,
            "time_at_saturation_frac": float(np.mean(sat)) if sat else None,
            "completed": len(done), "gains": gains}


def _pct(rate) -> str:
    return f"{100 * rate:.0f} %"


def _summary(study: VehicleStudy, rows: list) -> str:
    """Who succeeds in every condition, who never, and the best controller in the hardest
    condition, among `rows` (one gain set per controller)."""
    kinds = [c for c in study.controllers if any(r["controller"] == c for r in rows)]
    hard = study.conditions[-1]
    good = [c for c in kinds if all(r["success_rate"] == 1.0 for r in rows
                                    if r["controller"] == c)]
    never = [c for c in kinds if all(r["success_rate"] == 0.0 for r in rows
                                     if r["controller"] == c)]
    best = max((r for r in rows if r["condition"] == hard),
               key=lambda r: (r["success_rate"], -(r["landing_error_p50_m"] or 1e9)))
    text = ((f"every condition flown with success by {', '.join(good)}. " if good
             else "no controller succeeds in every condition. ")
            + (f"Never successful: {', '.join(never)}. " if never else "")
            + f"Hardest condition ({hard}): best {best['controller']} at "
            f"{_pct(best['success_rate'])} success")
    if best["landing_error_p50_m"] is not None:
        text += f", median landing error {best['landing_error_p50_m']:.3f} m"
    sat = [r for r in rows if (r["time_at_saturation_frac"] or 0) > 0.1]
    if sat:
        text += ("; rotors at a limit more than 10 % of the time for "
                 + ", ".join(c for c in kinds if any(r["controller"] == c for r in sat)))
    return text + "."


def findings(study: VehicleStudy) -> list[str]:
    """One short paragraph per vehicle, written from the numbers: the printed gains; then the
    retuned sets against them, condition by condition, and the study with each controller's
    retuned set where it has one; then the controllers not retuned and why."""
    from quadctl.plant.rigid_body_plant import RigidBodyPlant

    out = []
    for v in study.vehicles:
        rows = [r for r in study.rows if r["vehicle"] == v]
        printed = [r for r in rows if r["gains"] == "printed"]
        retuned = [c for c in study.controllers
                   if any(r["controller"] == c and r["gains"] == "retuned" for r in rows)]
        text = f"**{v}.** Printed gains: {_summary(study, printed)}"
        if not RigidBodyPlant(preset=v).aero and any("wind" in c for c in study.conditions):
            text = text[:-1] + ("; this preset has its aerodynamics off, so the wind does not "
                                "act on it.")
        if retuned:
            def rates(c, g, v=v):
                return "/".join(f"{100 * study.row(c, v, cond, g)['success_rate']:.0f}"
                                for cond in study.conditions)

            best = [r for r in rows if r["gains"] == "retuned"
                    or (r["gains"] == "printed" and r["controller"] not in retuned)]
            text += (f" Retuned (docs/vehicles.md): {', '.join(retuned)}; success in "
                     f"{' / '.join(study.conditions)}, printed -> retuned: "
                     + "; ".join(f"{c} {rates(c, 'printed')} -> {rates(c, 'retuned')} %"
                                 for c in retuned)
                     + ". With the retuned sets, " + _summary(study, best))
        none = [c for c in study.controllers if c not in retuned and c in NOT_RETUNED.get(v, {})]
        if none:
            text += (" Not retuned: " + "; ".join(f"{c}, {NOT_RETUNED[v][c]}" for c in none)
                     + ".")
        out.append(text)
    return out


def success_figure(study: VehicleStudy, path):
    """Success-rate heat maps, one panel per vehicle: a row per controller with the printed
    gains and, for a kind with a retuned set on some vehicle, a row "<kind> retuned" below it
    (hatched "—" on a vehicle without one). Replaces `quadctl.plotting.league.success_figure`,
    which draws the printed rows only."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    from quadctl.plotting.figures import save_figure
    from quadctl.plotting.style import context

    lines = []
    for c in study.controllers:
        lines.append((c, "printed", c))
        if any(r["controller"] == c and r["gains"] == "retuned" for r in study.rows):
            lines.append((c, "retuned", f"{c} retuned"))
    with context():
        n, m, v = len(lines), len(study.conditions), len(study.vehicles)
        fig = Figure(figsize=(1.8 + (0.9 + 0.62 * m) * v, 2.2 + 0.42 * n), layout="constrained")
        axes = np.atleast_1d(fig.subplots(1, v))
        for ax, vehicle in zip(axes, study.vehicles):
            a = np.full((n, m), np.nan)
            for i, (c, g, _) in enumerate(lines):
                for j, cond in enumerate(study.conditions):
                    r = study.row(c, vehicle, cond, g)
                    if r is not None:
                        a[i, j] = r["success_rate"]
            im = ax.imshow(a, cmap="RdYlGn", vmin=0.0, vmax=1.0, aspect="auto")
            for i in range(n):
                for j in range(m):
                    if np.isnan(a[i, j]):
                        ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, facecolor="#eeeeee",
                                               edgecolor="#bbbbbb", hatch="//", linewidth=0.0))
                        ax.text(j, i, "—", ha="center", va="center", fontsize=7.5)
                    else:
                        ax.text(j, i, f"{100 * a[i, j]:.0f}%", ha="center", va="center",
                                fontsize=7.5)
            ax.set_xticks(range(m), study.conditions, rotation=35, ha="right")
            ax.set_yticks(range(n), [t for *_, t in lines] if ax is axes[0] else [""] * n)
            ax.grid(False)
            ax.set_title(vehicle)
        fig.colorbar(im, ax=list(axes), shrink=0.8, label="success rate")
        fig.suptitle("Success rate on real vehicles, printed and retuned gains")
        return save_figure(fig, path, formats=("png", "svg"))


def write_study(study: VehicleStudy, out, *, command: str) -> Path:
    """results.csv, index.html, report.md and figures/success.png (+ .svg) in `out`."""
    from quadctl.analysis.report import fmt
    from quadctl.experiments.outputs import write_output_folder

    doc = [("h1", "quadctl: the paper's question on vehicles that exist"),
           ("p", f"Generated by `{command}`. Every controller flies the paper's mission on "
                 "each rigid-body preset (the controller's model set to that vehicle, the "
                 "ground effect (3) on), under the conditions below, with its printed gains "
                 "(the paper's for fl, asmc, smc; the documented defaults of the baselines) "
                 "and, where they fail and a small grid search found better ones, with a "
                 "retuned set (the `gains` column; values, search and criterion in "
                 "docs/vehicles.md, section \"Retuned gains\"). Success: completed, landed "
                 "within 0.1 m horizontally, 0 <= z <= 0.15 m.")]
    doc.append(("table", ["condition", "what it adds"],
                [[c, CONDITIONS[c]] for c in study.conditions]))
    doc.append(("h2", "Findings"))
    doc += [("p", t) for t in findings(study)]
    doc.append(("figure", {"file": "figures/success.png", "title": "Success rate",
                           "caption": "Success rate per controller (rows; \"retuned\" rows fly "
                                      "the retuned set, hatched where a vehicle has none) and "
                                      "condition (columns), one panel per vehicle.",
                           "all": ["figures/success.png", "figures/success.svg"]}))
    retuned = [(v, k, o) for v in study.vehicles for k, o in RETUNED.get(v, {}).items()
               if k in study.controllers]
    if retuned:
        doc.append(("h2", "Retuned gains"))
        doc.append(("p", RETUNED_HOW))
        doc.append(("table", ["vehicle", "controller", "controller keys (the rest printed)"],
                    [[v, k, ", ".join(f"{key} = {val}" for key, val in o.items())]
                     for v, k, o in retuned]))
    doc.append(("h2", "Results"))
    doc.append(("table", ["controller", "gains", "vehicle", "condition", "runs", "success",
                          "landing p50 [m]", "landing p95 [m]", "rms error [m]",
                          "peak w / w_max", "time at saturation"],
                [[r["controller"], r["gains"], r["vehicle"], r["condition"], str(r["runs"]),
                  _pct(r["success_rate"])]
                 + ["—" if r[k] is None else fmt(r[k]) for k in RESULT_COLUMNS[5:10]]
                 for r in study.rows]))
    return write_output_folder(out, table="results.csv", columns=RESULT_COLUMNS,
                               rows=study.rows, document=doc,
                               figure=lambda d: success_figure(study, d / "success"))
