"""`quadctl study vehicles`: its conditions change what they say on the rigid body, its rows are
the runs `quadctl.simulate` gives, the success rule is the documented one, bad input is one
line, and the retuned gain sets are valid parameters, the very points of the search they are
said to come from, and fly where the printed gains do not."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from click.testing import CliRunner

import quadctl
from quadctl.cli import cli
from quadctl.control.registry import controller_class
from quadctl.experiments.retune import (
    CLEAN_CONDITIONS, SEARCH_CONDITION, SEARCH_SEEDS, SPACES, Score, Space, search,
)
from quadctl.experiments.study_vehicles import (
    DEFAULT_CONTROLLERS, NOT_RETUNED, RESULT_COLUMNS, RETUNED, RETUNED_SEARCH, VEHICLES,
    cell_scenario, findings, plan_study, run_study, success, write_study,
)
from quadctl.plant.rigid_body_plant import RigidBodyPlant


@pytest.fixture(scope="module")
def cells():
    # The Hummingbird's LQR has no retuned set (its printed gains fly): printed cells only.
    return plan_study(["lqr"], ["hummingbird"], ["ideal", "motors", "motors+noise+wind+mass"],
                      seeds=2, sets={"sim.duration": 2.0})


def test_conditions_on_the_rigid_body(cells):
    by = {c[2]: c[3] for c in cells}
    ideal, motors, hard = by["ideal"], by["motors"], by["motors+noise+wind+mass"]
    assert motors.plant.kind == "rigid-body" and motors.plant.preset == "hummingbird"
    assert motors.plant.ground_effect and ideal.plant.ground_effect
    assert ideal.plant.tau_m == 0.001
    assert ideal.plant.rotor_speed_max == pytest.approx(100 * motors.plant.rotor_speed_max)
    # The controller's model is the vehicle's; the mass error changes the true vehicle only.
    assert motors.model.mass == motors.plant.mass and motors.model.J1 == motors.plant.Ixx
    assert hard.plant.mass == pytest.approx(1.1 * motors.plant.mass)
    assert hard.model.mass == motors.model.mass
    assert hard.wind.kind == "dryden" and hard.sensor.noisy
    assert [c.seeds for c in cells] == [(0,), (0,), (0, 1)]
    assert {c.gains for c in cells} == {"printed"}


def test_rows_are_the_runs_of_simulate(cells):
    study = run_study(cells, progress=False)
    for ctrl, v, cond, sc, seeds, gains in cells:
        row = study.row(ctrl, v, cond, gains)
        runs = [quadctl.simulate(sc, seed=s) for s in seeds]
        done = [r for r in runs if r.status == "completed"]
        assert row["runs"] == len(runs) and row["completed"] == len(done)
        summaries = [{"status": r.status, **r.metrics} for r in runs]
        assert row["success_rate"] == sum(success(s) for s in summaries) / len(runs)
        if done:
            err = [r.metrics["final_position_error_m"] for r in done]
            assert row["landing_error_p50_m"] == pytest.approx(np.percentile(err, 50))
        if len(done) == 1:
            # Peak rotor speed: the largest commanded speed of the run, against w_max.
            cmd = done[0].to_dataframe()[[f"rotor_speed_cmd_{i}" for i in range(1, 5)]]
            assert row["peak_rotor_speed_frac"] * sc.plant.rotor_speed_max == pytest.approx(
                cmd.values.max(), rel=1e-9)


def test_success_rule():
    base = {"status": "completed", "final_x_m": 0.06, "final_y_m": 0.06, "final_z_m": 0.1}
    assert success(base)                                        # 0.085 m horizontally
    assert not success({**base, "final_x_m": 0.09})             # 0.108 m: 0.1 m exceeded
    assert not success({**base, "final_z_m": -0.01})
    assert not success({**base, "final_z_m": 0.16})
    assert not success({**base, "status": "diverged"})
    assert math.hypot(0.06, 0.06) < 0.1


def test_files(cells, tmp_path):
    study = run_study(cells[:2], progress=False)
    out = write_study(study, tmp_path / "sv", command="test")
    rows = list(csv.DictReader(open(out / "results.csv")))
    assert len(rows) == 2 and rows[0]["vehicle"] == "hummingbird"
    assert {r["gains"] for r in rows} == {"printed"}
    for f in ("report.md", "index.html", "figures/success.png", "figures/success.svg"):
        assert (out / f).is_file()


@pytest.mark.parametrize("args,words", [
    (["--vehicles", "blimp"], "unknown vehicle 'blimp'"),
    (["--conditions", "storm"], "unknown condition 'storm'"),
    (["--controllers", "nope"], "unknown controller kind 'nope'"),
])
def test_bad_input_is_one_line(tmp_path, args, words):
    res = CliRunner().invoke(cli, ["study", "vehicles", "--out", str(tmp_path / "o"), "-q"]
                             + args)
    assert res.exit_code == 2
    assert len(res.stderr.splitlines()) == 1 and words in res.stderr
    assert not (tmp_path / "o").exists()


# --- retuned gains ---------------------------------------------------------------------------

def test_retuned_sets_are_valid_parameters_that_change_the_printed_ones():
    for v, kinds in RETUNED.items():
        assert v in VEHICLES
        for kind, over in kinds.items():
            cls = controller_class(kind)
            ctrl = cls(kind=kind, **over)             # pydantic: unknown keys, ranges, types
            printed = cls(kind=kind)
            assert any(getattr(ctrl, k) != getattr(printed, k) for k in over), (v, kind)
            # The cell's scenario carries the set, the rest of the keys printed.
            sc = cell_scenario(kind, v, "motors", controller=over)
            assert sc.controller == ctrl
            # No (vehicle, kind) is both retuned and said not to be.
            assert kind not in NOT_RETUNED.get(v, {})
    # Every (vehicle, kind) of the default study is either retuned or says why not.
    for v in VEHICLES:
        for kind in DEFAULT_CONTROLLERS:
            assert (kind in RETUNED.get(v, {})) != (kind in NOT_RETUNED.get(v, {})), (v, kind)


def test_retuned_sets_are_the_grid_points_of_the_search():
    """Each written-down set is what its recorded grid point gives (no hand edits), that point
    is on the kind's grid, and its record says it flies where the printed gains do not."""
    assert set(RETUNED_SEARCH) == set(RETUNED)
    for v, kinds in RETUNED_SEARCH.items():
        assert set(kinds) == set(RETUNED[v])
        for kind, (factors, printed, retuned) in kinds.items():
            space = SPACES[kind]
            assert set(factors) == set(space.factors)
            assert tuple(factors[f] for f in space.factors) in space.points()
            assert space.at(RigidBodyPlant(preset=v), factors) == RETUNED[v][kind], (v, kind)
            assert Score(*retuned, 0.0).flies and tuple(retuned) > tuple(printed), (v, kind)
    assert SEARCH_CONDITION == "motors+noise" and CLEAN_CONDITIONS == ("ideal", "motors")
    assert not set(SEARCH_SEEDS) & set(range(100))       # not the study's default seeds


