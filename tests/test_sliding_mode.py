"""The (adaptive) sliding mode controller of section 4 of Lee, Kim & Sastry (2009).

Everything here is checked against the analysis of section 4 (eqs. 28-39) and SPEC section 4,
recomputed independently from the saved time series of `quadctl.simulate`: the definition of the
sliding variable (28), the Lyapunov function (29) and its decrease (30)-(32), the finite-time
reaching of S = 0 under sign(S), the signs of the adaptation laws (33)-(34) and their steady
state (35), the exact vs the small-angle G^-1 of (31), the erratum of (37), the non-adaptive law
of section 4.2 and the exact discretisation of the command filter.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import quadctl
from quadctl.control.sliding_mode import (
    SIGMA_LINEAR,
    SIGMA_SAT,
    SIGMA_SIGN,
    command_filter,
    switching,
)
from quadctl.plant.model import ground_effect

G = 9.81
K = np.array([1.0, 1.0, 0.7, 5.0, 5.0, 10.0])     # SPEC 4 / eq. (45) block
C = np.array([5.0, 5.0, 5.0, 1.0, 1.0, 1.0])
T = 1e-3                                           # control period [s] (1 kHz)
NOISE_SEEDS = (0, 1, 2)
IDEAL_THRUST = {"controller.u1_min_g": float("-inf"), "controller.u1_max_g": float("inf")}
NOISE_OFF = {"sensor.sigma_position": 0.0, "sensor.sigma_angle": 0.0, "sensor.rates": "true"}


def sim(name, over=None, seed=0):
    return quadctl.simulate(quadctl.load_scenario(name, over or {}), seed=seed)


def sliding(r) -> np.ndarray:
    """S = [s1..s6] as logged by the controller (n, 6)."""
    return np.column_stack([r.internal(f"s{i}") for i in range(1, 7)])


@pytest.fixture(scope="module")
def sign_run():
    """paper-asmc (ground effect, no noise) with the switching term sign(S) of (31)."""
    r = sim("paper-asmc", {"controller.sigma": "sign"})
    assert r.status == "completed"
    return r


@pytest.fixture(scope="module")
def asmc():
    r = sim("paper-asmc")
    assert r.status == "completed"
    return r


# ---------------------------------------------------------------------------------------------
# Lyapunov function (29) and the reaching of S = 0


def lyapunov(r) -> np.ndarray:
    """L of (29) with Gamma = diag(1, 1), Omega = 1 (the defaults).

    The adaptation laws are coded as d(u5_hat)/dt = -gamma1 s1, d(g_r_hat)/dt = +omega s3, so the
    weights in (29) that make the cross terms of (32) cancel are 1/gamma and 1/omega; with the
    default gains of 1 both readings of (29) are the same function.
    """
    S = sliding(r)
    d = r.derived
    v5 = d["u5"] - r.internal("u5_hat")
    v6 = d["u6"] - r.internal("u6_hat")
    fr = d["g_r"] - r.internal("g_r_hat")
    return 0.5 * (S ** 2).sum(axis=1) + 0.5 * v5 ** 2 + 0.5 * v6 ** 2 + 0.5 * fr ** 2


def test_lyapunov_function_decreases_in_the_hold_phase(sign_run):
    """L of (29) is non-increasing once the references and the uncertainty stop changing.

    With U of (31) and the adaptation (33)-(34), (30) becomes
        dL/dt = -C^T |S| + v~^T v' + f~_r^T f_r'
    (eq. 32 plus the two terms the paper drops by assuming "v and f_r change slowly enough").
    During the legs these terms are not small: v = [u5, u6] is whatever rows 1-2 need and moves
    with the reference acceleration, and at z0 the ground effect switches on faster than g_r_hat
    can follow; L does rise there, and the test does not look at it. In the hold phase the
    reference is constant from t = 30 s; after 2 s for the landing transient (t >= 32 s) v and
    f_r are constant, so L must not increase.

    Discrete time: with sign(S) at T = 1 ms each s_i chatters in a band of width ~ (c_i + |v~_i|)
    T, so 1/2 S^T S jitters by up to ~1e-4 from one sample to the next. Comparing the maxima of
    L over 0.1 s windows (100 samples, many chatter periods) removes the chatter: those maxima
    must be non-increasing up to round-off (1e-9), and L must end lower than it started.
    """
    r = sign_run
    L = lyapunov(r)
    hold = r.t >= 32.0 - 1e-9
    Lh = L[hold]
    n = len(Lh) // 100 * 100
    wmax = Lh[:n].reshape(-1, 100).max(axis=1)
    assert len(wmax) >= 120
    rises = np.diff(wmax)
    assert rises.max() <= 1e-9, f"L rose by {rises.max():.3e} between 0.1 s windows in the hold"
    assert Lh[-1] < Lh[0]
    # The decrease is the adaptation of g_r_hat toward g_r: the g_r part of L shrinks.
    fr = r.derived["g_r"][hold] - r.internal("g_r_hat")[hold]
    assert abs(fr[-1]) < abs(fr[0])


def test_sliding_variables_converge_to_a_band_of_width_c_T(sign_run):
    """S reaches a neighbourhood of 0 (eq. 32: dL/dt <= -C^T |S|) and stays there.

    With sign(S) held over T, s_i' = -c_i sign(s_i) + (uncertainty, |g_r - g_r_hat| <= 2 on z),
    so the discrete sliding mode keeps |s_i| <= (c_i + 2) T; allow a factor 2.
    """
    r = sign_run
    S = sliding(r)
    last = r.t >= r.t[-1] - 5.0
    bound = 2.0 * (C + 2.0) * T
    worst = np.abs(S[last]).max(axis=0)
    assert (worst <= bound).all(), f"max |s_i| over the last 5 s {worst} > {bound}"
    # ... and it was not there at the start (the psi row starts at s6 = k6 psi0 = 5.24).
    assert np.abs(S[0]).max() > 1.0


def test_reaching_phase_of_the_yaw_row_is_linear_in_time(sign_run):
    """Finite-time reaching: on the yaw row, psi'' = u4 = r6 exactly, so s6' = -c6 sign(s6).

    From s6(0) = k6 psi0 (at rest, psi_d = 0) s6 falls linearly, s6(t) = s6(0) - c6 t, and reaches
    0 at t_r = k6 psi0 / c6 = 5.236 s; afterwards |s6| <= 2 c6 T. The zero-order hold changes the
    slope only by k6 T psi'/2 per unit time (psi' ~ c6/k6 while reaching), hence the 1e-3.
    """
    r = sign_run
    s6 = r.internal("s6")
    psi0 = math.radians(30.0)
    assert s6[0] == pytest.approx(K[5] * psi0, abs=1e-12)
    t_r = K[5] * psi0 / C[5]
    reach = r.t < t_r - 0.02
    np.testing.assert_allclose(s6[reach], s6[0] - C[5] * r.t[reach], atol=1e-3)
    after = r.t > t_r + 0.02
    assert np.abs(s6[after]).max() <= 2.0 * C[5] * T


def test_sliding_variable_definition(sign_run):
    """s_i = e'_i + k_i e_i (eq. 28), recomputed from the true state (no noise: measurement =
    state), the mission reference and the command-filter outputs phi_d, theta_d and their rates."""
    r = sign_run
    np.testing.assert_array_equal(r.measurement, r.x)
    ref = r.reference
    xd = np.column_stack([ref[:, 0], ref[:, 1], ref[:, 2], r.internal("phi_d"),
                          r.internal("theta_d"), ref[:, 15]])
    dxd = np.column_stack([ref[:, 3], ref[:, 4], ref[:, 5], r.internal("dphi_d"),
                           r.internal("dtheta_d"), ref[:, 16]])
    S = (r.x[:, 6:12] - dxd) + K * (r.x[:, 0:6] - xd)
    np.testing.assert_allclose(sliding(r), S, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name,sign", [("paper-asmc", -1.0), ("paper-asmc-literal", 1.0)])
def test_outer_loop_and_command_filter_in_the_time_series(name, sign):
    """phi_c = sat(e'_y + k_phi e_y), theta_c = sat(-(e'_x + k_theta e_x)) (36)-(37) with the
    corrected sign (the printed +sign with literal37), saturated at 30 deg; phi_d, phi_d' advance
    by the exact discretisation of the command filter."""
    r = sim(name)
    x, ref = r.x, r.reference
    lim = math.radians(30.0)
    phi_c = np.clip((x[:, 7] - ref[:, 4]) + 5.0 * (x[:, 1] - ref[:, 1]), -lim, lim)
    theta_c = np.clip(sign * ((x[:, 6] - ref[:, 3]) + 5.0 * (x[:, 0] - ref[:, 0])), -lim, lim)
    np.testing.assert_allclose(r.internal("phi_c"), phi_c, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.internal("theta_c"), theta_c, rtol=0, atol=1e-12)
    if name == "paper-asmc-literal":
        assert (np.abs(theta_c) == lim).sum() > 100        # the saturation is exercised
    Ad, Bd = command_filter(30.0, T)
    for a in ("phi", "theta"):
        q, dq, c = r.internal(f"{a}_d"), r.internal(f"d{a}_d"), r.internal(f"{a}_c")
        nxt = Ad @ np.vstack([q[:-1], dq[:-1]]) + np.outer(Bd, c[:-1])
        np.testing.assert_allclose(nxt[0], q[1:], rtol=0, atol=1e-12)
        np.testing.assert_allclose(nxt[1], dq[1:], rtol=0, atol=1e-10)


# ---------------------------------------------------------------------------------------------
# Adaptation (33)-(34) and its steady state (35)


def test_adaptation_laws_signs_in_the_time_series(asmc):
    """Euler steps of (33)-(34) at the control rate: u5_hat' = -s1, u6_hat' = -s2,
    g_r_hat' = +s3."""
    r = asmc
    for hat, s, sign in (("u5_hat", "s1", -1.0), ("u6_hat", "s2", -1.0), ("g_r_hat", "s3", 1.0)):
        np.testing.assert_allclose(np.diff(r.internal(hat)) / T, sign * r.internal(s)[:-1],
                                   rtol=0, atol=1e-9)
    for hat in ("u5_hat", "u6_hat", "g_r_hat"):
        assert r.internal(hat)[0] == 0.0


