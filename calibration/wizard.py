"""The calibration wizard's logic, independent of any terminal: frames in, events out.

``Wizard(side, measurements).feed(t, accel, gyro)`` takes one frame of the six modules (t
stream time s, strictly increasing; accel (6, 3) m/s^2, gyro (6, 3) rad/s in each sensor
frame, a NaN row: module missing) and returns the :class:`Event` objects it caused. It
walks the pose script (:data:`calibration.poses.SCRIPT`); per pose the states are

    waiting_movement -> waiting_still -> collecting -> done

* ``waiting_movement``: until some module turns faster than :data:`MOVE_DPS` (averaged
  over 0.1 s): the person moves into the pose. Nothing but the data tells the wizard what
  the person does (a real glove has no other channel).
* ``waiting_still``: until every module (``flex``: every module, fingers straight) has been
  still for ``timings.still_s`` (per-axis sd under :data:`calibration.still.StillParams`'s
  thresholds, no drift of gravity). Before a ``shake_before`` pose (``flat``) the frames of
  this state (up to :data:`MAX_SHAKE_S`) are the rigid-hand shake; the take's gate checks
  it too, and an accepted one goes into the session as the ``shake`` segment.
* ``collecting``: ``timings.collect_s[pose]`` seconds of frames (``progress`` events; ``flex``
  goes on for ``SPREAD_LEAD_S + collect_s["spread"]`` s more, the ``spread`` segment). A
  module that moves (sd over twice the still thresholds; ``flex``: the hand module over four
  times) or stops answering aborts the take: ``redo``, back to ``waiting_still``.
* the take's gate (:func:`calibration.poses.gate`): all its qualities must pass, else
  ``redo`` (back to ``waiting_movement``: the person must re-do the pose; ``flex`` goes back
  to ``waiting_still``). At most ``max_attempts`` takes per pose.

Between accepted takes the wizard keeps the frames (at most :data:`MAX_TURN_S` s): when a
pose's take is accepted (the flex take too), the frames from the previous accepted still
take's last :data:`TURN_LEAD_S` s up to the new take's start are the ``turn_<k>`` segment
(k = the pose's place in the script, 1..5: the whole hand turning from one still pose to the
next, still at both ends, since collecting waits for ``timings.still_s`` of stillness); the
gyro matrices come from them (:mod:`calibration.turns`). A redone pose gives one turn,
from the last accepted still take; a turn whose frames were more than :data:`MAX_TURN_S` s
or had a module missing is not kept.

After the last pose the accepted takes go through :func:`calibration.estimate_profile` (the
five still takes also as the accelerometers' bias-only fit, ``accel_bias_only``); a
failed check sends the wizard back to the pose that can fix it (while attempts remain).
The wizard finishes with a :class:`WizardResult`: the profile (only when every check
passed: a bad session is never written), the report, every take. It fails on too many
attempts, on ``timings.pose_timeout_s`` without progress in a waiting state, and when the
whole session exceeds ``time_limit_s`` (stream time).

Events (``Event.kind``; ``Event.as_dict()`` is one JSON object, docs/calibration.md lists
the fields): ``start``, ``pose``, ``state``, ``progress``, ``take``, ``redo``,
``estimate``, ``finished``, ``failed``.
"""

from __future__ import annotations

import enum
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from calibration.estimate import CalibrationReport, estimate_profile
from calibration.poses import (
    FACE_POSES,
    NORMAL,
    SCRIPT,
    SPREAD_LEAD_S,
    PoseTimings,
    gate,
    pose_to_redo,
)
from calibration.session import (
    CalibrationError,
    CalibrationSession,
    HandMeasurements,
    PoseSegment,
    Quality,
)
from calibration.still import DEFAULT_STILL, DEG
from oolglove.hand.names import MODULE_NAMES, N_MODULES
from oolglove.profile import CalibrationProfile

#: A module turning faster than this (deg/s, averaged over 0.1 s) is movement.
MOVE_DPS = 25.0
#: Seconds of stream time for the whole session (the issue's two minutes).
TIME_LIMIT_S = 120.0
MAX_ATTEMPTS = 4
#: The longest shake kept before a ``shake_before`` pose (s of stream time).
MAX_SHAKE_S = 10.0
#: Seconds of the previous accepted still take that begin a ``turn_<k>`` segment.
TURN_LEAD_S = 0.5
#: The longest turn kept (s of stream time from the previous accepted take's end); longer
#: ones (a pose redone several times, a long wait) are dropped.
MAX_TURN_S = 40.0
PROGRESS_EVERY_S = 0.1
CHECK_EVERY = 5  # frames between stillness checks


class State(enum.StrEnum):
    WAITING_MOVEMENT = "waiting_movement"
    WAITING_STILL = "waiting_still"
    COLLECTING = "collecting"
    DONE = "done"


