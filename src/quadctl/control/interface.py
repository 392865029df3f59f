"""The controller interface: what every controller, built-in or a user's, provides.

A controller is a discrete-time system with explicit state (STYLE 2). It is one class, a
subclass of `Controller`, whose fields are the keys of a scenario's ``[controller]`` section
(validated like every other section) and whose class attributes describe its compiled step:

``kind``
    The value of ``controller.kind`` that selects it (a pydantic ``Literal`` field).
``step``
    ``step(cp, cs, t, y, r, u, internals, work)``, compiled with numba (`compiled`): reads the
    flat parameter vector `cp`, advances the state vector `cs` in place over one control period,
    writes the input ``u = [u1, u2, u3, u4]`` (eq. (4) of Lee, Kim & Sastry (2009), held over the
    next control period) and the values of its `internals` (logged at every row). `y` is the
    measurement (layout `Y_*` below), `r` the reference with its derivatives (`R_*`), `work` a
    scratch array of `work_size` floats. It must not allocate arrays (none is needed), so that
    it costs what its arithmetic costs.
``internals``
    Names of the values it logs (columns of timeseries.csv).
``init(model, control_period, x0) -> (cp, cs)``
    Its parameter and initial state vectors, from the controller's nominal model of the vehicle
    (`quadctl.plant.params.ModelParams`), the control period [s] and the initial true state.
``uses_rotation``
    True if its step reads the rotation matrix and body rates (`Y_R`, `Y_OMEGA`); they are then
    computed from the measured angles and rates at every step.
``step_lanes`` (optional)
    ``step_lanes(cp, CS, t, Y, r, U, INT, W, n)``: `step` for lanes 0..n-1 of a lane group
    (`quadctl.sim.lanes`), structure of arrays: column l of CS, Y, U, INT, W (each with
    `quadctl._jit.LANES` columns) is lane l's state, measurement, output, internals and work;
    `r` is shared. Written so that LLVM vectorises its loop over lanes, and giving `step`'s bits;
    a lane it cannot compute so must come out with a non-finite u (the engine then takes that
    lane's step with `step`). Without it, the engine calls `step` lane by lane.
``output``
    What the step writes into its 4-float output `u`, i.e. where it enters the plant's actuator
    chain (`OUTPUTS`): ``"u"`` (default) the paper's inputs u1..u4 of eq. (4) in the
    normalisation of the controller's model; ``"wrench"`` the body wrench (collective thrust T
    [N], moments Mx, My, Mz [N m] about the body axes); ``"thrusts"`` the four rotor thrusts
    F1..F4 [N]. The loop is specialised on it at compile time: a wrench or thrusts enter the
    chain after the stages they skip (docs/vehicles.md, "The actuator chain").

The engine never names a concrete controller: it compiles its loop once per controller class
(specialised on `kernel_key`, so a user's step is inlined like ours) and caches it on disk.
"""

from __future__ import annotations

import hashlib
import inspect
from pathlib import Path
from typing import ClassVar

import numpy as np
from numba import njit, types
from pydantic import field_serializer
from numba.extending import typeof_impl

from quadctl._jit import ERROR_MODEL
from quadctl._params import Params

# ---------------------------------------------------------------------------------------------
# Layout of the measurement y handed to a controller's step (N_Y floats). The first 12 are the
# sensor's output (eq. (41): noisy configuration and estimated rates); the rest are derived from
# that same sample when the controller asks for them (`uses_rotation`).
Y_POS = 0        # x, y, z [m] (measured)
Y_EULER = 3      # phi, theta, psi [rad] (measured)
Y_VEL = 6        # dx, dy, dz [m/s] (true, filtered or raw, per the sensor's `rates`)
Y_EULER_RATES = 9  # dphi, dtheta, dpsi [rad/s]
Y_R = 12         # R(phi, theta, psi) of eq. (1), row-major 3x3: R = Rz(psi) Ry(theta) Rx(phi)
Y_OMEGA = 21     # body angular velocity [p, q, r] [rad/s] from the Euler rates (Z-Y-X)
N_Y = 24

# Layout of the reference r (N_R floats): the desired position and its first four derivatives,
# and the desired yaw with two.
R_POS = 0        # x_d, y_d, z_d [m]
R_VEL = 3        # first derivative [m/s]
R_ACC = 6        # second [m/s^2]
R_JERK = 9       # third [m/s^3]
R_SNAP = 12      # fourth [m/s^4]
R_PSI = 15       # psi_d [rad]
R_DPSI = 16      # psi_d' [rad/s]
R_DDPSI = 17     # psi_d'' [rad/s^2]
N_R = 18

DEFAULT_WORK_SIZE = 32

# Where a controller's output enters the actuator chain (`Controller.output`).
OUTPUTS = ("u", "wrench", "thrusts")

compiled = njit(cache=True, inline="always", error_model=ERROR_MODEL)
"""The decorator of a controller's step (and of the helpers it calls): numba's ``njit``, inlined
into the simulation loop, cached on disk, with numpy's error model (a division by zero gives
inf/nan, which the engine turns into a "diverged" run)."""


