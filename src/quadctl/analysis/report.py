"""The reproduction report: claims, findings, errata, figures, metrics and parameters as HTML and
Markdown.

Reads a `Study` (it never simulates) and writes into one directory:
``index.html`` and ``report.md`` (the same content), ``claims.json``, ``metrics.csv``,
``figures/`` (PNG and SVG), ``choices.html`` and ``choices.md`` (what the paper leaves open, the
pages every "choice" of the report links to) and ``runs/<scenario>-<seed>/summary.json`` for
every run (`Result.summary()` with the metrics of the recorded time series under "series").
"""

from __future__ import annotations

import csv
import html
import json
import math
import re
import shutil
import time
from datetime import UTC, datetime
from pathlib import Path

from quadctl.analysis.claims import GROUPS, evaluate_claims, headline
from quadctl.analysis.parameters import choices_html, choices_markdown, parameter_rows

ERRATA = (
    ("(1)", "R ë3", "R e3", "erratum-1"),
    ("(11)", "f has 5 rows; g(x) printed as a 6x5 block named f, without l in rows 4-5",
     "f is 6x1; g is 6x4 with l in rows 4-5", "erratum-11"),
    ("(22)", "last term of z''' is -u1 dphi cos(theta) cos(phi)",
     "-u1 dphi cos(theta) sin(phi)", "erratum-22"),
    ("(23)", "columns 2-3 of the decoupling matrix swapped relative to [u1'', u2, u3]; l missing",
     "D = [[s th, 0, l u1 c th], [-s ph, -l u1 c ph, 0], [c ph c th, -l u1 s ph c th, "
     "-l u1 s th c ph]]", "erratum-23"),
    ("(23)-(24)", "several u1 where u1' belongs", "u1' in the 2 u1' dtheta, 2 u1' dphi terms",
     "erratum-24"),
    ("(23)-(24)", "dtheta where dphi belongs in rows 2-3", "dphi in rows 2-3", "erratum-24"),
    ("(24) row 3", "(dtheta^2 - dphi^2)", "(dtheta^2 + dphi^2)", "erratum-24"),
    ("(37)", "theta_d = e'_x + k_theta e_x", "theta_d = -(e'_x + k_theta e_x): x'' ~ g theta",
     "erratum-37"),
    ("(45)", "phi(0) listed twice", "the second one is theta(0)", "erratum-45"),
)

METRIC_COLUMNS = (
    ("status", "status"), ("rms_error_x_m", "rms e_x [m]"), ("rms_error_y_m", "rms e_y [m]"),
    ("rms_error_z_m", "rms e_z [m]"), ("final_position_error_m", "final error [m]"),
    ("min_z_m", "min z [m]"), ("max_tilt_deg_after_5s", "max tilt >5 s [deg]"),
    ("u1_rms_minus_g", "rms(u1 - g)"), ("tv_u2", "TV(u2)"), ("tv_u3", "TV(u3)"),
)

# The input-magnitude and power table (item of claims 8-9): scenario -> what it is.
POWER_SCENARIOS = (
    ("paper-fl", "FL, no noise"),
    ("paper-asmc", "ASMC, no noise"),
    ("paper-fl-noise", "FL, noise (filtered rates)"),
    ("paper-asmc-noise", "ASMC, noise"),
    ("paper-asmc-noise-ideal-thrust", "ASMC, noise, ideal thrust"),
    ("paper-smc-noise", "SMC c3 = 5, noise"),
    ("paper-smc-noise-highgain", "SMC c3 = 50, noise, ideal thrust"),
    ("paper-smc-noise-highgain-clipped", "SMC c3 = 50, noise, u1 in [0, 2.5 g]"),
)

GROUP_TITLES = {
    "paper": "The paper's claims",
    "finding": "Findings of this reproduction (not claims of the paper)",
    "erratum": "Errata demonstrations (the printed equations, shown to fail)",
}


def fmt(v) -> str:
    """A number for a table: 4 significant digits, or as is."""
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if v != 0 and math.isfinite(v) and (abs(v) >= 1e5 or abs(v) < 1e-3):
            return f"{v:.3e}"
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "(" + ", ".join(fmt_stat(x) for x in v) + ")"
    return str(v)


