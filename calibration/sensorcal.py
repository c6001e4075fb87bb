"""The glove's sensor calibration: full accelerometer and gyroscope sensitivity matrices.

The person's wizard (:mod:`calibration.wizard`) sees five still orientations: enough for the
accelerometers' biases, not for their cross-axis terms (a symmetric matrix and a bias are 9
parameters per module: at least 9, better 12, distinct still orientations). The matrices
belong to the glove, not the person, so they are measured once per glove by this separate
procedure and kept in a file (``oolglove calibrate-sensors``); every person's calibration
then uses them (``estimate_profile(..., sensors=PROFILE)``).

The procedure (:class:`SensorWizard`, frames in, events out like
:class:`calibration.wizard.Wizard`): the glove (on the hand, held rigid, fingers straight and
together; or on a box) is held still in :data:`N_FACES` distinct orientations. Per face the
states are ``waiting_movement -> waiting_still -> collecting -> done`` (the wizard's
:class:`~calibration.wizard.State`, its movement threshold and stillness tests):

* ``waiting_movement``: until some module turns faster than
  :data:`calibration.wizard.MOVE_DPS`; ``waiting_still``: until every module has been still
  for ``timings.still_s``;
* ``collecting``: ``timings.collect_s["face"]`` seconds (1.5 s normal, 1.25 s fast); a module
  that moves (sd over twice the still thresholds; a finger module alone: it moved on the
  hand) or stops answering aborts the take: ``redo``, back to ``waiting_still``;
* the gate: every module still for ``min_still_s`` (:func:`calibration.still.require_still`)
  and the gravity direction (the hand module's mean accel) at least ``min_separation_deg``
  (:data:`MIN_SEPARATION_DEG`) from every accepted face, else ``redo`` ("turn to an
  orientation you have not held yet", back to ``waiting_movement``). At most
  ``max_attempts`` takes per face; any new orientation is accepted, the instructions name a
  fixed suggested order (:data:`calibration.simsession.FACE_UPS`: each hand axis up and
  down, then six diagonals).

Between accepted faces the frames are kept (as the person's wizard does): when face k (k >= 2)
is accepted, the frames from face k-1's last :data:`~calibration.wizard.TURN_LEAD_S` s up to
face k's take start are ``turn_<k-1>`` (the glove turning, still at both ends): the gyro
matrices (:mod:`calibration.turns`). The session fails after ``time_limit_s`` s of stream
time (:data:`TIME_LIMIT_S`) and on ``timings.pose_timeout_s`` without progress.

After the last face, :func:`estimate_sensor_calibration`: per module the accelerometer bias
and symmetric matrix (:func:`calibration.accel.estimate_accel`, ``cross_axis=True``), the
gyro bias from the stillest face, the gyro matrices from the turns
(:func:`calibration.turns.estimate_gyro_matrices`). The result is a
``oolglove.CalibrationProfile`` of the default geometry and mounts holding the sensors'
figures (``ImuMount.accel_matrix``, ``accel_bias``, ``accel_scale``, ``gyro_matrix``,
``gyro_bias``; model ``meas = M @ x + bias``, rows = output axis, x in the sensor frame S;
m/s^2, rad/s) with its ``quality`` field, only when every quality passes (never a half-good
file).

Events (``Event.kind``, ``Event.as_dict()``): ``start``, ``pose`` (one per face attempt:
``pose`` "face_<k>", ``index``, ``count``, ``title``, ``instruction``, ``up``, ``attempt``),
``state``, ``progress``, ``take``, ``redo``, ``estimate``, ``finished``, ``failed``.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from calibration.accel import GRAVITY, estimate_accel
from calibration.estimate import CalibrationReport
from calibration.poses import PoseTimings
from calibration.session import CalibrationError, PoseSegment, Quality
from calibration.still import DEFAULT_STILL, estimate_gyro_bias, require_still
from calibration.turns import DEFAULT_TURNS, TurnParams, estimate_gyro_matrices
from calibration.wizard import (
    CHECK_EVERY,
    MAX_ATTEMPTS,
    MAX_TURN_S,
    MOVE_DPS,
    PROGRESS_EVERY_S,
    TURN_LEAD_S,
    Event,
    State,
    Take,
    checks_as_dicts,
    frames_still,
    segment_from_frames,
)
from oolglove.hand.names import MODULE_NAMES, N_MODULES
from oolglove.profile import CalibrationProfile, ProfileError

#: Distinct still orientations of the procedure (9 is the least for the symmetric fit).
N_FACES = 12
#: Smallest angle (deg) between the gravity directions of two accepted faces (the suggested
#: faces are at least 45 deg apart).
MIN_SEPARATION_DEG = 30.0
#: Seconds of stream time for the whole procedure (about 1 minute at the normal timings).
TIME_LIMIT_S = 180.0
#: Seconds: still before collecting, collected per face, timeout of a waiting state.
NORMAL = PoseTimings(0.5, {"face": 1.5}, 30.0)
#: Only for tests against the emulator's autopilot (``--fast``): the estimators' minimum
#: still time is 1 s.
FAST = PoseTimings(0.3, {"face": 1.25}, 12.0)
TIMINGS = {"normal": NORMAL, "fast": FAST}
#: The gyro-matrix fit's settings here: the accelerometers are fully calibrated from the
#: same faces, so a still gravity direction is good to a few hundredths of a degree (the
#: wizard's 0.25 deg is for its bias-only accelerometers) and the data, not the prior,
#: decide (prior sd 2 %). On the autopilot's sessions the default settings left 0.13 % rms
#: error in the gyro terms, these 0.03 % (/tmp/exp/turnparams2.py in the report).
SENSOR_TURNS = replace(DEFAULT_TURNS, direction_sd_deg=0.08, prior_sd=0.02)


def _face_ups() -> np.ndarray:
    from calibration.simsession import FACE_UPS  # the suggested order (H frame, unit)

    return FACE_UPS


def _axis_names(side: str) -> dict[tuple[int, int], str]:
    """(axis, sign) of the hand frame H -> what points that way (x fingers, z back of the
    hand, +y toward the thumb of a right hand, the little finger of a left one)."""
    thumb, little = "the thumb side", "the little-finger side"
    return {
        (0, 1): "the fingertips",
        (0, -1): "the wrist",
        (1, 1): thumb if side == "right" else little,
        (1, -1): little if side == "right" else thumb,
        (2, 1): "the back of the hand",
        (2, -1): "the palm",
    }


def face_instruction(k: int, side: str = "right") -> tuple[str, str, list[float]]:
    """(title, instruction, up (3,) in H) of the suggested face ``k`` (0-based)."""
    up = _face_ups()[k]
    names = _axis_names(side)
    parts = [names[(i, int(np.sign(up[i])))] for i in range(3) if abs(up[i]) > 1e-9]
    tail = (
        " Hold it still, fingers straight and together (any orientation you have not held "
        "yet is accepted)."
    )
    if len(parts) == 1:
        title = f"{parts[0][4:].capitalize()} up"
        text = f"Turn the glove so that {parts[0]} points straight up." + tail
    else:
        title = f"{parts[0][4:].capitalize()} and {parts[1][4:]} up"
        text = (
            f"Turn the glove so that {parts[0]} and {parts[1]} both point up, halfway between "
            f"(about 45 degrees)." + tail
        )
    return title, text, [round(float(v), 4) for v in up]


@dataclass
class SensorResult:
    """How the procedure ended: ``status`` "ok", "failed" or "timeout"; ``profile`` (only
    with "ok"), ``qualities`` (of the estimate, if it ran), ``takes``, ``reason``, and the
    accepted ``faces`` and ``turns`` (PoseSegments, SI units, sensor frames)."""

    status: str
    profile: CalibrationProfile | None
    qualities: list[Quality]
    takes: list[Take]
    reason: str = ""
    faces: list[PoseSegment] = field(default_factory=list)
    turns: list[PoseSegment] = field(default_factory=list)


class SensorWizard:
    """The sensor-calibration state machine (see the module docstring). ``side``
    "right"/"left" (only the instructions' wording and the profile's side); ``timings``
    :data:`NORMAL` or :data:`FAST`; ``time_limit_s`` s of stream time."""

    def __init__(
        self,
        side: str = "right",
        timings: PoseTimings = NORMAL,
        max_attempts: int = MAX_ATTEMPTS,
        time_limit_s: float = TIME_LIMIT_S,
        min_separation_deg: float = MIN_SEPARATION_DEG,
    ) -> None:
        if side not in ("right", "left"):
            raise CalibrationError(f"side: expected 'right' or 'left', got {side!r}")
        if not isinstance(timings, PoseTimings) or "face" not in timings.collect_s:
            raise CalibrationError(
                f"timings: expected calibration.sensorcal.NORMAL or FAST (a PoseTimings with "
                f"collect_s['face']), got {timings!r}"
            )
        if timings.collect_s["face"] < DEFAULT_STILL.min_still_s:
            raise CalibrationError(
                f"timings: collect_s['face'] {timings.collect_s['face']:g} s is shorter than the "
                f"{DEFAULT_STILL.min_still_s:g} s a still face needs"
            )
        if not 0.0 < min_separation_deg < 90.0:
            raise CalibrationError(
                f"min_separation_deg: expected 0..90 degrees, got {min_separation_deg!r}"
            )
        self.side, self.timings = side, timings
        self.max_attempts, self.time_limit_s = int(max_attempts), float(time_limit_s)
        self.min_separation_deg = float(min_separation_deg)
        self.takes: list[Take] = []
        self.faces: list[PoseSegment] = []
        self.turns: list[PoseSegment] = []
        self.result: SensorResult | None = None
        self._ups: list[np.ndarray] = []  # unit gravity directions of the accepted faces (S)
        self._attempts = 0
        self._state = State.WAITING_MOVEMENT
        self._redo_state = State.WAITING_MOVEMENT
        self._t_first: float | None = None
        self._t_state = 0.0
        self._t_last = -np.inf
        self._t_progress = -np.inf
        self._recent: deque = deque()
        self._take: list[tuple[float, np.ndarray, np.ndarray]] = []
        self._n = 0
        # frames since the last accepted face's last TURN_LEAD_S s (None before the first);
        # _turn_cut: frames were dropped (longer than MAX_TURN_S)
        self._turn_frames: deque | None = None
        self._turn_cut = False

    # ------------------------------------------------------------------ public
    @property
    def index(self) -> int:
        """The face being collected, 0-based (= the number of accepted faces)."""
        return len(self.faces)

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
        """One frame: ``t`` stream time (s, strictly increasing), ``accel`` (6, 3) m/s^2 and
        ``gyro`` (6, 3) rad/s in each sensor frame (a NaN row: module missing); returns the
        events it caused, in order."""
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
        out: list[Event] = []
        if self._t_first is None:
            self._t_first = t
            out.append(
                Event(
                    "start",
                    t,
                    {"side": self.side, "faces": N_FACES, "time_limit_s": self.time_limit_s},
                )
            )
            self._announce(t, out)
        if t - self._t_first > self.time_limit_s:
            self._fail(t, "timeout", f"the procedure took longer than {self.time_limit_s:g} s", out)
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
        if self._state is State.COLLECTING:
            self._collect(t, a, g, out)
        elif self._n % CHECK_EVERY == 0:
            self._wait(t, out)
        return out

    def abort(self, t: float, reason: str) -> None:
        """End the procedure from outside (e.g. the glove went away): a failed result."""
        if self.result is None:
            self._fail(t, "failed", reason, [])

    # ------------------------------------------------------------------ states
    @property
    def _name(self) -> str:
        return f"face_{self.index + 1}"

    def _announce(self, t: float, out: list[Event]) -> None:
        self._attempts += 1
        k = self.index
        title, text, up = face_instruction(k % len(_face_ups()), self.side)
        out.append(
            Event(
                "pose",
                t,
                {
                    "index": k + 1,
                    "count": N_FACES,
                    "pose": self._name,
                    "title": title,
                    "instruction": text,
                    "up": up,
                    "attempt": self._attempts,
                },
            )
        )
        self._enter(self._redo_state if self._attempts > 1 else State.WAITING_MOVEMENT, t, out)

    def _enter(self, state: State, t: float, out: list[Event]) -> None:
        self._state, self._t_state = state, t
        self._take = []
        out.append(Event("state", t, {"pose": self._name, "state": state.value}))

    def _wait(self, t: float, out: list[Event]) -> None:
        if t - self._t_state > self.timings.pose_timeout_s:
            what = (
                "no movement"
                if self._state is State.WAITING_MOVEMENT
                else "the glove never held still"
            )
            self._fail(
                t,
                "timeout",
                f"{self._name}: {what} within {self.timings.pose_timeout_s:g} s",
                out,
            )
            return
        if len(self._recent) < 4:
            return
        tt = np.array([r[0] for r in self._recent])
        if tt[-1] - tt[0] < 0.8 * max(self.timings.still_s, 0.1):
            return
        a = np.array([r[1] for r in self._recent])
        g = np.array([r[2] for r in self._recent])
        if not (np.isfinite(a).all() and np.isfinite(g).all()):
            return  # a module missing: wait for a whole window
        if self._state is State.WAITING_MOVEMENT:
            with np.errstate(all="ignore"):
                rate = np.linalg.norm(g[tt >= tt[-1] - 0.1], axis=-1).mean(0)  # (6,) rad/s
            if float(rate.max()) > MOVE_DPS * np.pi / 180.0:
                self._enter(State.WAITING_STILL, t, out)
        elif self._state is State.WAITING_STILL and frames_still(a, g, 1.0, range(N_MODULES)):
            self._enter(State.COLLECTING, t, out)
            self._t_progress = -np.inf

    def _collect(self, t: float, a: np.ndarray, g: np.ndarray, out: list[Event]) -> None:
        if not (np.isfinite(a).all() and np.isfinite(g).all()):
            bad = [MODULE_NAMES[i] for i in range(N_MODULES)
                   if not (np.isfinite(a[i]).all() and np.isfinite(g[i]).all())]  # fmt: skip
            self._abort_take(
                t, f"module {', '.join(bad)} stopped answering; check the glove", "module_missing",
                out,
            )  # fmt: skip
            return
        self._take.append((t, a, g))
        t0 = self._take[0][0]
        if len(self._take) % CHECK_EVERY == 0 and t - t0 >= 0.25:
            recent = [r for r in self._take if r[0] >= t - 0.25]
            ra = np.array([r[1] for r in recent])
            rg = np.array([r[2] for r in recent])
            moved = [i for i in range(N_MODULES) if not frames_still(ra, rg, 2.0, [i])]
            if moved:
                if 0 in moved:
                    why = f"the glove moved while collecting {self._name}; hold it still"
                else:
                    names = ", ".join(MODULE_NAMES[i] for i in moved)
                    why = (
                        f"module {names} moved on the hand while collecting {self._name}; keep "
                        f"the hand rigid, fingers straight and together"
                    )
                self._abort_take(t, why, "moved", out)
                return
        need = self.timings.collect_s["face"]
        if t - self._t_progress >= PROGRESS_EVERY_S:
            self._t_progress = t
            frac = round(min(1.0, (t - t0) / need), 3)
            out.append(Event("progress", t, {"pose": self._name, "fraction": frac}))
        if t - t0 < need:
            return
        tt = np.array([r[0] for r in self._take])
        try:
            seg = PoseSegment(
                self._name, tt, np.array([r[1] for r in self._take]),
                np.array([r[2] for r in self._take]),
            )  # fmt: skip
            qs, up = self._gate(seg)
        except CalibrationError as e:  # data no estimator can use (units, too short)
            seg, up = None, None
            qs = [Quality(f"{self._name}.take", False, {}, str(e))]
        ok = all(q.passed for q in qs)
        self.takes.append(
            Take(self._name, self._attempts, float(tt[0]), float(tt[-1]), ok, tuple(qs), seg)
        )
        out.append(
            Event(
                "take",
                t,
                {
                    "pose": self._name,
                    "attempt": self._attempts,
                    "accepted": ok,
                    "t0": round(float(tt[0]), 4),
                    "t1": round(float(tt[-1]), 4),
                    "checks": checks_as_dicts(qs),
                },
            )
        )
        if not ok:
            still_failed = any(q.name.endswith(".still") and not q.passed for q in qs)
            back = State.WAITING_STILL if still_failed else State.WAITING_MOVEMENT
            self._redo(t, "; ".join(q.reason for q in qs if not q.passed), back, out)
            return
        self._keep_turn(float(tt[0]), float(tt[-1]))
        self._enter(State.DONE, t, out)
        self.faces.append(seg)
        self._ups.append(up)
        self._next(t, out)

    def _gate(self, seg: PoseSegment) -> tuple[list[Quality], np.ndarray | None]:
        """The take's qualities (every module still; gravity far enough from every accepted
        face) and its gravity direction (unit, the hand module's S frame)."""
        win, still = require_still(seg, DEFAULT_STILL)
        if not still.passed:
            return [still], None
        mean = seg.accel[win.slice, 0].mean(0)
        up = mean / np.linalg.norm(mean)
        if not self._ups:
            return [still], up
        angles = np.degrees(np.arccos(np.clip(np.array(self._ups) @ up, -1.0, 1.0)))
        j = int(np.argmin(angles))
        sep = float(angles[j])
        figs = {"min_separation_deg": sep, "nearest_face": float(j + 1)}
        if sep < self.min_separation_deg:
            reason = (
                f"this orientation is only {sep:.0f} deg from face {j + 1} (at least "
                f"{self.min_separation_deg:g} deg needed): turn to an orientation you have not "
                f"held yet"
            )
            return [still, Quality(f"{seg.name}.separation", False, figs, reason)], up
        return [still, Quality(f"{seg.name}.separation", True, figs)], up

    def _keep_turn(self, t0: float, t1: float) -> None:
        """After an accepted face (take ``t0``..``t1`` s): the turn into it from the previous
        face as ``turn_<k>``; then start the next turn's frames from this take's end."""
        frames = self._turn_frames
        if frames is not None and not self._turn_cut:
            seg = segment_from_frames(f"turn_{len(self.faces)}", [f for f in frames if f[0] < t0])
            if seg is not None:
                self.turns.append(seg)
        self._turn_cut = False
        self._turn_frames = deque(f for f in self._take if f[0] >= t1 - TURN_LEAD_S)

    def _abort_take(self, t: float, reason: str, why: str, out: list[Event]) -> None:
        t0 = self._take[0][0] if self._take else t
        q = Quality(f"{self._name}.take", False, {}, reason)
        self.takes.append(Take(self._name, self._attempts, t0, t, False, (q,)))
        out.append(
            Event(
                "take",
                t,
                {
                    "pose": self._name,
                    "attempt": self._attempts,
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
        if self._attempts >= self.max_attempts:
            self._fail(
                t, "failed", f"{self._name} failed {self.max_attempts} times; last: {reason}", out
            )
            return
        out.append(Event("redo", t, {"pose": self._name, "reason": reason}))
        self._redo_state = back
        self._announce(t, out)

    def _next(self, t: float, out: list[Event]) -> None:
        self._attempts = 0
        self._redo_state = State.WAITING_MOVEMENT
        if len(self.faces) < N_FACES:
            self._announce(t, out)
            return
        try:
            profile, qs = estimate_sensor_calibration(self.faces, self.turns, self.side)
        except CalibrationError as e:
            self._fail(t, "failed", f"cannot estimate the sensor calibration: {e}", out)
            return
        out.append(
            Event(
                "estimate",
                t,
                {
                    "passed": profile is not None,
                    "checks": checks_as_dicts(qs),
                    "turns": len(self.turns),
                },
            )
        )
        if profile is None:
            bad = [q for q in qs if not q.passed]
            why = "; ".join(f"{q.name}: {q.reason}" for q in bad[:3])
            self._fail(t, "failed", f"{len(bad)} sensor check(s) failed: {why}", out, qs)
            return
        self.result = SensorResult("ok", profile, qs, self.takes, "", self.faces, self.turns)
        out.append(Event("finished", t, {"status": "ok"}))

    def _fail(self, t, status: str, reason: str, out: list[Event], qualities=()) -> None:
        self.result = SensorResult(
            status, None, list(qualities), self.takes, reason, self.faces, self.turns
        )
        out.append(Event("failed", t, {"status": status, "reason": reason}))


def _check_segments(items, what: str, kind: str) -> list[PoseSegment]:
    if isinstance(items, PoseSegment) or not isinstance(items, Sequence):
        raise CalibrationError(f"{what}: expected a sequence of PoseSegment, got {items!r:.80}")
    out = list(items)
    for k, s in enumerate(out):
        if not isinstance(s, PoseSegment):
            raise CalibrationError(f"{what}[{k}]: expected a PoseSegment, got {type(s).__name__}")
        if s.kind != kind:
            raise CalibrationError(f"{what}[{k}]: expected a {kind} segment, got {s.name!r}")
    return out


def estimate_sensor_calibration(
    faces: Sequence[PoseSegment],
    turns: Sequence[PoseSegment],
    side: str = "right",
    g: float = GRAVITY,
    turn_params: TurnParams = SENSOR_TURNS,
) -> tuple[CalibrationProfile | None, list[Quality]]:
    """The glove's sensor calibration from still ``faces`` (``face_<k>`` PoseSegments, >= 9
    distinct orientations; t s, accel m/s^2, gyro rad/s in each sensor frame S) and the
    ``turns`` between them (``turn_<k>``, still at both ends; may be empty: then the gyro
    matrices fail). Returns (profile or None, qualities): per module the accelerometer bias
    (m/s^2) and symmetric sensitivity matrix (``accel[i]``: ``rms_ms2``, ``cond``), the gyro
    bias (rad/s) of the stillest face (``gyro_bias``), the gyro matrices
    (``gyro_matrix.<module>``: ``rms_after_deg``, ``worst_sd_pct``, ``observed_terms``...);
    the profile is ``CalibrationProfile.default(side)`` with those in its imus and the
    figures in its ``quality`` field, only when every quality passes. ``g`` m/s^2;
    ``turn_params`` the gyro fit's (:data:`SENSOR_TURNS`). Raises :class:`CalibrationError`
    for bad input (not segments, a bad side, fewer than 9 faces).

    Frames: the symmetric accelerometer fit fixes each module's estimated sensor frame as
    the true one turned by the rotation part of the true accelerometer matrix (unobservable
    from magnitudes; the person's calibration puts it in the mount); the gyro matrices are
    fitted against the corrected accelerometer, so they are in that same frame: they
    estimate ``M_gyro_true @ R.T`` where ``M_accel_true = P @ R`` (P symmetric, R a
    rotation; P is the accelerometer estimate)."""
    if side not in ("right", "left"):
        raise CalibrationError(f"side: expected 'right' or 'left', got {side!r}")
    faces = _check_segments(faces, "faces", "face")
    turns = _check_segments(turns, "turns", "turn")
    if len(faces) < 9:
        raise CalibrationError(
            f"faces: {len(faces)} still orientations; the symmetric accelerometer fit needs at "
            f"least 9 (better {N_FACES})"
        )
    fits, face_q = estimate_accel(faces, cross_axis=True, g=g)
    qs = [q for q in face_q if not q.passed] + [f.quality for f in fits]
    # the stillest face (smallest gyro sd over its still window) gives the gyro bias
    wins = [require_still(f, DEFAULT_STILL) for f in faces]
    ok = [k for k, (w, q) in enumerate(wins) if q.passed]
    if not ok:
        qs.append(Quality("gyro_bias", False, {}, "no face was held still for the gyro bias"))
        return None, qs
    best = min(ok, key=lambda k: wins[k][0].gyro_std)
    gb = estimate_gyro_bias(faces[best], DEFAULT_STILL)
    qs.append(replace(gb.quality, figures={**gb.quality.figures, "face": float(best + 1)}))
    usable = all(np.all(np.isfinite(f.matrix)) and np.all(np.isfinite(f.bias)) for f in fits)
    gyro = None
    if np.all(np.isfinite(gb.bias)):
        gyro = estimate_gyro_matrices(turns, gb, fits if usable else None, turn_params)
        qs.extend(e.quality for e in gyro)
        not_run = [MODULE_NAMES[e.module] for e in gyro if not e.ran]
        if not_run:
            qs.append(
                Quality(
                    "gyro_matrices",
                    False,
                    {"turns": float(len(turns))},
                    f"no gyro matrix for {', '.join(not_run)} (too few usable turns of "
                    f"{len(turns)}); turn the glove from face to face holding it still at each "
                    f"end",
                )
            )
    summary = {"faces": float(len(faces)), "turns": float(len(turns))}
    qs.append(Quality("sensor_calibration", True, summary))
    if gyro is None or not all(q.passed for q in qs):
        return None, qs
    base = CalibrationProfile.default(side)
    imus = []
    for m, f, e in zip(base.imus, fits, gyro, strict=True):
        imus.append(
            replace(
                m,
                accel_bias=tuple(float(v) for v in f.bias),
                accel_scale=tuple(float(v) for v in f.scale),
                accel_matrix=tuple(tuple(float(v) for v in row) for row in f.matrix),
                gyro_matrix=e.profile_matrix,
                gyro_bias=tuple(float(v) for v in gb.bias[m.index]),
            )
        )
    try:
        profile = replace(base, imus=tuple(imus), quality=CalibrationReport(qs).figures())
    except ProfileError as e:
        qs.append(Quality("profile", False, {}, f"the estimates are not a valid profile: {e}"))
        return None, qs
    return profile, qs
