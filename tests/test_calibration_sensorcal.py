"""calibration.sensorcal fed in-process by the emulator's autopilot doing the sensor
calibration (``Autopilot(procedure="sensors")``, a random true glove): the twelve faces run
in order, the symmetric accelerometer matrices and the gyro matrices come back close to the
truth, a repeated orientation or a moved module is redone (never accepted), a failed
estimate writes no profile, and bad input gets a CalibrationError naming it."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.linalg import polar

from calibration import CalibrationError, PoseSegment
from calibration import sensorcal as sc
from calibration.sensorcal import FAST, N_FACES, SensorWizard, estimate_sensor_calibration
from calibration.simsession import FACE_UPS
from calibration.wizard import State
from oolglove import rotations
from oolglove.emulator import autopilot
from oolglove.emulator.autopilot import Autopilot, parse_faults
from oolglove.profile import CalibrationProfile

RATE = 200.0


def run_sensors(seed=0, faults=(), max_s=60.0, mutate=None, stop=None, side="right"):
    pilot = Autopilot(seed, side, timing="fast", faults=faults, procedure="sensors")
    wz = SensorWizard(side, FAST)
    events = []
    for k in range(int(max_s * RATE)):
        t = k / RATE
        a, g = pilot.sample(t)
        if mutate is not None:
            a, g = mutate(t, a, g, wz)
        events += wz.feed(t, a, g)
        if wz.finished or (stop is not None and stop(events)):
            break
    return wz, events, pilot


@pytest.fixture(scope="module")
def clean():
    return run_sensors(seed=3)


def test_the_faces_run_in_order_and_the_matrices_recover_the_truth(clean):
    wz, events, pilot = clean
    assert wz.result.status == "ok", wz.result.reason
    for k in range(1, N_FACES + 1):
        states = [e.data["state"] for e in events
                  if e.kind == "state" and e.data["pose"] == f"face_{k}"]  # fmt: skip
        assert states == ["waiting_movement", "waiting_still", "collecting", "done"], k
    assert [e.kind for e in events][-2:] == ["estimate", "finished"]
    assert [t.name for t in wz.result.turns] == [f"turn_{k}" for k in range(1, N_FACES)]
    assert not [e for e in events if e.kind == "redo"]
    assert wz.last_t < 40.0  # the fast procedure's stream time (the normal one is ~60 s)
    p = wz.result.profile
    acc, gyr = [], []
    for est, true in zip(p.imus, pilot.true_profile.imus, strict=True):
        ma, mg = np.array(true.accel_matrix), np.array(true.gyro_matrix)
        acc.append(np.array(est.accel_matrix) - 0.5 * (ma + ma.T))
        # the symmetric accel fit fixes the sensor frame as the true one turned by the
        # rotation part R of the true accel matrix (M_a = P R); the gyro matrix is in it
        rot, _ = polar(ma, side="left")
        gyr.append(np.array(est.gyro_matrix) - mg @ rot.T)
        np.testing.assert_allclose(est.accel_bias, true.accel_bias, atol=0.01)  # m/s^2
        np.testing.assert_allclose(est.gyro_bias, true.gyro_bias, atol=np.radians(0.05))
    acc, gyr = np.array(acc), np.array(gyr)
    # measured over 6 seeds: accel 0.007 % rms (0.025 % max), gyro 0.03 % rms (0.13 % max);
    # the true matrices are off the identity by up to ~1.9 %
    assert np.abs(acc).max() < 1e-3 and np.sqrt((acc**2).mean()) < 2e-4
    assert np.abs(gyr).max() < 3e-3 and np.sqrt((gyr**2).mean()) < 8e-4
    truth_off = np.array([np.array(t.gyro_matrix) - np.eye(3) for t in pilot.true_profile.imus])
    assert np.sqrt((gyr**2).mean()) < 0.25 * np.sqrt((truth_off**2).mean())
    q = p.quality
    assert q["sensor_calibration.faces"] == 12 and q["sensor_calibration.turns"] == 11
    assert all(q[f"accel[{i}]"] == "pass" and q[f"accel[{i}].cond"] < 30 for i in range(6))
    assert q["gyro_matrix.hand.observed_terms"] == 9 and q["gyro_bias"] == "pass"


def test_the_profile_is_a_valid_file_with_default_geometry(clean, tmp_path):
    wz, _, _ = clean
    path = tmp_path / "s.json"
    wz.result.profile.save(path)
    back = CalibrationProfile.load(path)
    assert back == wz.result.profile
    default = CalibrationProfile.default("right")
    assert back.geometry == default.geometry
    assert [m.q_segment_sensor for m in back.imus] == [m.q_segment_sensor for m in default.imus]
    assert all(m.accel_matrix is not None and m.gyro_matrix is not None for m in back.imus)


def test_the_events_are_json_and_name_the_suggested_faces(clean):
    _, events, _ = clean
    for e in events:
        json.dumps(e.as_dict(), allow_nan=False)
    poses = [e.data for e in events if e.kind == "pose"]
    assert [d["index"] for d in poses] == list(range(1, 13))
    assert poses[0]["title"] == "Back of the hand up"
    assert poses[3]["title"] == "Wrist up" and poses[4]["title"] == "Thumb side up"
    np.testing.assert_allclose([d["up"] for d in poses], FACE_UPS, atol=1e-4)
    assert "not held yet" in poses[0]["instruction"]
    assert sc.face_instruction(4, "left")[0] == "Little-finger side up"


def test_a_repeated_orientation_is_redone_and_never_accepted():
    wz, events, _ = run_sensors(seed=1, faults=(("repeat", "face_4"),))
    assert wz.result.status == "ok", wz.result.reason
    takes = [t for t in wz.takes if t.pose == "face_4"]
    assert [t.accepted for t in takes] == [False, True]
    sep = next(q for q in takes[0].checks if q.name == "face_4.separation")
    assert not sep.passed and sep.figures["min_separation_deg"] < 10
    assert sep.figures["nearest_face"] == 3
    (redo,) = [e for e in events if e.kind == "redo"]
    assert "not held yet" in redo.data["reason"]
    # the face gets its second attempt from waiting for movement (the glove must turn)
    again = [e.data for e in events if e.kind == "pose" and e.data["pose"] == "face_4"]
    assert [d["attempt"] for d in again] == [1, 2]
    ups = np.array(wz._ups)
    angles = np.degrees(np.arccos(np.clip(ups @ ups.T, -1, 1)))[np.triu_indices(12, 1)]
    assert angles.min() > 40  # twelve distinct faces went into the fit


def test_a_face_not_held_still_is_redone():
    wz, events, _ = run_sensors(seed=4, faults=(("wobble", "face_2"),))
    assert wz.result.status == "ok", wz.result.reason
    takes = [t for t in wz.takes if t.pose == "face_2"]
    assert [t.accepted for t in takes] == [False, True] and takes[0].segment is None
    assert "the glove moved while collecting face_2" in takes[0].checks[0].reason
    # back to waiting for stillness (the glove is where it should be, only not still)
    i = next(k for k, e in enumerate(events) if e.kind == "redo")
    assert events[i + 2].kind == "state" and events[i + 2].data["state"] == "waiting_still"
    assert len(wz.result.faces) == 12 and len(wz.result.turns) == 11


def test_a_module_that_moves_during_a_face_aborts_the_take():
    """The ring finger's module sways while face 3 is collected (the hand itself still)."""

    def sway(t, a, g, wz):
        if wz.index == 2 and wz.state is State.COLLECTING and not getattr(sway, "t0", None):
            sway.t0 = t
        t0 = getattr(sway, "t0", None)
        if t0 is not None and t0 <= t < t0 + 0.6:
            g, a = g.copy(), a.copy()
            w = 0.4 * np.sin(2 * np.pi * 2.0 * (t - t0))
            g[4] += [w, 0.0, 0.0]
            a[4] = rotations.rotate(rotations.from_axis_angle(np.eye(3)[0], w * 0.1), a[4])
        return a, g

    wz, events, _ = run_sensors(seed=2, mutate=sway, stop=lambda ev: any(
        e.kind == "redo" for e in ev))  # fmt: skip
    (take,) = [t for t in wz.takes if t.pose == "face_3"]
    assert not take.accepted and take.segment is None
    assert "module ring moved on the hand" in take.checks[0].reason
    assert len(wz.faces) == 2  # nothing of the moved take went in
    assert events[-1].kind == "state" and events[-1].data["state"] == "waiting_still"


