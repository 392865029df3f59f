"""The fixed-step engine (SPEC section 7): RK4 against an independent integrator, its measured
order, reproducibility under a seed, termination, the saved result with its metrics, and the
computation delay (closed form, a shifted controller, the FL loop's delay margin)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import quadctl
from quadctl.experiments.loader import ScenarioError
from quadctl.plant import PlantParams, f, ground_effect
from quadctl.sensors import draw_noise
from quadctl.sim.kernel import rk4_step

G = 9.81
STATE_HEADER = "t,x,y,z,phi,theta,psi,dx,dy,dz,dphi,dtheta,dpsi"
METRIC_KEYS = {
    "final_position_error_m", "final_z_m", "min_z_m", "rms_error_x_m", "rms_error_y_m",
    "rms_error_z_m", "max_tilt_deg_after_5s", "u1_rms_minus_g", "tv_u2", "tv_u3",
}


def rk4_held(x0, useq, hold, dt, p):
    """The engine's RK4 with each u of `useq` held for `hold` seconds; states at hold ends."""
    x = np.array(x0, dtype=float)
    n_sub = int(round(hold / dt))
    out = [x.copy()]
    for j, u in enumerate(useq):
        for i in range(n_sub):
            x = np.array(rk4_step((j * n_sub + i) * dt, x, u, p, dt))
        out.append(x.copy())
    return np.array(out)


def dop853_held(x0, useq, hold, p):
    """scipy DOP853 at tight tolerance, restarted at every hold interval (inputs piecewise)."""
    x = np.array(x0, dtype=float)
    out = [x.copy()]
    for j, u in enumerate(useq):
        sol = solve_ivp(lambda t, y, u=u: f(t, y, u, p), (j * hold, (j + 1) * hold), x,
                        method="DOP853", rtol=1e-10, atol=1e-12)
        assert sol.success
        x = sol.y[:, -1]
        out.append(x.copy())
    return np.array(out)


@pytest.mark.parametrize("ground", [False, True])
def test_rk4_matches_dop853_on_piecewise_constant_inputs(ground):
    """3 s of open-loop flight, a new input every 50 ms (the engine's zero-order hold)."""
    rng = np.random.default_rng(5)
    pp = PlantParams(ground_effect=ground)
    p = pp.to_array()
    z0 = 1.0 if ground else 20.0         # inside the ground effect for the second case
    x0 = np.zeros(12)
    x0[2] = z0
    x0[3:6] = (0.2, -0.1, 0.4)
    x0[6:9] = (1.0, -0.5, 0.2)
    n, hold = 60, 0.05
    gr0 = ground_effect(z0, pp.A, pp.z_cg, pp.z0) if ground else 0.0
    amp = 0.4 if ground else 1.5        # stay within 0 < z < z0 near the ground
    useq = np.column_stack([
        G - gr0 + rng.uniform(-0.5, 0.5, n),
        rng.uniform(-amp, amp, n),
        rng.uniform(-amp, amp, n),
        rng.uniform(-0.5, 0.5, n),
    ])
    a = rk4_held(x0, useq, hold, 1e-3, p)
    b = dop853_held(x0, useq, hold, p)
    if ground:
        assert 0.0 < a[:, 2].min() and a[:, 2].max() < pp.z0   # g_r(z) active and smooth
    assert np.abs(a[-1] - x0).max() > 0.5                         # it did move
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)


def test_rk4_order_of_accuracy_is_four():
    """Halving h divides the global error by 2^4 (classic RK4)."""
    p = PlantParams().to_array()
    x0 = np.zeros(12)
    x0[2] = 10.0
    x0[3:6] = (0.3, -0.2, 0.5)
    x0[9:12] = (0.8, -1.0, 0.6)
    u = np.array([11.0, 2.0, -1.5, 1.0])
    T = 1.0
    ref = solve_ivp(lambda t, y: f(t, y, u, p), (0, T), x0, method="DOP853",
                    rtol=1e-13, atol=1e-14).y[:, -1]
    errs = []
    for h in (0.04, 0.02, 0.01, 0.005):
        x = x0.copy()
        for i in range(int(round(T / h))):
            x = np.array(rk4_step(i * h, x, u, p, h))
        errs.append(np.abs(x - ref).max())
    errs = np.array(errs)
    orders = np.log2(errs[:-1] / errs[1:])
    assert np.all((orders > 3.7) & (orders < 4.3)), orders