D_Z = 0.8


def test_g_r_hat_converges_to_a_constant_vertical_disturbance():
    """A constant z acceleration d plays the part of f_r in (26): with the exact inverse the z row
    is s3' = (d - g_r_hat) - c3 s3, g_r_hat' = s3, a stable second-order system, so g_r_hat -> d
    and the vehicle lands exactly. With the adaptation sign flipped it would be unstable."""
    r = sim("paper-asmc", {"plant.ground_effect": False, "plant.disturbance": [0.0, 0.0, D_Z]})
    assert r.status == "completed"
    assert r.internal("g_r_hat")[-1] == pytest.approx(D_Z, rel=0.01)
    assert abs(r.x[-1, 2]) < 1e-3
    assert abs(r.internal("s3")[-1]) < 1e-3


def test_without_adaptation_the_altitude_offset_is_d_over_c3_k3():
    """omega = 0 (no adaptation, sigma(S) = S): steady state s3' = 0 gives s3 = d/c3, and on the
    surface e'_z + k3 e_z = s3 the offset is e_z = d/(c3 k3) = 0.229 m (SPEC section 4)."""
    r = sim("paper-asmc", {"plant.ground_effect": False, "plant.disturbance": [0.0, 0.0, D_Z],
                           "controller.omega": 0.0})
    assert r.status == "completed"
    assert np.all(r.internal("g_r_hat") == 0.0)
    assert r.internal("s3")[-1] == pytest.approx(D_Z / C[2], rel=0.01)
    assert r.x[-1, 2] == pytest.approx(D_Z / (C[2] * K[2]), rel=0.01)


