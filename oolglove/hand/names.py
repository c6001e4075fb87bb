"""Names and index orders of the hand model: joints, segments, keypoints, chains.

Chains, in keypoint order: thumb, index, middle, ring, little. Every chain has the same
structure (all angles radians, frames per DESIGN.md section 3):

* joint 0 (``*_cmc_abd`` / ``*_mcp_abd``): abduction about the parent's +z axis times
  :func:`abduction_sign` (positive = away from the middle finger),
* joint 1 (``*_cmc_flex`` / ``*_mcp_flex``): flexion about the new +y axis,
* joints 2, 3 (``thumb_mcp``, ``thumb_ip`` / ``*_pip``, ``*_dip``): flexion about +y.

Flexion about +y (bone along +x, dorsal +z) turns +x toward -z: positive = toward the palm.
"""

from __future__ import annotations

from oolglove.profile import CHAINS, FINGERS, SEGMENT_NAMES

__all__ = [
    "CHAINS",
    "CHAIN_JOINTS",
    "FINGERS",
    "JOINT_NAMES",
    "KEYPOINT_NAMES",
    "N_JOINTS",
    "N_KEYPOINTS",
    "N_SEGMENTS",
    "SEGMENT_NAMES",
    "abduction_sign",
    "chain_segments",
]

#: The 20 joint angles, in the order of every joint-angle array (radians).
JOINT_NAMES: tuple[str, ...] = (
    "thumb_cmc_flex",
    "thumb_cmc_abd",
    "thumb_mcp",
    "thumb_ip",
    *(n for f in FINGERS for n in (f"{f}_mcp_flex", f"{f}_mcp_abd", f"{f}_pip", f"{f}_dip")),
)
N_JOINTS = len(JOINT_NAMES)

#: Per chain, the joint names in kinematic order (abduction, flexion, 2nd, 3rd flexion).
CHAIN_JOINTS: dict[str, tuple[str, str, str, str]] = {
    "thumb": ("thumb_cmc_abd", "thumb_cmc_flex", "thumb_mcp", "thumb_ip"),
    **{f: (f"{f}_mcp_abd", f"{f}_mcp_flex", f"{f}_pip", f"{f}_dip") for f in FINGERS},
}

#: 21 keypoints, MediaPipe order.
KEYPOINT_NAMES: tuple[str, ...] = (
    "wrist",
    "thumb_cmc",
    "thumb_mcp",
    "thumb_ip",
    "thumb_tip",
    *(f"{f}_{j}" for f in FINGERS for j in ("mcp", "pip", "dip", "tip")),
)
N_KEYPOINTS = len(KEYPOINT_NAMES)
N_SEGMENTS = len(SEGMENT_NAMES)

_CHAIN_ABD_SIGN = {"thumb": 1.0, "index": 1.0, "middle": 1.0, "ring": -1.0, "little": -1.0}


def abduction_sign(chain: str, side: str) -> float:
    """Sign s of the abduction axis ``s * z`` of ``chain``: positive abduction moves the
    chain away from the middle finger (thumb and index toward the thumb side; the middle
    finger's positive abduction is radial, toward the thumb, by convention)."""
    return _CHAIN_ABD_SIGN[chain] * (1.0 if side == "right" else -1.0)


def chain_segments(chain: str) -> tuple[str, str, str]:
    """The three segment names of a chain, proximal to distal."""
    if chain == "thumb":
        return ("thumb_metacarpal", "thumb_proximal", "thumb_distal")
    return (f"{chain}_proximal", f"{chain}_middle", f"{chain}_distal")
