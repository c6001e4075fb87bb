"""Calibration benchmark: the wizard (`calibration.wizard`) against the emulator's autopilot
over random true profiles, and the tracker with the estimated profile against the true one.

    .venv/bin/python tools/bench_calibration.py              # 20 profiles, all scenarios
    .venv/bin/python tools/bench_calibration.py --n 3 --duration 5 --no-realmotion

For each seed the autopilot (`oolglove.emulator.autopilot`) draws a true profile (the hand
scaled by U(0.9, 1.1) and each bone by U(0.95, 1.05), MCPs moved ~2 mm; mounts off nominal by
U(0, 20) deg about a random axis; gyro biases U(-3, 3) deg/s; accel bias, scale and
cross-axis errors and noise of the BMI270 preset) and performs the wizard's pose script
(normal timings, as for a person); the wizard is fed in-process, sample by sample, exactly
as `oolglove calibrate` feeds it (the pty end-to-end run is tests/test_calibrate_cli.py), and
estimates the profile from the person's measurements (hand length and breadth, read with
N(0, 2 mm) errors). Printed per seed and summarised:

* ``pass``: the wizard finished with a profile; ``takes``: takes it needed (6 = none redone);
* ``wizard_s``: the procedure's length (stream time from the first sample to the profile;
  live, samples arrive in real time, so this is the wall time a person spends), and
  ``cpu_s``: the wizard's processing time for the whole session (it must stay far below);
* ``mount_deg``: mount rotation error, worst of the six modules; ``gyro_dps``: gyro bias
  error, worst axis; ``bone_mm``: bone length error, rms over the 15 bones; ``bone_f_mm``:
  the same with the five finger lengths measured too (``--finger-length``, 2 mm errors).

Then the tracker's mean keypoint RMS (mm) with the estimated profile and with the true
profile on the same true hand: on the simulator's scenarios (``--presets``, ``--duration``
s each, realistic coupling variation, free whole-hand motion) and on the real-motion
benchmark (recorded hand motion from ../shared/data/handmotion through
`oolglove.sim.recorded`, the recording's fitted hand as the true geometry, the drawn mounts
and sensors), and the ratio estimated / true. Columns: ``estimated`` the wizard's profile
(the shake's lever arms, the flex take's accelerations and its spread), ``measured`` the
same session's geometry from the ruler measurements alone, ``no-spr`` the same session
without its spread (`calibration.spread`), ``est+tg`` the estimated sensors and mounts on
the true geometry (what the geometry estimate costs), ``true-mx`` the true profile without
its sensitivity matrices, ``est+sc`` the session re-estimated with the glove's sensor
calibration (`calibration.sensorcal`: the autopilot holds the same true glove in twelve
orientations first; ``sctg.r`` its sensors and mounts on the true geometry), each with its
ratio to ``true``. The first table's ``mcp_mm`` and ``sensor_mm`` are the MCP + thumb CMC
and the sensor position rms errors (3-D), ``m_*`` the same for the measured-only geometry,
``sc_s`` the sensor calibration's stream time, ``sc_mount`` and ``sc_mcp_mm`` the mount and
base errors of the profile estimated with it.

``--decompose``: on the simulator scenarios, the ratio with one group of the estimated
profile's quantities set to the truth (`GROUPS`, :func:`with_truth`): what each costs; on
real motion the same for the profile estimated with the glove's sensor calibration.
``--geometry-sensitivity``: the true profile with only its bases (MCPs, thumb CMC) off by
N(0, 0.25 .. 2 mm) per axis: what the 10 % target asks of the geometry (:func:`with_base_error`).
``--closure``: the closure experiment (`calibration.closure`): the estimated profile updated
by a simulated take in which the true hand touches the thumb tip to each fingertip it can
reach (a person's own joint split, 2 mm contact offsets; and an ideal variant without
either), with the tracker's joint angles during the holds.
"""

from __future__ import annotations

import argparse
import glob
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from calibration import HandMeasurements, estimate_profile
from calibration.closure import CLOSURE_FINGERS, fit_closure
from calibration.poses import TIMINGS
from calibration.sensorcal import TIMINGS as SENSOR_TIMINGS
from calibration.sensorcal import SensorWizard
from calibration.wizard import Wizard
from oolglove import CalibrationProfile, HandTracker, rotations
from oolglove.emulator.autopilot import Autopilot, draw_true_profile, finger_lengths_mm
from oolglove.hand.kinematics import HandKinematics
from oolglove.hand.names import CHAINS, FINGERS, MODULE_NAMES
from oolglove.profile import HandGeometry
from oolglove.sim.physics import GloveKinematics
from oolglove.sim.simulator import Simulator
from oolglove.sim.smooth import ramp_in
from oolglove.solver.split import SplitParams
from oolglove.tracker import TrackerParams

DEG = np.pi / 180.0
DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "handmotion"
RATE = 200.0


