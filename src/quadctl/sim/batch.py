"""Batched runs: many missions through the compiled loop, in parallel over runs.

Runs of one scenario (seeds differ) go side by side in lane groups of up to `LANES` runs
(`quadctl.sim.lanes`: the plants of a group advance together in SIMD lanes); any other run is
one call of `quadctl.sim.kernel.run_mission`, the very compiled function `simulate` calls. Both
use the same plant, sensor and controller code and give the same bits; a batch only skips the
recording and keeps the kernel's online metrics and final row. Each run draws its measurement
noise from its own ``np.random.default_rng(seed)``, so a batch of one gives bit for bit the
metrics of ``quadctl.simulate(scenario, seed)``, and so does every run of a larger batch.

The compiled loops release the GIL, so the tasks of a batch (lane groups and single runs) go to
a pool of threads, one at a time, on all numba threads by default. A Dask worker calls the
batch with ``parallel=False``: its own threads give the parallelism. Runs of a batch may differ
in everything: vehicle, sensor, controller kind and gains, mission, duration.

>>> import quadctl
>>> from quadctl.sim.batch import run_batch
>>> sc = quadctl.load_scenario("paper-asmc-noise", {"sim.duration": 2.0})
>>> b = run_batch(sc, seeds=range(4))
>>> b.status(0), b.metrics(0) == quadctl.simulate(sc, seed=0).metrics
('completed', True)
"""

from __future__ import annotations

import os
import threading
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numba
import numpy as np

from quadctl import _jit  # noqa: F401  (sets the source-keyed numba cache before any @njit)
from quadctl.sim import kernel
from quadctl._jit import LANES
from quadctl.sim.kernel import N_METRICS, REASONS
from quadctl.sensors.lanerng import pcg_seeded
from quadctl.sim.lanes import run_lanes
from quadctl.wind.models import WIND_SPAWN_KEY


@dataclass(frozen=True, eq=False)
class BatchResult:
    """The outcome of a batch: per run, its seed, status and the kernel's summary accumulators.

    Attributes
    ----------
    scenarios : tuple of Scenario
        The scenario of each run.
    seeds : ndarray (n,)
        Seed of each run's generator.
    status_code : ndarray (n,)
        0 completed, else the kernel's divergence code (`quadctl.sim.kernel.REASONS`).
    rows : ndarray (n,)
        Control steps completed by each run.
    kernel_metrics : ndarray (n, N_METRICS)
        The kernel's online accumulators (see `quadctl.analysis.metrics`).
    final_x, final_u, final_int : ndarray
        State, input and controller internals at each run's last row.
    """

    scenarios: tuple
    seeds: np.ndarray
    status_code: np.ndarray
    rows: np.ndarray
    kernel_metrics: np.ndarray
    final_x: np.ndarray
    final_u: np.ndarray
    final_int: np.ndarray

    def __len__(self) -> int:
        return len(self.seeds)

    def status(self, i: int) -> str:
        """"completed" or "diverged", as `Result.status`."""
        return "completed" if self.status_code[i] == 0 else "diverged"

    def reason(self, i: int) -> str:
        return REASONS[int(self.status_code[i])]

    def t_end(self, i: int) -> float:
        """Time of run i's last row, or of its divergence [s] (as `Result.t_end`)."""
        return float(self.kernel_metrics[i, kernel.M_T_END])

    def metrics(self, i: int) -> dict:
        """Run i's summary metrics: the same keys and values as `Result.metrics`."""
        from quadctl.analysis.metrics import summary_metrics

        ctrl = self.scenarios[i].controller
        m = len(ctrl.internals)
        return summary_metrics(self.kernel_metrics[i], ctrl, self.final_x[i], self.final_u[i],
                               self.final_int[i, :m])

    def summary(self, i: int) -> dict:
        """Run i's summary.json content: what `Result.summary()` of the same run gives."""
        from quadctl.sim.result import summary_dict

        sc = self.scenarios[i]
        return summary_dict(sc.name, sc.controller.name, int(self.seeds[i]), self.status(i),
                            self.reason(i), self.t_end(i), self.metrics(i))


