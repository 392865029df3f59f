"""quadctl: quadrotor simulation and nonlinear flight control.

A verified, compiled reproduction of D. Lee, H. J. Kim, S. Sastry, "Feedback Linearization vs.
Adaptive Sliding Mode Control for a Quadrotor Helicopter", IJCAS 7(3), 2009.

Example::

    import quadctl
    result = quadctl.simulate(quadctl.load_scenario("paper-fl"))
    result.status, result.metrics["final_position_error_m"]     # ("completed", 2.8e-06)
"""

__version__ = "0.7.9"

from quadctl.experiments.loader import ScenarioError, load_scenario, scenario_names
from quadctl.experiments.schema import Scenario
from quadctl.sim.engine import simulate
from quadctl.sim.result import Result

__all__ = ["Result", "Scenario", "ScenarioError", "load_scenario", "scenario_names", "simulate",
           "__version__"]
