"""Command-line interface: thin wrappers that parse, load a scenario, run and write.

Every user error (unknown scenario, bad key or value, bad option, an output directory that
holds something else or is in use) is reported as one line on stderr with exit code 2, and
nothing is written. An interrupt (Ctrl-C) exits with code 130 and one line saying what is left
on disk and what to do.
"""

from __future__ import annotations

import gc
import sys
from pathlib import Path

import click

from quadctl.experiments.loader import ScenarioError, load_scenario, parse_value, scenario_names


class UserError(click.ClickException):
    """A one-line user error, exit code 2."""

    exit_code = 2

    def show(self, file=None):
        click.echo(f"quadctl: error: {self.format_message()}", err=True)


class Interrupted(click.ClickException):
    """Ctrl-C: one line saying what is on disk and what to do, exit code 130."""

    exit_code = 130

    def show(self, file=None):
        msg = self.format_message()
        click.echo(f"quadctl: interrupted{': ' + msg if msg else ''}", err=True)


def _overrides(items) -> dict:
    out = {}
    for item in items:
        if "=" not in item:
            raise UserError(f"--set '{item}': expected key=value, e.g. plant.mass=2.7")
        key, value = item.split("=", 1)
        out[key.strip()] = parse_value(value.strip())
    return out


def _writable_dir(path: Path) -> None:
    """Create the output directory `path` now, so that a bad --out fails before any work."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out '{path}': cannot create the directory ({exc.strerror}: "
                        f"'{exc.filename}')") from None


def _lock_output(directory: Path, option: str = "--out"):
    """Hold the lock of an output directory until the command ends (one quadctl process per
    directory; a lock left by a killed process is taken over, with a note on stderr)."""
    from quadctl.experiments.outputs import OutputError, OutputLock

    command = "quadctl " + " ".join(sys.argv[1:])
    try:
        lock = click.get_current_context().with_resource(
            OutputLock(directory, command, option=option))
    except OutputError as exc:
        raise UserError(str(exc)) from None
    note = lock.note()
    if note:
        click.echo(note, err=True)
    return lock


_COMPILE_NOTICE = []


def _announce_compiles() -> None:
    """Print one line on stderr when a simulation kernel is about to be compiled (not when it
    is loaded from the cache): the first run of each controller kind after an install or an
    upgrade takes that long once."""
    if _COMPILE_NOTICE:
        return
    import numba.core.event as event

    from quadctl import _jit
    from quadctl.sim import kernel, lanes

    cache_dir = _jit.cache_dir

    targets = {kernel.run_mission.py_func: "simulation kernel",
               lanes.run_lanes.py_func: "lane kernel (batches)"}

    class Notice(event.Listener):
        def on_start(self, ev):
            data = ev.data if isinstance(ev.data, dict) else {}
            what = targets.get(getattr(data.get("dispatcher"), "py_func", None))
            if what is None:
                return
            kind = "?"
            for t in data.get("args") or ():
                if hasattr(t, "literal_value") and isinstance(t.literal_value, str):
                    kind = t.literal_value.rsplit("@", 1)[0]
            click.echo(f"quadctl: compiling the {what} for controller '{kind}' once "
                       f"({COMPILE_SECONDS}); cached in {cache_dir()}", err=True)

        def on_end(self, ev):
            pass

    event.register("numba:compile", Notice())
    _COMPILE_NOTICE.append(True)


# Measured on the 2-core machine (0.6.1, a kind's first run, idle machine): each of a kind's
# two loops, the scalar one and the lane one, compiles for 1-2 min; docs/engine.md.
COMPILE_SECONDS = "1-2 min on a 2-core machine"


def _load(scenario: str, sets, seed: int | None = None):
    over = _overrides(sets)
    if seed is not None:
        over["sim.seed"] = seed
    try:
        return load_scenario(scenario, over)
    except ScenarioError as exc:
        raise UserError(str(exc)) from None


class _Group(click.Group):
    """The command group; reports click's usage errors (unknown option, bad option value,
    missing argument) like every other user error: one line on stderr, exit code 2."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, False, **extra)
        try:
            rv = super().main(args, prog_name, complete_var, False, **extra)
        except click.exceptions.UsageError as exc:
            click.echo(f"quadctl: error: {exc.format_message()}", err=True)
            sys.exit(2)
        except click.ClickException as exc:
            exc.show()
            sys.exit(exc.exit_code)
        except click.exceptions.Abort as exc:
            if isinstance(exc.__cause__, KeyboardInterrupt):
                click.echo("quadctl: interrupted", err=True)
                sys.exit(130)
            click.echo("quadctl: aborted", err=True)
            sys.exit(1)
        except KeyboardInterrupt:
            click.echo("quadctl: interrupted", err=True)
            sys.exit(130)
        sys.exit(rv if isinstance(rv, int) else 0)

    def invoke(self, ctx):
        # Ctrl-C inside a command: one line and exit code 130 (click would print an empty
        # line and "Aborted!"). Commands raise `Interrupted` themselves to say more.
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt:
            raise Interrupted("") from None


