"""The protocol's exception hierarchy: one root, a few precise children.

Everything `firmware_protocol` raises on bad bytes or bad values is a `ProtocolError`.
`StreamDecoder.feed` never raises for bad bytes: it counts and skips them.
"""

from __future__ import annotations


class ProtocolError(ValueError):
    """Root of every error the wire protocol raises."""


class FramingError(ProtocolError):
    """The bytes between two delimiters are not a valid COBS frame, or the frame is too
    short or too long."""


class CrcError(ProtocolError):
    """The frame's CRC-32C does not match its contents."""


class VersionError(ProtocolError):
    """The frame was written by another protocol version."""


class UnknownMessageType(ProtocolError):
    """The frame's msg_type is not in the spec."""


class PayloadLengthError(ProtocolError):
    """The payload length does not match the message type's fixed layout."""


class EncodeError(ProtocolError):
    """A message field is out of range or has the wrong length, so it cannot be encoded."""


class FieldValueError(ProtocolError):
    """A decoded field holds a value the spec does not define (an undefined enum value)."""