def fmt_stat(s) -> str:
    if not isinstance(s, dict):
        return fmt(s)
    if "value" in s:
        return fmt(s["value"])
    return f"{fmt(s['mean'])} ± {fmt(s['std'])} [{fmt(s['min'])}, {fmt(s['max'])}] (n={s['n']})"


def fmt_measured(measured: dict) -> str:
    return "; ".join(f"{k} = {fmt_stat(v)}" for k, v in measured.items())


def _pct(v) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{100 * v:.3g} %"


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


def prepare_report() -> None:
    """Load what `write_report` needs beyond the study (matplotlib and the figure code, ~0.6 s)
    and hash the package's code for the figures' keys, ahead of it: `quadctl reproduce` has
    this done while the study's worker processes fly the runs."""
    import quadctl.plotting.figures  # noqa: F401 - imported for its side effect: loaded
    from quadctl.plotting.render import _code_digest

    _code_digest()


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
    from quadctl.experiments.outputs import temp_dir_beside
    from quadctl.plotting.render import batch

    tmp = temp_dir_beside(out)
    try:
        claims = evaluate_claims(study.summaries, thresholds)
        # Drawn side by side in worker processes; a figure unchanged since the report being
        # replaced is copied from it.
        with batch(reuse=out / "figures"):
            figures = _write_figures(study, tmp / "figures", formats, claims)
        _write_runs(study, tmp / "runs")
        _write_claims_json(claims, tmp / "claims.json")
        metrics = _metric_rows(study)
        _write_metrics_csv(metrics, tmp / "metrics.csv")
        (tmp / "choices.md").write_text(choices_markdown())
        (tmp / "choices.html").write_text(choices_html())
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
         "scenarios": list(c.claim.scenarios), "measured": c.measured, "verdict": c.verdict,
         "expected": c.expected, "group": c.claim.group}
        for c in claims], indent=2))


def _mean(runs, key, where="metrics") -> float:
    import numpy as np

    vals = np.array([np.nan if (r.get(where) or {}).get(key) is None
                     else float(r[where][key]) for r in runs], dtype=float)
    return float(np.nanmean(vals)) if np.isfinite(vals).any() else float("nan")


def _metric_rows(study) -> list[dict]:
    rows = []
    for name, runs in study.summaries.items():
        row = {"scenario": name, "controller": runs[0]["controller"], "seeds": len(runs)}
        st = [r["status"] for r in runs]
        row["status"] = (st[0] if len(set(st)) == 1
                         else f"{st.count('completed')}/{len(st)} completed")
        for key, _ in METRIC_COLUMNS[1:]:
            row[key] = _mean(runs, key)
        rows.append(row)
    return rows


def _write_metrics_csv(rows, path: Path):
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


# ----------------------------------------------------------------------------------------------
# Reading measured values back for the notes.

def _by_key(claims) -> dict:
    return {c.claim.key: c for c in claims}


def _v(measured: dict, key: str, part: str = "mean") -> float:
    """A number of a claim's measured values: the single value, or `part` of the statistics."""
    s = measured.get(key)
    if not isinstance(s, dict):
        return float("nan")
    if "value" in s:
        return float(s["value"])
    return float(s[part])


def _g(x) -> str:
    """A number for running text, 3 significant digits."""
    return "nan" if x != x else f"{x:.3g}"


def _range(measured, key, scale=1.0, unit="") -> str:
    s = measured.get(key)
    if not isinstance(s, dict):
        return "nan"
    if "value" in s:
        return f"{_g(scale * s['value'])}{unit}"
    return f"{_g(scale * s['min'])}-{_g(scale * s['max'])}{unit}"


# ----------------------------------------------------------------------------------------------

