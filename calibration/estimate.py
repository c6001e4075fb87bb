"""``estimate_profile(session) -> (profile, report)``: every estimator on one session.

Steps (each with its quality in the report, docs/calibration.md):

1. gyro bias of every module from the still window of the ``flat`` pose
   (:mod:`calibration.still`);
2. accelerometer bias, scale (and cross-axis matrix with >= 12 orientations) from the
   ``face`` poses when there are any (:mod:`calibration.accel`); without faces the
   accelerometers are left uncorrected (noted in the report: the tilt then carries the
   accel offset, about 1 degree for a 20 mg offset);
   with ``sensors=`` (a sensor calibration of the glove, :mod:`calibration.sensorcal`) its
   matrices are kept and only the biases fitted;
2b. gyroscope sensitivity matrices from the ``turn`` segments between the still poses
   (:mod:`calibration.turns`), unless ``sensors=`` gives them;
3. mount rotations from ``flat``, ``vertical`` and ``flex`` (:mod:`calibration.mounts`),
   on the bias-corrected gyro and the corrected accel;
4. hand geometry from the session's measurements (:mod:`calibration.geometry`), or the
   average adult hand (noted) without them;
5. with a ``shake`` take (the hand rigid, turned and shaken): the modules' lever arms and
   the geometry and sensor positions that fit them, regularised toward step 4's geometry
   (:mod:`calibration.leverarm`). A take with too little rotation, or one that is not
   rigid, is reported and not used (the measured geometry is kept), as is every take
   while a mount failed.

When every quality passes, the profile is returned; otherwise the profile is ``None`` (a bad
session never yields a profile that could be saved by mistake) and ``report.candidate``
holds the best-effort profile, if one could be built, for inspection.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from calibration.accel import GRAVITY, AccelEstimate, estimate_accel
from calibration.geometry import estimate_geometry
from calibration.leverarm import (
    DEFAULT_FLEXARM,
    DEFAULT_LEVERARM,
    FlexArmParams,
    LeverArmParams,
    estimate_flex_arms,
    estimate_leverarms,
    fit_geometry,
)
from calibration.mounts import DEFAULT_MOUNT, MountParams, estimate_mounts
from calibration.session import CalibrationError, CalibrationSession, PoseSegment, Quality
from calibration.spread import estimate_spread_arms
from calibration.still import DEFAULT_STILL, StillParams, estimate_gyro_bias
from calibration.turns import DEFAULT_TURNS, TurnParams, estimate_gyro_matrices
from oolglove.hand.names import DEFAULT_SEGMENTS, MODULE_NAMES
from oolglove.profile import CalibrationProfile, HandGeometry, ImuMount, ProfileError


@dataclass
class CalibrationReport:
    """Every estimate's :class:`Quality`, the overall verdict and the best-effort profile."""

    qualities: list[Quality] = field(default_factory=list)
    candidate: CalibrationProfile | None = None

    @property
    def passed(self) -> bool:
        return bool(self.qualities) and all(q.passed for q in self.qualities)

    @property
    def failures(self) -> list[Quality]:
        return [q for q in self.qualities if not q.passed]

    def text(self) -> str:
        head = (
            "calibration: PASS"
            if self.passed
            else (f"calibration: FAIL ({len(self.failures)} of {len(self.qualities)} checks)")
        )
        return "\n".join([head, *("  " + q.line() for q in self.qualities)])

    def figures(self) -> dict[str, float | str]:
        """Flat ``{estimate.figure: value}`` plus ``{estimate: "pass"/"fail"}`` (for the
        profile's ``quality`` field)."""
        out: dict[str, float | str] = {}
        for q in self.qualities:
            out[q.name] = "pass" if q.passed else "fail"
            for k, v in q.figures.items():
                if np.isfinite(v):
                    out[f"{q.name}.{k}"] = round(float(v), 6)
        return out


def coupling_flex_functions(side: str):
    """The tracker's coupling (``flex1, flex3`` of u) for a default-coupling profile."""
    from oolglove.hand.coupling import default_prior
    from oolglove.solver.chains import ChainSetup

    return ChainSetup.from_profile(CalibrationProfile.default(side), default_prior()).flex_functions


def _known_matrices(sensors: CalibrationProfile):
    """(six accel matrices, six gyro matrices or None) of a sensor-calibration profile."""
    if not isinstance(sensors, CalibrationProfile):
        raise CalibrationError(f"sensors: expected a CalibrationProfile, got {sensors!r}")
    imus = sorted(sensors.imus, key=lambda m: m.index)
    accel = [np.array(m.accel_matrix, float) if m.accel_matrix is not None
             else np.diag(np.array(m.accel_scale, float)) for m in imus]  # fmt: skip
    gyro = [None if m.gyro_matrix is None else np.array(m.gyro_matrix, float)
            for m in imus]  # fmt: skip
    return accel, gyro


