"""The split filter on the simulator's scenarios (tools/bench_tracker.py, shortened), with the
settings recommended for it (docs/tracker.md): where the simulated hand follows the model's
own coupling it stays near the prior; on a spread with straight fingers it does not push
them into a wrong split (the failure of the deviation in radians: 7.3 mm fingertip)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

from oolglove import HandTracker
from oolglove.solver.split import SplitParams
from oolglove.tracker import TrackerParams

_PATH = Path(__file__).resolve().parents[1] / "tools" / "bench_tracker.py"
_spec = importlib.util.spec_from_file_location("bench_tracker", _PATH)
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)

#: The settings recommended for the filter (docs/tracker.md, "The split filter").
RECOMMENDED = SplitParams(method="filter", jerk=3e4, rate_tau=0.15, offset_rw=0.0167,
                          accel_sd=0.15)  # fmt: skip


def _errors(preset: str, realism: str, split: SplitParams | None):
    r, profile = bench.session(preset, realism, 15.0, 2, "bmi270")
    params = TrackerParams(split=split) if split else TrackerParams(estimate_split=False)
    kp = HandTracker(profile, params).process(r.t, r.accel, r.gyro)
    return bench.keypoint_errors(kp, r.keypoints)  # (mean, tip) mm


def test_the_filter_stays_near_an_exact_prior():
    prior_mean, _ = _errors("flex_extend", "follow_model", None)
    mean, _ = _errors("flex_extend", "follow_model", RECOMMENDED)
    assert prior_mean < 0.5  # the scenario: the prior is right
    assert mean < 1.3, mean  # 1.04 measured; the random-walk offset gave 1.6, radians 2.4


def test_straight_fingers_keep_a_sensible_split_in_a_spread():
    _, prior_tip = _errors("spread", "realistic", None)
    _, tip = _errors("spread", "realistic", RECOMMENDED)
    assert tip < prior_tip + 1.0, (tip, prior_tip)  # 2.42 against 1.98 measured
