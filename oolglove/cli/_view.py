"""Live statistics of a transport as text: a refreshing block on a TTY, plain lines else."""

from __future__ import annotations

import sys
from typing import TextIO

from firmware_protocol import Side
from oolglove.transport.base import Transport, TransportStats

MODULES = ("hand", "thumb", "index", "middle", "ring", "little")


def _ms(x: float | None) -> str:
    return "-" if x is None else f"{x * 1e3:.2f} ms"


def device_line(t: Transport) -> str:
    info = t.device_info
    if info is None:
        return "device  (no device_info yet)"
    side = Side(info.side).name.lower() if info.side in (0, 1) else str(info.side)
    fw = ".".join(str(v) for v in info.firmware_version)
    return (
        f"device  {side} glove  fw {fw}  sn {info.serial_number:08X}  "
        f"{info.n_modules} modules  +-{info.accel_range_g} g  +-{info.gyro_range_dps} dps  "
        f"{info.sample_rate_hz} Hz set"
    )


def stats_lines(t: Transport, s: TransportStats) -> list[str]:
    mods = "  ".join(f"{n} {r:.0f}" for n, r in zip(MODULES, s.module_rate_hz, strict=True))
    offset = "-" if s.offset_s is None else f"{s.offset_s:+.6f} s"
    drift = "-" if s.drift_ppm is None else f"{s.drift_ppm:+.1f} ppm"
    return [
        f"link    {t.url or t.scheme}  [{s.health.value}]",
        device_line(t),
        f"rate    {s.sample_rate_hz:7.1f} Hz  samples {s.samples}   per module: {mods}",
        f"drops   lost {s.frames_lost}  duplicate {s.duplicates}  late {s.out_of_order}  "
        f"host {s.host_dropped}   errors crc {s.crc_errors}  framing {s.framing_errors}  "
        f"other {s.other_errors}   reconnects {s.reconnects}  resyncs {s.resyncs}",
        f"sync    offset {offset}  drift {drift}  rtt {_ms(s.rtt_s)}  "
        f"latency {_ms(s.latency_s)}  reboots {s.reboots}",
    ] + ([f"counts  {'  '.join(f'{k} {v}' for k, v in s.extra.items())}"] if s.extra else [])


def plain_line(t: Transport, s: TransportStats) -> str:
    return (
        f"{s.health.value} rate={s.sample_rate_hz:.1f}Hz samples={s.samples} "
        f"lost={s.frames_lost} crc={s.crc_errors} framing={s.framing_errors} "
        f"dup={s.duplicates} late={s.out_of_order} reconnects={s.reconnects} "
        f"offset={'-' if s.offset_s is None else f'{s.offset_s:.6f}'} "
        f"drift_ppm={'-' if s.drift_ppm is None else f'{s.drift_ppm:.1f}'} "
        f"rtt_ms={'-' if s.rtt_s is None else f'{s.rtt_s * 1e3:.3f}'} "
        f"latency_ms={'-' if s.latency_s is None else f'{s.latency_s * 1e3:.3f}'}"
    )


class LiveView:
    """Show `stats_lines` refreshing in place on a TTY; one `plain_line` per call otherwise."""

    def __init__(self, out: TextIO = sys.stdout, tty: bool | None = None) -> None:
        self.out = out
        self.tty = out.isatty() if tty is None else tty
        self._shown = 0

    def show(self, t: Transport) -> None:
        s = t.stats
        if self.tty:
            lines = stats_lines(t, s)
            if self._shown:
                self.out.write(f"\x1b[{self._shown}F")
            self.out.write("".join(f"\x1b[2K{line}\n" for line in lines))
            self._shown = len(lines)
        else:
            self.out.write(plain_line(t, s) + "\n")
        self.out.flush()

    def interrupt(self) -> None:
        """Before printing other lines: keep the block, start below it."""
        self._shown = 0

    def final(self, t: Transport) -> None:
        """The full block once more (in place on a TTY)."""
        if self.tty:
            self.show(t)
            self.interrupt()
            return
        self.out.write("\n".join(stats_lines(t, t.stats)) + "\n")
        self.out.flush()
