"""HandTracker: the DESIGN section 4 API, process == update, accuracy on the simulator,
bad input, missing and saturated modules."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from oolglove import CalibrationProfile, HandState, HandTracker, rotations
from oolglove.fusion import OrientationParams
from oolglove.hand import JOINT_NAMES, HandKinematics, within_limits
from oolglove.sim.calibrated import CalibrationResidual, calibrated_profile
from oolglove.sim.simulator import simulate
from oolglove.solver.heading import HeadingParams
from oolglove.solver.split import SplitParams
from oolglove.tracker import TrackerInputError, TrackerParams, TrackerStatus

TIPS = [4, 8, 12, 16, 20]


def _rms_mm(kp, truth):
    err = np.linalg.norm(kp - truth, axis=-1)
    return np.sqrt((err**2).mean(0)) * 1000.0  # (21,) mm


@pytest.fixture(scope="module")
def grasp_session():
    r = simulate("grasp", 20.0, realism="follow_model", seed=3)
    return r, calibrated_profile(r.true_profile, CalibrationResidual.sensors_only())


def _static_frames(n, q_WH=rotations.IDENTITY, g=9.81):
    up_S = rotations.rotate(rotations.conjugate(q_WH), np.array([0.0, 0.0, g]))
    return np.arange(n) / 200.0, np.tile(up_S, (n, 6, 1)), np.zeros((n, 6, 3))


def test_public_api_shapes_and_types():
    tracker = HandTracker(CalibrationProfile.default("right"))
    t, a, g = _static_frames(3)
    state = tracker.update(t[0], a[0], g[0])
    assert isinstance(state, HandState)
    assert state.keypoints.shape == (21, 3)
    assert state.joint_angles.shape == (20,)
    assert list(state.joint_angle_dict()) == list(JOINT_NAMES)
    assert state.hand_orientation.shape == (4,)
    assert np.isclose(np.linalg.norm(state.hand_orientation), 1.0)
    assert state.status & TrackerStatus.ALIGNING
    kp = HandTracker(CalibrationProfile.default("right")).process(t, a, g)
    assert kp.shape == (3, 21, 3)


@pytest.mark.parametrize("side", ["right", "left"])
def test_still_flat_hand_gives_flat_pose(side):
    profile = CalibrationProfile.default(side)
    t, a, g = _static_frames(400)
    kp = HandTracker(profile).process(t, a, g)
    flat = HandKinematics.from_profile(profile).keypoints(np.zeros(20))
    assert np.abs(kp[-1] - flat).max() < 1e-6
    # DESIGN frames: +x toward the middle MCP, thumb on +y for a right hand
    assert kp[-1, 9, 0] > 0.05
    assert np.sign(kp[-1, 4, 1]) == (1 if side == "right" else -1)


def test_tilted_still_hand_is_still_flat_in_hand_frame():
    q_WH = rotations.from_axis_angle(np.array([1.0, 0.0, 0.0]), 0.6)
    t, a, g = _static_frames(200, q_WH)
    profile = CalibrationProfile.default("right")
    state = None
    tracker = HandTracker(profile)
    for k in range(len(t)):
        state = tracker.update(t[k], a[k], g[k])
    assert np.abs(state.joint_angles).max() < 1e-6
    # the reported hand orientation has the true tilt (heading is relative to the start)
    assert np.degrees(rotations.angle_between(state.hand_orientation, q_WH)) < 0.1


@pytest.mark.parametrize(
    "params",
    [
        TrackerParams(),
        TrackerParams(estimate_split=False),
        TrackerParams(heading=HeadingParams(mount_sigma=0.07)),
        TrackerParams(coupling="fixed"),
    ],
    ids=["default", "prior-only", "mount-yaw", "fixed-coupling"],
)
def test_process_equals_update(grasp_session, params):
    r, profile = grasp_session
    n = 1500
    batch = HandTracker(profile, params).process_states(r.t[:n], r.accel[:n], r.gyro[:n])
    tracker = HandTracker(profile, params)
    states = [tracker.update(r.t[k], r.accel[k], r.gyro[k]) for k in range(n)]
    np.testing.assert_allclose(batch["keypoints"], [s.keypoints for s in states], atol=1e-9)
    np.testing.assert_allclose(batch["joint_angles"], [s.joint_angles for s in states],
                               atol=1e-9)  # fmt: skip
    assert batch["status"].tolist() == [int(s.status) for s in states]


@pytest.mark.parametrize("preset", ["fist", "typing"])
def test_process_equals_update_with_dropouts_saturation_and_gaps(preset):
    """One solve path: the same frames one at a time and as a batch agree, through missing
    modules, a missing hand (also at the start), saturation flags, stream gaps and a fist
    past 180 degrees, over a session long enough for many heading and split windows."""
    r = simulate(preset, 40.0, imu="bmi270", seed=5)
    profile = calibrated_profile(r.true_profile, CalibrationResidual.sensors_only())
    rng = np.random.default_rng(1)
    keep = np.ones(len(r.t), bool)
    keep[rng.choice(np.arange(400, len(r.t)), 120, replace=False)] = False  # lost frames
    keep[3000:3040] = False  # a 0.2 s gap
    t, a, g = r.t[keep], r.accel[keep].copy(), r.gyro[keep].copy()
    present = rng.random((len(t), 6)) > 0.02
    present[:5, 0] = False  # the stream starts without the hand module
    present[2000:2100, 3] = False  # a module out for half a second
    sat = np.zeros((len(t), 6, 2), bool)
    sat[rng.random(len(t)) < 0.01, 2, 1] = True
    a[~present] = np.nan
    batch = HandTracker(profile).process_states(t, a, g, present, sat)
    tracker = HandTracker(profile)
    states = [tracker.update(t[k], a[k], g[k], present[k], sat[k]) for k in range(len(t))]
    np.testing.assert_allclose(batch["joint_angles"], [s.joint_angles for s in states],
                               atol=1e-9)  # fmt: skip
    np.testing.assert_allclose(batch["keypoints"], [s.keypoints for s in states], atol=1e-9)
    np.testing.assert_allclose(batch["hand_orientation"], [s.hand_orientation for s in states],
                               atol=1e-9)  # fmt: skip
    np.testing.assert_allclose(batch["heading_offsets"], [s.heading_offsets for s in states],
                               atol=1e-9)  # fmt: skip
    assert batch["status"].tolist() == [int(s.status) for s in states]
    assert np.all(within_limits(batch["joint_angles"]))


def test_process_in_chunks_equals_one_batch(grasp_session):
    r, profile = grasp_session
    whole = HandTracker(profile).process(r.t[:900], r.accel[:900], r.gyro[:900])
    tracker = HandTracker(profile)
    parts = [tracker.process(r.t[i : i + 300], r.accel[i : i + 300], r.gyro[i : i + 300])
             for i in range(0, 900, 300)]  # fmt: skip
    np.testing.assert_allclose(np.concatenate(parts), whole, atol=1e-9)


def test_recovers_simulated_truth_follow_model(grasp_session):
    r, profile = grasp_session
    rms = _rms_mm(HandTracker(profile).process(r.t, r.accel, r.gyro), r.keypoints)
    assert rms.mean() < 1.5, rms
    assert rms[TIPS].mean() < 3.0, rms


@pytest.mark.parametrize("method", ["window", "filter"])
def test_ideal_imus_recover_truth_closely(method):
    """With ideal sensors on the model's own hand, the fusion, heading, decomposition and
    either split leave almost nothing (measured: window 0.20 mm, filter 0.37; the filter
    was at 1.1 before its measurement was aligned in time, docs/tracker.md)."""
    tol_mm = 0.5
    r = simulate("flex_extend", 10.0, realism="follow_model", imu="ideal", seed=4)
    params = TrackerParams(split=SplitParams(method=method))
    kp = HandTracker(r.true_profile, params).process(r.t, r.accel, r.gyro)
    rms = _rms_mm(kp, r.keypoints)
    assert rms.mean() < tol_mm, rms


def test_heading_correction_beats_naive_on_drifting_session():
    # a gyro bias left uncorrected (0.34 deg/s, bias estimation off) makes the modules'
    # headings drift apart; hand rotations make the drift observable to the joint constraint
    r = simulate("typing", 40.0, realism="follow_model", seed=5, hand_motion="rotate")
    profile = calibrated_profile(
        r.true_profile, CalibrationResidual(gyro_bias=0.006, bone_length=0, position=0,
                                            mount_deg=0)
    )  # fmt: skip
    fusion = OrientationParams(motion_bias_estimation=False, rest_bias_estimation=False)

    def run(**kw):  # the fixed split on both sides: the heading correction's effect alone
        tracker = HandTracker(profile, TrackerParams(fusion=fusion, estimate_split=False, **kw))
        return _rms_mm(tracker.process(r.t, r.accel, r.gyro), r.keypoints).mean()

    ours, naive = run(), run(heading_correction=False)
    assert ours < 0.8 * naive, (ours, naive)


def test_missing_module_holds_its_chain_and_flags():
    r = simulate("flex_extend", 4.0, realism="follow_model", seed=6)
    accel = r.accel.copy()
    accel[300:400, 2] = np.nan  # index module drops out for 0.5 s
    tracker = HandTracker(r.true_profile)
    out = tracker.process_states(r.t, accel, r.gyro)
    idx = slice(4, 8)  # index chain joints
    assert np.all(out["joint_angles"][300:400, idx] == out["joint_angles"][299, idx])
    assert np.all(out["status"][300:400] & TrackerStatus.MODULE_MISSING)
    assert not np.any(out["status"][450:] & TrackerStatus.MODULE_MISSING)
    assert np.isfinite(out["keypoints"]).all()
    # the other chains keep moving
    assert np.ptp(out["joint_angles"][300:400, 8]) > 0.01


def test_missing_hand_module_holds_frame():
    t, a, g = _static_frames(50)
    a[10:20, 0] = np.nan
    out = HandTracker(CalibrationProfile.default("right")).process_states(t, a, g)
    assert np.all(out["status"][10:20] & TrackerStatus.HAND_MISSING)
    assert np.isfinite(out["keypoints"]).all()


def test_present_and_saturated_flags():
    t, a, g = _static_frames(20)
    present = np.ones((20, 6), bool)
    present[5, 3] = False
    sat = np.zeros((20, 6, 2), bool)
    sat[7, 1, 0] = True
    out = HandTracker(CalibrationProfile.default("right")).process_states(
        t, a, g, present=present, saturated=sat
    )
    assert out["status"][5] & TrackerStatus.MODULE_MISSING
    assert out["status"][7] & TrackerStatus.MODULE_SATURATED
    assert not out["status"][8] & (TrackerStatus.MODULE_SATURATED | TrackerStatus.MODULE_MISSING)


@pytest.mark.parametrize(
    ("t", "accel", "gyro", "match"),
    [
        (0.0, np.zeros((5, 3)), np.zeros((6, 3)), "accel: expected shape"),
        (0.0, np.zeros((6, 3)), np.zeros((6,)), "gyro: expected shape"),
        (float("nan"), np.zeros((6, 3)), np.zeros((6, 3)), "finite"),
        ("soon", np.zeros((6, 3)), np.zeros((6, 3)), "not a number"),
        (0.0, [["a"] * 3] * 6, np.zeros((6, 3)), "not numeric"),
    ],
)
def test_bad_input_update(t, accel, gyro, match):
    with pytest.raises(TrackerInputError, match=match):
        HandTracker(CalibrationProfile.default("right")).update(t, accel, gyro)


def test_non_increasing_time_is_refused_and_state_kept():
    tracker = HandTracker(CalibrationProfile.default("right"))
    _, a, g = _static_frames(3)
    tracker.update(0.01, a[0], g[0])
    with pytest.raises(TrackerInputError, match="increase strictly"):
        tracker.update(0.01, a[1], g[1])
    with pytest.raises(TrackerInputError, match="increase strictly"):
        tracker.process(np.array([0.02, 0.015]), a[:2], g[:2])
    assert tracker.update(0.02, a[2], g[2]).sequence == 1


def test_bad_batch_shapes():
    tracker = HandTracker(CalibrationProfile.default("right"))
    with pytest.raises(TrackerInputError, match="t: expected shape"):
        tracker.process(np.zeros((3, 1)), np.zeros((3, 6, 3)), np.zeros((3, 6, 3)))
    with pytest.raises(TrackerInputError, match="accel"):
        tracker.process(np.arange(3.0), np.zeros((2, 6, 3)), np.zeros((3, 6, 3)))
    with pytest.raises(TrackerInputError, match="saturated"):
        tracker.process(np.arange(3.0), np.zeros((3, 6, 3)), np.zeros((3, 6, 3)),
                        saturated=np.zeros((3, 6)))  # fmt: skip


def test_profile_with_only_design_fields_tracks(tmp_path, grasp_session):
    r, _ = grasp_session
    d = r.true_profile.to_dict()
    minimal = {k: d[k] for k in ("format", "version", "side", "created", "hand", "imus")}
    minimal["imus"] = [
        {k: m[k] for k in ("index", "segment", "q_segment_sensor", "gyro_bias", "accel_bias",
                           "accel_scale")} for m in d["imus"]
    ]  # fmt: skip
    path = tmp_path / "p.json"
    import json

    path.write_text(json.dumps(minimal))
    profile = CalibrationProfile.load(path)
    rms = _rms_mm(HandTracker(profile).process(r.t, r.accel, r.gyro), r.keypoints)
    assert rms.mean() < 2.5  # (2.2 mm with the split filter, which needs the sensor positions
    # these fields leave at their defaults; 0.8 with the window split or the fixed one)


def test_reset_restarts():
    tracker = HandTracker(CalibrationProfile.default("right"))
    t, a, g = _static_frames(5)
    first = tracker.process(t, a, g)
    tracker.reset()
    np.testing.assert_allclose(tracker.process(t, a, g), first)


# Stated tolerances per scenario (8 s sessions, BMI270 model, calibrated sensors): mean
# keypoint RMS and fingertip RMS in mm. (a) follow_model: the tracker's own geometry and
# coupling; (b) realistic: geometry, mounts and coupling differ (see tools/bench_tracker.py).
# (measured, seed 11: (a) at most 0.92 / 1.33, (b) 3.07 / 3.95.)
TOLERANCE_MM = {"follow_model": (1.5, 3.0), "realistic": (4.5, 6.5)}


@pytest.mark.parametrize("realism", ["follow_model", "realistic"])
@pytest.mark.parametrize("preset", ["still", "flex_extend", "pinch", "spread", "grasp", "typing"])
def test_recovers_truth_in_each_scenario(preset, realism):
    r = simulate(preset, 8.0, realism=realism, seed=11)
    residual = CalibrationResidual.sensors_only() if realism == "follow_model" else None
    profile = calibrated_profile(r.true_profile, residual, seed=11)
    rms = _rms_mm(HandTracker(profile).process(r.t, r.accel, r.gyro), r.keypoints)
    mean_tol, tip_tol = TOLERANCE_MM[realism]
    assert rms.mean() < mean_tol, rms
    assert rms[TIPS].mean() < tip_tol, rms


def test_profile_sensitivity_matrices_are_applied():
    from dataclasses import replace

    profile = CalibrationProfile.default("right")
    M = np.array([[1.0, 0.0, 0.02], [0.0, 1.0, 0.01], [0.0, 0.0, 1.0]])  # cross-axis terms
    t, a, g = _static_frames(300)
    a_meas = np.einsum("ij,nmj->nmi", M, a)
    a_meas[:, 0] = a[:, 0]  # the hand module is ideal
    imus = [m if m.index == 0 else replace(m, accel_matrix=tuple(map(tuple, M)))
            for m in profile.imus]  # fmt: skip
    calibrated = replace(profile, imus=tuple(imus))
    q_cal = HandTracker(calibrated).process_states(t, a_meas, g)["joint_angles"][-1]
    q_raw = HandTracker(profile, TrackerParams(flat_start=False)).process_states(
        t, a_meas, g)["joint_angles"][-1]  # fmt: skip
    assert np.abs(q_cal).max() < 1e-6  # flat, as the hand really is
    assert np.abs(q_raw).max() > np.radians(0.5)  # uncorrected cross-axis tilts the fingers


_float = st.one_of(
    st.floats(-200.0, 200.0),
    st.sampled_from([float("nan"), float("inf"), -float("inf"), 0.0, 1e6, -1e6]),
)


@settings(max_examples=60, deadline=None)
@given(
    frames=st.lists(
        st.tuples(
            st.floats(0.001, 0.05),  # dt, s
            st.lists(_float, min_size=18, max_size=18),
            st.lists(_float, min_size=18, max_size=18),
        ),
        min_size=1,
        max_size=25,
    )
)
def test_random_frames_never_crash_or_give_garbage(frames):
    """Any finite-or-not readings: every frame gives a finite HandState (modules with
    non-finite values count as missing; huge values saturate), never an exception."""
    tracker = HandTracker(CalibrationProfile.default("right"))
    t = 0.0
    for dt, accel, gyro in frames:
        t += dt
        state = tracker.update(t, np.reshape(accel, (6, 3)), np.reshape(gyro, (6, 3)))
        assert np.isfinite(state.keypoints).all()
        assert np.isfinite(state.joint_angles).all()
        assert np.isfinite(state.hand_orientation).all()


def test_fist_past_180_degrees_is_tracked_in_and_out():
    """Tight fists (MCP + PIP up to ~195 deg): the flexion sum stays continuous (no jump to
    the hyperextension limit) and the fingers open again."""
    r = simulate("fist", 14.0, imu="bmi270", seed=3)
    profile = calibrated_profile(r.true_profile, CalibrationResidual.sensors_only())
    q = HandTracker(profile).process_states(r.t, r.accel, r.gyro)["joint_angles"]
    u_true = r.joint_angles[:, 4::4] + r.joint_angles[:, 6::4]
    u = q[:, 4::4] + q[:, 6::4]
    assert np.degrees(u_true.max()) > 185.0  # the session does go past a straight fold
    err = np.degrees(np.abs(u - u_true))
    assert err.max() < 15.0, err.max()
    past = u_true > np.pi
    assert past.any() and np.all(u[past] > np.radians(160))
    assert np.all(within_limits(q))
    assert (u_true < 0.5).any() and np.all(err[u_true < 0.5] < 10.0)  # and open again


def test_tracker_wants_a_profile_and_says_how_to_get_one():
    with pytest.raises(TypeError, match=r"CalibrationProfile.default\('right'\)"):
        HandTracker("right")
    with pytest.raises(TypeError, match="expected a CalibrationProfile, got dict"):
        HandTracker({})


def test_lever_arm_beats_the_prior_where_fingers_move_fast():
    """On motion that leaves the coupling prior (MCP and PIP independent) the lever-arm
    split recovers part of the MCP angle the prior alone gets wrong."""
    r = simulate("manipulate", 30.0, imu="bmi270", seed=1)
    profile = calibrated_profile(r.true_profile, CalibrationResidual.sensors_only())
    err = {}
    for name, params in (
        ("split", TrackerParams()),
        ("prior", TrackerParams(estimate_split=False)),
    ):
        q = HandTracker(profile, params).process_states(r.t, r.accel, r.gyro)["joint_angles"]
        err[name] = np.sqrt(np.mean((q[:, 4::4] - r.joint_angles[:, 4::4]) ** 2))
    assert err["split"] < 0.85 * err["prior"], err
