"""PtyEmulator: the serial front end on a real pseudo-terminal."""

from __future__ import annotations

import os
import time

import pytest
import serial

from firmware_protocol import DeviceInfo, ImuSample, StartStream, StreamDecoder, encode
from oolglove.emulator.core import DeviceCore
from oolglove.emulator.pty import PtyEmulator

pytestmark = pytest.mark.timeout(30)


def read_for(port, seconds: float) -> bytes:
    data = b""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        data += port.read(4096)
    return data


def test_link_is_raw_and_answers_commands(tmp_path):
    link = str(tmp_path / "glove")
    with PtyEmulator(DeviceCore(), link_path=link) as emu:
        assert os.path.realpath(link) == emu.device_path
        with serial.Serial(link, timeout=0.05) as port:
            port.write(encode(StartStream(seq=0)))
            msgs = StreamDecoder().feed(read_for(port, 0.3))
    assert any(isinstance(m, DeviceInfo) for m in msgs)
    assert sum(isinstance(m, ImuSample) for m in msgs) > 30
    assert not os.path.lexists(link)  # stop() unplugs


def test_nothing_is_sent_while_no_host_has_the_port_open():
    core = DeviceCore()
    with PtyEmulator(core) as emu:
        with serial.Serial(emu.path, timeout=0.05) as port:
            port.write(encode(StartStream(seq=0)))
            read_for(port, 0.2)
        time.sleep(0.3)  # streaming on, host away: frames are discarded, not queued
        assert emu.tx_dropped > 20
        with serial.Serial(emu.path, timeout=0.05) as port:
            msgs = StreamDecoder().feed(read_for(port, 0.1))
    samples = [m for m in msgs if isinstance(m, ImuSample)]
    # only fresh samples: none from the time the port was closed
    assert samples and samples[0].timestamp_us > core.device_time_us(time.monotonic()) - 200_000


def test_unplug_closes_the_port_and_replug_repoints_the_link(tmp_path):
    link = str(tmp_path / "glove")
    with PtyEmulator(DeviceCore(), link_path=link) as emu:
        port = serial.Serial(link, timeout=0.05)
        emu.unplug(replug_after_s=0.2)
        assert not os.path.lexists(link)
        with pytest.raises(serial.SerialException):
            for _ in range(20):
                port.read(10)
        port.close()
        deadline = time.monotonic() + 2
        while not emu.plugged and time.monotonic() < deadline:
            time.sleep(0.02)
        assert emu.plugged and os.path.realpath(link) == emu.device_path
        with serial.Serial(link, timeout=0.05) as port2:
            port2.write(encode(StartStream(seq=0)))
            assert StreamDecoder().feed(read_for(port2, 0.2))
        assert emu.unplugs == 1
