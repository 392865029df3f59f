"""The reproduction report: figures, claims, metrics and parameters as HTML and Markdown.

Reads a `Study` (it never simulates) and writes into one directory:
``index.html`` and ``report.md`` (the same content), ``claims.json``, ``metrics.csv``,
``figures/`` (PNG and SVG) and ``runs/<scenario>-<seed>/summary.json`` for every run.
"""

from __future__ import annotations

import csv
import html
import json
import math
import shutil
import tempfile
import time
from datetime import datetime, UTC
from pathlib import Path

from quadctl.analysis.claims import evaluate_claims
from quadctl.analysis.parameters import parameter_rows

ERRATA = (
    ("(1)", "R ë3", "R e3"),
    ("(11)", "f has 5 rows; g(x) printed as a 6x5 block named f, without l in rows 4-5",
     "f is 6x1; g is 6x4 with l in rows 4-5"),
    ("(22)", "last term of z''' is -u1 dphi cos(theta) cos(phi)",
     "-u1 dphi cos(theta) sin(phi)"),
    ("(23)", "columns 2-3 of the decoupling matrix swapped relative to [u1'', u2, u3]; l missing",
     "D = [[s th, 0, l u1 c th], [-s ph, -l u1 c ph, 0], [c ph c th, -l u1 s ph c th, "
     "-l u1 s th c ph]]"),
    ("(23)-(24)", "several u1 where u1' belongs", "u1' in the 2 u1' dtheta, 2 u1' dphi terms"),
    ("(23)-(24)", "dtheta where dphi belongs in rows 2-3", "dphi in rows 2-3"),
    ("(24) row 3", "(dtheta^2 - dphi^2)", "(dtheta^2 + dphi^2)"),
    ("(37)", "theta_d = e'_x + k_theta e_x", "theta_d = -(e'_x + k_theta e_x): x'' ~ g theta"),
    ("(45)", "phi(0) listed twice", "the second one is theta(0)"),
)

METRIC_COLUMNS = (
    ("status", "status"), ("rms_error_x_m", "rms e_x [m]"), ("rms_error_y_m", "rms e_y [m]"),
    ("rms_error_z_m", "rms e_z [m]"), ("final_position_error_m", "final error [m]"),
    ("min_z_m", "min z [m]"), ("max_tilt_deg_after_5s", "max tilt >5 s [deg]"),
    ("u1_rms_minus_g", "rms(u1 - g)"), ("tv_u2", "TV(u2)"), ("tv_u3", "TV(u3)"),
)


def fmt(v) -> str:
    """A number for a table: 4 significant digits, or as is."""
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if v != 0 and (abs(v) >= 1e5 or abs(v) < 1e-3):
            return f"{v:.3e}"
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "(" + ", ".join(fmt(x) for x in v) + ")"
    return str(v)


def fmt_stat(s) -> str:
    if not isinstance(s, dict):
        return str(s)
    if "value" in s:
        return fmt(s["value"])
    return f"{fmt(s['mean'])} ± {fmt(s['std'])} [{fmt(s['min'])}, {fmt(s['max'])}] (n={s['n']})"


def fmt_measured(measured: dict) -> str:
    return "; ".join(f"{k} = {fmt_stat(v)}" for k, v in measured.items())


# ----------------------------------------------------------------------------------------------

class ReportDirectoryError(ValueError):
    """The output directory exists and is not a quadctl report (one-line message)."""


REPORT_MARKERS = ("index.html", "claims.json")


def check_report_directory(out) -> Path:
    """`out`, if a report may be written there: it does not exist, is empty, or holds a previous
    report (which is then replaced). Anything else, and any directory that contains the current
    one, is refused, so that replacing the report can never delete a user's files."""
    out = Path(out)
    if not out.exists():
        return out
    if not out.is_dir():
        raise ReportDirectoryError(f"--out '{out}' exists and is not a directory")
    here = Path.cwd().resolve()
    if out.resolve() == here or out.resolve() in here.parents:
        raise ReportDirectoryError(f"--out '{out}' is the current directory or contains it; "
                                   "give a new or report directory, e.g. report/")
    if any(out.iterdir()) and not all((out / m).is_file() for m in REPORT_MARKERS):
        raise ReportDirectoryError(f"--out '{out}' is a non-empty directory that is not a "
                                   "quadctl report; give a new, empty or report directory")
    return out


