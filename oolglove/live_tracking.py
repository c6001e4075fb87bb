"""Feed a transport's samples to a HandTracker: device messages in, HandStates out.

`LiveTracker.feed(received, ranges)` takes one `oolglove.transport.Received`; for an
`ImuSample` it converts counts to SI units with the device's full-scale ranges, maps the
module status bits to the tracker's ``present`` / ``saturated`` flags (a stale module, one
that repeated its previous reading, counts as missing for that frame) and uses the
unwrapped device clock as the stream time (seconds). A device reboot (a new time-sync epoch)
restarts the tracker, whose next frame is then the start (see `oolglove.tracker`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from firmware_protocol import DEFAULT_RANGES, ImuSample, ModuleStatus, SensorRanges
from oolglove.tracker import HandState, HandTracker


def sample_flags(status: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(present (6,) bool, saturated (6, 2) bool accel/gyro) from the per-module status bytes."""
    s = np.asarray(status, dtype=np.uint8)
    present = ((s & ModuleStatus.PRESENT) != 0) & ((s & ModuleStatus.STALE) == 0)
    saturated = np.stack(
        [(s & ModuleStatus.ACCEL_SATURATED) != 0, (s & ModuleStatus.GYRO_SATURATED) != 0], -1
    )
    return present, saturated


@dataclass
class LiveStats:
    """frames: samples tracked; restarts: tracker restarts after device reboots;
    update_s: the last `HandTracker.update` durations, s (for latency figures)."""

    frames: int = 0
    restarts: int = 0
    update_s: list[float] = field(default_factory=list)

    def latency_ms(self, q: float) -> float:
        """The q-th percentile (0..100) of update durations, ms (NaN before any frame)."""
        return float(np.percentile(self.update_s, q) * 1e3) if self.update_s else float("nan")


class LiveTracker:
    """A HandTracker fed from transport messages (see the module docstring)."""

    def __init__(self, tracker: HandTracker, keep_latencies: int = 10_000) -> None:
        self.tracker = tracker
        self.stats = LiveStats()
        self.state: HandState | None = None
        self._epoch: int | None = None
        self._keep = keep_latencies

    def feed(self, received, ranges: SensorRanges = DEFAULT_RANGES) -> HandState | None:
        """Track one received message; returns the new HandState for an ImuSample with a
        device time, else None."""
        msg = received.message
        if not isinstance(msg, ImuSample) or received.device_time_us is None:
            return None
        if self._epoch is not None and received.epoch != self._epoch:
            self.tracker.reset()
            self.stats.restarts += 1
        self._epoch = received.epoch
        present, saturated = sample_flags(msg.status)
        t0 = time.perf_counter()
        state = self.tracker.update(
            received.device_time_us * 1e-6,
            msg.accel_mps2(ranges),
            msg.gyro_rps(ranges),
            present=present,
            saturated=saturated,
        )
        self.stats.update_s.append(time.perf_counter() - t0)
        if len(self.stats.update_s) > self._keep:
            del self.stats.update_s[: -self._keep]
        self.stats.frames += 1
        self.state = state
        return state