def _ignore_interrupts() -> None:
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="quadctl")
def cli():
    """quadctl: simulate quadrotors and compare nonlinear flight controllers.

    Reproduces Lee, Kim & Sastry (2009), "Feedback Linearization vs. Adaptive Sliding Mode
    Control for a Quadrotor Helicopter".
    """


@cli.command("scenarios")
def scenarios_cmd():
    """List the named scenarios with a one-line description."""
    names = scenario_names()
    width = max(len(n) for n in names) + 2
    for name in names:
        click.echo(f"{name:{width}s}{load_scenario(name).description}")


@cli.command("simulate")
@click.argument("scenario")
@click.option("--seed", type=click.IntRange(min=0), default=None,
              help="Seed of the run's random generator (default: the scenario's sim.seed).")
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE",
              help="Override a scenario key, e.g. --set plant.ground_effect=true "
                   "--set controller.C.2=50 (repeatable).")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Output directory (default runs/<scenario>-<seed>/, with --set "
                   "runs/<scenario>-<seed>-<hash of the overrides>/).")
@click.option("--no-figures", is_flag=True, help="Write only the time series and summary.json.")
@click.option("--format", "fmt", type=click.Choice(["csv", "parquet"]), default="csv",
              show_default=True, help="Time series as timeseries.csv or timeseries.parquet "
                                      "(needs pyarrow; smaller and faster).")
@click.option("--force", is_flag=True,
              help="Replace a run of another scenario or seed in --out.")
def simulate_cmd(scenario, seed, sets, out, no_figures, fmt, force):
    """Simulate SCENARIO (a named scenario or a TOML file) and write its results.

    The output directory is written all at once: an interrupted run leaves it as it was.
    """
    from quadctl.experiments.outputs import (
        InterruptAfterCommit, OutputError, check_run_directory,
    )

    over = _overrides(sets)
    sc = _load(scenario, sets, seed)
    if fmt == "parquet":
        _require_module("pyarrow", "--format parquet", "sweep")
    out = out or default_run_directory(sc, over)
    _lock_output(out)
    try:
        check_run_directory(out, sc.model_dump_json(), sc.sim.seed, force=force)
    except OutputError as exc:
        raise UserError(str(exc)) from None
    _announce_compiles()
    from quadctl.sim.engine import simulate

    try:
        result = simulate(sc)
        result.save(out, figures=not no_figures, format=fmt, overrides=over)
    except InterruptAfterCommit:
        raise Interrupted(f"{out}/ had just been written, complete") from None
    except KeyboardInterrupt:
        raise Interrupted(f"nothing written; {out}/ is as it was") from None
    m = result.metrics
    click.echo(f"{sc.name} [{result.controller}] seed {result.seed}: {result.status} "
               f"({result.reason}) at t = {result.t_end:.3f} s")
    click.echo(f"  final position error {m['final_position_error_m']:.4f} m, final z "
               f"{m['final_z_m']:.4f} m, min z {m['min_z_m']:.4f} m, max tilt after 5 s "
               f"{m['max_tilt_deg_after_5s']:.2f} deg, rms(u1 - g) {m['u1_rms_minus_g']:.3f}")
    click.echo(f"  wrote {out}/")


