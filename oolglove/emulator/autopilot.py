"""The emulator's autopilot: a simulated person who performs the calibration wizard's poses.

``Autopilot(seed, side)`` is a `MotionSource` (``sample(t_s) -> (accel, gyro)``, (6, 3)
each, m/s^2 and rad/s in each sensor frame) for `oolglove.emulator.core.DeviceCore`
(``oolglove emulate --autopilot``, ``sim://right?motion=autopilot``). It has:

* a **true profile drawn at random** from ``seed`` (:func:`draw_true_profile`): the hand
  scaled as a whole by U(0.90, 1.10) and each bone by U(0.95, 1.05) on top (so every bone is
  within +-15.5 % of the average adult's), MCP positions moved by N(0, 2 mm), the sensors'
  positions by N(0, 2 mm); every mount rotated off the nominal one by an angle U(0, 20 deg)
  about a random axis; gyro biases U(-3, 3) deg/s per axis; accel biases, scale and
  cross-axis errors and white noise as in the IMU preset (``imu``, default ``bmi270``,
  `oolglove.sim.imu`). Biases are constant (a calibration lasts a minute). The joint
  coupling is the tracker's prior (the hand "follows the model" there).
* **the pose script** (:func:`script`): the documented sequence of docs/calibration.md,
  flat, thumb up (vertical), palm up, thumb down, fingers up, flex (the curls, then the
  fingers and the thumb spread apart and together: :data:`SPREAD_AMP`), with human-like reaction
  times and move durations drawn from ``seed``, each pose held long enough for the wizard's
  timings (``fast`` for the tests' ``--fast`` wizard). The autopilot never hears from the
  wizard: like a person following the printed instructions it performs the script from
  when the device starts streaming (a pause in sampling of more than 0.5 s restarts it); the
  wizard finds its way by detecting movement and stillness in the data (a real glove has no
  other channel). Faults (``faults``) script a person who gets a pose wrong once and then
  redoes it, as the wizard asks: ``wobble:POSE`` sways during the first take of a still
  pose; ``skip:POSE`` holds the previous pose instead (the hand does not turn), then does it
  properly; ``noshake:flat`` lays the hand flat without the shake first, then redoes it.
  Before the flat pose (each time) the person lifts the hand, turns and shakes it for
  :data:`SHAKE_S` s with the fingers straight and together (the lever-arm take of
  :mod:`calibration.leverarm`; the wizard's ``flat`` instruction).

The **sensor calibration** procedure (``Autopilot(..., procedure="sensors")``,
:func:`sensor_script`; ``oolglove emulate --autopilot --autopilot-procedure sensors``): the
person holds the hand rigid, fingers straight and together, and turns it through the
:data:`SENSOR_FACE_UPS` faces of ``oolglove calibrate-sensors`` (`calibration.sensorcal`),
one smooth move between consecutive faces, each held long enough for that procedure's
timings (:data:`SENSOR_TIMINGS`). Its faults (``faults``): ``wobble:face_K`` sways during
the first take of face K, then holds it again; ``repeat:face_K`` (K >= 2) first holds face
K-1 again (lifting the hand a little and putting it back), then turns to face K.

Frames: q_WH(t) = Rz(heading) * q_rel(t), with q_rel the script's hand orientation relative
to the flat pose; the wrist stays put.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from oolglove import rotations
from oolglove.hand.names import FINGERS
from oolglove.profile import CalibrationProfile, HandGeometry
from oolglove.sim.imu import ImuErrorModel, imu_spec
from oolglove.sim.smooth import ramp_in, smoothstep

DEG = np.pi / 180.0
MAX_MOUNT_DEG = 20.0
MAX_GYRO_BIAS_DPS = 3.0
HAND_SCALE = (0.90, 1.10)
BONE_SCALE = (0.95, 1.05)
#: The wizard's still window and collection times (s), normal and fast (the autopilot's
#: script holds each pose long enough for them; calibration.poses holds the same numbers,
#: tests/test_autopilot.py checks they agree).
WIZARD_TIMINGS = {
    "normal": (0.5, {"flat": 3.0, "vertical": 2.5, "palm_up": 2.0, "thumb_down": 2.0,
                     "fingers_up": 2.0, "flex": 6.0, "spread": 4.0}),
    "fast": (0.3, {"flat": 1.6, "vertical": 1.4, "palm_up": 1.25, "thumb_down": 1.25,
                   "fingers_up": 1.25, "flex": 2.5, "spread": 2.5}),
}  # fmt: skip
#: The changeover (s) between the flex take's curls and its spread (calibration.poses).
SPREAD_LEAD_S = 0.5
#: The spread (end of the flex take): peak drives (rad; `oolglove.sim.motion.DRIVE_NAMES`):
#: thumb out, index, ring and little abducted, the middle finger side to side; and the
#: frequency (Hz, normal and fast).
SPREAD_AMP = np.array([0.6, 0.0, 0.0, 0.3, 0.0, 0.12, 0.0, 0.2, 0.0, 0.35])
SPREAD_HZ = {"normal": 0.8, "fast": 1.2}
FAULT_KINDS = ("wobble", "skip", "noshake")
#: The procedures the autopilot performs: the person's wizard, the glove's sensor calibration.
PROCEDURES = ("person", "sensors")
#: The sensor calibration's still window and collection per face (s), normal and fast
#: (calibration.sensorcal holds the same numbers; tests check they agree).
SENSOR_TIMINGS = {"normal": (0.5, 1.5), "fast": (0.3, 1.25)}
SENSOR_FAULT_KINDS = ("wobble", "repeat")
#: The hand axis (in H) pointing up in each face of the sensor calibration, in its order:
#: each axis up and down, then six diagonals (calibration.simsession.FACE_UPS).
SENSOR_FACE_UPS = np.array(
    [[0, 0, 1], [0, 0, -1], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [1, 1, 0],
     [1, -1, 0], [1, 0, 1], [-1, 0, 1], [0, 1, 1], [0, 1, -1]],
    float,
)  # fmt: skip
SENSOR_FACE_UPS /= np.linalg.norm(SENSOR_FACE_UPS, axis=1, keepdims=True)
SENSOR_FACES = tuple(f"face_{k + 1}" for k in range(len(SENSOR_FACE_UPS)))
#: Seconds of the rigid-hand shake before the flat pose (normal, fast): the lever arms.
SHAKE_S = {"normal": 3.0, "fast": 1.5}
#: The shake: per hand axis (x: pronation, y: wrist flexion, z: deviation) amplitude (rad)
#: and frequency (Hz); three incommensurate frequencies turn the hand in every direction.
SHAKE_AMP = (0.6, 0.4, 0.25)
SHAKE_HZ = (2.1, 2.9, 3.7)
POSES = ("flat", "vertical", "palm_up", "thumb_down", "fingers_up", "flex")
#: A pause in sampling longer than this (s) restarts the script (the stream started).
RESTART_GAP_S = 0.5
#: The ratio of hand breadth to the index-little MCP centre span (calibration.geometry).
BREADTH_OVER_SPAN = 0.086 / 0.060


def parse_faults(text: str | None, procedure: str = "person") -> tuple[tuple[str, str], ...]:
    """``"wobble:flat,skip:vertical"`` -> ((kind, pose), ...) (``procedure`` "sensors":
    ``"wobble:face_3,repeat:face_5"``); ValueError naming the bad one."""
    if procedure not in PROCEDURES:
        raise ValueError(f"autopilot procedure: expected one of {', '.join(PROCEDURES)}, "
                         f"got {procedure!r}")  # fmt: skip
    out = []
    for item in (text or "").split(","):
        item = item.strip()
        if not item:
            continue
        kind, _, pose = item.partition(":")
        if procedure == "sensors":
            if kind not in SENSOR_FAULT_KINDS or pose not in SENSOR_FACES:
                raise ValueError(
                    f"autopilot fault {item!r}: expected KIND:FACE with KIND one of "
                    f"{', '.join(SENSOR_FAULT_KINDS)} and FACE face_1..face_{len(SENSOR_FACES)}"
                )
            if kind == "repeat" and pose == "face_1":
                raise ValueError("autopilot fault 'repeat:face_1': no face before the first")
            out.append((kind, pose))
            continue
        if kind not in FAULT_KINDS or pose not in POSES:
            raise ValueError(
                f"autopilot fault {item!r}: expected KIND:POSE with KIND one of "
                f"{', '.join(FAULT_KINDS)} and POSE one of {', '.join(POSES)}"
            )
        if kind == "wobble" and pose == "flex":
            raise ValueError("autopilot fault 'wobble:flex': flex is not a still pose")
        if kind == "skip" and pose == "flat":
            raise ValueError("autopilot fault 'skip:flat': the first pose cannot be skipped")
        if kind == "noshake" and pose != "flat":
            raise ValueError(f"autopilot fault {item!r}: only the flat pose has a shake")
        out.append((kind, pose))
    return tuple(out)


@dataclass(frozen=True)
class Step:
    """One step of the script: the hand's orientation ``q_rel`` (wxyz, relative to flat) at
    the end of a ``move_s`` s move, then held ``hold_s`` s; ``flex`` (start, duration) s
    into the hold; ``sway`` (start, rad) into the hold: a sway of that amplitude to the end;
    ``spread`` (start, duration) s into the hold: the fingers, straight, spread apart and
    together; ``take`` the pose the wizard is meant to be collecting (None: rest, a redo's
    lift); ``shake``: the hand is turned and shaken (rigid, fingers straight) during the
    hold."""

    name: str
    q_rel: np.ndarray
    move_s: float
    hold_s: float
    flex: tuple[float, float] | None = None
    sway: tuple[float, float] | None = None
    spread: tuple[float, float] | None = None
    take: str | None = None
    shake: bool = False


def _rot(axis, deg: float) -> np.ndarray:
    return rotations.from_axis_angle(np.array(axis, float), np.radians(deg))


def script(side: str = "right", timing: str = "normal", faults=(), seed: int = 0) -> list[Step]:
    """The autopilot's pose script (see the module docstring)."""
    still_s, collect = WIZARD_TIMINGS[timing]
    rng = np.random.default_rng([int(seed), 77])
    fast = timing == "fast"

    def react() -> float:  # a person's reaction time before moving, s
        return float(rng.uniform(0.1, 0.25) if fast else rng.uniform(0.4, 0.9))

    def move() -> float:
        return float(rng.uniform(0.4, 0.55) if fast else rng.uniform(0.8, 1.2))

    def hold(pose: str) -> float:  # stillness window + collection + a margin
        return still_s + collect[pose] + (0.3 if fast else 1.0)

    flat = rotations.IDENTITY.copy()
    roll = 90.0 if side == "right" else -90.0  # thumb up: about the hand's long axis
    targets = {
        "flat": flat,
        "vertical": _rot([1, 0, 0], roll),
        "palm_up": _rot([1, 0, 0], 2 * roll),
        "thumb_down": _rot([1, 0, 0], 3 * roll),
        "fingers_up": _rot([0, 1, 0], -90.0),  # H's +x (the fingers) up
        "flex": flat,
    }
    lifted = _rot([0, 1, 0], -25.0)  # wrist extended: the hand lifted off the table
    rest = rotations.multiply(_rot([0, 1, 0], -30.0), _rot([1, 0, 0], 10.0))
    wrong = {pose: kind for kind, pose in faults}
    steps = [Step("rest", rest, 0.0, float(rng.uniform(0.3, 0.5) if fast else rng.uniform(1, 2)))]
    shaken = rotations.multiply(lifted, _rot([1, 0, 0], -roll / 3))

    def shake() -> Step:  # lift the hand, turn and shake it (then it is laid flat)
        return Step("shake", shaken, move(), SHAKE_S[timing], shake=True)

    for pose in POSES:
        target = targets[pose]
        previous = steps[-1].q_rel
        if pose == "flat" and wrong.get(pose) == "noshake":
            steps.append(Step(pose, target, move(), hold(pose), take=pose))  # no shake: redo
            steps.append(Step("redo-lift", rotations.multiply(target, lifted), move(), 0.05))
        if pose == "flat":
            steps.append(shake())
        if wrong.get(pose) == "wobble":
            h = hold(pose)
            steps.append(Step(pose, target, move(), h, sway=(still_s + 0.4, 0.05), take=pose))
            steps.append(Step("redo-lift", rotations.multiply(target, lifted), move(), 0.05))
            if pose == "flat":
                steps.append(shake())
        elif wrong.get(pose) == "skip":
            # the person does not turn: lifts the hand a little and holds the previous pose
            steps.append(Step("skip-lift", rotations.multiply(previous, lifted), move(), 0.1))
            steps.append(Step(pose, previous, move(), hold(pose), take=pose))
        if pose == "flex":  # curls within the take's own seconds, then the spread
            # the curls start just after the take does and go on to its mark: the flex fit
            # takes the starting flexion from the first still samples, and curls that stop
            # well inside the take biased its first bones by 2-4 mm
            own, sp = collect["flex"], collect["spread"]
            h = still_s + own + SPREAD_LEAD_S + sp + (0.8 if fast else 2.0)
            flex = (still_s + 0.25, own)
            spread = (still_s + own + 0.35, SPREAD_LEAD_S + sp - 0.1)
            steps.append(Step(pose, target, move(), h, flex=flex, spread=spread, take=pose))
        else:
            steps.append(Step(pose, target, move(), hold(pose), take=pose))
        steps[-1] = replace(steps[-1], hold_s=steps[-1].hold_s + react())
    steps.append(Step("done", flat, 0.0, 1e9))
    return steps


