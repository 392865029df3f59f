"""Command-line interface: thin wrappers that parse, load a scenario, run and write.

Every user error (unknown scenario, bad key or value, bad option) is reported as one line on
stderr with exit code 2, and nothing is written.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from quadctl.experiments.loader import ScenarioError, load_scenario, parse_value, scenario_names


class UserError(click.ClickException):
    """A one-line user error, exit code 2."""

    exit_code = 2

    def show(self, file=None):
        click.echo(f"quadctl: error: {self.format_message()}", err=True)


def _overrides(items) -> dict:
    out = {}
    for item in items:
        if "=" not in item:
            raise UserError(f"--set '{item}': expected key=value, e.g. plant.mass=2.7")
        key, value = item.split("=", 1)
        out[key.strip()] = parse_value(value.strip())
    return out


def _load(scenario: str, sets, seed: int | None = None):
    over = _overrides(sets)
    if seed is not None:
        over["sim.seed"] = seed
    try:
        return load_scenario(scenario, over)
    except ScenarioError as exc:
        raise UserError(str(exc)) from None


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="quadctl")
def cli():
    """quadctl: simulate quadrotors and compare nonlinear flight controllers.

    Reproduces Lee, Kim & Sastry (2009), "Feedback Linearization vs. Adaptive Sliding Mode
    Control for a Quadrotor Helicopter".
    """


@cli.command("scenarios")
def scenarios_cmd():
    """List the named scenarios with a one-line description."""
    for name in scenario_names():
        sc = load_scenario(name)
        click.echo(f"{name:28s} {sc.description}")


@cli.command("simulate")
@click.argument("scenario")
@click.option("--seed", type=click.IntRange(min=0), default=None,
              help="Seed of the run's random generator (default: the scenario's sim.seed).")
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE",
              help="Override a scenario key, e.g. --set plant.ground_effect=true "
                   "--set controller.C.2=50 (repeatable).")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Output directory (default runs/<scenario>-<seed>/).")
@click.option("--no-figures", is_flag=True, help="Write only timeseries.csv and summary.json.")
def simulate_cmd(scenario, seed, sets, out, no_figures):
    """Simulate SCENARIO (a named scenario or a TOML file) and write its results."""
    from quadctl.sim.engine import simulate

    sc = _load(scenario, sets, seed)
    result = simulate(sc)
    out = out or Path("runs") / f"{sc.name}-{result.seed}"
    result.save(out, figures=not no_figures)
    m = result.metrics
    click.echo(f"{sc.name} [{result.controller}] seed {result.seed}: {result.status} "
               f"({result.reason}) at t = {result.t_end:.3f} s")
    click.echo(f"  final position error {m['final_position_error_m']:.4f} m, final z "
               f"{m['final_z_m']:.4f} m, min z {m['min_z_m']:.4f} m, max tilt after 5 s "
               f"{m['max_tilt_deg_after_5s']:.2f} deg, rms(u1 - g) {m['u1_rms_minus_g']:.3f}")
    click.echo(f"  wrote {out}/")


@cli.command("reproduce")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=Path("report"),
              show_default=True, help="Report directory (replaced as a whole when done).")
@click.option("--seeds", type=click.IntRange(min=1), default=5, show_default=True,
              help="Seeds per scenario with sensor noise (0 .. N-1).")
@click.option("--strict", is_flag=True, help="Exit with code 1 if any claim fails.")
@click.option("--criterion", "criteria", multiple=True, metavar="NAME=VALUE",
              help="Override a claim threshold (see quadctl.analysis.claims.DEFAULT_THRESHOLDS), "
                   "e.g. --criterion final_error_m=0.01.")
@click.option("--formats", default="png,svg", show_default=True,
              help="Figure formats, comma separated (png, svg, pdf).")
def reproduce_cmd(out, seeds, strict, criteria, formats):
    """Run the paper's whole study, check every claim, and write the report."""
    import time

    from quadctl.analysis.claims import DEFAULT_THRESHOLDS
    from quadctl.analysis.report import fmt_measured, write_report
    from quadctl.experiments.reproduce import run_study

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
    t0 = time.perf_counter()

    def progress(done, total, what):
        click.echo(f"[{done:2d}/{total}] {what}", err=True)

    study = run_study(seeds, progress=progress)
    click.echo("writing figures and report ...", err=True)
    claims = write_report(study, out, thresholds=thresholds, formats=fmts,
                          elapsed=time.perf_counter() - t0,
                          command="quadctl reproduce " + " ".join(sys.argv[2:]))
    n_pass = sum(c.passed for c in claims)
    click.echo(f"\n{n_pass}/{len(claims)} claims reproduced "
               f"({time.perf_counter() - t0:.1f} s):")
    for c in claims:
        click.echo(f"  {c.verdict}  {c.claim.key:3s} {c.claim.paper}")
        if not c.passed:
            click.echo(f"        {fmt_measured(c.measured)}")
    click.echo(f"report: {out / 'index.html'}  (also report.md, claims.json, metrics.csv)")
    if strict and n_pass < len(claims):
        sys.exit(1)


def main(argv=None):
    """Entry point of the `quadctl` command."""
    try:
        cli.main(args=argv, prog_name="quadctl", standalone_mode=True)
    except KeyboardInterrupt:
        click.echo("quadctl: interrupted", err=True)
        sys.exit(130)


if __name__ == "__main__":
    main()
