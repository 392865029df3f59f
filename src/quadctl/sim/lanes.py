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

from quadctl._jit import (
    ERROR_MODEL, LANES, borrow, column, fixed_tuple, flat, hot, lane12, put,
)
from quadctl._jit import lane as at

from quadctl.control.interface import N_Y
from quadctl.control.registry import controller_for_key
from quadctl.plant.interface import (
    plant_actuate_lanes, plant_advance, plant_advance_lanes, plant_config_at, plant_configs_fill,
    plant_ground,
    plant_realised, plant_state,
)
from quadctl.reference.smoothstep import N_REF, reference_at
from quadctl.sensors.estimation import (
    N_SENSOR_PARAMS, N_SENSOR_STATE, SP_NOISY, SP_SIGMA, complete_measurement, measure_row,
    sensor_init_row,
)
from quadctl.sensors.lanerng import normals_block
from quadctl.sim.kernel import (
    M_T_END, N_METRICS, N_SIM_PARAMS, SP_DELAY, SP_DT, SP_FULL, SP_GR, SP_NCTRL, SP_NINT,
    SP_NSUB, SP_WIND, STATUS_COMPLETED, STATUS_NONFINITE_INPUT, _controller_step_compiled,
    controller_output, controller_step, delay_command, delay_init, metrics_init, terminate,
    update_metrics,
)
from quadctl.wind.models import (
    N_WIND_PARAMS, N_WIND_STATE, WP_GUST, WP_GUST_D, WP_GUST_T0, WP_TURB, gust_shape,
    wind_init_row, wind_step_row,
)


def controller_step_lanes(key, cp, CS, t, Y, r, U, INT, W, n):
    """The `step_lanes` of the controller whose kernel key is `key`, for lanes 0..n-1; False
    (and nothing done) if it has none. Compiled, `key` is a literal and this is resolved at
    compile time."""
    f = controller_for_key(key).step_lanes
    if f is None:
        return False
    f(cp, CS, t, Y, r, U, INT, W, n)
    return True


def controller_step_alone(key, cp, cs, t, y, r, u, internals, work):
    """`kernel.controller_step`, compiled as a function of its own and called, for the lane
    loop's scalar fall-back: numba's inlining copies a tree anew at every site, and the lane
    loop then need not take in the controller's whole step (a kind's first compile 4-7 %
    shorter; docs/engine.md, "Compile time")."""
    controller_step(key, cp, cs, t, y, r, u, internals, work)