class BatchCancelled(Exception):
    """Raised by `run_batch` when its `stop` event was set before every run had started."""


def run_batch(scenarios, seeds: Sequence[int], *, parallel: bool = True,
              threads: int | None = None, stop: threading.Event | None = None,
              lanes: bool = True) -> BatchResult:
    """Simulate many runs with the compiled kernel, recording metrics only.

    Parameters
    ----------
    scenarios : Scenario or sequence of Scenario
        One scenario for every run, or one per seed.
    seeds : sequence of int
        Seed of each run's generator (non-negative).
    parallel : bool
        Run on `threads` threads; False runs them one after the other in the calling thread
        (for callers that bring their own threads, e.g. Dask workers).
    threads : int, optional
        Threads when `parallel`; default: numba's thread count (``NUMBA_NUM_THREADS``, else the
        number of cores).
    stop : threading.Event, optional
        Set by another thread to abandon the batch: no run starts after it is set, the runs
        under way finish, and `BatchCancelled` is raised. An error or an interrupt inside the
        batch stops it the same way (and is raised as itself).
    lanes : bool
        Run the runs of one scenario side by side in lane groups (`quadctl.sim.lanes`; the
        default); False runs each alone in the scalar loop. The results are the same bits.

    Returns
    -------
    BatchResult
    """
    from quadctl.experiments.schema import Scenario
    from quadctl.sim.engine import run_kernel

    seeds = np.asarray(list(seeds), dtype=np.int64)
    n = len(seeds)
    if isinstance(scenarios, Scenario):
        scenarios = (scenarios,) * n
    scenarios = tuple(scenarios)
    if len(scenarios) != n:
        raise ValueError(f"{len(scenarios)} scenarios for {n} seeds: give one, or one per seed")
    if n and seeds.min() < 0:
        raise ValueError(f"seed = {int(seeds.min())}: must be a non-negative integer")
    if threads is None:
        threads = numba.get_num_threads()
    if threads < 1:
        raise ValueError(f"threads = {threads}: must be >= 1")
    kis = _inputs(scenarios)
    n_int_max = max([max(ki.n_int, 1) for ki in kis], default=1)
    status = np.zeros(n, dtype=np.int64)
    rows = np.zeros(n, dtype=np.int64)
    km = np.zeros((n, N_METRICS))
    fx = np.full((n, 12), np.nan)
    fu = np.full((n, 4), np.nan)
    fi = np.full((n, n_int_max), np.nan)
    ran = np.zeros(n, dtype=bool)

    def one(i):
        ki = kis[i]
        st, rw = run_kernel(ki, int(seeds[i]), record=False, metrics=km[i], final_x=fx[i],
                            final_u=fu[i], final_int=fi[i, :max(ki.n_int, 1)])
        status[i] = st
        rows[i] = rw
        ran[i] = True

    def group(idx):
        ki = kis[idx[0]]
        sl = slice(idx[0], idx[-1] + 1)
        run_group(ki, seeds[sl], status=status[sl], rows=rows[sl], metrics=km[sl],
                  final_x=fx[sl], final_u=fu[sl], final_int=fi[sl, :max(ki.n_int, 1)])
        ran[sl] = True

    tasks = _tasks(kis, lanes=lanes)

    def run_task(task):
        if len(task) == 1:
            one(task[0])
        else:
            group(task)

    if stop is None:
        stop = threading.Event()
    todo = iter(tasks)   # next() on it is atomic under the GIL

    def worker():
        for task in todo:
            if stop.is_set():
                return
            try:
                run_task(task)
            except BaseException:
                stop.set()
                raise

    if parallel and threads > 1 and len(tasks) > 1:
        # Each thread takes the next task (a lane group, or a run) from the shared iterator:
        # tasks of unequal length (a diverged run ends early) balance themselves.
        with ThreadPoolExecutor(min(threads, len(tasks))) as pool:
            try:
                futures = [pool.submit(worker) for _ in range(min(threads, len(tasks)))]
                for f in futures:
                    f.result()
            except BaseException:
                stop.set()       # an interrupt (Ctrl-C) here: the threads end their current task
                raise
    else:
        worker()
    if not ran.all():
        raise BatchCancelled(f"batch stopped before all of its {n} runs had run")
    return BatchResult(scenarios=scenarios, seeds=seeds, status_code=status, rows=rows,
                       kernel_metrics=km, final_x=fx, final_u=fu, final_int=fi)


