"""The emulator's calibration autopilot: its random true profiles stay within the issue's
distribution and are valid profiles, its script starts when the device streams, faults and
options are checked, and ``oolglove emulate --autopilot`` says what it is."""

from __future__ import annotations

import json

import numpy as np
import pytest

from oolglove import CalibrationProfile, rotations
from oolglove.cli.main import main
from oolglove.emulator.autopilot import Autopilot, draw_true_profile, parse_faults, script
from oolglove.emulator.core import DeviceConfig, DeviceCore
from oolglove.emulator.options import make_motion

DEG = np.pi / 180


def _same(a: CalibrationProfile, b: CalibrationProfile) -> bool:
    """Equal but for the creation time (two draws may straddle a second)."""
    da, db = a.to_dict(), b.to_dict()
    da.pop("created")
    db.pop("created")
    return da == db


@pytest.mark.parametrize("side", ["right", "left"])
def test_true_profiles_stay_within_the_distribution(side):
    nominal = CalibrationProfile.default(side)
    for seed in range(20):
        p = draw_true_profile(seed, side)
        assert (
            CalibrationProfile.from_dict(json.loads(p.to_json())) == p
        )  # a valid profile, round trip
        for m, n in zip(p.imus, nominal.imus, strict=True):
            off = rotations.angle_between(
                np.array(m.q_segment_sensor), np.array(n.q_segment_sensor)
            )
            assert off <= 20.0 * DEG + 1e-9
            assert np.abs(m.gyro_bias).max() <= 3.0 * DEG
            assert m.accel_matrix is not None and m.gyro_matrix is not None
        for chain, bones in p.geometry.bone_lengths.items():
            ratio = np.array(bones) / np.array(nominal.geometry.bone_lengths[chain])
            assert np.all((ratio > 0.84) & (ratio < 1.16)), (seed, chain)
    assert not _same(draw_true_profile(1), draw_true_profile(2))
    assert _same(draw_true_profile(3), draw_true_profile(3))


def test_the_script_starts_when_the_device_streams():
    pilot = Autopilot(0, timing="fast")
    core = DeviceCore(DeviceConfig(), motion=pilot)
    core.poll(0.0)  # power-up warms the motion source up at t = 0..
    a_warm, _ = pilot.sample(0.01)
    a_stream, _ = pilot.sample(3.0)  # the stream starts seconds later: the script restarts
    a_next, _ = pilot.sample(3.005)
    # the script begins in the rest pose (tilted 30 deg): same reading right after a restart
    np.testing.assert_allclose(a_stream[0], a_warm[0], atol=0.2)
    np.testing.assert_allclose(a_next[0], a_warm[0], atol=0.2)


def test_faults_are_parsed_and_checked():
    assert parse_faults("wobble:flat, skip:vertical") == (("wobble", "flat"), ("skip", "vertical"))
    assert parse_faults(None) == ()
    for bad in ("jump:flat", "wobble:fist", "wobble:flex", "skip:flat"):
        with pytest.raises(ValueError, match="autopilot fault"):
            parse_faults(bad)
    names = [s.name for s in script(faults=parse_faults("skip:vertical"))]
    assert names.count("vertical") == 2 and "skip-lift" in names


def test_make_motion_knows_the_autopilot():
    pilot = make_motion("autopilot", "left", 100, seed=4, timing="fast")
    assert isinstance(pilot, Autopilot) and pilot.side == "left" and pilot.rate_hz == 100


def test_emulate_autopilot_options_need_autopilot(capsys):
    assert main(["emulate", "--fast"]) == 2
    assert "need --autopilot" in capsys.readouterr().err
    assert main(["emulate", "--autopilot", "--autopilot-faults", "nope:flat"]) == 2
    assert "autopilot fault 'nope:flat'" in capsys.readouterr().err


def test_emulate_autopilot_prints_the_hand_and_writes_the_truth(tmp_path, capsys):
    truth = tmp_path / "truth.json"
    argv = ["emulate", "--autopilot", "--seed", "9", "--duration", "0.2"]
    assert main([*argv, "--autopilot-truth", str(truth)]) == 0
    out = capsys.readouterr().out
    assert "autopilot: a random right hand (seed 9), hand length" in out
    palm = round(Autopilot(9).palm_length_mm())
    assert f"palm length {palm} mm;" in out and 60 <= palm <= 140  # what a ruler would read
    assert _same(CalibrationProfile.load(truth), draw_true_profile(9))
    assert main([*argv, "--autopilot-truth", str(truth)]) == 2
    assert "exists" in capsys.readouterr().err  # never overwritten


@pytest.mark.parametrize("timing", ["normal", "fast"])
def test_the_flex_step_curls_then_spreads_within_the_take(timing):
    pilot = Autopilot(2, timing=timing)
    k = next(i for i, s in enumerate(pilot.steps) if s.name == "flex")
    step, start = pilot.steps[k], pilot.timeline.hold_start[k]
    (fa, fd), (sa, sd) = step.flex, step.spread
    assert fa + fd < sa  # the curls end before the spread starts
    t = start + np.linspace(fa, sa + sd, 400)
    q = pilot.truth(t).joint_angles  # (N, 20): per chain flex0, abd, flex1, flex2
    curl, spread = t < start + fa + fd, t > start + sa
    flexion = np.abs(np.concatenate([q[:, 0::4], q[:, 2::4], q[:, 3::4]], 1))
    abduction = np.abs(q[:, 1::4])
    assert abduction[curl].max() < 1e-6 and flexion[curl].max() > 0.5
    assert flexion[spread].max() < 1e-6
    assert abduction[spread, 0].max() > 0.5 and (abduction[spread].max(0) > 0.1).all()


def test_the_palm_length_is_the_middle_knuckle_and_leaves_a_finger():
    from calibration import HandMeasurements, estimate_geometry

    for seed in range(5):
        pilot = Autopilot(seed)
        length, breadth = pilot.measurements_mm()
        palm = pilot.palm_length_mm()
        g = pilot.true_profile.geometry
        assert palm == pytest.approx(g.mcp_positions["middle"][0] * 1e3)
        assert length - palm == pytest.approx(sum(g.bone_lengths["middle"]) * 1e3)
        # what a person types in passes the geometry's checks
        m = HandMeasurements(length / 1e3, breadth / 1e3, palm_length=palm / 1e3)
        assert estimate_geometry(m).quality.passed
