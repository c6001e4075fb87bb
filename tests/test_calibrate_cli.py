"""``oolglove calibrate`` as a user meets it: the wizard under a real pseudo-terminal
(pexpect types the measurements and reads the screen) against ``oolglove emulate
--autopilot --fast`` on a pty serial link; the recorded session re-estimated with
``--non-interactive --from`` gives the same profile; ``--jsonl`` events parse; Ctrl-C
leaves no partial profile; bad arguments and files get a clear error and exit status."""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pexpect
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from calibration import CalibrationError
from calibration.recording import read_session
from oolglove.cli.main import main
from oolglove.emulator.core import DeviceConfig
from oolglove.profile import CalibrationProfile
from tests.processes import finish

pytestmark = pytest.mark.timeout(120)
CLI = [sys.executable, "-m", "oolglove.cli.main"]


@contextlib.contextmanager
def emulator(tmp: Path, seed: int, faults: str | None = None):
    """``oolglove emulate --autopilot --fast`` on a pty with a link in ``tmp``: yields
    (link path, (length mm, breadth mm), true profile path)."""
    link, truth = tmp / f"glove{seed}", tmp / f"truth{seed}.json"
    cmd = [*CLI, "emulate", "--autopilot", "--fast", "--seed", str(seed), "--link", str(link),
           "--autopilot-truth", str(truth)]  # fmt: skip
    cmd += ["--autopilot-faults", faults] if faults else []
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        head = ""
        while "link:" not in head:
            line = proc.stdout.readline()
            if not line:
                raise AssertionError(f"the emulator ended: {proc.stderr.read()}")
            head += line
        m = re.search(r"hand length (\d+) mm, hand breadth (\d+) mm, palm length (\d+) mm", head)
        yield link, (m.group(1), m.group(2), m.group(3)), truth
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _env(folder: Path) -> dict:
    return {**os.environ, "OOLGLOVE_PROFILE_DIR": str(folder), "COLUMNS": "100"}


@pytest.fixture(scope="module")
def pty_run(tmp_path_factory):
    """One whole wizard under a pty, with a take that wobbles (redone)."""
    tmp = tmp_path_factory.mktemp("calib")
    folder = tmp / "profiles"
    with emulator(tmp, 11, "wobble:flat") as (link, (length, breadth, palm), truth):
        t0 = time.monotonic()
        child = pexpect.spawn(
            CLI[0],
            [*CLI[1:], "calibrate", f"serial://{link}", "--person", "ada", "--fast", "--no-png"],
            env=_env(folder), encoding="utf-8", timeout=30, dimensions=(40, 100),
        )  # fmt: skip
        screen = io.StringIO()
        child.logfile_read = screen
        child.expect("Hand length, mm")
        child.sendline(length)
        child.expect("Hand breadth, mm")
        child.sendline(breadth)
        child.expect("Palm length, mm")
        child.sendline(palm)  # the emulator printed it, as a ruler would read it
        child.expect("Pose 1/6: Flat hand")
        for text in ("waiting for movement", "waiting still", "collecting", "redo pose flat",
                     "attempt 2", "take accepted", "Pose 2/6: Thumb up", "Pose 3/6: Palm up",
                     "Pose 4/6: Thumb down", "Pose 5/6: Fingers up", "Pose 6/6: Flex",
                     "now curl and stretch", "estimate: all checks passed"):  # fmt: skip
            child.expect_exact(text)
        child.expect(r"profile written: (\S+)")
        written = child.match.group(1)
        child.expect(pexpect.EOF)
        child.close()
        wall = time.monotonic() - t0
    return {"folder": folder, "child": child, "screen": screen.getvalue(), "truth": truth,
            "profile": Path(written), "wall": wall, "tmp": tmp}  # fmt: skip