def _write_figures(study, d: Path, formats, claims) -> list[dict]:
    """All figures; returns [{file, title, caption}] in report order."""
    from quadctl.plotting import figures as F

    d.mkdir(parents=True, exist_ok=True)
    R = study.results
    C = _by_key(claims)
    out = []

    def add(paths, title, caption):
        out.append({"file": f"figures/{Path(paths[0]).name}", "title": title,
                    "caption": caption, "all": [f"figures/{Path(p).name}" for p in paths]})

    extra = {11: _fig11_note(study), 13: _fig13_note(C)}
    for number, spec in F.PAPER_FIGURES.items():
        first = R[spec.scenarios[0]]
        second = R[spec.scenarios[1]] if len(spec.scenarios) > 1 else None
        paths = F.paper_figure(number, first, d, second=second, formats=formats)
        caption = spec.caption
        if spec.note:
            caption += " " + spec.note
        if extra.get(number):
            caption += " " + extra[number]
        add(paths, f"Fig. {number}", caption + f" Scenario: {', '.join(spec.scenarios)}.")

    def compare(stem, runs, signals, title, caption, t_range=None, logy=(), mean_window=None):
        F.compare_runs(runs, signals, path=d / stem, title=title, formats=formats,
                       t_range=t_range, logy=logy, mean_window=mean_window)
        add([d / f"{stem}.{formats[0]}"] + [d / f"{stem}.{f}" for f in formats[1:]],
            title, caption)

    m3a, m3b, m3c = C["3a"].measured, C["3b"].measured, C["3c"].measured
    compare("extra01_fl_robustness",
            {"FL": R["paper-fl"], "FL + ground effect": R["paper-fl-ground"],
             "FL + ground effect + noise, filtered rates": R["paper-fl-noise"],
             "FL + ground effect + noise, raw rates": R["paper-fl-noise-raw"]},
            ("x", "z", "theta"), "FL under ground effect and sensor noise (described in section 5, "
            "not shown in the paper)",
            "The paper states that with uncertainty and noise 'the FL controller does not "
            "guarantee the stability, and the resulting trajectory and state variables "
            "diverge'. Measured: with the ground effect FL does not land (final z "
            f"{_range(m3a, 'final_z_m', unit=' m')}, claim 3a); with the ground effect, noise and "
            "the dirty-derivative rates ASMC also gets, it completes every seed without "
            f"landing (final z {_range(m3b, 'final_z_m', unit=' m')}, claim 3b): it does not "
            "diverge. Only with raw differenced rates does it diverge, at t = "
            f"{_range(m3c, 't_end_s', unit=' s')} (claim 3c).")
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
    m8 = C["8"].measured
    compare("extra04_adaptive_vs_nonadaptive",
            {"ASMC (c3 = 5)": R["paper-asmc-noise"],
             "SMC, non-adaptive, c3 = 5": R["paper-smc-noise"],
             "SMC, non-adaptive, c3 = 50, ideal thrust": R["paper-smc-noise-highgain"],
             "SMC, non-adaptive, c3 = 50, u1 in [0, 2.5 g]": R["paper-smc-noise-highgain-clipped"]},
            ("z", "mean:u1_real", "rms:u1_real"),
            "Adaptive vs non-adaptive sliding mode at landing (section 4.2)",
            "Top: altitude. Middle: the realised u1 as its 1 s moving mean (the raw u1 of "
            "the c3 = 50 runs chatters over +-200 m/s^2 at the control rate and would hide the "
            "others). Bottom: the 1 s moving rms of u1 - g on a logarithmic axis, the input "
            "magnitude of section 4.2. Without adaptation the ground effect leaves an altitude "
            "offset ~ g_r/(c3 k3): c3 = 5 lands "
            f"{_range(m8, 'smc_c3_5_final_z_m', unit=' m')} high. Raising c3 to 50 lands within "
            "claim 5's window only with an ideal reversible thrust, at "
            f"{_range(m8, 'ratio', unit='x')} ASMC's rms(u1 - g); with a real thrust range the "
            "amplified noise saturates u1, the clip rectifies it, the mean thrust (middle "
            "panel) lifts the vehicle and it cannot land (finding 8b).",
            t_range=(28.0, 45.0), logy=("rms:u1_real",), mean_window=1.0)
    compare("extra05_control_rate",
            {"1 kHz": R["paper-asmc-noise"], "100 Hz": R["paper-asmc-noise-100hz"]},
            ("x", "y", "z", "theta"), "Control and sampling rate under noise: 1 kHz vs 100 Hz",
            "At 100 Hz the paper's gains do not survive the sensor noise (finding S1: a "
            "sustained attitude oscillation of "
            f"{_range(C['S1'].measured, 'sustained_tilt_deg', unit=' deg')} held in every 5 s "
            "window); see also the rate and filter tables.")
    return out


