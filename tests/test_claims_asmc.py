"""Claims 4-9 of SPEC section 8 (the sliding-mode half of Lee, Kim & Sastry 2009, section 5).

Each claim is checked twice: once directly from the simulated time series (recomputing the
number the claim reads, so that a wrong metric cannot pass it), and once through
`quadctl.analysis.claims.evaluate_claims` on the runs' summaries, which must say PASS.
Noisy scenarios run for seeds 0, 1, 2.
"""

from __future__ import annotations

import numpy as np
import pytest

import quadctl
from quadctl.analysis.claims import (
    CLAIMS,
    DEFAULT_THRESHOLDS,
    DERIVED_SCENARIOS,
    evaluate_claims,
    required_scenarios,
)

G = 9.81
SEEDS = (0, 1, 2)
FINAL_ERROR_M = 0.05
LANDING_Z_MAX_M = 0.1
OVERSHOOT_M = -0.01
SLACK_ERROR = 0.01
INPUT_RATIO = 3.0
TAIL_S = 5.0          # the estimate windows of claim 7 [s]
Z0 = 2.0              # ground-effect ceiling [m]


def scenario(name):
    if name in DERIVED_SCENARIOS:
        base, over = DERIVED_SCENARIOS[name]
        return quadctl.load_scenario(base, {**over, "name": name})
    return quadctl.load_scenario(name)


def seeds_of(sc):
    return SEEDS if sc.sensor.noisy else (0,)


# Scenarios whose time series the direct checks below read; the others keep summaries only.
SERIES = ("paper-asmc", "paper-asmc-noise", "paper-fl", "paper-smc-noise",
          "paper-smc-noise-highgain", "paper-asmc-noise-ideal-thrust")


@pytest.fixture(scope="module")
def study():
    """{"results": {name: [Result per seed]} for SERIES, "summaries": {name: [summary]}} for every
    scenario any claim reads."""
    results, summaries = {}, {}
    for name in required_scenarios():
        sc = scenario(name)
        rs = [quadctl.simulate(sc, seed=s) for s in seeds_of(sc)]
        summaries[name] = [r.summary() for r in rs]
        if name in SERIES:
            results[name] = rs
    return {"results": results, "summaries": summaries}


@pytest.fixture(scope="module")
def verdicts(study):
    return {c.claim.key: c for c in evaluate_claims(study["summaries"])}


def test_the_claims_read_the_scenarios_built_here():
    assert set(SERIES) <= set(required_scenarios())
    assert "paper-asmc-noise-ideal-thrust" in DERIVED_SCENARIOS
    keys = [c.key for c in CLAIMS]
    for k in ("4", "5", "6", "7", "8", "9"):
        assert k in keys


def test_noisy_scenarios_ran_for_every_seed(study):
    for name in ("paper-asmc-noise", "paper-smc-noise", "paper-smc-noise-highgain",
                 "paper-asmc-noise-ideal-thrust"):
        assert [s["seed"] for s in study["summaries"][name]] == list(SEEDS)
        # Different seeds really are different noise draws.
        z = [r.metrics["final_z_m"] for r in study["results"][name]]
        assert len(set(z)) == len(SEEDS)
    assert len(study["summaries"]["paper-asmc"]) == 1


# ---------------------------------------------------------------------------------------------
# Claims 4 and 5: ASMC lands with ground effect, without and with noise


def check_landing(r):
    assert r.status == "completed", r.reason
    x, y, z = r.x[-1, :3]
    assert r.t[-1] == pytest.approx(45.0)
    assert r.metrics["final_x_m"] == x and r.metrics["final_y_m"] == y
    assert r.metrics["final_z_m"] == z
    assert abs(x) < FINAL_ERROR_M and abs(y) < FINAL_ERROR_M
    assert 0.0 <= z <= LANDING_Z_MAX_M