def sensor_script(
    side: str = "right", timing: str = "normal", faults=(), seed: int = 0
) -> list[Step]:
    """The sensor calibration's script (see the module docstring): from a rest pose, the
    rigid hand turned to each of :data:`SENSOR_FACE_UPS` (q_rel takes that hand axis to
    world up) by one smooth move and held for the procedure's still window and collection
    plus a margin and a reaction time (s). ``side`` does not change the faces (they are
    hand axes in H); the instructions name them per side."""
    still_s, collect = SENSOR_TIMINGS[timing]
    rng = np.random.default_rng([int(seed), 81])
    fast = timing == "fast"

    def react() -> float:
        return float(rng.uniform(0.05, 0.15) if fast else rng.uniform(0.4, 0.9))

    def move() -> float:  # a half turn in 0.5 s peaks near 1000 deg/s (the gyro's 2000)
        return float(rng.uniform(0.5, 0.65) if fast else rng.uniform(1.0, 1.5))

    hold = still_s + collect + (0.15 if fast else 1.0)
    z = np.array([0.0, 0.0, 1.0])
    targets = [rotations.from_two_vectors(u, z) for u in SENSOR_FACE_UPS]
    wrong = {pose: kind for kind, pose in faults}
    rest = rotations.multiply(_rot([0, 1, 0], -30.0), _rot([1, 0, 0], 10.0))
    lifted = _rot([0, 1, 0], -25.0)
    steps = [Step("rest", rest, 0.0, float(rng.uniform(0.3, 0.5) if fast else rng.uniform(1, 2)))]
    for k, (name, target) in enumerate(zip(SENSOR_FACES, targets, strict=True)):
        kind = wrong.get(name)
        if kind == "repeat":  # the previous face again (lifted and put back), then this one
            before = targets[k - 1]
            steps.append(Step("repeat-lift", rotations.multiply(before, lifted), move(), 0.05))
            steps.append(Step(name, before, move(), hold + react(), take=name))
        elif kind == "wobble":  # sways during the take, then lifts and holds it again
            steps.append(Step(name, target, move(), hold, sway=(still_s + 0.4, 0.05), take=name))
            steps.append(Step("redo-lift", rotations.multiply(target, lifted), move(), 0.05))
        steps.append(Step(name, target, move(), hold + react(), take=name))
    steps.append(Step("done", targets[-1], 0.0, 1e9))
    return steps


