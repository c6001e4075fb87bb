"""The machinery both guided procedures share: frames in, events out, a take per pose.

:class:`calibration.wizard.Wizard` (a person's calibration) and
:class:`calibration.sensorcal.SensorWizard` (the glove's sensor calibration) are both a
sequence of poses, each walked through the same states

    waiting_movement -> waiting_still -> collecting -> done

with the same movement and stillness tests, the same abort of a take where a module moves
or stops answering, the same ``take`` / ``redo`` / ``state`` / ``progress`` events, the same
turn frames kept between accepted still takes, and the same time limits. :class:`PoseMachine`
holds that; a subclass says which pose comes next, what its events carry, when a module
counts as moved, how a finished take is judged and what an accepted one is kept as.

Frames: ``t`` stream time (s, strictly increasing), accel (6, 3) m/s^2 and gyro (6, 3) rad/s
in each sensor frame S; a NaN row is a module that did not answer; optionally the glove's
last reported board temperature (deg C, NaN: none), which goes into every segment whose
frames all have one (``PoseSegment.temperature``: noted beside the gyro bias).
"""

from __future__ import annotations

import enum
import math
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from calibration.poses import PoseTimings
from calibration.session import CalibrationError, PoseSegment, Quality
from calibration.still import DEFAULT_STILL, DEG
from oolglove.hand.names import MODULE_NAMES, N_MODULES

#: A module turning faster than this (deg/s, averaged over 0.1 s) is movement.
MOVE_DPS = 25.0
MAX_ATTEMPTS = 4
#: Seconds of the previous accepted still take that begin a ``turn_<k>`` segment.
TURN_LEAD_S = 0.5
#: The longest turn kept (s of stream time from the previous accepted take's end); longer
#: ones (a pose redone several times, a long wait) are dropped.
MAX_TURN_S = 40.0
PROGRESS_EVERY_S = 0.1
CHECK_EVERY = 5  # frames between stillness checks
#: Seconds of a collecting take in each movement check (after the take's first such span).
MOVE_CHECK_S = 0.25

# (t s, accel (6, 3) m/s^2, gyro (6, 3) rad/s, board temperature deg C or NaN)
Frame = tuple[float, np.ndarray, np.ndarray, float]


class State(enum.StrEnum):
    WAITING_MOVEMENT = "waiting_movement"
    WAITING_STILL = "waiting_still"
    COLLECTING = "collecting"
    DONE = "done"


@dataclass(frozen=True)
class Event:
    """One thing a procedure tells its face: ``kind``, stream time ``t`` (s), ``data``."""

    kind: str
    t: float
    data: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"event": self.kind, "t": round(float(self.t), 4), **self.data}


@dataclass(frozen=True)
class Take:
    """One attempt at a pose: ``pose``, ``attempt`` (1-based), stream times ``t0``..``t1``
    (s), whether it was accepted, its checks, and the segment collected (None if aborted)."""

    pose: str
    attempt: int
    t0: float
    t1: float
    accepted: bool
    checks: tuple[Quality, ...]
    segment: PoseSegment | None = None


def checks_as_dicts(qs) -> list[dict[str, Any]]:
    """The qualities as the ``checks`` field of the ``take`` and ``estimate`` events (name,
    passed, reason, finite figures rounded to 5 digits)."""
    return [
        {
            "name": q.name,
            "passed": bool(q.passed),
            "reason": q.reason,
            "figures": {k: round(float(v), 5) for k, v in q.figures.items() if np.isfinite(v)},
        }
        for q in qs
    ]


def frames_segment(name: str, frames: list[Frame]) -> PoseSegment:
    """The frames as the PoseSegment ``name``, with their temperatures (N,) deg C when every
    frame has one; a CalibrationError when they cannot be one (units, shapes)."""
    temps = np.array([f[3] for f in frames], float)
    return PoseSegment(
        name,
        np.array([f[0] for f in frames]),
        np.array([f[1] for f in frames]),
        np.array([f[2] for f in frames]),
        temperature=temps if len(temps) and np.isfinite(temps).all() else None,
    )


def segment_from_frames(name: str, frames: list[Frame]) -> PoseSegment | None:
    """The frames as a PoseSegment (:func:`frames_segment`), or None when they cannot be one
    (too few, a module missing, absurd values)."""
    if len(frames) < 2:
        return None
    try:
        with np.errstate(all="ignore"):  # absurd values are rejected by the validation
            return frames_segment(name, frames)
    except CalibrationError:
        return None