# --- reproducibility -------------------------------------------------------------------------


def _arrays(r):
    return (r.t, r.x, r.reference, r.measurement, r.u, r.internals, r.kernel_metrics)


def test_noise_free_run_is_bit_identical():
    sc = quadctl.load_scenario("paper-fl")
    a, b = quadctl.simulate(sc), quadctl.simulate(sc)
    for xa, xb in zip(_arrays(a), _arrays(b)):
        np.testing.assert_array_equal(xa, xb)


def test_noisy_run_same_seed_identical_other_seed_different():
    sc = quadctl.load_scenario("paper-asmc-noise", {"sim.duration": 10.0})
    a = quadctl.simulate(sc, seed=12)
    b = quadctl.simulate(sc, seed=12)
    c = quadctl.simulate(sc, seed=13)
    for xa, xb in zip(_arrays(a), _arrays(b)):
        np.testing.assert_array_equal(xa, xb)
    assert a.seed == b.seed == 12 and c.seed == 13
    assert not np.array_equal(a.measurement, c.measurement)
    assert not np.array_equal(a.x, c.x)
    assert not np.array_equal(a.u, c.u)


def test_measurement_noise_is_the_seeded_stream():
    """Measured configuration minus true configuration is exactly the noise drawn from
    numpy.random.default_rng(seed): one seed, one Generator (SPEC sections 5, 7)."""
    sc = quadctl.load_scenario("paper-asmc-noise", {"sim.duration": 3.0})
    r = quadctl.simulate(sc, seed=99)
    E = draw_noise(np.random.default_rng(99), len(r.t), sc.sensor)
    np.testing.assert_allclose(r.measurement[:, :6] - r.x[:, :6], E, rtol=0, atol=1e-13)
    # Sample statistics of the realised noise are those of the SPEC.
    np.testing.assert_allclose(E.std(axis=0), [0.05] * 3 + [0.01] * 3, rtol=0.05)


def test_runs_without_wind_share_one_generator_that_nothing_draws_from():
    """A run without wind gets the one placeholder wind Generator (`engine._NO_WIND`, 0.7.8)
    instead of a new one: after windless runs, single and batched on threads, it is still
    where ``default_rng(0)`` starts, so no run drew from it (and none could have taken another
    run's draws)."""
    from quadctl.sim import engine
    from quadctl.sim.batch import run_batch

    sc = quadctl.load_scenario("paper-asmc-noise", {"sim.duration": 0.5})
    assert sc.wind.kind == "none"
    quadctl.simulate(sc, seed=1)
    run_batch(sc, range(6), threads=2, lanes=False)
    assert engine._NO_WIND.bit_generator.state == np.random.default_rng(0).bit_generator.state


# --- termination -----------------------------------------------------------------------------


def test_divergent_run_terminates_cleanly():
    sc = quadctl.load_scenario("paper-fl-literal")
    r = quadctl.simulate(sc)
    assert r.status == "diverged"
    assert r.reason and r.reason != "mission time reached"
    assert r.t_end < sc.duration
    assert len(r.t) >= 1 and r.t[-1] <= r.t_end
    for arr in (r.x, r.u, r.reference, r.measurement, r.internals):
        assert np.all(np.isfinite(arr))
    # The recorded state is still below the termination limits; the next one is not.
    assert np.all(np.abs(r.x[:, 3:5]) < math.pi / 2)


def test_position_limit_ends_a_run():
    """A tiny position-error limit ends a good run as diverged at the first violation."""
    sc = quadctl.load_scenario("paper-fl", {"sim.position_error_limit": 0.5})
    r = quadctl.simulate(sc)
    assert r.status == "diverged"
    assert r.reason == "position error exceeded the limit"
    err = np.linalg.norm(r.x[:, :3] - r.reference[:, :3], axis=1)
    assert err.max() <= 0.5
    assert r.t_end == pytest.approx(r.t[-1] + sc.sim.control_period, abs=1e-12)


# --- saved result and metrics ----------------------------------------------------------------