def test_claim4_asmc_lands_without_noise(study):
    (r,) = study["results"]["paper-asmc"]
    assert r.scenario.plant.ground_effect and not r.scenario.sensor.noisy
    check_landing(r)


@pytest.mark.parametrize("seed", SEEDS)
def test_claim5_asmc_lands_under_noise(study, seed):
    r = study["results"]["paper-asmc-noise"][seed]
    assert r.seed == seed and r.scenario.sensor.noisy and r.scenario.plant.ground_effect
    check_landing(r)


def test_claims_4_5_pass_in_evaluate_claims(verdicts, study):
    for key, name in (("4", "paper-asmc"), ("5", "paper-asmc-noise")):
        c = verdicts[key]
        assert c.verdict == "PASS", c.measured
        n = len(study["results"][name])
        assert c.measured["completed"] == f"{n}/{n}"
        fz = [r.x[-1, 2] for r in study["results"][name]]
        got = c.measured["final_z_m"]
        assert (got["value"] if n == 1 else got["max"]) == pytest.approx(max(fz), abs=1e-12)


# ---------------------------------------------------------------------------------------------
# Claim 6: no altitude overshoot at landing


def test_claim6_no_overshoot(study, verdicts):
    for name in ("paper-asmc", "paper-asmc-noise"):
        for r in study["results"][name]:
            zmin = r.x[:, 2].min()
            assert r.metrics["min_z_m"] == pytest.approx(zmin, abs=1e-12)
            assert zmin >= OVERSHOOT_M, (name, r.seed, zmin)
    assert verdicts["6"].verdict == "PASS", verdicts["6"].measured


# ---------------------------------------------------------------------------------------------
# Claim 7: the estimates converge (noise-free)


def gr_error_windows(r):
    """Mean |g_r - g_r_hat| over the last 5 s, and over the first 5 s at or below z0."""
    err = np.abs(r.derived["g_r"] - r.internal("g_r_hat"))
    eps = 1e-9 * 1e-3
    last = r.t >= r.t[-1] - TAIL_S - eps
    below = np.flatnonzero(r.x[:, 2] <= Z0)
    assert below.size, "the vehicle never went below z0"
    t_in = r.t[below[0]]
    first = (r.t >= t_in) & (r.t < t_in + TAIL_S - eps)
    return err[last].mean(), err[first].mean(), t_in


def test_claim7_estimates_converge(study, verdicts):
    (r,) = study["results"]["paper-asmc"]
    e5 = abs(r.derived["u5"][-1] - r.internal("u5_hat")[-1])
    e6 = abs(r.derived["u6"][-1] - r.internal("u6_hat")[-1])
    assert r.metrics["u5_est_error_final"] == pytest.approx(e5, abs=1e-12)
    assert r.metrics["u6_est_error_final"] == pytest.approx(e6, abs=1e-12)
    assert e5 < SLACK_ERROR and e6 < SLACK_ERROR
    late, early, t_in = gr_error_windows(r)
    assert r.metrics["t_below_z0_s"] == pytest.approx(t_in)
    assert r.metrics["g_r_est_error_last5s"] == pytest.approx(late, rel=1e-9)
    assert r.metrics["g_r_est_error_first5s_below_z0"] == pytest.approx(early, rel=1e-9)
    assert late < early
    # A real ground effect is being estimated: g_r(0+) ~ 1.79 m/s^2, ~1.5 at 5 cm.
    assert r.derived["g_r"][-1] > 1.0
    assert r.internal("g_r_hat")[-1] > 1.0
    assert verdicts["7"].verdict == "PASS", verdicts["7"].measured


# ---------------------------------------------------------------------------------------------
# Claim 8: adaptive SMC needs smaller inputs than non-adaptive SMC


def rms_u1_minus_g(r):
    return float(np.sqrt(np.mean((r.u[:, 0] - G) ** 2)))


