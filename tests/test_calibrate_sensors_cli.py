"""``oolglove calibrate-sensors`` as a user meets it: the procedure under a real
pseudo-terminal (pexpect reads the screen) against ``oolglove emulate --autopilot
--autopilot-procedure sensors --fast`` on a pty serial link (redone faces: see
tests/test_calibration_sensorcal.py); the written file is a valid profile with the glove's
matrices; ``--jsonl`` events parse and Ctrl-C leaves no file; bad arguments get a clear
error and exit 2."""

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


def test_the_procedure_runs_end_to_end_under_a_pty(tmp_path):
    out = tmp_path / "cal" / "glove.sensors.json"
    with emulator(tmp_path, 5) as (link, truth):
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
    assert child.exitstatus == 0, screen.getvalue()[-2000:]
    assert Path(written) == out
    profile = CalibrationProfile.load(out)
    true = CalibrationProfile.load(truth)
    for est, t in zip(profile.imus, true.imus, strict=True):
        ma = np.array(t.accel_matrix)
        np.testing.assert_allclose(est.accel_matrix, 0.5 * (ma + ma.T), atol=1e-3)
        np.testing.assert_allclose(est.gyro_matrix, t.gyro_matrix, atol=0.02)  # frame: R
    assert profile.quality["sensor_calibration.faces"] == 12
    assert profile.quality["glove_serial"] == DeviceConfig().serial_number  # whose sensors
    report = (tmp_path / "cal" / "glove.sensors.report.txt").read_text()
    assert "PASS" in report and "face_12 attempt 1" in report and "accepted" in report
    assert "gyro  M" in report and "--sensors" in report
    assert sorted(p.name for p in out.parent.iterdir()) == [
        "glove.sensors.json", "glove.sensors.report.txt"]  # fmt: skip
    assert wall < 45  # the fast procedure streams ~30 s


def test_ctrl_c_leaves_no_file_and_jsonl_parses(tmp_path):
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
    assert list(tmp_path.glob("s*")) == []


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["calibrate-sensors", "--out", "x.json"], "give the glove's URL"),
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