def _successes(kind, vehicle, over, condition, seeds):
    from quadctl.sim.batch import run_batch

    sc = cell_scenario(kind, vehicle, condition, controller=over)
    b = run_batch(sc, seeds)
    return [success({"status": b.status(i), **b.metrics(i)}) for i in range(len(seeds))]


def test_retuned_lqr_lands_the_paper_preset_where_the_printed_gains_do_not():
    """The record of RETUNED_SEARCH for LQR on the paper preset (printed: no noise-free
    condition, 0 % under noise; retuned: both, 100 %), checked in both noise-free conditions
    and on the first three noisy search seeds: full 45 s missions."""
    _, printed, retuned = RETUNED_SEARCH["paper"]["lqr"]
    assert (printed, retuned) == ((0, 0.0), (2, 1.0))
    over = RETUNED["paper"]["lqr"]
    for cond in CLEAN_CONDITIONS:
        assert _successes("lqr", "paper", {}, cond, [0]) == [False]
        assert _successes("lqr", "paper", over, cond, [0]) == [True]
    seeds = SEARCH_SEEDS[:3]
    assert _successes("lqr", "paper", {}, SEARCH_CONDITION, seeds) == [False] * 3
    assert _successes("lqr", "paper", over, SEARCH_CONDITION, seeds) == [True] * 3