class _Timeline:
    def __init__(self, steps: list[Step]) -> None:
        self.steps = steps
        self.move_start = []
        t = 0.0
        for s in steps:
            self.move_start.append(t)
            t += s.move_s + s.hold_s
        self.move_start = np.array(self.move_start)
        self.hold_start = self.move_start + np.array([s.move_s for s in steps])
        self.duration = float(self.hold_start[-1])

    def index(self, t: np.ndarray) -> np.ndarray:
        return np.clip(
            np.searchsorted(self.move_start, t, side="right") - 1, 0, len(self.steps) - 1
        )


class _ScriptedHand:
    """The simulator's HandMotion stand-in: the script's orientations, wrist fixed."""

    def __init__(self, line: _Timeline, yaw0: float, p0: np.ndarray) -> None:
        self.line, self.yaw0, self.p0 = line, yaw0, p0
        self.q = np.array([s.q_rel for s in line.steps])

    def orientation(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, float)
        L = self.line
        k = L.index(t)
        kp = np.maximum(k - 1, 0)
        move = np.array([s.move_s for s in L.steps])[k]
        u = np.where(move > 0, smoothstep((t - L.move_start[k]) / np.maximum(move, 1e-9)), 1.0)
        qa, qb = self.q[kp], self.q[k]
        d = rotations.to_rotvec(rotations.multiply(rotations.conjugate(qa), qb))
        q = rotations.multiply(qa, rotations.from_rotvec(d * u[..., None]))
        for j, s in enumerate(L.steps):
            if s.shake:
                a, b = L.hold_start[j], L.hold_start[j] + s.hold_s
                env = ramp_in(t, a, 0.3) * (1 - ramp_in(t, b - 0.3, 0.3))
                for k, (amp, hz) in enumerate(zip(SHAKE_AMP, SHAKE_HZ, strict=True)):
                    axis = np.eye(3)[k]
                    ang = amp * env * np.sin(2 * np.pi * hz * (t - a))
                    q = rotations.multiply(q, rotations.from_axis_angle(axis, ang))
            if s.sway is None:
                continue
            a = L.hold_start[j] + s.sway[0]
            b = L.hold_start[j] + s.hold_s
            env = ramp_in(t, a, 0.15) * (1 - ramp_in(t, b - 0.3, 0.3))
            ang = s.sway[1] * env * np.sin(2 * np.pi * 1.5 * (t - a))
            q = rotations.multiply(q, rotations.from_axis_angle(np.array([0.6, 0.0, 0.8]), ang))
        qz = rotations.from_axis_angle(np.array([0.0, 0.0, 1.0]), np.full(t.shape, self.yaw0))
        return rotations.multiply(qz, q)

    def position(self, t: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self.p0, (*np.shape(t), 3)).copy()