# Smallest lane group worth running in lanes (below it, each run takes the scalar loop; the
# results are the same bits either way): the lane loops run in vectors of 8, and with fewer
# lanes than that only their scalar remainder runs, slower than the scalar loop
# (benchmarks/lanes.py).
MIN_GROUP = 8


def _tasks(kis, *, lanes: bool) -> list[list[int]]:
    """The batch cut into tasks: runs in a row that share one scenario's kernel inputs, in
    groups of up to LANES (`quadctl.sim.lanes`), and every other run alone. Only plants with
    a lane loop (`advance_lanes`) go in lanes: for the others a group would share no more than
    the reference."""
    tasks: list[list[int]] = []
    i = 0
    while i < len(kis):
        j = i + 1
        grouped = lanes and _has_lanes(kis[i])
        while grouped and j < len(kis) and kis[j] is kis[i] and j - i < LANES:
            j += 1
        if j - i >= MIN_GROUP:
            tasks.append(list(range(i, j)))
        else:
            tasks.extend([k] for k in range(i, j))
        i = j
    return tasks


def _has_lanes(ki) -> bool:
    from quadctl.plant.interface import plant_class

    key = getattr(ki, "plant_key", None)
    return key is None or plant_class(str(key)).advance_lanes is not None


def run_group(ki, seeds, *, status, rows, metrics, final_x, final_u, final_int):
    """Runs of one scenario's kernel inputs `ki` (one per seed, at most LANES) side by side in
    one lane group (`quadctl.sim.lanes.run_lanes`); results into the given arrays, as
    `quadctl.sim.engine.run_kernel` gives them run by run."""
    n = len(seeds)
    if not 1 <= n <= LANES:
        raise ValueError(f"a lane group holds 1 to {LANES} runs, not {n}")
    # The noise: each run's own default_rng(seed), drawn in the lanes from its PCG64 state
    # (`quadctl.sensors.lanerng`: the same bits as the Generator's own draws), the state made
    # from the seed in compiled code without the Generator (`pcg_seeded`: 16 us a group, where
    # making the 32 Generators took 750 us, a twentieth of a group of 5 s missions).
    pcg = pcg_seeded(seeds)
    # The wind: each run's own stream (`quadctl.sim.engine.wind_generator`, spawn key 1),
    # drawn in the lanes the same way.
    wind_pcg = (pcg_seeded(seeds, spawn=WIND_SPAWN_KEY) if ki.sim_p[kernel.SP_WIND] != 0.0
                else _NO_WIND)
    run_lanes(ki.plant_key, ki.x0, ki.plant_p, ki.waypoints, ki.knots, ki.psi_d, ki.sensor_p,
              pcg, wind_pcg, ki.wind_p, ki.ctrl_key, ki.ctrl_p, ki.ctrl_s0,
              ki.n_work, ki.sim_p, n, status, rows, metrics, final_x, final_u, final_int)


# The wind state array of a group without wind (never drawn from).
_NO_WIND = np.zeros((4, LANES), dtype=np.uint64)


def _inputs(scenarios):
    """Kernel inputs per run, built once per distinct scenario object."""
    from quadctl.sim.engine import kernel_inputs

    cache: dict = {}
    out = []
    for sc in scenarios:
        ki = cache.get(id(sc))
        if ki is None:
            ki = cache[id(sc)] = kernel_inputs(sc)
        out.append(ki)
    return out


def default_threads() -> int:
    """Cores available to this process (the default thread count of a batch and of sweeps)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1
