"""``oolglove calibrate URL``: the guided calibration wizard in the terminal.

The logic (poses, states, quality gates, estimation) is `calibration.wizard`; this module is
its face: a `rich` terminal view (each pose with an instruction and a drawing, the states
waiting for movement -> waiting still -> collecting -> done, a progress bar, redo
requests), or ``--jsonl`` (one JSON event per line on stdout, for a GUI; docs/calibration.md
lists every event). Every live session is recorded (an MCAP file beside the profile,
`calibration.recording`), and ``--non-interactive --from FILE`` re-runs the wizard on a
recorded session. The profile is written into the profile store (atomically; Ctrl-C or
SIGTERM leave no partial profile) with a one-page report beside it (.report.txt, .report.png).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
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
examples:
  oolglove calibrate serial:///dev/ttyACM0 --person alice --hand-length 189 --hand-breadth 84
  oolglove calibrate sim://right?motion=autopilot --person test --jsonl
  oolglove calibrate --non-interactive --from PATH.session-....mcap --out /tmp/p.json
  oolglove calibrate serial:///dev/ttyACM0 --sensors glove-7.sensors.json ...

files (profile folder: --dir, else $OOLGLOVE_PROFILE_DIR, else ~/.config/oolglove/profiles):
  <person>-<side>.json                        the profile (previous one kept as .json.bak)
  <person>-<side>.report.txt, .report.png     the one-page report
  <person>-<side>.session-<UTC>.mcap          the recorded session (also when interrupted)

exit status:
  0    profile written
  1    calibration failed (a pose failed too often, a check failed), the glove or a file
       failed (no samples, unreadable recording)
  2    usage error (bad arguments or measurements, a missing --from file)
  3    timed out (no movement or stillness within the pose timeout, or over 120 s)
  130  interrupted (Ctrl-C, SIGTERM): no profile written, the session recording is kept
"""


def _mm(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of millimetres") from None
    if not (v == v and 10.0 <= v <= 400.0):
        raise argparse.ArgumentTypeError(f"{text} mm is not a hand measurement (10..400 mm)")
    return v


def _finger(text: str) -> tuple[str, float]:
    chain, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"{text!r}: expected CHAIN=MM, e.g. index=72")
    return chain.strip(), _mm(value)


def add_parser(sub) -> None:
    p = sub.add_parser(
        "calibrate",
        help="calibrate a glove to a person (guided wizard)",
        description="Guided calibration: six poses (flat, thumb up, palm up, thumb down, fingers "
        "up, flex and spread the fingers), about 45 s, checked as they are made and redone "
        "where poor; writes the person's profile, a "
        "report and the recorded session.",
        epilog=EPILOG,
        formatter_class=Formatter,
    )
    p.add_argument("url", nargs="?", help="the glove: serial://PATH, slcan://PATH, sim://...")
    p.add_argument("--person", help="whose profile (default: the login name)")
    p.add_argument("--side", choices=("right", "left"), help="default: the side the glove reports")
    p.add_argument("--dir", help="profile folder (default: see below)")
    p.add_argument("--out", metavar="PATH", help="write the profile to PATH instead of the folder")
    p.add_argument(
        "--hand-length",
        type=_mm,
        metavar="MM",
        help="wrist crease to the tip of the middle finger, mm",
    )
    p.add_argument(
        "--hand-breadth", type=_mm, metavar="MM", help="across the knuckles, thumb excluded, mm"
    )
    p.add_argument(
        "--finger-length",
        type=_finger,
        action="append",
        default=[],
        metavar="CHAIN=MM",
        help="knuckle to fingertip of one finger, mm (repeat)",
    )
    p.add_argument(
        "--palm-length",
        type=_mm,
        metavar="MM",
        help="wrist crease to the middle finger's knuckle (finger flexed 90 deg), mm: where "
        "the knuckles sit along the hand, which the poses cannot see",
    )
    p.add_argument(
        "--jsonl",
        action="store_true",
        help="machine-readable progress: one JSON event per line on stdout",
    )
    p.add_argument(
        "--non-interactive",
        action="store_true",
        help="never prompt (measurements from the options); with --from: re-estimate",
    )
    p.add_argument(
        "--from",
        dest="source",
        metavar="RECORDING",
        help="re-run the wizard on a recorded session (.mcap)",
    )
    p.add_argument(
        "--fast",
        action="store_true",
        help="short pose timings, only for tests against the emulator's --autopilot "
        "--fast (too short for a person)",
    )
    p.add_argument(
        "--sensors",
        metavar="PATH",
        help="the glove's sensor calibration (`oolglove calibrate-sensors` writes it): its "
        "sensitivity matrices are kept, the biases measured again",
    )
    p.add_argument("--no-png", action="store_true", help="skip the PNG report")
    p.set_defaults(func=run)


