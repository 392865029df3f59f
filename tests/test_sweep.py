"""Sweeps (quadctl.experiments.sweep): the --vary grammar, reproducible draws, rows that equal
the replayed single run bit for bit, no lost work (a killed sweep resumed equals an uninterrupted
one), divergence and invalid draws as rows, and the command line."""

from __future__ import annotations

import json
import math
import shlex
import signal

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("pyarrow")
import pandas as pd

from quadctl.cli import cli
from quadctl.experiments.loader import ScenarioError, parse_value
from quadctl.experiments.sweep import (
    SweepError, chunk_path, default_directory, plan_sweep, run_sweep,
)
from quadctl.experiments.vary import parse_vary, toml_literal

SHORT = {"sim.duration": 1.5}
VARY = ("plant.mass=uniform:2.2:2.8", "controller.C.2=list:5,8")


def runner() -> CliRunner:
    try:
        return CliRunner(mix_stderr=False)     # click < 8.2
    except TypeError:
        return CliRunner()


def small_plan(runs=12, chunk_size=4, **kw):
    kw.setdefault("vary", VARY)
    kw.setdefault("sets", SHORT)
    return plan_sweep("paper-asmc-noise", runs, seed=kw.pop("seed", 100), chunk_size=chunk_size,
                      **kw)


# ------------------------------------------------------------------------------------------
# --vary grammar and draws


def test_vary_grammar():
    v = parse_vary("plant.mass=uniform:2.0:3.0")
    assert (v.key, v.dist, v.args) == ("plant.mass", "uniform", (2.0, 3.0))
    assert parse_vary("plant.mass = normal:2.5:0.1").args == (2.5, 0.1)
    assert parse_vary("sensor.rates=list:\"raw\",\"filtered\"").args == ("raw", "filtered")
    assert parse_vary("mission.start=choice:[1,2,3],[4, 5, 6]").args == ([1, 2, 3], [4, 5, 6])
    assert parse_vary("plant.ground_effect=list:true,false").column_kind() == "bool"
    assert parse_vary("controller.C.2=list:5,50").column_kind() == "int"
    assert parse_vary("controller.C.2=list:5,50.5").column_kind() == "float"
    assert parse_vary("sensor.rates=list:raw,filtered").column_kind() == "str"
    assert parse_vary("mission.start=list:[1,2,3],[4,5,6]").column_kind() == "text"


@pytest.mark.parametrize("item, words", [
    ("plant.mass", "KEY=SPEC"),
    ("=uniform:1:2", "empty key"),
    ("plant.mass=gauss:1:2", "unknown distribution"),
    ("plant.mass=uniform:1", "LO:HI"),
    ("plant.mass=uniform:1:2:3", "LO:HI"),
    ("plant.mass=uniform:3:2", "LO > HI"),
    ("plant.mass=normal:1:-2", "STD < 0"),
    ("plant.mass=uniform:x:2", "not a finite number"),
    ("plant.mass=uniform:1:inf", "not a finite number"),
    ("plant.mass=list:", "no arguments"),
    ("plant.mass=list:1,,2", "empty value"),
])
def test_vary_errors_are_one_line(item, words):
    with pytest.raises(ScenarioError, match=words) as e:
        parse_vary(item)
    assert "\n" not in str(e.value)


def test_draws_are_reproducible_bounded_and_independent_of_chunking():
    a = small_plan(runs=50, chunk_size=7)
    b = small_plan(runs=50, chunk_size=50)
    assert a.draws == b.draws
    m = np.array(a.draws["plant.mass"])
    assert ((m >= 2.2) & (m < 2.8)).all() and m.std() > 0.1
    assert a.draws["controller.C.2"] == [5, 8] * 25
    # Another base seed draws other values; run i's seed is base + i.
    c = small_plan(runs=50, seed=101)
    assert c.draws["plant.mass"] != a.draws["plant.mass"]
    assert [a.seed_of(i) for i in range(3)] == [100, 101, 102]
    # The draws of a key do not depend on which other keys are varied.
    d = plan_sweep("paper-asmc-noise", 50, vary=VARY[:1], seed=100)
    assert d.draws["plant.mass"] == a.draws["plant.mass"]
    # choice draws only listed values, and all of them.
    e = plan_sweep("paper-asmc", 40, vary=["sensor.rates=choice:\"raw\",\"filtered\""])
    assert set(e.draws["sensor.rates"]) == {"raw", "filtered"}


