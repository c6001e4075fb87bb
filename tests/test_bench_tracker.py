"""The tracker benchmark's pieces run and report sane numbers (correctness, not timings)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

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


def test_accuracy_rows_small():
    rows = bench.accuracy_rows(3.0, seed=1, imu="bmi270", presets=("flex_extend",))
    assert [(r[0], r[1]) for r in rows] == [("follow_model", "flex_extend"),
                                            ("realistic", "flex_extend")]  # fmt: skip
    for _, _, *errs in rows:
        assert len(errs) == len(bench.VARIANTS)
        assert all(0.0 < mean < 20.0 and 0.0 < tip < 30.0 for mean, tip in errs)


def test_speed_small():
    s = bench.speed(200, seed=1, imu="bmi270")
    assert s["frames"] == 200
    assert s["update_p50_ms"] > 0 and s["process_fps"] > 0 and s["vqf_batch_fps"] > 0
    assert s["fixed_update_p99_ms"] > 0 and s["fixed_process_fps"] > 0
