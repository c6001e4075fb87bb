"""The generated DBC: cantools loads it and decodes our encoder's frames to the right
physical values."""

from __future__ import annotations

import math

import pytest

import firmware_protocol as fp
from firmware_protocol import can as fcan
from firmware_protocol import dbcgen
from firmware_protocol.units import DEFAULT_RANGES

cantools = pytest.importorskip("cantools")


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    path = dbcgen.write(tmp_path_factory.mktemp("dbc"))
    assert path.name == "oolglove_can.dbc"
    return cantools.database.load_file(str(path))


def _sample() -> fp.ImuSample:
    return fp.ImuSample(
        timestamp_us=123456789,
        side=fp.Side.RIGHT,
        status=(1, 3, 5, 9, 1, 0x11),
        accel=tuple(range(-9000, 9000, 1000)),
        gyro=tuple(range(17000, -19000, -2000)),
        seq=0xABCD,
    )


def test_main_writes_file(tmp_path, capsys):
    assert dbcgen.main([str(tmp_path / "out")]) == 0
    assert (tmp_path / "out" / "oolglove_can.dbc").read_text().startswith("VERSION")
    assert dbcgen.main([]) == 2


def test_every_mapped_id_is_in_the_dbc(db):
    ids = {m.frame_id for m in db.messages}
    for node in (1, 2):
        for msg in (_sample(), fp.DeviceInfo(side=1), fp.DeviceStatus(), fp.Pong(), fp.Ack()):
            for fd in (False, True):
                for f in fcan.encode(msg, node, fd=fd):
                    assert f.arbitration_id in ids
        for cmd in (fp.Ping(), fp.StartStream(), fp.StopStream(), fp.SetRate(rate_hz=100)):
            assert fcan.encode(cmd, node)[0].arbitration_id in ids


def test_classical_sample_decodes_to_si(db):
    s = _sample()
    frames = fcan.encode(s, 2)
    head = db.decode_message(frames[0].arbitration_id, frames[0].data)
    assert db.get_message_by_frame_id(frames[0].arbitration_id).name == "R_ImuHead"
    assert head["TimestampUs"] == 123456789 and head["Seq"] == 0xABCD
    assert str(head["Side"]) == "right"
    accel = s.accel_mps2()
    gyro = s.gyro_rps()
    for m in range(6):
        a = db.decode_message(frames[1 + 2 * m].arbitration_id, frames[1 + 2 * m].data)
        g = db.decode_message(frames[2 + 2 * m].arbitration_id, frames[2 + 2 * m].data)
        for k, axis in enumerate("XYZ"):
            assert a[f"Accel{axis}"] == pytest.approx(accel[m, k], abs=1e-9)
            assert g[f"Gyro{axis}"] == pytest.approx(gyro[m, k], abs=1e-9)
        assert a["SeqTag"] == 0xBCD and g["SeqTag"] == 0xBCD
        assert a["Present"] == s.status[m] & 1
        assert a["AccelSaturated"] == (s.status[m] >> 1) & 1
        assert a["Stale"] == (s.status[m] >> 3) & 1
        assert g["StatusHigh"] == s.status[m] >> 4
    # one count at the default range
    assert DEFAULT_RANGES.accel_scale == pytest.approx(16 * 9.80665 / 32768)
    assert DEFAULT_RANGES.gyro_scale == pytest.approx(math.radians(2000) / 32768)


def test_fd_sample_decodes_to_si(db):
    s = _sample()
    a_frame, b_frame = fcan.encode(s, 1, fd=True)
    a = db.decode_message(a_frame.arbitration_id, a_frame.data)
    b = db.decode_message(b_frame.arbitration_id, b_frame.data)
    assert db.get_message_by_frame_id(a_frame.arbitration_id).is_fd
    accel, gyro = s.accel_mps2(), s.gyro_rps()
    for m, mod in enumerate(fcan.MODULE_NAMES):
        name = mod.capitalize()
        assert a[f"Status{name}"] == s.status[m]
        for k, axis in enumerate("XYZ"):
            assert a[f"Accel{axis}{name}"] == pytest.approx(accel[m, k], abs=1e-9)
            assert b[f"Gyro{axis}{name}"] == pytest.approx(gyro[m, k], abs=1e-9)
    assert a["Seq"] == b["Seq"] == 0xABCD and a["TimestampUs"] == 123456789
    assert b["Crc32"] == fcan.sample_crc(s.seq, s.pack_payload())


def test_segmented_messages_decode(db):
    status = fp.DeviceStatus(
        uptime_ms=99, battery_mv=3712, battery_percent=81, temperature_cdeg=-1234,
        imu_errors=5, fifo_overruns=6, tx_dropped=70000, seq=300,
    )  # fmt: skip
    got = {}
    for f in fcan.encode(status, 2):
        got.update(db.decode_message(f.arbitration_id, f.data))
    assert got["UptimeMs"] == 99 and got["TxDropped"] == 70000 and got["Seq"] == 300
    assert got["BatteryV"] == pytest.approx(3.712)
    assert got["TemperatureC"] == pytest.approx(-12.34)
    info = fp.DeviceInfo(1, (2, 3, 4), 0xDEADBEEF, 0, 2, 6, 16, 2000, 500, seq=1)
    got = {}
    for f in fcan.encode(info, 1):
        got.update(db.decode_message(f.arbitration_id, f.data))
    assert got["FirmwareVersion2"] == 4 and got["SerialNumber"] == 0xDEADBEEF
    assert str(got["ImuPart"]) == "icm42688p" and got["SampleRateHz"] == 500
    ping = fcan.encode(fp.Ping(token=0x01020304, seq=7), 2)[0]
    assert db.decode_message(ping.arbitration_id, ping.data)["Token"] == 0x01020304
    assert db.get_message_by_frame_id(ping.arbitration_id).senders == ["Host"]


def test_dbc_text_is_deterministic():
    assert dbcgen.dbc_text() == dbcgen.dbc_text()
