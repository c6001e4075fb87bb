"""DexHandRetargeter on placo: joint limits under random and adversarial input, bad keypoints
rejected and counted, joints by name, hands never swapped, pinch, self-collisions on a
recorded sequence, failed solves reported, targets reached, the package without placo."""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from oolglove.messages import HandStateMessage
from oolglove.retarget import (
    DexHandRetargeter,
    RetargetInputError,
    SideMismatchError,
    SolveStatus,
    load_config,
)
from oolglove.retarget.config import FilterConfig

pytest.importorskip("placo")

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "handmotion"
RECORDING = DATA / "cube_med2_rightHand.npz"


def recorded(n: int, start: int = 0) -> np.ndarray:
    """n frames (m, H) of a real recording, or skip if the data folder is absent."""
    if not RECORDING.is_file():
        pytest.skip(f"{RECORDING} not present")
    from oolglove.sim.recorded import hand_frames

    kpw = np.load(RECORDING)["keypoints"].astype(float)[start : start + n]
    R = hand_frames(kpw, "right")
    return np.einsum("nji,nkj->nki", R, kpw - kpw[:, :1])


def flat_hand() -> np.ndarray:
    """A flat right hand, fingers extended (m, H)."""
    from oolglove import CalibrationProfile
    from oolglove.hand.kinematics import HandKinematics

    kin = HandKinematics(CalibrationProfile.default("right").geometry, "right")
    return kin.keypoints(np.zeros(20))


@pytest.fixture(scope="module")
def right():
    return DexHandRetargeter("oolglove_hand_right")


@pytest.fixture(scope="module")
def left():
    return DexHandRetargeter("oolglove_hand_left")


def in_limits(rt, q) -> bool:
    return bool(np.all(q >= rt.lower) and np.all(q <= rt.upper))


keypoint_frames = st.one_of(
    # anything hand-sized: wrist at the origin of H, any point within 0.28 m per axis
    arrays(np.float64, (20, 3), elements=st.floats(-0.28, 0.28)).map(
        lambda a: np.vstack([np.zeros(3), a])
    ),
    # adversarial: every point at one place, all on the wrist, at the 0.5 m edge
    st.builds(lambda p: np.tile(p, (21, 1)), arrays(np.float64, 3, elements=st.floats(-0.2, 0.2))),
    st.just(np.zeros((21, 3))),
    st.builds(
        lambda s: np.vstack([[0, 0, 0], np.full((20, 3), s)]), st.sampled_from([0.28, -0.28])
    ),
)


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(st.lists(keypoint_frames, min_size=1, max_size=6))
def test_joint_limits_never_exceeded(right, frames):
    right.reset()
    for kp in frames:
        r = right.retarget(kp, "right")
        assert in_limits(right, r.positions), r.joints
        assert r.status in SolveStatus


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    st.integers(0, 20),
    st.integers(0, 2),
    st.sampled_from([np.nan, np.inf, -np.inf, 0.6, -3.0]),
)
def test_bad_keypoints_rejected_counted_state_kept(right, k, axis, value):
    right.reset()
    right.retarget(flat_hand(), "right")
    before, rejected = right.positions, right.stats.rejected
    kp = flat_hand()
    kp[k, axis] = value if k or not np.isfinite(value) else 0.7  # the wrist moves the others
    with pytest.raises(RetargetInputError, match="keypoint"):
        right.retarget(kp, "right")
    assert right.stats.rejected == rejected + 1
    np.testing.assert_array_equal(right.positions, before)


def test_bad_shapes_and_times(right):
    for bad in (np.zeros((20, 3)), np.zeros((21, 2)), "hand", [[1, 2]]):
        with pytest.raises(RetargetInputError, match="keypoints"):
            right.retarget(bad, "right")
    with pytest.raises(RetargetInputError, match="finite time"):
        right.retarget(flat_hand(), "right", t=float("nan"))


def test_left_never_drives_a_right_hand(right):
    refused = right.stats.side_refused
    with pytest.raises(SideMismatchError, match="'left' hand's keypoints on a 'right'"):
        right.retarget(flat_hand(), "left")
    msg = HandStateMessage(
        side="left", modules_present=np.ones(6, bool), stream_time_s=0.0,
        keypoints=flat_hand().astype(np.float32), joint_angles=np.zeros(20, np.float32),
        hand_orientation=np.array([1, 0, 0, 0], np.float32),
        heading_offsets=np.zeros(5, np.float32),
    )  # fmt: skip
    with pytest.raises(SideMismatchError):
        right.retarget_message(msg)
    assert right.stats.side_refused == refused + 2