def profile_errors(est: CalibrationProfile, true: CalibrationProfile) -> dict[str, float]:
    """Worst mount error (deg), worst gyro bias error (deg/s), accel bias (mg) and scale (%)
    errors, bone length rms error (mm), MCP + thumb CMC position rms error (mm, 3-D) and
    sensor position rms error (mm, 3-D, the six modules on their segments)."""
    pairs = list(zip(est.imus, true.imus, strict=True))
    per = [np.degrees(rotations.angle_between(np.array(e.q_segment_sensor),
                                              np.array(t.q_segment_sensor)))
           for e, t in pairs]  # fmt: skip
    mount = max(per)
    gyro = max(np.abs(np.subtract(e.gyro_bias, t.gyro_bias)).max() for e, t in pairs) / DEG
    abias = max(np.abs(np.subtract(e.accel_bias, t.accel_bias)).max() for e, t in pairs)
    scale = max(np.abs(np.subtract(e.accel_scale, t.accel_scale)).max() for e, t in pairs)
    bones = np.array(
        [
            np.subtract(est.geometry.bone_lengths[c], true.geometry.bone_lengths[c])
            for c in true.geometry.bone_lengths
        ]
    )
    mcp = [np.subtract(est.geometry.mcp_positions[f], true.geometry.mcp_positions[f])
           for f in true.geometry.mcp_positions]  # fmt: skip
    mcp.append(np.subtract(est.geometry.thumb_cmc, true.geometry.thumb_cmc))
    sens = [est.sensor_position(i) - true.sensor_position(i) for i in range(len(true.imus))]
    return {
        "mcp_mm": float(np.sqrt(np.mean(np.square(mcp)) * 3) * 1000.0),
        "sensor_mm": float(np.sqrt(np.mean(np.square(sens)) * 3) * 1000.0),
        "mount_deg": float(mount),
        "mount_module": float(int(np.argmax(per))),
        "gyro_dps": float(gyro),
        "accel_mg": float(abias / 9.80665 * 1000.0),
        "scale_pct": float(scale * 100.0),
        "bone_mm": float(np.sqrt(np.mean(bones**2)) * 1000.0),
    }


def run_wizard(
    seed: int,
    true: CalibrationProfile | None = None,
    noise_mm: float = 2.0,
    timing="normal",
    palm_noise_mm: float | None = 3.0,
):
    """(WizardResult, autopilot, stream seconds, cpu seconds) of one session; the person
    measures hand length and breadth (N(0, ``noise_mm``) reading errors) and, unless
    ``palm_noise_mm`` is None, the palm length (N(0, ``palm_noise_mm``): its end, the
    knuckle over the joint centre, is less crisp than a fingertip)."""
    side = true.side if true else "right"
    pilot = Autopilot(seed, side, RATE, timing=timing, true_profile=true)
    length, breadth = pilot.measurements_mm()
    e = np.random.default_rng([seed, 91]).normal(0.0, noise_mm, 2)
    palm = None
    if palm_noise_mm is not None:
        e_palm = np.random.default_rng([seed, 95]).normal(0.0, palm_noise_mm)
        palm = (pilot.palm_length_mm() + e_palm) / 1e3
    meas = HandMeasurements((length + e[0]) / 1e3, (breadth + e[1]) / 1e3, palm_length=palm)
    wz = Wizard(pilot.side, meas, TIMINGS[timing])
    cpu = 0.0
    k = 0
    while not wz.finished and k < 130 * RATE:
        t = k / RATE
        a, g = pilot.sample(t)
        c0 = time.process_time()
        wz.feed(t, a, g)
        cpu += time.process_time() - c0
        k += 1
    return wz.result, pilot, k / RATE, cpu


def run_sensor_calibration(seed: int, true: CalibrationProfile, timing="normal"):
    """(sensor-calibration profile or None, stream seconds) of the glove's own procedure
    (`calibration.sensorcal`, `oolglove calibrate-sensors`): the autopilot holds the same
    true glove still in twelve orientations, fed to the SensorWizard sample by sample."""
    pilot = Autopilot(seed + 7919, true.side, RATE, timing=timing, true_profile=true,
                      procedure="sensors")  # fmt: skip
    wz = SensorWizard(true.side, SENSOR_TIMINGS[timing])
    k = 0
    while not wz.finished and k < 200 * RATE:
        a, g = pilot.sample(k / RATE)
        wz.feed(k / RATE, a, g)
        k += 1
    return (wz.result.profile if wz.result else None), k / RATE


def with_sensor_calibration(res, sensors: CalibrationProfile | None):
    """The same session re-estimated with the glove's sensor calibration
    (``estimate_profile(..., sensors=)``: its matrices kept, the biases fitted), or None."""
    if sensors is None:
        return None
    profile, _ = estimate_profile(res.session, accel_bias_only=True, sensors=sensors)
    return profile


def measured_only(res) -> CalibrationProfile | None:
    """The same session re-estimated without its lever arms (the geometry from the ruler
    measurements alone, the baseline)."""
    profile, _ = estimate_profile(res.session, accel_bias_only=True, leverarm=False)
    return profile


def no_spread(res) -> CalibrationProfile | None:
    """The same session re-estimated without its spread (the flex take's second part,
    `calibration.spread`): what the spread brings, on the same tracker and session."""
    segs = [seg for seg in res.session.segments if seg.name != "spread"]
    profile, _ = estimate_profile(replace(res.session, segments=segs), accel_bias_only=True)
    return profile


def with_finger_lengths(res, true: CalibrationProfile, seed: int, noise_mm: float = 2.0):
    """The same session re-estimated with the five finger lengths measured too (N(0, 2 mm)
    reading errors): the profile, or None."""
    rng = np.random.default_rng([seed, 92])
    fingers = {c: (v + rng.normal(0.0, noise_mm)) / 1e3 for c, v in finger_lengths_mm(true).items()}
    m = replace(res.session.measurements, finger_lengths=fingers)
    profile, _ = estimate_profile(replace(res.session, measurements=m), accel_bias_only=True)
    return profile


