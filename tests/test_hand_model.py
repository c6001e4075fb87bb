"""Hand model: FK against hand-computed poses, frame conventions, numpy == Pinocchio, URDF."""

from __future__ import annotations

import numpy as np
import pytest

from oolglove import rotations
from oolglove.hand import (
    JOINT_LOWER,
    JOINT_NAMES,
    JOINT_UPPER,
    KEYPOINT_NAMES,
    SEGMENT_NAMES,
    HandKinematics,
    HandModel,
    load_urdf,
    to_urdf,
)
from oolglove.profile import CalibrationProfile


def _kin(side="right"):
    p = CalibrationProfile.default(side)
    return p, HandKinematics.from_profile(p)


def _q(**angles):
    q = np.zeros(len(JOINT_NAMES))
    for k, v in angles.items():
        q[JOINT_NAMES.index(k)] = v
    return q


def test_names():
    assert len(JOINT_NAMES) == 20 and len(set(JOINT_NAMES)) == 20
    assert len(KEYPOINT_NAMES) == 21 and KEYPOINT_NAMES[0] == "wrist"
    assert KEYPOINT_NAMES[9] == "middle_mcp" and KEYPOINT_NAMES[20] == "little_tip"
    assert len(SEGMENT_NAMES) == 16
    assert np.all(JOINT_LOWER < 0) and np.all(JOINT_UPPER > 0)


@pytest.mark.parametrize("side", ["right", "left"])
def test_flat_pose_from_geometry(side):
    p, k = _kin(side)
    g = p.geometry
    r = k.fk(np.zeros(20))
    kp = r.keypoints
    np.testing.assert_allclose(kp[0], 0.0)
    np.testing.assert_allclose(kp[1], g.thumb_cmc)
    for c, base in (("thumb", 1), ("index", 5), ("middle", 9), ("ring", 13), ("little", 17)):
        start = np.array(g.thumb_cmc if c == "thumb" else g.mcp_positions[c])
        cum = np.concatenate([[0.0], np.cumsum(g.bone_lengths[c])])
        np.testing.assert_allclose(kp[base : base + 4], start + cum[:, None] * [1.0, 0, 0])
    # every segment frame parallel to H in the flat pose
    np.testing.assert_allclose(r.segment_rotations, np.broadcast_to(np.eye(3), (16, 3, 3)))
    # H: +x from the wrist toward the middle MCP, +z dorsal (fingers' dorsal side is +z)
    x = kp[9] / np.linalg.norm(kp[9])
    np.testing.assert_allclose(x, [1, 0, 0], atol=1e-12)
    thumb_side = np.sign(kp[4, 1])
    assert thumb_side == (1 if side == "right" else -1)


