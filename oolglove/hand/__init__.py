"""The hand model: joint names and limits, numpy FK (fast path), Pinocchio model, URDF.

Units and frames: joint angles radians (:data:`JOINT_NAMES` order), positions metres in the
hand frame H, quaternions wxyz q_H_segment. See docs/hand_model.md.

Pinocchio is imported lazily (only :class:`HandModel`, :func:`build_model`, and URDF
loading need it).
"""

from __future__ import annotations

from oolglove.hand.kinematics import FKResult, HandKinematics
from oolglove.hand.limits import JOINT_LOWER, JOINT_UPPER, clip_to_limits, within_limits
from oolglove.hand.names import (
    CHAIN_JOINTS,
    CHAINS,
    FINGERS,
    JOINT_NAMES,
    KEYPOINT_NAMES,
    N_JOINTS,
    N_KEYPOINTS,
    N_SEGMENTS,
    SEGMENT_NAMES,
    abduction_sign,
    chain_segments,
)
from oolglove.hand.urdf import to_urdf

__all__ = [
    "CHAINS",
    "CHAIN_JOINTS",
    "FINGERS",
    "JOINT_LOWER",
    "JOINT_NAMES",
    "JOINT_UPPER",
    "KEYPOINT_NAMES",
    "N_JOINTS",
    "N_KEYPOINTS",
    "N_SEGMENTS",
    "SEGMENT_NAMES",
    "FKResult",
    "HandKinematics",
    "HandModel",
    "abduction_sign",
    "build_model",
    "chain_segments",
    "clip_to_limits",
    "load_urdf",
    "to_urdf",
    "within_limits",
]


def __getattr__(name: str):
    if name in ("HandModel", "build_model", "load_urdf"):
        from oolglove.hand import model

        return getattr(model, name)
    raise AttributeError(f"module 'oolglove.hand' has no attribute {name!r}")
