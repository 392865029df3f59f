"""The lane engine: the runs of a batch side by side, in lock-step, in lanes (docs/engine.md).

A lane group is up to `LANES` runs of one scenario (the seeds differ). At every control step k
the group computes the reference r(t) once, then takes each active lane through the stages of
`quadctl.sim.kernel` (`sense`, the controller's step, the wind, `apply`: the same compiled
functions, so the same bits), and then advances the plants of all lanes together with the
plant's `advance_lanes`: one loop over the lanes, structure of arrays (column l of X is lane
l's state), that LLVM compiles to SIMD instructions. For the paper's plant that loop is its RK4
with the vectorisable sine and cosine of `quadctl._vecmath`, the formula the scalar loop uses
too. A lane whose new state is not finite is recomputed with the scalar `advance` (an angle
beyond the polynomial's range, or a divergence), so that every lane gives exactly what
`kernel.run_mission` gives for its seed: a batch is bit for bit a set of single runs.

A lane ends (diverged, or its mission done) without slowing or changing the others: it is
skipped by the per-lane stages, its column of the plant loop is computed but not kept, and the
group returns when every lane has ended.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.extending import overload

from quadctl._jit import ERROR_MODEL, LANES, borrow, hot

from quadctl.control.interface import N_Y
from quadctl.control.registry import controller_for_key
from quadctl.plant.interface import plant_advance, plant_advance_lanes, plant_state
from quadctl.reference.smoothstep import N_REF, reference_at
from quadctl.sensors.estimation import N_SENSOR_STATE
from quadctl.sim.kernel import (
    M_T_END, N_METRICS, SP_DELAY, SP_DT, SP_NCTRL, SP_NINT, SP_NSUB, SP_WIND, STATUS_COMPLETED,
    apply, controller_output, controller_step, delay_command, delay_init, draw_wind,
    metrics_init, sense,
)
from quadctl.wind.models import N_WIND_STATE, wind_init



def controller_step_lanes(key, cp, CS, t, Y, r, U, INT, W, n):
    """The `step_lanes` of the controller whose kernel key is `key`, for lanes 0..n-1; False
    (and nothing done) if it has none. Compiled, `key` is a literal and this is resolved at
    compile time."""
    f = controller_for_key(key).step_lanes
    if f is None:
        return False
    f(cp, CS, t, Y, r, U, INT, W, n)
    return True


@overload(controller_step_lanes)
def _ol_controller_step_lanes(key, cp, CS, t, Y, r, U, INT, W, n):
    if not isinstance(key, types.StringLiteral):
        return None
    f = controller_for_key(key.literal_value).step_lanes
    if f is None:
        def none(key, cp, CS, t, Y, r, U, INT, W, n):
            return False
        return none

    def impl(key, cp, CS, t, Y, r, U, INT, W, n):
        f(cp, CS, t, Y, r, U, INT, W, n)
        return True
    return impl


@njit(cache=True, nogil=True, error_model=ERROR_MODEL)
def run_lanes(plant_key, x0, plant_p, waypoints, knots, psi_d, sensor_p, rngs, wind_rngs,
              wind_p, ctrl_key, ctrl_p, ctrl_s0, n_work, sim_p, n, status, rows, metrics,
              final_x, final_u, final_int):
    """Simulate the first `n` lanes of a group of one scenario, recording metrics only.

    The arguments are those of `quadctl.sim.kernel.run_mission` for one run, except: `rngs`,
    `wind_rngs` are tuples of `LANES` Generators (lane l's measurement-noise and wind streams;
    lanes n.. are padding and never drawn from), `ctrl_s0` is the controller's initial state
    (every lane starts from a copy), and the results of lane l go to status[l], rows[l],
    metrics[l] (N_METRICS), final_x[l], final_u[l], final_int[l]. The GIL is released.
    """
    n_state = x0.size
    X = np.zeros((n_state, LANES))
    for lane in range(n):
        for i in range(n_state):
            X[i, lane] = x0[i]
    CS = np.zeros((ctrl_s0.size, LANES))
    for lane in range(n):
        for i in range(ctrl_s0.size):
            CS[i, lane] = ctrl_s0[i]
    n_int = max(int(sim_p[SP_NINT]), 1)
    # Per-lane accumulators of the group's own (rows of a caller's array written at every
    # step by different threads would share cache lines), copied out at the end.
    m = np.zeros((n, N_METRICS))
    fx = final_x[:n].copy()
    fu = final_u[:n].copy()
    fi = final_int[:n].copy()
    st = np.zeros(n, dtype=np.int64)
    rw = np.zeros(n, dtype=np.int64)
    empty = np.zeros((0, 0))
    _lanes(plant_key, X, np.zeros((n_state, LANES)), plant_p, waypoints, knots, psi_d, sensor_p,
           rngs, wind_rngs, wind_p, ctrl_key, ctrl_p, CS, sim_p, n, st, rw, m, fx, fu, fi,
           np.zeros((4, LANES)), np.zeros((3, LANES)), np.zeros(N_REF), np.zeros((N_Y, LANES)),
           np.zeros((N_SENSOR_STATE, LANES)), np.zeros((4, LANES)), np.zeros((6, LANES)),
           np.zeros((n_int, LANES)), np.zeros((max(n_work, 1), LANES)),
           np.zeros((N_WIND_STATE, LANES)), np.ones(n, dtype=np.bool_), empty,
           np.zeros((ctrl_s0.size, LANES)),
           np.zeros((4 * max(int(sim_p[SP_DELAY]), 1), LANES)))
    status[:n] = st
    rows[:n] = rw
    metrics[:n] = m
    final_x[:n] = fx
    final_u[:n] = fu
    final_int[:n] = fi


@hot
def _end(lane, status, t, st, m, active):
    """Lane `lane` ends at time t with `status` (as `kernel.run_mission` ends a run); returns 1."""
    st[lane] = status
    m[lane, M_T_END] = t
    active[lane] = False
    return 1


@njit(cache=True, nogil=True, error_model=ERROR_MODEL)
def _lanes(plant_key, X, XN, plant_p, waypoints, knots, psi_d, sensor_p, rngs, wind_rngs,
           wind_p, ctrl_key, ctrl_p, CS, sim_p, n, st, rw, m, fx, fu, fi, CMD, WIND, r, Y, S,
           U, E, INT, W, WS, active, empty, CS0, Q):
    """The lock-step loop of `run_lanes`, with its scratch arrays passed in by it and borrowed
    (`quadctl._jit.borrow`): structure of arrays, column l of X, XN (state), CMD (the plant's
    command), WIND, Y (measurement), S (sensor state), U (controller output), E (noise), INT,
    W, WS, CS (controller internals, work and state, wind state) for lane l, each with LANES
    columns (CS0: the controller states before the step; Q: the queues of a computation
    delay); row l of m, fx, fu, fi (metrics, final row) and entry l of st, rw, active."""
    X = borrow(X)
    XN = borrow(XN)
    rngs = borrow(rngs)
    wind_rngs = borrow(wind_rngs)
    plant_p = borrow(plant_p)
    waypoints = borrow(waypoints)
    knots = borrow(knots)
    sensor_p = borrow(sensor_p)
    wind_p = borrow(wind_p)
    ctrl_p = borrow(ctrl_p)
    CS = borrow(CS)
    sim_p = borrow(sim_p)
    st = borrow(st)
    rw = borrow(rw)
    m = borrow(m)
    fx = borrow(fx)
    fu = borrow(fu)
    fi = borrow(fi)
    CMD = borrow(CMD)
    WIND = borrow(WIND)
    r = borrow(r)
    Y = borrow(Y)
    S = borrow(S)
    U = borrow(U)
    E = borrow(E)
    INT = borrow(INT)
    W = borrow(W)
    WS = borrow(WS)
    active = borrow(active)
    empty = borrow(empty)
    CS0 = borrow(CS0)
    Q = borrow(Q)
    n_cs = CS.shape[0]
    n_delay = int(sim_p[SP_DELAY])
    output = controller_output(ctrl_key)
    dt = sim_p[SP_DT]
    n_sub = int(sim_p[SP_NSUB])
    Tc = sim_p[SP_NSUB] * sim_p[SP_DT]
    n_ctrl = int(sim_p[SP_NCTRL])
    n_state = X.shape[0]
    for lane in range(n):
        metrics_init(m[lane])
        if sim_p[SP_WIND] != 0.0:
            wind_init(wind_rngs[lane], wind_p, WS[:, lane])
        if n_delay != 0:
            delay_init(Q[:, lane], sim_p)
    n_active = n
    for k in range(n_ctrl + 1):
        t = k * Tc
        reference_at(t, waypoints, knots, psi_d, r)
        # The reference is shared; then each lane's termination check and measurement.
        for lane in range(n):
            if not active[lane]:
                continue
            status = sense(plant_key, k, plant_state(plant_key, X[:, lane]), plant_p,
                           sensor_p, rngs[lane], S[:, lane], E[:, lane], Y[:, lane], r, sim_p)
            if status != STATUS_COMPLETED:
                n_active -= _end(lane, status, t, st, m, active)
        # The controller: in lanes if it has a lane step (a lane it cannot compute comes out
        # non-finite and takes the scalar step), else lane by lane.
        for i in range(n_cs):
            for lane in range(n):
                CS0[i, lane] = CS[i, lane]
        in_lanes = controller_step_lanes(ctrl_key, ctrl_p, CS, t, Y, r, U, INT, W, n)
        for lane in range(n):
            if not active[lane]:
                continue
            if in_lanes:
                if (math.isfinite(U[0, lane]) and math.isfinite(U[1, lane])
                        and math.isfinite(U[2, lane]) and math.isfinite(U[3, lane])):
                    continue
                for i in range(n_cs):
                    CS[i, lane] = CS0[i, lane]
            controller_step(ctrl_key, ctrl_p, CS[:, lane], t, Y[:, lane], r, U[:, lane],
                            INT[:, lane], W[:, lane])
        # The computation delay, the wind, the actuator chain, the metrics.
        for lane in range(n):
            if not active[lane]:
                continue
            if n_delay != 0:
                delay_command(k, U[:, lane], Q[:, lane], n_delay)
            wind = draw_wind(k, wind_rngs[lane], wind_p, WS[:, lane], sim_p)
            status = apply(plant_key, output, k, plant_state(plant_key, X[:, lane]), U[:, lane],
                           CMD[:, lane], wind, plant_p, r, Y[:, lane], INT[:, lane], sim_p,
                           False, empty, empty, empty, empty, empty, empty, m[lane], fx[lane],
                           fu[lane], fi[lane])
            WIND[0, lane] = wind[0]
            WIND[1, lane] = wind[1]
            WIND[2, lane] = wind[2]
            if status != STATUS_COMPLETED:
                n_active -= _end(lane, status, t, st, m, active)
            else:
                rw[lane] = k + 1
        if n_active == 0 or k == n_ctrl:
            break
        for j in range(n_sub):
            tj = t + j * dt
            plant_advance_lanes(plant_key, tj, X, XN, CMD, WIND, plant_p, dt, n)
            for lane in range(n):
                if not active[lane]:
                    continue
                finite = True
                for i in range(n_state):
                    if not math.isfinite(XN[i, lane]):
                        finite = False
                if finite:
                    for i in range(n_state):
                        X[i, lane] = XN[i, lane]
                else:
                    # The lane loop's formula does not apply (or the run diverges): the scalar
                    # step, as `kernel.run_mission` takes it.
                    xs = plant_advance(plant_key, tj, plant_state(plant_key, X[:, lane]),
                                       CMD[:, lane],
                                       (WIND[0, lane], WIND[1, lane], WIND[2, lane]),
                                       plant_p, dt)
                    for i in range(n_state):
                        X[i, lane] = xs[i]
