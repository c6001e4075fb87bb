"""The terminal view (rich) shared by `oolglove calibrate` and `oolglove calibrate-sensors`:
a panel per pose, a line per state, a progress bar while collecting, a line per take, redo,
estimate and failure. Each command subclasses it for what differs: the opening line, the
pose panel, the state wording and the progress bar's extra lines."""

from __future__ import annotations

import sys

_STATE_TEXT = {
    "waiting_movement": "waiting for movement: move into the pose",
    "waiting_still": "waiting still: hold the pose still",
    "collecting": "collecting: keep holding",
    "done": "done",
}


class RichWizardFace:
    """Events of a wizard (`calibration.wizard.Event`) on the terminal. ``prog``: the
    command's name in error lines; ``what``: the procedure's name in the failure line;
    ``redo``: the words before a redone pose's name."""

    prog = "oolglove"
    what = "calibration"
    redo = "redo"

    def __init__(self) -> None:
        from rich.console import Console

        # soft_wrap: lines (paths, reasons) are never broken where a reader or pexpect
        # would not expect it
        self.console = Console(highlight=False, markup=False, soft_wrap=True)
        self._progress = None
        self._task = None

    # ----------------------------------------------------------------- what differs
    def start_line(self, d: dict) -> str:
        raise NotImplementedError

    def pose_panel(self, d: dict):
        """The rich renderable announcing a pose (``d``: the ``pose`` event's data)."""
        raise NotImplementedError

    def state_text(self, d: dict) -> str:
        return _STATE_TEXT[d["state"]]

    def on_progress(self, d: dict) -> None:
        """Called on each ``progress`` event before the bar moves (extra instructions)."""

    def on_collecting(self) -> None:
        """Called when a take starts collecting."""

    # ----------------------------------------------------------------- shared
    def _stop_bar(self) -> None:
        if self._progress is not None:
            self._progress.stop()
            self._progress = None

    def events(self, events) -> None:
        from rich.progress import BarColumn, Progress, TaskProgressColumn, TextColumn

        c = self.console
        for e in events:
            d = e.data
            if e.kind == "start":
                c.print(self.start_line(d))
            elif e.kind == "pose":
                c.print(self.pose_panel(d))
            elif e.kind == "state":
                c.print(f"  [{d['pose']}] {self.state_text(d)}")
                if d["state"] == "collecting":
                    self.on_collecting()
                    self._progress = Progress(
                        TextColumn("  collecting"),
                        BarColumn(),
                        TaskProgressColumn(),
                        console=c,
                        transient=True,
                    )
                    self._task = self._progress.add_task("collect", total=1.0)
                    self._progress.start()
            elif e.kind == "progress" and self._progress is not None:
                self.on_progress(d)
                self._progress.update(self._task, completed=d["fraction"])
            elif e.kind == "take":
                self._stop_bar()
                if d["accepted"]:
                    c.print(f"  [{d['pose']}] [ok] take accepted")
                else:
                    why = "; ".join(ch["reason"] for ch in d["checks"] if not ch["passed"])
                    c.print(f"  [{d['pose']}] [poor] {why}")
            elif e.kind == "redo":
                c.print(f"  {self.redo} {d['pose']}: {d['reason']}")
            elif e.kind == "estimate":
                bad = [ch for ch in d["checks"] if not ch["passed"]]
                c.print(
                    "  estimate: "
                    + ("all checks passed" if not bad else f"{len(bad)} checks failed")
                )
            elif e.kind == "failed":
                self._stop_bar()
                c.print(f"{self.what} {d['status']}: {d['reason']}")

    def info(self, text: str) -> None:
        self._stop_bar()
        self.console.print(text)

    def error(self, text: str, code: int) -> None:
        self._stop_bar()
        print(f"{self.prog}: {text}", file=sys.stderr, flush=True)

    def close(self) -> None:
        self._stop_bar()