@settings(max_examples=200, deadline=None)
@given(st.one_of(st.floats(allow_nan=False), st.integers(-10**12, 10**12), st.booleans(),
                 st.text(alphabet="abc_-xyz ", max_size=8),
                 st.lists(st.floats(allow_nan=False, allow_infinity=False), max_size=3)))
def test_toml_literal_round_trips_through_parse_value(value):
    """The replay command writes drawn values that --set reads back exactly."""
    back = parse_value(toml_literal(value))
    assert back == value and type(back) is type(value)


# ------------------------------------------------------------------------------------------
# A sweep's rows


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """One uninterrupted sweep, shared by the tests below."""
    out = tmp_path_factory.mktemp("sweep") / "full"
    return run_sweep(small_plan(), out, progress=False, figures=True)


def test_outputs(swept):
    d = swept.directory
    for name in ("sweep.json", "runs.parquet", "runs.csv", "summary.json",
                 "figures/histograms.png", "figures/scatter-plant.mass.png",
                 "figures/scatter-controller.C.2.png"):
        assert (d / name).is_file(), name
    assert sorted(p.name for p in (d / "chunks").iterdir()) == [
        f"chunk-{c:05d}.parquet" for c in range(3)]
    t = swept.table
    assert list(t["run"]) == list(range(12))
    assert list(t["seed"]) == list(range(100, 112))
    assert list(t.columns[:7]) == ["run", "seed", "plant.mass", "controller.C.2", "status",
                                   "reason", "t_end"]
    assert (t["status"] == "completed").all()
    # The CSV holds the same numbers (shortest round-trip float formatting).
    csv = pd.read_csv(d / "runs.csv")
    pd.testing.assert_frame_equal(csv, t, check_dtype=False)
    pd.testing.assert_frame_equal(pd.read_parquet(d / "runs.parquet"), t)
    _csv_is_the_tables(d, t)


def _csv_is_the_tables(d, table):
    """runs.csv, joined from the chunks' texts (`sweep._write_csv`), is byte for byte the
    table formatted whole by pandas."""
    assert (d / "runs.csv").read_bytes() == table.to_csv(index=False).encode()


def test_summary_percentiles(swept):
    s = json.loads((swept.directory / "summary.json").read_text())
    t = swept.table
    assert s["runs"] == 12 and s["completed"] == 12 and s["success_rate"] == 1.0
    v = t["rms_error_z_m"].to_numpy()
    st_ = s["metrics"]["rms_error_z_m"]
    assert st_["p50"] == pytest.approx(np.median(v), rel=1e-12)
    assert st_["p5"] == pytest.approx(np.percentile(v, 5), rel=1e-12)
    assert st_["mean"] == pytest.approx(v.mean(), rel=1e-12)
    assert s["varied"] == {"plant.mass": "uniform:2.2:2.8", "controller.C.2": "list:5,8"}


@pytest.mark.parametrize("i", [0, 7])
def test_row_replays_exactly_with_quadctl_simulate(swept, i, tmp_path):
    """The replay column is a `quadctl simulate` command whose summary.json has the row's
    metrics, bit for bit."""
    row = swept.table.iloc[i]
    args = shlex.split(row["replay"])
    assert args[:3] == ["quadctl", "simulate", "paper-asmc-noise"]
    res = runner().invoke(cli, args[1:] + ["--out", str(tmp_path / "r"), "--no-figures"])
    assert res.exit_code == 0, res.output
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["seed"] == row["seed"]
    assert summary["status"] == row["status"]
    assert summary["t_end"] == row["t_end"]
    for k, v in summary["metrics"].items():
        assert (v is None and math.isnan(row[k])) or v == row[k], k