def test_a_failed_estimate_gives_no_profile(clean):
    wz, _, _ = clean
    faces = [PoseSegment(f"face_{k + 1}", f.t, f.accel, f.gyro) for k, f in
             enumerate([wz.result.faces[0]] * 6 + [wz.result.faces[1]] * 6)]  # fmt: skip
    profile, qs = estimate_sensor_calibration(faces, wz.result.turns, "right")
    assert profile is None
    bad = [q for q in qs if not q.passed]
    assert bad and any("orientations too similar" in q.reason for q in bad)
    # without turns the gyro matrices cannot be fitted: no half-good file either
    profile, qs = estimate_sensor_calibration(wz.result.faces, [], "right")
    assert profile is None
    assert any(q.name == "gyro_matrices" and not q.passed for q in qs)


def test_bad_input_gets_a_calibration_error(clean):
    wz, _, _ = clean
    faces, turns = wz.result.faces, wz.result.turns
    with pytest.raises(CalibrationError, match="side"):
        SensorWizard("middle")
    with pytest.raises(CalibrationError, match="collect_s"):
        SensorWizard("right", sc.PoseTimings(0.3, {"flat": 2.0}, 10.0))
    with pytest.raises(CalibrationError, match="shorter than"):
        SensorWizard("right", sc.PoseTimings(0.3, {"face": 0.5}, 10.0))
    with pytest.raises(CalibrationError, match="at least 9"):
        estimate_sensor_calibration(faces[:8], turns)
    with pytest.raises(CalibrationError, match="expected a face segment"):
        estimate_sensor_calibration(turns + faces, turns)
    with pytest.raises(CalibrationError, match=r"faces\[0\]: expected a PoseSegment"):
        estimate_sensor_calibration([np.zeros(3)] * 12, turns)
    with pytest.raises(CalibrationError, match="sequence of PoseSegment"):
        estimate_sensor_calibration(faces[0], turns)
    with pytest.raises(CalibrationError, match="side"):
        estimate_sensor_calibration(faces, turns, "both")
    w = SensorWizard()
    w.feed(1.0, np.full((6, 3), 9.81 / np.sqrt(3)), np.zeros((6, 3)))
    with pytest.raises(CalibrationError, match="timestamps must increase"):
        w.feed(1.0, np.zeros((6, 3)), np.zeros((6, 3)))
    with pytest.raises(CalibrationError, match=r"\(6, 3\)"):
        w.feed(2.0, np.zeros(5), np.zeros((6, 3)))