def test_the_wizard_runs_end_to_end_under_a_pty(pty_run):
    assert pty_run["child"].exitstatus == 0, pty_run["screen"][-2000:]
    folder = pty_run["folder"]
    assert pty_run["profile"] == folder / "ada-right.json"
    profile = CalibrationProfile.load(pty_run["profile"])
    assert profile.subject == "ada" and profile.quality["gyro_bias"] == "pass"
    true = CalibrationProfile.load(pty_run["truth"])
    err = max(abs(a - b) for e, t in zip(profile.imus, true.imus, strict=True)
              for a, b in zip(e.gyro_bias, t.gyro_bias, strict=True))  # fmt: skip
    assert err < 0.05 * 3.14159 / 180  # deg/s target; true biases up to 3 deg/s
    report = (folder / "ada-right.report.txt").read_text()
    assert "takes:" in report and "redo" in report and "accepted" in report
    assert not (folder / "ada-right.report.png").exists()  # --no-png (drawn by --from below)
    # the glove reports its board temperature (status, 1 Hz): noted beside the gyro bias
    reported = DeviceConfig().temperature_cdeg / 100
    assert profile.quality["gyro_bias.temperature_c"] == pytest.approx(reported)
    (rec,) = folder.glob("ada-right.session-*.mcap")
    info, frames = read_session(rec)
    temps = np.array([f.temperature_c for f in frames])
    assert np.isfinite(temps).mean() > 0.9 and np.nanmax(np.abs(temps - reported)) < 1e-4
    assert (info.procedure, info.person) == ("person", "ada")
    assert info.glove_serial == DeviceConfig().serial_number  # for --from ... --sensors
    assert not [p for p in folder.iterdir() if ".tmp" in p.name or p.name.startswith(".")]
    assert pty_run["wall"] < 40  # the --fast flow (the real one is about 35 s of poses)


def test_from_the_recording_reproduces_the_profile_and_jsonl_parses(pty_run, capsys):
    (rec,) = pty_run["folder"].glob("ada-right.session-*.mcap")
    out = pty_run["tmp"] / "again.json"
    code = main(["calibrate", "--non-interactive", "--from", str(rec), "--person", "ada",
                 "--out", str(out), "--jsonl"])  # fmt: skip
    lines = capsys.readouterr().out.splitlines()
    assert code == 0
    events = [json.loads(line) for line in lines]
    kinds = [e["event"] for e in events]
    assert kinds[0] == "start" and kinds[-2:] == ["finished", "saved"]
    assert {"pose", "state", "progress", "take", "redo", "estimate"} <= set(kinds)
    assert events[-1]["profile"] == str(out)
    png = Path(events[-1]["png"]).read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    live = json.loads(pty_run["profile"].read_text())
    again = json.loads(out.read_text())
    live.pop("created")
    again.pop("created")
    assert again == live


def test_a_sensor_calibration_is_kept_and_a_bad_one_refused(pty_run, capsys):
    from dataclasses import replace

    (rec,) = pty_run["folder"].glob("ada-right.session-*.mcap")
    tmp = pty_run["tmp"]
    # the emulated glove's true matrices stand in for its sensor calibration
    truth = CalibrationProfile.load(pty_run["truth"])
    out = tmp / "with-sensors.json"
    code, text = _run(["calibrate", "--non-interactive", "--from", str(rec), "--person", "ada",
                       "--out", str(out), "--sensors", str(pty_run["truth"])], capsys)  # fmt: skip
    assert code == 0, text
    profile = CalibrationProfile.load(out)
    for est, t in zip(profile.imus, truth.imus, strict=True):
        np.testing.assert_allclose(est.accel_matrix, t.accel_matrix, rtol=0, atol=1e-12)
        np.testing.assert_allclose(est.gyro_matrix, t.gyro_matrix, rtol=0, atol=1e-12)
    assert profile.quality["sensors"] == "pass"
    plain = tmp / "no-matrices.json"
    CalibrationProfile.default("right").save(plain)
    left = tmp / "left-glove.json"
    replace(CalibrationProfile.default("left"), imus=truth.imus).save(left)
    broken = tmp / "broken.json"
    broken.write_text('{"format": "oolglove.profile", "version": 1, "side": "up"}')
    for path, message in ((plain, "no sensitivity matrices"), (left, "a left glove's"),
                          (broken, f"--sensors {broken}: ")):  # fmt: skip
        code, text = _run(["calibrate", "--non-interactive", "--from", str(rec), "--person",
                           "ada", "--out", str(tmp / "x.json"), "--sensors", str(path)],
                          capsys)  # fmt: skip
        assert code == 2 and message in text and "Traceback" not in text, text
        assert not (tmp / "x.json").exists()


