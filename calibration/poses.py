"""The wizard's pose script: what the person is asked to do, for how long, and the quality
gate each take must pass.

Six poses (the wizard's limit), in this order, each announced with a short instruction and a
drawing (:attr:`WizardPose.art`):

1. ``flat``: first the hand lifted and, fingers straight and together, turned and shaken
   briskly for about three seconds (the ``shake``: the modules' lever arms, hence the MCP
   positions and proximal bones, :mod:`calibration.leverarm`); then hand flat, palm down,
   fingers extended and together, thumb alongside the index; held still (gyro bias, every
   module's tilt).
2. ``vertical``: the same hand turned about its long axis, thumb up, palm sideways; held
   still (the hand module's yaw).
3. ``palm_up``: turned on: palm up, the back of the hand on the table; held still.
4. ``thumb_down``: turned on again: thumb down, palm sideways; held still.
5. ``fingers_up``: the hand raised, fingers straight up, palm forward; held still.
   Poses 1-5 are five orientations of every module: the accelerometers' bias and common
   scale (:func:`calibration.accel.fit_ellipsoid` with ``bias_only``), which would
   otherwise tilt the mounts by about a degree.
6. ``flex``: the hand rests flat and still (on a table) while the fingers and the thumb
   flex and extend a few times without spreading (each finger module's yaw); then, from
   ``collect_s["flex"]`` into the take (the progress bar's mark), they spread apart and
   together a few times (the ``spread`` segment, ``collect_s["spread"]`` s after a
   :data:`SPREAD_LEAD_S` s changeover: each module's sideways offset, hence the MCPs and the
   thumb CMC across the hand, :mod:`calibration.spread`). One pose, two segments: the
   spread takes no seventh pose.

Timings (:class:`PoseTimings`): ``normal`` for people, ``fast`` only for the tests' end-to-end
run against the emulator's autopilot (``oolglove calibrate --fast``, docs/calibration.md).
Units: seconds.

The gate of a take (:func:`gate`) runs the estimators of :mod:`calibration` on the take and
the takes already accepted, and returns their qualities: a take is accepted when all pass.
A take held not still, or a pose that was skipped (the vertical pose held flat: gravity
did not move; a turned pose whose gravity is more than :data:`MAX_POSE_DEG` from where the
pose puts it), fails its gate and is redone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calibration.leverarm import estimate_leverarms
from calibration.mounts import DEFAULT_MOUNT, estimate_mounts
from calibration.session import PoseSegment, Quality
from calibration.spread import estimate_spread_arms
from calibration.still import DEFAULT_STILL, estimate_gyro_bias, require_still
from oolglove import rotations

#: Largest angle (deg) between gravity in H and where a turned pose puts it.
MAX_POSE_DEG = 35.0
#: Seconds after the flex part of the ``flex`` take that belong to neither segment (the
#: person changes from curling to spreading).
SPREAD_LEAD_S = 0.5


@dataclass(frozen=True)
class PoseTimings:
    """Seconds: ``still_s`` still before collecting starts, ``collect_s`` per pose name,
    ``pose_timeout_s`` for waiting (movement, stillness) in one pose."""

    still_s: float
    collect_s: dict[str, float]
    pose_timeout_s: float


NORMAL = PoseTimings(
    0.5,
    {
        "flat": 3.0,
        "vertical": 2.5,
        "palm_up": 2.0,
        "thumb_down": 2.0,
        "fingers_up": 2.0,
        "flex": 6.0,
        "spread": 4.0,
    },
    30.0,
)
#: Only for tests against the autopilot (``--fast``): the estimators' minimum still time is
#: 1 s, so these are about the shortest takes that still pass.
FAST = PoseTimings(
    0.3,
    {
        "flat": 1.6,
        "vertical": 1.4,
        "palm_up": 1.25,
        "thumb_down": 1.25,
        "fingers_up": 1.25,
        "flex": 2.5,
        "spread": 2.5,
    },
    12.0,
)
TIMINGS = {"normal": NORMAL, "fast": FAST}

FLAT_ART = r"""
        seen from the side                 seen from above
                                             _  _  _  _
      ___________________________           | || || || |
     /  back of the hand, flat   \___       | || || || |
    |_________________________________|     |          |  __
    =============== table ==============     \         |_/ /
                                              \__________/
"""

VERTICAL_ART = r"""
        thumb up, palm sideways
              __
             /  \   <- thumb
       _____|    |__________________
      |  palm faces sideways        |---
      |_____________________________|---
                                    fingers straight, together
"""

PALM_UP_ART = r"""
        palm up, the back of the hand on the table
       _____________________________
      |  palm faces the ceiling      |---
      |______________________________|---
     =============== table ==============
