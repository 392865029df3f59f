"""The compiled step of the Gymnasium environments: the engine's loop, cut at the controller.

`quadctl.sim.kernel._mission` runs, for each control step k: `observe` (termination check,
reference, noise, measurement) -> the controller -> `draw_wind` -> `apply` (actuator chain,
record, metrics) -> `advance` (n_sub plant steps). An environment's step is one pass of that
loop with the controller replaced by the agent's action:

    action -> clip to the action space -> the action mode's `to_input` (u1..u4 of eq. (4) in
    the controller model's normalisation) -> the computation delay, if any (`delay_command`)
    -> draw_wind(k) -> apply(k) -> advance(k) -> k + 1 -> observe(k + 1) -> observation, reward

composed from the very helpers the engine's loop is built from (inlined here as there), so that
the same inputs give the same trajectory bit for bit. `env_reset` is the loop's preamble
(`metrics_init`, `wind_init`, the plant's initial state) and `observe(0)`.

For a plant whose `env_lanes` is set (the rigid body), the plants of up to `ENV_GROUP` rows
are advanced together, as the batch engine advances a lane group
(`quadctl.sim.lanes.advance_period_lanes`: the plant's `advance_lanes`, SIMD code, and `advance`
for a lane whose new state is not finite; the same bits as `advance`): `env_step` takes the
running rows through the action and `apply` one by one until it has a group, then their plants
over the period in lanes, then each row's `observe` and reward (0.7.3). Each row draws from its
own generators, so the order of the rows' stages changes no number. The paper's plant goes row
by row (a group of one): its RK4 is too light for a group to pay (`Plant.env_lanes`). Only the
loop a plant takes is compiled (`_plants_of_rows`, 0.7.5).

All the loop state of N environments lives in arrays owned by the Python object: one float64
row per environment in `S` (layout ``S_*``: the plant state, the paper's 12-state, measurement,
reference, sensor state, input, command, noise sample, metrics, wind state, action state, reward
terms, the queue of a computation delay) and one int64 row in `I` (``I_*``: step index, status,
the pointers of its two random generators). `env_step(lo, hi, ...)` advances rows lo..hi-1 in
one call, with the GIL released, so that threads can step disjoint ranges side by side
(`quadctl.envs.vector`). The step is specialised at compile time on the plant's and the action
mode's kernel keys (string literals), as the engine's loop is on the plant's and the
controller's.

The numpy Generators of the environments (measurement noise, wind) are handed to the compiled
code by address (`generator_pointers`, rebuilt by `_generator`): numba's own Generator methods
then draw from numpy's bit generator state in place, exactly as when a Generator object is
passed (bit for bit the stream of ``np.random.default_rng(seed)``), without unboxing N Python
objects per call. The Python side keeps each Generator alive while its pointers are in `I`.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic, overload
from numba.np.random.generator_core import _bit_gen_type

from quadctl._jit import ERROR_MODEL, LANES, borrow, flat, hot
from quadctl.control.interface import N_Y, R_ACC, R_DPSI, R_PSI, R_VEL, Y_EULER, Y_EULER_RATES
from quadctl.plant.interface import plant_config, plant_env_lanes, plant_state
from quadctl.reference.smoothstep import N_REF
from quadctl.sensors.estimation import N_MEAS, N_SENSOR_STATE
from quadctl.sim.kernel import (
    M_T_END, N_METRICS, SP_DELAY, SP_NCTRL, SP_NSUB, SP_DT, SP_WIND, STATUS_COMPLETED, advance,
    apply, controller_step, delay_command, delay_init, draw_wind, metrics_init, observe,
)
from quadctl.sim.lanes import N_F, advance_period_lanes
from quadctl.wind.models import N_WIND_STATE, wind_init

# --- layout of a row of S (float64) ----------------------------------------------------------
N_X_MAX = 32          # room for the plant's state (its `n_state`)
N_ACT_STATE = 8       # an action mode's state (the ctbr rate loop's integrators)
N_OBS = 18            # observation length (see `write_observation`)
N_DELAY_MAX = 16      # the longest computation delay (sim.delay_steps) the environments hold

_layout = {}


def _block(name, size):
    _layout[name] = (sum(s for _, s in _layout.values()), size)
    return _layout[name][0]


S_X = _block("x", N_X_MAX)             # the plant's state
S_C = _block("c", 12)                  # the paper's 12-state of the current row (true)
S_Y = _block("y", N_Y)                 # measurement as the controllers see it (Y_* layout)
S_R = _block("r", N_REF)               # reference of the current row (R_* layout)
S_SENS = _block("sens", N_SENSOR_STATE)
S_U = _block("u", 4)                   # input of the last applied row (as realised)
S_CMD = _block("cmd", 4)               # the plant's command
S_E = _block("e", 6)                   # the last noise sample
S_M = _block("m", N_METRICS)           # the kernel's online metrics
S_W = _block("w", N_WIND_STATE)        # wind filter state
S_AS = _block("as", N_ACT_STATE)       # action mode state
S_A = _block("a", 4)                   # the last action, clipped to the action space
S_FX = _block("fx", 12)                # final row (as the kernel's final_x, final_u, ...)
S_FU = _block("fu", 4)
S_FI = _block("fi", 1)
S_REW = _block("rew", 1)               # reward of the last step
S_PERR = _block("perr", 1)             # |p - p_d| of the true state at the current row [m]
S_EFF = _block("eff", 1)               # effort term of the last step
S_OUT = _block("out", 1)               # 1.0 when outside the safety envelope
S_DEL = _block("del", 4 * N_DELAY_MAX)  # queue of the delayed inputs (`delay_command`)
N_S = sum(s for _, s in _layout.values())

# --- layout of a row of I (int64) ------------------------------------------------------------
I_K = 0           # current row k (the next action is applied at t = k T)
I_STATUS = 1      # kernel status of the episode's end (STATUS_*), 0 while it runs
I_DONE = 2        # 0 running, 1 terminated, 2 truncated
I_SKIP = 3        # 1: not stepped by this call (being reset by the vector env)
I_ROWS = 4        # rows completed (as the kernel's `rows`)
I_RNG = 5         # pointers of the noise Generator (5)
I_WRNG = 10       # pointers of the wind Generator (5)
N_I = 15

DONE_RUNNING = 0
DONE_TERMINATED = 1
DONE_TRUNCATED = 2

# --- the environment's parameter vector (float64) --------------------------------------------
EP_PSI_D = 0          # desired yaw of the mission [rad]
EP_W_POS = 1          # reward weights: position error [1/m^2]
EP_W_VEL = 2          # velocity error [s^2/m^2]
EP_W_YAW = 3          # yaw error [1/rad^2]
EP_W_RATE = 4         # Euler rates (yaw rate minus the reference's) [s^2/rad^2]
EP_W_EFF = 5          # effort (rotor forces relative to hover, see `effort`)
EP_ALIVE = 6          # constant reward per step
EP_ENV_POS = 7        # safety envelope: position error [m]
EP_ENV_TILT = 8       # safety envelope: max(|phi|, |theta|) [rad]
EP_ENV_PEN = 9        # penalty per step outside the envelope
EP_TERM_PEN = 10      # penalty on the step that terminates the episode
EP_FREF = 11          # force scale of the effort: m g / 4 of the controller's model [N]
EP_LOW = 12           # action space bounds (4 + 4)
EP_HIGH = 16
EP_MIX = 20           # u -> rotor forces F = MIX u of the controller's model, row-major 4x4
EP_FHOVER = 36        # rotor forces at hover (4) [N]
N_ENV_PARAMS = 40

N_ACT_PARAMS = 32     # length of an action mode's parameter vector

# Rows whose plants `env_step` advances together in lanes (at most LANES), for a plant whose
# `env_lanes` is set. Smaller groups keep more of the rows in the L1 data cache between the
# stages before and after the plant (~1.5 KB of each row), but LLVM's vector body takes 16
# lanes at a time on AVX2, and a group of 8 ran in the loop's scalar remainder: 4335
# instructions per paper-plant environment-step against 3422 for 32 (cachegrind, 0.7.3).
ENV_GROUP = 32

# --- layout of the record (one 2-D array, column blocks as Result's arrays) ------------------
REC_X = 0
REC_REF = 12
REC_MEAS = REC_REF + N_REF
REC_U = REC_MEAS + N_MEAS
REC_INT = REC_U + 4
REC_EXTRA = REC_INT + 1


def record_width(n_extra: int) -> int:
    return REC_EXTRA + max(int(n_extra), 1)


# --- numpy Generators by address ----------------------------------------------------------

def generator_pointers(gen: np.random.Generator) -> np.ndarray:
    """The five addresses numba's Generator model holds (state, next_uint64, next_uint32,
    next_double, bit generator), read from the bit generator's ctypes interface as numba's own
    unboxing reads them. Valid while `gen` is alive."""
    c = gen.bit_generator.ctypes

    def addr(f):
        return ctypes.cast(f, ctypes.c_void_p).value

    return np.array([c.state_address, addr(c.next_uint64), addr(c.next_uint32),
                     addr(c.next_double), c.bit_generator.value], dtype=np.int64)


@intrinsic
def _generator(typingctx, state, next_u64, next_u32, next_dbl, bitgen):
    """A numba Generator on the bit generator at these addresses (no Python object, no
    reference count: the caller keeps the numpy Generator alive)."""
    sig = types.npy_rng(types.int64, types.int64, types.int64, types.int64, types.int64)

    def codegen(context, builder, sig, args):
        bg = cgutils.create_struct_proxy(_bit_gen_type)(context, builder)
        bg.parent = cgutils.get_null_value(bg.parent.type)
        bg.state_address = args[0]
        bg.state = args[0]
        bg.fnptr_next_uint64 = args[1]
        bg.fnptr_next_uint32 = args[2]
        bg.fnptr_next_double = args[3]
        bg.bit_generator = args[4]
        gen = cgutils.create_struct_proxy(sig.return_type)(context, builder)
        gen.bit_generator = bg._getvalue()
        gen.meminfo = cgutils.get_null_value(gen.meminfo.type)
        gen.parent = cgutils.get_null_value(gen.parent.type)
        return gen._getvalue()

    return sig, codegen


@hot
def _rng_of(I, i, at):
    return _generator(I[i, at], I[i, at + 1], I[i, at + 2], I[i, at + 3], I[i, at + 4])


# --- action modes: dispatch on the mode's kernel key ------------------------------------------

def action_input(key, a, ap, y, r, s, T, u):
    """u (4) of the clipped action `a` by the action mode whose kernel key is `key`
    (`quadctl.envs.actions`): ``to_input(a, ap, y, r, s, T, u)``."""
    from quadctl.envs.actions import action_mode_for_key

    action_mode_for_key(str(key)).to_input(a, ap, y, r, s, T, u)


@overload(action_input, inline="always")
def _ol_action_input(key, a, ap, y, r, s, T, u):
    if not isinstance(key, types.StringLiteral):
        return None
    from quadctl.envs.actions import action_mode_for_key

    f = action_mode_for_key(key.literal_value).to_input

    def impl(key, a, ap, y, r, s, T, u):
        f(a, ap, y, r, s, T, u)
    return impl


# --- observation and reward ------------------------------------------------------------------

@hot
def wrap_angle(a):
    """a wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@hot
