"""Baseline controllers (docs/baselines.md): PX4-structured PID cascade, LQR about hover, and the
geometric controller on SE(3) of Lee, Leok & McClamroch (CDC 2010).

The maths is checked against independent computations: the hover linearisation against finite
differences of the plant, the LQR gain against its Riccati equation, the Euler-acceleration map
against a sympy derivation from R of eq. (1), each closed loop linearised at hover (finite
differences of the compiled step and the plant over one control period) for its spectral radius,
the geometric attitude loop against its Lyapunov function, PX4's quaternion attitude error
against its closed form. The paper's mission is then flown with and without ground effect and
noise. The geometric law's wrench output (kind geometric-wrench) enters a rigid body's actuator
chain at the allocation, and equals the same wrench entered as u or as rotor thrusts.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation

import quadctl
from quadctl.control import N_R, N_Y, R_POS, R_PSI
from quadctl.control.baselines import (
    GeometricParams, LQRParams, PIDParams, euler_accelerations, hover_gain,
    hover_linearization,
)
from quadctl.control.baselines.lqr_hover import zoh
from quadctl.control.baselines.pid import PI_INTERNALS, PS_IV
from quadctl.plant.model import f, ground_effect
from quadctl.plant.params import ModelParams, PlantParams
from quadctl.sensors.estimation import complete_measurement

G = 9.81
KINDS = ("pid", "lqr", "geometric")
MODEL = ModelParams()


# ---------------------------------------------------------------------------------------------
# Helpers: the plant over one control period, the measurement, one controller step
# ---------------------------------------------------------------------------------------------

def rk4_held(x, u, p, T, n=10):
    """The plant (5)-(10) over T with u held: classic RK4 on quadctl.plant.model.f, n steps."""
    h = T / n
    for _ in range(n):
        k1 = f(0.0, x, u, p)
        k2 = f(0.0, x + 0.5 * h * k1, u, p)
        k3 = f(0.0, x + 0.5 * h * k2, u, p)
        k4 = f(0.0, x + h * k3, u, p)
        x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def measurement(x):
    """The noise-free measurement of state x: true configuration and rates, R and body rates."""
    y = np.zeros(N_Y)
    y[:12] = x
    complete_measurement(y)
    return y


def hover_reference(p0, psi=0.0):
    r = np.zeros(N_R)
    r[R_POS:R_POS + 3] = p0
    r[R_PSI] = psi
    return r


class Stepper:
    """A controller's compiled step called from Python, with its own state and scratch."""

    def __init__(self, ctrl, T, x0):
        self.ctrl = ctrl
        self.cp, self.cs = ctrl.to_arrays(MODEL, T, x0)
        self.u = np.zeros(4)
        self.internals = np.zeros(max(len(ctrl.internals), 1))
        self.work = np.zeros(ctrl.work_size)

    def __call__(self, t, y, r, cs=None):
        cs = self.cs if cs is None else cs
        type(self.ctrl).step(self.cp, cs, t, y, r, self.u, self.internals, self.work)
        return self.u.copy()


def closed_loop_map(ctrl, T, psi=0.0, p0=(1.0, -2.0, 5.0)):
    """Phi: z_k -> z_{k+1} over one control period, z = [plant state, controller state], at
    the hover reference (p0, psi); and the hover equilibrium z*."""
    p = PlantParams().to_array(MODEL)
    xeq = np.zeros(12)
    xeq[0:3] = p0
    xeq[5] = psi
    stepper = Stepper(ctrl, T, xeq)
    r = hover_reference(p0, psi)

    def phi(z):
        cs = z[12:].copy()
        u = stepper(0.0, measurement(z[:12]), r, cs)
        return np.concatenate([rk4_held(z[:12], u, p, T), cs])

    return phi, np.concatenate([xeq, stepper.cs])


def jacobian(fun, z0, eps=1e-6):
    """Central finite differences."""
    J = np.zeros((z0.size, z0.size))
    for i in range(z0.size):
        d = np.zeros(z0.size)
        d[i] = eps
        J[:, i] = (fun(z0 + d) - fun(z0 - d)) / (2.0 * eps)
    return J