def test_left_hand_mirrors_the_right(right, left):
    """The left hand's keypoints are the right's mirrored (H: thumb on -y); the left robot
    hand is the mirror description, so every joint takes the same angle."""
    kp = recorded(120, start=600)
    right.reset()
    left.reset()
    for i, frame in enumerate(kp):
        a = right.retarget(frame, "right", t=i / 120)
        b = left.retarget(frame * [1, -1, 1], "left", t=i / 120)
    assert a.names != b.names
    for name, v in a.joints.items():
        assert b.joints[name.replace("right_", "left_")] == pytest.approx(v, abs=2e-3)


def test_joints_by_name_never_by_order(right):
    cfg = right.config
    shuffled = dataclasses.replace(cfg, joints=tuple(reversed(cfg.joints)))
    other = DexHandRetargeter(shuffled)
    assert other.joint_names == tuple(reversed(right.joint_names))
    right.reset()
    kp = recorded(60, start=1200)
    for i, frame in enumerate(kp):
        a = right.retarget(frame, "right", t=i / 120)
        b = other.retarget(frame, "right", t=i / 120)
    assert a.joints == pytest.approx(b.joints, abs=1e-6)
    np.testing.assert_allclose(b.positions, a.positions[::-1], atol=1e-6)
    other.reset({"right_finger3_joint1": 0.7})
    assert other.positions[other.joint_names.index("right_finger3_joint1")] == 0.7
    with pytest.raises(ValueError, match="unknown joint"):
        other.reset({"finger3": 0.1})


def test_reachable_targets_are_reached(right):
    """Tips placed by the robot's own forward kinematics, mapped back into H: reached."""
    rng = np.random.default_rng(3)
    cfg = dataclasses.replace(right.config, filter=FilterConfig(kind="none"), pinches=())
    rt = DexHandRetargeter(cfg)
    for _ in range(3):
        q = rt.lower + (rt.upper - rt.lower) * rng.uniform(0.2, 0.5, len(rt.lower))
        q[
            [k for k, j in enumerate(rt.joint_names) if j.endswith("joint2") and "finger1" not in j]
        ] = 0
        # every point the config maps, placed on the robot's own frames at q
        tg = rt.targets(flat_hand())
        for t in (*cfg.fingertips, *cfg.intermediates):
            tg[t.keypoint] = rt.frame_positions([t.frame], q)[0]
        for c in cfg.chains:
            tg[list(c.keypoints)] = rt.frame_positions(list(c.frames), q)
        kp = rt.keypoints_for(tg)
        rt.reset()
        for i in range(30):
            r = rt.retarget(kp, "right", t=i / 120)
        assert r.status is SolveStatus.OK
        assert r.error_m < 0.002, r.error_m


def test_pinch_closes_the_robot_thumb_index_distance(right):
    kp0 = recorded(1, start=300)[0]
    right.reset()
    tips = [right.config.pinches[0].frames[0], right.config.pinches[0].frames[1]]
    dist = []
    blend = []
    n = 120
    for i in range(n):
        kp = kp0.copy()
        s = min(1.0, i / (n * 0.6))
        mid = (kp0[4] + kp0[8]) / 2
        kp[4] = kp0[4] + s * (mid - kp0[4]) * 0.98  # thumb and index tips meet
        kp[8] = kp0[8] + s * (mid - kp0[8]) * 0.98
        r = right.retarget(kp, "right", t=i / 120)
        p = right.frame_positions(tips)
        dist.append(np.linalg.norm(p[0] - p[1]))
        blend.append(r.pinch[0])
    floor = right.config.pinches[0].min_distance_m
    assert np.linalg.norm(kp0[4] - kp0[8]) > 0.04  # it starts open
    assert blend[0] == 0 and blend[-1] == 1
    # within 3 mm of the floor: where it settles depends on the path (18.8-19.6 mm for the
    # shipped weights, closing in 0.6 s or 2 s; 18.9-19.1 mm with the earlier 10 x lighter
    # tips), from over 2 x the floor
    assert dist[-1] < floor + 0.003 and dist[0] > 2 * floor
    assert right.collisions() == []


