"""What `oolglove calibrate` and `oolglove calibrate-sensors` share besides their rich face
(`oolglove.cli._wizard_face`): the exit codes, the ``--jsonl`` face, the usage error, the
signal hold while files are written, the glove's side, the recording's file name, and the
loop that streams a glove into a procedure (`calibration.pose_machine`) while recording
every message (`calibration.recording`).

Times: ``t`` is the glove's device clock in seconds (``device_time_us * 1e-6``), the same
live and from a recording, so a recorded session re-runs to the same result.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import signal
import sys
import time
from pathlib import Path

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_TIMEOUT, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
#: Seconds without a sample before the procedure fails ("no samples from the glove").
NO_SAMPLES_S = 5.0
#: A sample whose device time is this much (s) before the last one fed means the glove's
#: clock began again (a reboot): the procedure fails. A smaller step back is a repeated or
#: reordered sample: skipped.
CLOCK_BACK_S = 1.0


class UsageError(Exception):
    """A bad argument or file named by the user: exit 2 with the message."""


class Formatter(argparse.HelpFormatter):
    """Keeps the line breaks of an epilog that has them."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        if "\n" in text:
            return "".join(indent + line for line in text.splitlines(keepends=True))
        return super()._fill_text(text, width, indent)


class JsonFace:
    """--jsonl: every procedure event and the command's own (connected, saved, error,
    interrupted) as one JSON object per line on ``out``."""

    def __init__(self, out) -> None:
        self.out = out

    def emit(self, d: dict) -> None:
        self.out.write(json.dumps(d, allow_nan=False, default=str) + "\n")
        self.out.flush()

    def events(self, events) -> None:
        for e in events:
            self.emit(e.as_dict())

    def info(self, text: str) -> None:
        pass

    def error(self, text: str, code: int) -> None:
        self.emit({"event": "error", "message": text, "exit": code})

    def close(self) -> None:
        pass


@contextlib.contextmanager
def signals_held():
    """SIGINT and SIGTERM wait while the files are written (a second or so), so a file is
    either written whole with its report or not at all; yields the signals that came."""
    got = []
    handler = lambda signum, frame: got.append(signum)  # noqa: E731
    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield got
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def reported_side(info) -> str | None:
    """The side a glove's DeviceInfo reports ("left"/"right"), None without one."""
    if info is None:
        return None
    return "left" if info.side == 0 else "right"


def glove_side(requested: str | None, info) -> str:
    """The side to calibrate: ``requested`` (--side) if given, else the glove's, else
    "right". A UsageError when --side is not the side the glove reports."""
    reported = reported_side(info)
    if requested and reported and requested != reported:
        raise UsageError(f"--side {requested}: the glove says it is a {reported} glove")
    return requested or reported or "right"


def session_path(folder: Path, stem: str) -> Path:
    """A new recording's path in ``folder``: ``<stem>.session-<UTC>.mcap``, with ``-2``,
    ``-3``... when one of that second exists."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    path, k = folder / f"{stem}.session-{stamp}.mcap", 1
    while path.exists():
        k += 1
        path = folder / f"{stem}.session-{stamp}-{k}.mcap"
    return path


def feed_frame(procedure, t: float, accel, gyro, temperature_c: float = math.nan) -> list:
    """Feed one frame (``t`` device time s; accel (6, 3) m/s^2, gyro (6, 3) rad/s; the
    glove's last reported temperature, deg C or NaN) to ``procedure`` (a Wizard or
    SensorWizard), guarding its rising-times rule the same way
    live and from a recording: a sample at or before the last one fed by less than
    :data:`CLOCK_BACK_S` is skipped (repeated or reordered), a larger step back fails the
    procedure (the glove's clock began again). Returns the events."""
    last = procedure.last_t
    if t > last:
        return procedure.feed(t, accel, gyro, temperature_c)
    if last - t > CLOCK_BACK_S:
        procedure.abort(
            last,
            f"the glove's clock went back {last - t:.1f} s (did it restart?); start the "
            f"calibration again",
        )
    return []


def replay(procedure, frames, face) -> float | None:
    """Feed a recording's frames (`calibration.recording.SessionFrame`, from `read_session`)
    until the procedure finishes; returns the last frame's time (s), None without frames."""
    t = None
    for frame in frames:
        t = frame.t
        face.events(feed_frame(procedure, *frame))
        if procedure.finished:
            break
    return t


def stream_recorded(glove, procedure, writer, face) -> None:
    """Receive from an open, streaming ``glove`` (`oolglove.transport`) until ``procedure``
    finishes: every message goes into ``writer`` (a `calibration.recording.SessionWriter`),
    every sample, as recorded (with the temperature of the glove's last status message),
    into the procedure, its events to ``face``. No sample for :data:`NO_SAMPLES_S` s fails
    the procedure."""
    from firmware_protocol import DeviceStatus, ImuSample

    last = time.monotonic()
    while not procedure.finished:
        r = glove.recv(timeout_s=0.5)
        now = time.monotonic()
        if r is None:
            if now - last > NO_SAMPLES_S:
                procedure.abort(
                    procedure.last_t,
                    f"no samples from the glove for {NO_SAMPLES_S:g} s "
                    f"({glove.last_error or 'no error'})",
                )
            continue
        if not isinstance(r.message, ImuSample):
            # a device status is recorded with the link's counters of that moment
            writer.add(r, stats=glove.stats if isinstance(r.message, DeviceStatus) else None)
            continue
        last = now
        fed = writer.add(r, r.message.accel_mps2(glove.ranges), r.message.gyro_rps(glove.ranges))
        if fed is not None:
            face.events(feed_frame(procedure, *fed))


def announce_connected(face, url: str, side: str, info, recording: Path) -> None:
    """Tell the face which glove is connected and where its session is recorded (the
    ``connected`` event with ``--jsonl``)."""
    if isinstance(face, JsonFace):
        face.emit({"event": "connected", "url": url, "side": side,
                   "rate_hz": getattr(info, "sample_rate_hz", None),
                   "recording": str(recording)})  # fmt: skip
    else:
        face.info(f"glove {url}: {side}; recording the session to {recording}")


def run_with_face(args, rich_face, body) -> int:
    """Run ``body(args, face)`` with the command's face (``--jsonl``: :class:`JsonFace` on
    stdout, else ``rich_face()``): a UsageError is exit 2 with its message, and the face is
    closed however it ends."""
    face = JsonFace(sys.stdout) if args.jsonl else rich_face()
    try:
        return body(args, face)
    except UsageError as e:
        face.error(str(e), EXIT_USAGE)
        return EXIT_USAGE
    finally:
        face.close()


def interrupted(face, writer, procedure, what: str) -> int:
    """Ctrl-C or SIGTERM during a live run: the recording (``writer``, if it was opened)
    closed as interrupted and kept, the face told that no ``what`` was written; exit 130."""
    if writer is not None:
        writer.close("interrupted", "Ctrl-C or SIGTERM", procedure.takes if procedure else ())
    if isinstance(face, JsonFace):
        face.emit({"event": "interrupted", "recording": str(writer.path) if writer else None})
    else:
        kept = f"; the session recording is kept: {writer.path}" if writer else ""
        face.info(f"interrupted: no {what} written{kept}")
    return EXIT_INTERRUPTED


def link_failed(face, writer, procedure, error: Exception) -> int:
    """The glove's link or a file failed during a live run: the recording closed as failed
    with the reason, the error shown; exit 1."""
    if writer is not None:
        writer.close("failed", str(error), procedure.takes if procedure else ())
    face.error(str(error), EXIT_FAILED)
    return EXIT_FAILED