def frames_still(a: np.ndarray, g: np.ndarray, loose: float, modules) -> bool:
    """Whether the frames a, g (n, 6, 3) are still for ``modules``: no mean rate above the
    still detector's ``gyro_mean_max`` (a steady turn), per-axis sd under ``loose`` times
    its thresholds, and no gravity drift between halves."""
    p = DEFAULT_STILL
    idx = list(modules)
    a, g = a[:, idx], g[:, idx]
    with np.errstate(all="ignore"):  # absurd values are simply not still
        return _still_checked(a, g, loose, p)


def _still_checked(a: np.ndarray, g: np.ndarray, loose: float, p) -> bool:
    if float(np.abs(g.mean(0)).max()) > p.gyro_mean_max:  # a steady turn has a small sd
        return False
    if float(g.std(0).max()) > loose * p.gyro_std_max:
        return False
    if float(a.std(0).max()) > loose * p.accel_std_max:
        return False
    h = len(a) // 2
    return float(np.abs(a[:h].mean(0) - a[h:].mean(0)).max()) <= loose * p.accel_drift_max


def _missing_modules(a: np.ndarray, g: np.ndarray) -> list[str]:
    return [
        MODULE_NAMES[i]
        for i in range(N_MODULES)
        if not (np.isfinite(a[i]).all() and np.isfinite(g[i]).all())
    ]