@functools.cache
def scenario(name, duration=None):
    return quadctl.load_scenario(name, {} if duration is None else {"sim.duration": duration})


@functools.cache
def flown(name):
    return quadctl.simulate(scenario(name))


# ---------------------------------------------------------------------------------------------
# Shared maths: the hover linearisation and the Euler-angle accelerations
# ---------------------------------------------------------------------------------------------

def test_hover_linearization_is_the_jacobian_of_the_plant():
    """(A, B) of `hover_linearization` against central differences of (5)-(10) at hover."""
    p = PlantParams(l=0.7, g=9.5).to_array(ModelParams(l=0.7, g=9.5))
    x0 = np.zeros(12)
    x0[2] = 5.0
    u0 = np.array([9.5, 0.0, 0.0, 0.0])
    A = jacobian(lambda x: f(0.0, x, u0, p), x0)
    B = np.column_stack([(f(0.0, x0, u0 + d, p) - f(0.0, x0, u0 - d, p)) / 2e-6
                         for d in np.eye(4) * 1e-6])
    A_lin, B_lin = hover_linearization(g=9.5, l=0.7)
    np.testing.assert_allclose(A, A_lin, atol=1e-8)
    np.testing.assert_allclose(B, B_lin, atol=1e-8)


@functools.cache
def euler_acceleration_derivation():
    """sympy: body rates from R of eq. (1), hat(Omega) = R^T R', for R = Rz(psi) Ry(theta)
    Rx(phi); Omega' as a function of the angles, rates and Euler accelerations, solved for the
    accelerations. Independent of the W used by the code."""
    t = sp.symbols("t")
    eta = [sp.Function(n)(t) for n in ("phi", "theta", "psi")]
    ph, th, ps = eta
    Rx = sp.Matrix([[1, 0, 0], [0, sp.cos(ph), -sp.sin(ph)], [0, sp.sin(ph), sp.cos(ph)]])
    Ry = sp.Matrix([[sp.cos(th), 0, sp.sin(th)], [0, 1, 0], [-sp.sin(th), 0, sp.cos(th)]])
    Rz = sp.Matrix([[sp.cos(ps), -sp.sin(ps), 0], [sp.sin(ps), sp.cos(ps), 0], [0, 0, 1]])
    R = Rz * Ry * Rx
    S = sp.simplify(R.T * R.diff(t))
    omega = sp.Matrix([S[2, 1], S[0, 2], S[1, 0]])
    q = sp.symbols("q0:3")
    dq = sp.symbols("dq0:3")
    ddq = sp.symbols("ddq0:3")
    subs = {}
    for i in range(3):
        subs[sp.Derivative(eta[i], (t, 2))] = ddq[i]
    subs1 = {sp.Derivative(eta[i], t): dq[i] for i in range(3)}
    subs0 = {eta[i]: q[i] for i in range(3)}
    domega = omega.diff(t).subs(subs).subs(subs1).subs(subs0)
    omega_s = omega.subs(subs1).subs(subs0)
    alpha = sp.symbols("a0:3")
    sol = sp.solve(list(domega - sp.Matrix(alpha)), ddq, dict=True)[0]
    ddq_of = sp.lambdify((q, dq, alpha), [sol[d] for d in ddq], "numpy")
    omega_of = sp.lambdify((q, dq), list(omega_s), "numpy")
    return ddq_of, omega_of


def test_euler_accelerations_realise_the_body_angular_acceleration():
    """eta'' = W^-1 (Omega' - W' eta') of the code equals sympy's solution of
    d/dt vee(R^T R') = Omega' for eta'', at random attitudes and rates; and the body rates of
    the measurement are vee(R^T R')."""
    ddq_of, omega_of = euler_acceleration_derivation()
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform([-1.2, -1.2, -3.0], [1.2, 1.2, 3.0])
        dq = rng.uniform(-2.0, 2.0, 3)
        a = rng.uniform(-20.0, 20.0, 3)
        got = euler_accelerations(q[0], q[1], dq[0], dq[1], dq[2], a[0], a[1], a[2])
        np.testing.assert_allclose(got, ddq_of(q, dq, a), rtol=1e-10, atol=1e-10)
        y = measurement(np.concatenate([np.zeros(3), q, np.zeros(3), dq]))
        np.testing.assert_allclose(y[21:24], omega_of(q, dq), rtol=1e-12, atol=1e-12)


