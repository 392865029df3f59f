"""User errors at the command line and in scenario files: one line on stderr, exit code 2,
nothing written; and a user's own TOML file runs exactly like the named scenario it copies."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

import quadctl
from quadctl import ScenarioError, load_scenario
from quadctl.cli import cli


def runner() -> CliRunner:
    try:
        return CliRunner(mix_stderr=False)     # click < 8.2
    except TypeError:
        return CliRunner()                     # click >= 8.2 keeps stderr apart


MALFORMED = "[plant\nmass = 2.5\n"
WRONG_TYPE = '[plant]\nmass = "heavy"\n[controller]\nkind = "fl"\n'

BOOL_AS_NUMBER = "[plant]\nmass = true\n"            # strict: no silent bool -> 1.0
NUMBER_AS_BOOL = "[plant]\nground_effect = 1\n"      # strict: no silent 1 -> True
NO_KIND = "[controller]\nC = [5.0, 5.0, 5.0, 1.0, 1.0, 1.0]\n"

P = pytest.param
# (args before --out, file to write or None, words the one-line message must contain)
CASES = [
    P(["simulate", "no-such-scenario"], None, ["no-such-scenario"], id="unknown-scenario"),
    P(["simulate", "paper-fl", "--set", "sim.dt=-0.001"], None, ["sim.dt", "-0.001"],
      id="negative-dt"),
    P(["simulate", "paper-fl", "--set", "plant.masss=1"], None, ["plant.masss"],
      id="unknown-key"),
    P(["simulate", "paper-fl", "--set", "controller.kind=pid"], None, ["controller", "pid"],
      id="unknown-controller"),
    P(["simulate", "{file}"], MALFORMED, ["malformed", "bad.toml"], id="malformed-toml"),
    P(["simulate", "{file}"], WRONG_TYPE, ["plant.mass", "heavy"], id="wrong-type"),
    P(["simulate", "paper-fl", "--set", "plant.mass"], None, ["plant.mass"],
      id="set-without-equals"),
    P(["simulate", "paper-fl", "--seed", "-1"], None, ["seed", "-1"], id="negative-seed"),
    P(["simulate", "paper-fl", "--no-such-option"], None, ["--no-such-option"],
      id="unknown-option"),
    P(["bogus-command"], None, ["bogus-command"], id="unknown-command"),
    P(["simulate", "{file}"], BOOL_AS_NUMBER, ["plant.mass", "True"], id="bool-as-number"),
    P(["simulate", "{file}"], NUMBER_AS_BOOL, ["plant.ground_effect"], id="number-as-bool"),
    P(["simulate", "{file}"], NO_KIND, ["controller.kind", "missing"], id="controller-no-kind"),
    P(["simulate", "paper-asmc", "--set", "controller.literal=true"], None,
      ["controller.literal", "literal37"], id="key-of-the-other-controller"),
    P(["simulate", "paper-fl", "--set", "sim.duration=1e9"], None, ["plant steps"],
      id="run-too-long"),
    P(["simulate", "paper-fl", "--set", "sim.dt=1e-9"], None, ["plant steps"],
      id="dt-too-small"),
]


@pytest.mark.parametrize("args,content,words", CASES)
def test_user_error_is_one_line_exit_2_nothing_written(tmp_path, args, content, words):
    path = tmp_path / "bad.toml"
    if content is not None:
        path.write_text(content)
    out = tmp_path / "out"
    argv = [str(path) if a == "{file}" else a for a in args] + ["--out", str(out),
                                                                 "--no-figures"]
    res = runner().invoke(cli, argv)
    assert res.exit_code == 2, (res.exit_code, res.stdout, res.stderr, res.exception)
    assert isinstance(res.exception, SystemExit)          # no uncaught Python exception
    assert "Traceback" not in res.stdout + res.stderr
    assert res.stdout == ""
    lines = res.stderr.splitlines()
    assert len(lines) == 1, lines
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert not out.exists()


@pytest.mark.parametrize("overrides,content,words", [
    ({"sim.dt": -0.001}, None, ["sim.dt"]),
    ({"plant.masss": 1}, None, ["plant.masss"]),
    ({"controller.kind": "pid"}, None, ["controller"]),
    ({"sim.seed": -1}, None, ["sim.seed"]),
    ({"sim.control_rate_hz": 300.0}, None, ["integer multiple"]),   # 1/300 s is not k * 1 ms
    ({"mission.leg_durations": [15.0]}, None, ["leg_durations"]),   # one duration per leg
    (None, MALFORMED, ["malformed"]),
    (None, WRONG_TYPE, ["plant.mass", "heavy"]),
])
def test_load_scenario_raises_scenario_error(tmp_path, overrides, content, words):
    target = "paper-fl"
    if content is not None:
        target = tmp_path / "bad.toml"
        target.write_text(content)
    with pytest.raises(ScenarioError) as info:
        load_scenario(target, overrides)
    msg = str(info.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def test_load_scenario_unknown_name():
    with pytest.raises(ScenarioError, match="no-such-scenario"):
        load_scenario("no-such-scenario")
    with pytest.raises(ScenarioError):
        load_scenario("missing-file.toml")


def test_simulate_rejects_negative_seed():
    with pytest.raises(ValueError):
        quadctl.simulate(load_scenario("paper-fl", {"sim.duration": 0.01}), seed=-1)


def test_user_toml_runs_like_the_named_scenario(tmp_path):
    """A copy of paper-fl in a user file, shortened to 2 s, gives the same run as the named
    scenario with the same override: same status and identical metrics."""
    (tmp_path / "mine.toml").write_text(
        'description = "paper-fl, shortened"\n'
        "[plant]\nground_effect = false\n"
        "[sim]\nduration = 2.0\n"
        '[controller]\nkind = "fl"\n')
    out = tmp_path / "run"
    res = runner().invoke(cli, ["simulate", str(tmp_path / "mine.toml"), "--out", str(out),
                                "--no-figures"])
    assert res.exit_code == 0, (res.stdout, res.stderr, res.exception)
    summary = json.loads((out / "summary.json").read_text())
    assert (out / "timeseries.csv").exists()
    ref = quadctl.simulate(load_scenario("paper-fl", {"sim.duration": 2.0}))
    assert summary["scenario"] == "mine"
    assert summary["status"] == ref.status == "completed"
    assert summary["t_end"] == pytest.approx(2.0, abs=1e-9)
    for k, v in ref.metrics.items():
        if np.isnan(v):
            assert summary["metrics"][k] is None
        else:
            assert summary["metrics"][k] == v, k     # bit-identical run, exact JSON round trip
    # --set and --seed reach the run.
    out2 = tmp_path / "run2"
    res = runner().invoke(cli, ["simulate", str(tmp_path / "mine.toml"), "--out", str(out2),
                                "--no-figures", "--seed", "5", "--set", "sim.duration=1.0"])
    assert res.exit_code == 0, (res.stdout, res.stderr, res.exception)
    s2 = json.loads((out2 / "summary.json").read_text())
    assert s2["seed"] == 5 and s2["t_end"] == pytest.approx(1.0, abs=1e-9)


def test_out_under_a_file_is_one_line(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    res = runner().invoke(cli, ["simulate", "paper-fl", "--set", "sim.duration=0.1",
                                "--out", str(blocker / "run"), "--no-figures"])
    assert res.exit_code == 2
    assert len(res.stderr.splitlines()) == 1 and "--out" in res.stderr
    assert blocker.read_text() == "x"


def test_a_directory_is_not_a_scenario(tmp_path):
    res = runner().invoke(cli, ["simulate", str(tmp_path), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "is a directory" in res.stderr
    assert not (tmp_path / "o").exists()
