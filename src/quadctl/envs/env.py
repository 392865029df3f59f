"""`QuadrotorEnv`: a Gymnasium environment on quadctl's compiled engine.

One environment step is one control period of the scenario, exactly what the engine's loop does
after its controller (`quadctl.envs.kernel`): the action becomes the paper's input u, then the
wind, the plant's actuator chain, the plant over the period, and the next row's termination
check, reference and measurement. The loop state lives in arrays of `_Core`, shared by the
single and the vectorised environment (`quadctl.envs.vector`): a single environment is a core of
one row, so that both run the same compiled code on the same numbers.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from quadctl.envs import kernel as K
from quadctl.envs.actions import EnvError, action_mode_class, vehicle_of
from quadctl.sim import kernel as SK

ENV_ID = "quadctl/Quadrotor-v0"

# Reward weights and envelope: the keyword options of the environments, with their defaults.
REWARD_OPTIONS = {
    "reward_position": 1.0,      # x |p - p_d|^2 [1/m^2]
    "reward_velocity": 0.1,      # x |v - v_d|^2 [s^2/m^2]
    "reward_yaw": 0.1,           # x wrap(psi - psi_d)^2 [1/rad^2]
    "reward_rates": 0.01,        # x (dphi^2 + dtheta^2 + (dpsi - dpsi_d)^2) [s^2/rad^2]
    "reward_effort": 0.01,       # x sum ((F_i - F_hover,i) / (m g / 4))^2
    "reward_alive": 0.0,         # added on every step that does not terminate
    "envelope_position": 1.0,    # safety envelope: |p - p_d| <= this [m]
    "envelope_tilt_deg": 60.0,   # and max(|phi|, |theta|) <= this [deg]
    "envelope_penalty": 1.0,     # subtracted on every step that ends outside it
    "termination_penalty": 0.0,  # the reward of a step that the engine's rules terminate
}
START_OPTIONS = {
    "position": "m: the start position offset on x, y, z is uniform in [-b, b]",
    "attitude_deg": "deg: offsets of phi, theta, psi",
    "velocity": "m/s: offsets of the start velocity",
    "rates": "rad/s: offsets of the start Euler rates",
}
OBSERVATION_NAMES = (
    "ex_m", "ey_m", "ez_m", "phi_m", "theta_m", "epsi_m", "edx_m", "edy_m", "edz_m", "dphi_m",
    "dtheta_m", "edpsi_m", "dx_d", "dy_d", "dz_d", "ddx_d", "ddy_d", "ddz_d",
)
_SEED_SPAN = 2 ** 63 - 1
DONE_UNSTARTED = 3      # I_DONE of a row whose first episode has not been started


def _load(scenario, overrides):
    from quadctl.experiments.loader import load_scenario
    from quadctl.experiments.schema import Scenario

    if isinstance(scenario, Scenario) and not overrides:
        return scenario
    return load_scenario(scenario, overrides)


def _number(key, value, *, lo=None, hi=None, strict_lo=False):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise EnvError(f"{key} = {value!r}: expected a number")
    v = float(value)
    if not math.isfinite(v):
        raise EnvError(f"{key} = {value!r}: must be finite")
    if lo is not None and (v <= lo if strict_lo else v < lo):
        raise EnvError(f"{key} = {value!r}: must be {'>' if strict_lo else '>='} {lo:g}")
    if hi is not None and v > hi:
        raise EnvError(f"{key} = {value!r}: must be <= {hi:g}")
    return v


def _fast(dispatcher, args):
    """The compiled entry point of `dispatcher` for these argument types (compiled, or loaded
    from the disk cache, by one call that must do nothing). The dispatcher resolves the types
    of its arguments at every call, ~11 us for the kernel keys' literal strings; the entry
    point unboxes them only (< 1 us)."""
    dispatcher(*args)
    sig = tuple(dispatcher.typeof_pyval(a) for a in args)
    cres = dispatcher.overloads.get(sig)
    return cres.entry_point if cres is not None else dispatcher


class _Core:
    """The loop state of n environments of one scenario, and the compiled calls on it."""

    def __init__(self, scenario, n: int, *, action: str = "u", record: bool = False,
                 overrides=None, reset_options=None, **options):
        from quadctl.sim.engine import kernel_inputs

        sc = _load(scenario, overrides)
        mode_cls = action_mode_class(action)
        allowed = list(REWARD_OPTIONS) + list(mode_cls.options)
        unknown = [k for k in options if k not in allowed]
        if unknown:
            raise EnvError(f"unknown option {unknown[0]!r} for QuadrotorEnv(action={action!r}); "
                           f"allowed: action, overrides, record, reset_options, "
                           f"{', '.join(allowed)}")
        reward = {k: _number(k, options.get(k, d)) for k, d in REWARD_OPTIONS.items()}
        for k in ("envelope_position", "envelope_tilt_deg"):
            _number(k, reward[k], lo=0.0, strict_lo=True)
        self.scenario = sc
        self.n = int(n)
        self.action = action
        self.ki = ki = kernel_inputs(sc)
        self.plant_key = ki.plant_key
        self.n_state = len(ki.x0)
        if self.n_state > K.N_X_MAX:
            raise EnvError(f"plant kind {sc.plant.kind!r}: state of {self.n_state} floats; the "
                           f"environments hold at most {K.N_X_MAX}")
        self.vehicle = vehicle_of(sc)
        self.mode = mode_cls(self.vehicle, **{k: v for k, v in options.items()
                                              if k in mode_cls.options})
        self.act_key = type(self.mode).kernel_key()
        low, high = (np.asarray(b, dtype=float).reshape(4) for b in self.mode.bounds())
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(low < high)):
            raise EnvError(f"action {action!r}: bounds {low.tolist()} .. {high.tolist()} must be "
                           "finite with low < high")
        self.low, self.high = low, high
        self.T = sc.sim.control_period
        self.n_ctrl = ki.n_ctrl
        # The engine's settings, for a loop without a controller: no internals, no g_r_hat,
        # and the measurement completed with R and the body rates (controller policies, ctbr).
        sp = ki.sim_p.copy()
        sp[SK.SP_NINT] = 0
        sp[SK.SP_GR] = -1.0
        sp[SK.SP_FULL] = 1.0
        # A computation delay (sim.delay_steps) delays the action mode's u; before the first
        # action arrives the actuators receive the hover input of the controller's model.
        if sc.sim.delay_steps > K.N_DELAY_MAX:
            raise EnvError(f"sim.delay_steps = {sc.sim.delay_steps}: the environments hold a "
                           f"computation delay of at most {K.N_DELAY_MAX} control periods")
        sp[SK.SP_HOLD:SK.SP_HOLD + 4] = (sc.model.g, 0.0, 0.0, 0.0)
        self.sim_p = sp
        ep = np.zeros(K.N_ENV_PARAMS)
        ep[K.EP_PSI_D] = ki.psi_d
        ep[K.EP_W_POS] = reward["reward_position"]
        ep[K.EP_W_VEL] = reward["reward_velocity"]
        ep[K.EP_W_YAW] = reward["reward_yaw"]
        ep[K.EP_W_RATE] = reward["reward_rates"]
        ep[K.EP_W_EFF] = reward["reward_effort"]
        ep[K.EP_ALIVE] = reward["reward_alive"]
        ep[K.EP_ENV_POS] = reward["envelope_position"]
        ep[K.EP_ENV_TILT] = math.radians(reward["envelope_tilt_deg"])
        ep[K.EP_ENV_PEN] = reward["envelope_penalty"]
        ep[K.EP_TERM_PEN] = reward["termination_penalty"]
        v = self.vehicle
        ep[K.EP_FREF] = v.mass * v.g / 4.0
        ep[K.EP_LOW:K.EP_LOW + 4] = low
        ep[K.EP_HIGH:K.EP_HIGH + 4] = high
        ep[K.EP_MIX:K.EP_MIX + 16] = v.mix.ravel()
        ep[K.EP_FHOVER:K.EP_FHOVER + 4] = v.hover_forces
        self.ep = ep
        self.reward = reward
        ap = np.zeros(K.N_ACT_PARAMS)
        p = np.asarray(self.mode.params(), dtype=float).ravel()
        if p.size > K.N_ACT_PARAMS:
            raise EnvError(f"action {action!r}: {p.size} parameters; at most {K.N_ACT_PARAMS}")
        ap[:p.size] = p
        self.ap = ap
        self.x0_nominal = sc.mission.initial_state()
        self.start_default = np.zeros(12)
        self.start_default = self.start_bounds(reset_options or {}, allow_mask=False)[0]
        self.S = np.zeros((n, K.N_S))
        self.I = np.zeros((n, K.N_I), dtype=np.int64)
        self.A = np.zeros((n, 4))
        self.O = np.zeros((n, K.N_OBS), dtype=np.float32)
        self.X0 = np.zeros((n, self.n_state))
        self.x0 = np.tile(self.x0_nominal, (n, 1))
        self.seeds = np.zeros(n, dtype=np.int64)
        self.record = bool(record)
        width = K.record_width(ki.n_extra)
        self.rec = np.zeros((self.n_ctrl + 1 if record else 1, width))
        self.rngs: list = [None] * n
        self.wind_rngs: list = [None] * n
        self.started = np.zeros(n, dtype=bool)
        self._plant_args = (ki.plant_p, ki.waypoints, ki.knots, ki.sensor_p, ki.wind_p, self.sim_p,
                            ep)
        self._reset = _fast(K.env_reset, (self.plant_key, 0, 0, self.X0, self.S, self.I,
                                          *self._plant_args, self.O))
        self._step = _fast(K.env_step, self.step_args(0, 0))
        self.args1 = self.step_args(0, 1)
        self.I[:, K.I_DONE] = DONE_UNSTARTED
        self.seed0 = 0

    # -- the compiled calls
    def step_args(self, lo, hi):
        return (self.plant_key, self.act_key, lo, hi, self.A, self.S, self.I, *self._plant_args,
                self.ap, self.O, self.rec, self.record)

    def step_rows(self, lo: int, hi: int) -> int:
        return self._step(self.plant_key, self.act_key, lo, hi, self.A, self.S, self.I,
                          *self._plant_args, self.ap, self.O, self.rec, self.record)

    # -- starting episodes
    def start_bounds(self, options, *, allow_mask):
        """(bounds (12,), reset_mask or None) of reset options, checked."""
        if options is None:
            return self.start_default, None
        if not isinstance(options, dict):
            raise EnvError(f"options = {options!r}: expected a dict with keys "
                           f"{', '.join(START_OPTIONS)}")
        allowed = list(START_OPTIONS) + (["reset_mask"] if allow_mask else [])
        for key in options:
            if key not in allowed:
                raise EnvError(f"unknown reset option {key!r}; allowed: {', '.join(allowed)}")
        if not any(k in options for k in START_OPTIONS):
            b = self.start_default
        else:
            b = np.zeros(12)
            for j, key in enumerate(START_OPTIONS):
                if key not in options:
                    continue
                v = options[key]
                try:
                    arr = np.broadcast_to(np.asarray(v, dtype=float), (3,))
                except (TypeError, ValueError):
                    raise EnvError(f"reset option {key} = {v!r}: expected a number or 3 numbers "
                                   f"({START_OPTIONS[key]})") from None
                if not (np.all(np.isfinite(arr)) and np.all(arr >= 0)):
                    raise EnvError(f"reset option {key} = {v!r}: finite numbers >= 0 "
                                   f"({START_OPTIONS[key]})")
                b[3 * j:3 * j + 3] = np.radians(arr) if key == "attitude_deg" else arr
            tilt0 = float(np.max(np.abs(self.x0_nominal[3:5])))
            if tilt0 + max(b[3], b[4]) >= 0.5 * math.pi:
                raise EnvError(
                    f"reset option attitude_deg = {options.get('attitude_deg')!r}: the start "
                    f"tilt of {math.degrees(tilt0):g} deg plus the offset must stay below 90 deg "
                    f"(at most {90 - math.degrees(tilt0):g} deg)")
            limit = self.sim_p[SK.SP_POSLIM]
            if float(np.linalg.norm(b[0:3])) >= limit:
                raise EnvError(f"reset option position = {options.get('position')!r}: the offset "
                               f"must stay within sim.position_error_limit = {limit:g} m")
        return b, options.get("reset_mask") if allow_mask else None

    def prepare(self, i: int, seed: int, bounds) -> None:
        """Row i's generators (seed semantics of `quadctl.simulate`) and start state."""
        from quadctl.sim.engine import wind_generator

        seed = int(seed)
        rng = np.random.default_rng(seed)
        # The wind's Generator only when there is wind (making one and reading its addresses
        # cost ~30 us, half of a row's start: benchmarks/env_reset_ab.py, 0.7.8); without, its
        # addresses stay zero and are never read (`kernel.draw_wind`, `env_reset` check the
        # scenario's wind first).
        wind = wind_generator(seed) if self.sim_p[SK.SP_WIND] != 0.0 else None
        x0 = self.x0_nominal
        if np.any(bounds):
            offsets = np.random.default_rng(
                np.random.SeedSequence(seed, spawn_key=(2,))).uniform(-1.0, 1.0, 12)
            x0 = x0 + offsets * bounds
        self.rngs[i] = rng
        self.wind_rngs[i] = wind
        self.I[i, K.I_RNG:K.I_RNG + 5] = K.generator_pointers(rng)
        self.I[i, K.I_WRNG:K.I_WRNG + 5] = 0 if wind is None else K.generator_pointers(wind)
        self.x0[i] = x0
        self.X0[i] = self.scenario.plant.initial_state(x0)
        self.seeds[i] = seed
        if i == 0:
            self.seed0 = seed

    def reset_rows(self, mask=None) -> None:
        """Start the episodes of the rows in `mask` (all rows if None), prepared before."""
        if mask is None:
            self.I[:, K.I_SKIP] = 0
        else:
            self.I[:, K.I_SKIP] = ~mask
        try:
            bad = self._reset(self.plant_key, 0, self.n, self.X0, self.S, self.I,
                              *self._plant_args, self.O)
        finally:
            self.I[:, K.I_SKIP] = 0
        if bad:
            raise EnvError(f"the start state is outside the engine's rules: "
                           f"{SK.REASONS[int(bad)]}")
        self.started[mask if mask is not None else slice(None)] = True
        if self.record:
            self.rec[:] = 0.0

    # -- reading rows
    def t(self, i: int) -> float:
        return int(self.I[i, K.I_K]) * self.T

    def summary(self, i: int) -> dict:
        from quadctl.analysis.metrics import summary_metrics

        s = self.S[i]
        return summary_metrics(s[K.S_M:K.S_M + SK.N_METRICS], self.agent_controller(),
                               s[K.S_FX:K.S_FX + 12], s[K.S_FU:K.S_FU + 4],
                               s[K.S_FI:K.S_FI + 1])

    def agent_controller(self):
        from quadctl.envs.result import AgentController

        return AgentController(action=self.action)

    def check_action(self, a, shape):
        if a.shape != shape:
            raise EnvError(f"action of shape {a.shape}; expected {shape} for action "
                           f"{self.action!r}: {self.describe_space()}")
        if a.dtype.kind not in "biuf":
            raise EnvError(f"action of dtype {a.dtype}; expected numbers ({self.describe_space()})")

    def describe_space(self) -> str:
        lo = ", ".join(f"{v:g}" for v in self.low)
        hi = ", ".join(f"{v:g}" for v in self.high)
        return f"4 finite numbers in [{lo}] .. [{hi}] (out-of-range values are clipped)"

    def spaces(self):
        action = spaces.Box(self.low.astype(np.float32), self.high.astype(np.float32),
                            dtype=np.float32)
        obs = spaces.Box(-np.inf, np.inf, shape=(K.N_OBS,), dtype=np.float32)
        return action, obs


