"""``oolglove demo``: an emulated glove on a pseudo-terminal, read back over the serial transport.

emulator (hand simulator motion) -> pty -> serial transport -> StreamDecoder -> HandTracker
-> live statistics, for a few seconds, then a summary of the link and of the tracked hand;
exit 0 when samples arrived intact and were tracked. Later issues extend this to the Zenoh
bus, recording and export.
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
    from oolglove.live_tracking import LiveTracker
    from oolglove.profile import CalibrationProfile
    from oolglove.tracker import HandTracker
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
        live = LiveTracker(HandTracker(CalibrationProfile.default(args.side)))
        pinch_mm: list[float] = []
        with open_transport(url) as glove:
            glove.start_stream()
            end = time.monotonic() + args.duration
            next_show = time.monotonic() + interval
            while (now := time.monotonic()) < end:
                r = glove.recv(timeout_s=max(0.0, min(next_show, end) - now))
                if r is not None:
                    check.add(r)
                    state = live.feed(r, glove.ranges)
                    if state is not None:  # thumb tip to index tip, the gripper's cue
                        kp = state.keypoints
                        pinch_mm.append(float(((kp[4] - kp[8]) ** 2).sum() ** 0.5 * 1e3))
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
    st = live.stats
    if live.state is not None:
        tips = live.state.keypoints[[4, 8, 12, 16, 20]] * 1e3
        out.write(
            f"tracked {st.frames} frames (motion {args.motion}); HandTracker.update "
            f"p50 {st.latency_ms(50):.2f} ms, p99 {st.latency_ms(99):.2f} ms\n"
            f"thumb-index tip distance: {min(pinch_mm):.0f} to {max(pinch_mm):.0f} mm\n"
            f"last fingertips in H (mm): " + ", ".join(
                f"({x:.0f}, {y:.0f}, {z:.0f})" for x, y, z in tips) + "\n"
        )  # fmt: skip
    ok = check.samples > 0 and check.mismatches == 0 and st.frames > 0
    return 0 if ok else 1