def write_observation(y, r, o):
    """The observation (N_OBS, float32) of measurement y and reference r:
    [p_m - p_d (3), phi_m, theta_m, wrap(psi_m - psi_d), v_m - v_d (3), dphi_m, dtheta_m,
    dpsi_m - dpsi_d, v_d (3), a_d (3)]."""
    for j in range(3):
        o[j] = y[j] - r[j]
        o[6 + j] = y[6 + j] - r[R_VEL + j]
        o[12 + j] = r[R_VEL + j]
        o[15 + j] = r[R_ACC + j]
    o[3] = y[Y_EULER]
    o[4] = y[Y_EULER + 1]
    o[5] = wrap_angle(y[Y_EULER + 2] - r[R_PSI])
    o[9] = y[Y_EULER_RATES]
    o[10] = y[Y_EULER_RATES + 1]
    o[11] = y[Y_EULER_RATES + 2] - r[R_DPSI]


@hot
def effort(u, ep):
    """Sum over the rotors of ((F_i - F_hover,i) / F_ref)^2, F = MIX u by the controller's
    model, F_ref = m g / 4 of that model."""
    total = 0.0
    for i in range(4):
        a = EP_MIX + 4 * i
        f = ep[a] * u[0] + ep[a + 1] * u[1] + ep[a + 2] * u[2] + ep[a + 3] * u[3]
        d = (f - ep[EP_FHOVER + i]) / ep[EP_FREF]
        total += d * d
    return total


