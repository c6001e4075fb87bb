"""Conversion of raw sensor counts to SI units: the only place counts meet SI."""

from __future__ import annotations

import math
from dataclasses import dataclass

STANDARD_GRAVITY = 9.80665  # m/s^2 per g
FULL_SCALE_COUNTS = 32768.0  # int16 counts at the full-scale range


@dataclass(frozen=True)
class SensorRanges:
    """Full-scale ranges of the IMU modules, as `device_info` reports them.

    accel_range_g: accelerometer full scale, +-g (1 g = 9.80665 m/s^2).
    gyro_range_dps: gyroscope full scale, +-deg/s.
    """

    accel_range_g: float = 16.0
    gyro_range_dps: float = 2000.0

    @property
    def accel_scale(self) -> float:
        """m/s^2 per count."""
        return self.accel_range_g * STANDARD_GRAVITY / FULL_SCALE_COUNTS

    @property
    def gyro_scale(self) -> float:
        """rad/s per count."""
        return math.radians(self.gyro_range_dps) / FULL_SCALE_COUNTS

    @classmethod
    def from_device_info(cls, info) -> SensorRanges:
        return cls(float(info.accel_range_g), float(info.gyro_range_dps))


DEFAULT_RANGES = SensorRanges()
