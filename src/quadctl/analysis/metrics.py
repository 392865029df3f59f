"""Run metrics (the keys of `summary.json`), from the kernel's online accumulators.

The kernel accumulates the same quantities for a recorded single run and for an unrecorded batch
run, so both report identical numbers; controller-specific metrics use the final row.
"""

from __future__ import annotations

import math

import numpy as np

from quadctl.sim import kernel as K

METRIC_KEYS = (
    "final_position_error_m", "final_x_m", "final_y_m", "final_z_m", "min_z_m",
    "rms_error_x_m", "rms_error_y_m", "rms_error_z_m", "max_position_error_m",
    "max_tilt_deg_after_5s", "u1_rms_minus_g", "tv_u2", "tv_u3", "t_below_z0_s",
    "max_rotor_force_N", "saturated_fraction",
)
SMC_METRIC_KEYS = ("u5_est_error_final", "u6_est_error_final", "g_r_est_error_last5s",
                   "g_r_est_error_first5s_below_z0")


def slack_values(x, u1, r1, r2):
    """True slack inputs u5 = r1 - a_x u1, u6 = r2 - a_y u1 (eq. 26), a_x, a_y the brackets
    of (5)-(6) at the true attitude. Works on scalars or arrays (rows of x)."""
    x = np.asarray(x)
    phi, theta, psi = x[..., 3], x[..., 4], x[..., 5]
    cph_sth, sph = np.cos(phi) * np.sin(theta), np.sin(phi)
    cps, sps = np.cos(psi), np.sin(psi)
    ax = cph_sth * cps + sph * sps
    ay = cph_sth * sps - sph * cps
    return r1 - ax * u1, r2 - ay * u1


def summary_metrics(km, controller, final_x, final_u, final_int) -> dict:
    """The metrics dictionary from the kernel accumulators `km` and the final row."""
    rows = km[K.M_ROWS]
    nan = math.nan
    if rows == 0:
        out = dict.fromkeys(METRIC_KEYS, nan)
    else:
        out = {
            "final_position_error_m": km[K.M_FINAL_ERR],
            "final_x_m": final_x[0],
            "final_y_m": final_x[1],
            "final_z_m": km[K.M_FINAL_Z],
            "min_z_m": km[K.M_MIN_Z],
            "rms_error_x_m": math.sqrt(km[K.M_SSE_X] / rows),
            "rms_error_y_m": math.sqrt(km[K.M_SSE_Y] / rows),
            "rms_error_z_m": math.sqrt(km[K.M_SSE_Z] / rows),
            "max_position_error_m": km[K.M_MAX_ERR],
            # -1: no row at or after the window's start (diverged before it): undefined.
            "max_tilt_deg_after_5s": (math.degrees(km[K.M_MAX_TILT_5])
                                      if km[K.M_MAX_TILT_5] >= 0.0 else nan),
            "u1_rms_minus_g": math.sqrt(km[K.M_SS_U1G] / rows),
            "tv_u2": km[K.M_TV_U2],
            "tv_u3": km[K.M_TV_U3],
            "t_below_z0_s": km[K.M_T_ENTER] if km[K.M_T_ENTER] >= 0 else nan,
            "max_rotor_force_N": km[K.M_MAX_F],
            # Fraction of rows at which the actuator chain clipped the command.
            "saturated_fraction": km[K.M_SAT] / rows,
        }
    if controller.gr_hat_index >= 0:
        names = controller.internals
        if rows == 0:
            out.update(dict.fromkeys(SMC_METRIC_KEYS, nan))
        else:
            u5, u6 = slack_values(final_x, final_u[0], final_int[names.index("r1")],
                                  final_int[names.index("r2")])
            out["u5_est_error_final"] = abs(float(u5) - final_int[names.index("u5_hat")])
            out["u6_est_error_final"] = abs(float(u6) - final_int[names.index("u6_hat")])
            n = km[K.M_GR_N]
            out["g_r_est_error_last5s"] = km[K.M_GR_ERR] / n if n > 0 else nan
            n = km[K.M_GR_N_EARLY]
            out["g_r_est_error_first5s_below_z0"] = km[K.M_GR_ERR_EARLY] / n if n > 0 else nan
    return {k: float(v) for k, v in out.items()}


