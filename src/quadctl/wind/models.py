"""Wind models for the compiled loop: constant, Dryden turbulence, 1-cosine gust (issue #10).

The wind is a velocity of the air in the world frame [m/s]; the rigid-body plant
(`quadctl.plant.rigid_body.rb_derivative`) takes the airspeed relative to it. It is sampled once
per control period and held over the period (as RotorPy's simulator holds its wind state over a
step).

* ``constant``: the mean wind alone.
* ``dryden``: the mean wind plus Dryden turbulence, the MIL-HDBK-1797 forms (as tabulated, e.g.,
  in the Wikipedia article "Dryden Wind Turbulence Model"):

      H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + (L_u / V) s)                       (x)
      H_v(s) = sigma_v sqrt(2 L_v / (pi V)) (1 + 2 sqrt(3) (L_v / V) s) / (1 + 2 (L_v / V) s)^2
      H_w(s) = sigma_w sqrt(2 L_w / (pi V)) (1 + 2 sqrt(3) (L_w / V) s) / (1 + 2 (L_w / V) s)^2

  on the world x (longitudinal: put the mean wind along x), y (lateral) and z (vertical) axes,
  with intensities sigma [m/s], length scales L [m] and the airspeed V [m/s] at which the
  vehicle crosses the frozen turbulence field. Their output variance is sigma^2 and their
  autocorrelations are sigma_u^2 exp(-V |tau| / L_u) and sigma^2 (1 - V |tau| / (4 L))
  exp(-V |tau| / (2 L)). The filters are discretised exactly at the control period T (the
  sampled process has exactly these autocorrelations at the lags k T, for any T) and start in
  their stationary distribution, so the statistics hold from t = 0. The white noise is drawn
  from the run's own numpy Generator: the same seed gives the same gusts.
* ``gust``: the mean wind plus a 1-cosine gust w(t) = (A / 2) (1 - cos(2 pi (t - t0) / d)) for
  t0 <= t <= t0 + d (zero elsewhere), A the amplitude vector.

RotorPy 3.0's ``rotorpy.wind.dryden_winds.DrydenGust`` differs (docs/vehicles.md): it uses the
second-order lateral form on all three axes, length scales twice MIL-HDBK-1797's (the
MIL-F-8785C low-altitude lengths in the MIL-HDBK-1797 formula), V = 1 m/s, a Tustin
discretisation driven by uniform(-1, 1) numbers from the global numpy generator with no
1/sqrt(dt) scaling (its output standard deviation is therefore far below sigma and depends on
dt), and a filter started at rest.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
import scipy.linalg
from numba import njit
from pydantic import ConfigDict, Field, field_validator

from quadctl._jit import ERROR_MODEL, get, hot, put, single
from quadctl._params import Params

WIND_KINDS = ("none", "constant", "dryden", "gust")

# Layout of the flat wind parameter vector.
WP_TURB = 0        # 1.0 when Dryden turbulence is drawn, else 0.0
WP_GUST = 1        # 1.0 when the 1-cosine gust acts, else 0.0
WP_MEAN = 2        # mean wind (3) [m/s], world frame
WP_GUST_T0 = 5     # gust start t0 [s]
WP_GUST_D = 6      # gust duration d [s]
WP_GUST_A = 7      # gust amplitude A (3) [m/s]
WP_AXIS = 10       # per axis (x, y, z) a block of WP_AXIS_SIZE from p[10 + 12 a]:
WP_AXIS_SIZE = 12  #   Ad (2x2 row-major, 4), chol Qd (l11, l21, l22), output c (2),
N_WIND_PARAMS = 46  #   chol of the stationary covariance (s11, s21, s22)
N_WIND_STATE = 6   # filter states, two per axis
WIND_SPAWN_KEY = 1  # a run's wind stream: SeedSequence(seed, spawn_key=(1,)) (sim.engine)

# Offsets inside an axis block.
_AD = 0
_LQ = 4
_C = 7
_LP = 9

Vec3 = tuple[float, float, float]
NonNegative = Annotated[float, Field(ge=0)]
Positive = Annotated[float, Field(gt=0)]
PositiveVec3 = tuple[Positive, Positive, Positive]
NonNegativeVec3 = tuple[NonNegative, NonNegative, NonNegative]

_FT = 0.3048   # m per foot (the MIL-HDBK-1797 low-altitude formulas are in feet)


def low_altitude_length_scales(altitude: float) -> tuple[float, float, float]:
    """Dryden length scales (L_u, L_v, L_w) [m] at `altitude` [m] for the MIL-HDBK-1797 forms,
    low altitude: 2 L_w = h and L_u = 2 L_v = h / (0.177 + 0.000823 h)^1.2, h in feet (stated
    for 10 ft < h < 1000 ft)."""
    h = altitude / _FT
    L_u = h / (0.177 + 0.000823 * h) ** 1.2
    return (L_u * _FT, 0.5 * L_u * _FT, 0.5 * h * _FT)


class WindParams(Params):
    """The wind: constant, Dryden turbulence or a 1-cosine gust, on top of a mean wind.

    Attributes
    ----------
    kind : str
        "none" (still air, the default; the other keys are then ignored), "constant" (the mean
        alone), "dryden" (mean plus turbulence) or "gust" (mean plus a 1-cosine gust). Keys of
        another kind are ignored.
    mean : (3) floats
        Mean wind velocity, world frame [m/s]; default zero.
    intensities : (3) floats
        Turbulence intensities (sigma_u, sigma_v, sigma_w) along world x, y, z [m/s]: the
        standard deviations of the turbulence. Default 1, 1, 1 (RotorPy's DrydenGust default
        ``sig_wind``).
    length_scales : (3) floats or None
        Turbulence length scales (L_u, L_v, L_w) [m] of the MIL-HDBK-1797 forms; None (the
        default) takes `low_altitude_length_scales(altitude)`.
    altitude : float
        Altitude [m] for the default length scales; default 2 (RotorPy's DrydenGust default).
    airspeed : float
        Airspeed V [m/s] at which the vehicle crosses the frozen turbulence field (it sets the
        time scales L / V); default 1 (RotorPy's DrydenWind uses V = 1).
    gust_start : float
        Start time t0 of the 1-cosine gust [s]; default 1.
    gust_duration : float
        Duration d of the gust [s]; default 1.
    gust_amplitude : (3) floats
        Peak gust velocity A, world frame [m/s]; default (1, 0, 0).
    """

    model_config = ConfigDict(strict=True)

    kind: Literal["none", "constant", "dryden", "gust"] = "none"
    mean: Vec3 = (0.0, 0.0, 0.0)
    intensities: NonNegativeVec3 = (1.0, 1.0, 1.0)
    length_scales: PositiveVec3 | None = None
    altitude: Positive = 2.0
    airspeed: Positive = 1.0
    gust_start: NonNegative = 1.0
    gust_duration: Positive = 1.0
    gust_amplitude: Vec3 = (1.0, 0.0, 0.0)

    @field_validator("mean", "intensities", "length_scales", "gust_amplitude", mode="before")
    @classmethod
    def _arrays_as_tuples(cls, value):
        """Lists (TOML arrays) are taken as the tuples they describe; numbers stay strict."""
        if isinstance(value, np.ndarray):
            value = value.tolist()
        return tuple(value) if isinstance(value, list) else value

    def lengths(self) -> tuple[float, float, float]:
        """The length scales (L_u, L_v, L_w) [m] in use."""
        if self.length_scales is not None:
            return self.length_scales
        return low_altitude_length_scales(self.altitude)

    def to_array(self, control_period: float) -> np.ndarray:
        """The flat vector for `wind_init` / `wind_step`, with the Dryden filters discretised
        exactly at `control_period` [s]."""
        T = float(control_period)
        p = np.zeros(N_WIND_PARAMS)
        if self.kind == "none":
            return p
        p[WP_MEAN:WP_MEAN + 3] = self.mean
        if self.kind == "gust":
            p[WP_GUST] = 1.0
            p[WP_GUST_T0] = self.gust_start
            p[WP_GUST_D] = self.gust_duration
            p[WP_GUST_A:WP_GUST_A + 3] = self.gust_amplitude
        if self.kind == "dryden":
            p[WP_TURB] = 1.0
            V = self.airspeed
            for axis, (sigma, L) in enumerate(zip(self.intensities, self.lengths())):
                a = WP_AXIS + WP_AXIS_SIZE * axis
                p[a:a + WP_AXIS_SIZE] = _discrete_filter(axis, sigma, L, V, T)
        return p


def dryden_realisation(axis: int, L: float, V: float):
    """State-space (A, B, C) of the MIL-HDBK-1797 filter shape of `axis` (0: longitudinal,
    first order, time constant L / V; 1, 2: lateral/vertical, a double pole at -V / (2 L) and a
    zero at -V / (2 sqrt(3) L)), driven by unit white noise, before scaling to sigma. The second
    order form is written as a chain x1' = -x1 / tau + n, x2' = -x2 / tau + x1 with tau = 2 L / V,
    whose output sqrt(3) x1 / tau + (1 - sqrt(3)) x2 / tau^2 is (1 + sqrt(3) tau s) /
    (tau^2 (s + 1 / tau)^2) n."""
    if axis == 0:
        tau = L / V
        return (np.array([[-1.0 / tau, 0.0], [0.0, -1.0]]), np.array([1.0, 0.0]),
                np.array([1.0, 0.0]))
    tau = 2.0 * L / V
    A = np.array([[-1.0 / tau, 0.0], [1.0, -1.0 / tau]])
    return A, np.array([1.0, 0.0]), np.array([math.sqrt(3.0) / tau, (1.0 - math.sqrt(3.0))
                                              / tau ** 2])


def dryden_autocorrelation(axis: int, sigma: float, L: float, V: float, lag):
    """Autocorrelation R(lag) [m^2/s^2] of the MIL-HDBK-1797 turbulence on `axis`: sigma^2
    exp(-V |lag| / L) (longitudinal), sigma^2 (1 - V |lag| / (4 L)) exp(-V |lag| / (2 L))
    (lateral, vertical)."""
    s = V * np.abs(np.asarray(lag, dtype=float))
    if axis == 0:
        return sigma ** 2 * np.exp(-s / L)
    return sigma ** 2 * (1.0 - s / (4.0 * L)) * np.exp(-s / (2.0 * L))


def dryden_discrete(axis: int, sigma: float, L: float, V: float, T: float):
    """Exact discretisation at period T [s] of the turbulence filter of `axis`:
    x_{k+1} = Ad x_k + Lq n_k (n_k standard normal), y_k = c x_k, with c scaled so that the
    stationary variance of y is sigma^2, and Lp the Cholesky factor of the stationary
    covariance P (x_0 = Lp n starts the process stationary). Returns 2x2 Ad, Lq, Lp and c (2)
    (for the first-order longitudinal axis the second state is unused: zero rows).

    Ad = e^{A T}; Qd = int_0^T e^{A s} B B^T e^{A^T s} ds by Van Loan's matrix exponential;
    P from the Lyapunov equation A P + P A^T + B B^T = 0. The sampled process then has exactly
    the continuous autocorrelation at the lags k T (c Ad^k P c^T, tested against the closed
    form of `dryden_autocorrelation`).
    """
    A, B, C = dryden_realisation(axis, L, V)
    if axis == 0:
        A, B, C = A[:1, :1], B[:1], C[:1]
    n = A.shape[0]
    P = scipy.linalg.solve_continuous_lyapunov(A, -np.outer(B, B))
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = np.outer(B, B)
    M[n:, n:] = A.T
    F = scipy.linalg.expm(M * T)
    Qd = F[n:, n:].T @ F[:n, n:]
    Qd = 0.5 * (Qd + Qd.T)
    Ad, Lq, Lp, c = np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2)), np.zeros(2)
    Ad[:n, :n] = scipy.linalg.expm(A * T)
    Lq[:n, :n] = np.linalg.cholesky(Qd)
    Lp[:n, :n] = np.linalg.cholesky(P)
    c[:n] = C * (sigma / math.sqrt(C @ P @ C))
    return Ad, Lq, Lp, c


def _discrete_filter(axis: int, sigma: float, L: float, V: float, T: float) -> np.ndarray:
    """One axis block of the parameter vector (`dryden_discrete` flattened)."""
    Ad, Lq, Lp, c = dryden_discrete(axis, sigma, L, V, T)
    block = np.zeros(WP_AXIS_SIZE)
    block[_AD:_AD + 4] = Ad.ravel()
    block[_LQ:_LQ + 3] = Lq[0, 0], Lq[1, 0], Lq[1, 1]
    block[_C:_C + 2] = c
    block[_LP:_LP + 3] = Lp[0, 0], Lp[1, 0], Lp[1, 1]
    return block


@hot
def wind_init(rng, p, s):
    """Initial filter state s (N_WIND_STATE) of the Dryden turbulence, drawn from its
    stationary distribution (two standard normals per axis, x then y then z, from the
    Generator `rng`); zero, and nothing drawn, when there is no turbulence."""
    e = _draw6(rng) if p[WP_TURB] != 0.0 else _ZERO6
    wind_init_row(p, s, single(), e)


@hot
def wind_init_row(p, s, row, e):
    """`wind_init` on a row of the filter states (`quadctl._jit`: a lane's column in the lane
    engine), from the six standard normals e (axis x's two, then y's, then z's) that
    `wind_init` draws; p may be the parameters' tuple."""
    for i in range(N_WIND_STATE):
        put(s, row, i, 0.0)
    if p[WP_TURB] != 0.0:
        _axis_init(p, 0, s, row, e[0], e[1])
        _axis_init(p, 1, s, row, e[2], e[3])
        _axis_init(p, 2, s, row, e[4], e[5])


@hot
def _axis_init(p, axis, s, row, n1, n2):
    """x = chol(P) (n1, n2): one axis's state from the filter's stationary covariance P."""
    a = WP_AXIS + WP_AXIS_SIZE * axis
    put(s, row, 2 * axis, p[a + _LP] * n1)
    put(s, row, 2 * axis + 1, p[a + _LP + 1] * n1 + p[a + _LP + 2] * n2)


@hot
def gust_shape(t, t0, d):
    """Shape (1 - cos(2 pi (t - t0) / d)) / 2 of the 1-cosine gust; zero outside [t0, t0 + d]."""
    if t < t0 or t > t0 + d:
        return 0.0
    return 0.5 * (1.0 - math.cos(2.0 * math.pi * (t - t0) / d))


@hot
def wind_step(t, rng, p, s):
    """The wind (wx, wy, wz) [m/s] (world) to hold over the control period that starts at t,
    then the Dryden filter state s advanced by one period (two standard normals per axis from
    `rng`; none drawn without turbulence). Nothing is allocated."""
    e = _draw6(rng) if p[WP_TURB] != 0.0 else _ZERO6
    g = gust_shape(t, p[WP_GUST_T0], p[WP_GUST_D]) if p[WP_GUST] != 0.0 else 0.0
    return wind_step_row(g, p, s, single(), e)


@hot
def wind_step_row(g, p, s, row, e):
    """`wind_step` on a row of the filter states (`quadctl._jit`), given the gust's shape g at
    the period's start (`gust_shape`; the same for every lane of a group) and the six standard
    normals e that `wind_step` draws (axis x's two, then y's, then z's). Branches only on the
    parameters: in a lane loop over a tuple p they are the same for every lane."""
    wx = p[WP_MEAN]
    wy = p[WP_MEAN + 1]
    wz = p[WP_MEAN + 2]
    if p[WP_GUST] != 0.0:
        wx += g * p[WP_GUST_A]
        wy += g * p[WP_GUST_A + 1]
        wz += g * p[WP_GUST_A + 2]
    if p[WP_TURB] != 0.0:
        wx += _axis_output(p, 0, s, row)
        wy += _axis_output(p, 1, s, row)
        wz += _axis_output(p, 2, s, row)
        _axis_advance(p, 0, s, row, e[0], e[1])
        _axis_advance(p, 1, s, row, e[2], e[3])
        _axis_advance(p, 2, s, row, e[4], e[5])
    return (wx, wy, wz)


_ZERO6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@hot
def _draw6(rng):
    """Six standard normals from `rng`, in order (a tuple: evaluated left to right)."""
    n0 = rng.standard_normal()
    n1 = rng.standard_normal()
    n2 = rng.standard_normal()
    n3 = rng.standard_normal()
    n4 = rng.standard_normal()
    n5 = rng.standard_normal()
    return (n0, n1, n2, n3, n4, n5)


@hot
def _axis_output(p, axis, s, row):
    """Turbulence y = c x of one axis."""
    a = WP_AXIS + WP_AXIS_SIZE * axis
    return p[a + _C] * get(s, row, 2 * axis) + p[a + _C + 1] * get(s, row, 2 * axis + 1)


@hot
def _axis_advance(p, axis, s, row, n1, n2):
    """x <- Ad x + chol(Qd) (n1, n2) for one axis."""
    a = WP_AXIS + WP_AXIS_SIZE * axis
    x1 = get(s, row, 2 * axis)
    x2 = get(s, row, 2 * axis + 1)
    put(s, row, 2 * axis, p[a + _AD] * x1 + p[a + _AD + 1] * x2 + p[a + _LQ] * n1)
    put(s, row, 2 * axis + 1, p[a + _AD + 2] * x1 + p[a + _AD + 3] * x2 + p[a + _LQ + 1] * n1
        + p[a + _LQ + 2] * n2)


@njit(cache=True, error_model=ERROR_MODEL)
def _series(rng, p, T, out):
    """Compiled body of `wind_series`."""
    s = np.zeros(N_WIND_STATE)
    wind_init(rng, p, s)
    for k in range(out.shape[0]):
        w = wind_step(k * T, rng, p, s)
        out[k, 0] = w[0]
        out[k, 1] = w[1]
        out[k, 2] = w[2]


def wind_series(wind: WindParams, control_period: float, n: int,
                rng: np.random.Generator) -> np.ndarray:
    """The wind (n, 3) [m/s] of control periods 0..n-1 as the compiled loop would draw it
    from `rng` (`wind_init`, then `wind_step` at t = k T)."""
    out = np.empty((int(n), 3))
    _series(rng, wind.to_array(control_period), float(control_period), out)
    return out
