"""calibration.turns: the gyro matrices from the turns between still poses recover the
simulator's true matrices, ideal sensors give the identity, a turn in which a module moved
on the hand is left out and named, too few turns leave the matrix at the identity, bad input
is refused naming it; the wizard keeps its turns (turn_1..turn_5) in the session."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest

from calibration import CalibrationError, HandMeasurements, PoseSegment
from calibration.accel import estimate_accel
from calibration.poses import FAST, SCRIPT
from calibration.simsession import simulate_session
from calibration.still import estimate_gyro_bias
from calibration.turns import TurnParams, estimate_gyro_matrices
from calibration.wizard import TURN_LEAD_S, Wizard
from oolglove import rotations
from oolglove.emulator.autopilot import Autopilot, parse_faults
from oolglove.sim.imu import IMU_PRESETS

RATE = 200.0
#: BMI270 noise, gyro scale and cross-axis errors of 1 % (2.5x and 1.4x the preset's, so the
#: matrix is clearly off the identity), an accelerometer without scale or cross-axis errors
#: (its frame is then the sensor frame the true gyro matrix is written in: with them, the
#: gyro matrix is found in the corrected accelerometer's frame, a rotation of ~0.3 % off).
SPEC = replace(IMU_PRESETS["bmi270"], name="test", accel_scale_sd=0.0, accel_cross_axis_sd=0.0,
               gyro_scale_sd=0.01, gyro_cross_axis_sd=0.01)  # fmt: skip


def _inputs(session):
    bias = estimate_gyro_bias(session.pose("flat"))
    fits, _ = estimate_accel(session.poses("face"))
    return session.poses("turn"), bias, fits


@pytest.fixture(scope="module")
def sim():
    return simulate_session(3, imu=SPEC)


def _true(res) -> np.ndarray:
    return np.array([m.gyro_matrix for m in res.true_profile.imus])


def test_the_turns_recover_the_true_gyro_matrices(sim):
    session, res = sim
    turns, bias, fits = _inputs(session)
    assert [t.name for t in turns] == [f"turn_{k}" for k in range(1, 13)]
    est = estimate_gyro_matrices(turns, bias, fits)
    true = _true(res)
    assert np.abs(true - np.eye(3)).max() > 0.02  # the identity is far off
    for e, mt in zip(est, true, strict=True):
        assert e.ran and e.quality.passed, e.quality.line()
        assert e.quality.figures["turns"] == 12 and not e.left_out
        err = np.abs(e.matrix - mt)
        # every term within its posterior 3 sigma, and the terms the turns observe well
        # (posterior sd under 0.3 %, 6-7 of 9 here) within 0.25 %
        assert np.all(err < 3 * e.std_error), (err, e.std_error)
        assert err[e.std_error < 0.003].max() < 0.0025
        assert np.sum(e.std_error < 0.003) >= 5
        q = e.quality.figures
        assert q["rms_after_deg"] < 0.2 < q["rms_before_deg"]
        assert e.profile_matrix is not None and np.allclose(e.profile_matrix, e.matrix)
    before = np.sqrt(np.mean((true - np.eye(3)) ** 2))
    after = np.sqrt(np.mean((true - np.array([e.matrix for e in est])) ** 2))
    assert after < 0.25 * before


def test_ideal_sensors_give_the_identity():
    session, _ = simulate_session(1, imu="ideal", faces=True)
    est = estimate_gyro_matrices(*_inputs(session))
    for e in est:
        assert e.ran and e.quality.passed
        assert np.abs(e.matrix - np.eye(3)).max() < 1e-6
        assert e.quality.figures["rms_after_deg"] < 1e-3


def _slipped(seg: PoseSegment, module: int, deg: float) -> PoseSegment:
    """The segment with ``module`` slipped on the hand by ``deg`` about a fixed axis halfway
    through (its frame turned without the gyro seeing it)."""
    q = rotations.from_axis_angle(np.array([0.6, 0.0, 0.8]), np.radians(deg))
    late = seg.t >= seg.t[len(seg) // 2]
    acc, gyr = seg.accel.copy(), seg.gyro.copy()
    acc[late, module] = rotations.rotate(q, acc[late, module])
    gyr[late, module] = rotations.rotate(q, gyr[late, module])
    return PoseSegment(seg.name, seg.t, acc, gyr)


def test_a_turn_in_which_a_module_moved_is_left_out_and_named(sim):
    session, res = sim
    turns, bias, fits = _inputs(session)
    turns[2] = _slipped(turns[2], 4, 4.0)
    est = estimate_gyro_matrices(turns, bias, fits)
    ring = est[4]
    assert list(ring.left_out) == ["turn_3"] and "inconsistent" in ring.left_out["turn_3"]
    assert "turn_3" not in ring.turns_used and ring.quality.figures["turns"] == 11
    assert ring.quality.passed and "left out turn_3" in ring.quality.reason
    assert np.all(np.abs(ring.matrix - _true(res)[4]) < 3 * ring.std_error)
    for i, e in enumerate(est):
        if i != 4:
            assert not e.left_out and e.quality.figures["turns"] == 12


def test_too_few_turns_leave_the_matrix_at_the_identity(sim):
    session, _ = sim
    turns, bias, fits = _inputs(session)
    flat = session.pose("flat")  # a still pose as a "turn": it turns by nothing
    still = PoseSegment("turn_9", flat.t, flat.accel, flat.gyro)
    est = estimate_gyro_matrices([*turns[:2], still], bias, fits)
    for e in est:
        assert not e.ran and e.quality.passed and e.profile_matrix is None
        assert e.quality.reason.startswith("not run: 2 usable turn(s) of 3")
        assert "turn_9" in e.left_out and "turned only" in e.left_out["turn_9"]
        assert np.array_equal(e.matrix, np.eye(3))
    assert all(not e.ran for e in estimate_gyro_matrices([], bias, fits))
    # with fewer needed it runs
    two = estimate_gyro_matrices(turns[:2], bias, fits, TurnParams(min_turns=2))
    assert all(e.ran for e in two)


def test_bad_input_is_refused_naming_it(sim):
    session, _ = sim
    turns, bias, fits = _inputs(session)
    with pytest.raises(CalibrationError, match=r"gyro_bias: expected shape \(6, 3\)"):
        estimate_gyro_matrices(turns, np.zeros((5, 3)), fits)
    with pytest.raises(CalibrationError, match="gyro_bias: contains NaN"):
        estimate_gyro_matrices(turns, np.full((6, 3), np.nan), fits)
    with pytest.raises(CalibrationError, match="rad/s"):
        estimate_gyro_matrices(turns, np.full((6, 3), 2.0), fits)
    with pytest.raises(CalibrationError, match=r"turns\[1\]: expected a PoseSegment"):
        estimate_gyro_matrices([turns[0], "turn_2"], bias, fits)
    with pytest.raises(CalibrationError, match="one segment"):
        estimate_gyro_matrices(turns[0], bias, fits)
    with pytest.raises(CalibrationError, match="names must be unique"):
        estimate_gyro_matrices([turns[0], turns[0], turns[1]], bias, fits)
    with pytest.raises(CalibrationError, match="accel_fits: expected 6"):
        estimate_gyro_matrices(turns, bias, fits[:5])
    bad = [replace(f, bias=np.full(3, np.nan)) if i == 2 else f for i, f in enumerate(fits)]
    with pytest.raises(CalibrationError, match=r"accel_fits\[2\]"):
        estimate_gyro_matrices(turns, bias, bad)
    t = turns[0]
    gyro = t.gyro.copy()
    gyro[5, 1, 2] = np.nan
    with pytest.raises(CalibrationError, match=r"turn_1\.gyro: contains NaN"):
        PoseSegment("turn_1", t.t, t.accel, gyro)
    with pytest.raises(CalibrationError, match=r"turn_1\.accel: expected shape"):
        PoseSegment("turn_1", t.t, t.accel[:, :5], t.gyro)


def test_turn_names_are_accepted_like_faces(sim):
    t = sim[0].poses("turn")[0]
    assert PoseSegment("turn", t.t, t.accel, t.gyro).kind == "turn"
    assert PoseSegment("turn_12", t.t, t.accel, t.gyro).kind == "turn"
    for bad in ("turn_x", "turns", "turn_"):
        with pytest.raises(CalibrationError, match="face and turn may be"):
            PoseSegment(bad, t.t, t.accel, t.gyro)
    assert sim[0].pose("turn").name == "turn_12"


def test_the_estimate_is_fast(sim):
    session, _ = sim
    turns, bias, fits = _inputs(session)
    five = turns[:5]
    best = np.inf
    for _ in range(2):
        c = time.perf_counter()
        estimate_gyro_matrices(five, bias, fits)
        best = min(best, time.perf_counter() - c)
    assert best < 1.0  # typically 0.1-0.2 s for 6 modules x 5 turns of ~3 s at 200 Hz


def _run(seed: int, faults: str = ""):
    pilot = Autopilot(seed, timing="fast", faults=parse_faults(faults))
    length, breadth = pilot.measurements_mm()
    wz = Wizard("right", HandMeasurements(length / 1e3, breadth / 1e3), FAST)
    for k in range(int(60 * RATE)):
        wz.feed(k / RATE, *pilot.sample(k / RATE))
        if wz.finished:
            break
    assert wz.result.status == "ok", wz.result.reason
    return wz, pilot


def _accepted_take(wz, pose):
    return [k for k in wz.takes if k.pose == pose and k.accepted][-1]


def test_the_wizard_keeps_the_turns_between_its_takes():
    wz, pilot = _run(2)
    session = wz.result.session
    turns = session.poses("turn")
    assert [t.name for t in turns] == [f"turn_{k}" for k in range(1, 6)]
    names = [p.name for p in SCRIPT]
    for k, turn in enumerate(turns, start=1):
        before, after = _accepted_take(wz, names[k - 1]), _accepted_take(wz, names[k])
        # from the previous still take's last TURN_LEAD_S s to just before the new take
        assert abs(turn.t[0] - (before.t1 - TURN_LEAD_S)) < 1.5 / RATE
        assert 0 < after.t0 - turn.t[-1] < 1.5 / RATE
        assert np.all(np.diff(turn.t) > 0) and turn.rate_hz == pytest.approx(RATE)
    fits, _ = estimate_accel(session.poses("face"), bias_only=True)
    est = estimate_gyro_matrices(turns, estimate_gyro_bias(session.pose("flat")), fits)
    true = np.array([m.gyro_matrix for m in pilot.true_profile.imus])
    for e in est:
        assert e.ran and e.quality.passed and e.quality.figures["turns"] == 5, e.quality.line()
        assert e.quality.figures["rms_after_deg"] < 0.5 * e.quality.figures["rms_before_deg"]
    # the x column (three turns about the hand's x) is the best observed
    col = np.array([e.matrix[:, 0] for e in est])
    assert np.sqrt(np.mean((col - true[:, :, 0]) ** 2)) < 0.8 * np.sqrt(
        np.mean((true[:, :, 0] - np.eye(3)[0]) ** 2)
    )


def test_a_redone_pose_gives_one_turn_from_the_last_accepted_take():
    wz, _ = _run(1, "wobble:vertical")
    vertical = [k for k in wz.takes if k.pose == "vertical"]
    assert [k.accepted for k in vertical] == [False, True]
    turns = wz.result.session.poses("turn")
    assert [t.name for t in turns] == [f"turn_{k}" for k in range(1, 6)]
    flat = _accepted_take(wz, "flat")
    t1 = turns[0]
    assert abs(t1.t[0] - (flat.t1 - TURN_LEAD_S)) < 1.5 / RATE  # from the flat take
    assert t1.t[0] < vertical[0].t0 and 0 < vertical[1].t0 - t1.t[-1] < 1.5 / RATE
