"""calibration/: the estimators recover known profiles from simulated sessions (the
simulator's true profile), with BMI270 noise and realistic hands."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from calibration import (
    CalibrationError,
    CalibrationSession,
    HandMeasurements,
    PoseSegment,
    estimate_geometry,
    estimate_gyro_bias,
    estimate_profile,
    fit_ellipsoid,
)
from calibration.geometry import PRIOR_SD, REFERENCE_BREADTH, REFERENCE_LENGTH
from calibration.simsession import simulate_session
from oolglove import CalibrationProfile, rotations
from oolglove.profile import HandGeometry

DEG = np.pi / 180.0


def _errors(profile, true):
    mount = [np.degrees(rotations.angle_between(np.array(e.q_segment_sensor),
                                                np.array(t.q_segment_sensor)))
             for e, t in zip(profile.imus, true.imus, strict=True)]  # fmt: skip
    gyro = [np.abs(np.subtract(e.gyro_bias, t.gyro_bias)).max() / DEG
            for e, t in zip(profile.imus, true.imus, strict=True)]  # fmt: skip
    abias = [np.abs(np.subtract(e.accel_bias, t.accel_bias)).max()
             for e, t in zip(profile.imus, true.imus, strict=True)]  # fmt: skip
    scale = [np.abs(np.subtract(e.accel_scale, t.accel_scale)).max()
             for e, t in zip(profile.imus, true.imus, strict=True)]  # fmt: skip
    return np.array(mount), np.array(gyro), np.array(abias), np.array(scale)


@pytest.fixture(scope="module", params=[(0, "right"), (1, "right"), (2, "left")])
def estimated(request):
    seed, side = request.param
    session, res = simulate_session(seed, side=side, mount_error_deg=10.0)
    profile, report = estimate_profile(session)
    return profile, report, res


def test_recovers_the_true_profile(estimated):
    profile, report, res = estimated
    assert report.passed, report.text()
    assert isinstance(profile, CalibrationProfile)
    # a valid profile: it survives its own validation round trip
    assert CalibrationProfile.from_dict(profile.to_dict()).imus == profile.imus
    mount, gyro, abias, scale = _errors(profile, res.true_profile)
    assert mount.max() < 1.5, mount  # deg, mounts drawn 10 deg rms per axis off nominal
    assert gyro.max() < 0.05, gyro  # deg/s
    assert abias.max() < 0.01, abias  # m/s^2 (1 mg; true offsets are ~20 mg)
    assert scale.max() < 0.002, scale
    assert profile.quality["mount[0]"] == "pass"


def test_exact_with_ideal_sensors():
    session, res = simulate_session(3, imu="ideal", realism="follow_model", mount_error_deg=20)
    profile, report = estimate_profile(session)
    assert report.passed, report.text()
    mount, gyro, abias, _ = _errors(profile, res.true_profile)
    assert mount.max() < 0.05 and gyro.max() < 1e-6 and abias.max() < 1e-6


def test_without_faces_the_accel_is_left_alone_and_noted():
    session, res = simulate_session(4, faces=False)
    profile, report = estimate_profile(session)
    assert report.passed, report.text()
    assert all(m.accel_bias == (0.0, 0.0, 0.0) for m in profile.imus)
    assert "no face poses" in report.text()
    mount, gyro, _, _ = _errors(profile, res.true_profile)
    assert gyro.max() < 0.05
    assert mount.max() < 4.0  # the uncorrected ~20 mg offsets tilt the mounts


def test_gyro_bias_notes_temperature():
    session, res = simulate_session(5, faces=False)
    flat = session.pose("flat")
    seg = PoseSegment("flat", flat.t, flat.accel, flat.gyro, np.full(len(flat), 31.5))
    est = estimate_gyro_bias(seg)
    assert est.quality.passed and est.quality.figures["temperature_c"] == pytest.approx(31.5)
    true = np.array([m.gyro_bias for m in res.true_profile.imus])
    assert np.abs(est.bias - true).max() < 0.05 * DEG
    assert np.all(est.std_error < 0.01 * DEG)


def test_ellipsoid_fit_recovers_bias_and_symmetric_matrix():
    rng = np.random.default_rng(0)
    a = np.eye(3) + 0.01 * rng.normal(size=(3, 3))
    m_true = (a + a.T) / 2
    b = np.array([0.2, -0.1, 0.15])
    ups = rng.normal(size=(14, 3))
    ups /= np.linalg.norm(ups, axis=1, keepdims=True)
    meas = 9.81 * ups @ m_true.T + b
    fit = fit_ellipsoid(meas, cross_axis=True)
    assert fit.quality.passed
    assert np.allclose(fit.bias, b, atol=1e-8) and np.allclose(fit.matrix, m_true, atol=1e-8)
    # the same direction twelve times: nothing is observable
    same = np.repeat(meas[:1], 12, axis=0) + 1e-4 * rng.normal(size=(12, 3))
    bad = fit_ellipsoid(same)
    assert not bad.quality.passed and "orientations" in bad.quality.reason


def test_geometry_from_measurements():
    avg = estimate_geometry(HandMeasurements(REFERENCE_LENGTH, REFERENCE_BREADTH))
    ref = HandGeometry.average_adult()
    assert avg.quality.passed
    for c, v in ref.bone_lengths.items():
        assert np.allclose(avg.geometry.bone_lengths[c], v)
    big = estimate_geometry(HandMeasurements(0.21, 0.09, {"index": 0.095}), side="left").geometry
    assert sum(big.bone_lengths["index"]) == pytest.approx(0.095)
    assert big.bone_lengths["middle"][0] == pytest.approx(0.046 * 0.21 / REFERENCE_LENGTH)
    assert big.mcp_positions["index"][1] < 0  # left hand: the thumb side is -y
    CalibrationProfile("left", big, CalibrationProfile.default("left").imus)  # validates
    odd = estimate_geometry(HandMeasurements(0.25, 0.06))
    assert not odd.quality.passed  # a hand 4x longer than broad: re-measure


def test_the_palm_length_places_the_knuckles_and_the_rest_is_finger():
    plain = estimate_geometry(HandMeasurements(0.20, 0.09)).geometry
    palm = estimate_geometry(HandMeasurements(0.20, 0.09, palm_length=0.104)).geometry
    x0 = plain.mcp_positions["middle"][0]  # the scaled skeleton's, 0.0995
    w = PRIOR_SD.mcp_m**2 / (PRIOR_SD.mcp_m**2 + PRIOR_SD.palm_m**2)
    assert palm.mcp_positions["middle"][0] == pytest.approx(w * 0.104 + (1 - w) * x0)
    assert x0 < palm.mcp_positions["middle"][0] < 0.104  # between the skeleton and the ruler
    assert palm.mcp_positions["middle"][0] + sum(palm.bone_lengths["middle"]) == pytest.approx(0.20)
    ratio = palm.mcp_positions["index"][0] / plain.mcp_positions["index"][0]
    assert ratio == pytest.approx(palm.mcp_positions["middle"][0] / x0)  # every base's x
    assert palm.mcp_positions["index"][1:] == pytest.approx(plain.mcp_positions["index"][1:])
    assert palm.bone_lengths["thumb"][0] < plain.bone_lengths["thumb"][0]  # shorter fingers
    with pytest.raises(CalibrationError, match=r"palm_length.*mm or cm"):
        estimate_geometry(HandMeasurements(0.19, 0.085, palm_length=95.0))
    with pytest.raises(CalibrationError, match="not shorter than the hand length"):
        estimate_geometry(HandMeasurements(0.13, 0.06, palm_length=0.11))
    odd = estimate_geometry(HandMeasurements(0.19, 0.085, palm_length=0.135))
    assert not odd.quality.passed and "palm / length" in odd.quality.reason


def test_the_palm_length_is_used_by_the_lever_arm_fit():
    session, res = simulate_session(3, faces=False, measurement_noise_m=0.0, shake_s=3.0)
    true_palm = res.true_profile.geometry.mcp_positions["middle"][0]
    for palm in (true_palm - 0.006, true_palm + 0.006):
        m = replace(session.measurements, palm_length=palm)
        profile, report = estimate_profile(replace(session, measurements=m))
        assert profile is not None, report.text()
        assert profile.quality["leverarm.geometry"] == "pass"  # the fit ran
        # pulled toward the measurement (prior sd 4 mm): well off the truth, toward the palm
        got = profile.geometry.mcp_positions["middle"][0]
        assert (got - true_palm) * (palm - true_palm) > 0


def test_bone_lengths_from_true_measurements():
    session, res = simulate_session(6, faces=False, measurement_noise_m=0.0)
    profile, _ = estimate_profile(session)
    est = np.array([profile.geometry.bone_lengths[c] for c in profile.geometry.bone_lengths])
    tg = res.true_profile.geometry
    true = np.array([tg.bone_lengths[c] for c in profile.geometry.bone_lengths])
    assert np.abs(est - true).max() < 0.008  # m: scaling leaves each person's proportions


def test_a_session_is_plain_data():
    session, _ = simulate_session(7, faces=False)
    again = CalibrationSession(list(session.segments), "right", session.measurements)
    p1, _ = estimate_profile(session)
    p2, _ = estimate_profile(again)
    assert p1.imus == p2.imus