# ------------------------------------------------------------------------------------------
# No lost work


def test_interrupted_sweep_resumes_to_the_same_table(swept, tmp_path):
    """Killed after two chunk files are written (an exception from the chunk hook, as a Ctrl-C
    would be; chunks run a few at a time, so which two is not fixed, and chunks that had
    completed by then are written too), then --resume: the final table equals the
    uninterrupted sweep's."""
    out = tmp_path / "cut"
    written = []

    def stop(c):
        written.append(c)
        if len(written) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(small_plan(), out, progress=False, figures=False, on_chunk=stop)
    assert len(written) >= 2
    assert sorted(p.name for p in (out / "chunks").iterdir()) == sorted(
        chunk_path(out, c).name for c in written)
    assert not (out / "runs.parquet").exists()
    res = run_sweep(small_plan(), out, resume=True, progress=False, figures=False)
    assert res.chunks_run == small_plan().n_chunks - len(written)
    pd.testing.assert_frame_equal(res.table, swept.table)
    assert res.table.equals(swept.table)
    # Formatted whole (the earlier chunks have no text from this invocation): the same file.
    assert (out / "runs.csv").read_bytes() == (swept.directory / "runs.csv").read_bytes()


def test_lost_chunks_and_half_written_file_are_redone(swept, tmp_path):
    out = tmp_path / "lost"
    run_sweep(small_plan(), out, progress=False, figures=False)
    chunk_path(out, 0).unlink()
    chunk_path(out, 2).rename(chunk_path(out, 2).with_name("chunk-00002.parquet.part"))
    (out / "runs.parquet").unlink()
    res = run_sweep(small_plan(), out, resume=True, progress=False, figures=False)
    assert res.chunks_run == 2
    assert res.table.equals(swept.table)
    assert not list((out / "chunks").glob("*.part"))
    # Resuming a finished sweep runs nothing and rewrites the same table.
    again = run_sweep(small_plan(), out, resume=True, progress=False, figures=False)
    assert again.chunks_run == 0 and again.table.equals(swept.table)


def test_resume_checks_it_is_the_same_sweep(swept, tmp_path):
    with pytest.raises(SweepError, match="already holds this sweep, complete"):
        run_sweep(small_plan(), swept.directory, progress=False)
    with pytest.raises(SweepError, match="different sweep.*runs"):
        run_sweep(small_plan(runs=13), swept.directory, resume=True, progress=False)
    with pytest.raises(SweepError, match="different sweep.*seed"):
        run_sweep(small_plan(seed=5), swept.directory, resume=True, progress=False)
    with pytest.raises(SweepError, match="no sweep to resume"):
        run_sweep(small_plan(), tmp_path / "empty", resume=True, progress=False)


# ------------------------------------------------------------------------------------------
# Failures are rows


def test_divergence_and_invalid_draws_are_rows(tmp_path):
    """FL with raw differentiated rates diverges (claim 3); a normal draw of a negative mass is
    an invalid scenario. Both are rows with their status; the sweep completes."""
    plan = plan_sweep("paper-fl-noise-raw", 8, vary=["plant.mass=normal:0.6:1.0"],
                      sets={"sim.duration": 2.0}, seed=3, chunk_size=3)
    res = run_sweep(plan, tmp_path / "f", progress=False, figures=True)
    t = res.table
    masses = np.array(plan.draws["plant.mass"])
    assert (masses <= 0).any() and (masses > 0).any()
    bad = t[t["plant.mass"] <= 0]
    assert (bad["status"] == "invalid").all()
    assert bad["reason"].str.contains("plant.mass").all()
    assert bad["final_position_error_m"].isna().all()
    good = t[t["plant.mass"] > 0]
    assert set(good["status"]) <= {"diverged", "completed"} and "diverged" in set(good["status"])
    div = good[good["status"] == "diverged"]
    assert (div["t_end"] < 2.0).all()
    s = res.summary
    assert s["invalid"] == len(bad) and s["completed"] + s["diverged"] == len(good)
    assert s["success_rate"] == s["completed"] / 8
    _csv_is_the_tables(res.directory, t)


