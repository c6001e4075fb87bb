"""Gyroscope sensitivity matrices from the turns between still poses.

Between two still poses the whole hand turns (the wizard's ``turn_<k>`` segments,
:mod:`calibration.wizard`). Per module, gravity is fixed in the world, so the still gravity
direction at the turn's end, carried back through the turn by the corrected rate, must equal
the one at its start: each turn gives two constraints on the module's gyro matrix (the gyro
part of Tedaldi et al., ICRA 2014, "A robust and easy to implement method for IMU
calibration without external equipments").

Model (the profile's, ``ImuMount.gyro_matrix``): ``gyro_meas = M @ omega + bias``, rows =
output axis, omega rad/s in the sensor frame S; the fit is on ``A = M^-1`` (9 terms), the
corrected rate ``omega = A @ (gyro_meas - bias)`` with ``bias`` the still gyro bias.

Per module and turn (sample times t_0..t_N, s):

* ``R(t)`` (S at t -> S at t_0) integrated sample by sample from the corrected rate
  (quaternions, midpoint rate per interval, a parallel prefix product over the samples);
* ``u0``, ``u1``: the direction of the corrected accelerometer's mean of ``R(t) a(t)`` over
  the turn's still start and end (the leading and trailing samples turning slower than
  :attr:`TurnParams.still_dps`, at most :attr:`TurnParams.window_s` each; both in S at t_0:
  rotating each sample into t_0's frame makes a small motion inside a window harmless);
* residual ``r = u1 - u0`` (3,), about the angle in radians between the two directions,
  with a per-component sd of ``sqrt(2) * direction_sd_deg`` (each direction is good to
  about 0.2-0.3 deg: the accelerometer's unmodelled scale and cross-axis errors);
* Jacobian (first order): a change ``dA`` rotates the end by ``phi(t) = integral of R(t)
  dA m(t) dt`` (``m = gyro_meas - bias``) in t_0's frame, so ``dr = -[u1]x mean_W1(phi) +
  [u0]x mean_W0(phi)``.

Gauss-Newton on the 9 terms of ``A`` with a Gaussian prior (sd :attr:`TurnParams.prior_sd`,
:attr:`TurnParams.prior_scale_sd` on the diagonal) toward the identity, all modules at once.
Then each used turn's *deletion* residual (the residual predicted by the fit without that
turn, against its predicted covariance) is tested: the worst turn with chi^2 (2 dof) above
:attr:`TurnParams.chi2_max` (the module moved on the hand, the hand was not still at an end)
is left out and named, and the fit is redone (on clean autopilot sessions the deletion chi^2
averages 1.6, at most 12.8 over 240 turns; a module slipping 5 deg on the hand within one of
the wizard's turns is left out in 37 of 40 cases, 3 deg in 25 of 40, 2 deg in 7 of 40: a
smaller slip, or one about gravity, stays in the fit). A turn that turned less than
:attr:`TurnParams.min_turn_deg`, or is not still for :attr:`TurnParams.min_still_s` at an
end, is left out too. With fewer than :attr:`TurnParams.min_turns` usable turns
the fit is not run (passed, the reason says so, ``M`` = identity, ``profile_matrix`` None).

Which terms are observed: a turn about a sensor axis ``n`` constrains the column ``M n``
(its scale and its cross-axis tilt across gravity, not the tilt toward it). The wizard's
five turns (three about the hand's x, one about z, one about y) pin the x column best
(posterior sd ~0.25 %), the y and z columns' terms seen by one turn each at ~0.4 %, and
leave one term of each of those near the prior (``std_error`` shows which; the quality's
``observed_terms`` counts the terms whose posterior sd is under half the prior's: 4 on the
autopilot's wizard sessions, 8 with the twelve faces of :mod:`calibration.simsession`).

Frame: the directions come from the corrected accelerometer, so ``M`` is found in *its*
frame; an accelerometer whose cross-axis matrix is not symmetric (the six-face fit finds only
the symmetric part) is rotated by its antisymmetric part (~0.3 % for a BMI270) from S, and
``M`` with it: the frame the rest of the profile (the mounts, from the same accelerometer)
lives in.

Quality (``gyro_matrix.<module>``): figures ``turns`` (used), ``rms_before_deg`` /
``rms_after_deg`` (the residual angle at ``M = I`` / at the fit, over the used turns),
``worst_sd_pct`` (the largest posterior sd of a term of ``M``, %), ``observed_terms``,
``max_term_pct`` (the largest ``|M - I|`` term, %); the reason names every turn left out and
why. It fails only when a term of ``M - I`` exceeds :attr:`TurnParams.max_term` (no MEMS
gyroscope is that far off: bad data); then ``profile_matrix`` is None.

Measured (8 autopilot sessions of the normal wizard, BMI270 errors: scale sd 0.4 %, cross-axis
0.7 %): the rms of ``M - M_true`` over the 9 terms 0.62 % -> 0.46 % (diagonal 0.43 % ->
0.34 %); the tracker's keypoint error ratio (estimated / true profile, grasp and typing) 3.59
-> 3.47 with these matrices (3.35 with the true ones), 2.12 -> 1.98 (1.84) on the true
geometry. About 0.2 s for 6 modules x 5 turns.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from calibration.session import CalibrationError, PoseSegment, Quality
from oolglove import rotations
from oolglove.hand.names import MODULE_NAMES, N_MODULES

DEG = np.pi / 180.0


@dataclass(frozen=True)
class TurnParams:
    """Settings of :func:`estimate_gyro_matrices`.

    ``window_s``: the most seconds at each end of a turn over which the still gravity
    direction is averaged (the leading and trailing runs of samples turning slower than
    ``still_dps`` deg/s, smoothed over 5 samples; each must last ``min_still_s`` s);
    ``direction_sd_deg``: sd (deg, per tangent component) of one still gravity
    direction; ``prior_sd``: sd (fraction) of each term of ``A`` about the identity
    (``prior_scale_sd``: of the diagonal terms, None: ``prior_sd``; defaults: about a
    BMI270-class datasheet's sensitivity tolerance, 0.4 %, and cross-axis, up to 2 % max,
    with a margin; on the autopilot's sessions the 0.5 % scale prior halved the tracker's
    loss against the true matrices where 1 % took a third);
    ``min_turns``: fewest usable turns to run the fit; ``min_turn_deg``: a turn that turned
    less (deg) is left out; ``chi2_max``: deletion chi^2 (2 dof) above which a turn is left
    out; ``max_term``: largest plausible ``|M - I|`` term (fraction; beyond it the
    estimate fails); ``iterations``: most Gauss-Newton steps per fit."""

    window_s: float = 0.4
    still_dps: float = 2.0
    min_still_s: float = 0.1
    direction_sd_deg: float = 0.25
    prior_sd: float = 0.01
    prior_scale_sd: float | None = 0.005
    min_turns: int = 3
    min_turn_deg: float = 20.0
    chi2_max: float = 16.0
    max_term: float = 0.05
    iterations: int = 8


DEFAULT_TURNS = TurnParams()


@dataclass(frozen=True)
class GyroMatrixEstimate:
    """One module's gyro matrix: ``matrix`` M (3, 3) (``gyro_meas = M @ omega + bias``, rows
    = output axis, S frame), ``std_error`` (3, 3) its posterior 1-sigma per term (fraction),
    ``turns_used`` the names of the turns in the fit, ``left_out`` name -> why for the turns
    left out, ``residual_deg`` name -> the turn's residual after the fit (deg), ``ran``
    whether the fit ran (False: fewer than ``min_turns`` usable turns, M = identity) and
    the quality (``gyro_matrix.<module>``)."""

    module: int
    matrix: np.ndarray
    std_error: np.ndarray
    quality: Quality
    turns_used: tuple[str, ...] = ()
    left_out: dict[str, str] = field(default_factory=dict)
    residual_deg: dict[str, float] = field(default_factory=dict)
    ran: bool = False

    @property
    def profile_matrix(self) -> tuple[tuple[float, float, float], ...] | None:
        """M for ``ImuMount.gyro_matrix``: None when the fit did not run or failed."""
        if not (self.ran and self.quality.passed):
            return None
        return tuple(tuple(float(v) for v in row) for row in self.matrix)


@dataclass
class _Turns:
    """Turns stacked and padded to one length: K turns, N samples, 6 modules."""

    names: list[str]
    dt: np.ndarray  # (K, N-1) s, 0 on padding
    m: np.ndarray  # (K, N, 6, 3) rad/s, gyro - bias, 0 on padding
    acc: np.ndarray  # (K, N, 6, 3) m/s^2, corrected accel, 0 on padding
    w0: np.ndarray  # (K, N, 6) weights of the start window (sum 1 where ok)
    w1: np.ndarray  # (K, N, 6) weights of the end window (sum 1 where ok)
    last: np.ndarray  # (K,) index of the last sample
    ok: np.ndarray  # (K, 6) bool: still at both ends
    why: dict[tuple[int, int], str]  # (turn, module) -> reason where not ok


def _still_run(still: np.ndarray, t: np.ndarray, window_s: float) -> np.ndarray:
    """(N, 6) bool: the leading run of ``still`` (N, 6), at most ``window_s`` long."""
    run = np.cumprod(still, axis=0).astype(bool)
    return run & (t <= t[0] + window_s)[:, None]


def _prepare(turns, bias, accel_fits, p: TurnParams) -> _Turns:
    names = [s.name for s in turns]
    n = max(len(s) for s in turns)
    k = len(turns)
    dt = np.zeros((k, n - 1))
    m = np.zeros((k, n, N_MODULES, 3))
    acc = np.zeros((k, n, N_MODULES, 3))
    w0, w1 = np.zeros((k, n, N_MODULES)), np.zeros((k, n, N_MODULES))
    ok = np.zeros((k, N_MODULES), bool)
    why: dict[tuple[int, int], str] = {}
    for j, s in enumerate(turns):
        ln = len(s)
        dt[j, : ln - 1] = np.diff(s.t)
        m[j, :ln] = s.gyro - bias
        if accel_fits is None:
            acc[j, :ln] = s.accel
        else:
            acc[j, :ln] = np.stack([accel_fits[i].correct(s.accel[:, i]) for i in range(6)], 1)
        # the still ends: the leading and trailing runs of samples whose rate (smoothed over
        # 5 samples) is under still_dps, each at most window_s long; the end of a move is
        # left out (its angular acceleration tilts the accelerometer's "gravity")
        rate = np.linalg.norm(s.gyro - bias, axis=-1)
        kern = np.ones(5) / 5
        rate = np.stack([np.convolve(rate[:, i], kern, "same") for i in range(6)], 1)
        still = rate < p.still_dps * DEG
        a = _still_run(still, s.t, p.window_s)
        b = _still_run(still[::-1], -s.t[::-1], p.window_s)[::-1]
        for i in range(N_MODULES):
            short = [
                end
                for end, win in (("start", a[:, i]), ("end", b[:, i]))
                if win.sum() < 3 or float(np.ptp(s.t[win])) < p.min_still_s
            ]
            if short:
                why[j, i] = f"not still for {p.min_still_s:g} s at its {' and '.join(short)}"
                continue
            ok[j, i] = True
            w0[j, :ln, i] = a[:, i] / a[:, i].sum()
            w1[j, :ln, i] = b[:, i] / b[:, i].sum()
    last = np.array([len(s) - 1 for s in turns])
    return _Turns(names, dt, m, acc, w0, w1, last, ok, why)


def _integrate(tr: _Turns, a_mat: np.ndarray) -> np.ndarray:
    """R(t) (K, N, 6, 3, 3): S at t -> S at the turn's start, for A (6, 3, 3)."""
    w = np.einsum("mij,knmj->knmi", a_mat, tr.m)
    mid = 0.5 * (w[:, 1:] + w[:, :-1]) * tr.dt[:, :, None, None]
    x = rotations.from_rotvec(mid)  # (K, N-1, 6, 4) body-frame increments
    s = 1
    while s < x.shape[1]:  # inclusive prefix product, earlier factors on the left
        x[:, s:] = rotations.multiply(x[:, :-s], x[:, s:])
        s *= 2
    ident = np.broadcast_to(rotations.IDENTITY, (x.shape[0], 1, *x.shape[2:]))
    q = rotations.normalize(np.concatenate([ident, x], axis=1))
    return rotations.to_matrix(q)