def _bare(p: CalibrationProfile) -> CalibrationProfile:
    return replace(p, imus=tuple(
        replace(m, gyro_bias=(0.0, 0.0, 0.0), accel_bias=(0.0, 0.0, 0.0),
                accel_scale=(1.0, 1.0, 1.0), accel_matrix=None, gyro_matrix=None)
        for m in p.imus))  # fmt: skip


def _with_true_sensors(sim: Simulator, true: CalibrationProfile) -> None:
    """The simulator's sensor errors set to the true profile's (turn-on values; the
    simulator adds noise and the bias random walk)."""
    e = sim.errors
    e.accel_matrix = np.array([m.accel_matrix for m in true.imus])
    e.gyro_matrix = np.array([m.gyro_matrix for m in true.imus])
    e.accel_bias0 = np.array([m.accel_bias for m in true.imus])
    e.gyro_bias0 = np.array([m.gyro_bias for m in true.imus])
    e._ba, e._bg = e.accel_bias0.copy(), e.gyro_bias0.copy()


def simulated_session(true: CalibrationProfile, preset: str, duration: float, seed: int):
    """A tracker session of ``preset`` on the true hand: its geometry, mounts and sensors,
    the realistic coupling variation."""
    sim = Simulator(preset, RATE, _bare(true), "bmi270", "realistic", seed, None, 1.5, 0.0)
    sim.true_hand.profile = _bare(true)  # the drawn hand exactly (realistic: coupling only)
    sim.glove = GloveKinematics(sim.glove.fingers, sim.glove.hand, sim.true_hand)
    _with_true_sensors(sim, true)
    return sim.run(duration)


def recorded_session(true: CalibrationProfile, fit, seed: int, duration: float | None):
    from oolglove.sim.recorded import RecordedMotion

    motion = RecordedMotion(fit)
    sim = Simulator(rate_hz=RATE, profile=_bare(true), seed=seed, recording=motion,
                    hand_motion="free", mount_error_deg=0.0)  # fmt: skip
    _with_true_sensors(sim, true)
    span = motion.recording_span_s[1]
    return sim.run(min(span, duration) if duration else span)


def keypoint_rms(profile: CalibrationProfile, r, t0: float = 1.5) -> float:
    """Mean keypoint RMS (mm) after the flat start."""
    kp = HandTracker(profile).process(r.t, r.accel, r.gyro)
    keep = r.t >= t0
    err = np.linalg.norm(kp[keep] - r.keypoints[keep], axis=-1)
    return float(np.sqrt((err**2).mean(0)).mean() * 1000.0)


#: The decomposition's variants (``--decompose``): the estimated profile with one group of
#: quantities set to the truth.
GROUPS = ("finger_bones", "first_bones", "mcp", "mcp_x_shift", "lateral", "thumb_cmc", "thumb",
          "sensors", "mounts", "sensor_matrices", "geometry", "geometry_sensors",
          "geometry_but_x_shift", "all")  # fmt: skip
#: The sensitivity fields of a module that the wizard does not estimate in full (its five
#: still faces give a bias and one common accel scale; no gyro scale or cross-axis terms).
_MATRIX_FIELDS = ("accel_bias", "accel_scale", "accel_matrix", "gyro_matrix")


def _imus_from(est: CalibrationProfile, true: CalibrationProfile, fields) -> tuple:
    return tuple(replace(e, **{f: getattr(t, f) for f in fields})
                 for e, t in zip(est.imus, true.imus, strict=True))  # fmt: skip


def without_matrices(p: CalibrationProfile) -> CalibrationProfile:
    """``p`` without its full sensitivity matrices (accel: bias and per-axis scale kept; gyro:
    none): the true profile as far as the wizard's scope could know it."""
    return replace(p, imus=tuple(replace(m, accel_matrix=None, gyro_matrix=None)
                                 for m in p.imus))  # fmt: skip


