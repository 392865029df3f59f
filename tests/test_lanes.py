"""The lane engine (`quadctl.sim.lanes`): runs side by side in SIMD lanes give, bit for bit, what
each run gives alone in the scalar loop, whatever happens to the other lanes."""

from __future__ import annotations

import json
import math
import os
import platform
import re
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest
from numba import njit

import quadctl
from quadctl._jit import ERROR_MODEL, LANES
from quadctl._vecmath import SINCOS_MAX
from quadctl.plant.euler import euler_advance_lanes, rk4_step
from quadctl.plant.model import SHIFT_MAX
from quadctl.sim import kernel
from quadctl.sim.batch import MIN_GROUP, _tasks, run_batch

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "controllers"


def _same(a, b):
    """Two BatchResults with the same bits in every field."""
    assert np.array_equal(a.status_code, b.status_code)
    assert np.array_equal(a.rows, b.rows)
    assert np.array_equal(a.kernel_metrics, b.kernel_metrics, equal_nan=True)
    assert np.array_equal(a.final_x, b.final_x, equal_nan=True)
    assert np.array_equal(a.final_u, b.final_u, equal_nan=True)
    assert np.array_equal(a.final_int, b.final_int, equal_nan=True)


@pytest.mark.parametrize("name, overrides, n", [
    ("paper-asmc-noise", {}, LANES + 5),           # a full group and a partial one
    ("paper-fl-noise", {}, 9),
    ("paper-asmc", {"plant.rotor_force_limits": [0.0, 40.0]}, 9),   # the actuator chain clips
    ("paper-asmc-noise", {"sim.delay_steps": 3}, 9),                 # a computation delay
    ("paper-geometric", {"controller": {"kind": "geometric-wrench"}}, 9),   # a wrench output
])
def test_a_batch_in_lanes_is_its_runs_alone(name, overrides, n):
    sc = quadctl.load_scenario(name, {"sim.duration": 2.0, **overrides})
    _same(run_batch(sc, range(n)), run_batch(sc, range(n), lanes=False))


def test_a_batch_in_lanes_is_simulate_run_by_run():
    sc = quadctl.load_scenario("paper-asmc-noise", {"sim.duration": 1.0})
    b = run_batch(sc, range(8, 16))
    for i, seed in enumerate(range(8, 16)):
        r = quadctl.simulate(sc, seed=seed)
        assert b.metrics(i) == r.metrics
        assert np.array_equal(b.final_x[i], r.x[-1])


def test_lanes_that_end_early_do_not_change_the_others():
    """Large angle noise: some runs pass 90 degrees at different times, the rest complete; each
    lane's result equals its run alone, and the ended lanes' results are those of their end."""
    sc = quadctl.load_scenario("paper-asmc-noise", {"sim.duration": 5.0,
                                                    "sensor.sigma_angle": 0.2})
    a = run_batch(sc, range(LANES))
    assert 0 < (a.status_code != 0).sum() < LANES          # a mixed group
    t_end = a.kernel_metrics[a.status_code != 0, kernel.M_T_END]
    assert len(set(t_end)) > 1 and t_end.max() < 5.0
    _same(a, run_batch(sc, range(LANES), lanes=False))


NAN_ABOVE = """
import math
from typing import ClassVar, Literal

import numpy as np

from quadctl.control import Y_POS, Controller, compiled


@compiled
def nan_above_step(cp, cs, t, y, r, u, internals, work):
    # Hover thrust, and a NaN thrust once the measured x passes cp[0].
    u[0] = cp[1] if y[Y_POS] < cp[0] else math.nan
    u[1] = 0.0
    u[2] = 0.0
    u[3] = 0.0


class NanAbove(Controller):
    kind: Literal["nan_above"] = "nan_above"
    x_max: float = 0.0

    step: ClassVar = nan_above_step

    def init(self, model, control_period, x0):
        return np.array([self.x_max, model.g]), np.zeros(0)
"""


def test_lanes_whose_input_is_not_finite_end_there_and_alone(tmp_path):
    """A controller that hovers and outputs NaN once the measured x (10 m, noise 0.05 m) passes
    10.15 m (3 sigma: ~26 % of the runs last the second): the lanes cross it at different
    steps and end there ("non-finite control input", with the rows they completed), the others
    complete; each lane is its run alone."""
    (tmp_path / "nan_above.py").write_text(NAN_ABOVE)
    sc = quadctl.load_scenario("paper-asmc-noise", {
        "sim.duration": 1.0, "sensor.sigma_position": 0.05,
        "mission.start_attitude_deg": [0.0, 0.0, 0.0],          # a hover in place at x = 10 m
        "controller": {"kind": f"{tmp_path / 'nan_above.py'}:NanAbove", "x_max": 10.15}})
    a = run_batch(sc, range(LANES))
    ended = a.status_code == kernel.STATUS_NONFINITE_INPUT
    assert 0 < ended.sum() < LANES and (a.status_code[~ended] == 0).all()
    assert len(set(a.rows[ended])) > 1 and (a.rows[~ended] == a.rows.max()).all()
    _same(a, run_batch(sc, range(LANES), lanes=False))


def test_a_user_controller_flies_in_lanes():
    sc = quadctl.load_scenario(EXAMPLES / "pd_hover.toml", {"sim.duration": 1.0})
    _same(run_batch(sc, range(9)), run_batch(sc, range(9), lanes=False))