def _skew(v: np.ndarray) -> np.ndarray:
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack(
        [np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2
    )


def _residuals(tr: _Turns, a_mat: np.ndarray, jacobian: bool = True):
    """(r (K, 6, 3), J (K, 6, 3, 9) or None, turn angle (K, 6) rad) at A (6, 3, 3)."""
    rot = _integrate(tr, a_mat)
    grav = np.einsum("knmij,knmj->knmi", rot, tr.acc)
    u0 = np.einsum("knm,knmi->kmi", tr.w0, grav)
    u1 = np.einsum("knm,knmi->kmi", tr.w1, grav)
    with np.errstate(invalid="ignore", divide="ignore"):
        u0 = u0 / np.linalg.norm(u0, axis=-1, keepdims=True)
        u1 = u1 / np.linalg.norm(u1, axis=-1, keepdims=True)
    u0, u1 = np.nan_to_num(u0), np.nan_to_num(u1)
    r = u1 - u0
    r_end = rot[np.arange(len(tr.last)), tr.last]  # (K, 6, 3, 3)
    angle = np.arccos(np.clip((np.trace(r_end, axis1=-2, axis2=-1) - 1) / 2, -1.0, 1.0))
    if not jacobian:
        return r, None, angle
    # phi(t) = integral of R(t) dA m(t) dt: d phi_i / d A_jl = integral of R_ij m_l dt
    f = np.einsum("knmij,knml->knmijl", rot, tr.m).reshape(*rot.shape[:3], 3, 9)
    inc = 0.5 * (f[:, 1:] + f[:, :-1]) * tr.dt[:, :, None, None, None]
    cum = np.concatenate([np.zeros_like(f[:, :1]), np.cumsum(inc, axis=1)], axis=1)
    phi0 = np.einsum("knm,knmia->kmia", tr.w0, cum)
    phi1 = np.einsum("knm,knmia->kmia", tr.w1, cum)
    jac = -_skew(u1) @ phi1 + _skew(u0) @ phi0
    return r, jac, angle


def _prior_sd(p: TurnParams) -> np.ndarray:
    """(9,) prior sd of the terms of A (row-major)."""
    sd = np.full((3, 3), p.prior_sd)
    sd[np.diag_indices(3)] = p.prior_sd if p.prior_scale_sd is None else p.prior_scale_sd
    return sd.reshape(9)


def _fit(tr: _Turns, use: np.ndarray, p: TurnParams):
    """Gauss-Newton over the used turns (use (K, 6)): (A (6, 3, 3), r, J, H (6, 9, 9))."""
    a0 = np.tile(np.eye(3).reshape(9), (N_MODULES, 1))
    a = a0.copy()
    var_r = 2.0 * (p.direction_sd_deg * DEG) ** 2
    wu = use.astype(float)[..., None, None]
    prior = np.diag(1.0 / _prior_sd(p) ** 2)
    for _ in range(p.iterations):
        r, jac, _ = _residuals(tr, a.reshape(-1, 3, 3))
        jw = jac * wu
        h = np.einsum("kmia,kmib->mab", jw, jac) / var_r + prior
        g = np.einsum("kmia,kmi->ma", jw, r) / var_r + (a - a0) @ prior
        step = -np.linalg.solve(h, g[..., None])[..., 0]
        a = a + step
        if float(np.abs(step).max()) < 1e-9:
            break
    r, jac, _ = _residuals(tr, a.reshape(-1, 3, 3))
    jw = jac * wu
    h = np.einsum("kmia,kmib->mab", jw, jac) / var_r + prior
    return a.reshape(-1, 3, 3), r, jac, h


def _deletion_chi2(r, jac, h, use, var_r) -> np.ndarray:
    """(K, 6) chi^2 of each used turn's residual predicted without it (0 where unused)."""
    own = np.einsum("kmia,kmib->kmab", jac, jac) / var_r
    h_del = h[None] - own  # (K, 6, 9, 9)
    step = np.linalg.solve(h_del, (np.einsum("kmia,kmi->kma", jac, r) / var_r)[..., None])
    r_del = r + np.einsum("kmia,kma->kmi", jac, step[..., 0])
    cov = var_r * np.eye(3) + jac @ np.linalg.solve(h_del, np.swapaxes(jac, -1, -2))
    chi2 = np.einsum("kmi,kmi->km", r_del, np.linalg.solve(cov, r_del[..., None])[..., 0])
    return np.where(use, chi2, 0.0)


def _check_inputs(turns, gyro_bias, accel_fits) -> tuple[list[PoseSegment], np.ndarray]:
    if isinstance(turns, PoseSegment):
        raise CalibrationError("turns: expected a sequence of PoseSegment, got one segment")
    turns = list(turns)
    for k, s in enumerate(turns):
        if not isinstance(s, PoseSegment):
            raise CalibrationError(f"turns[{k}]: expected a PoseSegment, got {type(s).__name__}")
    names = [s.name for s in turns]
    if len(set(names)) != len(names):
        raise CalibrationError(f"turns: names must be unique, got {names}")
    bias = getattr(gyro_bias, "bias", gyro_bias)
    try:
        bias = np.asarray(bias, float)
    except (TypeError, ValueError) as e:
        raise CalibrationError(f"gyro_bias: not a numeric array ({e})") from None
    if bias.shape != (N_MODULES, 3):
        raise CalibrationError(
            f"gyro_bias: expected shape ({N_MODULES}, 3) rad/s (modules, xyz), got {bias.shape}"
        )
    if not np.all(np.isfinite(bias)):
        raise CalibrationError("gyro_bias: contains NaN or inf (the flat pose's bias failed?)")
    if float(np.abs(bias).max()) > 0.5:
        raise CalibrationError(
            f"gyro_bias: {float(np.abs(bias).max()):.3g} rad/s is no MEMS bias: it must be in "
            f"rad/s (is it in deg/s?)"
        )
    if accel_fits is not None:
        fits = list(accel_fits)
        if len(fits) != N_MODULES or not all(hasattr(f, "correct") for f in fits):
            raise CalibrationError(
                f"accel_fits: expected {N_MODULES} accelerometer fits (AccelEstimate) or None, "
                f"got {len(fits)} item(s)"
            )
        for i, f in enumerate(fits):
            mat = np.asarray(f.matrix, float)
            if not (np.all(np.isfinite(mat)) and np.all(np.isfinite(np.asarray(f.bias, float)))):
                raise CalibrationError(f"accel_fits[{i}]: matrix or bias is NaN (a failed fit)")
    return turns, bias


def estimate_gyro_matrices(
    turns: Sequence[PoseSegment],
    gyro_bias,
    accel_fits=None,
    params: TurnParams = DEFAULT_TURNS,
) -> list[GyroMatrixEstimate]:
    """The gyro matrix of each of the 6 modules from ``turns`` (see the module docstring).

    ``turns``: PoseSegments (t s, accel m/s^2, gyro rad/s in each sensor frame S), each
    beginning and ending with the hand still (the wizard's ``turn_<k>``); ``gyro_bias``
    (6, 3) rad/s or a :class:`calibration.still.GyroBiasEstimate`; ``accel_fits``: the 6
    accelerometer fits (:class:`calibration.accel.AccelEstimate`) or None (raw accel).
    Raises :class:`CalibrationError` for bad input (not segments, a bias of the wrong shape
    or NaN, the wrong number of fits); data that cannot be used is reported in the
    qualities, not raised."""
    turns, bias = _check_inputs(turns, gyro_bias, accel_fits)
    p = params
    var_r = 2.0 * (p.direction_sd_deg * DEG) ** 2
    left: list[dict[str, str]] = [{} for _ in range(N_MODULES)]
    if not turns:
        return [_not_run(i, [], left[i], p) for i in range(N_MODULES)]
    tr = _prepare(turns, bias, accel_fits, p)
    for (j, i), why in tr.why.items():
        left[i][tr.names[j]] = why
    r_id, _, angle = _residuals(tr, np.tile(np.eye(3), (N_MODULES, 1, 1)), jacobian=False)
    use = tr.ok.copy()
    small = use & (angle < p.min_turn_deg * DEG)
    for j, i in zip(*np.nonzero(small), strict=True):
        left[i][tr.names[j]] = f"turned only {angle[j, i] / DEG:.1f} deg (< {p.min_turn_deg:g})"
    use &= ~small
    while True:
        a, r, jac, h = _fit(tr, use, p)
        chi2 = _deletion_chi2(r, jac, h, use, var_r)
        worst = np.argmax(chi2, axis=0)
        drop = [
            i
            for i in range(N_MODULES)
            if use[:, i].sum() >= p.min_turns and chi2[worst[i], i] > p.chi2_max
        ]
        if not drop:
            break
        for i in drop:
            j = int(worst[i])
            use[j, i] = False
            ang = np.linalg.norm(r[j, i]) / DEG
            left[i][tr.names[j]] = (
                f"inconsistent with the other turns (residual {ang:.2f} deg, chi2 "
                f"{chi2[j, i]:.3g} > {p.chi2_max:g}: the module moved on the hand or the hand "
                f"was not still at an end)"
            )
    out = []
    for i in range(N_MODULES):
        names = [tr.names[j] for j in range(len(tr.names)) if use[j, i]]
        if len(names) < p.min_turns:
            out.append(_not_run(i, names, left[i], p))
            continue
        out.append(_estimate(i, a[i], r[:, i], r_id[:, i], h[i], use[:, i], tr.names, left[i], p))
    return out


def _angle_deg(r: np.ndarray) -> np.ndarray:
    return 2.0 * np.arcsin(np.clip(np.linalg.norm(r, axis=-1) / 2.0, 0.0, 1.0)) / DEG


def _estimate(i, a, r, r_id, h, use, names, left, p: TurnParams) -> GyroMatrixEstimate:
    mat = np.linalg.inv(a)
    cov_a = np.linalg.inv(h)
    k = -np.kron(mat, mat.T)  # vec(dM) = -(M kron M^T) vec(dA), row-major vec
    se = np.sqrt(np.clip(np.diag(k @ cov_a @ k.T), 0.0, None)).reshape(3, 3)
    sd_a = np.sqrt(np.clip(np.diag(cov_a), 0.0, None))
    after, before = _angle_deg(r[use]), _angle_deg(r_id[use])
    figs = {
        "turns": float(use.sum()),
        "rms_before_deg": float(np.sqrt(np.mean(before**2))),
        "rms_after_deg": float(np.sqrt(np.mean(after**2))),
        "worst_sd_pct": float(se.max() * 100.0),
        "observed_terms": float(np.sum(sd_a < 0.5 * _prior_sd(p))),
        "max_term_pct": float(np.abs(mat - np.eye(3)).max() * 100.0),
    }
    notes = [f"left out {n}: {why}" for n, why in left.items()]
    passed = True
    if not np.all(np.isfinite(mat)) or figs["max_term_pct"] > p.max_term * 100.0:
        passed = False
        notes.insert(
            0,
            f"a term of M - I is {figs['max_term_pct']:.2g} % (> {p.max_term * 100:g} %): no "
            f"MEMS gyroscope is that far off; redo the turns holding the hand still at each end",
        )
    used = tuple(n for n, u in zip(names, use, strict=True) if u)
    resid = {n: float(v) for n, v in zip(used, after, strict=True)}
    q = Quality(f"gyro_matrix.{MODULE_NAMES[i]}", passed, figs, "; ".join(notes))
    return GyroMatrixEstimate(i, mat, se, q, used, dict(left), resid, True)


def _not_run(i: int, names, left, p: TurnParams) -> GyroMatrixEstimate:
    why = [f"not run: {len(names)} usable turn(s) of {p.min_turns} needed; gyro matrix left "
           f"at the identity"] + [f"left out {n}: {w}" for n, w in left.items()]  # fmt: skip
    figs = {"turns": float(len(names))}
    q = Quality(f"gyro_matrix.{MODULE_NAMES[i]}", True, figs, "; ".join(why))
    se = _prior_sd(p).reshape(3, 3)
    return GyroMatrixEstimate(i, np.eye(3), se, q, tuple(names), dict(left), {}, False)