def test_search_picks_the_best_point_and_scores_the_printed_gains():
    """`search` on a two-level subgrid of the full one (each factor at its printed value or the
    recorded one), on the search's own runs: it scores the printed gains as the grid's
    all-printed corner, and picks the recorded point, as the full search did."""
    factors, _, _ = RETUNED_SEARCH["paper"]["lqr"]
    printed = {"pos": 1.0, "att": 1.0, "r": 1.0}
    space = Space(SPACES["lqr"].factors,
                  tuple((printed[f], factors[f]) for f in SPACES["lqr"].factors),
                  SPACES["lqr"].overrides)
    res = search("lqr", "paper", space=space)
    assert len(res.table) == 8
    assert res.printed == Score(0, 0.0, math.inf)             # every printed run diverges
    assert dict(res.table)[tuple(printed.values())] == res.printed
    assert res.best == tuple(factors[f] for f in space.factors)
    assert (res.best_score.clean, res.best_score.success) == (2, 1.0) and res.kept
    assert res.overrides == RETUNED["paper"]["lqr"]


def test_study_flies_both_gain_sets(tmp_path):
    """A retuned (vehicle, kind) gets printed and retuned cells, in results.csv with the
    `gains` column after the columns of earlier versions, and in the findings."""
    cells = plan_study(["lqr"], ["paper", "hummingbird"], ["ideal", "motors+noise"], seeds=2,
                       sets={"sim.duration": 2.0})
    assert [(c.vehicle, c.gains, c.condition) for c in cells] == [
        ("paper", "printed", "ideal"), ("paper", "printed", "motors+noise"),
        ("paper", "retuned", "ideal"), ("paper", "retuned", "motors+noise"),
        ("hummingbird", "printed", "ideal"), ("hummingbird", "printed", "motors+noise")]
    assert cells[2].scenario.controller.R == tuple(RETUNED["paper"]["lqr"]["R"])
    assert cells[0].scenario.controller.R == (1.0, 1.0, 1.0, 1.0)
    assert plan_study(["lqr"], ["paper"], ["ideal"], seeds=1, gains=("printed",))[0].gains == \
        "printed"
    study = run_study(cells, progress=False)
    assert study.row("lqr", "hummingbird", "ideal", "retuned") is None
    out = write_study(study, tmp_path / "sv", command="test")
    with open(out / "results.csv") as f:
        header = next(csv.reader(f))
        rows = list(csv.DictReader(open(out / "results.csv")))
    assert tuple(header) == RESULT_COLUMNS and header[-1] == "gains"
    assert [(r["vehicle"], r["gains"]) for r in rows] == [
        (c.vehicle, c.gains) for c in cells]
    text = findings(study)
    assert "Retuned (docs/vehicles.md): lqr" in text[0]
    assert "Not retuned: lqr, the printed gains succeed" in text[1]
    report = (out / "report.md").read_text()
    assert "## Retuned gains" in report and "| lqr | retuned | paper |" in report


def test_cli_writes_both_gain_sets(tmp_path):
    res = CliRunner().invoke(cli, ["study", "vehicles", "--controllers", "lqr", "--vehicles",
                                   "paper", "--conditions", "ideal", "--seeds", "1", "--set",
                                   "sim.duration=1.0", "--out", str(tmp_path / "o"), "-q"])
    assert res.exit_code == 0, res.output
    rows = list(csv.DictReader(open(tmp_path / "o" / "results.csv")))
    assert [r["gains"] for r in rows] == ["printed", "retuned"]
    assert "printed -> retuned" in res.output