def _independent_metrics(t, X, Xd, U, g, tilt_from=5.0):
    e = X[:, :3] - Xd
    tilt = np.degrees(np.maximum(np.abs(X[:, 3]), np.abs(X[:, 4])))
    return {
        "final_position_error_m": float(np.linalg.norm(e[-1])),
        "final_z_m": float(X[-1, 2]),
        "min_z_m": float(X[:, 2].min()),
        "rms_error_x_m": float(np.sqrt(np.mean(e[:, 0] ** 2))),
        "rms_error_y_m": float(np.sqrt(np.mean(e[:, 1] ** 2))),
        "rms_error_z_m": float(np.sqrt(np.mean(e[:, 2] ** 2))),
        "max_tilt_deg_after_5s": float(tilt[t >= tilt_from - 1e-9].max()),
        "u1_rms_minus_g": float(np.sqrt(np.mean((U[:, 0] - g) ** 2))),
        "tv_u2": float(np.abs(np.diff(U[:, 1])).sum()),
        "tv_u3": float(np.abs(np.diff(U[:, 2])).sum()),
    }


@pytest.mark.parametrize("name", ["paper-fl-ground", "paper-asmc-noise"])
def test_save_and_metrics_recomputed_from_the_files(name, tmp_path):
    sc = quadctl.load_scenario(name, {"sim.duration": 8.0})
    r = quadctl.simulate(sc, seed=4)
    r.save(tmp_path)

    # timeseries.csv: header and one row per control step.
    with open(tmp_path / "timeseries.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    assert ",".join(header).startswith(STATE_HEADER)
    body = np.array(rows[1:], dtype=float)
    assert body.shape == (len(r.t), len(header))
    col = {n: body[:, i] for i, n in enumerate(header)}

    # summary.json: the documented keys, consistent with the result.
    s = json.loads((tmp_path / "summary.json").read_text())
    assert {"scenario", "controller", "seed", "status", "reason", "t_end", "metrics"} <= set(s)
    assert s["scenario"] == name and s["seed"] == 4 and s["status"] == r.status == "completed"
    assert s["controller"] == sc.controller.name
    assert s["t_end"] == pytest.approx(8.0, abs=1e-9)
    assert METRIC_KEYS <= set(s["metrics"])

    # Kernel online metrics against numpy on the in-memory arrays (exact up to summation order).
    mine = _independent_metrics(r.t, r.x, r.reference[:, :3], r.u, sc.plant.g)
    for k, v in mine.items():
        assert s["metrics"][k] == pytest.approx(v, rel=1e-9, abs=1e-12), k

    # ... and against numpy on the saved CSV (10 significant digits).
    X = np.column_stack([col[n] for n in header[1:13]])
    Xd = np.column_stack([col["x_d"], col["y_d"], col["z_d"]])
    U = np.column_stack([col[n] for n in ("u1", "u2", "u3", "u4")])
    from_csv = _independent_metrics(col["t"], X, Xd, U, sc.plant.g)
    for k, v in from_csv.items():
        assert s["metrics"][k] == pytest.approx(v, rel=1e-6, abs=1e-7), k
    np.testing.assert_allclose(col["t"], r.t, atol=1e-12)


def test_metrics_see_the_ground_effect():
    """Cross-check of one metric's physics: FL with ground effect hovers ~0.8 m up (SPEC 8)."""
    r = quadctl.simulate(quadctl.load_scenario("paper-fl-ground"))
    m = r.metrics
    assert m["final_z_m"] == pytest.approx(r.x[-1, 2], abs=1e-12)
    assert 0.5 < m["final_z_m"] < 1.2
    assert m["min_z_m"] == pytest.approx(r.x[:, 2].min(), abs=1e-12)


def classic_rk4(x, u, p, h):
    """Textbook RK4 on the allocating vector field f (libm trigonometry at every stage)."""
    k1 = f(0.0, x, u, p)
    k2 = f(0.0, x + 0.5 * h * k1, u, p)
    k3 = f(0.0, x + 0.5 * h * k2, u, p)
    k4 = f(0.0, x + h * k3, u, p)
    return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@pytest.mark.parametrize("rate", [1.0, 120.0])
def test_rk4_step_is_classic_rk4(rate):
    """The engine's RK4 (stage sines and cosines by the addition theorem) is the textbook RK4 to
    rounding, over 2000 steps; at 120 rad/s the stage increments leave the series' range and
    libm is used instead."""
    p = PlantParams(ground_effect=True).to_array()
    rng = np.random.default_rng(3)
    x = np.zeros(12)
    x[2] = 5.0
    x[3:6] = (0.4, -0.3, 2.0)
    x[9:12] = rate * np.array([1.0, -0.7, 0.5])
    y = x.copy()
    for i in range(2000):
        u = np.array([G + rng.normal(), rng.normal(), rng.normal(), rng.normal()])
        x = np.array(rk4_step(i * 1e-3, x, u, p, 1e-3))
        y = classic_rk4(y, u, p, 1e-3)
    scale = np.maximum(np.abs(y), 1.0)
    assert np.all(np.abs(x - y) / scale < 1e-12), np.abs(x - y).max()


def test_compiled_loop_equals_the_same_code_uncompiled():
    """The compiled engine against its own source run as plain Python (NUMBA_DISABLE_JIT=1,
    every callee uncompiled too): the same bits, so the compiled loop is the code as written."""
    import os
    import subprocess
    import sys

    sc = quadctl.load_scenario("paper-asmc-noise", {"sim.duration": 0.05})
    code = ("import sys, quadctl\n"
            "r = quadctl.simulate(quadctl.load_scenario('paper-asmc-noise', "
            "{'sim.duration': 0.05}), seed=4)\n"
            "sys.stdout.write(' '.join(v.hex() for v in r.x[-1]) + ' '"
            " + ' '.join(v.hex() for v in r.u[-1]))\n")
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True).stdout.split()
    r = quadctl.simulate(sc, seed=4)
    assert [float.fromhex(v) for v in out] == list(r.x[-1]) + list(r.u[-1])