def test_slack_estimate_with_a_disturbance_on_x():
    """Eq. (35), row 1: v - v_hat = f_r - f_r_hat. A constant x acceleration d_x is an f_r on row 1
    that nothing estimates (f_r_hat has only a z entry, eq. 34), so in steady state
    u5 - u5_hat = d_x - c1 s1, not 0: rows 1-2 never reach the rotors, and u5 - u5_hat =
    d_x - s1' - c1 s1 holds identically. The outer loop (36)-(37) has no integral action, so x
    settles off by e_x = atan(d_x/g)/k_theta (theta = -atan(d_x/g) cancels d_x), s1 = k1 e_x
    stays positive and u5_hat (and u5 with it) keeps drifting at -s1.
    """
    dx = 0.3
    r = sim("paper-asmc", {"plant.ground_effect": False, "plant.disturbance": [dx, 0.0, 0.0]})
    assert r.status == "completed"
    e_x = math.atan(dx / G) / 5.0
    assert r.x[-1, 0] == pytest.approx(e_x, rel=1e-3)
    assert r.x[-1, 4] == pytest.approx(-math.atan(dx / G), rel=1e-3)
    s1 = r.internal("s1")[-1]
    assert s1 == pytest.approx(K[0] * e_x, rel=1e-3)
    u5, u5_hat = r.derived["u5"], r.internal("u5_hat")
    assert u5[-1] - u5_hat[-1] == pytest.approx(dx - C[0] * s1, rel=1e-3)
    # u5_hat drifts at -s1 (33), and the true u5 drifts with it.
    k40 = np.searchsorted(r.t, 40.0)
    assert (u5_hat[-1] - u5_hat[k40]) / (r.t[-1] - r.t[k40]) == pytest.approx(-s1, rel=1e-3)
    assert (u5[-1] - u5[k40]) / (r.t[-1] - r.t[k40]) == pytest.approx(-s1, rel=1e-2)


