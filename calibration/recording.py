"""Calibration sessions on disk: every session the wizard runs is recorded, so it can be
re-estimated later (``oolglove calibrate --non-interactive --from FILE``) with better
estimators.

The file is an MCAP recording of the project's convention (``oolglove/record/format.py``,
DESIGN.md section 7):

* channel ``oolglove/{side}/raw`` (``RawLinkBytes``): every message's bytes as the
  transport received them (device info, samples, status, acks), so nothing is lost;
* channel ``oolglove/{side}/imu`` (``ImuFrame``): each sample decoded to SI units (the
  values the wizard was fed, float32), ``device_time_us`` the stream clock;
* channel ``oolglove/{side}/status`` (``GloveStatus``): one per device status message (about
  once a second): the board temperature the procedure notes beside the gyro bias, battery,
  and the link's counters at that moment;
* metadata ``oolglove.session`` (task "calibration", operator = the person, started_utc,
  oolglove_version, gloves), ``oolglove.calibration`` (key ``json``: :data:`SESSION_FORMAT`,
  the procedure: "person" for `oolglove calibrate`'s wizard, "sensors" for `oolglove
  calibrate-sensors`; the side, the person, the measurements in metres, the timing, the
  glove's serial number when it reported one), written at the start, and at the end
  ``oolglove.calibration.result`` (``json``: status, reason, the takes) and, when a profile
  was written, ``oolglove.profile.{side}``.

Sessions of either procedure are written and read here; re-running one with the other
procedure's command is an error naming the right one. The procedure sees
``t = device_time_us * 1e-6``, the float32 values of the imu channel and the last reported
temperature (:class:`SessionFrame`) both live and from the file, so re-running it on a file
reproduces the live result exactly.
"""

from __future__ import annotations

import json
import math
import struct
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from calibration.session import CalibrationError, HandMeasurements

SESSION_FORMAT = "oolglove.calibration_session"
#: The procedures a session can record: a person's calibration, a glove's sensor calibration.
PROCEDURES = ("person", "sensors")
SESSION_VERSION = 1
CALIBRATION_METADATA = "oolglove.calibration"
RESULT_METADATA = "oolglove.calibration.result"


class SessionFrame(NamedTuple):
    """One sample as a procedure is fed it: ``t`` device time (s), ``accel`` (6, 3) m/s^2,
    ``gyro`` (6, 3) rad/s (sensor frames), ``temperature_c`` the glove's last reported board
    temperature (deg C; NaN: none reported yet, or the glove does not report one)."""

    t: float
    accel: np.ndarray
    gyro: np.ndarray
    temperature_c: float = math.nan


def reported_temperature_c(status) -> float:
    """A `firmware_protocol.DeviceStatus`'s board temperature (deg C), NaN when the device
    does not report one (``temperature_cdeg`` -32768)."""
    return math.nan if status.temperature_cdeg == -32768 else status.temperature_cdeg * 0.01


@dataclass(frozen=True)
class SessionInfo:
    """The ``oolglove.calibration`` metadata: side, person, measurements (or None),
    timing name ("normal"/"fast"), ``procedure`` (:data:`PROCEDURES`; a file without one is
    a person's), the glove's ``glove_serial`` (DeviceInfo serial number; None: unknown)."""

    side: str
    person: str
    measurements: HandMeasurements | None
    timing: str = "normal"
    procedure: str = "person"
    glove_serial: int | None = None

    def to_json(self) -> str:
        m = self.measurements
        return json.dumps(
            {
                "format": SESSION_FORMAT,
                "version": SESSION_VERSION,
                "procedure": self.procedure,
                "side": self.side,
                "person": self.person,
                "timing": self.timing,
                "glove_serial": self.glove_serial,
                "measurements_m": None
                if m is None
                else {
                    "hand_length": m.hand_length,
                    "hand_breadth": m.hand_breadth,
                    "finger_lengths": dict(m.finger_lengths),
                    "palm_length": m.palm_length,
                },
            }
        )

    @classmethod
    def from_json(cls, text: str, where: str) -> SessionInfo:
        try:
            d = json.loads(text)
        except ValueError as e:
            raise CalibrationError(f"{where}: calibration metadata is not JSON ({e})") from None
        if not isinstance(d, dict) or d.get("format") != SESSION_FORMAT:
            raise CalibrationError(f"{where}: metadata format is not {SESSION_FORMAT!r}")
        if d.get("version") != SESSION_VERSION:
            raise CalibrationError(
                f"{where}: calibration session version {d.get('version')!r} is not supported "
                f"(this oolglove reads version {SESSION_VERSION})"
            )
        side = d.get("side")
        if side not in ("right", "left"):
            raise CalibrationError(f"{where}: side {side!r} is not 'right' or 'left'")
        m = d.get("measurements_m")
        meas = None
        if m is not None:
            try:
                meas = HandMeasurements(
                    float(m["hand_length"]),
                    float(m["hand_breadth"]),
                    {str(k): float(v) for k, v in (m.get("finger_lengths") or {}).items()},
                    None if m.get("palm_length") is None else float(m["palm_length"]),
                )
            except (KeyError, TypeError, ValueError, AttributeError) as e:
                raise CalibrationError(f"{where}: bad measurements_m ({e!r})") from None
        timing = d.get("timing", "normal")
        if timing not in ("normal", "fast"):
            raise CalibrationError(f"{where}: timing {timing!r} is not 'normal' or 'fast'")
        procedure = d.get("procedure", "person")
        if procedure not in PROCEDURES:
            raise CalibrationError(
                f"{where}: procedure {procedure!r} is not one of {', '.join(PROCEDURES)}"
            )
        serial = d.get("glove_serial")
        if serial is not None and (isinstance(serial, bool) or not isinstance(serial, int)):
            raise CalibrationError(f"{where}: glove_serial {serial!r} is not an integer")
        return cls(side, str(d.get("person", "")), meas, timing, procedure, serial)


