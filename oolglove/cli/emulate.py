"""``oolglove emulate``: run an emulated glove on a pseudo-terminal (or slcan) and print its path.

The --slcan front end lives in `oolglove.emulator.slcan` (CAN engineer) and is loaded only
when asked for. Its contract: ``SlcanEmulator(core, faults=..., link_path=...)`` with the
same ``start()``, ``stop()``, ``path`` and ``device_path`` as `PtyEmulator`.
"""

from __future__ import annotations

import argparse
import importlib
import shlex
import sys
import time

from oolglove.cli._args import add_device_options, build_device, duration


def add_parser(sub) -> None:
    p = sub.add_parser(
        "emulate",
        help="emulate a glove on a pseudo-terminal",
        description="Run an emulated glove (firmware behaviour, motion, seeded faults) on a "
        "pseudo-terminal and print the device path to open, e.g. with "
        "`oolglove inspect serial://PATH`.",
    )
    front = p.add_mutually_exclusive_group()
    front.add_argument("--pty", action="store_true", help="serial (COBS) on a pty (default)")
    front.add_argument("--slcan", action="store_true", help="CAN frames over slcan on a pty")
    p.add_argument(
        "--link",
        metavar="PATH",
        help="keep a symlink at PATH pointing at the current pty (survives re-plug); PATH "
        "must not exist yet (nothing is ever replaced), the link is removed on exit",
    )
    p.add_argument(
        "--duration",
        type=duration,
        default=None,
        metavar="S",
        help="stop after S seconds (default: run until Ctrl-C)",
    )
    add_device_options(p)
    a = p.add_argument_group("calibration autopilot (docs/calibration.md)")
    a.add_argument(
        "--autopilot",
        action="store_true",
        help="the hand is a simulated person who performs the calibration wizard's poses "
        "(true profile drawn at random from --seed); replaces --motion",
    )
    a.add_argument(
        "--fast",
        action="store_true",
        help="with --autopilot: the short pose timings of `oolglove calibrate --fast` (tests)",
    )
    a.add_argument(
        "--autopilot-faults",
        metavar="KIND:POSE,...",
        help="with --autopilot: get a pose wrong once, then redo it: wobble:flat, "
        "wobble:vertical, skip:vertical, skip:flex; with --autopilot-procedure sensors: "
        "wobble:face_K, repeat:face_K",
    )
    a.add_argument(
        "--autopilot-procedure",
        choices=("person", "sensors"),
        default="person",
        help="with --autopilot: what the simulated person performs: the wizard's poses "
        "(`oolglove calibrate`, default) or the glove's sensor calibration, the hand held "
        "rigid through twelve still faces (`oolglove calibrate-sensors`)",
    )
    a.add_argument(
        "--autopilot-truth",
        metavar="PATH",
        help="with --autopilot: write the true profile (JSON) to PATH (must not exist)",
    )
    p.set_defaults(func=run)


def _autopilot(args: argparse.Namespace, core) -> None:
    """Put the autopilot in the core (ValueError for bad options) and say what it is."""
    from oolglove.emulator.autopilot import Autopilot, parse_faults

    procedure = args.autopilot_procedure
    if not args.autopilot:
        if args.fast or args.autopilot_faults or args.autopilot_truth or procedure != "person":
            raise ValueError(
                "--fast, --autopilot-faults, --autopilot-procedure and --autopilot-truth need "
                "--autopilot"
            )
        return
    faults = parse_faults(args.autopilot_faults, procedure)
    pilot = Autopilot(args.seed, args.side, args.rate, timing="fast" if args.fast else "normal",
                      faults=faults, procedure=procedure)  # fmt: skip
    if args.autopilot_truth:
        try:
            with open(args.autopilot_truth, "x", encoding="utf-8") as f:
                f.write(pilot.true_profile.to_json() + "\n")
        except OSError as exc:
            raise ValueError(f"--autopilot-truth {args.autopilot_truth}: {exc.strerror}") from None
    core.motion = pilot
    length, breadth = pilot.measurements_mm()
    sys.stdout.write(
        f"autopilot: a random {args.side} hand (seed {args.seed}), hand length {length:.0f} mm, "
        f"hand breadth {breadth:.0f} mm, palm length {pilot.palm_length_mm():.0f} mm; it performs "
        + ("the sensor calibration's faces" if procedure == "sensors" else "the wizard's poses")
        + f" once streaming starts ({pilot.duration_s:.0f} s)"
        + (f", faults {args.autopilot_faults}" if faults else "")
        + "\n"
    )


def _front_end(args: argparse.Namespace, core, faults):
    if args.slcan:
        try:
            slcan = importlib.import_module("oolglove.emulator.slcan")
        except ImportError as exc:
            raise SystemExit(
                f"oolglove emulate: --slcan needs the slcan front end "
                f"(oolglove.emulator.slcan), which is not available: {exc}"
            ) from None
        return slcan.SlcanEmulator(core, faults=faults, link_path=args.link), "slcan"
    from oolglove.emulator.pty import PtyEmulator

    return PtyEmulator(core, faults=faults, link_path=args.link), "serial"


def _error(message: str) -> int:
    print(f"oolglove emulate: error: {message}", file=sys.stderr)
    return 2


def run(args: argparse.Namespace) -> int:
    from oolglove.emulator.ptylink import LinkPathError, check_link_path

    try:
        if args.link:
            check_link_path(args.link)
        core, faults = build_device(args)
        _autopilot(args, core)
    except LinkPathError as exc:
        return _error(f"argument --link: {exc}")
    except ValueError as exc:
        return _error(str(exc))
    emu, scheme = _front_end(args, core, faults)
    try:
        emu.start()
    except LinkPathError as exc:  # the path was taken meanwhile: still nothing replaced
        return _error(f"argument --link: {exc}")
    out = sys.stdout
    try:
        path = emu.path
        out.write(f"oolglove emulate: {args.side} glove at {args.rate} Hz on {emu.device_path}\n")
        if args.link:
            out.write(f"link: {args.link} -> {emu.device_path}\n")
        url = getattr(emu, "url", None) or f"{scheme}://{path}"
        out.write(f"open it with: oolglove inspect {shlex.quote(url)}\n")
        out.flush()
        end = None if args.duration is None else time.monotonic() + args.duration
        shown = emu.device_path
        while end is None or time.monotonic() < end:
            time.sleep(0.05 if end is None else max(0.0, min(0.05, end - time.monotonic())))
            current = emu.device_path if emu.plugged else None
            if current != shown:
                out.write(f"re-plugged on {current}\n" if current else "unplugged\n")
                link_error = getattr(emu, "link_error", None)
                if current and link_error:
                    out.write(f"note: no link: {link_error}\n")
                out.flush()
                shown = current
    except KeyboardInterrupt:
        pass
    finally:
        emu.stop()
    sent = getattr(emu, "frames_sent", 0)
    dropped = getattr(emu, "tx_dropped", 0)
    out.write(f"stopped: {sent} frames sent, {dropped} not sent (no host reading)\n")
    out.flush()
    return 0