def test_slack_estimates_converge_without_disturbance(asmc):
    """Claim 7 of SPEC 8 (noise-free): with S, S' -> 0, (35) gives u5_hat -> u5, u6_hat -> u6."""
    r = asmc
    assert abs(r.derived["u5"][-1] - r.internal("u5_hat")[-1]) < 0.01
    assert abs(r.derived["u6"][-1] - r.internal("u6_hat")[-1]) < 0.01


# ---------------------------------------------------------------------------------------------
# G^-1 of (31): exact vs small angle; thrust clip


def r3_from_record(r, c3=5.0, k3=0.7) -> np.ndarray:
    """r3 = g - g_r_hat + z_d'' - k3 e'_z - c3 s3 (sigma(S) = S), from the logged series."""
    y, ref = r.measurement, r.reference
    return G - r.internal("g_r_hat") + ref[:, 8] - k3 * (y[:, 8] - ref[:, 5]) \
        - c3 * r.internal("s3")


@pytest.mark.parametrize("inverse", ["exact", "small-angle"])
def test_thrust_is_the_inverse_of_the_z_row_up_to_the_clip(inverse):
    """Exact G^-1: u1 cos(phi_m) cos(theta_m) = r3; the paper's small-angle G^-1: u1 = r3; both
    clipped to [u1_min_g g, u1_max_g g] = [0, 2.5 g], under noise (seed 0), where the clip is hit
    at both ends."""
    r = sim("paper-asmc-noise", {"controller.inverse": inverse}, seed=0)
    assert r.status == "completed"
    r3 = r3_from_record(r)
    y = r.measurement
    raw = r3 / (np.cos(y[:, 3]) * np.cos(y[:, 4])) if inverse == "exact" else r3
    lo, hi = 0.0, 2.5 * G
    assert (raw < lo).sum() > 10 and (raw > hi).sum() > 10     # the clip is exercised
    np.testing.assert_allclose(r.u[:, 0], np.clip(raw, lo, hi), rtol=0, atol=1e-10)