def test_a_sensor_calibration_of_another_glove_is_refused(tmp_path, capsys, monkeypatch):
    from dataclasses import replace

    monkeypatch.setenv("OOLGLOVE_PROFILE_DIR", str(tmp_path))
    profile = CalibrationProfile.default("right")
    other = tmp_path / "other.sensors.json"
    matrix = ((1.001, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    replace(profile, imus=tuple(replace(m, gyro_matrix=matrix) for m in profile.imus),
            quality={"glove_serial": DeviceConfig().serial_number + 1}).save(other)  # fmt: skip
    code, text = _run(["calibrate", "sim://right", "--non-interactive", "--hand-length", "190",
                       "--hand-breadth", "85", "--sensors", str(other)], capsys)  # fmt: skip
    want = f"the calibration of glove {DeviceConfig().serial_number + 1}, this is glove"
    assert code == 2 and want in text and "Traceback" not in text, text
    assert not list(tmp_path.glob("*.mcap")) and not list(tmp_path.glob("*-right.json"))


def test_ctrl_c_leaves_no_partial_profile(tmp_path):
    folder = tmp_path / "profiles"
    with emulator(tmp_path, 12) as (link, (length, breadth, _palm), _):
        proc = subprocess.Popen(
            [*CLI, "calibrate", f"serial://{link}", "--person", "bo", "--fast", "--jsonl",
             "--hand-length", length, "--hand-breadth", breadth],
            env=_env(folder), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        events = []
        for line in proc.stdout:
            events.append(json.loads(line))
            if events[-1]["event"] == "state" and events[-1]["state"] == "collecting":
                proc.send_signal(signal.SIGINT)
                break
        rest, err = finish(proc, 20.0, "calibrate after Ctrl-C")
    events += [json.loads(line) for line in rest.splitlines()]
    assert proc.returncode == 130, err
    assert events[-1]["event"] == "interrupted" and "Traceback" not in err
    names = sorted(p.name for p in folder.iterdir())
    assert len(names) == 1 and names[0].endswith(".mcap"), names  # only the recording
    info, frames = read_session(folder / names[0])  # kept, readable, re-runnable
    assert info.person == "bo" and sum(1 for _ in frames) > 100


def test_a_glove_that_reboots_fails_clearly_and_keeps_the_recording(tmp_path, capsys):
    # the device clock begins again at the reboot: the wizard needs rising times
    code, text = _run(["calibrate", "sim://right?motion=autopilot&clock_jump=3",
                       "--non-interactive", "--hand-length", "190", "--hand-breadth", "85",
                       "--dir", str(tmp_path), "--person", "cy"], capsys)  # fmt: skip
    assert code == 1 and "Traceback" not in text, text
    assert "the glove's clock went back 3.0 s (did it restart?)" in text
    (rec,) = tmp_path.glob("cy-right.session-*.mcap")
    assert not list(tmp_path.glob("*.json"))
    # re-run from the recording: the same reason, never a crash
    code, again = _run(["calibrate", "--non-interactive", "--from", str(rec), "--out",
                        str(tmp_path / "p.json")], capsys)  # fmt: skip
    assert code == 1 and "clock went back 3.0 s" in again and not (tmp_path / "p.json").exists()


def _run(argv, capsys):
    code = main(argv)
    cap = capsys.readouterr()
    return code, cap.out + cap.err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["calibrate"], "give the glove's URL"),
        (["calibrate", "sim://right", "--from", "x.mcap", "--non-interactive"], "not both"),
        (["calibrate", "--from", "x.mcap"], "add --non-interactive"),
        (["calibrate", "--non-interactive", "--from", "nope.mcap"], "no such file"),
        (["calibrate", "sim://right", "--hand-length", "190"], "both --hand-length"),
        (["calibrate", "sim://right", "--hand-length", "190", "--hand-breadth", "30"],
         "--hand-breadth 30 mm is outside 50..130 mm"),
        (["calibrate", "sim://right", "--hand-length", "190", "--hand-breadth", "120"],
         "breadth / length"),
        (["calibrate", "sim://right", "--hand-length", "190", "--hand-breadth", "85",
          "--finger-length", "toe=70"], "unknown chain"),
        (["calibrate", "sim://right", "--person", "a/b"], "path separators"),
        (["calibrate", "sim://right", "--palm-length", "95"],
         "--palm-length needs --hand-length"),
        (["calibrate", "sim://right", "--hand-length", "190", "--hand-breadth", "85",
          "--palm-length", "40"], "--palm-length 40 mm is outside 60..140 mm"),
        (["calibrate", "sim://right", "--hand-length", "190", "--hand-breadth", "85",
          "--palm-length", "130"], "palm / length"),
        (["calibrate", "sim://right", "--sensors", "nope.json"], "--sensors nope.json: no such"),
    ],
)  # fmt: skip
def test_usage_errors_exit_2_with_the_reason(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("OOLGLOVE_PROFILE_DIR", str(tmp_path))
    monkeypatch.chdir(tmp_path)
    code, text = _run([*argv, "--non-interactive"] if "--from" not in argv else argv, capsys)
    assert code == 2 and message in text and "Traceback" not in text
    assert not list(tmp_path.glob("*.json"))


@pytest.mark.parametrize("arg", ["--hand-length=abc", "--hand-length=1900", "--finger-length=x"])
def test_bad_measurements_are_argparse_errors(arg, capsys):
    with pytest.raises(SystemExit) as e:
        main(["calibrate", "sim://right", arg])
    assert e.value.code == 2 and "Traceback" not in capsys.readouterr().err


def test_a_file_that_is_not_a_session_is_refused(tmp_path, capsys):
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"not an mcap at all")
    code, text = _run(["calibrate", "--non-interactive", "--from", str(bad)], capsys)
    assert code == 1 and "not an MCAP file" in text
    with pytest.raises(CalibrationError):
        read_session(bad)


