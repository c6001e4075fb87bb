"""The CAN mapping of the wire protocol: messages <-> CAN frames, reassembly, bus load.

Every protocol message travels on CAN in frames with standard (11-bit) identifiers:

    arbitration_id = (function << 4) | node

``node`` (0..15) tells gloves apart on a shared bus (default left = 1, right = 2, see
`DEFAULT_NODES`); ``function`` (`Function`) says what the frame carries and sets its
priority: a lower id wins arbitration, so ping/pong (time sync) go first, then samples,
commands and acks, and device_info / device_status last. All multi-byte fields are
little-endian, as on the serial link.

imu_sample, classical CAN (13 frames of 8 bytes, every signal decodable from the DBC):

- ``IMU_HEAD``: timestamp_us u32, seq u16, side u8, crc8 u8. ``crc8`` is the low byte of
  CRC-32C over ``seq (u16 LE) | the 83-byte serial payload``: it proves that the 13 frames
  reassembled belong to one sample.
- ``IMU_ACCEL_m`` / ``IMU_GYRO_m`` for module m = 0 hand .. 5 little: x, y, z i16, then a
  u16 ``tag``: bits 0-11 = seq & 0xFFF, bits 12-15 = a status nibble (accel frame: status
  bits 0-3 present, accel_saturated, gyro_saturated, stale; gyro frame: status bits 4-7,
  reserved, 0).

imu_sample, CAN FD (2 frames of 48 bytes, bit rate switch): 72 bytes of accel/gyro alone
exceed the 64-byte maximum of one FD frame, so one frame per sample would cost resolution;
two 48-byte frames are the smallest lossless layout (48 + 48 bytes on the wire, where
64 + 32 would carry the same 96 bytes with a split field):

- ``IMU_FD_A``: seq u16, timestamp_us u32, status u8[6], accel i16[18] (48 bytes).
- ``IMU_FD_B``: seq u16, gyro i16[18], side u8, reserved u8, crc32 u32 (CRC-32C over
  ``seq | serial payload``), reserved u8[4] (48 bytes).

Every other message (both directions, classical frames on either bus): one or more segments
``index u8 | seq u16 | up to 5 payload bytes``, the payload being the serial payload cut at
field-element boundaries (so no value is split and the DBC can decode each segment); every
frame of a message has the length of its longest segment (shorter ones zero-padded). Ack
and every command fit one segment; pong, device_info and device_status take 2-4.

Reassembly (`CanDecoder`): frames are grouped per node by (kind, seq tag), in any order. A
message is delivered when all its frames are there and, for samples, the CRC matches. A
frame whose slot is already filled with other bytes ends that group (``conflicts``, never a
mixed sample); an identical frame is a duplicate (``duplicate_frames``). A group still
incomplete after ``window_frames`` (64) further frames or ``window_messages`` (8) delivered
messages of its node, or ``max_age_s`` (0.5 s) of frame time, is dropped and counted
(``incomplete``): an incomplete sample is never delivered (partial delivery would bypass the
CRC that rules out mixing; the fusion treats a missing sample as a gap, as on the serial
link). Firmware should transmit the frames of a message in id order through a transmit FIFO;
the decoder tolerates any order anyway.
"""

from __future__ import annotations

import enum
import math
import struct
from collections import OrderedDict
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from typing import NamedTuple

from crc32c import crc32c

from firmware_protocol._messages import MESSAGE_BY_TYPE, ImuSample, Side
from firmware_protocol.errors import EncodeError
from firmware_protocol.message import Message
from firmware_protocol.spec import SCALAR_TYPES, load_spec
from firmware_protocol.units import DEFAULT_RANGES

NODE_BITS = 4
MAX_NODE = (1 << NODE_BITS) - 1
DEFAULT_NODES = {Side.LEFT: 1, Side.RIGHT: 2}  # node id per glove side
CLASSICAL_MAX = 8
FD_SAMPLE_BYTES = 48
SEGMENT_HEADER = 3  # index u8, seq u16
SEGMENT_CAPACITY = CLASSICAL_MAX - SEGMENT_HEADER
SEQ_MODULO = 1 << 16
SEQ_WINDOW = 64
RESYNC_AFTER = 4
TAG_MASK = 0xFFF
DONE_MEMORY = 32  # completed groups remembered per node, to recognise repeated frames
FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
MODULE_NAMES = ("hand", "thumb", "index", "middle", "ring", "little")


class Function(enum.IntEnum):
    """CAN function codes (bits 4-10 of the id); lower = higher bus priority."""

    PING = 0x01
    PONG = 0x02
    IMU_FD_A = 0x03
    IMU_FD_B = 0x04
    IMU_HEAD = 0x05
    IMU_ACCEL_0 = 0x06  # accel of module m: 0x06 + 2 m; gyro of module m: 0x07 + 2 m
    IMU_GYRO_5 = 0x11
    START_STREAM = 0x18
    STOP_STREAM = 0x19
    SET_RATE = 0x1A
    IDENTIFY = 0x1B
    GET_INFO = 0x1C
    ACK = 0x20
    DEVICE_INFO = 0x28
    DEVICE_STATUS = 0x29


