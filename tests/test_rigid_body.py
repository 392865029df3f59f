"""The rigid-body plant (`quadctl.plant.rigid_body`) and its vehicles (`quadctl.plant.vehicles`):
term by term against RotorPy 3.0's `Multirotor` (vector field and open-loop trajectories), closed
forms (hover, free fall, yaw spin-up against the motor lag, torque-free rotation and RK4's order),
the kinematic helpers against the paper's R of eq. (1), the actuator chain and its saturation
priority, and the parameter validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from quadctl.plant import PlantParams, inputs_to_forces
from quadctl.plant.model import f as paper_f
from quadctl.plant.model import ground_effect
from quadctl.plant.rigid_body import (
    N_RB_STATE,
    RB_ALLOC,
    RB_MIX,
    RigidBodyParams,
    as_state,
    body_rates_from_euler_rates,
    euler_rates,
    euler_zyx,
    initial_state,
    paper_input_to_wrench,
    paper_state,
    quat_from_euler,
    rb_derivative_outlined,
    rb_f,
    rotation,
    saturate_thrusts,
    simulate_open_loop,
    thrusts_to_speeds,
    thrusts_to_wrench,
    unwrap_angle,
    wrench_to_speed_commands,
    wrench_to_thrusts,
)
from quadctl.plant.vehicles import PRESET_NAMES, preset

ROTORPY_REASON = "RotorPy (the outside reference, pip install rotorpy) is not installed"


def vehicle(name: str, **overrides) -> RigidBodyParams:
    return RigidBodyParams(**{**preset(name), **overrides})


# A vehicle that exercises every term: full inertia with products, an asymmetric layout with
# rotors above and below the centre of mass, and a flapping moment (no RotorPy preset has one).
GENERAL = {**preset("hummingbird"), "Ixy": 2.1e-4, "Ixz": -1.3e-4, "Iyz": 3.0e-4,
           "rotor_positions": ((0.13, 0.11, 0.02), (0.12, -0.14, -0.015), (-0.15, -0.10, 0.01),
                               (-0.11, 0.13, -0.02)),
           "k_flap": 2.0e-6}
VEHICLES = {**{name: preset(name) for name in PRESET_NAMES}, "general": GENERAL}


# --- RotorPy's side -------------------------------------------------------------------------


def rotorpy_params(values: dict) -> dict:
    """RotorPy's quad_params dictionary of a RigidBodyParams field dict."""
    return {
        "mass": values["mass"], "Ixx": values["Ixx"], "Iyy": values["Iyy"],
        "Izz": values["Izz"], "Ixy": values["Ixy"], "Ixz": values["Ixz"], "Iyz": values["Iyz"],
        "c_Dx": values["c_Dx"], "c_Dy": values["c_Dy"], "c_Dz": values["c_Dz"],
        "num_rotors": 4,
        "rotor_pos": {f"r{i + 1}": np.array(r, dtype=float)
                      for i, r in enumerate(values["rotor_positions"])},
        "rotor_directions": np.array(values["rotor_directions"]),
        "rotor_speed_min": values["rotor_speed_min"], "rotor_speed_max": values["rotor_speed_max"],
        "k_eta": values["k_eta"], "k_m": values["k_m"], "k_d": values["k_d"],
        "k_z": values["k_z"], "k_h": values["k_h"], "k_flap": values["k_flap"],
        "tau_m": values["tau_m"], "motor_noise_std": 0.0,
    }


def to_rotorpy_vector(x, wind) -> np.ndarray:
    """RotorPy's internal 20-vector [x, v, q (i, j, k, w), w, wind, rotor speeds] of our state."""
    x = np.asarray(x)
    return np.concatenate([x[0:6], x[[7, 8, 9, 6]], x[10:13], wind, x[13:17]])


def from_rotorpy_vector(s) -> np.ndarray:
    """Our 17-state (or its derivative) of RotorPy's 20-vector (its wind entries dropped)."""
    s = np.asarray(s)
    return np.concatenate([s[0:6], s[[9, 6, 7, 8]], s[10:13], s[16:20]])


@pytest.fixture(scope="module")
def multirotor():
    rotorpy_mr = pytest.importorskip("rotorpy.vehicles.multirotor", reason=ROTORPY_REASON)
    return rotorpy_mr.Multirotor


# --- compiled helpers (one compilation each) ------------------------------------------------


@njit(cache=True)
def _derivatives(X, W, WIND, p, out):
    for k in range(X.shape[0]):
        d = rb_derivative_outlined(as_state(X[k]), (W[k, 0], W[k, 1], W[k, 2], W[k, 3]),
                                   (WIND[k, 0], WIND[k, 1], WIND[k, 2]), p)
        for i in range(N_RB_STATE):
            out[k, i] = d[i]


def derivatives(X, W, WIND, p) -> np.ndarray:
    out = np.empty((X.shape[0], N_RB_STATE))
    _derivatives(np.ascontiguousarray(X), np.ascontiguousarray(W), np.ascontiguousarray(WIND),
                 p, out)
    return out


def random_states(rng, values: dict, n: int):
    """n random states, rotor commands (some outside the range: clipping) and winds."""
    w_max = values["rotor_speed_max"]
    X = np.empty((n, N_RB_STATE))
    X[:, 0:3] = rng.normal(0.0, 3.0, (n, 3))
    X[:, 3:6] = rng.normal(0.0, 3.0, (n, 3))
    q = rng.normal(size=(n, 4))
    X[:, 6:10] = q / np.linalg.norm(q, axis=1, keepdims=True)
    X[:, 10:13] = rng.normal(0.0, 3.0, (n, 3))
    X[:, 13:17] = rng.uniform(0.0, w_max, (n, 4))
    W = rng.uniform(-0.2 * w_max, 1.2 * w_max, (n, 4))
    WIND = rng.normal(0.0, 3.0, (n, 3))
    return X, W, WIND


