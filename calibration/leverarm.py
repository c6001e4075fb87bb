"""Hand geometry from the accelerometers' lever arms (IMU-array lever-arm calibration).

While the hand is held rigid (fingers straight and together, as in the flat pose) and the
hand is turned and shaken, every module is a point on one rigid body. Two accelerometers at
``r_a`` and ``r_b`` then measure, in a common frame,

    f_b - f_a = alpha x d + omega x (omega x d),     d = r_b - r_a

(``omega`` rad/s and ``alpha`` rad/s^2 the body's rate and angular acceleration; gravity and
the body's linear acceleration cancel). Two steps:

1. :func:`estimate_leverarms` (a take): per finger module ``j`` the rotation from its sensor
   frame to the hand module's (orthogonal Procrustes on the six gyroscopes' rates, which a
   rigid body shares), then a linear least-squares fit (scipy) of ``d_j`` (m), a small
   residual misalignment of the accelerometer (rad; gravity, rotating with the hand, makes it
   observable) and a constant accelerometer offset (m/s^2), over every sample. Quality:
   the residual rms (m/s^2; a hand that was not rigid gives a large one), the observability
   ``cond`` (condition number of the stacked ``[alpha]x + [omega]x^2`` matrices: a turn about
   one axis leaves the lever arm along that axis unobserved and ``cond`` blows up), the rms
   rate and each lever arm's standard error (mm). A take with too little rotation (or one
   that is not rigid) is reported and marked unusable, never used. With the modules'
   mounts the lever arms are expressed in H (every segment is parallel to H in the rigid
   pose; the hand-to-H rotation is the chordal mean over the six modules' mounts, which
   averages their errors).

2. :func:`fit_geometry`: the MCP positions, thumb CMC, bone lengths and sensor positions
   (the profile's ``imus[i].position``) that best explain the lever arms, given the rigid
   pose's joint angles (zero: the flat pose), regularised toward the measurement-based
   geometry (:mod:`calibration.geometry`) by its stated uncertainty
   (:data:`calibration.geometry.PRIOR_SD`), with the measured hand length (and finger
   lengths, the palm length) as further observations. A rigid pose sees only the sum
   "MCP + proximal bone + sensor offset" of each finger (and relative to the hand module),
   so the prior splits each correction among those by their variances; directions the
   lever arms do not see (the middle and distal bones, the hand module's own position) keep
   the measured prior. A
   module whose lever arm disagrees with the prior by more than ``max_innovation`` sigma
   (a finger bent during the take, a loose module) is left out and named in the quality.

Units: SI (s, m, m/s^2, rad/s); positions in H (the hand frame) unless stated.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.signal

from calibration.accel import AccelEstimate
from calibration.geometry import PRIOR_SD, PriorSD
from calibration.session import CalibrationError, HandMeasurements, PoseSegment, Quality
from oolglove import rotations
from oolglove.hand.kinematics import HandKinematics
from oolglove.hand.names import CHAINS, DEFAULT_SEGMENTS, FINGERS, MODULE_NAMES, N_MODULES
from oolglove.profile import HandGeometry, ProfileError, default_sensor_position

DEG = np.pi / 180.0


@dataclass(frozen=True)
class LeverArmParams:
    """Gates of a lever-arm take. ``min_rate_dps``: rms rotation rate of the hand (deg/s);
    ``max_cond``: observability, the condition number of the stacked rotation matrices;
    ``max_se_mm``: largest standard error of a lever arm (mm); ``max_rms_ms2``: largest
    residual rms (m/s^2; the hand was not rigid); ``min_duration_s``; ``window``: samples of
    the Savitzky-Golay smoother/differentiator (odd); ``se_inflation``: the standard errors
    are multiplied by this (the smoothed samples are correlated)."""

    min_rate_dps: float = 90.0
    max_cond: float = 12.0
    max_se_mm: float = 1.0
    max_rms_ms2: float = 1.0
    min_duration_s: float = 1.0
    window: int = 9
    se_inflation: float = 3.0
    fit_misalignment: bool = True


DEFAULT_LEVERARM = LeverArmParams()


@dataclass(frozen=True)
class LeverArmEstimate:
    """Lever arms of one rigid take.

    ``positions`` (6, 3) m: each module's position relative to the hand module (row 0 is
    zero), in ``frame`` ("H" with mounts given, else "S0", the hand module's sensor frame);
    ``cov`` (6, 3, 3) m^2 their covariance; ``rel_rot`` (6, 3, 3) the rotation from each
    module's sensor frame to the hand module's; ``residual_ms2`` (6,) residual rms per
    module; ``usable`` whether the take passed its gate (``quality`` says why not);
    ``pose_deg`` (6,) with mounts given: how far each module's orientation relative to the
    hand module during the take is from the flat pose's (deg; a finger bent or a module
    that slipped during the shake), else None."""

    positions: np.ndarray
    cov: np.ndarray
    rel_rot: np.ndarray
    residual_ms2: np.ndarray
    frame: str
    usable: bool
    quality: Quality
    pose_deg: np.ndarray | None = None


def _skew(v: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) cross-product matrices."""
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack(
        [np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2
    )


def _procrustes(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation R minimising sum |a - R b|^2 over rows (N, 3)."""
    u, _, vt = np.linalg.svd(a.T @ b)
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, d]) @ vt


def _project_rotation(m: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(m)
    return u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt


def estimate_leverarms(
    take: PoseSegment,
    gyro_bias: np.ndarray | None = None,
    accel_fits: list[AccelEstimate] | None = None,
    mounts: np.ndarray | None = None,
    params: LeverArmParams = DEFAULT_LEVERARM,
) -> LeverArmEstimate:
    """Lever arms of a rigid-hand motion take (see the module docstring). ``gyro_bias`` (6, 3)
    rad/s (from the flat pose); ``accel_fits``: the accelerometers' calibration, or None
    (their offsets are fitted here anyway); ``mounts`` (6, 4) wxyz ``q_segment_sensor`` to
    express the result in H, or None (hand sensor frame). Raises :class:`CalibrationError`
    for unusable input (shapes, NaN: a module missing); a take that is too short, too weak
    or not rigid gives ``usable=False`` with the reason."""
    if not isinstance(take, PoseSegment):
        raise CalibrationError(f"take: expected a PoseSegment, got {take!r}")
    bias = np.zeros((N_MODULES, 3)) if gyro_bias is None else np.asarray(gyro_bias, float)
    if bias.shape != (N_MODULES, 3) or not np.all(np.isfinite(bias)):
        raise CalibrationError(f"gyro_bias: expected finite (6, 3) rad/s, got {bias.shape}")
    if not (np.isfinite(take.accel).all() and np.isfinite(take.gyro).all()):
        raise CalibrationError(f"{take.name}: a module is missing (NaN) during the take")
    w = int(params.window) | 1
    t = np.asarray(take.t, float)
    n = len(t)
    dur = float(t[-1] - t[0])
    if n < 4 * w or dur < params.min_duration_s:
        q = Quality(
            "leverarm",
            False,
            {"duration_s": dur},
            f"the shake lasted {dur:.1f} s; turn and shake the hand for "
            f"{params.min_duration_s:g} s or more",
        )
        return _unusable(q)
    dt = float(np.median(np.diff(t)))
    acc = take.accel
    if accel_fits is not None:
        acc = np.stack([accel_fits[i].correct(acc[:, i]) for i in range(N_MODULES)], 1)
    gyr = take.gyro - bias
    gs = scipy.signal.savgol_filter(gyr, w, 3, axis=0)
    al = scipy.signal.savgol_filter(gyr, w, 3, deriv=1, delta=dt, axis=0)
    fs = scipy.signal.savgol_filter(acc, w, 3, axis=0)
    keep = slice(w, n - w)
    gs, al, fs = gs[keep], al[keep], fs[keep]
    rel = np.stack([_procrustes(gs[:, 0], gs[:, j]) for j in range(N_MODULES)])
    om = np.einsum("jab,njb->na", rel, gs) / N_MODULES  # mean rate, hand sensor frame
    alpha = np.einsum("jab,njb->na", rel, al) / N_MODULES
    k = _skew(alpha) + _skew(om) @ _skew(om)  # (N, 3, 3)
    rate_dps = float(np.sqrt((om**2).sum(-1).mean()) / DEG)
    sv = np.linalg.svd(k.reshape(-1, 3), compute_uv=False)
    cond = float(sv[0] / max(sv[-1], 1e-12))
    pos = np.zeros((N_MODULES, 3))
    cov = np.zeros((N_MODULES, 3, 3))
    resid = np.zeros(N_MODULES)
    for j in range(1, N_MODULES):
        fj = fs[:, j] @ rel[j].T
        y = (fj - fs[:, 0]).reshape(-1)
        cols = [k, np.broadcast_to(np.eye(3), k.shape)]
        if params.fit_misalignment:
            cols.append(-_skew(fj))
        a = np.concatenate(cols, axis=-1).reshape(len(y), -1)
        x, _, _, _ = scipy.linalg.lstsq(a, y)
        r = y - a @ x
        resid[j] = float(np.sqrt(np.mean(r**2)))
        s2 = float(r @ r) / max(len(y) - a.shape[1], 1)
        c = s2 * np.linalg.pinv(a.T @ a)[:3, :3] * params.se_inflation**2  # cond gates rank
        pos[j], cov[j] = x[:3], c
    frame = "S0"
    pose_deg = None
    if mounts is not None:
        m = rotations.to_matrix(np.asarray(mounts, float))  # (6, 3, 3) S_j -> segment (= H)
        r_h0 = _project_rotation(sum(m[j] @ rel[j].T for j in range(N_MODULES)))
        pos = pos @ r_h0.T
        cov = r_h0 @ cov @ r_h0.T
        frame = "H"
        # the flat pose's relative orientation S_j -> S_0 is m_0^T m_j (segments parallel)
        flat_rel = np.einsum("ba,jbc->jac", m[0], m)
        cosang = (np.einsum("jab,jab->j", flat_rel, rel) - 1.0) / 2.0
        pose_deg = np.degrees(np.arccos(np.clip(cosang, -1.0, 1.0)))
    se_mm = float(np.sqrt(np.max(np.einsum("jii->ji", cov[1:]))) * 1e3)
    figs = {
        "duration_s": dur,
        "rate_rms_dps": rate_dps,
        "cond": cond,
        "se_max_mm": se_mm,
        "rms_max_ms2": float(resid.max()),
    }
    if pose_deg is not None:
        figs["pose_max_deg"] = float(pose_deg[1:].max())
    reasons = []
    if rate_dps < params.min_rate_dps or cond > params.max_cond or se_mm > params.max_se_mm:
        reasons.append(
            f"too little rotation (rms {rate_dps:.0f} deg/s, cond {cond:.1f}): turn and shake "
            f"the hand briskly in several directions, fingers straight and together"
        )
    if resid.max() > params.max_rms_ms2:
        worst = MODULE_NAMES[int(np.argmax(resid))]
        reasons.append(
            f"the hand was not rigid ({worst} residual {resid.max():.2f} m/s^2): keep the "
            f"fingers straight and together while shaking"
        )
    ok = not reasons
    q = Quality("leverarm", ok, figs, "; ".join(reasons))
    return LeverArmEstimate(pos, cov, rel, resid, frame, ok, q, pose_deg)


def _unusable(q: Quality) -> LeverArmEstimate:
    nan = np.full((N_MODULES, 3), np.nan)
    return LeverArmEstimate(
        nan, np.full((N_MODULES, 3, 3), np.nan), np.full((N_MODULES, 3, 3), np.nan),
        np.full(N_MODULES, np.nan), "S0", False, q,
    )  # fmt: skip


# ------------------------------------------------------------------------------ geometry


@dataclass(frozen=True)
class GeometryFit:
    """The lever-arm geometry: ``geometry`` (H, m), ``positions`` (6, 3) each module's
    position on its segment (m, segment frame), ``posterior_sd`` (name -> m, the fitted
    parameters' posterior sd), the quality, and ``used`` (module names whose lever arm was
    used)."""

    geometry: HandGeometry
    positions: np.ndarray
    quality: Quality
    posterior_sd: dict[str, float] = field(default_factory=dict)
    used: tuple[str, ...] = ()


class _Layout:
    """The parameter vector: MCPs (middle: x only), thumb CMC, 15 bone lengths, 6 sensor
    positions; with the prior mean and sd of each."""

    def __init__(self, prior: HandGeometry, positions: np.ndarray, sd: PriorSD) -> None:
        names, mean, sdev = [], [], []
        for f in FINGERS:
            for k, ax in enumerate("xyz"):
                if f == "middle" and k:
                    continue
                names.append(f"mcp.{f}.{ax}")
                mean.append(prior.mcp_positions[f][k])
                sdev.append(sd.mcp_m)
        for k, ax in enumerate("xyz"):
            names.append(f"cmc.{ax}")
            mean.append(prior.thumb_cmc[k])
            sdev.append(sd.cmc_m)
        for c in CHAINS:
            for b in range(3):
                names.append(f"bone.{c}.{b}")
                mean.append(prior.bone_lengths[c][b])
                sdev.append(sd.bone_frac * prior.bone_lengths[c][b])
        for i in range(N_MODULES):
            for k, ax in enumerate("xyz"):
                names.append(f"sensor.{MODULE_NAMES[i]}.{ax}")
                mean.append(positions[i, k])
                sdev.append(sd.hand_sensor_m if i == 0 else sd.sensor_m)
        self.names = names
        self.mean, self.sd = np.array(mean), np.array(sdev)

    def unpack(self, x: np.ndarray):
        i = 0
        mcp = {}
        for f in FINGERS:
            if f == "middle":
                mcp[f] = np.array([x[i], 0.0, 0.0])
                i += 1
            else:
                mcp[f] = x[i : i + 3]
                i += 3
        cmc = x[i : i + 3]
        i += 3
        bones = {c: x[i + 3 * k : i + 3 * k + 3] for k, c in enumerate(CHAINS)}
        i += 15
        return mcp, cmc, bones, x[i : i + 3 * N_MODULES].reshape(N_MODULES, 3)


def fit_geometry(
    leverarms: LeverArmEstimate,
    prior: HandGeometry,
    side: str = "right",
    measurements: HandMeasurements | None = None,
    joint_angles: np.ndarray | None = None,
    segments: tuple[str, ...] = DEFAULT_SEGMENTS,
    prior_positions: np.ndarray | None = None,
    sd: PriorSD = PRIOR_SD,
    flex_arms: FlexArmEstimate | None = None,
    spread_arms=None,
) -> GeometryFit:
    """The geometry that best fits the lever arms (see the module docstring); with
    ``flex_arms`` (:func:`estimate_flex_arms`) each chain's first bone and its module's x, z
    position on the second bone are further observations; with ``spread_arms``
    (:func:`calibration.spread.estimate_spread_arms`) each module's sideways offset ``s_y``
    on its bone.
    ``leverarms`` in H (``estimate_leverarms`` with mounts), usable; ``prior``: the
    measurement-based geometry; ``joint_angles`` (20,) rad of the rigid pose (default zero:
    fingers straight and together); ``prior_positions`` (6, 3) m the sensors' positions on
    their segments (default: the profile's documented default on the prior geometry)."""
    if leverarms.frame != "H" or not leverarms.usable:
        raise CalibrationError("fit_geometry: needs a usable lever-arm take expressed in H")
    q = np.zeros(20) if joint_angles is None else np.asarray(joint_angles, float)
    if prior_positions is None:
        prior_positions = np.array([default_sensor_position(prior, s) for s in segments])
    lay = _Layout(prior, np.asarray(prior_positions, float), sd)
    floor = np.eye(3) * sd.model_floor_m**2

    def predict(x: np.ndarray) -> np.ndarray:
        mcp, cmc, bones, pos = lay.unpack(x)
        geom = SimpleNamespace(mcp_positions=mcp, thumb_cmc=cmc, bone_lengths=bones)
        _, p = HandKinematics(geom, side).site_poses(q, segments, pos)  # type: ignore[arg-type]
        return p[1:] - p[0]

    def whiten(j: int) -> np.ndarray:
        return np.linalg.inv(np.linalg.cholesky(leverarms.cov[j] + floor))

    lengths = []  # (chain or "hand", value m, sd m)
    if measurements is not None:
        lengths.append(("hand", float(measurements.hand_length), sd.length_m))
        lengths += [(c, float(v), sd.length_m) for c, v in measurements.finger_lengths.items()]
        if measurements.palm_length is not None:
            lengths.append(("palm", float(measurements.palm_length), sd.palm_m))

    def length_of(x: np.ndarray, what: str) -> float:
        mcp, _, bones, _ = lay.unpack(x)
        if what == "hand":
            return float(mcp["middle"][0] + bones["middle"].sum())
        if what == "palm":
            return float(mcp["middle"][0])
        return float(bones[what].sum())

    # screen each module against the prior (innovation in sigma, prior + lever-arm covariance)
    x0 = lay.mean
    jac0 = scipy.optimize.approx_fprime(x0, lambda x: predict(x).reshape(-1), 1e-6)
    d0 = predict(x0)
    used, dropped = [], []
    for j in range(1, N_MODULES):
        rows = jac0[3 * (j - 1) : 3 * j] * lay.sd
        s = rows @ rows.T + leverarms.cov[j] + floor
        innov = leverarms.positions[j] - d0[j - 1]
        m = float(np.sqrt(innov @ np.linalg.solve(s, innov)))
        (used if m <= sd.max_innovation else dropped).append((j, m))
    bent = []  # modules turned away from the flat pose during the take
    if leverarms.pose_deg is not None:
        bent = [j for j, _ in used if leverarms.pose_deg[j] > sd.max_pose_deg]
        used = [(j, m) for j, m in used if j not in bent]
    use = [j for j, _ in used]
    wmat = {j: whiten(j) for j in use}
    flex_obs = []  # (parameter indices, observed values, whitening) per chain
    if flex_arms is not None:
        for c, v in flex_arms.values.items():
            mod = MODULE_NAMES[1 + CHAINS.index(c)]
            idx = [lay.names.index(f"bone.{c}.0"), lay.names.index(f"sensor.{mod}.x"),
                   lay.names.index(f"sensor.{mod}.z")]  # fmt: skip
            cov = flex_arms.cov[c] + np.eye(3) * sd.model_floor_m**2
            flex_obs.append((idx, v, np.linalg.inv(np.linalg.cholesky(cov))))
    spread_obs = []  # (sensor y index, observed m, sd m): the sideways offset only (the
    # spread's lever along x, through the small centripetal term, is weaker than the flex's)
    if spread_arms is not None:
        for c, v in spread_arms.values.items():
            mod = MODULE_NAMES[1 + CHAINS.index(c)]
            s_y = float(np.sqrt(spread_arms.cov[c][1, 1] + sd.model_floor_m**2))
            spread_obs.append((lay.names.index(f"sensor.{mod}.y"), float(v[1]), s_y))

    def residuals(x: np.ndarray) -> np.ndarray:
        d = predict(x)
        out = [(x - lay.mean) / lay.sd]
        out += [wmat[j] @ (d[j - 1] - leverarms.positions[j]) for j in use]
        out.append(np.array([(length_of(x, w) - v) / s for w, v, s in lengths]))
        out += [wf @ (x[idx] - v) for idx, v, wf in flex_obs]
        out.append(np.array([(x[i] - v) / s for i, v, s in spread_obs]))
        return np.concatenate(out)

    sol = scipy.optimize.least_squares(residuals, x0, method="lm", x_scale=lay.sd)
    x = sol.x
    mcp, cmc, bones, pos = lay.unpack(x)
    try:
        geom = HandGeometry(
            {f: tuple(mcp[f]) for f in FINGERS}, tuple(cmc), {c: tuple(bones[c]) for c in CHAINS}
        )
    except ProfileError as e:
        raise CalibrationError(f"the lever-arm geometry is not a valid hand: {e}") from e
    try:
        post = np.sqrt(np.diag(np.linalg.inv(sol.jac.T @ sol.jac)))
    except np.linalg.LinAlgError:
        post = np.full(len(x), np.nan)
    psd = dict(zip(lay.names, post.tolist(), strict=True))
    d = predict(x)
    fit_mm = (
        float(np.sqrt(np.mean([(d[j - 1] - leverarms.positions[j]) ** 2 for j in use])) * 1e3)
        if use
        else float("nan")
    )
    mcp_idx = [k for k, nm in enumerate(lay.names) if nm.startswith(("mcp.", "cmc."))]
    figs = {
        "modules_used": float(len(use)),
        "fit_rms_mm": fit_mm,
        "innovation_max_sigma": float(max(m for _, m in used + dropped)),
        "mcp_change_max_mm": float(np.abs(x[mcp_idx] - lay.mean[mcp_idx]).max() * 1e3),
        "mcp_sd_mm": float(np.mean(post[mcp_idx]) * 1e3),
        "mcp_prior_sd_mm": float(np.mean(lay.sd[mcp_idx]) * 1e3),
    }
    reasons = []
    if dropped:
        reasons.append("not used (disagree with the measured hand): " + ", ".join(
            f"{MODULE_NAMES[j]} ({m:.1f} sigma)" for j, m in dropped))  # fmt: skip
    if bent:
        reasons.append("not used (turned away from the flat pose during the shake: a bent "
                       "finger or a loose module): " + ", ".join(
            f"{MODULE_NAMES[j]} ({leverarms.pose_deg[j]:.1f} deg)" for j in bent))  # fmt: skip
    reason = "; ".join(reasons)
    quality = Quality("leverarm.geometry", True, figs, reason)
    return GeometryFit(geom, pos.copy(), quality, psd, tuple(MODULE_NAMES[j] for j in use))


# ------------------------------------------------------------------------------ flex arms


@dataclass(frozen=True)
class FlexArmParams:
    """Settings of the flex-motion fit (:func:`estimate_flex_arms`). ``window``: samples of
    the Savitzky-Golay differentiator of the model's motion (odd; the measured accelerations
    are not smoothed, so the model must not be either); ``share_sd``: prior sd of the take's
    constant change of the first flexion's share of MCP + PIP from the coupling prior (a
    person's own split); ``scale_sd``: prior sd of the flexion's gyro scale error;
    ``se_inflation``: standard errors multiplied by this (smoothed samples are correlated);
    ``max_rms_ms2``: largest residual rms for a chain to be used; ``min_rate_dps``: rms
    flexion rate below which a chain is not used (it did not flex)."""

    window: int = 7
    share_sd: float = 0.15
    scale_sd: float = 0.02
    se_inflation: float = 3.0
    max_rms_ms2: float = 0.15
    min_rate_dps: float = 20.0
    fit_scale: bool = True


DEFAULT_FLEXARM = FlexArmParams()


@dataclass(frozen=True)
class FlexArmEstimate:
    """Per chain (``CHAINS`` names, the used ones): ``values[c]`` (3,) m, the chain's first
    bone length and its module's x and z position on the second bone (segment frame), from
    the flex take's accelerations; ``cov[c]`` (3, 3) m^2; ``share_change[c]`` the fitted
    change of the first flexion's share; ``quality`` (figures per chain, the chains not used
    and why in the reason)."""

    values: dict[str, np.ndarray]
    cov: dict[str, np.ndarray]
    share_change: dict[str, float]
    quality: Quality


def _ry_cols(beta: np.ndarray) -> np.ndarray:
    """(N, 3, 3) Ry(beta) (flexion: +x toward -z)."""
    c, s = np.cos(beta), np.sin(beta)
    z, o = np.zeros_like(beta), np.ones_like(beta)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1),
                     np.stack([-s, z, c], -1)], -2)  # fmt: skip