# segmented messages: msg_type -> function
SEGMENTED_FUNCTION = {
    0x13: Function.PING,
    0x04: Function.PONG,
    0x10: Function.START_STREAM,
    0x11: Function.STOP_STREAM,
    0x12: Function.SET_RATE,
    0x14: Function.IDENTIFY,
    0x15: Function.GET_INFO,
    0x05: Function.ACK,
    0x02: Function.DEVICE_INFO,
    0x03: Function.DEVICE_STATUS,
}
FUNCTION_TYPE = {f: t for t, f in SEGMENTED_FUNCTION.items()}

HEAD_STRUCT = struct.Struct("<IHBB")
MODULE_STRUCT = struct.Struct("<hhhH")
FD_A_STRUCT = struct.Struct("<HI6B18h")
FD_B_STRUCT = struct.Struct("<H18hBBI4x")
assert FD_A_STRUCT.size == FD_B_STRUCT.size == FD_SAMPLE_BYTES
_SEQ = struct.Struct("<H")


class CanFrame(NamedTuple):
    """One CAN frame: standard 11-bit id, data bytes, FD flag (FD frames use bit rate
    switch)."""

    arbitration_id: int
    data: bytes
    is_fd: bool = False


def can_id(function: int, node: int) -> int:
    """The 11-bit arbitration id of ``function`` for glove ``node`` (0..15)."""
    if not 0 <= node <= MAX_NODE:
        raise ValueError(f"CAN node id {node} outside [0, {MAX_NODE}]")
    return (int(function) << NODE_BITS) | node


def split_id(arbitration_id: int) -> tuple[int, int]:
    """(function, node) of an arbitration id."""
    return arbitration_id >> NODE_BITS, arbitration_id & MAX_NODE


def module_function(module: int, gyro: bool) -> int:
    return Function.IMU_ACCEL_0 + 2 * module + (1 if gyro else 0)


def fd_length(n: int) -> int:
    """The smallest valid CAN FD data length >= n."""
    for size in FD_LENGTHS:
        if size >= n:
            return size
    raise ValueError(f"{n} bytes exceed a CAN FD frame (64)")


def sample_crc(seq: int, payload: bytes) -> int:
    """CRC-32C over ``seq (u16 LE) | serial payload`` of an imu_sample."""
    return crc32c(_SEQ.pack(seq) + payload)


# ---------------------------------------------------------------- segment layouts


@dataclass(frozen=True)
class SegmentField:
    """One field element in a segment: name, element index (None: scalar), wire type,
    byte offset in the CAN frame's data."""

    field: str
    element: int | None
    type: str
    offset: int


@dataclass(frozen=True)
class SegmentLayout:
    """How a segmented message is cut: per segment, (payload start, payload length,
    fields)."""

    msg_type: int
    name: str
    segments: tuple[tuple[int, int, tuple[SegmentField, ...]], ...]

    @property
    def frame_length(self) -> int:
        """Data length of every frame of this message (shorter segments are zero-padded)."""
        return SEGMENT_HEADER + max(n for _, n, _ in self.segments)


def _build_layouts() -> dict[int, SegmentLayout]:
    spec = load_spec()
    out: dict[int, SegmentLayout] = {}
    for m in spec.messages:
        if m.id not in SEGMENTED_FUNCTION:
            continue
        segments: list[tuple[int, int, tuple[SegmentField, ...]]] = []
        start, used, fields = 0, 0, []
        for f, _offset in m.offsets():
            size = SCALAR_TYPES[f.type][1]
            for k in range(f.count):
                if used + size > SEGMENT_CAPACITY:
                    segments.append((start, used, tuple(fields)))
                    start, used, fields = start + used, 0, []
                el = k if f.count > 1 else None
                fields.append(SegmentField(f.name, el, f.type, SEGMENT_HEADER + used))
                used += size
        segments.append((start, used, tuple(fields)))
        out[m.id] = SegmentLayout(m.id, m.name, tuple(segments))
    return out


SEGMENT_LAYOUTS = _build_layouts()


# ---------------------------------------------------------------- encoding


def encode(message: Message, node: int, *, fd: bool = False) -> list[CanFrame]:
    """The CAN frames that carry ``message`` from/to glove ``node``, in transmit order.

    ``fd`` selects the CAN FD layout of imu_sample (2 frames instead of 13); other messages
    use classical frames on either bus. Raises EncodeError for out-of-range fields.
    """
    if not 0 <= node <= MAX_NODE:
        raise EncodeError(f"CAN node id {node} outside [0, {MAX_NODE}]")
    payload = message.pack_payload()  # checks every field and seq
    seq = message.seq
    if isinstance(message, ImuSample):
        return _encode_sample(message, payload, node, fd)
    layout = SEGMENT_LAYOUTS.get(message.MSG_TYPE)
    if layout is None:
        raise EncodeError(f"{message.NAME} has no CAN mapping")
    cid = can_id(SEGMENTED_FUNCTION[message.MSG_TYPE], node)
    pad = layout.frame_length - SEGMENT_HEADER
    return [
        CanFrame(cid, bytes([i]) + _SEQ.pack(seq) + payload[start : start + n].ljust(pad, b"\0"))
        for i, (start, n, _) in enumerate(layout.segments)
    ]


