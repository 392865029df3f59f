"""Base class of every parameter object: frozen, validated, no unknown keys."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class Params(BaseModel):
    """Immutable, validated parameters (pydantic); field docs give units and sources."""

    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True)