def test_csv_joined_from_chunks_only_when_they_have_the_tables_columns(tmp_path):
    """`_write_csv` joins the chunks' texts only when every chunk has one formatted with the
    table's columns and dtypes; otherwise (a chunk missing, or formatted with other dtypes) it
    formats the table whole. Texts that differ from the table's rows show which path ran."""
    from quadctl.experiments.sweep import _csv_part, _write_csv

    plan = plan_sweep("paper-asmc", 4, chunk_size=2)
    table = pd.DataFrame({"run": [0, 1, 2, 3], "x": [0.1, 2.0, float("nan"), 1e-300],
                          "status": ["completed", "a, \"quoted\" one", "", "invalid"]})
    whole = table.to_csv(index=False)
    parts = {0: _csv_part(table.iloc[[1, 0]]), 1: _csv_part(table.iloc[[3, 2]])}
    _write_csv(tmp_path / "a.csv", table, plan, parts)
    assert (tmp_path / "a.csv").read_text() == whole      # joined, each chunk sorted by run
    fake = {c: (*parts[c][:2], "not the rows\n") for c in parts}
    _write_csv(tmp_path / "b.csv", table, plan, fake)
    assert (tmp_path / "b.csv").read_text() == "run,x,status\nnot the rows\nnot the rows\n"
    _write_csv(tmp_path / "c.csv", table, plan, {0: fake[0]})          # a chunk missing
    other = table.astype({"x": "object"})
    _write_csv(tmp_path / "d.csv", table, plan, {0: fake[0], 1: _csv_part(other)[:2] + ("",)})
    assert (tmp_path / "c.csv").read_text() == whole == (tmp_path / "d.csv").read_text()


# ------------------------------------------------------------------------------------------
# Command line


def test_cli_sweep_and_resume(tmp_path):
    out = tmp_path / "cli"
    args = ["sweep", "paper-asmc", "--runs", "5", "--vary", "plant.mass=uniform:2.3:2.7",
            "--set", "sim.duration=1.0", "--seed", "9", "--chunk-size", "2", "--out", str(out),
            "--no-figures", "--quiet"]
    res = runner().invoke(cli, args)
    assert res.exit_code == 0, res.output
    assert "5 completed" in res.output
    t = pd.read_parquet(out / "runs.parquet")
    assert list(t["seed"]) == [9, 10, 11, 12, 13]
    chunk_path(out, 1).unlink()
    res = runner().invoke(cli, args + ["--resume"])
    assert res.exit_code == 0, res.output
    assert "1 of 3 chunks" in res.output
    assert pd.read_parquet(out / "runs.parquet").equals(t)


@pytest.mark.parametrize("extra, words", [
    (["--vary", "plant.masss=uniform:1:2"], "unknown key"),
    (["--vary", "plant.mass=gauss:1:2"], "unknown distribution"),
    (["--vary", "plant.mass=list:-1,-2"], "plant.mass"),
    (["--vary", "plant.mass=uniform:2:3", "--vary", "plant.mass=uniform:2:3"], "twice"),
    (["--vary", "sim.seed=list:1,2"], "use --seed"),
    (["--set", "plant.mass=2", "--vary", "plant.mass=uniform:2:3"], "also given with --set"),
    (["--scheduler", "tcp://127.0.0.1:1"], "needs --executor dask"),
    (["--resume"], "no sweep to resume"),
])
def test_cli_sweep_errors_are_one_line_exit_2_nothing_written(tmp_path, extra, words):
    out = tmp_path / "nothing"
    res = runner().invoke(cli, ["sweep", "paper-asmc", "--runs", "3", "--out", str(out), *extra])
    assert res.exit_code == 2, res.output
    err = res.stderr.strip()
    assert words in err and "\n" not in err
    assert not out.exists()


