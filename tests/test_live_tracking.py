"""LiveTracker: transport messages to HandStates (units, flags, reboots), against the
simulator's truth through the in-process emulated glove."""

from __future__ import annotations

import numpy as np

from firmware_protocol import DeviceInfo, ImuSample, ModuleStatus
from oolglove import CalibrationProfile, HandTracker
from oolglove.emulator.options import make_motion
from oolglove.live_tracking import LiveTracker, sample_flags
from oolglove.tracker import TrackerStatus
from oolglove.transport import open_transport
from oolglove.transport.base import Received

P = int(ModuleStatus.PRESENT)


def _sample(i, status=(P,) * 6, accel_z=2048):
    accel = [0] * 18
    for m in range(6):
        accel[3 * m + 2] = accel_z  # +1 g at +-16 g full scale
    return ImuSample(timestamp_us=5000 * i, side=1, status=status, accel=tuple(accel), seq=i)


def test_sample_flags():
    present, sat = sample_flags(
        (P, 0, P | int(ModuleStatus.STALE), P | int(ModuleStatus.ACCEL_SATURATED),
         P | int(ModuleStatus.GYRO_SATURATED), P)
    )  # fmt: skip
    assert present.tolist() == [True, False, False, True, True, True]
    assert sat[:, 0].tolist() == [False, False, False, True, False, False]
    assert sat[:, 1].tolist() == [False, False, False, False, True, False]


def test_feed_converts_units_flags_and_skips_other_messages():
    live = LiveTracker(HandTracker(CalibrationProfile.default("right")))
    assert live.feed(Received(DeviceInfo(), 0.0, b"")) is None
    missing = (P, P, 0, P, P, P)
    state = None
    for i in range(10):
        r = Received(_sample(i, missing), 0.0, b"", device_time_us=5000 * i)
        state = live.feed(r)
    assert state.status & TrackerStatus.MODULE_MISSING
    assert not state.modules_present[2]
    assert np.abs(state.joint_angles).max() < 1e-6  # flat, level: 1 g on every z axis
    assert live.stats.frames == 10 and live.stats.latency_ms(50) > 0


def test_reboot_restarts_the_tracker():
    live = LiveTracker(HandTracker(CalibrationProfile.default("right")))
    for i in range(5):
        live.feed(Received(_sample(i), 0.0, b"", device_time_us=5000 * i, epoch=0))
    # after a reboot the device clock restarts: without a restart this would be refused
    state = live.feed(Received(_sample(0), 0.0, b"", device_time_us=0, epoch=1))
    assert live.stats.restarts == 1 and state.sequence == 0


def test_tracks_the_emulated_glove_against_the_simulator_truth():
    """sim:// streams the hand simulator's motion through the emulated firmware (int16
    counts, COBS frames): the tracked hand matches the simulator's truth."""
    motion = make_motion("typing", "right", 200, seed=4)
    live = LiveTracker(HandTracker(CalibrationProfile.default("right")))
    errors = []
    with open_transport("sim://right?seed=4", motion=motion) as glove:
        glove.start_stream()
        while live.stats.frames < 800:  # 4 s at 200 Hz
            r = glove.recv(timeout_s=2.0)
            assert r is not None, "the emulated glove stopped streaming"
            state = live.feed(r, glove.ranges)
            if state is not None and live.stats.frames % 50 == 0:
                truth = motion.truth(r.device_time_us * 1e-6).keypoints[0]
                errors.append(np.linalg.norm(state.keypoints - truth, axis=-1).mean())
    assert np.abs(live.state.joint_angles).max() > np.radians(5)  # the hand really moved
    # mean keypoint error per frame, mm (the split filter strays from the exact prior by
    # about 1 mm on the model's own hand; the window split: within 1.5 mm here)
    assert np.max(errors) * 1e3 < 3.0, errors
