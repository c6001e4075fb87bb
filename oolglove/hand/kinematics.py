"""Forward kinematics of the hand, vectorised numpy (rotations, origins, sites) and one compiled
kernel for the keypoints (`frame_keypoints`, also the tracker's solve step); both equal the
Pinocchio model in :mod:`oolglove.hand.model` to rounding.

All arrays broadcast over leading axes: joint angles ``q`` (..., 20) radians in
:data:`~oolglove.hand.names.JOINT_NAMES` order; outputs in the hand frame H, metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from oolglove._jit import njit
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
        self._abd_sign_f = self.abd_sign.astype(float)  # (the keypoint kernel's argument)
        self.base = np.ascontiguousarray(self.base, float)
        self.lengths = np.ascontiguousarray(self.lengths, float)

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
        R = np.zeros((*beta.shape, 3, 3))
        R[..., 0, 0] = ca * cb
        R[..., 0, 1] = -sa
        R[..., 0, 2] = ca * sb
        R[..., 1, 0] = sa * cb
        R[..., 1, 1] = ca
        R[..., 1, 2] = sa * sb
        R[..., 2, 0] = -sb
        R[..., 2, 2] = cb
        return R

    def fk(self, q: np.ndarray) -> FKResult:
        """Keypoints, segment rotations and origins for joint angles q (..., 20) rad."""
        R = self.chain_rotations(q)  # (..., 5, 3, 3, 3)
        lead = R.shape[:-4]
        pts = np.empty((*lead, 5, 4, 3))  # per chain: base, 2nd, 3rd joint, tip
        pts[..., 0, :] = self.base
        for j in range(3):
            pts[..., j + 1, :] = pts[..., j, :] + self.lengths[:, j, None] * R[..., :, j, :, 0]
        kp = np.zeros((*lead, 21, 3))
        kp[..., 1:, :] = pts.reshape((*lead, 20, 3))
        rot = np.empty((*lead, 16, 3, 3))
        rot[..., 0, :, :] = np.eye(3)
        rot[..., 1:, :, :] = R.reshape((*lead, 15, 3, 3))
        orig = np.zeros((*lead, 16, 3))
        orig[..., 1:, :] = pts[..., :3, :].reshape((*lead, 15, 3))
        return FKResult(kp, rot, orig)

    def keypoints(self, q: np.ndarray) -> np.ndarray:
        """(..., 21, 3) keypoints, m in H (equal to ``fk(q).keypoints``, without building the
        rotation matrices; the compiled `frame_keypoints`, which the tracker's solve runs)."""
        q = np.asarray(q, float)
        if q.shape[-1] != N_JOINTS:
            raise ValueError(f"joint angles: expected shape (..., {N_JOINTS}), got {q.shape}")
        flat = np.require(q.reshape(-1, N_JOINTS), np.float64, ("C", "W", "A"))
        kp = _keypoints(flat, self._abd_sign_f, self.base, self.lengths)
        return kp.reshape((*q.shape[:-1], 21, 3))

    def segment_rotations(self, q: np.ndarray) -> np.ndarray:
        """(..., 16, 3, 3) R_H_segment in SEGMENT_NAMES order."""
        return self.fk(q).segment_rotations

    def segment_quaternions(self, q: np.ndarray) -> np.ndarray:
        """(..., 16, 4) wxyz q_H_segment in SEGMENT_NAMES order."""
        return self.fk(q).segment_quaternions

    def site_poses(
        self, q: np.ndarray, segments: list[str] | tuple[str, ...], positions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Poses of K sites fixed on segments, elementwise (fast, and continuous in q).

        q (..., 20) rad; ``positions`` (K, 3) m, each in its segment's frame. Returns
        (q_H_segment (..., K, 4) wxyz, continuous in q (no sign flips), p_H (..., K, 3) m).
        """
        from oolglove import rotations

        idx = np.array([SEGMENT_NAMES.index(s) for s in segments])
        is_bone = idx > 0
        chain = np.where(is_bone, (idx - 1) // 3, 0)
        bone = np.where(is_bone, (idx - 1) % 3, 0)
        alpha, beta = self._angles(q)
        a = 0.5 * np.where(is_bone, alpha[..., chain], 0.0)
        b = 0.5 * np.where(is_bone, beta[..., chain, bone], 0.0)
        ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
        qs = np.stack([ca * cb, -sa * sb, ca * sb, sa * cb], -1)
        # joint positions per chain: base, then cumulative bone vectors
        c2 = np.cos(alpha)[..., None]
        s2 = np.sin(alpha)[..., None]
        cbb, sbb = np.cos(beta), np.sin(beta)
        X = np.stack([c2 * cbb, s2 * cbb, -sbb], -1)  # (..., 5, 3, 3) bone x axes
        steps = self.lengths[..., None] * X
        J = np.empty_like(steps)  # joint positions
        J[..., 0, :] = self.base
        J[..., 1, :] = self.base + steps[..., 0, :]
        J[..., 2, :] = J[..., 1, :] + steps[..., 1, :]
        origin = np.where(is_bone[:, None], J[..., chain, bone, :], 0.0)
        p = origin + rotations.rotate(qs, np.asarray(positions, float))
        return qs, p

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


@njit
def frame_keypoints(q, abd_sign, base, lengths, out):
    """Keypoints of one frame into out (21, 3), m in H: q (20,) rad (JOINT_NAMES order);
    abd_sign (5,); base (5, 3) chain bases, m; lengths (5, 3) bone lengths, m. Bone j of
    chain c points along Rz(s_c abd_c) Ry(cumulative flexion of joints 1..j+1) e_x; out[0] is
    the wrist (the origin)."""
    out[0, 0] = out[0, 1] = out[0, 2] = 0.0
    for c in range(5):
        sa = abd_sign[c] * q[4 * c + 1]
        ca, sn = math.cos(sa), math.sin(sa)
        x, y, z = base[c, 0], base[c, 1], base[c, 2]
        i = 1 + 4 * c
        out[i, 0], out[i, 1], out[i, 2] = x, y, z
        b = 0.0
        for j in range(3):
            b += q[4 * c + (0, 2, 3)[j]]  # per chain: flex0, abd, flex1, flex2
            cb = math.cos(b)
            ln = lengths[c, j]
            x += ln * (ca * cb)
            y += ln * (sn * cb)
            z -= ln * math.sin(b)
            out[i + 1 + j, 0], out[i + 1 + j, 1], out[i + 1 + j, 2] = x, y, z


@njit
def _keypoints(q, abd_sign, base, lengths):
    kp = np.empty((q.shape[0], 21, 3))
    for k in range(q.shape[0]):
        frame_keypoints(q[k], abd_sign, base, lengths, kp[k])
    return kp
