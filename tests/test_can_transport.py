"""CAN transports against the emulated glove: python-can virtual bus in-process, and slcan
over a pseudo-terminal (an emulated USB-CAN adapter), classical and FD."""

from __future__ import annotations

import contextlib
import itertools
import os
import time

import pytest
import serial

import firmware_protocol as fp
from firmware_protocol import can as fcan
from oolglove.emulator import slcan as slcan_mod
from oolglove.emulator.core import DeviceConfig, DeviceCore
from oolglove.emulator.faults import FaultConfig
from oolglove.emulator.slcan import (
    SlcanEmulator,
    VirtualCanEmulator,
    frame_to_slcan,
    parse_transmit,
)
from oolglove.transport import BadUrl, CommandRejected, Health, LinkLost, open_transport
from oolglove.transport.can import CanTransport, SlcanTransport

_channels = itertools.count()


@contextlib.contextmanager
def can_link(kind: str, core: DeviceCore, **kw):
    """An emulated glove reachable at the yielded (url, emulator): kind is virtual,
    virtual-fd, slcan or slcan-fd."""
    fd = kind.endswith("-fd")
    if kind.startswith("virtual"):
        emu = VirtualCanEmulator(
            core, f"oolglove-test-{os.getpid()}-{next(_channels)}", fd=fd, **kw
        )
    else:
        emu = SlcanEmulator(core, fd=fd, **kw)
    with emu:
        yield emu.url, emu


KINDS = ["virtual", "virtual-fd", "slcan", "slcan-fd"]


def _collect(glove, n: int, timeout_s: float = 5.0) -> list:
    out = []
    end = time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < end:
        r = glove.recv(0.2)
        if r is not None and isinstance(r.message, fp.ImuSample):
            out.append(r)
    return out


@pytest.mark.parametrize("kind", KINDS)
def test_commands_and_streaming(kind):
    rate = 500 if kind.endswith("fd") else 400  # classical 1 Mbit/s: 500 Hz is 88 % load
    core = DeviceCore(DeviceConfig(rate_hz=rate), record=10000)
    with can_link(kind, core) as (url, emu), open_transport(url, ping_interval_s=0.1) as g:
        assert isinstance(g, CanTransport)
        info = g.request_info()
        assert info is not None and info.sample_rate_hz == rate and info.side == fp.Side.RIGHT
        assert g.ping() < 0.5
        assert g.identify(100).result == fp.Result.OK
        with pytest.raises(CommandRejected):
            g.set_rate(5000)
        assert g.start_stream().command_type == fp.StartStream.MSG_TYPE
        got = _collect(g, 200)
        assert len(got) == 200
        for r in got:
            assert core.emitted[r.message.seq] == r.message  # exact, every field
            assert fcan.frames_from_bytes(r.raw)  # raw carries the CAN frames
        seqs = [r.message.seq for r in got]
        assert seqs == sorted(seqs)
        assert g.stop_stream().result == fp.Result.OK
        stats = g.stats
        assert stats.crc_errors == 0 and stats.framing_errors == 0 and stats.frames_lost == 0
        assert emu.glove.bus_dropped == 0
        assert stats.rtt_s is not None
        assert g.health in (Health.STREAMING, Health.IDLE, Health.DEGRADED)


@pytest.mark.parametrize("kind", ["virtual-fd", "slcan-fd"])
def test_set_rate_over_can(kind):
    core = DeviceCore(DeviceConfig(rate_hz=200))
    with can_link(kind, core) as (url, _emu), open_transport(url) as g:
        g.set_rate(1000)
        g.start_stream()
        got = _collect(g, 300)
        assert len(got) == 300
        dt = (got[-1].message.timestamp_us - got[0].message.timestamp_us) / 299
        assert dt == pytest.approx(1000, rel=0.01)
        assert g.device_info.sample_rate_hz == 1000