def _fig11_note(study) -> str:
    runs = study.summaries.get("paper-asmc-noise", [])
    if not runs:
        return ""
    lo, hi = _mean(runs, "u1_frac_at_min", "series"), _mean(runs, "u1_frac_at_max", "series")
    return (f"Measured: u1 is clipped at 0 in {_pct(lo)} and at 2.5 g in {_pct(hi)} of the "
            "control steps (mean over seeds); see the table of input magnitude, clipping and "
            "power.")


def _fig13_note(C) -> str:
    m = C["7b"].measured
    return (f"What it shows: the estimate is still converging at 45 s: g_r_hat = "
            f"{_g(_v(m, 'g_r_hat_final'))} against g_r = {_g(_v(m, 'g_r_final'))} m/s^2 without "
            f"noise ({_g(100 * _v(m, 'g_r_rel_error_final'))} % off); Omega = 1 gives the "
            f"estimate a time constant of {_g(_v(m, 'g_r_time_constant_s'))} s (claim 7b).")


# ----------------------------------------------------------------------------------------------
# Notes next to the claims: what the rows measure that a verdict alone does not say.

def _notes(claims, study) -> list[str]:
    C = _by_key(claims)
    notes = []
    m3b, m3c = C["3b"].measured, C["3c"].measured
    notes.append(
        "**Claim 3 (FL not robust).** With the dirty-derivative rates that ASMC also gets, FL "
        f"under ground effect and noise completes {m3b['completed']} seeds (final z "
        f"{_range(m3b, 'final_z_m', unit=' m')}, max tilt after 5 s "
        f"{_range(m3b, 'max_tilt_deg_after_5s', unit=' deg')}): it fails to land but does not "
        "diverge (row 3b). It diverges, within "
        f"{_range(m3c, 't_end_s', unit=' s')}, only with raw differenced rates (row 3c), where "
        f"{_range(m3c, 'velocity_clip_fraction', 100, ' %')} of the velocity samples and "
        f"{_range(m3c, 'rate_clip_fraction', 100, ' %')} of the angular-rate samples the "
        "controller sees sit at the sensor's saturation (20 m/s, 10 rad/s). The paper's "
        "'diverge' is reproduced only for the raw differences.")
    m4, m5 = C["4"].measured, C["5"].measured
    notes.append(
        "**Claims 4-6 (landing).** ASMC has not settled at 45 s: it ends at z = "
        f"{_range(m4, 'final_z_m', unit=' m')} without noise and "
        f"{_range(m5, 'final_z_m', unit=' m')} with noise, still descending at "
        f"{_range(m4, 'final_descent_rate_m_s', 1000, ' mm/s')} and "
        f"{_range(m5, 'final_descent_rate_m_s', 1000, ' mm/s')} (slope of z over the last "
        "5 s). At that rate it would reach z = 1 cm after another "
        f"{_range(m4, 'time_to_1cm_s', unit=' s')} and {_range(m5, 'time_to_1cm_s', unit=' s')}; "
        "the descent slows as it nears the ground, and with the landing point held to 90 s "
        "(scenario paper-asmc-long-hold) the noise-free flight reaches z = 1 cm at t = "
        f"{_range(m4, 'long_hold_t_first_below_1cm_s', unit=' s')}. Claims 4-5 pass because "
        "their window allows 0 <= z <= 0.1 m; the landing is slow, "
        "not finished. The lowest altitude of claim 6 is reached at the end of this slow "
        "descent: there is no overshoot.")
    m7a, m7b = C["7a"].measured, C["7b"].measured
    notes.append(
        "**Claim 7 (estimates).** The ground-effect estimate error shrinks over the landing "
        f"(mean {_g(_v(m7b, 'g_r_est_error_first5s_below_z0'))} m/s^2 in the first 5 s below "
        f"z0, {_g(_v(m7b, 'g_r_est_error_last5s'))} in the last 5 s: row 7b), but it has not "
        f"converged: at 45 s g_r_hat = {_g(_v(m7b, 'g_r_hat_final'))} against g_r = "
        f"{_g(_v(m7b, 'g_r_final'))} m/s^2, {_g(100 * _v(m7b, 'g_r_rel_error_final'))} % off "
        f"(with noise {_range(m7b, 'noisy_g_r_rel_error_final', 100, ' %')}). Omega = 1 with "
        f"c3 = 5 gives the estimate a slow time constant of "
        f"{_g(_v(m7b, 'g_r_time_constant_s'))} s (the slow root of lambda^2 + c3 lambda + "
        "Omega = 0), and while g_r grows during the descent the estimate lags it. The slack "
        "estimates do not track the slack values during the flight: rms(<u5> - u5_hat) is "
        f"{_range(m7a, 'asmc_u5_error_ratio', unit='x')} rms(<u5>) without noise and "
        f"{_range(m7a, 'asmc_noise_u5_error_ratio', unit='x')} with noise (row 7a, FAIL, as "
        "this version expects). They cannot: u5_hat, u6_hat never reach the rotors, and "
        "turning their adaptation off flies the same bits (finding F1). Their agreement with "
        "u5, u6 at the end is a property of hover, where all of them are near zero.")
    m8 = C["8"].measured
    pairs = next((v for k, v in m8.items() if k.startswith("pairs")), [])
    closer = sum(1 for p in pairs if abs(p[1]) < abs(p[2]))
    notes.append(
        "**Claim 8 (input magnitude).** Judged seed by seed, with the same noise for both laws "
        f"and an ideal reversible thrust for both: on {m8.get('both_land', '?')} seeds both "
        "meet claim 5's landing criterion, and SMC (c3 = 50) needs "
        f"{_range(m8, 'ratio', unit='x')} ASMC's rms(u1 - g). SMC lands closer to the ground "
        f"than ASMC on {closer} of {len(pairs)} seeds and higher on the others (pairs in the "
        "table); the landing window of claim 5 is the accuracy both are held to (why not a "
        "tighter one: ASMC itself is still descending at 45 s). With the thrust clipped to "
        "[0, 2.5 g] the comparison cannot be made (finding 8b). In rotor power the difference "
        "hardly shows: see the table of input magnitude, clipping and power.")
    m9 = C["9"].measured
    notes.append(
        "**Claim 9 (smoothness).** The total variation over the whole run is dominated by the "
        "first seconds after the 30 deg start: TV(u2) is "
        f"{_g(_v(m9, 'fl_tv_u2'))} for FL against {_g(_v(m9, 'asmc_tv_u2'))} for ASMC, but "
        f"after 5 s {_g(_v(m9, 'fl_tv_u2_after_5s'))} against "
        f"{_g(_v(m9, 'asmc_tv_u2_after_5s'))} (TV(u3): {_g(_v(m9, 'fl_tv_u3_after_5s'))} "
        f"against {_g(_v(m9, 'asmc_tv_u3_after_5s'))}). FL is smoother in both windows, by a "
        "large factor in the transient and by about "
        f"{_g(100 * (1 - _v(m9, 'fl_tv_u2_after_5s') / _v(m9, 'asmc_tv_u2_after_5s')))} % "
        "after it.")
    return notes


