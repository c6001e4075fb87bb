"""Transport behaviour suite: the same tests over every back end in tests/transport_fixtures.py.

Real components only: the emulator front end (a real pseudo-terminal for serial) and the
transport opened from its URL. Every delivered message is checked against what the
emulator's core sent (recorded by seq), so a corrupted frame that slipped through fails.
"""

from __future__ import annotations

import itertools
import time

import pytest

from firmware_protocol import (
    Ack,
    DeviceInfo,
    DeviceStatus,
    ImuSample,
    Pong,
    ProtocolError,
    Result,
    SetRate,
    StartStream,
    decode_frame,
)
from oolglove.emulator.check import SentCheck
from oolglove.emulator.core import DeviceConfig
from oolglove.emulator.faults import FaultConfig
from oolglove.transport import (
    Backoff,
    CommandRejected,
    Health,
    Received,
    open_transport,
)

pytest_plugins = ["tests.transport_fixtures"]  # backend, make_glove, glove
pytestmark = pytest.mark.timeout(30)

FAST_BACKOFF = Backoff(initial_s=0.1, max_s=0.4)


def collect(t, duration_s: float, check: SentCheck | None = None) -> list[Received]:
    """Everything received for ``duration_s`` seconds, each checked against what was sent."""
    out = []
    end = time.monotonic() + duration_s
    while (left := end - time.monotonic()) > 0:
        r = t.recv(timeout_s=min(left, 0.1))
        if r is not None:
            out.append(r)
            if check is not None:
                assert check.add(r), f"delivered {r.message} differs from what was sent"
    return out


