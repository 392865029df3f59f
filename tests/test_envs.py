"""The Gymnasium environments (quadctl.envs): a step is one pass of the engine's loop with the
agent in the controller's place, so that a controller flown as a policy reproduces
`quadctl.simulate` bit for bit; the vector environment is N single environments bit for bit;
Gymnasium's own checker passes for every action mode; actions are clipped as the spaces say;
bad input gets one clear error and leaves the environment usable."""

from __future__ import annotations

import math
import re
import subprocess
import sys
import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import quadctl  # noqa: E402
import quadctl.envs as qe  # noqa: E402
from quadctl.envs import kernel as K  # noqa: E402

SHORT = {"sim.duration": 0.5}
NAME = "paper-asmc-noise"


@pytest.fixture(scope="module")
def sc():
    return quadctl.load_scenario(NAME, SHORT)


def fly(env, policy, seed):
    obs, info = env.reset(seed=seed)
    policy.reset(env)
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(env))
        if terminated or truncated:
            return info


def test_asmc_policy_flies_the_trajectory_of_simulate_bit_for_bit(sc):
    r = quadctl.simulate(sc, seed=3)
    env = qe.QuadrotorEnv(sc, action="u", record=True)
    info = fly(env, qe.controller_policy(sc), 3)
    e = env.result()
    assert info["reason"] == r.reason == "mission time reached"
    assert len(e.t) == len(r.t) == 501 and e.t_end == r.t_end
    assert np.array_equal(e.t, r.t)
    assert np.array_equal(e.x, r.x)                      # the true state, every row
    assert np.array_equal(e.measurement, r.measurement)  # the same noise, the same sensor
    assert np.array_equal(e.reference, r.reference)
    # The input of every row but the mission's last (the episode has no action there: the
    # last input is held).
    assert np.array_equal(e.u[:-1], r.u[:-1])
    assert np.array_equal(e.u[-1], r.u[-2])
    for key in ("final_position_error_m", "min_z_m", "rms_error_x_m", "rms_error_y_m",
                "rms_error_z_m", "max_position_error_m", "final_z_m"):
        assert e.metrics[key] == r.metrics[key], key
    assert info["metrics"]["rms_error_z_m"] == r.metrics["rms_error_z_m"]


def test_a_delayed_policy_flies_the_delayed_trajectory_of_simulate_bit_for_bit():
    """With sim.delay_steps = 3 the environment delays the action's u as the engine's loop
    delays a controller's (the hover input before the first one arrives)."""
    sc = quadctl.load_scenario(NAME, {**SHORT, "sim.delay_steps": 3})
    r = quadctl.simulate(sc, seed=3)
    env = qe.QuadrotorEnv(sc, action="u", record=True)
    fly(env, qe.controller_policy(sc), 3)
    e = env.result()
    assert np.array_equal(e.x, r.x) and np.array_equal(e.measurement, r.measurement)
    assert np.array_equal(e.u[:-1], r.u[:-1])
    assert np.array_equal(r.u[:3], np.tile([sc.model.g, 0.0, 0.0, 0.0], (3, 1)))
    assert not np.array_equal(r.x, quadctl.simulate(quadctl.load_scenario(NAME, SHORT),
                                                    seed=3).x)


def test_what_the_environments_cannot_take_is_refused_in_one_line():
    """A delay beyond what the environment holds, and a controller policy whose controller
    outputs a wrench (the env's action is the paper's u)."""
    with pytest.raises(qe.EnvError, match=r"sim.delay_steps = 17: .* at most 16 control"):
        qe.QuadrotorEnv(quadctl.load_scenario(NAME, {**SHORT, "sim.delay_steps": 17}))
    with pytest.raises(qe.EnvError, match="'geometric-wrench' outputs 'wrench'"):
        qe.controller_policy("geometric-wrench")


def test_the_controller_policy_of_a_kind_is_its_defaults(sc):
    env = qe.QuadrotorEnv(sc)
    a = fly(env, qe.controller_policy("asmc"), 5)
    b = fly(env, qe.controller_policy(sc), 5)
    assert a["metrics"] == b["metrics"]
    with pytest.raises(qe.EnvError, match="not a controller kind .*asmc.* nor a scenario"):
        qe.controller_policy("no-such-thing")


