"""The plant interface: what the engine asks of a vehicle model, and the registry of plants.

A plant is a subclass of `Plant` (a scenario's ``[plant]`` section; ``kind`` selects it) with
compiled functions as class attributes. The engine calls them through the dispatch functions
below, specialised at compile time on the plant's `kernel_key` (a string literal), so the
simulation loop names no plant and each plant's functions are inlined into it:

``state(a)``
    The plant's state tuple of a state array (the loop keeps the state in a tuple, in
    registers).
``config(x, p)``
    The paper's 12-state [x, y, z, phi, theta, psi, x', y', z', phi', theta', psi'] of the
    plant's state `x` (a tuple): what the sensor measures, the divergence rules and the metrics
    read, and the ``x .. dpsi`` columns of timeseries.csv.
``actuate(u, x, p, cmd)``
    The actuator chain from the controller's input u = [u1, u2, u3, u4] (eq. (4), in the
    controller's normalisation) to the command `cmd` the plant integrates (held over the
    control period); it may replace u by what the actuators realise (rotor limits) and returns
    (the largest rotor force it asks for [N], whether a limit clipped the command).
``actuate_wrench(w, x, p, cmd)``, ``actuate_thrusts(f, x, p, cmd)`` (optional)
    The same chain entered further down, for a controller whose `output` is a body wrench
    w = [T, Mx, My, Mz] [N, N m] or four rotor thrusts f [N]
    (`quadctl.control.interface.OUTPUTS`); the array is replaced by what the actuators realise,
    in the paper's u of the controller's model (as `actuate` does), so that the record and the
    input metrics read the same units whatever the controller outputs. A plant without them
    (None) accepts only ``output = "u"``, and a scenario that pairs it with another output is
    refused when it is loaded.
``advance(t, x, cmd, wind, p, h)``
    One integration step of length h from t with cmd and the wind (wx, wy, wz) held; returns the
    new state tuple.
``advance_lanes(t, X, XN, CMD, WIND, p, h, n)`` (optional)
    `advance` for lanes 0..n-1 of a lane group (`quadctl.sim.lanes`), structure of arrays:
    column l of X (n_state, lanes), CMD (4, lanes) and WIND (3, lanes) is lane l's state,
    command and wind; the new states go to XN. Written so that LLVM vectorises its loop over
    lanes; a lane it cannot compute exactly as `advance` does must come out non-finite (the
    engine then recomputes that lane with `advance`). Without it, the engine calls `advance`
    lane by lane. The lanes share t: in the vector environment (`quadctl.envs`) they may be at
    different control steps, so a plant with `advance_lanes` must not depend on t (the built-in
    plants do not: what varies in time, the command and the wind, are arguments).
``env_lanes`` (a bool, default False)
    Whether the vector environment (`quadctl.envs`) advances this plant in lanes, groups of
    rows at a time (`advance_lanes`), rather than row by row with `advance`. A group costs a
    copy of each row's state in and out, and the rows' other stages then run a group apart,
    out of the L1 cache: it pays for a heavy step (the rigid body's, 1.3x per environment-step
    on AMD Zen 1), not for the paper's 12-state RK4 (0.93x there). (0.7.3)
``config_lanes(xs, i, p)`` (optional)
    `config` of lane i of a lane group, read from the flat view ``xs = X.reshape(-1)`` of its
    states (`quadctl._jit.lane`): the metrics and the sensor of the lane loop read it for all
    lanes in one loop that LLVM vectorises. Without it, the engine calls `config` once per
    lane and step into an array the stages read (`plant_configs_fill`).
``actuate_lanes(U, CMD, p, FM, SAT, active, n)`` (optional)
    `actuate` for lanes 0..n-1 (the controller's output u): column l of U and CMD, FM[l] the
    largest rotor force, SAT[l] 1.0 if a limit clipped (lanes not `active` may be computed, but
    need not be). Without it, or for another controller output, the engine calls the chain's
    entry lane by lane.
``realised(u, cmd, p)``
    The input the vehicle receives, in its own normalisation (4 values), for the input metrics.
``ground(z, p)``
    The ground-effect acceleration g_r(z) of eq. (3) the plant applies (0 when off).
``extras(x, cmd, wind, p, out, k)``
    Row k of the plant's extra time-series columns (`extra_names`).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from numba import types
from numba.extending import overload

from quadctl._jit import LANES, lane12
from quadctl._params import Params
from quadctl.control.interface import KernelKey

_PLANTS: dict[str, type] = {}
# The plant function that takes each kind of controller output (`Controller.output`).
_ENTRY = {"u": "actuate", "wrench": "actuate_wrench", "thrusts": "actuate_thrusts"}


class Plant(Params):
    """Base class of a plant's parameters; see the module docstring for the interface."""

    kind: str

    state: ClassVar = None
    config: ClassVar = None
    actuate: ClassVar = None
    actuate_wrench: ClassVar = None
    actuate_thrusts: ClassVar = None
    advance: ClassVar = None
    advance_lanes: ClassVar = None
    env_lanes: ClassVar[bool] = False
    config_lanes: ClassVar = None
    actuate_lanes: ClassVar = None
    realised: ClassVar = None
    ground: ClassVar = None
    extras: ClassVar = None
    extra_names: ClassVar[tuple] = ()

    @classmethod
    def kernel_key(cls) -> KernelKey:
        return KernelKey(cls.model_fields["kind"].default)

    @classmethod
    def accepts(cls, output: str) -> bool:
        """Whether the actuator chain can be entered with a controller output of this kind
        ("u", "wrench" or "thrusts")."""
        return getattr(cls, _ENTRY[output]) is not None

    def to_array(self, model=None) -> np.ndarray:
        """The flat parameter vector `p` of the compiled functions; `model` is the controller's
        nominal model of the vehicle (what its inputs are normalised by)."""
        raise NotImplementedError

    def initial_state(self, x0: np.ndarray) -> np.ndarray:
        """The plant's initial state from the paper's 12-state `x0`."""
        raise NotImplementedError

    def nominal_model(self):
        """The controller's default model of this vehicle (`ModelParams`)."""
        raise NotImplementedError