# ----------------------------------------------------------------------------------------------
# Metrics of the recorded time series (a `Result` with its rows), beyond the kernel's online
# accumulators: what the report and the claims need about input quality, power, settling and
# the estimates during flight. They need the record, so batch runs do not have them.

SERIES_METRIC_KEYS = (
    "tv_u2_after_5s", "tv_u3_after_5s", "tilt_window_max_deg", "sustained_tilt_deg",
    "max_tilt_deg", "final_descent_rate_m_s", "time_to_1cm_s", "t_first_below_1cm_s",
    "u1_frac_at_min",
    "u1_frac_at_max", "power_proxy", "power_proxy_hover", "thrust_power_proxy",
    "rotor_force_rms_n",
    "velocity_clip_fraction", "rate_clip_fraction", "trajectory_digest",
)
SMC_SERIES_METRIC_KEYS = (
    "u5_rms", "u5_est_error_rms", "u6_rms", "u6_est_error_rms", "u5_mean_rms",
    "u5_mean_est_error_rms", "u6_mean_rms", "u6_mean_est_error_rms", "u5_hat_range", "u6_hat_range",
    "g_r_final", "g_r_hat_final", "g_r_rel_error_final", "g_r_time_constant_s",
)
TILT_WINDOW_S = 5.0       # width of the windows of `tilt_window_max_deg` [s]
DESCENT_WINDOW_S = 5.0    # the final descent rate is the slope of z over this last window [s]
SETTLED_Z_M = 0.01        # `time_to_1cm_s`: time to reach this altitude at the final rate [m]
MEAN_WINDOW_S = 0.25      # moving mean of the slack values (what an estimate could follow) [s]


def moving_mean(t, y, window: float = MEAN_WINDOW_S) -> np.ndarray:
    """Centred moving mean of y over `window` seconds (shrinking at the ends; NaN ignored)."""
    y = np.asarray(y, float)
    if len(t) < 2:
        return y.copy()
    dt = float(np.median(np.diff(t)))
    half = max(int(round(0.5 * window / dt)), 1)
    good = np.isfinite(y)
    c = np.concatenate([[0.0], np.cumsum(np.where(good, y, 0.0))])
    n = np.concatenate([[0], np.cumsum(good)])
    i = np.arange(len(y))
    lo = np.clip(i - half, 0, len(y))
    hi = np.clip(i + half + 1, 0, len(y))
    with np.errstate(invalid="ignore", divide="ignore"):
        return (c[hi] - c[lo]) / (n[hi] - n[lo])


def adaptation_time_constant(c3: float, omega: float) -> float:
    """Slow time constant [s] of the ground-effect estimate of (34) with sigma(S) = S.

    On the z row, with the exact inverse of G, s3' = -c3 s3 + (g_r - g_r_hat) and
    (g_r - g_r_hat)' = -omega s3 for a constant g_r, so the estimate error obeys
    lambda^2 + c3 lambda + omega = 0. The slow root gives tau = 2 / (c3 - sqrt(c3^2 - 4 omega))
    (about c3 / omega when c3^2 >> 4 omega; 4.79 s for the paper's c3 = 5, Omega = 1). Infinite
    for omega = 0 (no adaptation); for c3^2 < 4 omega the roots are complex, tau = 2 / c3.
    """
    if omega <= 0.0:
        return math.inf
    disc = c3 * c3 - 4.0 * omega
    if disc < 0.0:
        return 2.0 / c3
    return 2.0 / (c3 - math.sqrt(disc))


def _rms(a) -> float:
    a = np.asarray(a, float)
    return float(np.sqrt(np.mean(a * a))) if a.size else math.nan