def _gyro_corrected(seg: PoseSegment, bias: np.ndarray, matrices) -> PoseSegment:
    """``seg`` with module i's gyro replaced by ``bias_i + M_i^-1 (gyro_i - bias_i)`` where
    ``matrices[i]`` (``gyro_meas = M @ omega + bias``) is known: the bias stays for the
    estimators that subtract it themselves. rad/s, sensor frames."""
    if all(m is None for m in matrices):
        return seg
    gyro = np.array(seg.gyro, float)
    for i, m in enumerate(matrices):
        if m is not None:
            a = np.linalg.inv(np.asarray(m, float))
            gyro[:, i] = bias[i] + (gyro[:, i] - bias[i]) @ a.T
    return replace(seg, gyro=gyro)


def estimate_profile(
    session: CalibrationSession,
    segments: tuple[str, ...] = DEFAULT_SEGMENTS,
    cross_axis: bool | None = None,
    g: float = GRAVITY,
    still: StillParams = DEFAULT_STILL,
    mount_params: MountParams = DEFAULT_MOUNT,
    accel_bias_only: bool = False,
    leverarm: bool = True,
    leverarm_params: LeverArmParams = DEFAULT_LEVERARM,
    flexarm: bool = True,
    flexarm_params: FlexArmParams = DEFAULT_FLEXARM,
    sensors: CalibrationProfile | None = None,
    turn_params: TurnParams = DEFAULT_TURNS,
) -> tuple[CalibrationProfile | None, CalibrationReport]:
    """Estimate a profile from a session (see the module docstring). ``segments``: the mount
    segment of each module (module 0 must be on ``hand``; the others on a bone of their
    chain, each parallel to H in the flat pose). ``accel_bias_only``: fit the accelerometers'
    bias and one common scale from the faces (the wizard's five still poses, too few for
    per-axis scales). ``leverarm``: use the ``shake`` take, if any (False: the geometry from
    the measurements alone, a baseline).
    ``sensors``: a profile of the same glove whose sensitivity matrices are known (a sensor
    calibration off the hand, or the maker's): its accelerometer matrices (or per-axis
    scales) are kept and only the biases fitted from the faces, and its gyroscope matrices
    are used as they are (the session's own gyro estimates are then not used)."""
    if not isinstance(session, CalibrationSession):
        raise CalibrationError(f"session: expected a CalibrationSession, got {session!r}")
    if len(segments) != 6 or segments[0] != "hand":
        raise CalibrationError(
            f"segments: six segment names with module 0 on 'hand', got {segments!r}"
        )
    report = CalibrationReport()
    qs = report.qualities
    flat = session.pose("flat")
    if flat is None:
        qs.append(Quality("flat", False, {}, "the flat pose is missing; record it"))
        return None, report
    gb = estimate_gyro_bias(flat, still)
    qs.append(gb.quality)
    bias = gb.bias if np.all(np.isfinite(gb.bias)) else np.zeros((6, 3))
    faces = session.poses("face")
    fits: list[AccelEstimate] | None = None
    known_accel = known_gyro = None
    if sensors is not None:
        known_accel, known_gyro = _known_matrices(sensors)
        n_gyro = float(sum(m is not None for m in known_gyro))
        why = "sensitivity matrices from a sensor calibration"
        qs.append(Quality("sensors", True, {"gyro_matrices": n_gyro}, why))
    if faces:
        try:
            fits, face_q = estimate_accel(faces, cross_axis, g, still,
                                          accel_bias_only and known_accel is None,
                                          known_accel)  # fmt: skip
            qs.extend(q for q in face_q if not q.passed)  # a face not held still: redo it
            qs.extend(f.quality for f in fits)
        except CalibrationError as e:
            qs.append(Quality("accel", False, {"poses": float(len(faces))}, str(e)))
    else:
        qs.append(
            Quality("accel", True, {"poses": 0.0}, "not run: no face poses; accel left uncorrected")
        )
    gyro_matrices: list = [None] * 6
    turns = session.poses("turn")
    if known_gyro is not None:
        gyro_matrices = list(known_gyro)
    elif turns:
        for e in estimate_gyro_matrices(turns, bias, fits, turn_params):
            qs.append(e.quality)
            gyro_matrices[e.module] = e.profile_matrix

    def rates_corrected(seg: PoseSegment | None) -> PoseSegment | None:
        """``seg`` with each module's rates through its gyro matrix (bias kept): what the
        moving takes' estimators see is then the calibrated rate."""
        return None if seg is None else _gyro_corrected(seg, bias, gyro_matrices)

    flex = rates_corrected(session.pose("flex"))
    mounts, pose_q = estimate_mounts(
        flat,
        session.pose("vertical"),
        flex,
        session.side,
        fits,
        bias,
        mount_params,
        still,
    )
    qs.extend(q for q in pose_q if q.name != "flat.still")
    qs.extend(m.quality for m in mounts)
    if session.measurements is not None:
        ge = estimate_geometry(session.measurements, session.side)
        geometry = ge.geometry
        qs.append(ge.quality)
    else:
        geometry = HandGeometry.average_adult(session.side)
        qs.append(Quality("geometry", True, {}, "not run: no measurements; average adult hand"))
    positions: list[tuple | None] = [None] * 6
    shake = rates_corrected(session.pose("shake"))
    if not leverarm or shake is None:
        why = "not run: no shake take" if leverarm else "not run (leverarm=False)"
        qs.append(Quality("leverarm", True, {}, f"{why}; geometry from the measurements"))
    else:
        q_mounts = np.array([m.q_segment_sensor for m in mounts])
        try:
            la = estimate_leverarms(shake, bias, fits, q_mounts, leverarm_params)
        except CalibrationError as e:
            la = None
            qs.append(
                Quality("leverarm", True, {}, f"not used: {e}; geometry from the measurements")
            )
        mounts_ok = all(m.quality.passed for m in mounts)
        if la is not None and (not la.usable or not mounts_ok):
            why = la.quality.reason if not la.usable else "a mount failed"
            qs.append(Quality("leverarm", True, la.quality.figures,
                              f"not used: {why}; geometry from the measurements"))  # fmt: skip
        elif la is not None:
            figs = dict(la.quality.figures)
            figs.update({f"rms_{n}_ms2": float(r) for n, r in
                         zip(MODULE_NAMES[1:], la.residual_ms2[1:], strict=True)})  # fmt: skip
            qs.append(Quality("leverarm", True, figs))
            arms = None
            if flexarm and flex is not None and segments == DEFAULT_SEGMENTS:
                try:
                    f12 = coupling_flex_functions(session.side)
                    arms = estimate_flex_arms(flex, bias, fits, q_mounts, f12, flexarm_params)
                    qs.append(arms.quality)
                except CalibrationError as e:
                    qs.append(Quality("flexarm", True, {}, f"not used: {e}"))
            spread_arms = None
            spread = rates_corrected(session.pose("spread"))
            if spread is not None and segments == DEFAULT_SEGMENTS:
                try:
                    spread_arms = estimate_spread_arms(spread, bias, fits, q_mounts)
                    qs.append(spread_arms.quality)
                except CalibrationError as e:
                    qs.append(Quality("spread", True, {}, f"not used: {e}"))
            prior = geometry
            if session.measurements is not None and session.measurements.palm_length is not None:
                # the palm length is an observation of the fit (once), not also its prior's mean
                plain = replace(session.measurements, palm_length=None)
                prior = estimate_geometry(plain, session.side).geometry
            try:
                fit = fit_geometry(la, prior, session.side, session.measurements,
                                   segments=segments, flex_arms=arms,
                                   spread_arms=spread_arms)  # fmt: skip
                geometry = fit.geometry
                positions = [tuple(p) for p in fit.positions]
                qs.append(fit.quality)
            except CalibrationError as e:
                qs.append(Quality("leverarm.geometry", False, {}, str(e)))
    imus = []
    for i in range(6):
        kw = {}
        if fits is not None and np.all(np.isfinite(fits[i].matrix)):
            f = fits[i]
            kw = {"accel_bias": tuple(f.bias), "accel_scale": tuple(f.scale)}
            if f.cross_axis:
                kw["accel_matrix"] = tuple(map(tuple, f.matrix))
        if gyro_matrices[i] is not None:
            kw["gyro_matrix"] = tuple(map(tuple, np.asarray(gyro_matrices[i], float)))
        imus.append((i, segments[i], tuple(mounts[i].q_segment_sensor), tuple(bias[i]), kw))
    try:
        report.candidate = CalibrationProfile(
            session.side,
            geometry,
            tuple(
                ImuMount(i, s, q, gyro_bias=b, position=positions[i], **kw)
                for i, s, q, b, kw in imus
            ),
            subject=session.subject,
        )
    except ProfileError as e:
        qs.append(Quality("profile", False, {}, f"the estimates are not a valid profile: {e}"))
        return None, report
    if not report.passed:
        return None, report
    profile = replace(report.candidate, quality=report.figures())
    report.candidate = profile
    return profile, report