def test_claim8_adaptive_needs_smaller_inputs(study, verdicts):
    R = study["results"]
    high, ideal = R["paper-smc-noise-highgain"], R["paper-asmc-noise-ideal-thrust"]
    low, asmc = R["paper-smc-noise"], R["paper-asmc-noise"]
    # The idealised actuator really is unclipped in both.
    for r in high + ideal:
        assert r.scenario.controller.u1_min_g == -np.inf
        assert r.scenario.controller.u1_max_g == np.inf
        assert r.u[:, 0].min() < 0.0 or r.u[:, 0].max() > 2.5 * G
    # Equal landing accuracy: c3 = 50 lands (mean over seeds) within 5 cm.
    z_high = np.array([r.x[-1, 2] for r in high])
    assert np.all([r.status == "completed" for r in high + ideal])
    assert abs(z_high.mean()) < FINAL_ERROR_M
    for h, a, lo, aa in zip(high, ideal, low, asmc):
        assert h.seed == a.seed == lo.seed == aa.seed
        assert rms_u1_minus_g(h) == pytest.approx(h.metrics["u1_rms_minus_g"], rel=1e-9)
        assert rms_u1_minus_g(a) == pytest.approx(a.metrics["u1_rms_minus_g"], rel=1e-9)
        assert rms_u1_minus_g(h) >= INPUT_RATIO * rms_u1_minus_g(a)
        # With c3 = 5 the non-adaptive law is left g_r/(c3 k3) up.
        assert lo.x[-1, 2] > a.x[-1, 2] and lo.x[-1, 2] > aa.x[-1, 2]
        assert lo.x[-1, 2] > LANDING_Z_MAX_M
    c = verdicts["8"]
    assert c.verdict == "PASS", c.measured
    ratios = [rms_u1_minus_g(h) / rms_u1_minus_g(a) for h, a in zip(high, ideal)]
    assert c.measured["ratio"]["min"] == pytest.approx(min(ratios), rel=1e-9)


# ---------------------------------------------------------------------------------------------
# Claim 9: FL's inputs are smoother than ASMC's without noise


def test_claim9_fl_inputs_smoother(study, verdicts):
    (fl,) = study["results"]["paper-fl"]
    (sm,) = study["results"]["paper-asmc"]
    for r in (fl, sm):
        assert r.status == "completed"
        for i, key in ((1, "tv_u2"), (2, "tv_u3")):
            assert r.metrics[key] == pytest.approx(np.abs(np.diff(r.u[:, i])).sum(), rel=1e-9)
    for i in (1, 2):
        assert np.abs(np.diff(fl.u[:, i])).sum() < np.abs(np.diff(sm.u[:, i])).sum()
    assert verdicts["9"].verdict == "PASS", verdicts["9"].measured


# ---------------------------------------------------------------------------------------------
# The claim checks read the numbers they say they read


@pytest.mark.parametrize("key,thresholds", [
    ("4", {"landing_z_max_m": 0.01}),          # paper-asmc ends ~4.8 cm up
    ("5", {"final_error_m": 0.001}),
    ("6", {"overshoot_m": 0.06}),              # min z is ~5 cm
    ("7", {"slack_error": 0.0}),
    ("8", {"input_ratio": 1e3}),
])
def test_claims_fail_when_their_criterion_is_made_impossible(study, key, thresholds):
    c = {r.claim.key: r for r in evaluate_claims(study["summaries"], thresholds)}[key]
    assert c.verdict == "FAIL", c.measured


def test_claim9_fails_when_the_runs_are_swapped(study):
    """Claim 9 compares paper-fl with paper-asmc: exchanging them must make it fail."""
    S = study["summaries"]
    claim9 = next(c for c in CLAIMS if c.key == "9")
    assert claim9.evaluate(S, DEFAULT_THRESHOLDS).verdict == "PASS"
    swapped = {"paper-fl": S["paper-asmc"], "paper-asmc": S["paper-fl"]}
    assert claim9.evaluate(swapped, DEFAULT_THRESHOLDS).verdict == "FAIL"