"""

THUMB_DOWN_ART = r"""
        thumb down, palm sideways
       _____________________________
      |  palm faces sideways        |---
      |_____    ____________________|---
            |  |
             \/   <- thumb points down
"""

FINGERS_UP_ART = r"""
          | || || || |     fingers straight up,
          | || || || |     palm facing forward,
          |          |__   like a "stop" sign
          |          |_/
           \________/
              |  |  wrist
"""

FLEX_ART = r"""
     hand stays on the table; first curl and stretch all fingers and the thumb
      ___________________          ___________
     /                   \___     /           \_
    |_________________________|  |_____________)  )   <-> a few times
    =========== table ==========  ====== table =====

     then (past the bar's mark) spread them apart and together, seen from above
         _  _  _  _                 \  \ | /  /
        | || || || |                 \  \|/  /
        |          |  __    <->       |      |   __
         \         |_/ /               \      \_/ /   thumb out
          \__________/                  \________/
"""


@dataclass(frozen=True)
class WizardPose:
    """One pose of the script: ``name``, ``title``, ``instruction`` (one or two sentences),
    ``art`` (an ASCII drawing), ``segment`` (the take's :class:`PoseSegment` name for the
    estimators: ``flat``, ``vertical``, ``flex`` or ``face_<k>``), ``up_in_hand`` (where gravity's
    "up" lies in H in this pose for a right hand, None: not checked here), ``fingers_move``
    (True for ``flex``: only the hand module must be still while collecting),
    ``spread_after`` (True for ``flex``: the take goes on for ``collect_s["spread"]`` s
    after the pose's own seconds and a changeover, the ``spread`` segment),
    ``shake_before`` (True for ``flat``: the motion between the movement and the stillness
    is the rigid-hand shake of :mod:`calibration.leverarm`, checked by the gate)."""

    name: str
    title: str
    instruction: str
    art: str
    segment: str = ""
    up_in_hand: tuple[float, float, float] | None = None
    fingers_move: bool = False
    shake_before: bool = False
    spread_after: bool = False

    def __post_init__(self) -> None:
        if not self.segment:
            object.__setattr__(self, "segment", self.name)


SCRIPT: tuple[WizardPose, ...] = (
    WizardPose(
        "flat",
        "Flat hand",
        "Lift your hand and, fingers straight and together, turn and shake it briskly for "
        "three seconds (twist the forearm, bend the wrist). Then lay it flat on the table, "
        "palm down, thumb alongside the index finger. Hold still.",
        FLAT_ART,
        shake_before=True,
    ),
    WizardPose(
        "vertical",
        "Thumb up",
        "Turn the hand about its long axis so the thumb points up and the palm faces "
        "sideways, fingers straight and together. Hold still.",
        VERTICAL_ART,
    ),
    WizardPose(
        "palm_up",
        "Palm up",
        "Keep turning the same way: palm up, the back of the hand on the table, fingers "
        "straight and together. Hold still.",
        PALM_UP_ART,
        "face_3",
        (0.0, 0.0, -1.0),
    ),
    WizardPose(
        "thumb_down",
        "Thumb down",
        "Keep turning the same way: thumb down, palm sideways, fingers straight and "
        "together. Hold still.",
        THUMB_DOWN_ART,
        "face_4",
        (0.0, -1.0, 0.0),
    ),
    WizardPose(
        "fingers_up",
        "Fingers up",
        "Raise the hand: fingers straight up and together, palm facing forward, like a "
        "stop sign. Hold still.",
        FINGERS_UP_ART,
        "face_5",
        (1.0, 0.0, 0.0),
    ),
    WizardPose(
        "flex",
        "Flex the fingers",
        "Lay the hand flat on the table again and keep it there. When asked, curl and stretch "
        "all fingers and the thumb together, slowly, a few times, without spreading them; "
        "when the bar passes its mark, keep them straight and spread them apart and "
        "together (thumb out, middle finger side to side) until the bar is full.",
        FLEX_ART,
        fingers_move=True,
        spread_after=True,
    ),
)
POSE_NAMES = tuple(p.name for p in SCRIPT)
#: The still poses whose takes are also the accelerometer fit's orientations (``face_<k>``).
FACE_POSES = ("flat", "vertical", "palm_up", "thumb_down", "fingers_up")
_BY_NAME = {p.name: p for p in SCRIPT}


def gate(
    pose: str,
    take: PoseSegment,
    accepted: dict[str, PoseSegment],
    side: str,
    shake: PoseSegment | None = None,
    spread: PoseSegment | None = None,
) -> list[Quality]:
    """The qualities a take of ``pose`` must pass (all), given the takes already ``accepted``
    (pose name -> segment). ``flat``: still for >= 1 s, a plausible gyro bias; ``vertical``:
    still, and gravity moved >= 45 deg from the flat pose in the thumb-up sense (a skipped
    pose fails); ``palm_up``, ``thumb_down``, ``fingers_up``: still, and gravity within
    :data:`MAX_POSE_DEG` of where the pose puts it in H (through the hand module's mount
    from flat and vertical); ``flex``: every finger module's yaw (enough flexion about one
    axis, the hand resting) and the side check of the vertical pose, and with ``spread``
    (its second segment) the spread's (:func:`calibration.spread.estimate_spread_arms`:
    the thumb and enough fingers spread, straight). ``shake``: the
    rigid-hand shake before a ``shake_before`` pose (``flat``): enough rotation in several
    directions, the hand rigid (:func:`calibration.leverarm.estimate_leverarms`)."""
    spec = _BY_NAME.get(pose)
    if spec is not None and spec.shake_before:
        qs = gate_shake(take, shake)
        return [estimate_gyro_bias(take, DEFAULT_STILL).quality, *qs]
    if pose == "flat":
        return [estimate_gyro_bias(take, DEFAULT_STILL).quality]
    flat = accepted.get("flat")
    if flat is None:
        return [Quality(pose, False, {}, "the flat pose must come first")]
    bias = estimate_gyro_bias(flat, DEFAULT_STILL).bias
    vertical = accepted.get("vertical")
    if pose == "flex":
        mounts, _ = estimate_mounts(flat, vertical, take, side, None, bias, DEFAULT_MOUNT)
        qs = [m.quality for m in mounts[1:]] + ([mounts[0].quality] if vertical else [])
        if spread is not None and all(q.passed for q in qs):
            q_mounts = np.array([m.q_segment_sensor for m in mounts])
            qs.append(estimate_spread_arms(spread, bias, None, q_mounts).quality)
        return qs
    win, still = require_still(take, DEFAULT_STILL)
    if not still.passed:
        return [still]
    if pose == "vertical":
        mounts, _ = estimate_mounts(flat, take, None, side, None, bias, DEFAULT_MOUNT)
        return [still, mounts[0].quality]
    spec = _BY_NAME.get(pose)
    if spec is None or spec.up_in_hand is None or vertical is None:
        return [
            Quality(
                pose,
                False,
                {},
                f"pose {pose!r} cannot be checked (not in the script, "
                f"or the vertical pose is missing)",
            )
        ]
    mounts, _ = estimate_mounts(flat, vertical, None, side, None, bias, DEFAULT_MOUNT)
    up_s = take.accel[win.slice, 0].mean(0)
    up_h = rotations.rotate(mounts[0].q_segment_sensor, up_s / np.linalg.norm(up_s))
    want = np.array(spec.up_in_hand) * (np.array([1.0, -1.0, 1.0]) if side == "left" else 1.0)
    off = float(np.degrees(np.arccos(np.clip(up_h @ want, -1.0, 1.0))))
    ok = off <= MAX_POSE_DEG
    reason = ""
    if not ok:
        reason = (
            f"gravity is {off:.0f} deg from where the {spec.title.lower()} pose puts it; "
            f"{spec.instruction}"
        )
    return [still, Quality(f"{pose}.pose", ok, {"off_deg": off}, reason)]


def gate_shake(still: PoseSegment, shake: PoseSegment | None) -> list[Quality]:
    """The shake's check: its lever arms (gyro bias from the still take that follows it) must
    be observable and the hand rigid; a missing shake fails."""
    if shake is None:
        return [
            Quality(
                "leverarm",
                False,
                {},
                "no shake before the flat pose: lift the hand, turn and shake it briskly for "
                "three seconds with the fingers straight, then lay it flat",
            )
        ]
    bias = estimate_gyro_bias(still, DEFAULT_STILL).bias
    if not np.all(np.isfinite(bias)):
        bias = None
    return [estimate_leverarms(shake, bias).quality]


#: Which pose to redo for a failed estimate of the whole session (``estimate_profile``).
_REDO_FOR = {
    "gyro_bias": "flat",
    "flat.still": "flat",
    "vertical.still": "vertical",
    "mount[0]": "vertical",
    "flex": "flex",
    "spread": "flex",
    "leverarm": "flat",
    "face_3.still": "palm_up",
    "face_4.still": "thumb_down",
    "face_5.still": "fingers_up",
}


def pose_to_redo(quality_name: str) -> str:
    """The pose whose redo can fix a failed quality of :func:`calibration.estimate_profile`
    (``mount[1]``..``mount[5]``: flex; an accelerometer fit, which cannot tell which of its
    five poses was off: palm_up, the first turned one)."""
    if quality_name in _REDO_FOR:
        return _REDO_FOR[quality_name]
    if quality_name.startswith("mount["):
        return "flex"
    return "palm_up" if quality_name.startswith(("accel", "face")) else "flat"
