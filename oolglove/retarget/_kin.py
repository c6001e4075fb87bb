"""The retargeter's per-frame numerics as numba kernels: the hand's forward kinematics and
capsule distances (`HandKinematics`), and the small-array arithmetic around the QP
(`check_frame`, `chain_bones`, `chain_targets`, `human_angles`, `pinch_blends`,
`tip_errors`: each the numpy it replaced, tested against it).

The per-frame solve needs, besides placo's QP, a few geometric quantities of the current pose:
the fingertips' positions (the tip errors), the rotations of the vector tasks' first frames
(their targets are expressed there) and the signed distances of the collision capsule pairs
(only the pairs closer than placo's trigger distance enter its QP; the others are dropped from
the collision model for that step, so placo does not compute their distances at all: the same
QP for a fraction of the work). Asking placo for them costs ~1.2 us a frame and ~0.8 us a
capsule pair; one kernel call computes all of them in a few microseconds.

`HandKinematics.from_robot` reads the kinematic tree off the Pinocchio model placo built: a
free-flyer root held where it is (the retargeter masks the floating base) and revolute joints
(Pinocchio's RX / RY / RZ / RevoluteUnaligned, one coordinate each). Any other joint type
returns None and the retargeter asks placo instead. The kernels are plain loops; the tests
compare them with Pinocchio's kinematics and coal's capsule distances at random poses.
"""

from __future__ import annotations

import numpy as np

from oolglove._jit import njit

_REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")


@njit
def _kinematics(q, parent, qidx, jR, jp, axis, fj, fR, fp, cj, ca, cb, cr, pa, pb,
                oR, op, pos, rot, dist):  # fmt: skip
    """Forward kinematics from joint coordinates q (Pinocchio's vector): joint placements
    oR (nj, 3, 3) / op (nj, 3) (entries with qidx < 0 are constant, already filled), frame
    positions pos (nf, 3) and rotations rot (nf, 3, 3) of frames on joints fj with placements
    fR / fp, and the signed distances dist (npairs,) of capsules pa[k], pb[k] (capsule i: on
    joint cj[i], its segment ca[i] -> cb[i] in that joint's frame, radius cr[i])."""
    for j in range(len(parent)):
        k = qidx[j]
        if k < 0:
            continue
        p = parent[j]
        # Rodrigues: rotation by q[k] about the unit axis (joint frame)
        s, c = np.sin(q[k]), np.cos(q[k])
        x, y, z = axis[j, 0], axis[j, 1], axis[j, 2]
        t = 1.0 - c
        m00, m01, m02 = c + t * x * x, t * x * y - s * z, t * x * z + s * y
        m10, m11, m12 = t * x * y + s * z, c + t * y * y, t * y * z - s * x
        m20, m21, m22 = t * x * z - s * y, t * y * z + s * x, c + t * z * z
        op[j, 0], op[j, 1], op[j, 2] = _point(oR, op, p, jp[j])
        for r in range(3):
            # A = oR[p] @ jR[j] (row r), then oR[j] = A @ M
            a0 = oR[p, r, 0] * jR[j, 0, 0] + oR[p, r, 1] * jR[j, 1, 0] + oR[p, r, 2] * jR[j, 2, 0]
            a1 = oR[p, r, 0] * jR[j, 0, 1] + oR[p, r, 1] * jR[j, 1, 1] + oR[p, r, 2] * jR[j, 2, 1]
            a2 = oR[p, r, 0] * jR[j, 0, 2] + oR[p, r, 1] * jR[j, 1, 2] + oR[p, r, 2] * jR[j, 2, 2]
            oR[j, r, 0] = a0 * m00 + a1 * m10 + a2 * m20
            oR[j, r, 1] = a0 * m01 + a1 * m11 + a2 * m21
            oR[j, r, 2] = a0 * m02 + a1 * m12 + a2 * m22
    for i in range(len(fj)):
        j = fj[i]
        pos[i, 0], pos[i, 1], pos[i, 2] = _point(oR, op, j, fp[i])
        for r in range(3):
            for col in range(3):
                rot[i, r, col] = (oR[j, r, 0] * fR[i, 0, col] + oR[j, r, 1] * fR[i, 1, col]
                                  + oR[j, r, 2] * fR[i, 2, col])  # fmt: skip
    for k in range(len(pa)):
        a, b = pa[k], pb[k]
        ja, jb = cj[a], cj[b]
        # the two segments' ends in the world frame: p1 -> q1 (capsule a), p2 -> q2 (b)
        p1 = _point(oR, op, ja, ca[a])
        q1 = _point(oR, op, ja, cb[a])
        p2 = _point(oR, op, jb, ca[b])
        q2 = _point(oR, op, jb, cb[b])
        dist[k] = _segment_distance(p1, q1, p2, q2) - cr[a] - cr[b]


