"""Batched runs: many missions advanced by one compiled kernel, in parallel over runs.

Every run of a batch goes through `quadctl.sim.kernel.run_mission`, the loop `simulate` uses,
with the same plant, sensor and controller code; a batch only skips the recording
(``record=False``) and keeps the kernel's online metrics and final row. Each run's noise is
`quadctl.sim.engine.run_noise(scenario, seed, n_rows)`, drawn from ``np.random.default_rng(seed)``,
so a batch of one gives bit for bit the metrics of ``quadctl.simulate(scenario, seed)``.

Two compiled flavours share one loop body:

- `_batch_parallel` (``parallel=True``): ``prange`` over runs on all numba threads; the local
  executor of a sweep.
- `_batch_serial` (``nogil=True``): one thread, GIL released; what a Dask worker thread runs, so
  that the worker's own threads (not numba's) give the parallelism.

Runs that cannot share arrays (a different controller kind, a different number of waypoints) are
grouped and each group is one kernel call; everything else (vehicle, sensor, controller gains,
initial state, mission timing, duration) may differ from run to run.

>>> import quadctl
>>> from quadctl.sim.batch import run_batch
>>> sc = quadctl.load_scenario("paper-asmc-noise", {"sim.duration": 2.0})
>>> b = run_batch(sc, seeds=range(4))
>>> b.status(0), b.metrics(0) == quadctl.simulate(sc, seed=0).metrics
('completed', True)
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numba
import numpy as np
from numba import njit, prange

from quadctl import _jit  # noqa: F401  (sets the source-keyed numba cache before any @njit)
from quadctl.sim import kernel
from quadctl.sim.kernel import N_METRICS, REASONS, run_mission

DEFAULT_SUB_BATCH = 100
"""Runs per kernel call: bounds the noise held in memory (45001 x 6 float64 = 2.2 MB per run)."""


@njit(cache=True)
def _one_run(i, x0, plant_p, waypoints, knots, psi_d, sensor_p, noise, ctrl_kind, ctrl_p, ctrl_s0,
             n_int, gr_index, dt, n_sub, n_ctrl, pos_limit, tilt_from, tail, record, status, rows,
             metrics, final_x, final_u, final_int):
    """Run i of a batch: `run_mission` on row i of every per-run array, without recording.

    `record` is always False, passed in at run time rather than written as a constant: a constant
    would make numba compile a second specialization of `run_mission` (typed Literal[False]),
    while a runtime flag calls the very machine code that `simulate` runs.
    """
    empty = np.zeros((0, 0))
    cs = ctrl_s0[i].copy()
    st, rw = run_mission(x0[i], plant_p[i], waypoints[i], knots[i], psi_d[i], sensor_p[i],
                         noise[i], ctrl_kind, ctrl_p[i], cs, n_int, gr_index, dt[i], n_sub[i],
                         n_ctrl[i], pos_limit[i], tilt_from[i], tail[i], record,
                         empty, empty, empty, empty, empty,
                         metrics[i], final_x[i], final_u[i], final_int[i])
    status[i] = st
    rows[i] = rw


@njit(parallel=True, nogil=True, cache=True)
def _batch_parallel(x0, plant_p, waypoints, knots, psi_d, sensor_p, noise, ctrl_kind, ctrl_p,
                    ctrl_s0, n_int, gr_index, dt, n_sub, n_ctrl, pos_limit, tilt_from, tail,
                    record, status, rows, metrics, final_x, final_u, final_int):
    """All runs of a group, in parallel over runs (prange)."""
    for i in prange(x0.shape[0]):
        _one_run(i, x0, plant_p, waypoints, knots, psi_d, sensor_p, noise, ctrl_kind, ctrl_p,
                 ctrl_s0, n_int, gr_index, dt, n_sub, n_ctrl, pos_limit, tilt_from, tail,
                 record, status, rows, metrics, final_x, final_u, final_int)


@njit(nogil=True, cache=True)
def _batch_serial(x0, plant_p, waypoints, knots, psi_d, sensor_p, noise, ctrl_kind, ctrl_p,
                  ctrl_s0, n_int, gr_index, dt, n_sub, n_ctrl, pos_limit, tilt_from, tail,
                  record, status, rows, metrics, final_x, final_u, final_int):
    """All runs of a group, one after the other, with the GIL released."""
    for i in range(x0.shape[0]):
        _one_run(i, x0, plant_p, waypoints, knots, psi_d, sensor_p, noise, ctrl_kind, ctrl_p,
                 ctrl_s0, n_int, gr_index, dt, n_sub, n_ctrl, pos_limit, tilt_from, tail,
                 record, status, rows, metrics, final_x, final_u, final_int)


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


def run_batch(scenarios, seeds: Sequence[int], *, parallel: bool = True,
              sub_batch: int = DEFAULT_SUB_BATCH, noise_threads: int | None = None
              ) -> BatchResult:
    """Simulate many runs with the compiled batch kernel, recording metrics only.

    Parameters
    ----------
    scenarios : Scenario or sequence of Scenario
        One scenario for every run, or one per seed.
    seeds : sequence of int
        Seed of each run's generator (non-negative).
    parallel : bool
        Run over all numba threads (prange); False runs one thread with the GIL released (for
        callers that bring their own threads, e.g. Dask workers).
    sub_batch : int
        Runs per kernel call; bounds the memory of the pre-drawn noise.
    noise_threads : int, optional
        Threads drawing the noise (numpy releases the GIL); default: numba's thread count when
        `parallel`, else 1.

    Returns
    -------
    BatchResult
    """
    from quadctl.experiments.schema import Scenario

    seeds = np.asarray(list(seeds), dtype=np.int64)
    n = len(seeds)
    if isinstance(scenarios, Scenario):
        scenarios = (scenarios,) * n
    scenarios = tuple(scenarios)
    if len(scenarios) != n:
        raise ValueError(f"{len(scenarios)} scenarios for {n} seeds: give one, or one per seed")
    if n and seeds.min() < 0:
        raise ValueError(f"seed = {int(seeds.min())}: must be a non-negative integer")
    if sub_batch < 1:
        raise ValueError(f"sub_batch = {sub_batch}: must be >= 1")
    if noise_threads is None:
        noise_threads = numba.get_num_threads() if parallel else 1
    kis = _inputs(scenarios)
    n_int_max = max([max(ki.n_int, 1) for ki in kis], default=1)
    status = np.zeros(n, dtype=np.int64)
    rows = np.zeros(n, dtype=np.int64)
    km = np.zeros((n, N_METRICS))
    fx = np.full((n, 12), np.nan)
    fu = np.full((n, 4), np.nan)
    fi = np.full((n, n_int_max), np.nan)
    groups: dict = {}
    for i, ki in enumerate(kis):
        groups.setdefault(_group_key(ki), []).append(i)
    pool = ThreadPoolExecutor(noise_threads) if noise_threads > 1 else None
    try:
        for idx in groups.values():
            for s in range(0, len(idx), sub_batch):
                part = idx[s:s + sub_batch]
                _run_group(part, kis, scenarios, seeds, parallel, pool, noise_threads, status,
                           rows, km, fx, fu, fi)
    finally:
        if pool is not None:
            pool.shutdown()
    return BatchResult(scenarios=scenarios, seeds=seeds, status_code=status, rows=rows,
                       kernel_metrics=km, final_x=fx, final_u=fu, final_int=fi)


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


def _group_key(ki):
    """Runs with equal keys share the shapes and scalars of one kernel call."""
    return (ki.ctrl_kind, ki.n_int, ki.gr_index, len(ki.ctrl_p), len(ki.ctrl_s0),
            ki.waypoints.shape, ki.knots.shape)


def _run_group(idx, kis, scenarios, seeds, parallel, pool, noise_threads, status, rows, km, fx,
               fu, fi):
    from quadctl.sim.engine import run_noise

    g = [kis[i] for i in idx]
    m = len(idx)
    n_rows = np.array([ki.n_ctrl + 1 for ki in g], dtype=np.int64)
    noise = np.zeros((m, int(n_rows.max()), 6))

    def draw(js):
        for j in js:
            i = idx[j]
            noise[j, :n_rows[j]] = run_noise(scenarios[i], int(seeds[i]), int(n_rows[j]))

    if pool is None:
        draw(range(m))
    else:
        # An equal share of the runs per thread (numpy releases the GIL while drawing).
        list(pool.map(draw, [range(s, m, noise_threads) for s in range(noise_threads)]))
    first = g[0]
    n_int = max(first.n_int, 1)
    st = np.zeros(m, dtype=np.int64)
    rw = np.zeros(m, dtype=np.int64)
    gkm = np.zeros((m, N_METRICS))
    gfx = np.full((m, 12), np.nan)
    gfu = np.full((m, 4), np.nan)
    gfi = np.full((m, n_int), np.nan)
    stack = np.ascontiguousarray
    args = (
        stack([ki.x0 for ki in g], dtype=np.float64),
        stack([ki.plant_p for ki in g], dtype=np.float64),
        stack([ki.waypoints for ki in g], dtype=np.float64),
        stack([ki.knots for ki in g], dtype=np.float64),
        np.array([ki.psi_d for ki in g], dtype=np.float64),
        stack([ki.sensor_p for ki in g], dtype=np.float64),
        noise,
        int(first.ctrl_kind),
        stack([ki.ctrl_p for ki in g], dtype=np.float64),
        stack([ki.ctrl_s0 for ki in g], dtype=np.float64),
        int(first.n_int),
        int(first.gr_index),
        np.array([ki.dt for ki in g], dtype=np.float64),
        np.array([ki.n_sub for ki in g], dtype=np.int64),
        np.array([ki.n_ctrl for ki in g], dtype=np.int64),
        np.array([ki.pos_limit for ki in g], dtype=np.float64),
        np.array([ki.tilt_from for ki in g], dtype=np.float64),
        np.array([ki.tail for ki in g], dtype=np.float64),
        False,
        st, rw, gkm, gfx, gfu, gfi,
    )
    if parallel:
        # Runs differ in length (a diverged run ends early): hand them out one at a time.
        with numba.parallel_chunksize(1):
            _batch_parallel(*args)
    else:
        _batch_serial(*args)
    ii = np.asarray(idx)
    status[ii] = st
    rows[ii] = rw
    km[ii] = gkm
    fx[ii] = gfx
    fu[ii] = gfu
    fi[ii, :n_int] = gfi


def default_threads() -> int:
    """Cores available to this process (the numba thread count of the parallel kernel)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1
