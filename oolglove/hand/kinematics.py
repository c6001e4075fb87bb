"""Vectorised numpy forward kinematics of the hand (the fast path; equals the Pinocchio
model in :mod:`oolglove.hand.model` to rounding).

All arrays broadcast over leading axes: joint angles ``q`` (..., 20) radians in
:data:`~oolglove.hand.names.JOINT_NAMES` order; outputs in the hand frame H, metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oolglove.hand.names import CHAINS, N_JOINTS, SEGMENT_NAMES, abduction_sign
from oolglove.profile import CalibrationProfile, HandGeometry


@dataclass(frozen=True)
class FKResult:
    """Forward-kinematics output, all in H.

    ``keypoints`` (..., 21, 3) m, MediaPipe order; ``segment_rotations`` (..., 16, 3, 3)
    R_H_segment in :data:`SEGMENT_NAMES` order; ``segment_origins`` (..., 16, 3) m (the
    proximal joint of each segment, the wrist for ``hand``).
    """

    keypoints: np.ndarray
    segment_rotations: np.ndarray
    segment_origins: np.ndarray

    @property
    def segment_quaternions(self) -> np.ndarray:
        """(..., 16, 4) wxyz q_H_segment."""
        from oolglove import rotations

        return rotations.from_matrix(self.segment_rotations)


class HandKinematics:
    """Forward kinematics for one hand geometry and side (numpy, vectorised).

    ``HandKinematics.from_profile(profile).fk(q)`` with q (20,) or (N, 20) radians.
    """

    def __init__(self, geometry: HandGeometry, side: str) -> None:
        self.geometry = geometry
        self.side = side
        #: (5, 3) chain base positions (thumb CMC, finger MCPs), m in H.
        self.base = np.array([geometry.thumb_cmc, *(geometry.mcp_positions[c] for c in CHAINS[1:])])
        #: (5, 3) bone lengths, m.
        self.lengths = np.array([geometry.bone_lengths[c] for c in CHAINS])
        #: (5,) abduction axis sign per chain.
        self.abd_sign = np.array([abduction_sign(c, side) for c in CHAINS])

    @classmethod
    def from_profile(cls, profile: CalibrationProfile) -> HandKinematics:
        return cls(profile.geometry, profile.side)

    def _angles(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q = np.asarray(q, float)
        if q.shape[-1] != N_JOINTS:
            raise ValueError(f"joint angles: expected shape (..., {N_JOINTS}), got {q.shape}")
        qc = q.reshape((*q.shape[:-1], 5, 4))  # per chain: flex0, abd, flex1, flex2
        alpha = self.abd_sign * qc[..., 1]  # (..., 5)
        beta = np.cumsum(qc[..., [0, 2, 3]], axis=-1)  # (..., 5, 3)
        return alpha, beta

    def chain_rotations(self, q: np.ndarray) -> np.ndarray:
        """(..., 5, 3, 3, 3): R_H_bone for chain c, bone j: Rz(s_c * abd) Ry(cumulative
        flexion)."""
        alpha, beta = self._angles(q)
        ca = np.cos(alpha)[..., None]
        sa = np.sin(alpha)[..., None]
        cb = np.cos(beta)
        sb = np.sin(beta)
        zero = np.zeros_like(cb)
        ca = np.broadcast_to(ca, cb.shape)
        sa = np.broadcast_to(sa, cb.shape)
        rows = [
            np.stack([ca * cb, -sa, ca * sb], -1),
            np.stack([sa * cb, ca, sa * sb], -1),
            np.stack([-sb, zero, cb], -1),
        ]
        return np.stack(rows, -2)

    def fk(self, q: np.ndarray) -> FKResult:
        """Keypoints, segment rotations and origins for joint angles q (..., 20) rad."""
        R = self.chain_rotations(q)  # (..., 5, 3, 3, 3)
        lead = R.shape[:-4]
        x = R[..., :, 0]  # (..., 5, 3 bones, 3) bone x axes in H
        steps = self.lengths[..., None] * x  # (..., 5, 3, 3)
        base = np.broadcast_to(self.base[:, None, :], (*lead, 5, 1, 3))
        pts = np.concatenate([base, base + np.cumsum(steps, axis=-2)], axis=-2)  # (...,5,4,3)
        kp = np.concatenate([np.zeros((*lead, 1, 3)), pts.reshape((*lead, 20, 3))], axis=-2)
        rot = np.concatenate(
            [np.broadcast_to(np.eye(3), (*lead, 1, 3, 3)), R.reshape((*lead, 15, 3, 3))], -3
        )
        orig = np.concatenate(
            [np.zeros((*lead, 1, 3)), pts[..., :3, :].reshape((*lead, 15, 3))], axis=-2
        )
        return FKResult(kp, rot, orig)

    def keypoints(self, q: np.ndarray) -> np.ndarray:
        """(..., 21, 3) keypoints, m in H."""
        return self.fk(q).keypoints

    def segment_rotations(self, q: np.ndarray) -> np.ndarray:
        """(..., 16, 3, 3) R_H_segment in SEGMENT_NAMES order."""
        return self.fk(q).segment_rotations

    def segment_quaternions(self, q: np.ndarray) -> np.ndarray:
        """(..., 16, 4) wxyz q_H_segment in SEGMENT_NAMES order."""
        return self.fk(q).segment_quaternions

    def points_on_segments(
        self, q: np.ndarray, segments: list[str] | tuple[str, ...], positions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Pose of points fixed on segments: ``positions`` (K, 3) m in each segment frame.

        Returns (R_H_segment (..., K, 3, 3), p_H (..., K, 3) m) for the K points.
        """
        idx = np.array([SEGMENT_NAMES.index(s) for s in segments])
        res = self.fk(q)
        R = res.segment_rotations[..., idx, :, :]
        p = res.segment_origins[..., idx, :] + np.einsum(
            "...ij,...j->...i", R, np.asarray(positions, float)
        )
        return R, p
