"""The calibration session container and the errors and quality figures every estimator
shares.

A session is a list of pose segments, each a recorded stretch of the six modules while the
person holds (or performs) one named pose (:data:`POSES`)::

    PoseSegment("flat", t, accel, gyro)       # t (N,) s; accel (N, 6, 3) m/s^2; gyro rad/s
    CalibrationSession([flat, vertical, flex, face_1, ...], side="right",
                       measurements=HandMeasurements(hand_length=0.19, hand_breadth=0.085))

Units: SI (s, m/s^2, rad/s, m); accel and gyro in each module's sensor frame S, module order
of DESIGN.md section 3 (0 hand, 1 thumb, 2 index, 3 middle, 4 ring, 5 little). An optional
``temperature`` (N,) or (N, 6) in degrees Celsius is noted beside the gyro bias.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from oolglove.hand.names import N_MODULES

#: Pose names: ``flat`` (hand flat, palm down, fingers extended and together, thumb alongside
#: the index, still); ``vertical`` (the same hand turned about its long axis so the palm faces
#: sideways and the thumb points up, fingers extended, still); ``flex`` (hand resting flat
#: and still while the fingers and the thumb flex and extend a few times, abduction kept at
#: zero); ``face`` (the optional six-face procedure: the glove held still in one of six or
#: more orientations; name each ``face`` or ``face_<k>``); ``shake`` (the hand held rigid,
#: fingers straight and together, turned and shaken briskly: the lever arms,
#: :mod:`calibration.leverarm`); ``spread`` (the fingers, straight, spread apart and
#: together: :mod:`calibration.spread`); ``turn`` (the whole hand turning from one still
#: pose to the next, still at both ends, e.g. the wizard's ``turn_<k>`` from the end of
#: pose k-1's take to the start of pose k's: the gyro matrices, :mod:`calibration.turns`;
#: name each ``turn`` or ``turn_<k>``).
POSES = ("flat", "vertical", "flex", "face", "shake", "spread", "turn")
#: The pose kinds whose segments may carry a ``_<k>`` suffix (``face_3``, ``turn_2``).
NUMBERED = ("face", "turn")


class CalibrationError(ValueError):
    """Bad calibration input (shapes, units, missing poses); the message names the problem."""


@dataclass(frozen=True)
class Quality:
    """Quality of one estimate: ``figures`` (name -> number, units in the name), ``passed``
    and ``reason``: when it failed, what went wrong and what to redo; when it passed, an
    optional note (e.g. a step that was not run)."""

    name: str
    passed: bool
    figures: dict[str, float] = field(default_factory=dict)
    reason: str = ""

    def line(self) -> str:
        figs = ", ".join(f"{k}={v:.4g}" for k, v in self.figures.items())
        verdict = (
            ("PASS" + (f" ({self.reason})" if self.reason else ""))
            if self.passed
            else (f"FAIL ({self.reason})")
        )
        return f"{self.name}: {verdict}" + (f" [{figs}]" if figs else "")


@dataclass(frozen=True)
class PoseSegment:
    """One recorded pose: ``name`` (one of :data:`POSES`; ``face`` and ``turn`` may carry a
    ``_k`` suffix), ``t`` (N,) s increasing, ``accel`` (N, 6, 3) m/s^2, ``gyro`` (N, 6, 3) rad/s,
    ``temperature`` optional (N,) or (N, 6) degrees Celsius."""

    name: str
    t: np.ndarray
    accel: np.ndarray
    gyro: np.ndarray
    temperature: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or self.kind not in POSES:
            raise CalibrationError(
                f"pose name {self.name!r}: expected one of {', '.join(POSES)} (face and turn "
                f"may be face_<k>, turn_<k>)"
            )
        t = _array(self.t, f"{self.name}.t")
        if t.ndim != 1 or len(t) < 2:
            raise CalibrationError(f"{self.name}.t: expected shape (N,) with N >= 2, got {t.shape}")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise CalibrationError(f"{self.name}.t: timestamps must be finite and increasing")
        n = len(t)
        for key in ("accel", "gyro"):
            a = _array(getattr(self, key), f"{self.name}.{key}")
            if a.shape != (n, N_MODULES, 3):
                raise CalibrationError(
                    f"{self.name}.{key}: expected shape ({n}, {N_MODULES}, 3) (samples, modules, "
                    f"xyz), got {a.shape}"
                )
            if not np.all(np.isfinite(a)):
                raise CalibrationError(
                    f"{self.name}.{key}: contains NaN or inf (a module missing?); every module "
                    f"must answer during calibration"
                )
            object.__setattr__(self, key, a)
        med = float(np.median(np.linalg.norm(self.accel, axis=-1)))
        if not 3.0 < med < 30.0:
            raise CalibrationError(
                f"{self.name}.accel: median |accel| {med:.4g} is not about 9.81: accel must be "
                f"in m/s^2 (is it in g or raw counts?)"
            )
        if float(np.max(np.abs(self.gyro))) > 70.0:
            raise CalibrationError(
                f"{self.name}.gyro: values above 70 rad/s: gyro must be in rad/s (is it in "
                f"deg/s or raw counts?)"
            )
        object.__setattr__(self, "t", t)
        if self.temperature is not None:
            temp = _array(self.temperature, f"{self.name}.temperature")
            if temp.shape not in ((n,), (n, N_MODULES)):
                raise CalibrationError(
                    f"{self.name}.temperature: expected shape ({n},) or ({n}, {N_MODULES}), "
                    f"got {temp.shape}"
                )
            object.__setattr__(self, "temperature", temp)

    @property
    def kind(self) -> str:
        """The pose name without a ``_k`` suffix (``face_3`` -> ``face``, ``turn_2`` ->
        ``turn``)."""
        head, sep, k = self.name.partition("_")
        if sep and head in NUMBERED and k.isdigit():
            return head
        return self.name

    @property
    def rate_hz(self) -> float:
        return float(1.0 / np.median(np.diff(self.t)))

    def __len__(self) -> int:
        return len(self.t)


@dataclass(frozen=True)
class HandMeasurements:
    """What the user measures with a ruler, metres.

    ``hand_length``: from the wrist crease (mid-point between the styloid processes) to the
    tip of the extended middle finger. ``hand_breadth``: across the back of the hand at the
    MCP heads (metacarpal breadth, thumb excluded). ``finger_lengths`` (optional): chain ->
    length from the knuckle (the top of the MCP joint, finger flexed 90 degrees) to the
    fingertip along the straight finger, for any of thumb, index, middle, ring, little (the
    sum of the chain's three bones). ``palm_length`` (optional): from the wrist crease to
    the middle finger's knuckle (the top of its MCP joint, finger flexed 90 degrees), along
    the back of the hand: where the knuckles sit along the hand, which no inertial
    observation of the wizard's poses sees (every module is on the hand).
    """

    hand_length: float
    hand_breadth: float
    finger_lengths: dict[str, float] = field(default_factory=dict)
    palm_length: float | None = None


@dataclass(frozen=True)
class CalibrationSession:
    """A calibration session: pose ``segments``, the hand's ``side`` ("right"/"left"), the
    user's ``measurements`` (optional: without them the average adult geometry is kept)."""

    segments: Sequence[PoseSegment]
    side: str = "right"
    measurements: HandMeasurements | None = None
    subject: str | None = None

    def __post_init__(self) -> None:
        if self.side not in ("right", "left"):
            raise CalibrationError(f"side: expected 'right' or 'left', got {self.side!r}")
        segs = tuple(self.segments)
        for k, s in enumerate(segs):
            if not isinstance(s, PoseSegment):
                raise CalibrationError(f"segments[{k}]: expected a PoseSegment, got {s!r}")
        object.__setattr__(self, "segments", segs)

    def poses(self, kind: str) -> list[PoseSegment]:
        """The segments of one pose kind, in recording order."""
        return [s for s in self.segments if s.kind == kind]

    def pose(self, kind: str) -> PoseSegment | None:
        """The last segment of a pose kind (a redo replaces an earlier take), or None."""
        found = self.poses(kind)
        return found[-1] if found else None


def _array(x: Any, name: str) -> np.ndarray:
    try:
        return np.asarray(x, dtype=float)
    except (TypeError, ValueError) as e:
        raise CalibrationError(f"{name}: not a numeric array ({e})") from None