def test_replay_of_string_and_array_values(tmp_path):
    """Strings and arrays in the replay command are TOML literals, quoted for the shell."""
    plan = plan_sweep("paper-asmc-noise", 2, seed=4, chunk_size=2, sets={"sim.duration": 0.5},
                      vary=["sensor.rates=list:raw,filtered",
                            "mission.start=list:[10,10,20],[9.5,10,19]"])
    res = run_sweep(plan, tmp_path / "s", progress=False, figures=True)
    t = res.table
    _csv_is_the_tables(res.directory, t)
    assert list(t["sensor.rates"]) == ["raw", "filtered"]
    assert list(t["mission.start"]) == ["[10, 10, 20]", "[9.5, 10, 19]"]
    for i in range(2):
        args = shlex.split(t["replay"][i])
        assert f"mission.start={t['mission.start'][i]}" in args
        out = tmp_path / f"r{i}"
        r = runner().invoke(cli, args[1:] + ["--out", str(out), "--no-figures"])
        assert r.exit_code == 0, r.output
        summary = json.loads((out / "summary.json").read_text())
        for k, v in summary["metrics"].items():
            assert (v is None and math.isnan(t[k][i])) or v == t[k][i], k


def _slow_fake_kernel(monkeypatch, calls, fail_at=None):
    """Replace the compiled loop by a 20 ms stand-in that counts its calls (and raises at call
    `fail_at`), to watch how a local sweep stops."""
    import threading
    import time

    import quadctl.sim.kernel as kernel

    lock = threading.Lock()

    def fake_run_mission(*args):
        with lock:
            calls.append(1)
            n = len(calls)
        time.sleep(0.02)
        if n == fail_at:
            raise RuntimeError("boom")
        return 0, 1

    monkeypatch.setattr(kernel, "run_mission", fake_run_mission)


def test_interrupt_stops_a_local_sweep_after_the_runs_under_way(monkeypatch, tmp_path):
    """Ctrl-C reaches the caller after the runs under way, not after every chunk in flight;
    chunks that had completed are on disk."""
    import _thread
    import threading

    calls: list = []
    _slow_fake_kernel(monkeypatch, calls)
    plan = small_plan(runs=400, chunk_size=20)
    # Python's own handler, even where the test process was started with SIGINT ignored (a
    # background job of a shell without job control): interrupt_main is a no-op without it.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(0.3, _thread.interrupt_main)
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            run_sweep(plan, tmp_path / "s", progress=False, figures=False)
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
    assert len(calls) < 200                      # 400 runs were planned
    files = list((tmp_path / "s" / "chunks").glob("*.parquet"))
    assert len(files) * 20 <= len(calls)         # only completed chunks were written


def test_error_in_a_chunk_stops_a_local_sweep(monkeypatch, tmp_path):
    calls: list = []
    _slow_fake_kernel(monkeypatch, calls, fail_at=30)
    with pytest.raises(RuntimeError, match="boom"):
        run_sweep(small_plan(runs=400, chunk_size=20), tmp_path / "s", progress=False,
                  figures=False)
    assert len(calls) < 100


