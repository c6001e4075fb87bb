"""The hand as a Pinocchio kinematic tree, built from a profile's geometry.

The model's universe frame is the hand frame H (the ``hand`` segment, fixed). Each chain
(thumb, index, middle, ring, little) is four revolute joints named as in
:data:`~oolglove.hand.names.CHAIN_JOINTS`: abduction about ``s * z`` at the chain base
(thumb CMC / finger MCP, ``s`` = :func:`~oolglove.hand.names.abduction_sign`), then flexion
about +y at the same point, then two flexion joints about +y at the next joints. Frames:
one BODY frame per segment (named as the segment, at its proximal joint, axes of the
segment frame) and one OP_FRAME per keypoint (``kp_<keypoint name>``). Joint limits are
the anatomical ones of :mod:`oolglove.hand.limits`.

Pinocchio orders its configuration vector by the tree; :attr:`HandModel.q_index` maps
:data:`JOINT_NAMES` order to it, so callers always use JOINT_NAMES order.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from oolglove.hand.limits import JOINT_LOWER, JOINT_UPPER
from oolglove.hand.names import (
    CHAIN_JOINTS,
    CHAINS,
    JOINT_NAMES,
    KEYPOINT_NAMES,
    N_JOINTS,
    SEGMENT_NAMES,
    abduction_sign,
    chain_segments,
)
from oolglove.profile import CalibrationProfile

#: Nominal segment density proxy: mass (kg) per metre of bone, for inertias only.
_KG_PER_M = 0.6


def _segment_inertia(length: float) -> pin.Inertia:
    """A thin-rod inertia for a bone (kg, m); only needed to make a complete model."""
    m = _KG_PER_M * length
    r = 0.008
    ixx = 0.5 * m * r * r
    iyy = m * (3 * r * r + length * length) / 12.0
    return pin.Inertia(m, np.array([0.5 * length, 0.0, 0.0]), np.diag([ixx, iyy, iyy]))


def build_model(profile: CalibrationProfile) -> pin.Model:
    """A ``pinocchio.Model`` of the profile's hand (root = H, 20 revolute joints, metres)."""
    g = profile.geometry
    model = pin.Model()
    model.name = f"oolglove_{profile.side}_hand"
    lower = dict(zip(JOINT_NAMES, JOINT_LOWER, strict=True))
    upper = dict(zip(JOINT_NAMES, JOINT_UPPER, strict=True))
    model.addFrame(pin.Frame("hand", 0, 0, pin.SE3.Identity(), pin.FrameType.BODY))
    model.addFrame(pin.Frame("kp_wrist", 0, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    for chain in CHAINS:
        base = np.array(g.thumb_cmc if chain == "thumb" else g.mcp_positions[chain])
        lengths = g.bone_lengths[chain]
        names = CHAIN_JOINTS[chain]
        segs = chain_segments(chain)
        kp = [n for n in KEYPOINT_NAMES if n.startswith(chain + "_")]
        s = abduction_sign(chain, profile.side)
        parent = 0
        placements = [
            pin.SE3(np.eye(3), base),
            pin.SE3.Identity(),
            pin.SE3(np.eye(3), np.array([lengths[0], 0, 0])),
            pin.SE3(np.eye(3), np.array([lengths[1], 0, 0])),
        ]
        for k, name in enumerate(names):
            jm = pin.JointModelRevoluteUnaligned(0.0, 0.0, s) if k == 0 else pin.JointModelRY()
            jid = model.addJoint(
                parent,
                jm,
                placements[k],
                name,
                np.array([1e3]),
                np.array([1e3]),
                np.array([lower[name]]),
                np.array([upper[name]]),
            )
            if k >= 1:
                seg = segs[k - 1]
                model.appendBodyToJoint(jid, _segment_inertia(lengths[k - 1]), pin.SE3.Identity())
                fid = model.addFrame(pin.Frame(seg, jid, pin.SE3.Identity(), pin.FrameType.BODY))
                model.addFrame(
                    pin.Frame(
                        f"kp_{kp[k - 1]}", jid, fid, pin.SE3.Identity(), pin.FrameType.OP_FRAME
                    )
                )
            parent = jid
        model.addFrame(
            pin.Frame(
                f"kp_{kp[3]}",
                parent,
                pin.SE3(np.eye(3), np.array([lengths[2], 0, 0])),
                pin.FrameType.OP_FRAME,
            )
        )
    return model


def _ensure_keypoint_frames(model: pin.Model) -> None:
    """Add ``kp_*`` frames to a model loaded from :func:`~oolglove.hand.urdf.to_urdf`
    (segment links plus ``<chain>_tip`` links) when it lacks them."""
    if model.existFrame("kp_wrist"):
        return
    hand = model.getFrameId("hand")
    model.addFrame(pin.Frame("kp_wrist", 0, hand, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    for chain in CHAINS:
        kp = [n for n in KEYPOINT_NAMES if n.startswith(chain + "_")]
        for name, link in zip(kp, (*chain_segments(chain), f"{chain}_tip"), strict=True):
            f = model.getFrameId(link)
            model.addFrame(
                pin.Frame(
                    f"kp_{name}",
                    model.frames[f].parentJoint,
                    f,
                    model.frames[f].placement,
                    pin.FrameType.OP_FRAME,
                )
            )


def load_urdf(profile: CalibrationProfile, urdf: str) -> HandModel:
    """A :class:`HandModel` from URDF text written by :func:`~oolglove.hand.urdf.to_urdf`."""
    return HandModel(profile, pin.buildModelFromXML(urdf))


class HandModel:
    """A profile's Pinocchio hand model with forward kinematics in JOINT_NAMES order.

    ``fk(q)``: q (20,) rad -> (keypoints (21, 3) m in H, q_H_segment (16, 4) wxyz,
    segment origins (16, 3) m in H). Per call cost is a Pinocchio FK (~10 µs); use
    :class:`~oolglove.hand.kinematics.HandKinematics` for batches.
    """

    def __init__(self, profile: CalibrationProfile, model: pin.Model | None = None) -> None:
        self.profile = profile
        self.model = build_model(profile) if model is None else model
        _ensure_keypoint_frames(self.model)
        self.data = self.model.createData()
        #: q_pin[q_index[i]] = q[i] for JOINT_NAMES[i].
        self.q_index = np.array(
            [self.model.joints[self.model.getJointId(n)].idx_q for n in JOINT_NAMES]
        )
        self.keypoint_frames = [self.model.getFrameId(f"kp_{n}") for n in KEYPOINT_NAMES]
        self.segment_frames = [self.model.getFrameId(s) for s in SEGMENT_NAMES]

    @property
    def lower(self) -> np.ndarray:
        """(20,) lower joint limits, rad, JOINT_NAMES order."""
        return self.model.lowerPositionLimit[self.q_index]

    @property
    def upper(self) -> np.ndarray:
        """(20,) upper joint limits, rad, JOINT_NAMES order."""
        return self.model.upperPositionLimit[self.q_index]

    def to_pin_q(self, q: np.ndarray) -> np.ndarray:
        """JOINT_NAMES-ordered (20,) -> Pinocchio configuration vector."""
        q = np.asarray(q, float)
        if q.shape != (N_JOINTS,):
            raise ValueError(f"joint angles: expected shape ({N_JOINTS},), got {q.shape}")
        out = np.zeros(self.model.nq)
        out[self.q_index] = q
        return out

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Keypoints (21, 3) m, q_H_segment (16, 4) wxyz, segment origins (16, 3) m, in H."""
        from oolglove import rotations

        pin.framesForwardKinematics(self.model, self.data, self.to_pin_q(q))
        of = self.data.oMf
        kp = np.array([of[i].translation for i in self.keypoint_frames])
        R = np.array([of[i].rotation for i in self.segment_frames])
        orig = np.array([of[i].translation for i in self.segment_frames])
        return kp, rotations.from_matrix(R), orig