# --- computation delay (sim.delay_steps) -----------------------------------------------------

OPEN_LOOP = f"{Path(__file__).resolve().parent / 'chain_controllers.py'}:OpenLoop"
LEVEL = {"mission.start_attitude_deg": [0.0, 0.0, 0.0], "sim.duration": 1.0}


def open_loop(delay=0, plant="euler", **law):
    """paper-fl's vehicle flown open loop by tests/chain_controllers.py:OpenLoop."""
    return quadctl.load_scenario("paper-fl", {
        **LEVEL, "plant.kind": plant, "sim.delay_steps": delay,
        "controller": {"kind": OPEN_LOOP, **law}})


def test_delay_default_is_none():
    assert quadctl.load_scenario("paper-fl").sim.delay_steps == 0


def test_delayed_constant_thrust_climbs_from_n_periods_on_in_closed_form():
    """u = (g + a, 0, 0, 0) from level rest: z = z0 + a (t - n T)^2 / 2 after the delay, hover
    before it (the hover input of the model); RK4 integrates the quadratic exactly."""
    a, n = 0.5, 37
    for delay in (0, n):
        sc = open_loop(delay, a=a)
        r = quadctl.simulate(sc)
        T = sc.sim.control_period
        z0 = sc.mission.start[2]
        tau = np.maximum(r.t - delay * T, 0.0)
        np.testing.assert_allclose(r.x[:, 2], z0 + 0.5 * a * tau ** 2, rtol=0, atol=1e-10)
        np.testing.assert_allclose(r.x[:, [0, 1, 3, 4, 5]], np.tile(
            np.r_[sc.mission.start[:2], 0.0, 0.0, 0.0], (len(r.t), 1)), rtol=0, atol=1e-12)
        # The recorded input is what reaches the actuators: hover, then the command.
        assert np.array_equal(r.u[:delay], np.tile([G, 0.0, 0.0, 0.0], (delay, 1)))
        assert np.array_equal(r.u[delay:], np.tile([G + a, 0.0, 0.0, 0.0],
                                                   (len(r.t) - delay, 1)))


@pytest.mark.parametrize("plant", ["euler", "rigid-body"])
def test_delay_of_n_is_the_controller_shifted_by_n(plant):
    """A delay of n control periods gives, bit for bit, the run of a controller whose output is
    shifted by n periods (the hover input before), on both plants (motor lag and saturation
    included on the rigid body)."""
    law = {"a": 0.3, "b": 0.8, "c": 0.2, "w": 7.0}
    n = 13
    delayed = quadctl.simulate(open_loop(n, plant, **law))
    shifted = quadctl.simulate(open_loop(0, plant, shift=n, **law))
    assert delayed.status == shifted.status == "completed"
    for name in ("x", "u", "measurement", "extra"):
        a, b = getattr(delayed, name), getattr(shifted, name)
        if a is not None:
            assert np.array_equal(a, b), name
    assert np.abs(delayed.x[:, 3:5]).max() > 0.01        # the law does tilt the vehicle