def write_report(study, out, *, thresholds=None, formats=("png", "svg"), started=None,
                 command="quadctl reproduce"):
    """Write the report of `study` into `out`; returns the list of ClaimResult.

    The report is assembled in a temporary directory beside `out` and moved into place at the
    end, so an interrupted run leaves no half-written report. A previous report in `out` is
    replaced; any other non-empty directory is refused (`check_report_directory`).
    `started` is the `time.perf_counter()` of the start of the study, for the stated run time
    (simulations and figures).
    """
    out = check_report_directory(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}-", dir=out.parent))
    try:
        claims = evaluate_claims(study.summaries, thresholds)
        figures = _write_figures(study, tmp / "figures", formats)
        _write_runs(study, tmp / "runs")
        _write_claims_json(claims, tmp / "claims.json")
        metrics = _metric_rows(study)
        _write_metrics_csv(metrics, tmp / "metrics.csv")
        elapsed = None if started is None else time.perf_counter() - started
        doc = _document(study, claims, figures, metrics, elapsed, command)
        (tmp / "report.md").write_text(_markdown(doc))
        (tmp / "index.html").write_text(_html(doc))
        if out.exists():
            shutil.rmtree(out)
        tmp.replace(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return claims


def _write_runs(study, d: Path):
    for name, rows in study.summaries.items():
        for s in rows:
            p = d / f"{name}-{s['seed']}"
            p.mkdir(parents=True, exist_ok=True)
            (p / "summary.json").write_text(json.dumps(s, indent=2))


def _write_claims_json(claims, path: Path):
    path.write_text(json.dumps([
        {"claim": c.claim.key, "paper": c.claim.paper, "quote": c.claim.quote,
         "criterion": c.claim.criterion,
         "scenarios": list(c.claim.scenarios), "measured": c.measured, "verdict": c.verdict}
        for c in claims], indent=2))


def _metric_rows(study) -> list[dict]:
    import numpy as np

    rows = []
    for name, runs in study.summaries.items():
        row = {"scenario": name, "controller": runs[0]["controller"], "seeds": len(runs)}
        st = [r["status"] for r in runs]
        row["status"] = (st[0] if len(set(st)) == 1
                         else f"{st.count('completed')}/{len(st)} completed")
        for key, _ in METRIC_COLUMNS[1:]:
            vals = np.array([np.nan if r["metrics"].get(key) is None else r["metrics"][key]
                             for r in runs], dtype=float)
            row[key] = float(np.nanmean(vals)) if np.isfinite(vals).any() else float("nan")
        rows.append(row)
    return rows


def _write_metrics_csv(rows, path: Path):
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


# ----------------------------------------------------------------------------------------------

def _write_figures(study, d: Path, formats) -> list[dict]:
    """All figures; returns [{file, title, caption}] in report order."""
    from quadctl.plotting import figures as F

    d.mkdir(parents=True, exist_ok=True)
    R = study.results
    out = []

    def add(paths, title, caption):
        out.append({"file": f"figures/{Path(paths[0]).name}", "title": title,
                    "caption": caption, "all": [f"figures/{Path(p).name}" for p in paths]})

    for number, spec in F.PAPER_FIGURES.items():
        first = R[spec.scenarios[0]]
        second = R[spec.scenarios[1]] if len(spec.scenarios) > 1 else None
        paths = F.paper_figure(number, first, d, second=second, formats=formats)
        add(paths, f"Fig. {number}", spec.caption + f" Scenario: {', '.join(spec.scenarios)}.")

    def compare(stem, runs, signals, title, caption, t_range=None):
        F.compare_runs(runs, signals, path=d / stem, title=title, formats=formats,
                       t_range=t_range)
        add([d / f"{stem}.{formats[0]}"] + [d / f"{stem}.{f}" for f in formats[1:]],
            title, caption)

    compare("extra01_fl_robustness",
            {"FL": R["paper-fl"], "FL + ground effect": R["paper-fl-ground"],
             "FL + ground effect + noise, filtered rates": R["paper-fl-noise"],
             "FL + ground effect + noise, raw rates": R["paper-fl-noise-raw"]},
            ("x", "z", "theta"), "FL under ground effect and sensor noise (described in section 5, "
            "not shown in the paper)",
            "The paper states that with uncertainty and noise 'the FL controller does not "
            "guarantee the stability'. With the ground effect FL hovers instead of landing; with "
            "noise and raw differentiated rates it diverges within about a second.")
    compare("extra02_erratum_fl_literal",
            {"FL, corrected law": R["paper-fl"],
             "FL as printed in (22)-(24)": R["paper-fl-literal"]},
            ("x", "y", "z", "phi", "theta"), "Erratum (22)-(24): printed vs corrected FL law",
            "The law exactly as printed (swapped columns of D, missing l, dtheta for dphi, sign "
            "in row 3) diverges within half a second; the corrected law is Fig. 4.",
            t_range=(0.0, 3.0))
    compare("extra03_erratum_37",
            {"ASMC, corrected sign of (37)": R["paper-asmc"],
             "ASMC, sign of (37) as printed": R["paper-asmc-literal"]},
            ("x", "theta", "theta_d"), "Erratum (37): printed vs corrected sign of theta_d",
            "Since x'' ~ g theta, theta_d = e'_x + k_theta e_x pushes x away from its reference; "
            "the corrected theta_d = -(e'_x + k_theta e_x) tracks it.", t_range=(0.0, 12.0))
    compare("extra04_adaptive_vs_nonadaptive",
            {"ASMC (c3 = 5)": R["paper-asmc-noise"],
             "SMC, non-adaptive, c3 = 5": R["paper-smc-noise"],
             "SMC, non-adaptive, c3 = 50, ideal thrust": R["paper-smc-noise-highgain"],
             "SMC, non-adaptive, c3 = 50, u1 in [0, 2.5 g]": R["paper-smc-noise-highgain-clipped"]},
            ("z", "u1"), "Adaptive vs non-adaptive sliding mode at landing (section 4.2)",
            "Without adaptation the ground effect leaves an altitude offset ~ g_r/(c3 k3). "
            "Raising c3 to 50 lands within 5 cm only with an ideal reversible thrust and about "
            "nine times ASMC's rms(u1 - g); with a real thrust range the amplified noise "
            "saturates u1 and the vehicle cannot land.", t_range=(28.0, 45.0))
    compare("extra05_control_rate",
            {"1 kHz": R["paper-asmc-noise"], "100 Hz": R["paper-asmc-noise-100hz"]},
            ("x", "y", "z", "theta"), "Control and sampling rate under noise: 1 kHz vs 100 Hz",
            "At 100 Hz the paper's gains do not survive the sensor noise (SPEC section 5); see "
            "also the rate and filter tables.")
    return out


# ----------------------------------------------------------------------------------------------
# A small document model rendered to both Markdown and HTML.

def _document(study, claims, figures, metrics, elapsed, command) -> list:
    from quadctl import __version__

    n_pass = sum(c.passed for c in claims)
    when = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    doc = [("h1", "quadctl: reproduction of Lee, Kim & Sastry (2009)"),
           ("p", "D. Lee, H. J. Kim, S. Sastry, \"Feedback Linearization vs. Adaptive Sliding Mode "
                 "Control for a Quadrotor Helicopter\", IJCAS 7(3), 2009. Generated by "
                 f"`{command}` (quadctl {__version__}) on {when}; noisy scenarios over "
                 f"{study.n_seeds} seeds (0..{study.n_seeds - 1})"
                 + (f"; {elapsed:.1f} s in all." if elapsed is not None else ".")),
           ("p", f"**{n_pass} of {len(claims)} claims reproduced.**"),
           ("h2", "Claims"),
           ("table", ["#", "claim", "the paper's words", "criterion", "measured", "verdict"],
            [[c.claim.key, c.claim.paper, c.claim.quote, c.claim.criterion,
              fmt_measured(c.measured), c.verdict] for c in claims]),
           ("p", "Claim 8 note: with the thrust clipped to its physical range [0, 2.5 g] no gain "
                 "c3 makes the non-adaptive SMC land under noise (claim 8b), so input magnitudes "
                 "at equal landing accuracy are compared with an idealised, reversible thrust for "
                 "both controllers (scenarios paper-smc-noise-highgain and "
                 "paper-asmc-noise-ideal-thrust).")]
    doc.append(("h2", "Figures"))
    for f in figures:
        doc.append(("figure", f))
    doc.append(("h2", "Metrics of every scenario"))
    doc.append(("p", "Mean over seeds for noisy scenarios. Tracking errors are true position "
                     "minus reference; TV is the total variation of an input over the run."))
    doc.append(("table", ["scenario", "controller", "seeds"] + [c[1] for c in METRIC_COLUMNS],
                [[r["scenario"], r["controller"], str(r["seeds"])] + [fmt(r[k]) for k, _ in
                                                                     METRIC_COLUMNS]
                 for r in metrics]))
    doc.append(("h2", "Control-rate study (ASMC, ground effect and noise)"))
    doc.append(_study_table("rate", study.rate_study))
    doc.append(("h2", "Rate filters tried at 100 Hz"))
    doc.append(_study_table("rate estimate", study.filter_study))
    doc.append(("h2", "Parameters"))
    doc.append(("p", "Every parameter of the reference scenario paper-asmc-noise (ASMC) and the "
                     "FL controller's of paper-fl; other scenarios differ as listed below."))
    base = study.scenarios["paper-asmc-noise"]
    rows = parameter_rows(base)
    fl_rows = [r for r in parameter_rows(study.scenarios["paper-fl"])
               if r["key"].startswith("controller.")]
    doc.append(("table", ["parameter", "value", "unit", "source"],
                [[r["key"], fmt(r["value"]), r["unit"], r["source"]] for r in rows + fl_rows]))
    doc.append(("table", ["scenario", "description", "differs from the defaults in"],
                [[name, sc.description, _differences(sc)] for name, sc in study.scenarios.items()]))
    doc.append(("h2", "Errata of the paper fixed here"))
    doc.append(("table", ["equation", "as printed", "correct"], [list(e) for e in ERRATA]))
    return doc


def _study_table(first: str, rows) -> tuple:
    """A table of a study's rows (label, completed/runs, mean metrics over seeds)."""
    return ("table", [first, "completed", "final error [m]", "max tilt >5 s [deg]",
                      "rms(u1 - g)"],
            [[r["label"], f"{r['completed']}/{r['runs']}", fmt(r["final_position_error_m"]),
              fmt(r["max_tilt_deg_after_5s"]), fmt(r["u1_rms_minus_g"])] for r in rows])


def _differences(sc) -> str:
    from quadctl.analysis.parameters import flatten
    from quadctl.experiments.schema import Scenario

    mine = flatten(sc.model_dump(exclude={"name", "description", "figures"}))
    default = flatten(Scenario(controller=sc.controller.__class__(kind=sc.controller.kind))
                      .model_dump(exclude={"name", "description", "figures"}))
    diff = [f"{k} = {fmt(v)}" for k, v in mine.items() if default.get(k) != v]
    return ", ".join(diff) or "(none)"


def _markdown(doc) -> str:
    lines = []
    for item in doc:
        kind = item[0]
        if kind == "h1":
            lines += [f"# {item[1]}", ""]
        elif kind == "h2":
            lines += [f"## {item[1]}", ""]
        elif kind == "p":
            lines += [item[1], ""]
        elif kind == "table":
            head, rows = item[1], item[2]
            lines.append("| " + " | ".join(head) + " |")
            lines.append("|" + "---|" * len(head))
            for r in rows:
                lines.append("| " + " | ".join(str(c).replace("|", "\\|") for c in r) + " |")
            lines.append("")
        elif kind == "figure":
            f = item[1]
            lines += [f"### {f['title']}", "", f"![{f['title']}]({f['file']})", "",
                      f"*{f['caption']}*", ""]
    return "\n".join(lines)


_CSS = """
body { font-family: -apple-system, 'Segoe UI', Helvetica, Arial, sans-serif; max-width: 1150px;
       margin: 2em auto; padding: 0 1em; color: #222; line-height: 1.45; }
h1 { font-size: 1.7em; }
h2 { border-bottom: 1px solid #ccc; padding-bottom: .2em; margin-top: 2em; }
table { border-collapse: collapse; margin: 1em 0; font-size: .85em; width: 100%; }
th, td { border: 1px solid #ccc; padding: .3em .5em; vertical-align: top; text-align: left; }
th { background: #f2f2f2; } tr:nth-child(even) td { background: #fafafa; }
td.PASS { color: #176317; font-weight: bold; } td.FAIL { color: #b00; font-weight: bold; }
figure { margin: 1.5em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: .9em; color: #444; } code { background: #f4f4f4; padding: 0 .2em; }
"""


def _inline(text: str) -> str:
    out = html.escape(text)
    parts = out.split("**")
    out = "".join(f"<strong>{p}</strong>" if i % 2 else p for i, p in enumerate(parts))
    parts = out.split("`")
    return "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))


def _html(doc) -> str:
    body = []
    for item in doc:
        kind = item[0]
        if kind in ("h1", "h2"):
            body.append(f"<{kind}>{html.escape(item[1])}</{kind}>")
        elif kind == "p":
            body.append(f"<p>{_inline(item[1])}</p>")
        elif kind == "table":
            head, rows = item[1], item[2]
            h = "".join(f"<th>{html.escape(c)}</th>" for c in head)
            trs = []
            for r in rows:
                tds = "".join(
                    f'<td class="{html.escape(str(c))}">{html.escape(str(c))}</td>'
                    if str(c) in ("PASS", "FAIL") else f"<td>{html.escape(str(c))}</td>"
                    for c in r)
                trs.append(f"<tr>{tds}</tr>")
            body.append(f"<table><thead><tr>{h}</tr></thead><tbody>{''.join(trs)}</tbody></table>")
        elif kind == "figure":
            f = item[1]
            links = " ".join(f'<a href="{html.escape(p)}">{html.escape(Path(p).suffix[1:])}</a>'
                             for p in f["all"])
            body.append(f'<figure><h3>{html.escape(f["title"])}</h3>'
                        f'<img src="{html.escape(f["file"])}" alt="{html.escape(f["title"])}">'
                        f'<figcaption>{html.escape(f["caption"])} ({links})</figcaption></figure>')
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            "<title>quadctl: reproduction of Lee, Kim & Sastry (2009)</title>"
            f"<style>{_CSS}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")
