"""What both calibration commands share (`oolglove.cli._calibration_cli`, and the session
metadata of `calibration.recording`): a repeated or reordered sample is skipped the same way
live and from a recording, a clock that goes back (a reboot) fails the procedure with the
reason, the glove's side and the recording's name, and the session metadata's procedure and
glove serial round-trip and are validated."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from calibration import CalibrationError, HandMeasurements
from calibration.poses import FAST
from calibration.recording import SessionInfo
from calibration.sensorcal import FAST as SENSOR_FAST
from calibration.sensorcal import SensorWizard
from calibration.wizard import Wizard
from oolglove.cli._calibration_cli import (
    CLOCK_BACK_S,
    UsageError,
    feed_frame,
    glove_side,
    session_path,
)
from oolglove.emulator.autopilot import Autopilot

RATE = 200.0


@pytest.mark.parametrize("procedure", ["person", "sensors"])
def test_a_repeated_or_reordered_sample_is_skipped_and_a_reboot_fails(procedure):
    pilot = Autopilot(2, timing="fast", procedure=procedure)
    if procedure == "person":
        wz = Wizard("right", HandMeasurements(0.19, 0.085), FAST)
    else:
        wz = SensorWizard("right", SENSOR_FAST)
    events = []
    for k in range(600):  # 3 s: past the first pose's announcement
        t = k / RATE
        events += feed_frame(wz, t, *pilot.sample(t))
    last, n = wz.last_t, len(events)
    a, g = pilot.sample(last)
    assert feed_frame(wz, last, a, g) == []  # the same sample again
    assert feed_frame(wz, last - 0.5, a, g) == []  # a late one
    assert wz.last_t == last and not wz.finished and len(events) == n
    feed_frame(wz, last + 1 / RATE, *pilot.sample(last + 1 / RATE))
    assert wz.last_t == last + 1 / RATE  # the stream goes on after them
    feed_frame(wz, 0.01, a, g)  # the clock began again
    assert wz.finished and wz.result.status == "failed" and wz.result.profile is None
    back = last + 1 / RATE - 0.01
    assert back > CLOCK_BACK_S and f"clock went back {back:.1f} s" in wz.result.reason


def test_the_glove_side_and_the_recording_name(tmp_path):
    class Info:
        side = 0  # DeviceInfo: 0 left, 1 right

    assert glove_side(None, Info()) == "left" and glove_side("left", Info()) == "left"
    assert glove_side(None, None) == "right" and glove_side("left", None) == "left"
    with pytest.raises(UsageError, match="the glove says it is a left glove"):
        glove_side("right", Info())
    first = session_path(tmp_path, "ada-right")
    first.write_bytes(b"")
    second = session_path(tmp_path, "ada-right")
    assert first.name.startswith("ada-right.session-") and first.suffix == ".mcap"
    assert second != first and not second.exists()


def test_the_session_metadata_keeps_the_procedure_and_the_glove_serial():
    info = SessionInfo("left", "", None, "fast", "sensors", 123456)
    assert SessionInfo.from_json(info.to_json(), "x.mcap") == info
    older = json.loads(SessionInfo("right", "bo", None).to_json())
    del older["procedure"], older["glove_serial"]  # a file written before they existed
    back = SessionInfo.from_json(json.dumps(older), "x.mcap")
    assert (back.procedure, back.glove_serial) == ("person", None)
    for field, value, message in (("procedure", "dance", "procedure 'dance' is not one of"),
                                  ("glove_serial", "7", "glove_serial '7' is not an integer"),
                                  ("glove_serial", True, "glove_serial True is not")):  # fmt: skip
        with pytest.raises(CalibrationError, match=message):
            SessionInfo.from_json(json.dumps({**older, field: value}), "x.mcap")


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-5.0, 5.0, allow_nan=False), min_size=1, max_size=80))
def test_any_order_of_sample_times_is_fed_or_refused_never_a_crash(steps):
    """Sample times that repeat, jump and go back (a link that duplicates, reorders, a glove
    that reboots): the guard feeds only rising times, and a step back over CLOCK_BACK_S
    ends the procedure as failed."""
    wz = Wizard("right", None, FAST)
    still = (np.tile([0.0, 0.0, 9.81], (6, 1)), np.zeros((6, 3)))
    t, fed, rebooted = 10.0, [], False
    for step in steps:
        t += step / 10.0
        before = wz.last_t
        feed_frame(wz, t, *still)
        if wz.finished:
            rebooted = before - t > CLOCK_BACK_S
            break
        if wz.last_t != before:
            fed.append(wz.last_t)
    assert all(b > a for a, b in itertools.pairwise(fed))  # only rising times fed
    if wz.finished:  # by the reboot, or by a wait that timed out (no movement)
        assert ("clock went back" in wz.result.reason) == rebooted
        assert rebooted or wz.result.status == "timeout"


def test_a_recorded_session_gives_back_the_frames_the_procedure_was_fed(tmp_path):
    """What SessionWriter.add returns (fed live) and what read_session yields (fed on a
    re-run) are the same values, the temperature of the last status included."""
    from calibration.recording import SessionWriter, read_session
    from firmware_protocol import DeviceStatus, ImuSample
    from oolglove.transport.received import Received

    writer = SessionWriter(tmp_path / "s.mcap", SessionInfo("right", "ada", None))
    live = []
    for k in range(30):
        if k % 10 == 5:  # 31.37 C is not a float32: the file keeps float32
            status = DeviceStatus(uptime_ms=k, temperature_cdeg=3137 + k)
            writer.add(Received(status, 1.0 + k / 200, b"\x00status"))
        sample = ImuSample(timestamp_us=5000 * k, side=1, status=(1,) * 6,
                           accel=(1000 + k,) * 18, gyro=(7 * k,) * 18)  # fmt: skip
        r = Received(sample, 1.0 + k / 200, b"\x00sample", 5000 * k)
        live.append(writer.add(r, sample.accel_mps2(), sample.gyro_rps()))
    writer.close("ok")
    replayed = list(read_session(tmp_path / "s.mcap")[1])
    assert len(replayed) == len(live) == 30
    assert np.isnan(live[0].temperature_c) and live[-1].temperature_c == pytest.approx(31.62)
    for a, b in zip(live, replayed, strict=True):
        assert a.t == b.t and np.array_equal(a.accel, b.accel) and np.array_equal(a.gyro, b.gyro)
        assert a.temperature_c == b.temperature_c or (np.isnan(a.temperature_c)
                                                     and np.isnan(b.temperature_c))  # fmt: skip