# ---------------------------------------------------------------------------------------------
# LQR: the gain is the Riccati solution's
# ---------------------------------------------------------------------------------------------

Q_ALT = (3.0, 1.0, 10.0, 5.0, 0.5, 2.0, 1.0, 2.0, 0.3, 0.1, 0.2, 0.05)
R_ALT = (0.5, 2.0, 1.0, 0.3)


@pytest.mark.parametrize("Q,R", [(LQRParams().Q, LQRParams().R), (Q_ALT, R_ALT)])
def test_lqr_continuous_gain_solves_the_care(Q, R):
    A, B = hover_linearization(G, 1.0)
    K, P = hover_gain(Q, R, riccati="continuous")
    Qm, Rm = np.diag(Q), np.diag(R)
    residual = A.T @ P + P @ A - P @ B @ np.linalg.solve(Rm, B.T) @ P + Qm
    assert np.abs(residual).max() < 1e-8 * np.abs(P).max()
    np.testing.assert_allclose(P, P.T, atol=1e-8 * np.abs(P).max())
    assert np.linalg.eigvalsh(0.5 * (P + P.T)).min() > 0.0
    np.testing.assert_allclose(K, np.linalg.solve(Rm, B.T @ P), rtol=1e-12)
    assert np.linalg.eigvals(A - B @ K).real.max() < 0.0


@pytest.mark.parametrize("Q,R", [(LQRParams().Q, LQRParams().R), (Q_ALT, R_ALT)])
@pytest.mark.parametrize("T", [1e-3, 1e-2])
def test_lqr_discrete_gain_solves_the_dare(Q, R, T):
    """The default design: the DARE of the ZOH discretisation with weights Q T, R T."""
    A, B = hover_linearization(G, 1.0)
    Ad, Bd = zoh(A, B, T)
    K, P = hover_gain(Q, R, control_period=T, riccati="discrete")
    Qd, Rd = np.diag(Q) * T, np.diag(R) * T
    S = Rd + Bd.T @ P @ Bd
    residual = Ad.T @ P @ Ad - P - Ad.T @ P @ Bd @ np.linalg.solve(S, Bd.T @ P @ Ad) + Qd
    assert np.abs(residual).max() < 1e-8 * np.abs(P).max()
    assert np.linalg.eigvalsh(0.5 * (P + P.T)).min() > 0.0
    np.testing.assert_allclose(K, np.linalg.solve(S, Bd.T @ P @ Ad), rtol=1e-10)
    assert np.abs(np.linalg.eigvals(Ad - Bd @ K)).max() < 1.0
    # The ZOH discretisation is exact: Ad = expm(A T) (A nilpotent here: a finite series).
    np.testing.assert_allclose(Ad, np.eye(12) + A * T + A @ A * T**2 / 2 + A @ A @ A * T**3 / 6,
                               atol=1e-14)


def test_lqr_discrete_gain_tends_to_the_continuous_one():
    Q, R = LQRParams().Q, LQRParams().R
    Kc, _ = hover_gain(Q, R, riccati="continuous")
    errors = [np.abs(hover_gain(Q, R, control_period=T)[0] - Kc).max() / np.abs(Kc).max()
              for T in (1e-2, 1e-3, 1e-4)]
    assert errors[1] < 0.01                       # the default 1 kHz: < 1 %
    assert errors[2] < 0.2 * errors[1] and errors[1] < 0.2 * errors[0]   # O(T)