def with_truth(est: CalibrationProfile, true: CalibrationProfile, group: str) -> CalibrationProfile:
    """``est`` with one group of quantities set to the truth: ``finger_bones`` the four
    fingers' bones, ``first_bones`` every chain's first bone (the split filter's lever),
    ``mcp`` the four finger MCPs, ``mcp_x_shift`` every base (MCPs and thumb
    CMC) moved along x by the finger MCPs' mean x error (the hand module's position along the
    hand, which only the ruler's hand length pins), ``lateral`` the y (across the hand) of
    every MCP and the thumb CMC, ``thumb_cmc`` the thumb CMC, ``thumb`` the thumb CMC and
    bones, ``sensors`` the sensor positions, ``mounts`` the mount rotations,
    ``sensor_matrices`` the accelerometers' bias, scale and cross-axis matrix and the
    gyroscopes' matrix (scale and cross-axis), ``geometry`` all bases and bones,
    ``geometry_sensors`` those and the sensor positions, ``geometry_but_x_shift`` the true
    geometry moved along x by the estimate's ``mcp_x_shift`` (what is left when all but the
    hand length is right), ``all`` every group together and the gyro biases (the true
    profile: ratio 1, a check that the groups cover the profile)."""
    if group == "all":
        p = with_truth(with_truth(est, true, "geometry_sensors"), true, "mounts")
        p = with_truth(p, true, "sensor_matrices")
        return replace(p, imus=_imus_from(p, true, ("gyro_bias",)))
    if group == "sensor_matrices":
        return replace(est, imus=_imus_from(est, true, _MATRIX_FIELDS))
    if group == "geometry_sensors":
        return with_truth(with_truth(est, true, "geometry"), true, "sensors")
    if group == "geometry_but_x_shift":
        shifted = with_truth(est, true, "mcp_x_shift").geometry
        dx = shifted.mcp_positions["middle"][0] - est.geometry.mcp_positions["middle"][0]
        gt = true.geometry
        move = lambda v: tuple(np.add(v, [-dx, 0.0, 0.0]))  # noqa: E731
        geom = HandGeometry({f: move(gt.mcp_positions[f]) for f in FINGERS}, move(gt.thumb_cmc),
                            dict(gt.bone_lengths))  # fmt: skip
        return replace(est, geometry=geom)
    ge, gt = est.geometry, true.geometry
    mcp = {f: np.array(ge.mcp_positions[f]) for f in FINGERS}
    cmc, bones, imus = np.array(ge.thumb_cmc), dict(ge.bone_lengths), est.imus
    if group in ("finger_bones", "geometry"):
        bones.update({c: gt.bone_lengths[c] for c in CHAINS[1:]})
    if group == "first_bones":
        bones = {c: (gt.bone_lengths[c][0], *bones[c][1:]) for c in CHAINS}
    if group in ("mcp", "geometry"):
        mcp = {f: np.array(gt.mcp_positions[f]) for f in FINGERS}
    if group == "mcp_x_shift":
        dx = np.mean([gt.mcp_positions[f][0] - mcp[f][0] for f in FINGERS])
        shift = np.array([dx, 0.0, 0.0])
        mcp = {f: v + shift for f, v in mcp.items()}
        cmc = cmc + shift
    if group == "lateral":
        for f in FINGERS:
            mcp[f][1] = gt.mcp_positions[f][1]
        cmc[1] = gt.thumb_cmc[1]
    if group == "thumb_cmc":
        cmc = np.array(gt.thumb_cmc)
    if group in ("thumb", "geometry"):
        cmc, bones["thumb"] = np.array(gt.thumb_cmc), gt.bone_lengths["thumb"]
    if group == "sensors":
        imus = _imus_from(est, true, ("position",))
    if group == "mounts":
        imus = _imus_from(est, true, ("q_segment_sensor",))
    if group not in GROUPS:
        raise ValueError(f"group: expected one of {GROUPS}, got {group!r}")
    geom = HandGeometry({f: tuple(v) for f, v in mcp.items()}, tuple(cmc), bones)
    return replace(est, geometry=geom, imus=imus)


# ----------------------------------------------------------------- the closure experiment
#: Drive indices (curl, abduction) of each finger (`oolglove.sim.motion.DRIVE_NAMES`).
_PAIR = {"index": (2, 3), "middle": (4, 5), "ring": (6, 7), "little": (8, 9)}
_TIP = {"thumb": 4, "index": 8, "middle": 12, "ring": 16, "little": 20}
#: The closure IK's drive bounds (thumb abduction, thumb curl, finger curl, finger
#: abduction), rad: the joint limits' reach, wider than the presets' safe ranges.
_IK_LO = np.array([-0.25, -0.3, -0.1, -0.5])
_IK_HI = np.array([1.05, 2.0, 3.4, 0.7])


class ClosureFingers:
    """Finger drives of a closure session: flat for ``t0`` s (the tracker's start), then each
    key pose in turn (move ``move`` s, hold ``hold`` s, back, rest); a person's own constant
    departure from the coupling (``offsets`` (2, 5), `FingerMotion.coupling_offsets`)."""

    def __init__(self, keys, offsets, t0=2.0, move=0.8, hold=1.5, rest=0.5) -> None:
        self.keys, self.off = keys, offsets
        self.t0, self.move, self.hold = t0, move, hold
        self.period = 2 * move + hold + rest

    def windows(self) -> list[tuple[float, float]]:
        return [(self.t0 + k * self.period + self.move, self.hold) for k in range(len(self.keys))]

    def coupling_offsets(self, t: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self.off, (*np.shape(t), 2, 5)).copy()

    def __call__(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, float)
        out = np.zeros((*t.shape, 10))
        for k, d in enumerate(self.keys):
            a = self.t0 + k * self.period
            env = ramp_in(t, a, self.move) * (1 - ramp_in(t, a + self.move + self.hold, self.move))
            out += env[..., None] * d
        return out