def register_plant(cls):
    """Register a plant class under its kind (a class decorator)."""
    for name in ("state", "config", "actuate", "advance", "realised", "ground", "extras"):
        if getattr(cls, name, None) is None:
            raise TypeError(f"plant {cls.__name__}: missing compiled function {name}")
    _PLANTS[cls.model_fields["kind"].default] = cls
    return cls


def plant_kinds() -> list[str]:
    _load_builtins()
    return list(_PLANTS)


def plant_class(kind: str):
    _load_builtins()
    if kind not in _PLANTS:
        raise ValueError(f"unknown plant kind {kind!r}; allowed: {', '.join(_PLANTS)}")
    return _PLANTS[kind]


def _load_builtins():
    import quadctl.plant.euler  # noqa: F401  (registers "euler")
    import quadctl.plant.rigid_body_plant  # noqa: F401  (registers "rigid-body")


def _plant(key):
    return plant_class(str(key))


# --- dispatch: plain Python bodies, and overloads that resolve them at compile time ----------

def plant_state(key, a):
    return _plant(key).state(a)


def plant_config(key, x, p):
    return _plant(key).config(x, p)


def plant_actuate(key, u, x, p, cmd):
    return _plant(key).actuate(u, x, p, cmd)


def plant_actuate_output(key, output, u, x, p, cmd):
    """The actuator chain entered at the controller's `output` ("u", "wrench", "thrusts"):
    the plant's `actuate`, `actuate_wrench` or `actuate_thrusts`. Compiled, both keys are
    string literals and this is that function, chosen at compile time."""
    return getattr(_plant(key), _ENTRY[str(output)])(u, x, p, cmd)


def plant_advance(key, t, x, cmd, wind, p, h):
    return _plant(key).advance(t, x, cmd, wind, p, h)


def plant_advance_lanes(key, t, X, XN, CMD, WIND, p, h, n):
    """The plant's `advance_lanes`, or its `advance` lane by lane."""
    f = _plant(key).advance_lanes
    if f is not None:
        f(t, X, XN, CMD, WIND, p, h, n)
        return
    cls = _plant(key)
    for lane in range(n):
        x = cls.advance(t, cls.state(X[:, lane]), CMD[:, lane],
                        (WIND[0, lane], WIND[1, lane], WIND[2, lane]), p, h)
        for i in range(len(x)):
            XN[i, lane] = x[i]


