"""``oolglove demo``: an emulated glove on a pseudo-terminal, read back over the serial transport.

emulator -> pty -> serial transport -> StreamDecoder -> live statistics, for a few seconds,
then a summary; exit 0 when samples arrived intact. Later issues extend this to the full
pipeline (fusion, hand model, Zenoh).
"""

from __future__ import annotations

import argparse
import sys
import time

from oolglove.cli._args import add_device_options, build_device, positive


def add_parser(sub) -> None:
    p = sub.add_parser(
        "demo",
        help="end-to-end demo with an emulated glove",
        description="Run an emulated glove on a pseudo-terminal, read it back through the "
        "serial transport and show live statistics for a few seconds.",
    )
    p.add_argument(
        "--duration",
        type=positive,
        default=4.0,
        metavar="S",
        help="how long to stream, s (default 4)",
    )
    add_device_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from oolglove.cli._view import LiveView
    from oolglove.emulator.check import SentCheck
    from oolglove.emulator.pty import PtyEmulator
    from oolglove.transport import open_transport

    out = sys.stdout
    core, faults = build_device(args, record=1 << 16)
    with PtyEmulator(core, faults=faults) as emu:
        url = f"serial://{emu.path}"
        out.write(f"oolglove demo: emulated {args.side} glove at {args.rate} Hz on {emu.path}\n")
        out.write(f"reading {url} for {args.duration:g} s\n")
        out.flush()
        view = LiveView(out)
        interval = 0.25 if view.tty else 1.0
        check = SentCheck(core)
        with open_transport(url) as glove:
            glove.start_stream()
            end = time.monotonic() + args.duration
            next_show = time.monotonic() + interval
            while (now := time.monotonic()) < end:
                r = glove.recv(timeout_s=max(0.0, min(next_show, end) - now))
                if r is not None:
                    check.add(r)
                if time.monotonic() >= next_show:
                    view.show(glove)
                    next_show += interval
            glove.stop_stream()
            view.final(glove)
            s = glove.stats
    first = check.first_sample
    if first is not None:
        accel = first.message.accel_mps2(glove.ranges)
        out.write(f"first sample, hand module accel: {accel[0].round(2).tolist()} m/s^2\n")
    out.write(
        f"summary: {check.samples} samples, {check.mismatches} differing from what the "
        f"emulator sent, {s.frames_lost} lost, {s.crc_errors} CRC errors\n"
    )
    return 0 if check.samples > 0 and check.mismatches == 0 else 1