def _power_rows(study) -> list[list[str]]:
    rows = []
    for name, label in POWER_SCENARIOS:
        runs = study.summaries.get(name)
        if not runs:
            continue
        hover = _mean(runs, "power_proxy_hover", "series")
        p = _mean(runs, "power_proxy", "series")
        rows.append([label, f"`{name}`", fmt(_mean(runs, "u1_rms_minus_g")),
                     _pct(_mean(runs, "u1_frac_at_min", "series")),
                     _pct(_mean(runs, "u1_frac_at_max", "series")),
                     fmt(p), fmt(p / hover), fmt(_mean(runs, "thrust_power_proxy", "series")),
                     fmt(_mean(runs, "rotor_force_rms_n", "series"))])
    return rows


def _power_note(study) -> str:
    S = study.summaries

    def p(name, key="power_proxy"):
        return _mean(S.get(name, []), key, "series")

    fl, asmc = p("paper-fl"), p("paper-asmc")
    smc, ideal = p("paper-smc-noise-highgain"), p("paper-asmc-noise-ideal-thrust")
    t_smc = p("paper-smc-noise-highgain", "thrust_power_proxy")
    t_ideal = p("paper-asmc-noise-ideal-thrust", "thrust_power_proxy")
    return (
        "Power proxy: the mean over the run of sum_i |F_i|^1.5 [N^1.5], the rotor forces F_i "
        "by the mixer (ideal rotor power grows as thrust^1.5; a reversed force counts by its "
        "magnitude); 'thrust only' gives the collective thrust the same treatment, shared "
        "equally by the rotors. What it means for the claims: without noise FL's inputs cost "
        f"{_g(100 * (1 - fl / asmc))} % less than ASMC's (claim 9, 'more efficient inputs'). "
        "Under noise every sliding-mode run pays about "
        f"{_g(p('paper-asmc-noise') / p('paper-asmc-noise', 'power_proxy_hover'))} times the "
        "hover power, almost all of it for the chattering attitude inputs u2, u3 (rotor-force "
        f"rms {_g(p('paper-asmc-noise', 'rotor_force_rms_n'))} N for a 2.5 kg vehicle): the "
        f"non-adaptive c3 = 50 law and ASMC (both with ideal thrust) differ by "
        f"{_g(abs(100 * (smc / ideal - 1)))} % in total power, although the power of their "
        f"thrust alone differs by {_g(t_smc / t_ideal)}x. The 'power "
        "efficiency' of section 4.2 is real in the thrust channel (claim 8) but is swamped by "
        "the attitude channels that both laws share.")