def test_no_self_collisions_on_a_recorded_sequence(right):
    kp = recorded(400, start=0)
    free = DexHandRetargeter(
        dataclasses.replace(
            right.config,
            collision=dataclasses.replace(right.config.collision, enabled=False),
        )
    )
    right.reset()
    hits, free_hits = 0, 0
    for i, frame in enumerate(kp):
        right.retarget(frame, "right", t=i / 120)
        free.retarget(frame, "right", t=i / 120)
        hits += bool(right.collisions())
        free_hits += bool(free.collisions())
    assert hits == 0
    assert free_hits > 50  # the sequence does push the fingers into each other


def test_a_failed_solve_is_reported_not_hidden(right):
    """A start far outside the limits cannot be left within one step's velocity limit: the
    QP is infeasible; the frame says FAILED, holds the last good (clipped) pose, is counted."""
    right.reset({"right_finger2_joint1": 3.0})
    failed = right.stats.failed
    r = right.retarget(flat_hand(), "right")
    assert r.status is SolveStatus.FAILED and "Infeasible" in r.message
    assert right.stats.failed == failed + 1 and right.stats.last_failure == r.message
    assert r.joints["right_finger2_joint1"] == right.limits()["right_finger2_joint1"][1]
    assert in_limits(right, r.positions)
    r2 = right.retarget(flat_hand(), "right")  # from the held pose it recovers
    assert r2.status is not SolveStatus.FAILED


def test_non_finite_solver_output_is_a_failure(right, monkeypatch):
    """Fault injection: the solver returns NaN joint angles."""
    right.reset()
    good = right.retarget(flat_hand(), "right").positions

    def poisoned(_):
        q = right.robot.state.q
        q[right._offsets[0]] = np.nan
        right.robot.state.q = q

    monkeypatch.setattr(right, "solver", _Wrap(right.solver, poisoned))
    r = right.retarget(flat_hand(), "right")
    assert r.status is SolveStatus.FAILED and "non-finite" in r.message
    np.testing.assert_array_equal(r.positions, good)


class _Wrap:
    def __init__(self, solver, solve):
        self._solver, self.solve = solver, solve

    def __getattr__(self, name):
        return getattr(self._solver, name)

    def __setattr__(self, name, value):
        if name in ("_solver", "solve"):
            object.__setattr__(self, name, value)
        else:
            setattr(self._solver, name, value)


def test_unreachable_targets_are_not_converged_and_counted(right):
    right.reset()
    for i in range(12):  # the human's bone lengths (a running median) are learnt first
        right.retarget(flat_hand(), "right", t=i / 120)
    kp = flat_hand()
    kp[8] = [0.25, 0.2, 0.0]  # index tip 25 cm out: beyond the robot finger's reach
    nc = right.stats.not_converged
    r = right.retarget(kp, "right", t=12 / 120)
    assert r.status is SolveStatus.NOT_CONVERGED and "mm from its target" in r.message
    assert right.stats.not_converged == nc + 1