def default_run_directory(sc, overrides: dict) -> Path:
    """runs/<name>-<seed>/, and with overrides runs/<name>-<seed>-<hash>/ (a short hash of the
    overrides, which summary.json records): a run with --set never lands on the plain run."""
    base = f"{sc.name}-{sc.sim.seed}"
    if not overrides:
        return Path("runs") / base
    from quadctl.experiments.outputs import short_hash
    from quadctl.experiments.vary import toml_literal

    return Path("runs") / f"{base}-{short_hash({k: toml_literal(v) for k, v in overrides.items()})}"


def _require_module(module: str, what: str, extra: str) -> None:
    import importlib.util

    if importlib.util.find_spec(module) is None:
        raise UserError(f"{what} needs the optional package '{module}' (extra '{extra}'): "
                        f"pip install \"quadctl[{extra}]\", or pip install \".[{extra}]\" in a "
                        "source checkout")


@cli.command("reproduce")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=Path("report"),
              show_default=True, help="Report directory (replaced as a whole when done).")
@click.option("--seeds", type=click.IntRange(min=1), default=5, show_default=True,
              help="Seeds per scenario with sensor noise (0 .. N-1).")
@click.option("--strict", is_flag=True,
              help="Exit with code 1 if any verdict differs from the one this version expects "
                   "(claims.json: verdict vs expected), in either direction.")
@click.option("--criterion", "criteria", multiple=True, metavar="NAME=VALUE",
              help="Override a claim threshold (see quadctl.analysis.claims.DEFAULT_THRESHOLDS), "
                   "e.g. --criterion final_error_m=0.01.")
@click.option("--formats", default="png,svg", show_default=True,
              help="Figure formats, comma separated (png, svg, pdf).")
def reproduce_cmd(out, seeds, strict, criteria, formats):
    """Run the paper's whole study, check every claim, and write the report."""
    import time

    from quadctl.analysis.claims import DEFAULT_THRESHOLDS
    from quadctl.analysis.report import (
        ReportDirectoryError,
        check_report_directory,
        fmt_measured,
        prepare_report,
        write_report,
    )
    from quadctl.experiments.reproduce import run_study

    try:
        check_report_directory(out)
    except ReportDirectoryError as exc:
        raise UserError(str(exc)) from None

    thresholds = {}
    for item in criteria:
        key, sep, value = item.partition("=")
        if not sep or key not in DEFAULT_THRESHOLDS:
            raise UserError(f"--criterion '{item}': expected NAME=VALUE with NAME one of "
                            f"{', '.join(DEFAULT_THRESHOLDS)}")
        try:
            thresholds[key] = float(value)
        except ValueError:
            raise UserError(f"--criterion '{item}': '{value}' is not a number") from None
    fmts = tuple(f.strip().lower() for f in formats.split(",") if f.strip())
    bad = [f for f in fmts if f not in ("png", "svg", "pdf")]
    if not fmts or bad or fmts[0] != "png":
        raise UserError(f"--formats '{formats}': a comma-separated list starting with png, "
                        "of png, svg, pdf")
    _lock_output(out)           # one reproduce per report directory, until this one ends
    _announce_compiles()
    t0 = time.perf_counter()

    def progress(done, total, what):
        click.echo(f"[{done:2d}/{total}] {what}", err=True)

    study = run_study(seeds, progress=progress, meanwhile=prepare_report)
    click.echo("writing figures and report ...", err=True)
    claims = write_report(study, out, thresholds=thresholds, formats=fmts,
                          started=t0,
                          command="quadctl reproduce " + " ".join(sys.argv[2:]))
    from quadctl.analysis.claims import headline

    h = headline(claims)
    click.echo(f"\n{h.text()} ({time.perf_counter() - t0:.1f} s); findings "
               f"{h.findings[0]}/{h.findings[1]} hold, errata {h.errata[0]}/{h.errata[1]} "
               "demonstrated:")
    for c in claims:
        mark = "" if c.as_expected else f"   (expected {c.expected})"
        click.echo(f"  {c.verdict}  {c.claim.key:3s} {c.claim.paper}{mark}")
        if not c.passed or not c.as_expected:
            click.echo(f"        {fmt_measured(c.measured)}")
    click.echo(f"report: {out / 'index.html'}  (also report.md, claims.json, metrics.csv)")
    if h.unexpected:
        click.echo(f"verdicts differing from this version's expectation: "
                   f"{', '.join(h.unexpected)}", err=True)
        if strict:
            sys.exit(1)