# ----------------------------------------------------------------------------------------------
# A small document model rendered to both Markdown and HTML. Links to the choices page are
# written [text](choices:anchor) and become choices.md#anchor or choices.html#anchor.

def _choice(text: str, anchor: str | None) -> str:
    return f"[{text}](choices:{anchor})" if anchor else text


def _claims_table(claims, group) -> tuple:
    rows = [c for c in claims if c.claim.group == group]
    return ("table", ["#", "claim", "the paper's words", "criterion", "measured", "verdict",
                      "expected"],
            [[c.claim.key, c.claim.paper, c.claim.quote, c.claim.criterion,
              fmt_measured(c.measured), c.verdict, c.expected] for c in rows])


def _league_section(league) -> list:
    """"Beyond the paper": the league of `quadctl compare`, with what it shows, in words
    written from its numbers."""
    from quadctl.experiments.compare import CONDITIONS, league_table

    def cell(ctrl, cond):
        return league.row(ctrl, cond)

    survivors = {cond: [c for c in league.controllers if cell(c, cond)["completed"] > 0
                        and (cell(c, cond)["final_position_error_m"] or 1e9) < 0.1]
                 for cond in league.conditions}
    lines = [f"{cond}: {', '.join(survivors[cond]) or 'none'}" for cond in league.conditions]
    text = ("The paper compares FL with ASMC only. Here the paper's controllers (fl, asmc, "
            "smc) and three laws used in practice (pid: the PX4 cascade; lqr: LQR about "
            "hover; geometric: Lee, Leok & McClamroch 2010) fly the same mission on the same "
            "plant and sensor, each with its default gains (docs/baselines.md), under "
            "conditions the paper's argument turns on. Ending within 0.1 m of the landing "
            "point, per condition: " + "; ".join(lines) + ". ")
    if "nominal" in league.conditions:
        forces = [(c, cell(c, "nominal")["max_rotor_force_N"]) for c in league.controllers]
        text += ("Peak rotor force the mixer asks for without limits (nominal): "
                 + ", ".join(f"{c} {v:.3g} N" for c, v in forces if v is not None)
                 + f", against a hover thrust of {2.5 * 9.81 / 4:.3g} N per rotor. ")
    if "rotor-limits" in league.conditions:
        lost = [c for c in league.controllers if cell(c, "rotor-limits")["completed"] == 0]
        text += ("With each rotor limited to twice its hover thrust, "
                 + (f"{', '.join(lost)} diverge" if lost else "every controller completes")
                 + ". ")
    text += ("Each law flies its one default tuning, so this is the paper's question asked of "
             "a wider field, not a ranking of the laws in general; `quadctl compare` reruns it "
             "with any controller, a user's included.")
    return [("h2", "Beyond the paper: controllers on equal terms"),
            ("p", text),
            ("table", ["condition", "what it changes"],
             [[c, CONDITIONS[c]] for c in league.conditions]),
            league_table(league),
            ("p", "Means over the completed seeds ('—': none completed). The vehicle study "
                  "(`quadctl study vehicles`, rigid-body presets with motors, noise, wind and "
                  "mass error; several minutes at 100 seeds per cell) is not run here: its "
                  "report is written by that command.")]