def _encode_sample(s: ImuSample, payload: bytes, node: int, fd: bool) -> list[CanFrame]:
    crc = sample_crc(s.seq, payload)
    if fd:
        a = FD_A_STRUCT.pack(s.seq, s.timestamp_us, *s.status, *s.accel)
        b = FD_B_STRUCT.pack(s.seq, *s.gyro, s.side, 0, crc)
        return [
            CanFrame(can_id(Function.IMU_FD_A, node), a, True),
            CanFrame(can_id(Function.IMU_FD_B, node), b, True),
        ]
    frames = [
        CanFrame(
            can_id(Function.IMU_HEAD, node),
            HEAD_STRUCT.pack(s.timestamp_us, s.seq, s.side, crc & 0xFF),
        )
    ]
    tag = s.seq & TAG_MASK
    for m in range(6):
        st = s.status[m]
        ax, ay, az = s.accel[3 * m : 3 * m + 3]
        gx, gy, gz = s.gyro[3 * m : 3 * m + 3]
        frames.append(
            CanFrame(
                can_id(module_function(m, False), node),
                MODULE_STRUCT.pack(ax, ay, az, tag | (st & 0x0F) << 12),
            )
        )
        frames.append(
            CanFrame(
                can_id(module_function(m, True), node),
                MODULE_STRUCT.pack(gx, gy, gz, tag | (st >> 4) << 12),
            )
        )
    return frames


def frames_to_bytes(frames: Iterable[CanFrame]) -> bytes:
    """A compact record of CAN frames (the ``raw`` bytes of a CAN-borne message): per frame
    ``id u16 LE | flags_len u8 (bit 7 = FD, bits 0-6 = data length) | data``."""
    out = bytearray()
    for f in frames:
        out += struct.pack("<HB", f.arbitration_id, len(f.data) | (0x80 if f.is_fd else 0))
        out += f.data
    return bytes(out)


def frames_from_bytes(raw: bytes) -> list[CanFrame]:
    """Inverse of `frames_to_bytes`; raises ValueError on a truncated record."""
    out, i = [], 0
    while i < len(raw):
        if i + 3 > len(raw):
            raise ValueError("truncated CAN frame record")
        cid, fl = struct.unpack_from("<HB", raw, i)
        n = fl & 0x7F
        if i + 3 + n > len(raw):
            raise ValueError("truncated CAN frame record")
        out.append(CanFrame(cid, bytes(raw[i + 3 : i + 3 + n]), bool(fl & 0x80)))
        i += 3 + n
    return out


# ---------------------------------------------------------------- decoding


@dataclass
class CanDecoderCounters:
    """What a CanDecoder has seen. Names shared with `DecoderCounters` mean the same."""

    frames_ok: int = 0  # messages delivered (one per protocol message, like the serial one)
    can_frames: int = 0  # CAN frames fed
    crc_errors: int = 0  # reassembled sample whose CRC did not match (dropped)
    incomplete: int = 0  # messages dropped because frames were missing
    conflicts: int = 0  # groups dropped because two different frames claimed one slot
    duplicate_frames: int = 0  # identical CAN frame seen twice (ignored)
    unknown_id: int = 0  # id not in the mapping, extended/remote/error frames
    length_errors: int = 0  # frame data length wrong for its id, bad segment index
    field_errors: int = 0  # undefined enum value
    other_node: int = 0  # frames of another glove (ignored, not an error)
    other_direction: int = 0  # frames going the other way (ignored, not an error)
    seq_gaps: int = 0  # times the sequence jumped forward by more than one
    frames_lost: int = 0  # messages missing in those jumps (less those that came late)
    duplicates: int = 0  # messages whose seq was already delivered (dropped)
    out_of_order: int = 0  # samples older than the newest sample delivered (dropped)
    late_delivered: int = 0  # non-sample messages delivered after newer ones (not lost)
    resyncs: int = 0  # sender restarted its counter

    @property
    def framing_errors(self) -> int:
        """Reassembly failures: incomplete + conflicting groups."""
        return self.incomplete + self.conflicts

    @property
    def unknown_type(self) -> int:
        return self.unknown_id

    @property
    def version_errors(self) -> int:
        return 0

    @property
    def bad_frames(self) -> int:
        return (
            self.crc_errors
            + self.incomplete
            + self.conflicts
            + self.unknown_id
            + self.length_errors
            + self.field_errors
        )

    def as_dict(self) -> dict[str, int]:
        d = asdict(self)
        d["framing_errors"] = self.framing_errors
        d["bad_frames"] = self.bad_frames
        return d


@dataclass
class _Group:
    parts: dict[int, bytes]
    needed: int
    born_frame: int
    born_time: float | None
    born_delivered: int
    frames: dict[int, CanFrame] = field(default_factory=dict)