def series_metrics(result) -> dict:
    """Metrics of a recorded run that the kernel does not accumulate (plain JSON values).

    - `tv_u2_after_5s`, `tv_u3_after_5s`: total variation of the realised u2, u3 over
      t >= `sim.tilt_metric_from` (5 s), i.e. after the transient from the 30 deg start.
    - `tilt_window_max_deg`: max(|phi|, |theta|) in each `TILT_WINDOW_S` window from 5 s to the
      end [deg]; `sustained_tilt_deg` is the smallest of them (a tilt held in every window);
      `max_tilt_deg` the largest over the whole run.
    - `final_descent_rate_m_s`: -dz/dt as the least-squares slope of z over the last
      `DESCENT_WINDOW_S` (positive when descending); `time_to_1cm_s`: time to reach z = 1 cm at
      that rate from the final z (0 if already there, inf if not descending; a lower bound,
      since the descent slows as it nears the ground); `t_first_below_1cm_s`: the first time
      the vehicle is at or below 1 cm (None if never).
    - `u1_frac_at_min`, `u1_frac_at_max`: fraction of control steps with the commanded u1 at the
      controller's lower or upper clip (sliding mode; None for a controller or a side without a
      clip).
    - `power_proxy`: mean over the run of sum_i |F_i|^1.5 [N^1.5], the rotor forces F_i by the
      mixer (ideal rotor power is proportional to T^1.5 by momentum theory; a reversed force
      counts by its magnitude); `power_proxy_hover` the same for hover (F_i = m g / 4);
      `thrust_power_proxy` the same with the collective thrust shared equally by the rotors
      (4 |m u1_real / 4|^1.5: the part of the power that u1 alone decides);
      `rotor_force_rms_n`: rms of the rotor forces over rotors and time [N].
    - `velocity_clip_fraction`, `rate_clip_fraction`: fraction of the rate samples the
      controller saw (dx..dz, dphi..dpsi) at the sensor's saturation.
    - `trajectory_digest`: SHA-256 of the true state and the applied input (t, x, u): equal
      digests mean bit-identical trajectories.
    - sliding mode: `u5_rms`, `u5_est_error_rms` (rms of u5 and of u5 - u5_hat over the run),
      `u5_mean_rms`, `u5_mean_est_error_rms` (the same for the `MEAN_WINDOW_S` moving mean of
      u5, which is what an estimate could follow when u5 chatters), the same for u6;
      `u5_hat_range`, `u6_hat_range` ([min, max]); `g_r_final`,
      `g_r_hat_final`, `g_r_rel_error_final` (|g_r - g_r_hat| / g_r at the last row, None
      without ground effect); `g_r_time_constant_s` (`adaptation_time_constant`, sigma = S
      only).
    """
    import hashlib

    t, x = result.t, result.x
    sc = result.scenario
    nan = math.nan
    out: dict = {}
    ur = result.u_real
    after = t >= sc.sim.tilt_metric_from - 1e-9
    for i, key in ((1, "tv_u2_after_5s"), (2, "tv_u3_after_5s")):
        out[key] = float(np.abs(np.diff(ur[after, i])).sum()) if after.sum() > 1 else nan
    tilt = np.degrees(np.max(np.abs(x[:, 3:5]), axis=1)) if len(t) else np.zeros(0)
    windows = []
    if len(t):
        start = sc.sim.tilt_metric_from
        while start < t[-1] - 1e-9:
            sel = (t >= start - 1e-9) & (t < start + TILT_WINDOW_S - 1e-9)
            if sel.any():
                windows.append(float(tilt[sel].max()))
            start += TILT_WINDOW_S
    out["tilt_window_max_deg"] = windows
    out["sustained_tilt_deg"] = min(windows) if windows else nan
    out["max_tilt_deg"] = float(tilt.max()) if len(t) else nan
    last = t >= (t[-1] - DESCENT_WINDOW_S - 1e-9) if len(t) else np.zeros(0, bool)
    if last.sum() >= 2:
        slope = float(np.polyfit(t[last] - t[last][0], x[last, 2], 1)[0])
        rate = -slope
        z = float(x[-1, 2])
        out["final_descent_rate_m_s"] = rate
        if z <= SETTLED_Z_M:
            out["time_to_1cm_s"] = 0.0
        else:
            out["time_to_1cm_s"] = (z - SETTLED_Z_M) / rate if rate > 0 else math.inf
    else:
        out["final_descent_rate_m_s"] = out["time_to_1cm_s"] = nan
    below = np.flatnonzero(x[:, 2] <= SETTLED_Z_M) if len(t) else np.zeros(0, int)
    out["t_first_below_1cm_s"] = float(t[below[0]]) if below.size else None
    ctrl = sc.controller
    out["u1_frac_at_min"] = out["u1_frac_at_max"] = None
    if hasattr(ctrl, "u1_min_g") and len(t):
        u1 = result.u[:, 0]
        if math.isfinite(ctrl.u1_min_g):
            out["u1_frac_at_min"] = float(np.mean(u1 <= ctrl.u1_min_g * sc.model.g))
        if math.isfinite(ctrl.u1_max_g):
            out["u1_frac_at_max"] = float(np.mean(u1 >= ctrl.u1_max_g * sc.model.g))
    F = np.column_stack([result.derived[f"F{i}"] for i in range(1, 5)])
    out["power_proxy"] = float(np.mean(np.sum(np.abs(F) ** 1.5, axis=1))) if len(t) else nan
    out["power_proxy_hover"] = float(4.0 * (sc.plant.mass * sc.plant.g / 4.0) ** 1.5)
    out["thrust_power_proxy"] = (float(np.mean(4.0 * np.abs(sc.plant.mass * ur[:, 0] / 4.0)
                                               ** 1.5)) if len(t) else nan)
    out["rotor_force_rms_n"] = _rms(F)
    m = result.measurement
    if len(t):
        out["velocity_clip_fraction"] = float(np.mean(np.abs(m[:, 6:9])
                                                      >= sc.sensor.velocity_limit))
        out["rate_clip_fraction"] = float(np.mean(np.abs(m[:, 9:12]) >= sc.sensor.rate_limit))
    else:
        out["velocity_clip_fraction"] = out["rate_clip_fraction"] = nan
    h = hashlib.sha256()
    for a in (t, x, result.u):
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    out["trajectory_digest"] = h.hexdigest()
    if "u5_hat" in result.internal_names:
        for name in ("u5", "u6"):
            true, est = result.derived[name], result.internal(name + "_hat")
            out[f"{name}_rms"] = _rms(true)
            out[f"{name}_est_error_rms"] = _rms(true - est)
            mean = moving_mean(t, true)
            out[f"{name}_mean_rms"] = _rms(mean)
            out[f"{name}_mean_est_error_rms"] = _rms(mean - est)
            out[f"{name}_hat_range"] = ([float(est.min()), float(est.max())] if len(t)
                                        else [nan, nan])
        gr, grh = result.derived["g_r"], result.internal("g_r_hat")
        if len(t) and sc.plant.ground_effect:
            out["g_r_final"] = float(gr[-1])
            out["g_r_hat_final"] = float(grh[-1])
            out["g_r_rel_error_final"] = (float(abs(gr[-1] - grh[-1]) / gr[-1]) if gr[-1] > 0
                                          else None)
        else:
            out["g_r_final"] = out["g_r_hat_final"] = out["g_r_rel_error_final"] = None
        adaptive = getattr(ctrl, "adaptive", False)
        out["g_r_time_constant_s"] = (
            adaptation_time_constant(ctrl.C[2], ctrl.omega if adaptive else 0.0)
            if ctrl.sigma == "linear" else None)
    return _json_safe(out)


def _json_safe(d: dict) -> dict:
    """NaN and infinities as None or strings JSON can hold: NaN -> None, inf -> "inf"."""
    def conv(v):
        if isinstance(v, float):
            if math.isnan(v):
                return None
            if math.isinf(v):
                return "inf" if v > 0 else "-inf"
        if isinstance(v, list):
            return [conv(e) for e in v]
        return v
    return {k: conv(v) for k, v in d.items()}