@hot
def reward_terms(c, r, u, ep, s):
    """The reward of a step that reached the true state c (paper's 12) at reference r with the
    applied input u; writes |p - p_d|, the effort and the envelope flag into the row s."""
    ex = c[0] - r[0]
    ey = c[1] - r[1]
    ez = c[2] - r[2]
    e2 = ex * ex + ey * ey + ez * ez
    v2 = 0.0
    for j in range(3):
        dv = c[6 + j] - r[R_VEL + j]
        v2 += dv * dv
    eyaw = wrap_angle(c[5] - r[R_PSI])
    dpsi = c[11] - r[R_DPSI]
    rates = c[9] * c[9] + c[10] * c[10] + dpsi * dpsi
    eff = effort(u, ep)
    perr = math.sqrt(e2)
    outside = perr > ep[EP_ENV_POS] or max(abs(c[3]), abs(c[4])) > ep[EP_ENV_TILT]
    s[S_PERR] = perr
    s[S_EFF] = eff
    s[S_OUT] = 1.0 if outside else 0.0
    rew = (ep[EP_ALIVE] - ep[EP_W_POS] * e2 - ep[EP_W_VEL] * v2 - ep[EP_W_YAW] * eyaw * eyaw
           - ep[EP_W_RATE] * rates - ep[EP_W_EFF] * eff)
    if outside:
        rew -= ep[EP_ENV_PEN]
    return rew


