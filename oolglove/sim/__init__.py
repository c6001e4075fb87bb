"""Ground-truth glove simulator: smooth hand motion, a true hand that may differ from the
profile, exact IMU physics and a datasheet-based IMU error model.

Units and frames: SI (s, m, rad, m/s^2, rad/s); world W z up; accel and gyro in each
sensor frame S; keypoints in the hand frame H. See docs/hand_model.md.

    from oolglove.sim import simulate
    res = simulate("grasp", duration_s=60, imu="bmi270", realism="realistic", seed=0)
    res.accel, res.gyro        # (N, 6, 3) as the tracker would receive them
    res.keypoints              # (N, 21, 3) truth in H
"""

from __future__ import annotations

from oolglove.sim.imu import IMU_PRESETS, ImuErrorModel, ImuSpec, imu_spec
from oolglove.sim.motion import (
    DEFAULT_HAND_MOTION,
    DRIVE_NAMES,
    HAND_MOTIONS,
    PRESETS,
    FingerMotion,
    HandMotion,
)
from oolglove.sim.physics import GRAVITY, GloveKinematics, Truth
from oolglove.sim.simulator import (
    STATUS_PRESENT,
    STATUS_SATURATED,
    STATUS_STALE,
    LinkModel,
    SimResult,
    SimSample,
    Simulator,
    TruthSource,
    simulate,
)
from oolglove.sim.truehand import REALISMS, TrueHand

__all__ = [
    "DEFAULT_HAND_MOTION",
    "DRIVE_NAMES",
    "GRAVITY",
    "HAND_MOTIONS",
    "IMU_PRESETS",
    "PRESETS",
    "REALISMS",
    "STATUS_PRESENT",
    "STATUS_SATURATED",
    "STATUS_STALE",
    "FingerMotion",
    "GloveKinematics",
    "HandMotion",
    "ImuErrorModel",
    "ImuSpec",
    "LinkModel",
    "SimResult",
    "SimSample",
    "Simulator",
    "TrueHand",
    "Truth",
    "TruthSource",
    "imu_spec",
    "simulate",
]
