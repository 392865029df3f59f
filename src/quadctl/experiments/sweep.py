"""Monte Carlo sweeps: many runs of one scenario with drawn parameters, chunk by chunk.

A sweep is fixed by its plan (`SweepPlan`): the scenario, the number of runs, the base seed, the
fixed overrides (``--set``) and the varied keys (``--vary``, see `quadctl.experiments.vary`). Run i
uses seed ``base_seed + i`` and the i-th drawn value of every varied key; so any row can be
replayed alone with the command in its ``replay`` column::

    quadctl simulate SCENARIO --seed S --set KEY=VALUE ...

which gives the same metrics bit for bit. The plan is named by the scenario's ``name`` (as
``quadctl simulate`` names its runs); its default directory carries a short hash of what the
command changes (`default_directory`).

Runs are grouped in chunks of `SweepPlan.chunk_size`; each chunk is one call of the batched kernel
(`quadctl.sim.batch`) and one file ``chunks/chunk-NNNNN.parquet``, written to a temporary name and
renamed. A killed sweep loses at most the chunks in flight; ``resume=True`` runs only the missing
chunks, and the final table equals that of an uninterrupted sweep. The executor ("local": the
batch kernel on this machine's cores, a few chunks at a time; "dask": chunks sent to a Dask
cluster) never changes a result.

What a sweep does besides its runs is kept small, so that short missions run at the kernel's
speed: a scenario is validated once per distinct set of overrides (`cached_scenario`), a chunk's
table is built column by column from the batch's arrays (`metric_columns`, the values of
`summary_metrics` run by run), the replay commands from the parts runs share, the chunk files
joined as Arrow tables, and each chunk's rows formatted as CSV text as it completes, while
other chunks fly (`runs.csv` is joined from them: `_write_csv`). The figures are drawn by a
process forked at the start (`quadctl.plotting.render.Painter`): it imports matplotlib while the
runs start and draws while the tables are written.

Output directory::

    sweep.json          the plan (checked by --resume)
    chunks/             one Parquet file per chunk
    runs.parquet        all rows, sorted by run index (also runs.csv)
    summary.json        success rate, p5/p50/p95/mean of every metric over completed runs
    figures/            histograms of the metrics, scatter of metrics against varied keys
"""

from __future__ import annotations

import copy
import json
import math
import os
import shlex
import sys
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from quadctl._blas import one_blas_thread
from quadctl._jit import LANES
from quadctl.experiments.loader import (
    ScenarioError,
    apply_override,
    scenario_data,
    validate_scenario,
)
from quadctl.experiments.vary import Vary, parse_vary, toml_literal

# Runs per chunk: a multiple of the lane group (`quadctl._jit.LANES` = 32), so that a chunk of
# runs of one scenario flies as full lane groups. With 100 (before 0.6.0) every chunk had 4 runs
# left over, which took the scalar loop at 2.4x the cost of a run in lanes: 5-8 % of a sweep.
DEFAULT_CHUNK_SIZE = 96
# Short missions get larger chunks (`default_chunk_size`): about this many plant steps per chunk,
# so that a chunk's Python (scenario, table, Parquet file: ~13 ms under the GIL) stays small
# beside its compiled runs. With 96 runs of 5 s a sweep of 20000 runs reached 0.74 of the
# kernel's throughput (benchmarks/pipeline.py); with 416, the kernel's.
CHUNK_STEPS = 2_000_000
MAX_DEFAULT_CHUNK_SIZE = 2048
SWITCH_INTERVAL = 0.0005        # Python's thread switch interval while chunks run [s]
MAX_SEED = 2**63 - 1            # seeds go through int64 arrays in a batch
MANIFEST = "sweep.json"
PREFIX_COLUMNS = ("run", "seed")
STATUS_COLUMNS = ("status", "reason", "t_end")


class SweepError(ScenarioError):
    """A sweep cannot start or resume (one-line message); nothing has been written."""