# The same typing function as `kernel.controller_step`'s, registered without inlining.
overload(controller_step_alone)(_controller_step_compiled)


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
def run_lanes(plant_key, x0, plant_p, waypoints, knots, psi_d, sensor_p, pcg, wind_pcg,
              wind_p, ctrl_key, ctrl_p, ctrl_s0, n_work, sim_p, n, status, rows, metrics,
              final_x, final_u, final_int):
    """Simulate the first `n` lanes of a group of one scenario, recording metrics only.

    The arguments are those of `quadctl.sim.kernel.run_mission` for one run, except: `pcg` is
    the (4, LANES) state array of the lanes' measurement-noise Generators
    (`quadctl.sensors.lanerng.pcg_seeded`, or `pcg_lanes` of Generators; advanced in place, to
    be put back with `pcg_restore`), `wind_pcg` that of their wind Generators
    (`quadctl.sim.engine.wind_generator`), `ctrl_s0` is the controller's initial state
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
    # The group's metrics and final rows, structure of arrays like the rest (a lane's column is
    # written by the vectorised metrics loop), copied out to the caller's rows at the end.
    M = np.zeros((N_METRICS, LANES))
    FX = np.zeros((12, LANES))
    FU = np.zeros((4, LANES))
    FI = np.zeros((n_int, LANES))
    FX[:, :n] = final_x[:n].T
    FU[:, :n] = final_u[:n].T
    FI[:final_int.shape[1], :n] = final_int[:n].T
    st = np.zeros(n, dtype=np.int64)
    rw = np.zeros(n, dtype=np.int64)
    _lanes(plant_key, X, np.zeros((n_state, LANES)), plant_p, waypoints, knots, psi_d, sensor_p,
           pcg, wind_pcg, wind_p, ctrl_key, ctrl_p, CS, sim_p, n, st, rw, M, FX, FU, FI,
           np.zeros((4, LANES)), np.zeros((3, LANES)), np.zeros(N_REF), np.zeros((N_Y, LANES)),
           np.zeros((N_SENSOR_STATE, LANES)), np.zeros((4, LANES)), np.zeros((6, LANES)),
           np.zeros((n_int, LANES)), np.zeros((max(n_work, 1), LANES)),
           np.zeros((N_WIND_STATE, LANES)), np.ones(LANES, dtype=np.bool_),
           np.zeros((ctrl_s0.size, LANES)),
           np.zeros((4 * max(int(sim_p[SP_DELAY]), 1), LANES)), np.zeros((N_F, LANES)),
           np.zeros((6, LANES)), np.zeros((12, LANES)))
    status[:n] = st
    rows[:n] = rw
    metrics[:n] = M[:, :n].T
    final_x[:n] = FX[:, :n].T
    final_u[:n] = FU[:, :n].T
    final_int[:n] = FI[:final_int.shape[1], :n].T


# Rows of the per-lane values of a step (F, LANES columns).
F_STATUS = 0
F_KEEP = 1
F_BAD = 2
F_FINITE = 3
F_FMAX = 4
F_SAT = 5
N_F = 6


@hot
def _put_final(fxs, fus, row, c, u):
    """The final row of a lane (its `row` in the flat views of FX, FU): configuration c (12)
    and input u (4), entry by entry (a tuple indexed in a loop would be a `switch`)."""
    put(fxs, row, 0, c[0])
    put(fxs, row, 1, c[1])
    put(fxs, row, 2, c[2])
    put(fxs, row, 3, c[3])
    put(fxs, row, 4, c[4])
    put(fxs, row, 5, c[5])
    put(fxs, row, 6, c[6])
    put(fxs, row, 7, c[7])
    put(fxs, row, 8, c[8])
    put(fxs, row, 9, c[9])
    put(fxs, row, 10, c[10])
    put(fxs, row, 11, c[11])
    put(fus, row, 0, u[0])
    put(fus, row, 1, u[1])
    put(fus, row, 2, u[2])
    put(fus, row, 3, u[3])


@hot
def _end(lane, status, k, t, st, rw, M, active):
    """Lane `lane` ends at control step k (time t) with `status`, as `kernel.run_mission` ends
    a run: k rows completed (a lane still running at the end has the last step's k + 1, set
    after the loop); returns 1."""
    st[lane] = status
    rw[lane] = k
    M[M_T_END, lane] = t
    active[lane] = False
    return 1


@hot
def _normals6(es, i):
    """Lane i's six normals, rows 0-5 of the flat view es of a (6, LANES) array."""
    return (es[at(0, i)], es[at(1, i)], es[at(2, i)], es[at(3, i)], es[at(4, i)], es[at(5, i)])


@hot
def _finite_sum12(x):
    """Whether the 12-tuple x is finite, from the finiteness of its sum: a NaN or an infinity
    in x makes the sum NaN or infinite. (A sum of finite values that overflows reads as not
    finite; that lane is then recomputed by the scalar step, which gives the same bits.)"""
    return math.isfinite(x[0] + x[1] + x[2] + x[3] + x[4] + x[5] + x[6] + x[7] + x[8] + x[9]
                         + x[10] + x[11])


