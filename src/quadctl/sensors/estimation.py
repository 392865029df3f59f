"""Measurement and rate estimation (paper section 4.3; SPEC section 5).

The six configuration outputs q = [x, y, z, phi, theta, psi] are measured with additive noise
(eqs. (40)-(41)); their rates are either taken from the true state (a perfect sensor), or
estimated from the noisy measurements by a Tustin-discretised dirty derivative s/(tau_v s + 1)
followed by a saturation (the paper's "first order filter and saturation"), or by a raw backward
difference. The noise is drawn inside the compiled loop from the run's own
`numpy.random.Generator` (`draw_sample`, one control step at a time): numba's Generator methods
use numpy's algorithms, so the stream is bit for bit the one `draw_noise` draws in bulk, and a
run's noise depends on its seed alone, not on how the loop is compiled or batched.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from quadctl._jit import get, hot, put, single
from pydantic import Field

from quadctl._params import Params

RATES_TRUE = 0
RATES_FILTERED = 1
RATES_RAW = 2
RATE_MODES = {"true": RATES_TRUE, "filtered": RATES_FILTERED, "raw": RATES_RAW}

# Layout of the flat sensor parameter vector.
SP_MODE = 0        # one of RATE_MODES
SP_A = 1           # Tustin coefficient on the input difference: 2 / (2 tau_v + T)
SP_B = 2           # Tustin coefficient on the previous output: (2 tau_v - T) / (2 tau_v + T)
SP_VMAX = 3        # saturation of estimated linear velocities [m/s]
SP_WMAX = 4        # saturation of estimated angular rates [rad/s]
SP_NOISY = 5       # 1.0 when any standard deviation is positive (noise is drawn), else 0.0
SP_SIGMA = 6       # standard deviations of E for x, y, z, phi, theta, psi: p[6:12]
N_SENSOR_PARAMS = 12
N_SENSOR_STATE = 12   # previous measurement (6) and previous rate estimate (6)
N_MEAS = 12           # [q_m (6), qdot_m (6)]: the sensor's output, as recorded


class SensorParams(Params):
    """Sensor noise and rate estimation.

    Attributes
    ----------
    sigma_position : float
        Standard deviation of the noise on x, y, z [m]; paper section 5: 0.05 (noise runs).
    sigma_angle : float
        Standard deviation of the noise on phi, theta, psi [rad]; paper section 5: 0.01.
    rates : str
        "true" (rates from the true state), "filtered" (dirty derivative) or "raw"
        (backward difference of the noisy measurement).
    tau_v : float
        Time constant of the dirty derivative s/(tau_v s + 1) [s]; SPEC default 0.05.
    velocity_limit : float
        Saturation of the estimated linear velocities [m/s]; SPEC default 20.
    rate_limit : float
        Saturation of the estimated angular rates [rad/s]; SPEC default 10.
    """

    sigma_position: Annotated[float, Field(ge=0)] = 0.0
    sigma_angle: Annotated[float, Field(ge=0)] = 0.0
    rates: Literal["true", "filtered", "raw"] = "true"
    tau_v: Annotated[float, Field(gt=0)] = 0.05
    velocity_limit: Annotated[float, Field(gt=0)] = 20.0
    rate_limit: Annotated[float, Field(gt=0)] = 10.0

    @property
    def noisy(self) -> bool:
        return self.sigma_position > 0.0 or self.sigma_angle > 0.0

    def to_array(self, control_period: float) -> np.ndarray:
        T = control_period
        p = np.zeros(N_SENSOR_PARAMS)
        p[SP_MODE] = RATE_MODES[self.rates]
        if self.rates == "raw":
            p[SP_A], p[SP_B] = 1.0 / T, 0.0
        else:
            p[SP_A] = 2.0 / (2.0 * self.tau_v + T)
            p[SP_B] = (2.0 * self.tau_v - T) / (2.0 * self.tau_v + T)
        p[SP_VMAX] = self.velocity_limit
        p[SP_WMAX] = self.rate_limit
        p[SP_NOISY] = 1.0 if self.noisy else 0.0
        p[SP_SIGMA:SP_SIGMA + 6] = self.sigmas()
        return p

    def sigmas(self) -> np.ndarray:
        return np.array([self.sigma_position] * 3 + [self.sigma_angle] * 3)


def draw_noise(rng: np.random.Generator, n_samples: int, sensor: SensorParams) -> np.ndarray:
    """Measurement noise E of eq. (40) for every control step: (n_samples, 6), seeded by `rng`.

    The bulk form of what the compiled loop draws step by step with `draw_sample`: row k is the
    noise of control step k of a run whose Generator is `rng` (a tested equality).
    """
    if not sensor.noisy:
        return np.zeros((n_samples, 6))
    noise = np.empty((n_samples, 6))
    rng.standard_normal(out=noise)      # in place: one array, one pass less (same values)
    noise *= sensor.sigmas()
    return noise


@hot
def draw_sample(rng, p, e):
    """The noise E of one control step into e (6): six standard normals from the Generator `rng`
    in channel order, each times its standard deviation; nothing is drawn (e untouched, zero)
    when the sensor is noise-free. Row by row, this is the stream of `draw_noise`."""
    if p[SP_NOISY] != 0.0:
        for i in range(6):
            e[i] = rng.standard_normal() * p[SP_SIGMA + i]


@hot
def sensor_init(x0, s):
    """Sensor state at t = 0: the previous measurement is the initial configuration, at rest."""
    sensor_init_row(x0, s, single())


@hot
def sensor_init_row(x0, s, row):
    """`sensor_init` into a row (`quadctl._jit.single` or a lane's `column`)."""
    for i in range(6):
        put(s, row, i, x0[i])
        put(s, row, 6 + i, 0.0)


@hot
def measure(x, noise_k, p, s, y, first):
    """Measurement y = [q + E, qdot_hat] (eq. (41)) and the update of the rate estimator state s."""
    measure_row(x, (noise_k[0], noise_k[1], noise_k[2], noise_k[3], noise_k[4], noise_k[5]), p,
                s, y, single(), first)


@hot
def measure_row(x, e, p, s, y, row, first):
    """`measure` on a row (`quadctl._jit`) of the rate estimator's state s and of the
    measurement y: the true configuration x and the noise e (6) as tuples, so that the lane
    loop shares the equations. Branch-free (each rate mode's result is selected), so that the
    lane loop vectorises; with true rates the estimator's state is left as it was.

    One call per axis with constant indices, not a loop over i: x[i] and e[i] with i a loop
    variable index a tuple, which numba compiles to a `switch` on i that LLVM's vectoriser
    refuses (with the float-to-int conversion of the mode, compared as a float instead, this
    kept the lane loop scalar on AVX2 CPUs until 0.7.6: 17 -> 10 ns per lane on Zen 1)."""
    true_rates = p[SP_MODE] == float(RATES_TRUE)
    _measure_axis(x[0], x[6], e[0], p[SP_VMAX], 0, p, s, y, row, first, true_rates)
    _measure_axis(x[1], x[7], e[1], p[SP_VMAX], 1, p, s, y, row, first, true_rates)
    _measure_axis(x[2], x[8], e[2], p[SP_VMAX], 2, p, s, y, row, first, true_rates)
    _measure_axis(x[3], x[9], e[3], p[SP_WMAX], 3, p, s, y, row, first, true_rates)
    _measure_axis(x[4], x[10], e[4], p[SP_WMAX], 4, p, s, y, row, first, true_rates)
    _measure_axis(x[5], x[11], e[5], p[SP_WMAX], 5, p, s, y, row, first, true_rates)


@hot
def _measure_axis(xi, x_rate, ei, lim, i, p, s, y, row, first, true_rates):
    """Axis i (0-5) of `measure_row`: the measured coordinate y_i = x_i + E_i (eq. (41)), the
    rate filter's new estimate (SPEC section 5) clipped at +-lim, and the rate y_{6+i} the
    controller reads (the true rate x_rate, or the estimate)."""
    yi = xi + ei
    put(y, row, i, yi)
    si = get(s, row, i)
    vi = get(s, row, 6 + i)
    v = 0.0 if first else p[SP_A] * (yi - si) + p[SP_B] * vi
    v = lim if v > lim else (-lim if v < -lim else v)
    put(s, row, i, si if true_rates else yi)
    put(s, row, 6 + i, vi if true_rates else v)
    put(y, row, 6 + i, x_rate if true_rates else v)


@hot
def complete_measurement(y):
    """Fill y[12:24] from the measured angles y[3:6] and their rates y[9:12]: the rotation
    matrix R(phi, theta, psi) of eq. (1), R = Rz(psi) Ry(theta) Rx(phi) row-major (its third
    column is the thrust direction of (5)-(7)), and the body angular velocity of the Z-Y-X
    angles, omega = [dphi - s(theta) dpsi, c(phi) dtheta + s(phi) c(theta) dpsi,
    -s(phi) dtheta + c(phi) c(theta) dpsi]. For controllers written on SO(3) (layout:
    `quadctl.control.interface`, Y_R and Y_OMEGA)."""
    sph = math.sin(y[3])
    cph = math.cos(y[3])
    sth = math.sin(y[4])
    cth = math.cos(y[4])
    sps = math.sin(y[5])
    cps = math.cos(y[5])
    y[12] = cps * cth
    y[13] = cps * sth * sph - sps * cph
    y[14] = cps * sth * cph + sps * sph
    y[15] = sps * cth
    y[16] = sps * sth * sph + cps * cph
    y[17] = sps * sth * cph - cps * sph
    y[18] = -sth
    y[19] = cth * sph
    y[20] = cth * cph
    dph = y[9]
    dth = y[10]
    dps = y[11]
    y[21] = dph - sth * dps
    y[22] = cph * dth + sph * cth * dps
    y[23] = -sph * dth + cph * cth * dps