RIGID = {"plant.kind": "rigid-body", "plant.preset": "crazyflie", "plant.ground_effect": False,
         "mission.start_attitude_deg": [0.0, 0.0, 0.0]}


@pytest.mark.parametrize("plant", ["paper", "rigid-body"])
def test_vector_env_is_n_single_envs_bit_for_bit_with_next_step_autoreset(plant):
    """70 environments on two threads (two chunks of 35 rows: lane groups of 32 and 3, whose
    rows reach different control steps after their resets) against 70 single environments;
    environments 0 and 40 take violent actions (beyond the bounds: clipped) and diverge."""
    n = 70
    seeds = list(range(11, 11 + n))
    over = {"sim.duration": 0.15}
    if plant == "rigid-body":
        over |= RIGID
    opts = dict(scenario=NAME, overrides=over, action="u" if plant == "paper" else "rotor")
    vec = qe.QuadrotorVectorEnv(n, threads=2, **opts)
    assert vec.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP
    singles = [qe.QuadrotorEnv(**opts) for _ in range(n)]
    obs_v, _ = vec.reset(seed=seeds)
    obs_s = np.stack([e.reset(seed=s)[0] for e, s in zip(singles, seeds)])
    assert np.array_equal(obs_v, obs_s)
    rng = np.random.default_rng(0)
    low, high = vec.single_action_space.low, vec.single_action_space.high
    if plant == "paper":
        hover, spread = np.array([9.81, 0.0, 0.0, 0.0]), np.array([0.5, 2.0, 2.0, 0.5])
    else:
        v = singles[0].action_mode.vehicle
        hover = 2.0 * (v.hover_forces - v.f_low) / (v.f_high - v.f_low) - 1.0
        spread = np.full(4, 0.02)
    done = np.zeros(n, dtype=bool)
    ends = {"terminated": 0, "truncated": 0, "autoreset": 0}
    for _ in range(400):
        # near hover (the mission ends: truncated), except environments 0 and 40, whose
        # violent actions (two entries at the top bound, two at the bottom: for the rigid
        # body, a roll or pitch moment at full thrust) make them diverge (terminated)
        a = hover + rng.normal(0.0, spread, (n, 4))
        for i, pattern in ((0, [1, 1, 0, 0]), (40, [1, 0, 1, 0])):
            a[i] = np.where(pattern, high, low) * rng.uniform(1.0, 1.2, 4)
        o, r, te, tr, info = vec.step(a)
        for i, env in enumerate(singles):
            if done[i]:
                oi, _ = env.reset()
                ri, tei, tri = 0.0, False, False
                ends["autoreset"] += 1
            else:
                oi, ri, tei, tri, infoi = env.step(a[i])
                assert np.array_equal(info["state"][i], infoi["state"])
            assert np.array_equal(o[i], oi) and r[i] == ri and te[i] == tei and tr[i] == tri
        ends["terminated"] += int(te.sum())
        ends["truncated"] += int(tr.sum())
        done = te | tr
    assert min(ends.values()) > 0, ends      # every path was taken
    assert len(set(vec._core.I[:, K.I_K].tolist())) > 1     # rows at different steps
    vec.close()


def test_make_and_make_vec_find_the_registered_id():
    env = gymnasium.make(qe.ENV_ID, scenario=NAME, overrides=SHORT)
    assert isinstance(env.unwrapped, qe.QuadrotorEnv)
    vec = gymnasium.make_vec(qe.ENV_ID, num_envs=3, scenario=NAME, overrides=SHORT)
    assert isinstance(vec, qe.QuadrotorVectorEnv) and vec.num_envs == 3
    vec.close()