def test_lqr_step_applies_minus_K_times_the_error():
    """The closed loop of the compiled step, linearised at hover (psi_d = 0), is A_d - B_d K of
    the design: the step applies u = u_hover - K (x - x_ref) with the gain of init."""
    T = 1e-3
    ctrl = LQRParams()
    phi, z = closed_loop_map(ctrl, T)
    J = jacobian(phi, z)
    A, B = hover_linearization(G, 1.0)
    Ad, Bd = zoh(A, B, T)
    K = ctrl.gain(MODEL, T)
    np.testing.assert_allclose(J, Ad - Bd @ K, atol=1e-7)
    cp, _ = ctrl.to_arrays(MODEL, T, z[:12])
    np.testing.assert_array_equal(cp[:48], K.ravel())


# ---------------------------------------------------------------------------------------------
# Every baseline: the closed loop linearised at hover is stable at the control period
# ---------------------------------------------------------------------------------------------

@functools.cache
def hover_spectrum(kind, psi, T):
    ctrl = scenario(f"paper-{kind}").controller
    phi, z = closed_loop_map(ctrl, T, psi)
    return np.abs(phi(z) - z).max(), np.linalg.eigvals(jacobian(phi, z))


@pytest.mark.parametrize("psi", [0.0, 0.7])
@pytest.mark.parametrize("kind", KINDS)
def test_closed_loop_at_hover_is_stable(kind, psi):
    """x_{k+1} = Phi(x_k) over one control period (the scenario's, 1 ms) with the input held,
    plant and controller state: hover is a fixed point, and every eigenvalue of its Jacobian
    lies inside the unit circle with margin: each mode decays at least as fast as
    exp(-0.05 t)."""
    T = scenario(f"paper-{kind}").sim.control_period
    residual, ev = hover_spectrum(kind, psi, T)
    assert residual < 1e-12
    rho = np.abs(ev).max()
    assert rho < math.exp(-0.05 * T), (kind, psi, T, rho)


@pytest.mark.parametrize("kind", KINDS)
def test_hover_spectrum_does_not_depend_on_the_heading(kind):
    """Rotating the hover point by psi is a symmetry of the plant; the laws keep it."""
    _, ev0 = hover_spectrum(kind, 0.0, 1e-3)
    _, ev1 = hover_spectrum(kind, 0.7, 1e-3)
    assert max(np.abs(ev1 - e).min() for e in ev0) < 1e-6
    assert max(np.abs(ev0 - e).min() for e in ev1) < 1e-6


# ---------------------------------------------------------------------------------------------
# Geometric: the attitude error on SO(3) and its Lyapunov function
# ---------------------------------------------------------------------------------------------

def attitude_only_run(ctrl, angles_deg=(30.0, 30.0, 30.0), T=1e-3, duration=3.0):
    """The attitude loop alone: a hover reference at the vehicle's position, the translational
    part of the measurement held at the reference (so that R_d = Rz(psi_d) = I throughout),
    the rotational plant flown from the given roll, pitch, yaw at rest. Returns the logged
    internals per step."""
    p = PlantParams().to_array(MODEL)
    x = np.zeros(12)
    x[2] = 20.0
    x[3:6] = np.radians(angles_deg)
    r = hover_reference(x[0:3])
    stepper = Stepper(ctrl, T, x)
    log = []
    for k in range(int(round(duration / T))):
        y = measurement(x)
        y[0:3] = r[0:3]
        y[6:9] = 0.0
        u = stepper(k * T, y, r)
        log.append(stepper.internals.copy())
        x = rk4_held(x, u, p, T, n=1)
    return np.array(log)


def test_geometric_attitude_error_is_the_so3_error():
    """e_R = vee(R_d^T R - R^T R_d) / 2 and Psi = tr(I - R_d^T R) / 2 at the paper's start
    (R_d = I), with R from scipy's intrinsic Z-Y-X rotation."""
    ctrl = GeometricParams()
    log = attitude_only_run(ctrl, duration=1e-3)
    R = Rotation.from_euler("ZYX", np.radians([30.0, 30.0, 30.0])).as_matrix()
    S = 0.5 * (R - R.T)
    np.testing.assert_allclose(log[0, 0:3], [S[2, 1], S[0, 2], S[1, 0]], atol=1e-14)
    assert log[0, 6] == pytest.approx(0.5 * (3.0 - np.trace(R)), abs=1e-14)
    np.testing.assert_allclose(log[0, 3:6], 0.0, atol=1e-15)   # at rest, Omega_d = 0