def estimate_flex_arms(
    take: PoseSegment,
    gyro_bias: np.ndarray,
    accel_fits: list[AccelEstimate] | None,
    mounts: np.ndarray,
    flex_functions,
    params: FlexArmParams = DEFAULT_FLEXARM,
) -> FlexArmEstimate:
    """Each chain's first bone length and its module's position on the second bone from the
    ``flex`` take: the hand rests while the fingers curl and stretch, so each chain module
    moves about its MCP (thumb: CMC) and PIP (thumb MCP) joints and its accelerometer feels
    the lever of both. Model, per chain, in the module's segment frame (bone 1 at cumulative
    flexion ``u``, bone 0 at the coupling's first flexion ``f1(u)``, H fixed)::

        f(t) = Ry(u)^T [L0 d2/dt2 (Ry(f1) x) + d2/dt2 (Ry(u)) s] + Ry(u)^T f_hand + c + e x f

    with ``u`` integrated from the two gyroscopes (hand and module, bias-corrected, in their
    segments), ``f_hand`` the hand module's specific force in H (gravity), ``c`` an offset
    and ``e`` a small misalignment (both nuisances), and two nonlinear nuisances with priors:
    a gyro scale error of ``u`` and a constant change of the first flexion's share
    (``flex1 = f1(u) + dm u``). Linear least squares for (L0, s_x, s_z, c, e) inside a
    Gauss-Newton over (scale, dm). ``flex_functions``: ``(u (..., 5)) -> (flex1, flex3)``
    (``oolglove.solver.chains.ChainSetup.flex_functions``, the tracker's coupling);
    ``mounts`` (6, 4) wxyz ``q_segment_sensor``. Modules not on their chain's second bone
    are left out (the model needs it)."""
    from oolglove.hand.names import CHAINS as _CHAINS

    if not isinstance(take, PoseSegment):
        raise CalibrationError(f"take: expected a PoseSegment, got {take!r}")
    if not (np.isfinite(take.accel).all() and np.isfinite(take.gyro).all()):
        raise CalibrationError(f"{take.name}: a module is missing (NaN) during the take")
    w = int(params.window) | 1
    t = np.asarray(take.t, float)
    n = len(t)
    if n < 6 * w:
        q = Quality("flexarm", True, {"duration_s": float(t[-1] - t[0])},
                    "not used: the flex take is too short")  # fmt: skip
        return FlexArmEstimate({}, {}, {}, q)
    dt = float(np.median(np.diff(t)))
    acc = take.accel
    if accel_fits is not None:
        acc = np.stack([accel_fits[i].correct(acc[:, i]) for i in range(N_MODULES)], 1)
    m = rotations.to_matrix(np.asarray(mounts, float))  # (6, 3, 3) S -> segment
    f_seg = np.einsum("jab,njb->nja", m, acc)
    w_seg = np.einsum("jab,njb->nja", m, take.gyro - np.asarray(gyro_bias, float))
    keep = slice(2 * w, n - 2 * w)
    f_hand = f_seg[:, 0]
    lo_ = slice(0, max(w, int(0.2 / dt)))
    values, covs, shares, figs, skipped = {}, {}, {}, {}, []
    for j in range(1, N_MODULES):
        chain = _CHAINS[j - 1]
        rate = w_seg[:, j, 1] - w_seg[:, 0, 1]
        rate_dps = float(np.sqrt(np.mean(rate**2)) / DEG)
        if rate_dps < params.min_rate_dps:
            skipped.append(f"{chain} (did not flex: {rate_dps:.0f} deg/s)")
            continue
        integ = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t))])
        # the flexion at the start: gravity's angle in the x-z plane, hand versus module,
        # less what the gyros say the finger turned since the take began
        fh, fs = f_hand[lo_], f_seg[lo_, j]
        u0 = float(np.mean(np.arctan2(fh[:, 0], fh[:, 2]) - np.arctan2(fs[:, 0], fs[:, 2])
                           - integ[lo_]))  # fmt: skip
        x, cov, rms, k, dm = _fit_flex_chain(j - 1, integ, u0, f_seg[:, j], f_hand, keep, dt,
                                             flex_functions, params)  # fmt: skip
        se = np.sqrt(np.diag(cov)) * 1e3
        figs.update({f"{chain}.rms_ms2": rms, f"{chain}.l0_se_mm": float(se[0]),
                     f"{chain}.share_change": float(dm), f"{chain}.scale": float(k)})  # fmt: skip
        if rms > params.max_rms_ms2:
            skipped.append(f"{chain} (residual {rms:.2f} m/s^2)")
            continue
        values[chain], covs[chain], shares[chain] = x[:3].copy(), cov, float(dm)
    figs["chains_used"] = float(len(values))
    reason = ("not used: " + ", ".join(skipped)) if skipped else ""
    return FlexArmEstimate(values, covs, shares, Quality("flexarm", True, figs, reason))


