"""The tracker benchmark measures what it says (correctness, never timings): its error metric
is the RMS it documents, its accuracy rows are what the tracker gives on the same sessions,
and its speed figures time the same work in update and process."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from oolglove import HandTracker
from oolglove.hand import HandKinematics
from oolglove.hand.names import FINGERTIP_KEYPOINTS

_PATH = Path(__file__).resolve().parents[1] / "tools" / "bench_tracker.py"
_spec = importlib.util.spec_from_file_location("bench_tracker", _PATH)
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)


def test_keypoint_errors_metric():
    truth = np.zeros((10, 21, 3))
    est = truth.copy()
    est[..., 0] = 0.002  # 2 mm everywhere
    mean, tip = bench.keypoint_errors(est, truth)
    assert np.isclose(mean, 2.0) and np.isclose(tip, 2.0)


def test_keypoint_errors_are_rms_over_frames_then_mean_over_keypoints():
    truth = np.zeros((4, 21, 3))
    est = truth.copy()
    est[0::2, list(FINGERTIP_KEYPOINTS), 1] = 0.003  # tips only: 3 mm, 4 mm, 3 mm, 4 mm
    est[1::2, list(FINGERTIP_KEYPOINTS), 1] = 0.004
    mean, tip = bench.keypoint_errors(est, truth)
    rms = np.sqrt((9.0 + 16.0) / 2.0)  # RMS over frames, not the mean 3.5
    assert tip == pytest.approx(rms)
    assert mean == pytest.approx(rms * 5 / 21)  # 16 keypoints without error
    # the window picks frames: the even ones alone have 3 mm tips
    assert bench.keypoint_errors(est, truth, slice(0, None, 2)) == pytest.approx(
        (3.0 * 5 / 21, 3.0)
    )


def test_accuracy_rows_are_the_trackers_errors_on_the_same_sessions():
    seed, imu, preset = 1, "bmi270", "flex_extend"
    rows = bench.accuracy_rows(3.0, seed=seed, imu=imu, presets=(preset,))
    assert [(r[0], r[1]) for r in rows] == [("follow_model", preset), ("realistic", preset)]
    for realism, _, *errs in rows:
        assert len(errs) == len(bench.VARIANTS)
        r, profile = bench.session(preset, realism, 3.0, seed, imu)
        assert len(r.t) == 600  # 3 s at 200 Hz
        # follow_model: the profile has the true geometry; realistic: a calibration's estimate
        assert (profile.geometry == r.true_profile.geometry) == (realism == "follow_model")
        for (mean, tip), (name, params) in zip(errs, bench.VARIANTS.items(), strict=True):
            kp = HandTracker(profile, params).process(r.t, r.accel, r.gyro)
            err = np.linalg.norm(kp - r.keypoints, axis=-1)
            rms = np.sqrt((err**2).mean(0)) * 1e3
            assert mean == pytest.approx(rms.mean(), rel=1e-12), (realism, name)
            assert tip == pytest.approx(rms[list(FINGERTIP_KEYPOINTS)].mean(), rel=1e-12)
            assert 0.0 < mean < 20.0 and 0.0 < tip < 30.0, (realism, name, mean, tip)


def test_speed_reports_every_field_and_times_the_same_work():
    s = bench.speed(200, seed=1, imu="bmi270")
    fields = {"frames", "vqf_batch_fps"} | {
        key + f
        for key in ("", "fixed_")
        for f in ("process_fps", "update_p50_ms", "update_p99_ms", "update_process_diff_m")
    }
    assert set(s) == fields
    assert s["frames"] == 200
    # process == N updates on the benchmarked frames, with and without the split estimator
    assert s["update_process_diff_m"] < 1e-9
    assert s["fixed_update_process_diff_m"] < 1e-9
    for key in ("", "fixed_"):
        assert np.isfinite(s[key + "process_fps"]) and s[key + "process_fps"] > 0
        assert 0 < s[key + "update_p50_ms"] <= s[key + "update_p99_ms"]
    assert np.isfinite(s["vqf_batch_fps"]) and s["vqf_batch_fps"] > 0


_RM_PATH = Path(__file__).resolve().parents[1] / "tools" / "bench_realmotion.py"
_rm_spec = importlib.util.spec_from_file_location("bench_realmotion", _RM_PATH)
realmotion = importlib.util.module_from_spec(_rm_spec)
_rm_spec.loader.exec_module(realmotion)


def _curled(n: int, seed: int) -> np.ndarray:
    """Joint angles (n, 20) rad of a hand curling, within the limits."""
    from oolglove.hand.limits import clip_to_limits

    rng = np.random.default_rng(seed)
    s = np.sin(np.linspace(0.0, 6.0, n))[:, None]
    q = np.tile([0.5, 0.1, 0.4, 0.5], 5) * (0.6 + 0.4 * s) + 0.05 * rng.standard_normal((n, 20))
    return clip_to_limits(q)


def test_pinch_attribution_replaces_only_its_group():
    from oolglove import CalibrationProfile

    kin = HandKinematics.from_profile(CalibrationProfile.default("right"))
    q_true = _curled(50, 0)
    assert all(v == 0.0 for v in realmotion.pinch_attribution(kin, q_true, q_true).values())
    q = q_true.copy()
    q[:, 7] += 0.3  # index DIP wrong only
    att = realmotion.pinch_attribution(kin, q, q_true)
    assert att["as is"] > 1.0  # mm
    assert att["index DIP"] == att["index unseen"] == att["both unseen"] == 0.0
    assert att["thumb IP"] == att["thumb split"] == att["as is"]
    # the metric is the RMS of the tip-distance error, in mm
    kp, kp_true = kin.keypoints(q), kin.keypoints(q_true)
    d = np.linalg.norm(kp[:, 4] - kp[:, 8], axis=-1) - np.linalg.norm(
        kp_true[:, 4] - kp_true[:, 8], axis=-1
    )
    assert att["as is"] == pytest.approx(np.sqrt(np.mean(d**2)) * 1e3)


def test_geometry_correction_keeps_the_seen_angles_and_learns_its_training_data():
    from oolglove import CalibrationProfile
    from oolglove.hand.coupling import fit_prior

    kin = HandKinematics.from_profile(CalibrationProfile.default("right"))
    train = [_curled(400, 1), _curled(400, 2)]
    prior = fit_prior(train)
    apply = realmotion.geometry_correction([kin, kin], train, prior)
    q = train[0].copy()
    u = q.reshape(-1, 5, 4)[..., 0] + q.reshape(-1, 5, 4)[..., 2]
    f1, f3 = prior.evaluate(u)
    qp = q.copy()
    for c in range(5):
        qp[:, 4 * c], qp[:, 4 * c + 2], qp[:, 4 * c + 3] = f1[:, c], u[:, c] - f1[:, c], f3[:, c]
    qp = realmotion.clip_to_limits(qp)
    qc = apply(kin, qp)
    assert not np.allclose(qc[:, [0, 3, 4, 7]], qp[:, [0, 3, 4, 7]])  # thumb, index changed
    seen = [1, 5, *range(8, 20)]  # abductions and the other chains are untouched
    assert np.array_equal(qc[:, seen], qp[:, seen])
    sums = qc[:, [0, 4]] + qc[:, [2, 6]]
    assert np.allclose(sums, qp[:, [0, 4]] + qp[:, [2, 6]], atol=1e-9)  # the sum kept
    # on its own training data it is closer to the truth than the prior alone
    err = lambda a: np.sqrt(np.mean((a[:, [0, 3, 4, 7]] - q[:, [0, 3, 4, 7]]) ** 2))  # noqa: E731
    assert err(qc) < err(qp)


def test_split_options_set_ours_and_reject_bad_fields():
    from oolglove.solver.split import SplitParams

    sp = bench.split_params("filter", "accel_sd=0.3, jerk=1e5,window=50")
    assert sp == SplitParams(method="filter", accel_sd=0.3, jerk=1e5, window=50)
    assert bench.split_params("window") == SplitParams(method="window")
    assert bench.split_params("filter") == SplitParams()  # the default
    trackers = bench.variants(sp)
    assert trackers["ours"].split == sp
    assert trackers["fixed split"] == bench.VARIANTS["fixed split"]
    for bad, match in (("foo=1", "foo"), ("jerk", "jerk"), ("jerk=x", "jerk"),
                       ("jerk=0", "jerk"), ("method=filter", "method")):  # fmt: skip
        with pytest.raises(ValueError, match=match):
            bench.split_params("filter", bad)
    # the real-motion bench's "split filter" variant takes the same settings
    assert realmotion.split_params("filter", "tau=1", "--filter-set").tau == 1.0
    with pytest.raises(ValueError, match="--filter-set"):
        realmotion.split_params("filter", "bogus=1", "--filter-set")
