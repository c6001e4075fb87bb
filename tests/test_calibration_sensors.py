"""Known sensitivity matrices (a sensor calibration): `calibration.accel` with a known matrix
and ``estimate_profile(sensors=...)``."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from calibration import CalibrationError, estimate_profile
from calibration.accel import GRAVITY, estimate_accel, fit_ellipsoid
from calibration.simsession import simulate_session

M_TRUE = np.array([[1.004, 0.006, -0.003], [0.002, 0.996, 0.005], [-0.004, 0.001, 1.003]])
B_TRUE = np.array([0.05, -0.03, 0.08])


def _means(ups: np.ndarray) -> np.ndarray:
    """Still means of a module with M_TRUE, B_TRUE at gravity directions ``ups`` (K, 3)."""
    ups = ups / np.linalg.norm(ups, axis=1, keepdims=True)
    return (GRAVITY * ups) @ M_TRUE.T + B_TRUE


def test_a_known_matrix_leaves_only_the_bias_to_fit_from_five_faces():
    ups = np.array([[0, 0, 1], [0, 1, 0], [0, 0, -1], [0, -1, 0], [1, 0, 0]], float)
    fit = fit_ellipsoid(_means(ups), matrix=M_TRUE)
    np.testing.assert_allclose(fit.bias, B_TRUE, atol=1e-6)
    np.testing.assert_allclose(fit.matrix, M_TRUE, atol=1e-12)
    assert fit.cross_axis and fit.quality.passed and fit.quality.figures["dof"] == 2
    # the wizard's bias-only fit of the same faces leaves the x scale error in the x bias
    plain = fit_ellipsoid(_means(ups), bias_only=True)
    assert abs(plain.bias[0] - B_TRUE[0]) > 10 * abs(fit.bias[0] - B_TRUE[0]) + 0.01
    # a diagonal known matrix stays a per-axis scale
    diag = fit_ellipsoid(_means(ups), matrix=np.diag(np.diag(M_TRUE)))
    assert not diag.cross_axis


def test_a_bad_known_matrix_gets_a_clear_error():
    ups = np.eye(3)
    with pytest.raises(CalibrationError, match="finite"):
        fit_ellipsoid(_means(ups), matrix=np.eye(2))
    with pytest.raises(CalibrationError, match="finite"):
        fit_ellipsoid(_means(ups), matrix=np.full((3, 3), np.nan))
    with pytest.raises(CalibrationError, match="not a sensitivity matrix"):
        fit_ellipsoid(_means(ups), matrix=np.diag([1.0, 1.0, 1e-3]))
    with pytest.raises(CalibrationError, match="2 still orientations for 3"):
        fit_ellipsoid(_means(ups[:2]), matrix=M_TRUE)
    session, _ = simulate_session(seed=0, faces=True, turns=False)
    with pytest.raises(CalibrationError, match="six known accel matrices"):
        estimate_accel(session.poses("face"), matrices=[M_TRUE] * 5)


def test_estimate_profile_keeps_a_sensor_calibrations_matrices_and_fits_the_biases():
    session, sim = simulate_session(seed=2, faces=False, turns=False)
    # the wizard's five still orientations as faces, as the wizard hands them over
    flat, vertical = session.pose("flat"), session.pose("vertical")
    faces = [replace(flat, name="face_1"), replace(vertical, name="face_2")]
    more, _ = simulate_session(seed=2, faces=True, turns=False)
    faces += [replace(s, name=f"face_{k + 3}") for k, s in enumerate(more.poses("face")[1:4])]
    true = sim.true_profile
    zero = (0.0, 0.0, 0.0)  # a sensor calibration's biases are not used: they drift
    sensors = replace(true, imus=tuple(replace(m, gyro_bias=zero, accel_bias=zero)
                                       for m in true.imus))  # fmt: skip
    s = replace(session, segments=[*session.segments, *faces])
    profile, report = estimate_profile(s, accel_bias_only=True, sensors=sensors)
    assert profile is not None, report.text()
    assert any(q.name == "sensors" for q in report.qualities)
    for est, t in zip(profile.imus, true.imus, strict=True):
        np.testing.assert_allclose(est.accel_matrix, t.accel_matrix, atol=1e-12)
        np.testing.assert_allclose(est.gyro_matrix, t.gyro_matrix, atol=1e-12)
        assert np.abs(np.subtract(est.accel_bias, t.accel_bias)).max() < 0.01  # m/s^2
    with pytest.raises(CalibrationError, match="sensors: expected a CalibrationProfile"):
        estimate_profile(s, sensors="glove.json")


def test_the_moving_takes_see_the_rates_through_the_gyro_matrices():
    from calibration.estimate import _gyro_corrected

    session, _ = simulate_session(seed=1, faces=False, turns=False)
    flex = session.pose("flex")
    bias = np.full((6, 3), 0.01)
    m = np.eye(3) + np.array([[0.004, 0.006, 0.0], [-0.003, -0.002, 0.005], [0.0, 0.007, 0.003]])
    # the measured rates of a module whose true rates are the take's: M omega + bias
    measured = flex.gyro.copy()
    measured[:, 2] = (flex.gyro[:, 2] @ m.T) + bias[2]
    seg = replace(flex, gyro=measured)
    out = _gyro_corrected(seg, bias, [None, None, m, None, None, None])
    np.testing.assert_allclose(out.gyro[:, 2] - bias[2], flex.gyro[:, 2], atol=1e-12)
    np.testing.assert_array_equal(out.gyro[:, 0], measured[:, 0])  # no matrix: unchanged
    assert _gyro_corrected(seg, bias, [None] * 6) is seg
