"""Wind models (`quadctl.wind`): the Dryden turbulence has the MIL-HDBK-1797 spectra, its exact
discretisation has the closed-form autocorrelation at every lag, and a fixed-seed sample has the
variance and autocorrelation of the form within tolerances derived from the sample size; the
1-cosine gust is its closed form; the draws come from the run's Generator, in a fixed stream."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from quadctl.wind import (
    WindParams,
    dryden_autocorrelation,
    dryden_discrete,
    low_altitude_length_scales,
    wind_series,
)
from quadctl.wind.models import dryden_realisation

SIGMA = (1.0, 2.0, 0.5)          # m/s
LENGTHS = (2.0, 3.0, 1.0)        # m
V = 5.0                          # m/s: time scales L / V of 0.4, 0.6, 0.2 s
MEAN = (2.0, -1.0, 0.5)          # m/s
T = 0.01                         # s, control period
N = 400_000                      # samples (4000 s: ~7000 integral time scales on z)


def mil_hdbk_1797(axis: int, sigma: float, L: float, V: float, omega):
    """|H(j omega)|^2 of the MIL-HDBK-1797 Dryden forms (longitudinal, lateral, vertical)."""
    s = 1j * np.asarray(omega)
    if axis == 0:
        H = sigma * np.sqrt(2 * L / (np.pi * V)) / (1 + L / V * s)
    else:
        H = (sigma * np.sqrt(2 * L / (np.pi * V)) * (1 + 2 * np.sqrt(3) * L / V * s)
             / (1 + 2 * L / V * s) ** 2)
    return np.abs(H) ** 2


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_realisation_has_the_mil_hdbk_spectrum_and_variance(axis):
    """The filters are the MIL-HDBK-1797 forms: |G(j omega)|^2 of the state-space realisation is
    proportional to |H(j omega)|^2 at every frequency; the form's variance
    int_0^inf |H|^2 d omega is sigma^2 (the intensity is the standard deviation), and its
    integral time scale int_0^inf R / sigma^2 is L / V; the closed-form autocorrelation of
    `dryden_autocorrelation` is the inverse transform of the spectrum."""
    sigma, L = SIGMA[axis], LENGTHS[axis]
    A, B, C = dryden_realisation(axis, L, V)
    n = 1 if axis == 0 else 2
    A, B, C = A[:n, :n], B[:n], C[:n]
    omega = np.logspace(-3, 3, 61) * V / L
    G2 = np.array([abs(C @ np.linalg.solve(1j * w * np.eye(n) - A, B)) ** 2 for w in omega])
    ratio = G2 / mil_hdbk_1797(axis, sigma, L, V, omega)
    np.testing.assert_allclose(ratio, ratio[0], rtol=1e-10)
    var, _ = quad(lambda w: mil_hdbk_1797(axis, sigma, L, V, w), 0, np.inf, limit=200)
    assert var == pytest.approx(sigma ** 2, rel=1e-8)
    t_int, _ = quad(lambda t: dryden_autocorrelation(axis, sigma, L, V, t), 0, np.inf)
    assert t_int / sigma ** 2 == pytest.approx(L / V, rel=1e-8)
    for lag in (0.1, 0.5, 2.0):
        tau = lag * L / V
        R, _ = quad(lambda w: mil_hdbk_1797(axis, sigma, L, V, w), 0, np.inf, weight="cos",
                    wvar=tau)
        assert dryden_autocorrelation(axis, sigma, L, V, tau) == pytest.approx(R, rel=1e-6)


@pytest.mark.parametrize("period", [0.001, 0.01, 0.1])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_discretisation_is_exact(axis, period):
    """x_{k+1} = Ad x + Lq n, y = c x: the stationary covariance is P = Lp Lp^T (P = Ad P Ad^T
    + Lq Lq^T) and the autocovariance c Ad^k P c^T of the samples is the continuous R(k T), for
    any period."""
    sigma, L = SIGMA[axis], LENGTHS[axis]
    Ad, Lq, Lp, c = dryden_discrete(axis, sigma, L, V, period)
    P = Lp @ Lp.T
    np.testing.assert_allclose(Ad @ P @ Ad.T + Lq @ Lq.T, P, rtol=1e-10, atol=1e-14)
    Pk = P
    for k in range(60):
        assert c @ Pk @ c == pytest.approx(
            dryden_autocorrelation(axis, sigma, L, V, k * period), rel=1e-9, abs=1e-12 * sigma ** 2)
        Pk = Ad @ Pk


@pytest.fixture(scope="module")
def dryden_run():
    wind = WindParams(kind="dryden", mean=MEAN, intensities=SIGMA, length_scales=LENGTHS,
                      airspeed=V)
    return wind, wind_series(wind, T, N, np.random.default_rng(2024))


def _bartlett_sd(R, k: int, n: int) -> float:
    """Standard deviation of the sample autocovariance at lag k of n samples of a stationary
    Gaussian process with autocovariance R (R[m] at lag m, decayed to ~0 at len(R)):
    var = (1/n) sum_m (R_m^2 + R_{m+k} R_{m-k}) (Bartlett 1946)."""
    m = np.arange(-len(R) + 1, len(R))
    full = np.concatenate([R[:0:-1], R])

    def at(j):
        j = np.abs(j)
        return np.where(j < len(R), full[len(R) - 1 + np.minimum(j, len(R) - 1)], 0.0)

    return math.sqrt(np.sum(at(m) ** 2 + at(m + k) * at(m - k)) / n)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_fixed_seed_sample_has_the_dryden_statistics(dryden_run, axis):
    """Under a fixed seed, the turbulence (wind minus its mean) has mean 0, variance sigma^2 and
    the autocovariance of the MIL-HDBK form at lags of 0.5, 1 and 2 time scales L / V (the
    autocorrelation time), each within 5 standard errors computed from the form itself for this
    sample size (Bartlett's formula)."""
    wind, w = dryden_run
    sigma, L = SIGMA[axis], LENGTHS[axis]
    d = w[:, axis] - MEAN[axis]
    R = dryden_autocorrelation(axis, sigma, L, V, T * np.arange(int(40 * L / V / T)))
    sd_mean = math.sqrt((2 * R.sum() - R[0]) / N)
    assert abs(d.mean()) < 5 * sd_mean
    for lag_scales in (0.0, 0.5, 1.0, 2.0):
        k = int(round(lag_scales * L / V / T))
        c_k = np.mean(d[:N - k] * d[k:])
        assert abs(c_k - R[k]) < 5 * _bartlett_sd(R, k, N), (lag_scales, c_k, R[k])
    # The test has power: the errors are a few per cent, and a time scale 50 % off would fail.
    assert _bartlett_sd(R, 0, N) < 0.03 * sigma ** 2
    k = int(round(L / V / T))
    wrong = dryden_autocorrelation(axis, sigma, 1.5 * L, V, k * T)
    assert abs(np.mean(d[:N - k] * d[k:]) - wrong) > 5 * _bartlett_sd(R, k, N)


def test_same_seed_same_gusts_and_the_stream():
    """The turbulence depends on the seed alone, and takes from the Generator exactly two
    standard normals per axis at the start and six per control period, in that order (what the
    engine's other draws interleave with)."""
    wind = WindParams(kind="dryden", intensities=SIGMA, length_scales=LENGTHS, airspeed=V)
    a = wind_series(wind, T, 500, np.random.default_rng(7))
    b = wind_series(wind, T, 500, np.random.default_rng(7))
    c = wind_series(wind, T, 500, np.random.default_rng(8))
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 0.1
    rng = np.random.default_rng(9)
    wind_series(wind, T, 500, rng)
    ref = np.random.default_rng(9)
    ref.standard_normal(6 + 6 * 500)
    assert rng.standard_normal() == ref.standard_normal()


def test_still_and_constant_air_draw_nothing():
    rng = np.random.default_rng(1)
    state = rng.bit_generator.state
    still = wind_series(WindParams(mean=(3.0, 0.0, 0.0)), T, 100, rng)
    constant = wind_series(WindParams(kind="constant", mean=(3.0, -1.0, 0.2)), T, 100, rng)
    assert rng.bit_generator.state == state
    np.testing.assert_array_equal(still, 0.0)
    np.testing.assert_array_equal(constant, np.tile([3.0, -1.0, 0.2], (100, 1)))


def test_one_minus_cosine_gust_is_its_closed_form():
    """w(t) = mean + (A/2)(1 - cos(2 pi (t - t0)/d)) on [t0, t0 + d], the mean elsewhere; the
    peak A (plus the mean) at t0 + d/2."""
    A = np.array([3.0, -1.0, 0.5])
    wind = WindParams(kind="gust", mean=(1.0, 0.0, 0.0), gust_start=1.0, gust_duration=2.0,
                      gust_amplitude=tuple(A))
    w = wind_series(wind, T, 501, np.random.default_rng(0))
    t = T * np.arange(501)
    shape = np.where((t >= 1.0) & (t <= 3.0), 0.5 * (1 - np.cos(2 * np.pi * (t - 1.0) / 2.0)), 0)
    np.testing.assert_allclose(w, np.array([1.0, 0.0, 0.0]) + shape[:, None] * A, atol=1e-15)
    np.testing.assert_allclose(w[200], A + [1.0, 0.0, 0.0], atol=1e-15)


def test_low_altitude_length_scales():
    """MIL-HDBK-1797 low altitude (h in feet): 2 L_w = h, L_u = 2 L_v =
    h / (0.177 + 0.000823 h)^1.2."""
    h_ft = 100.0
    L_u, L_v, L_w = low_altitude_length_scales(h_ft * 0.3048)
    assert L_w / 0.3048 == pytest.approx(50.0)
    assert L_u / 0.3048 == pytest.approx(100.0 / (0.177 + 0.0823) ** 1.2)
    assert L_v == pytest.approx(0.5 * L_u)
    assert WindParams(altitude=h_ft * 0.3048).lengths() == (L_u, L_v, L_w)


@pytest.mark.parametrize("overrides, key", [
    ({"kind": "tornado"}, "kind"),
    ({"intensities": (1.0, -1.0, 1.0)}, "intensities"),
    ({"length_scales": (1.0, 0.0, 1.0)}, "length_scales"),
    ({"airspeed": 0.0}, "airspeed"),
    ({"gust_duration": 0.0}, "gust_duration"),
    ({"mean": (True, 0.0, 0.0)}, "mean"),
    ({"mean": "calm"}, "mean"),
    ({"gusts": 1}, "gusts"),
])
def test_invalid_wind_parameters(overrides, key):
    with pytest.raises(ValueError, match=key):
        WindParams(**overrides)


def test_arrays_may_be_lists():
    wind = WindParams(kind="constant", mean=[1, 2, 3], intensities=[0.5, 0.5, 0.5])
    assert wind.mean == (1.0, 2.0, 3.0)


@pytest.mark.parametrize("wind", [
    {"kind": "dryden", "intensities": [1.0, 2.0, 0.5], "length_scales": [2.0, 3.0, 1.0],
     "airspeed": 5.0, "mean": [1.0, -0.5, 0.0]},
    {"kind": "gust", "gust_start": 0.2, "gust_duration": 0.5, "gust_amplitude": [3.0, 1.0, 0.5]},
])
def test_a_lane_group_draws_each_runs_own_wind(wind):
    """The lane engine's wind (`quadctl.sim.lanes`: each lane's stream seeded in compiled code
    with the wind's spawn key, its normals drawn in lanes, the Dryden filters and the gust on
    rows) against the scalar loop's `wind_step` from each run's own `wind_generator`: a group of
    rigid bodies with aerodynamics, which the wind pushes, is each run alone, bit for bit."""
    import quadctl
    from quadctl.sim.batch import run_batch, run_group
    from quadctl.sim.engine import kernel_inputs

    sc = quadctl.load_scenario("paper-geometric", {
        "plant.kind": "rigid-body", "plant.preset": "hummingbird", "sim.duration": 1.0,
        "wind": wind})
    seeds = np.arange(9)
    alone = run_batch(sc, seeds, lanes=False)
    n = len(seeds)
    out = dict(status=np.zeros(n, np.int64), rows=np.zeros(n, np.int64),
               metrics=np.zeros_like(alone.kernel_metrics), final_x=np.full((n, 12), np.nan),
               final_u=np.full((n, 4), np.nan), final_int=np.full(alone.final_int.shape, np.nan))
    run_group(kernel_inputs(sc), seeds, **out)
    assert (out["status"] == 0).all()
    np.testing.assert_array_equal(out["rows"], alone.rows)
    np.testing.assert_array_equal(out["metrics"], alone.kernel_metrics)
    np.testing.assert_array_equal(out["final_x"], alone.final_x)
    np.testing.assert_array_equal(out["final_u"], alone.final_u)
    np.testing.assert_array_equal(out["final_int"], alone.final_int)
    # The wind moved the vehicles: without it they end elsewhere.
    still = run_batch(quadctl.load_scenario("paper-geometric", {
        "plant.kind": "rigid-body", "plant.preset": "hummingbird", "sim.duration": 1.0}),
        seeds[:1], lanes=False)
    assert np.abs(still.final_x[0, :3] - alone.final_x[0, :3]).max() > 1e-4