@pytest.mark.parametrize("gains", [{}, {"k_R": 100.0, "k_Omega": 16.0}])
def test_geometric_lyapunov_function_decreases(gains):
    """Lee, Leok & McClamroch (2010), Prop. 1: with R_d fixed and Omega_d = 0,
    V = 1/2 e_Omega . J e_Omega + k_R Psi(R, R_d) has V' = -k_Omega |e_Omega|^2 along the
    closed loop. From 30 deg in roll, pitch and yaw (the paper's start), V decreases at every
    control step at that rate (to O(T)), and e_R and Psi vanish."""
    ctrl = GeometricParams(**gains)
    T = 2e-4        # O(omega T) between the held input and the continuous law: 0.4 %
    log = attitude_only_run(ctrl, T=T, duration=3.0)
    eR, eW, Psi = log[:, 0:3], log[:, 3:6], log[:, 6]
    J = np.array([MODEL.J1, MODEL.J2, MODEL.J3])
    V = 0.5 * (eW**2 * J).sum(axis=1) + ctrl.k_R * Psi
    dV = np.diff(V) / T
    rate = -ctrl.k_Omega * 0.5 * ((eW[1:] ** 2).sum(axis=1) + (eW[:-1] ** 2).sum(axis=1))
    assert np.all(np.diff(V) <= 1e-8 * V[0])     # up to the O(T^2) of the held input
    np.testing.assert_allclose(dV, rate, rtol=0.0, atol=1e-2 * np.abs(rate).max())
    assert V[-1] < 1e-6 * V[0]
    assert Psi[-1] < 1e-6 * Psi[0]
    norm = np.linalg.norm(eR, axis=1)
    assert norm[-1] < 1e-3 * norm[0]
    # The default gains damp every axis (zeta 1 in roll and pitch, 0.82 in yaw): |e_R| falls
    # monotonically until it is 1e-3 of its start. The underdamped set overshoots: |e_R| is
    # not monotone, V is.
    transient = norm > 1e-3 * norm[0]
    monotone = np.all(np.diff(norm)[transient[:-1]] <= 0.0)
    assert monotone == (not gains)


# ---------------------------------------------------------------------------------------------
# PID: PX4's quaternion attitude error and the clamping anti-windup
# ---------------------------------------------------------------------------------------------

def pid_rate_setpoint(angles, psi_d=0.0, **gains):
    """Body-rate setpoint of the PID's attitude P at the given attitude, at rest, with the
    position at its reference (so that the attitude setpoint is level at yaw psi_d)."""
    ctrl = PIDParams(kdv_xy=0.0, **gains)
    x = np.zeros(12)
    x[2] = 5.0
    x[3:6] = angles
    stepper = Stepper(ctrl, 1e-3, x)
    stepper(0.0, measurement(x), hover_reference(x[0:3], psi_d))
    i = PI_INTERNALS.index("rate_sp_p")
    return stepper.internals[i:i + 3]


