"""Sensors (paper section 4.3, SPEC section 5): seeded Gaussian noise and the rate estimators
(Tustin dirty derivative s/(tau_v s + 1) with saturation, raw backward difference)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from quadctl.sensors import SensorParams, draw_noise, measure, sensor_init

T = 1e-3
SIGMAS = np.array([0.05, 0.05, 0.05, 0.01, 0.01, 0.01])
NOISY = SensorParams(sigma_position=0.05, sigma_angle=0.01, rates="filtered")


def run_estimator(Q, sensor: SensorParams, noise=None, true_rates=None):
    """Feed configurations Q (n, 6) through `measure` at the control rate; returns (n, 12)."""
    n = Q.shape[0]
    p = sensor.to_array(T)
    s = np.zeros(12)
    x = np.zeros(12)
    x[:6] = Q[0]
    sensor_init(x, s)
    y = np.zeros(12)
    out = np.empty((n, 12))
    E = np.zeros((n, 6)) if noise is None else noise
    for k in range(n):
        x[:6] = Q[k]
        x[6:] = 0.0 if true_rates is None else true_rates[k]
        measure(x, E[k], p, s, y, k == 0)
        out[k] = y
    return out


# --- noise -----------------------------------------------------------------------------------


def test_noise_statistics():
    n = 100_000
    E = draw_noise(np.random.default_rng(2024), n, NOISY)
    assert E.shape == (n, 6)
    se_mean = SIGMAS / np.sqrt(n)
    se_std = SIGMAS / np.sqrt(2 * n)
    assert np.all(np.abs(E.mean(axis=0)) < 5 * se_mean)
    assert np.all(np.abs(E.std(axis=0) - SIGMAS) < 5 * se_std)
    # Independent channels and samples; Gaussian tails (fourth moment 3 sigma^4).
    C = np.corrcoef(E.T)
    assert np.abs(C - np.eye(6)).max() < 5 / np.sqrt(n)
    lag1 = np.array([np.corrcoef(E[:-1, i], E[1:, i])[0, 1] for i in range(6)])
    assert np.all(np.abs(lag1) < 5 / np.sqrt(n))
    kurt = (E**4).mean(axis=0) / E.var(axis=0) ** 2
    assert np.all(np.abs(kurt - 3.0) < 5 * np.sqrt(96.0 / n))


def test_noise_is_reproducible_from_the_seed():
    a = draw_noise(np.random.default_rng(7), 1000, NOISY)
    b = draw_noise(np.random.default_rng(7), 1000, NOISY)
    c = draw_noise(np.random.default_rng(8), 1000, NOISY)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    # Noise-free sensors draw nothing.
    np.testing.assert_array_equal(draw_noise(np.random.default_rng(7), 10, SensorParams()), 0.0)


def test_noise_is_added_to_the_configuration_only():
    rng = np.random.default_rng(3)
    n = 50
    Q = rng.normal(size=(n, 6))
    rates = rng.normal(size=(n, 6))
    E = draw_noise(rng, n, NOISY)
    out = run_estimator(Q, SensorParams(sigma_position=0.05, sigma_angle=0.01, rates="true"),
                        noise=E, true_rates=rates)
    np.testing.assert_allclose(out[:, :6], Q + E, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(out[:, 6:], rates)     # a perfect rate sensor


# --- Tustin dirty derivative -------------------------------------------------------------------


def tustin_reference(u, tau):
    """s / (tau s + 1) discretised by the bilinear transform (scipy), applied from rest."""
    num, den, _ = signal.cont2discrete(([1.0, 0.0], [tau, 1.0]), T, method="bilinear")
    return signal.lfilter(np.ravel(num), np.ravel(den), u - u[0])


def test_tustin_coefficients_match_scipy():
    tau = 0.05
    p = SensorParams(rates="filtered", tau_v=tau).to_array(T)
    num, den, _ = signal.cont2discrete(([1.0, 0.0], [tau, 1.0]), T, method="bilinear")
    num, den = np.ravel(num) / den[0], np.ravel(den) / den[0]
    # v_k = a (y_k - y_{k-1}) + b v_{k-1}
    np.testing.assert_allclose(num, [p[1], -p[1]], rtol=1e-12)
    np.testing.assert_allclose(den, [1.0, -p[2]], rtol=1e-12)


def test_dirty_derivative_of_a_ramp_converges_to_the_slope():
    n = 3000
    t = np.arange(n) * T
    slopes = np.array([1.5, -2.0, 0.7, 0.3, -0.9, 2.5])
    Q = t[:, None] * slopes
    out = run_estimator(Q, SensorParams(rates="filtered", tau_v=0.05))
    # Error decays like ((2 tau - T)/(2 tau + T))^k: after 3 s (60 time constants) it is exact.
    np.testing.assert_allclose(out[-1, 6:], slopes, rtol=1e-12)
    # In between, it is the first-order lag a (1 - exp(-t/tau)) to O(T^2/tau^2).
    np.testing.assert_allclose(out[200, 6:], slopes * (1 - np.exp(-t[200] / 0.05)), rtol=2e-3)


@pytest.mark.parametrize("tau", [0.05, 0.02])
def test_dirty_derivative_step_and_random_response_match_bilinear_filter(tau):
    n = 2000
    rng = np.random.default_rng(1)
    step = np.where(np.arange(n) >= 10, 0.2, 0.0)
    sine = 0.3 * np.sin(2 * np.pi * 3.0 * np.arange(n) * T)
    noise = 0.01 * rng.standard_normal(n)
    walk = np.cumsum(0.001 * rng.standard_normal(n))
    ramp = 0.5 * np.arange(n) * T
    Q = np.column_stack([step, sine, noise, walk, ramp, step * 0.1])
    out = run_estimator(Q, SensorParams(rates="filtered", tau_v=tau))
    for i in range(6):
        np.testing.assert_allclose(out[:, 6 + i], tustin_reference(Q[:, i], tau),
                                   rtol=1e-9, atol=1e-11)


def test_dirty_derivative_frequency_response():
    """Steady-state gain and phase on a sinusoid equal H(e^{j w T}) of the Tustin filter, which
    at 10 rad/s is the continuous s/(tau s + 1) to within the (tiny) frequency warping."""
    tau, w = 0.05, 10.0
    n = 4000
    t = np.arange(n) * T
    Q = np.zeros((n, 6))
    Q[:, 3] = 0.2 * np.sin(w * t)
    out = run_estimator(Q, SensorParams(rates="filtered", tau_v=tau))[:, 9]
    num, den, _ = signal.cont2discrete(([1.0, 0.0], [tau, 1.0]), T, method="bilinear")
    _, H = signal.freqz(np.ravel(num), np.ravel(den), worN=[w * T])
    Hc = 1j * w / (1j * w * tau + 1)
    assert abs(H[0] - Hc) < 1e-4 * abs(Hc)
    tail = t > 1.0      # transients (tau = 0.05 s) are gone
    fit = np.linalg.lstsq(np.column_stack([np.sin(w * t[tail]), np.cos(w * t[tail])]),
                          out[tail], rcond=None)[0]
    gain = np.hypot(*fit) / 0.2
    phase = np.arctan2(fit[1], fit[0])
    assert gain == pytest.approx(abs(H[0]), rel=1e-6)
    assert phase == pytest.approx(np.angle(H[0]), abs=1e-6)


def test_rate_estimates_saturate():
    n = 1500
    t = np.arange(n) * T
    Q = np.column_stack([50 * t, -50 * t, 5 * t, 15 * t, -15 * t, 5 * t])
    sensor = SensorParams(rates="filtered", velocity_limit=20.0, rate_limit=10.0)
    out = run_estimator(Q, sensor)
    np.testing.assert_allclose(out[-1, 6:], [20.0, -20.0, 5.0, 10.0, -10.0, 5.0], rtol=1e-9)
    assert np.abs(out[:, 6:9]).max() <= 20.0
    assert np.abs(out[:, 9:12]).max() <= 10.0
    # Raw differences saturate too.
    out_raw = run_estimator(Q, SensorParams(rates="raw", velocity_limit=20.0, rate_limit=10.0))
    np.testing.assert_allclose(out_raw[1:, 6:], np.tile([20, -20, 5, 10, -10, 5], (n - 1, 1)),
                               rtol=1e-9)


def test_raw_rates_are_the_backward_difference():
    rng = np.random.default_rng(9)
    n = 300
    Q = np.cumsum(rng.normal(scale=1e-3, size=(n, 6)), axis=0)
    E = draw_noise(rng, n, NOISY)
    out = run_estimator(Q, SensorParams(sigma_position=0.05, sigma_angle=0.01, rates="raw",
                                        velocity_limit=1e6, rate_limit=1e6), noise=E)
    Y = Q + E
    np.testing.assert_allclose(out[:, :6], Y, atol=1e-15)
    np.testing.assert_array_equal(out[0, 6:], 0.0)
    np.testing.assert_allclose(out[1:, 6:], np.diff(Y, axis=0) / T, rtol=1e-9, atol=1e-9)
    # Noise amplification of the raw difference: std ~ sqrt(2) sigma / T (why FL fails, claim 3).
    big = draw_noise(np.random.default_rng(0), 20000, NOISY)
    d = np.diff(big, axis=0) / T
    np.testing.assert_allclose(d.std(axis=0), np.sqrt(2) * SIGMAS / T, rtol=0.03)
