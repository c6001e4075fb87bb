"""Accelerometer bias, scale and cross-axis matrix from the six-face procedure.

The glove (or each module) is held still in six or more orientations (``face`` poses: each
axis up and down; six more tilted ones between them make the cross-axis terms observable).
At rest the true specific force has magnitude g, so for the sensor model of the profile
(``meas = M @ a + b``, DESIGN.md section 5; ``M`` scale on the diagonal, cross-axis off it)
every still mean ``m_k`` satisfies ``|A (m_k - b)| = g`` with ``A = M^-1``. Per module this
fits ``b`` (3) and ``A`` (diagonal: 3, or symmetric: 6 parameters) by nonlinear least
squares on ``r_k = |A (m_k - b)| - g`` (m/s^2). A rotation of ``A`` is not observable from
magnitudes (it is part of the mount), so the symmetric ``A`` is the estimate: for small
cross-axis errors ``M_est`` is the symmetric part of the true ``M``.

Quality per module: ``rms_ms2`` the residual rms over the poses (meaningful when ``dof`` =
poses - parameters > 0), ``cond`` the condition number of the Jacobian with the ``A``
columns scaled by g (so every column is in m/s^2): above :data:`MAX_COND` the poses do not
span enough directions (a face skipped, two faces the same) and the fit fails.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from calibration.session import CalibrationError, PoseSegment, Quality
from calibration.still import DEFAULT_STILL, StillParams, require_still

GRAVITY = 9.81  #: m/s^2, the simulator's and a typical local value (set your own: ``g``)
MAX_COND = 30.0  #: largest accepted Jacobian condition number (see the module docstring)
MAX_RMS = 0.05  #: largest accepted residual rms, m/s^2 (about 5 mg)
#: The same for the bias-only fit, whose model leaves the per-axis scale and cross-axis
#: errors out (0.4-1 % of g each: up to about 0.1 m/s^2 of residual).
MAX_RMS_BIAS_ONLY = 0.15
_SYM = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


@dataclass(frozen=True)
class AccelEstimate:
    """One module's fit: ``bias`` (3,) m/s^2, ``matrix`` M (3, 3) (``meas = M a + b``),
    ``scale`` its diagonal, and the quality."""

    bias: np.ndarray
    matrix: np.ndarray
    quality: Quality
    cross_axis: bool = False

    @property
    def scale(self) -> np.ndarray:
        return np.diag(self.matrix).copy()

    def correct(self, meas: np.ndarray) -> np.ndarray:
        """True specific force (..., 3) from measurements (..., 3), m/s^2."""
        return (np.asarray(meas) - self.bias) @ np.linalg.inv(self.matrix).T


def still_means(
    segments: Sequence[PoseSegment], params: StillParams = DEFAULT_STILL
) -> tuple[np.ndarray, list[Quality]]:
    """(K, 6, 3) mean accel over each segment's still window (segments that never held
    still are left out and reported in the returned qualities)."""
    means, quals = [], []
    for seg in segments:
        win, q = require_still(seg, params)
        quals.append(q)
        if q.passed:
            means.append(seg.accel[win.slice].mean(0))
    return np.array(means).reshape(-1, 6, 3), quals


def fit_ellipsoid(
    m: np.ndarray,
    cross_axis: bool = False,
    g: float = GRAVITY,
    name: str = "accel",
    bias_only: bool = False,
    matrix: np.ndarray | None = None,
) -> AccelEstimate:
    """Fit bias and matrix to still means ``m`` (K, 3) m/s^2 of one module (see the module
    docstring). ``bias_only``: the bias and one common scale (``A = s I``, 4 parameters), for
    the wizard's five still poses (too few for a diagonal ``A``); the per-axis scale errors
    (about 0.4 %) then stay in the bias along axes seen in one sense only. ``matrix``: the
    sensitivity matrix ``M`` (3, 3) known from an earlier calibration (a glove's sensor
    calibration, done off the hand): only the bias is fitted (3 parameters; the bias drifts
    between power-ups, the matrix does not). Raises :class:`CalibrationError` with fewer poses
    than parameters."""
    m = np.asarray(m, float)
    known = None
    if matrix is not None:
        known = np.asarray(matrix, float)
        if known.shape != (3, 3) or not np.isfinite(known).all():
            raise CalibrationError(f"{name}: a known matrix must be a finite (3, 3), got {known!r}")
        if np.linalg.cond(known) > 10.0:
            raise CalibrationError(
                f"{name}: the known matrix is not a sensitivity matrix "
                f"(condition {np.linalg.cond(known):.3g}, expected near 1)"
            )
        known = np.linalg.inv(known)
        cross_axis, bias_only = bool(np.any(known != np.diag(np.diag(known)))), False
    n_par = 3 if known is not None else 4 if bias_only else 3 + (6 if cross_axis else 3)
    if m.ndim != 2 or m.shape[1] != 3:
        raise CalibrationError(f"{name}: still means must be (K, 3), got {m.shape}")
    if len(m) < n_par:
        hint = "cross-axis needs 9, better 12" if cross_axis else "six faces"
        raise CalibrationError(
            f"{name}: {len(m)} still orientations for {n_par} parameters; hold the glove still "
            f"in at least {n_par} orientations ({hint})"
        )

    def unpack(p):
        if known is not None:
            return p[:3], known
        a = np.zeros((3, 3))
        if bias_only:
            a[np.diag_indices(3)] = p[3]
        elif cross_axis:
            for v, (i, j) in zip(p[3:], _SYM, strict=True):
                a[i, j] = a[j, i] = v
        else:
            a[np.diag_indices(3)] = p[3:]
        return p[:3], a

    def resid(p):
        b, a = unpack(p)
        return np.linalg.norm((m - b) @ a.T, axis=1) - g

    def jac(p):
        b, a = unpack(p)
        d = m - b
        u = d @ a.T
        un = u / np.linalg.norm(u, axis=1, keepdims=True)
        jb = -un @ a
        if known is not None:
            return jb
        if bias_only:
            cols = [np.sum(un * d, axis=1)]
        elif cross_axis:
            cols = [un[:, i] * d[:, j] + (un[:, j] * d[:, i] if i != j else 0) for i, j in _SYM]
        else:
            cols = [un[:, i] * d[:, i] for i in range(3)]
        return np.column_stack([jb, *cols])

    scale0 = [] if known is not None else [1.0] if bias_only else [1.0, 1.0, 1.0]
    n_cross = 3 if cross_axis and not bias_only and known is None else 0
    p0 = np.concatenate([np.zeros(3), scale0, np.zeros(n_cross)])
    sol = least_squares(resid, p0, jac=jac, method="lm", xtol=1e-12, ftol=1e-12)
    b, a = unpack(sol.x)
    j = jac(sol.x)
    j[:, 3:] /= g
    sv = np.linalg.svd(j, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    r = resid(sol.x)
    dof = len(m) - n_par
    rms = float(np.sqrt(np.mean(r**2)))
    figs = {"poses": float(len(m)), "dof": float(dof), "rms_ms2": rms, "cond": cond}
    passed, reason = True, ""
    if not np.isfinite(cond) or cond > MAX_COND:
        passed, reason = (
            False,
            (
                f"orientations too similar (condition {cond:.3g} > {MAX_COND}); "
                f"hold each axis up and down"
            ),
        )
    elif dof > 0 and rms > (limit := MAX_RMS_BIAS_ONLY if bias_only else MAX_RMS):
        passed, reason = False, f"residual {rms:.3g} m/s^2 > {limit} (moved during a face?)"
    try:
        mat = np.linalg.inv(a)
    except np.linalg.LinAlgError:
        mat = np.full((3, 3), np.nan)
        passed, reason = False, "singular fit"
    return AccelEstimate(b, mat, Quality(name, passed, figs, reason), cross_axis)


def estimate_accel(
    segments: Sequence[PoseSegment],
    cross_axis: bool | None = None,
    g: float = GRAVITY,
    params: StillParams = DEFAULT_STILL,
    bias_only: bool = False,
    matrices: Sequence[np.ndarray] | None = None,
) -> tuple[list[AccelEstimate], list[Quality]]:
    """Per module (6) accel fits from the ``face`` segments, and the still qualities of the
    faces. ``cross_axis``: fit the symmetric matrix (None: when there are >= 12 still
    orientations). ``bias_only``: bias and one common scale (>= 4 orientations; the wizard's
    five still poses). ``matrices``: six known sensitivity matrices (a sensor calibration):
    only the biases are fitted (>= 3 orientations)."""
    means, quals = still_means(segments, params)
    if matrices is not None and len(matrices) != 6:
        raise CalibrationError(f"matrices: six known accel matrices, got {len(matrices)}")
    if cross_axis is None:
        cross_axis = len(means) >= 12 and not bias_only
    n_par = 3 if matrices is not None else 4 if bias_only else 9 if cross_axis else 6
    if len(means) < n_par:
        raise CalibrationError(
            f"six-face procedure: only {len(means)} still orientations of {len(segments)} face "
            f"poses (need {n_par}); redo the faces that failed: "
            + "; ".join(q.reason for q in quals if not q.passed)
        )
    fits = [
        fit_ellipsoid(means[:, i], cross_axis, g, f"accel[{i}]", bias_only,
                      None if matrices is None else matrices[i])
        for i in range(6)
    ]  # fmt: skip
    return fits, quals