def wait_for(predicate, timeout_s: float, t=None, sink=None) -> bool:
    """Poll ``predicate`` (draining ``t`` meanwhile) until true or ``timeout_s`` passes."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        if t is not None:
            r = t.recv(timeout_s=0.05)
            if r is not None and sink is not None:
                sink.append(r)
        else:
            time.sleep(0.02)
    return predicate()


def samples(rs: list[Received]) -> list[Received]:
    return [r for r in rs if isinstance(r.message, ImuSample)]


def test_stream_content_times_and_rate(glove):
    url, emu = glove
    check = SentCheck(emu.core)
    with open_transport(url) as t:
        ack = t.start_stream()
        assert isinstance(ack, Ack) and ack.result == Result.OK
        assert ack.command_type == StartStream.MSG_TYPE
        got = samples(collect(t, 1.2, check))
        s = t.stats
        assert t.health is Health.STREAMING
    assert 150 <= len(got) <= 260  # 200 Hz for about 1.2 s after the start
    assert s.frames_lost == 0 and s.crc_errors == 0 and s.framing_errors == 0
    assert 170 <= s.sample_rate_hz <= 230
    assert all(170 <= r <= 230 for r in s.module_rate_hz)
    dev = [r.device_time_us for r in got]
    assert all(b - a == 5000 for a, b in itertools.pairwise(dev))  # 200 Hz grid
    for r in got:
        assert r.sample_host_time is not None
        assert -0.005 <= r.host_time - r.sample_host_time < 0.25  # after it was taken (+- sync)
    assert s.latency_s is not None and s.latency_s < 0.1
    assert t.health is Health.CLOSED
    # SI conversion uses the device's ranges: the hand module at rest reads +g on z
    accel = got[0].message.accel_mps2(t.ranges)
    assert accel[0].tolist() == pytest.approx([0.0, 0.0, 9.81], abs=0.01)


def test_all_commands_answered(glove):
    url, emu = glove
    with open_transport(url) as t:
        info = t.request_info()
        assert isinstance(info, DeviceInfo) and info.n_modules == 6 and info.side == 1
        assert t.ranges.accel_range_g == info.accel_range_g
        assert t.set_rate(500).result == Result.OK
        assert wait_for(lambda: t.device_info.sample_rate_hz == 500, 1.0, t)
        assert emu.core.rate_hz == 500
        with pytest.raises(CommandRejected) as err:
            t.set_rate(20)
        assert err.value.ack.result == Result.BAD_ARGUMENT
        assert err.value.ack.command_type == SetRate.MSG_TYPE
        assert emu.core.rate_hz == 500
        assert t.identify(1500).result == Result.OK
        assert emu.core.identify_until is not None
        rtt = t.ping()
        assert 0 < rtt < 0.5
        t.start_stream()
        got = samples(collect(t, 0.5))
        assert len(got) > 150  # 500 Hz now
        assert t.stop_stream().result == Result.OK
        collect(t, 0.1)  # in flight
        assert samples(collect(t, 0.3)) == []
        assert not emu.core.streaming


def test_time_sync_from_pongs(glove):
    url, emu = glove
    with open_transport(url, ping_interval_s=0.1) as t:
        t.start_stream()
        rs = collect(t, 1.0)
        pongs = [r for r in rs if isinstance(r.message, Pong)]
        assert len(pongs) >= 5  # periodic pings are answered
        s = t.stats
        assert s.rtt_s is not None and 0 < s.rtt_s < 0.05
        assert s.offset_s is not None
        ts = t.time_sync
        assert ts.source == "ping"
        # the mapping puts the device clock "now" within a few ms of the host clock
        now = time.monotonic()  # the emulators run on this clock too
        assert abs(ts.to_host(emu.core.device_time_us(now)) - now) < 0.02


def test_device_clock_wrap(make_glove):
    start = (1 << 32) - 400_000  # the u32 clock wraps 0.4 s after power-up
    g = make_glove(device=DeviceConfig(clock_start_us=start))
    with open_transport(g.url) as t:
        t.start_stream()
        got = samples(collect(t, 1.0))
    raw = [r.message.timestamp_us for r in got]
    dev = [r.device_time_us for r in got]
    assert any(a > b for a, b in itertools.pairwise(raw))  # the raw clock wrapped
    assert all(b - a == 5000 for a, b in itertools.pairwise(dev))  # unwrapped
    assert dev[-1] > 1 << 32
    assert len({r.epoch for r in got}) == 1  # a wrap is not a reboot


def intact_frames(chunks: list[bytes]) -> list[int]:
    """Seqs of the chunks that reached the wire intact and delimited from their predecessor,
    minus those a receiver must drop as duplicate or late (seq not above all before)."""
    out: list[int] = []
    newest = -1
    prev_delimited = True
    for c in chunks:
        if prev_delimited and c.count(0) == 1 and c.endswith(b"\x00"):
            try:
                seq = decode_frame(c).seq
            except ProtocolError:
                seq = -1
            if seq > newest:
                out.append(seq)
            newest = max(newest, seq)
        prev_delimited = c.endswith(b"\x00")
    return out


def test_corrupted_link_delivers_only_intact_frames(make_glove):
    faults = FaultConfig(drop=0.02, corrupt=0.05, delete=0.05, duplicate=0.05, reorder=0.05, seed=7)
    g = make_glove(
        device=DeviceConfig(rate_hz=500), faults=faults, needs=("byte_faults", "frame_faults")
    )
    wire: list[bytes] = []
    g.front_end.frame_tap = wire.append
    check = SentCheck(g.core)
    with open_transport(g.url) as t:
        t.start_stream()
        rs = collect(t, 1.5, check)  # asserts every message equals what was sent
        s = t.stats
        c = t.decoder.counters
    got = samples(rs)
    assert check.mismatches == 0 and check.unknown == 0
    assert len(got) > 0.6 * 500 * 1.3
    seqs = [r.message.seq for r in rs]
    assert all(0 < (b - a) % 65536 < 32768 for a, b in itertools.pairwise(seqs))
    # resynchronisation: every frame that arrived intact after a delimiter was delivered
    last = seqs[-1]
    expected = [q for q in intact_frames(wire) if q <= last]
    missing = sorted(set(expected) - set(seqs))
    assert missing == [], f"{len(missing)} intact frames not delivered: {missing[:10]}"
    assert s.crc_errors + s.framing_errors > 10  # the faults did hit the link
    assert c.duplicates > 0 and c.frames_lost > 0
    assert c.out_of_order > 0


def test_unplug_replug_reconnects_and_streams_on(make_glove):
    g = make_glove(needs=("unplug",))
    states: list[Health] = []
    check = SentCheck(g.core)
    with open_transport(g.url, backoff=FAST_BACKOFF) as t:
        t.on_health(states.append)
        t.start_stream()
        assert samples(collect(t, 0.4, check))
        g.unplug(replug_after_s=0.4)
        assert wait_for(lambda: t.health is Health.DISCONNECTED, 1.0, t)
        assert wait_for(lambda: t.health is Health.STREAMING, 3.0, t)
        after = samples(collect(t, 0.5, check))
        s = t.stats
    assert len(after) > 60  # start_stream was re-sent after the reconnect
    assert s.reconnects == 1 and s.link_losses == 1
    assert s.crc_errors == 0
    i = states.index(Health.DISCONNECTED)
    assert Health.STREAMING in states[:i]
    assert Health.STREAMING in states[i:]
    assert states[-1] is Health.CLOSED


def test_health_states(glove):
    url, _emu = glove
    with open_transport(url, stall_s=0.3) as t:
        assert wait_for(lambda: t.health is Health.IDLE, 1.0, t)  # linked, not streaming
        t.start_stream()
        assert wait_for(lambda: t.health is Health.STREAMING, 1.0, t)
        t.stop_stream()
        assert wait_for(lambda: t.health is Health.IDLE, 1.5, t)
    assert t.health is Health.CLOSED
    assert t.recv(timeout_s=0.1) is None  # closed: returns at once


def test_degraded_while_frames_are_lost(make_glove):
    g = make_glove(faults=FaultConfig(drop=0.2, seed=3), needs=("frame_faults",))
    with open_transport(g.url) as t:
        t.start_stream()
        seen: list[Received] = []
        assert wait_for(lambda: t.health is Health.DEGRADED, 2.0, t, seen)
        s = t.stats
        assert s.frames_lost + s.framing_errors > 0  # CAN: lost frames = incomplete samples


def test_reboot_restarts_the_stream(make_glove):
    g = make_glove(device=DeviceConfig(reboot_at_s=1.3), needs=("reboot",))
    with open_transport(g.url) as t:
        t.start_stream()
        rs = collect(t, 2.4)  # the clock steps back 1.3 s: time sync sees a reboot
        s = t.stats
    got = samples(rs)
    assert g.core.boots == 2
    dev = [r.message.timestamp_us for r in got]
    steps_back = [i for i in range(1, len(dev)) if dev[i] < dev[i - 1]]
    assert len(steps_back) == 1
    after = got[steps_back[0] :]
    assert len(after) > 100  # streaming again within about 0.5 s of the reboot
    assert after[0].host_time - got[steps_back[0] - 1].host_time < 0.5
    assert s.reboots == 1 and s.resyncs >= 1
    assert {r.epoch for r in after} == {got[0].epoch + 1}
    assert any(isinstance(r.message, DeviceStatus) for r in rs)


def test_not_threaded_mode_pumps_inside_recv(glove):
    url, _emu = glove
    with open_transport(url, threaded=False) as t:
        assert t.start_stream().result == Result.OK
        got = samples(collect(t, 0.5))
        assert len(got) > 60
        assert t.ping() > 0


def test_iteration_and_close(glove):
    url, _emu = glove
    t = open_transport(url)
    t.start_stream()
    n = 0
    for r in t.samples():
        assert isinstance(r.message, ImuSample)
        n += 1
        if n == 20:
            t.close()
    assert n == 20  # iteration ends at close
    t.close()  # twice is fine
    assert t.health is Health.CLOSED