@pytest.mark.parametrize("seed", NOISE_SEEDS)
def test_thrust_clip_is_respected_under_noise(seed):
    r = sim("paper-asmc-noise", seed=seed)
    u1 = r.u[:, 0]
    assert u1.min() >= 0.0 and u1.max() <= 2.5 * G
    assert u1.min() == 0.0 and u1.max() == pytest.approx(2.5 * G)


def test_exact_inverse_decouples_the_z_row_small_angle_does_not(asmc):
    """With u1 = r3/(c phi c theta), z'' = r3 - g exactly, so s3' = -c3 s3 + (g_r - g_r_hat) and,
    from s3(0) = 0 above the ground effect, s3 stays at the O(T) hold error. The paper's
    small-angle u1 = r3 gives z'' = r3 c phi c theta - g: starting at phi = theta = 30 deg
    (c phi c theta = 3/4) the vehicle first sinks."""
    small = sim("paper-asmc", {"controller.inverse": "small-angle"})
    above = asmc.t < 24.0             # before z reaches z0 = 2 m (t ~ 24.5 s)
    assert asmc.x[above, 2].min() > 2.0
    assert np.abs(asmc.internal("s3")[above]).max() < 2e-3
    assert np.abs(small.internal("s3")[above]).max() > 0.05
    first = asmc.t < 1.0
    ez_exact = np.abs(asmc.x[first, 2] - asmc.reference[first, 2]).max()
    ez_small = np.abs(small.x[first, 2] - small.reference[first, 2]).max()
    assert ez_exact < 1e-3 and ez_small > 0.03
    assert small.u[0, 0] == pytest.approx(asmc.u[0, 0] * 0.75, rel=1e-9)   # u1(0) = r3 vs r3/(3/4)


# ---------------------------------------------------------------------------------------------
# Erratum (37)


def test_printed_sign_of_37_drives_x_away(asmc):
    """x'' ~ g theta: theta_d = +(e'_x + k_theta e_x) as printed is positive feedback on e_x."""
    lit = sim("paper-asmc-literal")
    err = lit.metrics["final_position_error_m"]
    assert lit.status == "diverged" or err > 1.0
    assert abs(lit.x[-1, 0] - lit.reference[-1, 0]) > 1.0     # it is x that runs away
    assert asmc.status == "completed" and asmc.metrics["final_position_error_m"] < 1.0


# ---------------------------------------------------------------------------------------------
# Non-adaptive SMC (section 4.2)


@pytest.fixture(scope="module")
def landing_runs():
    out = {}
    for s in NOISE_SEEDS:
        out["asmc", s] = sim("paper-asmc-noise", seed=s)
        out["ideal", s] = sim("paper-asmc-noise", IDEAL_THRUST, seed=s)
        out["smc", s] = sim("paper-smc-noise", seed=s)
        out["high", s] = sim("paper-smc-noise-highgain", seed=s)
    return out


def test_nonadaptive_keeps_its_estimates_at_zero(landing_runs):
    for s in NOISE_SEEDS:
        for key in ("smc", "high"):
            r = landing_runs[key, s]
            for name in ("u5_hat", "u6_hat", "g_r_hat"):
                assert np.all(r.internal(name) == 0.0), (key, s, name)


def test_nonadaptive_offset_is_g_r_over_c3_k3():
    """Without adaptation (c3 = 5, sigma(S) = S, no noise) the vehicle hovers where
    z = g_r(z) / (c3 k3): the ground effect there is exactly what the offset surface can hold."""
    r = sim("paper-smc-noise", NOISE_OFF)
    assert r.status == "completed"
    z = r.x[-1, 2]
    p = r.scenario.plant
    assert z == pytest.approx(ground_effect(z, p.A, p.z_cg, p.z0) / (C[2] * K[2]), rel=1e-4)
    assert 0.2 < z < 0.26


