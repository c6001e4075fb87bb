"""Host/device clock alignment used by every transport.

`make_time_sync()` returns `oolglove.timesync.TimeSync` (the real estimator) when it is
installed, else `FallbackTimeSync`, a minimal stand-in with the same interface:

- ``add_ping(host_send_s, host_recv_s, device_time_us)``: one ping/pong round trip.
- ``add_sample_arrival(host_recv_s, device_time_us)``: a sample read at ``host_recv_s``.
- ``unwrap(device_time_us) -> int``: the u32 device clock unwrapped to a monotonic int (us).
- ``to_host(device_time_us) -> float``: a device time on the host clock (seconds).
- ``offset_s``, ``drift_ppm``, ``rtt_s``, ``reboots``, ``epoch``.

Host times are ``time.monotonic()`` seconds; device times are u32 microseconds.
"""

from __future__ import annotations

U32 = 1 << 32
HALF_U32 = 1 << 31
REBOOT_BACKSTEP_US = 1_000_000  # a backward step larger than this (not a wrap) is a reboot


class FallbackTimeSync:
    """Minimum-RTT offset estimate and u32 unwrapping; no drift model (drift_ppm = 0)."""

    def __init__(self) -> None:
        self.offset_s: float | None = None  # host_s - device_s (unwrapped), seconds
        self.drift_ppm: float = 0.0
        self.rtt_s: float | None = None  # best round trip seen, seconds
        self.reboots: int = 0
        self.epoch: int = 0  # +1 on each detected reboot
        self._last_raw: int | None = None
        self._wraps = 0
        self._best_rtt = float("inf")

    def unwrap(self, device_time_us: int) -> int:
        raw = int(device_time_us) % U32
        last = self._last_raw
        if last is not None:
            step = (raw - last) % U32
            if step >= HALF_U32:  # backward
                back = U32 - step
                if back > REBOOT_BACKSTEP_US:
                    self._reboot()
                else:
                    return self._wraps * U32 + raw - (U32 if raw > last else 0)
            elif raw < last:
                self._wraps += 1
        self._last_raw = raw
        return self._wraps * U32 + raw

    def _reboot(self) -> None:
        self.reboots += 1
        self.epoch += 1
        self._wraps = 0
        self.offset_s = None
        self._best_rtt = float("inf")

    def add_ping(self, host_send_s: float, host_recv_s: float, device_time_us: int) -> None:
        rtt = host_recv_s - host_send_s
        dev = self.unwrap(device_time_us) * 1e-6
        self.rtt_s = rtt if self.rtt_s is None else min(self.rtt_s * 1.01, rtt) if rtt > 0 else rtt
        if rtt <= self._best_rtt * 1.5 or self.offset_s is None:
            self._best_rtt = min(self._best_rtt, rtt)
            self.offset_s = 0.5 * (host_send_s + host_recv_s) - dev

    def add_sample_arrival(self, host_recv_s: float, device_time_us: int) -> None:
        dev = self.unwrap(device_time_us) * 1e-6
        if self.offset_s is None or host_recv_s - dev < self.offset_s:
            # a sample cannot arrive before it was taken: the offset is at most this
            self.offset_s = host_recv_s - dev

    def to_host(self, device_time_us: int) -> float:
        dev = self.unwrap(device_time_us) * 1e-6
        return dev + (self.offset_s or 0.0)


def make_time_sync():
    """The project's TimeSync if available, else `FallbackTimeSync`."""
    try:
        from oolglove.timesync import TimeSync
    except ImportError:
        return FallbackTimeSync()
    return TimeSync()