def test_key_streams_never_coincide_with_run_noise_streams():
    """A key's draws come from a stream that no run's noise stream (default_rng(seed)) equals,
    whatever the seeds. The old SeedSequence([S, crc32(key)]) was default_rng(S + crc * 2**32),
    the noise of a run with that seed; such candidate seeds now give other streams."""
    import zlib

    from quadctl.experiments.vary import key_seed_sequence

    key = "plant.mass"
    crc = zlib.crc32(key.encode())
    old = np.random.default_rng(np.random.SeedSequence([100, crc])).random(4)
    assert np.array_equal(old, np.random.default_rng(100 + crc * 2**32).random(4))
    for S in (0, 1, 100, 2**32 - 1, 2**32, 2**40 + 7, 2**64 + 3, 10**30):
        ss = key_seed_sequence(S, key)
        # Structure: at least 6 words and a zero word on top, which no integer seed has.
        words = np.asarray(ss.entropy)
        assert words.size >= 6 and words[-1] == 0
        mine = ss.generate_state(4)
        for T in (S, S + crc * 2**32, S + crc * 2**64, crc + S * 2**32, S * 2**128 + crc):
            assert not np.array_equal(mine, np.random.SeedSequence(T).generate_state(4)), (S, T)
    # Different (seed, key) pairs differ; the same pair is reproducible.
    a = key_seed_sequence(5, key).generate_state(4)
    assert np.array_equal(a, key_seed_sequence(5, key).generate_state(4))
    assert not np.array_equal(a, key_seed_sequence(6, key).generate_state(4))
    assert not np.array_equal(a, key_seed_sequence(5, "plant.J1").generate_state(4))
    assert not np.array_equal(key_seed_sequence(1, key).generate_state(4),
                              key_seed_sequence(2**32, key).generate_state(4))


# ------------------------------------------------------------------------------------------
# Issue #14: a chunk's rows are built column by column


def _rows_run_by_run(task):
    """A chunk's table as it was built before issue #14: one dict per run, with the metrics of
    `BatchResult.metrics(i)` (`summary_metrics` called run by run), then a DataFrame."""
    from quadctl.analysis.metrics import summary_metrics
    from quadctl.experiments.sweep import (
        PREFIX_COLUMNS, STATUS_COLUMNS, _column, build_scenario,
    )
    from quadctl.sim.batch import run_batch
    from quadctl.sim.kernel import N_METRICS

    runs, seeds, values = task["runs"], task["seeds"], task["values"]
    keys = list(values)
    sets = [tuple(kv) for kv in task["sets"]]
    base = build_scenario(task["data"], sets, task["origin"])
    empty = summary_metrics(np.zeros(N_METRICS), base.controller, np.full(12, np.nan),
                            np.full(4, np.nan), np.full(len(base.controller.internals), np.nan))
    scen = []
    for j in range(len(runs)):
        try:
            scen.append(build_scenario(task["data"], sets + [(k, values[k][j]) for k in keys],
                                       task["origin"]))
        except ScenarioError as exc:
            scen.append(exc)
    ok = [j for j, s in enumerate(scen) if not isinstance(s, ScenarioError)]
    batch = run_batch([scen[j] for j in ok], [seeds[j] for j in ok], parallel=False)
    rows = []
    for j in range(len(runs)):
        row = {"run": runs[j], "seed": seeds[j], **{k: values[k][j] for k in keys}}
        if isinstance(scen[j], ScenarioError):
            row.update(status="invalid", reason=str(scen[j]), t_end=math.nan, **empty)
        rows.append(row)
    for b, j in enumerate(ok):
        rows[j].update(status=batch.status(b), reason=batch.reason(b), t_end=batch.t_end(b))
        rows[j].update(batch.metrics(b))
    df = pd.DataFrame(rows)
    df["run"] = df["run"].astype("int64")
    df["seed"] = df["seed"].astype("int64")
    for k in keys:
        df[k] = _column(df[k], task["kinds"][k])
    metric_cols = [c for c in df.columns if c not in (*PREFIX_COLUMNS, *keys, *STATUS_COLUMNS)]
    for c in metric_cols + ["t_end"]:
        df[c] = df[c].astype("float64")
    return df[[*PREFIX_COLUMNS, *keys, *STATUS_COLUMNS, *metric_cols]]


