"""calibration/: a bad session is caught (quality fails, no profile), bad inputs raise
clear errors."""

from __future__ import annotations

import numpy as np
import pytest

from calibration import (
    CalibrationError,
    CalibrationSession,
    HandMeasurements,
    PoseSegment,
    estimate_accel,
    estimate_geometry,
    estimate_gyro_bias,
    estimate_profile,
    fit_ellipsoid,
    longest_still,
)
from calibration.simsession import simulate_session


@pytest.fixture(scope="module")
def good():
    return simulate_session(10)


def _failed(session):
    profile, report = estimate_profile(session)
    assert profile is None and not report.passed
    assert "FAIL" in report.text()
    return report


def test_hand_not_still_in_the_flat_pose(good):
    session, _ = simulate_session(10, wobble={"flat": 0.05})
    report = _failed(session)
    names = {q.name for q in report.failures}
    assert "gyro_bias" in names and "mount[0]" in names
    assert "never held still" in report.failures[0].reason


@pytest.mark.parametrize("pose", ["vertical", "flex", "flat"])
def test_missing_pose(pose):
    session, _ = simulate_session(11, faces=False, skip=(pose,))
    report = _failed(session)
    assert any(pose in q.name or pose in q.reason for q in report.failures)


def test_hand_moved_while_the_fingers_flexed():
    session, _ = simulate_session(12, faces=False, wobble={"flex": 0.1})
    report = _failed(session)
    assert any("hand moved" in q.reason for q in report.failures)


def test_vertical_pose_not_held(good):
    session, _ = simulate_session(13, faces=False, wobble={"vertical": 0.05})
    report = _failed(session)
    assert any(q.name == "vertical.still" for q in report.failures)


def test_a_face_not_held_still_or_missing(good):
    session, _ = simulate_session(14, wobble={"face_3": 0.05})
    report = _failed(session)
    assert any(q.name == "face_3.still" for q in report.failures)
    good_session, _ = good
    few = [s for s in good_session.segments if s.kind != "face"] + good_session.poses("face")[:4]
    with pytest.raises(CalibrationError, match="only 4 still orientations"):
        estimate_accel([s for s in few if s.kind == "face"])
    report = _failed(CalibrationSession(few, "right", good_session.measurements))
    assert any(q.name == "accel" for q in report.failures)


def test_wrong_side_is_caught(good):
    session, _ = good
    flipped = CalibrationSession(session.segments, "left", session.measurements)
    report = _failed(flipped)
    assert any(q.name == "mount[0]" for q in report.failures)


def test_slow_turn_is_not_still():
    n, rate = 800, 200.0
    t = np.arange(n) / rate
    ang = np.radians(3.0) * t  # a steady 3 deg/s roll: tiny variance, gravity moves
    up = np.stack([np.zeros(n), np.sin(ang), np.cos(ang)], -1) * 9.81
    accel = np.repeat(up[:, None], 6, axis=1)
    gyro = np.zeros((n, 6, 3))
    gyro[..., 0] = np.radians(3.0)
    est = estimate_gyro_bias(PoseSegment("flat", t, accel, gyro))
    assert not est.quality.passed and "slow turn" in est.quality.reason
    still = PoseSegment("flat", t, np.repeat(up[:1, None], 6, 1).repeat(n, 0), gyro * 0.1)
    win = longest_still(still)
    assert win is not None and win.duration_s == pytest.approx(n / rate)


def _seg(**kw):
    n = kw.pop("n", 100)
    base = {"name": "flat", "t": np.arange(n) / 200.0,
            "accel": np.tile([0.0, 0.0, 9.81], (n, 6, 1)), "gyro": np.zeros((n, 6, 3))}  # fmt: skip
    base.update(kw)
    return PoseSegment(**base)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"name": "fist"}, "pose name"),
        ({"accel": np.zeros((100, 5, 3))}, r"expected shape \(100, 6, 3\)"),
        ({"gyro": np.full((100, 6, 3), np.nan)}, "NaN"),
        ({"accel": np.tile([0.0, 0.0, 1.0], (100, 6, 1))}, "m/s\\^2"),
        ({"accel": np.tile([0.0, 0.0, 1.0], (100, 6, 1)) * 16384}, "raw counts"),
        ({"gyro": np.full((100, 6, 3), 100.0)}, "rad/s"),
        ({"t": np.zeros(100)}, "increasing"),
        ({"t": "abc"}, "t"),
        ({"temperature": np.zeros(3)}, "temperature"),
    ],
)
def test_bad_segments(kw, match):
    with pytest.raises(CalibrationError, match=match):
        _seg(**kw)


def test_bad_inputs():
    with pytest.raises(CalibrationError, match="side"):
        CalibrationSession([], side="up")
    with pytest.raises(CalibrationError, match="segments\\[0\\]"):
        CalibrationSession(["flat"])
    with pytest.raises(CalibrationError, match=r"hand_length.*mm or cm"):
        estimate_geometry(HandMeasurements(190.0, 85.0))
    with pytest.raises(CalibrationError, match="finger_lengths: unknown chain"):
        estimate_geometry(HandMeasurements(0.19, 0.085, {"pinky": 0.06}))
    with pytest.raises(CalibrationError, match="3 still orientations for 6"):
        fit_ellipsoid(np.eye(3) * 9.81)
    with pytest.raises(CalibrationError, match="too short"):
        estimate_gyro_bias(_seg(n=10))
    with pytest.raises(CalibrationError, match="CalibrationSession"):
        estimate_profile("session.npz")
    report = estimate_profile(CalibrationSession([]))[1]
    assert not report.passed and report.failures[0].name == "flat"


def test_the_session_metadata_keeps_the_palm_length():
    from calibration.recording import SessionInfo

    m = HandMeasurements(0.19, 0.085, {"index": 0.07}, palm_length=0.094)
    back = SessionInfo.from_json(SessionInfo("right", "ada", m).to_json(), "x.mcap")
    assert back.measurements == m
    older = SessionInfo("left", "bo", HandMeasurements(0.18, 0.08)).to_json()
    assert SessionInfo.from_json(older, "x.mcap").measurements.palm_length is None
    bad = older.replace('"palm_length": null', '"palm_length": "long"')
    with pytest.raises(CalibrationError, match="bad measurements_m"):
        SessionInfo.from_json(bad, "x.mcap")