@hot
def _store_config(c, s):
    for j in range(12):
        s[S_C + j] = c[j]


@hot
def _store_state(x, s):
    for j in range(len(x)):
        s[S_X + j] = x[j]


@hot
def _end(I, i, s, status, done, k, Tc, ep):
    """Episode end at row k: the kernel's status and end time, the termination penalty."""
    I[i, I_STATUS] = status
    I[i, I_DONE] = done
    if done == DONE_TERMINATED:
        s[S_M + M_T_END] = k * Tc
        s[S_REW] = -ep[EP_TERM_PEN]


# --- the compiled entry points ---------------------------------------------------------------

@njit(cache=True, nogil=True, error_model=ERROR_MODEL)
def env_reset(plant_key, lo, hi, X0, S, I, plant_p, waypoints, knots, sensor_p, wind_p, sim_p,
              ep, O):
    """Start the episodes of rows lo..hi-1 whose I_SKIP is 0: the plant's initial state from
    X0 (row i: the plant's state array), the kernel's preamble (metrics, wind filter) and
    `observe` at k = 0 (noise drawn from the row's generator). Returns the first non-zero
    status of `observe` (the start is outside the engine's rules), else 0."""
    X0 = borrow(X0)
    S = borrow(S)
    I = borrow(I)
    plant_p = borrow(plant_p)
    waypoints = borrow(waypoints)
    knots = borrow(knots)
    sensor_p = borrow(sensor_p)
    wind_p = borrow(wind_p)
    sim_p = borrow(sim_p)
    ep = borrow(ep)
    O = borrow(O)
    first_bad = 0
    for i in range(lo, hi):
        if I[i, I_SKIP] != 0:
            continue
        s = S[i]
        for j in range(N_S):
            s[j] = 0.0
        for j in range(12):
            s[S_FX + j] = np.nan
        for j in range(4):
            s[S_FU + j] = np.nan
        s[S_FI] = np.nan
        for j in range(X0.shape[1]):
            s[S_X + j] = X0[i, j]
        I[i, I_K] = 0
        I[i, I_STATUS] = 0
        I[i, I_DONE] = 0
        I[i, I_ROWS] = 0
        m = s[S_M:S_M + N_METRICS]
        metrics_init(m)
        if sim_p[SP_WIND] != 0.0:
            wind_init(_rng_of(I, i, I_WRNG), wind_p, s[S_W:S_W + N_WIND_STATE])
        if sim_p[SP_DELAY] != 0.0:
            delay_init(s[S_DEL:S_DEL + 4 * N_DELAY_MAX], sim_p)
        x = plant_state(plant_key, s[S_X:S_X + N_X_MAX])
        status = observe(plant_key, 0, x, plant_p, waypoints, knots, ep[EP_PSI_D], sensor_p,
                         _rng_of(I, i, I_RNG), s[S_SENS:S_SENS + N_SENSOR_STATE],
                         s[S_E:S_E + 6], s[S_Y:S_Y + N_Y], s[S_R:S_R + N_REF], sim_p)
        _store_config(plant_config(plant_key, x, plant_p), s)
        if status != STATUS_COMPLETED:
            I[i, I_STATUS] = status
            I[i, I_DONE] = DONE_TERMINATED
            if first_bad == 0:
                first_bad = status
            continue
        write_observation(s[S_Y:S_Y + N_Y], s[S_R:S_R + N_REF], O[i])
    return first_bad