class _ScriptedFingers:
    """The simulator's FingerMotion stand-in: zero except the flex steps' curls and spreads."""

    #: Peak curls (rad) of the ten drives: thumb CMC curl, fingers' MCP+PIP curls.
    AMP = np.array([0.0, 0.9, 1.8, 0, 1.8, 0, 1.8, 0, 1.8, 0])

    def __init__(self, line: _Timeline, hz: float, spread_hz: float = 0.8) -> None:
        self.windows = [
            (line.hold_start[j] + s.flex[0], s.flex[1]) for j, s in enumerate(line.steps) if s.flex
        ]
        self.spreads = [(line.hold_start[j] + s.spread[0], s.spread[1])
                        for j, s in enumerate(line.steps) if s.spread]  # fmt: skip
        self.hz, self.spread_hz = hz, spread_hz

    def coupling_offsets(self, t: np.ndarray) -> None:
        return None

    def __call__(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, float)
        out = np.zeros((*t.shape, 10))
        for a, dur in self.windows:
            env = ramp_in(t, a, 0.3) * (1 - ramp_in(t, a + dur - 0.3, 0.3))
            wave = 0.5 * (1 - np.cos(2 * np.pi * self.hz * (t - a)))
            out += self.AMP * (env * wave)[..., None]
        for a, dur in self.spreads:
            env = ramp_in(t, a, 0.3) * (1 - ramp_in(t, a + dur - 0.3, 0.3))
            ph = 2 * np.pi * self.spread_hz * (t - a)
            wave = np.repeat((0.5 * (1 - np.cos(ph)))[..., None], 10, -1)
            wave[..., 5] = np.sin(ph)  # the middle finger to either side
            out += SPREAD_AMP * (env[..., None] * wave)
        return out