# --- 1. the vector field against RotorPy ----------------------------------------------------

BLOCKS = {"position": slice(0, 3), "velocity": slice(3, 6), "quaternion": slice(6, 10),
          "body rates": slice(10, 13), "rotor speeds": slice(13, 17)}


@pytest.mark.parametrize("aero", [False, True], ids=["aero-off", "aero-on"])
@pytest.mark.parametrize("name", list(VEHICLES))
def test_vector_field_equals_rotorpy_multirotor(multirotor, name, aero):
    """On 1000 random states, rotor commands and winds, dx/dt equals RotorPy 3.0's
    Multirotor._s_dot_fn (the function its statedot and step integrate, fed the command clipped
    as they clip it): each block (velocity', quaternion', body rates', rotor speeds') within
    1e-9 of RotorPy's, relative to its norm."""
    values = {**VEHICLES[name], "aero": aero}
    params = RigidBodyParams(**values)
    mr = multirotor(rotorpy_params(values), aero=aero)
    X, W, WIND = random_states(np.random.default_rng(10), values, 1000)
    ours = derivatives(X, W, WIND, params.to_array())
    w_clip = np.clip(W, params.rotor_speed_min, params.rotor_speed_max)
    worst = {b: 0.0 for b in BLOCKS}
    for k in range(len(X)):
        ref = from_rotorpy_vector(mr._s_dot_fn(0.0, to_rotorpy_vector(X[k], WIND[k]), w_clip[k]))
        for b, sl in BLOCKS.items():
            scale = max(np.linalg.norm(ref[sl]), 1e-300)
            worst[b] = max(worst[b], np.linalg.norm(ours[k, sl] - ref[sl]) / scale)
    assert max(worst.values()) < 1e-9, worst


def test_public_statedot_is_the_function_compared(multirotor):
    """RotorPy's public Multirotor.statedot (v', w' from a state dict) gives the same
    accelerations as the _s_dot_fn used above, so the comparison is with its public model."""
    values = VEHICLES["general"]
    mr = multirotor(rotorpy_params(values), aero=True)
    X, W, WIND = random_states(np.random.default_rng(11), values, 5)
    p = RigidBodyParams(**values).to_array()
    for k in range(5):
        s = to_rotorpy_vector(X[k], WIND[k])
        state = {"x": s[0:3], "v": s[3:6], "q": s[6:10], "w": s[10:13], "wind": s[13:16],
                 "rotor_speeds": s[16:20]}
        sd = mr.statedot(state, {"cmd_motor_speeds": W[k]}, 0.01)
        ours = rb_f(X[k], W[k], WIND[k], p)
        np.testing.assert_allclose(ours[3:6], sd["vdot"], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ours[10:13], sd["wdot"], rtol=1e-12, atol=1e-9)


# --- 2. open loop against RotorPy's Multirotor.step -----------------------------------------

CONTROL_PERIOD = 0.01     # s, rotor commands held over each period
N_PERIODS = 200           # 2 s
N_SUB = 20                # RK4 steps of 0.5 ms per period


def open_loop_commands(hover: float) -> np.ndarray:
    """Rotor commands around hover: 2 % sinusoids at 0.7-2.3 Hz per rotor plus 0.5 % steps from
    period to period (the motor lag works). The vehicles tilt by 20-90 deg within the 2 s."""
    t = CONTROL_PERIOD * np.arange(N_PERIODS)[:, None]
    freq = np.array([0.7, 1.3, 1.9, 2.3])
    phase = np.array([0.0, 1.0, 2.0, 3.0])
    jitter = np.random.default_rng(5).uniform(-1.0, 1.0, (N_PERIODS, 4))
    return hover * (1.0 + 0.02 * np.sin(2 * np.pi * freq * t + phase) + 0.005 * jitter)


def attitude_error(qa, qb) -> float:
    """Angle [rad] of the rotation between two unit quaternions (scalar first): 2 |vec(qa* qb)|
    (exact to first order, no cancellation at small angles)."""
    aw, ax, ay, az = qa
    bw, bx, by, bz = qb
    vx = aw * bx - ax * bw - ay * bz + az * by
    vy = aw * by + ax * bz - ay * bw - az * bx
    vz = aw * bz - ax * by + ay * bx - az * bw
    return 2.0 * math.sqrt(vx * vx + vy * vy + vz * vz)


@pytest.mark.parametrize("aero", [False, True], ids=["aero-off", "aero-on"])
@pytest.mark.parametrize("name", PRESET_NAMES)
def test_open_loop_trajectory_matches_rotorpy(multirotor, name, aero):
    """From the same initial state (moving, tilted, turning) under the same rotor commands held
    over 10 ms periods (and a constant wind with aerodynamics), quadctl's RK4 (0.5 ms steps)
    and RotorPy's Multirotor.step (solve_ivp, DOP853 at rtol 1e-10, atol 1e-12) agree within
    1e-6 m and 1e-6 rad at every period over 2 s."""
    values = {**preset(name), "aero": aero}
    params = RigidBodyParams(**values)
    hover = params.hover_speed()
    cmds = open_loop_commands(hover)
    wind = np.array([1.5, -1.0, 0.3]) if aero else np.zeros(3)
    x0 = initial_state(position=(0.5, -0.3, 2.0), velocity=(1.0, 0.5, -0.2),
                       euler=(0.1, -0.05, 0.3), euler_rates=(0.2, -0.1, 0.3),
                       rotor_speeds=(hover,) * 4)
    ours = simulate_open_loop(x0, cmds, wind, params.to_array(), CONTROL_PERIOD / N_SUB, N_SUB)

    mr = multirotor(rotorpy_params(values), aero=aero,
                    integrator_kwargs={"method": "DOP853", "rtol": 1e-10, "atol": 1e-12})
    s = to_rotorpy_vector(x0, wind)
    state = {"x": s[0:3], "v": s[3:6], "q": s[6:10], "w": s[10:13], "wind": s[13:16],
             "rotor_speeds": s[16:20]}
    pos_err = att_err = 0.0
    for k in range(N_PERIODS):
        state = mr.step(state, {"cmd_motor_speeds": cmds[k]}, CONTROL_PERIOD)
        ref = from_rotorpy_vector(np.concatenate([state["x"], state["v"], state["q"],
                                                  state["w"], state["wind"],
                                                  state["rotor_speeds"]]))
        pos_err = max(pos_err, np.abs(ours[k + 1, 0:3] - ref[0:3]).max())
        att_err = max(att_err, attitude_error(ours[k + 1, 6:10], ref[6:10]))
    assert pos_err < 1e-6 and att_err < 1e-6, (pos_err, att_err)
    # The run is not trivial: it moves and tilts.
    tilt = max(abs(a) for a in euler_zyx(ours[-1, 6:10])[:2])
    assert np.linalg.norm(ours[-1, 0:3] - x0[0:3]) > 0.5 and tilt > 0.05


