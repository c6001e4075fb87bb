"""Sensor fusion: per-IMU-module 6D orientation (accelerometer + gyroscope, no magnetometer).

- :func:`orientation_6d`: batch, ``q_WS`` (N, 4) wxyz from ``t`` (N,) s, gyro (N, 3) rad/s,
  accel (N, 3) m/s^2 in the sensor frame.
- :class:`OrientationEstimator`: the same filter sample by sample (``update``), with reset /
  seeding, the gyro-bias estimate (rad/s) and rest detection.
- :mod:`oolglove.fusion.metrics`: inclination and heading-offset-removed total RMSE.

Conventions: DESIGN.md section 3 (Hamilton wxyz, ``q_WS`` rotates sensor vectors into the z-up
world frame W; the accelerometer reads +9.81 m/s^2 along the axis pointing up at rest).
"""

from oolglove.fusion.metrics import OrientationErrors, orientation_errors
from oolglove.fusion.orientation import (
    DEFAULT_SAMPLE_PERIOD,
    FusionInputError,
    OrientationBatch,
    OrientationCoefficients,
    OrientationEstimator,
    OrientationParams,
    OrientationState,
    orientation_6d,
)

__all__ = [
    "DEFAULT_SAMPLE_PERIOD",
    "FusionInputError",
    "OrientationBatch",
    "OrientationCoefficients",
    "OrientationErrors",
    "OrientationEstimator",
    "OrientationParams",
    "OrientationState",
    "orientation_6d",
    "orientation_errors",
]
