"""Chain geometry for the solver: decomposition and coupling split.

Every chain (thumb, index, middle, ring, little) has the structure of
:mod:`oolglove.hand.names`: bone j of a chain has orientation in H

    R_H_bone_j = Rz(s * abd) @ Ry(cumulative flexion of joints 1..j+1)

with s the chain's abduction sign. So a module on bone j measures two numbers: the
abduction ``abd`` and the cumulative flexion ``beta_j``; a third (twist about the bone)
must be zero, which is what the heading filter uses. The coupling priors of the profile
split ``beta_j`` into the chain's three flexion joints:

    flex1 = m * u,   flex2 = (1 - m) * u,   flex3 = r * flex2

with u = flex1 + flex2, m the MCP share and r the DIP/PIP ratio (thumb: thumb_mcp_share and
thumb_ip_mcp_ratio). Cumulative flexions are then (m u, u, u (1 + r (1 - m))).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oolglove.hand.limits import JOINT_LOWER, JOINT_UPPER
from oolglove.hand.names import CHAINS, abduction_sign, chain_segments
from oolglove.profile import CalibrationProfile

# module index -> chain name (module 0 is the hand)
MODULE_CHAINS = ("thumb", "index", "middle", "ring", "little")


class UnsupportedMount(ValueError):
    """A profile places a module where the solver cannot use it."""


@dataclass(frozen=True)
class ChainSetup:
    """Solver constants for the five chains, in CHAINS order (derived once per profile).

    abd_sign (5,): sign of each chain's abduction axis in H.
    bone (5,): which bone (0, 1, 2) of its chain the chain's IMU is mounted on.
    mcp_share (5,): share of the first flexion joint in u (thumb: 1 - thumb_mcp_share).
    dip_ratio (5,): third flexion / second flexion (thumb: thumb_ip_mcp_ratio).
    cumulative (5,): beta_bone = cumulative * u, the IMU bone's cumulative flexion per unit u.
    """

    abd_sign: np.ndarray
    bone: np.ndarray
    mcp_share: np.ndarray
    dip_ratio: np.ndarray
    cumulative: np.ndarray

    @classmethod
    def from_profile(cls, profile: CalibrationProfile) -> ChainSetup:
        if profile.imus[0].segment != "hand":
            raise UnsupportedMount(
                f"imus[0].segment must be 'hand' (the reference module), got "
                f"{profile.imus[0].segment!r}"
            )
        c = profile.coupling
        bones, shares, ratios = [], [], []
        for module, chain in enumerate(MODULE_CHAINS, start=1):
            segment = profile.imus[module].segment
            segments = chain_segments(chain)
            if segment not in segments:
                raise UnsupportedMount(
                    f"imus[{module}].segment: module {module} belongs to the {chain} chain, "
                    f"so it must be on one of {segments}, got {segment!r}"
                )
            bones.append(segments.index(segment))
            if chain == "thumb":  # thumb_mcp_share is the share of its *second* flexion
                shares.append(1.0 - c.thumb_mcp_share)
                ratios.append(c.thumb_ip_mcp_ratio)
            else:
                shares.append(c.mcp_share[chain])
                ratios.append(c.dip_pip_ratio[chain])
        bone = np.array(bones)
        m = np.array(shares)
        r = np.array(ratios)
        cumulative = np.choose(bone, [m, np.ones(5), 1.0 + r * (1.0 - m)])
        if np.any(cumulative < 1e-3):
            raise UnsupportedMount("a chain's IMU bone carries no flexion with this coupling")
        sign = np.array([abduction_sign(ch, profile.side) for ch in CHAINS])
        return cls(sign, bone, m, r, cumulative)


def decompose(R_rel: np.ndarray, abd_sign: np.ndarray) -> tuple[np.ndarray, ...]:
    """Split bone orientations in H, R_rel (..., 5, 3, 3), into Rz(s abd) Ry(beta) Rx(twist).

    Returns (abd, beta, twist), each (..., 5) radians. abd comes from the bone's y axis, so
    it stays well defined for any flexion, beyond 90 degrees too.
    """
    y = R_rel[..., :, 1]  # bone y axis in H
    sa = np.arctan2(-y[..., 0], y[..., 1])  # s * abd
    c, s = np.cos(sa), np.sin(sa)
    # R' = Rz(-sa) R_rel = Ry(beta) Rx(twist)
    r00 = c * R_rel[..., 0, 0] + s * R_rel[..., 1, 0]
    beta = np.arctan2(-R_rel[..., 2, 0], r00)
    # twist: elevation of the bone's y axis out of H's x-y plane (zero for a valid pose)
    twist = np.arctan2(y[..., 2], np.hypot(y[..., 0], y[..., 1]))
    return sa * abd_sign, beta, twist


def joint_angles(
    setup: ChainSetup, abd: np.ndarray, beta: np.ndarray, share: np.ndarray | None = None
) -> np.ndarray:
    """Joint angles (..., 20) rad in JOINT_NAMES order from per-chain abduction and the IMU
    bone's cumulative flexion (..., 5) rad, by the coupling split, clipped to joint limits.

    share: optional (..., 5) first-flexion share per chain (estimated); default the profile's
    (only used for chains whose IMU is on bone 1, where u = beta whatever the share)."""
    u = beta / setup.cumulative
    m = setup.mcp_share if share is None else np.where(setup.bone == 1, share, setup.mcp_share)
    flex1 = m * u
    flex2 = (1.0 - m) * u
    flex3 = setup.dip_ratio * flex2
    q = np.stack([flex1, abd, flex2, flex3], axis=-1)  # per chain: flex0, abd, flex1, flex2
    q = q.reshape((*q.shape[:-2], 20))
    return np.clip(q, JOINT_LOWER, JOINT_UPPER)