def test_nonadaptive_c3_5_lands_higher_than_asmc(landing_runs):
    for s in NOISE_SEEDS:
        smc, asmc = landing_runs["smc", s], landing_runs["asmc", s]
        assert smc.status == asmc.status == "completed"
        assert smc.metrics["final_z_m"] > asmc.metrics["final_z_m"] + 0.1


def test_high_gain_nonadaptive_lands_with_much_larger_thrust_activity(landing_runs):
    """c3 = 50 brings the offset g_r/(c3 k3) within 5 cm, at >= 3x the rms(u1 - g) of ASMC under
    the same idealised (unclipped) thrust. rms(u1 - g) recomputed from the series."""
    z = [landing_runs["high", s].metrics["final_z_m"] for s in NOISE_SEEDS]
    assert abs(np.mean(z)) < 0.05

    def rms(r):
        return float(np.sqrt(np.mean((r.u[:, 0] - G) ** 2)))

    for s in NOISE_SEEDS:
        high, ideal = landing_runs["high", s], landing_runs["ideal", s]
        assert high.status == ideal.status == "completed"
        assert rms(high) == pytest.approx(high.metrics["u1_rms_minus_g"], rel=1e-9)
        assert rms(high) >= 3.0 * rms(ideal)


# ---------------------------------------------------------------------------------------------
# The command filter and the switching term


@pytest.mark.parametrize("omega_f,Tc", [(30.0, 1e-3), (30.0, 1e-2), (5.0, 0.05)])
def test_command_filter_step_response_is_exact(omega_f, Tc):
    """Critically damped x'' = w^2 (u - x) - 2 w x': the unit step response from rest is
    x(t) = 1 - (1 + w t) e^{-w t}, x'(t) = w^2 t e^{-w t}; the discrete filter must hit it at
    every sample, whatever the step (exact, not an approximation of order T)."""
    Ad, Bd = command_filter(omega_f, Tc)
    z = np.zeros(2)
    for k in range(1, 401):
        z = Ad @ z + Bd * 1.0
        t = k * Tc
        assert z[0] == pytest.approx(1.0 - (1.0 + omega_f * t) * math.exp(-omega_f * t),
                                     abs=1e-12)
        assert z[1] == pytest.approx(omega_f ** 2 * t * math.exp(-omega_f * t), abs=1e-10)


def test_command_filter_matrices_closed_form():
    """Ad = e^{A T} for A = [[0, 1], [-w^2, -2 w]] (double pole at -w), in closed form."""
    w, Tc = 30.0, 1e-3
    Ad, Bd = command_filter(w, Tc)
    e = math.exp(-w * Tc)
    Ad_exact = e * np.array([[1 + w * Tc, Tc], [-w * w * Tc, 1 - w * Tc]])
    np.testing.assert_allclose(Ad, Ad_exact, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(Bd, [1 - (1 + w * Tc) * e, w * w * Tc * e], rtol=1e-12)


@pytest.mark.parametrize("s,mode,phi,expected", [
    (0.37, SIGMA_LINEAR, 0.1, 0.37), (-2.5, SIGMA_LINEAR, 0.1, -2.5),
    (0.37, SIGMA_SIGN, 0.1, 1.0), (-1e-9, SIGMA_SIGN, 0.1, -1.0), (0.0, SIGMA_SIGN, 0.1, 0.0),
    (0.05, SIGMA_SAT, 0.1, 0.5), (-0.02, SIGMA_SAT, 0.1, -0.2), (0.3, SIGMA_SAT, 0.1, 1.0),
    (-7.0, SIGMA_SAT, 0.1, -1.0), (0.1, SIGMA_SAT, 0.1, 1.0), (0.5, SIGMA_SAT, 2.0, 0.25),
])
def test_switching(s, mode, phi, expected):
    assert switching(s, mode, phi) == pytest.approx(expected, abs=1e-15)
