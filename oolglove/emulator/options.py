"""One place that turns emulator settings (CLI flags, sim:// query) into config objects."""

from __future__ import annotations

from firmware_protocol import Side
from oolglove.emulator.core import DeviceConfig
from oolglove.emulator.faults import FaultConfig

SIDES = {"right": Side.RIGHT, "left": Side.LEFT}


def parse_side(text: str) -> int:
    try:
        return SIDES[text.lower()]
    except KeyError:
        raise ValueError(f"side must be 'right' or 'left', not {text!r}") from None


def build_configs(
    *,
    side: str = "right",
    rate: int = 200,
    drop: float = 0.0,
    corrupt: float = 0.0,
    delete: float = 0.0,
    duplicate: float = 0.0,
    reorder: float = 0.0,
    jitter_ms: float = 0.0,
    unplug_after_s: float | None = None,
    replug_after_s: float = 0.5,
    clock_jump_s: float | None = None,
    clock_start_us: int = 0,
    drift_ppm: float = 0.0,
    seed: int = 0,
) -> tuple[DeviceConfig, FaultConfig]:
    """(DeviceConfig, FaultConfig); raises ValueError with a specific message."""
    faults = FaultConfig(
        drop=drop,
        corrupt=corrupt,
        delete=delete,
        duplicate=duplicate,
        reorder=reorder,
        jitter_ms=jitter_ms,
        unplug_after_s=unplug_after_s,
        replug_after_s=replug_after_s,
        clock_jump_s=clock_jump_s,
        seed=seed,
    )
    device = DeviceConfig(
        side=parse_side(side),
        rate_hz=rate,
        clock_start_us=clock_start_us,
        drift_ppm=drift_ppm,
        jitter_ms=jitter_ms,
        reboot_at_s=clock_jump_s,
        seed=seed,
    )
    return device, faults
