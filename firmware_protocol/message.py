"""Base class shared by every generated message dataclass."""

from __future__ import annotations

import operator
from typing import ClassVar

from firmware_protocol.errors import EncodeError


class Message:
    """A protocol message: a dataclass with a fixed little-endian payload layout.

    Subclasses (generated into `_messages.py`) set MSG_TYPE, NAME, DIRECTION, PAYLOAD_SIZE,
    _STRUCT and _LIMITS, and implement pack_payload / unpack_payload.
    """

    __slots__ = ()
    MSG_TYPE: ClassVar[int]
    NAME: ClassVar[str]
    DIRECTION: ClassVar[str]
    PAYLOAD_SIZE: ClassVar[int]
    _LIMITS: ClassVar[tuple]
    _ENUMS: ClassVar[tuple]

    def _check(self) -> None:
        """Raise EncodeError naming the field if any value cannot be encoded."""
        for name, count, lo, hi, allowed in self._LIMITS:
            value = getattr(self, name)
            values = tuple(value) if count > 1 else (value,)
            if len(values) != count:
                raise EncodeError(f"{self.NAME}.{name}: needs {count} values, got {len(values)}")
            for v in values:
                try:
                    v = operator.index(v)
                except TypeError:
                    raise EncodeError(f"{self.NAME}.{name}: {v!r} is not an integer") from None
                if not lo <= v <= hi:
                    raise EncodeError(f"{self.NAME}.{name}: {v} outside [{lo}, {hi}]")
                if allowed is not None and v not in allowed:
                    raise EncodeError(f"{self.NAME}.{name}: {v} is not one of {sorted(allowed)}")
        if not 0 <= self.seq <= 0xFFFF:
            raise EncodeError(f"{self.NAME}.seq: {self.seq} outside [0, 65535]")

    def invalid_enum_fields(self) -> list[str]:
        """Names of enum fields holding a value the spec does not define (for decoders)."""
        return [name for name, allowed in self._ENUMS if getattr(self, name) not in allowed]

    def pack_payload(self) -> bytes:  # pragma: no cover - generated
        raise NotImplementedError
