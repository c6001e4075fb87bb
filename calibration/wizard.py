"""The calibration wizard's logic, independent of any terminal: frames in, events out.

``Wizard(side, measurements).feed(t, accel, gyro)`` takes one frame of the six modules (t
stream time s, strictly increasing; accel (6, 3) m/s^2, gyro (6, 3) rad/s in each sensor
frame, a NaN row: module missing) and returns the :class:`Event` objects it caused. It
walks the pose script (:data:`calibration.poses.SCRIPT`) on the machinery it shares with
the glove's sensor calibration (:class:`calibration.pose_machine.PoseMachine`); per pose the
states are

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

from collections import deque
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from calibration.estimate import CalibrationReport, estimate_profile
from calibration.pose_machine import (
    CHECK_EVERY,
    MAX_ATTEMPTS,
    MAX_TURN_S,
    MOVE_DPS,
    PROGRESS_EVERY_S,
    TURN_LEAD_S,
    Event,
    PoseMachine,
    State,
    Take,
    checks_as_dicts,
    frames_segment,
    frames_still,
    segment_from_frames,
)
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
from oolglove.hand.names import N_MODULES
from oolglove.profile import CalibrationProfile

# the shared machinery's names, here too: the wizard is where callers first look for them
__all__ = [
    "CHECK_EVERY",
    "MAX_ATTEMPTS",
    "MAX_SHAKE_S",
    "MAX_TURN_S",
    "MOVE_DPS",
    "PROGRESS_EVERY_S",
    "TIME_LIMIT_S",
    "TURN_LEAD_S",
    "Event",
    "State",
    "Take",
    "Wizard",
    "WizardResult",
    "checks_as_dicts",
    "frames_still",
    "segment_from_frames",
]

#: Seconds of stream time for the whole session (the issue's two minutes).
TIME_LIMIT_S = 120.0
#: The longest shake kept before a ``shake_before`` pose (s of stream time).
MAX_SHAKE_S = 10.0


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


class Wizard(PoseMachine):
    """The calibration state machine (see the module docstring). ``side`` "right"/"left";
    ``measurements`` the user's ruler measurements (metres) or None (average hand);
    ``timings`` :data:`calibration.poses.NORMAL` or ``FAST``; ``sensors`` a glove's sensor
    calibration (:mod:`calibration.sensorcal`) whose matrices the estimate keeps."""

    holder = "the hand"
    whole = "session"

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
        super().__init__(side, timings, max_attempts, time_limit_s)
        if sensors is not None and not isinstance(sensors, CalibrationProfile):
            raise CalibrationError(f"sensors: expected a CalibrationProfile, got {sensors!r}")
        self.measurements, self.subject, self.sensors = measurements, subject, sensors
        self.accepted: dict[str, PoseSegment] = {}
        self.result: WizardResult | None = None
        self._k = 0
        self._shake_frames: deque = deque()  # the shake's frames
        self._shake: PoseSegment | None = None

    @property
    def pose(self):
        return SCRIPT[self._k]

    # ------------------------------------------------------------------ the machine's hooks
    @property
    def pose_name(self) -> str:
        return self.pose.name

    @property
    def _label(self) -> str:
        return f"pose {self.pose.name!r}"

    def _start_data(self) -> dict[str, Any]:
        return {
            "side": self.side,
            "poses": [p.name for p in SCRIPT],
            "time_limit_s": self.time_limit_s,
        }

    def _pose_data(self) -> dict[str, Any]:
        p = self.pose
        return {
            "index": self._k + 1,
            "count": len(SCRIPT),
            "pose": p.name,
            "title": p.title,
            "instruction": p.instruction,
        }

    def _on_frame(self, frame) -> None:
        if self._state is State.WAITING_STILL and self.pose.shake_before:
            self._shake_frames.append(frame)
            while self._shake_frames[0][0] < frame[0] - MAX_SHAKE_S:
                self._shake_frames.popleft()

    def _before_enter(self, state: State) -> None:
        if state is State.WAITING_STILL and self._state is State.WAITING_MOVEMENT:
            self._shake_frames, self._shake = deque(), None  # a new attempt: a new shake
        elif state is State.COLLECTING and self.pose.shake_before:
            if self._shake is None:  # after an aborted take the attempt's shake is kept
                self._shake = segment_from_frames("shake", list(self._shake_frames))
            self._shake_frames.clear()

    def _moved_reason(self, ra: np.ndarray, rg: np.ndarray) -> str | None:
        p = self.pose
        modules = [0] if p.fingers_move else range(N_MODULES)
        if frames_still(ra, rg, 4.0 if p.fingers_move else 2.0, modules):
            return None
        what = "the hand moved" if p.fingers_move else "you moved"
        return f"{what} while collecting pose {p.name!r}; hold it still"

    def _take_need_s(self) -> float:
        p = self.pose
        spread = SPREAD_LEAD_S + self.timings.collect_s["spread"] if p.spread_after else 0.0
        return self.timings.collect_s[p.name] + spread

    def _progress_data(self, t: float, t0: float, fraction: float) -> dict[str, Any]:
        data = {"pose": self.pose.name, "fraction": fraction}
        if self.pose.spread_after:  # which part of the take: the person switches at "spread"
            data["phase"] = "curl" if t - t0 < self.timings.collect_s[self.pose.name] else "spread"
        return data

    def _judge(self, tt: np.ndarray):
        p = self.pose
        own = self.timings.collect_s[p.name]
        t0 = tt[0]
        part = tt - t0 < own if p.spread_after else np.ones(len(tt), bool)
        seg = self._segment(p.segment, part)
        spread = self._segment("spread", tt - t0 >= own + SPREAD_LEAD_S) if p.spread_after else None
        return seg, gate(p.name, seg, self.accepted, self.side, self._shake, spread), spread

    def _segment(self, name: str, keep: np.ndarray) -> PoseSegment:
        """The take's frames where ``keep`` as the segment ``name``."""
        return frames_segment(name, [r for r, k in zip(self._take, keep, strict=True) if k])

    def _redo_from(self, qs: list[Quality]) -> State:
        # the flex take is redone from stillness: the person is already in the pose
        return State.WAITING_STILL if self.pose.fingers_move else State.WAITING_MOVEMENT

    def _accept(self, t: float, seg: PoseSegment, t0: float, t1: float, spread, out) -> None:
        p = self.pose
        self.accepted[p.name] = seg
        # the turn into this pose from the previous still one; the flex take ends with the
        # fingers moving, so no turn starts from it
        name = f"turn_{self._k}" if self._k >= 1 else None
        turn = self._cut_turn(t0, t1, name, restart=not (p.fingers_move or p.spread_after))
        if turn is not None:
            self.accepted[turn.name] = turn
        if spread is not None:
            self.accepted["spread"] = spread
        if p.shake_before and self._shake is not None:
            self.accepted["shake"] = self._shake
        self._enter(State.DONE, t, out)
        self._next(t, out)

    # ------------------------------------------------------------------ the estimate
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
