"""Write a person's hand (from a calibration profile) as a URDF string.

Links: ``hand`` (root, frame H), one link per segment (frame = segment frame at its proximal
joint), a massless ``<chain>_abd_link`` between each chain's abduction and flexion joints,
and a ``<chain>_tip`` link fixed at the fingertip. Joint names are
:data:`~oolglove.hand.names.JOINT_NAMES`; lengths in metres, limits in radians.
``pinocchio.buildModelFromXML(to_urdf(profile))`` reproduces :func:`build_model`'s FK.
"""

from __future__ import annotations

from oolglove.hand.limits import JOINT_LOWER, JOINT_UPPER
from oolglove.hand.names import CHAIN_JOINTS, CHAINS, JOINT_NAMES, abduction_sign, chain_segments
from oolglove.profile import CalibrationProfile

_KG_PER_M = 0.6


def _f(x: float) -> str:
    return f"{x:.9g}"


def _inertial(length: float) -> str:
    m = _KG_PER_M * length
    r = 0.008
    ixx = 0.5 * m * r * r
    iyy = m * (3 * r * r + length * length) / 12.0
    return (
        f'    <inertial><origin xyz="{_f(0.5 * length)} 0 0" rpy="0 0 0"/>'
        f'<mass value="{_f(m)}"/><inertia ixx="{_f(ixx)}" ixy="0" ixz="0" '
        f'iyy="{_f(iyy)}" iyz="0" izz="{_f(iyy)}"/></inertial>\n'
    )


def to_urdf(profile: CalibrationProfile, name: str | None = None) -> str:
    """The profile's hand as URDF XML (root link ``hand`` = H; metres, radians)."""
    g = profile.geometry
    robot = name or f"oolglove_{profile.side}_hand"
    lim = dict(zip(JOINT_NAMES, zip(JOINT_LOWER, JOINT_UPPER, strict=True), strict=True))
    out = [
        f'<?xml version="1.0"?>\n<robot name="{robot}">\n',
        '  <link name="hand">\n    <inertial><origin xyz="0.05 0 0" rpy="0 0 0"/>'
        '<mass value="0.3"/><inertia ixx="2e-4" ixy="0" ixz="0" iyy="3e-4" iyz="0" '
        'izz="4e-4"/></inertial>\n  </link>\n',
    ]

    def joint(jname: str, parent: str, child: str, xyz: tuple, axis: tuple) -> str:
        lo, hi = lim[jname]
        return (
            f'  <joint name="{jname}" type="revolute">\n'
            f'    <parent link="{parent}"/><child link="{child}"/>\n'
            f'    <origin xyz="{" ".join(map(_f, xyz))}" rpy="0 0 0"/>\n'
            f'    <axis xyz="{" ".join(map(_f, axis))}"/>\n'
            f'    <limit lower="{_f(lo)}" upper="{_f(hi)}" effort="1000" velocity="1000"/>\n'
            f"  </joint>\n"
        )

    for chain in CHAINS:
        base = g.thumb_cmc if chain == "thumb" else g.mcp_positions[chain]
        L = g.bone_lengths[chain]
        j = CHAIN_JOINTS[chain]
        segs = chain_segments(chain)
        s = abduction_sign(chain, profile.side)
        abd = f"{chain}_abd_link"
        out.append(f'  <link name="{abd}"/>\n')
        out.append(joint(j[0], "hand", abd, tuple(base), (0.0, 0.0, s)))
        parents = [abd, segs[0], segs[1]]
        offsets = [(0.0, 0.0, 0.0), (L[0], 0.0, 0.0), (L[1], 0.0, 0.0)]
        for k in range(3):
            out.append(f'  <link name="{segs[k]}">\n{_inertial(L[k])}  </link>\n')
            out.append(joint(j[k + 1], parents[k], segs[k], offsets[k], (0.0, 1.0, 0.0)))
        tip = f"{chain}_tip"
        out.append(f'  <link name="{tip}"/>\n')
        out.append(
            f'  <joint name="{chain}_tip_fixed" type="fixed">\n'
            f'    <parent link="{segs[2]}"/><child link="{tip}"/>\n'
            f'    <origin xyz="{_f(L[2])} 0 0" rpy="0 0 0"/>\n  </joint>\n'
        )
    out.append("</robot>\n")
    return "".join(out)
