"""``oolglove calibrate-sensors URL --out PATH``: the glove's sensor calibration.

The logic (twelve still faces, the turns between them, the estimate) is
`calibration.sensorcal`; this module is its face: a `rich` terminal view (each face with its
instruction, the states waiting for movement -> waiting still -> collecting -> done, a
progress bar, redo requests), or ``--jsonl`` (one JSON event per line on stdout). The
result is a profile JSON holding the glove's full accelerometer and gyroscope sensitivity
matrices and biases (default geometry and mounts: it belongs to the glove, not to a person),
written atomically (Ctrl-C or SIGTERM leave no partial file) with a short text report
beside it (``PATH`` without its suffix + ``.report.txt``). Every person's calibration of
that glove then uses it (``estimate_profile(..., sensors=PROFILE)``).
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from pathlib import Path

from oolglove.cli._wizard_face import RichWizardFace
from oolglove.cli.calibrate import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_TIMEOUT,
    EXIT_USAGE,
    NO_SAMPLES_S,
    _Formatter,
    _JsonFace,
    _signals_held,
    _Usage,
)

EPILOG = """\
what to do: hold the glove still in twelve orientations, one after the other (on the hand,
the hand rigid with the fingers straight and together, or strapped to a box), turning it
smoothly from one to the next; the screen suggests which side to put up next, any
orientation not held yet is accepted. About a minute.

examples:
  oolglove calibrate-sensors serial:///dev/ttyACM0 --out glove-7.sensors.json
  oolglove calibrate-sensors serial://PATH --out /tmp/s.json --jsonl

files:
  PATH                          the sensor calibration (a profile JSON; replaced atomically)
  PATH without suffix + .report.txt   the report: every check and the matrices

exit status:
  0    sensor calibration written
  1    calibration failed (a face failed too often, a check failed), the glove or a file
       failed (no samples, cannot write)
  2    usage error (bad arguments, --side not the glove's)
  3    timed out (no movement or stillness within the face timeout, or over 180 s)
  130  interrupted (Ctrl-C, SIGTERM): nothing written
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
        formatter_class=_Formatter,
    )
    p.add_argument("url", nargs="?", help="the glove: serial://PATH, slcan://PATH, sim://...")
    p.add_argument("--out", metavar="PATH", help="where to write the sensor calibration (JSON)")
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
                f"fingers straight and together. Ctrl-C stops; nothing is written.")  # fmt: skip

    def pose_panel(self, d: dict):
        from rich.panel import Panel
        from rich.text import Text

        again = f" (attempt {d['attempt']})" if d["attempt"] > 1 else ""
        title = f"Face {d['index']}/{d['count']}: {d['title']}{again}"
        return Panel(Text(d["instruction"]), title=title, expand=False)

    def state_text(self, d: dict) -> str:
        return super().state_text(d).replace("the pose", "the face")


def run(args: argparse.Namespace) -> int:
    face = _JsonFace(sys.stdout) if args.jsonl else _RichFace()
    try:
        return _run(args, face)
    except _Usage as e:
        face.error(str(e), EXIT_USAGE)
        return EXIT_USAGE
    finally:
        face.close()


def _run(args, face) -> int:
    from calibration.sensorcal import TIMINGS

    if args.url is None:
        raise _Usage("give the glove's URL (e.g. serial:///dev/ttyACM0)")
    if not args.out:
        raise _Usage("give --out PATH: where to write the sensor calibration")
    out = Path(args.out)
    if out.is_dir():
        raise _Usage(f"--out {out}: is a folder; give a file name (e.g. glove.sensors.json)")
    if out.parent.exists() and not out.parent.is_dir():
        raise _Usage(f"--out {out}: {out.parent} is not a folder")
    return _live(args, face, out, TIMINGS["fast" if args.fast else "normal"])


def _live(args, face, out: Path, timings) -> int:
    from calibration.sensorcal import SensorWizard
    from firmware_protocol import ImuSample
    from oolglove.transport import TransportError, open_transport

    wizard = None
    try:
        with open_transport(args.url) as glove:
            glove.start_stream()
            info = glove.device_info or glove.request_info()
            reported = None if info is None else ("left" if info.side == 0 else "right")
            if args.side and reported and args.side != reported:
                face.error(
                    f"--side {args.side}: the glove says it is a {reported} glove", EXIT_USAGE
                )
                return EXIT_USAGE
            side = args.side or reported or "right"
            if isinstance(face, _JsonFace):
                face.emit({"event": "connected", "url": args.url, "side": side,
                           "rate_hz": getattr(info, "sample_rate_hz", None)})  # fmt: skip
            else:
                face.info(f"glove {args.url}: {side}")
            wizard = SensorWizard(side, timings)
            last = time.monotonic()
            while not wizard.finished:
                r = glove.recv(timeout_s=0.5)
                now = time.monotonic()
                if r is None:
                    if now - last > NO_SAMPLES_S:
                        wizard.abort(
                            wizard.last_t,
                            f"no samples from the glove for {NO_SAMPLES_S:g} s "
                            f"({glove.last_error or 'no error'})",
                        )
                    continue
                if not isinstance(r.message, ImuSample) or r.device_time_us is None:
                    continue
                last = now
                t = r.device_time_us * 1e-6
                if t <= wizard.last_t:
                    continue  # a repeated or reordered sample: the wizard needs rising times
                a = r.message.accel_mps2(glove.ranges)
                g = r.message.gyro_rps(glove.ranges)
                face.events(wizard.feed(t, a, g))
            with contextlib.suppress(TransportError, OSError):
                glove.stop_stream()
    except KeyboardInterrupt:
        if isinstance(face, _JsonFace):
            face.emit({"event": "interrupted"})
        else:
            face.info("interrupted: nothing written")
        return EXIT_INTERRUPTED
    except (TransportError, OSError) as e:
        face.error(str(e), EXIT_FAILED)
        return EXIT_FAILED
    return _finish(args, face, out, wizard.result, getattr(info, "serial_number", None))


#: The profile ``quality`` field naming the glove (its DeviceInfo serial number) whose
#: sensors the file describes; `oolglove calibrate --sensors` refuses another glove's.
GLOVE_SERIAL_FIELD = "glove_serial"


def _finish(args, face, out: Path, result, serial: int | None = None) -> int:
    from dataclasses import replace

    from oolglove.atomic_file import write_atomic

    code = {"ok": EXIT_OK, "timeout": EXIT_TIMEOUT}.get(result.status, EXIT_FAILED)
    if result.profile is None:
        face.error(f"sensor calibration {result.status}: {result.reason}; nothing written", code)
        return code
    if serial is not None:  # which glove these matrices belong to
        quality = {**(result.profile.quality or {}), GLOVE_SERIAL_FIELD: int(serial)}
        result = replace(result, profile=replace(result.profile, quality=quality))
    report = Path(str(out.with_suffix("")) + ".report.txt")
    with _signals_held() as got:
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(out, (result.profile.to_json() + "\n").encode())
            write_atomic(report, report_text(result, args.url, out).encode())
        except OSError as e:
            face.error(f"cannot write {e.filename}: {e.strerror}", EXIT_FAILED)
            return EXIT_FAILED
    if isinstance(face, _JsonFace):
        face.emit({"event": "saved", "profile": str(out), "report": str(report)})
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
