"""The compiled fixed-step engine (SPEC section 7).

Data flow per control step k (t = k T), one helper each:

- `observe`: termination check on the true state -> reference(t) -> noise E_k drawn from the
  run's Generator -> sensor(x, E_k) (-> R and body rates, if the controller reads them);
- the controller's step (`controller_step`), or an agent's action (`quadctl.envs`);
- with a computation delay of n control periods (``sim.delay_steps``), `delay_command`: the
  output computed now is queued and the one computed n steps ago comes out of the queue;
- the wind over the period (if any), then `apply`: the plant's actuator chain entered at the
  controller's `output` (u, wrench or rotor thrusts; rotor limits) -> record row k -> online
  metrics;
- `advance`: n_sub integration steps of the plant with the command and wind held (zero-order
  hold).

The loop (`_mission`) is specialised at compile time on the plant's and the controller's
kernel keys (string literals), whose compiled functions are inlined into it: it names no
plant and no controller. Everything here is plain scalar numba code over flat float64 arrays,
free of Python objects, so the single run, the batch and the environments share it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.extending import overload

from quadctl._jit import ERROR_MODEL, borrow, get, hot, put, single
from quadctl._vecmath import vmax

from quadctl.control.interface import N_Y, KernelKey
from quadctl.control.registry import controller_for_key
from quadctl.plant.euler import rk4_step  # noqa: F401  (the paper's plant; tests use it)
from quadctl.plant.interface import (
    plant_actuate_output, plant_advance, plant_config, plant_extras, plant_ground,
    plant_realised, plant_state,
)
from quadctl.wind.models import N_WIND_STATE, wind_init, wind_step
from quadctl.reference.smoothstep import N_REF, reference_at
from quadctl.sensors.estimation import (
    N_MEAS, N_SENSOR_STATE, complete_measurement, draw_sample, measure, sensor_init,
)

STATUS_COMPLETED = 0
STATUS_NONFINITE_STATE = 1
STATUS_ATTITUDE = 2
STATUS_POSITION = 3
STATUS_NONFINITE_INPUT = 4
REASONS = {
    STATUS_COMPLETED: "mission time reached",
    STATUS_NONFINITE_STATE: "non-finite state",
    STATUS_ATTITUDE: "|phi| or |theta| reached 90 deg",
    STATUS_POSITION: "position error exceeded the limit",
    STATUS_NONFINITE_INPUT: "non-finite control input",
}

# Online metrics accumulated by the kernel (one implementation for single runs and batches).
M_SSE_X = 0          # sum of squared tracking errors x, y, z over rows
M_SSE_Y = 1
M_SSE_Z = 2
M_ROWS = 3           # rows recorded
M_MIN_Z = 4          # min true z [m]
M_MAX_TILT_5 = 5     # max(|phi|, |theta|) for t >= 5 s [rad]; -1 if no such row
M_SS_U1G = 6         # sum (u1 - g)^2
M_TV_U2 = 7          # total variation of u2
M_TV_U3 = 8          # total variation of u3
M_GR_ERR = 9         # sum |g_r(z) - g_r_hat| over the last `tail` seconds
M_GR_N = 10          # rows in that window
M_FINAL_ERR = 11     # |p - p_d| at the last row [m]
M_FINAL_Z = 12       # z at the last row [m]
M_MAX_ERR = 13       # max |p - p_d| [m]
M_T_END = 14         # time of the last row, or of the divergence [s]
M_GR_ERR_EARLY = 15  # sum |g_r(z) - g_r_hat| over the first `tail` seconds below z0
M_GR_N_EARLY = 16    # rows in that window
M_T_ENTER = 17       # first time the vehicle is at or below z0 (-1: never) [s]
M_MAX_F = 18         # max |F_i| over rotors and rows, as the actuator chain asks for them [N]
M_U2_PREV = 19       # realised u2 and u3 of the previous row (for the total variations)
M_U3_PREV = 20
M_SAT = 21           # rows at which the actuator chain clipped the command (rotor limits)
N_METRICS = 22


def controller_step(key, cp, cs, t, y, r, u, internals, work):
    """The step of the controller whose `kernel_key` is `key` (`quadctl.control.interface`).

    Compiled, `key` is a string literal and this resolves, at compile time, to that
    controller's compiled step, inlined into the loop: the loop is specialised (and cached) per
    controller class, and names none. Run uncompiled (the Python controller path of
    `quadctl.simulate`), `key` may also be a `quadctl.sim.python_controller.PythonStep`, which
    calls a plain Python object.
    """
    if isinstance(key, str):
        controller_for_key(key).step(cp, cs, t, y, r, u, internals, work)
    else:
        key(t, y, r, u)


@overload(controller_step, inline="always")
def _controller_step_compiled(key, cp, cs, t, y, r, u, internals, work):
    if not isinstance(key, types.StringLiteral):
        return None
    step = controller_for_key(key.literal_value).step

    def impl(key, cp, cs, t, y, r, u, internals, work):
        step(cp, cs, t, y, r, u, internals, work)

    return impl


def controller_output(key):
    """Where the output of the controller whose `kernel_key` is `key` enters the actuator chain
    (its class's `output`: "u", "wrench" or "thrusts"), as a kernel key.

    Compiled, this is a string literal fixed at compile time (the loop is specialised on the
    controller's key, hence on its output), so that `apply` inlines the matching entry of the
    plant's chain and no branch on it is left in the loop. Uncompiled, `key` may be a
    `quadctl.sim.python_controller.PythonStep` (output "u").
    """
    if isinstance(key, str):
        return KernelKey(controller_for_key(key).output)
    return KernelKey(getattr(key, "output", "u"))


@overload(controller_output, inline="always")
def _controller_output_compiled(key):
    if not isinstance(key, types.StringLiteral):
        return None
    output = str(controller_for_key(key.literal_value).output)

    def impl(key):
        return output

    return impl


# Simulation settings passed to the loop as one vector (sim_p).
SP_DT = 0          # plant step [s]
SP_NSUB = 1        # plant steps per control period
SP_NCTRL = 2       # control periods of the run (rows: SP_NCTRL + 1)
SP_POSLIM = 3      # position error that ends a run [m]
SP_TILT = 4        # start of the max-tilt window [s]
SP_TAIL = 5        # length of the ground-effect estimate windows [s]
SP_G = 6           # gravity of the true vehicle (the u1 - g metric) [m/s^2]
SP_GR = 7          # index of the controller's internal g_r_hat, -1 if none
SP_FULL = 8        # 1.0: the controller reads R and the body rates (complete_measurement)
SP_NINT = 9        # number of controller internals
SP_WIND = 10       # 1.0: the wind is drawn (wind_step) at every control step
SP_Z0 = 11         # ceiling of the ground effect (3), for the t_below_z0 metric [m]
SP_DELAY = 12      # computation delay n in control periods (0: none; see `delay_command`)
SP_HOLD = 13       # the output the actuators receive before the first one arrives (4 floats:
                   # the controller's `hover_output`), read only when SP_DELAY > 0
N_SIM_PARAMS = 17



@hot
def metrics_init(m):
    """The online accumulators before the first row."""
    for i in range(N_METRICS):
        m[i] = 0.0
    m[M_MIN_Z] = np.inf
    m[M_MAX_TILT_5] = -1.0
    m[M_T_ENTER] = -1.0


@hot
def delay_init(queue, sim_p):
    """Fill the queue of a delay of n = sim_p[SP_DELAY] control periods (4 n floats) with the
    output held before the first command arrives (sim_p[SP_HOLD:SP_HOLD + 4])."""
    n = int(sim_p[SP_DELAY])
    for j in range(n):
        for i in range(4):
            queue[4 * j + i] = sim_p[SP_HOLD + i]


@hot
def delay_command(k, u, queue, n):
    """The computation delay of n control periods at control step k: the output u just computed
    goes into the queue (a ring of n outputs) and u becomes the one computed at step k - n (or
    the held output of `delay_init` for k < n), which the actuator chain then receives."""
    j = 4 * (k % n)
    for i in range(4):
        v = queue[j + i]
        queue[j + i] = u[i]
        u[i] = v


@hot
def observe(plant_key, k, x, plant_p, waypoints, knots, psi_d, sensor_p, rng, s_sens, e, y, r,
            sim_p):
    """Row k's reference r(t), termination check on the true state x and measurement y (noise
    drawn from `rng`). Returns the status (STATUS_COMPLETED to go on)."""
    reference_at(k * (sim_p[SP_NSUB] * sim_p[SP_DT]), waypoints, knots, psi_d, r)
    return sense(plant_key, k, x, plant_p, sensor_p, rng, s_sens, e, y, r, sim_p)


@hot
def terminate(c, r, sim_p):
    """The termination check of a row on the true configuration c (12) and the reference r:
    STATUS_COMPLETED to go on, else why the run ends (non-finite state, |phi| or |theta| at
    90 deg, position error beyond sim_p[SP_POSLIM]). Branch-free enough for a lane loop: the
    twelve finiteness tests and-ed at constant indices (a loop over the tuple's entries would be
    a `switch` on the index, which LLVM's vectoriser refuses; 0.7.6)."""
    finite = (math.isfinite(c[0]) & math.isfinite(c[1]) & math.isfinite(c[2])
              & math.isfinite(c[3]) & math.isfinite(c[4]) & math.isfinite(c[5])
              & math.isfinite(c[6]) & math.isfinite(c[7]) & math.isfinite(c[8])
              & math.isfinite(c[9]) & math.isfinite(c[10]) & math.isfinite(c[11]))
    status = STATUS_COMPLETED
    if not finite:
        status = STATUS_NONFINITE_STATE
    elif abs(c[3]) >= 0.5 * math.pi or abs(c[4]) >= 0.5 * math.pi:
        status = STATUS_ATTITUDE
    ex = c[0] - r[0]
    ey = c[1] - r[1]
    ez = c[2] - r[2]
    err = math.sqrt(ex * ex + ey * ey + ez * ez)
    if status == STATUS_COMPLETED and not err <= sim_p[SP_POSLIM]:
        status = STATUS_POSITION
    return status


@hot
def sense(plant_key, k, x, plant_p, sensor_p, rng, s_sens, e, y, r, sim_p):
    """`observe` with the reference r of row k given (the lanes of a group share it): the
    termination check on the true state x, then the measurement y (noise drawn from `rng`).
    Returns the status (STATUS_COMPLETED to go on)."""
    c = plant_config(plant_key, x, plant_p)
    status = terminate(c, r, sim_p)
    if status != STATUS_COMPLETED:
        return status
    draw_sample(rng, sensor_p, e)
    if k == 0:
        sensor_init(c, s_sens)
    measure(c, e, sensor_p, s_sens, y, k == 0)
    if sim_p[SP_FULL] != 0.0:
        complete_measurement(y)
    return status


@hot
def apply(plant_key, output, k, x, u, cmd, wind, plant_p, r, y, internals, sim_p, record, out_x,
          out_ref, out_meas, out_u, out_int, out_extra, m, final_x, final_u, final_int):
    """Row k with the controller's output u decided: the plant's actuator chain entered at
    `output` ("u", "wrench" or "thrusts", a literal; u becomes what the actuators realise, in
    the paper's u of the controller's model), the record, the online metrics, the final row.
    Returns the status."""
    f_max, saturated = plant_actuate_output(plant_key, output, u, x, plant_p, cmd)
    if not (math.isfinite(u[0]) and math.isfinite(u[1]) and math.isfinite(u[2])
            and math.isfinite(u[3])):
        return STATUS_NONFINITE_INPUT
    c = plant_config(plant_key, x, plant_p)
    n_int = int(sim_p[SP_NINT])
    if record:
        for i in range(12):
            out_x[k, i] = c[i]
        for i in range(N_MEAS):
            out_meas[k, i] = y[i]
        for i in range(N_REF):
            out_ref[k, i] = r[i]
        for i in range(4):
            out_u[k, i] = u[i]
        for i in range(n_int):
            out_int[k, i] = internals[i]
        plant_extras(plant_key, x, cmd, wind, plant_p, out_extra, k)
    uu = (u[0], u[1], u[2], u[3])
    gr_index = int(sim_p[SP_GR])
    g_hat = internals[gr_index] if gr_index >= 0 else 0.0
    update_metrics(m, single(), k, c, r, plant_realised(plant_key, u, cmd, plant_p), f_max,
                   saturated, plant_ground(plant_key, c[2], plant_p) - g_hat, sim_p)
    for i in range(12):
        final_x[i] = c[i]
    for i in range(4):
        final_u[i] = uu[i]
    for i in range(n_int):
        final_int[i] = internals[i]
    return STATUS_COMPLETED


@hot
def update_metrics(m, row, k, c, r, ur, f_max, saturated, gr_err, sim_p):
    """The online metrics (`row` of m: `quadctl._jit.single` or a lane's `column`) after row k:
    true configuration c, reference r, the input the vehicle receives ur (the plant's
    `realised`), the largest rotor force the chain asked for f_max and whether it clipped,
    gr_err = g_r(z) - g_r_hat (read only if the controller estimates g_r). Each metric is
    computed from its old value and stored back (a select, not a branch: the lane loop runs
    this for every lane)."""
    Tc = sim_p[SP_NSUB] * sim_p[SP_DT]
    t = k * Tc
    ex = c[0] - r[0]
    ey = c[1] - r[1]
    ez = c[2] - r[2]
    err = math.sqrt(ex * ex + ey * ey + ez * ez)
    put(m, row, M_SSE_X, get(m, row, M_SSE_X) + ex * ex)
    put(m, row, M_SSE_Y, get(m, row, M_SSE_Y) + ey * ey)
    put(m, row, M_SSE_Z, get(m, row, M_SSE_Z) + ez * ez)
    put(m, row, M_ROWS, get(m, row, M_ROWS) + 1.0)
    min_z = get(m, row, M_MIN_Z)
    put(m, row, M_MIN_Z, c[2] if c[2] < min_z else min_z)
    tilt = vmax(abs(c[3]), abs(c[4]))      # the builtin's bits, as a select (not a call)
    max_tilt = get(m, row, M_MAX_TILT_5)
    put(m, row, M_MAX_TILT_5, tilt if (t >= sim_p[SP_TILT] - 1e-9 * Tc and tilt > max_tilt)
        else max_tilt)
    # Input metrics on what the vehicle receives (the command when the model is exact).
    g = sim_p[SP_G]
    put(m, row, M_SS_U1G, get(m, row, M_SS_U1G) + (ur[0] - g) * (ur[0] - g))
    tv2 = get(m, row, M_TV_U2)
    tv3 = get(m, row, M_TV_U3)
    put(m, row, M_TV_U2, tv2 + abs(ur[1] - get(m, row, M_U2_PREV)) if k > 0 else tv2)
    put(m, row, M_TV_U3, tv3 + abs(ur[2] - get(m, row, M_U3_PREV)) if k > 0 else tv3)
    put(m, row, M_U2_PREV, ur[1])
    put(m, row, M_U3_PREV, ur[2])
    max_f = get(m, row, M_MAX_F)
    put(m, row, M_MAX_F, f_max if f_max > max_f else max_f)
    put(m, row, M_SAT, get(m, row, M_SAT) + 1.0 if saturated else get(m, row, M_SAT))
    t_enter = get(m, row, M_T_ENTER)
    if t_enter < 0.0 and c[2] <= sim_p[SP_Z0]:
        t_enter = t
    put(m, row, M_T_ENTER, t_enter)
    # g_r's estimation error over the last `tail` seconds and over the first below z0.
    has_gr = sim_p[SP_GR] >= 0.0
    gr = abs(gr_err)
    tail = sim_p[SP_TAIL]
    late = has_gr and t >= sim_p[SP_NCTRL] * Tc - tail - 1e-9 * Tc
    early = has_gr and t_enter >= 0.0 and t < t_enter + tail - 1e-9 * Tc
    put(m, row, M_GR_ERR, get(m, row, M_GR_ERR) + gr if late else get(m, row, M_GR_ERR))
    put(m, row, M_GR_N, get(m, row, M_GR_N) + 1.0 if late else get(m, row, M_GR_N))
    put(m, row, M_GR_ERR_EARLY,
        get(m, row, M_GR_ERR_EARLY) + gr if early else get(m, row, M_GR_ERR_EARLY))
    put(m, row, M_GR_N_EARLY,
        get(m, row, M_GR_N_EARLY) + 1.0 if early else get(m, row, M_GR_N_EARLY))
    max_err = get(m, row, M_MAX_ERR)
    put(m, row, M_MAX_ERR, err if err > max_err else max_err)
    put(m, row, M_FINAL_ERR, err)
    put(m, row, M_FINAL_Z, c[2])
    put(m, row, M_T_END, t)


@hot
def advance(plant_key, k, x, cmd, wind, plant_p, sim_p):
    """The plant over control period k: n_sub steps with the command and the wind held."""
    dt = sim_p[SP_DT]
    n_sub = int(sim_p[SP_NSUB])
    t = k * (n_sub * dt)
    for j in range(n_sub):
        x = plant_advance(plant_key, t + j * dt, x, cmd, wind, plant_p, dt)
    return x


@hot
def draw_wind(k, wind_rng, wind_p, wind_s, sim_p):
    """The wind (wx, wy, wz) [m/s] over control period k (none: zero)."""
    if sim_p[SP_WIND] != 0.0:
        return wind_step(k * (sim_p[SP_NSUB] * sim_p[SP_DT]), wind_rng, wind_p, wind_s)
    return (0.0, 0.0, 0.0)


@njit(cache=True, nogil=True, error_model=ERROR_MODEL)
def run_mission(plant_key, x0, plant_p, waypoints, knots, psi_d, sensor_p, rng, wind_p,
                wind_rng, ctrl_key, ctrl_p, ctrl_s, n_work, sim_p, record, out_x, out_ref,
                out_meas, out_u, out_int, out_extra, metrics, final_x, final_u, final_int):
    """Simulate one mission; returns (status, rows written).

    `plant_key`, `ctrl_key` are the plant's and the controller's kernel keys (`KernelKey`:
    numba compiles and caches this function once per pair); `x0` is the plant's initial state;
    `ctrl_s` the controller's initial state, advanced in place; `n_work` the length of its
    scratch array; `sim_p` the settings (SP_*). When `record` is set, row k of out_* receives
    the true state (the paper's 12), reference, measurement, applied input (what reaches the
    actuator chain, after the computation delay if any, as the actuators realise it, in the
    paper's u of the controller's model whatever the controller outputs), controller
    internals and the plant's extra columns at t = k T (out_* have n_ctrl + 1 rows).
    `metrics` (N_METRICS) is always filled. `rng` is the run's numpy Generator (the measurement
    noise, six normals per control step when the sensor is noisy), `wind_rng` the wind's (the
    turbulence). The GIL is released, so that threads can run missions side by side
    (`quadctl.sim.batch`).
    """
    # The loop writes its per-step accumulators into arrays of its own, copied out at the end:
    # rows of a caller's (n_runs, k) array written every step by different threads would share
    # cache lines (false sharing).
    m = metrics.copy()
    fx = final_x.copy()
    fu = final_u.copy()
    fi = final_int.copy()
    status, rows = _mission(
        plant_key, x0, plant_p, waypoints, knots, psi_d, sensor_p, rng, wind_p, wind_rng,
        ctrl_key, ctrl_p, ctrl_s, sim_p, record, out_x, out_ref, out_meas, out_u, out_int,
        out_extra, m, fx, fu, fi, np.zeros(N_REF), np.zeros(N_Y), np.zeros(N_SENSOR_STATE),
        np.zeros(4), np.zeros(4), np.zeros(6), np.zeros(max(int(sim_p[SP_NINT]), 1)),
        np.zeros(max(n_work, 1)), np.zeros(N_WIND_STATE),
        np.zeros(4 * max(int(sim_p[SP_DELAY]), 1)))
    metrics[:] = m
    final_x[:] = fx
    final_u[:] = fu
    final_int[:] = fi
    return status, rows


@njit(cache=True, nogil=True, error_model=ERROR_MODEL)
def _mission(plant_key, x0, plant_p, waypoints, knots, psi_d, sensor_p, rng, wind_p, wind_rng,
             ctrl_key, ctrl_p, ctrl_s, sim_p, record, out_x, out_ref, out_meas, out_u, out_int,
             out_extra, metrics, final_x, final_u, final_int, r, y, s_sens, u, cmd, e,
             internals, work, wind_s, queue):
    """The loop of `run_mission`, with its scratch arrays (reference r, measurement y, sensor
    state, input u, plant command, noise e, controller internals and work, wind state, the
    queue of delayed outputs) passed in by it.

    Every array is first replaced by an uncounted view (`quadctl._jit.borrow`): the caller holds
    the arrays for the whole call, and the loop then pays no atomic reference counting for the
    arrays it hands to the inlined plant, sensor and controller kernels.
    """
    x0 = borrow(x0)
    plant_p = borrow(plant_p)
    waypoints = borrow(waypoints)
    knots = borrow(knots)
    sensor_p = borrow(sensor_p)
    rng = borrow(rng)
    wind_p = borrow(wind_p)
    wind_rng = borrow(wind_rng)
    ctrl_p = borrow(ctrl_p)
    ctrl_s = borrow(ctrl_s)
    sim_p = borrow(sim_p)
    out_x = borrow(out_x)
    out_ref = borrow(out_ref)
    out_meas = borrow(out_meas)
    out_u = borrow(out_u)
    out_int = borrow(out_int)
    out_extra = borrow(out_extra)
    metrics = borrow(metrics)
    final_x = borrow(final_x)
    final_u = borrow(final_u)
    final_int = borrow(final_int)
    r = borrow(r)
    y = borrow(y)
    s_sens = borrow(s_sens)
    u = borrow(u)
    cmd = borrow(cmd)
    e = borrow(e)
    internals = borrow(internals)
    work = borrow(work)
    wind_s = borrow(wind_s)
    queue = borrow(queue)
    Tc = sim_p[SP_NSUB] * sim_p[SP_DT]
    n_ctrl = int(sim_p[SP_NCTRL])
    n_delay = int(sim_p[SP_DELAY])
    output = controller_output(ctrl_key)
    x = plant_state(plant_key, x0)
    metrics_init(metrics)
    if sim_p[SP_WIND] != 0.0:
        wind_init(wind_rng, wind_p, wind_s)
    if n_delay != 0:
        delay_init(queue, sim_p)
    status = STATUS_COMPLETED
    rows = 0
    for k in range(n_ctrl + 1):
        status = observe(plant_key, k, x, plant_p, waypoints, knots, psi_d, sensor_p, rng,
                         s_sens, e, y, r, sim_p)
        if status != STATUS_COMPLETED:
            metrics[M_T_END] = k * Tc
            break
        controller_step(ctrl_key, ctrl_p, ctrl_s, k * Tc, y, r, u, internals, work)
        if n_delay != 0:
            delay_command(k, u, queue, n_delay)
        wind = draw_wind(k, wind_rng, wind_p, wind_s, sim_p)
        status = apply(plant_key, output, k, x, u, cmd, wind, plant_p, r, y, internals, sim_p,
                       record, out_x, out_ref, out_meas, out_u, out_int, out_extra, metrics,
                       final_x, final_u, final_int)
        if status != STATUS_COMPLETED:
            metrics[M_T_END] = k * Tc
            break
        rows = k + 1
        if k == n_ctrl:
            break
        x = advance(plant_key, k, x, cmd, wind, plant_p, sim_p)
    return status, rows