class _SeqTracker:
    """Order-tolerant sequence accounting over every message of one node.

    A forward jump counts the skipped seqs as lost at once (as the serial decoder does); a
    skipped message that still arrives within `SEQ_WINDOW` is delivered if it is not a
    sample (low-priority frames may be overtaken on CAN) and taken off ``frames_lost``
    (``late_delivered``); a late sample is dropped (``out_of_order``). A message more than
    `SEQ_WINDOW` behind, or `RESYNC_AFTER` backward ones in a row, mean the sender
    restarted its counter: tracking restarts there (``resyncs``), as in the serial decoder.
    """

    def __init__(self) -> None:
        self.hi: int | None = None
        self.seen = 0  # bit k: seq (hi - k) delivered
        self.back_run = 0
        self.span = 0  # seqs since tracking (re)started, up to SEQ_WINDOW
        self.last_sample: int | None = None

    def accept(self, seq: int, is_sample: bool, c: CanDecoderCounters) -> bool:
        if self.hi is None:
            self._restart(seq, is_sample)
            return True
        d = (seq - self.hi) % SEQ_MODULO
        if 0 < d < SEQ_MODULO // 2:
            if d > 1:
                c.seq_gaps += 1
                c.frames_lost += d - 1
            self.seen = ((self.seen << d) | 1) & ((1 << SEQ_WINDOW) - 1) if d < SEQ_WINDOW else 1
            self.hi = seq
            self.span = min(SEQ_WINDOW, self.span + d)
            self.back_run = 0
            if is_sample:
                self.last_sample = seq
            return True
        back = (self.hi - seq) % SEQ_MODULO
        if back >= SEQ_WINDOW:  # far behind: the sender restarted its counter (reboot)
            c.resyncs += 1
            self._restart(seq, is_sample)
            return True
        if (self.seen >> back) & 1:
            c.duplicates += 1
            return False
        self.back_run += 1
        if self.back_run >= RESYNC_AFTER:  # a run of backward messages: restarted, too
            c.resyncs += 1
            self._restart(seq, is_sample)
            return True
        if is_sample:
            c.out_of_order += 1  # samples stay in increasing seq
            return False
        self.seen |= 1 << back
        if back < self.span:  # counted lost by a forward jump: it was only late
            c.frames_lost -= 1
        c.late_delivered += 1
        return True

    def _restart(self, seq: int, is_sample: bool) -> None:
        self.hi, self.seen, self.back_run, self.span = seq, 1, 0, 1
        self.last_sample = seq if is_sample else None


class _NodeState:
    def __init__(self) -> None:
        self.groups: dict[tuple, _Group] = {}
        self.frames = 0
        self.delivered = 0
        self.seq = _SeqTracker()
        self.done: OrderedDict[tuple, dict[int, bytes]] = OrderedDict()  # recently completed


