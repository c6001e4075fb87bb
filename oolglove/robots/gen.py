"""Generates the project's own dexterous-hand descriptions and their retargeting configs.

    python -m oolglove.robots.gen          # rewrites the files below in oolglove/robots/
    python -m oolglove.robots.gen --check  # exit 1 if a committed file differs from the output

Files: ``oolglove_hand_right.urdf`` / ``oolglove_hand_left.urdf`` (a 20-joint hand with the
WUJI hand's kinematic layout, built from primitive shapes), the same hands as MJCF
(``oolglove_hand_{right,left}.xml``: bodies, hinges, capsules, a site per fingertip; velocity
limits are not part of MJCF), ``oolglove_hand_right.toml`` /
``oolglove_hand_left.toml`` (their retargeting configs) and ``wuji_hand_right.toml`` (the config
for the real WUJI description, which is not shipped: it is looked up in the robot path, e.g.
``OOLGLOVE_ROBOT_PATH=/path/to/robots`` holding ``wuji_hand/urdf/right.urdf``).

The layout (joint origins, axes, limits, velocity limits, fingertip offsets) is the WUJI hand's
(wuji-technology/wuji-hand-description, MIT), rounded to 0.1 mm and 1 mrad: joints
``{side}_finger{1..5}_joint{1..4}``, finger 1 the thumb (joints 1-2 CMC, 3 MCP, 4 IP), fingers
2-5 joint 1 MCP flexion, 2 abduction, 3 PIP, 4 DIP; every joint turns about its +y axis. Robot
base frame: +z along the fingers, +x palmar, +y toward the thumb (right hand). The left hand is
the mirror image in the base's x-z plane (origins y -> -y, rpy (r, p, y) -> (-r, p, -y)), so
every angle keeps its meaning (flexion positive toward the palm on both hands).

Shapes: each phalanx is a cylinder with a sphere at each end (the collision capsule); the palm
is a box. The configs list the same capsules for the retargeter's self-collision avoidance.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent

# (joint, origin xyz m in the parent link, origin rpy rad, (lower, upper) rad, velocity rad/s);
# "{s}" is the side. Finger chains: joint k's child link is {s}_finger{f}_link{k}.
LAYOUT = [
    ("finger1_joint1", (0.0084, 0.0206, 0.0289), (-1.328, -0.372, -0.731), (0.048, 1.603), 8.6),
    ("finger1_joint2", (-0.0048, -0.0058, 0.0141), (0.574, 0.237, -1.338), (-0.139, 0.932), 11.1),
    ("finger1_joint3", (-0.0003, 0.001, 0.0347), (0.049, 0.017, 1.233), (-0.464, 1.562), 12.9),
    ("finger1_joint4", (0.0, 0.0002, 0.0295), (0.0, 0.0, 0.0), (-0.47, 1.557), 13.6),
    ("finger2_joint1", (-0.0059, 0.0294, 0.0919), (-0.111, -0.071, -0.218), (-0.159, 1.56), 8.2),
    ("finger3_joint1", (-0.0105, 0.0075, 0.0895), (0.0, -0.087, 0.001), (-0.164, 1.552), 8.2),
    ("finger4_joint1", (-0.0077, -0.0137, 0.0844), (0.09, -0.083, 0.047), (-0.155, 1.558), 8.2),
    ("finger5_joint1", (-0.0023, -0.034, 0.0743), (0.192, -0.093, 0.158), (-0.163, 1.558), 8.2),
]
# joints 2-4 of fingers 2-5 (the same chain on each finger)
FINGER_CHAIN = [
    ("joint2", (0.0022, 0.0, 0.004), (0.0, 0.0, 1.571), (-0.37, 0.37), 8.1),
    ("joint3", (0.0, 0.0047, 0.0436), (0.0, 0.0, -1.571), (-0.476, 1.55), 12.9),
    ("joint4", (0.0, -0.0002, 0.0295), (0.0, 0.0, 0.0), (-0.47, 1.57), 13.6),
]
# per-finger limits of joints 3 and 4 (they differ by a few mrad between fingers)
FINGER_LIMITS = {
    2: {"joint3": (-0.478, 1.548), "joint4": (-0.468, 1.575)},
    3: {"joint3": (-0.474, 1.551), "joint4": (-0.468, 1.575)},
    4: {"joint3": (-0.476, 1.549), "joint4": (-0.478, 1.563)},
    5: {"joint3": (-0.477, 1.549), "joint4": (-0.468, 1.573)},
}
TIP = {1: (-0.001, -0.0002, 0.0313), 2: (-0.001, 0.0002, 0.0267)}
RADIUS = {1: 0.0078, 2: 0.0075}  # capsule radius of the thumb and of the fingers, m
PALM_BOX = ((-0.002, -0.002, 0.043), (0.030, 0.080, 0.100))  # centre, size (m), right hand
FINGERS = range(1, 6)
CHAIN_NAMES = ("thumb", "index", "middle", "ring", "little")
# retargeting weights (the posture's error is in rad, the others' in m): the tips dominate,
# the intermediate links and the posture only pick among the poses that reach them (tips 30 /
# 0.1 / 3e-4: tips 3.1 -> 1.7 mm on cube_med2_rightHand, posture 0.06 -> 0.16 rad; tips 300:
# 1.14 -> 0.79 mm, posture 0.15 -> 0.19 rad, the bench's other sets alike); a pinch keeps its
# ratio to the tips (10 x a tip's weight at full blend, 500 x its 2 % share)
TIP_WEIGHT = 300.0
MID_WEIGHT = 0.1
PINCH_WEIGHT = 3000.0
# the dq regularisation damps each Gauss-Newton step (1e-4 at tips 30): at 1e-4 against tips
# of 300 a static flat hand made the thumb's IP chatter +/-0.04 rad frame to frame (an
# undamped step at the straight finger's singularity); 1e-3 stops that, 3e-3 also keeps a
# finger from refolding 0.11 rad in a frame when a pinch lets go (tests/test_retarget_posture's
# sweep; 0.07 rad) and leaves the tips where 1e-3 does (sim-pinch: 3.1 -> 2.4 mm, the pinch
# error the same 2.9 mm)
REGULARIZATION = 3e-3
POSTURE_WEIGHT = 3e-4
# PIP->tip vector tasks ([[mapping.vector]]): on the bench's sets they change neither the tips
# nor the posture measurably with tips this heavy, but without them the simulated glove's
# resting hand ends with a robot DIP 0.88 rad bent (tests/test_teleop_cli.py's flat start,
# refused by its 0.8 rad gate; with them it engages under a 0.3 rad gate); None writes none
VECTOR_WEIGHT: float | None = 0.1


def _human_joints(chain: str) -> list[tuple[str, float]]:
    """(human joint, sign) driving robot joints 1-4 of a chain. Robot fingers: joint 1 MCP
    flexion, 2 abduction (positive toward the thumb: the human's sign for index and middle,
    the opposite for ring and little), 3 PIP, 4 DIP. Thumb: joint 1 flexes it palmar like the
    human CMC flexion, joint 2 swings it toward the fingers (the human's CMC adduction, with
    the chain turned onto the robot thumb's rest direction), 3 MCP, 4 IP."""
    if chain == "thumb":
        return [("thumb_cmc_flex", 1.0), ("thumb_cmc_abd", -1.0), ("thumb_mcp", 1.0),
                ("thumb_ip", 1.0)]  # fmt: skip
    abd = 1.0 if chain in ("index", "middle") else -1.0
    return [(f"{chain}_mcp_flex", 1.0), (f"{chain}_mcp_abd", abd), (f"{chain}_pip", 1.0),
            (f"{chain}_dip", 1.0)]  # fmt: skip


def joints() -> list[tuple[str, str, str, tuple, tuple, tuple, float]]:
    """(joint, parent link, child link, xyz, rpy, limits, velocity) of the right hand, names
    with a "{s}" side placeholder."""
    result = []
    for f in FINGERS:
        if f == 1:
            chain = [j for j in LAYOUT if j[0].startswith("finger1_")]
        else:
            chain = [j for j in LAYOUT if j[0] == f"finger{f}_joint1"]
            chain += [(f"finger{f}_{n}", xyz, rpy, FINGER_LIMITS[f].get(n, lim), vel)
                      for n, xyz, rpy, lim, vel in FINGER_CHAIN]  # fmt: skip
        for k, (name, xyz, rpy, lim, vel) in enumerate(chain, start=1):
            parent = "{s}_palm_link" if k == 1 else f"{{s}}_finger{f}_link{k - 1}"
            result.append((f"{{s}}_{name}", parent, f"{{s}}_finger{f}_link{k}", xyz, rpy, lim,
                           vel))  # fmt: skip
    return result


def _mirror(side: str, xyz, rpy):
    if side == "right":
        return xyz, rpy
    return (xyz[0], -xyz[1], xyz[2]), (-rpy[0], rpy[1], -rpy[2])


def _f(v: float) -> str:
    s = f"{v:.6g}"
    return "0" if s in ("-0", "0") else s


def _v(vs) -> str:
    return " ".join(_f(v) for v in vs)


def _segment_rpy(d) -> tuple[float, float, float]:
    """rpy turning +z onto direction d (for a URDF cylinder along d)."""
    x, y, z = d
    pitch = math.atan2(math.hypot(x, y), z)
    yaw = math.atan2(y, x)
    # R = Rz(yaw) Ry(pitch): +z -> (sin p cos y, sin p sin y, cos p)
    return (0.0, pitch, yaw)


def _capsule_xml(a, b, r: float, tag: str) -> list[str]:
    d = [b[i] - a[i] for i in range(3)]
    length = math.sqrt(sum(c * c for c in d))
    mid = [(a[i] + b[i]) / 2 for i in range(3)]
    out = [
        f"    <{tag}>",
        f'      <origin xyz="{_v(mid)}" rpy="{_v(_segment_rpy(d))}"/>',
        f'      <geometry><cylinder radius="{_f(r)}" length="{_f(length)}"/></geometry>',
        f"    </{tag}>",
    ]
    for p in (a, b):
        out += [
            f"    <{tag}>",
            f'      <origin xyz="{_v(p)}"/>',
            f'      <geometry><sphere radius="{_f(r)}"/></geometry>',
            f"    </{tag}>",
        ]
    return out


def _inertial(mass: float) -> list[str]:
    i = mass * 1e-4
    return [
        "    <inertial>",
        f'      <mass value="{_f(mass)}"/>',
        f'      <inertia ixx="{_f(i)}" ixy="0" ixz="0" iyy="{_f(i)}" iyz="0" izz="{_f(i)}"/>',
        "    </inertial>",
    ]


def segments(side: str) -> dict[str, tuple[tuple, tuple, float]]:
    """link -> (a, b, radius): each phalanx's capsule in its link frame (m)."""
    out = {}
    js = joints()
    child_origin = {parent: xyz for (_, parent, _c, xyz, _r, _l, _v) in js}
    for f in FINGERS:
        first = 1 if f == 1 else 2  # fingers' link1 is the tiny MCP cardan piece
        for k in range(first, 5):
            link = f"{{s}}_finger{f}_link{k}"
            b = TIP[min(f, 2)] if k == 4 else child_origin[link]
            b = _mirror(side, b, (0.0, 0.0, 0.0))[0]
            out[link.format(s=side)] = ((0.0, 0.0, 0.0), b, RADIUS[min(f, 2)])
    return out


def urdf(side: str) -> str:
    s = side
    lines = [
        '<?xml version="1.0"?>',
        f"<!-- generated by python -m oolglove.robots.gen: do not edit. The OOL {s} hand: the",
        "     WUJI hand's kinematic layout (20 joints) from primitive shapes; see gen.py. -->",
        f'<robot name="oolglove_hand_{s}">',
    ]
    centre, size = PALM_BOX
    centre = _mirror(s, centre, (0, 0, 0))[0]
    lines += [f'  <link name="{s}_palm_link">', *_inertial(0.2)]
    for tag in ("visual", "collision"):
        lines += [
            f"    <{tag}>",
            f'      <origin xyz="{_v(centre)}"/>',
            f'      <geometry><box size="{_v(size)}"/></geometry>',
            f"    </{tag}>",
        ]
    lines.append("  </link>")
    segs = segments(s)
    for name, parent, child, xyz, rpy, (lo, hi), vel in joints():
        name, parent, child = (x.format(s=s) for x in (name, parent, child))
        xyz, rpy = _mirror(s, xyz, rpy)
        lines += [f'  <link name="{child}">', *_inertial(0.015)]
        if child in segs:
            a, b, r = segs[child]
            lines += _capsule_xml(a, b, r, "visual") + _capsule_xml(a, b, r, "collision")
        else:
            for tag in ("visual", "collision"):
                lines += [
                    f"    <{tag}>",
                    f'      <geometry><sphere radius="{_f(RADIUS[2] * 0.9)}"/></geometry>',
                    f"    </{tag}>",
                ]
        lines += [
            "  </link>",
            f'  <joint name="{name}" type="revolute">',
            f'    <parent link="{parent}"/>',
            f'    <child link="{child}"/>',
            f'    <origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/>',
            '    <axis xyz="0 1 0"/>',
            f'    <limit lower="{_f(lo)}" upper="{_f(hi)}" effort="1" velocity="{_f(vel)}"/>',
            "  </joint>",
        ]
    for f in FINGERS:
        tip = _mirror(s, TIP[min(f, 2)], (0, 0, 0))[0]
        lines += [
            f'  <link name="{s}_finger{f}_tip_link"/>',
            f'  <joint name="{s}_finger{f}_tip_joint" type="fixed">',
            f'    <parent link="{s}_finger{f}_link4"/>',
            f'    <child link="{s}_finger{f}_tip_link"/>',
            f'    <origin xyz="{_v(tip)}"/>',
            "  </joint>",
        ]
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def _quat(rpy) -> tuple[float, float, float, float]:
    """wxyz of R = Rz(y) Ry(p) Rx(r) (the URDF rpy convention)."""
    r, p, y = (v / 2 for v in rpy)
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)  # fmt: skip


