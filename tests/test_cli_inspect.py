"""``oolglove inspect`` as a user meets it: bad devices, bad files, bad URLs, CAN captures.

The inspector runs as a subprocess; the gloves it opens are real emulators on pseudo-
terminals (serial COBS and slcan) run by the test process.
"""

from __future__ import annotations

import errno
import os
import re
import struct
import subprocess
import sys
import time

import numpy as np
import pytest

from firmware_protocol import ImuSample, encode
from oolglove.emulator.core import DeviceCore
from oolglove.emulator.pty import PtyEmulator
from oolglove.emulator.slcan import SlcanEmulator
from oolglove.transport import (
    BadUrl,
    CannotOpen,
    Health,
    LinkLost,
    create_transport,
    open_transport,
)
from oolglove.transport.capture import MAGIC, RECORD, CaptureWriter, open_capture
from oolglove.transport.errors import open_error
from tests.processes import finish

pytestmark = pytest.mark.timeout(90)

CLI = [sys.executable, "-m", "oolglove.cli.main"]


def inspect(*args, timeout=40, **kw):
    return subprocess.run(
        [*CLI, "inspect", *args], capture_output=True, text=True, timeout=timeout, **kw
    )


def one_line_error(p, code=2):
    """The run failed with ``code`` and a single stderr line, no traceback."""
    assert p.returncode == code, (p.returncode, p.stdout, p.stderr)
    assert "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    return lines[0]


def sample(i: int) -> ImuSample:
    return ImuSample(timestamp_us=5000 * i, side=1, status=(1,) * 6, seq=i)


# ---------------------------------------------------------------- item 2: say why


def test_missing_device_fails_at_once_naming_the_cause(tmp_path):
    t0 = time.monotonic()
    line = one_line_error(inspect(f"serial://{tmp_path / 'ttyACM0'}"))  # no --duration
    assert time.monotonic() - t0 < 15  # at once, not "will keep trying" forever
    assert "no such file or directory" in line
    assert "--wait keeps trying" in line


@pytest.mark.parametrize(
    "path, cause",
    [
        ("/dev/null", "not a serial port (not a tty"),
        ("{tmp}", "is a directory"),
        ("{tmp}/plain.txt", "not a serial port (a regular file"),
    ],
)
def test_a_path_that_is_no_serial_port_fails_at_once(tmp_path, path, cause):
    (tmp_path / "plain.txt").write_text("hello")
    line = one_line_error(inspect("serial://" + path.format(tmp=tmp_path)))
    assert cause in line
    assert "--wait" not in line  # waiting would not help


def test_wait_shows_the_cause_in_the_status_line_and_exits_1(tmp_path):
    url = f"serial://{tmp_path / 'ttyACM0'}"
    p = inspect(url, "--wait", "--duration", "1.2", "--interval", "0.4")
    assert p.returncode == 1 and "Traceback" not in p.stderr
    status = [x for x in p.stdout.splitlines() if x.startswith("connecting ")]
    assert status and all("cause=" in x and "no such file or directory" in x for x in status)
    assert "cause   " in p.stdout  # the final block
    assert "nothing received" in p.stderr and "no such file or directory" in p.stderr