@hot
def _before_plant(plant_key, act_key, i, A, S, I, plant_p, wind_p, sim_p, ep, ap, record,
                  outs, Tc, n_delay):
    """Row i to its plant: the action clipped to its bounds and taken as the controller's input,
    the actuator chain, the record and the metrics of control step k. Returns (status, x, cmd,
    wind); an episode that ended here is marked done."""
    s = S[i]
    k = I[i, I_K]
    u = s[S_U:S_U + 4]
    cmd = s[S_CMD:S_CMD + 4]
    a = s[S_A:S_A + 4]
    for j in range(4):
        a[j] = min(max(A[i, j], ep[EP_LOW + j]), ep[EP_HIGH + j])
    # the controller's place in the loop: the action mode gives u
    action_input(act_key, a, ap, s[S_Y:S_Y + N_Y], s[S_R:S_R + N_REF],
                 s[S_AS:S_AS + N_ACT_STATE], Tc, u)
    if n_delay != 0:
        delay_command(k, u, s[S_DEL:S_DEL + 4 * N_DELAY_MAX], n_delay)
    x = plant_state(plant_key, s[S_X:S_X + N_X_MAX])
    wind = draw_wind(k, _rng_of(I, i, I_WRNG), wind_p, s[S_W:S_W + N_WIND_STATE], sim_p)
    status = _apply_row(plant_key, k, x, s, cmd, wind, plant_p, sim_p, record, outs)
    if status != STATUS_COMPLETED:
        _end(I, i, s, status, DONE_TERMINATED, k, Tc, ep)
    else:
        I[i, I_ROWS] = k + 1
    return status, x, cmd, wind


@hot
def _apply_row(plant_key, k, x, s, cmd, wind, plant_p, sim_p, record, outs):
    """`kernel.apply` on row s's arrays, for control step k."""
    out_x, out_ref, out_meas, out_u, out_int, out_extra = outs
    fi = s[S_FI:S_FI + 1]
    return apply(plant_key, "u", k, x, s[S_U:S_U + 4], cmd, wind, plant_p, s[S_R:S_R + N_REF],
                 s[S_Y:S_Y + N_Y], fi, sim_p, record, out_x, out_ref, out_meas, out_u,
                 out_int, out_extra, s[S_M:S_M + N_METRICS], s[S_FX:S_FX + 12],
                 s[S_FU:S_FU + 4], fi)


