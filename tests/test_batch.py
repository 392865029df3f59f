"""The batched kernel (quadctl.sim.batch): every run of a batch is the run `simulate` makes with
the same scenario and seed, bit for bit, whatever the batch size, order, number of threads, or
mix of scenarios; diverged runs do not disturb the others."""

from __future__ import annotations

import math

import numpy as np
import pytest

import quadctl
from quadctl.sim.batch import run_batch
from quadctl.sim.engine import run_noise

SHORT = {"sim.duration": 2.0}


def same(a: dict, b: dict) -> bool:
    """Equal keys and bit-identical values (NaN equal to NaN)."""
    return a.keys() == b.keys() and all(
        (math.isnan(a[k]) and math.isnan(b[k])) or a[k] == b[k] for k in a)


def assert_run_equals_simulate(batch, i, scenario, seed):
    r = quadctl.simulate(scenario, seed=seed)
    assert batch.status(i) == r.status
    assert batch.reason(i) == r.reason
    assert batch.t_end(i) == r.t_end
    assert same(batch.metrics(i), r.metrics)
    assert np.array_equal(batch.final_x[i], r.x[-1])
    assert np.array_equal(batch.final_u[i], r.u[-1])
    assert np.array_equal(batch.kernel_metrics[i], r.kernel_metrics)
    assert batch.summary(i) == r.summary()      # summary.json's content, as `reproduce` reads it


@pytest.mark.parametrize("name", ["paper-asmc-noise", "paper-fl", "paper-smc-noise"])
@pytest.mark.parametrize("parallel", [True, False])
def test_batch_of_one_is_simulate_bit_for_bit(name, parallel):
    sc = quadctl.load_scenario(name, SHORT)
    b = run_batch(sc, [7], parallel=parallel)
    assert_run_equals_simulate(b, 0, sc, 7)


def test_diverging_run_is_reported_like_simulate():
    """FL with raw differentiated rates and noise diverges about 1 s in (SPEC claim 3)."""
    sc = quadctl.load_scenario("paper-fl-noise-raw", {"sim.duration": 3.0})
    b = run_batch(sc, [0, 1])
    for i in range(2):
        assert b.status(i) == "diverged"
        assert b.t_end(i) < 3.0
        assert_run_equals_simulate(b, i, sc, i)


def test_many_runs_order_and_threads_do_not_matter():
    sc = quadctl.load_scenario("paper-asmc-noise", SHORT)
    seeds = [11, 3, 8, 0, 5]
    ref = run_batch(sc, seeds)
    for i, s in enumerate(seeds[:2]):
        assert_run_equals_simulate(ref, i, sc, s)
    rev = run_batch(sc, seeds[::-1], threads=3)
    ser = run_batch(sc, seeds, parallel=False)
    for i in range(len(seeds)):
        j = len(seeds) - 1 - i
        assert np.array_equal(ref.kernel_metrics[i], rev.kernel_metrics[j])
        assert np.array_equal(ref.kernel_metrics[i], ser.kernel_metrics[i])
        assert np.array_equal(ref.final_int[i], ser.final_int[i])
    # Different seeds give different noise, hence different runs.
    assert not np.array_equal(ref.kernel_metrics[0], ref.kernel_metrics[1])


def test_per_run_scenarios_and_mixed_controllers():
    """Runs with different vehicles, durations and controller kinds share one batch; each is the
    single run of its own scenario."""
    scs = [
        quadctl.load_scenario("paper-asmc-noise", {"sim.duration": 1.5, "plant.mass": 2.2}),
        quadctl.load_scenario("paper-fl", {"sim.duration": 1.0}),
        quadctl.load_scenario("paper-asmc-noise", {"sim.duration": 2.0, "plant.mass": 2.9}),
        quadctl.load_scenario("paper-fl-noise-raw", {"sim.duration": 2.0}),
    ]
    seeds = [4, 4, 9, 2]
    b = run_batch(scs, seeds)
    for i, (sc, s) in enumerate(zip(scs, seeds)):
        assert_run_equals_simulate(b, i, sc, s)
    assert b.rows[1] == 1001 and b.rows[2] == 2001


def test_noise_is_run_noise_of_the_seed():
    """The batch draws each run's noise as run_noise(scenario, seed, rows): a run of the batch
    sees the measurement that `simulate` records, which is the true state plus that noise."""
    sc = quadctl.load_scenario("paper-asmc-noise", {"sim.duration": 0.5})
    r = quadctl.simulate(sc, seed=42)
    noise = run_noise(sc, 42, len(r.t))
    assert np.array_equal(r.measurement[:, :6], r.x[:, :6] + noise)
    assert np.isclose(noise[:, :3].std(), 0.05, rtol=0.1)
    assert_run_equals_simulate(run_batch(sc, [42]), 0, sc, 42)


def test_bad_arguments():
    sc = quadctl.load_scenario("paper-fl", SHORT)
    with pytest.raises(ValueError, match="one per seed"):
        run_batch([sc, sc], [1, 2, 3])
    with pytest.raises(ValueError, match="non-negative"):
        run_batch(sc, [-1])
    with pytest.raises(ValueError, match="threads = 0"):
        run_batch(sc, [1], threads=0)
    assert len(run_batch(sc, [])) == 0


def test_an_error_in_one_run_stops_the_batch(monkeypatch):
    """An exception (or Ctrl-C) in one run reaches the caller, and the other threads start no
    further runs."""
    import time

    import quadctl.sim.batch as batch
    import quadctl.sim.kernel as kernel

    sc = quadctl.load_scenario("paper-fl", SHORT)
    calls = []

    def fake_run_mission(*args):
        seed = int(args[7].integers(1 << 30))   # the run's Generator identifies the run
        calls.append(seed)
        time.sleep(0.01)
        if len(calls) == 3:
            raise RuntimeError("boom")
        return 0, 1

    monkeypatch.setattr(kernel, "run_mission", fake_run_mission)
    with pytest.raises(RuntimeError, match="boom"):
        batch.run_batch(sc, range(50), threads=2, lanes=False)
    assert 3 <= len(calls) <= 5

    # The same for lane groups (`quadctl.sim.lanes`): 1600 runs are 50 groups of 32...
    groups = []

    def fake_run_lanes(*args):
        groups.append(args[15])                 # n, the group's lanes
        time.sleep(0.01)
        raise RuntimeError("boom")

    monkeypatch.setattr(batch, "run_lanes", fake_run_lanes)
    with pytest.raises(RuntimeError, match="boom"):
        batch.run_batch(sc, range(50 * 32), threads=2)
    assert 1 <= len(groups) <= 3                # ...of 50: no group starts after the error


def test_stop_event_cancels_the_runs_not_started():
    import threading

    from quadctl.sim.batch import BatchCancelled

    sc = quadctl.load_scenario("paper-fl", SHORT)
    stop = threading.Event()
    stop.set()
    with pytest.raises(BatchCancelled):
        run_batch(sc, range(3), stop=stop)
    assert len(run_batch(sc, [], stop=stop)) == 0