def test_wait_picks_up_a_device_that_appears_later(tmp_path):
    link = tmp_path / "ttyGLOVE"
    proc = subprocess.Popen(
        [*CLI, "inspect", f"serial://{link}", "--wait", "--duration", "4", "--hex"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        time.sleep(1.0)  # the glove is plugged in a second later
        with PtyEmulator(DeviceCore(), link_path=str(link)):
            out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert len([x for x in out.splitlines() if " imu_sample " in x]) > 100


def test_a_second_session_on_one_port_is_told_port_busy(tmp_path):
    link = tmp_path / "ttyGLOVE"
    with (
        PtyEmulator(DeviceCore(), link_path=str(link)),
        open_transport(f"serial://{link}") as first,
    ):
        first.start_stream()
        line = one_line_error(inspect(f"serial://{link}", "--duration", "1"))
        assert "port busy" in line and "--wait" in line
        with pytest.raises(CannotOpen, match="port busy") as exc:
            open_transport(f"serial://{link}")
        assert exc.value.permanent
        # the first session was not disturbed: no CRC errors, no reconnects
        assert first.recv(1.0) is not None
        s = first.stats
        assert s.crc_errors == 0 and s.framing_errors == 0 and s.reconnects == 0


def test_slcan_ports_are_exclusive_too():
    with SlcanEmulator(DeviceCore()) as emu, open_transport(emu.url) as first:
        first.start_stream()
        with pytest.raises(CannotOpen, match="port busy"):
            open_transport(emu.url)
        line = one_line_error(inspect(emu.url, "--duration", "1"))
        assert "port busy" in line
        serial_line = one_line_error(inspect(f"serial://{emu.path}", "--duration", "1"))
        assert "port busy" in serial_line  # serial:// and slcan:// share the lock


@pytest.mark.skipif(os.geteuid() == 0, reason="root opens a mode-000 device anyway")
def test_permission_denied_is_stated(tmp_path):
    with PtyEmulator(DeviceCore()) as emu:
        os.chmod(emu.device_path, 0)
        line = one_line_error(inspect(f"serial://{emu.device_path}"))
    assert "permission denied" in line and "dialout" in line


def test_open_errors_are_classified():
    # the errno -> cause table, for the causes a root test run cannot produce
    e = open_error("serial:///dev/ttyACM0", PermissionError(errno.EACCES, "Permission denied"))
    assert "cannot open: permission denied" in str(e) and e.permanent
    e = open_error("serial:///dev/ttyACM0", OSError(errno.EIO, "Input/output error"))
    assert not e.permanent and "Input/output error" in str(e)


def test_from_python_the_open_fails_not_a_later_command(tmp_path):
    url = f"serial://{tmp_path / 'ttyACM0'}"
    with pytest.raises(CannotOpen, match="no such file or directory"):
        open_transport(url)
    with open_transport(url, wait=True) as t:  # keeps trying; the cause is in the error
        assert t.health is Health.CONNECTING
        assert "no such file or directory" in t.last_error
        assert "no such file or directory" in t.stats.last_error
        with pytest.raises(LinkLost, match=r"not connected.*no such file or directory"):
            t.start_stream()


# ---------------------------------------------------------------- item 3: retried commands


@pytest.mark.parametrize("seed", range(6))
def test_commands_survive_a_lossy_link(seed):
    # 30 % of the device's frames lost, acks included: the same seq is re-sent until acked.
    # Which frames the seeded drops hit depends on timing, so with the default 4 attempts
    # one of these 18 commands would lose every ack in ~1 run of 7 (0.3^4 each); 10 attempts
    # make that ~1e-4 per run without changing what is tested.
    with open_transport(f"sim://right?drop=0.3&seed={seed}&command_attempts=10") as t:
        assert t.start_stream().result == 0
        assert t.identify(10).result == 0
        assert t.stop_stream().result == 0


# ---------------------------------------------------------------- item 5: replay errors


def test_replay_of_a_corrupt_capture_says_where(tmp_path):
    cap = tmp_path / "c.oolraw"
    with CaptureWriter(cap) as w:
        for i in range(20):
            w.write(100 + 0.005 * i, encode(sample(i)))
    good = cap.read_bytes()
    cap.write_bytes(good + RECORD.pack(101.0, 1 << 30) + b"junk")
    p = inspect(f"replay://{cap}?speed=0", "--hex")
    line = one_line_error(p, code=1)
    assert f"corrupt record header at byte {len(good)}" in line
    assert len([x for x in p.stdout.splitlines() if " imu_sample " in x]) == 20


def test_replay_of_a_file_with_a_valid_header_but_corrupt_records(tmp_path):
    cap = tmp_path / "c.oolraw"
    cap.write_bytes(MAGIC + b"\xff" * 40)
    line = one_line_error(inspect(f"replay://{cap}"), code=1)
    assert "corrupt record header at byte 8" in line


def test_replay_of_a_wrong_magic_is_refused(tmp_path):
    cap = tmp_path / "c.oolraw"
    cap.write_bytes(b"OOLRAW2\n" + struct.pack("<dI", 1.0, 2) + b"\x00\x00")
    line = one_line_error(inspect(f"replay://{cap}"))
    assert "not an oolraw capture (bad magic)" in line and "OOLRAW2" in line
    other = tmp_path / "x.bin"
    other.write_bytes(b"OOLRAW9\n")
    assert "bad magic" in one_line_error(inspect(f"replay://{other}"))


def test_replay_of_a_directory_says_it_is_one(tmp_path):
    (tmp_path / "a.oolraw").write_bytes(MAGIC)
    line = one_line_error(inspect(f"replay://{tmp_path}"))
    assert "is a directory, not a capture file" in line and "a.oolraw" in line
    with pytest.raises(IsADirectoryError):
        open_capture(tmp_path)


def test_wrong_can_node_says_where_the_frames_came_from():
    with SlcanEmulator(DeviceCore()) as emu:  # a right glove: node 2
        with open_transport(emu.url) as right:  # someone started it streaming earlier
            right.start_stream()
        p = inspect(f"slcan://{emu.path}?node=1", "--duration", "1.5")
    line = one_line_error(p, code=1)
    m = re.search(
        r"(\d+) CAN frames came from another node \(node 2: \d+\), none from node 1", line
    )
    assert m and int(m.group(1)) > 100, line
    assert "use node=2" in line
    assert re.search(r"^cause   \d+ CAN frames came from another node", p.stdout, re.M)


# ---------------------------------------------------------------- item 6: CAN capture


def test_an_slcan_capture_replays(tmp_path):
    cap = tmp_path / "c.oolraw"
    with SlcanEmulator(DeviceCore()) as emu:
        p = inspect(f"slcan://{emu.path}?node=2", "--duration", "1.5", "--capture", str(cap))
    assert p.returncode == 0, p.stderr
    assert open_capture(cap).info == {"link": "can", "node": 2, "fd": False}
    p = inspect(f"replay://{cap}?speed=0", "--hex")
    assert p.returncode == 0, p.stderr
    frames = [x for x in p.stdout.splitlines() if " imu_sample " in x]
    assert len(frames) > 150
    assert "right glove" in p.stdout and "framing 0" in p.stdout and "crc 0" in p.stdout
    # and the replayed samples are the emulator's, in order
    with open_transport(f"replay://{cap}?speed=0") as t:
        seqs = [r.message.seq for r in t.samples()]
    assert len(seqs) == len(frames) and seqs == sorted(seqs)


def test_a_serial_capture_is_tagged_serial(tmp_path):
    cap = tmp_path / "s.oolraw"
    p = inspect("sim://left", "--duration", "0.6", "--capture", str(cap))
    assert p.returncode == 0, p.stderr
    assert open_capture(cap).info == {"link": "serial"}


# ---------------------------------------------------------------- item 7: capture paths


def test_capture_into_a_missing_folder_is_one_line(tmp_path):
    target = tmp_path / "nonexistent_dir" / "x.oolraw"
    line = one_line_error(inspect("sim://right", "--capture", str(target)))
    assert "--capture" in line and "does not exist" in line
    assert not target.parent.exists()


def test_capture_to_a_directory_is_one_line(tmp_path):
    line = one_line_error(inspect("sim://right", "--capture", str(tmp_path)))
    assert "is a directory" in line


# ---------------------------------------------------------------- item 10: URL options


def test_sim_options_take_dashes_as_the_docs_write_them():
    p = inspect("sim://right?unplug-after=0.3&replug-after=0.2", "--duration", "1.6")
    assert p.returncode == 0, p.stderr
    m = re.findall(r"reconnects (\d+)", p.stdout)
    assert m and int(m[-1]) >= 1


def test_sim_side_option():
    p = inspect("sim://?side=left", "--duration", "0.6")
    assert p.returncode == 0 and "left glove" in p.stdout
    line = one_line_error(inspect("sim://right?side=left"))
    assert "two different sides" in line and "sim://left" in line


def test_replay_speed_must_not_be_negative(tmp_path):
    line = one_line_error(inspect(f"replay://{tmp_path}/x.oolraw?speed=-1"))
    assert "speed=-1: must be a number >= 0" in line and "None" not in line


@pytest.mark.parametrize(
    "url, options, shown",
    [
        ("sim://right", {"drop": np.float64(1.5)}, "drop=1.5: must be a number in 0..1"),
        ("sim://right", {"rate": np.float64(1.5)}, "rate=1.5 is not an integer"),
        ("sim://right", {"rate": np.int64(5000)}, "rate=5000: must be an integer in 50..1000"),
        ("slcan:///dev/x", {"node": np.float64(2.5)}, "node=2.5 is not an integer"),
    ],
)
def test_messages_never_show_numpy_reprs(url, options, shown):
    with pytest.raises(BadUrl) as exc:
        create_transport(url, **options)
    assert shown in str(exc.value)
    assert "np." not in str(exc.value)


def run_on_a_terminal(*args, timeout=30) -> str:
    """``oolglove inspect ARGS`` with its stdout on a pseudo-terminal (80 columns); the text."""
    import fcntl
    import pty
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))
    proc = subprocess.Popen([*CLI, "inspect", *args], stdout=slave, stderr=subprocess.PIPE)
    os.close(slave)
    chunks = []
    try:
        while True:
            try:
                data = os.read(master, 65536)
            except OSError:  # EIO: the child closed the terminal
                break
            if not data:
                break
            chunks.append(data)
        proc.wait(timeout=timeout)
    finally:
        os.close(master)
        if proc.poll() is None:
            proc.kill()
    return b"".join(chunks).decode("utf-8", "replace")