@hot
def advance_period_lanes(plant_key, t, X, XN, CMD, WIND, plant_p, dt, n_sub, active, fs, n):
    """The plants of lanes 0..n-1 over one control period from time t: n_sub steps of the
    plant's `advance_lanes` with the commands CMD and the winds WIND held (column l: lane l).
    A running lane whose new state is not finite is recomputed by the scalar step, as
    `kernel.run_mission` takes it (the lane loop's formula does not apply there, or the run
    diverges); then the new states become the states (the arrays swap: returns (X, XN), X
    holding the states at the period's end; a lane that is not `active` goes on being
    computed, and nothing reads it). fs is the flat view of the step's flags F (row F_FINITE).
    The batch engine's lane loop and the vector environment's step (`quadctl.envs.kernel`)
    both advance their plants with it."""
    n_state = X.shape[0]
    for j in range(n_sub):
        tj = t + j * dt
        plant_advance_lanes(plant_key, tj, X, XN, CMD, WIND, plant_p, dt, n)
        xn = flat(XN)
        redo = 0
        if n_state == 12:
            # The paper's 12-state: the lane's column in registers (`quadctl._jit.lane12`).
            for i in range(n):
                ok = _finite_sum12(lane12(xn, i))
                fs[at(F_FINITE, i)] = 1.0 if ok else 0.0
                redo += 1 if active[i] and not ok else 0
        else:
            for i in range(n):
                fs[at(F_FINITE, i)] = 1.0
            for m in range(n_state):
                for i in range(n):
                    ok = math.isfinite(xn[at(m, i)])
                    fs[at(F_FINITE, i)] = fs[at(F_FINITE, i)] if ok else 0.0
            for i in range(n):
                redo += 1 if active[i] and fs[at(F_FINITE, i)] == 0.0 else 0
        if redo != 0:
            for lane in range(n):
                if active[lane] and fs[at(F_FINITE, lane)] == 0.0:
                    # The command as an array of its own: `advance` is then called with the
                    # argument types of the scalar loop (`kernel.advance`), and numba
                    # compiles it once for both (docs/engine.md, "Compile time").
                    x = plant_advance(plant_key, tj, plant_state(plant_key, X[:, lane]),
                                      np.ascontiguousarray(CMD[:, lane]),
                                      (WIND[0, lane], WIND[1, lane], WIND[2, lane]),
                                      plant_p, dt)
                    for m in range(n_state):
                        XN[m, lane] = x[m]
        X, XN = XN, X
    return X, XN