def test_gymnasium_finds_the_env_without_importing_quadctl_first():
    code = ("import sys, gymnasium\n"
            "env = gymnasium.make('quadctl.envs:quadctl/Quadrotor-v0', "
            "overrides={'sim.duration': 0.01})\n"
            "assert 'quadctl' in sys.modules\n"
            "print(env.reset(seed=1)[0].shape)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    assert "(18,)" in out.stdout


@pytest.mark.parametrize("action", ["u", "rotor", "ctbr"])
def test_gymnasium_env_checker_passes_for_every_action_mode(action):
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make(qe.ENV_ID, scenario=NAME, action=action, overrides=SHORT)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    # The only warnings: an unbounded observation Box, and a non-normalised action Box for the
    # modes in physical units.
    messages = {re.sub(r"\x1b\[\d+m", "", str(w.message)).replace("WARN: ", "").split(".")[0]
                for w in caught}
    expected = {"A Box observation space minimum value is -infinity",
                "A Box observation space maximum value is infinity"}
    if action != "rotor":
        expected.add("For Box action spaces, we recommend using a symmetric and normalized "
                     "space (range=[-1, 1] or [0, 1])")
    assert messages <= expected, messages - expected


@pytest.mark.parametrize("action", ["u", "rotor"])
def test_out_of_range_actions_are_clipped_to_the_space(sc, action):
    env = qe.QuadrotorEnv(sc, action=action)
    core = env.unwrapped._core
    low, high = core.low, core.high           # (the Box holds them as float32)
    wild = np.array([high[0] * 3 + 1, low[1] * 5 - 1, high[2] + 7, low[3] - 2])
    env.reset(seed=1)
    o1, r1, *_ , i1 = env.step(wild)
    env.reset(seed=1)
    o2, r2, *_, i2 = env.step(np.clip(wild, low, high))
    assert np.array_equal(o1, o2) and r1 == r2 and np.array_equal(i1["state"], i2["state"])
    assert np.array_equal(core.S[0, K.S_A:K.S_A + 4], np.clip(wild, low, high))


def test_rotor_action_at_hover_thrust_hovers_a_rigid_body():
    """A crazyflie started level at rest with every rotor at its hover thrust stays put."""
    env = qe.QuadrotorEnv(NAME, action="rotor", overrides={
        "plant.kind": "rigid-body", "plant.preset": "crazyflie", "plant.ground_effect": False,
        "mission.start_attitude_deg": [0.0, 0.0, 0.0], "sensor.sigma_position": 0.0,
        "sensor.sigma_angle": 0.0, "sim.duration": 0.3})
    v = env.action_mode.vehicle
    lo, hi = v.f_low, v.f_high
    plant = env.scenario.plant
    assert (lo, hi) == plant.thrust_range()
    a = 2.0 * (v.hover_forces - lo) / (hi - lo) - 1.0
    env.reset(seed=0)
    for _ in range(300):
        obs, reward, terminated, truncated, info = env.step(a)
    assert truncated and not terminated
    assert np.abs(info["state"][:3] - np.array(env.scenario.mission.start)).max() < 1e-6
    assert abs(info["effort"]) < 1e-12


def test_ctbr_rate_loop_tracks_a_commanded_body_rate():
    """The P loop alpha = K_p (p_cmd - p): a first-order response, time constant 1 / K_p."""
    env = qe.QuadrotorEnv(NAME, action="ctbr", overrides={
        "mission.start_attitude_deg": [0.0, 0.0, 0.0], "sensor.sigma_position": 0.0,
        "sensor.sigma_angle": 0.0, "sensor.rates": "true", "plant.ground_effect": False,
        "sim.duration": 0.5}, rate_gain=20.0)
    env.reset(seed=0)
    for _ in range(200):                        # 0.2 s = 4 time constants
        obs, *_ = env.step([9.81, 0.5, 0.0, 0.0])
    p = env.measurement[21]
    assert p == pytest.approx(0.5 * (1 - math.exp(-20 * 0.2)), rel=2e-2)


def test_seeds_reproduce_episodes_and_random_starts(sc):
    env = qe.QuadrotorEnv(sc)
    hover = np.array([9.81, 0.0, 0.0, 0.0])

    def run(**kw):
        obs, info = env.reset(**kw)
        out = [obs]
        for _ in range(20):
            out.append(env.step(hover)[0])
        return np.stack(out), info

    a, ia = run(seed=4)
    # Without wind a row makes no wind Generator (0.7.8): none is kept, no address is set.
    assert env._core.wind_rngs == [None] and not env._core.I[:, qe.kernel.I_WRNG:].any()
    b, ib = run(seed=4)
    c, _ = run(seed=5)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert ia["seed"] == 4
    # Unseeded resets continue a reproducible sequence of episode seeds.
    env.reset(seed=9)
    s1 = [env.reset()[1]["seed"] for _ in range(3)]
    env.reset(seed=9)
    s2 = [env.reset()[1]["seed"] for _ in range(3)]
    assert s1 == s2 and len(set(s1)) == 3
    # Random starts: within the bounds, reproducible, the same noise as the plain start.
    opts = {"position": 0.5, "attitude_deg": [5.0, 5.0, 0.0], "rates": 0.1}
    env.reset(seed=4, options=opts)
    x0 = env.initial_state
    nominal = sc.mission.initial_state()
    assert 0 < np.abs(x0[0:3] - nominal[0:3]).max() <= 0.5
    assert np.abs(x0[3:5] - nominal[3:5]).max() <= math.radians(5.0)
    assert x0[5] == nominal[5] and np.all(x0[6:9] == 0.0)
    env.reset(seed=4, options=opts)
    assert np.array_equal(env.initial_state, x0)
    # the noise of seed 4 is that of simulate's run with seed 4, whatever the start
    noise = quadctl.simulate(sc, seed=4).measurement[0, :3] - nominal[:3]
    assert np.allclose(env.measurement[:3] - x0[:3], noise, rtol=0, atol=1e-12)


def test_bad_input_gets_one_clear_error_and_the_env_stays_usable(sc):
    with pytest.raises(quadctl.ScenarioError, match="no-such-scenario"):
        qe.QuadrotorEnv("no-such-scenario")
    with pytest.raises(qe.EnvError, match="unknown action mode 'rpm'; allowed: u, rotor, ctbr"):
        qe.QuadrotorEnv(sc, action="rpm")
    with pytest.raises(qe.EnvError, match="unknown option 'reward_pos'.*reward_position"):
        qe.QuadrotorEnv(sc, reward_pos=1.0)
    with pytest.raises(qe.EnvError, match="unknown option 'rate_gain'.*allowed.*u_bounds"):
        qe.QuadrotorEnv(sc, action="u", rate_gain=1.0)
    env = qe.QuadrotorEnv(sc)
    ref = qe.QuadrotorEnv(sc)
    with pytest.raises(qe.EnvError, match="call reset"):
        env.step([9.81, 0, 0, 0])
    env.reset(seed=2)
    ref.reset(seed=2)
    bad = [([1.0, 2.0], r"shape \(2,\); expected \(4,\).*4 finite numbers in \[0, -1000"),
           ([[9.81, 0, 0, 0]], r"shape \(1, 4\)"),
           ([9.81, np.nan, 0, 0], "not finite; expected 4 finite numbers"),
           ([np.inf, 0, 0, 0], "not finite"),
           (["a", "b", "c", "d"], "dtype <U1; expected numbers")]
    for action, msg in bad:
        with pytest.raises(qe.EnvError, match=msg):
            env.step(action)
    with pytest.raises(qe.EnvError, match="unknown reset option 'pos'; allowed: position"):
        env.reset(options={"pos": 1.0})
    with pytest.raises(qe.EnvError, match="attitude_deg .* below 90 deg"):
        env.reset(options={"attitude_deg": 70.0})
    with pytest.raises(qe.EnvError, match="seed = -1"):
        env.reset(seed=-1)
    # nothing was stepped or reset: the next step is that of an environment without errors
    env.reset(seed=2)
    a = env.step([9.81, 1.0, 0.0, 0.0])
    b = ref.step([9.81, 1.0, 0.0, 0.0])
    assert np.array_equal(a[0], b[0]) and a[1] == b[1]
    vec = qe.QuadrotorVectorEnv(2, scenario=sc, threads=1)
    vec.reset(seed=0)
    with pytest.raises(qe.EnvError, match="action of environment 1: .* not finite"):
        vec.step(np.array([[9.81, 0, 0, 0], [np.nan, 0, 0, 0]]))
    with pytest.raises(qe.EnvError, match=r"shape \(4,\); expected \(2, 4\)"):
        vec.step(np.zeros(4))
    assert vec.step(np.tile([9.81, 0, 0, 0], (2, 1)))[0].shape == (2, 18)
    # a partial reset (Gymnasium's reset_mask) starts environment 1 only
    obs, info = vec.reset(seed=[None, 42], options={"reset_mask": np.array([False, True])})
    assert list(info["seed"]) == [0, 42] and info["t"][0] > 0 and info["t"][1] == 0
    with pytest.raises(qe.EnvError, match="reset_mask"):
        vec.reset(options={"reset_mask": np.array([False, False])})


def test_a_recorded_episode_is_a_run_that_animate_plays(sc, tmp_path):
    from quadctl.plotting.animate import animate, load_run

    env = qe.QuadrotorEnv(sc, action="rotor", record=True)
    env.reset(seed=0)
    terminated = truncated = False
    while not (terminated or truncated):
        _, _, terminated, truncated, _ = env.step(np.zeros(4))   # every rotor at m g / 4
    run_dir = env.save(tmp_path / "episode")
    header = (run_dir / "timeseries.csv").read_text().splitlines()[0].split(",")
    sim_header = list(quadctl.simulate(sc, seed=0).columns())
    # t, state, reference, measurement, u, u_real, F, g_r: simulate's columns less the
    # controller's internals
    assert header == sim_header[:45]
    run = load_run(run_dir)
    assert len(run.t) == 501 and run.status == "completed"
    gif = animate(run_dir, tmp_path / "flight.gif", frames=3, dpi=40)
    assert gif.stat().st_size > 0


def test_a_users_controller_flies_the_env_as_simulate_flies_it():
    """The example controller of examples/controllers (a user's file) as a policy."""
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / "controllers" / "pd_hover.toml"
    sc = quadctl.load_scenario(path, {"sim.duration": 0.3})
    r = quadctl.simulate(sc, seed=1)
    env = qe.QuadrotorEnv(sc, record=True)
    fly(env, qe.controller_policy(sc), 1)
    e = env.result()
    assert np.array_equal(e.x, r.x) and np.array_equal(e.u[:-1], r.u[:-1])


class DeltaU(qe.ActionMode):
    """A user's action mode: the paper's input about hover, u = (g, 0, 0, 0) + a."""

    name = "test-delta-u"
    options = {}

    def bounds(self):
        b = np.array([5.0, 50.0, 50.0, 5.0])
        return -b, b

    def params(self):
        p = np.zeros(K.N_ACT_PARAMS)
        p[0] = self.vehicle.g
        return p

    def to_input(a, ap, y, r, s, T, u):
        u[0] = ap[0] + a[0]
        u[1] = a[1]
        u[2] = a[2]
        u[3] = a[3]


def test_a_users_action_mode_is_reached_as_ours_are(sc):
    qe.register_action_mode(DeltaU)
    assert "test-delta-u" in qe.action_modes()
    mine = qe.QuadrotorEnv(sc, action="test-delta-u")
    ours = qe.QuadrotorEnv(sc, action="u")
    mine.reset(seed=6)
    ours.reset(seed=6)
    for a in ([0.0, 0.0, 0.0, 0.0], [1.0, -3.0, 2.0, 0.5], [9.0, 80.0, 0.0, 0.0]):
        a = np.asarray(a)
        m = mine.step(a)
        o = ours.step(np.array([9.81, 0.0, 0.0, 0.0]) + np.clip(a, -mine.action_space.high,
                                                                 mine.action_space.high))
        assert np.array_equal(m[0], o[0]) and m[1] == o[1]
