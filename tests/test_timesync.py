"""TimeSync: offset + drift fit from pings and arrivals, u32 wrap, reboots, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from oolglove.timesync import U32_SPAN_US, NotSyncedError, TimeSync, TimeSyncParams

HOST0 = 5000.0  # s, host clock at the simulated device's reference instant


class DeviceClock:
    """Simulated device clock: unwrapped us = start_us + (host - HOST0) * (1 + drift) * 1e6."""

    def __init__(self, start_us: int, drift_ppm: float, host0: float = HOST0) -> None:
        self.start_us = start_us
        self.rate = 1.0 + drift_ppm * 1e-6
        self.host0 = host0

    def unwrapped(self, host_s: float) -> int:
        return self.start_us + math.floor((host_s - self.host0) * self.rate * 1e6)

    def raw(self, host_s: float) -> int:
        return self.unwrapped(host_s) % U32_SPAN_US

    def host_of(self, unwrapped_us: int) -> float:
        return self.host0 + (unwrapped_us - self.start_us) / (self.rate * 1e6)


def one_way_delay(rng: np.random.Generator, base_s: float = 150e-6) -> float:
    """Base latency + exponential jitter, and 5 % huge outliers (20-200 ms, queued frames)."""
    d = base_s + rng.exponential(200e-6)
    if rng.random() < 0.05:
        d += rng.uniform(0.02, 0.2)
    return d


def run_pings(sync, clock, rng, t0: float, duration_s: float) -> float:
    """Pings at 2-10 Hz from host time t0 for duration_s; returns the host time reached."""
    t = t0
    while t < t0 + duration_s:
        up, down = one_way_delay(rng), one_way_delay(rng)
        sync.add_ping(t, t + up + down, clock.raw(t + up))
        t += rng.uniform(0.1, 0.5)
    return t


def max_error_s(sync, clock, hosts) -> float:
    """Largest |to_host(raw device time) - true host time| over the given host instants."""
    errs = [abs(sync.to_host(clock.raw(h)) - clock.host_of(clock.unwrapped(h))) for h in hosts]
    return max(errs)


# ---------------------------------------------------------------------------- pings


@pytest.mark.parametrize("drift_ppm", [100.0, -200.0])
def test_ping_fit_offset_and_drift_with_outliers(drift_ppm):
    rng = np.random.default_rng(1)
    clock = DeviceClock(start_us=123_456_789, drift_ppm=drift_ppm)
    sync = TimeSync()
    t_end = run_pings(sync, clock, rng, HOST0 + 1.0, 60.0)

    assert sync.synced and sync.source == "ping"
    assert sync.drift_ppm == pytest.approx(drift_ppm, abs=5.0)
    # offset_s: host = offset + device seconds, at the newest device time seen
    newest = sync.unwrap(clock.raw(t_end))  # also advances the newest device time seen
    assert newest == clock.unwrapped(t_end)
    assert sync.offset_s + newest * 1e-6 == pytest.approx(clock.host_of(newest), abs=100e-6)
    err = max_error_s(sync, clock, np.linspace(t_end - 50.0, t_end + 1.0, 200))
    assert err < 100e-6
    assert err < sync.uncertainty_s  # the reported bound covers the actual error
    assert 300e-6 <= sync.rtt_s < 400e-6  # best round trip: 2 x 150 us base + a little jitter
    assert sync.to_device(t_end) == pytest.approx(newest, abs=100)
    assert sync.reboots == 0 and sync.epoch == 0


def test_ping_offset_only_before_drift_span():
    rng = np.random.default_rng(2)
    clock = DeviceClock(start_us=10_000_000, drift_ppm=100.0)
    sync = TimeSync()
    sync.add_ping(HOST0, HOST0 + 400e-6, clock.raw(HOST0 + 200e-6))
    assert not sync.synced and sync.drift_ppm == 0.0
    # one exchange: the midpoint, so the error is bounded by half its round trip
    assert max_error_s(sync, clock, [HOST0 + 0.01]) < 200e-6 + 2e-6
    run_pings(sync, clock, rng, HOST0 + 0.3, 2.0)
    assert not sync.synced  # under min_drift_span_s (5 s) of pings
    run_pings(sync, clock, rng, HOST0 + 2.5, 5.0)
    assert sync.synced


# ---------------------------------------------------------------------------- wrap


def test_wrap_mid_session_keeps_times_continuous():
    rng = np.random.default_rng(3)
    clock = DeviceClock(start_us=U32_SPAN_US - 20_000_000, drift_ppm=100.0)  # wraps at ~20 s
    sync = TimeSync()
    t, next_ping, hosts, mapped, unwrapped = HOST0, HOST0, [], [], []
    while t < HOST0 + 60.0:
        if t >= next_ping:
            up, down = one_way_delay(rng), one_way_delay(rng)
            sync.add_ping(t, t + up + down, clock.raw(t + up))
            next_ping = t + rng.uniform(0.1, 0.5)
        raw = clock.raw(t)
        sync.add_sample_arrival(t + 1e-3 + rng.exponential(300e-6), raw)
        hosts.append(t)
        unwrapped.append(sync.unwrap(raw))
        mapped.append(sync.to_host(raw))
        t += 0.005

    assert sync.reboots == 0 and sync.epoch == 0
    assert unwrapped[-1] > U32_SPAN_US  # really crossed the wrap
    assert unwrapped == [clock.unwrapped(h) for h in hosts]
    steps = np.diff(mapped[200:])  # after the first second: no more fallback jumps
    assert np.all(steps > 0.0045) and np.all(steps < 0.0055)
    truth = np.array([clock.host_of(u) for u in unwrapped])
    assert np.max(np.abs(np.array(mapped) - truth)[-4000:]) < 100e-6  # last 20 s, after wrap


def test_out_of_order_samples_around_wrap():
    sync = TimeSync()
    seq = [U32_SPAN_US - 300, U32_SPAN_US - 100, 50, U32_SPAN_US - 60, 150, 20, 400]
    got = [sync.unwrap(v) for v in seq]
    assert got == [
        U32_SPAN_US - 300,
        U32_SPAN_US - 100,
        U32_SPAN_US + 50,
        U32_SPAN_US - 60,
        U32_SPAN_US + 150,
        U32_SPAN_US + 20,
        U32_SPAN_US + 400,
    ]
    # the same through the host-timed path: no reboot, same answers
    sync2 = TimeSync()
    got2 = []
    for i, v in enumerate(seq):
        sync2.add_sample_arrival(HOST0 + i * 1e-4, v)
        got2.append(sync2.unwrap(v))
    assert got2 == got and sync2.reboots == 0


@settings(max_examples=200, deadline=None)
@given(
    start=st.integers(0, U32_SPAN_US - 1),
    steps=st.lists(st.integers(0, (1 << 31) - 1), min_size=1, max_size=60),
)
def test_unwrap_is_monotonic_for_monotonic_device_time(start, steps):
    sync = TimeSync()
    true_us = start
    prev = sync.unwrap(start)
    assert prev == start
    for step in steps:
        true_us += step
        u = sync.unwrap(true_us % U32_SPAN_US)
        assert u >= prev
        assert u == true_us
        prev = u


def test_long_gap_across_several_wraps_is_not_a_reboot():
    rng = np.random.default_rng(4)
    clock = DeviceClock(start_us=4_000_000_000, drift_ppm=100.0)
    sync = TimeSync()
    t_end = run_pings(sync, clock, rng, HOST0, 30.0)
    gap_start = t_end + 2.5 * 3600.0  # link silent for 2.5 h: the device clock wraps twice
    run_pings(sync, clock, rng, gap_start, 10.0)
    assert sync.reboots == 0
    assert sync.unwrap(clock.raw(gap_start + 10.0)) == clock.unwrapped(gap_start + 10.0)
    assert max_error_s(sync, clock, [gap_start + 5.0]) < 100e-6


# ---------------------------------------------------------------------------- reboots


def test_reboot_detected_and_resynced():
    rng = np.random.default_rng(5)
    clock = DeviceClock(start_us=3_000_000_000, drift_ppm=100.0)  # a wrap would be 21 min away
    sync = TimeSync()
    t = run_pings(sync, clock, rng, HOST0, 30.0)
    assert sync.synced and sync.epoch == 0

    rebooted = DeviceClock(start_us=1_234, drift_ppm=100.0, host0=t + 0.5)  # restarts near 0
    sync.add_ping(t + 1.0, t + 1.0 + 400e-6, rebooted.raw(t + 1.0 + 200e-6))
    assert sync.reboots == 1 and sync.epoch == 1
    assert not sync.synced  # fit reset: offset from the first exchange only
    assert max_error_s(sync, rebooted, [t + 1.1]) < 200e-6 + 5e-6

    t2 = run_pings(sync, rebooted, rng, t + 1.5, 30.0)
    assert sync.synced and sync.reboots == 1 and sync.epoch == 1
    assert sync.drift_ppm == pytest.approx(100.0, abs=5.0)
    assert max_error_s(sync, rebooted, np.linspace(t2 - 20.0, t2, 50)) < 100e-6


def test_reboot_seen_by_samples():
    clock = DeviceClock(start_us=50_000_000, drift_ppm=0.0)
    sync = TimeSync()
    for i in range(1000):
        h = HOST0 + i * 0.005
        sync.add_sample_arrival(h + 1e-3, clock.raw(h))
    rebooted = DeviceClock(start_us=0, drift_ppm=0.0, host0=HOST0 + 6.0)
    for i in range(10):
        h = HOST0 + 6.0 + i * 0.005
        sync.add_sample_arrival(h + 1e-3, rebooted.raw(h))
    assert sync.reboots == 1 and sync.epoch == 1
    assert sync.unwrap(rebooted.raw(HOST0 + 6.05)) == rebooted.unwrapped(HOST0 + 6.05)


def test_uptime_reset_is_a_reboot_and_uptime_wrap_is_not():
    sync = TimeSync()
    sync.add_sample_arrival(HOST0, 1_000)
    assert not sync.add_uptime(HOST0, 10_000)
    assert not sync.add_uptime(HOST0 + 1.0, 11_000)
    assert sync.add_uptime(HOST0 + 2.0, 300)  # uptime went down: rebooted
    assert sync.reboots == 1 and sync.epoch == 1
    with pytest.raises(NotSyncedError):
        sync.to_host(1_000)  # new epoch: no sync data yet
    # no double count: samples of the new epoch then continue normally
    sync.add_sample_arrival(HOST0 + 2.1, 300_000)
    sync.add_sample_arrival(HOST0 + 2.2, 400_000)
    assert not sync.add_uptime(HOST0 + 3.0, 1_300)
    assert sync.reboots == 1 and sync.epoch == 1

    # a u32 millisecond wrap (after 49.7 days) that the elapsed host time explains
    other = TimeSync()
    assert not other.add_uptime(HOST0, (1 << 32) - 500)
    assert not other.add_uptime(HOST0 + 1.0, 500)
    assert other.reboots == 0


def test_reset_starts_epoch_without_counting_a_reboot():
    sync = TimeSync()
    sync.add_ping(HOST0, HOST0 + 1e-3, 5_000)
    sync.reset()
    assert sync.epoch == 1 and sync.reboots == 0 and sync.source == "none"


# ---------------------------------------------------------------------------- arrivals


def simulate_arrivals(sync, clock, rng, t0, duration_s, min_delay_s, rate_hz=200.0):
    """FIFO link: sample at t arrives at max(previous arrival, t + min + jitter [+ burst])."""
    last_arrival = -math.inf
    n = int(duration_s * rate_hz)
    for i in range(n):
        t = t0 + i / rate_hz
        d = min_delay_s + rng.exponential(500e-6)
        if rng.random() < 0.02:
            d += 0.03
        last_arrival = max(last_arrival, t + d)
        sync.add_sample_arrival(last_arrival, clock.raw(t))
    return t0 + duration_s


def test_arrival_only_converges_to_within_minimum_delay():
    min_delay = 2e-3
    rng = np.random.default_rng(6)
    clock = DeviceClock(start_us=77_000_000, drift_ppm=100.0)
    sync = TimeSync()
    t_end = simulate_arrivals(sync, clock, rng, HOST0, 40.0, min_delay)
    assert sync.synced and sync.source == "arrival" and math.isnan(sync.rtt_s)
    assert sync.drift_ppm == pytest.approx(100.0, abs=5.0)
    hosts = np.linspace(t_end - 30.0, t_end, 100)
    errs = [sync.to_host(clock.raw(h)) - clock.host_of(clock.unwrapped(h)) for h in hosts]
    # one-way data is late by the link's minimum latency, never early, never later than that
    assert min(errs) > -20e-6
    assert max(errs) < min_delay + 100e-6

    # with the minimum latency known, the same data maps to truth
    rng = np.random.default_rng(6)
    known = TimeSync(TimeSyncParams(arrival_min_latency_s=min_delay))
    simulate_arrivals(known, clock, rng, HOST0, 40.0, min_delay)
    assert max_error_s(known, clock, hosts) < 100e-6


def test_link_stall_is_not_a_reboot():
    rng = np.random.default_rng(7)
    clock = DeviceClock(start_us=U32_SPAN_US - 3_000_000, drift_ppm=-150.0)
    sync = TimeSync()
    for i in range(4000):  # 20 s at 200 Hz; samples 1000-1999 held back 5 s then burst out
        t = HOST0 + i * 0.005
        arrival = t + 1e-3 + rng.exponential(200e-6)
        if 1000 <= i < 2000:
            arrival = HOST0 + 10.0 + (i - 1000) * 1e-5
        sync.add_sample_arrival(arrival, clock.raw(t))
    assert sync.reboots == 0
    assert sync.drift_ppm == pytest.approx(-150.0, abs=5.0)
    assert max_error_s(sync, clock, [HOST0 + 18.0]) < 1e-3 + 100e-6


# ---------------------------------------------------------------------------- fallback


def test_before_any_data_and_first_arrival_fallback():
    sync = TimeSync()
    with pytest.raises(NotSyncedError, match="add_ping"):
        sync.to_host(123)
    with pytest.raises(NotSyncedError):
        sync.to_device(HOST0)
    assert not sync.synced and sync.source == "none"
    for value in (sync.offset_s, sync.drift_ppm, sync.rtt_s, sync.uncertainty_s):
        assert math.isnan(value)

    sync.add_sample_arrival(HOST0 + 0.010, 1_000_000)
    assert sync.to_host(1_000_000) == pytest.approx(HOST0 + 0.010, abs=1e-9)
    assert sync.to_host(1_500_000) == pytest.approx(HOST0 + 0.510, abs=1e-9)  # no drift yet
    assert sync.drift_ppm == 0.0 and not sync.synced and sync.source == "arrival"
    sync.add_sample_arrival(HOST0 + 0.020, 1_005_000)  # later-looking arrival: offset kept
    assert sync.to_host(1_000_000) == pytest.approx(HOST0 + 0.010, abs=1e-9)
    sync.add_sample_arrival(HOST0 + 0.0125, 1_010_000)  # earlier-looking: offset follows
    assert sync.to_host(1_000_000) == pytest.approx(HOST0 + 0.0025, abs=1e-9)


def test_pings_take_over_from_arrivals():
    sync = TimeSync()
    sync.add_sample_arrival(HOST0 + 0.050, 1_000_000)  # 50 ms link latency
    assert sync.source == "arrival"
    sync.add_ping(HOST0, HOST0 + 0.001, 1_000_500)
    assert sync.source == "ping"
    assert sync.to_host(1_000_500) == pytest.approx(HOST0 + 0.0005, abs=1e-9)


# ---------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda s: s.add_ping(math.nan, HOST0, 0), "host_send_s"),
        (lambda s: s.add_ping(HOST0, math.inf, 0), "host_recv_s"),
        (lambda s: s.add_ping(HOST0, HOST0 - 1e-3, 0), "before host_send_s"),
        (lambda s: s.add_ping(HOST0, HOST0 + 1e-3, -1), r"\[0, 2\*\*32\)"),
        (lambda s: s.add_ping(HOST0, HOST0 + 1e-3, U32_SPAN_US), r"\[0, 2\*\*32\)"),
        (lambda s: s.add_sample_arrival(math.nan, 0), "host_recv_s"),
        (lambda s: s.add_sample_arrival(HOST0, 1.5), "integer"),
        (lambda s: s.add_sample_arrival(HOST0, math.nan), "integer"),
        (lambda s: s.add_sample_arrival("now", 0), "host_recv_s"),
        (lambda s: s.add_uptime(HOST0, -5), "uptime_ms"),
        (lambda s: s.unwrap(None), "device_time_us"),
        (lambda s: s.to_device(math.nan), "host_s"),
    ],
)
def test_bad_input_raises_value_error(call, match):
    sync = TimeSync()
    with pytest.raises(ValueError, match=match):
        call(sync)
    assert sync.source == "none" and sync.epoch == 0  # nothing was recorded


def test_bad_params_raise_value_error():
    with pytest.raises(ValueError, match="window_s"):
        TimeSyncParams(window_s=0.0)
    with pytest.raises(ValueError, match="ping_keep_fraction"):
        TimeSyncParams(ping_keep_fraction=1.5)
    with pytest.raises(ValueError, match="min_fit_points"):
        TimeSyncParams(min_fit_points=1)
