"""Compiled forward kinematics and capsule distances of a retargeter's hand (numba kernels).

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
