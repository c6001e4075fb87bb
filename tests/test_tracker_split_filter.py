"""The lever-arm split filter (the default) (`oolglove.solver.split_filter`): one frame at a time
equals a batch (missing modules, gaps), joint limits hold, it finds a split the prior gets
wrong on a simulated hook grasp, and its settings are checked."""

from __future__ import annotations

import numpy as np
import pytest

from oolglove import HandTracker
from oolglove.hand.limits import within_limits
from oolglove.sim import Simulator
from oolglove.solver.split import SplitParams
from oolglove.tracker import TrackerParams

FILTER = TrackerParams(split=SplitParams(method="filter"))


def _session(preset: str, seconds: float, seed: int = 3):
    sim = Simulator(preset=preset, hand_motion="free", imu="bmi270", seed=seed)
    return sim.run(seconds)


def test_update_equals_process_with_gaps_and_missing_modules():
    r = _session("manipulate", 6.0)
    t, accel, gyro = r.t.copy(), r.accel.copy(), r.gyro.copy()
    present = np.ones(accel.shape[:2], bool)
    present[500:540, 2] = False  # the index module drops out
    present[800:805, 4] = False
    keep = np.ones(t.size, bool)
    keep[650:670] = False  # a 0.1 s gap in the stream
    t, accel, gyro, present = t[keep], accel[keep], gyro[keep], present[keep]
    batch = HandTracker(r.true_profile, FILTER).process_states(t, accel, gyro, present)
    one = HandTracker(r.true_profile, FILTER)
    q = np.array([one.update(t[i], accel[i], gyro[i], present[i]).joint_angles
                  for i in range(t.size)])  # fmt: skip
    assert np.abs(q - batch["joint_angles"]).max() < 1e-9
    assert np.all(within_limits(q))
    assert np.all(np.isfinite(q))


def test_the_filter_finds_a_split_the_prior_gets_wrong():
    r = _session("hook", 20.0)
    keep = r.t > 2.0
    q_true = r.joint_angles[keep]
    err = {}
    for name, params in (("prior", TrackerParams(estimate_split=False)), ("filter", FILTER)):
        q = HandTracker(r.true_profile, params).process_states(r.t, r.accel, r.gyro)
        q = q["joint_angles"][keep]
        mcp = [4, 8, 12, 16]  # the fingers' first flexions
        err[name] = np.degrees(np.sqrt(np.mean((q[:, mcp] - q_true[:, mcp]) ** 2)))
    assert err["filter"] < 0.7 * err["prior"], err


@pytest.mark.parametrize(
    "bad", [{"method": "kalman"}, {"jerk": 0.0}, {"tau": -1.0}, {"accel_sd": float("nan")}]
)
def test_bad_settings_are_clear_errors(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        SplitParams(**bad)


def test_tilt_states_absorb_uncalibrated_cross_axis_errors():
    """A profile without the sensors' sensitivity matrices (what the wizard gives: no
    cross-axis calibration) leaves the fusion orientation errors that follow the motion;
    their gravity leak is a tilt of the chain bone, which the filter's tilt states take up
    instead of the share (measured, this session: 1.83 -> 1.50 mm; with the matrices both
    about 1.0)."""
    from oolglove.sim.calibrated import CalibrationResidual, calibrated_profile
    from oolglove.sim.simulator import simulate

    r = simulate("grasp", 20.0, realism="realistic", seed=4, imu="bmi270")
    # the true profile, less its matrices (each accelerometer's true scale per axis kept)
    exact = CalibrationResidual(
        accel_bias=0.0, gyro_bias=0.0, accel_scale=0.0, cross_axis=0.0,
        bone_length=0.0, position=0.0, mount_deg=0.0, matrices=False,
    )  # fmt: skip
    plain = calibrated_profile(r.true_profile, exact)

    def rms_mm(tilt_sd):
        params = TrackerParams(split=SplitParams(tilt_sd=tilt_sd))
        kp = HandTracker(plain, params).process(r.t, r.accel, r.gyro)
        return np.sqrt((np.linalg.norm(kp - r.keypoints, axis=-1) ** 2).mean(0)).mean() * 1e3

    with_tilt, without = rms_mm(SplitParams().tilt_sd), rms_mm(0.0)
    assert SplitParams().tilt_sd > 0
    assert with_tilt < without - 0.2, (with_tilt, without)


def test_tilt_settings_are_checked():
    with pytest.raises(ValueError, match="tilt_sd"):
        SplitParams(tilt_sd=-0.01)
    with pytest.raises(ValueError, match="tilt_tau"):
        SplitParams(tilt_tau=0.0)
