"""``oolglove calibrate-sensors URL --out PATH``: the glove's sensor calibration.

The logic (twelve still faces, the turns between them, the estimate) is
`calibration.sensorcal`; this module is its face: a `rich` terminal view (each face with its
instruction, the states waiting for movement -> waiting still -> collecting -> done, a
progress bar, redo requests), or ``--jsonl`` (one JSON event per line on stdout). The
result is a profile JSON holding the glove's full accelerometer and gyroscope sensitivity
matrices and biases (default geometry and mounts: it belongs to the glove, not to a person),
written atomically (Ctrl-C or SIGTERM leave no partial file) with a short text report
beside it (``PATH`` without its suffix + ``.report.txt``). Every person's calibration of
that glove then uses it (``estimate_profile(..., sensors=PROFILE)``). Every live session is
recorded beside the file (``PATH`` without its suffix + ``.session-<UTC>.mcap``,
`calibration.recording`, also when it fails or is interrupted), and ``--from RECORDING``
re-runs the procedure on one, to the same result.
"""

from __future__ import annotations

import argparse
import contextlib
from pathlib import Path

from oolglove.cli._calibration_cli import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_TIMEOUT,
    Formatter,
    JsonFace,
    UsageError,
    announce_connected,
    glove_side,
    interrupted,
    link_failed,
    replay,
    run_with_face,
    session_path,
    signals_held,
    stream_recorded,
)
from oolglove.cli._wizard_face import RichWizardFace

EPILOG = """\
what to do: hold the glove still in twelve orientations, one after the other (on the hand,
the hand rigid with the fingers straight and together, or strapped to a box), turning it
smoothly from one to the next; the screen suggests which side to put up next, any
orientation not held yet is accepted. About a minute.

examples:
  oolglove calibrate-sensors serial:///dev/ttyACM0 --out glove-7.sensors.json
  oolglove calibrate-sensors serial://PATH --out /tmp/s.json --jsonl
  oolglove calibrate-sensors --from glove-7.sensors.session-....mcap --out /tmp/s.json

files (PATH without its suffix: BASE):
  PATH                          the sensor calibration (a profile JSON; replaced atomically)
  BASE.report.txt               the report: every check and the matrices
  BASE.session-<UTC>.mcap       the recorded session (also when it failed or was interrupted)

exit status:
  0    sensor calibration written
  1    calibration failed (a face failed too often, a check failed), the glove or a file
       failed (no samples, cannot write, an unreadable or incomplete recording)
  2    usage error (bad arguments, --side not the glove's, a missing --from file or a
       person's calibration session)
  3    timed out (no movement or stillness within the face timeout, or over 180 s)
  130  interrupted (Ctrl-C, SIGTERM): no calibration written, the session recording is kept
"""


def add_parser(sub) -> None:
    p = sub.add_parser(
        "calibrate-sensors",
        help="measure a glove's sensor sensitivity matrices (twelve still faces, once per glove)",
        description="Sensor calibration: the glove held still in twelve orientations, about a "
        "minute; writes the accelerometers' and gyroscopes' full sensitivity matrices and "
        "biases (a profile JSON) and a report. Do it once per glove; every person's "
        "calibration then uses the file.",
        epilog=EPILOG,
        formatter_class=Formatter,
    )
    p.add_argument("url", nargs="?", help="the glove: serial://PATH, slcan://PATH, sim://...")
    p.add_argument("--out", metavar="PATH", help="where to write the sensor calibration (JSON)")
    p.add_argument(
        "--from",
        dest="source",
        metavar="RECORDING",
        help="re-run the procedure on a recorded session (BASE.session-<UTC>.mcap) instead of "
        "a glove",
    )
    p.add_argument("--side", choices=("right", "left"), help="default: the side the glove reports")
    p.add_argument(
        "--jsonl",
        action="store_true",
        help="machine-readable progress: one JSON event per line on stdout",
    )
    p.add_argument(
        "--fast",
        action="store_true",
        help="short timings, only for tests against the emulator's --autopilot "
        "--autopilot-procedure sensors --fast (too short for a person)",
    )
    p.set_defaults(func=run)


