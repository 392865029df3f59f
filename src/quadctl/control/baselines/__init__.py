"""Baseline controllers that practitioners use, on the controller interface
(`quadctl.control.interface`), each citing its source (docs/baselines.md):

- ``pid``: a cascade with the structure of the PX4 multicopter stack (`pid`);
- ``lqr``: LQR about hover on the 12-state linearisation of eqs. (5)-(10) (`lqr_hover`);
- ``geometric``: T. Lee, M. Leok, N. H. McClamroch, geometric tracking control on SE(3),
  CDC 2010 (`geometric`); ``geometric-wrench``, the same law with its body wrench as the
  output (`Controller.output = "wrench"`).

Their steps are compiled with numba like the paper's controllers. Importing this package
registers the four kinds (the registry does it when it loads its built-ins).
"""

from quadctl.control.baselines.geometric import (
    GeometricParams, GeometricWrenchParams, euler_accelerations,
)
from quadctl.control.baselines.lqr_hover import LQRParams, hover_gain, hover_linearization
from quadctl.control.baselines.pid import PIDParams
from quadctl.control.registry import register

register(PIDParams)
register(LQRParams)
register(GeometricParams)
register(GeometricWrenchParams)

__all__ = ["GeometricParams", "GeometricWrenchParams", "LQRParams", "PIDParams",
           "euler_accelerations", "hover_gain", "hover_linearization"]