@njit(cache=True, nogil=True, error_model=ERROR_MODEL)
def _lanes(plant_key, X, XN, plant_p, waypoints, knots, psi_d, sensor_p, pcg, wind_pcg,
           wind_p, ctrl_key, ctrl_p, CS, sim_p, n, st, rw, M, FX, FU, FI, CMD, WIND, r, Y, S,
           U, E, INT, W, WS, active, CS0, Q, F, EW, CF):
    """The lock-step loop of `run_lanes`, with its scratch arrays passed in by it and borrowed
    (`quadctl._jit.borrow`): structure of arrays, column l of X, XN (state), CMD (the plant's
    command), WIND, Y (measurement), S (sensor state), U (controller output), E (noise), INT,
    W, WS, CS (controller internals, work and state, wind state), M (metrics), FX, FU, FI (the
    final row) for lane l, each with LANES columns (CS0: the controller states before the step;
    Q: the queues of a computation delay; F: per-lane flags of the step; EW: the wind's
    normals; CF: the configurations, for a plant without `config_lanes`); entry l of st, rw,
    active (whether lane l still runs).

    Every stage that is a few operations per lane is one loop over all the lanes, written on
    the flat views (`quadctl._jit.lane`) and on rows (`quadctl._jit.column`) of the same
    kernels the single run calls, so that LLVM vectorises it; a lane that has ended is computed
    with the others but keeps nothing (its row's `keep` is off). What needs a lane by lane pass
    (a lane ends; a lane's controller output or new state is not finite and takes the scalar
    step) is counted in the vector loop that finds it, and the pass runs only when the count is
    not zero: in most steps of most groups, never."""
    X = borrow(X)
    XN = borrow(XN)
    pcg = borrow(pcg)
    wind_pcg = borrow(wind_pcg)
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
    M = borrow(M)
    FX = borrow(FX)
    FU = borrow(FU)
    FI = borrow(FI)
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
    CS0 = borrow(CS0)
    Q = borrow(Q)
    F = borrow(F)
    EW = borrow(EW)
    xs = flat(X)
    ys = flat(Y)
    ss = flat(S)
    es = flat(E)
    us = flat(U)
    cs = flat(CMD)
    its = flat(INT)
    css = flat(CS)
    cs0 = flat(CS0)
    ms = flat(M)
    fxs = flat(FX)
    fus = flat(FU)
    fis = flat(FI)
    # Per-lane values of a step, rows of F (read through its flat view fs, like the others):
    # the step's status, the lane keeps its row, the lane has a non-finite result, its new state
    # is finite, the largest rotor force and whether a limit clipped.
    fs = flat(F)
    ews = flat(EW)
    CF = borrow(CF)
    cfs = flat(CF)
    wss = flat(WS)
    winds = flat(WIND)
    for lane in range(n, LANES):
        active[lane] = False
    n_cs = CS.shape[0]
    n_delay = int(sim_p[SP_DELAY])
    output = controller_output(ctrl_key)
    dt = sim_p[SP_DT]
    n_sub = int(sim_p[SP_NSUB])
    Tc = sim_p[SP_NSUB] * sim_p[SP_DT]
    n_ctrl = int(sim_p[SP_NCTRL])
    n_int = int(sim_p[SP_NINT])
    gr_row = max(int(sim_p[SP_GR]), 0)
    has_gr = sim_p[SP_GR] >= 0.0
    noisy = sensor_p[SP_NOISY] != 0.0
    # The settings as tuples: values the lane loops read are then known not to change inside
    # them (an array could alias the arrays the loops write), which lets LLVM vectorise them.
    sim_t = fixed_tuple(sim_p, N_SIM_PARAMS)
    sensor_t = fixed_tuple(sensor_p, N_SENSOR_PARAMS)
    windy = sim_p[SP_WIND] != 0.0
    wind_t = fixed_tuple(wind_p, N_WIND_PARAMS)
    turbulent = windy and wind_t[WP_TURB] != 0.0
    for lane in range(n):
        metrics_init(M[:, lane])
        if n_delay != 0:
            delay_init(Q[:, lane], sim_p)
    if windy:
        # The Dryden filters' initial states (`wind_init`), from each lane's own wind stream.
        if turbulent:
            normals_block(wind_pcg, active, EW, 6, n)
        for i in range(n):
            wind_init_row(wind_t, wss, column(i, True), _normals6(ews, i))
    n_active = n
    k_last = 0
    for k in range(n_ctrl + 1):
        t = k * Tc
        reference_at(t, waypoints, knots, psi_d, r)
        # The lanes' configurations (the paper's 12-state of each plant state), once per step
        # for a plant that has no lane form of its `config` (the rigid body: atan2, asin), for
        # the three stages below that read them.
        plant_configs_fill(plant_key, X, CF, plant_p, n)
        # The termination check (in lanes), the noise of the lanes that go on (each from its own
        # stream), the measurement (in lanes).
        ending = 0
        for i in range(n):
            status = terminate(plant_config_at(plant_key, xs, cfs, i, plant_p), r, sim_t)
            fs[at(F_STATUS, i)] = status
            ending += 1 if active[i] and status != STATUS_COMPLETED else 0
        if ending != 0:
            for lane in range(n):
                status = int(fs[at(F_STATUS, lane)])
                if active[lane] and status != STATUS_COMPLETED:
                    n_active -= _end(lane, status, k, t, st, rw, M, active)
        if noisy:
            # Six normals per running lane, each lane's from its own stream (in lanes: the
            # bits of `draw_sample`'s rng.standard_normal()), times the channels' deviations.
            normals_block(pcg, active, E, 6, n)
            for j in range(6):
                sigma = sensor_t[SP_SIGMA + j]
                for i in range(n):
                    es[at(j, i)] = es[at(j, i)] * sigma if active[i] else es[at(j, i)]
        first = k == 0
        if first:
            for i in range(n):
                sensor_init_row(plant_config_at(plant_key, xs, cfs, i, plant_p), ss,
                                column(i, True))
        for i in range(n):
            measure_row(plant_config_at(plant_key, xs, cfs, i, plant_p), _normals6(es, i),
                        sensor_t, ss, ys, column(i, True), first)
        if sim_p[SP_FULL] != 0.0:
            for lane in range(n):
                if active[lane]:
                    complete_measurement(Y[:, lane])
        # The controller: in lanes if it has a lane step (a lane it cannot compute comes out
        # non-finite and takes the scalar step), else lane by lane.
        for j in range(n_cs):
            for i in range(n):
                cs0[at(j, i)] = css[at(j, i)]
        in_lanes = controller_step_lanes(ctrl_key, ctrl_p, CS, t, Y, r, U, INT, W, n)
        redo = n_active
        if in_lanes:
            redo = 0
            for i in range(n):
                ok = (math.isfinite(us[at(0, i)]) and math.isfinite(us[at(1, i)])
                      and math.isfinite(us[at(2, i)]) and math.isfinite(us[at(3, i)]))
                fs[at(F_BAD, i)] = 0.0 if ok else 1.0
                redo += 1 if active[i] and not ok else 0
        if redo != 0:
            for lane in range(n):
                if not active[lane] or (in_lanes and fs[at(F_BAD, lane)] == 0.0):
                    continue
                if in_lanes:
                    for j in range(n_cs):
                        CS[j, lane] = CS0[j, lane]
                controller_step_alone(ctrl_key, ctrl_p, CS[:, lane], t, Y[:, lane], r,
                                      U[:, lane], INT[:, lane], W[:, lane])
        # The computation delay and the wind (lane by lane, if any), the actuator chain, the
        # metrics and the final row (in lanes).
        if n_delay != 0:
            for lane in range(n):
                if active[lane]:
                    delay_command(k, U[:, lane], Q[:, lane], n_delay)
        if windy:
            # The wind over the period (`kernel.draw_wind`, in lanes): the gust's shape once,
            # each running lane's six normals from its own wind stream, the Dryden filters.
            if turbulent:
                normals_block(wind_pcg, active, EW, 6, n)
            g = (gust_shape(t, wind_t[WP_GUST_T0], wind_t[WP_GUST_D])
                 if wind_t[WP_GUST] != 0.0 else 0.0)
            for i in range(n):
                w = wind_step_row(g, wind_t, wss, column(i, active[i]), _normals6(ews, i))
                winds[at(0, i)] = w[0]
                winds[at(1, i)] = w[1]
                winds[at(2, i)] = w[2]
        plant_actuate_lanes(plant_key, output, X, U, CMD, plant_p, F[F_FMAX], F[F_SAT], active,
                            n)
        bad = 0
        for i in range(n):
            u = (us[at(0, i)], us[at(1, i)], us[at(2, i)], us[at(3, i)])
            ok = (math.isfinite(u[0]) and math.isfinite(u[1]) and math.isfinite(u[2])
                  and math.isfinite(u[3]))
            go = active[i] and ok
            fs[at(F_KEEP, i)] = 1.0 if go else 0.0
            fs[at(F_BAD, i)] = 1.0 if active[i] and not ok else 0.0
            bad += 1 if active[i] and not ok else 0
            c = plant_config_at(plant_key, xs, cfs, i, plant_p)
            g_hat = its[at(gr_row, i)] if has_gr else 0.0
            update_metrics(ms, column(i, go), k, c, r,
                           plant_realised(plant_key, u, (cs[at(0, i)], cs[at(1, i)],
                                                         cs[at(2, i)], cs[at(3, i)]), plant_p),
                           fs[at(F_FMAX, i)], fs[at(F_SAT, i)] != 0.0,
                           plant_ground(plant_key, c[2], plant_p) - g_hat, sim_t)
            _put_final(fxs, fus, column(i, go), c, u)
        for j in range(n_int):
            for i in range(n):
                put(fis, column(i, fs[at(F_KEEP, i)] != 0.0), j, its[at(j, i)])
        if bad != 0:
            for lane in range(n):
                if fs[at(F_BAD, lane)] != 0.0:
                    n_active -= _end(lane, STATUS_NONFINITE_INPUT, k, t, st, rw, M, active)
        k_last = k
        if n_active == 0 or k == n_ctrl:
            break
        X, XN = advance_period_lanes(plant_key, t, X, XN, CMD, WIND, plant_p, dt, n_sub,
                                     active, fs, n)
        xs = flat(X)
    for lane in range(n):
        if active[lane]:
            rw[lane] = k_last + 1