@njit
def _point(oR, op, j, v):
    """Joint j's placement applied to the point v (3,): a tuple (x, y, z)."""
    x = op[j, 0] + oR[j, 0, 0] * v[0] + oR[j, 0, 1] * v[1] + oR[j, 0, 2] * v[2]
    y = op[j, 1] + oR[j, 1, 0] * v[0] + oR[j, 1, 1] * v[1] + oR[j, 1, 2] * v[2]
    z = op[j, 2] + oR[j, 2, 0] * v[0] + oR[j, 2, 1] * v[1] + oR[j, 2, 2] * v[2]
    return x, y, z


@njit
def _segment_distance(p1, q1, p2, q2):
    """Distance between the segments p1-q1 and p2-q2, each end an (x, y, z) tuple (Ericson,
    Real-Time Collision Detection, 5.1.9)."""
    d1x, d1y, d1z = q1[0] - p1[0], q1[1] - p1[1], q1[2] - p1[2]
    d2x, d2y, d2z = q2[0] - p2[0], q2[1] - p2[1], q2[2] - p2[2]
    rx, ry, rz = p1[0] - p2[0], p1[1] - p2[1], p1[2] - p2[2]
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    eps = 1e-18
    if a <= eps and e <= eps:
        s = 0.0
        t = 0.0
    elif a <= eps:
        s = 0.0
        t = min(max(f / e, 0.0), 1.0)
    else:
        c = d1x * rx + d1y * ry + d1z * rz
        if e <= eps:
            t = 0.0
            s = min(max(-c / a, 0.0), 1.0)
        else:
            b = d1x * d2x + d1y * d2y + d1z * d2z
            denom = a * e - b * b
            s = min(max((b * f - c * e) / denom, 0.0), 1.0) if denom > eps else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t = 0.0
                s = min(max(-c / a, 0.0), 1.0)
            elif t > 1.0:
                t = 1.0
                s = min(max((b - c) / a, 0.0), 1.0)
    wx = rx + d1x * s - d2x * t
    wy = ry + d1y * s - d2y * t
    wz = rz + d1z * s - d2z * t
    return np.sqrt(wx * wx + wy * wy + wz * wz)