def _link_kind(url: str) -> str:
    scheme = url.split("://", 1)[0].lower() if "://" in url else ""
    return {"serial": "serial", "slcan": "can", "can": "can"}.get(scheme, "other")


class SessionWriter:
    """Writes a calibration session (see the module docstring). ``add(received, accel,
    gyro, stats)`` per received message (accel, gyro (6, 3) SI for samples, None otherwise;
    ``stats`` the transport's `TransportStats`, for the status channel's counters);
    ``close(status, reason, takes, profile_json)`` writes the result and finishes the file.
    The file is written in chunks, so an interrupted session is still readable."""

    def __init__(self, path: str | Path, info: SessionInfo, url: str = "") -> None:
        from mcap.writer import CompressionType, Writer

        import oolglove
        from firmware_protocol import DeviceStatus
        from oolglove.messages import (
            MESSAGE_ENCODING,
            GloveStatus,
            ImuFrame,
            RawLinkBytes,
            schema,
        )
        from oolglove.record.format import PROFILE, SESSION_METADATA

        self.path = Path(path)
        self.info = info
        self._file = self.path.open("xb")
        self._w = Writer(self._file, chunk_size=256 * 1024, compression=CompressionType.NONE)
        self._w.start(profile=PROFILE, library=f"oolglove {oolglove.__version__}")
        self._ch = {}
        for cls, key in (
            (RawLinkBytes, f"oolglove/{info.side}/raw"),
            (ImuFrame, f"oolglove/{info.side}/imu"),
            (GloveStatus, f"oolglove/{info.side}/status"),
        ):
            name, enc, data = schema(cls)
            sid = self._w.register_schema(name, enc, data)
            self._ch[cls] = self._w.register_channel(key, MESSAGE_ENCODING, sid)
        self._ImuFrame, self._Raw, self._Status = ImuFrame, RawLinkBytes, GloveStatus
        self._DeviceStatus = DeviceStatus
        self._temperature_c = math.nan  # the last reported board temperature, deg C
        self._link = _link_kind(url)
        self._w.add_metadata(
            SESSION_METADATA,
            {
                "task": "calibration",
                "operator": info.person,
                "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                "oolglove_version": oolglove.__version__,
                "gloves": info.side,
            },
        )
        self._w.add_metadata(CALIBRATION_METADATA, {"json": info.to_json()})
        self._seq = {RawLinkBytes: 0, ImuFrame: 0, GloveStatus: 0}
        self.frames = 0
        self._closed = False

    def _add(self, cls, msg, log_ns: int) -> None:
        seq = self._seq[cls]
        self._seq[cls] = seq + 1
        payload = msg.encode(sequence=seq, send_time_ns=log_ns)
        self._w.add_message(
            self._ch[cls], log_time=log_ns, data=payload, publish_time=log_ns, sequence=seq
        )

    def add(self, received, accel=None, gyro=None, stats=None) -> SessionFrame | None:
        """Record one received message; for a sample (accel, gyro given) return what the
        procedure is fed: the :class:`SessionFrame` as stored (float32 values, device time,
        the last reported temperature). A device status also goes to the status channel."""
        from oolglove.messages import monotonic_to_host_ns

        log_ns = monotonic_to_host_ns(received.host_time)
        self._add(
            self._Raw,
            self._Raw(
                side=self.info.side,
                link=self._link,
                receive_time_ns=log_ns,
                data=bytes(received.raw),
            ),
            log_ns,
        )
        if isinstance(received.message, self._DeviceStatus):
            self._add_status(received.message, stats, log_ns)
        if accel is None or received.device_time_us is None:
            return None
        status = np.asarray(getattr(received.message, "status", (1,) * 6), np.uint8)
        a = np.asarray(accel, np.float32).astype(float)
        g = np.asarray(gyro, np.float32).astype(float)
        st = received.sample_host_time
        frame = self._ImuFrame(
            side=self.info.side,
            module_status=status,
            epoch=received.epoch,
            device_time_us=int(received.device_time_us),
            sample_time_ns=None if st is None else monotonic_to_host_ns(st),
            receive_time_ns=log_ns,
            accel=a,
            gyro=g,
        )
        self._add(self._ImuFrame, frame, log_ns)
        self.frames += 1
        return SessionFrame(received.device_time_us * 1e-6, a, g, self._temperature_c)

    def _add_status(self, status, stats, log_ns: int) -> None:
        """A device status on the status channel (with the link's counters when ``stats``
        is given); from now on samples carry its temperature as the file stores it
        (float32), so a re-run sees the value the live procedure saw."""
        side = self.info.side
        if stats is not None:
            msg = self._Status.from_transport_stats(stats, side, device_status=status)
        else:
            temperature_c = reported_temperature_c(status)
            msg = self._Status(side=side, health="streaming", temperature_c=temperature_c)
        self._add(self._Status, msg, log_ns)
        self._temperature_c = float(np.float32(msg.temperature_c))

    def close(self, status: str, reason: str = "", takes=(), profile_json: str | None = None):
        if self._closed:
            return
        self._closed = True
        from oolglove.record.format import profile_metadata

        try:
            result = {
                "status": status,
                "reason": reason,
                "frames": self.frames,
                "takes": [
                    {
                        "pose": k.pose,
                        "attempt": k.attempt,
                        "t0": k.t0,
                        "t1": k.t1,
                        "accepted": k.accepted,
                        "checks": [
                            {"name": q.name, "passed": q.passed, "reason": q.reason}
                            for q in k.checks
                        ],
                    }
                    for k in takes
                ],
            }
            self._w.add_metadata(RESULT_METADATA, {"json": json.dumps(result)})
            if profile_json is not None:
                self._w.add_metadata(profile_metadata(self.info.side), {"json": profile_json})
            self._w.finish()
        finally:
            self._file.close()


