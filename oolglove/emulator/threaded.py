"""A device model served by a background thread: the lifecycle every emulator front end has.

`DeviceThread.start()` opens the front end's link (`_open`) and runs its loop (`_run`, until
`_stop` is set) in a daemon thread; `stop()` ends the loop, joins the thread and closes the
link (`_close`). It is a context manager.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Self

from oolglove.emulator.core import DeviceCore


class DeviceThread:
    """``core`` run by a background thread.

    tick_s: longest sleep between polls, seconds.
    clock: time source in seconds.
    """

    thread_name = "oolglove-emulator"

    def __init__(self, core: DeviceCore, tick_s: float, clock: Callable[[], float]) -> None:
        self.core = core
        self.tick_s = tick_s
        self.clock = clock
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> Self:
        self._open()
        self._thread = threading.Thread(target=self._run, name=self.thread_name, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._close()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def _open(self) -> None:
        """Open the link and power the core up (before the thread starts)."""

    def _run(self) -> None:
        """The loop, until `_stop` is set."""
        raise NotImplementedError

    def _close(self) -> None:
        """Close the link (after the thread ended)."""

    def _wait_s(self, now: float) -> float:
        """How long the loop may wait for input: at most ``tick_s``, and not past the time
        the core is next due."""
        return max(0.0, min(self.tick_s, self.core.next_due(now) - now))