def test_mcp_flexion_moves_finger_palmar():
    p, k = _kin()
    L = p.geometry.bone_lengths["index"]
    mcp = np.array(p.geometry.mcp_positions["index"])
    kp = k.keypoints(_q(index_mcp_flex=np.pi / 2))
    np.testing.assert_allclose(kp[8], mcp + np.array([0, 0, -sum(L)]), atol=1e-12)
    # the segment's dorsal +z now points along H +x, its +x along H -z
    R = k.segment_rotations(_q(index_mcp_flex=np.pi / 2))[SEGMENT_NAMES.index("index_middle")]
    np.testing.assert_allclose(R[:, 0], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(R[:, 2], [1, 0, 0], atol=1e-12)
    # PIP 90: middle and distal phalanges point down, proximal phalanx still straight
    kp = k.keypoints(_q(middle_pip=np.pi / 2))
    m = np.array(p.geometry.mcp_positions["middle"])
    Lm = p.geometry.bone_lengths["middle"]
    np.testing.assert_allclose(kp[10], m + np.array([Lm[0], 0, 0]), atol=1e-12)
    np.testing.assert_allclose(kp[12], m + np.array([Lm[0], 0, -(Lm[1] + Lm[2])]), atol=1e-12)
    # all flexions, thumb included, move tips to -z
    for j in JOINT_NAMES:
        if "abd" in j:
            continue
        kp = k.keypoints(_q(**{j: 0.5}))
        chain = j.split("_")[0]
        tip = {"thumb": 4, "index": 8, "middle": 12, "ring": 16, "little": 20}[chain]
        assert kp[tip, 2] < k.keypoints(np.zeros(20))[tip, 2] - 1e-3, j


@pytest.mark.parametrize("side", ["right", "left"])
def test_abduction_signs(side):
    _, k = _kin(side)
    flat = k.keypoints(np.zeros(20))
    thumb_y = np.sign(flat[4, 1])
    middle_y = flat[12, 1]
    for f, tip in (("index", 8), ("ring", 16), ("little", 20)):
        kp = k.keypoints(_q(**{f"{f}_mcp_abd": 0.3}))
        # away from the middle finger
        assert abs(kp[tip, 1] - middle_y) > abs(flat[tip, 1] - middle_y) + 5e-3, f
    kp = k.keypoints(_q(index_mcp_abd=0.3))
    assert np.sign(kp[8, 1] - flat[8, 1]) == thumb_y  # index: toward the thumb
    kp = k.keypoints(_q(middle_mcp_abd=0.3))
    assert np.sign(kp[12, 1] - flat[12, 1]) == thumb_y  # middle: radial by convention
    kp = k.keypoints(_q(thumb_cmc_abd=0.5))
    assert np.sign(kp[4, 1] - flat[4, 1]) == thumb_y  # thumb: away from the index
    assert abs(kp[4, 2] - flat[4, 2]) < 1e-12  # radial abduction stays in the palm plane


def test_left_is_mirror_of_right():
    _, kr = _kin("right")
    _, kl = _kin("left")
    rng = np.random.default_rng(1)
    q = rng.uniform(JOINT_LOWER, JOINT_UPPER, size=(50, 20))
    a, b = kr.fk(q), kl.fk(q)
    np.testing.assert_allclose(b.keypoints, a.keypoints * [1, -1, 1], atol=1e-12)
    M = np.diag([1.0, -1.0, 1.0])
    np.testing.assert_allclose(b.segment_rotations, M @ a.segment_rotations @ M, atol=1e-12)


@pytest.mark.parametrize("side", ["right", "left"])
def test_numpy_fk_equals_pinocchio(side):
    p, k = _kin(side)
    hm = HandModel(p)
    np.testing.assert_allclose(hm.lower, JOINT_LOWER)
    np.testing.assert_allclose(hm.upper, JOINT_UPPER)
    rng = np.random.default_rng(2)
    qs = rng.uniform(JOINT_LOWER, JOINT_UPPER, size=(40, 20))
    batch = k.fk(qs)
    for i, q in enumerate(qs):
        kp, qseg, orig = hm.fk(q)
        np.testing.assert_allclose(kp, batch.keypoints[i], atol=1e-14)
        np.testing.assert_allclose(orig, batch.segment_origins[i], atol=1e-14)
        assert np.all(rotations.angle_between(qseg, batch.segment_quaternions[i]) < 1e-7)


@pytest.mark.parametrize("side", ["right", "left"])
def test_urdf_round_trip(side):
    p = CalibrationProfile.default(side)
    text = to_urdf(p)
    assert "<robot" in text and "index_mcp_flex" in text
    hm, hu = HandModel(p), load_urdf(p, text)
    assert hu.model.nq == 20
    np.testing.assert_allclose(hu.lower, hm.lower, atol=1e-8)
    rng = np.random.default_rng(3)
    for q in rng.uniform(JOINT_LOWER, JOINT_UPPER, size=(20, 20)):
        a, b = hm.fk(q), hu.fk(q)
        np.testing.assert_allclose(a[0], b[0], atol=1e-12)
        assert np.all(rotations.angle_between(a[1], b[1]) < 1e-7)


def test_points_on_segments_and_shapes():
    _p, k = _kin()
    q = np.zeros((3, 20))
    R, pos = k.points_on_segments(
        q, ["hand", "index_middle"], np.array([[0.05, 0, 0.015], [0.01, 0, 0.007]])
    )
    assert R.shape == (3, 2, 3, 3) and pos.shape == (3, 2, 3)
    np.testing.assert_allclose(pos[0, 1], [0.092 + 0.042 + 0.01, 0.024, 0.007])
    with pytest.raises(ValueError, match="joint angles"):
        k.fk(np.zeros(19))


@pytest.mark.parametrize("shape", [(20,), (7, 20), (3, 4, 20)])
def test_keypoints_fast_path_equals_fk(shape):
    _, k = _kin("left")
    q = np.random.default_rng(4).uniform(JOINT_LOWER, JOINT_UPPER, size=shape)
    np.testing.assert_allclose(k.keypoints(q), k.fk(q).keypoints, atol=1e-15)
    qs, p = k.site_poses(q, SEGMENT_NAMES, np.full((16, 3), 0.01))
    R, p2 = k.points_on_segments(q, SEGMENT_NAMES, np.full((16, 3), 0.01))
    np.testing.assert_allclose(p, p2, atol=1e-15)
    np.testing.assert_allclose(rotations.to_matrix(qs), R, atol=1e-14)


def test_numpy_equals_pinocchio_on_a_perturbed_hand():
    from oolglove.sim.truehand import TrueHand

    for side in ("right", "left"):
        prof = TrueHand(CalibrationProfile.default(side), "realistic", seed=11).profile
        k, hm = HandKinematics.from_profile(prof), HandModel(prof)
        hu = load_urdf(prof, to_urdf(prof))
        for q in np.random.default_rng(5).uniform(JOINT_LOWER, JOINT_UPPER, size=(10, 20)):
            np.testing.assert_allclose(hm.fk(q)[0], k.keypoints(q), atol=1e-14)
            np.testing.assert_allclose(hu.fk(q)[0], k.keypoints(q), atol=1e-12)


def test_import_hand_does_not_load_pinocchio():
    import subprocess
    import sys

    code = "import sys, oolglove.hand, oolglove.sim; print('pinocchio' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