def test_import_without_placo():
    code = (
        "import sys; sys.modules['placo'] = None\n"
        "import oolglove.retarget as r\n"
        "import numpy as np\n"
        "m = r.GripperMapper(); kp = np.zeros((21, 3)); kp[4, 1] = 0.05\n"
        "print(round(m.update(kp).width_m, 4))\n"
        "try:\n"
        "    r.DexHandRetargeter('oolglove_hand_right')\n"
        "except ImportError as e:\n"
        "    print(e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    lines = out.stdout.splitlines()
    assert lines[0] == "0.0373"
    assert lines[1] == "dexterous-hand retargeting needs placo: pip install 'oolglove[teleop]'"


def test_config_errors_need_the_description(tmp_path):
    cfg = load_config("oolglove_hand_right")
    bad = dataclasses.replace(
        cfg, fingertips=(dataclasses.replace(cfg.fingertips[0], frame="right_thumb_tip"),)
    )
    from oolglove.retarget import ConfigError

    with pytest.raises(
        ConfigError, match=re.escape("mapping.fingertip[0].frame: frame 'right_thumb_tip'")
    ):
        DexHandRetargeter(bad)
    bad = dataclasses.replace(cfg, joints=(*cfg.joints, "right_finger6_joint1"))
    with pytest.raises(ConfigError, match=re.escape("robot.joints: right_finger6_joint1 not in")):
        DexHandRetargeter(bad)
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(ConfigError, match=r"broken\.urdf: not a readable URDF"):
        DexHandRetargeter(dataclasses.replace(cfg, description=broken))
    noturdf = tmp_path / "x.urdf"
    noturdf.write_text("<html/>")
    with pytest.raises(ConfigError, match="not a URDF"):
        DexHandRetargeter(dataclasses.replace(cfg, description=noturdf))


class _CountingSolver:
    """Wraps a placo solver, counting solve() calls (everything else passes through)."""

    def __init__(self, solver) -> None:
        object.__setattr__(self, "_solver", solver)
        object.__setattr__(self, "solves", 0)

    def solve(self, apply: bool):
        object.__setattr__(self, "solves", self.solves + 1)
        return self._solver.solve(apply)

    def __getattr__(self, name):
        return getattr(self._solver, name)

    def __setattr__(self, name, value):
        setattr(self._solver, name, value)


def test_adaptive_iterations_step_again_only_when_velocity_limited(right):
    """adaptive_iterations: a frame whose first step is not velocity limited takes one step;
    a jump the velocity limit holds back takes them all (and moves the joint at its limit)."""
    solver = dataclasses.replace(right.config.solver, adaptive_iterations=True, iterations=3)
    cfg = dataclasses.replace(right.config, filter=FilterConfig(kind="none"), solver=solver)
    rt = DexHandRetargeter(cfg)
    rt.retarget(flat_hand(), "right", t=0.0)  # the first frame converges (20 steps)
    counting = _CountingSolver(rt.solver)
    rt.solver = counting
    for i in range(1, 6):  # the same target again: converged, nothing velocity limited
        rt.retarget(flat_hand(), "right", t=i / 120)
    assert counting.solves == 5
    # a fist at once: far beyond one step's velocity limit
    from oolglove import CalibrationProfile
    from oolglove.hand.kinematics import HandKinematics

    kin = HandKinematics(CalibrationProfile.default("right").geometry, "right")
    q = np.zeros(20)
    q[4::4], q[6::4], q[7::4] = 1.2, 1.2, 0.9
    before = rt.positions
    rt.retarget(kin.keypoints(q), "right", t=6 / 120)
    assert counting.solves == 5 + 3
    moved = np.abs(rt.positions - before) / (rt._vmax / 120)
    assert moved.max() == pytest.approx(1.0, abs=0.02)  # the whole frame's velocity budget
    # without adaptive iterations every frame takes them all
    fixed = dataclasses.replace(solver, adaptive_iterations=False)
    rt2 = DexHandRetargeter(dataclasses.replace(cfg, solver=fixed))
    rt2.retarget(flat_hand(), "right", t=0.0)
    rt2.solver = counting2 = _CountingSolver(rt2.solver)
    for i in range(1, 6):
        rt2.retarget(flat_hand(), "right", t=i / 120)
    assert counting2.solves == 5 * 3


def _segment_distance_sampled(p1, q1, p2, q2, n: int = 2001) -> float:
    """Plain numpy reference: the closest of n x n sampled point pairs, refined once."""
    s = np.linspace(0, 1, n)[:, None]
    a, b = p1 + s * (q1 - p1), p2 + s * (q2 - p2)
    # closest point of segment 2 to each sample of segment 1, exactly (clamped projection)
    d2 = q2 - p2
    t = np.clip(((a - p2) @ d2) / max(d2 @ d2, 1e-300), 0, 1)[:, None]
    d = np.linalg.norm(a - (p2 + t * d2), axis=1).min()
    d1 = q1 - p1
    t = np.clip(((b - p1) @ d1) / max(d1 @ d1, 1e-300), 0, 1)[:, None]
    return float(min(d, np.linalg.norm(b - (p1 + t * d1), axis=1).min()))


def test_segment_distance_against_a_numpy_reference():
    from oolglove.retarget._kin import _segment_distance

    rng = np.random.default_rng(3)
    cases = [rng.normal(size=(4, 3)) * 0.02 for _ in range(300)]
    base = rng.normal(size=(4, 3))
    cases += [  # parallel, collinear, crossing, degenerate (a point), both points
        np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float),
        np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], float),
        np.array([[-1, 0, 0], [1, 0, 0], [0, -1, 0.5], [0, 1, 0.5]], float),
        np.array([base[0], base[0], base[2], base[3]]),
        np.array([base[0], base[0], base[2], base[2]]),
    ]
    for p1, q1, p2, q2 in cases:
        got = _segment_distance(tuple(p1), tuple(q1), tuple(p2), tuple(q2))
        ref = _segment_distance_sampled(p1, q1, p2, q2)
        assert got <= ref + 1e-12  # never more than some pair of points' distance
        assert got == pytest.approx(ref, abs=2e-6 * (1 + np.abs([p1, q1, p2, q2]).max()))