def test_on_a_terminal_the_block_shows_the_cause(tmp_path):
    text = run_on_a_terminal(f"serial://{tmp_path / 'ttyACM0'}", "--wait", "--duration", "1")
    assert "cause   serial://" in text and "no such file or directory" in text
    plain = re.sub(r"\x1b\[[0-9;]*[A-Za-z]", "", text).splitlines()
    block = plain[max(i for i, x in enumerate(plain) if x.startswith("link ")) :]  # the last
    assert any(x.startswith("cause   ") for x in block)
    assert all(len(line) <= 80 for line in block)  # the cause fits the terminal too


def test_on_a_terminal_hex_frames_scroll_above_the_block():
    text = run_on_a_terminal("sim://right", "--hex", "--duration", "1")
    plain = re.sub(r"\x1b\[[0-9;]*[A-Za-z]", "", text)
    assert len(re.findall(r" imu_sample +seq", plain)) > 100
    last = plain.rstrip().splitlines()
    assert last[-1].startswith("sync ") and any(x.startswith("link ") for x in last[-12:])


def test_ctrl_c_stops_with_the_final_block(tmp_path):
    import signal

    cap = tmp_path / "c.oolraw"
    proc = subprocess.Popen(
        [*CLI, "inspect", "sim://right", "--capture", str(cap)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(2.0)
    proc.send_signal(signal.SIGINT)
    out, err = finish(proc, 20.0, "inspect after Ctrl-C")
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    assert "device  right glove" in out  # the final block
    with open_transport(f"replay://{cap}?speed=0") as t:  # and the capture is complete
        assert sum(1 for _ in t.samples()) > 50


def test_a_zero_duration_is_refused_as_by_demo_and_emulate():
    p = inspect("sim://right", "--duration", "0")
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert "argument --duration: 0 is not a duration: it must be > 0 s" in p.stderr