class HandKinematics:
    """The hand's kinematic tree, some frames and the collision capsule pairs, for the kernel.

    ``compute(q)`` (Pinocchio's full coordinate vector) fills ``pos`` (frames' positions, m,
    world), ``rot`` (their rotations) and ``dist`` (the pairs' signed distances, m: capsule
    surface to surface, negative when they penetrate) and returns nothing."""

    def __init__(self, parent, qidx, jR, jp, axis, oR0, op0, frames, caps, pairs) -> None:
        self.parent, self.qidx = parent, qidx
        self.jR, self.jp, self.axis = jR, jp, axis
        self.oR, self.op = oR0, op0
        self.fj, self.fR, self.fp = frames
        self.cj, self.ca, self.cb, self.cr = caps
        self.pa, self.pb = pairs
        self.pos = np.zeros((len(self.fj), 3))
        self.rot = np.zeros((len(self.fj), 3, 3))
        self.dist = np.zeros(len(self.pa))

    @classmethod
    def from_robot(cls, robot, frames: list[str], capsules: list[int],
                   pairs: list[tuple[int, int]]) -> HandKinematics | None:  # fmt: skip
        """From a placo RobotWrapper at its current state (which fixes the root's placement):
        ``frames`` by name, ``capsules`` as geometry indices of its collision model (each a
        coal Capsule), ``pairs`` as (geometry index, geometry index). None if a joint is not
        a free-flyer root or a one-coordinate revolute joint, or a geometry not a capsule."""
        import pinocchio as pin

        model = robot.model
        nj = model.njoints
        parent = np.array(model.parents, dtype=np.int64)
        qidx = np.full(nj, -1, dtype=np.int64)
        jR = np.zeros((nj, 3, 3))
        jp = np.zeros((nj, 3))
        axis = np.zeros((nj, 3))
        data = model.createData()
        q = np.array(robot.state.q, dtype=float)
        pin.forwardKinematics(model, data, q)
        oR0, op0 = np.zeros((nj, 3, 3)), np.zeros((nj, 3))
        oR0[0] = np.eye(3)
        for j in range(1, nj):
            joint = model.joints[j]
            kind = joint.shortname()
            if kind == "JointModelFreeFlyer" and parent[j] == 0:
                oR0[j], op0[j] = data.oMi[j].rotation, data.oMi[j].translation
                continue
            if kind not in _REVOLUTE or joint.nq != 1:
                return None
            M = model.jointPlacements[j]
            jR[j], jp[j] = M.rotation, M.translation
            qidx[j] = joint.idx_q
            # the axis, measured: the joint's own motion at a test angle
            qt = q.copy()
            qt[joint.idx_q] = 0.5
            pin.forwardKinematics(model, data, qt)
            motion = M.inverse() * data.liMi[j]
            if np.linalg.norm(motion.translation) > 1e-9:
                return None
            w = pin.log3(motion.rotation) / 0.5
            axis[j] = w / np.linalg.norm(w)
        for j in range(1, nj):  # a moving joint below a constant one is not supported
            if qidx[j] < 0 and parent[j] != 0:
                return None
        fj = np.array([model.frames[model.getFrameId(f)].parentJoint for f in frames], np.int64)
        fR = np.array([model.frames[model.getFrameId(f)].placement.rotation for f in frames])
        fp = np.array([model.frames[model.getFrameId(f)].placement.translation for f in frames])
        gm = robot.collision_model
        cj, ca, cb, cr = [], [], [], []
        slot = {}
        for g in capsules:
            go = gm.geometryObjects[g]
            shape = go.geometry
            if type(shape).__name__ != "Capsule":
                return None
            half = float(shape.halfLength)
            slot[g] = len(cj)
            cj.append(go.parentJoint)
            ca.append(go.placement.act(np.array([0.0, 0.0, -half])))
            cb.append(go.placement.act(np.array([0.0, 0.0, half])))
            cr.append(float(shape.radius))
        pa = np.array([slot[a] for a, _ in pairs], np.int64)
        pb = np.array([slot[b] for _, b in pairs], np.int64)
        caps = (np.array(cj, np.int64).reshape(-1), np.array(ca, float).reshape(-1, 3),
                np.array(cb, float).reshape(-1, 3), np.array(cr, float).reshape(-1))  # fmt: skip
        return cls(parent, qidx, jR, jp, axis, oR0, op0,
                   (fj, fR.reshape(-1, 3, 3), fp.reshape(-1, 3)), caps, (pa, pb))  # fmt: skip

    def compute(self, q: np.ndarray) -> None:
        _kinematics(q, self.parent, self.qidx, self.jR, self.jp, self.axis, self.fj, self.fR,
                    self.fp, self.cj, self.ca, self.cb, self.cr, self.pa, self.pb, self.oR,
                    self.op, self.pos, self.rot, self.dist)  # fmt: skip


# -- the per-frame arithmetic around the QP (small arrays: numpy's per-call overhead is most
# of its cost there); `DexHandRetargeter` keeps the numpy versions as its public, batched API


@njit
def check_frame(kp, max_r2):
    """0 if every value of the keypoints (21, 3) is finite and every point within
    sqrt(max_r2) m of the wrist (keypoint 0); 1: a non-finite value; 2: a point too far."""
    for i in range(kp.shape[0]):
        for j in range(3):
            if not np.isfinite(kp[i, j]):
                return 1
    for i in range(kp.shape[0]):
        dx, dy, dz = kp[i, 0] - kp[0, 0], kp[i, 1] - kp[0, 1], kp[i, 2] - kp[0, 2]
        if dx * dx + dy * dy + dz * dz > max_r2:
            return 2
    return 0


@njit
def chain_bones(kp, chain_kp, bones, lengths):
    """The bones (n, 3, 3) m of the chains chain_kp (n, 4) and their lengths (n, 3)."""
    for c in range(chain_kp.shape[0]):
        for b in range(3):
            s = 0.0
            for r in range(3):
                v = kp[chain_kp[c, b + 1], r] - kp[chain_kp[c, b], r]
                bones[c, b, r] = v
                s += v * v
            lengths[c, b] = np.sqrt(s)