class _OpenLoopPython:
    """tests/chain_controllers.py:OpenLoop in plain Python (the uncompiled loop's delay)."""

    def __init__(self, **law):
        self.law = law

    def reset(self, *, model, control_period, x0):
        self.g, self.T = model.g, control_period

    def step(self, t, y, r):
        a, b, c, w = (self.law[k] for k in "abcw")
        wt = w * (round(t / self.T) * self.T)
        return [self.g + a, b * math.sin(wt), b * (math.cos(wt) - 1.0), c * math.sin(2.0 * wt)]


def test_delay_in_the_python_controller_loop():
    law = {"a": 0.3, "b": 0.8, "c": 0.2, "w": 7.0}
    sc = open_loop(9, **law)
    a = quadctl.simulate(sc)
    b = quadctl.simulate(sc, controller=_OpenLoopPython(**law))
    np.testing.assert_allclose(b.x, a.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.u, a.u, rtol=0, atol=1e-12)


def fl_delay_margin(T):
    """The longest delay n (control periods) that the FL loops stand, from the LQR design: each
    outer loop is x^(4) = v(t - tau) with v = -k (e, e', e'', e^(3)), loop gain L(s) =
    e^{-s tau} (k0 + k1 s + k2 s^2 + k3 s^3) / s^4; stable while tau < PM / omega_c, with the
    zero-order hold adding T/2 to the n T of the delay (the yaw loop, PD (25), has more margin).
    """
    from scipy.optimize import brentq

    from quadctl.control.lqr import fl_gains

    k = fl_gains()
    def L(w):
        return np.polyval(k[::-1], 1j * w) / (1j * w) ** 4
    wc = brentq(lambda w: abs(L(w)) - 1.0, 1e-2, 1e3)
    tau = (math.pi + np.angle(L(wc))) / wc
    return math.floor((tau - 0.5 * T) / T), tau


def test_delayed_fl_is_less_damped_and_diverges_beyond_its_delay_margin():
    """paper-fl at 1 kHz with a delay of n ms: the residual oscillation of the landing grows with
    n; at n = 99 it is barely damped, at 100 it no longer decays, from 101 on the run diverges:
    the delay margin of the LQR design (99.7 ms, of which the hold takes 0.5 ms)."""
    n_max, tau = fl_delay_margin(1e-3)
    assert n_max == 99 and tau == pytest.approx(0.0997, abs=5e-5)
    amplitude, decay = {}, {}
    for n in (0, 50, 90, 99, 100):
        r = quadctl.simulate(quadctl.load_scenario("paper-fl", {"sim.delay_steps": n}))
        assert r.status == "completed", n
        err = np.linalg.norm(r.x[:, :3] - r.reference[:, :3], axis=1)
        amplitude[n] = err[(r.t >= 31.0) & (r.t < 35.0)].max()     # after the landing
        decay[n] = err[r.t >= 40.0].max() / amplitude[n]
    assert amplitude[0] < amplitude[50] < amplitude[90] < amplitude[99] < amplitude[100]
    assert decay[90] < 0.1 < 0.5 < decay[99] < 1.0 < decay[100]
    for n in (101, 110):
        r = quadctl.simulate(quadctl.load_scenario("paper-fl", {"sim.delay_steps": n}))
        assert r.status == "diverged", n


@pytest.mark.parametrize("value, says", [
    (-1, "greater than or equal to 0"), (1.5, "expected an integer"), (2.0, "expected an integer"),
    ("2", "not a string"), (True, "not a boolean"), (100_001, "less than or equal to 100000")])
def test_bad_delay_is_refused_in_one_line(value, says):
    with pytest.raises(ScenarioError) as info:
        quadctl.load_scenario("paper-fl", {"sim.delay_steps": value})
    msg = str(info.value)
    assert "sim.delay_steps" in msg and says in msg and "\n" not in msg
