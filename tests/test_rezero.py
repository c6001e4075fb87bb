"""Quick re-zero (calibration.rezero, oolglove rezero): one flat still pose re-aligns drifted
gyro biases and mount tilts; a hand that is not flat or not still is refused; the CLI
rewrites the profile atomically (with a .bak) from a real in-process glove stream."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from calibration import CalibrationError
from calibration.rezero import rezero, rezero_tracker
from calibration.simsession import simulate_session
from oolglove import CalibrationProfile, HandTracker, rotations
from oolglove.cli.main import main
from oolglove.profile_store import ProfileStore

DEG = np.pi / 180


@pytest.fixture(scope="module")
def session():
    return simulate_session(5, faces=False)


def _drifted(true: CalibrationProfile, tilt_deg=6.0, bias_dps=1.0, seed=0) -> CalibrationProfile:
    rng = np.random.default_rng(seed)
    imus = []
    for m in true.imus:
        axis = np.array([*rng.normal(size=2), 0.0])
        tilt = rotations.from_rotvec(axis / np.linalg.norm(axis) * tilt_deg * DEG)
        q = rotations.multiply(tilt, np.array(m.q_segment_sensor))
        b = np.array(m.gyro_bias) + bias_dps * DEG * rng.choice([-1, 1], 3)
        imus.append(replace(m, q_segment_sensor=tuple(q), gyro_bias=tuple(b)))
    return replace(true, imus=tuple(imus))


def _angle_deg(a, b) -> float:
    return float(np.degrees(rotations.angle_between(np.array(a), np.array(b))))


def test_one_flat_second_recovers_drifted_biases_and_tilts(session):
    s, res = session
    true = res.true_profile
    flat = s.pose("flat")
    sl = slice(0, 200)  # one second at 200 Hz
    out = rezero(_drifted(true), flat.t[sl], flat.accel[sl], flat.gyro[sl])
    assert out.quality.passed and out.profile is not None
    assert out.tilt_deg.max() > 5.0  # the drift it removed
    for e, t in zip(out.profile.imus, true.imus, strict=True):
        assert _angle_deg(e.q_segment_sensor, t.q_segment_sensor) < 0.1
        assert np.abs(np.subtract(e.gyro_bias, t.gyro_bias)).max() < 0.03 * DEG
    assert out.profile.geometry == true.geometry
    assert out.profile.quality["rezero.tilt_max_deg"] == pytest.approx(out.tilt_deg.max(), 1e-5)


def test_rezero_tracker_tracks_better_than_the_drifted_profile(session):
    s, res = session
    drifted = _drifted(res.true_profile, tilt_deg=8.0)
    flat = s.pose("flat")
    tracker, out = rezero_tracker(HandTracker(drifted), flat.t, flat.accel, flat.gyro)
    assert out.quality.passed and tracker.profile is out.profile
    vert = s.pose("vertical")
    t = np.concatenate([flat.t, vert.t])
    a = np.concatenate([flat.accel, vert.accel])
    g = np.concatenate([flat.gyro, vert.gyro])
    truth = np.concatenate([res.keypoints[np.isin(res.t, flat.t)],
                            res.keypoints[np.isin(res.t, vert.t)]])  # fmt: skip

    def rms(tr):
        kp = tr.process(t, a, g)
        return float(np.sqrt(((kp - truth) ** 2).sum(-1).mean()))

    assert rms(tracker) < rms(HandTracker(drifted))


def test_a_hand_that_is_not_flat_is_refused(session):
    s, res = session
    vert = s.pose("vertical")  # still, but turned 90 degrees
    out = rezero(res.true_profile, vert.t, vert.accel, vert.gyro)
    assert out.profile is None and not out.quality.passed
    assert "not flat" in out.quality.reason


def test_a_hand_that_moves_is_refused():
    s, res = simulate_session(6, faces=False, wobble={"flat": 0.05})
    flat = s.pose("flat")
    out = rezero(res.true_profile, flat.t, flat.accel, flat.gyro)
    assert out.profile is None and "still" in out.quality.reason


def test_bad_input_is_a_clear_error(session):
    _, res = session
    with pytest.raises(CalibrationError, match="expected shape"):
        rezero(res.true_profile, np.arange(10.0), np.zeros((10, 5, 3)), np.zeros((10, 6, 3)))
    with pytest.raises(CalibrationError, match="CalibrationProfile"):
        rezero("alice", np.arange(10.0), np.zeros((10, 6, 3)), np.zeros((10, 6, 3)))


@pytest.mark.parametrize(
    "faults",
    ["", "&clock_jump=0.7", "&duplicate=0.05&reorder=0.05"],
    ids=["clean", "reboot-mid-window", "duplicated-and-reordered"],
)
def test_the_cli_rezeroes_a_stored_profile_from_a_glove(tmp_path, capsys, faults):
    store = ProfileStore(tmp_path)
    nominal = CalibrationProfile.default("right")
    store.save(_drifted(nominal, tilt_deg=5.0, bias_dps=2.0), "kim")
    # the glove: the simulator's still hand (error-free sensors, nominal mounts), in-process;
    # a reboot 0.7 s in restarts the device clock inside the first still window
    url = "sim://right?motion=still&seed=2" + faults
    code = main(["rezero", url, "--person", "kim", "--dir", str(tmp_path), "--jsonl"])
    out = capsys.readouterr().out.splitlines()
    assert code == 0, out
    event = json.loads(out[-1])
    assert event["event"] == "saved" and max(event["tilt_deg"]) > 4.0
    fixed = store.load("kim", "right")
    for e, n in zip(fixed.imus, nominal.imus, strict=True):
        assert _angle_deg(e.q_segment_sensor, n.q_segment_sensor) < 0.5
        assert np.abs(e.gyro_bias).max() < 0.05 * DEG
    assert store.backup_path(store.path_for("kim", "right")).is_file()


def test_the_cli_says_what_is_wrong(tmp_path, capsys):
    code = main(["rezero", "sim://right?motion=still", "--person", "nobody", "--dir",
                 str(tmp_path), "--timeout", "3"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "no profile of 'nobody'" in err and "Traceback" not in err