def plant_env_lanes(key):
    """Whether the vector environment advances this plant in lanes: its `env_lanes`, if it has
    `advance_lanes`. Read when compiling (`quadctl.envs.kernel._plants_of_rows` picks the
    environment step's loop with it), not from compiled code."""
    cls = _plant(key)
    return bool(cls.env_lanes and cls.advance_lanes is not None)


def plant_config_lane(key, X, xs, i, p):
    """`config` of lane i of a lane group's states X (xs: its flat view): the plant's
    `config_lanes`, or its `config` of the lane's column."""
    cls = _plant(key)
    if cls.config_lanes is not None:
        return cls.config_lanes(xs, i, p)
    return cls.config(cls.state(X[:, i]), p)


def plant_configs_fill(key, X, CF, p, n):
    """For a plant without `config_lanes`: the configurations of lanes 0..n-1 of X (its
    `config`, lane by lane) into the columns of CF (12, LANES), once per control step, for the
    stages that read them (`plant_config_at`); nothing for a plant with `config_lanes`."""
    cls = _plant(key)
    if cls.config_lanes is not None:
        return
    for i in range(n):
        c = cls.config(cls.state(X[:, i]), p)
        for j in range(12):
            CF[j, i] = c[j]


def plant_config_at(key, xs, cfs, i, p):
    """The configuration of lane i this step: the plant's `config_lanes` of the states' flat
    view xs, or the column `plant_configs_fill` put into CF (flat view cfs)."""
    cls = _plant(key)
    if cls.config_lanes is not None:
        return cls.config_lanes(xs, i, p)
    return tuple(cfs[j * LANES + i] for j in range(12))


def plant_actuate_lanes(key, output, X, U, CMD, p, FM, SAT, active, n):
    """The actuator chain for lanes 0..n-1 (`quadctl.sim.lanes`): the plant's `actuate_lanes`
    for the output "u", else the entry of `plant_actuate_output` lane by lane (active lanes
    only)."""
    cls = _plant(key)
    if str(output) == "u" and cls.actuate_lanes is not None:
        cls.actuate_lanes(U, CMD, p, FM, SAT, active, n)
        return
    entry = getattr(cls, _ENTRY[str(output)])
    for i in range(n):
        if active[i]:
            f_max, saturated = entry(U[:, i], cls.state(X[:, i]), p, CMD[:, i])
            FM[i] = f_max
            SAT[i] = 1.0 if saturated else 0.0


def plant_realised(key, u, cmd, p):
    return _plant(key).realised(u, cmd, p)


def plant_ground(key, z, p):
    return _plant(key).ground(z, p)


def plant_extras(key, x, cmd, wind, p, out, k):
    return _plant(key).extras(x, cmd, wind, p, out, k)


def _literal_plant(key):
    if not isinstance(key, types.StringLiteral):
        return None
    return plant_class(key.literal_value)


@overload(plant_state)
def _ol_state(key, a):
    cls = _literal_plant(key)
    if cls is None:
        return None
    f = cls.state

    def impl(key, a):
        return f(a)
    return impl


@overload(plant_config)
def _ol_config(key, x, p):
    cls = _literal_plant(key)
    if cls is None:
        return None
    f = cls.config

    def impl(key, x, p):
        return f(x, p)
    return impl


@overload(plant_actuate)
def _ol_actuate(key, u, x, p, cmd):
    cls = _literal_plant(key)
    if cls is None:
        return None
    f = cls.actuate

    def impl(key, u, x, p, cmd):
        return f(u, x, p, cmd)
    return impl


@overload(plant_actuate_output)
def _ol_actuate_output(key, output, u, x, p, cmd):
    cls = _literal_plant(key)
    if cls is None or not isinstance(output, types.StringLiteral):
        return None
    f = getattr(cls, _ENTRY[output.literal_value])
    if f is None:
        raise TypeError(f"plant kind {cls.model_fields['kind'].default!r} does not take a "
                        f"controller output {output.literal_value!r}")

    def impl(key, output, u, x, p, cmd):
        return f(u, x, p, cmd)
    return impl