def test_no_movement_times_out():
    wz = SensorWizard("right", FAST)
    rng = np.random.default_rng(0)
    for k in range(int(20 * RATE)):
        a = np.tile([0.0, 0.0, 9.81], (6, 1)) + rng.normal(0, 0.01, (6, 3))
        wz.feed(k / RATE, a, rng.normal(0, 1e-3, (6, 3)))
        if wz.finished:
            break
    assert wz.result.status == "timeout" and "no movement" in wz.result.reason
    assert wz.result.profile is None


def test_the_autopilot_and_the_wizard_agree_on_the_faces_and_timings():
    np.testing.assert_allclose(autopilot.SENSOR_FACE_UPS, FACE_UPS)
    for name, timings in sc.TIMINGS.items():
        assert autopilot.SENSOR_TIMINGS[name] == (timings.still_s, timings.collect_s["face"])
    pilot = Autopilot(0, timing="normal", procedure="sensors")
    takes = [s for s in pilot.steps if s.take]
    assert [s.take for s in takes] == [f"face_{k}" for k in range(1, 13)]
    assert all(s.hold_s >= sc.NORMAL.still_s + sc.NORMAL.collect_s["face"] + 0.5 for s in takes)
    assert pilot.duration_s < 0.5 * sc.TIME_LIMIT_S
    with pytest.raises(ValueError, match="procedure"):
        Autopilot(0, procedure="dance")
    assert parse_faults("wobble:face_2,repeat:face_5", "sensors") == (
        ("wobble", "face_2"), ("repeat", "face_5"))  # fmt: skip
    for bad in ("repeat:face_1", "skip:face_2", "wobble:flat", "repeat:face_13"):
        with pytest.raises(ValueError, match="autopilot fault"):
            parse_faults(bad, "sensors")


def test_a_persons_calibration_of_the_same_glove_uses_the_file(clean):
    """The person's wizard session on the same glove (the autopilot's seed draws the same
    sensors), estimated with the sensor calibration: its matrices kept, the biases refitted."""
    from calibration import HandMeasurements, estimate_profile
    from calibration.poses import FAST as PERSON_FAST
    from calibration.wizard import Wizard

    swz, _, spilot = clean
    pilot = Autopilot(3, timing="fast")
    assert pilot.true_profile.imus == spilot.true_profile.imus  # one glove
    length, breadth = pilot.measurements_mm()
    wz = Wizard("right", HandMeasurements(length / 1e3, breadth / 1e3), PERSON_FAST)
    for k in range(int(60 * RATE)):
        a, g = pilot.sample(k / RATE)
        wz.feed(k / RATE, a, g)
        if wz.finished:
            break
    sensors = swz.result.profile
    profile, report = estimate_profile(wz.result.session, accel_bias_only=True, sensors=sensors)
    assert profile is not None, report.text()
    for est, known, true in zip(profile.imus, sensors.imus, pilot.true_profile.imus, strict=True):
        np.testing.assert_allclose(est.accel_matrix, known.accel_matrix)
        np.testing.assert_allclose(est.gyro_matrix, known.gyro_matrix)
        np.testing.assert_allclose(est.accel_bias, true.accel_bias, atol=0.01)


def test_a_module_that_stops_answering_or_wrong_units_fail_the_take():
    def drop_ring(t, a, g, wz):
        if wz.index == 1 and wz.state is State.COLLECTING:
            a, g = a.copy(), g.copy()
            a[4] = g[4] = np.nan
        return a, g

    stop = lambda ev: any(e.kind == "redo" for e in ev)  # noqa: E731
    wz, _, _ = run_sensors(seed=0, mutate=drop_ring, stop=stop)
    (take,) = [t for t in wz.takes if t.pose == "face_2"]
    assert not take.accepted and "module ring stopped answering" in take.checks[0].reason
    in_g = lambda t, a, g, wz: (a / 9.81, g)  # noqa: E731
    wz, _, _ = run_sensors(seed=0, mutate=in_g, stop=stop)
    (take,) = wz.takes
    assert not take.accepted and "m/s^2" in take.checks[0].reason