class QuadrotorEnv(gymnasium.Env):
    """A quadrotor of any quadctl scenario as a Gymnasium environment (``quadctl/Quadrotor-v0``).

    The scenario gives the plant and vehicle, sensor noise, wind, the mission (the reference to
    track) and the control rate; one step is one control period. The agent takes the place of
    the scenario's controller (which is not used).

    Parameters
    ----------
    scenario : str or Scenario
        A named scenario, a TOML path or a `Scenario` (default "paper-asmc-noise").
    action : str
        "u", "rotor" or "ctbr" (`quadctl.envs.actions`, docs/envs.md), or a registered mode.
    overrides : dict, optional
        Scenario overrides (dotted keys, as `quadctl.load_scenario`), e.g.
        ``{"sim.duration": 5.0}``.
    record : bool
        Keep the episode's rows (`result`, `save`: the timeseries.csv of `quadctl simulate`).
    reset_options : dict, optional
        Default options of every `reset` (the start randomisation, see `reset`).
    **options
        Reward weights and envelope (`REWARD_OPTIONS`, with their defaults), and the action
        mode's options (e.g. ``rate_gain`` for "ctbr"). An unknown key is an error.

    Spaces
    ------
    action_space : Box(4,), float32
        The action mode's bounds; out-of-range actions are clipped, a non-finite action or one
        of another shape is refused (`EnvError`, nothing is stepped).
    observation_space : Box(18,), float32
        The measurement as the controllers see it (noisy position and angles, the sensor's rate
        estimates) minus the reference, then the reference's velocity and acceleration:
        [x_m - x_d, y_m - y_d, z_m - z_d, phi_m, theta_m, wrap(psi_m - psi_d),
        dx_m - dx_d, dy_m - dy_d, dz_m - dz_d, dphi_m, dtheta_m, dpsi_m - dpsi_d,
        dx_d, dy_d, dz_d, ddx_d, ddy_d, ddz_d] (`OBSERVATION_NAMES`; SI units, rad).

    Reward
    ------
    Per step, at the row reached (true state, reference at that time) and for the input applied:
    ``reward_alive - reward_position |p - p_d|^2 - reward_velocity |v - v_d|^2 - reward_yaw
    wrap(psi - psi_d)^2 - reward_rates (dphi^2 + dtheta^2 + (dpsi - dpsi_d)^2) - reward_effort
    sum_i ((F_i - F_hover,i) / (m g / 4))^2 - envelope_penalty [outside the envelope]``;
    a step that terminates has reward ``-termination_penalty``.

    Episode end
    -----------
    terminated: the engine's divergence rules (non-finite state, |phi| or |theta| at 90 deg,
    position error over ``sim.position_error_limit``, non-finite input); truncated: the
    mission's end (``sim.duration`` or the mission's legs and hold). ``info["reason"]`` says
    which (`quadctl.sim.kernel.REASONS`).

    Info
    ----
    ``t`` (time of the row reached [s]), ``state`` (the paper's 12 true states), ``plant_state``
    (the plant's own state: 17 floats for a rigid body), ``position_error_m``, ``effort``,
    ``outside_envelope``, ``seed`` (the episode's seed); at the episode's end also ``reason``
    and ``metrics`` (the summary metrics of `quadctl.simulate`'s summary.json for the episode).
    """

    metadata = {"render_modes": [], "render_fps": 30}

    def __init__(self, scenario="paper-asmc-noise", *, action: str = "u", overrides=None,
                 record: bool = False, reset_options=None, **options):
        self._core = _Core(scenario, 1, action=action, record=record, overrides=overrides,
                           reset_options=reset_options, **options)
        self.action_space, self.observation_space = self._core.spaces()
        self.scenario = self._core.scenario
        self.control_period = self._core.T

    # -- the Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode.

        With ``seed``, the episode's measurement noise and wind are those of
        ``quadctl.simulate(scenario, seed)`` (``np.random.default_rng(seed)`` and
        `quadctl.sim.engine.wind_generator`); without, the seed is drawn from the environment's
        generator (seeded by the last seeded reset), so a sequence of resets is reproducible.
        ``options`` randomise the start around the mission's start state (keys
        `START_OPTIONS`: position [m], attitude_deg [deg], velocity [m/s], rates [rad/s], each a
        bound b or 3 bounds: uniform offsets in [-b, b], drawn from a stream of the episode's
        seed of its own, ``SeedSequence(seed, spawn_key=(2,))``).
        """
        core = self._core
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
                raise EnvError(f"seed = {seed!r}: expected a non-negative integer")
        bounds, _ = core.start_bounds(options, allow_mask=False)
        super().reset(seed=None if seed is None else int(seed))
        episode_seed = int(seed) if seed is not None else int(
            self.np_random.integers(0, _SEED_SPAN))
        core.prepare(0, episode_seed, bounds)
        core.reset_rows()
        return core.O[0].copy(), self._info(False)

    def step(self, action):
        """One control period with `action` (clipped to the action space): returns
        (observation, reward, terminated, truncated, info) as the class docstring says. A
        non-finite action or one of another shape raises `EnvError` and steps nothing."""
        core = self._core
        I0 = core.I[0]
        if I0[K.I_DONE]:
            raise EnvError("call reset() before step()" if I0[K.I_DONE] == DONE_UNSTARTED
                           else "the episode has ended (terminated or truncated): call reset()")
        a = np.asarray(action)
        if a.shape != (4,) or a.dtype.kind not in "biuf":
            core.check_action(a, (4,))
        core.A[0] = a
        if core._step(*core.args1) < 0:
            raise EnvError(f"action {a.tolist()}: not finite; expected "
                           f"{core.describe_space()}")
        done = int(I0[K.I_DONE])
        # one copy of the row: the info's arrays are views of it (new at every call)
        row = core.S[0].copy()
        info = {
            "t": I0[K.I_K] * core.T,
            "state": row[K.S_C:K.S_C + 12],
            "plant_state": row[K.S_X:K.S_X + core.n_state],
            "position_error_m": row[K.S_PERR],
            "effort": row[K.S_EFF],
            "outside_envelope": row[K.S_OUT] != 0.0,
            "seed": core.seed0,
        }
        if done:
            info["reason"] = SK.REASONS[int(I0[K.I_STATUS])]
            info["metrics"] = core.summary(0)
        return (core.O[0].copy(), float(row[K.S_REW]), done == K.DONE_TERMINATED,
                done == K.DONE_TRUNCATED, info)

    def _info(self, ended: bool) -> dict:
        core = self._core
        s = core.S[0]
        info = {
            "t": core.t(0),
            "state": s[K.S_C:K.S_C + 12].copy(),
            "plant_state": s[K.S_X:K.S_X + core.n_state].copy(),
            "position_error_m": float(s[K.S_PERR]),
            "effort": float(s[K.S_EFF]),
            "outside_envelope": bool(s[K.S_OUT] != 0.0),
            "seed": int(core.seeds[0]),
        }
        if ended:
            info["reason"] = SK.REASONS[int(core.I[0, K.I_STATUS])]
            info["metrics"] = core.summary(0)
        return info

    # -- what a controller policy (and a user) reads
    @property
    def t(self) -> float:
        """Time of the current row [s]."""
        return self._core.t(0)

    @property
    def measurement(self) -> np.ndarray:
        """The current measurement as the controllers see it (`quadctl.control.Y_*`, 24
        floats; a read-only view of the environment's row: copy it to keep it)."""
        v = self._core.S[0, K.S_Y:K.S_Y + SK.N_Y]
        v.flags.writeable = False
        return v

    @property
    def reference(self) -> np.ndarray:
        """The current reference (`quadctl.control.R_*`, 18 floats; a read-only view)."""
        v = self._core.S[0, K.S_R:K.S_R + SK.N_REF]
        v.flags.writeable = False
        return v

    @property
    def state(self) -> np.ndarray:
        """The paper's 12 true states of the current row (a copy)."""
        return self._core.S[0, K.S_C:K.S_C + 12].copy()

    @property
    def initial_state(self) -> np.ndarray:
        """The paper's 12-state the episode started from (a copy)."""
        return self._core.x0[0].copy()

    @property
    def action_mode(self):
        """The action mode object (`quadctl.envs.actions.ActionMode`)."""
        return self._core.mode

    def metrics(self) -> dict:
        """The episode's summary metrics so far (the keys of summary.json's ``metrics``)."""
        return self._core.summary(0)

    def result(self):
        """The episode as a `quadctl.Result` (needs ``record=True``): the same columns, status,
        reason and metrics as `quadctl.simulate`, so that ``result().save(dir)`` writes a run
        that ``quadctl animate dir`` plays. The controller is named "agent"."""
        from quadctl.envs.result import episode_result

        if not self._core.record:
            raise EnvError("result() needs QuadrotorEnv(..., record=True)")
        return episode_result(self._core)

    def save(self, directory, **kwargs):
        """``result().save(directory, **kwargs)``: timeseries.csv, summary.json, scenario.json."""
        return self.result().save(directory, **kwargs)