@cli.command("sweep")
@click.argument("scenario")
@click.option("--runs", type=click.IntRange(min=1), required=True, help="Number of runs.")
@click.option("--vary", "vary", multiple=True, metavar="KEY=SPEC",
              help="Draw KEY per run: uniform:LO:HI, normal:MEAN:STD, list:V1,V2,... (in turn) "
                   "or choice:V1,V2,... (at random), e.g. --vary plant.mass=uniform:2.0:3.0 "
                   "(repeatable).")
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE",
              help="Override a scenario key for every run, as for simulate (repeatable).")
@click.option("--seed", type=click.IntRange(min=0), default=None,
              help="Base seed: run i uses SEED + i (default: the scenario's sim.seed).")
@click.option("--executor", type=click.Choice(["local", "dask"]), default="local",
              show_default=True, help="local: the batch kernel on this machine's cores; "
                                      "dask: chunks sent to a Dask cluster.")
@click.option("--scheduler", metavar="ADDRESS", default=None,
              help="Dask scheduler, e.g. tcp://10.0.0.1:8786 (default with --executor dask: a "
                   "LocalCluster on 127.0.0.1).")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Workers of that LocalCluster (default: the cores available).")
# default: quadctl.experiments.sweep.DEFAULT_CHUNK_SIZE (not imported here: start-up time;
# tests/test_sweep.py checks that they agree)
@click.option("--chunk-size", type=click.IntRange(min=1), default=None,
              help="Runs per chunk (one kernel call, one file; the unit of --resume). "
                   "Default: about 2 million plant steps per chunk, a multiple of 32, at "
                   "least 96 (96 runs of 45 s at 1 kHz, 416 of 5 s). With dask, give every "
                   "worker several chunks.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Output directory (default sweeps/<scenario>-<runs>/, and with --vary, --set, "
                   "--seed or --chunk-size sweeps/<scenario>-<runs>-<hash of the plan>/).")
@click.option("--resume", is_flag=True,
              help="Finish the interrupted sweep in the output directory.")
@click.option("--no-figures", is_flag=True, help="Write the tables and summary only.")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
def sweep_cmd(scenario, runs, vary, sets, seed, executor, scheduler, workers, chunk_size, out,
              resume, no_figures, quiet):
    """Run SCENARIO many times with drawn parameters; write a table, a summary and figures.

    Run i uses seed SEED + i and the i-th draw of every --vary key; its row's `replay` column
    is the `quadctl simulate` command that reproduces it exactly.
    """
    from quadctl.experiments.sweep import (
        MANIFEST, default_directory, plan_sweep, run_sweep, sweep_state,
    )

    over = _overrides(sets)
    try:
        plan = plan_sweep(scenario, runs, vary=vary, sets=over, seed=seed, chunk_size=chunk_size)
    except ScenarioError as exc:
        raise UserError(str(exc)) from None
    out = out or default_directory(plan)
    _lock_output(out)
    _announce_compiles()
    try:
        res = run_sweep(plan, out, executor=executor, scheduler=scheduler, resume=resume,
                        progress=False if quiet else None, figures=not no_figures,
                        n_workers=workers)
    except ScenarioError as exc:
        raise UserError(str(exc)) from None
    except KeyboardInterrupt:
        if not (out / MANIFEST).is_file():
            raise Interrupted(f"nothing saved in {out}/") from None
        state = sweep_state(out)
        raise Interrupted(f"{state['chunks']} of {plan.n_chunks} chunks saved in {out}/; run "
                          "the same command with --resume to finish") from None
    s = res.summary
    click.echo(f"{plan.name}: {s['runs']} runs (seeds {s['seeds'][0]}..{s['seeds'][1]}): "
               f"{s['completed']} completed ({100 * s['success_rate']:.1f}%), {s['diverged']} "
               f"diverged, {s['invalid']} invalid; {res.chunks_run} of {plan.n_chunks} chunks "
               f"run in {res.seconds:.1f} s")
    click.echo(f"  wrote {res.directory}/")


