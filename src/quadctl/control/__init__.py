"""Controllers: feedback linearization (section 3) and (adaptive) sliding mode (section 4)."""

from quadctl.control.lqr import fl_gains, integrator_chain, lqr
from quadctl.control.params import KIND_FL, KIND_SMC, FLParams, SMCParams

__all__ = ["KIND_FL", "KIND_SMC", "FLParams", "SMCParams", "fl_gains", "integrator_chain", "lqr"]
