"""The paper's claims (SPEC section 8) and the errata demonstrations, as numeric checks.

Each claim names the scenarios it needs, reads only their metrics (the numbers of
`summary.json`), and says PASS or FAIL against thresholds that are parameters, so that a reader
can see exactly what was tested and with which numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from collections.abc import Callable

import numpy as np

# Thresholds of every criterion; `evaluate_claims(..., thresholds=...)` overrides them.
DEFAULT_THRESHOLDS = {
    "final_error_m": 0.05,        # claims 1, 4, 5: final |x|, |y| (or |p - p_d| for FL) below
    "tilt_deg": 10.0,             # claims 1-2: |phi|, |theta| after 5 s below
    "no_landing_z_m": 0.3,        # claim 3: FL with ground effect stays above
    "landing_z_max_m": 0.1,       # claims 4-5: 0 <= final z <= this
    "overshoot_m": -0.01,         # claim 6: min z at least
    "slack_error": 0.01,          # claim 7: |u5 - u5_hat|, |u6 - u6_hat| at the end below
    "input_ratio": 3.0,           # claim 8: rms(u1 - g) of SMC at least this times ASMC's
    "literal_diverge_s": 2.0,     # erratum (23)-(24): the printed FL law diverges before
    "literal37_error_m": 1.0,     # erratum (37): the printed sign ends this far off (or diverges)
}


@dataclass(frozen=True)
class ClaimResult:
    """Outcome of one claim: the numbers measured, and PASS or FAIL."""

    claim: Claim
    passed: bool
    measured: dict

    @property
    def verdict(self) -> str:
        return "PASS" if self.passed else "FAIL"


@dataclass(frozen=True)
class Claim:
    """One claim of the paper (or erratum), its criterion, and how to check it."""

    key: str
    paper: str
    criterion: str
    scenarios: tuple
    check: Callable = field(repr=False)
    quote: str = ""

    def evaluate(self, runs: dict, th: dict) -> ClaimResult:
        passed, measured = self.check(runs, th)
        return ClaimResult(self, bool(passed), measured)


def _m(runs, name, key) -> np.ndarray:
    """Metric `key` of every seed of scenario `name` (array)."""
    return np.array([r["metrics"][key] if r["metrics"][key] is not None else np.nan
                     for r in runs[name]], dtype=float)


def _status(runs, name) -> list:
    return [r["status"] for r in runs[name]]


def stat(values) -> dict:
    """Mean, standard deviation, min and max over seeds (just the value for one seed)."""
    v = np.asarray(values, dtype=float)
    if v.size == 1:
        return {"value": float(v[0])}
    return {"mean": float(np.nanmean(v)), "std": float(np.nanstd(v)),
            "min": float(np.nanmin(v)), "max": float(np.nanmax(v)), "n": int(v.size)}


def _c1(runs, th):
    err, tilt = _m(runs, "paper-fl", "final_position_error_m"), _m(
        runs, "paper-fl", "max_tilt_deg_after_5s")
    ok = all(s == "completed" for s in _status(runs, "paper-fl"))
    return (ok and (err < th["final_error_m"]).all() and (tilt < th["tilt_deg"]).all(),
            {"final_position_error_m": stat(err), "max_tilt_deg_after_5s": stat(tilt)})


def _c3(runs, th):
    z = _m(runs, "paper-fl-ground", "final_z_m")
    raw = _status(runs, "paper-fl-noise-raw")
    t_div = np.array([r["t_end"] for r in runs["paper-fl-noise-raw"]])
    diverged = sum(s == "diverged" for s in raw)
    return ((z > th["no_landing_z_m"]).all() and diverged == len(raw),
            {"fl_ground_final_z_m": stat(z), "fl_noise_raw_diverged": f"{diverged}/{len(raw)}",
             "fl_noise_raw_t_end_s": stat(t_div)})


def _landing(name):
    def check(runs, th):
        fx = np.abs(_m(runs, name, "final_x_m"))
        fy = np.abs(_m(runs, name, "final_y_m"))
        fz = _m(runs, name, "final_z_m")
        completed = sum(s == "completed" for s in _status(runs, name))
        ok = (completed == len(runs[name]) and (fx < th["final_error_m"]).all()
              and (fy < th["final_error_m"]).all() and (fz >= 0).all()
              and (fz <= th["landing_z_max_m"]).all())
        return ok, {"abs_final_x_m": stat(fx), "abs_final_y_m": stat(fy),
                    "final_z_m": stat(fz), "completed": f"{completed}/{len(runs[name])}"}
    return check


def _c6(runs, th):
    a = _m(runs, "paper-asmc", "min_z_m")
    b = _m(runs, "paper-asmc-noise", "min_z_m")
    return (min(a.min(), b.min()) >= th["overshoot_m"],
            {"asmc_min_z_m": stat(a), "asmc_noise_min_z_m": stat(b)})


def _c7(runs, th):
    e5 = _m(runs, "paper-asmc", "u5_est_error_final")
    e6 = _m(runs, "paper-asmc", "u6_est_error_final")
    early = _m(runs, "paper-asmc", "g_r_est_error_first5s_below_z0")
    late = _m(runs, "paper-asmc", "g_r_est_error_last5s")
    ok = (e5 < th["slack_error"]).all() and (e6 < th["slack_error"]).all() and (late < early).all()
    return ok, {"u5_est_error_final": stat(e5), "u6_est_error_final": stat(e6),
                "g_r_est_error_first5s_below_z0": stat(early),
                "g_r_est_error_last5s": stat(late)}


def _c8(runs, th):
    smc_z = _m(runs, "paper-smc-noise-highgain", "final_z_m")
    asmc_z = _m(runs, "paper-asmc-noise-ideal-thrust", "final_z_m")
    smc_u = _m(runs, "paper-smc-noise-highgain", "u1_rms_minus_g")
    asmc_u = _m(runs, "paper-asmc-noise-ideal-thrust", "u1_rms_minus_g")
    low_z = _m(runs, "paper-smc-noise", "final_z_m")
    ratio = smc_u / asmc_u
    # Landing accuracy compared on the mean over seeds (one seed's final z is one noisy sample).
    equal_accuracy = np.abs(smc_z).mean() <= max(np.abs(asmc_z).mean(), th["final_error_m"])
    ok = equal_accuracy and (ratio >= th["input_ratio"]).all() and (low_z > asmc_z).all()
    return ok, {"smc_c3_50_final_z_m": stat(smc_z), "asmc_final_z_m": stat(asmc_z),
                "smc_c3_5_final_z_m": stat(low_z), "smc_u1_rms_minus_g": stat(smc_u),
                "asmc_u1_rms_minus_g": stat(asmc_u), "ratio": stat(ratio)}


def _c8b(runs, th):
    z = _m(runs, "paper-smc-noise-highgain-clipped", "final_z_m")
    return ((z > th["landing_z_max_m"]).all(), {"final_z_m": stat(z)})


def _c9(runs, th):
    fl2, fl3 = _m(runs, "paper-fl", "tv_u2"), _m(runs, "paper-fl", "tv_u3")
    sm2, sm3 = _m(runs, "paper-asmc", "tv_u2"), _m(runs, "paper-asmc", "tv_u3")
    return ((fl2 < sm2).all() and (fl3 < sm3).all(),
            {"fl_tv_u2": stat(fl2), "asmc_tv_u2": stat(sm2), "fl_tv_u3": stat(fl3),
             "asmc_tv_u3": stat(sm3)})


def _e1(runs, th):
    st = _status(runs, "paper-fl-literal")
    t = np.array([r["t_end"] for r in runs["paper-fl-literal"]])
    return (all(s == "diverged" for s in st) and (t < th["literal_diverge_s"]).all(),
            {"status": st[0], "t_end_s": stat(t)})


def _e2(runs, th):
    st = _status(runs, "paper-asmc-literal")
    err = _m(runs, "paper-asmc-literal", "final_position_error_m")
    t = np.array([r["t_end"] for r in runs["paper-asmc-literal"]])
    off = all(s == "diverged" for s in st) or (err > th["literal37_error_m"]).all()
    fixed = _m(runs, "paper-asmc", "final_position_error_m")
    return (off and (fixed < th["literal37_error_m"]).all(),
            {"status": st[0], "t_end_s": stat(t), "final_position_error_m": stat(err),
             "corrected_final_position_error_m": stat(fixed)})


def _s1(runs, th):
    fx = np.abs(_m(runs, "paper-asmc-noise-100hz", "final_x_m"))
    fy = np.abs(_m(runs, "paper-asmc-noise-100hz", "final_y_m"))
    tilt = _m(runs, "paper-asmc-noise-100hz", "max_tilt_deg_after_5s")
    st = _status(runs, "paper-asmc-noise-100hz")
    failed = [s != "completed" or max(x, y) >= th["final_error_m"] or a >= 30.0
              for s, x, y, a in zip(st, fx, fy, tilt)]
    return (all(failed), {"abs_final_x_m": stat(fx), "abs_final_y_m": stat(fy),
                          "max_tilt_deg_after_5s": stat(tilt),
                          "failed": f"{sum(failed)}/{len(failed)}"})


CLAIMS = (
    Claim("1", "FL tracks the mission without noise or ground effect (Figs. 3-5)",
          "paper-fl: final position error < 0.05 m; |phi|, |theta| < 10 deg after 5 s",
          ("paper-fl",), _c1,
          quote="As we can see in Figs. 3-5, the feedback-linearization controller yields a "
                "satisfactory result when there is no noise. (section 5)"),
    Claim("2", "the internal dynamics (phi, theta) of FL are stable (Fig. 4)",
          "paper-fl: completed, |phi|, |theta| < 10 deg after 5 s (bounded, as in 1)",
          ("paper-fl",), _c1,
          quote="Fig. 4 shows that the internal dynamics of FL controller are stable. (section 5)"),
    Claim("3", "FL is not robust to ground effect and sensor noise (section 5)",
          "paper-fl-ground: final z > 0.3 m (does not land); paper-fl-noise-raw: diverged, "
          "every seed", ("paper-fl-ground", "paper-fl-noise-raw"), _c3,
          quote="with uncertainty and sensor noise, the FL controller does not guarantee the "
                "stability, and the resulting trajectory and state variables diverge. "
                "(section 5)"),
    Claim("4", "ASMC completes the mission with ground effect, no noise (Figs. 6-8)",
          "paper-asmc: final |x|, |y| < 0.05 m, 0 <= final z <= 0.1 m", ("paper-asmc",),
          _landing("paper-asmc"),
          quote="Although the sliding mode controller also performs well, [...] (section 5, on "
                "Figs. 6-8)"),
    Claim("5", "ASMC robustly completes the mission under uncertainty and noise (Figs. 9-11)",
          "paper-asmc-noise: as 4 for every seed, none diverged", ("paper-asmc-noise",),
          _landing("paper-asmc-noise"),
          quote="the adaptive sliding mode controller robustly completes the mission under "
                "uncertainty and sensor noise as we can see in Figs. 9 and 10. (section 5)"),
    Claim("6", "the altitude profile has no overshoot at landing (section 5)",
          "paper-asmc, paper-asmc-noise: min z >= -0.01 m", ("paper-asmc", "paper-asmc-noise"),
          _c6,
          quote="To land safely, extra care has been taken so that the altitude profile does not "
                "contain any overshoot. (section 5)"),
    Claim("7", "the estimates u5_hat, u6_hat, g_r_hat converge to the true values (Figs. 12-13)",
          "paper-asmc: |u5 - u5_hat|, |u6 - u6_hat| < 0.01 at the end; mean |g_r - g_r_hat| "
          "over the last 5 s below that of the first 5 s under z0", ("paper-asmc",), _c7,
          quote="the adaptive sliding mode controller achieved good estimates of the auxiliary "
                "inputs and the ground effect both with and without the sensor noise "
                "(section 5)"),
    Claim("8", "adaptive SMC needs smaller inputs than non-adaptive SMC (section 4.2)",
          "at equal landing accuracy (non-adaptive c3 = 50 lands, mean over seeds, at least as "
          "close as ASMC or within 0.05 m, "
          "ideal reversible thrust for both), rms(u1 - g) of SMC >= 3x ASMC's; with c3 = 5 SMC "
          "lands higher than ASMC", ("paper-smc-noise-highgain", "paper-asmc-noise-ideal-thrust",
                                     "paper-smc-noise"), _c8,
          quote="the adaptive sliding mode controller requires smaller input magnitude, which is "
                "a clear advantage in terms of reduced chattering and power efficiency. "
                "(section 4.2)"),
    Claim("8b", "(finding) with a real thrust range the non-adaptive gain cannot buy accuracy",
          "paper-smc-noise-highgain-clipped (u1 in [0, 2.5 g]): final z > 0.1 m, every seed",
          ("paper-smc-noise-highgain-clipped",), _c8b,
          quote="(not in the paper: a finding of this reproduction)"),
    Claim("9", "without noise FL's inputs are smoother than ASMC's (Fig. 5 vs Fig. 8)",
          "total variation of u2 and u3: paper-fl < paper-asmc", ("paper-fl", "paper-asmc"), _c9,
          quote="the feedback linearization uses more efficient inputs without chattering, when "
                "compared with the sliding mode controller (Fig. 4 vs. Fig. 7, and Fig. 5 vs. "
                "Fig. 8). (section 5)"),
    Claim("E1", "erratum (22)-(24): the FL law as printed",
          "paper-fl-literal diverges within 2 s; the corrected law is claim 1",
          ("paper-fl-literal",), _e1,
          quote="(erratum: the law (22)-(24) as printed; SPEC section 2)"),
    Claim("E2", "erratum (37): theta_d printed with the wrong sign",
          "paper-asmc-literal diverges or ends > 1 m off; the corrected sign ends < 1 m off",
          ("paper-asmc-literal", "paper-asmc"), _e2,
          quote="theta_d = e'_x + k_theta e_x (37), as printed"),
    Claim("S1", "(SPEC 5) at 100 Hz the paper's gains do not survive the noise",
          "paper-asmc-noise-100hz: every seed fails claim 5's criterion or tilts >= 30 deg "
          "after 5 s", ("paper-asmc-noise-100hz",), _s1,
          quote="(not in the paper: SPEC section 5, 'At 100 Hz the paper's gains do not survive "
                "the noise with any filter tried')"),
)

# Scenarios that the claims need but that are variants of a named one (name -> (base, overrides)).
DERIVED_SCENARIOS = {
    "paper-asmc-noise-ideal-thrust": (
        "paper-asmc-noise", {"controller.u1_min_g": float("-inf"),
                             "controller.u1_max_g": float("inf"),
                             "description": "ASMC with ground effect and noise, ideal reversible "
                                            "thrust (u1 unclipped), for claim 8"}),
}


def required_scenarios() -> list[str]:
    """Every scenario any claim reads, in first-use order."""
    out: list[str] = []
    for c in CLAIMS:
        for s in c.scenarios:
            if s not in out:
                out.append(s)
    return out


def evaluate_claims(runs: dict, thresholds: dict | None = None) -> list[ClaimResult]:
    """Evaluate every claim on `runs`: scenario name -> list of summary dicts (one per seed).

    Parameters
    ----------
    runs : dict
        Scenario name -> list of `Result.summary()` dictionaries (as in summary.json).
    thresholds : dict, optional
        Overrides of `DEFAULT_THRESHOLDS`, e.g. to make a criterion impossible.
    """
    th = dict(DEFAULT_THRESHOLDS)
    for k, v in (thresholds or {}).items():
        if k not in th:
            raise KeyError(f"unknown threshold '{k}'; allowed: {', '.join(th)}")
        th[k] = float(v)
    return [c.evaluate(runs, th) for c in CLAIMS]