@cli.command("animate")
@click.argument("run_dir", type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Output file, a .gif (default RUN_DIR/flight.gif).")
@click.option("--fps", type=int, default=16, show_default=True, help="Frames per second.")
@click.option("--stride", type=int, default=None,
              help="Show every N-th row (default: about 160 frames).")
def animate_cmd(run_dir, out, fps, stride):
    """Animate the run in RUN_DIR (written by `quadctl simulate`) as a 3-D GIF."""
    from quadctl.plotting.animate import FORMATS, RunDataError, animate

    if out is not None and out.suffix.lower() not in FORMATS:
        raise UserError(f"--out '{out}': the animation is written as GIF; give a file ending "
                        f"in {', '.join(FORMATS)} (e.g. flight.gif)")
    if fps < 1:
        raise UserError(f"--fps {fps}: must be at least 1")
    if stride is not None and stride < 1:
        raise UserError(f"--stride {stride}: must be at least 1")
    target = out or Path(run_dir) / "flight.gif"
    if out is not None:
        _writable_dir(target.parent)
    try:
        path = animate(run_dir, target, fps=fps, stride=stride)
    except RunDataError as exc:
        raise UserError(str(exc)) from None
    except KeyboardInterrupt:
        raise Interrupted(f"nothing written; {target} is as it was") from None
    click.echo(f"wrote {path}")


@cli.command("warmup")
@click.option("--controllers", default=None, metavar="KIND,...",
              help="Controller kinds to compile, comma separated (a user's 'file.py:Class' "
                   "too); default: every registered kind.")
def warmup_cmd(controllers):
    """Compile (or load from the cache) the simulation kernel of each controller kind now, so
    that the first simulate, sweep or reproduce does not wait for it."""
    import time

    from quadctl import _jit
    from quadctl.control.registry import controller_class, registered_kinds
    from quadctl.sim import kernel, lanes
    from quadctl.sim.batch import MIN_GROUP, run_batch
    from quadctl.sim.engine import simulate

    kinds = ([k.strip() for k in controllers.split(",") if k.strip()] if controllers
             else registered_kinds())
    if not kinds:
        raise UserError("--controllers: no kind given")
    todo, seen = [], set()
    for kind in kinds:
        try:
            cls = controller_class(kind)
        except ValueError as exc:
            raise UserError(f"--controllers: {exc}") from None
        key = str(cls.kernel_key())
        if key not in seen:
            seen.add(key)
            todo.append((kind, key))
    _announce_compiles()
    click.echo(f"kernel cache: {_jit.cache_dir()}", err=True)

    def misses():
        return (sum(kernel.run_mission.stats.cache_misses.values())
                + sum(lanes.run_lanes.stats.cache_misses.values()))

    for kind, _key in todo:
        before = misses()
        try:
            sc = load_scenario("paper-fl", {"controller": {"kind": kind}, "sim.duration": 0.01})
        except ScenarioError as exc:
            raise UserError(str(exc)) from None
        t0 = time.perf_counter()
        try:
            simulate(sc)                                   # the scalar loop
            run_batch(sc, range(MIN_GROUP), parallel=False)  # and the lane engine's
        except KeyboardInterrupt:
            raise Interrupted("the kinds compiled so far stay cached") from None
        dt = time.perf_counter() - t0
        compiled = misses() > before
        click.echo(f"  {kind:12s} {'compiled' if compiled else 'cached  '} {dt:6.1f} s")


@cli.command("compare")
@click.option("--controllers", default=",".join(("fl", "asmc", "smc", "pid", "lqr",
                                                 "geometric")), show_default=True,
              help="Comma-separated controller kinds (a user's 'file.py:Class' or an installed "
                   "kind too) or scenario files (.toml) whose settings are the base.")
@click.option("--conditions", default="nominal,ground,noise,mass+20,rotor-limits",
              show_default=True, help="Comma-separated conditions.")
@click.option("--seeds", type=click.IntRange(min=1), default=5, show_default=True,
              help="Seeds per noisy condition (0 .. N-1).")
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE",
              help="Override a scenario key for every controller, before the condition's own "
                   "(repeatable), e.g. --set sim.duration=20.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path),
              default=Path("compare"), show_default=True,
              help="Output folder (a previous league there is replaced).")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
