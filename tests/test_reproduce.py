"""`quadctl reproduce`: the reproduction report of Lee, Kim & Sastry (2009).

The whole study runs once for this module, through the CLI (`reproduce --out DIR --seeds 2
--formats png --strict`), into a directory that already holds a stray file: the report must
replace it as a whole. The tests then read the written report only: the claims table must agree
with the per-run summaries it came from, the figures must exist and be valid images, and the
HTML must stand alone. The --strict tests that need other verdicts rerun the CLI on the same
study (run once more, not through the CLI) to save time.
"""

from __future__ import annotations

import csv
import json
from html import unescape
import math
import re
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

import quadctl
from quadctl.analysis.claims import CLAIMS, evaluate_claims, headline
from quadctl.analysis.parameters import CHOICE_ANCHORS
from quadctl.cli import cli
from quadctl.experiments import reproduce as reproduce_module
from quadctl.experiments.loader import scenario_names
from quadctl.experiments.reproduce import study_scenarios

N_SEEDS = 2
STRAY = "stray-from-an-earlier-report.txt"


def invoke(*args):
    return CliRunner().invoke(cli, list(args))


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    base = tmp_path_factory.mktemp("reproduce")
    out = base / "report"
    out.mkdir()
    # An earlier report (its markers) with a stray file: replaced as a whole.
    (out / "index.html").write_text("<html>old report</html>")
    (out / "claims.json").write_text("[]")
    (out / STRAY).write_text("left over")
    (out / "runs").mkdir()
    (out / "runs" / "old-run-9").mkdir()
    res = invoke("reproduce", "--out", str(out), "--seeds", str(N_SEEDS), "--formats", "png",
                 "--strict")
    return {"result": res, "out": out, "base": base}


@pytest.fixture(scope="module")
def claims_json(report):
    return json.loads((report["out"] / "claims.json").read_text())


@pytest.fixture(scope="module")
def summaries(report):
    """{scenario: [summary.json per seed, by seed]} read back from runs/."""
    out = {}
    for p in sorted((report["out"] / "runs").glob("*/summary.json")):
        s = json.loads(p.read_text())
        assert p.parent.name == f"{s['scenario']}-{s['seed']}"
        out.setdefault(s["scenario"], []).append(s)
    for rows in out.values():
        rows.sort(key=lambda s: s["seed"])
    return out


def noisy(name) -> bool:
    return quadctl.load_scenario(name).sensor.noisy


@pytest.fixture(scope="module")
def cached_study():
    """One more study with N_SEEDS seeds, for the CLI runs that only change verdicts."""
    return reproduce_module.run_study(N_SEEDS)


def invoke_on(study, monkeypatch, *args):
    """`quadctl reproduce ARGS` with the study's simulations replaced by `study`."""
    monkeypatch.setattr(reproduce_module, "run_study",
                        lambda n, progress=None, meanwhile=None: study)
    return invoke("reproduce", *args)


# ---------------------------------------------------------------------------------------------
# The run and the files it writes


def test_reproduce_exits_0_with_strict_and_default_criteria(report, claims_json):
    """--strict exits 0 when every verdict is the one this version expects, FAILs included:
    row 7a is expected to FAIL and does."""
    unexpected = [c["claim"] for c in claims_json if c["verdict"] != c["expected"]]
    res = report["result"]
    assert not unexpected, f"verdicts differing from the expected ones: {unexpected}"
    assert res.exit_code == 0, res.output
    assert {c["claim"]: c["verdict"] for c in claims_json}["7a"] == "FAIL"
    assert "8 of the paper's 9 claims reproduced; claim 7 in part" in res.stdout
    assert [c["expected"] for c in claims_json] == [c.expected for c in CLAIMS]
    assert {c["group"] for c in claims_json} == {"paper", "finding", "erratum"}


