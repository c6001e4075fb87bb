"""Seeded fault injection on the emulator's outgoing frames and clock.

`FaultConfig` says what goes wrong; `FrameFaults` applies the link-level faults to encoded
frames (bytes), the same way for the serial and the in-process (sim) front ends. Clock
faults (jitter, reboot) are applied by `DeviceCore`, the unplug by the front end.
"""

from __future__ import annotations

import random
from dataclasses import dataclass


@dataclass(frozen=True)
class FaultConfig:
    """What goes wrong, all probabilities per frame in [0, 1], seeded by ``seed``.

    drop: frame never sent.
    corrupt: 1 to 3 random bits flipped in the frame.
    delete: 1 to 3 random bytes removed from the frame.
    duplicate: frame sent twice.
    reorder: frame held back and sent after the next one.
    jitter_ms: sample timestamps jitter uniformly by +- this many milliseconds.
    unplug_after_s: the port closes this many seconds after start (None: never) ...
    replug_after_s: ... and re-appears this many seconds later.
    clock_jump_s: the device reboots (clock and frame counter restart) at this time
        after start (None: never).
    seed: random seed for all of the above.
    """

    drop: float = 0.0
    corrupt: float = 0.0
    delete: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    jitter_ms: float = 0.0
    unplug_after_s: float | None = None
    replug_after_s: float = 0.5
    clock_jump_s: float | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("drop", "corrupt", "delete", "duplicate", "reorder"):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"fault {name}={p} is not a probability in [0, 1]")
        if self.jitter_ms < 0:
            raise ValueError(f"jitter_ms={self.jitter_ms} must be >= 0")
        if self.replug_after_s < 0:
            raise ValueError(f"replug_after_s={self.replug_after_s} must be >= 0")
        for name in ("unplug_after_s", "clock_jump_s"):
            v = getattr(self, name)
            if v is not None and v < 0:
                raise ValueError(f"{name}={v} must be >= 0")

    @property
    def link_faults(self) -> bool:
        return any((self.drop, self.corrupt, self.delete, self.duplicate, self.reorder))


@dataclass
class FaultCounters:
    frames_in: int = 0
    dropped: int = 0
    corrupted: int = 0
    deleted: int = 0
    duplicated: int = 0
    reordered: int = 0


class FrameFaults:
    """Apply drop / corrupt / delete / duplicate / reorder to a sequence of frames."""

    def __init__(self, config: FaultConfig, rng: random.Random | None = None) -> None:
        self.config = config
        self.rng = rng or random.Random(config.seed)
        self.counters = FaultCounters()
        self._held: bytes | None = None

    def apply(self, frame: bytes) -> list[bytes]:
        """The byte strings to send (in order) for one encoded frame."""
        c, rng, n = self.config, self.rng, self.counters
        n.frames_in += 1
        if not c.link_faults:
            return self._release([frame])
        if c.drop and rng.random() < c.drop:
            n.dropped += 1
            return self._release([])
        data = bytearray(frame)
        if c.corrupt and rng.random() < c.corrupt:
            n.corrupted += 1
            for _ in range(rng.randint(1, 3)):
                data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        if c.delete and rng.random() < c.delete and len(data) > 1:
            n.deleted += 1
            for _ in range(rng.randint(1, min(3, len(data) - 1))):
                del data[rng.randrange(len(data))]
        out = [bytes(data)]
        if c.duplicate and rng.random() < c.duplicate:
            n.duplicated += 1
            out.append(bytes(data))
        if c.reorder and self._held is None and rng.random() < c.reorder:
            n.reordered += 1
            self._held = out.pop(0)
            return out
        return self._release(out)

    def _release(self, out: list[bytes]) -> list[bytes]:
        if self._held is not None and out:
            out.append(self._held)
            self._held = None
        return out

    def flush(self) -> list[bytes]:
        held, self._held = self._held, None
        return [held] if held is not None else []