@hot
def _after_plant(plant_key, i, x, S, I, plant_p, waypoints, knots, psi_d, sensor_p, wind_p,
                 sim_p, ep, O, record, outs, Tc, n_ctrl):
    """Row i after its plant has advanced to state x (stored in the row): control step k + 1's
    measurement, reference, reward and observation, and at the mission's last step its end.
    Returns 1 if the episode ended, else 0."""
    s = S[i]
    k = I[i, I_K] + 1
    I[i, I_K] = k
    y = s[S_Y:S_Y + N_Y]
    r = s[S_R:S_R + N_REF]
    status = observe(plant_key, k, x, plant_p, waypoints, knots, psi_d, sensor_p,
                     _rng_of(I, i, I_RNG), s[S_SENS:S_SENS + N_SENSOR_STATE], s[S_E:S_E + 6],
                     y, r, sim_p)
    c = plant_config(plant_key, x, plant_p)
    _store_config(c, s)
    if status != STATUS_COMPLETED:
        _end(I, i, s, status, DONE_TERMINATED, k, Tc, ep)
        return 1
    s[S_REW] = reward_terms(c, r, s[S_U:S_U + 4], ep, s)
    write_observation(y, r, O[i])
    if k != n_ctrl:
        return 0
    # The mission's last row: the kernel applies its input there (with the wind of that row)
    # and stops; the episode has no action for it, so the last input is held (zero-order hold;
    # with a delay, the last one that reached the actuators).
    wind = draw_wind(k, _rng_of(I, i, I_WRNG), wind_p, s[S_W:S_W + N_WIND_STATE], sim_p)
    status = _apply_row(plant_key, k, x, s, s[S_CMD:S_CMD + 4], wind, plant_p, sim_p, record,
                        outs)
    if status != STATUS_COMPLETED:
        _end(I, i, s, status, DONE_TERMINATED, k, Tc, ep)
    else:
        I[i, I_ROWS] = k + 1
        _end(I, i, s, STATUS_COMPLETED, DONE_TRUNCATED, k, Tc, ep)
    return 1


@njit(cache=True, nogil=True, error_model=ERROR_MODEL)
def env_step(plant_key, act_key, lo, hi, A, S, I, plant_p, waypoints, knots, sensor_p, wind_p,
             sim_p, ep, ap, O, rec, record):
    """One control period of the running episodes of rows lo..hi-1 (those with I_SKIP = 0 and
    I_DONE = 0), the actions in A (4 per row).

    Returns -1 - i if row i's action is not finite (then nothing is stepped), else the number
    of rows whose episode ended in this step (I_DONE set: 1 terminated by the engine's
    divergence rules, 2 truncated at the mission's end). With `record`, row k of `rec` (column
    blocks REC_*) receives row k of the run, as the kernel's out_* arrays (one environment).
    """
    return _plants_of_rows(plant_key, act_key, lo, hi, A, S, I, plant_p, waypoints, knots,
                           sensor_p, wind_p, sim_p, ep, ap, O, rec, record)