def test_a_truncated_recording_keeps_its_samples_and_fails_clearly(pty_run, tmp_path, capsys):
    (rec,) = pty_run["folder"].glob("ada-right.session-*.mcap")
    data = rec.read_bytes()
    cut = tmp_path / "cut.mcap"
    for frac in (0.31, 0.47, 0.5, 0.73):  # anywhere: inside a record, a chunk, a header
        cut.write_bytes(data[: int(len(data) * frac)])
        info, frames = read_session(cut)
        n = sum(1 for _ in frames)
        assert info.side == "right" and n > 200, frac  # the samples before the damage
    cut.write_bytes(data[: len(data) // 3])
    code, text = _run(["calibrate", "--non-interactive", "--from", str(cut), "--out",
                       str(tmp_path / "p.json")], capsys)  # fmt: skip
    assert code == 1 and "ended before the calibration was complete" in text
    assert not (tmp_path / "p.json").exists()


def test_a_hand_edited_profile_names_the_bad_field(pty_run, tmp_path, capsys):
    d = json.loads(pty_run["profile"].read_text())
    assert d["quality"]["gyro_bias"] == "pass"  # the wizard's figures ride along
    d["quality"]["gyro_bias"] = [1, 2]
    bad = tmp_path / "ada-right.json"
    bad.write_text(json.dumps(d))
    code = main(["profile", "check", str(bad)])
    text = capsys.readouterr()
    assert code == 1 and "quality.gyro_bias" in text.out + text.err


@settings(max_examples=15, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.lists(st.tuples(st.integers(0, 200_000), st.integers(0, 255)), min_size=1, max_size=8))
def test_a_corrupted_session_file_is_a_clear_error_or_its_good_part(pty_run, tmp_path, flips):
    (rec,) = pty_run["folder"].glob("ada-right.session-*.mcap")
    data = bytearray(rec.read_bytes()[:200_000])
    for at, value in flips:
        data[at % len(data)] = value
    path = tmp_path / "corrupt.mcap"
    path.write_bytes(bytes(data))
    try:
        _, frames = read_session(path)
        for t, a, g in frames:
            assert a.shape == (6, 3) and g.shape == (6, 3) and np.isfinite(t)
    except CalibrationError as e:
        assert str(path) in str(e)
