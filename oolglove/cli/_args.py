"""Argument types and shared option groups for the subcommands (clear argparse errors)."""

from __future__ import annotations

import argparse

from oolglove.emulator.options import DEFAULT_MOTION, MOTIONS


def probability(text: str) -> float:
    try:
        p = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0.0 <= p <= 1.0:
        raise argparse.ArgumentTypeError(f"{text} is not a probability in [0, 1]")
    return p


def non_negative(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not v >= 0.0:
        raise argparse.ArgumentTypeError(f"{text} must be >= 0")
    return v


def positive(text: str) -> float:
    v = non_negative(text)
    if v == 0.0:
        raise argparse.ArgumentTypeError(f"{text} must be > 0")
    return v


def rate_hz(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer rate in Hz") from None
    if not 50 <= v <= 1000:
        raise argparse.ArgumentTypeError(f"{v} Hz is outside 50..1000 Hz")
    return v


def u32(text: str) -> int:
    try:
        v = int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 0 <= v < 1 << 32:
        raise argparse.ArgumentTypeError(f"{v} is not a u32 (0..4294967295)")
    return v


def add_device_options(p: argparse.ArgumentParser) -> None:
    """The emulated glove and its faults (shared by emulate and demo)."""
    g = p.add_argument_group("emulated glove")
    g.add_argument("--side", choices=("right", "left"), default="right", help="glove side")
    g.add_argument("--rate", type=rate_hz, default=200, help="sample rate, Hz (default 200)")
    g.add_argument(
        "--motion",
        choices=MOTIONS,
        default=DEFAULT_MOTION,
        help=f"what the hand does: a hand simulator preset (default {DEFAULT_MOTION}) or rest "
        "(a still hand with gentle finger flexion)",
    )
    g.add_argument(
        "--clock-start",
        type=u32,
        default=0,
        metavar="US",
        help="device clock at power-up, us (near 4294967295 to test the wrap)",
    )
    g.add_argument(
        "--drift-ppm", type=float, default=0.0, metavar="PPM", help="device clock rate error, ppm"
    )
    f = p.add_argument_group("fault injection (seeded)")
    f.add_argument(
        "--drop", type=probability, default=0.0, metavar="P", help="drop frames with probability P"
    )
    f.add_argument(
        "--corrupt",
        type=probability,
        default=0.0,
        metavar="P",
        help="flip 1-3 random bits in a frame with probability P",
    )
    f.add_argument(
        "--delete",
        type=probability,
        default=0.0,
        metavar="P",
        help="delete 1-3 random bytes of a frame with probability P",
    )
    f.add_argument(
        "--duplicate",
        type=probability,
        default=0.0,
        metavar="P",
        help="send a frame twice with probability P",
    )
    f.add_argument(
        "--reorder",
        type=probability,
        default=0.0,
        metavar="P",
        help="swap a frame with the next with probability P",
    )
    f.add_argument(
        "--jitter",
        type=non_negative,
        default=0.0,
        metavar="MS",
        help="sample timestamp jitter, +- milliseconds",
    )
    f.add_argument(
        "--unplug-after",
        type=non_negative,
        default=None,
        metavar="S",
        help="close the port S seconds after start",
    )
    f.add_argument(
        "--replug-after",
        type=non_negative,
        default=0.5,
        metavar="S",
        help="re-open it S seconds later (default 0.5)",
    )
    f.add_argument(
        "--clock-jump",
        type=non_negative,
        default=None,
        metavar="S",
        help="the device reboots (clock and frame counter restart) at S seconds",
    )
    f.add_argument("--seed", type=int, default=0, help="random seed for the faults")


def build_device(args: argparse.Namespace, record: int = 0):
    """(DeviceCore, FaultConfig) from `add_device_options` arguments."""
    from oolglove.emulator.core import DeviceCore
    from oolglove.emulator.options import build_configs, make_motion

    device_cfg, faults = build_configs(
        side=args.side,
        rate=args.rate,
        drop=args.drop,
        corrupt=args.corrupt,
        delete=args.delete,
        duplicate=args.duplicate,
        reorder=args.reorder,
        jitter_ms=args.jitter,
        unplug_after_s=args.unplug_after,
        replug_after_s=args.replug_after,
        clock_jump_s=args.clock_jump,
        clock_start_us=args.clock_start,
        drift_ppm=args.drift_ppm,
        seed=args.seed,
    )
    motion = make_motion(args.motion, args.side, args.rate, args.seed)
    return DeviceCore(device_cfg, motion=motion, record=record), faults
