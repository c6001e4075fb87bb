"""``oolglove inspect URL``: live link statistics for firmware bring-up.

Shows rate per module, drops, CRC and framing errors, time-sync offset and drift, latency;
refreshes a few times a second on a TTY and prints one plain line a second otherwise.
``--hex`` prints every frame (type, seq, bytes); ``--capture FILE`` writes the raw bytes to
an oolraw file that ``replay://FILE`` plays back. Exit status 1 when nothing was received.
"""

from __future__ import annotations

import argparse
import sys
import time

from oolglove.cli._args import non_negative, positive, rate_hz


def add_parser(sub) -> None:
    p = sub.add_parser(
        "inspect",
        help="live statistics of a glove link",
        description="Open a glove from a URL (serial:///dev/ttyACM0, sim://right, "
        "replay://FILE, slcan://..., can://...), start streaming and show live statistics.",
    )
    p.add_argument("url", help="transport URL, e.g. serial:///dev/ttyACM0?baud=921600")
    p.add_argument(
        "--duration",
        type=non_negative,
        default=None,
        metavar="S",
        help="stop after S seconds (default: until Ctrl-C or end of a replay)",
    )
    p.add_argument("--hex", action="store_true", help="print every frame as hex")
    p.add_argument(
        "--rate",
        type=rate_hz,
        default=None,
        metavar="HZ",
        help="ask the device for this sample rate first",
    )
    p.add_argument("--no-start", action="store_true", help="do not send start_stream")
    p.add_argument("--capture", metavar="FILE", help="write the raw link bytes to FILE (oolraw)")
    p.add_argument(
        "--interval",
        type=positive,
        default=None,
        metavar="S",
        help="refresh period, s (default 0.25 on a TTY, 1.0 otherwise)",
    )
    p.set_defaults(func=run)


def _frame_line(r, t0: float) -> str:
    m = r.message
    head = f"{r.host_time - t0:9.4f} {m.NAME:<13} seq {m.seq:5d} {len(r.raw):3d} B"
    return f"{head}  {r.raw.hex(' ')}"


def run(args: argparse.Namespace) -> int:
    from oolglove.cli._view import LiveView
    from oolglove.transport import CommandRejected, CommandTimeout, LinkLost, open_transport
    from oolglove.transport.capture import CaptureWriter

    out = sys.stdout
    view = LiveView(out, tty=False if args.hex else None)
    interval = args.interval or (0.25 if view.tty else 1.0)
    capture = CaptureWriter(args.capture) if args.capture else None
    try:
        with open_transport(args.url) as glove:
            try:
                if args.rate is not None:
                    glove.set_rate(args.rate)
                if not args.no_start:
                    glove.start_stream()
            except (CommandTimeout, CommandRejected, LinkLost) as exc:
                out.write(f"note: {exc} (will keep trying)\n")
            t0 = time.monotonic()
            end = None if args.duration is None else t0 + args.duration
            next_show = t0 + interval
            while True:
                now = time.monotonic()
                if end is not None and now >= end:
                    break
                wait = min(next_show, end if end is not None else next_show) - now
                r = glove.recv(timeout_s=max(0.0, wait))
                if r is not None:
                    if capture is not None:
                        capture.write(r.host_time, r.raw)
                    if args.hex:
                        out.write(_frame_line(r, t0) + "\n")
                elif glove.ended:
                    break
                if time.monotonic() >= next_show:
                    view.show(glove)
                    next_show += interval
            view.final(glove)
            received = glove.stats.messages
    except KeyboardInterrupt:
        return 0
    finally:
        if capture is not None:
            capture.close()
    if received == 0:
        print(f"oolglove inspect: nothing received from {args.url}", file=sys.stderr)
        return 1
    return 0