def _hands():
    yield "oolglove_hand_right", None
    yield "oolglove_hand_left", None
    robots = Path(__file__).resolve().parents[2] / "shared" / "robots"
    yield "wuji_hand_right", robots


@pytest.mark.parametrize("hand,robots", list(_hands()))
def test_compiled_kinematics_match_pinocchio(hand, robots):
    """The kernel's tip positions, vector-frame rotations and capsule distances are placo's /
    Pinocchio's / coal's at random poses (every listed pair, penetrating ones included)."""
    if robots is not None and not (robots / "wuji_hand").is_dir():
        pytest.skip(f"{robots / 'wuji_hand'} not present")
    rt = DexHandRetargeter(hand, robot_path=None if robots is None else [robots])
    kin = rt._kin
    assert kin is not None
    frames = rt._tip_frame_names + rt._vector_from
    names = {(a, b): k for k, (a, b) in enumerate(rt.config.collision.pairs)}
    rng = np.random.default_rng(1)
    penetrating = 0
    for _ in range(60):
        rt.reset(dict(zip(rt.joint_names, rng.uniform(rt.lower, rt.upper), strict=True)))
        kin.compute(rt.robot.state.q)
        for k, f in enumerate(frames):
            T = rt.robot.get_T_world_frame(f)
            np.testing.assert_allclose(kin.pos[k], T[:3, 3], atol=1e-12)
            np.testing.assert_allclose(kin.rot[k], T[:3, :3], atol=1e-12)
        coal = rt.collisions(margin_m=np.inf)
        assert len(coal) == len(names)
        for a, b, d in coal:
            assert kin.dist[names[(a, b)]] == pytest.approx(d, abs=1e-9)
        penetrating += sum(d < 0 for _, _, d in coal)
    assert penetrating > 0  # random poses do cross fingers: the sign is checked too


def test_pair_filter_gives_the_same_solve(right):
    """Handing placo only the capsule pairs within its trigger distance (plus a slack) gives
    the angles of the full pair list, frame by frame, and does drop pairs."""
    kp = recorded(300, start=200)
    cfg = dataclasses.replace(right.config, filter=FilterConfig(kind="none"))
    filtered, full = DexHandRetargeter(cfg), DexHandRetargeter(cfg)
    full._pair_cut = np.inf  # every pair in every step's QP, as placo alone would have it
    n_on = []
    for i, frame in enumerate(kp):
        a = filtered.retarget(frame, "right", t=i / 120)
        b = full.retarget(frame, "right", t=i / 120)
        np.testing.assert_allclose(a.positions, b.positions, atol=1e-7)
        n_on.append(int(filtered._pair_on.sum()))
        assert len(filtered.robot.collision_model.collisionPairs) == n_on[-1]
    assert full._pair_on.all()
    assert max(n_on) < len(cfg.collision.pairs) and np.mean(n_on) < 0.5 * len(cfg.collision.pairs)
    assert filtered.collisions() == [] and filtered._pair_on.sum() == n_on[-1]