# ---------------------------------------------------------------------------------- faces
class _RichFace(RichWizardFace):
    """The terminal view (rich): a panel per pose with its drawing, a line per state, a
    progress bar (`oolglove.cli._wizard_face`)."""

    prog, what, redo = "oolglove calibrate", "calibration", "redo pose"

    def __init__(self) -> None:
        super().__init__()
        self._phase = None

    def start_line(self, d: dict) -> str:
        return (
            f"Calibrating the {d['side']} hand: {len(d['poses'])} poses, about 45 s "
            f"(at most {d['time_limit_s']:g} s). Ctrl-C stops; nothing is written."
        )

    def pose_panel(self, d: dict):
        from rich.panel import Panel
        from rich.text import Text

        from calibration.poses import SCRIPT

        pose = next(p for p in SCRIPT if p.name == d["pose"])
        again = f" (attempt {d['attempt']})" if d["attempt"] > 1 else ""
        body = Text(pose.art.strip("\n") + "\n\n" + d["instruction"])
        title = f"Pose {d['index']}/{d['count']}: {d['title']}{again}"
        return Panel(body, title=title, expand=False)

    def state_text(self, d: dict) -> str:
        if d["state"] == "collecting" and d["pose"] == "flex":
            return "collecting: now curl and stretch all fingers and the thumb, slowly"
        return super().state_text(d)

    def on_collecting(self) -> None:
        self._phase = None

    def on_progress(self, d: dict) -> None:
        if d.get("phase") == "spread" and self._phase != "spread":
            self.console.print(f"  [{d['pose']}] now, fingers straight, spread them apart "
                               f"and together (thumb out, middle side to side)")  # fmt: skip
        self._phase = d.get("phase")


# ---------------------------------------------------------------------------------- run
def _measurements(args, face, interactive: bool):
    from calibration import CalibrationError, HandMeasurements, estimate_geometry

    length, breadth = args.hand_length, args.hand_breadth
    palm = getattr(args, "palm_length", None)
    if (length is None) != (breadth is None):
        raise UsageError("give both --hand-length and --hand-breadth, or neither")
    if length is None and interactive:
        length = _ask(
            face, "Hand length, mm (wrist crease to the tip of the middle finger; Enter to skip)"
        )
        if length is not None:
            breadth = _ask(face, "Hand breadth, mm (across the knuckles, thumb excluded)")
        if breadth is None:
            length = None
        elif palm is None:
            palm = _ask(
                face,
                "Palm length, mm (wrist crease to the middle finger's knuckle, finger bent "
                "90 degrees; Enter to skip)",
            )
    if length is None:
        if args.finger_length or palm is not None:
            what = "--finger-length" if args.finger_length else "--palm-length"
            raise UsageError(f"{what} needs --hand-length and --hand-breadth")
        return None
    from calibration.geometry import BREADTH_RANGE, FINGER_RANGE, LENGTH_RANGE, PALM_RANGE

    named = [("--hand-length", length, LENGTH_RANGE), ("--hand-breadth", breadth, BREADTH_RANGE)]
    named += [(f"--finger-length {c}", v, FINGER_RANGE) for c, v in args.finger_length]
    if palm is not None:
        named.append(("--palm-length", palm, PALM_RANGE))
    for name, v, (lo, hi) in named:
        if not lo * 1e3 <= v <= hi * 1e3:
            raise UsageError(f"{name} {v:g} mm is outside {lo * 1e3:g}..{hi * 1e3:g} mm")
    m = HandMeasurements(
        length / 1e3,
        breadth / 1e3,
        {c: v / 1e3 for c, v in args.finger_length},
        None if palm is None else palm / 1e3,
    )
    try:
        q = estimate_geometry(m).quality
    except CalibrationError as e:
        raise UsageError(f"measurements: {e}") from None
    if not q.passed:
        raise UsageError(f"measurements: {q.reason}")
    return m


