"""Reference trajectories: waypoint missions with derivatives up to the 4th (SPEC section 6)."""

from quadctl.reference.smoothstep import N_REF, Mission, reference_at, smoothstep

__all__ = ["N_REF", "Mission", "reference_at", "smoothstep"]