class CanDecoder:
    """Reassemble CAN frames into protocol messages; never raises on bad frames.

    node: the glove to decode (0..15), or None for every node (state kept per node, so
        interleaved gloves never mix).
    direction: "device_to_host" (a host), "host_to_device" (a device), or None.
    window_frames: a group still incomplete after this many further frames of its node is
        dropped (default 64, about 5 classical samples) ...
    window_messages: ... or after this many messages of its node were delivered (default
        8: about 8 samples on CAN FD) ...
    max_age_s: ... or after this many seconds of frame time, when `feed` is given
        timestamps (default 0.5 s).
    sequence: track the sender's seq (drop duplicate, late and repeated messages; count
        losses). Default True, for a host; a device decoding commands passes False, so a
        restarted host whose command counter starts again at 0 is still obeyed.

    ``feed(frame, timestamp)`` takes a `CanFrame` or anything with ``arbitration_id``,
    ``data``, ``is_fd`` (a ``can.Message``: its extended, remote and error frames are
    counted as ``unknown_id``). Output order: samples strictly increase in seq (late ones
    are dropped, ``out_of_order``); other messages are delivered as they complete.
    """

    def __init__(
        self,
        node: int | None = None,
        direction: str | None = "device_to_host",
        *,
        window_frames: int = 64,
        window_messages: int = 8,
        max_age_s: float = 0.5,
        sequence: bool = True,
    ) -> None:
        if direction not in (None, "device_to_host", "host_to_device"):
            raise ValueError(
                f"direction must be device_to_host, host_to_device or None, not {direction!r}"
            )
        if node is not None and not 0 <= node <= MAX_NODE:
            raise ValueError(f"CAN node id {node} outside [0, {MAX_NODE}]")
        self.node = node
        self.direction = direction
        self.window_frames = window_frames
        self.window_messages = window_messages
        self.max_age_s = max_age_s
        self.sequence = sequence
        self.counters = CanDecoderCounters()
        self._nodes: dict[int, _NodeState] = {}

    def __getattr__(self, name: str):
        counters = self.__dict__.get("counters")
        if counters is not None and hasattr(counters, name):
            return getattr(counters, name)
        raise AttributeError(name)

    def reset_sequence(self) -> None:
        """Forget sequence history and partial groups (call after reconnecting)."""
        self._nodes.clear()

    def feed(self, frame, timestamp: float | None = None) -> list[Message]:
        """Messages completed by this frame."""
        return [m for m, _ in self.feed_with_raw(frame, timestamp)]

    def feed_many(self, frames: Iterable, timestamp: float | None = None) -> list[Message]:
        out: list[Message] = []
        for f in frames:
            out.extend(self.feed(f, timestamp))
        return out

    def feed_with_raw(self, frame, timestamp: float | None = None) -> list[tuple[Message, bytes]]:
        """Like `feed`, also returning each message's frames as `frames_to_bytes` bytes."""
        c = self.counters
        c.can_frames += 1
        try:
            cid = int(frame.arbitration_id)
            data = bytes(frame.data)
            is_fd = bool(getattr(frame, "is_fd", False))
        except (AttributeError, TypeError, ValueError):
            c.unknown_id += 1
            return []
        if (
            getattr(frame, "is_extended_id", False)
            or getattr(frame, "is_remote_frame", False)
            or getattr(frame, "is_error_frame", False)
            or not 0 <= cid <= 0x7FF
        ):
            c.unknown_id += 1
            return []
        function, node = split_id(cid)
        kind = self._kind(function)
        if kind is None:
            c.unknown_id += 1
            return []
        if self.node is not None and node != self.node:
            c.other_node += 1
            return []
        if self.direction is not None and kind[2] != self.direction:
            c.other_direction += 1
            return []
        st = self._nodes.get(node)
        if st is None:
            st = self._nodes[node] = _NodeState()
        st.frames += 1
        self._expire(st, timestamp)
        parsed = self._parse(kind, data, is_fd)
        if parsed is None:
            c.length_errors += 1
            return []
        key, index, needed = parsed
        g = st.groups.get(key)
        if g is None:
            done = st.done.get(key) if self.sequence else None
            if done is not None and done.get(index) == data:
                c.duplicate_frames += 1  # a repeat of a frame of a completed message
                return []
        else:
            old = g.parts.get(index)
            if old is not None:
                if old == data:
                    c.duplicate_frames += 1
                    return []
                c.conflicts += 1
                g = None
        if g is None:
            g = st.groups[key] = _Group({}, needed, st.frames, timestamp, st.delivered)
        g.parts[index] = data
        g.frames[index] = CanFrame(cid, data, is_fd)
        if len(g.parts) < g.needed:
            return []
        del st.groups[key]
        if self.sequence:
            st.done[key] = g.parts
            if len(st.done) > DONE_MEMORY:
                st.done.popitem(last=False)
        msg = self._assemble(key, g)
        if msg is None:
            return []
        if self.sequence and not st.seq.accept(msg.seq, isinstance(msg, ImuSample), c):
            return []
        c.frames_ok += 1
        st.delivered += 1
        raw = frames_to_bytes(g.frames[i] for i in sorted(g.frames))
        return [(msg, raw)]

    # -------------------------------------------------------------- internals

    @staticmethod
    def _kind(function: int) -> tuple[str, int, str] | None:
        """(kind, detail, direction) for a function code."""
        if function == Function.IMU_HEAD:
            return ("head", 0, "device_to_host")
        if Function.IMU_ACCEL_0 <= function <= Function.IMU_GYRO_5:
            return ("module", function - Function.IMU_ACCEL_0, "device_to_host")
        if function == Function.IMU_FD_A:
            return ("fd", 0, "device_to_host")
        if function == Function.IMU_FD_B:
            return ("fd", 1, "device_to_host")
        t = FUNCTION_TYPE.get(function)  # type: ignore[call-overload]
        if t is None:
            return None
        return ("seg", t, MESSAGE_BY_TYPE[t].DIRECTION)

    @staticmethod
    def _parse(kind: tuple[str, int, str], data: bytes, is_fd: bool):
        """(group key, slot index, slots needed) or None for a malformed frame."""
        k, detail, _ = kind
        if k == "head":
            if len(data) != CLASSICAL_MAX:
                return None
            seq = _SEQ.unpack_from(data, 4)[0]
            return ("imu", seq & TAG_MASK), 0, 13
        if k == "module":
            if len(data) != CLASSICAL_MAX:
                return None
            tag = _SEQ.unpack_from(data, 6)[0] & TAG_MASK
            return ("imu", tag), 1 + detail, 13
        if k == "fd":
            if len(data) != FD_SAMPLE_BYTES:
                return None
            return ("imufd", _SEQ.unpack_from(data, 0)[0]), detail, 2
        layout = SEGMENT_LAYOUTS[detail]
        if len(data) < SEGMENT_HEADER:
            return None
        index = data[0]
        if index >= len(layout.segments):
            return None
        n = layout.frame_length
        if len(data) != n and not (is_fd and len(data) == fd_length(n)):
            return None
        seq = _SEQ.unpack_from(data, 1)[0]
        return (detail, seq), index, len(layout.segments)

    def _expire(self, st: _NodeState, now: float | None) -> None:
        if not st.groups:
            return
        limit = st.frames - self.window_frames
        done = st.delivered - self.window_messages
        for key in [
            k
            for k, g in st.groups.items()
            if g.born_frame < limit
            or g.born_delivered < done
            or (now is not None and g.born_time is not None and now - g.born_time > self.max_age_s)
        ]:
            del st.groups[key]
            self.counters.incomplete += 1

    def _assemble(self, key: tuple, g: _Group) -> Message | None:
        c = self.counters
        p = g.parts
        if key[0] == "imu":
            ts, seq, side, crc8 = HEAD_STRUCT.unpack(p[0])
            status, accel, gyro = [], [], []
            for m in range(6):
                ax, ay, az, atag = MODULE_STRUCT.unpack(p[1 + 2 * m])
                gx, gy, gz, gtag = MODULE_STRUCT.unpack(p[2 + 2 * m])
                status.append((atag >> 12) | (gtag >> 12) << 4)
                accel += (ax, ay, az)
                gyro += (gx, gy, gz)
            check = crc8
        elif key[0] == "imufd":
            seq, ts, *rest = FD_A_STRUCT.unpack(p[0])
            status, accel = rest[:6], rest[6:]
            _seqb, *restb = FD_B_STRUCT.unpack(p[1])
            gyro, side, crc32 = restb[:18], restb[18], restb[20]
            check = crc32
        else:
            layout = SEGMENT_LAYOUTS[key[0]]
            payload = b"".join(
                p[i][SEGMENT_HEADER : SEGMENT_HEADER + n]
                for i, (_, n, _) in enumerate(layout.segments)
            )
            cls = MESSAGE_BY_TYPE[key[0]]
            msg = cls.unpack_payload(payload, key[1])
            if cls._ENUMS and msg.invalid_enum_fields():
                c.field_errors += 1
                return None
            return msg
        payload = ImuSample._STRUCT.pack(ts, side, *status, *accel, *gyro)
        crc = sample_crc(seq, payload)
        crc_ok = (crc & 0xFF) == check if key[0] == "imu" else crc == check
        if not crc_ok:
            c.crc_errors += 1
            return None
        msg = ImuSample(ts, side, tuple(status), tuple(accel), tuple(gyro), seq)
        if msg.invalid_enum_fields():
            c.field_errors += 1
            return None
        return msg


