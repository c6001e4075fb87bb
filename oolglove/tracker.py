"""HandTracker: IMU frames in, hand keypoints out (DESIGN.md section 4).

Per frame (t s; accel (6, 3) m/s^2 and gyro (6, 3) rad/s, each module in its sensor frame):

1. profile calibration: ``gyro - gyro_bias``, ``(accel - accel_bias) / accel_scale``;
2. per-module 6D orientation q_WS (`oolglove.fusion`, VQF-based);
3. segment orientations ``q_W_seg = q_WS * q_segment_sensor^-1``; the hand module gives q_WH;
4. relative-heading correction of each chain module (`oolglove.solver.heading`);
5. two-axis decomposition of each chain bone in H into abduction and cumulative flexion, and
   the profile's coupling split into the 20 joint angles (`oolglove.solver.chains`);
6. forward kinematics to the 21 keypoints in H (`oolglove.hand`).

Start rule (heading alignment): the first frame in which the hand module is present is taken
to be the flat pose (hand flat and still, fingers extended and together, thumb alongside the
index finger). Every module's orientation is seeded from the hand module's gravity direction
with all segments parallel to H, so all relative headings start aligned; the accelerometers
refine the tilt within the first second. A stream that does not start flat is still tracked:
the heading filter pulls relative headings in whenever the hand is tilted, but the first
seconds are less accurate (state.status has ALIGNING during the first ``align_s``).

Missing modules (NaN in a module's row, or ``present[i]`` False) hold their chain's joint
angles and are flagged; a missing hand module holds the whole frame. Saturation flags (from
the device's status bits) are passed to the fusion filter.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from oolglove import rotations
from oolglove.fusion import OrientationEstimator, OrientationParams
from oolglove.hand import JOINT_NAMES, HandKinematics
from oolglove.hand.coupling import CouplingPrior, default_prior
from oolglove.hand.names import N_MODULES
from oolglove.profile import CalibrationProfile
from oolglove.solver.chains import ChainSetup
from oolglove.solver.heading import HeadingParams
from oolglove.solver.solve import HandSolver, SolverSetup
from oolglove.solver.split import SplitParams


class TrackerInputError(ValueError):
    """Input the tracker cannot use: wrong shape, bad timestamps."""


class TrackerStatus(enum.IntFlag):
    """Status bits of a HandState."""

    OK = 0
    ALIGNING = 1  # within the first align_s after the start (flat-pose alignment)
    MODULE_MISSING = 2  # at least one chain module missing: its chain holds its last angles
    MODULE_SATURATED = 4  # at least one module reported saturation
    HAND_MISSING = 8  # the hand module is missing: the whole frame is held


#: The bit of each column of `HandTracker._status`'s flags.
_STATUS_BITS = np.array([TrackerStatus.ALIGNING, TrackerStatus.HAND_MISSING,
                         TrackerStatus.MODULE_MISSING, TrackerStatus.MODULE_SATURATED],
                        dtype=np.int64)  # fmt: skip


@dataclass(frozen=True)
class HandState:
    """The tracked hand at one frame.

    t: stream time of the frame, s. sequence: frame counter since the tracker started.
    keypoints: (21, 3) metres in H, MediaPipe order.
    joint_angles: (20,) radians in `oolglove.hand.JOINT_NAMES` order (see `joint_angle_dict`).
    hand_orientation: q_WH (4,) wxyz, hand frame to world (heading relative to the start).
    status: TrackerStatus bits. modules_present: (6,) bool.
    heading_offsets: (5,) rad, the estimated relative heading error of each chain module.
    """

    t: float
    sequence: int
    keypoints: np.ndarray
    joint_angles: np.ndarray
    hand_orientation: np.ndarray
    status: TrackerStatus
    modules_present: np.ndarray
    heading_offsets: np.ndarray

    def joint_angle_dict(self) -> dict[str, float]:
        """Joint angles by name, radians."""
        return dict(zip(JOINT_NAMES, self.joint_angles.tolist(), strict=True))


@dataclass(frozen=True)
class TrackerParams:
    """Tracker settings.

    sample_rate_hz: nominal stream rate, Hz (real per-sample dt is still used). Default 200.
    align_s: duration of the ALIGNING status after the start, s. Default 1.0.
    fusion: per-module orientation filter parameters.
    heading: relative-heading filter parameters.
    heading_correction: False gives the naive baseline (no drift correction).
    estimate_split: estimate each chain's MCP/PIP share from the accelerometers' lever arm
        (`oolglove.solver.split`); False uses the profile's fixed coupling share.
    split: the split estimator's settings.
    flat_start: apply the flat-pose start rule (seed aligned headings, correct mount tilt
        from the first frame's gravity readings). Default True.
    align_max_deg: a module whose first gravity reading disagrees with the hand's by more
        than this (deg) keeps its profile mount (the hand was not flat). Default 15.
    coupling: ``"learned"`` (default): the joints the sensors do not see (MCP/PIP split, DIP,
        thumb CMC/MCP split and IP) follow the coupling prior learned from real hand motion
        (`oolglove.hand.coupling`), adjusted by the profile's coupling; ``"fixed"``: the
        profile's fixed shares and ratios (the old model, a baseline).
    coupling_prior: the prior to use with ``coupling="learned"``; default the shipped one.
    """

    sample_rate_hz: float = 200.0
    align_s: float = 1.0
    fusion: OrientationParams | None = None
    heading: HeadingParams | None = None
    heading_correction: bool = True
    estimate_split: bool = True
    split: SplitParams | None = None
    flat_start: bool = True
    align_max_deg: float = 15.0
    coupling: str = "learned"
    coupling_prior: CouplingPrior | None = None

    def __post_init__(self) -> None:
        if self.coupling not in ("learned", "fixed"):
            raise ValueError(f"coupling: expected 'learned' or 'fixed', got {self.coupling!r}")


def _as_frame(name: str, x, shape: tuple[int, ...]) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TrackerInputError(f"{name}: not numeric ({exc})") from None
    if a.shape != shape:
        raise TrackerInputError(f"{name}: expected shape {shape}, got {a.shape}")
    return a


class HandTracker:
    """Turns six IMU modules' samples into hand keypoints; see the module docstring.

    ``update(t, accel, gyro)`` processes one frame and returns a HandState;
    ``process(t, accel, gyro)`` processes N frames and returns keypoints (N, 21, 3), the same
    as N calls of ``update`` (use ``process_states`` for everything update returns). Both go
    through the same solve (`oolglove.solver.solve`); they differ only in how the per-module
    orientation filters are fed (one sample, or a batch through the same filter).
    """

    def __init__(self, profile: CalibrationProfile, params: TrackerParams | None = None) -> None:
        if not isinstance(profile, CalibrationProfile):
            raise TypeError(
                f"HandTracker: expected a CalibrationProfile, got {type(profile).__name__} "
                f"(use CalibrationProfile.default({profile!r}) or CalibrationProfile.load(path))"
                if isinstance(profile, str)
                else f"HandTracker: expected a CalibrationProfile, got {type(profile).__name__}"
            )
        self.profile = profile
        self.params = params or TrackerParams()
        p = self.params
        prior = None
        if p.coupling == "learned":
            prior = (p.coupling_prior or default_prior()).adjusted(profile.coupling)
        self.chains = ChainSetup.from_profile(profile, prior)
        self.kinematics = HandKinematics.from_profile(profile)
        self._solver_setup = SolverSetup(
            self.chains,
            self.kinematics,
            np.array([profile.sensor_position(i) for i in range(1, N_MODULES)]),
            profile.sensor_position(0),
            (p.heading or HeadingParams()) if p.heading_correction else None,
            (p.split or SplitParams()) if p.estimate_split else None,
        )
        self._q_seg_sensor_profile = profile.q_segment_sensor()  # (6, 4), S_i -> segment
        self._gyro_bias = np.array([m.gyro_bias for m in profile.imus])
        self._accel_bias = np.array([m.accel_bias for m in profile.imus])
        self._accel_scale = np.array([m.accel_scale for m in profile.imus])
        # full sensitivity matrices when the profile has them: true = M^-1 (meas - bias)
        self._inv_sensitivity = None
        if any(m.accel_matrix is not None or m.gyro_matrix is not None for m in profile.imus):
            ma, mg = zip(*(m.sensitivity() for m in profile.imus), strict=True)
            self._inv_sensitivity = (np.linalg.inv(np.array(ma)), np.linalg.inv(np.array(mg)))
        self.reset()

    def reset(self) -> None:
        """Start again: the next frame is the start (see the start rule)."""
        self._set_mounts(self._q_seg_sensor_profile)
        period = 1.0 / self.params.sample_rate_hz
        self._filters = [OrientationEstimator(period, self.params.fusion)
                         for _ in range(N_MODULES)]  # fmt: skip
        self._solver = HandSolver(self._solver_setup)
        self._t_last: float | None = None
        self._t_start: float | None = None
        self._seq = 0

    # ------------------------------------------------------------------ input handling
    def _check(self, t, accel, gyro, present, saturated, lead=None):
        """Validate and calibrate a batch: t (N,), accel and gyro (N, 6, 3), optional present
        (N, 6) and saturated (N, 6, 2). ``lead=()`` checks one frame (t a number, accel
        (6, 3), ...) and returns it as a batch of one. Raises TrackerInputError."""
        if lead == ():
            if np.ndim(t) != 0:
                raise TrackerInputError(f"t: expected a number, got shape {np.shape(t)}")
        elif np.ndim(t) != 1:
            raise TrackerInputError(f"t: expected shape (N,), got {np.shape(t)}")
        try:
            tt = np.atleast_1d(np.asarray(t, dtype=float))
        except (TypeError, ValueError):
            raise TrackerInputError(f"t: not a number: {t!r}") from None
        lead = (tt.shape[0],) if lead is None else lead
        a = _as_frame("accel", accel, (*lead, N_MODULES, 3)).reshape(-1, N_MODULES, 3)
        g = _as_frame("gyro", gyro, (*lead, N_MODULES, 3)).reshape(-1, N_MODULES, 3)
        if not np.all(np.isfinite(tt)):
            raise TrackerInputError("t: timestamps must be finite")
        first = -np.inf if self._t_last is None else self._t_last
        prev = np.concatenate([[first], tt[:-1]])
        bad = ~(tt > prev)
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise TrackerInputError(
                f"t: timestamps must increase strictly; t[{i}]={float(tt[i])!r} follows "
                f"{float(prev[i])!r}"
            )
        ok = np.isfinite(a).all(-1) & np.isfinite(g).all(-1)  # (N, 6)
        if present is not None:
            ok &= _as_frame("present", present, (*lead, N_MODULES)).reshape(-1, N_MODULES) != 0
        sat_a = np.zeros(ok.shape, bool)
        sat_g = np.zeros(ok.shape, bool)
        if saturated is not None:
            s = np.asarray(saturated)
            if s.shape != (*lead, N_MODULES, 2):
                raise TrackerInputError(
                    f"saturated: expected shape {(*lead, N_MODULES, 2)} (accel, gyro flags), "
                    f"got {s.shape}"
                )
            s = s.reshape(-1, N_MODULES, 2)
            sat_a, sat_g = s[..., 0].astype(bool), s[..., 1].astype(bool)
        if not ok.all():
            a = np.where(ok[..., None], a, 0.0)
            g = np.where(ok[..., None], g, 0.0)
        a, g = self._calibrate(a, g)
        return tt, a, g, ok, sat_a, sat_g

    def _calibrate(self, a: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Profile sensor calibration of accel, gyro (..., 6, 3): biases, then scales or the
        inverse sensitivity matrices."""
        if self._inv_sensitivity is None:
            return (a - self._accel_bias) / self._accel_scale, g - self._gyro_bias
        inv_a, inv_g = self._inv_sensitivity
        return (np.einsum("mij,...mj->...mi", inv_a, a - self._accel_bias),
                np.einsum("mij,...mj->...mi", inv_g, g - self._gyro_bias))  # fmt: skip

    # ------------------------------------------------------------------ start rule
    def _set_mounts(self, q_seg_sensor: np.ndarray) -> None:
        self._q_seg_sensor = q_seg_sensor
        self._q_sensor_seg = np.ascontiguousarray(rotations.conjugate(q_seg_sensor))
        self._R_sensor_seg = np.ascontiguousarray(rotations.to_matrix(self._q_sensor_seg))

    def _start(self, tt: np.ndarray, a: np.ndarray, ok: np.ndarray) -> int:
        """Apply the start rule if this batch holds the start; the index of the first frame
        to solve (frames before the first hand-present frame are held)."""
        if self._t_start is not None:
            return 0
        present_hand = np.flatnonzero(ok[:, 0])
        if not present_hand.size:
            return tt.shape[0]
        k = int(present_hand[0])
        self._seed(a[k], ok[k])
        self._t_start = float(tt[k])
        return k

    def _seed(self, accel: np.ndarray, ok: np.ndarray) -> None:
        """Apply the start rule to the first frame: accel (6, 3) m/s^2 (calibrated), ok (6,).

        With ``flat_start``: modules whose gravity reading, seen through the profile's mount,
        is within ``align_max_deg`` of the hand module's get their mount's tilt (rotation
        about horizontal segment axes) corrected to agree with the hand, and every module is
        seeded with its segment parallel to H, so relative headings start aligned.
        """
        up = np.array([0.0, 0.0, 1.0])
        up_H = rotations.rotate(self._q_seg_sensor[0], accel[0])  # world up, in H
        if not np.linalg.norm(up_H) > 1e-6:
            up_H = up
        up_H = up_H / np.linalg.norm(up_H)
        q_WH = rotations.from_two_vectors(up_H, up)
        if self.params.flat_start:
            mounts = self._q_seg_sensor.copy()
            limit = np.radians(self.params.align_max_deg)
            for i in range(1, N_MODULES):
                if not ok[i] or not np.linalg.norm(accel[i]) > 1e-6:
                    continue
                up_seg = rotations.rotate(mounts[i], accel[i])
                q_fix = rotations.from_two_vectors(up_seg, up_H)
                if rotations.angle_between(q_fix, rotations.IDENTITY) <= limit:
                    mounts[i] = rotations.normalize(rotations.multiply(q_fix, mounts[i]))
            self._set_mounts(mounts)
        for i, f in enumerate(self._filters):
            f.set_orientation(rotations.normalize(rotations.multiply(q_WH, self._q_seg_sensor[i])))

    # ------------------------------------------------------------------ the two entry points
    def update(self, t: float, accel, gyro, present=None, saturated=None) -> HandState:
        """Process one frame.

        t: s, strictly increasing. accel (6, 3) m/s^2, gyro (6, 3) rad/s, each module in its
        sensor frame S_i. present: optional (6,) bool (False = module missing; rows with NaN
        count as missing). saturated: optional (6, 2) bool, per module (accel, gyro).
        Raises TrackerInputError for wrong shapes and non-increasing or non-finite t.
        """
        tt, a, g, ok, sat_a, sat_g = self._check(t, accel, gyro, present, saturated, lead=())
        start = self._start(tt, a, ok)
        q_WS = np.full((1, N_MODULES, 4), np.nan)
        if start == 0:
            t0 = float(tt[0])
            g0, a0 = g[0], a[0]
            flags = zip(ok[0].tolist(), sat_a[0].tolist(), sat_g[0].tolist(), strict=True)
            for i, (f, (present_i, sa_i, sg_i)) in enumerate(
                zip(self._filters, flags, strict=True)
            ):
                if present_i:
                    q_WS[0, i] = f.update_unchecked(t0, g0[i], a0[i], sa_i, sg_i)
        out = self._solve(tt, q_WS, a, ok, sat_a | sat_g, start)
        return HandState(
            t=float(tt[0]),
            sequence=self._seq - 1,
            keypoints=out["keypoints"][0],
            joint_angles=out["joint_angles"][0],
            hand_orientation=out["hand_orientation"][0],
            status=TrackerStatus(int(out["status"][0])),
            modules_present=ok[0],
            heading_offsets=out["heading_offsets"][0],
        )

    def process(self, t, accel, gyro, present=None, saturated=None) -> np.ndarray:
        """Process N frames: t (N,) s; accel, gyro (N, 6, 3) m/s^2, rad/s in each S_i.

        Returns keypoints (N, 21, 3) metres in H; the same as N calls of `update`.
        """
        return self.process_states(t, accel, gyro, present, saturated)["keypoints"]

    def process_states(self, t, accel, gyro, present=None, saturated=None) -> dict:
        """Like `process`, returning a dict of arrays: t (N,), keypoints (N, 21, 3) m,
        joint_angles (N, 20) rad, hand_orientation (N, 4), status (N,) int,
        modules_present (N, 6), heading_offsets (N, 5) rad."""
        tt, a, g, ok, sat_a, sat_g = self._check(t, accel, gyro, present, saturated)
        start = self._start(tt, a, ok)
        q_WS = np.full((tt.shape[0], N_MODULES, 4), np.nan)
        for i, f in enumerate(self._filters):
            rows = np.flatnonzero(ok[start:, i]) + start
            if rows.size:
                q_WS[rows, i] = f.process(
                    tt[rows], g[rows, i], a[rows, i], sat_a[rows, i], sat_g[rows, i]
                ).q
        return self._solve(tt, q_WS, a, ok, sat_a | sat_g, start)

    # ------------------------------------------------------------------ the shared solve
    def _solve(self, tt, q_WS, a, ok, sat, start: int) -> dict:
        """Everything after the orientation filters, for n frames: the solve
        (`HandSolver.step`: segments, joint angles, hand orientation, keypoints), then status;
        updates the state."""
        n = tt.shape[0]
        if n:
            self._t_last = float(tt[-1])
        solved = np.zeros(n, bool)
        solved[start:] = ok[start:, 0]
        out = self._solver.step(tt, q_WS, a, ok, solved, self._q_sensor_seg,
                                self._R_sensor_seg)  # fmt: skip
        out["t"] = tt
        out["status"] = self._status(tt, ok, sat, start)
        out["modules_present"] = ok
        self._seq += n
        return out

    def _status(self, t: np.ndarray, ok, sat, start: int) -> np.ndarray:
        """Status bits (n,) of n frames whose first solved frame is ``start``."""
        if self._t_start is None:
            return np.full(t.shape[0], int(TrackerStatus.HAND_MISSING), dtype=np.int64)
        flags = np.column_stack([t - self._t_start < self.params.align_s, ~ok[:, 0],
                                 ~ok[:, 1:].all(1), sat.any(1)])  # fmt: skip
        s = flags @ _STATUS_BITS
        s[:start] = int(TrackerStatus.HAND_MISSING)
        return s