class _RichFace(RichWizardFace):
    """The terminal view (rich): a panel per face, a line per state, a progress bar
    (`oolglove.cli._wizard_face`)."""

    prog, what, redo = "oolglove calibrate-sensors", "sensor calibration", "redo"

    def start_line(self, d: dict) -> str:
        return (f"Sensor calibration of the {d['side']} glove: {d['faces']} still faces, "
                f"about a minute (at most {d['time_limit_s']:g} s). Hold the hand rigid, "
                f"fingers straight and together. Ctrl-C stops; no calibration is "
                f"written.")  # fmt: skip

    def pose_panel(self, d: dict):
        from rich.panel import Panel
        from rich.text import Text

        again = f" (attempt {d['attempt']})" if d["attempt"] > 1 else ""
        title = f"Face {d['index']}/{d['count']}: {d['title']}{again}"
        return Panel(Text(d["instruction"]), title=title, expand=False)

    def state_text(self, d: dict) -> str:
        return super().state_text(d).replace("the pose", "the face")


def run(args: argparse.Namespace) -> int:
    return run_with_face(args, _RichFace, _run)


def _run(args, face) -> int:
    from calibration.sensorcal import TIMINGS

    if args.url is not None and args.source is not None:
        raise UsageError("give a glove URL or --from RECORDING, not both")
    if args.url is None and args.source is None:
        raise UsageError("give the glove's URL (e.g. serial:///dev/ttyACM0), or --from RECORDING")
    if not args.out:
        raise UsageError("give --out PATH: where to write the sensor calibration")
    out = Path(args.out)
    if out.is_dir():
        raise UsageError(f"--out {out}: is a folder; give a file name (e.g. glove.sensors.json)")
    if out.parent.exists() and not out.parent.is_dir():
        raise UsageError(f"--out {out}: {out.parent} is not a folder")
    if args.source is not None:
        return _from_recording(args, face, out)
    timing = "fast" if args.fast else "normal"
    return _live(args, face, out, timing, TIMINGS[timing])


def _from_recording(args, face, out: Path) -> int:
    from calibration import CalibrationError
    from calibration.recording import read_session
    from calibration.sensorcal import TIMINGS, SensorWizard

    src = Path(args.source)
    if not src.is_file():
        raise UsageError(f"--from {src}: no such file")
    try:
        info, frames = read_session(src)
        if info.procedure != "sensors":
            raise UsageError(
                f"--from {src}: a person's calibration session, not a sensor calibration; "
                f"re-run it with oolglove calibrate --non-interactive --from {src}"
            )
        if args.side and args.side != info.side:
            raise UsageError(f"--side {args.side}: the recording is of the {info.side} glove")
        wizard = SensorWizard(info.side, TIMINGS[info.timing])
        t = replay(wizard, frames, face)
    except CalibrationError as e:
        face.error(str(e), EXIT_FAILED)
        return EXIT_FAILED
    if wizard.result is None:
        why = "the recording ended before the sensor calibration was complete"
        wizard.abort(t, why)
        face.error(f"{src}: {why}", EXIT_FAILED)
        return EXIT_FAILED
    return _finish(args, face, out, wizard.result, None, info.glove_serial)


def _live(args, face, out: Path, timing_name: str, timings) -> int:
    from calibration.recording import SessionInfo, SessionWriter
    from calibration.sensorcal import SensorWizard
    from oolglove.transport import TransportError, open_transport

    writer = wizard = None
    try:
        with open_transport(args.url) as glove:
            glove.start_stream()
            info = glove.device_info or glove.request_info()
            side = glove_side(args.side, info)
            serial = getattr(info, "serial_number", None)
            out.parent.mkdir(parents=True, exist_ok=True)
            rec_path = session_path(out.parent, out.stem)
            session = SessionInfo(side, "", None, timing_name, "sensors", serial)
            writer = SessionWriter(rec_path, session, args.url)
            announce_connected(face, args.url, side, info, rec_path)
            wizard = SensorWizard(side, timings)
            stream_recorded(glove, wizard, writer, face)
            with contextlib.suppress(TransportError, OSError):
                glove.stop_stream()
    except KeyboardInterrupt:
        return interrupted(face, writer, wizard, "calibration")
    except (TransportError, OSError) as e:
        return link_failed(face, writer, wizard, e)
    return _finish(args, face, out, wizard.result, writer, serial)