def mjcf(side: str) -> str:
    """The same hand as MJCF: bodies, hinge joints, capsule geoms, a site per fingertip."""
    s = side
    centre, size = PALM_BOX
    centre = _mirror(s, centre, (0, 0, 0))[0]
    segs = segments(s)
    children: dict[str, list] = {}
    for name, parent, child, xyz, rpy, lim, vel in joints():
        children.setdefault(parent.format(s=s), []).append(
            (name.format(s=s), child.format(s=s), *_mirror(s, xyz, rpy), lim, vel)
        )
    lines = [
        f"<!-- generated by python -m oolglove.robots.gen: do not edit. The OOL {s} hand as",
        "     MJCF (the same kinematics and capsules as the URDF); see gen.py. -->",
        f'<mujoco model="oolglove_hand_{s}">',
        '  <compiler angle="radian"/>',
        "  <worldbody>",
        f'    <body name="{s}_palm_link">',
        f'      <geom type="box" pos="{_v(centre)}" size="{_v([v / 2 for v in size])}"/>',
    ]

    def body(joint, link, xyz, rpy, lim, vel, depth):
        pad = "  " * depth
        out = [
            f'{pad}<body name="{link}" pos="{_v(xyz)}" quat="{_v(_quat(rpy))}">',
            f'{pad}  <joint name="{joint}" type="hinge" axis="0 1 0" range="{_v(lim)}"/>',
        ]
        if link in segs:
            a, b, r = segs[link]
            out.append(f'{pad}  <geom type="capsule" fromto="{_v(a)} {_v(b)}" size="{_f(r)}"/>')
        else:
            out.append(f'{pad}  <geom type="sphere" size="{_f(RADIUS[2] * 0.9)}"/>')
        for c in children.get(link, []):
            out += body(*c, depth + 1)
        if link.endswith("_link4"):
            f = int(link.split("finger")[1][0])
            tip = _mirror(s, TIP[min(f, 2)], (0, 0, 0))[0]
            out.append(f'{pad}  <site name="{s}_finger{f}_tip_link" pos="{_v(tip)}"/>')
        out.append(f"{pad}</body>")
        return out

    for c in children[f"{s}_palm_link"]:
        lines += body(*c, 3)
    lines += ["    </body>", "  </worldbody>", "</mujoco>"]
    return "\n".join(lines) + "\n"