def decode_all(frames: Iterable, node: int | None = None, direction: str | None = None):
    """Decode a finite list of frames (convenience for tests and tools)."""
    dec = CanDecoder(node, direction)
    return dec.feed_many(frames)


# ---------------------------------------------------------------- bus load

ARB_BITRATE = 1_000_000
FD_DATA_BITRATE = 5_000_000


def _stuff_count(bits: list[int]) -> int:
    """Stuff bits the CAN bit-stuffing rule inserts into ``bits``."""
    n, run, last = 0, 0, None
    for b in bits:
        if b == last:
            run += 1
        else:
            run, last = 1, b
        if run == 5:
            n += 1
            last = 1 - b  # the stuff bit starts a new run
            run = 1
    return n


def _bits(value: int, width: int) -> list[int]:
    return [(value >> (width - 1 - i)) & 1 for i in range(width)]


def _crc15(bits: list[int]) -> int:
    crc = 0
    for b in bits:
        nxt = b ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= 0x4599
    return crc


def classical_frame_bits(frame: CanFrame | None = None, n: int = 8, worst: bool = False) -> int:
    """Bits on the wire of a classical standard-id data frame with ``n`` data bytes
    (44 + 8n fixed bits + 3 intermission). worst: worst-case stuffing; otherwise the exact
    stuffing of ``frame``."""
    if frame is not None:
        n = len(frame.data)
    fixed = 1 + 11 + 3 + 4 + 8 * n + 15 + 1 + 2 + 7 + 3  # SOF..CRC, delim, ACK, EOF, IFS
    stuffable = 34 + 8 * n  # SOF .. CRC
    if worst or frame is None:
        return fixed + (stuffable - 1) // 4
    head = [0, *_bits(frame.arbitration_id, 11), 0, 0, 0, *_bits(n, 4)]
    body = [b for byte in frame.data for b in _bits(byte, 8)]
    bits = head + body
    bits += _bits(_crc15(bits), 15)
    return fixed + _stuff_count(bits)


def fd_frame_time_s(
    frame: CanFrame | None = None,
    n: int = 48,
    worst: bool = False,
    arb_bitrate: int = ARB_BITRATE,
    data_bitrate: int = FD_DATA_BITRATE,
) -> float:
    """Seconds on the wire of a CAN FD standard-id frame with bit rate switch (ISO 11898-1:
    SOF, id, RRS, IDE, FDF, res, BRS at the arbitration rate; ESI, DLC, data, stuff count,
    CRC-17/21 with fixed stuff bits, CRC delimiter at the data rate; ACK, EOF, IFS at the
    arbitration rate)."""
    if frame is not None:
        n = len(frame.data)
    n = fd_length(n)
    crc_len = 17 if n <= 16 else 21
    arb = 17 + 12  # SOF..BRS, ACK + delim + EOF + IFS
    data = 1 + 4 + 8 * n + 4 + crc_len + math.ceil((4 + crc_len) / 4) + 1
    if worst or frame is None:
        dyn = (17 + 5 + 8 * n - 1) // 4
    else:
        dlc = FD_LENGTHS.index(n)
        bits = [0, *_bits(frame.arbitration_id, 11), 0, 0, 1, 0, 1, 0, *_bits(dlc, 4)]
        bits += [b for byte in frame.data for b in _bits(byte, 8)]
        dyn = _stuff_count(bits)
    arb_dyn = min(dyn, 4)
    return (arb + arb_dyn) / arb_bitrate + (data + dyn - arb_dyn) / data_bitrate