def _document(study, claims, figures, metrics, elapsed, command) -> list:
    from quadctl import __version__
    from quadctl.experiments.reproduce import rerun_command

    h = headline(claims)
    when = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    unexpected = ("All verdicts are the ones this version expects." if not h.unexpected else
                  "Verdicts that differ from the ones this version expects: "
                  + ", ".join(h.unexpected) + ".")
    doc = [("h1", "quadctl: reproduction of Lee, Kim & Sastry (2009)"),
           ("p", "D. Lee, H. J. Kim, S. Sastry, \"Feedback Linearization vs. Adaptive Sliding Mode "
                 "Control for a Quadrotor Helicopter\", IJCAS 7(3), 2009. Generated by "
                 f"`{command}` (quadctl {__version__}) on {when}; noisy scenarios over "
                 f"{study.n_seeds} seeds (0..{study.n_seeds - 1})"
                 + (f"; {elapsed:.1f} s in all." if elapsed is not None else ".")),
           ("p", f"**{h.text()}.** Each of the paper's claims 1-9 counts once; a claim checked "
                 "in several parts (rows 3a-3c, 7a-7b) is reproduced when every part passes. "
                 f"Findings of this reproduction that hold: {h.findings[0]} of "
                 f"{h.findings[1]}; errata demonstrated (the printed law fails): "
                 f"{h.errata[0]} of {h.errata[1]}. {unexpected} Every criterion says which run "
                 "status it needs; the choices the paper leaves open are listed on the "
                 "[choices](choices:) page, and every scenario can be rerun with the command "
                 "in the scenario table.")]
    doc.append(("h2", GROUP_TITLES["paper"]))
    doc.append(_claims_table(claims, "paper"))
    for note in _notes(claims, study):
        doc.append(("p", note))
    for group in GROUPS[1:]:
        doc.append(("h2", GROUP_TITLES[group]))
        doc.append(_claims_table(claims, group))
        if group == "finding":
            doc.append(("p", "Finding 8b note: with the thrust clipped to its physical range "
                             "[0, 2.5 g] no gain c3 makes the non-adaptive SMC land under "
                             "noise, so claim 8 compares input magnitudes at equal landing "
                             "accuracy with an idealised, reversible thrust for both "
                             "controllers (scenarios paper-smc-noise-highgain and "
                             "paper-asmc-noise-ideal-thrust; "
                             + _choice("choice", "ideal-thrust") + ")."))
    if getattr(study, "league", None) is not None:
        doc += _league_section(study.league)
    doc.append(("h2", "Input magnitude, clipping and power"))
    doc.append(("p", "Mean over seeds. u1 at its clip: the fraction of control steps with the "
                     "commanded u1 at 0 or at 2.5 g (sliding mode only; '-' for FL, which has "
                     "no clip, and for the ideal-thrust runs, which have none)."))
    doc.append(("table", ["run", "scenario", "rms(u1 - g)", "u1 at 0", "u1 at 2.5 g",
                          "power proxy [N^1.5]", "/ hover", "thrust only [N^1.5]",
                          "rotor-force rms [N]"], _power_rows(study)))
    doc.append(("p", _power_note(study)))
    doc.append(("h2", "Figures"))
    for f in figures:
        doc.append(("figure", f))
    doc.append(("h2", "Metrics of every scenario"))
    doc.append(("p", "Mean over seeds for noisy scenarios. Tracking errors are true position "
                     "minus reference; TV is the total variation of an input over the run; the "
                     "input metrics are of the input the vehicle realises ("
                     + _choice("choice", "realised-input") + ")."))
    doc.append(("table", ["scenario", "controller", "seeds"] + [c[1] for c in METRIC_COLUMNS],
                [[r["scenario"], r["controller"], str(r["seeds"])] + [fmt(r[k]) for k, _ in
                                                                     METRIC_COLUMNS]
                 for r in metrics]))
    doc.append(("h2", "Control-rate study (ASMC, ground effect and noise)"))
    doc.append(_study_table("rate", study.rate_study))
    doc.append(("h2", "Rate filters tried at 100 Hz"))
    doc.append(_study_table("rate estimate", study.filter_study))
    doc.append(("h2", "Scenarios and how to rerun them"))
    doc.append(("p", "Every scenario of this report is a named scenario (`quadctl scenarios`); "
                     "each run is `quadctl simulate NAME --seed S` with the seeds listed "
                     "(noise-free scenarios do not depend on the seed). Its summary is "
                     "runs/NAME-S/summary.json here."))
    doc.append(("table", ["scenario", "description", "seeds", "rerun", "differs from the "
                          "defaults in"],
                [[name, sc.description, _seed_text(study.summaries[name]),
                  f"`{rerun_command(name, seed=study.summaries[name][0]['seed'])}`",
                  _differences(sc)] for name, sc in study.scenarios.items()]))
    doc.append(("h2", "Parameters"))
    doc.append(("p", "Every parameter of the reference scenario paper-asmc-noise (ASMC) and the "
                     "FL controller's of paper-fl; other scenarios differ as listed in the "
                     "scenario table. A source marked 'choice' is a value the paper does not "
                     "give (or prints wrong); its link explains the choice and how to change "
                     "it."))
    base = study.scenarios["paper-asmc-noise"]
    rows = parameter_rows(base)
    fl_rows = [r for r in parameter_rows(study.scenarios["paper-fl"])
               if r["key"].startswith("controller.")]
    doc.append(("table", ["parameter", "value", "unit", "source"],
                [[r["key"], fmt(r["value"]), r["unit"], _choice(r["source"], r["anchor"])]
                 for r in rows + fl_rows]))
    doc.append(("h2", "Errata of the paper fixed here"))
    doc.append(("table", ["equation", "as printed", "correct"],
                [[_choice(e[0], e[3]), e[1], e[2]] for e in ERRATA]))
    return doc