def _ask(face, prompt: str) -> float | None:
    while True:
        try:
            text = face.console.input(f"{prompt}: ").strip()
        except EOFError:
            return None
        if not text:
            return None
        try:
            return _mm(text)
        except argparse.ArgumentTypeError as e:
            face.console.print(f"  {e}; try again")


def _person(args) -> str:
    from oolglove.profile_store import check_person

    name = args.person
    if name is None:
        name = os.environ.get("USER") or os.environ.get("LOGNAME") or "user"
        name = "".join(c for c in name if c.isalnum() or c in "._-").lstrip(".-") or "user"
    return check_person(name)


def run(args: argparse.Namespace) -> int:
    return run_with_face(args, _RichFace, _run)


def _run(args, face) -> int:
    from calibration.poses import TIMINGS
    from oolglove.profile import ProfileError
    from oolglove.profile_store import ProfileStore

    if args.source is not None and args.url is not None:
        raise UsageError("give a glove URL or --from RECORDING, not both")
    if args.source is None and args.url is None:
        raise UsageError("give the glove's URL (e.g. serial:///dev/ttyACM0), or --from RECORDING")
    if args.source is not None and not args.non_interactive:
        raise UsageError("--from re-estimates a recorded session: add --non-interactive")
    try:
        person = _person(args)
        store = ProfileStore(args.dir)
    except ProfileError as e:
        raise UsageError(str(e)) from None
    if store.dir.exists() and not store.dir.is_dir():
        raise UsageError(f"--dir {store.dir}: not a folder")
    args.sensor_profile = _sensor_calibration(args.sensors)
    if args.source is not None:
        return _from_recording(args, face, person, store)
    interactive = not (args.non_interactive or args.jsonl) and sys.stdin.isatty()
    meas = _measurements(args, face, interactive)
    timing = "fast" if args.fast else "normal"
    return _live(args, face, person, store, meas, timing, TIMINGS[timing])


def _sensor_calibration(path: str | None):
    """The ``--sensors`` profile (None without the option); a usage error naming the problem
    for a missing or bad file, or one without sensitivity matrices."""
    from oolglove.profile import CalibrationProfile, ProfileError

    if path is None:
        return None
    if not Path(path).is_file():
        raise UsageError(f"--sensors {path}: no such file")
    try:
        sensors = CalibrationProfile.load(path)
    except (ProfileError, OSError, ValueError) as e:
        raise UsageError(f"--sensors {path}: {e}") from None
    if all(m.accel_matrix is None and m.gyro_matrix is None for m in sensors.imus):
        raise UsageError(f"--sensors {path}: no sensitivity matrices in it; a sensor calibration "
                     f"is what `oolglove calibrate-sensors` writes")  # fmt: skip
    return sensors


def _check_sensor_side(args, side: str, serial: int | None = None) -> None:
    """A usage error when the ``--sensors`` file is of another glove: the other side, or
    (live, when both are known) another serial number."""
    from oolglove.cli.calibrate_sensors import GLOVE_SERIAL_FIELD

    sensors = args.sensor_profile
    if sensors is None:
        return
    if sensors.side != side:
        raise UsageError(f"--sensors {args.sensors}: a {sensors.side} glove's calibration, "
                     f"this is the {side} glove")  # fmt: skip
    theirs = (sensors.quality or {}).get(GLOVE_SERIAL_FIELD)
    if serial is not None and theirs is not None and int(theirs) != int(serial):
        raise UsageError(f"--sensors {args.sensors}: the calibration of glove {int(theirs)}, this "
                     f"is glove {int(serial)}; calibrate this glove's sensors first "
                     f"(oolglove calibrate-sensors)")  # fmt: skip


