"""What a calibration would hand the tracker for a simulated glove.

A real glove is used with a calibrated profile (``oolglove calibrate``): sensor biases and
scales are measured, mounts and geometry are estimated, each with some residual error.
`calibrated_profile` models that for a simulated session: it starts from the hand and
sensors the simulator actually used (``SimResult.true_profile``) and adds a calibration
residual drawn from `CalibrationResidual`. Benchmarks and tests use it so that tracker
figures are not dominated by, say, a 20 mg accelerometer offset that any calibration removes,
while the geometry and mounts the tracker assumes still differ from the truth.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from oolglove import rotations
from oolglove.profile import CalibrationProfile, HandGeometry


@dataclass(frozen=True)
class CalibrationResidual:
    """Errors left after calibration (1 sigma, per axis or per value).

    accel_bias: m/s^2. Default 0.01 (about 1 mg).
    gyro_bias: rad/s. Default 3.5e-4 (0.02 deg/s, a 10 s still capture).
    accel_scale: fraction. Default 0.001.
    cross_axis: sensitivity-matrix terms (accel and gyro; the gyro's diagonal too), fraction.
        Default 0.0005 (a multi-pose calibration); only where the true profile has matrices.
    bone_length: fraction of each bone length. Default 0.02.
    position: MCP / thumb CMC positions, m. Default 0.001.
    mount_deg: rotation of each module's q_segment_sensor, deg per axis. Default 1.0.
    matrices: whether the sensors' full sensitivity matrices were calibrated (a multi-pose
        accelerometer and gyro calibration). False: the profile has no matrices, only each
        accelerometer's scale per axis (the true matrix's diagonal, with the accel_scale
        residual): what the wizard's on-hand poses measure (docs/calibration.md). Default
        True.
    """

    accel_bias: float = 0.01
    gyro_bias: float = 3.5e-4
    accel_scale: float = 0.001
    cross_axis: float = 0.0005
    bone_length: float = 0.02
    position: float = 0.001
    mount_deg: float = 1.0
    matrices: bool = True

    @classmethod
    def sensors_only(cls) -> CalibrationResidual:
        """Sensor residuals only: geometry and mounts exactly the true ones."""
        return cls(bone_length=0.0, position=0.0, mount_deg=0.0)


def calibrated_profile(
    true_profile: CalibrationProfile,
    residual: CalibrationResidual | None = None,
    seed: int = 0,
) -> CalibrationProfile:
    """The profile a calibration would estimate for the simulated ``true_profile``
    (``SimResult.true_profile``): its values plus a random ``residual``."""
    res = residual or CalibrationResidual()
    rng = np.random.default_rng([seed, 77])
    g = true_profile.geometry

    def moved(p, keep_yz=False):
        d = rng.normal(0.0, res.position, 3)
        if keep_yz:  # the middle MCP defines H's x axis: it stays on it
            d[1:] = 0.0
        return tuple(np.asarray(p) + d)

    geometry = HandGeometry(
        {f: moved(p, keep_yz=f == "middle") for f, p in g.mcp_positions.items()},
        moved(g.thumb_cmc),
        {c: tuple(np.asarray(v) * (1.0 + rng.normal(0.0, res.bone_length, 3)))
         for c, v in g.bone_lengths.items()},
    )  # fmt: skip
    imus = []
    for m in true_profile.imus:
        q = np.asarray(m.q_segment_sensor)
        if res.mount_deg > 0:
            err = rotations.from_rotvec(rng.normal(0.0, np.radians(res.mount_deg), 3))
            q = rotations.normalize(rotations.multiply(q, err))
        scale_error = 1 + rng.normal(0, res.accel_scale, 3)
        imu = replace(
            m,
            q_segment_sensor=tuple(q),
            position=None,
            gyro_bias=tuple(np.asarray(m.gyro_bias) + rng.normal(0, res.gyro_bias, 3)),
            accel_bias=tuple(np.asarray(m.accel_bias) + rng.normal(0, res.accel_bias, 3)),
            accel_scale=tuple(np.asarray(m.accel_scale) * scale_error),
            accel_matrix=_perturbed(m.accel_matrix, res.cross_axis, rng),
            gyro_matrix=_perturbed(m.gyro_matrix, res.cross_axis, rng),
        )
        if not res.matrices:
            diag = np.diag(m.sensitivity()[0]) * scale_error
            imu = replace(imu, accel_scale=tuple(diag), accel_matrix=None, gyro_matrix=None)
        imus.append(imu)
    return replace(true_profile, geometry=geometry, imus=tuple(imus))


def _perturbed(matrix, sd: float, rng: np.random.Generator):
    """A 3x3 sensitivity matrix plus N(0, sd) on every term (None stays None)."""
    if matrix is None:
        return None
    return tuple(map(tuple, np.asarray(matrix) + rng.normal(0.0, sd, (3, 3))))