@dataclass(frozen=True)
class Event:
    """One thing the wizard tells its face: ``kind``, stream time ``t`` (s), ``data``."""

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


@dataclass
class WizardResult:
    """How the wizard ended: ``status`` "ok", "failed" or "timeout"; ``profile`` (only with
    "ok"), ``report`` (of the last estimate, if any), ``takes``, ``reason``, ``session`` (the
    accepted takes as a CalibrationSession, with the ``turn_<k>`` segments between them)."""

    status: str
    profile: CalibrationProfile | None
    report: CalibrationReport | None
    takes: list[Take]
    reason: str = ""
    session: CalibrationSession | None = None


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


class Wizard:
    """The calibration state machine (see the module docstring). ``side`` "right"/"left";
    ``measurements`` the user's ruler measurements (metres) or None (average hand);
    ``timings`` :data:`calibration.poses.NORMAL` or ``FAST``."""

    def __init__(
        self,
        side: str = "right",
        measurements: HandMeasurements | None = None,
        timings: PoseTimings = NORMAL,
        subject: str | None = None,
        max_attempts: int = MAX_ATTEMPTS,
        time_limit_s: float = TIME_LIMIT_S,
        sensors: CalibrationProfile | None = None,
    ) -> None:
        if side not in ("right", "left"):
            raise CalibrationError(f"side: expected 'right' or 'left', got {side!r}")
        self.side, self.measurements, self.timings = side, measurements, timings
        self.subject, self.max_attempts, self.time_limit_s = subject, max_attempts, time_limit_s
        if sensors is not None and not isinstance(sensors, CalibrationProfile):
            raise CalibrationError(f"sensors: expected a CalibrationProfile, got {sensors!r}")
        self.sensors = sensors
        self.takes: list[Take] = []
        self.accepted: dict[str, PoseSegment] = {}
        self.result: WizardResult | None = None
        self._attempts = {p.name: 0 for p in SCRIPT}
        self._k = 0
        self._state = State.WAITING_MOVEMENT
        self._t_first: float | None = None
        self._t_state = 0.0
        self._t_last = -np.inf
        self._recent: deque = deque()  # (t, accel, gyro) over the last still window
        self._take: list[tuple[float, np.ndarray, np.ndarray]] = []
        self._t_progress = -np.inf
        self._n = 0
        self._redo_state = State.WAITING_MOVEMENT
        self._pending: list[Event] = []
        self._shake_frames: deque = deque()  # (t, accel, gyro) of the shake
        self._shake: PoseSegment | None = None
        # frames since the last accepted still take's last TURN_LEAD_S s (None: no such take,
        # e.g. before flat or after flex); _turn_cut: frames were dropped (too long)
        self._turn_frames: deque | None = None
        self._turn_cut = False

    # ------------------------------------------------------------------ public
    @property
    def pose(self):
        return SCRIPT[self._k]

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

    def feed(self, t: float, accel, gyro) -> list[Event]:
        """One frame (see the module docstring); the events it caused, in order."""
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
        self._t_last = t
        out = self._pending
        self._pending = []
        if self._t_first is None:
            self._t_first = t
            out.append(
                Event(
                    "start",
                    t,
                    {
                        "side": self.side,
                        "poses": [p.name for p in SCRIPT],
                        "time_limit_s": self.time_limit_s,
                    },
                )
            )
            self._announce(t, out)
        if t - self._t_first > self.time_limit_s:
            self._fail(t, "timeout", f"the session took longer than {self.time_limit_s:g} s", out)
            return out
        self._n += 1
        self._recent.append((t, a, g))
        horizon = max(self.timings.still_s, 0.1)
        while self._recent and self._recent[0][0] < t - horizon:
            self._recent.popleft()
        if self._turn_frames is not None:
            self._turn_frames.append((t, a, g))
            while self._turn_frames[0][0] < t - MAX_TURN_S:
                self._turn_frames.popleft()
                self._turn_cut = True
        if self._state is State.WAITING_STILL and self.pose.shake_before:
            self._shake_frames.append((t, a, g))
            while self._shake_frames[0][0] < t - MAX_SHAKE_S:
                self._shake_frames.popleft()
        if self._state is State.COLLECTING:
            self._collect(t, a, g, out)
        elif self._n % CHECK_EVERY == 0:
            self._wait(t, out)
        return out

    def abort(self, t: float, reason: str) -> None:
        """End the session from outside (e.g. the glove went away): a failed result."""
        if self.result is None:
            self._fail(t, "failed", reason, [])

    # ------------------------------------------------------------------ states
    def _announce(self, t: float, out: list[Event]) -> None:
        p = self.pose
        self._attempts[p.name] += 1
        out.append(
            Event(
                "pose",
                t,
                {
                    "index": self._k + 1,
                    "count": len(SCRIPT),
                    "pose": p.name,
                    "title": p.title,
                    "instruction": p.instruction,
                    "attempt": self._attempts[p.name],
                },
            )
        )
        self._enter(
            self._redo_state if self._attempts[p.name] > 1 else State.WAITING_MOVEMENT, t, out
        )

    def _enter(self, state: State, t: float, out: list[Event]) -> None:
        if state is State.WAITING_STILL and self._state is State.WAITING_MOVEMENT:
            self._shake_frames, self._shake = deque(), None  # a new attempt: a new shake
        elif state is State.COLLECTING and self.pose.shake_before:
            if self._shake is None:  # after an aborted take the attempt's shake is kept
                self._shake = segment_from_frames("shake", list(self._shake_frames))
            self._shake_frames.clear()
        self._state, self._t_state = state, t
        self._take = []
        out.append(Event("state", t, {"pose": self.pose.name, "state": state.value}))

    def _window(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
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
                else "the hand never held still"
            )
            self._fail(
                t,
                "timeout",
                f"pose {self.pose.name!r}: {what} within {self.timings.pose_timeout_s:g} s",
                out,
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

    def _collect(self, t: float, a: np.ndarray, g: np.ndarray, out: list[Event]) -> None:
        p = self.pose
        attempt = self._attempts[p.name]
        if not (np.isfinite(a).all() and np.isfinite(g).all()):
            bad = [
                MODULE_NAMES[i]
                for i in range(N_MODULES)
                if not (np.isfinite(a[i]).all() and np.isfinite(g[i]).all())
            ]
            self._abort_take(
                t,
                f"module {', '.join(bad)} stopped answering; check the glove",
                "module_missing",
                out,
            )
            return
        self._take.append((t, a, g))
        t0 = self._take[0][0]
        if len(self._take) % CHECK_EVERY == 0 and t - t0 >= 0.25:
            recent = [r for r in self._take if r[0] >= t - 0.25]
            ra = np.array([r[1] for r in recent])
            rg = np.array([r[2] for r in recent])
            modules = [0] if p.fingers_move else range(N_MODULES)
            if not frames_still(ra, rg, 4.0 if p.fingers_move else 2.0, modules):
                what = "the hand moved" if p.fingers_move else "you moved"
                self._abort_take(
                    t, f"{what} while collecting pose {p.name!r}; hold it still", "moved", out
                )
                return
        own = self.timings.collect_s[p.name]
        need = own + (SPREAD_LEAD_S + self.timings.collect_s["spread"] if p.spread_after else 0.0)
        if t - self._t_progress >= PROGRESS_EVERY_S:
            self._t_progress = t
            data = {"pose": p.name, "fraction": round(min(1.0, (t - t0) / need), 3)}
            if p.spread_after:  # which part of the take: the person switches at "spread"
                data["phase"] = "curl" if t - t0 < own else "spread"
            out.append(Event("progress", t, data))
        if t - t0 < need:
            return
        tt = np.array([r[0] for r in self._take])
        spread = None
        try:
            part = tt - t0 < own if p.spread_after else np.ones(len(tt), bool)
            seg = PoseSegment(
                p.segment,
                tt[part],
                np.array([r[1] for r, k in zip(self._take, part, strict=True) if k]),
                np.array([r[2] for r, k in zip(self._take, part, strict=True) if k]),
            )
            if p.spread_after:
                rest = tt - t0 >= own + SPREAD_LEAD_S
                spread = PoseSegment(
                    "spread",
                    tt[rest],
                    np.array([r[1] for r, k in zip(self._take, rest, strict=True) if k]),
                    np.array([r[2] for r, k in zip(self._take, rest, strict=True) if k]),
                )
            qs = gate(p.name, seg, self.accepted, self.side, self._shake, spread)
        except CalibrationError as e:  # data no estimator can use (units, too short)
            seg, qs = None, [Quality(f"{p.name}.take", False, {}, str(e))]
        ok = all(q.passed for q in qs)
        self.takes.append(Take(p.name, attempt, float(tt[0]), float(tt[-1]), ok, tuple(qs), seg))
        out.append(
            Event(
                "take",
                t,
                {
                    "pose": p.name,
                    "attempt": attempt,
                    "accepted": ok,
                    "t0": round(float(tt[0]), 4),
                    "t1": round(float(tt[-1]), 4),
                    "checks": checks_as_dicts(qs),
                },
            )
        )
        if not ok:
            reason = "; ".join(q.reason for q in qs if not q.passed)
            back = State.WAITING_STILL if p.fingers_move else State.WAITING_MOVEMENT
            self._redo(t, reason, back, out)
            return
        self.accepted[p.name] = seg
        self._keep_turn(float(tt[0]), float(tt[-1]), p)
        if spread is not None:
            self.accepted["spread"] = spread
        if p.shake_before and self._shake is not None:
            self.accepted["shake"] = self._shake
        self._enter(State.DONE, t, out)
        self._next(t, out)

    def _keep_turn(self, t0: float, t1: float, p) -> None:
        """After an accepted take (``t0``..``t1`` s): the turn into it, if there is one, as
        ``turn_<k>``; then start the next turn's frames from this take's end (only a still
        pose: the flex take ends with the fingers moving)."""
        frames, k = self._turn_frames, self._k
        if frames is not None and not self._turn_cut and k >= 1:
            seg = segment_from_frames(f"turn_{k}", [f for f in frames if f[0] < t0])
            if seg is not None:
                self.accepted[seg.name] = seg
        self._turn_cut = False
        if p.fingers_move or p.spread_after:
            self._turn_frames = None
        else:
            self._turn_frames = deque(f for f in self._take if f[0] >= t1 - TURN_LEAD_S)

    def _abort_take(self, t: float, reason: str, why: str, out: list[Event]) -> None:
        p = self.pose
        t0 = self._take[0][0] if self._take else t
        q = Quality(f"{p.name}.take", False, {}, reason)
        self.takes.append(Take(p.name, self._attempts[p.name], t0, t, False, (q,)))
        out.append(
            Event(
                "take",
                t,
                {
                    "pose": p.name,
                    "attempt": self._attempts[p.name],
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
        p = self.pose
        if self._attempts[p.name] >= self.max_attempts:
            self._fail(
                t,
                "failed",
                f"pose {p.name!r} failed {self.max_attempts} times; last: {reason}",
                out,
            )
            return
        out.append(Event("redo", t, {"pose": p.name, "reason": reason}))
        self._redo_state = back
        self._announce(t, out)

    def _next(self, t: float, out: list[Event]) -> None:
        if self._k + 1 < len(SCRIPT):
            self._k += 1
            self._redo_state = State.WAITING_MOVEMENT
            self._announce(t, out)
            return
        order = [p.name for p in SCRIPT]
        named = [self.accepted[n] for n in ("flat", "vertical", "flex", "shake", "spread")
                 if n in self.accepted]  # fmt: skip
        faces = [replace(self.accepted[n], name=f"face_{k + 1}") for k, n in enumerate(FACE_POSES)]
        turns = [self.accepted[n] for n in (f"turn_{k}" for k in range(1, len(SCRIPT)))
                 if n in self.accepted]  # fmt: skip
        session = CalibrationSession(
            named + faces + turns, self.side, self.measurements, self.subject
        )
        try:
            profile, report = estimate_profile(session, accel_bias_only=True, sensors=self.sensors)
        except CalibrationError as e:
            self._fail(t, "failed", f"cannot estimate the profile: {e}", out)
            return
        out.append(
            Event(
                "estimate",
                t,
                {"passed": report.passed, "checks": checks_as_dicts(report.qualities)},
            )
        )
        if profile is not None:
            self.result = WizardResult("ok", profile, report, self.takes, "", session)
            out.append(Event("finished", t, {"status": "ok"}))
            return
        failed = report.failures[0]
        pose = pose_to_redo(failed.name)
        self._k = order.index(pose)
        self.accepted.pop(pose, None)
        if SCRIPT[self._k].spread_after:
            self.accepted.pop("spread", None)
        if SCRIPT[self._k].shake_before:
            self.accepted.pop("shake", None)
        if self._attempts[pose] >= self.max_attempts:
            self._fail(
                t, "failed", f"calibration check {failed.name} failed: {failed.reason}", out, report
            )
            return
        out.append(Event("redo", t, {"pose": pose, "reason": f"{failed.name}: {failed.reason}"}))
        self._redo_state = State.WAITING_MOVEMENT
        self._announce(t, out)

    def _fail(self, t: float, status: str, reason: str, out: list[Event], report=None) -> None:
        self.result = WizardResult(status, None, report, self.takes, reason)
        out.append(Event("failed", t, {"status": status, "reason": reason}))


def segment_from_frames(
    name: str, frames: list[tuple[float, np.ndarray, np.ndarray]]
) -> PoseSegment | None:
    """The frames (t, accel, gyro) as a PoseSegment, or None when they cannot be one (too
    few, a module missing, absurd values)."""
    if len(frames) < 2:
        return None
    try:
        with np.errstate(all="ignore"):  # absurd values are rejected by the validation
            return PoseSegment(
                name,
                np.array([f[0] for f in frames]),
                np.array([f[1] for f in frames]),
                np.array([f[2] for f in frames]),
            )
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