def closure_keys(true_hand, geometry, side, offsets, rng, contact_m, max_miss=0.001):
    """Drive keys of the closures the true hand can reach (thumb tip on a fingertip, off by a
    random contact offset N(0, contact_m) per axis): per finger the least-squares IK from
    three starts and two more with the finger's curl pinned 0.35 rad either side. Returns
    (keys, finger names, [(finger, miss m)] of every attempt); a key is kept when the IK
    reaches within ``max_miss``."""
    from scipy.optimize import least_squares

    kin = HandKinematics(geometry, side)
    keys, names, miss = [], [], []
    for f in CLOSURE_FINGERS:
        i, j = _PAIR[f]
        delta = rng.normal(0.0, contact_m, 3)

        def drives(z, curl=None, i=i, j=j):
            d = np.zeros(10)
            if curl is None:
                d[[0, 1, i, j]] = z
            else:
                d[[0, 1, j]], d[i] = z, curl
            return d

        def res(z, curl=None, f=f, delta=delta, drives=drives):
            kp = kin.fk(true_hand.joints(drives(z, curl), np.array(0.0), offsets)).keypoints
            return kp[_TIP["thumb"]] - kp[_TIP[f]] - delta

        best = min((least_squares(res, z0, bounds=(_IK_LO, _IK_HI))
                    for z0 in ([0.4, 0.8, 1.5, 0.0], [0.7, 1.2, 2.0, 0.0], [0.8, 1.4, 2.5, 0.1])),
                   key=lambda s: s.cost)  # fmt: skip
        sols = [(drives(best.x), float(np.linalg.norm(best.fun)))]
        k3 = [0, 1, 3]
        for dc in (-0.35, 0.35):
            c = float(np.clip(best.x[2] + dc, _IK_LO[2], _IK_HI[2]))
            sol = least_squares(lambda z, c=c, res=res: res(z, c), best.x[k3],
                                bounds=(_IK_LO[k3], _IK_HI[k3]))  # fmt: skip
            sols.append((drives(sol.x, c), float(np.linalg.norm(sol.fun))))
        for d, m in sols:
            miss.append((f, m))
            if m < max_miss:
                keys.append(d)
                names.append(f)
    return keys, names, miss


def closure_session(true: CalibrationProfile, seed: int, contact_m=0.002, split_sd=0.1):
    """A simulated closure take on the true hand (resting, heading fixed): (SimResult,
    [(finger, (hold start, hold s))], IK misses). ``split_sd``: the person's own constant
    MCP share and DIP ratio change per chain (the tracker assumes its prior)."""
    rng = np.random.default_rng([seed, 93])
    offsets = rng.normal(0.0, split_sd, (2, 5))
    sim = Simulator("still", RATE, _bare(true), "bmi270", "follow_model", seed, "none", 1.5, 0.0)
    sim.true_hand.profile = _bare(true)
    keys, names, miss = closure_keys(sim.true_hand, true.geometry, true.side, offsets, rng,
                                     contact_m)  # fmt: skip
    fingers = ClosureFingers(keys, offsets)
    sim.glove = GloveKinematics(fingers, sim.glove.hand, sim.true_hand)
    _with_true_sensors(sim, true)
    r = sim.run(fingers.t0 + len(keys) * fingers.period + 0.5)
    return r, list(zip(names, fingers.windows(), strict=True)), miss


def closure_profile(est: CalibrationProfile, r, windows):
    """The estimated profile updated by the closures (`calibration.closure.fit_closure`,
    the tracker's mean joint angles over the middle half of each hold) and its Quality."""
    q = HandTracker(est).process_states(r.t, r.accel, r.gyro)["joint_angles"]
    holds = [(f, q[(r.t >= a + 0.25 * h) & (r.t <= a + 0.75 * h)].mean(0)) for f, (a, h) in windows]
    fit = fit_closure(est.geometry, est.side, holds)
    return replace(est, geometry=fit.geometry), fit.quality


def _summary(rows: np.ndarray, width: int = 10) -> list[str]:
    out = []
    for name, f in (
        ("mean", np.mean),
        ("p95", lambda x, axis: np.percentile(x, 95, axis)),
        ("max", np.max),
    ):
        out.append(f"{name:>10} " + " ".join(f"{v:>{width}.3f}" for v in f(rows, axis=0)))
    return out


def _hybrid(est: CalibrationProfile, true: CalibrationProfile) -> CalibrationProfile:
    """The estimated sensors and mounts on the true geometry and sensor positions."""
    return replace(true, imus=tuple(replace(e, position=t.position)
                                    for e, t in zip(est.imus, true.imus, strict=True)))  # fmt: skip


def _tracker_row(est, meas, lever, true, r, sc=None) -> dict[str, float]:
    kt = keypoint_rms(true, r)
    ke, km, kh = keypoint_rms(est, r), keypoint_rms(meas, r), keypoint_rms(_hybrid(est, true), r)
    kl, kn = keypoint_rms(lever, r), keypoint_rms(without_matrices(true), r)
    ks = keypoint_rms(sc, r) if sc is not None else float("nan")
    kst = keypoint_rms(_hybrid(sc, true), r) if sc is not None else float("nan")
    return {"est": ke, "meas": km, "lever": kl, "true": kt, "tg": kh, "tnm": kn, "sc": ks,
            "r_est": ke / kt, "r_meas": km / kt, "r_lever": kl / kt, "r_tg": kh / kt,
            "r_tnm": ke / kn, "r_sc": ks / kt, "r_sctg": kst / kt}  # fmt: skip


_TRACKER_HEAD = (f"{'estimated':>9} {'measured':>9} {'no-spr':>7} {'true':>7} {'est+tg':>7} "
                 f"{'true-mx':>7} {'est+sc':>7} {'ratio':>7} {'meas.r':>7} {'nospr.r':>7} "
                 f"{'tg.r':>7} {'r.tmx':>7} {'sc.r':>7} {'sctg.r':>7}")  # fmt: skip


