"""Real `quadctl` processes interrupted (SIGINT, as Ctrl-C sends) or killed at random moments
under a fixed seed, and what they leave on disk: never a half-written run or `.part` file, a
sweep that says how many chunks it saved and how to finish, one process per output folder, and
a lock that a killed process does not leave stuck.

Each test starts its subprocesses only once the kernels are in the disk cache (the `warm`
fixture), waits for the command to hold its output lock before it draws the moment of the
interrupt, and bounds every wait; the file runs in ~30-40 s on 2 cores.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("pyarrow")

from quadctl.experiments.outputs import OutputLock, lock_path  # noqa: E402

RNG = random.Random(20240612)
TIMEOUT = 60.0

# A process started in the background by a shell without job control has SIGINT ignored, and
# the commands it starts inherit that: Python then installs no KeyboardInterrupt handler in
# them, and the interrupts below would be no-ops. With a handler here, they start with Ctrl-C's
# default (a handler is reset at exec, an ignored signal is not).
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


def quadctl(*args, cwd) -> subprocess.Popen:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([sys.executable, "-m", "quadctl.cli", *map(str, args)], cwd=cwd,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def run(*args, cwd, timeout=TIMEOUT) -> subprocess.CompletedProcess:
    p = quadctl(*args, cwd=cwd)
    out, err = p.communicate(timeout=timeout)
    return subprocess.CompletedProcess(p.args, p.returncode, out, err)


def wait_for(predicate, proc: subprocess.Popen, what: str, timeout: float = TIMEOUT) -> bool:
    """Poll `predicate` until it holds (True) or `proc` has ended (False)."""
    t0 = time.monotonic()
    while not predicate():
        if proc.poll() is not None:
            return False
        if time.monotonic() - t0 > timeout:
            proc.kill()
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)
    return True


def leftovers(root: Path) -> list[str]:
    """Temporary or lock files anywhere under `root`."""
    return sorted(str(p.relative_to(root)) for p in root.rglob("*")
                  if ".part" in p.name or p.name.endswith(".quadctl-lock"))


@pytest.fixture(scope="module")
def warm(tmp_path_factory):
    """The kernels these tests use, compiled (or loaded) once, so that no subprocess spends its
    time compiling."""
    res = run("warmup", "--controllers", "fl,asmc", cwd=tmp_path_factory.mktemp("warm"),
              timeout=600)          # compiling two kinds on a busy machine takes a while
    assert res.returncode == 0, res.stderr
    return True


# ---------------------------------------------------------------------------------------------
# simulate: the output folder holds the previous complete run or the new complete run


def read_run(d: Path) -> dict:
    """What a run folder holds, checked for completeness and consistency."""
    summary = json.loads((d / "summary.json").read_text())
    scenario = json.loads((d / "scenario.json").read_text())
    assert summary["scenario"] == scenario["name"]
    with open(d / "timeseries.csv") as f:
        rows = sum(1 for _ in f) - 1
    period = 1.0 / scenario["sim"]["control_rate_hz"]
    assert rows == round(summary["t_end"] / period) + 1, (rows, summary["t_end"])
    figures = sorted(p.stem for p in d.glob("*.png"))
    return {"controller": summary["controller"], "figures": figures, "rows": rows,
            "summary": summary}


PREVIOUS = ("simulate", "paper-asmc", "--set", "sim.duration=20", "--out", "run", "--force")
NEW = ("simulate", "paper-fl", "--set", "sim.duration=20", "--out", "run", "--force")


def test_interrupted_simulate_leaves_the_previous_run_or_the_new_one(warm, tmp_path):
    import shutil

    prev = run(*PREVIOUS, cwd=tmp_path)
    assert prev.returncode == 0, prev.stderr
    before = read_run(tmp_path / "run")
    assert before["controller"] == "asmc" and "slack" in before["figures"]
    shutil.copytree(tmp_path / "run", tmp_path.parent / f"{tmp_path.name}-previous")
    interrupted = 0
    for _ in range(3):
        p = quadctl(*NEW, cwd=tmp_path)
        if wait_for(lambda: lock_path(tmp_path / "run").exists(), p, "the lock"):
            time.sleep(RNG.uniform(0.0, 2.5))      # loading, simulating, writing, figures
            p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=TIMEOUT)
        assert p.returncode in (0, 130), (p.returncode, err)
        assert leftovers(tmp_path) == [], (leftovers(tmp_path), err)
        now = read_run(tmp_path / "run")
        if p.returncode == 0:
            assert "wrote run/" in out and now["controller"] == "fl"
        if p.returncode == 130:
            interrupted += 1
            last = err.strip().splitlines()[-1]
            assert last.startswith("quadctl: interrupted: ") and "Traceback" not in err, err
            if "had just been written" in last:
                assert now["controller"] == "fl"
            else:
                assert "is as it was" in last and now == before, (last, now, before)
        if now["controller"] == "fl":            # the new run, complete: its own figures only
            assert now["figures"] == ["inputs", "path3d", "states"]
            assert now["summary"]["overrides"] == {"sim.duration": "20"}
            shutil.rmtree(tmp_path / "run")         # the previous run again, for the next try
            shutil.copytree(tmp_path.parent / f"{tmp_path.name}-previous", tmp_path / "run")
            assert read_run(tmp_path / "run") == before
    assert interrupted >= 1


def test_a_killed_save_leaves_no_part_for_the_next_run(warm, tmp_path):
    """SIGKILL cannot be handled: a temporary folder may stay; the next run into the same
    folder removes it (its process is gone)."""
    stale = tmp_path / ".run.part-999999999"
    stale.mkdir()
    (stale / "timeseries.csv").write_text("t\n0\n")
    res = run("simulate", "paper-fl", "--set", "sim.duration=0.5", "--out", "run",
              "--no-figures", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert leftovers(tmp_path) == []


# ---------------------------------------------------------------------------------------------
# sweep: "N of M chunks saved; run the same command with --resume to finish", exit 130


SWEEP = ("sweep", "paper-asmc-noise", "--runs", "300", "--chunk-size", "15", "--seed", "1",
         "--out", "s", "--quiet", "--no-figures")


def test_interrupted_sweep_says_what_is_saved_and_resumes(warm, tmp_path):
    import pandas as pd

    chunks = tmp_path / "s" / "chunks"
    for attempt in range(3):                     # until one is interrupted while it runs
        p = quadctl(*SWEEP, *(["--resume"] if attempt else []), cwd=tmp_path)
        if wait_for(lambda: chunks.is_dir() and any(chunks.glob("*.parquet")), p,
                    "the first chunk"):
            time.sleep(RNG.uniform(0.0, 0.3))
            p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=TIMEOUT)
        assert leftovers(tmp_path) == []
        if p.returncode == 130:
            break
        assert p.returncode in (0, -signal.SIGINT) and "300 runs" in out, (p.returncode, err)
        for f in [*chunks.glob("*.parquet"), tmp_path / "s" / "runs.parquet"]:
            f.unlink()                           # finished before the interrupt: again
    assert p.returncode == 130, (p.returncode, out, err)
    last = err.strip().splitlines()[-1]
    saved = len(list(chunks.glob("chunk-*.parquet")))
    assert last == (f"quadctl: interrupted: {saved} of 20 chunks saved in s/; run the same "
                    "command with --resume to finish"), err
    assert 1 <= saved
    res = run(*SWEEP, "--resume", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert f"{20 - saved} of 20 chunks run" in res.stdout
    table = pd.read_parquet(tmp_path / "s" / "runs.parquet")
    assert list(table["run"]) == list(range(300)) and list(table["seed"]) == list(range(1, 301))
    assert leftovers(tmp_path) == []


# ---------------------------------------------------------------------------------------------
# One process per output folder; a killed holder's lock is taken over


def test_a_second_sweep_into_the_same_folder_is_refused_and_a_killed_ones_lock_taken_over(
        warm, tmp_path):
    # Long enough (600 runs, several seconds in lane groups) that the first sweep is still
    # running, and holding its lock, when it is stopped.
    small = (*SWEEP[:3], "600", *SWEEP[4:])
    first = quadctl(*small, cwd=tmp_path)
    assert wait_for(lambda: lock_path(tmp_path / "s").exists(), first, "the lock")
    first.send_signal(signal.SIGSTOP)            # holds the lock for as long as we need
    try:
        second = run(*small, cwd=tmp_path)
    finally:
        first.send_signal(signal.SIGKILL)        # no clean-up: the lock file stays
        first.communicate(timeout=TIMEOUT)
    lines = second.stderr.strip().splitlines()
    assert second.returncode == 2 and len(lines) == 1, second.stderr
    assert f"is in use by quadctl process {first.pid}" in lines[0]
    assert lock_path(tmp_path / "s").exists()
    started = (tmp_path / "s" / "sweep.json").exists()     # killed before or after it began
    third = run(*small, *(["--resume"] if started else []), cwd=tmp_path)
    assert third.returncode == 0, third.stderr
    assert f"took over the lock of s/ left by process {first.pid}" in third.stderr
    assert "no longer running" in third.stderr
    assert leftovers(tmp_path) == []


def test_reproduce_into_a_folder_in_use_is_refused(tmp_path):
    with OutputLock(tmp_path / "report", "quadctl reproduce --seeds 5"):
        res = run("reproduce", "--out", "report", cwd=tmp_path)
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1, res.stderr
    assert "--out 'report' is in use by quadctl process" in lines[0]
    assert "quadctl reproduce --seeds 5" in lines[0]
    assert not (tmp_path / "report").exists()
