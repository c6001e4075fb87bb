"""calibration.wizard fed in-process by the emulator's autopilot (a simulated person with a
random true profile): the states run in order, poor takes are detected and redone (never
accepted), a failed session yields no profile, the events are JSON, bad frames never crash
it, and a recorded session re-runs to the same profile."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from calibration import CalibrationError, HandMeasurements, poses
from calibration.poses import FAST, NORMAL, POSE_NAMES, SCRIPT, TIMINGS
from calibration.wizard import State, Wizard
from oolglove import rotations
from oolglove.emulator import autopilot
from oolglove.emulator.autopilot import WIZARD_TIMINGS, Autopilot

RATE = 200.0
DEG = np.pi / 180


def run_wizard(seed=0, faults=(), wizard_kw=None, max_s=60.0, mutate=None):
    pilot = Autopilot(seed, timing="fast", faults=faults)
    length, breadth = pilot.measurements_mm()
    wz = Wizard("right", HandMeasurements(length / 1e3, breadth / 1e3), FAST, **(wizard_kw or {}))
    events = []
    for k in range(int(max_s * RATE)):
        t = k / RATE
        a, g = pilot.sample(t)
        if mutate is not None:
            a, g = mutate(t, a, g, wz)
        events += wz.feed(t, a, g)
        if wz.finished:
            break
    return wz, events, pilot


def _mount_error_deg(est, true):
    return max(
        np.degrees(
            rotations.angle_between(np.array(e.q_segment_sensor), np.array(t.q_segment_sensor))
        )
        for e, t in zip(est.imus, true.imus, strict=True)
    )


@pytest.fixture(scope="module")
def clean():
    return run_wizard(seed=4)


def test_the_states_run_in_order_and_the_profile_recovers_the_truth(clean):
    wz, events, pilot = clean
    assert wz.result.status == "ok" and wz.result.profile is not None
    for pose in POSE_NAMES:
        states = [e.data["state"] for e in events if e.kind == "state" and e.data["pose"] == pose]
        assert states == ["waiting_movement", "waiting_still", "collecting", "done"], pose
    assert [e.kind for e in events][-2:] == ["estimate", "finished"]
    p, true = wz.result.profile, pilot.true_profile
    pairs = zip(p.imus, true.imus, strict=True)
    gyro_err = max(np.abs(np.subtract(e.gyro_bias, t.gyro_bias)).max() for e, t in pairs)
    assert gyro_err / DEG < 0.05  # the target: 0.05 deg/s, with biases up to 3 deg/s
    assert _mount_error_deg(p, true) < 5.0  # accel uncorrected (no faces): ~1-3 deg of tilt
    # the default mounts are off by up to 20 deg; the estimate is much closer than nominal
    assert p.quality["gyro_bias"] == "pass"
    # the flex take's second part is the spread: in the session, used for the geometry
    spread = wz.result.session.pose("spread")
    flex = wz.result.session.pose("flex")
    assert spread is not None and spread.t[0] - flex.t[-1] >= poses.SPREAD_LEAD_S - 0.01
    assert p.quality["spread"] == "pass" and p.quality["spread.chains_used"] == 5


def test_the_events_are_json_with_their_documented_fields(clean):
    _, events, _ = clean
    need = {"start": {"side", "poses"}, "pose": {"index", "count", "pose", "title", "instruction",
            "attempt"}, "state": {"pose", "state"}, "progress": {"pose", "fraction"},
            "take": {"pose", "attempt", "accepted", "checks", "t0", "t1"},
            "estimate": {"passed", "checks"}, "finished": {"status"}}  # fmt: skip
    kinds = set()
    for e in events:
        d = json.loads(json.dumps(e.as_dict(), allow_nan=False))
        assert d["event"] == e.kind and isinstance(d["t"], float)
        assert need[e.kind] <= d.keys(), e.kind
        kinds.add(e.kind)
    assert kinds == set(need)
    fractions = [e.data["fraction"] for e in events if e.kind == "progress"]
    assert min(fractions) >= 0.0 and max(fractions) <= 1.0


def test_a_take_not_held_still_is_redone_and_never_used():
    wz, events, _ = run_wizard(seed=5, faults=(("wobble", "flat"),))
    redo = [e for e in events if e.kind == "redo"]
    assert redo and redo[0].data["pose"] == "flat" and "moved" in redo[0].data["reason"]
    bad = [k for k in wz.takes if k.pose == "flat" and not k.accepted]
    good = [k for k in wz.takes if k.pose == "flat" and k.accepted]
    assert bad and len(good) == 1 and good[0].t0 > bad[-1].t1
    assert wz.result.status == "ok"
    flat = wz.result.session.pose("flat")
    assert flat.t[0] >= good[0].t0  # the wobbling take is not in the session


def test_a_skipped_pose_is_detected_and_redone():
    wz, _, _ = run_wizard(seed=6, faults=(("skip", "vertical"),))
    takes = [k for k in wz.takes if k.pose == "vertical"]
    assert [k.accepted for k in takes] == [False, True]
    reasons = " ".join(q.reason for q in takes[0].checks if not q.passed)
    assert "gravity moved only" in reasons
    assert wz.result.status == "ok"


def test_a_person_who_never_gets_it_right_gets_no_profile():
    wz, events, _ = run_wizard(seed=7, faults=(("wobble", "flat"),), wizard_kw={"max_attempts": 1})
    assert wz.result.status == "failed" and wz.result.profile is None
    assert "failed 1 times" in wz.result.reason
    assert events[-1].kind == "failed"


def test_no_movement_times_out():
    wz = Wizard("right", None, FAST)
    a = np.tile([0.0, 0.0, 9.81], (6, 1))
    g = np.zeros((6, 3))
    rng = np.random.default_rng(0)
    for k in range(int((FAST.pose_timeout_s + 1) * RATE)):
        wz.feed(k / RATE, a + rng.normal(0, 0.01, a.shape), g + rng.normal(0, 1e-3, g.shape))
        if wz.finished:
            break
    assert wz.result.status == "timeout" and "no movement" in wz.result.reason


def test_a_module_that_stops_answering_aborts_the_take():
    start = []

    def drop_ring(t, a, g, wz):
        if not start and wz.state is State.COLLECTING:
            start.append(t)
        if start and t - start[0] < 0.1:  # 0.1 s missing, once, in the first collection
            a = a.copy()
            a[4] = np.nan
        return a, g

    wz, events, _ = run_wizard(seed=8, mutate=drop_ring)
    reasons = [e.data["reason"] for e in events if e.kind == "redo"]
    assert any("ring stopped answering" in r for r in reasons)
    assert wz.result.status == "ok"


def test_timestamps_must_increase_and_frames_have_six_modules():
    wz = Wizard()
    wz.feed(1.0, np.zeros((6, 3)), np.zeros((6, 3)))
    with pytest.raises(CalibrationError, match="increase"):
        wz.feed(1.0, np.zeros((6, 3)), np.zeros((6, 3)))
    with pytest.raises(CalibrationError, match=r"must be \(6, 3\) numbers"):
        wz.feed(2.0, np.zeros((5, 3)), np.zeros((6, 3)))
    with pytest.raises(CalibrationError, match=r"must be \(6, 3\) numbers"):
        wz.feed(3.0, np.zeros((6, 3)), [["a"] * 3] * 6)
    with pytest.raises(CalibrationError, match="temperature_c: expected degrees C"):
        wz.feed(4.0, np.zeros((6, 3)), np.zeros((6, 3)), "warm")
    assert wz.last_t == 1.0  # a refused frame leaves the wizard where it was


def test_the_reported_temperature_is_noted_beside_the_gyro_bias():
    """Fed the glove's board temperature (a status message about once a second), the
    wizard puts it in the segments whose frames all have one; the bias notes it."""
    pilot = Autopilot(4, timing="fast")
    length, breadth = pilot.measurements_mm()
    wz = Wizard("right", HandMeasurements(length / 1e3, breadth / 1e3), FAST)
    for k in range(int(60 * RATE)):
        t = k / RATE
        # none reported in the first second, then 31.5 C warming by 0.1 C a second
        wz.feed(t, *pilot.sample(t), np.nan if t < 1.0 else 31.5 + 0.1 * np.floor(t))
        if wz.finished:
            break
    assert wz.result.status == "ok"
    session = wz.result.session
    flat = session.pose("flat")
    assert flat.temperature is not None and flat.temperature.shape == flat.t.shape
    np.testing.assert_allclose(flat.temperature, 31.5 + 0.1 * np.floor(flat.t))
    noted = wz.result.profile.quality["gyro_bias.temperature_c"]
    assert flat.temperature.min() <= noted <= flat.temperature.max()
    # without a reported temperature nothing is noted (the same session as before)
    clean = run_wizard(seed=4)[0]
    assert clean.result.session.pose("flat").temperature is None
    assert "gyro_bias.temperature_c" not in clean.result.profile.quality


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    arrays(
        np.float64,
        (60, 2, 6, 3),
        elements=st.floats(allow_nan=True, allow_infinity=True) | st.floats(-30, 30),
    )
)
def test_garbage_frames_never_crash_the_wizard(frames):
    wz = Wizard("left", None, FAST)
    for k, (a, g) in enumerate(frames):
        for e in wz.feed(k * 0.05, a, g):
            json.dumps(e.as_dict(), allow_nan=False)


def test_the_autopilot_holds_each_pose_for_the_wizard_timings():
    for name, timings in TIMINGS.items():
        still_s, collect = WIZARD_TIMINGS[name]
        assert (still_s, collect) == (timings.still_s, timings.collect_s)
    # every pose, and the spread: the second segment of the flex take (no seventh pose)
    assert NORMAL.collect_s.keys() == {*POSE_NAMES, "spread"} and len(POSE_NAMES) <= 6
    assert [p.name for p in SCRIPT if p.spread_after] == ["flex"]
    assert autopilot.SPREAD_LEAD_S == poses.SPREAD_LEAD_S


def test_accel_in_the_wrong_unit_fails_the_take_with_the_reason():
    wz = Wizard("right", None, FAST)
    events = []
    rng = np.random.default_rng(1)
    for k in range(int(3 * RATE)):
        t = k / RATE
        g = np.full((6, 3), 1.0 if t < 0.5 else 0.0) + rng.normal(0, 1e-3, (6, 3))
        a = np.tile([0.0, 0.0, 1.0], (6, 1)) + rng.normal(0, 1e-3, (6, 3))  # g, not m/s^2
        events += wz.feed(t, a, g)
    takes = [e for e in events if e.kind == "take"]
    assert takes and not takes[0].data["accepted"]
    assert "not about 9.81" in takes[0].data["checks"][0]["reason"]
    assert not wz.finished or wz.result.profile is None