def _tracker_line(row: dict[str, float]) -> str:
    return (f"{row['est']:>9.2f} {row['meas']:>9.2f} {row['lever']:>7.2f} {row['true']:>7.2f} "
            f"{row['tg']:>7.2f} {row['tnm']:>7.2f} {row['sc']:>7.2f} {row['r_est']:>7.3f} "
            f"{row['r_meas']:>7.3f} {row['r_lever']:>7.3f} {row['r_tg']:>7.3f} "
            f"{row['r_tnm']:>7.3f} {row['r_sc']:>7.3f} {row['r_sctg']:>7.3f}")  # fmt: skip


def _ratio_summary(name: str, rows: list[dict[str, float]]) -> str:
    def stat(k: str) -> str:
        v = np.array([r[k] for r in rows])  # NaN: no sensor calibration for that seed
        return f"{np.nanmean(v):.3f} (max {np.nanmax(v):.3f})" if np.isfinite(v).any() else "-"

    return (f"{name}: mean ratio estimated / true {stat('r_est')}; measured-only geometry "
            f"{stat('r_meas')}; without the spread {stat('r_lever')}; est+tg / true "
            f"{stat('r_tg')}; estimated / true without its sensor matrices "
            f"{stat('r_tnm')}; with the glove's sensor calibration {stat('r_sc')}, and that on "
            f"the true geometry {stat('r_sctg')}")  # fmt: skip


#: ``--geometry-sensitivity``: sd (m, per axis) of the error put on every base (the four MCPs
#: and the thumb CMC) of the true profile, all else exact.
SENSITIVITY_SD = (0.25e-3, 0.5e-3, 1e-3, 2e-3)


def with_base_error(true: CalibrationProfile, sd: float, rng) -> CalibrationProfile:
    """The true profile with each MCP and the thumb CMC moved by N(0, ``sd``) m per axis (the
    middle MCP along x only: it defines H's x axis), everything else exact."""
    g = true.geometry

    def moved(p, along_x_only=False):
        d = rng.normal(0.0, sd, 3)
        if along_x_only:
            d[1:] = 0.0
        return tuple(np.add(p, d))

    geom = HandGeometry({f: moved(v, f == "middle") for f, v in g.mcp_positions.items()},
                        moved(g.thumb_cmc), dict(g.bone_lengths))  # fmt: skip
    return replace(true, geometry=geom)


def geometry_sensitivity(done, presets, duration: float) -> None:
    """What the 10 % target asks of the geometry: the ratio to the true profile when only its
    bases are off by N(0, sd) per axis (:data:`SENSITIVITY_SD`), sensors, mounts, bones and
    sensor positions exact; per seed and preset, and the means."""
    print(f"\ngeometry sensitivity: ratio to the true profile with only its bases (MCPs, "
          f"thumb CMC) off by N(0, sd) per axis ({duration:g} s sessions)")  # fmt: skip
    print(f"{'seed':>4} {'preset':>8} {'true mm':>8} "
          + " ".join(f"{f'{sd * 1e3:g} mm':>9}" for sd in SENSITIVITY_SD))  # fmt: skip
    acc = {p: [] for p in presets}
    for seed, _, _, _, true in done:
        for preset in presets:
            r = simulated_session(true, preset, duration, seed)
            kt = keypoint_rms(true, r)
            rng = np.random.default_rng([seed, 17])
            row = [keypoint_rms(with_base_error(true, sd, rng), r) / kt for sd in SENSITIVITY_SD]
            acc[preset].append(row)
            print(f"{seed:>4} {preset:>8} {kt:>8.2f} " + " ".join(f"{v:>9.3f}" for v in row))
    for preset in presets:
        m = np.mean(acc[preset], axis=0)
        print(f"mean {preset:>8} {'':>8} " + " ".join(f"{v:>9.3f}" for v in m))


def decompose(done, presets, duration: float) -> None:
    """The ratio estimated / true with each group of quantities set to the truth
    (:func:`with_truth`), per seed and preset, and the means."""
    print(f"\ndecomposition: ratio to the true profile with one group set to the truth "
          f"({duration:g} s sessions)")  # fmt: skip
    print(f"{'seed':>4} {'preset':>8} {'est':>6} " + " ".join(f"{g[:11]:>11}" for g in GROUPS))
    acc = {p: [] for p in presets}
    for seed, est, _, _, true in done:
        for preset in presets:
            r = simulated_session(true, preset, duration, seed)
            kt = keypoint_rms(true, r)
            row = [keypoint_rms(est, r) / kt]
            row += [keypoint_rms(with_truth(est, true, g), r) / kt for g in GROUPS]
            acc[preset].append(row)
            print(f"{seed:>4} {preset:>8} {row[0]:>6.3f} "
                  + " ".join(f"{v:>11.3f}" for v in row[1:]))  # fmt: skip
    for preset in presets:
        m = np.mean(acc[preset], axis=0)
        print(f"mean {preset:>8} {m[0]:>6.3f} " + " ".join(f"{v:>11.3f}" for v in m[1:]))