@pytest.mark.parametrize("scenario, sets, vary", [
    # invalid draws (a negative mass) among completed runs of the adaptive controller
    ("paper-asmc-noise", {"sim.duration": 1.0},
     ["plant.mass=normal:0.6:1.2", "controller.C.2=list:5,8"]),
    # diverging FL runs and invalid ones
    ("paper-fl-noise-raw", {"sim.duration": 2.0}, ["plant.mass=normal:0.6:1.0"]),
    # controllers with and without the sliding-mode metrics in one chunk, invalid rows of an FL
    # base (no sliding-mode columns of their own)
    ("paper-fl", {"sim.duration": 0.5},
     ["controller.kind=list:asmc,fl,smc", "plant.mass=normal:1.0:1.5"]),
    # strings and arrays
    ("paper-asmc-noise", {"sim.duration": 0.5},
     ["sensor.rates=list:raw,filtered", "mission.start=list:[10,10,20],[9.5,10,19]"]),
])
def test_chunk_rows_built_from_the_batch_arrays_equal_the_run_by_run_rows(scenario, sets, vary):
    from quadctl.experiments.sweep import run_chunk

    plan = plan_sweep(scenario, 12, vary=vary, sets=sets, seed=3, chunk_size=6)
    for c in range(plan.n_chunks):
        task = plan.task(c)
        want, got = _rows_run_by_run(task), run_chunk(task, parallel=False)
        pd.testing.assert_frame_equal(got, want)
        assert got.equals(want)


def test_metric_columns_agree_with_summary_metrics_without_falling_back(monkeypatch):
    """The vectorised metrics check themselves against run 0 only: one per-run call."""
    import quadctl
    from quadctl.experiments.sweep import metric_columns
    from quadctl.sim.batch import BatchResult, run_batch

    scs = [quadctl.load_scenario(n, {"sim.duration": 1.0})
           for n in ("paper-asmc-noise", "paper-fl", "paper-smc-noise")]
    b = run_batch(scs * 2, range(6), parallel=False)
    calls = []
    real = BatchResult.metrics
    monkeypatch.setattr(BatchResult, "metrics", lambda self, i: calls.append(i) or real(self, i))
    cols = metric_columns(b)
    assert calls == [0]
    for i in range(6):
        m = real(b, i)
        assert [k for k in cols if k in m] == list(m)
        for k, col in cols.items():
            v = m.get(k, math.nan)
            assert col[i] == v or (math.isnan(col[i]) and math.isnan(v)), (i, k)


def test_replay_commands_of_a_chunk_equal_the_run_by_run_ones():
    plan = small_plan(runs=9, sets={"sim.duration": 1.0, "sensor.rates": "raw"})
    assert plan.replays(range(9)) == [plan.replay(i) for i in range(9)]


def test_a_scenario_is_validated_once_per_distinct_override_set(monkeypatch, tmp_path):
    import quadctl.experiments.sweep as sweep

    calls = []
    real = sweep.validate_scenario
    monkeypatch.setattr(sweep, "validate_scenario", lambda d, o: calls.append(1) or real(d, o))
    monkeypatch.setattr(sweep, "_SCENARIOS", type(sweep._SCENARIOS)())
    plan = plan_sweep("paper-asmc", 12, vary=["controller.C.2=list:5,8"],
                      sets={"sim.duration": 0.3}, chunk_size=3)
    calls.clear()
    run_sweep(plan, tmp_path / "s", progress=False, figures=False)
    assert len(calls) == 3          # the sweep's own scenario and the two values of C.2