def draw_true_profile(
    seed: int = 0, side: str = "right", imu: str = "bmi270", rate_hz: float = 200.0
):
    """(true profile, gyro matrices (6, 3, 3), accel matrices (6, 3, 3)) of a random person
    and glove (the distribution of the module docstring). The profile carries the true
    geometry, mounts, sensor positions, biases (rad/s, m/s^2) and sensitivity matrices."""
    rng = np.random.default_rng([int(seed), 78])
    nominal = CalibrationProfile.default("right")
    g = nominal.geometry
    s = float(rng.uniform(*HAND_SCALE))
    mcp = {}
    for f in FINGERS:
        d = rng.normal(0.0, 0.002, 3)
        if f == "middle":
            d[1:] = 0.0
        mcp[f] = tuple(np.array(g.mcp_positions[f]) * s + d)
    cmc = tuple(np.array(g.thumb_cmc) * s + rng.normal(0.0, 0.002, 3))
    bones = {
        c: tuple(np.array(v) * s * rng.uniform(*BONE_SCALE, 3)) for c, v in g.bone_lengths.items()
    }
    geom = HandGeometry(mcp, cmc, bones)
    if side == "left":
        geom = geom.mirrored()
    base = CalibrationProfile.default(side)
    errors = ImuErrorModel(imu_spec(imu), rate_hz, np.random.default_rng([int(seed), 79]))
    imus = []
    for i, m in enumerate(base.imus):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        err = rotations.from_rotvec(axis * rng.uniform(0.0, MAX_MOUNT_DEG) * DEG)
        q = rotations.normalize(rotations.multiply(np.array(m.q_segment_sensor), err))
        pos = base.sensor_position(i) + rng.normal(0.0, 0.002, 3)
        bg = rng.uniform(-MAX_GYRO_BIAS_DPS, MAX_GYRO_BIAS_DPS, 3) * DEG
        ma, mg = errors.accel_matrix[i], errors.gyro_matrix[i]
        imus.append(
            replace(
                m,
                q_segment_sensor=tuple(q),
                position=tuple(pos),
                gyro_bias=tuple(bg),
                accel_bias=tuple(errors.accel_bias0[i]),
                accel_scale=tuple(np.diag(ma)),
                accel_matrix=tuple(map(tuple, ma)),
                gyro_matrix=tuple(map(tuple, mg)),
            )
        )
    return replace(base, geometry=geom, imus=tuple(imus), subject=f"autopilot-{seed}")


