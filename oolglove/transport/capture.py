"""Raw byte captures of a glove link, and the readers `replay://` chooses between.

Capture format "oolraw" (file suffix ``.oolraw``), written by `CaptureWriter`
(``oolglove inspect URL --capture FILE``)::

    magic   b"OOLRAW1\\n"                     8 bytes
    record  host_time f64 LE (s) | length u32 LE | bytes      repeated

``bytes`` are what the link carried (serial: COBS frames with their 0x00 delimiters), so a
replay feeds them to the same `StreamDecoder`. A file without the magic is read as a bare
COBS byte stream (what ``cat /dev/ttyACM0 > file`` gives), without timing.

Readers are pluggable: `register_reader(suffix, reader)` where ``reader(path)`` returns an
iterator of ``(host_time_s | None, bytes)`` chunks; MCAP recordings register ``.mcap``.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Iterator
from pathlib import Path

MAGIC = b"OOLRAW1\n"
RECORD = struct.Struct("<dI")
MAX_RECORD_BYTES = 1 << 20
BARE_CHUNK = 4096

Chunk = tuple[float | None, bytes]
Reader = Callable[[Path], Iterator[Chunk]]


class CaptureFormatError(ValueError):
    """A capture file that cannot be read as written."""


class CaptureWriter:
    """Append link bytes with their host time to an oolraw file."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._f = open(self.path, "wb")  # noqa: SIM115 - closed by close()
        self._f.write(MAGIC)
        self.records = 0

    def write(self, host_time_s: float, data: bytes) -> None:
        self._f.write(RECORD.pack(host_time_s, len(data)) + data)
        self.records += 1

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> CaptureWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_oolraw(path: Path) -> Iterator[Chunk]:
    """Chunks of an oolraw file; a truncated last record is skipped (a crash mid-write)."""
    with open(path, "rb") as f:
        if f.read(len(MAGIC)) != MAGIC:
            raise CaptureFormatError(f"{path}: not an oolraw capture (bad magic)")
        while True:
            head = f.read(RECORD.size)
            if len(head) < RECORD.size:
                return
            t, n = RECORD.unpack(head)
            if n > MAX_RECORD_BYTES or t != t:
                raise CaptureFormatError(f"{path}: corrupt record header at byte {f.tell() - 12}")
            data = f.read(n)
            if len(data) < n:
                return
            yield t, data


def read_bare(path: Path) -> Iterator[Chunk]:
    """A bare COBS byte stream in fixed chunks, without timing."""
    with open(path, "rb") as f:
        while chunk := f.read(BARE_CHUNK):
            yield None, chunk


_READERS: dict[str, Reader] = {".oolraw": read_oolraw}


def register_reader(suffix: str, reader: Reader) -> None:
    """Let `replay://` read files ending in ``suffix`` (e.g. ".mcap") with ``reader``."""
    _READERS[suffix.lower()] = reader


def open_capture(path: str | Path) -> Iterator[Chunk]:
    """Chunks of ``path``: by suffix if a reader is registered, else by its magic."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"capture file {p} does not exist")
    reader = _READERS.get(p.suffix.lower())
    if reader is None:
        with open(p, "rb") as f:
            reader = read_oolraw if f.read(len(MAGIC)) == MAGIC else read_bare
    return reader(p)