# --- 3. closed forms ------------------------------------------------------------------------


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_hover_speed_is_an_equilibrium(name):
    """Level, at rest, in still air, every rotor at and commanded to sqrt(m g / (4 k_eta)):
    every derivative vanishes (aerodynamics on), and the RK4 run holds hover for 2 s."""
    params = vehicle(name, aero=True)
    w = math.sqrt(params.mass * params.g / (4.0 * params.k_eta))
    assert w == pytest.approx(params.hover_speed(), rel=1e-15)
    x0 = initial_state(position=(1.0, 2.0, 3.0), euler=(0.0, 0.0, 0.7), rotor_speeds=(w,) * 4)
    p = params.to_array()
    d = rb_f(x0, (w,) * 4, (0.0, 0.0, 0.0), p)
    assert np.abs(d[3:6]).max() < 1e-14 * params.g
    assert np.abs(d[6:]).max() < 1e-14
    traj = simulate_open_loop(x0, np.full((20, 4), w), np.zeros(3), p, 0.01, 10)
    assert np.abs(traj[:, :13] - x0[:13]).max() < 1e-12


def test_free_fall_is_exact():
    """Rotors stopped, aerodynamics off, tumbling: the centre of mass falls as
    z = z0 + vz0 t - g t^2 / 2 and moves uniformly in x, y; RK4 integrates this quadratic
    exactly (to rounding)."""
    params = vehicle("hummingbird", aero=False)
    x0 = initial_state(position=(1.0, -2.0, 50.0), velocity=(0.3, -0.4, 2.0),
                       euler=(0.4, -0.3, 1.0), euler_rates=(2.0, -1.0, 3.0))
    traj = simulate_open_loop(x0, np.zeros((100, 4)), np.zeros(3), params.to_array(), 0.005, 4)
    t = 0.02 * np.arange(101)
    np.testing.assert_allclose(traj[:, 0], 1.0 + 0.3 * t, rtol=0, atol=1e-13)
    np.testing.assert_allclose(traj[:, 1], -2.0 - 0.4 * t, rtol=0, atol=1e-13)
    np.testing.assert_allclose(traj[:, 2], 50.0 + 2.0 * t - 0.5 * params.g * t ** 2, rtol=0,
                               atol=1e-12)
    np.testing.assert_allclose(traj[:, 5], 2.0 - params.g * t, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_yaw_spin_up_against_the_motor_lag(name):
    """From hover, rotors 1 and 3 commanded 10 % faster, 2 and 4 10 % slower (aero off): each
    speed follows c + (w0 - c) exp(-t / tau_m); roll and pitch stay zero; the yaw rate and the
    climb rate are the closed-form integrals of the drag torques sum d_i k_m w_i^2 / Izz and of
    the thrusts sum k_eta w_i^2 / m - g."""
    params = vehicle(name, aero=False)
    tau, w0 = params.tau_m, params.hover_speed()
    c = w0 * np.array([1.1, 0.9, 1.1, 0.9])
    d = np.asarray(params.rotor_directions, dtype=float)
    duration, n_periods = 5.0 * tau, 50
    period = duration / n_periods
    n_sub = 10                                     # RK4 steps of tau / 100
    x0 = initial_state(rotor_speeds=(w0,) * 4)
    traj = simulate_open_loop(x0, np.tile(c, (n_periods, 1)), np.zeros(3), params.to_array(),
                              period / n_sub, n_sub)
    t = period * np.arange(n_periods + 1)[:, None]
    e1 = np.exp(-t / tau)
    np.testing.assert_allclose(traj[:, 13:17], c + (w0 - c) * e1, rtol=1e-9)
    # integral of w_i^2 = c^2 t + 2 c (w0 - c) tau (1 - e^-t/tau) + (w0 - c)^2 tau/2 (1 - e^-2t/tau)
    int_w2 = (c ** 2 * t + 2 * c * (w0 - c) * tau * (1 - e1)
              + (w0 - c) ** 2 * 0.5 * tau * (1 - e1 ** 2))
    yaw_rate = params.k_m / params.Izz * (int_w2 @ d)
    climb_rate = params.k_eta / params.mass * int_w2.sum(axis=1) - params.g * t[:, 0]
    assert yaw_rate[-1] > 0.0
    np.testing.assert_allclose(traj[:, 12], yaw_rate, rtol=0, atol=1e-9 * yaw_rate[-1])
    np.testing.assert_allclose(traj[:, 5], climb_rate, rtol=0,
                               atol=1e-9 * np.abs(climb_rate).max())
    assert np.abs(traj[:, 10:12]).max() < 1e-12
    assert np.abs(traj[:, 7:9]).max() < 1e-12          # qx, qy: still level


def _torque_free_run(h: float, duration: float = 2.0):
    """Torque-free rotation of an asymmetric body with products of inertia (rotors stopped,
    aerodynamics off): the state after `duration` with RK4 steps of h."""
    params = RigidBodyParams(Ixx=0.03, Iyy=0.05, Izz=0.08, Ixy=0.004, Ixz=-0.002, Iyz=0.006,
                             rotor_positions=((0.2, 0.0, 0.0), (0.0, 0.2, 0.0), (-0.2, 0.0, 0.0),
                                              (0.0, -0.2, 0.0)), g=0.0)
    x0 = initial_state(euler=(0.3, -0.2, 0.5))
    x0[10:13] = (4.0, -6.0, 3.0)       # rad/s: large rates about every axis
    n = int(round(duration / h))
    traj = simulate_open_loop(x0, np.zeros((n, 4)), np.zeros(3), params.to_array(), h, 1)
    return params.inertia(), traj


def test_torque_free_rotation_conserves_energy_and_momentum_at_order_4():
    """omega^T J omega, |J omega| and the world angular momentum R J omega are conserved; their
    drift and the error of the final attitude shrink as h^4 (measured order 4 +- 0.3; the
    quaternion renormalisation after each step keeps the order)."""
    J, ref = _torque_free_run(1e-4)

    def invariants(x):
        w = x[10:13]
        Jw = J @ w
        R = np.array(rotation(*x[6:10])).reshape(3, 3)
        return np.array([w @ Jw, np.linalg.norm(Jw)]), R @ Jw

    (e0, l0), L0 = invariants(ref[0])
    errs, drift = [], []
    for h in (0.004, 0.002, 0.001):
        _, traj = _torque_free_run(h)
        (e, lb), L = invariants(traj[-1])
        drift.append(max(abs(e - e0) / e0, abs(lb - l0) / l0, np.linalg.norm(L - L0) / l0))
        errs.append(attitude_error(traj[-1, 6:10], ref[-1, 6:10]))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(orders - 4.0) < 0.3), (errs, orders)
    drift_orders = np.log2(np.array(drift[:-1]) / np.array(drift[1:]))
    assert np.all(drift_orders > 3.7), (drift, drift_orders)
    assert drift[-1] < 1e-8