class KernelKey(str):
    """A controller's `kernel_key`, typed by numba as a string literal, so that the compiled
    loop is specialised on (and cached for) each controller class."""

    __slots__ = ()


@typeof_impl.register(KernelKey)
def _typeof_kernel_key(val, c):
    return types.literal(str(val))


class Controller(Params):
    """Base class of every controller's parameters (a scenario's ``[controller]`` section).

    Subclasses declare ``kind`` as a ``Literal`` field, their parameters as fields (with units
    and sources in the docstring), and the class attributes below; see
    ``docs/controllers.md`` and ``examples/controllers/pd_hover.py``.
    """

    kind: str

    @field_serializer("kind")
    def _kind_as_spec(self, kind: str) -> str:
        # A user's controller dumps the spec that finds it again (file or module path); a
        # built-in one its kind.
        cls = type(self)
        return kind if cls.source in ("builtin", "entry point") else cls.spec

    step: ClassVar = None
    step_lanes: ClassVar = None
    internals: ClassVar[tuple] = ()
    uses_rotation: ClassVar[bool] = False
    output: ClassVar[str] = "u"
    work_size: ClassVar[int] = DEFAULT_WORK_SIZE
    # Where the class came from, set by the registry: "builtin", an entry point, a module or a
    # file. `spec` resolves the class again in another process (a Dask worker).
    source: ClassVar[str] = "builtin"
    spec: ClassVar[str] = ""
    source_digest: ClassVar[str] = ""   # hash of a user's source file(s) when registered

    @property
    def name(self) -> str:
        """The controller's name in summaries and tables (its kind, or a variant of it)."""
        return self.kind

    @property
    def gr_hat_index(self) -> int:
        """Index of the internal "g_r_hat" (a ground-effect estimate), else -1."""
        names = tuple(self.internals)
        return names.index("g_r_hat") if "g_r_hat" in names else -1

    def init(self, model, control_period: float, x0: np.ndarray):
        """(cp, cs): the parameter vector and initial state vector of `step`."""
        raise NotImplementedError(f"{type(self).__name__}.init(model, control_period, x0)")

    def hover_output(self, model) -> np.ndarray:
        """The output (4 floats, in the units of `output`) that holds the controller's model in
        hover: u = (g, 0, 0, 0); the wrench (m g, 0, 0, 0); the thrusts m g / 4 each (the
        model's symmetric vehicle). The actuators receive it until the first command arrives
        under a computation delay (``sim.delay_steps``). Override it for another rest command.
        """
        mg = model.mass * model.g
        if self.output == "wrench":
            return np.array([mg, 0.0, 0.0, 0.0])
        if self.output == "thrusts":
            return np.full(4, 0.25 * mg)
        return np.array([model.g, 0.0, 0.0, 0.0])

    def to_arrays(self, model, control_period: float, x0: np.ndarray):
        """`init`, checked: two 1-D float64 arrays (cs may be empty)."""
        out = self.init(model, control_period, np.asarray(x0, dtype=float))
        if not (isinstance(out, tuple) and len(out) == 2):
            raise ControllerInterfaceError(
                f"controller '{self.kind}': init() must return (cp, cs), two arrays; got "
                f"{type(out).__name__}")
        cp, cs = (np.ascontiguousarray(np.asarray(a, dtype=np.float64)).reshape(-1) for a in out)
        if cp.size == 0:
            cp = np.zeros(1)
        return cp, cs.copy()

    @classmethod
    def kernel_key(cls) -> KernelKey:
        """The literal the compiled loop is specialised on: the kind for a built-in controller;
        for a user's, its spec with a hash of the source file(s) that define the class and its
        step, taken when it was registered, so that an edited controller is compiled afresh
        instead of running stale from the cache."""
        if cls.source == "builtin":
            return KernelKey(cls.model_fields["kind"].default)
        digest = cls.__dict__.get("source_digest") or source_hash(cls)
        # The file and class, not the spec: one class reached as a file, a module or an entry
        # point is one compiled loop.
        try:
            where = inspect.getsourcefile(cls) or cls.__module__
        except TypeError:
            where = cls.__module__
        return KernelKey(f"{where}:{cls.__qualname__}@{digest}")

    def __reduce__(self):
        # A user's class may live in a module loaded from a file, which another process cannot
        # import by name: rebuild it there from its spec (see quadctl.control.registry).
        from quadctl.control.registry import _rebuild

        cls = type(self)
        spec = self.kind if cls.source in ("builtin", "entry point") else cls.spec
        return (_rebuild, (spec, self.model_dump(mode="python")))


class ControllerInterfaceError(ValueError):
    """A controller class or its step does not satisfy the interface (one-line message)."""


def source_hash(cls) -> str:
    """Hash of the file that defines `cls` (and of its step's file, if another)."""
    h = hashlib.sha1()
    files = []
    for obj in (cls, getattr(cls.step, "py_func", cls.step)):
        try:
            f = inspect.getsourcefile(obj)
        except TypeError:
            f = None
        if f and f not in files:
            files.append(f)
    for f in files:
        h.update(Path(f).read_bytes())
    return h.hexdigest()[:12]