def _step_of(loop):
    """`env_step`'s body around `loop` (`_by_row` or `_in_groups`, inlined): the arrays
    borrowed, the actions checked, the period's constants, then the loop. Each of the two is
    compiled as a function of its own (`_plants_of_rows`), and borrows its arrays itself: views
    borrowed in `env_step` and passed in would reach it as opaque arguments, whose reference
    counts LLVM can no longer drop (measured: 3900 instructions per paper-plant step against
    3267)."""

    def step(plant_key, act_key, lo, hi, A, S, I, plant_p, waypoints, knots, sensor_p, wind_p,
             sim_p, ep, ap, O, rec, record):
        A = borrow(A)
        S = borrow(S)
        I = borrow(I)
        plant_p = borrow(plant_p)
        waypoints = borrow(waypoints)
        knots = borrow(knots)
        sensor_p = borrow(sensor_p)
        wind_p = borrow(wind_p)
        sim_p = borrow(sim_p)
        ep = borrow(ep)
        ap = borrow(ap)
        O = borrow(O)
        rec = borrow(rec)
        for i in range(lo, hi):
            if I[i, I_SKIP] == 0 and I[i, I_DONE] == 0:
                for j in range(4):
                    if not math.isfinite(A[i, j]):
                        return -1 - i
        outs = (rec[:, REC_X:REC_X + 12], rec[:, REC_REF:REC_REF + N_REF],
                rec[:, REC_MEAS:REC_MEAS + N_MEAS], rec[:, REC_U:REC_U + 4],
                rec[:, REC_INT:REC_INT + 1], rec[:, REC_EXTRA:])
        Tc = sim_p[SP_NSUB] * sim_p[SP_DT]
        dt = sim_p[SP_DT]
        n_sub = int(sim_p[SP_NSUB])
        n_ctrl = int(sim_p[SP_NCTRL])
        n_delay = int(sim_p[SP_DELAY])
        psi_d = ep[EP_PSI_D]
        return loop(plant_key, act_key, lo, hi, A, S, I, plant_p, waypoints, knots, sensor_p,
                    wind_p, sim_p, ep, ap, O, record, outs, Tc, dt, n_sub, n_ctrl, n_delay,
                    psi_d)

    return step


@hot
def _by_row(plant_key, act_key, lo, hi, A, S, I, plant_p, waypoints, knots, sensor_p, wind_p,
            sim_p, ep, ap, O, record, outs, Tc, dt, n_sub, n_ctrl, n_delay, psi_d):
    """`env_step`'s rows, each through its stages and its plant in turn (the paper's plant: its
    RK4 is too light for a group to pay, and the group's loop taken with groups of one cost it
    ~660 instructions per step more)."""
    ended = 0
    for i in range(lo, hi):
        if I[i, I_SKIP] != 0 or I[i, I_DONE] != 0:
            continue
        status, x, cmd, wind = _before_plant(plant_key, act_key, i, A, S, I, plant_p,
                                             wind_p, sim_p, ep, ap, record, outs, Tc,
                                             n_delay)
        if status != STATUS_COMPLETED:
            ended += 1
            continue
        x = advance(plant_key, I[i, I_K], x, cmd, wind, plant_p, sim_p)
        _store_state(x, S[i])
        ended += _after_plant(plant_key, i, x, S, I, plant_p, waypoints, knots, psi_d,
                              sensor_p, wind_p, sim_p, ep, O, record, outs, Tc, n_ctrl)
    return ended


