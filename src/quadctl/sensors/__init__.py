"""Sensors: seeded measurement noise and rate estimation (paper section 4.3, SPEC section 5)."""

from quadctl.sensors.estimation import RATE_MODES, SensorParams, draw_noise, measure, sensor_init

__all__ = ["RATE_MODES", "SensorParams", "draw_noise", "measure", "sensor_init"]