class PoseMachine:
    """The states, takes and events of a guided procedure (see the module docstring).

    A subclass sets :attr:`holder` and :attr:`whole` (the wording of its timeouts), sets
    ``self.result`` in :meth:`_fail` and implements the ``subclass`` section below. The
    attempts are counted per pose name (``self._attempts``)."""

    #: What the person holds still ("the hand", "the glove"), for the timeout messages.
    holder = "the hand"
    #: What the time limit covers ("session", "procedure").
    whole = "session"

    def __init__(
        self, side: str, timings: PoseTimings, max_attempts: int, time_limit_s: float
    ) -> None:
        if side not in ("right", "left"):
            raise CalibrationError(f"side: expected 'right' or 'left', got {side!r}")
        self.side, self.timings = side, timings
        self.max_attempts, self.time_limit_s = int(max_attempts), float(time_limit_s)
        self.takes: list[Take] = []
        self.result = None
        self._attempts: Counter[str] = Counter()
        self._state = State.WAITING_MOVEMENT
        self._redo_state = State.WAITING_MOVEMENT
        self._t_first: float | None = None
        self._t_state = 0.0
        self._t_last = -np.inf
        self._t_progress = -np.inf
        self._recent: deque[Frame] = deque()  # the last still window's frames
        self._take: list[Frame] = []
        self._n = 0
        # frames since the last accepted still take's last TURN_LEAD_S s (None: no such take);
        # _turn_cut: frames were dropped (longer than MAX_TURN_S)
        self._turn_frames: deque[Frame] | None = None
        self._turn_cut = False

    # ------------------------------------------------------------------ public
    @property
    def state(self) -> State:
        return self._state

    @property
    def last_t(self) -> float:
        """Stream time (s) of the last frame fed (-inf before any)."""
        return self._t_last

    @property
    def finished(self) -> bool:
        return self.result is not None

    def feed(self, t: float, accel, gyro, temperature_c: float = math.nan) -> list[Event]:
        """One frame: ``t`` stream time (s, strictly increasing), ``accel`` (6, 3) m/s^2 and
        ``gyro`` (6, 3) rad/s in each sensor frame (a NaN row: module missing),
        ``temperature_c`` the glove's last reported board temperature (deg C; NaN: none);
        returns the events it caused, in order. A frame that is not (6, 3) numbers, a
        temperature that is not a number, or a time that does not increase, is a
        CalibrationError and changes nothing."""
        if self.result is not None:
            return []
        t = float(t)
        if not t > self._t_last:
            raise CalibrationError(f"t: timestamps must increase; {t!r} after {self._t_last!r}")
        try:
            a = np.asarray(accel, float).reshape(N_MODULES, 3)
            g = np.asarray(gyro, float).reshape(N_MODULES, 3)
        except (TypeError, ValueError) as e:
            raise CalibrationError(
                f"frame: accel and gyro must be ({N_MODULES}, 3) numbers (modules, xyz): {e}"
            ) from None
        try:
            temp = float(temperature_c)
        except (TypeError, ValueError):
            raise CalibrationError(
                f"temperature_c: expected degrees C or NaN, got {temperature_c!r}"
            ) from None
        self._t_last = t
        out: list[Event] = []
        if self._t_first is None:
            self._t_first = t
            out.append(Event("start", t, self._start_data()))
            self._announce(t, out)
        if t - self._t_first > self.time_limit_s:
            self._fail(
                t, "timeout", f"the {self.whole} took longer than {self.time_limit_s:g} s", out
            )
            return out
        self._n += 1
        frame = (t, a, g, temp)
        self._recent.append(frame)
        horizon = max(self.timings.still_s, 0.1)
        while self._recent and self._recent[0][0] < t - horizon:
            self._recent.popleft()
        if self._turn_frames is not None:
            self._turn_frames.append(frame)
            while self._turn_frames[0][0] < t - MAX_TURN_S:
                self._turn_frames.popleft()
                self._turn_cut = True
        self._on_frame(frame)
        if self._state is State.COLLECTING:
            self._collect(frame, out)
        elif self._n % CHECK_EVERY == 0:
            self._wait(t, out)
        return out

    def abort(self, t: float, reason: str) -> None:
        """End the procedure from outside (e.g. the glove went away): a failed result."""
        if self.result is None:
            self._fail(t, "failed", reason, [])

    # ------------------------------------------------------------------ subclass
    @property
    def pose_name(self) -> str:
        """The name of the pose being walked through (the events' ``pose``)."""
        raise NotImplementedError

    @property
    def _label(self) -> str:
        """The pose as the messages name it."""
        return self.pose_name

    def _start_data(self) -> dict[str, Any]:
        """The ``start`` event's fields."""
        raise NotImplementedError

    def _pose_data(self) -> dict[str, Any]:
        """The ``pose`` event's fields (``attempt`` is added after them)."""
        raise NotImplementedError

    def _on_frame(self, frame: Frame) -> None:
        """Every frame, after the windows are updated and before the state acts on it."""

    def _before_enter(self, state: State) -> None:
        """Just before the machine enters ``state`` (``self._state`` is still the old one)."""

    def _moved_reason(self, ra: np.ndarray, rg: np.ndarray) -> str | None:
        """The abort reason when the last :data:`MOVE_CHECK_S` s of the take (accel, gyro
        (n, 6, 3)) show a module moved, else None."""
        raise NotImplementedError

    def _take_need_s(self) -> float:
        """Seconds of frames the current take collects."""
        raise NotImplementedError

    def _progress_data(self, t: float, t0: float, fraction: float) -> dict[str, Any]:
        """The ``progress`` event's fields at ``t`` of a take begun at ``t0`` (s)."""
        return {"pose": self.pose_name, "fraction": fraction}

    def _judge(self, t: np.ndarray) -> tuple[PoseSegment, list[Quality], Any]:
        """A complete take (``self._take``, its times ``t`` s): (segment, qualities, extra:
        anything :meth:`_accept` needs). A CalibrationError fails the take with its text."""
        raise NotImplementedError

    def _redo_from(self, qs: list[Quality]) -> State:
        """Where a take refused by its qualities ``qs`` starts over."""
        return State.WAITING_MOVEMENT

    def _accept(self, t: float, seg: PoseSegment, t0: float, t1: float, extra, out) -> None:
        """Keep an accepted take (``t0``..``t1`` s) and go on (:meth:`_enter` DONE, then the
        next pose or the estimate)."""
        raise NotImplementedError

    def _fail(self, t: float, status: str, reason: str, out: list[Event], *more) -> None:
        """End with a failed result (``status`` "failed" or "timeout") and a ``failed``
        event."""
        raise NotImplementedError

    # ------------------------------------------------------------------ states
    @property
    def attempt(self) -> int:
        """The current pose's attempt (1-based once announced)."""
        return self._attempts[self.pose_name]

    def _announce(self, t: float, out: list[Event]) -> None:
        self._attempts[self.pose_name] += 1
        out.append(Event("pose", t, {**self._pose_data(), "attempt": self.attempt}))
        self._enter(self._redo_state if self.attempt > 1 else State.WAITING_MOVEMENT, t, out)

    def _enter(self, state: State, t: float, out: list[Event]) -> None:
        self._before_enter(state)
        self._state, self._t_state = state, t
        self._take = []
        out.append(Event("state", t, {"pose": self.pose_name, "state": state.value}))

    def _window(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The last still window as (t (n,), accel (n, 6, 3), gyro (n, 6, 3)), or None while
        it is shorter than 0.8 of ``timings.still_s``."""
        if len(self._recent) < 4:
            return None
        t = np.array([r[0] for r in self._recent])
        if t[-1] - t[0] < 0.8 * max(self.timings.still_s, 0.1):
            return None
        return t, np.array([r[1] for r in self._recent]), np.array([r[2] for r in self._recent])

    def _wait(self, t: float, out: list[Event]) -> None:
        if t - self._t_state > self.timings.pose_timeout_s:
            what = (
                "no movement"
                if self._state is State.WAITING_MOVEMENT
                else f"{self.holder} never held still"
            )
            self._fail(
                t, "timeout", f"{self._label}: {what} within {self.timings.pose_timeout_s:g} s", out
            )
            return
        w = self._window()
        if w is None:
            return
        tt, a, g = w
        if not (np.isfinite(a).all() and np.isfinite(g).all()):
            return  # a module missing: wait for a whole window
        if self._state is State.WAITING_MOVEMENT:
            recent = tt >= tt[-1] - 0.1
            with np.errstate(all="ignore"):
                rate = np.linalg.norm(g[recent], axis=-1).mean(0)  # (6,) rad/s
            if float(rate.max()) > MOVE_DPS * DEG:
                self._enter(State.WAITING_STILL, t, out)
        elif self._state is State.WAITING_STILL and frames_still(a, g, 1.0, range(N_MODULES)):
            self._enter(State.COLLECTING, t, out)
            self._t_progress = -np.inf

    def _collect(self, frame: Frame, out: list[Event]) -> None:
        t, a, g, _ = frame
        missing = _missing_modules(a, g)
        if missing:
            reason = f"module {', '.join(missing)} stopped answering; check the glove"
            self._abort_take(t, reason, "module_missing", out)
            return
        self._take.append(frame)
        t0 = self._take[0][0]
        if len(self._take) % CHECK_EVERY == 0 and t - t0 >= MOVE_CHECK_S:
            recent = [r for r in self._take if r[0] >= t - MOVE_CHECK_S]
            moved = self._moved_reason(
                np.array([r[1] for r in recent]), np.array([r[2] for r in recent])
            )
            if moved is not None:
                self._abort_take(t, moved, "moved", out)
                return
        need = self._take_need_s()
        if t - self._t_progress >= PROGRESS_EVERY_S:
            self._t_progress = t
            fraction = round(min(1.0, (t - t0) / need), 3)
            out.append(Event("progress", t, self._progress_data(t, t0, fraction)))
        if t - t0 < need:
            return
        self._finish_take(t, out)

    def _finish_take(self, t: float, out: list[Event]) -> None:
        tt = np.array([r[0] for r in self._take])
        try:
            seg, qs, extra = self._judge(tt)
        except CalibrationError as e:  # data no estimator can use (units, too short)
            seg, qs, extra = None, [Quality(f"{self.pose_name}.take", False, {}, str(e))], None
        ok = all(q.passed for q in qs)
        t0, t1 = float(tt[0]), float(tt[-1])
        self.takes.append(Take(self.pose_name, self.attempt, t0, t1, ok, tuple(qs), seg))
        out.append(
            Event(
                "take",
                t,
                {
                    "pose": self.pose_name,
                    "attempt": self.attempt,
                    "accepted": ok,
                    "t0": round(t0, 4),
                    "t1": round(t1, 4),
                    "checks": checks_as_dicts(qs),
                },
            )
        )
        if not ok:
            reason = "; ".join(q.reason for q in qs if not q.passed)
            self._redo(t, reason, self._redo_from(qs), out)
            return
        self._accept(t, seg, t0, t1, extra, out)

    def _cut_turn(self, t0: float, t1: float, name: str | None, restart: bool):
        """After an accepted take (``t0``..``t1`` s): the frames turning into it as the
        segment ``name`` (None when there is no turn to keep: ``name`` None, no frames since
        a still take, frames dropped, a module missing); then, with ``restart``, start the
        next turn's frames from this take's last :data:`TURN_LEAD_S` s."""
        frames, seg = self._turn_frames, None
        if frames is not None and not self._turn_cut and name is not None:
            seg = segment_from_frames(name, [f for f in frames if f[0] < t0])
        self._turn_cut = False
        self._turn_frames = (
            deque(f for f in self._take if f[0] >= t1 - TURN_LEAD_S) if restart else None
        )
        return seg

    def _abort_take(self, t: float, reason: str, why: str, out: list[Event]) -> None:
        t0 = self._take[0][0] if self._take else t
        q = Quality(f"{self.pose_name}.take", False, {}, reason)
        self.takes.append(Take(self.pose_name, self.attempt, t0, t, False, (q,)))
        out.append(
            Event(
                "take",
                t,
                {
                    "pose": self.pose_name,
                    "attempt": self.attempt,
                    "accepted": False,
                    "t0": round(t0, 4),
                    "t1": round(t, 4),
                    "aborted": why,
                    "checks": checks_as_dicts([q]),
                },
            )
        )
        self._redo(t, reason, State.WAITING_STILL, out)

    def _redo(self, t: float, reason: str, back: State, out: list[Event]) -> None:
        if self.attempt >= self.max_attempts:
            self._fail(
                t, "failed", f"{self._label} failed {self.max_attempts} times; last: {reason}", out
            )
            return
        out.append(Event("redo", t, {"pose": self.pose_name, "reason": reason}))
        self._redo_state = back
        self._announce(t, out)
