"""Any quadctl controller as a policy of the environment (action "u"): an expert to compare a
learned policy with, or to collect demonstrations from.

The controller reads what it reads inside the engine's loop, the environment's raw measurement
and reference (`QuadrotorEnv.measurement`, `.reference`), and its compiled step is called as the
loop calls it (`quadctl.sim.kernel.controller_step`, specialised on the controller's kernel key).
Flown through ``QuadrotorEnv(scenario, action="u")`` from the same seed, it gives the trajectory
of ``quadctl.simulate(scenario, seed)`` bit for bit (tests/test_envs.py), as long as its inputs
stay within the "u" action bounds (they are not clipped then).

>>> import quadctl.envs as qe
>>> env = qe.QuadrotorEnv("paper-asmc-noise", overrides={"sim.duration": 1.0})
>>> policy = qe.controller_policy("paper-asmc-noise")
>>> obs, info = env.reset(seed=3)
>>> policy.reset(env)
>>> done = False
>>> while not done:
...     obs, reward, terminated, truncated, info = env.step(policy(env))
...     done = terminated or truncated
"""

from __future__ import annotations

import numpy as np

from quadctl.envs import kernel as K
from quadctl.envs.actions import EnvError


class ControllerPolicy:
    """A controller of quadctl as a policy: ``policy.reset(env)`` at each episode's start,
    then ``u = policy(env)`` at every step (the paper's u1..u4 for action "u").

    Attributes
    ----------
    controller : quadctl.control.Controller
        The controller's parameters (a scenario's ``[controller]`` section).
    internals : ndarray
        The controller's internals after the last step (named by ``controller.internals``).
    """

    def __init__(self, controller):
        output = type(controller).output
        if output != "u":
            raise EnvError(f"controller kind {controller.kind!r} outputs {output!r}; a "
                           "controller policy gives the environment's action 'u' (the paper's "
                           "u1..u4), so its output must be 'u'")
        self.controller = controller
        self._key = type(controller).kernel_key()
        self._cp = None
        self._step = None

    def reset(self, env) -> None:
        """The controller's initial state for the environment's episode: its model (the
        scenario's [model]), control period and start state, as `quadctl.simulate` builds it."""
        env = getattr(env, "unwrapped", env)
        if getattr(env, "action_mode", None) is None or env.action_mode.name != "u":
            raise EnvError("a controller policy flies an environment with action='u' (the "
                           "paper's u1..u4)")
        ctrl = self.controller
        self._cp, self._cs = ctrl.to_arrays(env.scenario.model, env.control_period,
                                            env.initial_state)
        self.internals = np.zeros(max(len(ctrl.internals), 1))
        self._work = np.zeros(max(int(ctrl.work_size), 1))
        self._u = np.zeros(4)
        core = env._core
        self._y = core.S[0, K.S_Y:K.S_Y + 24]
        self._r = core.S[0, K.S_R:K.S_R + 18]
        self._core = core
        if self._step is None:
            self._step = _fast_policy(self._key, self._cp, self._cs, self._y, self._r,
                                      self._u, self.internals, self._work)

    def __call__(self, env) -> np.ndarray:
        """The controller's input u (4 floats) at the environment's current row."""
        if self._cp is None:
            raise EnvError("call policy.reset(env) after env.reset()")
        self._step(self._key, self._cp, self._cs, self._core.t(0), self._y, self._r, self._u,
                   self.internals, self._work)
        return self._u.copy()


def _fast_policy(key, cp, cs, y, r, u, internals, work):
    from quadctl.envs.env import _fast

    # (a first call at t = -1 on copies: compiles or loads, and leaves the real state alone)
    return _fast(K.policy_step, (key, cp.copy(), cs.copy(), -1.0, y.copy(), r.copy(), u.copy(),
                                 internals.copy(), work.copy()))


def controller_policy(kind_or_scenario, **params) -> ControllerPolicy:
    """A controller of quadctl as a policy.

    Parameters
    ----------
    kind_or_scenario : str or Scenario or Controller
        A controller kind ("fl", "asmc", "smc", "pid", "lqr", "geometric", a user's, with its
        default parameters and `params`), a scenario (name, TOML path or `Scenario`: its
        [controller]), or a controller object.
    **params
        Controller parameters, with a kind.
    """
    from quadctl.control.interface import Controller
    from quadctl.control.registry import controller_class, known_kinds
    from quadctl.experiments.schema import Scenario

    x = kind_or_scenario
    if isinstance(x, Controller):
        ctrl = x
    elif isinstance(x, Scenario):
        ctrl = x.controller
    elif isinstance(x, str):
        if x in known_kinds():
            cls = controller_class(x)
            ctrl = cls.model_validate({"kind": x, **params})
        else:
            from quadctl.experiments.loader import ScenarioError, load_scenario, scenario_names

            try:
                ctrl = load_scenario(x).controller
            except ScenarioError:
                raise EnvError(f"controller_policy({x!r}): not a controller kind ("
                               f"{', '.join(known_kinds())}) nor a scenario ("
                               f"{', '.join(scenario_names())}, or a TOML path)") from None
    else:
        raise EnvError(f"controller_policy({x!r}): expected a controller kind, a scenario or a "
                       "Controller")
    if params and not isinstance(x, str):
        ctrl = ctrl.model_copy(update=params)
    return ControllerPolicy(ctrl)
