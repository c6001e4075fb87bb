"""Serial framing: ``COBS(header | payload | CRC-32C) 0x00``.

- header: version u8, msg_type u8, seq u16 (little-endian), 4 bytes.
- CRC-32C (Castagnoli, reflected, init/xorout 0xFFFFFFFF) over header and payload,
  appended little-endian. CRC-32C detects every burst error up to 32 bits and, for
  frames of this size (< 2 kbit), every error of up to 5 flipped bits (Hamming distance
  6), where a 16-bit additive checksum misses many 2-bit errors.
- COBS removes every 0x00 from the frame, so 0x00 marks frame ends unambiguously and a
  receiver resynchronises at the next delimiter after any corruption; the overhead is
  1 byte per 254 plus the delimiter.
"""

from __future__ import annotations

from cobs import cobs
from crc32c import crc32c

from firmware_protocol._messages import (
    HEADER_STRUCT,
    MAX_FRAME_BYTES,
    MESSAGE_BY_TYPE,
    PROTOCOL_VERSION,
)
from firmware_protocol.errors import (
    CrcError,
    EncodeError,
    FieldValueError,
    FramingError,
    PayloadLengthError,
    UnknownMessageType,
    VersionError,
)
from firmware_protocol.message import Message

DELIMITER = b"\x00"
HEADER_SIZE = HEADER_STRUCT.size
CRC_SIZE = 4
MIN_FRAME_BYTES = HEADER_SIZE + CRC_SIZE
# longest COBS encoding of a MAX_FRAME_BYTES frame, without its delimiter
MAX_ENCODED_BYTES = MAX_FRAME_BYTES + MAX_FRAME_BYTES // 254 + 1


def encode(message: Message, seq: int | None = None) -> bytes:
    """A complete framed frame (COBS-encoded, with its 0x00 delimiter) for ``message``.

    ``seq`` overrides ``message.seq``. Raises EncodeError for out-of-range fields.
    """
    payload = message.pack_payload()
    s = message.seq if seq is None else seq
    if not 0 <= s <= 0xFFFF:
        raise EncodeError(f"{message.NAME}.seq: {s} outside [0, 65535]")
    raw = HEADER_STRUCT.pack(PROTOCOL_VERSION, message.MSG_TYPE, s) + payload
    raw += crc32c(raw).to_bytes(4, "little")
    return cobs.encode(raw) + DELIMITER


def unstuff(encoded: bytes) -> bytes:
    """COBS-decode one frame (without its delimiter). Raises FramingError."""
    if len(encoded) > MAX_ENCODED_BYTES:
        raise FramingError(f"frame of {len(encoded)} encoded bytes exceeds {MAX_ENCODED_BYTES}")
    try:
        raw = cobs.decode(encoded)
    except cobs.DecodeError as exc:
        raise FramingError(f"bad COBS encoding: {exc}") from None
    if len(raw) < MIN_FRAME_BYTES:
        raise FramingError(f"frame of {len(raw)} bytes is shorter than {MIN_FRAME_BYTES}")
    return raw


def parse_raw(raw: bytes) -> Message:
    """Check the CRC and header of an unstuffed frame and decode its message.

    Raises CrcError, VersionError, UnknownMessageType, PayloadLengthError or FieldValueError.
    """
    body = raw[:-CRC_SIZE]
    if crc32c(body) != int.from_bytes(raw[-CRC_SIZE:], "little"):
        raise CrcError("CRC-32C mismatch")
    version, msg_type, seq = HEADER_STRUCT.unpack_from(body)
    if version != PROTOCOL_VERSION:
        raise VersionError(
            f"frame speaks protocol version {version}, this host speaks {PROTOCOL_VERSION}"
        )
    cls = MESSAGE_BY_TYPE.get(msg_type)
    if cls is None:
        raise UnknownMessageType(f"unknown msg_type 0x{msg_type:02X}")
    payload = body[HEADER_SIZE:]
    if len(payload) != cls.PAYLOAD_SIZE:
        raise PayloadLengthError(
            f"{cls.NAME} payload is {len(payload)} bytes, expected {cls.PAYLOAD_SIZE}"
        )
    message = cls.unpack_payload(payload, seq)
    if cls._ENUMS:
        bad = message.invalid_enum_fields()
        if bad:
            raise FieldValueError(f"{cls.NAME}: undefined value in {', '.join(bad)}")
    return message


def decode_frame(encoded: bytes) -> Message:
    """Decode one COBS-encoded frame (a trailing 0x00 delimiter is allowed).

    Raises only subclasses of ProtocolError.
    """
    if encoded.endswith(DELIMITER):
        encoded = encoded[:-1]
    return parse_raw(unstuff(encoded))