def test_frame_kernels_match_their_numpy(right):
    """The compiled per-frame arithmetic equals the numpy it replaces: the keypoint check,
    the chains' bones, the per-finger targets (`targets`), the human angles
    (`joint_angles_from_keypoints`), the pinch blends and the tip errors."""
    from oolglove.retarget import _kin
    from oolglove.retarget.dexhand import MAX_KEYPOINT_RADIUS_M
    from oolglove.retarget.human import joint_angles_from_keypoints

    rng = np.random.default_rng(5)
    frames = list(recorded(50, start=300)) + [flat_hand() + rng.normal(0, 0.01, (21, 3))
                                              for _ in range(50)]  # fmt: skip
    rt, r2 = right, MAX_KEYPOINT_RADIUS_M**2
    cfg = rt.config
    for kp in frames:
        assert _kin.check_frame(kp, r2) == 0
        n = len(rt._chain_kp)
        bones, lengths = np.empty((n, 3, 3)), np.empty((n, 3))
        _kin.chain_bones(kp, rt._chain_kp, bones, lengths)
        pts = kp[rt._chain_kp]
        np.testing.assert_array_equal(bones, pts[:, 1:] - pts[:, :-1])
        np.testing.assert_allclose(lengths, np.linalg.norm(bones, axis=-1), rtol=1e-15)
        out = np.empty((21, 3))
        ratio = rt._chain_len / lengths
        _kin.chain_targets(kp, bones, ratio, rt._R, rt._scale, rt._offset, rt._chain_kp,
                           rt._chain_base, rt._chain_rot_T, out)  # fmt: skip
        np.testing.assert_allclose(out, rt.targets(kp, lengths=lengths), atol=1e-15)
        human = np.empty(20)
        _kin.human_angles(bones, rt._abd_sign, human)
        np.testing.assert_allclose(human, joint_angles_from_keypoints(kp, "right"), atol=1e-14)
        pk = rt._pinch_kp
        blend, dist = np.empty(len(pk)), np.empty(len(pk))
        scale = rng.uniform(0.8, 1.3, len(pk))
        _kin.pinch_blends(kp, pk, rt._pinch_engage, rt._pinch_span, scale, rt._pinch_min,
                          blend, dist)  # fmt: skip
        d = np.linalg.norm(kp[pk[:, 0]] - kp[pk[:, 1]], axis=1)
        np.testing.assert_allclose(
            blend, np.clip((rt._pinch_engage - d) / rt._pinch_span, 0, 1), atol=1e-15
        )
        np.testing.assert_allclose(dist, np.maximum(scale * d, rt._pinch_min), atol=1e-15)
        pos = rng.normal(0, 0.05, (len(cfg.fingertips), 3))
        err = np.empty(len(pos))
        worst = _kin.tip_errors(pos, out, rt._tip_kp_array, err)
        ref = np.linalg.norm(pos - out[rt._tip_kp_array], axis=1)
        np.testing.assert_allclose(err, ref, rtol=1e-15)
        assert worst == ref.max()
    # the check says why not, as numpy would
    bad = flat_hand()
    bad[7, 1] = np.nan
    assert _kin.check_frame(bad, r2) == 1
    bad[7, 1] = np.inf
    assert _kin.check_frame(bad, r2) == 1
    far = flat_hand()
    far[20] = [0.0, 0.0, 0.51]
    assert _kin.check_frame(far, r2) == 2
    far[20] = [1e200, 0, 0]  # overflows to inf: too far, not finite-looking
    assert _kin.check_frame(far, r2) == 2
    nan_err = np.empty(2)
    assert np.isnan(_kin.tip_errors(np.array([[0.0, 0, 0], [np.nan, 0, 0]]), out,
                                    np.array([0, 1]), nan_err))  # fmt: skip


def test_a_held_pose_settles_without_chatter(right):
    """Real poses, each held still: the angles settle (no limit cycle of the QP steps, e.g.
    an undamped step flipping a straight finger's joint frame to frame)."""
    kp = recorded(400)
    cfg = dataclasses.replace(right.config, filter=FilterConfig(kind="none"))
    # the shipped solver (2 adaptive steps a frame); with 3 steps a frame one of these poses
    # (frame 80) does chatter at each step's velocity limit, with the earlier weights too
    _hold_poses(DexHandRetargeter(cfg), kp)


def _hold_poses(rt, kp) -> None:
    t = 0.0
    for start in ["flat", *range(0, 400, 80), "flat"]:
        frame = flat_hand() if start == "flat" else kp[start]
        q = []
        for _ in range(120):  # 1 s (from a curled finger to a flat one takes ~0.7 s)
            t += 1 / 120
            q.append(rt.retarget(frame, "right", t=t).positions)
        steps = np.diff(q[-20:], axis=0)
        assert np.abs(steps[-10:]).max() < 1e-3, start
        # no joint going back and forth: consecutive steps of opposite sign, both > 0.1 mrad
        flips = (steps[1:] * steps[:-1] < 0) & (np.minimum(abs(steps[1:]), abs(steps[:-1])) > 1e-4)
        assert not flips.any(), (start, np.argwhere(flips))