@njit
def chain_targets(kp, bones, ratio, R, scale, offset, chain_kp, chain_base, chain_rot_T, out):
    """`DexHandRetargeter.targets` of one frame (per-finger scaling) into out (21, 3): every
    keypoint ``R @ (scale * p) + offset``, then each chain rebuilt from its robot base, bone by
    bone, each human bone scaled by ratio (n, 3) and turned by its chain's rotation."""
    for i in range(kp.shape[0]):
        for r in range(3):
            out[i, r] = scale * (R[r, 0] * kp[i, 0] + R[r, 1] * kp[i, 1] + R[r, 2] * kp[i, 2])
            out[i, r] += offset[r]
    for c in range(chain_kp.shape[0]):
        x, y, z = chain_base[c, 0], chain_base[c, 1], chain_base[c, 2]
        k = chain_kp[c, 0]
        out[k, 0], out[k, 1], out[k, 2] = x, y, z
        for b in range(3):
            v0, v1, v2 = (
                bones[c, b, 0] * ratio[c, b],
                bones[c, b, 1] * ratio[c, b],
                bones[c, b, 2] * ratio[c, b],
            )
            x += v0 * chain_rot_T[c, 0, 0] + v1 * chain_rot_T[c, 1, 0] + v2 * chain_rot_T[c, 2, 0]
            y += v0 * chain_rot_T[c, 0, 1] + v1 * chain_rot_T[c, 1, 1] + v2 * chain_rot_T[c, 2, 1]
            z += v0 * chain_rot_T[c, 0, 2] + v1 * chain_rot_T[c, 1, 2] + v2 * chain_rot_T[c, 2, 2]
            k = chain_kp[c, b + 1]
            out[k, 0], out[k, 1], out[k, 2] = x, y, z


@njit
def _wrap(a):
    """An angle wrapped into [-pi, pi), as numpy's ``(a + pi) % (2 pi) - pi``."""
    return np.mod(a + np.pi, 2 * np.pi) - np.pi


@njit
def human_angles(bones, abd_sign, out):
    """`oolglove.retarget.human.joint_angles_from_keypoints` from the five chains' bones
    (5, 3, 3) m (`CHAIN_KEYPOINTS` order) into out (20,)."""
    for c in range(5):
        alpha = np.arctan2(bones[c, 0, 1], bones[c, 0, 0])
        ca, sa = np.cos(alpha), np.sin(alpha)
        b0 = np.arctan2(-bones[c, 0, 2], ca * bones[c, 0, 0] + sa * bones[c, 0, 1])
        b1 = np.arctan2(-bones[c, 1, 2], ca * bones[c, 1, 0] + sa * bones[c, 1, 1])
        b2 = np.arctan2(-bones[c, 2, 2], ca * bones[c, 2, 0] + sa * bones[c, 2, 1])
        out[4 * c] = b0
        out[4 * c + 1] = abd_sign[c] * alpha
        out[4 * c + 2] = _wrap(b1 - b0)
        out[4 * c + 3] = _wrap(b2 - b1)


@njit
def pinch_blends(kp, pk, engage, span, scale, floor, blend, dist):
    """Per pinch k (keypoints pk[k]): the human distance d, the blend
    ``clip((engage - d) / span, 0, 1)`` and the robot's target distance
    ``max(scale * d, floor)`` (m)."""
    for k in range(pk.shape[0]):
        a, b = pk[k, 0], pk[k, 1]
        dx, dy, dz = kp[a, 0] - kp[b, 0], kp[a, 1] - kp[b, 1], kp[a, 2] - kp[b, 2]
        d = np.sqrt(dx * dx + dy * dy + dz * dz)
        blend[k] = min(max((engage[k] - d) / span[k], 0.0), 1.0)
        dist[k] = max(scale[k] * d, floor[k])


@njit
def tip_errors(pos, world, tip_kp, out):
    """out[k] = |pos[k] - world[tip_kp[k]]| (m); returns the largest."""
    worst = 0.0
    for k in range(tip_kp.shape[0]):
        j = tip_kp[k]
        dx, dy, dz = pos[k, 0] - world[j, 0], pos[k, 1] - world[j, 1], pos[k, 2] - world[j, 2]
        out[k] = np.sqrt(dx * dx + dy * dy + dz * dz)
        if not out[k] <= worst:  # NaN propagates, as numpy's max
            worst = out[k]
    return worst