def test_metric_columns_fall_back_to_the_run_by_run_metrics_when_they_disagree(monkeypatch):
    """A metric added to `summary_metrics` and not to the vectorised columns is not lost."""
    import quadctl
    import quadctl.analysis.metrics as metrics
    from quadctl.experiments.sweep import metric_columns
    from quadctl.sim.batch import run_batch

    b = run_batch(quadctl.load_scenario("paper-fl", {"sim.duration": 0.5}), range(3),
                  parallel=False)
    real = metrics.summary_metrics
    monkeypatch.setattr(metrics, "summary_metrics",
                        lambda km, *a: {**real(km, *a), "new_metric": km[0] + 1.0})
    cols = metric_columns(b)
    np.testing.assert_array_equal(cols["new_metric"], b.kernel_metrics[:, 0] + 1.0)
    assert list(cols)[-1] == "new_metric"


def test_runs_of_one_drawn_scenario_go_to_the_batch_side_by_side(monkeypatch):
    """A list --vary alternates its values run by run; the chunk hands the batch the runs of
    each value together, so that they fly in lane groups (and give the same rows)."""
    import quadctl.sim.batch as batch
    from quadctl.experiments.sweep import run_chunk

    sizes = []
    real = batch.run_group
    monkeypatch.setattr(batch, "run_group",
                        lambda ki, seeds, **kw: sizes.append(len(seeds)) or real(ki, seeds, **kw))
    plan = plan_sweep("paper-asmc", 40, vary=["controller.C.2=list:5,8"],
                      sets={"sim.duration": 0.3}, seed=1, chunk_size=40)
    got = run_chunk(plan.task(0), parallel=False)
    assert sorted(sizes) == [20, 20]
    pd.testing.assert_frame_equal(got, _rows_run_by_run(plan.task(0)))


def test_default_chunk_is_whole_lane_groups_and_the_cli_default():
    """The default chunk is a multiple of the lane group (a chunk of one scenario's runs flies
    as full groups): 96 runs of the paper's 45 s missions, more of shorter ones, about
    CHUNK_STEPS plant steps, and `quadctl sweep --chunk-size` defaults to it."""
    from quadctl._jit import LANES
    from quadctl.experiments.sweep import (
        CHUNK_STEPS, DEFAULT_CHUNK_SIZE, MAX_DEFAULT_CHUNK_SIZE, default_chunk_size,
    )
    from quadctl.sim.batch import _tasks

    assert DEFAULT_CHUNK_SIZE % LANES == 0
    assert default_chunk_size(45_000) == DEFAULT_CHUNK_SIZE == 96
    assert default_chunk_size(5_000) == 416
    assert default_chunk_size(1) == MAX_DEFAULT_CHUNK_SIZE
    sizes = [default_chunk_size(n) for n in np.geomspace(10, 1e7, 200)]
    assert all(s % LANES == 0 and DEFAULT_CHUNK_SIZE <= s <= MAX_DEFAULT_CHUNK_SIZE
               for s in sizes)
    assert sizes == sorted(sizes, reverse=True)
    for n in (3_000, 5_000, 10_000):       # the smallest multiple of the lanes at or above
        s = default_chunk_size(n)
        assert s * n >= CHUNK_STEPS > (s - LANES) * n
    opt = next(p for p in cli.commands["sweep"].params if p.name == "chunk_size")
    assert opt.default is None
    long = plan_sweep("paper-asmc-noise", 10)
    short = plan_sweep("paper-asmc-noise", 10, sets={"sim.duration": 5.0})
    assert long.chunk_size == 96 and short.chunk_size == 416
    assert short.manifest()["chunk_size"] == 416
    assert plan_sweep("paper-asmc-noise", 10, sets={"sim.duration": 5.0},
                      chunk_size=96).chunk_size == 96
    # The default directory names a chunk size only when it is not the mission's default.
    assert default_directory(long).name == "paper-asmc-noise-10"
    assert default_directory(plan_sweep("paper-asmc-noise", 10, chunk_size=416)).name != \
        "paper-asmc-noise-10"
    ki = object()
    tasks = _tasks([ki] * DEFAULT_CHUNK_SIZE, lanes=True)
    assert [len(t) for t in tasks] == [LANES] * (DEFAULT_CHUNK_SIZE // LANES)
