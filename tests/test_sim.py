"""Simulator: physics (rest, gyro integration, accel vs positions), error model, presets."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from oolglove import rotations
from oolglove.hand import JOINT_LOWER, JOINT_UPPER, HandKinematics, within_limits
from oolglove.hand.coupling import split_within_limits
from oolglove.profile import CalibrationProfile
from oolglove.sim import (
    GRAVITY,
    IMU_PRESETS,
    PRESETS,
    STATUS_PRESENT,
    STATUS_SATURATED,
    STATUS_STALE,
    LinkModel,
    SimResult,
    Simulator,
    imu_spec,
    simulate,
)
from oolglove.sim.motion import DRIVE_HI, DRIVE_LO, FingerMotion


def _up_in_sensor(q_WS):
    return rotations.rotate(rotations.conjugate(q_WS), np.array([0.0, 0.0, GRAVITY]))


@pytest.mark.parametrize("side", ["right", "left"])
def test_at_rest_reads_gravity_up_and_zero_rate(side):
    prof = CalibrationProfile.default(side)
    r = simulate("still", duration_s=2.0, profile=prof, imu="ideal", realism="realistic")
    np.testing.assert_allclose(r.accel, _up_in_sensor(r.q_WS), atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(r.accel, axis=-1), GRAVITY, atol=1e-6)
    np.testing.assert_allclose(r.gyro, 0.0, atol=1e-9)
    # follow_model with identity mounts: every sensor's z is up in the flat pose
    r = simulate("still", duration_s=1.0, profile=prof, imu="ideal")
    np.testing.assert_allclose(r.accel, np.broadcast_to([0, 0, GRAVITY], r.accel.shape), atol=1e-9)


def test_session_starts_still_and_flat():
    for preset in PRESETS:
        r = simulate(preset, duration_s=1.2, imu="ideal", realism="realistic", seed=3)
        np.testing.assert_allclose(r.joint_angles[:200], 0.0, atol=1e-12)
        np.testing.assert_allclose(r.gyro_true[:200], 0.0, atol=1e-9)
        z_H = rotations.rotate(r.q_WH[:200], np.array([0.0, 0.0, 1.0]))
        np.testing.assert_allclose(z_H, np.broadcast_to([0, 0, 1.0], z_H.shape), atol=1e-12)


def test_gyro_integrates_to_orientation_change():
    r = simulate(
        "random",
        duration_s=6.0,
        rate_hz=1000,
        imu="ideal",
        realism="realistic",
        hand_motion="free",
        seed=1,
    )
    dt = 1.0 / r.rate_hz
    w = r.gyro_true
    assert np.abs(w).max() > 3.0  # there is real motion
    q = r.q_WS[0].copy()
    for k in range(len(r) - 1):
        w0, w1 = w[k], w[k + 1]
        # 4th-order (commutator-corrected) increment
        rv = 0.5 * (w0 + w1) * dt + (dt * dt / 12.0) * np.cross(w0, w1)
        q = rotations.normalize(rotations.multiply(q, rotations.from_rotvec(rv)))
    err = rotations.angle_between(q, r.q_WS[-1])
    assert np.all(err < 2e-3), err


def test_accel_matches_finite_differenced_positions():
    r = simulate(
        "grasp",
        duration_s=5.0,
        rate_hz=1000,
        imu="ideal",
        realism="realistic",
        hand_motion="free",
        seed=2,
    )
    dt = 1.0 / r.rate_hz
    p = r.p_WS
    a_W = (p[2:] - 2 * p[1:-1] + p[:-2]) / dt**2
    f_S = rotations.rotate(rotations.conjugate(r.q_WS[1:-1]), a_W + np.array([0, 0, GRAVITY]))
    assert np.abs(r.accel_true - _up_in_sensor(r.q_WS)).max() > 1.0  # real dynamics
    # the coupling curves are cubic splines: their third derivative steps at each knot, which
    # a 1 kHz second difference smears into up to ~0.02 m/s^2 for a sample or two
    err = np.abs(f_S - r.accel_true[1:-1])
    assert np.mean(err < 2e-3) > 0.998 and err.max() < 0.05, err.max()


def test_truth_is_consistent_with_the_true_profile():
    r = simulate("typing", duration_s=3.0, realism="realistic", seed=4)
    kin = HandKinematics.from_profile(r.true_profile)
    np.testing.assert_allclose(kin.keypoints(r.joint_angles), r.keypoints, atol=1e-12)
    segs = [m.segment for m in r.true_profile.imus]
    q_Hseg, _ = kin.site_poses(r.joint_angles, segs, np.zeros((6, 3)))
    q_WS = rotations.multiply(
        rotations.multiply(r.q_WH[:, None], q_Hseg), r.true_profile.q_segment_sensor()
    )
    assert np.all(rotations.angle_between(q_WS, r.q_WS) < 1e-7)
    for i, m in enumerate(r.true_profile.imus):
        np.testing.assert_allclose(m.gyro_bias, r.gyro_bias[0, i])
        np.testing.assert_allclose(m.accel_bias, r.accel_bias[0, i])


def test_follow_model_vs_realistic():
    prof = CalibrationProfile.default("right")
    a = Simulator("grasp", profile=prof, realism="follow_model")
    b = Simulator("grasp", profile=prof, realism="realistic", seed=5)
    assert a.true_profile.geometry == prof.geometry
    assert all(
        np.allclose(x.q_segment_sensor, y.q_segment_sensor)
        for x, y in zip(a.true_profile.imus, prof.imus, strict=True)
    )
    assert b.true_profile.geometry != prof.geometry
    ang = rotations.angle_between(b.true_profile.q_segment_sensor(), prof.q_segment_sensor())
    assert np.all(ang > 0) and np.all(ang < np.deg2rad(20))
    # follow_model coupling: the tracker's, the learned prior exactly; realistic varies
    # around it
    ra = a.run(10.0).joint_angles
    rb = b.run(10.0).joint_angles
    u = ra[:, 0::4] + ra[:, 2::4]
    f1, f3 = a.true_hand.prior.evaluate(u)
    near = 0.11  # rad: within 0.1 rad of a limit the simulated hand bends softly into it
    inside = (np.abs(split_within_limits(u, f1 + near) - f1 - near) < 1e-12) & (
        np.abs(split_within_limits(u, f1 - near) - f1 + near) < 1e-12
    )
    assert inside.mean() > 0.8
    np.testing.assert_allclose(ra[:, 0::4][inside], f1[inside], atol=1e-12)
    ok3 = (f3 > JOINT_LOWER[3::4] + near) & (f3 < JOINT_UPPER[3::4] - near)
    np.testing.assert_allclose(ra[:, 3::4][ok3], f3[ok3], atol=1e-12)
    u = rb[:, 0::4] + rb[:, 2::4]
    f1, f3 = b.true_hand.prior.evaluate(u)
    dev = (rb[:, 3::4] - f3)[u > 0.3]
    assert np.abs(np.median(dev)) < 0.1 and dev.std() > 0.02


@pytest.mark.parametrize("realism", ["follow_model", "realistic"])
def test_presets_within_joint_limits(realism):
    t = np.arange(0, 40.0, 0.01)
    for preset in PRESETS:
        sim = Simulator(preset, realism=realism, seed=7)
        d = sim.glove.fingers(t)
        assert np.all(d >= DRIVE_LO - 1e-12) and np.all(d <= DRIVE_HI + 1e-12), preset
        q = sim.true_hand.joints_unclipped(d, t, sim.glove.fingers.coupling_offsets(t))
        assert np.all(within_limits(q)), preset


def test_motion_is_smooth():
    t = np.arange(0, 20.0, 0.001)
    for preset in PRESETS:
        d = FingerMotion(preset, 0, 1.5)(t)
        acc = np.diff(d, 2, axis=0) / 1e-6
        jerk = np.diff(acc, axis=0) / 1e-3
        assert np.abs(acc).max() < 500.0, preset  # rad/s^2: bounded, no kinks
        assert np.abs(jerk).max() < 5e4, preset


def test_quantisation_and_saturation():
    spec = imu_spec("bmi270").with_ranges(accel_range_g=2.0, gyro_range_dps=125.0)
    r = simulate("grasp", duration_s=8.0, imu=spec, hand_motion="rotate", seed=0)
    np.testing.assert_allclose(r.accel, r.accel_counts * r.accel_lsb)
    np.testing.assert_allclose(r.gyro, r.gyro_counts * r.gyro_lsb)
    assert r.accel_counts.dtype == np.int16
    assert r.gyro_lsb == pytest.approx(125.0 * np.pi / 180 / 32768)
    sat = (r.status & STATUS_SATURATED) > 0
    assert sat.any()
    assert np.abs(r.gyro).max() <= 125.0 * np.pi / 180 + 1e-12
    hit = np.any((r.gyro_counts >= 32767) | (r.gyro_counts <= -32768), axis=-1) | np.any(
        (r.accel_counts >= 32767) | (r.accel_counts <= -32768), axis=-1
    )
    np.testing.assert_array_equal(sat, hit)
    assert np.all(r.status & STATUS_PRESENT)


def test_noise_levels_match_datasheet():
    for name in ("bmi270", "icm42688p", "lsm6dso"):
        spec = IMU_PRESETS[name]
        r = simulate("still", duration_s=5.0, imu=spec.with_ranges(2.0, 125.0), seed=1)
        sa, sg = spec.noise_sd(200.0)
        g = r.gyro - r.gyro.mean(axis=0)
        a = r.accel - r.accel.mean(axis=0)
        q_g, q_a = r.gyro_lsb**2 / 12, r.accel_lsb**2 / 12
        assert np.sqrt(g.var() - q_g) == pytest.approx(sg, rel=0.15), name
        assert np.sqrt(a.var() - q_a) == pytest.approx(sa, rel=0.15), name
        # biases: gyro mean = turn-on bias (plus a tiny walk)
        np.testing.assert_allclose(r.gyro.mean(axis=0), r.gyro_bias.mean(axis=0), atol=3 * sg)


def test_chunking_does_not_change_the_output():
    link = LinkModel(sample_jitter_s=1e-4, lost_prob=0.05, stale_prob=0.05)
    sim = Simulator("pinch", imu="lsm6dso", realism="realistic", seed=9, link=link)
    whole = sim.run(12.0)
    parts = SimResult.concatenate(list(sim.stream(chunk_samples=137, n_samples=len(whole))))
    for k in SimResult._ARRAYS:
        np.testing.assert_array_equal(getattr(whole, k), getattr(parts, k), err_msg=k)
    for s in sim.samples(n_samples=5):
        np.testing.assert_array_equal(s.accel, whole.accel[s.index])
        assert s.t == whole.t[s.index]


def test_link_faults():
    link = LinkModel(lost_prob=0.1, stale_prob=0.1, absent=(4,), sample_jitter_s=2e-4)
    r = simulate("grasp", duration_s=10.0, imu="bmi270", link=link, seed=2)
    assert 0.07 < r.lost.mean() < 0.13
    np.testing.assert_allclose(np.diff(r.t), 1 / 200)
    assert 1e-4 < np.std(r.truth_t - r.t) < 3e-4
    assert np.all(r.status[:, 4] == 0) and np.all(np.isnan(r.accel[:, 4]))
    stale = (r.status & STATUS_STALE) > 0
    stale[:, 4] = False
    assert 0.07 < stale[:, :4].mean() < 0.13
    k, i = np.nonzero(stale)
    k, i = k[k > 0], i[k > 0]
    np.testing.assert_array_equal(r.accel[k, i], r.accel[k - 1, i])


def test_bad_arguments():
    with pytest.raises(ValueError, match="preset"):
        simulate("juggle", duration_s=1)
    with pytest.raises(ValueError, match="imu"):
        simulate("still", duration_s=1, imu="mpu0000")
    with pytest.raises(ValueError, match="realism"):
        simulate("still", duration_s=1, realism="perfect")
    with pytest.raises(ValueError, match="still_s"):
        simulate("still", duration_s=1, still_s=0.5)


def test_long_session_is_fast():
    import time

    t0 = time.perf_counter()
    r = simulate("random", duration_s=60.0, realism="realistic")
    assert len(r) == 12000
    assert time.perf_counter() - t0 < 5.0


def test_truth_source_matches_stream():
    sim = Simulator("spread", imu="ideal", realism="realistic", seed=6)
    r = sim.run(3.0)
    src = sim.motion_source()
    for k in (0, 250, 599):
        a, g = src.sample(r.t[k])
        np.testing.assert_allclose(a, r.accel_true[k], atol=1e-9)
        np.testing.assert_allclose(g, r.gyro_true[k], atol=1e-9)
    a, g = src.sample_many(r.t[:10])
    assert a.shape == g.shape == (10, 6, 3)


def test_truth_source_lookahead_is_exact():
    sim = Simulator("typing", imu="ideal", seed=8)
    r = sim.run(4.0)
    src = sim.motion_source()
    for k in range(0, 800, 3):
        a, g = src.sample(r.t[k])
        np.testing.assert_allclose(a, r.accel_true[k], atol=1e-9)
        np.testing.assert_allclose(g, r.gyro_true[k], atol=1e-9)
    a, _ = src.sample(0.1234)  # off-grid still works
    assert a.shape == (6, 3)


def test_pinch_closes_thumb_and_index():
    r = simulate("pinch", duration_s=12.0, imu="ideal", realism="realistic", seed=0)
    d = np.linalg.norm(r.keypoints[:, 4] - r.keypoints[:, 8], axis=-1)
    assert d.min() < 0.025 and d.max() > 0.05


def test_interleaved_streams_are_independent():
    sim = Simulator("grasp", imu="bmi270", seed=3, link=LinkModel(stale_prob=0.05))
    a, b = sim.stream(500, 3000), sim.stream(700, 3000)
    pa, pb = [], []
    for x, y in itertools.zip_longest(a, b):
        pa += [x] if x is not None else []
        pb += [y] if y is not None else []
    ra, rb = SimResult.concatenate(pa), SimResult.concatenate(pb)
    np.testing.assert_array_equal(ra.gyro, rb.gyro)
    np.testing.assert_array_equal(ra.gyro, sim.run(15.0).gyro)


def test_presets_that_leave_the_coupling_prior():
    """hook: MCPs nearly straight while the fingers curl; press: DIPs bent back against a
    flexed PIP; manipulate: the MCP share of the curl varies both ways."""
    t = np.arange(1.5, 40.0, 0.01)
    got = {}
    for preset in ("hook", "press", "manipulate"):
        sim = Simulator(preset, seed=2)
        q = sim.glove.joints(t)
        u = q[:, 4::4] + q[:, 6::4]
        _, f3 = sim.true_hand.prior.evaluate(q[:, 0::4] + q[:, 2::4])
        curled = u > 1.0
        got[preset] = (q[:, 4::4][curled] / u[curled], (q[:, 7::4] - f3[:, 1:])[curled])
        assert np.all(within_limits(q)), preset
    share, _ = got["hook"]
    assert np.median(share) < 0.2  # the prior's share near u = 1.2 rad is ~0.4
    _, dip_off = got["press"]
    assert np.median(dip_off) < -0.2
    share, _ = got["manipulate"]
    assert share.std() > 0.08


def test_calibrated_profile_without_sensor_matrices_keeps_the_accel_diagonal():
    """`CalibrationResidual(matrices=False)`: what the wizard measures, no cross-axis terms,
    each accelerometer's true scale per axis (with the scale residual); the default keeps
    both sensitivity matrices (with the cross-axis residual)."""
    from dataclasses import replace

    from oolglove.sim.calibrated import CalibrationResidual, calibrated_profile

    true = simulate("still", 0.5, seed=2).true_profile
    assert all(m.accel_matrix is not None and m.gyro_matrix is not None for m in true.imus)
    exact = replace(CalibrationResidual.sensors_only(), accel_scale=0.0, matrices=False)
    plain = calibrated_profile(true, exact)
    for t, p in zip(true.imus, plain.imus, strict=True):
        assert p.accel_matrix is None and p.gyro_matrix is None
        np.testing.assert_allclose(p.accel_scale, np.diag(t.sensitivity()[0]), atol=1e-12)
    full = calibrated_profile(true, CalibrationResidual.sensors_only())
    assert all(m.accel_matrix is not None and m.gyro_matrix is not None for m in full.imus)
