"""Scenario schema, the named scenarios (TOML) shipped with quadctl, and sweeps."""
