"""What a calibration would hand the tracker for a simulated glove.

A real glove is used with a calibrated profile: its sensor biases and scales are measured
(``oolglove calibrate``), its geometry is an estimate. `calibrated_profile` models that for
a simulated session: the nominal geometry and mounts the simulator was given, with each IMU's
turn-on biases and accelerometer scales as the simulator drew them plus a calibration
residual. Benchmarks and tests use it so that tracker figures are not dominated by a 20 mg
accelerometer offset that any calibration removes.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from oolglove.profile import CalibrationProfile


@dataclass(frozen=True)
class CalibrationResidual:
    """Errors left after calibrating the sensors (1 sigma, per axis).

    accel_bias: m/s^2. Default 0.01 m/s^2 (about 1 mg).
    gyro_bias: rad/s. Default 3.5e-4 rad/s (0.02 deg/s, a 10 s still capture).
    accel_scale: fraction. Default 0.001.
    """

    accel_bias: float = 0.01
    gyro_bias: float = 3.5e-4
    accel_scale: float = 0.001


def calibrated_profile(
    nominal: CalibrationProfile,
    true_profile: CalibrationProfile,
    residual: CalibrationResidual | None = None,
    seed: int = 0,
) -> CalibrationProfile:
    """``nominal``'s geometry and mounts with ``true_profile``'s sensor biases and scales
    (the simulator's ``SimResult.true_profile``) plus a random calibration residual."""
    res = residual or CalibrationResidual()
    rng = np.random.default_rng([seed, 77])
    imus = []
    for m, true in zip(nominal.imus, true_profile.imus, strict=True):
        imus.append(
            replace(
                m,
                gyro_bias=tuple(np.asarray(true.gyro_bias) + rng.normal(0, res.gyro_bias, 3)),
                accel_bias=tuple(np.asarray(true.accel_bias) + rng.normal(0, res.accel_bias, 3)),
                accel_scale=tuple(
                    np.asarray(true.accel_scale) * (1 + rng.normal(0, res.accel_scale, 3))
                ),
            )
        )
    return replace(nominal, imus=tuple(imus))
