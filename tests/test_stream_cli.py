"""``oolglove stream`` as a user runs it: subprocesses on loopback Zenoh, signals, errors."""

from __future__ import annotations

import json
import signal
import subprocess
import sys

import pytest

from oolglove.bus import BusConfig, Subscriber, keys, open_session
from tests.bus_fixtures import free_port, listen_config, wait_for
from tests.processes import finish

pytestmark = pytest.mark.timeout(90)

CLI = [sys.executable, "-m", "oolglove.cli.main", "stream"]


def run(*args, timeout=30):
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout)


def one_line_usage_error(p) -> str:
    """The one error line of exit status 2 (argparse's own errors come after its usage)."""
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    assert "Traceback" not in p.stderr, p.stderr
    lines = p.stderr.strip().splitlines()
    if lines[0].startswith("usage:"):
        lines = [ln for ln in lines if not ln.startswith((" ", "usage:"))]
    assert len(lines) == 1 and lines[0].startswith("oolglove stream: error: "), p.stderr
    return lines[0]


def test_usage_errors_are_one_line_with_exit_2(tmp_path):
    bus = ["--listen", f"tcp/127.0.0.1:{free_port()}", "--no-scouting"]
    assert "unknown" in one_line_usage_error(run("nope://x", *bus)).lower()
    bad = tmp_path / "bad.json5"
    bad.write_text("{ mode: 'peer', listen: { endpoints: [ }")
    line = one_line_usage_error(run("sim://right", "--zenoh-config", str(bad)))
    assert line.startswith("oolglove stream: error: zenoh config") and str(bad) in line
    line = one_line_usage_error(run("sim://right", "--zenoh-config", str(tmp_path / "none")))
    assert "no such file" in line
    line = one_line_usage_error(run("--glove", "right", *bus))
    assert "NAME=URL" in line
    line = one_line_usage_error(run("sim://right", "--profile", str(tmp_path / "x.json"), *bus))
    assert "x.json: cannot read" in line
    line = one_line_usage_error(run("sim://right", "--listen", "127.0.0.1:7447"))
    assert "not a Zenoh endpoint" in line
    from oolglove.profile import CalibrationProfile

    left = tmp_path / "left.json"
    CalibrationProfile.default("left").save(left)
    line = one_line_usage_error(run("sim://right", "--name", "right", "--profile", str(left), *bus))
    assert "glove named 'right' cannot stream a left hand" in line


def test_a_zenoh_port_in_use_is_a_one_line_error():
    port = free_port()
    holder = open_session(listen_config(port))
    try:
        p = run("sim://right", "--listen", f"tcp/127.0.0.1:{port}", "--no-scouting")
    finally:
        holder.close()
    line = one_line_usage_error(p)
    assert line.startswith("oolglove stream: error: cannot open a zenoh session")


def _start(*args):
    return subprocess.Popen([*CLI, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip


def _stop(p, sig):
    """Send sig and wait up to 20 s; a streamer that does not stop is killed (never left
    running after the test) and the test fails saying so."""
    p.send_signal(sig)
    out, err = finish(p, 20.0, f"the streamer, sent {sig!r},")
    return p.returncode, out, err


def _sides_seen(ports):
    """A subscriber connected to the streamers' ports: which sides arrive on which keys."""
    session = open_session(BusConfig.loopback(connect_ports=ports))
    seen: dict[str, set] = {}
    sub = Subscriber(session, "oolglove/*/keypoints",
                     lambda r: seen.setdefault(r.key, set()).add(r.message.side))  # fmt: skip
    return session, sub, seen


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_two_gloves_in_one_process_end_cleanly_with_a_summary(sig):
    port = free_port()
    p = _start("--glove", "right=sim://right?rate=100", "--glove", "left=sim://left?rate=100",
               "--listen", f"tcp/127.0.0.1:{port}", "--no-scouting", "--quiet")  # fmt: skip
    session = None
    try:
        session, sub, seen = _sides_seen([port])
        ok = wait_for(lambda: len(seen) == 2, timeout=20)
        assert ok, (seen, p.poll())
        sub.close()
    finally:
        code, out, err = _stop(p, sig)
        if session is not None:
            session.close()
    assert seen == {keys.keypoints("right"): {"right"}, keys.keypoints("left"): {"left"}}
    assert code == 0, (out, err)
    assert "Traceback" not in err
    ended = "interrupted (Ctrl-C)" if sig == signal.SIGINT else "stopped by SIGTERM"
    assert f"stream {ended}" in out
    for glove in ("right", "left"):
        assert f"glove {glove} ({glove}): " in out


def test_two_gloves_in_two_processes(tmp_path):
    ports = [free_port(), free_port()]
    procs = [
        _start("sim://right?rate=100", "--name", "right", "--listen",
               f"tcp/127.0.0.1:{ports[0]}", "--no-scouting", "--duration", "30"),
        _start("sim://left?rate=100", "--listen", f"tcp/127.0.0.1:{ports[1]}", "--no-scouting",
               "--side", "left", "--name", "left", "--duration", "30"),
    ]  # fmt: skip
    session = None
    try:
        session, sub, seen = _sides_seen(ports)
        assert wait_for(lambda: len(seen) == 2, timeout=20), seen
        sub.close()
    finally:
        results = [_stop(p, signal.SIGTERM) for p in procs]
        if session is not None:
            session.close()
    assert seen == {keys.keypoints("right"): {"right"}, keys.keypoints("left"): {"left"}}
    for code, out, err in results:
        assert code == 0 and "stream stopped by SIGTERM" in out, (code, out, err)
        assert json.dumps(out)  # printable summary