def collision_pairs(s: str) -> list[tuple[str, str]]:
    """Capsule pairs checked for self-collision: links of different fingers that can meet
    (thumb vs every finger, neighbouring fingers, and one finger over)."""
    fingers = {f: [f"{s}_finger{f}_link{k}" for k in range(2, 5)] for f in range(2, 6)}
    thumb = [f"{s}_finger1_link{k}" for k in (3, 4)]
    pairs = []
    for f in range(2, 6):
        pairs += [(a, b) for a in thumb for b in fingers[f]]
    for f in range(2, 5):
        pairs += [(a, b) for a in fingers[f] for b in fingers[f + 1]]
    for f in range(2, 4):
        pairs += [(a, b) for a in fingers[f][1:] for b in fingers[f + 2][1:]]
    return pairs


def config(s: str, description: str, name: str, comment: str) -> str:
    tips = [4, 8, 12, 16, 20]
    mids = {1: (2, 3), 2: (6, 7), 3: (10, 11), 4: (14, 15), 5: (18, 19)}
    lines = [
        f"# generated by python -m oolglove.robots.gen: do not edit. {comment}",
        'format = "oolglove.retarget"',
        "version = 1",
        f'name = "{name}"',
        f'side = "{s}"',
        "",
        "[robot]",
        f'description = "{description}"',
        f'base_frame = "{s}_palm_link"',
        "joints = [",
        *[f'  "{s}_finger{f}_joint{k}",' for f in FINGERS for k in range(1, 5)],
        "]",
        "",
        "# H -> base: H +x (to the middle MCP) is the base's +z, H +z (dorsal) its -x",
        "[mapping]",
        "rotation_rpy_deg = [0.0, -90.0, 0.0]",
        "offset_m = [0.0, 0.0, 0.0]",
        "scale = 0.92",
        'scaling = "per_finger"',
        "length_window = 120",
        "",
    ]
    for f, kp in zip(FINGERS, tips, strict=True):
        lines += ["[[mapping.fingertip]]", f"keypoint = {kp}", f'frame = "{s}_finger{f}_tip_link"',
                  f"weight = {TIP_WEIGHT}", ""]  # fmt: skip
    for f in FINGERS:
        for kp, link in zip(mids[f], (3, 4), strict=True):
            lines += ["[[mapping.intermediate]]", f"keypoint = {kp}",
                      f'frame = "{s}_finger{f}_link{link}"', f"weight = {MID_WEIGHT}",
                      ""]  # fmt: skip
    for f in FINGERS:
        base = mids[f][0] - 1
        lines += [
            "[[mapping.chain]]",
            f"keypoints = [{base}, {base + 1}, {base + 2}, {base + 3}]",
            f'frames = ["{s}_finger{f}_link1", "{s}_finger{f}_link3", "{s}_finger{f}_link4", '
            f'"{s}_finger{f}_tip_link"]',
            "align = true",
            "",
        ]
    for f in FINGERS if VECTOR_WEIGHT is not None else ():
        base = mids[f][0] - 1
        lines += [
            "[[mapping.vector]]",
            f"keypoints = [{base + 1}, {base + 3}]",
            f'frames = ["{s}_finger{f}_link3", "{s}_finger{f}_tip_link"]',
            f"weight = {VECTOR_WEIGHT}",
            "",
        ]
    lines += ["# robot joint = scale * human joint + offset_rad (oolglove.hand.names.JOINT_NAMES)",
              "[mapping.joint_map]"]  # fmt: skip
    for f, chain in zip(FINGERS, CHAIN_NAMES, strict=True):
        for k, (human, sign) in enumerate(_human_joints(chain), start=1):
            lines.append(f'{s}_finger{f}_joint{k} = {{ human = "{human}", scale = {sign:.1f} }}')
    lines.append("")
    for f, kp in zip(range(2, 6), tips[1:], strict=True):
        lines += [
            "[[mapping.pinch]]",
            f"keypoints = [4, {kp}]",
            f'frames = ["{s}_finger1_tip_link", "{s}_finger{f}_tip_link"]',
            "engage_m = 0.04",
            "full_m = 0.02",
            "min_distance_m = 0.017",
            f"weight = {PINCH_WEIGHT}",
            "",
        ]
    lines += [
        "[solver]",
        "rate_hz = 120.0",
        "iterations = 2",
        "adaptive_iterations = true",
        f"regularization = {REGULARIZATION}",
        f"posture_weight = {POSTURE_WEIGHT}",
        'posture_source = "human"',
        "intermediate_full_error_m = 0.0",
        "joint_limits = true",
        "velocity_limits = true",
        "max_error_m = 0.03",
        "",
        "[filter]",
        'kind = "one_euro"',
        "min_cutoff_hz = 1.5",
        "beta = 20.0",
        "d_cutoff_hz = 1.0",
        "",
        "[collision]",
        "enabled = true",
        "margin_m = 0.001",
        "trigger_m = 0.01",
        "pairs = [",
        *[f'  ["{a}", "{b}"],' for a, b in collision_pairs(s)],
        "]",
        "",
    ]
    for f in FINGERS:
        first = 1 if f == 1 else 2
        for k in range(first, 5):
            end = f"{s}_finger{f}_tip_link" if k == 4 else f"{s}_finger{f}_link{k + 1}"
            lines += [
                "[[collision.capsule]]",
                f'link = "{s}_finger{f}_link{k}"',
                f'b = "{end}"',
                f"radius = {RADIUS[min(f, 2)]}",
                "",
            ]
    return "\n".join(lines).rstrip("\n") + "\n"