def measurements_mm(profile: CalibrationProfile) -> tuple[float, float]:
    """The ruler measurements of a hand (mm): hand length (middle MCP x plus the middle
    finger's bones) and breadth (index-little MCP centre span times 0.086 / 0.060, the ratio
    calibration.geometry assumes)."""
    g = profile.geometry
    length = g.mcp_positions["middle"][0] + sum(g.bone_lengths["middle"])
    span = abs(g.mcp_positions["index"][1] - g.mcp_positions["little"][1])
    return float(length * 1e3), float(span * BREADTH_OVER_SPAN * 1e3)


def palm_length_mm(profile: CalibrationProfile) -> float:
    """The palm length of a hand (mm): the middle MCP's x, wrist to the middle finger's
    knuckle (what ``HandMeasurements.palm_length`` means)."""
    return float(profile.geometry.mcp_positions["middle"][0] * 1e3)


def finger_lengths_mm(profile: CalibrationProfile) -> dict[str, float]:
    """Each chain's knuckle-to-tip length (mm): the sum of its three bones (what
    ``HandMeasurements.finger_lengths`` means)."""
    return {c: float(sum(b) * 1e3) for c, b in profile.geometry.bone_lengths.items()}


class Autopilot:
    """A simulated person doing the wizard's poses (see the module docstring).

    ``sample(t_s)`` -> (accel (6, 3) m/s^2, gyro (6, 3) rad/s) in each sensor frame, with
    the true profile's sensor errors and white noise. The script's clock starts at the first
    call after a pause of more than :data:`RESTART_GAP_S` (the device's warm-up samples at
    power-up come before the stream starts), i.e. when the device starts streaming.
    ``true_profile`` (drawn from ``seed`` unless given: a benchmark may put a recorded hand's
    geometry in it); ``procedure`` "person" (the wizard's poses, :func:`script`) or
    "sensors" (the sensor calibration's faces, :func:`sensor_script`); ``steps`` (the
    script); ``measurements_mm()``."""

    def __init__(
        self,
        seed: int = 0,
        side: str = "right",
        rate_hz: float = 200.0,
        imu: str = "bmi270",
        timing: str = "normal",
        faults=(),
        true_profile: CalibrationProfile | None = None,
        procedure: str = "person",
    ) -> None:
        from oolglove.sim.simulator import Simulator

        if procedure not in PROCEDURES:
            raise ValueError(
                f"autopilot procedure: expected one of {', '.join(PROCEDURES)}, got {procedure!r}"
            )
        if timing not in WIZARD_TIMINGS:
            raise ValueError(f"autopilot timing: expected normal or fast, got {timing!r}")
        if side not in ("right", "left"):
            raise ValueError(f"side must be 'right' or 'left', not {side!r}")
        self.seed, self.side, self.rate_hz = int(seed), side, float(rate_hz)
        self.faults = tuple(faults)
        if true_profile is None:
            true_profile = draw_true_profile(seed, side, imu, rate_hz)
        elif true_profile.side != side or any(
            m.accel_matrix is None or m.gyro_matrix is None for m in true_profile.imus
        ):
            raise ValueError("true_profile: a profile of this side with full sensitivity matrices")
        self.true_profile = true_profile
        self.procedure = procedure
        if procedure == "sensors":
            self.steps = sensor_script(side, timing, self.faults, seed)
        else:
            self.steps = script(side, timing, self.faults, seed)
        self.timeline = _Timeline(self.steps)
        bare = replace(
            self.true_profile,
            imus=tuple(
                replace(
                    m,
                    gyro_bias=(0.0, 0.0, 0.0),
                    accel_bias=(0.0, 0.0, 0.0),
                    accel_scale=(1.0, 1.0, 1.0),
                    accel_matrix=None,
                    gyro_matrix=None,
                )
                for m in self.true_profile.imus
            ),
        )
        sim = Simulator("still", rate_hz, bare, imu, "follow_model", seed, "none", 1.5, 0.0)
        sim.glove.hand = _ScriptedHand(self.timeline, sim.glove.hand.yaw0, sim.glove.hand.P0)
        sim.glove.fingers = _ScriptedFingers(
            self.timeline, 1.0 if timing == "fast" else 0.5, SPREAD_HZ[timing]
        )
        self._truth = sim.motion_source()
        p = self.true_profile
        self._ma = np.array([m.accel_matrix for m in p.imus])
        self._mg = np.array([m.gyro_matrix for m in p.imus])
        self._ba = np.array([m.accel_bias for m in p.imus])
        self._bg = np.array([m.gyro_bias for m in p.imus])
        self._noise = imu_spec(imu).noise_sd(rate_hz)
        self._rng = np.random.default_rng([int(seed), 80])
        self._t0 = 0.0
        self._t_prev: float | None = None

    @property
    def duration_s(self) -> float:
        """Seconds from the first sample to the end of the script (then the hand rests)."""
        return self.timeline.duration

    def measurements_mm(self) -> tuple[float, float]:
        return measurements_mm(self.true_profile)

    def palm_length_mm(self) -> float:
        return palm_length_mm(self.true_profile)

    def truth(self, t: np.ndarray):
        """The simulator's Truth at script times t (N,) s (keypoints, q_WH, ...)."""
        return self._truth.truth(t)

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        t_s = float(t_s)
        if self._t_prev is None or not 0.0 <= t_s - self._t_prev <= RESTART_GAP_S:
            self._t0 = t_s  # the device (re)started streaming: the person starts the script
        self._t_prev = t_s
        a, g = self._truth.sample(t_s - self._t0)
        na, ng = self._noise
        a = np.einsum("mij,mj->mi", self._ma, a) + self._ba + self._rng.normal(0, na, a.shape)
        g = np.einsum("mij,mj->mi", self._mg, g) + self._bg + self._rng.normal(0, ng, g.shape)
        return a, g