@overload(plant_advance)
def _ol_advance(key, t, x, cmd, wind, p, h):
    cls = _literal_plant(key)
    if cls is None:
        return None
    f = cls.advance

    def impl(key, t, x, cmd, wind, p, h):
        return f(t, x, cmd, wind, p, h)
    return impl


@overload(plant_advance_lanes)
def _ol_advance_lanes(key, t, X, XN, CMD, WIND, p, h, n):
    cls = _literal_plant(key)
    if cls is None:
        return None
    if cls.advance_lanes is not None:
        f = cls.advance_lanes

        def impl(key, t, X, XN, CMD, WIND, p, h, n):
            f(t, X, XN, CMD, WIND, p, h, n)
        return impl
    state = cls.state
    advance = cls.advance

    def impl_by_lane(key, t, X, XN, CMD, WIND, p, h, n):
        for lane in range(n):
            x = advance(t, state(X[:, lane]), CMD[:, lane],
                        (WIND[0, lane], WIND[1, lane], WIND[2, lane]), p, h)
            for i in range(len(x)):
                XN[i, lane] = x[i]
    return impl_by_lane


@overload(plant_config_lane)
def _ol_config_lane(key, X, xs, i, p):
    cls = _literal_plant(key)
    if cls is None:
        return None
    if cls.config_lanes is not None:
        f = cls.config_lanes

        def impl(key, X, xs, i, p):
            return f(xs, i, p)
        return impl
    state = cls.state
    config = cls.config

    def impl_by_lane(key, X, xs, i, p):
        return config(state(X[:, i]), p)
    return impl_by_lane


@overload(plant_configs_fill)
def _ol_configs_fill(key, X, CF, p, n):
    cls = _literal_plant(key)
    if cls is None:
        return None
    if cls.config_lanes is not None:
        def none(key, X, CF, p, n):
            return None
        return none
    state = cls.state
    config = cls.config

    def impl(key, X, CF, p, n):
        for i in range(n):
            c = config(state(X[:, i]), p)
            for j in range(12):
                CF[j, i] = c[j]
    return impl


@overload(plant_config_at)
def _ol_config_at(key, xs, cfs, i, p):
    cls = _literal_plant(key)
    if cls is None:
        return None
    if cls.config_lanes is not None:
        f = cls.config_lanes

        def impl(key, xs, cfs, i, p):
            return f(xs, i, p)
        return impl

    def impl_filled(key, xs, cfs, i, p):
        return lane12(cfs, i)
    return impl_filled


@overload(plant_actuate_lanes)
def _ol_actuate_lanes(key, output, X, U, CMD, p, FM, SAT, active, n):
    cls = _literal_plant(key)
    if cls is None or not isinstance(output, types.StringLiteral):
        return None
    if output.literal_value == "u" and cls.actuate_lanes is not None:
        f = cls.actuate_lanes

        def impl(key, output, X, U, CMD, p, FM, SAT, active, n):
            f(U, CMD, p, FM, SAT, active, n)
        return impl
    entry = getattr(cls, _ENTRY[output.literal_value])
    if entry is None:
        raise TypeError(f"plant kind {cls.model_fields['kind'].default!r} does not take a "
                        f"controller output {output.literal_value!r}")
    state = cls.state

    def impl_by_lane(key, output, X, U, CMD, p, FM, SAT, active, n):
        for i in range(n):
            if active[i]:
                f_max, saturated = entry(U[:, i], state(X[:, i]), p, CMD[:, i])
                FM[i] = f_max
                SAT[i] = 1.0 if saturated else 0.0
    return impl_by_lane


@overload(plant_realised)
def _ol_realised(key, u, cmd, p):
    cls = _literal_plant(key)
    if cls is None:
        return None
    f = cls.realised

    def impl(key, u, cmd, p):
        return f(u, cmd, p)
    return impl


@overload(plant_ground)
def _ol_ground(key, z, p):
    cls = _literal_plant(key)
    if cls is None:
        return None
    f = cls.ground

    def impl(key, z, p):
        return f(z, p)
    return impl


@overload(plant_extras)
def _ol_extras(key, x, cmd, wind, p, out, k):
    cls = _literal_plant(key)
    if cls is None:
        return None
    f = cls.extras

    def impl(key, x, cmd, wind, p, out, k):
        f(x, cmd, wind, p, out, k)
    return impl
