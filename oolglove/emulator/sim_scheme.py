"""The ``sim://`` scheme, an in-process emulated glove: ``sim://right?rate=500&drop=0.01``.

Runs the emulator's `DeviceCore` inside the host process through an `InProcessDevice` (real
COBS bytes, same fault injection as the serial emulator), pulled by the reader of an
`InProcessTransport`. This module is the emulator's transport plug-in: it registers the
``sim`` scheme when imported (``oolglove.transport.registry`` names it as a built-in), so
the transports themselves never import the emulator or the hand simulator behind it.

URL target: ``right`` or ``left`` (default right; ``sim://?side=left`` says the same; a
target and a ``side`` that disagree are refused). Option names take dashes or underscores
(``unplug-after`` = ``unplug_after``). Query options (all optional):
    rate (Hz, 200), drop, corrupt, delete, duplicate, reorder (probabilities per frame),
    jitter (ms), unplug_after (s), replug_after (s, 0.5; only with unplug_after),
    clock_jump (s: reboot then), clock_start (device clock at power-up, us), drift_ppm,
    seed, record (keep the last N sent messages by seq in ``transport.device.core.emitted``),
    device (attach to an `InProcessDevice` registered with `register_sim_device`).
    motion (``rest`` or a hand-simulator preset such as ``grasp``; see
    `oolglove.emulator.options.MOTIONS`; as a keyword also any MotionSource object),
    procedure (with ``motion=autopilot``: ``person``, the default, or ``sensors``, the
    glove's sensor calibration, `oolglove calibrate-sensors`).
"""

from __future__ import annotations

from firmware_protocol import Message, StreamDecoder
from firmware_protocol.glove import RATE_MAX_HZ, RATE_MIN_HZ
from oolglove.emulator.core import DeviceCore
from oolglove.emulator.inprocess_device import InProcessDevice, Unplugged
from oolglove.emulator.options import DEFAULT_MOTION, build_configs, make_motion
from oolglove.transport import BadUrl, LinkLost, Options, Transport, TransportUrl, register_scheme

_DEVICES: dict[str, InProcessDevice] = {}


def register_sim_device(name: str, device: InProcessDevice) -> None:
    """Make ``sim://...?device=NAME`` attach to ``device`` (tests drive it directly)."""
    _DEVICES[name] = device


def unregister_sim_device(name: str) -> None:
    _DEVICES.pop(name, None)


class InProcessTransport(Transport):
    """A transport to an in-process `InProcessDevice` (what ``sim://`` URLs open)."""

    scheme = "sim"

    def __init__(self, device: InProcessDevice, **options) -> None:
        self.decoder = StreamDecoder(direction="device_to_host")
        super().__init__(**options)
        self.device = device
        self._conn: int | None = None

    def _connect(self) -> None:
        try:
            self._conn = self.device.connect()
        except Unplugged:
            raise LinkLost("sim: device unplugged") from None

    def _disconnect(self) -> None:
        self._conn = None

    def _read_messages(self, timeout_s: float) -> list[tuple[Message, bytes]]:
        if self._conn is None:
            raise LinkLost("sim: not connected")
        self.device.wait(min(timeout_s, max(0.0, self.device.next_due() - self.device.clock())))
        try:
            data = self.device.read(self._conn)
        except Unplugged:
            raise LinkLost("sim: device unplugged") from None
        return self.decoder.feed_with_raw(data) if data else []

    def _write_message(self, message: Message) -> None:
        if self._conn is None:
            raise LinkLost("sim: not connected")
        try:
            self.device.send_command(self._conn, message)  # answer read by _read_messages
        except Unplugged:
            raise LinkLost("sim: device unplugged") from None


def _from_url(url: TransportUrl, **options) -> InProcessTransport:
    opts = Options(url, options)
    side = _side(url, opts.get_str("side"))
    name = opts.get_str("device")
    motion = opts.pop_raw("motion")
    procedure = opts.get_str("procedure")
    if procedure is not None and motion != "autopilot":
        raise BadUrl(f"{url.raw!r}: option procedure only means something with "
                     f"motion=autopilot")  # fmt: skip
    unplug_after = opts.get_opt_float("unplug_after", lo=0.0)
    replug_after = opts.get_opt_float("replug_after", lo=0.0)
    if replug_after is not None and unplug_after is None:
        raise BadUrl(
            f"{url.raw!r}: option replug_after only means something with unplug_after "
            "(the device must be unplugged before it can be re-plugged)"
        )
    settings = dict(
        rate=opts.get_int("rate", 200, lo=RATE_MIN_HZ, hi=RATE_MAX_HZ),
        drop=opts.get_float("drop", 0.0, 0.0, 1.0),
        corrupt=opts.get_float("corrupt", 0.0, 0.0, 1.0),
        delete=opts.get_float("delete", 0.0, 0.0, 1.0),
        duplicate=opts.get_float("duplicate", 0.0, 0.0, 1.0),
        reorder=opts.get_float("reorder", 0.0, 0.0, 1.0),
        jitter_ms=opts.get_float("jitter", 0.0, lo=0.0),
        unplug_after_s=unplug_after,
        replug_after_s=0.5 if replug_after is None else replug_after,
        clock_jump_s=opts.get_opt_float("clock_jump", lo=0.0),
        clock_start_us=opts.get_int("clock_start", 0, lo=0, hi=(1 << 32) - 1),
        drift_ppm=opts.get_float("drift_ppm", 0.0, -1e5, 1e5),
        seed=opts.get_int("seed", 0),
    )
    record = opts.get_int("record", 0, lo=0)
    common = opts.common()
    opts.finish()
    if name is not None:
        device = _DEVICES.get(name)
        if device is None:
            raise BadUrl(f"{url.raw!r}: no simulated device registered as {name!r}")
        return InProcessTransport(device, **common)
    try:
        device_cfg, faults = build_configs(side=side, **settings)
    except ValueError as exc:
        raise BadUrl(f"{url.raw!r}: {exc}") from None
    if motion is None or isinstance(motion, str):
        try:
            extra = {} if procedure is None else {"procedure": procedure}
            motion = make_motion(motion or DEFAULT_MOTION, side, settings["rate"], settings["seed"],
                                 **extra)  # fmt: skip
        except ValueError as exc:
            raise BadUrl(f"{url.raw!r}: {exc}") from None
    core = DeviceCore(device_cfg, motion=motion, record=record)
    return InProcessTransport(InProcessDevice(core, faults), **common)


def _side(url: TransportUrl, option: str | None) -> str:
    """The glove side from the target and/or ``side=``; BadUrl when they disagree."""
    target = url.target.strip("/").lower()
    given = option.lower() if option is not None else None
    for text in (target, given):
        if text and text not in ("right", "left"):
            raise BadUrl(f"{url.raw!r}: side must be 'right' or 'left', not {text!r}")
    if target and given and target != given:
        raise BadUrl(
            f"{url.raw!r}: two different sides ({target} as the target, side={given}); "
            f"write sim://{given}"
        )
    return target or given or "right"


register_scheme("sim", _from_url)