# --- 4. kinematics: quaternions, the paper's R, Euler angles and rates -----------------------


def rotation_zyx(phi, theta, psi) -> np.ndarray:
    """R = Rz(psi) Ry(theta) Rx(phi) from elementary rotations (the paper's R of eq. (1))."""
    cx, sx = math.cos(phi), math.sin(phi)
    cy, sy = math.cos(theta), math.sin(theta)
    cz, sz = math.cos(psi), math.sin(psi)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def random_angles(rng, n):
    return np.column_stack([rng.uniform(-math.pi, math.pi, n),
                            rng.uniform(-0.49 * math.pi, 0.49 * math.pi, n),
                            rng.uniform(-math.pi, math.pi, n)])


def test_quaternion_is_the_papers_R_and_euler_round_trips():
    """quat_from_euler gives R(q) = Rz(psi) Ry(theta) Rx(phi) of eq. (1) (its printed matrix),
    euler_zyx inverts it, and a non-unit quaternion gives the same angles and rotation."""
    rng = np.random.default_rng(3)
    for phi, theta, psi in random_angles(rng, 200):
        q = quat_from_euler(phi, theta, psi)
        assert abs(np.linalg.norm(q) - 1.0) < 1e-15
        R = np.array(rotation(*q)).reshape(3, 3)
        np.testing.assert_allclose(R, rotation_zyx(phi, theta, psi), atol=1e-15)
        np.testing.assert_allclose(euler_zyx(q), (phi, theta, psi), atol=1e-13)
        q3 = tuple(3.0 * np.asarray(q))
        np.testing.assert_allclose(euler_zyx(q3), (phi, theta, psi), atol=1e-13)
        np.testing.assert_allclose(np.array(rotation(*q3)).reshape(3, 3), R, atol=1e-15)
    # The paper's printed R, column 3 (what eqs. (5)-(7) multiply u1 by).
    phi, theta, psi = 0.3, -0.4, 2.0
    R = np.array(rotation(*quat_from_euler(phi, theta, psi))).reshape(3, 3)
    c, s = math.cos, math.sin
    np.testing.assert_allclose(R[:, 2], [c(phi) * s(theta) * c(psi) + s(phi) * s(psi),
                                         c(phi) * s(theta) * s(psi) - s(phi) * c(psi),
                                         c(phi) * c(theta)], atol=1e-15)
    # Near theta = +-90 deg, theta is still accurate.
    assert euler_zyx(quat_from_euler(0.0, 0.5 * math.pi - 1e-9, 0.0))[1] == pytest.approx(
        0.5 * math.pi - 1e-9, abs=1e-14)


def _rotate_by_body_rates(q, omega, t):
    """q (x) exp((0, omega) t / 2): the attitude after turning at constant body rates for t."""
    w = np.asarray(omega, dtype=float)
    n = np.linalg.norm(w)
    a = 0.5 * n * t
    dq = np.concatenate([[math.cos(a)], math.sin(a) * w / n])
    qw, qx, qy, qz = q
    bw, bx, by, bz = dq
    return (qw * bw - qx * bx - qy * by - qz * bz, qw * bx + qx * bw + qy * bz - qz * by,
            qw * by - qx * bz + qy * bw + qz * bx, qw * bz + qx * by - qy * bx + qz * bw)