#: The profile ``quality`` field naming the glove (its DeviceInfo serial number) whose
#: sensors the file describes; `oolglove calibrate --sensors` refuses another glove's.
GLOVE_SERIAL_FIELD = "glove_serial"


def _finish(args, face, out: Path, result, writer, serial: int | None) -> int:
    """Write the calibration (only an "ok" result) and its report; close the recording
    (``writer``, None when re-run from one) with the result. ``serial``: the glove's."""
    from dataclasses import replace

    from oolglove.atomic_file import write_atomic

    code = {"ok": EXIT_OK, "timeout": EXIT_TIMEOUT}.get(result.status, EXIT_FAILED)
    if result.profile is None:
        if writer is not None:
            writer.close(result.status, result.reason, result.takes)
        recorded = f" (session recorded: {writer.path})" if writer else ""
        face.error(
            f"sensor calibration {result.status}: {result.reason}; nothing written{recorded}",
            code,
        )
        return code
    if serial is not None:  # which glove these matrices belong to
        quality = {**(result.profile.quality or {}), GLOVE_SERIAL_FIELD: int(serial)}
        result = replace(result, profile=replace(result.profile, quality=quality))
    report = Path(str(out.with_suffix("")) + ".report.txt")
    files = {"profile": str(out), "report": str(report)}
    if writer is not None:
        files["recording"] = str(writer.path)
    with signals_held() as got:
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(out, (result.profile.to_json() + "\n").encode())
            write_atomic(report, report_text(result, args.url or args.source, out).encode())
        except OSError as e:
            face.error(f"cannot write {e.filename}: {e.strerror}", EXIT_FAILED)
            return EXIT_FAILED
        finally:
            if writer is not None:
                writer.close(result.status, "", result.takes, result.profile.to_json())
    if isinstance(face, JsonFace):
        face.emit({"event": "saved", **files})
    else:
        face.info(f"sensor calibration written: {out}")
        face.info(f"report: {report}")
    return EXIT_INTERRUPTED if got else EXIT_OK


def report_text(result, url: str, path: Path) -> str:
    """The one-page text report of a successful sensor calibration: the takes, every check,
    each module's matrices (``meas = M @ x + bias``, rows = output axis, sensor frame S) and
    biases (m/s^2; the gyro's in deg/s)."""
    import numpy as np

    from oolglove.hand.names import MODULE_NAMES

    p = result.profile
    t_end = max((k.t1 for k in result.takes), default=0.0)
    t_start = min((k.t0 for k in result.takes), default=0.0)
    lines = [
        "oolglove sensor calibration: PASS",
        f"glove: {url} ({p.side}); created {p.created}; file {path}",
        f"faces: {len(result.faces)}, turns: {len(result.turns)}, "
        f"stream time of the takes {t_start:.1f}..{t_end:.1f} s",
        "",
        "takes:",
    ]
    for k in result.takes:
        verdict = (
            "accepted"
            if k.accepted
            else "redo: " + "; ".join(q.reason for q in k.checks if not q.passed)
        )
        lines.append(f"  {k.pose} attempt {k.attempt} ({k.t0:.2f}..{k.t1:.2f} s): {verdict}")
    lines += ["", "checks:", *("  " + q.line() for q in result.qualities), ""]
    lines.append("matrices (meas = M @ x + bias; rows = output axis, sensor frame S):")
    for m in p.imus:
        ma, mg = m.sensitivity()
        fmt = lambda a: "[" + ", ".join(f"{v:+.5f}" for v in a) + "]"  # noqa: E731
        lines.append(f"  {MODULE_NAMES[m.index]}:")
        lines.append(f"    accel M {' '.join(fmt(r) for r in ma)}  bias {fmt(m.accel_bias)} m/s^2")
        bias_dps = np.degrees(np.array(m.gyro_bias))
        lines.append(f"    gyro  M {' '.join(fmt(r) for r in mg)}  bias {fmt(bias_dps)} deg/s")
    lines += ["", f"use it for every person's calibration of this glove: --sensors {path}", ""]
    return "\n".join(lines)