def closure_experiment(done, presets, duration: float) -> None:
    """Each estimated profile updated by a simulated closure take (:func:`closure_session`:
    a person's own split (sd 0.1) and a 2 mm contact offset; ``ideal``: neither), and the
    ratio on the simulator scenarios."""
    print(f"\nclosure experiment: thumb tip on each fingertip the true hand can reach; "
          f"ratio to the true profile ({duration:g} s sessions)")  # fmt: skip
    print(f"{'seed':>4} {'reached':>16} {'pass':>5} {'gap':>5} {'cmc':>5} {'cmc.cl':>6} "
          f"{'cmc.id':>6} " + " ".join(f"{p[:6] + x:>10}" for p in presets
                                        for x in ('.est', '.cl', '.id')))  # fmt: skip
    acc = []
    for seed, est, _, _, true in done:
        r, win, _ = closure_session(true, seed)
        p_cl, q_cl = closure_profile(est, r, win)
        r0, win0, _ = closure_session(true, seed, contact_m=0.0, split_sd=0.0)
        p_id, _ = closure_profile(est, r0, win0)
        cmc = [np.linalg.norm(np.subtract(p.geometry.thumb_cmc, true.geometry.thumb_cmc)) * 1e3
               for p in (est, p_cl, p_id)]  # fmt: skip
        row = []
        for preset in presets:
            rr = simulated_session(true, preset, duration, seed)
            kt = keypoint_rms(true, rr)
            row += [keypoint_rms(p, rr) / kt for p in (est, p_cl, p_id)]
        acc.append(row)
        reached = ",".join(sorted({f[0] + str(sum(1 for g, _ in win if g == f)) for f, _ in win}))
        gap = q_cl.figures.get("gap_prior_rms_mm", np.nan)
        print(f"{seed:>4} {reached:>16} {'yes' if q_cl.passed else 'no':>5} {gap:>5.1f} "
              f"{cmc[0]:>5.1f} {cmc[1]:>6.1f} {cmc[2]:>6.1f} "
              + " ".join(f"{v:>10.3f}" for v in row))  # fmt: skip
    m = np.mean(acc, axis=0)
    print(f"{'mean':>4} {'':>16} {'':>5} {'':>5} {'':>5} {'':>6} {'':>6} "
          + " ".join(f"{v:>10.3f}" for v in m))  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=20, help="random true profiles (seeds)")
    ap.add_argument("--presets", default="grasp,typing", help="simulator scenarios")
    ap.add_argument("--duration", type=float, default=20.0, help="s per simulated scenario")
    ap.add_argument("--no-realmotion", action="store_true", help="skip the recorded motion")
    ap.add_argument("--timing", choices=("normal", "fast"), default="normal",
                    help="wizard timings (fast: the tests' smoke run)")  # fmt: skip
    ap.add_argument("--real-duration", type=float, default=None,
                    help="s of each recording (default: all of it)")  # fmt: skip
    ap.add_argument("--decompose", action="store_true",
                    help="simulator scenarios: the ratio with each group of quantities set to "
                    "the truth (GROUPS)")  # fmt: skip
    ap.add_argument("--no-palm", action="store_true",
                    help="no palm length measured (hand length and breadth only)")  # fmt: skip
    ap.add_argument("--palm-noise", type=float, default=3.0,
                    help="palm length reading error sd, mm")  # fmt: skip
    ap.add_argument("--no-sensor-calibration", action="store_true",
                    help="skip the glove's sensor calibration (oolglove calibrate-sensors) and "
                    "the est+sc columns")  # fmt: skip
    ap.add_argument("--geometry-sensitivity", action="store_true",
                    help="simulator scenarios: the ratio of the true profile with only its "
                    "bases off by 0.25-2 mm (what the 10 %% target asks of the "
                    "geometry)")  # fmt: skip
    ap.add_argument("--closure", action="store_true",
                    help="the closure experiment: each estimated profile updated by simulated "
                    "thumb-to-fingertip closures (calibration.closure), on the simulator "
                    "scenarios")  # fmt: skip
    args = ap.parse_args()
    palm = None if args.no_palm else args.palm_noise
    split = TrackerParams().split or SplitParams()
    print(f"tracker: HandTracker(profile) with its default TrackerParams (split method "
          f"{split.method!r}); ruler errors 2 mm, palm length "
          f"{'not measured' if palm is None else f'{palm:g} mm'}")  # fmt: skip

    keys = ("wizard_s", "cpu_s", "mount_deg", "gyro_dps", "bone_mm", "mcp_mm", "sensor_mm",
            "m_bone_mm", "m_mcp_mm", "m_sens_mm", "bone_f_mm", "sc_s", "sc_mount",
            "sc_mcp_mm")  # fmt: skip
    print(f"the wizard against the autopilot: {args.n} random true profiles (mounts up to 20 deg "
          f"off, gyro bias up to 3 deg/s, bones +-15 %, BMI270); m_*: measured-only "
          f"geometry")  # fmt: skip
    print(f"{'seed':>4} {'pass':>5} {'takes':>5} " + " ".join(f"{k:>9}" for k in keys))
    rows, done, sensor_cal = [], [], {}
    for seed in range(args.n):
        res, pilot, stream_s, cpu = run_wizard(seed, timing=args.timing, palm_noise_mm=palm)
        if res.profile is None:
            print(f"{seed:>4} {'NO':>5} {len(res.takes):>5}  {res.status}: {res.reason}")
            continue
        true = pilot.true_profile
        e = profile_errors(res.profile, true)
        meas = measured_only(res)
        m = profile_errors(meas, true)
        fingers = with_finger_lengths(res, true, seed)
        e.update(wizard_s=stream_s, cpu_s=cpu, m_bone_mm=m["bone_mm"], m_mcp_mm=m["mcp_mm"],
                 m_sens_mm=m["sensor_mm"],
                 bone_f_mm=profile_errors(fingers, true)["bone_mm"])  # fmt: skip
        e["sc_s"] = e["sc_mount"] = e["sc_mcp_mm"] = float("nan")
        if not args.no_sensor_calibration:
            sensors, e["sc_s"] = run_sensor_calibration(seed, true, args.timing)
            sensor_cal[seed] = with_sensor_calibration(res, sensors)
            if sensor_cal[seed] is not None:
                sc_err = profile_errors(sensor_cal[seed], true)
                e["sc_mount"], e["sc_mcp_mm"] = sc_err["mount_deg"], sc_err["mcp_mm"]
        rows.append([e[k] for k in keys])
        done.append((seed, res.profile, meas, no_spread(res), true))
        worst = MODULE_NAMES[int(e["mount_module"])]
        print(f"{seed:>4} {'yes':>5} {len(res.takes):>5} "
              + " ".join(f"{e[k]:>9.3f}" for k in keys) + f"  worst mount: {worst}")  # fmt: skip
    print(f"{len(done)} of {args.n} sessions passed")
    if rows:
        for line in _summary(np.array(rows), 9):
            print(" " * 11 + line)

    presets = [p for p in args.presets.split(",") if p]
    if presets and done:
        print(f"\ntracker mean keypoint RMS (mm), simulator scenarios ({args.duration:g} s each)")
        print(f"{'seed':>4} {'preset':>8} " + _TRACKER_HEAD)
        per = {p: [] for p in presets}
        for seed, est, meas, lever, true in done:
            for preset in presets:
                r = simulated_session(true, preset, args.duration, seed)
                row = _tracker_row(est, meas, lever, true, r, sensor_cal.get(seed))
                per[preset].append(row)
                print(f"{seed:>4} {preset:>8} " + _tracker_line(row))
        for preset in presets:
            print(_ratio_summary(preset, per[preset]))
        if args.decompose:
            decompose(done, presets, args.duration)
        if args.geometry_sensitivity:
            geometry_sensitivity(done, presets, args.duration)
        if args.closure:
            closure_experiment(done, presets, args.duration)

    paths = sorted(glob.glob(str(DATA / "*.npz")))
    if not args.no_realmotion and paths:
        from oolglove.sim.recorded import load_recording

        fits = [load_recording(p) for p in paths]
        n = max(len(fits), min(args.n, 2 * len(fits)))
        print(f"\nreal-motion benchmark: {n} sessions (recordings x random mounts and sensors; "
              f"the true geometry is each recording's fitted hand)")  # fmt: skip
        print(f"{'seed':>4} {'recording':>24} {'pass':>5} {'mount':>6} {'mcp':>5} {'m.mcp':>5} "
              + _TRACKER_HEAD)  # fmt: skip
        real = []
        for seed in range(n):
            fit = fits[seed % len(fits)]
            true = replace(draw_true_profile(seed + 1000, "right"), geometry=fit.geometry)
            res, pilot, _, _ = run_wizard(seed + 1000, true, timing=args.timing,
                                          palm_noise_mm=palm)  # fmt: skip
            if res.profile is None:
                print(f"{seed:>4} {fit.name[:24]:>24} {'NO':>5}  {res.reason}")
                continue
            est, meas = res.profile, measured_only(res)
            e, m = profile_errors(est, true), profile_errors(meas, true)
            r = recorded_session(true, fit, seed, args.real_duration)
            sc = None
            if not args.no_sensor_calibration:
                sc = with_sensor_calibration(res, run_sensor_calibration(seed + 1000, true)[0])
            row = _tracker_row(est, meas, no_spread(res), true, r, sc)
            if args.decompose and sc is not None:  # what is left with the sensor calibration
                row["dec"] = [keypoint_rms(with_truth(sc, true, g), r) / row["true"]
                              for g in GROUPS]  # fmt: skip
            if args.geometry_sensitivity:
                rng = np.random.default_rng([seed, 17])
                row["sens"] = [keypoint_rms(with_base_error(true, sd, rng), r) / row["true"]
                               for sd in SENSITIVITY_SD]  # fmt: skip
            real.append(row)
            print(f"{seed:>4} {fit.name[:24]:>24} {'yes':>5} {e['mount_deg']:>6.2f} "
                  f"{e['mcp_mm']:>5.1f} {m['mcp_mm']:>5.1f} " + _tracker_line(row))  # fmt: skip
        if real:
            print(_ratio_summary("real motion", real))
        dec = [r["dec"] for r in real if "dec" in r]
        if dec:
            print("real motion, decomposition of the profile with the sensor calibration "
                  f"(ratio {np.nanmean([r['r_sc'] for r in real]):.3f}) with one group set to "
                  "the truth, mean ratio: "
                  + ", ".join(f"{g} {v:.3f}"
                              for g, v in zip(GROUPS, np.mean(dec, 0), strict=True)))  # fmt: skip
        if real and args.geometry_sensitivity:
            m = np.mean([r["sens"] for r in real], axis=0)
            print("real motion, geometry sensitivity (the true profile with only its bases off "
                  "by N(0, sd) per axis), mean ratio: "
                  + ", ".join(f"{sd * 1e3:g} mm {v:.3f}"
                              for sd, v in zip(SENSITIVITY_SD, m, strict=True)))  # fmt: skip


if __name__ == "__main__":
    main()
