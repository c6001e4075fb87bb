"""Capture files and replay://: what inspect --capture records, replay plays back."""

from __future__ import annotations

import time

import pytest

from firmware_protocol import ImuSample, encode
from oolglove.transport import Health, open_transport
from oolglove.transport.capture import (
    MAGIC,
    CaptureFormatError,
    CaptureWriter,
    open_capture,
    read_oolraw,
    register_reader,
)

pytestmark = pytest.mark.timeout(30)


def sample(i: int) -> ImuSample:
    return ImuSample(timestamp_us=5000 * i, side=1, status=(1,) * 6, seq=i)


def write_capture(path, n=50, dt=0.005):
    with CaptureWriter(path) as w:
        for i in range(n):
            w.write(100.0 + i * dt, encode(sample(i)))
    return path


def test_replay_delivers_the_recorded_messages(tmp_path):
    p = write_capture(tmp_path / "a.oolraw")
    with open_transport(f"replay://{p}?speed=0") as t:
        assert t.start_stream() is None  # accepted, not answered
        got = list(t)
        assert t.ended and t.health is Health.CLOSED
    assert [r.message for r in got] == [sample(i) for i in range(50)]
    assert got[3].raw == encode(sample(3))
    assert got[-1].device_time_us == 5000 * 49


def test_replay_keeps_the_recorded_pace(tmp_path):
    p = write_capture(tmp_path / "a.oolraw", n=21, dt=0.02)  # 0.4 s
    t0 = time.monotonic()
    with open_transport(f"replay://{p}") as t:
        n = sum(1 for _ in t)
    assert n == 21 and 0.35 < time.monotonic() - t0 < 1.5


def test_bare_cobs_stream_and_loop(tmp_path):
    p = tmp_path / "raw.bin"
    p.write_bytes(b"".join(encode(sample(i)) for i in range(10)))
    with open_transport(f"replay://{p}") as t:
        assert len(list(t)) == 10
    with open_transport(f"replay://{p}", loop=True) as t:
        got = [t.recv(1.0) for _ in range(25)]
    assert all(r is not None for r in got)


def test_truncated_capture_is_read_up_to_the_damage(tmp_path):
    p = write_capture(tmp_path / "a.oolraw", n=10)
    data = p.read_bytes()
    p.write_bytes(data[:-20])  # a crash mid-record
    assert len(list(read_oolraw(p))) == 9
    bad = tmp_path / "b.oolraw"
    bad.write_bytes(b"NOTMAGIC" + data[8:])
    with pytest.raises(CaptureFormatError, match="bad magic"):
        list(open_capture(bad))
    assert data[:8] == MAGIC


def test_readers_are_pluggable(tmp_path):
    def reader(path):
        yield None, encode(sample(7))

    register_reader(".fake", reader)
    p = tmp_path / "x.fake"
    p.write_bytes(b"")
    with open_transport(f"replay://{p}") as t:
        assert [r.message.seq for r in t] == [7]