@pytest.mark.parametrize("angle", [0.1, 0.6])
def test_pid_attitude_error_is_the_quaternion_error(angle):
    """q_e = q^-1 q_d, Omega_sp = K 2 vec(q_e): a roll error of a gives -k 2 sin(a/2) about x;
    a yaw error a, with the thrust axis aligned, is scaled by the yaw weight w:
    -(k_psi / w) 2 sin(w a / 2) about z (PX4 AttitudeControl)."""
    k, k_psi, w = 6.0, 3.0, 0.4
    gains = dict(k_att=(k, k, k_psi), yaw_weight=w, rate_max_deg=(1e4, 1e4, 1e4))
    np.testing.assert_allclose(pid_rate_setpoint((angle, 0.0, 0.0), **gains),
                               [-k * 2 * math.sin(angle / 2), 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(pid_rate_setpoint((0.0, -angle, 0.0), **gains),
                               [0.0, k * 2 * math.sin(angle / 2), 0.0], atol=1e-12)
    np.testing.assert_allclose(pid_rate_setpoint((0.0, 0.0, 0.3 + angle), psi_d=0.3, **gains),
                               [0.0, 0.0, -(k_psi / w) * 2 * math.sin(w * angle / 2)],
                               atol=1e-12)


def test_pid_velocity_integrator_is_clamped_when_the_thrust_saturates():
    """A climb demand the thrust limit cannot meet: the z integrator does not wind up; the same
    demand with head-room integrates at k_i,z times the velocity error."""
    T = 1e-3
    x = np.zeros(12)
    x[2] = 5.0
    r = hover_reference((0.0, 0.0, 10.0))        # 5 m below the reference: v_sp,z = 3 m/s
    for u1_max_g, expect_growth in ((1.05, False), (2.5, True)):
        ctrl = PIDParams(u1_max_g=u1_max_g)
        stepper = Stepper(ctrl, T, x)
        for k in range(100):
            u = stepper(k * T, measurement(x), r)
        iz = stepper.cs[PS_IV + 2]
        if expect_growth:
            assert iz == pytest.approx(100 * T * ctrl.kiv_z * ctrl.vel_max_up, rel=1e-12)
            assert u[0] < u1_max_g * G
        else:
            assert iz == 0.0 and u[0] == pytest.approx(u1_max_g * G)


# ---------------------------------------------------------------------------------------------
# The paper's mission
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("kind", KINDS)
def test_paper_mission_lands_without_noise(kind):
    """No ground effect, no noise: each baseline lands within 5 cm (the paper's claim-1
    criterion), with |phi|, |theta| < 10 deg after 5 s."""
    res = flown(f"paper-{kind}")
    assert res.status == "completed"
    assert res.metrics["final_position_error_m"] < 0.05
    assert res.metrics["max_tilt_deg_after_5s"] < 10.0


def test_pid_lands_in_ground_effect():
    """The velocity integrator cancels the constant-at-rest ground effect: it lands."""
    res = flown("paper-pid-ground")
    assert res.status == "completed"
    assert res.metrics["final_position_error_m"] < 0.05


def ground_balance_altitude(kind):
    """The altitude where a law without integral action hovers over the landing point: at rest
    u1 - g = -k z, and z'' = 0 needs k z = g_r(z) (eq. (3)); k = K[u1, z] for the LQR,
    k_x / m for the geometric law."""
    sc = scenario(f"paper-{kind}-ground")
    ctrl = sc.controller
    if kind == "lqr":
        k = ctrl.gain(sc.model, sc.sim.control_period)[0, 2]
    else:
        k = ctrl.k_x / sc.model.mass
    pl = sc.plant
    return brentq(lambda z: k * z - ground_effect(z, pl.A, pl.z_cg, pl.z0), 1e-9, pl.z0)


@pytest.mark.parametrize("kind", ["lqr", "geometric"])
def test_laws_without_integral_action_hover_where_the_gain_balances_ground_effect(kind):
    """LQR and the geometric law have no integrator: the run ends at the altitude where the
    position gain balances the ground effect, 0.1-0.2 m up (as FL's in claim 3, lower)."""
    res = flown(f"paper-{kind}-ground")
    z_eq = ground_balance_altitude(kind)
    assert res.status == "completed"
    assert 0.05 < z_eq < 0.4
    assert res.metrics["final_z_m"] == pytest.approx(z_eq, abs=2e-3)
    assert abs(res.metrics["final_x_m"]) < 1e-3 and abs(res.metrics["final_y_m"]) < 1e-3


def hold_altitude(res, t_from=35.0):
    """Mean true altitude over the hold at the landing point from t_from [m]."""
    return float(res.x[res.t >= t_from, 2].mean())


@pytest.mark.parametrize("kind", KINDS)
def test_paper_mission_with_ground_effect_and_noise_completes(kind):
    """Ground effect and the paper's noise with filtered rates: every baseline completes the
    mission, within 0.5 m of the landing point. The laws without integral action hold, on
    average, the altitude where their gain balances the ground effect (the noise adds < 3 cm)."""
    res = flown(f"paper-{kind}-noise")
    assert res.status == "completed"
    assert res.metrics["final_position_error_m"] < 0.5
    if kind != "pid":
        assert hold_altitude(res) == pytest.approx(ground_balance_altitude(kind), abs=0.03)


def test_pid_noise_offset_comes_from_the_thrust_floor():
    """Under noise the PID holds 4-12 cm up although its integrator cancels the ground effect:
    the noisy thrust command dips below u1 = 0 a few % of the time, the clip at 0 rectifies it
    (the mean thrust exceeds the mean command) and the clamping anti-windup stops the
    integrator exactly then. With a reversible thrust (no floor) it holds within 3 cm."""
    assert 0.04 < hold_altitude(flown("paper-pid-noise")) < 0.12
    reversible = quadctl.simulate(quadctl.load_scenario("paper-pid-noise",
                                                        {"controller.u1_min_g": -10.0}))
    assert reversible.status == "completed"
    assert abs(hold_altitude(reversible)) < 0.03


# ---------------------------------------------------------------------------------------------
# The geometric law's wrench output (kind geometric-wrench) and the actuator chain
# ---------------------------------------------------------------------------------------------

CHAIN = Path(__file__).resolve().parent / "chain_controllers.py"
LEVEL = {"mission.start_attitude_deg": [0.0, 0.0, 0.0]}


def geometric_run(kind, plant, **overrides):
    sc = quadctl.load_scenario("paper-geometric", {"plant.kind": plant,
                                                   "controller": {"kind": kind}, **overrides})
    return quadctl.simulate(sc)


def test_geometric_wrench_flies_the_paper_mission_on_a_rigid_body():
    """The law's own wrench (thrust and the moment of CDC eq. (16), gyroscopic term included) on
    the rigid body (paper preset, exact model), from a level start: it lands on the point and
    tracks within 1 mm with no rotor at a limit. (From the mission's 30 deg start the rotors of
    the paper preset cannot give the moments the default k_R asks for: 80-90 % of the rows
    saturate, and either output flips the vehicle within about 1 s.)"""
    r = geometric_run("geometric-wrench", "rigid-body", **LEVEL)
    assert r.status == "completed"
    assert r.metrics["final_position_error_m"] < 1e-6
    assert r.metrics["max_position_error_m"] < 1e-3
    assert r.metrics["saturated_fraction"] == 0.0
    assert type(r.scenario.controller).output == "wrench"


@pytest.mark.parametrize("plant, start", [("rigid-body", "level"), ("rigid-body", "30 deg"),
                                          ("euler", "level")])
def test_geometric_wrench_path_equals_its_u_and_thrust_paths(plant, start):
    """The wrench entered at the allocation equals the same wrench converted to the paper's u by
    the controller's model (tests/chain_controllers.py:GeometricViaU; the chain converts it
    back) and to rotor thrusts by the inverse allocation (GeometricViaThrusts), up to rounding:
    over the whole mission from a level start, and over the first 0.5 s from the 30 deg start,
    where most rows saturate (the thrusts then take the wrench's saturation priority). On the
    paper's plant the wrench is mapped to u by the same division: the same bits."""
    overrides = LEVEL if start == "level" else {"sim.duration": 0.5}
    w = geometric_run("geometric-wrench", plant, **overrides)
    assert w.status == "completed"
    if start != "level":
        assert w.metrics["saturated_fraction"] > 0.5
    for cls in ("GeometricViaU", "GeometricViaThrusts"):
        o = geometric_run(f"{CHAIN}:{cls}", plant, **overrides)
        assert o.status == "completed"
        if plant == "euler" and cls == "GeometricViaU":
            assert np.array_equal(o.x, w.x) and np.array_equal(o.u, w.u)
        assert np.abs(o.x - w.x).max() < 1e-9, cls
        assert np.abs(o.u - w.u).max() < 1e-8, cls
        if w.extra is not None:       # the rotor speed commands [rad/s]
            assert np.abs(o.extra - w.extra).max() < 1e-4, cls
