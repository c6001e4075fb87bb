"""``oolglove calibrate-sensors`` as a user meets it: the procedure under a real
pseudo-terminal (pexpect reads the screen) against ``oolglove emulate --autopilot
--autopilot-procedure sensors --fast`` on a pty serial link (redone faces: see
tests/test_calibration_sensorcal.py); the written file is a valid profile with the glove's
matrices; the session is recorded and ``--from`` re-runs it to the same file; ``--jsonl``
events parse and Ctrl-C leaves no calibration, only the recording; a truncated recording, a
person's session and a glove that reboots fail clearly; bad arguments exit 2."""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pexpect
import pytest

from calibration.recording import SessionInfo, SessionWriter, read_session
from oolglove.cli.main import main
from oolglove.emulator.core import DeviceConfig
from oolglove.profile import CalibrationProfile
from tests.processes import finish

pytestmark = pytest.mark.timeout(120)
CLI = [sys.executable, "-m", "oolglove.cli.main"]


@contextlib.contextmanager
def emulator(tmp: Path, seed: int, faults: str | None = None):
    """The sensor autopilot (fast) on a pty with a link in ``tmp``: yields (link, truth)."""
    link, truth = tmp / f"glove{seed}", tmp / f"truth{seed}.json"
    cmd = [*CLI, "emulate", "--autopilot", "--autopilot-procedure", "sensors", "--fast",
           "--seed", str(seed), "--link", str(link), "--autopilot-truth", str(truth)]  # fmt: skip
    cmd += ["--autopilot-faults", faults] if faults else []
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        head = ""
        while "link:" not in head:
            line = proc.stdout.readline()
            if not line:
                raise AssertionError(f"the emulator ended: {proc.stderr.read()}")
            head += line
        assert "the sensor calibration's faces" in head
        yield link, truth
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.fixture(scope="module")
def pty_run(tmp_path_factory):
    """One whole procedure under a pty against the sensor autopilot."""
    tmp = tmp_path_factory.mktemp("sensors")
    out = tmp / "cal" / "glove.sensors.json"
    with emulator(tmp, 5) as (link, truth):
        t0 = time.monotonic()
        child = pexpect.spawn(
            CLI[0], [*CLI[1:], "calibrate-sensors", f"serial://{link}", "--out", str(out),
                     "--fast"],
            encoding="utf-8", timeout=30, dimensions=(40, 100),
            env={**os.environ, "COLUMNS": "100"},
        )  # fmt: skip
        screen = io.StringIO()
        child.logfile_read = screen
        child.expect_exact("Face 1/12: Back of the hand up")
        for text in ("waiting for movement", "waiting still", "collecting", "take accepted",
                     "Face 2/12: Palm up", "Face 3/12: Fingertips up", "Face 12/12",
                     "estimate: all checks passed"):  # fmt: skip
            child.expect_exact(text)
        child.expect(r"sensor calibration written: (\S+)")
        written = child.match.group(1)
        child.expect(pexpect.EOF)
        child.close()
        wall = time.monotonic() - t0
    return {"child": child, "screen": screen.getvalue(), "out": out, "written": Path(written),
            "truth": truth, "wall": wall, "tmp": tmp}  # fmt: skip


def test_the_procedure_runs_end_to_end_under_a_pty(pty_run):
    child, out = pty_run["child"], pty_run["out"]
    assert child.exitstatus == 0, pty_run["screen"][-2000:]
    assert pty_run["written"] == out
    profile = CalibrationProfile.load(out)
    true = CalibrationProfile.load(pty_run["truth"])
    for est, t in zip(profile.imus, true.imus, strict=True):
        ma = np.array(t.accel_matrix)
        np.testing.assert_allclose(est.accel_matrix, 0.5 * (ma + ma.T), atol=1e-3)
        np.testing.assert_allclose(est.gyro_matrix, t.gyro_matrix, atol=0.02)  # frame: R
    assert profile.quality["sensor_calibration.faces"] == 12
    assert profile.quality["glove_serial"] == DeviceConfig().serial_number  # whose sensors
    reported = DeviceConfig().temperature_cdeg / 100  # the status messages' board temperature
    assert profile.quality["gyro_bias.temperature_c"] == pytest.approx(reported)
    report = (out.parent / "glove.sensors.report.txt").read_text()
    assert "PASS" in report and "face_12 attempt 1" in report and "accepted" in report
    assert "gyro  M" in report and "--sensors" in report
    names = sorted(p.name for p in out.parent.iterdir())
    assert names[:2] == ["glove.sensors.json", "glove.sensors.report.txt"] and len(names) == 3
    assert names[2].startswith("glove.sensors.session-") and names[2].endswith(".mcap")
    assert pty_run["wall"] < 45  # the fast procedure streams ~30 s


def test_the_recorded_session_re_runs_to_the_same_calibration(pty_run, capsys):
    (rec,) = pty_run["out"].parent.glob("glove.sensors.session-*.mcap")
    info, frames = read_session(rec)
    assert (info.procedure, info.side, info.timing) == ("sensors", "right", "fast")
    assert info.glove_serial == DeviceConfig().serial_number and sum(1 for _ in frames) > 4000
    again = pty_run["tmp"] / "again.json"
    code = main(["calibrate-sensors", "--from", str(rec), "--out", str(again), "--jsonl"])
    events = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert code == 0 and [e["event"] for e in events][-2:] == ["finished", "saved"]
    assert "recording" not in events[-1]  # a re-run records nothing new
    live, rerun = json.loads(pty_run["out"].read_text()), json.loads(again.read_text())
    live.pop("created")
    rerun.pop("created")
    assert rerun == live  # the serial number too: it came from the recording
    assert (pty_run["tmp"] / "again.report.txt").read_text().startswith(
        "oolglove sensor calibration: PASS")  # fmt: skip