def outputs() -> dict[str, str]:
    """file name -> content of every generated file."""
    out = {}
    for s in ("right", "left"):
        out[f"oolglove_hand_{s}.urdf"] = urdf(s)
        out[f"oolglove_hand_{s}.xml"] = mjcf(s)
        out[f"oolglove_hand_{s}.toml"] = config(
            s, f"oolglove_hand_{s}.urdf", f"oolglove_hand_{s}",
            f"The OOL {s} hand (oolglove_hand_{s}.urdf).",
        )  # fmt: skip
    out["wuji_hand_right.toml"] = config(
        "right",
        "wuji_hand/urdf/right.urdf",
        "wuji_hand_right",
        "The real WUJI right hand: its description is looked up in the robot path "
        "($OOLGLOVE_ROBOT_PATH), not shipped.",
    )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m oolglove.robots.gen", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    ap.add_argument("--check", action="store_true", help="compare instead of writing")
    ap.add_argument("--out", type=Path, default=HERE, help="folder to write to")
    args = ap.parse_args(argv)
    stale = []
    for name, text in outputs().items():
        path = args.out / name
        if args.check:
            if not path.is_file() or path.read_text(encoding="utf-8") != text:
                stale.append(name)
        else:
            path.write_text(text, encoding="utf-8")
    if stale:
        print(f"out of date: {', '.join(stale)} (run python -m oolglove.robots.gen)",
              file=sys.stderr)  # fmt: skip
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