def _seed_text(runs) -> str:
    seeds = [r["seed"] for r in runs]
    return str(seeds[0]) if len(seeds) == 1 else f"{seeds[0]}..{seeds[-1]}"


def _study_table(first: str, rows) -> tuple:
    """A table of a study's rows (label, completed/runs, mean metrics over seeds, rerun)."""
    return ("table", [first, "completed", "final error [m]", "max tilt >5 s [deg]",
                      "rms(u1 - g)", "rerun (seeds)"],
            [[r["label"], f"{r['completed']}/{r['runs']}", fmt(r["final_position_error_m"]),
              fmt(r["max_tilt_deg_after_5s"]), fmt(r["u1_rms_minus_g"]),
              f"`{r['command']} --seed S` (S = {_seed_list(r['seeds'])})"] for r in rows])


def _seed_list(seeds) -> str:
    seeds = list(seeds)
    return str(seeds[0]) if len(seeds) == 1 else f"{seeds[0]}..{seeds[-1]}"


def _differences(sc) -> str:
    from quadctl.analysis.parameters import flatten
    from quadctl.experiments.schema import Scenario

    mine = flatten(sc.model_dump(exclude={"name", "description", "figures"}))
    default = flatten(Scenario(controller=sc.controller.__class__(kind=sc.controller.kind))
                      .model_dump(exclude={"name", "description", "figures"}))
    diff = [f"{k} = {fmt(v)}" for k, v in mine.items() if default.get(k) != v]
    return ", ".join(diff) or "(none)"


_LINK = re.compile(r"\[([^\]]+)\]\(choices:([\w-]*)\)")


def _md_links(text: str) -> str:
    return _LINK.sub(lambda m: f"[{m.group(1)}](choices.md"
                               + (f"#{m.group(2)}" if m.group(2) else "") + ")", text)


def _markdown(doc) -> str:
    lines = []
    for item in doc:
        kind = item[0]
        if kind == "h1":
            lines += [f"# {item[1]}", ""]
        elif kind == "h2":
            lines += [f"## {item[1]}", ""]
        elif kind == "p":
            lines += [_md_links(item[1]), ""]
        elif kind == "table":
            head, rows = item[1], item[2]
            lines.append("| " + " | ".join(head) + " |")
            lines.append("|" + "---|" * len(head))
            for r in rows:
                lines.append("| " + " | ".join(_md_links(str(c)).replace("|", "\\|")
                                                for c in r) + " |")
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
    out = html.escape(text, quote=False)
    parts = out.split("**")
    out = "".join(f"<strong>{p}</strong>" if i % 2 else p for i, p in enumerate(parts))
    parts = out.split("`")
    out = "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))
    return _LINK.sub(lambda m: '<a href="choices.html'
                               + (f"#{m.group(2)}" if m.group(2) else "")
                               + f'">{m.group(1)}</a>', out)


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
                    if str(c) in ("PASS", "FAIL") else f"<td>{_inline(str(c))}</td>"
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