def test_lossy_virtual_bus_never_delivers_a_corrupted_sample():
    core = DeviceCore(DeviceConfig(rate_hz=500), record=20000)
    faults = FaultConfig(drop=0.01, duplicate=0.02, reorder=0.02, seed=4)
    with (
        can_link("virtual", core, faults=faults) as (url, _emu),
        open_transport(url, ping_interval_s=0.1) as g,
    ):
        g.start_stream(timeout_s=3.0)
        got = _collect(g, 300)
        assert len(got) == 300
        for r in got:
            assert core.emitted[r.message.seq] == r.message
        c = g.decoder.counters
        assert c.incomplete > 0 and c.duplicate_frames > 0
        assert g.stats.frames_lost > 0


def test_two_gloves_share_one_virtual_bus():
    channel = f"oolglove-two-{os.getpid()}"
    left = DeviceCore(DeviceConfig(side=fp.Side.LEFT, rate_hz=200))
    right = DeviceCore(DeviceConfig(side=fp.Side.RIGHT, rate_hz=200))
    with (
        VirtualCanEmulator(left, channel) as el,
        VirtualCanEmulator(right, channel),
        open_transport(f"can://virtual/{channel}?side=left") as gl,
        open_transport(f"can://virtual/{channel}?node=2") as gr,
    ):
        assert el.node == 1 and gl.node == 1 and gr.node == 2
        gl.start_stream()
        gr.start_stream()
        a, b = _collect(gl, 100), _collect(gr, 100)
        assert {r.message.side for r in a} == {fp.Side.LEFT}
        assert {r.message.side for r in b} == {fp.Side.RIGHT}
        assert gl.decoder.counters.other_node > 0
        assert gl.stats.frames_lost == 0 and gr.stats.frames_lost == 0


def test_slcan_reconnects_after_unplug(tmp_path):
    link = str(tmp_path / "ttyCAN")
    core = DeviceCore(DeviceConfig(rate_hz=200))
    with (
        SlcanEmulator(core, link_path=link) as emu,
        open_transport(f"slcan://{link}", ping_interval_s=0.1) as g,
    ):
        g.start_stream()
        assert len(_collect(g, 20)) == 20
        emu.unplug(replug_after_s=0.3)
        end = time.monotonic() + 5
        while g.stats.link_losses == 0 and time.monotonic() < end:
            g.recv(0.05)
        assert g.stats.link_losses == 1
        got = _collect(g, 20, timeout_s=8.0)  # the base re-sends start_stream after relinking
        assert len(got) == 20
        assert g.stats.reconnects >= 1


def test_slcan_open_sequence_is_what_python_can_sends():
    core = DeviceCore()
    with SlcanEmulator(core, fd=True) as emu, open_transport(emu.url) as g:
        assert isinstance(g, SlcanTransport)
        g.ping()
        assert emu.bitrate_code == "S8" and emu.data_bitrate_code == "Y5"
        assert emu.channel_open and not emu.listen_only
        assert emu.commands[-1] == "O"
    assert not emu.plugged


def test_slcan_emulator_protocol():
    with SlcanEmulator(DeviceCore()) as emu:
        port = serial.serial_for_url(emu.path, timeout=0.5)
        try:

            def ask(cmd: bytes) -> bytes:
                port.reset_input_buffer()
                port.write(cmd + b"\r")
                time.sleep(0.05)
                return port.read(port.in_waiting or 1)

            assert ask(b"V") == b"V1013\r"
            assert ask(b"N") == b"NOOL1\r"
            assert ask(b"S8") == b"\r"
            assert ask(b"t0110") == b"\a"  # channel closed
            assert ask(b"Q") == b"\a"
            assert ask(b"O") == b"\r"
            assert ask(b"S6") == b"\a"  # no bit rate change while open
            ping = fcan.encode(fp.Ping(token=0x55, seq=3), emu.node)[0]
            reply = ask(frame_to_slcan(ping)[:-1])
            lines = reply.split(b"\r")
            assert lines[0] == b"z"
            frames = [parse_transmit(x.decode()) for x in lines[1:] if x.startswith(b"t")]
            dec = fcan.CanDecoder(emu.node)
            msgs = [m for f in frames for m in dec.feed(f)]
            assert any(isinstance(m, fp.Pong) and m.token == 0x55 for m in msgs)
            assert ask(b"C") == b"\r"
        finally:
            port.close()


