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
:class:`~calibration.pose_machine.State`; the machinery, its movement threshold and stillness
tests are :class:`calibration.pose_machine.PoseMachine`'s, shared with the person's wizard):

* ``waiting_movement``: until some module turns faster than
  :data:`calibration.pose_machine.MOVE_DPS`; ``waiting_still``: until every module has been still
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
is accepted, the frames from face k-1's last :data:`~calibration.pose_machine.TURN_LEAD_S` s up to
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

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from calibration.accel import GRAVITY, estimate_accel
from calibration.estimate import CalibrationReport
from calibration.pose_machine import (
    MAX_ATTEMPTS,
    Event,
    PoseMachine,
    State,
    Take,
    checks_as_dicts,
    frames_segment,
    frames_still,
)
from calibration.poses import PoseTimings
from calibration.session import CalibrationError, PoseSegment, Quality
from calibration.still import DEFAULT_STILL, estimate_gyro_bias, require_still
from calibration.turns import DEFAULT_TURNS, TurnParams, estimate_gyro_matrices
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
#: error in the gyro terms, these 0.03 % (6 gloves; docs/calibration.md, the sensor
#: calibration's accuracy).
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


class SensorWizard(PoseMachine):
    """The sensor-calibration state machine (see the module docstring). ``side``
    "right"/"left" (only the instructions' wording and the profile's side); ``timings``
    :data:`NORMAL` or :data:`FAST`; ``time_limit_s`` s of stream time."""

    holder = "the glove"
    whole = "procedure"

    def __init__(
        self,
        side: str = "right",
        timings: PoseTimings = NORMAL,
        max_attempts: int = MAX_ATTEMPTS,
        time_limit_s: float = TIME_LIMIT_S,
        min_separation_deg: float = MIN_SEPARATION_DEG,
    ) -> None:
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
        super().__init__(side, timings, max_attempts, time_limit_s)
        self.min_separation_deg = float(min_separation_deg)
        self.faces: list[PoseSegment] = []
        self.turns: list[PoseSegment] = []
        self.result: SensorResult | None = None
        self._ups: list[np.ndarray] = []  # unit gravity directions of the accepted faces (S)

    @property
    def index(self) -> int:
        """The face being collected, 0-based (= the number of accepted faces)."""
        return len(self.faces)

    # ------------------------------------------------------------------ the machine's hooks
    @property
    def pose_name(self) -> str:
        return f"face_{self.index + 1}"

    def _start_data(self) -> dict:
        return {"side": self.side, "faces": N_FACES, "time_limit_s": self.time_limit_s}

    def _pose_data(self) -> dict:
        k = self.index
        title, text, up = face_instruction(k % len(_face_ups()), self.side)
        return {
            "index": k + 1,
            "count": N_FACES,
            "pose": self.pose_name,
            "title": title,
            "instruction": text,
            "up": up,
        }

    def _moved_reason(self, ra: np.ndarray, rg: np.ndarray) -> str | None:
        moved = [i for i in range(N_MODULES) if not frames_still(ra, rg, 2.0, [i])]
        if not moved:
            return None
        if 0 in moved:
            return f"the glove moved while collecting {self.pose_name}; hold it still"
        names = ", ".join(MODULE_NAMES[i] for i in moved)
        return (
            f"module {names} moved on the hand while collecting {self.pose_name}; keep "
            f"the hand rigid, fingers straight and together"
        )

    def _take_need_s(self) -> float:
        return self.timings.collect_s["face"]

    def _judge(self, tt: np.ndarray):
        seg = frames_segment(self.pose_name, self._take)
        qs, up = self._gate(seg)
        return seg, qs, up

    def _redo_from(self, qs: list[Quality]) -> State:
        # not still: the person is in the orientation, only has to hold it; too close to an
        # accepted face: turn to another one
        still_failed = any(q.name.endswith(".still") and not q.passed for q in qs)
        return State.WAITING_STILL if still_failed else State.WAITING_MOVEMENT

    def _accept(self, t: float, seg: PoseSegment, t0: float, t1: float, up, out) -> None:
        turn = self._cut_turn(t0, t1, f"turn_{len(self.faces)}", restart=True)
        if turn is not None:
            self.turns.append(turn)
        self._enter(State.DONE, t, out)  # still named for the accepted face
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

    # ------------------------------------------------------------------ the estimate
    def _next(self, t: float, out: list[Event]) -> None:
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
