"""The lane steps of the feedback-linearization, LQR and geometric controllers
(`quadctl.sim.lanes`): each is its scalar step's law on a lane group's columns, so that a batch
in lanes gives, bit for bit, what each run gives alone, whatever happens to the other lanes.

The PID cascade keeps its scalar step (its attitude P takes acos and asin of each lane's
quaternion error: libm calls a lane loop cannot vectorise), so the engine steps it lane by lane.
"""

from __future__ import annotations

import math
import platform
import re

import numpy as np
import pytest
from numba import njit

import quadctl
from quadctl._jit import ERROR_MODEL, LANES
from quadctl._vecmath import SINCOS_MAX
from quadctl.control.registry import controller_for_key
from quadctl.sensors.estimation import complete_measurement
from quadctl.sim import engine, kernel
from quadctl.sim.batch import run_batch

# (scenario, overrides, polynomial): every controller with a lane step, and the branches of its
# law (the printed FL law, FL's singularity guard acting, the geometric law without
# feed-forward); `polynomial`: the law takes the polynomial sine and cosine of the measured roll
# and pitch (`quadctl._vecmath`, 0.7.0), so a lane with one beyond SINCOS_MAX comes out NaN.
LANE_CONTROLLERS = [
    ("paper-fl", {}, True),
    ("paper-fl-literal", {}, True),
    ("paper-fl", {"controller.u1_min": 9.6}, True),
    ("paper-lqr", {}, False),
    ("paper-geometric", {}, True),
    ("paper-geometric", {"controller.feedforward": "zero"}, True),
    ("paper-geometric", {"controller": {"kind": "geometric-wrench"}}, False),
]
IDS = ["fl", "fl-literal", "fl-guard", "lqr", "geometric", "geometric-noff", "geometric-wrench"]


def _bits(a):
    """The bits of a float array (NaNs with their payloads), for comparisons by identity."""
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


def _same(a, b):
    """Two BatchResults with the same bits in every field."""
    assert np.array_equal(a.status_code, b.status_code)
    assert np.array_equal(a.rows, b.rows)
    for field in ("kernel_metrics", "final_x", "final_u", "final_int"):
        assert np.array_equal(_bits(getattr(a, field)), _bits(getattr(b, field))), field


def _controller(sc):
    """The scenario's controller class as the engine finds it (by its kernel key)."""
    return controller_for_key(str(type(sc.controller).kernel_key()))


def _measurements(rng, n_lanes):
    """Measurements of a lane group (N_Y, LANES), as the sensor gives them (rows 12-23 from the
    angles), with lanes the lane loops must also get right: lane 3 rolled beyond the
    polynomial sine's range (`SINCOS_MAX`), lane 4 pitched to -1e7 rad, lane 5 yawed to 3e6
    rad, lane 6 at theta = pi/2 (cos theta ~ 6e-17), and lanes 7 and 8 with a non-finite
    angle or position, whose u is then non-finite (the engine's scalar fall-back)."""
    Y = np.zeros((24, LANES))
    Y[0:3] = rng.normal(0.0, 1.0, (3, LANES))
    Y[3:5] = rng.uniform(-1.2, 1.2, (2, LANES))
    Y[5] = rng.uniform(-4.0, 4.0, LANES)
    Y[6:12] = rng.normal(0.0, 1.0, (6, LANES))
    Y[3, 3] = 2.0 * SINCOS_MAX
    Y[4, 4] = -1.0e7
    Y[5, 5] = 3.0e6
    Y[4, 6] = 0.5 * math.pi
    Y[3, 7] = math.inf
    Y[1, 8] = math.nan
    for lane in range(n_lanes):
        y = Y[:, lane].copy()
        complete_measurement(y)
        Y[:, lane] = y
    return Y