def test_angles_beyond_the_polynomial_are_recomputed_with_libm():
    """Yaw of 2e5 rad, past the vectorised sine's range: the lane loop gives NaN there, and the
    engine recomputes those lanes with the scalar step (libm), so the batch is still each run
    alone; the yaw is held, so the runs complete."""
    psi = 2.0e5
    sc = quadctl.load_scenario("paper-asmc-noise", {
        "sim.duration": 0.5, "mission.psi_d": psi,
        "mission.start_attitude_deg": [30.0, 30.0, math.degrees(psi)]})
    assert abs(sc.mission.initial_state()[5]) > SINCOS_MAX
    a = run_batch(sc, range(9))
    assert (a.status_code == 0).all()
    _same(a, run_batch(sc, range(9), lanes=False))


def test_the_plant_lane_loop_is_rk4_step_or_nan():
    """`euler_advance_lanes`: each lane's new state is `rk4_step`'s bits, except lanes whose
    angle or stage increment is outside the lane formula's range, which come out NaN."""
    sc = quadctl.load_scenario("paper-asmc", {"plant.ground_effect": True})
    p = sc.plant.to_array(sc.model)
    rng = np.random.default_rng(0)
    X = np.zeros((12, LANES))
    X[:] = rng.normal(0.0, 1.0, (12, LANES))
    X[2] = rng.uniform(0.0, 0.5, LANES)             # inside and outside the ground effect
    X[5, 3] = 2.0 * SINCOS_MAX                       # lane 3: yaw beyond the polynomial
    X[9, 7] = 2.5 * SHIFT_MAX / 1e-3                 # lane 7: roll rate beyond the series
    CMD = rng.normal(0.0, 3.0, (4, LANES))
    CMD[0] += 9.81
    XN = np.full((12, LANES), -1.0)
    n = LANES - 2                                    # the last two lanes are not computed
    euler_advance_lanes(0.0, X, XN, CMD, np.zeros((3, LANES)), p, 1e-3, n)
    for lane in range(n):
        want = np.array(rk4_step(0.0, tuple(X[:, lane]), tuple(CMD[:, lane]), p, 1e-3))
        if lane in (3, 7):
            assert np.isnan(XN[6:9, lane]).any()
            assert np.isfinite(want).all()
        else:
            assert np.array_equal(XN[:, lane], want), lane
    assert (XN[:, n:] == -1.0).all()


@pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64"),
                    reason="reads x86 assembly")
@pytest.mark.skipif(numba.config.DISABLE_JIT, reason="pure Python: nothing is compiled")
def test_the_plant_lane_loop_is_vector_code():
    """`euler_advance_lanes` compiles to packed arithmetic: about as many packed multiplies
    (the vector body) as scalar ones (the remainder). Until 0.7.2 it stayed scalar on CPUs
    without AVX-512 (AMD Zen 1 here: 0 packed against 294 scalar), where LLVM's cost model
    refused it: numba's `math.floor` is an int64, and AVX2 has no vector conversion from
    double to int64, and the ground effect's switch, read from the parameter array inside the
    loop, stayed a branch."""
    @njit(error_model=ERROR_MODEL)              # not cached: numba inspects only fresh code
    def advance(X, XN, CMD, W, p, n):
        euler_advance_lanes(0.0, X, XN, CMD, W, p, 1e-3, n)

    sc = quadctl.load_scenario("paper-asmc")
    X = np.zeros((12, LANES))
    advance(X, np.zeros_like(X), np.zeros((4, LANES)), np.zeros((3, LANES)),
            sc.plant.to_array(sc.model), LANES)
    asm = advance.inspect_asm(advance.signatures[0])
    packed, scalar = len(re.findall(r"mulpd", asm)), len(re.findall(r"mulsd", asm))
    assert scalar > 0 and packed >= 0.5 * scalar, (packed, scalar)


def test_tasks_group_runs_of_one_scenario():
    a, b = object(), object()
    kis = [a] * (LANES + MIN_GROUP) + [b] * 2 + [a] * (MIN_GROUP - 1)
    tasks = _tasks(kis, lanes=True)
    assert [len(t) for t in tasks] == [LANES, MIN_GROUP] + [1] * (MIN_GROUP + 1)
    assert sum(tasks, []) == list(range(len(kis)))
    assert [len(t) for t in _tasks(kis, lanes=False)] == [1] * len(kis)


def test_the_lane_loop_is_its_own_python_source(tmp_path):
    """Under NUMBA_DISABLE_JIT the lane engine runs as plain Python, every callee uncompiled:
    the same bits as compiled."""
    code = (
        "import json, numpy as np, quadctl\n"
        "from quadctl.sim.batch import run_batch\n"
        "sc = quadctl.load_scenario('paper-asmc-noise', {'sim.duration': 0.05})\n"
        "b = run_batch(sc, range(8), parallel=False)\n"
        "print(json.dumps([b.kernel_metrics.tolist(), b.final_x.tolist()]))\n")
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True, timeout=600)
    km, fx = json.loads(out.stdout)
    sc = quadctl.load_scenario("paper-asmc-noise", {"sim.duration": 0.05})
    b = run_batch(sc, range(8), parallel=False)
    assert np.array_equal(np.array(km), b.kernel_metrics)
    assert np.array_equal(np.array(fx), b.final_x)
