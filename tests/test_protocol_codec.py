"""Codec and StreamDecoder: round trips, counters, resynchronisation, sequence tracking."""

from __future__ import annotations

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import firmware_protocol as fp
from firmware_protocol import _messages, pygen
from firmware_protocol.spec import load_spec
from tests.strategies import any_message


def test_generated_module_is_up_to_date():
    assert pygen.OUTPUT.read_text() == pygen.generate(load_spec()), (
        "run `python -m firmware_protocol.pygen` after editing spec.toml"
    )


@settings(max_examples=300)
@given(any_message)
def test_round_trip_every_message_type(msg):
    frame = fp.encode(msg)
    assert frame.endswith(b"\x00") and b"\x00" not in frame[:-1]
    assert fp.decode_frame(frame) == msg
    decoder = fp.StreamDecoder(direction=None)
    assert decoder.feed(frame) == [msg]
    assert decoder.frames_ok == 1


@settings(max_examples=200)
@given(st.lists(any_message, min_size=1, max_size=20), st.integers(1, 64))
def test_stream_split_anywhere(msgs, chunk):
    data = b"".join(fp.encode(m, seq=i) for i, m in enumerate(msgs))
    decoder = fp.StreamDecoder(direction=None)
    out = []
    for i in range(0, len(data), chunk):
        out += decoder.feed(data[i : i + chunk])
    assert [type(m) for m in out] == [type(m) for m in msgs]
    assert decoder.frames_ok == len(msgs) and decoder.counters.bad_frames == 0


@settings(max_examples=300)
@given(st.binary(max_size=600))
def test_random_bytes_never_raise_and_never_yield(data):
    decoder = fp.StreamDecoder(direction=None)
    # random bytes pass a 32-bit CRC with probability ~2^-32 per candidate frame
    assert decoder.feed(data) == []
    try:
        fp.decode_frame(data)
    except fp.ProtocolError:
        pass
    else:  # pragma: no cover - would need a CRC collision
        pytest.fail("random bytes decoded")


def test_imu_sample_si_accessors():
    ranges = fp.SensorRanges(accel_range_g=8, gyro_range_dps=1000)
    accel = [0] * 18
    accel[2] = 4096  # 1 g on module 0 z at +-8 g full scale
    gyro = [0] * 18
    gyro[3] = 32767
    m = fp.ImuSample(accel=tuple(accel), gyro=tuple(gyro))
    a = m.accel_mps2(ranges)
    g = m.gyro_rps(ranges)
    assert a.shape == (6, 3) and a[0, 2] == pytest.approx(9.80665)
    assert g[1, 0] == pytest.approx(1000 * 3.141592653589793 / 180 * 32767 / 32768)


def test_device_status_si_properties():
    s = fp.DeviceStatus(battery_mv=3712, temperature_cdeg=-1234)
    assert s.battery_v == pytest.approx(3.712)
    assert s.temperature_c == pytest.approx(-12.34)


@pytest.mark.parametrize(
    ("msg", "match"),
    [
        (fp.ImuSample(side=2), "side"),
        (fp.ImuSample(accel=(40000,) + (0,) * 17), "accel"),
        (fp.ImuSample(gyro=(0,) * 17), "needs 18"),
        (fp.SetRate(rate_hz=1.5), "not an integer"),
        (fp.Ping(token=-1), "token"),
        (fp.Ping(seq=70000), "seq"),
    ],
)
def test_encode_rejects_bad_fields(msg, match):
    with pytest.raises(fp.EncodeError, match=match):
        fp.encode(msg)


def _raw_frame(version, msg_type, seq, payload):
    from cobs import cobs
    from crc32c import crc32c

    body = _messages.HEADER_STRUCT.pack(version, msg_type, seq) + payload
    return cobs.encode(body + crc32c(body).to_bytes(4, "little")) + b"\x00"


@pytest.mark.parametrize(
    ("frame", "error", "counter"),
    [
        (_raw_frame(2, 0x01, 0, bytes(83)), fp.VersionError, "version_errors"),
        (_raw_frame(1, 0x7E, 0, b""), fp.UnknownMessageType, "unknown_type"),
        (_raw_frame(1, 0x01, 0, bytes(82)), fp.PayloadLengthError, "length_errors"),
        (
            _raw_frame(1, 0x01, 0, bytes(4) + b"\x09" + bytes(78)),
            fp.FieldValueError,
            "field_errors",
        ),
        (b"\x05\x01\x02\x03\x00", fp.FramingError, "framing_errors"),
        (b"\x03\x01\x00", fp.FramingError, "framing_errors"),
    ],
)
def test_specific_errors_and_counters(frame, error, counter):
    with pytest.raises(error):
        fp.decode_frame(frame)
    decoder = fp.StreamDecoder(direction=None)
    assert decoder.feed(frame) == []
    assert getattr(decoder, counter) == 1


def test_crc_error_on_any_single_bit_flip():
    frame = bytearray(fp.encode(fp.ImuSample(timestamp_us=99, side=1, seq=3)))
    for i in range(len(frame) - 1):
        for bit in range(8):
            bad = bytearray(frame)
            bad[i] ^= 1 << bit
            decoder = fp.StreamDecoder()
            assert decoder.feed(bytes(bad)) == [], (i, bit)


def test_sequence_tracking():
    decoder = fp.StreamDecoder()
    seqs = [0, 1, 2, 5, 5, 4, 6, 40000]
    frames = b"".join(fp.encode(fp.ImuSample(side=1), seq=s) for s in seqs)
    out = [m.seq for m in decoder.feed(frames)]
    # 5 duplicate, 4 late (out of order); 40000 is far behind 6 -> sender restart
    assert out == [0, 1, 2, 5, 6, 40000]
    c = decoder.counters
    assert (c.seq_gaps, c.frames_lost, c.duplicates, c.out_of_order, c.resyncs) == (1, 2, 1, 1, 1)


def test_sequence_wraps():
    decoder = fp.StreamDecoder()
    seqs = [65534, 65535, 0, 1]
    out = decoder.feed(b"".join(fp.encode(fp.ImuSample(side=1), seq=s) for s in seqs))
    assert [m.seq for m in out] == seqs and decoder.seq_gaps == 0


def test_reboot_with_small_counter_resyncs_quickly():
    decoder = fp.StreamDecoder()
    before = list(range(20, 31))
    after = list(range(0, 10))  # the device restarted its counter
    out = decoder.feed(b"".join(fp.encode(fp.ImuSample(side=1), seq=s) for s in before + after))
    got = [m.seq for m in out]
    assert got[: len(before)] == before
    assert got[len(before) :] == after[3:]  # RESYNC_AFTER-1 frames are dropped, then it follows
    assert decoder.resyncs == 1


def test_overlong_garbage_is_discarded_then_resync():
    decoder = fp.StreamDecoder()
    good = fp.encode(fp.ImuSample(side=1, seq=1))
    junk = bytes(random.Random(1).randrange(1, 256) for _ in range(2000))
    out = decoder.feed(junk[:1000]) + decoder.feed(junk[1000:] + b"\x00" + good)
    assert [m.seq for m in out] == [1]
    assert decoder.framing_errors >= 1


def test_direction_filter():
    cmd = fp.encode(fp.SetRate(rate_hz=500, seq=1))
    assert fp.StreamDecoder().feed(cmd) == []
    host_side = fp.StreamDecoder(direction="host_to_device")
    assert host_side.feed(cmd)[0].rate_hz == 500
    with pytest.raises(ValueError, match="direction"):
        fp.StreamDecoder(direction="sideways")