@pytest.mark.parametrize("name, overrides, polynomial", LANE_CONTROLLERS, ids=IDS)
def test_step_lanes_is_step_lane_by_lane(name, overrides, polynomial):
    """`step_lanes` on random columns equals `step` on each column, bit for bit (u, internals,
    next state); a lane whose u is non-finite in `step` is non-finite in `step_lanes` too (the
    engine then recomputes it with `step`); lanes with a measured roll or pitch beyond the
    polynomial sine's range give `step`'s bits as well if the law takes no sine of them, else a
    non-finite u, and the engine then recomputes them with `step` (libm). Columns n.. are not
    touched."""
    sc = quadctl.load_scenario(name, overrides)
    ki = engine.kernel_inputs(sc)
    cls = _controller(sc)
    assert cls.step_lanes is not None
    n_int = len(cls.internals)
    n_cs = ki.ctrl_s0.size
    rng = np.random.default_rng(7)
    n = LANES - 3
    for _ in range(10):
        Y = _measurements(rng, n)
        CS = ki.ctrl_s0[:, None] + rng.normal(0.0, 1.0, (n_cs, LANES))
        if n_cs:
            CS[0, ::3] = rng.uniform(0.0, 12.0, CS[0, ::3].shape)   # FL: u1 about the guard
        r = rng.normal(0.0, 1.0, 18)
        U = np.full((4, LANES), -7.0)
        INT = np.full((n_int, LANES), -7.0)
        W = np.zeros((cls.work_size, LANES))
        CSL = CS.copy()
        cls.step_lanes(ki.ctrl_p, CSL, 0.0, Y, r, U, INT, W, n)
        nonfinite = 0
        for lane in range(n):
            cs = CS[:, lane].copy()
            u = np.zeros(4)
            internals = np.zeros(n_int)
            cls.step(ki.ctrl_p, cs, 0.0, Y[:, lane].copy(), r, u, internals,
                     np.zeros(cls.work_size))
            if polynomial and lane in (3, 4):        # roll 2 SINCOS_MAX, pitch -1e7
                assert np.isfinite(u).all() and not np.isfinite(U[:, lane]).all(), lane
                continue
            if not np.isfinite(u).all():
                # Non-finite in both: the engine recomputes the lane with `step` (the NaNs' bits
                # may differ: libm's sine of an infinity is a NaN of the other sign).
                assert not np.isfinite(U[:, lane]).all(), lane
                nonfinite += 1
                continue
            assert np.array_equal(_bits(U[:, lane]), _bits(u)), lane
            assert np.array_equal(_bits(INT[:, lane]), _bits(internals)), lane
            assert np.array_equal(_bits(CSL[:, lane]), _bits(cs)), lane
        assert np.isfinite(U[:, 5 if polynomial else 0:6]).all()
        assert np.isfinite(U[:, :3]).all()
        assert nonfinite >= 2                  # lanes 7 and 8 at least
        assert (U[:, n:] == -7.0).all() and (INT[:, n:] == -7.0).all()
        assert np.array_equal(CSL[:, n:], CS[:, n:])


@pytest.mark.parametrize("name, overrides, n", [
    ("paper-fl-noise", {}, LANES + 9),                               # a full group, a partial one
    ("paper-fl-literal", {}, 9),                                     # ends early (diverges)
    ("paper-fl-noise", {"controller.u1_min": 9.6}, 9),               # the guard acts
    ("paper-lqr-noise", {}, LANES + 9),
    ("paper-lqr-noise", {"mission.psi_d": 4.0}, 9),                  # yaw beyond pi: wrapped
    ("paper-geometric-noise", {}, LANES + 9),
    ("paper-geometric-noise", {"controller.feedforward": "zero"}, 9),
    ("paper-geometric-noise", {"controller": {"kind": "geometric-wrench"}}, LANES + 9),
], ids=["fl-noise", "fl-literal", "fl-guard", "lqr-noise", "lqr-yaw", "geometric-noise",
        "geometric-noff", "geometric-wrench"])
def test_a_batch_in_lanes_is_its_runs_alone(name, overrides, n):
    """With noise, in a full group of 32 and a partial one of 9 (or one of 9): the lane engine,
    taking the controller's lane step, gives each run's bits alone (`run_mission` per run)."""
    sc = quadctl.load_scenario(name, {"sim.duration": 3.0, **overrides})
    assert _controller(sc).step_lanes is not None
    _same(run_batch(sc, range(n)), run_batch(sc, range(n), lanes=False))