def test_a_truncated_recording_fails_clearly_and_writes_nothing(pty_run, tmp_path, capsys):
    (rec,) = pty_run["out"].parent.glob("glove.sensors.session-*.mcap")
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(rec.read_bytes()[: rec.stat().st_size // 2])
    code = main(["calibrate-sensors", "--from", str(cut), "--out", str(tmp_path / "s.json")])
    cap = capsys.readouterr()
    assert code == 1 and "ended before the sensor calibration was complete" in cap.out + cap.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cut.mcap"]


def _empty_session(path: Path, procedure: str) -> Path:
    SessionWriter(path, SessionInfo("right", "ada", None, "fast", procedure)).close("ok")
    return path


def test_a_session_of_the_other_procedure_names_the_right_command(tmp_path, capsys):
    person = _empty_session(tmp_path / "ada-right.session-x.mcap", "person")
    code = main(["calibrate-sensors", "--from", str(person), "--out", str(tmp_path / "s.json")])
    text = "".join(capsys.readouterr())
    assert code == 2 and "a person's calibration session" in text
    assert f"oolglove calibrate --non-interactive --from {person}" in text
    sensors = _empty_session(tmp_path / "glove.sensors.session-x.mcap", "sensors")
    code = main(["calibrate", "--non-interactive", "--from", str(sensors), "--out",
                 str(tmp_path / "p.json")])  # fmt: skip
    text = "".join(capsys.readouterr())
    assert code == 2 and "sensor calibration" in text
    assert f"oolglove calibrate-sensors --from {sensors} --out PATH" in text
    code = main(["calibrate-sensors", "--from", str(sensors), "--out", str(tmp_path / "s.json"),
                 "--side", "left"])  # fmt: skip
    text = "".join(capsys.readouterr())
    assert code == 2 and "--side left: the recording is of the right glove" in text
    assert sorted(p.name for p in tmp_path.iterdir()) == [person.name, sensors.name]


def test_a_glove_that_reboots_fails_clearly_and_keeps_the_recording(tmp_path, capsys):
    out = tmp_path / "s.json"
    url = "sim://right?motion=autopilot&procedure=sensors&clock_jump=3"
    code = main(["calibrate-sensors", url, "--out", str(out), "--jsonl"])
    events = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert code == 1 and events[-1]["event"] == "error", events[-3:]
    assert "clock went back 3.0 s (did it restart?)" in events[-1]["message"]
    assert not out.exists()
    (rec,) = tmp_path.glob("s.session-*.mcap")
    assert sum(1 for _ in read_session(rec)[1]) > 500  # the samples on both sides of it


def test_ctrl_c_leaves_no_calibration_and_jsonl_parses(tmp_path):
    out = tmp_path / "s.json"
    with emulator(tmp_path, 6) as (link, _):
        proc = subprocess.Popen(
            [*CLI, "calibrate-sensors", f"serial://{link}", "--out", str(out), "--fast",
             "--jsonl"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        events = []
        for line in proc.stdout:
            events.append(json.loads(line))
            if events[-1]["event"] == "state" and events[-1]["state"] == "collecting":
                proc.send_signal(signal.SIGINT)
                break
        rest, err = finish(proc, 20.0, "calibrate-sensors after Ctrl-C")
    events += [json.loads(line) for line in rest.splitlines()]
    assert proc.returncode == 130, err
    kinds = [e["event"] for e in events]
    assert kinds[:3] == ["connected", "start", "pose"] and kinds[-1] == "interrupted"
    assert "state" in kinds and "Traceback" not in err
    (rec,) = tmp_path.glob("s*")  # no calibration, only the session recording
    assert rec.name.startswith("s.session-") and events[-1]["recording"] == str(rec)
    info, frames = read_session(rec)  # kept, readable, re-runnable
    assert info.procedure == "sensors" and sum(1 for _ in frames) > 100


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["calibrate-sensors", "--out", "x.json"], "give the glove's URL"),
        (["calibrate-sensors", "sim://right", "--from", "x.mcap", "--out", "x.json"],
         "not both"),
        (["calibrate-sensors", "--from", "x.mcap", "--out", "x.json"],
         "--from x.mcap: no such file"),
        (["calibrate-sensors", "sim://right"], "give --out PATH"),
        (["calibrate-sensors", "sim://right", "--out", "."], "is a folder"),
        (["calibrate-sensors", "sim://right", "--out", "f.json/x.json"], "is not a folder"),
        (["calibrate-sensors", "sim://left", "--out", "s.json", "--side", "right"],
         "the glove says it is a left glove"),
    ],
)  # fmt: skip
def test_usage_errors_exit_2_with_the_reason(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "f.json").write_text("{}")
    code = main(argv)
    cap = capsys.readouterr()
    assert code == 2 and message in cap.out + cap.err and "Traceback" not in cap.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.json"]