def test_euler_rates_are_the_kinematics_of_the_body_rates():
    """euler_rates(phi, theta, omega) equals the central difference of the Euler angles of an
    attitude turning at body rates omega, and body_rates_from_euler_rates inverts it."""
    rng = np.random.default_rng(4)
    eps = 1e-6
    for (phi, theta, psi), omega in zip(random_angles(rng, 100), rng.normal(0, 2, (100, 3))):
        q = quat_from_euler(phi, theta, psi)
        ahead = np.array(euler_zyx(_rotate_by_body_rates(q, omega, eps)))
        behind = np.array(euler_zyx(_rotate_by_body_rates(q, omega, -eps)))
        diff = ahead - behind
        diff = (diff + math.pi) % (2 * math.pi) - math.pi    # across the +-pi cut
        rates = np.array(euler_rates(phi, theta, tuple(omega)))
        np.testing.assert_allclose(rates, diff / (2 * eps), rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(body_rates_from_euler_rates(phi, theta, *rates), omega,
                                   atol=1e-12)


def test_paper_state_and_unwrap():
    """paper_state reads (x, y, z, phi, theta, psi, rates) off the rigid-body state; a yaw past
    pi is made continuous by unwrap_angle."""
    x = initial_state(position=(1, 2, 3), velocity=(4, 5, 6), euler=(0.1, -0.2, 3.0),
                      euler_rates=(0.3, -0.4, 0.5), rotor_speeds=(1, 2, 3, 4))
    np.testing.assert_allclose(paper_state(x), (1, 2, 3, 0.1, -0.2, 3.0, 4, 5, 6, 0.3, -0.4, 0.5),
                               atol=1e-14)
    x2 = initial_state(euler=(0.0, 0.0, 3.5))
    psi = paper_state(x2)[5]
    assert psi == pytest.approx(3.5 - 2 * math.pi)
    assert unwrap_angle(psi, 3.4) == pytest.approx(3.5)
    assert unwrap_angle(0.1, -0.1 + 4 * math.pi) == pytest.approx(0.1 + 4 * math.pi)


def test_translational_dynamics_are_the_papers_eqs_5_to_7():
    """Aero off, any attitude, any rotor speeds: v' = (T / m) R e3 - g e3 (+ g_r(z) e3) is eqs.
    (5)-(7) (and the ground effect (3)) with u1 = T / m; at level attitude and zero rates,
    omega' = J^-1 M is eqs. (8)-(10) with the paper's u of eq. (4) (u2 = (F2 - F4)/J1, ...)."""
    params = vehicle("paper", ground_effect=True)
    p = params.to_array()
    p12 = PlantParams(ground_effect=True).to_array()
    rng = np.random.default_rng(6)
    for (phi, theta, psi), w, z in zip(random_angles(rng, 50), rng.uniform(200, 900, (50, 4)),
                                       rng.uniform(-1.0, 3.0, 50)):
        x = initial_state(position=(0.0, 0.0, z), euler=(phi, theta, psi), rotor_speeds=tuple(w))
        d = rb_f(x, tuple(w), (0.0, 0.0, 0.0), p)
        F = params.k_eta * w ** 2
        u = np.array([F.sum() / params.mass, (F[1] - F[3]) / 2.0, (F[2] - F[0]) / 2.0,
                      0.05 * (F[0] - F[1] + F[2] - F[3]) / 3.0])
        x12 = np.array([0.0, 0.0, z, phi, theta, psi, 0, 0, 0, 0, 0, 0])
        ref = paper_f(0.0, x12, u, p12)
        np.testing.assert_allclose(d[3:6], ref[6:9], rtol=1e-13, atol=1e-12)
        assert d[5] + params.g - F.sum() / params.mass * math.cos(phi) * math.cos(theta) \
            == pytest.approx(ground_effect(z, 0.4668, 0.5, 2.0), abs=1e-12)
        level = initial_state(rotor_speeds=tuple(w))
        dl = rb_f(level, tuple(w), (0.0, 0.0, 0.0), p)
        np.testing.assert_allclose(dl[10:13], ref[9:12], rtol=1e-13, atol=1e-13)


# --- 5. the actuator chain ------------------------------------------------------------------


def test_allocation_and_its_inverse():
    """ALLOC maps rotor thrusts to the wrench the dynamics produce (aero off, at rest), MIX is
    its inverse, and for the paper's vehicle the chain u -> wrench -> thrusts is the paper's
    mixer (inverse of eq. (4))."""
    rng = np.random.default_rng(7)
    for values in VEHICLES.values():
        params = RigidBodyParams(**{**values, "aero": False})
        p = params.to_array()
        alloc = p[RB_ALLOC:RB_ALLOC + 16].reshape(4, 4)
        mix = p[RB_MIX:RB_MIX + 16].reshape(4, 4)
        np.testing.assert_allclose(alloc @ mix, np.eye(4), atol=1e-10)
        wrench = rng.normal(size=4) * np.array([10.0, 0.1, 0.1, 0.01])
        f = wrench_to_thrusts(*wrench, p)
        np.testing.assert_allclose(thrusts_to_wrench(*f, p), wrench, rtol=1e-12, atol=1e-15)
        # The wrench the rigid body feels from these thrusts (level, at rest, speeds from f).
        f = np.abs(f) + 1.0
        w = np.sqrt(f / params.k_eta)
        d = rb_f(initial_state(rotor_speeds=tuple(w)), tuple(w), (0, 0, 0), p)
        T, Mx, My, Mz = alloc @ f
        assert d[5] == pytest.approx(T / params.mass - params.g, rel=1e-12)
        np.testing.assert_allclose(d[10:13], np.linalg.solve(params.inertia(), [Mx, My, Mz]),
                                   rtol=1e-10, atol=1e-12)
    # Paper: u -> (T, M) with the controller's model -> thrusts equals inputs_to_forces.
    p = vehicle("paper").to_array()
    for u in rng.normal(size=(20, 4)) * [10.0, 1.0, 1.0, 1.0]:
        wrench = paper_input_to_wrench(*u, 2.5, 2.0, 2.0, 3.0, 1.0)
        np.testing.assert_allclose(wrench_to_thrusts(*wrench, p),
                                   inputs_to_forces(u, PlantParams()), rtol=1e-12, atol=1e-12)


def test_paper_input_reproduces_eqs_7_to_10_at_hover():
    """u of eq. (4) through paper_input_to_wrench, the allocation and thrusts_to_speeds, with
    the rotors at those speeds: at level attitude and zero rates the rigid body's accelerations
    are eqs. (7)-(10): z'' = u1 - g, phi'' = l u2, theta'' = l u3, psi'' = u4."""
    params = vehicle("paper")
    p = params.to_array()
    for u in ([9.81, 0.5, -0.3, 0.2], [11.0, -1.0, 0.7, -0.4]):
        f = wrench_to_thrusts(*paper_input_to_wrench(*u, 2.5, 2.0, 2.0, 3.0, 1.0), p)
        w = thrusts_to_speeds(*f, p)
        d = rb_f(initial_state(rotor_speeds=w), w, (0, 0, 0), p)
        np.testing.assert_allclose([d[5], d[10], d[11], d[12]], [u[0] - 9.81, u[1], u[2], u[3]],
                                   rtol=1e-12, atol=1e-12)


def test_thrusts_to_speeds_and_the_whole_chain():
    """w = sqrt(f / k_eta), a negative thrust as zero, clipped to the speed range; the chain
    wrench -> speed commands is saturate_thrusts then thrusts_to_speeds."""
    p = vehicle("crazyflie").to_array()
    k, w_max = 2.3e-8, 2500.0
    w = thrusts_to_speeds(0.05, -0.01, 1.0, 0.0, p)
    np.testing.assert_allclose(w, [math.sqrt(0.05 / k), 0.0, w_max, 0.0], rtol=1e-15)
    wrench = (0.4, 1e-3, -2e-3, 1e-4)
    np.testing.assert_array_equal(wrench_to_speed_commands(*wrench, p),
                                  thrusts_to_speeds(*saturate_thrusts(*wrench, p), p))


def lexicographic_reference(T, Mx, My, Mz, p, lo, hi):
    """(alpha, beta) of the saturation priority by an independent solver (scipy's linprog):
    the largest roll/pitch fraction alpha for which some yaw fraction beta in [0, 1] fits, then
    the largest beta for that alpha."""
    from scipy.optimize import linprog

    a = np.array(wrench_to_thrusts(T, 0.0, 0.0, 0.0, p))
    b = np.array(wrench_to_thrusts(0.0, Mx, My, 0.0, p))
    c = np.array(wrench_to_thrusts(0.0, 0.0, 0.0, Mz, p))
    A_ub = np.vstack([np.column_stack([b, c]), -np.column_stack([b, c])])
    b_ub = np.concatenate([hi - a, a - lo])
    first = linprog([-1.0, 0.0], A_ub=A_ub, b_ub=b_ub, bounds=[(0, 1), (0, 1)], method="highs")
    alpha = first.x[0]
    second = linprog([0.0, -1.0], A_ub=A_ub, b_ub=b_ub + 1e-12 * hi,
                     bounds=[(alpha, alpha), (0, 1)], method="highs")
    return alpha, second.x[1]


@pytest.mark.parametrize("name", ["hummingbird", "paper", "general"])
def test_saturation_priority(name):
    """saturate_thrusts: a realisable wrench is returned exactly; otherwise every thrust is in
    [k_eta w_min^2, k_eta w_max^2], the collective is kept (clipped to the collective range),
    roll/pitch keep their direction and take the largest fraction alpha for which some yaw
    fraction fits, and yaw then the largest fraction beta that fits: (alpha, beta) as an
    independent linear-programming solver finds them."""
    params = RigidBodyParams(**VEHICLES[name])
    p = params.to_array()
    lo, hi = params.thrust_range()
    T_lo, T_hi = params.collective_range()
    T_hover = params.mass * params.g
    arm = np.abs(params.rotor_positions).max()
    rho = params.k_m / params.k_eta
    scale = np.array([T_hover, 0.1 * T_hi * arm, 0.1 * T_hi * arm, 0.1 * T_hi * rho])
    rng = np.random.default_rng(8)
    exact = clipped = 0
    for _ in range(300):
        wrench = scale * np.array([rng.uniform(0.0, 1.2 * T_hi / T_hover),
                                   *rng.normal(0.0, 2.0, 3)])
        f = np.array(saturate_thrusts(*wrench, p))
        assert np.all(f >= lo) and np.all(f <= hi)
        raw = np.array(wrench_to_thrusts(*wrench, p))
        if np.all(raw >= lo) and np.all(raw <= hi):
            exact += 1
            np.testing.assert_allclose(f, raw, rtol=1e-13, atol=1e-13 * hi)
            continue
        clipped += 1
        got = np.array(thrusts_to_wrench(*f, p))
        T = min(max(wrench[0], T_lo), T_hi)
        assert got[0] == pytest.approx(T, rel=1e-12, abs=1e-12 * hi)
        alpha = float(np.dot(got[1:3], wrench[1:3]) / np.dot(wrench[1:3], wrench[1:3]))
        beta = got[3] / wrench[3]
        np.testing.assert_allclose(got[1:3], alpha * wrench[1:3], rtol=1e-9, atol=1e-12 * hi)
        ref_alpha, ref_beta = lexicographic_reference(T, *wrench[1:], p, lo, hi)
        assert alpha == pytest.approx(ref_alpha, abs=1e-7)
        assert beta == pytest.approx(ref_beta, abs=1e-6)
    assert exact > 30 and clipped > 100, (exact, clipped)
    # Yaw gives way before roll/pitch: a hover wrench with too large a yaw moment keeps roll
    # and pitch whole and loses yaw only.
    Mx = 0.05 * T_hover * arm
    huge_yaw = 10.0 * T_hover * rho
    got = thrusts_to_wrench(*saturate_thrusts(T_hover, Mx, -Mx, huge_yaw, p), p)
    np.testing.assert_allclose(got[:3], (T_hover, Mx, -Mx), rtol=1e-9)
    assert 0.0 < got[3] < huge_yaw
    # A collective beyond what the rotors give is clipped to it, at zero moments.
    got = thrusts_to_wrench(*saturate_thrusts(10.0 * T_hi, 0.0, 0.0, 0.0, p), p)
    assert got[0] == pytest.approx(T_hi, rel=1e-12)
    np.testing.assert_allclose(got[1:], 0.0, atol=1e-12 * T_hi)


def _in_model_units(w, model):
    """A wrench as the paper's u of the model: the inverse of paper_input_to_wrench."""
    return np.array([w[0] / model.mass, w[1] / (model.J1 * model.l),
                     w[2] / (model.J2 * model.l), w[3] / model.J3])


def test_chain_entered_with_a_wrench_or_rotor_thrusts():
    """A controller's wrench enters the rigid body's chain at the saturation, its rotor thrusts
    after it: the wrench gives the speed commands of its u through the model, realisable thrusts
    are commanded exactly, others take the wrench's saturation priority; the array is replaced
    by the realised wrench in the model's u in every case (here a model that is not the
    vehicle, and wrenches of which about half saturate)."""
    from quadctl.plant.params import ModelParams
    from quadctl.plant.rigid_body_plant import (
        RigidBodyPlant, rb_actuate, rb_actuate_thrusts, rb_actuate_wrench,
    )

    model = ModelParams(mass=2.7, J1=2.2, J2=1.9, J3=3.1, l=1.05)
    plant = RigidBodyPlant()
    p = plant.to_array(model)
    lo, hi = plant.thrust_range()
    x = np.zeros(N_RB_STATE)
    rng = np.random.default_rng(11)
    in_range = 0
    for _ in range(200):
        w = np.array([rng.uniform(0.3, 2.0) * plant.mass * plant.g, *rng.normal(0.0, 6.0, 2),
                      rng.normal(0.0, 0.8)])
        u, wr, cu, cw = _in_model_units(w, model), w.copy(), np.zeros(4), np.zeros(4)
        out_u = rb_actuate(u, x, p, cu)
        out_w = rb_actuate_wrench(wr, x, p, cw)
        # (speeds to 1e-3 rad/s: a rotor at zero thrust has the root of a rounding error)
        np.testing.assert_allclose(cw, cu, rtol=1e-12, atol=1e-3)
        np.testing.assert_allclose(wr, u, rtol=1e-12, atol=1e-12)
        assert out_w[0] == pytest.approx(out_u[0], rel=1e-12)
        fs = np.array(saturate_thrusts(*w, p))
        if np.all(np.minimum(fs - lo, hi - fs) > 1e-9 * hi):   # (not at a limit by rounding)
            assert not out_w[1] and not out_u[1]
        f = np.array(wrench_to_thrusts(*w, p))
        ft, ct = f.copy(), np.zeros(4)
        rb_actuate_thrusts(ft, x, p, ct)
        if np.all((f >= lo) & (f <= hi)):
            in_range += 1
            assert np.array_equal(ct, thrusts_to_speeds(*f, p))
            np.testing.assert_allclose(_in_model_units(thrusts_to_wrench(*f, p), model), ft,
                                       rtol=1e-14)
        else:
            np.testing.assert_allclose(ct, cw, rtol=1e-9, atol=1e-3)
        np.testing.assert_allclose(ft, wr, rtol=1e-9, atol=1e-9)
    assert 40 < in_range < 160, in_range


def test_paper_plant_takes_a_wrench_and_rotor_thrusts_through_the_model():
    """On the paper's plant a wrench is u = (T / m, Mx / (J1 l), My / (J2 l), Mz / J3) of the
    controller's model, rotor thrusts are u = ALLOC F of eq. (4) (the model's mixer inverted);
    the rotor force limits then act as on the u of a controller."""
    from quadctl.plant.euler import euler_actuate, euler_actuate_thrusts, euler_actuate_wrench
    from quadctl.plant.mixer import forces_to_inputs
    from quadctl.plant.params import ModelParams

    model = ModelParams(mass=2.7, J1=2.2, J2=1.9, J3=3.1, l=1.05)
    x = np.zeros(12)
    rng = np.random.default_rng(12)
    for limits in ((-np.inf, np.inf), (0.0, 12.0)):
        plant = PlantParams(rotor_force_limits=limits)
        p = plant.to_array(model)
        for _ in range(50):
            w = np.array([rng.uniform(10.0, 40.0), *rng.normal(0.0, 4.0, 3)])
            u, wr, cu, cw = _in_model_units(w, model), w.copy(), np.zeros(4), np.zeros(4)
            assert euler_actuate(u, x, p, cu) == euler_actuate_wrench(wr, x, p, cw)
            assert np.array_equal(wr, u) and np.array_equal(cw, cu)
            F = rng.uniform(-2.0, 14.0, 4)
            u = forces_to_inputs(F, plant.nominal(model))
            ft, cu, ct = F.copy(), np.zeros(4), np.zeros(4)
            out_u = euler_actuate(u, x, p, cu)
            out_t = euler_actuate_thrusts(ft, x, p, ct)
            assert out_t[1] == out_u[1]
            np.testing.assert_allclose(ft, u, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(ct, cu, rtol=1e-12, atol=1e-12)


def test_a_plant_without_a_wrench_entry_refuses_such_a_controller_in_one_line():
    """A plant that takes only u (no actuate_wrench) is paired with geometric-wrench: the
    scenario is refused when it is loaded, in one line naming both kinds."""
    from typing import ClassVar, Literal

    import quadctl
    from quadctl.experiments.loader import ScenarioError
    from quadctl.plant import interface

    class UOnly(PlantParams):
        kind: Literal["test-u-only"] = "test-u-only"
        actuate_wrench: ClassVar = None

    interface.register_plant(UOnly)
    try:
        assert not UOnly.accepts("wrench") and UOnly.accepts("u") and UOnly.accepts("thrusts")
        assert quadctl.load_scenario("paper-geometric", {"plant.kind": "test-u-only"})
        with pytest.raises(ScenarioError) as info:
            quadctl.load_scenario("paper-geometric", {"plant.kind": "test-u-only",
                                                      "controller.kind": "geometric-wrench"})
        msg = str(info.value)
        assert "\n" not in msg
        assert ("controller kind 'geometric-wrench' outputs a body wrench (output = 'wrench'); "
                "plant kind 'test-u-only' takes only") in msg
    finally:
        interface._PLANTS.pop("test-u-only", None)


# --- 6. parameters, presets, validation ------------------------------------------------------


def test_presets():
    """The paper preset is the default vehicle, hovers at half its top speed and has
    k_m / k_eta = rho = 0.05 m; an unknown preset names the allowed ones."""
    assert set(PRESET_NAMES) == {"paper", "hummingbird", "crazyflie"}
    assert RigidBodyParams() == RigidBodyParams(**preset("paper"))
    paper = RigidBodyParams()
    assert paper.hover_speed() == pytest.approx(0.5 * paper.rotor_speed_max, rel=1e-14)
    assert paper.k_eta == pytest.approx(paper.mass * paper.g / (4 * 500.0 ** 2), rel=1e-14)
    assert paper.k_m / paper.k_eta == pytest.approx(0.05, rel=1e-14)
    assert (paper.mass, paper.Ixx, paper.Iyy, paper.Izz) == (2.5, 2.0, 2.0, 3.0)
    with pytest.raises(ValueError, match="allowed: paper, hummingbird, crazyflie"):
        preset("hummingbrid")
    # The paper preset's aerodynamics are the Hummingbird's, scaled (docs/vehicles.md).
    hb = RigidBodyParams(**preset("hummingbird"))
    ratio_w = paper.mass / hb.mass
    ratio_r = ratio_w * hb.hover_speed() / paper.hover_speed()
    for key, ratio in (("c_Dx", ratio_w), ("c_Dy", ratio_w), ("c_Dz", ratio_w),
                       ("k_h", ratio_w), ("k_d", ratio_r), ("k_z", ratio_r)):
        assert getattr(paper, key) == pytest.approx(ratio * getattr(hb, key), rel=5e-3), key


@pytest.mark.parametrize("name", ["hummingbird", "crazyflie"])
def test_rotorpy_presets_are_rotorpys_values(name):
    """Every field of the hummingbird and crazyflie presets is RotorPy 3.0's value."""
    mod = pytest.importorskip(f"rotorpy.vehicles.{name}_params", reason=ROTORPY_REASON)
    qp = mod.quad_params
    values = preset(name)
    for key in ("mass", "Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz", "c_Dx", "c_Dy", "c_Dz",
                "k_eta", "k_m", "k_d", "k_z", "k_h", "k_flap", "tau_m", "rotor_speed_min",
                "rotor_speed_max"):
        assert values[key] == qp[key], key
    np.testing.assert_array_equal(values["rotor_positions"],
                                  [qp["rotor_pos"][f"r{i}"] for i in range(1, 5)])
    np.testing.assert_array_equal(values["rotor_directions"], qp["rotor_directions"])


@pytest.mark.parametrize("overrides, message", [
    ({"Ixy": 3.0}, "Ixx, Iyy, Izz, Ixy, Ixz, Iyz.*must be positive definite"),
    ({"Ixx": 0.0}, "Ixx"),
    ({"rotor_speed_min": 1000.0}, "rotor_speed_min = 1000 >= rotor_speed_max = 1000"),
    ({"rotor_positions": ((1.0, 0, 0), (0.5, 0, 0), (-1.0, 0, 0), (-0.5, 0, 0))},
     "rotor_positions = .*singular"),
    ({"k_m": 0.0}, "k_m = 0: the rotors make no yaw moment.*singular"),
    ({"rotor_directions": (1, 1, 1, 1)}, "rotor_directions = .*same way"),
    ({"rotor_directions": (1, -1, 2, -1)}, "rotor_directions = .*must be \\+1 or -1"),
    ({"mass": True}, "mass"),
    ({"aero": 1}, "aero"),
    ({"rotor_directions": (1.0, -1.0, 1.0, -1.0)}, "rotor_directions"),
    ({"wings": 2}, "wings"),
])
def test_invalid_parameters_are_one_line_errors(overrides, message):
    """Non-positive-definite inertia, an empty rotor range, a singular allocation, bad
    directions, a bool or float where a number or an int belongs, an unknown key: a ValueError
    naming the key, on one line."""
    with pytest.raises(ValueError, match=message) as info:
        RigidBodyParams(**overrides)
    errors = info.value.errors()
    assert errors and all("\n" not in e["msg"] for e in errors)


def test_arrays_may_be_lists_and_the_vector_is_complete():
    params = RigidBodyParams(rotor_positions=[[0.2, 0, 0], [0, 0.2, 0], [-0.2, 0, 0],
                                              [0, -0.2, 0]], rotor_directions=[1, -1, 1, -1])
    assert params.rotor_positions[1] == (0.0, 0.2, 0.0)
    p = params.to_array()
    assert np.all(np.isfinite(p))
    J = params.inertia()
    np.testing.assert_allclose(p[11:20].reshape(3, 3) @ J, np.eye(3), atol=1e-15)