def typical_samples(count: int = 100, seed: int = 1) -> list[ImuSample]:
    """Representative samples for bus-load figures: a hand moving gently, 16 g / 2000 dps
    ranges (gravity ~2048 counts, gyro within +-500 counts), all modules present."""
    import random

    rng = random.Random(seed)
    out = []
    for i in range(count):
        accel = []
        gyro = []
        for _m in range(6):
            accel += [rng.randint(-300, 300), rng.randint(-300, 300), 2048 + rng.randint(-200, 200)]
            gyro += [rng.randint(-500, 500) for _ in range(3)]
        out.append(ImuSample(1000 * i, 1, (1,) * 6, tuple(accel), tuple(gyro), i * 3 % 65536))
    return out


def bus_load_table(rates_hz: Iterable[int] = (200, 500, 1000), node: int = 2) -> list[dict]:
    """Bus load of one glove streaming imu_sample, per link and rate.

    Rows (dicts): link, rate_hz, frames_per_sample, data_bytes_per_sample,
    us_per_sample_worst / _typical (bus time, microseconds, worst-case / typical stuffing),
    load_pct_worst / _typical (percent of the bus for one glove), gloves_at_80pct (how many
    gloves fit under 80 % worst-case load). Links: classical CAN at 1 Mbit/s, CAN FD at
    1 Mbit/s arbitration + 5 Mbit/s data. Typical = exact stuffing of `typical_samples`.
    """
    samples = typical_samples()
    links = []
    for fd in (False, True):
        frames = encode(samples[0], node, fd=fd)
        nbytes = sum(len(f.data) for f in frames)
        if fd:
            worst = sum(fd_frame_time_s(f, worst=True) for f in frames)
            typ = sum(fd_frame_time_s(f) for s in samples for f in encode(s, node, fd=True))
            name = "CAN FD 1 Mbit/s + 5 Mbit/s data"
        else:
            worst = sum(classical_frame_bits(f, worst=True) for f in frames) / ARB_BITRATE
            typ = sum(classical_frame_bits(f) for s in samples for f in encode(s, node))
            typ /= ARB_BITRATE
            name = "classical CAN 1 Mbit/s"
        typ /= len(samples)
        links.append((name, len(frames), nbytes, worst, typ))
    rows = []
    for name, nframes, nbytes, worst, typ in links:
        for r in rates_hz:
            rows.append(
                {
                    "link": name,
                    "rate_hz": r,
                    "frames_per_sample": nframes,
                    "data_bytes_per_sample": nbytes,
                    "us_per_sample_worst": round(worst * 1e6, 1),
                    "us_per_sample_typical": round(typ * 1e6, 1),
                    "load_pct_worst": round(100 * worst * r, 1),
                    "load_pct_typical": round(100 * typ * r, 1),
                    "gloves_at_80pct": int(0.8 // (worst * r)),
                }
            )
    return rows


# ---------------------------------------------------------------- documentation


def _md_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def describe_markdown() -> str:
    """The CAN section of docs/protocol.md: ids, layouts with byte offsets, reassembly rule,
    bus load."""
    spec = load_spec()
    acc = DEFAULT_RANGES.accel_scale
    gyr = DEFAULT_RANGES.gyro_scale
    parts = [
        "## CAN mapping",
        "",
        "Standard 11-bit identifiers, `id = (function << 4) | node`. `node` 0..15 tells gloves "
        "apart on one bus (default left = 1, right = 2); a lower id wins arbitration, so "
        "time sync goes first, then samples, commands and acks, status last. Multi-byte "
        "fields are little-endian. Generated DBC: `python -m firmware_protocol.dbcgen OUT_DIR` "
        f"(`oolglove_can.dbc`; accel in m/s^2 at +-{DEFAULT_RANGES.accel_range_g:g} g = "
        f"{acc:.6g} m/s^2 per count, gyro in rad/s at +-{DEFAULT_RANGES.gyro_range_dps:g} "
        f"deg/s = {gyr:.6g} rad/s per count: the default ranges; scale by device_info for "
        "others).",
        "",
        "### Identifiers",
        "",
    ]
    rows = []
    for f in Function:
        if f == Function.IMU_ACCEL_0:
            for m in range(6):
                for g in (False, True):
                    fn = module_function(m, g)
                    rows.append(
                        [
                            f"0x{fn:02X}",
                            f"0x{can_id(fn, 1):03X} / 0x{can_id(fn, 2):03X}",
                            f"imu_sample {'gyro' if g else 'accel'} of module {m} "
                            f"({MODULE_NAMES[m]})",
                            "device -> host",
                            "classical",
                        ]
                    )
            continue
        if f == Function.IMU_GYRO_5:
            continue
        t = FUNCTION_TYPE.get(f)
        if t is not None:
            m = spec.messages[[x.id for x in spec.messages].index(t)]
            what = f"{m.name} ({len(SEGMENT_LAYOUTS[t].segments)} segment(s))"
            direction = m.direction.replace("_to_", " -> ").replace("_", " ")
            link = "classical"
        else:
            what = {
                Function.IMU_FD_A: "imu_sample part A (FD)",
                Function.IMU_FD_B: "imu_sample part B (FD)",
                Function.IMU_HEAD: "imu_sample head",
            }[f]
            direction = "device -> host"
            link = "FD, BRS" if f in (Function.IMU_FD_A, Function.IMU_FD_B) else "classical"
        rows.append(
            [f"0x{f:02X}", f"0x{can_id(f, 1):03X} / 0x{can_id(f, 2):03X}", what, direction, link]
        )
    parts.append(_md_table(["function", "id left / right", "carries", "direction", "frame"], rows))
    parts += [
        "",
        "### imu_sample on classical CAN: 13 frames of 8 bytes",
        "",
        _md_table(
            ["frame", "bytes", "content"],
            [
                ["head", "0-3", "timestamp_us u32"],
                ["head", "4-5", "seq u16"],
                ["head", "6", "side u8"],
                ["head", "7", "crc8: low byte of CRC-32C over seq (u16 LE) + 83-byte payload"],
                ["accel m / gyro m", "0-5", "x, y, z i16 (counts)"],
                [
                    "accel m / gyro m",
                    "6-7",
                    "tag u16: bits 0-11 seq & 0xFFF, bits 12-15 status "
                    "nibble (accel: status bits 0-3; gyro: bits 4-7)",
                ],
            ],
        ),
        "",
        "### imu_sample on CAN FD: 2 frames of 48 bytes (bit rate switch)",
        "",
        "The 36 accel/gyro values alone are 72 bytes, more than the 64 bytes of one FD frame, "
        "so one frame per sample would need fewer bits per value. Two 48-byte frames are the "
        "smallest lossless layout whose fields each lie in one frame.",
        "",
        _md_table(
            ["frame", "bytes", "content"],
            [
                ["A", "0-1", "seq u16"],
                ["A", "2-5", "timestamp_us u32"],
                ["A", "6-11", "status u8[6]"],
                ["A", "12-47", "accel i16[18], module-major x, y, z"],
                ["B", "0-1", "seq u16"],
                ["B", "2-37", "gyro i16[18]"],
                ["B", "38", "side u8"],
                ["B", "39", "reserved (0)"],
                ["B", "40-43", "CRC-32C over seq (u16 LE) + 83-byte payload"],
                ["B", "44-47", "reserved (0)"],
            ],
        ),
        "",
        "### Other messages: segments",
        "",
        "Each segment: byte 0 segment index, bytes 1-2 seq u16, then up to 5 payload bytes; "
        "the serial payload is cut between field elements; all frames of a message have the "
        "length of its longest segment (zero-padded). Classical frames on either bus.",
        "",
    ]
    rows = []
    for t, layout in SEGMENT_LAYOUTS.items():
        for i, (_, _, fields) in enumerate(layout.segments):
            desc = ", ".join(
                f"{fl.offset}: {fl.field}{'' if fl.element is None else f'[{fl.element}]'} "
                f"{fl.type}"
                for fl in fields
            )
            rows.append([layout.name, f"0x{SEGMENTED_FUNCTION[t]:02X}", str(i), desc or "(none)"])
    parts.append(_md_table(["message", "function", "segment", "byte: field"], rows))
    parts += [
        "",
        "### Reassembly",
        "",
        "Frames are grouped per node by (kind, seq tag) in any order: the 12-bit tag for "
        "classical samples, the full seq otherwise. A message is delivered when all its frames "
        "are in and, for samples, the CRC matches (so two samples are never mixed). A frame "
        "that claims a filled slot with other bytes drops the group (`conflicts`); an identical "
        "one is ignored (`duplicate_frames`). A group still incomplete after 64 further frames "
        "or 8 delivered messages of its node, or 0.5 s, is dropped and counted (`incomplete`): "
        "incomplete samples are never delivered, a lost frame costs its sample, as on the "
        "serial link. Samples come "
        "out in increasing seq; the seq counter (shared by all message types) counts lost, "
        "duplicated and late messages as the serial decoder does. Firmware should send a "
        "message's frames in id order through a transmit FIFO.",
        "",
        "### Bus load (one glove)",
        "",
    ]
    rows = [
        [
            r["link"],
            str(r["rate_hz"]),
            str(r["frames_per_sample"]),
            f"{r['us_per_sample_worst']:.0f} / {r['us_per_sample_typical']:.0f}",
            f"{r['load_pct_worst']:.1f} % / {r['load_pct_typical']:.1f} %",
            str(r["gloves_at_80pct"]),
        ]
        for r in bus_load_table()
    ]
    parts.append(
        _md_table(
            [
                "link",
                "rate Hz",
                "frames/sample",
                "us/sample worst / typical",
                "load worst / typical",
                "gloves under 80 %",
            ],
            rows,
        )
    )
    parts += [
        "",
        "Worst case counts every possible stuff bit; typical is the exact stuffing of "
        "representative samples. Status (1 Hz) and pings (2 Hz) add well under 0.1 %. "
        "Classical CAN carries two gloves at 200 Hz; 500 Hz and above need CAN FD.",
        "",
    ]
    return "\n".join(parts)