class _Bounded:
    """A file's ``read`` that refuses a read past the end of the file: a damaged length field
    in a record would otherwise ask for gigabytes (a MemoryError, not a clear error)."""

    def __init__(self, f, size: int) -> None:
        self._f, self._size = f, int(size)

    def read(self, n: int = -1) -> bytes:
        if n is not None and n > self._size - self._f.tell():
            raise EOFError(f"a record of {n} bytes runs past the end of the file (damaged)")
        return self._f.read(n)


def read_session(path: str | Path) -> tuple[SessionInfo, Iterator[SessionFrame]]:
    """(info, frames) of a recorded calibration session; frames yields each
    :class:`SessionFrame` (t s, accel (6, 3) m/s^2, gyro (6, 3) rad/s, the temperature last
    reported before it, deg C or NaN) in order. Raises CalibrationError naming the problem
    (not an MCAP file, no calibration metadata, no imu channel)."""
    from oolglove.messages import GloveStatus, ImuFrame
    from oolglove.record.reader import Recording, RecordingError

    path = Path(path)
    try:
        rec = Recording(path)
    except RecordingError as e:
        raise CalibrationError(str(e)) from None
    try:
        meta = rec.metadata()
    except RecordingError as e:
        raise CalibrationError(str(e)) from None
    finally:
        rec.close()
    if CALIBRATION_METADATA not in meta:
        raise CalibrationError(
            f"{path}: not a calibration session (no {CALIBRATION_METADATA!r} metadata; "
            f"record one with oolglove calibrate)"
        )
    info = SessionInfo.from_json(meta[CALIBRATION_METADATA].get("json", ""), str(path))
    topic = f"oolglove/{info.side}/imu"
    status_topic = f"oolglove/{info.side}/status"

    def frames():
        from mcap.exceptions import McapError
        from mcap.records import Channel
        from mcap.records import Message as McapMessage
        from mcap.stream_reader import StreamReader

        from oolglove.messages import MessageError, decode

        n, wanted, temperature_c = 0, set(), math.nan
        try:
            with path.open("rb") as f:
                # sequentially, in file order (the order the wizard saw; samples read in one
                # burst share a receive time), so a truncated file gives what precedes the cut
                for r in StreamReader(_Bounded(f, path.stat().st_size)).records:
                    if isinstance(r, Channel) and r.topic in (topic, status_topic):
                        wanted.add(r.id)
                    elif isinstance(r, McapMessage) and r.channel_id in wanted:
                        try:
                            msg = decode(r.data)
                        except MessageError:
                            continue  # a corrupt record is not a sample
                        if isinstance(msg, GloveStatus):
                            temperature_c = float(msg.temperature_c)
                        elif isinstance(msg, ImuFrame):
                            n += 1
                            yield SessionFrame(
                                msg.device_time_us * 1e-6,
                                msg.accel.astype(float),
                                msg.gyro.astype(float),
                                temperature_c,
                            )
        except (McapError, ValueError, EOFError, OSError, struct.error) as e:
            if n == 0:
                raise CalibrationError(f"{path}: unreadable: {e}") from None
            return  # a truncated or damaged file: the samples before the damage
        if n == 0:
            raise CalibrationError(f"{path}: no samples on {topic}")

    return info, frames()