def _fit_flex_chain(c, integ, u0, f_mod, f_hand, keep, dt, flex_functions, params):
    """One chain of :func:`estimate_flex_arms`: (x (9,), cov (3, 3) of x[:3], rms, scale,
    share change). ``c`` the chain index; ``integ`` (N,) the flexion integrated from the
    gyros; ``f_mod``, ``f_hand`` (N, 3) the module's (segment frame) and the hand's (H)
    specific forces."""
    from oolglove.hand.coupling import split_within_limits

    w = int(params.window) | 1
    fj = f_mod[keep]

    def design(k: float, dm: float):
        u = u0 + (1.0 + k) * integ
        uu = np.repeat(u[:, None], 5, 1)
        f1 = flex_functions(uu)[0][:, c] + dm * u
        f1 = split_within_limits(uu, np.repeat(f1[:, None], 5, 1))[:, c]
        r1 = _ry_cols(u)
        a0 = np.stack([np.cos(f1), np.zeros_like(f1), -np.sin(f1)], -1)
        a0dd = scipy.signal.savgol_filter(a0, w, 3, deriv=2, delta=dt, axis=0)
        r1dd = scipy.signal.savgol_filter(r1, w, 3, deriv=2, delta=dt, axis=0)
        r1t = np.swapaxes(r1, -1, -2)[keep]
        g = np.einsum("nab,nb->na", r1t, f_hand[keep])
        col_l0 = np.einsum("nab,nb->na", r1t, a0dd[keep])
        rs = np.einsum("nab,nbc->nac", r1t, r1dd[keep])
        cols = [col_l0, rs[:, :, 0], rs[:, :, 2]]
        cols += [np.broadcast_to(np.eye(3)[i], g.shape) for i in range(3)]
        cols += [-_skew(g)[:, :, i] for i in range(3)]
        if params.fit_scale:  # the accelerometer's in-plane scale and shear errors
            z0 = np.zeros(len(g))
            cols += [np.stack([g[:, 0], z0, z0], -1), np.stack([z0, z0, g[:, 2]], -1),
                     np.stack([g[:, 2], z0, g[:, 0]], -1)]  # fmt: skip
        return np.stack(cols, -1).reshape(-1, len(cols)), (fj - g).reshape(-1)

    def solve(k: float, dm: float):
        a, y = design(k, dm)
        x, _, _, _ = scipy.linalg.lstsq(a, y)
        return x, y - a @ x, a

    _, r, _ = solve(0.0, 0.0)
    sigma = max(float(np.sqrt(np.mean(r**2))), 1e-4)

    def vp(z: np.ndarray) -> np.ndarray:
        _, rr, _ = solve(z[0], z[1])
        return np.concatenate([rr / sigma, [z[0] / params.scale_sd, z[1] / params.share_sd]])

    sol = scipy.optimize.least_squares(vp, np.zeros(2), method="lm", diff_step=1e-3)
    k, dm = (float(v) for v in sol.x)
    x, r, a = solve(k, dm)

    def model(kk: float, dd: float) -> np.ndarray:  # the prediction at x, less the data
        aa, yy = design(kk, dd)
        return aa @ x - yy

    eps = 1e-4  # the nonlinear nuisances' columns by central differences
    jk = (model(k + eps, dm) - model(k - eps, dm)) / (2 * eps)
    jd = (model(k, dm + eps) - model(k, dm - eps)) / (2 * eps)
    full = np.concatenate([a, jk[:, None], jd[:, None]], 1)
    s2 = float(r @ r) / max(len(r) - full.shape[1], 1)
    info = full.T @ full / s2
    info[-2, -2] += 1.0 / params.scale_sd**2
    info[-1, -1] += 1.0 / params.share_sd**2
    cov = np.linalg.pinv(info)[:3, :3] * params.se_inflation**2
    return x, cov, float(np.sqrt(np.mean(r**2))), k, dm
