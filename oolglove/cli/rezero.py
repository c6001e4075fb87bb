"""``oolglove rezero URL``: re-align a person's profile from one flat pose (about a second).

Loads ``<person>-<side>.json`` from the profile folder (or ``--profile PATH``), streams from
the glove until every module has been still for ``--still`` seconds (hand flat on the
table, fingers straight and together), re-zeroes the gyro biases and the mounts' tilt
(`calibration.rezero`) and writes the profile back atomically (the previous one kept as
``.json.bak``), or to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import deque
from pathlib import Path

from oolglove.cli._args import positive
from oolglove.cli._calibration_cli import (
    CLOCK_BACK_S,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_TIMEOUT,
    EXIT_USAGE,
    reported_side,
)

EPILOG = """\
exit status:
  0    profile re-zeroed and written
  1    a check failed (the hand was not flat, or turning), the glove failed, the profile
       could not be read or written
  2    usage error (bad arguments, no such profile)
  3    timed out: the hand was never still for --still seconds within --timeout
  130  interrupted (Ctrl-C, SIGTERM): the profile is unchanged
"""


class _Formatter(argparse.HelpFormatter):
    def _fill_text(self, text: str, width: int, indent: str) -> str:
        if "\n" in text:
            return "".join(indent + line for line in text.splitlines(keepends=True))
        return super()._fill_text(text, width, indent)


def add_parser(sub) -> None:
    p = sub.add_parser(
        "rezero",
        help="re-align a profile from one flat pose (mid-session drift)",
        description="Quick re-zero: hold the hand flat and still for about a second; the gyro "
        "biases and the mounts' tilt are re-estimated and the profile is written back.",
        epilog=EPILOG,
        formatter_class=_Formatter,
    )
    p.add_argument("url", help="the glove: serial://PATH, slcan://PATH, sim://...")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--person", help="whose profile (default: the login name)")
    src.add_argument("--profile", metavar="PATH", help="a profile file instead of the folder's")
    p.add_argument("--dir", help="profile folder (docs/profiles.md)")
    p.add_argument("--out", metavar="PATH", help="write the result to PATH (default: in place)")
    p.add_argument(
        "--still",
        type=positive,
        default=1.0,
        metavar="S",
        help="seconds of stillness to use (default 1.0)",
    )
    p.add_argument(
        "--timeout",
        type=positive,
        default=10.0,
        metavar="S",
        help="give up after S seconds without stillness (default 10)",
    )
    p.add_argument("--jsonl", action="store_true", help="one JSON result line on stdout")
    p.set_defaults(func=run)


def _say(args, event: dict, text: str, err: bool = False) -> None:
    if args.jsonl:
        sys.stdout.write(json.dumps(event) + "\n")
        sys.stdout.flush()
    else:
        print(text, file=sys.stderr if err else sys.stdout, flush=True)


def run(args: argparse.Namespace) -> int:
    from calibration import CalibrationError
    from calibration.rezero import rezero
    from oolglove.atomic_file import write_atomic
    from oolglove.cli.calibrate import _person
    from oolglove.profile import ProfileError
    from oolglove.profile_store import ProfileStore

    def fail(code: int, message: str) -> int:
        _say(
            args,
            {"event": "error", "message": message, "exit": code},
            f"oolglove rezero: {message}",
            err=True,
        )
        return code

    try:
        store = ProfileStore(args.dir)
        person = None if args.profile else _person(args)
    except ProfileError as e:
        return fail(EXIT_USAGE, str(e))
    if args.profile and not Path(args.profile).is_file():
        return fail(EXIT_USAGE, f"{args.profile}: no such profile")
    if not args.profile and not any(store.path_for(person, s).is_file() for s in ("right", "left")):
        return fail(EXIT_USAGE, f"no profile of {person!r} in {store.dir} (run oolglove calibrate)")
    try:
        frames, side = _still_frames(args)
    except _NeverStill as e:
        return fail(EXIT_TIMEOUT, str(e))
    except KeyboardInterrupt:
        return fail(EXIT_INTERRUPTED, "interrupted: the profile is unchanged")
    path = Path(args.profile) if args.profile else store.path_for(person, side)
    if not path.is_file():
        return fail(EXIT_USAGE, f"{path}: no such profile (run oolglove calibrate first)")
    try:
        profile = store.read(path)
    except ProfileError as e:
        return fail(EXIT_FAILED, str(e))
    if profile.side != side:
        return fail(EXIT_USAGE, f"{path} is a {profile.side} profile; the glove is {side}")
    import numpy as np

    t, a, g = (np.array(x) for x in zip(*frames, strict=True))
    try:
        res = rezero(profile, t, a, g)
    except CalibrationError as e:  # frames no estimate can use (units): say so, change nothing
        return fail(EXIT_FAILED, f"not re-zeroed: {e}")
    if res.profile is None:
        return fail(EXIT_FAILED, f"not re-zeroed: {res.quality.reason}")
    out = Path(args.out) if args.out else path
    try:
        if args.out or args.profile:
            write_atomic(out, (res.profile.to_json() + "\n").encode())
        else:
            out = store.save(res.profile, person)
    except OSError as e:
        return fail(EXIT_FAILED, f"cannot write {out}: {e.strerror}")
    figs = res.quality.figures
    _say(
        args,
        {
            "event": "saved",
            "profile": str(out),
            "tilt_deg": res.tilt_deg.round(3).tolist(),
            "bias_change_dps": res.bias_change_dps.round(4).tolist(),
        },
        f"re-zeroed {out}: mounts turned by up to {figs['tilt_max_deg']:.2f} deg, gyro biases "
        f"changed by up to {figs['bias_change_max_dps']:.3f} deg/s",
    )
    return EXIT_OK


class _NeverStill(Exception):
    pass


def _still_frames(args):
    """(frames [(t, accel, gyro)], side) of the first ``args.still`` s in which every
    module is still."""
    import numpy as np

    from calibration.still import DEFAULT_STILL
    from firmware_protocol import ImuSample
    from oolglove.transport import open_transport

    p = DEFAULT_STILL
    buf: deque = deque()
    with open_transport(args.url) as glove:
        glove.start_stream()
        info = glove.device_info or glove.request_info()
        side = reported_side(info) or "right"
        if not args.jsonl:
            print(f"hold the {side} hand flat and still, fingers straight and together", flush=True)
        end = time.monotonic() + args.timeout
        n = 0
        while time.monotonic() < end:
            r = glove.recv(timeout_s=0.2)
            if r is None or not isinstance(r.message, ImuSample) or r.device_time_us is None:
                continue
            t = r.device_time_us * 1e-6
            if buf and t <= buf[-1][0]:
                if buf[-1][0] - t <= CLOCK_BACK_S:
                    continue  # a repeated or reordered sample
                buf.clear()  # the glove's clock began again (a reboot): a new still window
            buf.append((t, r.message.accel_mps2(glove.ranges), r.message.gyro_rps(glove.ranges)))
            while buf and buf[0][0] < t - args.still:
                buf.popleft()
            n += 1
            if n % 10 or t - buf[0][0] < 0.98 * args.still:
                continue
            a = np.array([f[1] for f in buf])
            g = np.array([f[2] for f in buf])
            if not (np.isfinite(a).all() and np.isfinite(g).all()):
                continue
            if g.std(0).max() <= p.gyro_std_max and a.std(0).max() <= p.accel_std_max:
                glove.stop_stream()
                return list(buf), side
    raise _NeverStill(f"the hand was never still for {args.still:g} s within {args.timeout:g} s")