def test_report_files(report):
    out = report["out"]
    for name in ("index.html", "report.md", "claims.json", "metrics.csv"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert (out / "figures").is_dir()
    assert any((out / "figures").glob("*.png"))
    assert not list((out / "figures").glob("*.svg"))        # --formats png only


def test_a_summary_for_every_run(report, summaries):
    """runs/<scenario>-<seed>/summary.json for every scenario of the study: seeds 0..N-1 where
    there is sensor noise, seed 0 only for deterministic scenarios."""
    assert set(summaries) == set(study_scenarios())
    for name in study_scenarios():
        want = list(range(N_SEEDS)) if noisy(name) else [0]
        assert [s["seed"] for s in summaries[name]] == want, name
        for s in summaries[name]:
            assert (report["out"] / "runs" / f"{name}-{s['seed']}" / "summary.json").is_file()
            assert s["status"] in ("completed", "diverged")


def test_report_replaced_atomically(report):
    """The old directory's content is gone, and no temporary .report-* directory is left."""
    out, base = report["out"], report["base"]
    assert not (out / STRAY).exists()
    assert not (out / "runs" / "old-run-9").exists()
    assert [p.name for p in base.iterdir()] == ["report"]
    assert not list(base.glob(".report-*"))


# ---------------------------------------------------------------------------------------------
# The claims table agrees with the runs it came from


def same(a, b) -> bool:
    """Equality of JSON-like values, NaN equal to NaN."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def test_claims_json_is_reproduced_from_the_run_summaries(claims_json, summaries):
    """Re-evaluating every claim on runs/*/summary.json gives the same numbers and verdicts."""
    again = evaluate_claims(summaries)
    assert [c["claim"] for c in claims_json] == [c.claim.key for c in again]
    for written, c in zip(claims_json, again):
        assert written["verdict"] == c.verdict, written["claim"]
        assert written["scenarios"] == list(c.claim.scenarios)
        assert same(written["measured"], json.loads(json.dumps(c.measured))), written["claim"]


def claim(claims_json, key):
    return next(c for c in claims_json if c["claim"] == key)


def run(summaries, name, seed=0):
    return next(s for s in summaries[name] if s["seed"] == seed)


def test_claim_numbers_by_hand(claims_json, summaries):
    """A few numbers of the table checked directly against single summary.json files."""
    c1 = claim(claims_json, "1")["measured"]
    fl = run(summaries, "paper-fl")["metrics"]
    assert c1["final_position_error_m"] == {"value": fl["final_position_error_m"]}
    assert c1["max_tilt_deg_after_5s"] == {"value": fl["max_tilt_deg_after_5s"]}

    c5 = claim(claims_json, "5")["measured"]
    fx = [abs(run(summaries, "paper-asmc-noise", s)["metrics"]["final_x_m"])
          for s in range(N_SEEDS)]
    assert c5["abs_final_x_m"]["n"] == N_SEEDS
    assert c5["abs_final_x_m"]["mean"] == pytest.approx(sum(fx) / N_SEEDS, rel=1e-12)
    assert c5["abs_final_x_m"]["max"] == max(fx)
    assert c5["completed"] == f"{N_SEEDS}/{N_SEEDS}"

    c8 = claim(claims_json, "8")["measured"]
    ratios = [run(summaries, "paper-smc-noise-highgain", s)["metrics"]["u1_rms_minus_g"]
              / run(summaries, "paper-asmc-noise-ideal-thrust", s)["metrics"]["u1_rms_minus_g"]
              for s in range(N_SEEDS)]
    assert c8["ratio"]["min"] == pytest.approx(min(ratios), rel=1e-12)

    c3 = claim(claims_json, "3c")["measured"]
    raw = summaries["paper-fl-noise-raw"]
    n_div = sum(s["status"] == "diverged" for s in raw)
    assert c3["diverged"] == f"{n_div}/{len(raw)}"

    c9 = claim(claims_json, "9")["measured"]
    assert c9["fl_tv_u2"] == {"value": fl["tv_u2"]}
    assert c9["asmc_tv_u2"] == {"value": run(summaries, "paper-asmc")["metrics"]["tv_u2"]}


def test_metrics_csv_is_the_mean_over_seeds(report, summaries):
    with open(report["out"] / "metrics.csv", newline="") as f:
        rows = {r["scenario"]: r for r in csv.DictReader(f)}
    assert set(rows) == set(summaries)
    for name in ("paper-asmc-noise", "paper-fl"):
        vals = [s["metrics"]["rms_error_x_m"] for s in summaries[name]]
        assert float(rows[name]["rms_error_x_m"]) == pytest.approx(sum(vals) / len(vals),
                                                                    rel=1e-12)
        assert int(rows[name]["seeds"]) == len(vals)


def test_html_and_markdown_show_every_claim_verdict(report, claims_json):
    """The headline counts the paper's claims 1-9 alone (findings and errata in their own
    tables), and every row shows its verdict and the expected one."""
    html = (report["out"] / "index.html").read_text()
    md = (report["out"] / "report.md").read_text()
    results = evaluate_claims_from(claims_json)
    text = headline(results).text()
    for doc in (unescape(html), md):
        assert text in doc
        assert "of the paper's 9 claims reproduced" in doc
        assert f"of {len(claims_json)} claims" not in doc          # not 13 of 13
        for title in ("The paper's claims", "Findings of this reproduction",
                      "Errata demonstrations"):
            assert title in doc
    md_rows = [line for line in md.splitlines() if line.startswith("| ")]
    for c in claims_json:
        assert any(line.startswith(f"| {c['claim']} |") and line.rstrip().endswith(
            f"| {c['verdict']} | {c['expected']} |") for line in md_rows), c["claim"]
    assert html.count('<td class="PASS">PASS</td>') + html.count(
        '<td class="FAIL">FAIL</td>') == 2 * len(claims_json)
    # The findings table comes after the paper's claims, the errata after the findings.
    assert md.index("| F1 |") > md.index("| 9 |") and md.index("| E1 |") > md.index("| S1 |")


def evaluate_claims_from(claims_json):
    """ClaimResult-like objects of the written rows, for `headline`."""
    from quadctl.analysis.claims import ClaimResult

    by_key = {c.key: c for c in CLAIMS}
    return [ClaimResult(by_key[c["claim"]], c["verdict"] == "PASS", c["measured"])
            for c in claims_json]


def test_every_scenario_of_the_report_is_named_and_rerun_bit_for_bit(report, summaries,
                                                                   tmp_path):
    """Each scenario the report uses is a named scenario, its rerun command is in the report,
    and `quadctl simulate NAME --seed S` reproduces the report's summary of that run."""
    md = (report["out"] / "report.md").read_text()
    for name in study_scenarios():
        assert name in scenario_names(), name
        assert f"`quadctl simulate {name} --seed 0`" in md, name
    name = "paper-asmc-noise-ideal-thrust"
    res = invoke("simulate", name, "--seed", "1", "--out", str(tmp_path / "run"),
                 "--no-figures")
    assert res.exit_code == 0, res.output
    mine = json.loads((tmp_path / "run" / "summary.json").read_text())
    theirs = run(summaries, name, seed=1)
    assert mine["metrics"] == theirs["metrics"]
    assert mine["status"] == theirs["status"]


def test_the_report_cites_choices_it_ships_not_an_unreadable_specification(report):
    out = report["out"]
    md = (out / "report.md").read_text()
    html = (out / "index.html").read_text()
    assert "SPEC" not in md and "SPEC" not in html
    choices = (out / "choices.html").read_text()
    assert (out / "choices.md").is_file()
    anchors = set(re.findall(r'href="choices\.html#([\w-]+)"', html))
    assert anchors and anchors <= CHOICE_ANCHORS
    for a in anchors:
        assert f'id="{a}"' in choices
    # The parameters table links z_cg, a value the paper does not give, to its choice.
    assert re.search(r"\| plant\.z_cg \|[^\n]*\(choices\.md#z-cg\)", md)


# ---------------------------------------------------------------------------------------------
# Figures and self-containedness


class _Links(HTMLParser):
    def __init__(self):
        super().__init__()
        self.img, self.links = [], []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.img.append(a.get("src"))
        for key in ("src", "href"):
            if a.get(key) is not None:
                self.links.append((tag, a[key]))


def html_links(report):
    p = _Links()
    p.feed((report["out"] / "index.html").read_text())
    return p


def md_images(report):
    return re.findall(r"!\[[^\]]*\]\(([^)\s]+)\)", (report["out"] / "report.md").read_text())


def check_png(path: Path):
    assert path.is_file(), path
    with Image.open(path) as im:
        im.verify()
    with Image.open(path) as im:
        assert im.format == "PNG"
        w, h = im.size
        assert w > 100 and h > 100, (path, im.size)


def test_every_figure_named_in_the_report_is_a_valid_png(report):
    out = report["out"]
    imgs = html_links(report).img
    md = md_images(report)
    assert len(imgs) >= 10 and imgs == md          # both documents show the same figures
    assert len(set(imgs)) == len(imgs)
    for src in imgs:
        assert src.startswith("figures/") and src.endswith(".png"), src
        check_png(out / src)


def test_html_is_self_contained(report):
    """No resource from the network: every src/href is a relative path to a file beside it."""
    out = report["out"]
    html = (out / "index.html").read_text()
    links = html_links(report).links
    assert links
    for tag, ref in links:
        assert not re.match(r"^([a-z][a-z0-9+.-]*:|//)", ref, re.I), (tag, ref)
        assert (out / ref.partition("#")[0]).is_file(), (tag, ref)
    assert not re.search(r"<script[^>]*\bsrc=", html, re.I)
    assert not re.search(r"<link[^>]*rel=[\"']?stylesheet", html, re.I)
    assert not re.search(r"url\(\s*['\"]?(https?:)?//", html, re.I)
    assert not re.search(r"@import", html, re.I)
    for link in md_images(report):
        assert not re.match(r"^https?://", link)


# ---------------------------------------------------------------------------------------------
# --strict with an impossible criterion, and bad options


def test_strict_exits_nonzero_when_a_criterion_is_impossible(tmp_path, cached_study,
                                                            monkeypatch):
    """final_error_m = -1: no final error can be below it, so claims 1, 4 and 5 fail, verdicts
    this version does not expect: --strict exits 1."""
    out = tmp_path / "strict"
    res = invoke_on(cached_study, monkeypatch, "--out", str(out), "--seeds", str(N_SEEDS),
                    "--formats", "png", "--strict", "--criterion", "final_error_m=-1")
    assert res.exit_code == 1, res.output
    verdicts = {c["claim"]: c["verdict"] for c in json.loads((out / "claims.json").read_text())}
    for key in ("1", "4", "5"):
        assert verdicts[key] == "FAIL", key
    assert (out / "index.html").is_file()        # the report is written all the same
    assert not list(tmp_path.glob(".strict-*"))


def test_strict_exits_nonzero_when_an_expected_fail_passes(tmp_path, cached_study, monkeypatch):
    """A regression the other way: slack_rms_ratio = 2 lets row 7a (expected FAIL) pass."""
    out = tmp_path / "strict"
    res = invoke_on(cached_study, monkeypatch, "--out", str(out), "--formats", "png",
                    "--strict", "--criterion", "slack_rms_ratio=2")
    assert res.exit_code == 1, res.output
    rows = {c["claim"]: c for c in json.loads((out / "claims.json").read_text())}
    assert rows["7a"]["verdict"] == "PASS" and rows["7a"]["expected"] == "FAIL"
    assert "(expected FAIL)" in res.stdout
    # Without --strict the same run exits 0: the report is the product, --strict the guard.
    res = invoke_on(cached_study, monkeypatch, "--out", str(out), "--formats", "png",
                    "--criterion", "slack_rms_ratio=2")
    assert res.exit_code == 0, res.output


@pytest.mark.parametrize("bad", [
    ("--criterion", "nonsense=1"),
    ("--criterion", "final_error_m=abc"),
    ("--seeds", "0"),
    ("--formats", "gif"),
])
def test_bad_option_is_one_line_exit_2_and_writes_nothing(tmp_path, bad):
    out = tmp_path / "never"
    res = invoke("reproduce", "--out", str(out), *bad)
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, f"stderr of {bad} is {len(lines)} lines: {res.stderr!r}"
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_a_directory_that_is_not_a_report_is_refused_and_kept(tmp_path, monkeypatch):
    """Replacing the report must never delete a user's files: a non-empty directory without a
    previous report, and the current directory (or one containing it), are refused up front."""
    user = tmp_path / "project"
    user.mkdir()
    (user / "thesis.tex").write_text("precious")
    res = invoke("reproduce", "--out", str(user), "--seeds", "1", "--formats", "png")
    assert res.exit_code == 2
    assert "not a quadctl report" in res.output
    assert (user / "thesis.tex").read_text() == "precious"
    monkeypatch.chdir(user)
    for out in (".", str(tmp_path)):
        res = invoke("reproduce", "--out", out, "--seeds", "1", "--formats", "png")
        assert res.exit_code == 2, out
        assert "current directory" in res.output or "not a quadctl report" in res.output
    assert (user / "thesis.tex").read_text() == "precious"


# ---------------------------------------------------------------------------------------------
# Issue #14: the study in worker processes, figures reused


def test_the_study_shared_out_to_workers_is_the_study_run_one_by_one(monkeypatch):
    """Every run has its own seed: forked workers give the summaries, the kept results and the
    progress messages of the runs made one after the other."""
    short = {"sim.duration": 3.0}
    monkeypatch.setattr(reproduce_module, "study_scenarios",
                        lambda: ["paper-fl", "paper-asmc-noise", "paper-fl-noise-raw"])
    monkeypatch.setattr(reproduce_module, "RATE_STUDY_HZ", (1000.0, 100.0))
    monkeypatch.setattr(reproduce_module, "FILTER_STUDY_TAU", (0.02, "raw"))
    monkeypatch.setattr(reproduce_module, "load_scenario",
                        lambda name, over=None: quadctl.load_scenario(name, {**short,
                                                                             **(over or {})}))
    said = {1: [], 2: []}
    studies = {n: reproduce_module.run_study(2, league=False, workers=n,
                                             progress=lambda *a, n=n: said[n].append(a))
               for n in (1, 2)}
    one, two = studies[1], studies[2]
    assert said[1] == said[2] and len(said[1]) == 3 + 2 + 2 + 1
    assert json.dumps(one.summaries) == json.dumps(two.summaries)
    assert json.dumps([one.rate_study, one.filter_study]) == \
        json.dumps([two.rate_study, two.filter_study])
    assert list(one.results) == list(two.results) == list(one.summaries)
    for name, r in one.results.items():
        for field in ("t", "x", "u", "internals", "measurement", "kernel_metrics"):
            np.testing.assert_array_equal(getattr(two.results[name], field), getattr(r, field))
    # The rate study's groups fly as batches in lanes: its row is the one of the runs' own
    # `simulate` summaries.
    over = {"sim.control_rate_hz": 100.0}
    sc = quadctl.load_scenario(reproduce_module.RATE_STUDY_BASE, {**short, **over})
    want = reproduce_module._mean_summary(
        "100 Hz", sc, 2, {"rate_hz": 100.0, "command": one.rate_study[1]["command"]},
        [quadctl.simulate(sc, seed=s).summary() for s in range(2)])
    assert json.dumps(one.rate_study[1]) == json.dumps(want)


def test_a_second_report_copies_the_figures_that_did_not_change(tmp_path, cached_study,
                                                                monkeypatch):
    """Into the same directory, a figure whose runs and code are unchanged is copied from the
    report being replaced (its PNG carries the hash of what it shows), not drawn again."""
    from quadctl.plotting.render import KEY_CHUNK, png_key

    out = tmp_path / "again"
    assert invoke_on(cached_study, monkeypatch, "--out", str(out), "--formats", "png",
                     "--seeds", str(N_SEEDS)).exit_code == 0
    fig4 = out / "figures" / "fig04_fl_states.png"
    key = png_key(fig4)
    assert key and len(key) == 64
    # Stand-in with the same key: copied as it is, so a copy is told from a new drawing.
    from PIL import Image, PngImagePlugin

    info = PngImagePlugin.PngInfo()
    info.add_text(KEY_CHUNK, key)
    Image.new("RGB", (400, 300), "white").save(fig4, pnginfo=info)
    assert invoke_on(cached_study, monkeypatch, "--out", str(out), "--formats", "png",
                     "--seeds", str(N_SEEDS)).exit_code == 0
    with Image.open(fig4) as im:
        assert im.size == (400, 300)
    check_png(out / "figures" / "fig05_fl_inputs.png")


def test_the_league_flown_baselines_first_is_the_league_in_plan_order():
    """The study flies the league's baselines before the paper's controllers (so that a first
    run compiles each loop once); the league it reports is `run_compare` of the plan, in the
    plan's order, value for value."""
    from quadctl.experiments.compare import plan_compare, run_compare

    plan = {"conditions": ["nominal", "noise"], "sets": {"sim.duration": 2.0}}
    kinds = ("fl", "pid")                  # flown pid first, reported fl first
    got = reproduce_module._run_league(2, kinds, **plan)
    want = run_compare(plan_compare(kinds, seeds=2, **plan), progress=False)
    assert [(r["controller"], r["condition"]) for r in got.rows] == [
        ("fl", "nominal"), ("fl", "noise"), ("pid", "nominal"), ("pid", "noise")]
    assert got.controllers == want.controllers and got.conditions == want.conditions
    assert list(got.runs) == list(want.runs)
    assert repr(got.rows) == repr(want.rows) and repr(got.runs) == repr(want.runs)
