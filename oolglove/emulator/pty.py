"""Serial front end: a `DeviceCore` behind a pseudo-terminal, like a USB CDC glove.

The emulator holds the pty master; the host opens the slave path (``device_path``, or the
stable symlink ``link_path`` that is re-pointed at every new pty, as udev names a
/dev/ttyACM0). A thread reads host commands from the master, drives the core, encodes its
messages (COBS frames), applies link faults and writes them without blocking. While no host
has the port open (the master reads EIO) frames are discarded, as a USB CDC glove sends
nothing until the host opens the port, so a host never starts on stale data; when the host
reads too slowly the pty buffer fills and frames are dropped (``tx_dropped``).

Unplug (``unplug()`` / ``FaultConfig.unplug_after_s``) closes the pty and removes the
symlink, so the host's reads fail; ``replug()`` (automatic after ``replug_after_s``) opens a
new pty. The device keeps running while unplugged (battery powered).
"""

from __future__ import annotations

import contextlib
import errno
import os
import select
import threading
import time
import tty
from collections.abc import Callable

from firmware_protocol import StreamDecoder, encode
from oolglove.emulator.core import DeviceCore
from oolglove.emulator.faults import FaultConfig, FrameFaults

TX_LIMIT = 4096  # bytes queued for the pty before new frames are dropped


class PtyEmulator:
    """Run ``core`` on a pseudo-terminal in a background thread.

    link_path: optional symlink kept pointing at the current pty slave.
    tick_s: longest sleep between polls, seconds (default 2 ms).
    clock: time source in seconds (default time.monotonic).
    """

    def __init__(
        self,
        core: DeviceCore | None = None,
        faults: FaultConfig | None = None,
        link_path: str | None = None,
        tick_s: float = 0.002,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.core = core or DeviceCore()
        self.faults = faults or FaultConfig()
        self.link_path = link_path
        self.tick_s = tick_s
        self.clock = clock
        self.frame_faults = FrameFaults(self.faults)
        self.decoder = StreamDecoder(direction="host_to_device")
        self.device_path: str | None = None
        self.frames_sent = 0
        self.bytes_sent = 0
        self.tx_dropped = 0  # frames not sent: buffer full, or no host had the port open
        self.host_open = False  # a host has the slave open (seen at the last read attempt)
        self.unplugs = 0
        self.frame_tap: Callable[[bytes], None] | None = None  # sees every chunk written
        self._master: int | None = None
        self._slave: int | None = None
        self._tx = bytearray()
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._replug_at: float | None = None
        self._unplug_at: float | None = None
        self._started_at = 0.0

    # ------------------------------------------------------------------ lifecycle

    @property
    def path(self) -> str:
        """The path a host should open: the symlink if any, else the current pty."""
        if self.link_path:
            return self.link_path
        if self.device_path is None:
            raise RuntimeError("emulator not started")
        return self.device_path

    @property
    def plugged(self) -> bool:
        return self._master is not None

    def start(self) -> PtyEmulator:
        self._started_at = self.clock()
        if self.faults.unplug_after_s is not None:
            self._unplug_at = self._started_at + self.faults.unplug_after_s
        self._plug()
        with self._lock:
            self.core.poll(self._started_at)  # power up now, so the clock starts here
        self._thread = threading.Thread(target=self._run, name="oolglove-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._unplug_now()

    def __enter__(self) -> PtyEmulator:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def unplug(self, replug_after_s: float | None = None) -> None:
        """Close the port now; re-open it after ``replug_after_s`` (None: only on replug())."""
        with self._lock:
            self._unplug_now()
            self.unplugs += 1
            self._replug_at = None if replug_after_s is None else self.clock() + replug_after_s

    def replug(self) -> None:
        with self._lock:
            self._replug_at = None
            if self._master is None:
                self._plug()

    def run_for(self, duration_s: float | None) -> None:
        """Block for ``duration_s`` seconds (None: until interrupted)."""
        end = None if duration_s is None else self.clock() + duration_s
        while end is None or self.clock() < end:
            time.sleep(0.05 if end is None else max(0.0, min(0.05, end - self.clock())))

    # ------------------------------------------------------------------ pty

    def _plug(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        self.device_path = os.ttyname(slave)
        os.close(slave)  # only the host holds the slave, so the master sees it come and go
        self._master, self._slave = master, None
        self.host_open = False
        self._tx.clear()
        self.decoder = StreamDecoder(direction="host_to_device")
        if self.link_path:
            tmp = f"{self.link_path}.tmp{os.getpid()}"
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            os.symlink(self.device_path, tmp)
            os.replace(tmp, self.link_path)

    def _unplug_now(self) -> None:
        with self._lock:
            if self.link_path:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(self.link_path)
            for fd in (self._master, self._slave):
                if fd is not None:
                    with contextlib.suppress(OSError):
                        os.close(fd)
            self._master = self._slave = None
            self._tx.clear()

    # ------------------------------------------------------------------ the loop

    def _run(self) -> None:
        while not self._stop.is_set():
            now = self.clock()
            if self._unplug_at is not None and now >= self._unplug_at:
                self._unplug_at = None
                self.unplug(self.faults.replug_after_s)
            if self._replug_at is not None and now >= self._replug_at:
                self.replug()
            master = self._master
            if master is None:
                with self._lock:
                    self.core.poll(now)  # the device runs on; nothing reaches the host
                time.sleep(self.tick_s)
                continue
            early: list = []
            if not self.host_open:
                with self._lock:
                    if self._master is None:
                        continue
                    early = self._read_commands()  # also tells whether a host opened the port
                    if not self.host_open:
                        self.tx_dropped += len(self.core.poll(now))
                        self._tx.clear()
                if not self.host_open:
                    time.sleep(self.tick_s)
                    continue
            wait = max(0.0, min(self.tick_s, self.core.next_due(now) - now))
            try:
                want_w = [master] if self._tx else []
                readable, _, _ = select.select([master], want_w, [], wait)
            except (OSError, ValueError):
                continue  # closed under us by unplug()
            with self._lock:
                if self._master is None:
                    continue
                out = early + (self._read_commands() if readable else [])
                if not self.host_open:
                    continue
                out += self.core.poll(self.clock())
                for msg in out:
                    self._queue_frame(encode(msg))
                self._flush()

    def _read_commands(self) -> list:
        """Host commands waiting on the master; sets `host_open` (EIO: nobody has the slave)."""
        try:
            data = os.read(self._master, 4096)
        except OSError as exc:
            if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK):
                self.host_open = True
                return []
            if exc.errno == errno.EIO:
                if self.host_open:  # the host closed the port: start a fresh command stream
                    self.decoder = StreamDecoder(direction="host_to_device")
                self.host_open = False
                self._tx.clear()
                return []
            raise
        self.host_open = True
        out = []
        now = self.clock()
        for cmd in self.decoder.feed(data):
            out += self.core.handle(cmd, now)
        return out

    def _queue_frame(self, frame: bytes) -> None:
        for chunk in self.frame_faults.apply(frame):
            if len(self._tx) + len(chunk) > TX_LIMIT:
                self.tx_dropped += 1
                continue
            self._tx += chunk
            self.frames_sent += 1
            if self.frame_tap is not None:
                self.frame_tap(chunk)

    def _flush(self) -> None:
        while self._tx:
            try:
                n = os.write(self._master, self._tx)
            except OSError as exc:
                if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK):
                    return
                if exc.errno == errno.EIO:
                    self._tx.clear()
                    return
                raise
            if n <= 0:
                return
            self.bytes_sent += n
            del self._tx[:n]