def _from_recording(args, face, person, store) -> int:
    from calibration import CalibrationError
    from calibration.poses import TIMINGS
    from calibration.recording import read_session
    from calibration.wizard import Wizard

    src = Path(args.source)
    if not src.is_file():
        raise UsageError(f"--from {src}: no such file")
    try:
        info, frames = read_session(src)
        if info.procedure != "person":
            raise UsageError(
                f"--from {src}: a recording of the glove's sensor calibration; re-run it with "
                f"oolglove calibrate-sensors --from {src} --out PATH"
            )
        meas = _measurements(args, face, False) if args.hand_length else info.measurements
        side = args.side or info.side
        if side != info.side:
            raise UsageError(f"--side {side}: the recording is of the {info.side} hand")
        _check_sensor_side(args, side, info.glove_serial)
        wizard = Wizard(side, meas, TIMINGS[info.timing], subject=person,
                        sensors=args.sensor_profile)  # fmt: skip
        t = replay(wizard, frames, face)
    except (CalibrationError, ValueError) as e:
        face.error(str(e), EXIT_FAILED)
        return EXIT_FAILED
    if wizard.result is None:
        why = "the recording ended before the calibration was complete"
        wizard.abort(t, why)
        face.error(f"{src}: {why}", EXIT_FAILED)
        return EXIT_FAILED
    return _finish(args, face, person, store, wizard.result, None)


def _live(args, face, person, store, meas, timing_name, timings) -> int:
    from calibration.recording import SessionInfo, SessionWriter
    from calibration.wizard import Wizard
    from oolglove.transport import TransportError, open_transport

    writer = None
    wizard = None
    try:
        with open_transport(args.url) as glove:
            glove.start_stream()
            info = glove.device_info or glove.request_info()
            side = glove_side(args.side, info)
            serial = getattr(info, "serial_number", None)
            _check_sensor_side(args, side, serial)
            store.dir.mkdir(parents=True, exist_ok=True)
            rec_path = session_path(store.dir, f"{person}-{side}")
            writer = SessionWriter(
                rec_path,
                SessionInfo(side, person, meas, timing_name, "person", serial),
                args.url,
            )
            announce_connected(face, args.url, side, info, rec_path)
            wizard = Wizard(side, meas, timings, subject=person, sensors=args.sensor_profile)
            stream_recorded(glove, wizard, writer, face)
            with contextlib.suppress(TransportError, OSError):
                glove.stop_stream()
    except KeyboardInterrupt:
        return interrupted(face, writer, wizard, "profile")
    except (TransportError, OSError) as e:
        return link_failed(face, writer, wizard, e)
    return _finish(args, face, person, store, wizard.result, writer)


def _finish(args, face, person, store, result, writer) -> int:
    from calibration.report import report_text, write_png
    from oolglove.atomic_file import write_atomic

    code = {"ok": EXIT_OK, "timeout": EXIT_TIMEOUT}.get(result.status, EXIT_FAILED)
    if result.profile is None:
        if writer is not None:
            writer.close(result.status, result.reason, result.takes)
        face.error(
            f"calibration {result.status}: {result.reason}; no profile written"
            + (f" (session recorded: {writer.path})" if writer else ""),
            code,
        )
        return code
    with signals_held() as got:
        side = result.profile.side
        profile_path = Path(args.out) if args.out else store.path_for(person, side)
        base = profile_path.with_suffix("")
        files = {"profile": str(profile_path), "report": str(base) + ".report.txt"}
        if not args.no_png:
            files["png"] = str(base) + ".report.png"
        if writer is not None:
            files["recording"] = str(writer.path)
        try:
            profile_path.parent.mkdir(parents=True, exist_ok=True)
            if args.out:
                write_atomic(profile_path, (result.profile.to_json() + "\n").encode())
            else:
                store.save(result.profile, person)
            write_atomic(Path(files["report"]), report_text(result, files).encode())
            if not args.no_png:
                write_png(result, files["png"])
        except OSError as e:
            face.error(f"cannot write {e.filename}: {e.strerror}", EXIT_FAILED)
            return EXIT_FAILED
        finally:
            if writer is not None:
                writer.close(result.status, "", result.takes, result.profile.to_json())
    if isinstance(face, JsonFace):
        face.emit({"event": "saved", **files})
    else:
        face.info("profile written: " + files["profile"])
        face.info("report: " + files["report"] + (f", {files['png']}" if "png" in files else ""))
    if got:
        return EXIT_INTERRUPTED  # the files are whole; the stop request is still honoured
    return EXIT_OK