def compare_cmd(controllers, conditions, seeds, sets, out, quiet):
    """Fly every controller on the paper's mission under each condition: the league table."""
    from quadctl.experiments.compare import CompareError, plan_compare, run_compare, write_league

    names = [c.strip() for c in controllers.split(",") if c.strip()]
    conds = [c.strip() for c in conditions.split(",") if c.strip()]
    if out.exists() and (not out.is_dir() or (any(out.iterdir())
                                               and not (out / "league.csv").is_file())):
        raise UserError(f"--out '{out}' exists and is not a league folder; give a new one")
    try:
        cells = plan_compare(names, conds, seeds, sets=_overrides(sets))
    except (CompareError, ScenarioError) as exc:
        raise UserError(str(exc)) from None
    league = run_compare(cells, progress=False if quiet else None)
    write_league(league, out, command="quadctl compare " + " ".join(sys.argv[2:]))
    width = max(len(r["controller"]) for r in league.rows)
    for r in league.rows:
        err = r["final_position_error_m"]
        click.echo(f"  {r['controller']:{width}s}  {r['condition']:13s} {r['completed']}/"
                   f"{r['seeds']} completed" + ("" if err is None else
                                                f", final error {err:.3g} m"))
    click.echo(f"wrote {out}/league.csv, league.md, index.html")


@cli.group("study")
def study_group():
    """Studies beyond the paper."""


@study_group.command("vehicles")
@click.option("--controllers", default=",".join(("fl", "asmc", "smc", "pid", "lqr",
                                                 "geometric")), show_default=True,
              help="Comma-separated controller kinds (a user's 'file.py:Class' too).")
@click.option("--vehicles", default="paper,hummingbird,crazyflie", show_default=True,
              help="Comma-separated rigid-body presets.")
@click.option("--conditions",
              default="ideal,motors,motors+noise,motors+noise+wind,motors+noise+wind+mass",
              show_default=True, help="Comma-separated conditions.")
@click.option("--seeds", type=click.IntRange(min=1), default=100, show_default=True,
              help="Seeds per noisy cell (0 .. N-1).")
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE",
              help="Override a scenario key in every cell, before the condition's own.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path),
              default=Path("study-vehicles"), show_default=True, help="Output folder.")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
def study_vehicles_cmd(controllers, vehicles, conditions, seeds, sets, out, quiet):
    """Every controller on every vehicle preset under motors, noise, wind and mass error."""
    from quadctl.experiments.compare import CompareError
    from quadctl.experiments.study_vehicles import findings, plan_study, run_study, write_study

    split = [[c.strip() for c in s.split(",") if c.strip()]
             for s in (controllers, vehicles, conditions)]
    if out.exists() and (not out.is_dir() or (any(out.iterdir())
                                               and not (out / "results.csv").is_file())):
        raise UserError(f"--out '{out}' exists and is not a vehicle study folder; give a new one")
    try:
        cells = plan_study(*split, seeds=seeds, sets=_overrides(sets))
    except (CompareError, ScenarioError) as exc:
        raise UserError(str(exc)) from None
    study = run_study(cells, progress=False if quiet else None)
    write_study(study, out, command="quadctl study vehicles " + " ".join(sys.argv[3:]))
    for text in findings(study):
        click.echo("  " + text.replace("**", ""))
    click.echo(f"wrote {out}/results.csv, report.md, index.html")


def main(argv=None):
    """Entry point of the `quadctl` command."""
    try:
        cli.main(args=argv, prog_name="quadctl")
    except SystemExit:
        _ignore_interrupts()     # the work is done: a late Ctrl-C has nothing left to stop
        # The interpreter's teardown collects every object of the process, hundreds of
        # thousands of them once numba and the kernels are loaded: 0.24 s after an import of
        # quadctl, 0.41 s after a batch, 0.06 s with them frozen out of the collector (measured
        # on the 2-core machine of benchmarks/). Exit handlers, open files and finalizers run
        # as before; only the last cycle collection skips them, which Python does not
        # promise to finish at exit anyway.
        gc.freeze()
        raise


if __name__ == "__main__":
    main()
