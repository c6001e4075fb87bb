"""Simulated calibration sessions with a known true profile (for tests and benchmarks).

:func:`simulate_session` scripts the poses of :data:`calibration.session.POSES` on the
project's simulator (:class:`oolglove.sim.Simulator`): the true hand, mounts and sensor
errors are the simulator's (``SimResult.true_profile``); only the motion is replaced by a
small schedule of whole-hand orientations and finger flexion defined here. Each pose is
held for a while and the hand moves between poses in ``move_s`` seconds along a smooth
(C-infinity) path, so the IMUs see a physical motion. Faults for tests: ``wobble`` makes the
hand sway during a pose that should be still; leave a pose out of the session with ``skip``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from calibration.session import CalibrationSession, HandMeasurements, PoseSegment
from oolglove import rotations
from oolglove.emulator.autopilot import SHAKE_AMP, SHAKE_HZ
from oolglove.profile import CalibrationProfile
from oolglove.sim.simulator import SimResult, Simulator
from oolglove.sim.smooth import ramp_in, smoothstep

#: Gravity directions (in H) of the twelve six-face poses: each axis up and down, then six
#: between two axes (they make the cross-axis terms observable).
FACE_UPS = np.array(
    [
        [0, 0, 1],
        [0, 0, -1],
        [1, 0, 0],
        [-1, 0, 0],
        [0, 1, 0],
        [0, -1, 0],
        [1, 1, 0],
        [1, -1, 0],
        [1, 0, 1],
        [-1, 0, 1],
        [0, 1, 1],
        [0, 1, -1],
    ],
    float,
)
FACE_UPS /= np.linalg.norm(FACE_UPS, axis=1, keepdims=True)
#: Flexion amplitudes of the ``flex`` pose (rad, the simulator's drives): finger curls
#: (MCP + PIP) and the thumb's curl (CMC flexion + MCP); no abduction.
FLEX_CURL, THUMB_CURL, FLEX_HZ = 1.8, 0.9, 0.5
#: The ``spread`` pose (`calibration.spread`): peak drives (rad) of the thumb and finger
#: abductions (the middle finger side to side), as the autopilot's, and the frequency (Hz).
SPREAD_AMP = np.array([0.6, 0.0, 0.0, 0.3, 0.0, 0.12, 0.0, 0.2, 0.0, 0.35])
SPREAD_HZ = 0.8


@dataclass(frozen=True)
class PoseStep:
    """One step of the schedule: pose ``name``, hand orientation relative to the flat pose
    (``q_rel`` wxyz, q_WH = Rz(heading) * q_rel), ``hold_s`` seconds, ``flex`` fingers,
    ``shake``: the rigid hand turned and shaken about that orientation during the hold (the
    autopilot's shake, :data:`oolglove.emulator.autopilot.SHAKE_AMP`), ``spread``: the
    fingers, straight, spread apart and together (:data:`SPREAD_AMP`)."""

    name: str
    q_rel: np.ndarray
    hold_s: float
    flex: bool = False
    shake: bool = False
    spread: bool = False


def default_schedule(
    side: str = "right",
    faces: bool = True,
    flat_s: float = 3.0,
    vertical_s: float = 2.5,
    flex_s: float = 6.0,
    face_s: float = 1.5,
    shake_s: float = 0.0,
    spread_s: float = 0.0,
) -> list[PoseStep]:
    """(with ``shake_s`` > 0: a ``shake`` of that many seconds, the hand lifted,) flat,
    vertical (thumb up), flex (hand flat), (with ``spread_s`` > 0: a ``spread`` of that many
    seconds,) then the twelve faces."""
    ident = np.array([1.0, 0.0, 0.0, 0.0])
    roll = np.pi / 2 if side == "right" else -np.pi / 2
    lifted = rotations.from_axis_angle(np.array([0.0, 1.0, 0.0]), np.radians(-25.0))
    steps = [PoseStep("shake", lifted, shake_s, shake=True)] if shake_s > 0 else []
    steps += [
        PoseStep("flat", ident, flat_s),
        PoseStep("vertical", rotations.from_axis_angle(np.array([1.0, 0, 0]), roll), vertical_s),
        PoseStep("flex", ident, flex_s, flex=True),
    ]
    if spread_s > 0:
        steps.append(PoseStep("spread", ident, spread_s, spread=True))
    if faces:
        z = np.array([0.0, 0.0, 1.0])
        steps += [
            PoseStep(f"face_{k + 1}", rotations.from_two_vectors(u, z), face_s)
            for k, u in enumerate(FACE_UPS)
        ]
    return steps


class _Schedule:
    def __init__(self, steps: Sequence[PoseStep], move_s: float) -> None:
        self.steps, self.move_s = list(steps), float(move_s)
        starts, t = [], 0.0
        for s in self.steps:
            starts.append(t)
            t += s.hold_s + move_s
        self.starts = np.array(starts)
        self.duration = t - move_s

    def window(self, k: int) -> tuple[float, float]:
        return float(self.starts[k]), float(self.starts[k] + self.steps[k].hold_s)


class _ScriptedHand:
    """HandMotion stand-in: the schedule's orientations, wrist fixed, plus ``wobble``."""

    def __init__(self, sched: _Schedule, yaw0: float, p0: np.ndarray, wobble: dict) -> None:
        self.s, self.yaw0, self.p0, self.wobble = sched, yaw0, p0, wobble
        self.q = np.array([st.q_rel for st in sched.steps])

    def orientation(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, float)
        k = np.clip(np.searchsorted(self.s.starts, t, side="right") - 1, 0, len(self.q) - 1)
        hold = np.array([st.hold_s for st in self.s.steps])[k]
        u = smoothstep((t - self.s.starts[k] - hold) / self.s.move_s)
        k1 = np.minimum(k + 1, len(self.q) - 1)
        qa, qb = self.q[k], self.q[k1]
        d = rotations.to_rotvec(rotations.multiply(rotations.conjugate(qa), qb))
        q = rotations.multiply(qa, rotations.from_rotvec(d * u[..., None]))
        for j, st in enumerate(self.s.steps):
            if not st.shake:
                continue
            a, b = self.s.window(j)
            env = ramp_in(t, a, 0.3) * (1 - ramp_in(t, b - 0.3, 0.3))
            for k, (amp, hz) in enumerate(zip(SHAKE_AMP, SHAKE_HZ, strict=True)):
                ang = amp * env * np.sin(2 * np.pi * hz * (t - a))
                q = rotations.multiply(q, rotations.from_axis_angle(np.eye(3)[k], ang))
        for name, amp in self.wobble.items():
            j = [st.name for st in self.s.steps].index(name)
            a, b = self.s.window(j)
            env = ramp_in(t, a, 0.3) * (1 - ramp_in(t, b - 0.3, 0.3))
            ang = amp * env * np.sin(2 * np.pi * 0.7 * (t - a))
            q = rotations.multiply(q, rotations.from_axis_angle(np.array([0.6, 0.0, 0.8]), ang))
        qz = rotations.from_axis_angle(np.array([0.0, 0.0, 1.0]), np.full(t.shape, self.yaw0))
        return rotations.multiply(qz, q)

    def position(self, t: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self.p0, (*np.shape(t), 3)).copy()


class _ScriptedFingers:
    """FingerMotion stand-in: all drives zero except the flex steps' flexion and the spread
    steps' abductions."""

    def __init__(self, sched: _Schedule) -> None:
        self.windows = [sched.window(k) for k, st in enumerate(sched.steps) if st.flex]
        self.spreads = [sched.window(k) for k, st in enumerate(sched.steps) if st.spread]
        self.amp = np.array(
            [0.0, THUMB_CURL, FLEX_CURL, 0, FLEX_CURL, 0, FLEX_CURL, 0, FLEX_CURL, 0]
        )

    def coupling_offsets(self, t: np.ndarray) -> None:
        return None

    def __call__(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, float)
        out = np.zeros((*t.shape, 10))
        for a, b in self.windows:
            env = ramp_in(t, a, 0.5) * (1 - ramp_in(t, b - 0.5, 0.5))
            out += self.amp * (env * 0.5 * (1 - np.cos(2 * np.pi * FLEX_HZ * (t - a))))[..., None]
        for a, b in self.spreads:
            env = ramp_in(t, a, 0.3) * (1 - ramp_in(t, b - 0.3, 0.3))
            ph = 2 * np.pi * SPREAD_HZ * (t - a)
            wave = np.repeat((0.5 * (1 - np.cos(ph)))[..., None], 10, -1)
            wave[..., 5] = np.sin(ph)  # the middle finger to either side
            out += SPREAD_AMP * (env[..., None] * wave)
        return out


#: Seconds of each still pose at either end of a simulated turn segment (the wizard's turns
#: begin with the previous take's last 0.5 s and end after 0.5 s of stillness).
TURN_END_S = 0.5
_MOVING = ("shake", "flex", "spread")


def _turn_segments(steps, sched: _Schedule, res: SimResult, skip) -> list[PoseSegment]:
    """The turns between consecutive still poses (see :func:`simulate_session`)."""
    out = []
    for k in range(len(steps) - 1):
        a, b = steps[k], steps[k + 1]
        if {a.name, b.name} & set(skip) or a.name in _MOVING or b.name in _MOVING:
            continue
        if rotations.angle_between(a.q_rel, b.q_rel) < np.radians(1.0):
            continue
        t0 = max(sched.window(k)[0], sched.window(k)[1] - 0.1 - TURN_END_S)
        t1 = min(sched.window(k + 1)[1], sched.window(k + 1)[0] + 0.1 + TURN_END_S)
        sel = (res.t >= t0) & (res.t < t1)
        name = f"turn_{len(out) + 1}"
        out.append(PoseSegment(name, res.t[sel], res.accel[sel], res.gyro[sel]))
    return out


def measurements_of(profile: CalibrationProfile, noise_m: float = 0.0, seed: int = 0):
    """The ruler measurements of a (true) hand, with N(0, ``noise_m``) reading errors: hand
    length (middle MCP x plus the middle finger's bones) and breadth (the MCP centre span
    index-little over the skeleton's 0.060 / 0.086 ratio, see calibration.geometry)."""
    from calibration.geometry import REFERENCE_BREADTH

    g = profile.geometry
    rng = np.random.default_rng([seed, 91])
    length = g.mcp_positions["middle"][0] + sum(g.bone_lengths["middle"])
    span = abs(g.mcp_positions["index"][1] - g.mcp_positions["little"][1])
    breadth = span * REFERENCE_BREADTH / 0.060
    e = rng.normal(0.0, noise_m, 2)
    return HandMeasurements(float(length + e[0]), float(breadth + e[1]))


def simulate_session(
    seed: int = 0,
    side: str = "right",
    imu: str = "bmi270",
    realism: str = "realistic",
    mount_error_deg: float | None = 10.0,
    faces: bool = True,
    rate_hz: float = 200.0,
    move_s: float = 1.0,
    wobble: dict[str, float] | None = None,
    skip: Sequence[str] = (),
    schedule: Sequence[PoseStep] | None = None,
    measurement_noise_m: float = 0.002,
    shake_s: float = 0.0,
    spread_s: float = 0.0,
    turns: bool = True,
) -> tuple[CalibrationSession, SimResult]:
    """A simulated calibration session (poses of :func:`default_schedule`) and the
    simulator's whole result (``.true_profile`` is the truth). ``wobble``: pose name ->
    sway amplitude (rad) during a pose meant to be still; ``skip``: pose names left out;
    ``shake_s``: seconds of a rigid-hand shake first (the lever arms), 0 for none;
    ``spread_s``: seconds of a spread after the flex (`calibration.spread`), 0 for none;
    ``turns``: also the turns between consecutive still poses (flat, vertical, the faces;
    not those into or out of a shake, flex or spread, nor zero turns), ``turn_1``,
    ``turn_2``, ... after every pose segment (for :mod:`calibration.turns`): each from its
    pose's last :data:`TURN_END_S` s through the next pose's first :data:`TURN_END_S` s."""
    steps = (list(schedule) if schedule is not None
             else default_schedule(side, faces, shake_s=shake_s, spread_s=spread_s))  # fmt: skip
    sched = _Schedule(steps, move_s)
    sim = Simulator(
        "still",
        rate_hz,
        CalibrationProfile.default(side),
        imu,
        realism,
        seed,
        "none",
        1.5,
        mount_error_deg,
    )
    sim.glove.hand = _ScriptedHand(sched, sim.glove.hand.yaw0, sim.glove.hand.P0, wobble or {})
    sim.glove.fingers = _ScriptedFingers(sched)
    res = sim.run(sched.duration + 0.5)
    segs = []
    for k, st in enumerate(steps):
        if st.name in skip:
            continue
        a, b = sched.window(k)
        sel = (res.t >= a + 0.1) & (res.t < b - 0.1)
        segs.append(PoseSegment(st.name, res.t[sel], res.accel[sel], res.gyro[sel]))
    if turns:
        segs += _turn_segments(steps, sched, res, skip)
    meas = measurements_of(res.true_profile, measurement_noise_m, seed)
    return CalibrationSession(segs, side, meas), res