@dataclass(frozen=True)
class SweepPlan:
    """Everything that fixes a sweep's results.

    Attributes
    ----------
    scenario : str
        The scenario as given (a name or a TOML path); used in replay commands.
    name : str
        The scenario's name.
    data : dict
        The scenario's raw TOML data (sent to workers, which rebuild each run from it).
    runs : int
        Number of runs.
    seed : int
        Base seed: run i uses seed + i.
    vary : tuple of Vary
        The varied keys.
    sets : tuple of (key, value)
        Fixed overrides, applied before the varied values.
    chunk_size : int
        Runs per chunk (per kernel call and per chunk file).
    scenario_seed : int, optional
        The scenario's own ``sim.seed`` (the default base seed), for the default directory.
    default_chunk : int, optional
        `default_chunk_size` of the plan's mission, for the default directory.
    """

    scenario: str
    name: str
    data: dict = field(repr=False)
    runs: int
    seed: int
    vary: tuple
    sets: tuple
    chunk_size: int = DEFAULT_CHUNK_SIZE
    scenario_seed: int | None = field(default=None, repr=False, compare=False)
    default_chunk: int = field(default=DEFAULT_CHUNK_SIZE, repr=False, compare=False)

    @property
    def origin(self) -> str:
        return f"scenario '{self.name}'"

    @property
    def keys(self) -> tuple:
        return tuple(v.key for v in self.vary)

    @property
    def n_chunks(self) -> int:
        return -(-self.runs // self.chunk_size)

    def chunk_runs(self, c: int) -> range:
        return range(c * self.chunk_size, min((c + 1) * self.chunk_size, self.runs))

    def seed_of(self, i: int) -> int:
        return self.seed + i

    @cached_property
    def draws(self) -> dict:
        """Drawn values of every varied key for all runs (independent of chunking)."""
        return {v.key: v.draw(self.runs, self.seed) for v in self.vary}

    def overrides(self, i: int) -> dict:
        """All overrides of run i: the fixed ones, then the drawn ones."""
        out = dict(self.sets)
        out.update({k: vals[i] for k, vals in self.draws.items()})
        return out

    def replay(self, i: int) -> str:
        """The `quadctl simulate` command that reproduces run i."""
        parts = ["quadctl", "simulate", self.scenario, "--seed", str(self.seed_of(i))]
        for key, value in self.overrides(i).items():
            parts += ["--set", f"{key}={toml_literal(value)}"]
        return " ".join(shlex.quote(p) for p in parts)

    def replays(self, runs) -> list[str]:
        """`replay(i)` for every i of `runs`, built from the parts runs share."""
        head = " ".join(shlex.quote(p) for p in ("quadctl", "simulate", self.scenario))
        fixed = "".join(f" --set {shlex.quote(f'{k}={toml_literal(v)}')}"
                        for k, v in self.sets if k not in self.draws)
        drawn = [[f" --set {shlex.quote(f'{k}={toml_literal(vals[i])}')}" for i in runs]
                 for k, vals in self.draws.items()]
        return [f"{head} --seed {self.seed_of(i)}{fixed}" + "".join(d[j] for d in drawn)
                for j, i in enumerate(runs)]

    def task(self, c: int) -> dict:
        """The self-contained description of chunk c that a worker runs (plain data only)."""
        runs = list(self.chunk_runs(c))
        return {
            "data": self.data,
            "origin": self.origin,
            "sets": [[k, v] for k, v in self.sets],
            "runs": runs,
            "seeds": [self.seed_of(i) for i in runs],
            "values": {k: [vals[i] for i in runs] for k, vals in self.draws.items()},
            "kinds": {v.key: v.column_kind() for v in self.vary},
        }

    def manifest(self) -> dict:
        """The content of sweep.json: what --resume checks."""
        from quadctl import __version__

        return {
            "kind": "quadctl-sweep",
            "scenario": self.scenario,
            "scenario_data": self.data,
            "runs": self.runs,
            "seed": self.seed,
            "vary": [f"{v.key}={v.text}" for v in self.vary],
            "set": [f"{k}={toml_literal(v)}" for k, v in self.sets],
            "chunk_size": self.chunk_size,
            "quadctl_version": __version__,
        }


def default_chunk_size(plant_steps: float, lanes: int = LANES) -> int:
    """Runs per chunk for runs of `plant_steps` plant steps each: `DEFAULT_CHUNK_SIZE` (96)
    for the paper's 45 s missions at 1 kHz, more for shorter ones, about `CHUNK_STEPS` plant
    steps per chunk; always a multiple of the lane group, at most `MAX_DEFAULT_CHUNK_SIZE`.
    E.g. 416 for 5 s at 1 kHz."""
    want = CHUNK_STEPS / max(float(plant_steps), 1.0)
    size = lanes * math.ceil(want / lanes)
    return int(min(max(size, DEFAULT_CHUNK_SIZE), MAX_DEFAULT_CHUNK_SIZE))


def plan_sweep(scenario: str, runs: int, *, vary: Sequence[str | Vary] = (),
               sets: Mapping[str, Any] | None = None, seed: int | None = None,
               chunk_size: int | None = None) -> SweepPlan:
    """Check a sweep's inputs and fix its plan; raises `ScenarioError` (one line) if invalid.

    Parameters
    ----------
    scenario : str
        A named scenario or a TOML path.
    runs : int
        Number of runs (>= 1).
    vary : sequence of str or Vary
        ``KEY=SPEC`` items (see `quadctl.experiments.vary`).
    sets : mapping, optional
        Fixed overrides, dotted key to value (as ``--set``).
    seed : int, optional
        Base seed (run i uses seed + i); default the scenario's ``sim.seed``.
    chunk_size : int, optional
        Runs per chunk; default `default_chunk_size` of the scenario's mission (with the
        fixed overrides): 96 runs of 45 s at 1 kHz, 416 of 5 s. Stored in the plan (sweep.json).
    """
    if runs < 1:
        raise SweepError(f"--runs {runs}: must be >= 1")
    if chunk_size is not None and chunk_size < 1:
        raise SweepError(f"--chunk-size {chunk_size}: must be >= 1")
    if seed is not None and seed < 0:
        raise SweepError(f"--seed {seed}: must be a non-negative integer")
    sets = dict(sets or {})
    if "sim.seed" in sets:
        raise SweepError("--set sim.seed: the seeds of a sweep are --seed + run index; use --seed")
    specs = tuple(v if isinstance(v, Vary) else parse_vary(v) for v in vary)
    seen = set()
    for v in specs:
        if v.key == "sim.seed":
            raise SweepError("--vary sim.seed: the seeds of a sweep are --seed + run index; "
                             "use --seed")
        if v.key in seen:
            raise SweepError(f"--vary {v.key}: given twice")
        if v.key in sets:
            raise SweepError(f"--vary {v.key}: also given with --set")
        seen.add(v.key)
    data, label = scenario_data(scenario)
    base = build_scenario(data, list(sets.items()), f"scenario '{label}'")
    default_chunk = default_chunk_size(base.duration / base.sim.dt)
    chunk_size = default_chunk if chunk_size is None else chunk_size
    plan = SweepPlan(scenario=str(scenario), name=base.name, data=data, runs=int(runs),
                     seed=int(base.sim.seed if seed is None else seed), vary=specs,
                     sets=tuple(sets.items()), chunk_size=int(chunk_size),
                     scenario_seed=int(base.sim.seed), default_chunk=default_chunk)
    if plan.seed + plan.runs - 1 > MAX_SEED:
        raise SweepError(f"--seed {plan.seed} with --runs {plan.runs}: the last run's seed "
                         f"would exceed {MAX_SEED} (2^63 - 1)")
    if specs:
        # Every key must exist and take its spec's values: try run 0, else a central value.
        try:
            build_scenario(data, list(plan.overrides(0).items()), plan.origin)
        except ScenarioError as first:
            central = dict(plan.sets)
            central.update({v.key: _central(v) for v in specs})
            try:
                build_scenario(data, list(central.items()), plan.origin)
            except ScenarioError:
                raise first from None
    return plan


def _central(v: Vary):
    if v.dist == "uniform":
        return 0.5 * (v.args[0] + v.args[1])
    return v.args[0]


def build_scenario(data: dict, overrides: Sequence, origin: str):
    """The scenario of raw TOML `data` with `overrides` (key, value) applied in order, exactly as
    `load_scenario` does for ``quadctl simulate --set``."""
    d = copy.deepcopy(data)
    for key, value in overrides:
        apply_override(d, key, copy.deepcopy(value))
    return validate_scenario(d, origin)


SCENARIO_CACHE_SIZE = 256
"""Validated scenarios kept per process, by override set: a sweep validates each distinct set
once, not once per chunk (a continuous --vary draws a new set for every run)."""

_SCENARIOS: OrderedDict = OrderedDict()
_SCENARIOS_LOCK = threading.Lock()


def cached_scenario(data: dict, overrides: Sequence, origin: str):
    """`build_scenario`, or its `ScenarioError`, remembered for the last `SCENARIO_CACHE_SIZE`
    override sets of the same `data` object (the entry holds `data`, so its id stays its own)."""
    try:
        tag = (id(data), origin, json.dumps([[k, v] for k, v in overrides]))
    except TypeError:       # a value JSON cannot write (a TOML date): not cached
        tag = None
    if tag is None:
        return _built(data, overrides, origin)
    with _SCENARIOS_LOCK:       # chunks run side by side: one of them validates a new set
        hit = _SCENARIOS.get(tag)
        if hit is not None:
            _SCENARIOS.move_to_end(tag)
            return hit[1]
        sc = _built(data, overrides, origin)
        _SCENARIOS[tag] = (data, sc)
        while len(_SCENARIOS) > SCENARIO_CACHE_SIZE:
            _SCENARIOS.popitem(last=False)
    return sc


def _built(data, overrides, origin):
    try:
        return build_scenario(data, overrides, origin)
    except ScenarioError as exc:
        return exc


def run_chunk(task: dict, *, parallel: bool = True, threads: int | None = None, stop=None):
    """Run one chunk (a `SweepPlan.task`) and return its rows as a DataFrame.

    `parallel`, `threads` and `stop` are passed to `quadctl.sim.batch.run_batch`.

    Runs whose drawn values are invalid become rows with status "invalid" and the error message;
    diverged runs are rows with status "diverged" and the kernel's reason. The rows are built
    column by column from the batch's arrays (`metric_columns`), not run by run.
    """
    import pandas as pd

    from quadctl.sim.batch import run_batch
    from quadctl.sim.kernel import M_T_END, REASONS

    runs, seeds, values = task["runs"], task["seeds"], task["values"]
    keys = list(values)
    n = len(runs)
    sets = [tuple(kv) for kv in task["sets"]]
    base = cached_scenario(task["data"], sets, task["origin"])
    if isinstance(base, ScenarioError):
        raise base
    if keys:
        scen = [cached_scenario(task["data"], sets + [(k, values[k][j]) for k in keys],
                                task["origin"]) for j in range(n)]
    else:
        scen = [base] * n
    ok = np.array([not isinstance(s, ScenarioError) for s in scen], dtype=bool)
    at = np.flatnonzero(ok)
    # Runs of one scenario next to each other, so that the batch flies them in lane groups
    # (a list --vary alternates its values run by run). Row b of the batch is run at[b] of the
    # chunk; each run has its own seed, so the order changes no bit of any run.
    at = at[np.argsort([id(scen[j]) for j in at], kind="stable")]
    batch = run_batch([scen[j] for j in at], [seeds[j] for j in at], parallel=parallel,
                      threads=threads, stop=stop)
    status = np.full(n, "invalid", dtype=object)
    reason = np.array([str(s) if isinstance(s, ScenarioError) else "" for s in scen],
                      dtype=object)
    t_end = np.full(n, math.nan)
    codes = batch.status_code
    status[at] = np.where(codes == 0, "completed", "diverged")
    reason[at] = [REASONS[int(c)] for c in codes]
    t_end[at] = batch.kernel_metrics[:, M_T_END]
    cols = {"run": np.asarray(runs, dtype=np.int64), "seed": np.asarray(seeds, dtype=np.int64)}
    for k in keys:
        cols[k] = _column(pd.Series(values[k]), task["kinds"][k])
    cols.update(status=pd.Series(status.tolist()), reason=pd.Series(reason.tolist()),
                t_end=t_end)
    # Metric columns as the run-by-run rows had them: every key some row has (an invalid row
    # has those of the sweep's own controller), NaN where a row has none.
    measured = metric_columns(batch)
    keys_of_invalid = ()
    if not ok.all():
        from quadctl.analysis.metrics import METRIC_KEYS, SMC_METRIC_KEYS

        keys_of_invalid = METRIC_KEYS + (SMC_METRIC_KEYS if base.controller.gr_hat_index >= 0
                                         else ())
    for key in dict.fromkeys([*keys_of_invalid, *measured]):
        col = np.full(n, math.nan)
        if key in measured:
            col[at] = measured[key]
        cols[key] = col
    return pd.DataFrame(cols)


def metric_columns(batch) -> dict:
    """`BatchResult.metrics(i)` of every run i of `batch` as columns, computed on its arrays
    at once: the same keys, in the same order, and the same values bit for bit as the run-by-run
    `quadctl.analysis.metrics.summary_metrics` (the sliding-mode keys only if a run has them,
    NaN for the other runs). Checked against it on the first run of every batch: should the two
    ever differ (a metric added to one and not the other), the run-by-run values are used."""
    from quadctl.analysis.metrics import METRIC_KEYS, SMC_METRIC_KEYS, slack_values
    from quadctl.sim import kernel as K

    n = len(batch)
    if n == 0:
        return {}
    km = batch.kernel_metrics
    fx, fu, fi = batch.final_x, batch.final_u, batch.final_int
    rows = km[:, K.M_ROWS]
    nan = math.nan
    with np.errstate(divide="ignore", invalid="ignore"):
        tilt = km[:, K.M_MAX_TILT_5]
        enter = km[:, K.M_T_ENTER]
        out = {
            "final_position_error_m": km[:, K.M_FINAL_ERR].copy(),
            "final_x_m": fx[:, 0].copy(),
            "final_y_m": fx[:, 1].copy(),
            "final_z_m": km[:, K.M_FINAL_Z].copy(),
            "min_z_m": km[:, K.M_MIN_Z].copy(),
            "rms_error_x_m": np.sqrt(km[:, K.M_SSE_X] / rows),
            "rms_error_y_m": np.sqrt(km[:, K.M_SSE_Y] / rows),
            "rms_error_z_m": np.sqrt(km[:, K.M_SSE_Z] / rows),
            "max_position_error_m": km[:, K.M_MAX_ERR].copy(),
            "max_tilt_deg_after_5s": np.where(tilt >= 0.0, np.degrees(tilt), nan),
            "u1_rms_minus_g": np.sqrt(km[:, K.M_SS_U1G] / rows),
            "tv_u2": km[:, K.M_TV_U2].copy(),
            "tv_u3": km[:, K.M_TV_U3].copy(),
            "t_below_z0_s": np.where(enter >= 0, enter, nan),
            "max_rotor_force_N": km[:, K.M_MAX_F].copy(),
            "saturated_fraction": km[:, K.M_SAT] / rows,
        }
        empty = rows == 0
        for v in out.values():
            v[empty] = nan
        # Sliding-mode metrics, per controller layout (the internals' order).
        groups: dict = {}
        for i, sc in enumerate(batch.scenarios):
            ctrl = sc.controller
            if ctrl.gr_hat_index >= 0:
                groups.setdefault(tuple(ctrl.internals), []).append(i)
        if groups:
            for k in SMC_METRIC_KEYS:
                out[k] = np.full(n, nan)
        for names, idx in groups.items():
            g = np.asarray(idx)
            u5, u6 = slack_values(fx[g], fu[g, 0], fi[g, names.index("r1")],
                                  fi[g, names.index("r2")])
            m = km[g]
            cols = {
                "u5_est_error_final": np.abs(u5 - fi[g, names.index("u5_hat")]),
                "u6_est_error_final": np.abs(u6 - fi[g, names.index("u6_hat")]),
                "g_r_est_error_last5s": np.where(m[:, K.M_GR_N] > 0,
                                                 m[:, K.M_GR_ERR] / m[:, K.M_GR_N], nan),
                "g_r_est_error_first5s_below_z0": np.where(
                    m[:, K.M_GR_N_EARLY] > 0, m[:, K.M_GR_ERR_EARLY] / m[:, K.M_GR_N_EARLY],
                    nan),
            }
            for k, v in cols.items():
                v[rows[g] == 0] = nan
                out[k][g] = v
    if list(out)[:len(METRIC_KEYS)] != list(METRIC_KEYS) or not _same(out, batch.metrics(0)):
        # The run-by-run metrics and these disagree: trust the run-by-run ones.
        per_run = [batch.metrics(i) for i in range(n)]
        keys = list(dict.fromkeys(k for m in per_run for k in m))
        return {k: np.array([m.get(k, nan) for m in per_run], dtype=float) for k in keys}
    return out


def _same(columns: dict, first: dict) -> bool:
    """Row 0 of `columns` is the metrics dict `first` (a column `first` lacks is NaN there)."""
    if not set(first) <= set(columns):
        return False
    for k, col in columns.items():
        a, b = float(col[0]), first.get(k, math.nan)
        if not (a == b or (math.isnan(a) and math.isnan(b))):
            return False
    return True


def _column(series, kind: str):
    if kind == "float":
        return series.astype("float64")
    if kind == "int":
        return series.astype("int64")
    if kind == "bool":
        return series.astype("bool")
    if kind == "str":
        return series.astype("object")
    return series.map(toml_literal).astype("object")


def _dask_chunk(task: dict):
    """What a Dask worker runs: one chunk with the single-threaded, GIL-free kernel (the
    worker's threads and processes provide the parallelism). BLAS has one thread there: Dask's
    nanny starts its workers with ``OPENBLAS_NUM_THREADS=1`` (and OMP, MKL), its default
    ``distributed.nanny.pre-spawn-environ`` (`quadctl._blas` cannot set it from a worker
    thread)."""
    return run_chunk(task, parallel=False)


@dataclass(frozen=True, eq=False)
class SweepOutcome:
    """A finished sweep: its directory, its table (one row per run) and its summary."""

    directory: Path
    table: Any
    summary: dict
    chunks_run: int
    seconds: float


def default_directory(plan: SweepPlan) -> Path:
    """``sweeps/<name>-<runs>/`` for a sweep of the scenario as it is, else
    ``sweeps/<name>-<runs>-<hash>/`` with a short hash of what the command changes (--vary,
    --set, --seed other than the scenario's, --chunk-size other than the default for its
    mission, `default_chunk_size`), so that two different plans never meet in one default
    directory."""
    plain = f"{plan.name}-{plan.runs}"
    changes = {}
    if plan.vary:
        changes["vary"] = [f"{v.key}={v.text}" for v in plan.vary]
    if plan.sets:
        changes["set"] = [f"{k}={toml_literal(v)}" for k, v in plan.sets]
    if plan.scenario_seed is None or plan.seed != plan.scenario_seed:
        changes["seed"] = plan.seed
    if plan.chunk_size != plan.default_chunk:
        changes["chunk_size"] = plan.chunk_size
    if not changes:
        return Path("sweeps") / plain
    from quadctl.experiments.outputs import short_hash

    return Path("sweeps") / f"{plain}-{short_hash(changes)}"


def sweep_state(directory, manifest: dict | None = None) -> dict:
    """What a sweep directory holds: {"chunks": files saved, "n_chunks": chunks of its plan,
    "complete": all chunks and runs.parquet are there} (n_chunks None if its sweep.json is
    unreadable)."""
    d = Path(directory)
    if manifest is None:
        try:
            manifest = json.loads((d / MANIFEST).read_text())
        except (OSError, ValueError):
            manifest = None
    saved = len(list((d / "chunks").glob("chunk-*.parquet"))) if (d / "chunks").is_dir() else 0
    try:
        n = -(-int(manifest["runs"]) // int(manifest["chunk_size"]))
    except (TypeError, KeyError, ValueError, ZeroDivisionError):
        n = None
    return {"chunks": saved, "n_chunks": n,
            "complete": n is not None and saved >= n and (d / "runs.parquet").is_file()}


def describe_plan(manifest: dict) -> str:
    """A sweep.json in one short line: scenario, runs, seed, --vary and --set."""
    parts = [str(manifest.get("scenario", "?")), f"--runs {manifest.get('runs', '?')}",
             f"--seed {manifest.get('seed', '?')}"]
    parts += [f"--vary {v}" for v in manifest.get("vary") or []]
    parts += [f"--set {v}" for v in manifest.get("set") or []]
    text = " ".join(parts)
    return text if len(text) <= 120 else text[:117] + "..."


def _state_text(state: dict) -> str:
    if state["complete"]:
        return "complete"
    total = "?" if state["n_chunks"] is None else state["n_chunks"]
    return f"incomplete: {state['chunks']} of {total} chunks saved"


def chunk_path(directory: Path, c: int) -> Path:
    return Path(directory) / "chunks" / f"chunk-{c:05d}.parquet"


def run_sweep(plan: SweepPlan, out=None, *, executor: str = "local", scheduler: str | None = None,
              resume: bool = False, progress: bool | None = None, figures: bool = True,
              n_workers: int | None = None, on_chunk: Callable[[int], None] | None = None
              ) -> SweepOutcome:
    """Run (or finish) a sweep and write its outputs.

    Parameters
    ----------
    plan : SweepPlan
        From `plan_sweep`.
    out : path, optional
        Output directory; default `default_directory` (``sweeps/<name>-<runs>[-<hash>]/``).
        A directory that holds a sweep is refused unless `resume` and the same plan; the
        message says what is there (complete or not, which plan) and what to do.
    executor : {"local", "dask"}
        "local": the batch kernel on this machine's cores; "dask": chunks sent to a Dask
        cluster.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``); without it a LocalCluster on
        127.0.0.1 is started for the sweep and closed after it.
    resume : bool
        Finish the sweep already in `out` (its sweep.json must match `plan`).
    progress : bool, optional
        Show a progress bar on stderr; default: when stderr is a terminal.
    figures : bool
        Write the figures.
    n_workers : int, optional
        Workers of the LocalCluster (default: the cores available).
    on_chunk : callable, optional
        Called with the chunk index after each chunk file is written.
    """
    if executor not in ("local", "dask"):
        raise SweepError(f"--executor {executor}: allowed: local, dask")
    if scheduler and executor != "dask":
        raise SweepError("--scheduler needs --executor dask")
    if executor == "dask":
        _require("pyarrow", "dask")
        _require("distributed", "dask")
    else:
        _require("pyarrow", "sweep")
    d = Path(out) if out is not None else default_directory(plan)
    manifest = d / MANIFEST
    wanted = _normal(plan.manifest())
    found = None
    if manifest.is_file():
        try:
            found = _normal(json.loads(manifest.read_text()))
        except (OSError, ValueError) as exc:
            raise SweepError(f"{d}/ holds a sweep whose {MANIFEST} cannot be read ({exc}); "
                             "choose another --out") from None
    diff = [] if found is None else [
        k for k in sorted(set(wanted) | set(found)) if wanted.get(k) != found.get(k)]
    state = sweep_state(d, found)
    if resume:
        if found is None:
            raise SweepError(f"--resume: no sweep to resume in {d}/ ({MANIFEST} not found)")
        if diff:
            k = diff[0]
            raise SweepError(
                f"--resume: {d}/ holds a different sweep ({_state_text(state)}: "
                f"{describe_plan(found)}), which differs in {k} ({_short(found.get(k))} there, "
                f"{_short(wanted.get(k))} now); choose another --out for this one")
    elif found is not None and not diff:
        if state["complete"]:
            raise SweepError(f"{d}/ already holds this sweep, complete ({plan.runs} runs): "
                             "nothing to run; pass --resume to rewrite its tables and figures, "
                             "or choose another --out")
        raise SweepError(f"{d}/ holds this sweep, interrupted ({state['chunks']} of "
                         f"{plan.n_chunks} chunks saved): pass --resume to finish it")
    elif found is not None:
        k = diff[0]
        raise SweepError(f"{d}/ holds another sweep ({_state_text(state)}: "
                         f"{describe_plan(found)}), which differs in {k} "
                         f"({_short(found.get(k))} there, {_short(wanted.get(k))} now); choose "
                         "another --out")
    elif (d / "chunks").exists():
        raise SweepError(f"{d}/ holds chunks but no {MANIFEST}: not a sweep quadctl can finish; "
                         "choose another --out")
    new_dir = not d.exists()
    (d / "chunks").mkdir(parents=True, exist_ok=True)
    if not resume:
        _atomic_text(manifest, json.dumps(plan.manifest(), indent=2))
    for stale in (d / "chunks").glob("*.part"):
        stale.unlink()
    todo = [c for c in range(plan.n_chunks) if not chunk_path(d, c).is_file()]
    done_runs = plan.runs - sum(len(plan.chunk_runs(c)) for c in todo)
    # The figures' process, forked now: it imports matplotlib while the runs start.
    painter = _painter() if figures else None
    try:
        bar = _progress(plan.runs, done_runs, progress, plan.name)
        t0 = time.perf_counter()

        # Each chunk's rows as CSV text, formatted here while other chunks fly: `runs.csv` is
        # then joined from them instead of formatted after the last chunk (`_write_csv`).
        csv_parts: dict = {}

        def finish(c, df):
            df["replay"] = plan.replays(df["run"].tolist())
            _write_chunk(df, chunk_path(d, c))
            csv_parts[c] = _csv_part(df)
            bar.update(len(df))
            if on_chunk is not None:
                on_chunk(c)

        try:
            if executor == "local":
                _run_local(plan, todo, finish)
            elif todo:
                _run_dask(plan, todo, scheduler, n_workers, finish)
        except SweepError:
            # Nothing ran (e.g. no scheduler at that address): leave no half-started sweep behind.
            if not resume and not any((d / "chunks").iterdir()):
                manifest.unlink(missing_ok=True)
                (d / "chunks").rmdir()
                if new_dir and not any(d.iterdir()):
                    d.rmdir()
            raise
        finally:
            bar.close()
        seconds = time.perf_counter() - t0
        table = collect(d, plan)
        summary = summarize(table, plan)
        summary["wall_seconds_this_invocation"] = seconds
        _write_outputs(d, table, summary, plan, figures, painter, csv_parts)
        return SweepOutcome(directory=d, table=table, summary=summary, chunks_run=len(todo),
                            seconds=seconds)
    finally:
        if painter is not None:
            painter.close()


def _painter():
    # pandas is imported here, before the fork: the chunks need it in this process before their
    # first run anyway (`run_chunk`), and the painter then has it without importing it again
    # (~0.4 s of CPU that took a core from the first chunks).
    import pandas  # noqa: F401

    from quadctl.plotting.render import Painter

    return Painter.start(("quadctl.plotting.sweep_figures",))


def _run_local(plan, todo, finish):
    """Run the chunks `todo` on this machine and `finish` each one in this thread as it
    completes (in chunk order among those done together).

    Two runs per core compute at once (`2 x default_threads()` threads in all), spread over up
    to that many chunks in flight: one chunk's set-up, table and files (Python, under the GIL)
    then overlap other chunks' compiled runs, and the cores do not idle between chunks. On 2
    cores, 1000 runs of 45 s went from 7.5 M vehicle-steps/s one chunk at a time to ~10.

    While the chunks run, BLAS has one thread (`quadctl._blas.one_blas_thread`) and Python's
    thread switch interval is `SWITCH_INTERVAL` (0.5 ms, not the default 5 ms): a run that ends
    needs the GIL back to start the next one, and with short missions (5 s, ~1 ms of compiled
    work) a thread holding the GIL for a few milliseconds of table building would otherwise idle
    a core each time.

    On an interrupt or an error, the chunks in flight stop after their current run; those that
    had completed are still written (no finished work is lost); then the first exception is
    raised.
    """
    switch = sys.getswitchinterval()
    sys.setswitchinterval(min(switch, SWITCH_INTERVAL))
    try:
        with one_blas_thread():
            _run_chunks(plan, todo, finish)
    finally:
        sys.setswitchinterval(switch)


def _run_chunks(plan, todo, finish):
    from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait

    from quadctl.sim.batch import BatchCancelled, default_threads

    pending = list(todo)
    budget = 2 * default_threads()
    k = max(1, min(budget, len(pending)))       # chunks in flight
    threads = max(1, budget // k)               # threads of each chunk's batch
    stop = threading.Event()
    errors: list = []
    with ThreadPoolExecutor(k) as pool:
        running: dict = {}

        def collect_done(futures):
            for f in sorted(futures, key=running.get):
                c = running.pop(f)
                if f.exception() is None:
                    finish(c, f.result())
                else:
                    errors.append(f.exception())

        try:
            while (pending or running) and not errors:
                while pending and len(running) < k:
                    c = pending.pop(0)
                    f = pool.submit(run_chunk, plan.task(c), parallel=threads > 1,
                                    threads=threads, stop=stop)
                    running[f] = c
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                collect_done(done)
        except BaseException as exc:   # an interrupt, or an error in `finish`
            errors.append(exc)
        if errors:
            stop.set()
            collect_done(list(running))        # waits for each chunk to complete or stop
            # The first error that is not a consequence of the stop.
            raise next((e for e in errors if not isinstance(e, BatchCancelled)), errors[0])


def _run_dask(plan, todo, scheduler, n_workers, finish):
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise SweepError(f"--scheduler {scheduler}: cannot connect: {exc}") from None
    else:
        from quadctl.sim.batch import default_threads

        cluster = LocalCluster(n_workers=n_workers or default_threads(), threads_per_worker=1,
                               processes=True, host="127.0.0.1", dashboard_address=None)
        client = Client(cluster)
    try:
        futures = {client.submit(_dask_chunk, plan.task(c), pure=False): c for c in todo}
        for fut in as_completed(futures):
            finish(futures[fut], fut.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def collect(directory, plan: SweepPlan):
    """The table of all chunks of a finished sweep, sorted by run index (read and joined as
    Arrow tables, converted to pandas once, as `pandas.read_parquet` converts each file)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    parts = [pq.read_table(chunk_path(directory, c)) for c in range(plan.n_chunks)]
    table = pa.concat_tables(parts, promote_options="default").to_pandas()
    table = table.sort_values("run", kind="stable").reset_index(drop=True)
    first = [*PREFIX_COLUMNS, *plan.keys, *STATUS_COLUMNS]
    rest = [c for c in table.columns if c not in first and c != "replay"]
    return table[first + rest + ["replay"]]


def summarize(table, plan: SweepPlan) -> dict:
    """Success rate and p5/p50/p95/mean of every metric over the completed runs."""
    from quadctl import __version__

    status = table["status"]
    n = len(table)
    completed = table[status == "completed"]
    metric_cols = [c for c in table.columns if c not in (*PREFIX_COLUMNS, *plan.keys,
                                                           *STATUS_COLUMNS, "replay")]
    stats = {}
    for c in metric_cols:
        v = completed[c].to_numpy(dtype=float)
        v = v[np.isfinite(v)]
        if len(v):
            p5, p50, p95 = np.percentile(v, [5, 50, 95])
            stats[c] = {"p5": float(p5), "p50": float(p50), "p95": float(p95),
                        "mean": float(v.mean()), "n": len(v)}
        else:
            stats[c] = {"p5": None, "p50": None, "p95": None, "mean": None, "n": 0}
    counts = {s: int((status == s).sum()) for s in ("completed", "diverged", "invalid")}
    reasons = {str(k): int(v) for k, v in table["reason"].value_counts().sort_index().items()}
    return {
        "scenario": plan.name,
        "runs": n,
        "seeds": [plan.seed, plan.seed + plan.runs - 1],
        "varied": {v.key: v.text for v in plan.vary},
        "set": {k: toml_literal(v) for k, v in plan.sets},
        **counts,
        "success_rate": counts["completed"] / n if n else math.nan,
        "reasons": reasons,
        "metrics_over": "completed runs",
        "metrics": stats,
        "quadctl_version": __version__,
    }


def _write_outputs(d: Path, table, summary: dict, plan: SweepPlan, figures: bool,
                   painter=None, csv_parts: dict | None = None) -> None:
    """The tables, the summary and the figures (drawn by `painter`, if given, while the tables
    are written). `csv_parts`: chunk index -> `_csv_part` of the chunks run now (`_write_csv`)."""
    if figures and painter is not None:
        painter.send("quadctl.plotting.sweep_figures:sweep_figures", table, plan.keys,
                     d / "figures")
    _atomic(d / "runs.parquet", lambda p: table.to_parquet(p, index=False))
    _atomic(d / "runs.csv", lambda p: _write_csv(p, table, plan, csv_parts or {}))
    _atomic_text(d / "summary.json", json.dumps(_jsonable(summary), indent=2))
    if figures and painter is not None:
        painter.result()
    elif figures:
        from quadctl.plotting.sweep_figures import sweep_figures

        sweep_figures(table, plan.keys, d / "figures")


def _csv_part(df) -> tuple:
    """A chunk's rows as `runs.csv` holds them (`DataFrame.to_csv` without header or index,
    sorted by run as `collect` sorts them), with the columns and dtypes they were formatted
    with."""
    rows = df.sort_values("run", kind="stable")
    return tuple(df.columns), tuple(df.dtypes), rows.to_csv(index=False, header=False)


def _write_csv(path: Path, table, plan: SweepPlan, parts: dict) -> None:
    """`table.to_csv(path, index=False)`, the same bytes, from the chunks' `_csv_part` texts
    when every chunk has one formatted with the table's columns and dtypes (each value is
    formatted on its own, so a chunk's rows read the same alone as in the table; the chunks
    hold consecutive runs, so their texts in chunk order are the table's rows in order). For
    20000 runs of 5 s this moves ~0.8 s of formatting from after the last chunk into the time
    the chunks fly. Otherwise (a resumed sweep's earlier chunks; chunks whose columns differ,
    joined with nulls by `collect`) the table is formatted whole."""
    want = (tuple(table.columns), tuple(table.dtypes))
    if len(parts) != plan.n_chunks or any(parts[c][:2] != want for c in parts):
        table.to_csv(path, index=False)
        return
    with open(path, "w", encoding="utf-8", newline="") as f:
        f.write(table.iloc[:0].to_csv(index=False))
        for c in range(plan.n_chunks):
            f.write(parts[c][2])


def _write_chunk(df, path: Path) -> None:
    _atomic(path, lambda p: df.to_parquet(p, index=False))


def _atomic(path: Path, write) -> None:
    tmp = path.with_name(path.name + ".part")
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:       # an interrupt or an error: no .part is left behind
        Path(tmp).unlink(missing_ok=True)
        raise


def _atomic_text(path: Path, text: str) -> None:
    _atomic(path, lambda p: Path(p).write_text(text))


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _normal(manifest: dict) -> dict:
    """JSON round trip, so that a manifest read back compares equal to a fresh one."""
    return json.loads(json.dumps(manifest, sort_keys=True))


def _short(value) -> str:
    s = json.dumps(value)
    return s if len(s) <= 60 else s[:57] + "..."


def _require(module: str, extra: str) -> None:
    import importlib.util

    if importlib.util.find_spec(module) is None:
        what = "--executor dask" if extra == "dask" else "a sweep"
        raise SweepError(f"{what} needs the optional package '{module}' (extra '{extra}'): "
                         f"pip install \"quadctl[{extra}]\", or pip install \".[{extra}]\" in a "
                         "source checkout")


class _NoBar:
    def update(self, n):
        pass

    def close(self):
        pass


def _progress(total: int, initial: int, enabled: bool | None, name: str):
    """A tqdm bar on stderr (runs done, rate, time left), or nothing."""
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return _NoBar()
    try:
        from tqdm import tqdm
    except ImportError:
        return _NoBar()
    return tqdm(total=total, initial=initial, unit="run", desc=name, file=sys.stderr,
                dynamic_ncols=True, smoothing=0.1)