def test_slcan_line_codec():
    f = fcan.CanFrame(0x123, bytes(range(48)), True)
    line = frame_to_slcan(f)
    assert line.startswith(b"b123E") and line.endswith(b"\r")
    p = parse_transmit(line[:-1].decode())
    assert (p.arbitration_id, p.data, p.is_fd) == (0x123, f.data, True)
    c = parse_transmit("t7FF2ABCD")
    assert (c.arbitration_id, c.data, c.is_fd) == (0x7FF, b"\xab\xcd", False)
    e = parse_transmit("T1FFFFFFF100")
    assert e.is_extended_id
    for bad in ("t12", "t1239", "t1232AB", "d123Z"):
        with pytest.raises((ValueError, IndexError)):
            parse_transmit(bad)


@pytest.mark.parametrize(
    "url",
    [
        "can://virtual",
        "can://nosuchinterface/x",
        "can://virtual/x?node=16",
        "can://virtual/x?side=middle",
        "can://virtual/x?colour=red",
        "slcan://",
        "slcan:///dev/null?bitrate=123",
        "slcan:///dev/null?data_bitrate=5000000",
        "slcan:///dev/null?fd=1&data_bitrate=4000000",
    ],
)
def test_bad_urls(url):
    with pytest.raises(BadUrl):
        open_transport(url, reconnect=False)


def test_url_options():
    from oolglove.transport import create_transport

    t = create_transport("can://virtual/x?side=left&fd=1")
    assert (t.interface, t.channel, t.node, t.fd) == ("virtual", "x", 1, True)
    s = create_transport("slcan:///dev/ttyACM1?bitrate=500000&fd=1&node=5")
    assert (s.path, s.bitrate, s.data_bitrate, s.node) == ("/dev/ttyACM1", 500000, 5000000, 5)


def test_missing_adapter_is_link_lost():
    with pytest.raises(LinkLost):
        open_transport("slcan:///dev/nonexistent-oolglove-adapter", reconnect=False)


def test_socketcan_without_kernel_support_is_link_lost():
    import socket

    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except OSError:
        with pytest.raises(LinkLost):
            open_transport("can://socketcan/vcan0", reconnect=False)
        pytest.skip("no SocketCAN (vcan) in this kernel")
    try:
        import can

        can.Bus(interface="socketcan", channel="vcan0").shutdown()
    except OSError:
        pytest.skip("no SocketCAN (vcan) in this kernel")
    core = DeviceCore()
    emu = VirtualCanEmulator(core)  # not on vcan: only the host side is exercised
    del emu
    with open_transport("can://socketcan/vcan0", reconnect=False) as g:
        assert g.connected


def test_run_slcan_emulator_prints_url():
    import io

    out = io.StringIO()
    emu = slcan_mod.run_slcan_emulator(DeviceCore(DeviceConfig(side=fp.Side.LEFT)), 0.05, out=out)
    assert "slcan://" in out.getvalue() and "node=1" in out.getvalue()
    assert not emu.plugged and emu.frames_sent == 0


def test_classical_bus_at_1000_hz_drops_whole_samples():
    """13 frames at 1 kHz need 175 % of a 1 Mbit/s bus: the glove drops samples, and the
    host sees sequence gaps, never incomplete samples."""
    core = DeviceCore(DeviceConfig(rate_hz=1000), record=20000)
    with can_link("virtual", core) as (url, emu), open_transport(url) as g:
        g.start_stream()
        got = _collect(g, 200)
        assert len(got) == 200
        for r in got:
            assert core.emitted[r.message.seq] == r.message
        assert emu.glove.bus_dropped > 0
        assert g.decoder.counters.incomplete == 0 and g.stats.frames_lost > 0


@pytest.mark.parametrize("kind", ["virtual", "slcan"])
def test_a_second_host_session_is_obeyed(kind):
    """A new host starts its command counter at 0 again: the glove must still answer."""
    core = DeviceCore()
    with can_link(kind, core) as (url, _emu):
        for _ in range(2):
            with open_transport(url, ping_interval_s=0) as g:
                assert g.request_info() is not None
                assert g.start_stream().result == fp.Result.OK
                assert len(_collect(g, 5)) == 5
                g.stop_stream()
