"""Dexterous-hand retargeting: 21 human keypoints (m, frame H) -> robot hand joint angles (rad).

One differential-IK problem per frame, solved with placo's `KinematicsSolver` (a QP over the
joint velocities), warm started from the previous frame::

    from oolglove.retarget import DexHandRetargeter

    rt = DexHandRetargeter("oolglove_hand_right")          # a shipped config, or a .toml path
    result = rt.retarget(state.keypoints, side="right", t=state.t)
    result.status           # SolveStatus.OK / NOT_CONVERGED / FAILED
    result.joints           # {"right_finger1_joint1": 0.31, ...} rad, by name
    rt.stats                # frames, ok, not_converged, failed, rejected, side_refused

Per frame (the config file's keys in brackets, see `oolglove.retarget.config`):

1. the keypoints are checked (shape (21, 3), finite, inside 0.5 m of the wrist; otherwise
   `RetargetInputError`, counted in ``stats.rejected``) and the glove side must be the config's
   ``side`` (`SideMismatchError`, counted: a left hand never drives a right robot hand);
2. temporal filter on the keypoints ([filter]: one-euro, low-pass or none);
3. targets in the robot's base frame: ``p = R @ (scale * p_H) + offset`` ([mapping]);
4. tasks: a position task per fingertip, low-weight position tasks on intermediate links (they
   pull a finger out of the local minima that tip-only tracking gets stuck in; each weighs in
   as its finger's tip error grows, fully at ``intermediate_full_error_m``), per pinch a
   distance task between the robot's thumb and finger tips whose weight rises from 0 to full as
   the human tips close from ``engage_m`` to ``full_m`` while those two tips' position tasks
   fade to a tenth, a posture task toward [solver.posture], regularisation on dq;
5. constraints: joint limits, velocity limits (over the time since the previous frame, from
   ``t``, or ``1 / rate_hz`` without times; bounded to [0.1, 50] ms), self-collision
   avoidance between the [collision] capsules of the listed link pairs;
6. ``iterations`` QP steps (with ``adaptive_iterations``, a step after the first only if the
   one before was velocity limited); the result is clipped into the joint limits (exactly).
   The first frame after `reset` runs 20 steps without the velocity limit, so the stream starts
   converged (bringing a real robot there gently is the teleop loop's gated start); a start
   pose outside the limits keeps the velocity limit, so it comes back at the limit speed.

A failed solve (the QP raised, or produced non-finite angles) is never hidden: the result has
status FAILED and holds the last good pose, and ``stats.failed`` counts it. A solve whose
fingertips stay further than ``max_error_m`` from their targets is NOT_CONVERGED (counted; its
angles are still within limits and used).

Joints are addressed by name everywhere (output dict, ``positions`` in ``joint_names`` order,
posture, `reset`), never by their order in the description. placo is imported here, lazily: it
is the ``teleop`` extra.
"""

from __future__ import annotations

import contextlib
import enum
import math
import os
import time
import xml.etree.ElementTree as ET
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from oolglove.hand.names import JOINT_NAMES, N_JOINTS
from oolglove.retarget import _kin
from oolglove.retarget._kin import HandKinematics
from oolglove.retarget.config import ConfigError, RetargetConfig, load_config
from oolglove.retarget.filters import LowPassFilter, NoFilter, OneEuroFilter
from oolglove.retarget.human import (
    _ABD_SIGN,
    CHAIN_KEYPOINTS,
    BoneLengths,
    joint_angles_from_keypoints,
)

#: keypoints further than this from the wrist (m) are refused as not a hand
MAX_KEYPOINT_RADIUS_M = 0.5
#: bounds of the time step (s) the velocity limits act over: a stalled stream resuming after a
#: pause still moves at most MAX_DT_S worth of velocity limit per frame
MIN_DT_S, MAX_DT_S = 1e-4, 0.05
#: QP steps of the first frame after a reset (it converges from the start pose)
FIRST_FRAME_ITERATIONS = 20
#: a full pinch leaves its two fingertips' position tasks this share of their weight
PINCH_TIP_SHARE = 0.02
#: adaptive iterations: a step in which a joint moved this share of its velocity limit (or
#: more) counts as velocity limited, and the frame's next step runs
VELOCITY_LIMITED_SHARE = 0.9
#: a capsule pair enters placo's collision model for a QP step when it is closer than the
#: constraint's trigger distance plus this (m; placo itself constrains only the pairs under the
#: trigger, so the QP is the same: the slack only covers rounding between coal and our kernel)
PAIR_SLACK_M = 1e-4


class RetargetInputError(ValueError):
    """A keypoint frame that cannot be a hand (wrong shape, NaN/inf, out of range)."""


class SideMismatchError(ValueError):
    """The keypoints are of the other hand than the robot hand config follows."""


class SolveStatus(enum.Enum):
    """How one frame's solve went."""

    OK = "ok"
    #: a fingertip ended further than max_error_m from its target (e.g. out of reach)
    NOT_CONVERGED = "not_converged"
    #: the QP failed or diverged: the result holds the last good pose
    FAILED = "failed"


@dataclass(frozen=True)
class RetargetResult:
    """One retargeted frame.

    names: the commanded joints (the config's robot.joints order); positions: (n,) rad in that
    order; status: SolveStatus; error_m: the largest fingertip distance to its target (m, base
    frame); pinch: the blend weight in [0, 1] of each [[mapping.pinch]] task; solve_s: wall time
    of the solve (s); message: why a frame FAILED or is NOT_CONVERGED ("" when OK).
    """

    names: tuple[str, ...]
    positions: np.ndarray
    status: SolveStatus
    error_m: float
    pinch: tuple[float, ...]
    solve_s: float
    message: str = ""

    @property
    def joints(self) -> dict[str, float]:
        """Joint angles by name, rad."""
        return dict(zip(self.names, self.positions.tolist(), strict=True))

    @property
    def ok(self) -> bool:
        return self.status is SolveStatus.OK


