"""The rigid-body plant in lanes (`quadctl.plant.rigid_body_plant.rb_advance_lanes`): each lane's
step is, bit for bit, the scalar `rb_rk4_step` of that lane's state, command and wind (the same
formula, `quadctl.plant.rigid_body._rb_rk4`, with the vector field inlined), so that a batch of
rigid-body runs in lane groups gives what each run gives alone, whatever the other lanes do.

Unlike the paper's plant, whose lane step takes a polynomial sine and can leave a lane to the
scalar fall-back, the rigid body's step has no libm call: every finite lane is computed in the
lane loop, and only a non-finite state, command or wind gives a non-finite lane (which the
engine then recomputes with the scalar step, to the same non-finite result).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import quadctl
from quadctl._jit import LANES
from quadctl.plant.rigid_body import N_RB_STATE, rb_rk4_step
from quadctl.plant.rigid_body_plant import rb_advance_lanes
from quadctl.sim import kernel
from quadctl.sim.batch import run_batch
from test_lanes_controllers import _bits, _same  # the bit-for-bit comparisons of the lane tests

H = 1e-3    # [s]: the plant step of the scenarios (1 kHz)


def _plant(preset, aero, ground_effect):
    """The parameter vector `p` of a rigid-body vehicle, and the vehicle."""
    sc = quadctl.load_scenario("paper-geometric", {
        "plant.kind": "rigid-body", "plant.preset": preset, "plant.aero": aero,
        "plant.ground_effect": ground_effect})
    return sc.plant.to_array(sc.model), sc.plant


def _lane_inputs(rng, vehicle):
    """States, commands and winds of a lane group that reach every arm of the vector field:
    heights inside and outside the ground effect's range (0, z0] and on its ends, quaternions
    off unit norm (as the RK4 stages see them), rotor speeds and commands across the motor's
    range, commands below and above it (the clip), fast spins, winds up to ~10 m/s."""
    w_max = vehicle.rotor_speed_max
    X = np.empty((N_RB_STATE, LANES))
    X[0:2] = rng.normal(0.0, 2.0, (2, LANES))
    X[2] = rng.uniform(-0.3, 1.3 * vehicle.z0, LANES)
    X[2, :3] = (0.0, vehicle.z0, -0.0)
    X[3:6] = rng.normal(0.0, 3.0, (3, LANES))
    q = rng.normal(0.0, 1.0, (4, LANES))
    X[6:10] = q / np.linalg.norm(q, axis=0) * rng.uniform(0.98, 1.02, LANES)
    X[10:13] = rng.normal(0.0, 2.0, (3, LANES))
    X[10:13, 3] = (40.0, -35.0, 60.0)
    X[13:17] = rng.uniform(0.0, w_max, (4, LANES))
    CMD = rng.uniform(-0.2 * w_max, 1.2 * w_max, (4, LANES))
    CMD[:, 4] = (vehicle.rotor_speed_min, w_max, -1.0, 2.0 * w_max)
    WIND = rng.normal(0.0, 4.0, (3, LANES))
    return X, CMD, WIND


def _scalar(X, CMD, WIND, p, lane, h=H):
    return np.array(rb_rk4_step(tuple(X[:, lane]), tuple(CMD[:, lane]), tuple(WIND[:, lane]),
                                p, h))


@pytest.mark.parametrize("ground_effect", [False, True], ids=["no-ground", "ground"])
@pytest.mark.parametrize("aero", [False, True], ids=["no-aero", "aero"])
@pytest.mark.parametrize("preset", ["paper", "hummingbird", "crazyflie"])
def test_the_lane_step_is_rb_rk4_step_bit_for_bit(preset, aero, ground_effect):
    """Every lane of `rb_advance_lanes` is `rb_rk4_step`'s bits, over random states, commands
    and winds (fixed seed), for lanes 0..n-1 with n not a multiple of the vector width; lanes
    n.. are not written. The switch under test does act (the step differs with it off)."""
    p, vehicle = _plant(preset, aero, ground_effect)
    p_off, _ = _plant(preset, not aero, not ground_effect)
    rng = np.random.default_rng(2024)
    for n, h in ((LANES, H), (LANES - 3, H), (13, 5 * H)):
        X, CMD, WIND = _lane_inputs(rng, vehicle)
        XN = np.full((N_RB_STATE, LANES), -1.0)
        rb_advance_lanes(0.0, X, XN, CMD, WIND, p, h, n)
        assert np.isfinite(XN[:, :n]).all()
        for lane in range(n):
            assert np.array_equal(_bits(XN[:, lane]), _bits(_scalar(X, CMD, WIND, p, lane, h))), \
                lane
        assert (XN[:, n:] == -1.0).all()
        # The other arm of the switches (aerodynamics, ground effect) gives other states: the
        # lanes above are not the same bits by not reaching the arm under test.
        XO = np.zeros((N_RB_STATE, LANES))
        rb_advance_lanes(0.0, X, XO, CMD, WIND, p_off, h, n)
        assert (XO[3:6, :n] != XN[3:6, :n]).any(axis=0).sum() >= n - 3


def test_the_plants_the_environment_takes_in_lanes_do_not_depend_on_time():
    """The vector environment advances the rows of a lane group with one time argument, though
    they may be at different control steps (`Plant.env_lanes`): every plant it takes in lanes
    must give the same bits at any t, in lanes and in its scalar `advance`."""
    from quadctl.plant.interface import plant_class, plant_kinds

    in_lanes = [k for k in plant_kinds() if plant_class(k).env_lanes]
    assert in_lanes == ["rigid-body"]
    cls = plant_class("rigid-body")
    p, vehicle = _plant("crazyflie", True, True)
    X, CMD, WIND = _lane_inputs(np.random.default_rng(11), vehicle)
    at = {}
    for t in (0.0, 7.25, 1e4):
        XN = np.zeros((N_RB_STATE, LANES))
        cls.advance_lanes(t, X, XN, CMD, WIND, p, H, LANES)
        scalar = [np.array(cls.advance(t, cls.state(X[:, lane].copy()), CMD[:, lane].copy(),
                                       tuple(WIND[:, lane]), p, H)) for lane in (0, 5)]
        at[t] = (_bits(XN), [_bits(x) for x in scalar])
    for t in (7.25, 1e4):
        assert np.array_equal(at[t][0], at[0.0][0])
        assert all(np.array_equal(a, b) for a, b in zip(at[t][1], at[0.0][1]))


def test_a_lane_is_its_own_inputs_alone():
    """A lane's result does not depend on the other lanes: the same state in every lane gives
    the same bits in every lane, and those of that state stepped alone in lane 0."""
    p, vehicle = _plant("crazyflie", True, True)
    X, CMD, WIND = _lane_inputs(np.random.default_rng(5), vehicle)
    XN = np.zeros((N_RB_STATE, LANES))
    rb_advance_lanes(0.0, X, XN, CMD, WIND, p, H, LANES)
    for lane in (0, 9, LANES - 1):
        Xs, Cs, Ws = (np.repeat(a[:, lane:lane + 1], LANES, axis=1) for a in (X, CMD, WIND))
        XS = np.zeros((N_RB_STATE, LANES))
        rb_advance_lanes(0.0, Xs, XS, Cs, Ws, p, H, LANES)
        assert np.array_equal(_bits(XS), _bits(np.repeat(XN[:, lane:lane + 1], LANES, axis=1)))
        X1 = np.zeros((N_RB_STATE, LANES))
        rb_advance_lanes(0.0, Xs, X1, Cs, Ws, p, H, 1)
        assert np.array_equal(_bits(X1[:, 0]), _bits(XN[:, lane]))


def test_a_non_finite_lane_comes_out_non_finite():
    """A lane whose state, command or wind is not finite gives a non-finite new state (the
    engine then takes that lane's scalar step, which is not finite either), and the finite
    lanes beside it keep the scalar step's bits."""
    p, vehicle = _plant("paper", True, True)
    X, CMD, WIND = _lane_inputs(np.random.default_rng(11), vehicle)
    bad = {3: ("X", 0, math.nan), 4: ("X", 7, math.inf), 5: ("X", 15, -math.inf),
           6: ("CMD", 2, math.nan), 7: ("WIND", 1, math.inf), 8: ("X", 11, math.nan)}
    arrays = {"X": X, "CMD": CMD, "WIND": WIND}
    for lane, (name, row, value) in bad.items():
        arrays[name][row, lane] = value
    XN = np.zeros((N_RB_STATE, LANES))
    rb_advance_lanes(0.0, X, XN, CMD, WIND, p, H, LANES)
    for lane in range(LANES):
        want = _scalar(X, CMD, WIND, p, lane)
        if lane in bad:
            assert not np.isfinite(XN[:, lane]).all(), lane
            assert not np.isfinite(want).all(), lane
        else:
            assert np.array_equal(_bits(XN[:, lane]), _bits(want)), lane


# Rigid-body scenarios flown in lane groups: one (plant, controller) pair (the geometric
# controller, which has a lane step), so that one lane loop is compiled. Short missions.
RIGID = {"plant.kind": "rigid-body", "sim.duration": 1.5}


@pytest.mark.parametrize("overrides, n", [
    # The hummingbird with aerodynamics and ground effect in Dryden wind, with sensor noise; a
    # full group and a partial one.
    ({"plant.preset": "hummingbird", "plant.aero": True, "plant.ground_effect": True,
      "wind.kind": "dryden", "wind.intensities": [0.5, 0.5, 0.25]}, LANES + 9),
    # A constant wind, no ground effect.
    ({"plant.preset": "hummingbird", "plant.aero": True, "plant.ground_effect": False,
      "wind.kind": "constant", "wind.mean": [2.0, -1.0, 0.0]}, 9),
], ids=["hummingbird-dryden", "hummingbird-constant-wind"])
def test_a_rigid_body_batch_in_lanes_is_its_runs_alone(overrides, n):
    sc = quadctl.load_scenario("paper-geometric-noise", {**RIGID, **overrides})
    a = run_batch(sc, range(n), lanes=True)
    assert (a.status_code == 0).all()
    assert np.abs(a.final_x[:, 0:3] - a.final_x[0, 0:3]).max() > 0.0   # the noise differs
    _same(a, run_batch(sc, range(n), lanes=False))


def test_rigid_body_lanes_that_end_early_do_not_change_the_others():
    """The crazyflie under the geometric controller's paper gains, in Dryden wind and noise:
    some runs pass the attitude limit at different times, the rest complete; each lane's result
    is its run alone (the ended lanes' results are those of their end)."""
    sc = quadctl.load_scenario("paper-geometric-noise", {
        **RIGID, "plant.preset": "crazyflie", "plant.aero": True, "plant.ground_effect": True,
        "wind.kind": "dryden", "wind.intensities": [0.5, 0.5, 0.25]})
    a = run_batch(sc, range(LANES), lanes=True)
    ended = a.status_code != 0
    assert 0 < ended.sum() < LANES
    t_end = a.kernel_metrics[ended, kernel.M_T_END]
    assert len(set(t_end)) > 1 and t_end.max() < sc.sim.duration
    _same(a, run_batch(sc, range(LANES), lanes=False))
