"""The transport interface: a glove opened from a URL, with reconnect and health states.

A concrete transport (serial, CAN, sim, replay) implements four hooks:

- ``_connect()``: open the link; raise `LinkLost` if the device is not there (yet).
- ``_disconnect()``: close the link; must not raise.
- ``_read_messages(timeout_s) -> list[tuple[Message, bytes]]``: wait up to ``timeout_s``
  seconds for input and return the decoded messages with the raw bytes that carried each
  (serial: the COBS frame; CAN: the CAN frames' data); raise `LinkLost` when the device
  disappears.
- ``_write_message(message)``: send a host->device command; raise `LinkLost` on failure.

The base class does the rest the same way for every link: reconnect with exponential
backoff (0.5 s doubling to 10 s), health states, host timestamps and counters.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

from firmware_protocol import Message


class TransportError(RuntimeError):
    """Root of transport errors a caller may want to catch."""


class LinkLost(TransportError):
    """The device disappeared (unplugged, port closed, bus gone)."""


class BadUrl(TransportError, ValueError):
    """A transport URL that cannot be opened as written."""


class Health(enum.Enum):
    """Device health as seen from the host."""

    CONNECTING = "connecting"  # no link yet, or re-trying after a loss
    STREAMING = "streaming"  # samples arriving cleanly
    DEGRADED = "degraded"  # samples arriving with drops or CRC errors in the last second
    DISCONNECTED = "disconnected"  # link lost, waiting for the backoff to retry
    CLOSED = "closed"  # closed by the user


@dataclass(frozen=True)
class Received:
    """One message from the device.

    message: the decoded message (SI accessors on the message itself).
    host_time: host clock (time.monotonic(), seconds) when the bytes were read.
    raw: the bytes that carried it on the link, for recording.
    """

    message: Message
    host_time: float
    raw: bytes


@dataclass
class Backoff:
    """Reconnect delays: ``initial_s`` doubling up to ``max_s`` (seconds)."""

    initial_s: float = 0.5
    max_s: float = 10.0
    _next: float = field(default=0.0, init=False)

    def reset(self) -> None:
        self._next = 0.0

    def next_delay(self) -> float:
        self._next = self.initial_s if self._next == 0.0 else min(self._next * 2, self.max_s)
        return self._next