@dataclass
class RetargetStats:
    """Counters since construction: frames solved, by status, and refused inputs."""

    frames: int = 0
    ok: int = 0
    not_converged: int = 0
    failed: int = 0
    rejected: int = 0
    side_refused: int = 0
    last_failure: str = ""
    #: wall time (s) of the last 10 000 solves
    solve_s: deque[float] = field(default_factory=lambda: deque(maxlen=10_000), repr=False)


def _placo():
    try:
        import placo
    except ImportError:
        raise ImportError(
            "dexterous-hand retargeting needs placo: pip install 'oolglove[teleop]'"
        ) from None
    return placo


def _rpy_matrix(rpy_deg) -> np.ndarray:
    r, p, y = np.radians(rpy_deg)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _check_joint_angles(joint_angles) -> np.ndarray:
    """(20,) float array of human joint angles (rad), or RetargetInputError saying why not."""
    try:
        q = np.asarray(joint_angles, dtype=float)
    except (TypeError, ValueError) as e:
        raise RetargetInputError(f"joint_angles: not a numeric array ({e})") from None
    if q.shape != (N_JOINTS,):
        raise RetargetInputError(f"joint_angles: expected shape ({N_JOINTS},), got {q.shape}")
    if not np.isfinite(q).all():
        raise RetargetInputError(f"joint_angles: NaN or inf at {np.flatnonzero(~np.isfinite(q))}")
    if np.abs(q).max() > 2 * math.pi:
        raise RetargetInputError("joint_angles: an angle beyond 2 pi: not radians?")
    return q


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector a onto unit vector b."""
    v, c = np.cross(a, b), float(np.dot(a, b))
    if c < -1 + 1e-9:  # opposite: half a turn about any axis normal to a
        axis = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


def check_keypoints(keypoints) -> np.ndarray:
    """(21, 3) float array of a keypoint frame (m, H), or RetargetInputError saying why not."""
    try:
        kp = np.asarray(keypoints, dtype=float)
    except (TypeError, ValueError) as e:
        raise RetargetInputError(f"keypoints: not a numeric array ({e})") from None
    if kp.shape != (21, 3):
        raise RetargetInputError(f"keypoints: expected shape (21, 3), got {kp.shape}")
    if _kin.check_frame(kp, MAX_KEYPOINT_RADIUS_M**2) == 0:  # compiled: the usual frame
        return kp
    if not np.isfinite(kp).all():
        bad = ~np.isfinite(kp).all(axis=1)
        raise RetargetInputError(f"keypoints: NaN or inf at keypoint(s) {np.flatnonzero(bad)}")
    d = kp - kp[0]
    with np.errstate(over="ignore"):
        r2 = np.einsum("ij,ij->i", d, d)
    if r2.max() > MAX_KEYPOINT_RADIUS_M**2:
        r = np.sqrt(r2)
        k = int(r.argmax())
        raise RetargetInputError(
            f"keypoints: keypoint {k} is {r[k]:.3g} m from the wrist (limit "
            f"{MAX_KEYPOINT_RADIUS_M} m): not metres in the hand frame H?"
        )
    return kp


def _stripped_urdf(path: Path) -> str:
    """The URDF's text without visual and collision elements (the solver needs neither: the
    capsules are added from the config, and meshes would only slow loading)."""
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as e:
        raise ConfigError(f"{path.name}: not a readable URDF: {e}") from None
    if root.tag != "robot":
        raise ConfigError(f"{path.name}: not a URDF (root element <{root.tag}>, expected <robot>)")
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for e in link.findall(tag):
                link.remove(e)
    return ET.tostring(root, encoding="unicode")


@contextlib.contextmanager
def _quiet_stdout():
    """placo prints "Loading model" for MJCF files on the C stdout; keep it off ours."""
    try:
        fd = os.dup(1)
    except OSError:
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(fd, 1)
        os.close(fd)


class DexHandRetargeter:
    """Human keypoints -> robot hand joint angles; see the module docstring.

    config: a `RetargetConfig`, a .toml path, or the name of a shipped config
    (``oolglove.retarget.shipped_configs()``). robot_path: extra folders to find the robot
    description in (see `oolglove.retarget.config.robot_path`).
    """

    def __init__(self, config: RetargetConfig | str | Path,
                 robot_path: list[str | Path] | None = None) -> None:  # fmt: skip
        if not isinstance(config, RetargetConfig):
            config = load_config(config, robot_path)
        self.config = cfg = config
        placo = _placo()
        self._placo = placo
        where = cfg.path.name if cfg.path else cfg.name or "config"
        try:
            if cfg.is_mjcf:
                with _quiet_stdout():
                    robot = placo.RobotWrapper(
                        str(cfg.description), placo.Flags.mjcf | placo.Flags.ignore_collisions
                    )
            else:
                robot = placo.RobotWrapper(
                    str(cfg.description.parent), placo.Flags.ignore_collisions,
                    _stripped_urdf(cfg.description),
                )  # fmt: skip
        except RuntimeError as e:
            raise ConfigError(f"{where}: robot description {cfg.description}: {e}") from None
        self.robot = robot
        model = robot.model
        frames = {f.name for f in model.frames}
        model_joints = [n for n in model.names[1:] if n != "root_joint"]

        def need_frame(name: str, key: str) -> None:
            if name not in frames:
                raise ConfigError(f"{where}: {key}: frame {name!r} is not in "
                                  f"{cfg.description.name}")  # fmt: skip

        need_frame(cfg.base_frame, "robot.base_frame")
        missing = [j for j in cfg.joints if j not in model_joints]
        if missing:
            raise ConfigError(
                f"{where}: robot.joints: {', '.join(missing)} not in {cfg.description.name} "
                f"(it has {', '.join(model_joints)})"
            )
        for k, t in enumerate(cfg.fingertips):
            need_frame(t.frame, f"mapping.fingertip[{k}].frame")
        for k, t in enumerate(cfg.intermediates):
            need_frame(t.frame, f"mapping.intermediate[{k}].frame")
        for k, p in enumerate(cfg.pinches):
            for f in p.frames:
                need_frame(f, f"mapping.pinch[{k}].frames")
        for k, c in enumerate(cfg.collision.capsules):
            need_frame(c.link, f"collision.capsule[{k}].link")
            for end in (c.a, c.b):
                if isinstance(end, str):
                    need_frame(end, f"collision.capsule[{k}]")
        for k, c in enumerate(cfg.chains):
            for f in c.frames:
                need_frame(f, f"mapping.chain[{k}].frames")
        for k, v in enumerate(cfg.vectors):
            for f in v.frames:
                need_frame(f, f"mapping.vector[{k}].frames")
        for k, name in enumerate(cfg.solver.posture):
            if name not in cfg.joints:
                raise ConfigError(f"{where}: solver.posture: {name!r} not in robot.joints [{k}]")

        self.joint_names: tuple[str, ...] = cfg.joints
        self.side = cfg.side
        self._offsets = np.array([robot.get_joint_offset(j) for j in cfg.joints])
        lo, hi = model.lowerPositionLimit[self._offsets], model.upperPositionLimit[self._offsets]
        if not (np.isfinite(lo).all() and np.isfinite(hi).all() and (lo <= hi).all()):
            bad = [j for j, a, b in zip(cfg.joints, lo, hi, strict=True)
                   if not (math.isfinite(a) and math.isfinite(b) and a <= b)]  # fmt: skip
            raise ConfigError(f"{where}: {cfg.description.name}: joint(s) {', '.join(bad)} have "
                              "no finite position limits")  # fmt: skip
        self.lower, self.upper = lo.copy(), hi.copy()
        # MJCF (and some URDFs) carry no velocity limit: use the config's default
        for j in cfg.joints:
            v = float(model.velocityLimit[robot.get_joint_v_offset(j)])
            if not (math.isfinite(v) and 0 < v < 1e6):
                robot.set_velocity_limit(j, cfg.solver.default_velocity_rad_s)
        self._others = [j for j in model_joints if j not in cfg.joints]
        self._vmax = np.array(
            [float(model.velocityLimit[robot.get_joint_v_offset(j)]) for j in cfg.joints]
        )

        self._R = _rpy_matrix(cfg.rotation_rpy_deg)
        self._offset = np.asarray(cfg.offset_m, dtype=float)
        self._scale = cfg.scale
        robot.update_kinematics()
        self._T_world_base = robot.get_T_world_frame(cfg.base_frame).copy()
        self._base_is_world = bool(np.allclose(self._T_world_base, np.eye(4), atol=1e-12))
        self._build_chains()
        self._weights: dict[str, float] = {}
        self._capsule_index = self._add_capsules()
        self._build_solver()
        self._build_kinematics()
        self.stats = RetargetStats()
        self.reset()

    # -- construction -------------------------------------------------------------------

    def _add_capsules(self) -> dict[str, int]:
        """Adds the config's capsules to the collision model (and its pairs, if enabled);
        returns link -> geometry index."""
        import pinocchio as pin

        cfg, robot = self.config, self.robot
        model, gm = robot.model, robot.collision_model
        data = model.createData()
        pin.framesForwardKinematics(model, data, pin.neutral(model))
        index: dict[str, int] = {}
        for c in cfg.collision.capsules:
            fid = model.getFrameId(c.link)
            inv = data.oMf[fid].inverse()

            a, b = (
                inv.act(data.oMf[model.getFrameId(end)].translation)
                if isinstance(end, str)
                else np.asarray(end, dtype=float)
                for end in (c.a, c.b)
            )
            axis = b - a
            length = float(np.linalg.norm(axis))
            z = axis / length if length > 1e-9 else np.array([0.0, 0.0, 1.0])
            # any rotation taking +z onto the segment's direction
            helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
            x = np.cross(helper, z)
            x /= np.linalg.norm(x)
            R = np.column_stack([x, np.cross(z, x), z])
            frame = model.frames[fid]
            placement = frame.placement * pin.SE3(R, (a + b) / 2)
            name = f"capsule:{c.link}"
            shape = pin.GeometryObject.CreateCapsule(c.radius, length).geometry  # coal's, via pin
            go = pin.GeometryObject(name, frame.parentJoint, fid, placement, shape)
            index[c.link] = gm.addGeometryObject(go)
        if cfg.collision.enabled:
            for a, b in cfg.collision.pairs:
                gm.addCollisionPair(pin.CollisionPair(index[a], index[b]))
        return index

    def _build_kinematics(self) -> None:
        """The compiled kinematics (`oolglove.retarget._kin`) of the fingertips, the vector
        tasks' first frames and the capsule pairs; with it, each QP step hands placo only the
        pairs near enough to matter. None (placo is asked instead) for a joint type it does
        not handle."""
        import pinocchio as pin

        cfg, index = self.config, self._capsule_index
        pairs = [(index[a], index[b]) for a, b in cfg.collision.pairs]
        self._pair_objs = [pin.CollisionPair(a, b) for a, b in pairs]
        # which of the config's pairs are in the collision model now
        self._pair_on = np.full(len(pairs), cfg.collision.enabled)
        self._pair_cut = cfg.collision.trigger_m + PAIR_SLACK_M
        self._kin = HandKinematics.from_robot(
            self.robot, self._tip_frame_names + self._vector_from, list(index.values()), pairs
        )
        self._filter_pairs = self._kin is not None and cfg.collision.enabled

    def _set_pairs(self, on: np.ndarray) -> None:
        """Puts exactly the config's pairs where ``on`` is True into the collision model (only
        the changes are made)."""
        gm = self.robot.collision_model
        for k in np.flatnonzero(on != self._pair_on).tolist():
            if on[k]:
                gm.addCollisionPair(self._pair_objs[k])
            else:
                gm.removeCollisionPair(self._pair_objs[k])
        self._pair_on = on.copy()

    def _build_chains(self) -> None:
        """Per-finger scaling: each [[mapping.chain]]'s robot points at zero angles (base
        frame), its bone lengths, and (``align``) the rotation taking the human's straight
        chain frame (+x of H along the chain, +y its flexion axis, through the config's
        rotation) onto the robot chain's at zero angles (+x from its base to its tip, +y the
        axis of the joint that moves its second frame)."""
        cfg = self.config
        self._chain_kp = np.array([c.keypoints for c in cfg.chains], int).reshape(-1, 4)
        n = len(cfg.chains)
        self._chain_base = np.zeros((n, 3))
        self._chain_len = np.zeros((n, 3))
        self._chain_rot = np.zeros((n, 3, 3))
        zero = np.zeros(len(self.joint_names))
        human = self._R  # columns: H's x, y, z in the base frame
        for k, c in enumerate(cfg.chains):
            pts = self.frame_positions(list(c.frames), zero)
            self._chain_base[k] = pts[0]
            self._chain_len[k] = np.linalg.norm(np.diff(pts, axis=0), axis=1)
            if not c.align:
                self._chain_rot[k] = human
                continue
            x = pts[3] - pts[0]
            x /= np.linalg.norm(x)
            y = self._joint_axis(c.frames[1])
            y = y - (y @ x) * x
            if np.linalg.norm(y) < 1e-6:  # the axis along the chain: no flexion plane
                self._chain_rot[k] = _rotation_between(human[:, 0], x) @ human
                continue
            y /= np.linalg.norm(y)
            robot = np.column_stack([x, y, np.cross(x, y)])
            self._chain_rot[k] = robot @ human.T @ human  # robot frame in H's axes, then R
        self._kp_chain = {int(kp): k for k, c in enumerate(cfg.chains) for kp in c.keypoints}
        # the five human chains in their order: their bones serve the human joint angles too
        self._chains_are_human = bool(np.array_equal(self._chain_kp, CHAIN_KEYPOINTS))
        self._abd_sign = _ABD_SIGN[cfg.side].astype(float)
        self._ratio: list[float] = []
        self._chain_rot_T = np.ascontiguousarray(self._chain_rot.transpose(0, 2, 1))
        self._bone_ratio = np.ones((n, 3, 1))
        self._bone_ratio_of: np.ndarray | None = None
        self._ratio_of: np.ndarray | None = None

    def _joint_axis(self, frame: str) -> np.ndarray:
        """Unit rotation axis (base frame, at zero angles) of the joint ``frame`` hangs on,
        measured: turn that joint a little and see how the frame turns."""
        model = self.robot.model
        joint = model.names[model.frames[model.getFrameId(frame)].parentJoint]
        if joint not in self.joint_names:
            return np.zeros(3)
        k = self.joint_names.index(joint)
        T = self._T_world_base[:3, :3]
        q = np.zeros(len(self.joint_names))
        self._set_q(q)
        R0 = T.T @ self.robot.get_T_world_frame(frame)[:3, :3]
        q[k] = 1e-4
        self._set_q(q)
        R1 = T.T @ self.robot.get_T_world_frame(frame)[:3, :3]
        self._set_q(np.zeros(len(self.joint_names)))
        W = (R1 @ R0.T - (R1 @ R0.T).T) / 2
        axis = np.array([W[2, 1], W[0, 2], W[1, 0]])
        return axis / max(np.linalg.norm(axis), 1e-12)

    def _joint_owner(self, joint: str) -> int:
        """Index of the fingertip task whose chain holds ``joint`` (-1: none)."""
        model = self.robot.model
        jid = model.getJointId(joint)
        for k, t in enumerate(self.config.fingertips):
            j = model.frames[model.getFrameId(t.frame)].parentJoint
            while j > 0:
                if j == jid:
                    return k
                j = model.parents[j]
        return -1

    def _owner_tip(self, frame: str) -> int:
        """Index of the fingertip task whose chain holds ``frame`` (-1: none)."""
        model = self.robot.model
        joint = model.frames[model.getFrameId(frame)].parentJoint
        for k, t in enumerate(self.config.fingertips):
            j = model.frames[model.getFrameId(t.frame)].parentJoint
            while j > 0:
                if j == joint:
                    return k
                j = model.parents[j]
        return -1

    def _build_solver(self) -> None:
        cfg, robot, placo = self.config, self.robot, self._placo
        solver = placo.KinematicsSolver(robot)
        solver.mask_fbase(True)
        for j in self._others:
            solver.mask_dof(j)
        solver.enable_joint_limits(cfg.solver.joint_limits)
        solver.enable_velocity_limits(cfg.solver.velocity_limits)
        solver.dt = 1.0 / (cfg.solver.rate_hz * cfg.solver.iterations)
        self._tip_tasks = []
        self._tip_keypoints = [t.keypoint for t in cfg.fingertips]
        self._tip_kp_array = np.array(self._tip_keypoints, dtype=np.int64)
        self._tip_frame_names = [t.frame for t in cfg.fingertips]
        for k, t in enumerate(cfg.fingertips):
            task = solver.add_position_task(t.frame, np.zeros(3))
            task.configure(f"tip{k}:{t.frame}", "soft", t.weight)
            self._tip_tasks.append(task)
        self._mid_tasks = []
        self._mid_owner = [self._owner_tip(t.frame) for t in cfg.intermediates]
        for k, t in enumerate(cfg.intermediates):
            task = solver.add_position_task(t.frame, np.zeros(3))
            task.configure(f"mid{k}:{t.frame}", "soft", t.weight)
            self._mid_tasks.append(task)
        self._pinch_tasks = []
        tip_index = {t.frame: k for k, t in enumerate(cfg.fingertips)}
        self._pinch_tips = []
        for k, p in enumerate(cfg.pinches):
            task = solver.add_distance_task(p.frames[0], p.frames[1], p.min_distance_m)
            task.configure(f"pinch{k}", "soft", 0.0)
            self._pinch_tasks.append(task)
            self._pinch_tips.append([tip_index[f] for f in p.frames if f in tip_index])
        self._vector_tasks = []
        for k, v in enumerate(cfg.vectors):
            task = solver.add_relative_position_task(v.frames[0], v.frames[1], np.zeros(3))
            task.configure(f"vector{k}:{v.frames[0]}->{v.frames[1]}", "soft", v.weight)
            self._vector_tasks.append(task)
        self._vector_kp = np.array([v.keypoints for v in cfg.vectors], int).reshape(-1, 2)
        self._vector_owner = np.array([self._owner_tip(v.frames[1]) for v in cfg.vectors], int)
        self._vector_from = [v.frames[0] for v in cfg.vectors]
        self._vector_weight = np.array([v.weight for v in cfg.vectors])
        self._mid_keypoints = [t.keypoint for t in cfg.intermediates]
        self._mid_weight = np.array([t.weight for t in cfg.intermediates])
        self._mid_owner = np.array(self._mid_owner, int)
        self._tip_weight = np.array([t.weight for t in cfg.fingertips])
        self._pinch_kp = np.array([p.keypoints for p in cfg.pinches], int).reshape(-1, 2)
        self._pinch_engage = np.array([p.engage_m for p in cfg.pinches])
        self._pinch_span = np.array([p.engage_m - p.full_m for p in cfg.pinches])
        self._pinch_min = np.array([p.min_distance_m for p in cfg.pinches])
        self._pinch_weight = np.array([p.weight for p in cfg.pinches])
        self._pinch_scale_of: object = ()  # the median the cached pinch scales are of
        self._ones_tips = np.ones(len(cfg.fingertips))
        self._ones_shape = np.ones(len(cfg.fingertips) + 1)
        self._ones_mid = np.ones(len(cfg.intermediates))
        self._weights_key: tuple | None = None
        self._engaged = True  # configure the pinch tasks on the first frame
        self._posture = solver.add_joints_task()
        bounds = zip(self.joint_names, self.lower, self.upper, strict=True)
        posture = {
            j: float(np.clip(cfg.solver.posture.get(j, 0.0), lo, hi)) for j, lo, hi in bounds
        }
        # the human posture: robot joint k = scale * human joint + offset, by name
        human_index = {n: i for i, n in enumerate(JOINT_NAMES)}
        mapped = [j for j in self.joint_names if j in cfg.joint_map]
        self._map_robot = np.array([self.joint_names.index(j) for j in mapped], int)
        self._map_human = np.array([human_index[cfg.joint_map[j].human] for j in mapped], int)
        self._map_scale = np.array([cfg.joint_map[j].scale for j in mapped])
        self._map_offset = np.array([cfg.joint_map[j].offset_rad for j in mapped])
        self._human_posture = cfg.solver.posture_source == "human"
        self._map_owner = np.array([self._joint_owner(j) for j in mapped], int)
        self._map_names = mapped
        self._map_lower = self.lower[self._map_robot]
        self._map_upper = self.upper[self._map_robot]
        if self._human_posture:
            # only the mapped joints (and those [solver.posture] names) are pulled
            posture = {j: v for j, v in posture.items() if j in cfg.joint_map
                       or j in cfg.solver.posture}  # fmt: skip
        self._posture_names = list(posture)
        self._posture.set_joints(posture)
        self._posture.configure("posture", "soft", max(cfg.solver.posture_weight, 1e-12))
        self._neutral = np.array([posture[j] for j in self.joint_names])
        if cfg.solver.regularization > 0:
            solver.add_regularization_task(cfg.solver.regularization)
        if cfg.collision.enabled:
            c = solver.add_avoid_self_collisions_constraint()
            c.configure("self_collisions", "hard", 1.0)
            c.self_collisions_margin = cfg.collision.margin_m
            c.self_collisions_trigger = cfg.collision.trigger_m
        self.solver = solver

    # -- state --------------------------------------------------------------------------

    def reset(self, q: dict[str, float] | None = None) -> None:
        """Restarts the stream: filters cleared; joints set to ``q`` (rad by name; joints not
        named take the posture, or to the posture if ``q`` is None). Values outside the limits
        are allowed (a real robot may start there): the solver brings them back at the
        velocity limits. Unknown names or non-finite values raise ValueError."""
        target = self._neutral.copy()
        for name, v in (q or {}).items():
            if name not in self.joint_names:
                raise ValueError(f"reset: unknown joint {name!r} (joints: "
                                 f"{', '.join(self.joint_names)})")  # fmt: skip
            if not math.isfinite(v):
                raise ValueError(f"reset: {name}: expected a finite angle in rad, got {v!r}")
            target[self.joint_names.index(name)] = v
        self._set_q(target)
        self._last_good = np.clip(target, self.lower, self.upper)
        self._start_in_limits = bool(np.array_equal(self._last_good, target))
        f = self.config.filter
        if f.kind == "one_euro":
            self._filter = OneEuroFilter(f.min_cutoff_hz, f.beta, f.d_cutoff_hz)
        elif f.kind == "lowpass":
            self._filter = LowPassFilter(f.cutoff_hz)
        else:
            self._filter = NoFilter()
        self._lengths = BoneLengths(self.config.length_window, chains=self._chain_kp)
        self._frame = 0
        self._t_prev: float | None = None
        self._tip_err = np.full(len(self.config.fingertips), np.inf)

    def _set_q(self, q: np.ndarray) -> None:
        state_q = self.robot.state.q
        state_q[self._offsets] = q
        self.robot.state.q = state_q
        self.robot.state.qd = np.zeros_like(self.robot.state.qd)
        self.robot.update_kinematics()

    def _frames_world(self, frames: list[str]) -> np.ndarray:
        """(len(frames), 3) world positions (m) of frames, from the current kinematics."""
        get = self.robot.get_T_world_frame
        return np.array([get(f)[:3, 3] for f in frames])

    def _get_q(self) -> np.ndarray:
        return np.asarray(self.robot.state.q)[self._offsets]

    @property
    def positions(self) -> np.ndarray:
        """The current joint angles (rad, ``joint_names`` order)."""
        return self._get_q().copy()

    def limits(self) -> dict[str, tuple[float, float]]:
        """Position limits (rad) by joint name, from the robot description."""
        bounds = zip(self.joint_names, self.lower, self.upper, strict=True)
        return {j: (float(lo), float(hi)) for j, lo, hi in bounds}

    # -- the mapping --------------------------------------------------------------------

    def targets(self, keypoints: np.ndarray, lengths: np.ndarray | None = None) -> np.ndarray:
        """Keypoints (..., 21, 3) m in H -> their targets (..., 21, 3) m in the robot's base
        frame (no filtering, no state change).

        ``scaling = "global"``: ``R @ (scale * p) + offset`` for every keypoint. ``"per_finger"``:
        the keypoints of each [[mapping.chain]] are rebuilt on the robot's chain: from the
        robot's chain base (its first frame at zero angles), bone by bone, each human bone
        (turned by R and the chain's alignment) scaled by robot bone length / human bone
        length, the human's taken from ``lengths`` ((chains, 3) m; None: the running median
        of the frames retargeted so far, else these keypoints' own). Other keypoints (the
        wrist) take the global map."""
        kp = np.asarray(keypoints, float)
        if self.config.scaling != "per_finger":
            return (self._scale * kp) @ self._R.T + self._offset
        pts = kp[..., self._chain_kp, :]  # (..., n, 4, 3)
        bones = pts[..., 1:, :] - pts[..., :-1, :]
        if lengths is None and self._lengths.median is not None:
            ratio = self._median_ratio()
        else:
            human = np.linalg.norm(bones, axis=-1) if lengths is None else lengths
            ratio = (self._chain_len / np.maximum(np.asarray(human, float), 1e-3))[..., None]
        return self._chain_targets(kp, bones, ratio)

    def _median_ratio(self) -> np.ndarray:
        """(chains, 3, 1) robot / human bone lengths, the human's the running median."""
        median = self._lengths.median
        if median is not self._bone_ratio_of:  # refreshed every few frames
            self._bone_ratio = (self._chain_len / np.maximum(median, 1e-3))[..., None]
            self._bone_ratio_of = median
        return self._bone_ratio

    def _chain_targets(self, kp: np.ndarray, bones: np.ndarray, ratio: np.ndarray) -> np.ndarray:
        """`targets` from the chains' human bones (..., n, 3, 3) and length ratios."""
        out = (self._scale * kp) @ self._R.T + self._offset
        bones = (bones * ratio) @ self._chain_rot_T  # scaled, each chain's rotation, row-wise
        chain = out[..., self._chain_kp, :]
        chain[..., 0, :] = self._chain_base
        chain[..., 1:, :] = self._chain_base[:, None, :] + np.cumsum(bones, axis=-2)
        out[..., self._chain_kp, :] = chain
        return out

    def keypoints_for(self, targets: np.ndarray) -> np.ndarray:
        """Human keypoints (21, 3) m in H whose targets are ``targets`` (21, 3) m in the base
        frame: the inverse of `targets` for a hand whose bones are as long as the robot's
        (then the per-finger scale is 1). For tests and benchmarks: robot poses as input."""
        tg = np.asarray(targets, float)
        kp = (tg - self._offset) @ self._R / self._scale
        if self.config.scaling != "per_finger":
            return kp
        for k, idx in enumerate(self._chain_kp):
            bones = np.diff(tg[idx], axis=0) @ self._chain_rot[k]  # R^T b, row-wise
            kp[idx[0]] = (self._chain_base[k] - self._offset) @ self._R / self._scale
            kp[idx[1:]] = kp[idx[0]] + np.cumsum(bones, axis=0)
        return kp

    def frame_positions(self, frames: list[str], q: dict[str, float] | np.ndarray | None = None
                        ) -> np.ndarray:  # fmt: skip
        """Positions (len(frames), 3) m in the base frame of robot frames at joint angles ``q``
        (by name, or an array in ``joint_names`` order; None: the current state). Leaves the
        solver's state as it was."""
        saved = self._get_q().copy()
        if q is not None:
            if isinstance(q, dict):
                arr = saved.copy()
                for name, v in q.items():
                    arr[self.joint_names.index(name)] = v
                q = arr
            self._set_q(np.asarray(q, float))
        T = self._T_world_base
        out = np.array([self.robot.get_T_world_frame(f)[:3, 3] for f in frames])
        out = (out - T[:3, 3]) @ T[:3, :3]
        if q is not None:
            self._set_q(saved)
        return out

    def collisions(self, margin_m: float = 0.0) -> list[tuple[str, str, float]]:
        """Capsule pairs of [collision].pairs closer than ``margin_m`` (m) at the current state:
        (link a, link b, signed distance m; negative: penetrating). Computed even when the
        constraint is disabled (Pinocchio / coal on every listed pair, whichever pairs the
        last QP step was given)."""
        gm = self.robot.collision_model
        saved = self._pair_on
        self._set_pairs(np.ones_like(saved))
        try:
            distances = self.robot.distances()
        finally:
            self._set_pairs(saved)
        out = []
        for d in distances:
            if d.min_distance < margin_m:
                a = gm.geometryObjects[d.objA].name.removeprefix("capsule:")
                b = gm.geometryObjects[d.objB].name.removeprefix("capsule:")
                out.append((a, b, float(d.min_distance)))
        return out

    # -- per frame ----------------------------------------------------------------------

    def retarget(self, keypoints, side: str, t: float | None = None,
                 joint_angles=None) -> RetargetResult:  # fmt: skip
        """One keypoint frame (21, 3) m in H of the glove ``side`` at stream time ``t`` (s;
        None: frames are taken ``1 / rate_hz`` apart) -> joint angles.

        ``joint_angles``: the human's 20 joint angles (rad, `JOINT_NAMES` order, e.g. a
        HandState's) for the posture term when ``posture_source = "human"``; None: estimated
        from the (filtered) keypoints (`joint_angles_from_keypoints`).

        Raises SideMismatchError if ``side`` is not the config's side and RetargetInputError
        for keypoints (or joint angles) that cannot be a hand; both are counted in ``stats``
        and leave the state untouched."""
        if side != self.side:
            self.stats.side_refused += 1
            raise SideMismatchError(
                f"a {side!r} hand's keypoints on a {self.side!r} robot hand config "
                f"({self.config.name or self.config.path}): refused (hands are never swapped)"
            )
        try:
            kp = check_keypoints(keypoints)
            human = None if joint_angles is None else _check_joint_angles(joint_angles)
        except RetargetInputError:
            self.stats.rejected += 1
            raise
        if t is None:
            t = self._frame / self.config.solver.rate_hz
        elif not math.isfinite(t):
            self.stats.rejected += 1
            raise RetargetInputError(f"t: expected a finite time in s, got {t!r}")
        self._frame += 1
        # velocity limits act over the real time since the previous frame (bounded)
        dt = 1.0 / self.config.solver.rate_hz if self._t_prev is None else t - self._t_prev
        self._t_prev = float(t)
        self.solver.dt = min(max(dt, MIN_DT_S), MAX_DT_S) / self.config.solver.iterations
        kp = self._filter(float(t), kp)
        bones = None
        if self.config.scaling == "per_finger":
            # the chains' bones once: their lengths feed the median, then the targets
            # (compiled kernels: the numpy of `targets` and `joint_angles_from_keypoints`)
            n = len(self._chain_kp)
            bones, lengths = np.empty((n, 3, 3)), np.empty((n, 3))
            _kin.chain_bones(kp, self._chain_kp, bones, lengths)
            if self._lengths.update(kp, lengths) is None:  # no usable frame yet: its own
                ratio = self._chain_len / np.maximum(lengths, 1e-3)
            else:
                ratio = self._median_ratio()[..., 0]
            base = np.empty((21, 3))
            _kin.chain_targets(
                kp, bones, ratio, self._R, self._scale, self._offset, self._chain_kp,
                self._chain_base, self._chain_rot_T, base,
            )  # fmt: skip
        else:
            base = self.targets(kp)
        if self._human_posture and human is None:
            if bones is not None and self._chains_are_human:
                human = np.empty(N_JOINTS)
                _kin.human_angles(bones, self._abd_sign, human)
            else:
                human = joint_angles_from_keypoints(kp, self.side)
        return self._solve(kp, human, base)

    def human_posture(self, joint_angles) -> dict[str, float]:
        """The robot angles (rad by name, within the limits) that the human joint angles
        (20, rad, `JOINT_NAMES` order) map to through [mapping.joint_map]."""
        human = _check_joint_angles(joint_angles)
        q_h = self._map_scale * human[self._map_human] + self._map_offset
        q_h = np.clip(q_h, self.lower[self._map_robot], self.upper[self._map_robot])
        return {self.joint_names[k]: float(v) for k, v in zip(self._map_robot, q_h, strict=True)}

    def retarget_message(self, msg) -> RetargetResult:
        """One `oolglove.messages.HandStateMessage` (its side travels with it) -> joint
        angles; uses its stream time and its joint angles (the posture term)."""
        return self.retarget(msg.keypoints, msg.side, msg.stream_time_s, msg.joint_angles)

    def _configure(self, task, weight: float) -> None:
        """Sets a soft task's weight, only when it changed (placo rebuilds its settings)."""
        if self._weights.get(task.name) != weight:
            task.configure(task.name, "soft", weight)
            self._weights[task.name] = weight

    def _pinch_scale(self, keypoints: tuple[int, int]) -> float:
        """Robot / human size for a distance between two keypoints: the global scale, or per
        finger the mean of the two chains' length ratios."""
        median = self._lengths.median
        if self.config.scaling != "per_finger" or median is None:
            return self._scale
        if median is not self._ratio_of:  # the median changed (every few frames): refresh
            self._ratio = (self._chain_len.sum(axis=1) / median.sum(axis=1)).tolist()
            self._ratio_of = median
        ks = [self._kp_chain[k] for k in keypoints if k in self._kp_chain]
        if not ks:
            return self._scale
        return sum(self._ratio[k] for k in ks) / len(ks)

    def _pinch_scales(self) -> np.ndarray:
        """`_pinch_scale` of every [[mapping.pinch]], recomputed when the median changes."""
        median = self._lengths.median
        if median is not self._pinch_scale_of or median is None:
            self._pinch_scale_cache = np.array(
                [self._pinch_scale(p.keypoints) for p in self.config.pinches]
            )
            self._pinch_scale_of = median
        return self._pinch_scale_cache

    def _set_human_posture(self, human: np.ndarray, shape_scale: np.ndarray,
                           q: np.ndarray) -> None:  # fmt: skip
        """The posture targets: the human's angles mapped by name, clipped into the limits;
        a pinching finger's joints blend toward where they are (its pull fades with its
        shape tasks); ``q``: the current angles."""
        q_h = self._map_scale * human[self._map_human] + self._map_offset
        # np.minimum / np.maximum: np.clip's overhead is several times theirs on 20 values
        q_h = np.minimum(np.maximum(q_h, self._map_lower), self._map_upper)
        share = shape_scale[self._map_owner]
        if (share < 1).any():
            q_h = share * q_h + (1 - share) * q[self._map_robot]
        self._posture.set_joints(dict(zip(self._map_names, q_h.tolist(), strict=True)))

    def _solve(self, kp: np.ndarray, human: np.ndarray | None, base: np.ndarray
               ) -> RetargetResult:  # fmt: skip
        cfg = self.config
        T = self._T_world_base
        world = base if self._base_is_world else base @ T[:3, :3].T + T[:3, 3]
        kin = self._kin
        if kin is not None:  # the current pose's frames and capsule distances, compiled
            qf = self.robot.state.q
            kin.compute(qf)
            q0 = qf[self._offsets]
        else:
            q0 = self._get_q()
        if self._vector_tasks:
            # a relative task's target is b's position in a's frame (a's current rotation)
            if kin is not None:
                R_a = kin.rot[len(self._tip_frame_names) :]
            else:
                get = self.robot.get_T_world_frame
                R_a = np.array([get(f)[:3, :3] for f in self._vector_from])
            va, vb = self._vector_kp[:, 0], self._vector_kp[:, 1]
            rel = np.einsum("kji,kj->ki", R_a, world[vb] - world[va])
            for task, r in zip(self._vector_tasks, rel, strict=True):
                task.target = r
        for task, w in zip(self._tip_tasks, world[self._tip_keypoints], strict=True):
            task.target_world = w
        for task, w in zip(self._mid_tasks, world[self._mid_keypoints], strict=True):
            task.target_world = w
        # a pinch takes over from the position tasks of its two fingers: their tips' weights
        # fade to PINCH_TIP_SHARE as it blends in, their intermediate links' and vectors' to nothing
        n_tips = len(cfg.fingertips)
        blends: list[float] = []
        engaged = False
        if self._pinch_tasks:
            blend, dist = np.empty(len(self._pinch_tasks)), np.empty(len(self._pinch_tasks))
            _kin.pinch_blends(kp, self._pinch_kp, self._pinch_engage, self._pinch_span,
                              self._pinch_scales(), self._pinch_min, blend, dist)  # fmt: skip
            for task, d in zip(self._pinch_tasks, dist.tolist(), strict=True):
                task.distance = d
            blends = blend.tolist()
            engaged = any(blends)
            if engaged or self._engaged:
                for task, w in zip(self._pinch_tasks, (self._pinch_weight * blend).tolist(),
                                   strict=True):  # fmt: skip
                    self._configure(task, w)
        self._engaged = engaged
        if engaged:
            tip_scale = np.ones(n_tips)
            shape_scale = np.ones(n_tips + 1)  # [-1]: tasks of no finger
            for b, tips in zip(blends, self._pinch_tips, strict=True):
                for k in tips:
                    tip_scale[k] = min(tip_scale[k], 1.0 - (1.0 - PINCH_TIP_SHARE) * b)
                    shape_scale[k] = min(shape_scale[k], 1.0 - b)
            # quantised to 5 % steps: fewer reconfigurations, the same behaviour
            shape_scale = np.round(shape_scale * 20) / 20
        else:
            tip_scale, shape_scale = self._ones_tips, self._ones_shape
        # intermediate tasks weigh in as their finger's tip falls behind (a finger stuck in a
        # local minimum) unless intermediate_full_error_m is 0 (always full: they hold the
        # finger's shape to the human's)
        full = cfg.solver.intermediate_full_error_m
        if full > 0:
            err = np.append(self._tip_err, 0.0)[self._mid_owner]  # owner -1: no finger, 0
            mid_share = np.where(self._mid_owner < 0, 1.0, np.minimum(1.0, err / full))
            mid_share = np.round(mid_share * 20) / 20
        else:
            mid_share = self._ones_mid
        key = (tip_scale.tobytes(), shape_scale.tobytes(), mid_share.tobytes())
        if key != self._weights_key:  # the weights changed (a pinch, a finger falling behind)
            self._weights_key = key
            for task, w in zip(self._tip_tasks, (self._tip_weight * tip_scale).tolist(),
                               strict=True):  # fmt: skip
                self._configure(task, w)
            mid_w = np.maximum(self._mid_weight * mid_share * shape_scale[self._mid_owner], 1e-9)
            for task, w in zip(self._mid_tasks, mid_w.tolist(), strict=True):
                self._configure(task, w)
            vec_w = np.maximum(self._vector_weight * shape_scale[self._vector_owner], 1e-9)
            for task, w in zip(self._vector_tasks, vec_w.tolist(), strict=True):
                self._configure(task, w)
        if self._human_posture:
            self._set_human_posture(human, shape_scale, q0)

        t0 = time.perf_counter()
        status, message = SolveStatus.OK, ""
        # the first frame after a reset converges from the start pose at once (no velocity
        # limit: a robot is brought to it by the teleop loop's gated, ramped start)
        first = self._frame == 1 and cfg.solver.velocity_limits and self._start_in_limits
        iterations = (
            max(FIRST_FRAME_ITERATIONS, cfg.solver.iterations) if first else cfg.solver.iterations
        )
        if first:
            self.solver.enable_velocity_limits(False)
        # adaptive: a step after the first runs only if the one before was velocity limited
        # (the target moved further than one step follows; otherwise a further step changes
        # little: what error is left comes from collisions, pinches or reach)
        adaptive = cfg.solver.adaptive_iterations and not first and cfg.solver.velocity_limits
        try:
            q = q_step = q0
            for k in range(iterations):
                if self._filter_pairs:
                    # only the pairs placo's trigger distance can select enter this step's QP
                    on = kin.dist < self._pair_cut
                    if (on != self._pair_on).any():
                        self._set_pairs(on)
                self.solver.solve(True)
                self.robot.update_kinematics()
                if kin is not None:
                    qf = self.robot.state.q
                    kin.compute(qf)
                    q = qf[self._offsets]
                else:
                    q = self._get_q()
                if adaptive and k + 1 < iterations:
                    bound = VELOCITY_LIMITED_SHARE * self.solver.dt * self._vmax
                    if not (np.abs(q - q_step) >= bound).any():
                        break
                    q_step = q
            if not np.isfinite(q).all():
                raise FloatingPointError("the solve produced non-finite joint angles")
        except (RuntimeError, FloatingPointError, ValueError) as e:
            status, message = SolveStatus.FAILED, f"solve failed: {e}"
            q = self._last_good
        finally:
            if first:
                self.solver.enable_velocity_limits(True)
        solve_s = time.perf_counter() - t0
        clipped = np.minimum(np.maximum(q, self.lower), self.upper)
        if status is SolveStatus.FAILED or not (clipped == q).all():
            self._set_q(clipped)
            if kin is not None:
                kin.compute(self.robot.state.q)
        q = clipped
        if status is SolveStatus.OK:
            self._last_good = q.copy()
        if kin is not None:
            tips = kin.pos[: len(self._tip_frame_names)]
        else:
            tips = self._frames_world(self._tip_frame_names)
        self._tip_err = np.empty(len(tips))
        err = _kin.tip_errors(tips, world, self._tip_kp_array, self._tip_err)
        if status is SolveStatus.OK and err > cfg.solver.max_error_m:
            status = SolveStatus.NOT_CONVERGED
            message = f"a fingertip is {1000 * err:.1f} mm from its target"

        st = self.stats
        st.frames += 1
        st.solve_s.append(solve_s)
        if status is SolveStatus.OK:
            st.ok += 1
        elif status is SolveStatus.NOT_CONVERGED:
            st.not_converged += 1
        else:
            st.failed += 1
            st.last_failure = message
        return RetargetResult(self.joint_names, q.copy(), status, err, tuple(blends), solve_s,
                              message)  # fmt: skip