@hot
def _in_groups(plant_key, act_key, lo, hi, A, S, I, plant_p, waypoints, knots, sensor_p,
               wind_p, sim_p, ep, ap, O, record, outs, Tc, dt, n_sub, n_ctrl, n_delay, psi_d):
    """`env_step`'s rows with the plants of up to ENV_GROUP rows at a time advanced together in
    lanes (structure of arrays, column g: the g-th row of the group), as the batch engine
    advances a lane group (a plant whose `env_lanes` is set: the rigid body)."""
    ended = 0
    n_state = len(plant_state(plant_key, S[0, S_X:S_X + N_X_MAX])) if hi > lo else 0
    X = np.zeros((n_state, LANES))
    XN = np.zeros((n_state, LANES))
    CMD = np.zeros((4, LANES))
    WIND = np.zeros((3, LANES))
    F = np.zeros((N_F, LANES))
    fs = flat(F)
    going = np.ones(LANES, dtype=np.bool_)
    rows = np.zeros(LANES, dtype=np.int64)
    i = lo
    while i < hi:
        # (1) Up to ENV_GROUP running rows to the plant, each on its own.
        g = 0
        while i < hi and g < ENV_GROUP:
            row = i
            i += 1
            if I[row, I_SKIP] != 0 or I[row, I_DONE] != 0:
                continue
            status, x, cmd, wind = _before_plant(plant_key, act_key, row, A, S, I, plant_p,
                                                 wind_p, sim_p, ep, ap, record, outs, Tc,
                                                 n_delay)
            if status != STATUS_COMPLETED:
                ended += 1
                continue
            s = S[row]
            for q in range(n_state):                 # from the row: x is a tuple
                X[q, g] = s[S_X + q]
            for j in range(4):
                CMD[j, g] = cmd[j]
            WIND[0, g] = wind[0]
            WIND[1, g] = wind[1]
            WIND[2, g] = wind[2]
            rows[g] = row
            g += 1
        if g == 0:
            continue
        # (2) Their plants over the control period: in lanes (`advance_period_lanes`: a lane
        # whose new state is not finite takes the scalar `advance`, as `kernel.advance`
        # computes it), whose plants are time-invariant (time enters through the command and
        # the wind, which are arguments), so the rows, which may be at different k, share a t.
        X, XN = advance_period_lanes(plant_key, I[rows[0], I_K] * Tc, X, XN, CMD, WIND,
                                     plant_p, dt, n_sub, going, fs, g)
        # (3) Each row's next observation and reward, and the mission's end.
        for lane in range(g):
            row = rows[lane]
            s = S[row]
            for q in range(n_state):
                s[S_X + q] = X[q, lane]
            x = plant_state(plant_key, s[S_X:S_X + N_X_MAX])
            ended += _after_plant(plant_key, row, x, S, I, plant_p, waypoints, knots, psi_d,
                                  sensor_p, wind_p, sim_p, ep, O, record, outs, Tc, n_ctrl)
    return ended


_STEP_BY_ROW = _step_of(_by_row)
_STEP_IN_GROUPS = _step_of(_in_groups)


def _plants_of_rows(plant_key, act_key, lo, hi, A, S, I, plant_p, waypoints, knots, sensor_p,
                    wind_p, sim_p, ep, ap, O, rec, record):
    """`env_step` by `_in_groups` for a plant whose `env_lanes` is set, else by `_by_row`.

    Compiled, the choice is made when typing (the overload below), so that only the loop the
    plant takes is compiled. 0.7.4 branched on `plant_env_lanes` inside `env_step`: a constant
    that numba's IR passes do not fold, so both loops were typed and lowered, each with its
    own inlined copy of the rows' stages before and after the plant (`_before_plant`,
    `_after_plant`), and LLVM then dropped the loop not taken. The overload is not inlined
    (one call per `env_step`, not per row): inlined, it compiled no faster than 0.7.4's
    branch (docs/envs.md, "Compile time", 0.7.5)."""
    step = _STEP_IN_GROUPS if plant_env_lanes(plant_key) else _STEP_BY_ROW
    return step(plant_key, act_key, lo, hi, A, S, I, plant_p, waypoints, knots, sensor_p, wind_p,
                sim_p, ep, ap, O, rec, record)


@overload(_plants_of_rows)
def _ol_plants_of_rows(plant_key, act_key, lo, hi, A, S, I, plant_p, waypoints, knots, sensor_p,
                       wind_p, sim_p, ep, ap, O, rec, record):
    if not isinstance(plant_key, types.StringLiteral):
        return None
    return _STEP_IN_GROUPS if plant_env_lanes(plant_key.literal_value) else _STEP_BY_ROW


@njit(cache=True, nogil=True, error_model=ERROR_MODEL)
def policy_step(ctrl_key, cp, cs, t, y, r, u, internals, work):
    """One step of the controller whose kernel key is `ctrl_key` (`controller_step`, as the
    engine's loop calls it): u from the measurement y and the reference r.

    No `borrow` here: one step has no loop whose reference counts it would save. (Before
    0.5.0 a borrowed view lost its last write here, to numba's dead-code pass: see
    `quadctl._jit`, where that is now fixed.)"""
    controller_step(ctrl_key, cp, cs, t, y, r, u, internals, work)