@pytest.mark.parametrize("name, overrides", [
    ("paper-fl-noise", {}),
    ("paper-lqr-noise", {}),
    ("paper-geometric-noise", {}),
    ("paper-geometric-noise", {"controller": {"kind": "geometric-wrench"}}),
], ids=["fl", "lqr", "geometric", "geometric-wrench"])
def test_a_batch_in_lanes_is_simulate_run_by_run(name, overrides):
    sc = quadctl.load_scenario(name, {"sim.duration": 1.0, **overrides})
    seeds = range(20, 29)
    b = run_batch(sc, seeds)
    for i, seed in enumerate(seeds):
        r = quadctl.simulate(sc, seed=seed)
        assert b.metrics(i) == r.metrics
        assert np.array_equal(_bits(b.final_x[i]), _bits(r.x[-1]))
        assert np.array_equal(_bits(b.final_u[i]), _bits(r.u[-1]))
        assert np.array_equal(_bits(b.final_int[i]), _bits(r.internals[-1]))


@pytest.mark.parametrize("name, overrides", [
    ("paper-fl-noise", {"sensor.sigma_angle": 0.2}),
    ("paper-lqr-noise", {"sensor.sigma_angle": 0.25}),
    ("paper-geometric-noise", {"sensor.sigma_angle": 0.35}),
    ("paper-geometric-noise", {"sensor.sigma_angle": 0.35,
                               "controller": {"kind": "geometric-wrench"}}),
], ids=["fl", "lqr", "geometric", "geometric-wrench"])
def test_lanes_that_end_at_different_times_do_not_change_the_others(name, overrides):
    """Large angle noise: some runs of a full group pass 90 degrees, at different times, the
    rest complete; each lane's result is its run alone."""
    sc = quadctl.load_scenario(name, {"sim.duration": 5.0, **overrides})
    a = run_batch(sc, range(LANES))
    ended = a.status_code != 0
    assert 0 < ended.sum() < LANES
    t_end = a.kernel_metrics[ended, kernel.M_T_END]
    assert len(set(t_end)) > 1 and t_end.max() < 5.0
    _same(a, run_batch(sc, range(LANES), lanes=False))


def test_the_pid_cascade_steps_lane_by_lane():
    """PID has no lane step (acos and asin in its attitude P); a batch in lane groups still
    gives each run's bits alone, the engine calling its scalar step per lane."""
    sc = quadctl.load_scenario("paper-pid-noise", {"sim.duration": 2.0})
    assert _controller(sc).step_lanes is None
    _same(run_batch(sc, range(9)), run_batch(sc, range(9), lanes=False))


@pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64"),
                    reason="reads x86 assembly")
@pytest.mark.parametrize("name, overrides", [
    ("paper-fl", {}), ("paper-lqr", {}), ("paper-geometric", {}),
    ("paper-geometric", {"controller": {"kind": "geometric-wrench"}}), ("paper-asmc", {}),
], ids=["fl", "lqr", "geometric", "geometric-wrench", "asmc"])
def test_the_lane_step_is_vector_code(name, overrides):
    """The point of a lane step: LLVM vectorises its loop over the lanes. Its compiled loop has
    about as many packed multiplies (the vector body) as scalar ones (the remainder loop for
    the last n mod width lanes). One builtin `max`, `min` or libm call in the law is enough to
    leave the whole loop scalar, with no packed multiply at all: FL's, LQR's and the geometric
    law's were so until 0.7.0 (`quadctl._vecmath.vmax`, `clip`)."""
    sc = quadctl.load_scenario(name, overrides)
    cls = _controller(sc)
    step_lanes = cls.step_lanes

    @njit(error_model=ERROR_MODEL)
    def loop(cp, CS, Y, r, U, INT, W):
        step_lanes(cp, CS, 0.0, Y, r, U, INT, W, LANES)

    ki = engine.kernel_inputs(sc)
    loop(ki.ctrl_p, np.zeros((max(ki.ctrl_s0.size, 1), LANES)), np.zeros((24, LANES)),
         np.zeros(18), np.zeros((4, LANES)), np.zeros((len(cls.internals), LANES)),
         np.zeros((cls.work_size, LANES)))
    asm = next(iter(loop.inspect_asm().values()))
    packed, scalar = len(re.findall(r"mulpd", asm)), len(re.findall(r"mulsd", asm))
    assert scalar > 0 and packed >= 0.5 * scalar, (packed, scalar)
