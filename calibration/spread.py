"""Spread take: the fingers and the thumb spread apart and together, the hand resting.

Each chain then turns about its base's z axis (abduction: about the MCP, the thumb about the
CMC; :mod:`oolglove.hand.kinematics`, ``Rz(abd) Ry(flexion)``), straight, and each chain
module (on its chain's second bone) swings on a lever ``p`` from the base, in the flat pose's
segment frame (parallel to H): ``p = L0 x + s`` (``L0`` the first bone, ``s`` the module's
position on its bone). In the module's segment frame, with ``a`` the abduction angle
integrated from the two gyroscopes' z rates (module less hand)::

    f = Rz(a)^T f_hand + a'' (z x p) - a'^2 (p_x, p_y, 0) + c

``f_hand`` the hand module's specific force in H (gravity: the hand rests), ``c`` an offset
(nuisance). Linear least squares for ``p_x``, ``p_y`` and ``c``, per chain. ``p_y`` is what
the flex take cannot see (the flex turns about y): the module's sideways offset on its bone;
with the shake's lever arm (base + L0 x + s, relative to the hand module) it places the base
across the hand (:func:`calibration.leverarm.fit_geometry`, ``spread_arms``), the thumb CMC
above all (its prior is 10 mm wide). The middle finger must move too (it pins H's x axis):
spread and wiggle it. Assumed: the chain is straight and the abduction axis is the base's z;
a bent finger or a twist shows as residual (gate ``max_rms_ms2``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.signal

from calibration.accel import AccelEstimate
from calibration.session import CalibrationError, PoseSegment, Quality
from oolglove import rotations
from oolglove.hand.names import CHAINS, N_MODULES

DEG = np.pi / 180.0


@dataclass(frozen=True)
class SpreadParams:
    """``window``: samples of the Savitzky-Golay differentiator of the abduction rate (odd);
    ``min_rate_dps``: rms abduction rate below which a chain is not used (it did not
    spread); ``max_rms_ms2``: largest residual rms for a chain to be used; ``max_flex_deg``:
    a chain whose module turned more than this about its segment's y (it flexed) is not used;
    ``se_inflation``: standard errors times this (correlated samples); ``min_chains``: the
    take passes with the thumb and at least this many chains used (else: redo the spread)."""

    window: int = 7
    min_rate_dps: float = 15.0
    max_rms_ms2: float = 0.12
    max_flex_deg: float = 12.0
    se_inflation: float = 3.0
    min_chains: int = 3


DEFAULT_SPREAD = SpreadParams()


@dataclass(frozen=True)
class SpreadEstimate:
    """Per used chain: ``values[c]`` (2,) m, the module's lever ``(p_x, p_y)`` from its base
    in the flat pose's segment frame; ``cov[c]`` (2, 2) m^2; ``quality`` (figures per chain,
    the chains not used and why in the reason)."""

    values: dict[str, np.ndarray]
    cov: dict[str, np.ndarray]
    quality: Quality


def _rz_t(a: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rz(a)^T v for (N,) angles and (N, 3) vectors."""
    c, s = np.cos(a), np.sin(a)
    return np.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1], v[:, 2]], -1)


def estimate_spread_arms(
    take: PoseSegment,
    gyro_bias: np.ndarray,
    accel_fits: list[AccelEstimate] | None,
    mounts: np.ndarray,
    params: SpreadParams = DEFAULT_SPREAD,
) -> SpreadEstimate:
    """Each chain module's lever from its base (see the module docstring) from the
    ``spread`` take; ``mounts`` (6, 4) wxyz ``q_segment_sensor`` (every chain module on its
    chain's second bone, module 0 on the hand). A take that fails (``min_chains``) has no
    values."""
    if not isinstance(take, PoseSegment):
        raise CalibrationError(f"take: expected a PoseSegment, got {take!r}")
    w = int(params.window) | 1
    t = np.asarray(take.t, float)
    n = len(t)
    if n < 6 * w:
        raise CalibrationError(f"{take.name}: {n} samples, at least {6 * w} needed")
    mounts = np.asarray(mounts, float)
    if mounts.shape != (N_MODULES, 4):
        raise CalibrationError(f"mounts: expected shape ({N_MODULES}, 4), got {mounts.shape}")
    dt = float(np.median(np.diff(t)))
    acc = take.accel
    if accel_fits is not None:
        acc = np.stack([accel_fits[i].correct(acc[:, i]) for i in range(N_MODULES)], 1)
    m = rotations.to_matrix(mounts)
    f_seg = np.einsum("jab,njb->nja", m, acc)
    w_seg = np.einsum("jab,njb->nja", m, take.gyro - np.asarray(gyro_bias, float))
    keep = slice(2 * w, n - 2 * w)
    f_hand = f_seg[:, 0]
    values, covs, figs, skipped = {}, {}, {}, []
    for j in range(1, N_MODULES):
        chain = CHAINS[j - 1]
        rate = w_seg[:, j, 2] - w_seg[:, 0, 2]
        rate_dps = float(np.sqrt(np.mean(rate**2)) / DEG)
        flex = np.concatenate([[0.0], np.cumsum(0.5 * (w_seg[1:, j, 1] + w_seg[:-1, j, 1]) * dt)])
        flex_deg = float(np.ptp(flex) / DEG)
        figs[f"{chain}.rate_dps"] = rate_dps
        if rate_dps < params.min_rate_dps:
            skipped.append(f"{chain} (did not spread: {rate_dps:.0f} deg/s)")
            continue
        if flex_deg > params.max_flex_deg:
            skipped.append(f"{chain} (flexed {flex_deg:.0f} deg while spreading)")
            continue
        a = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t))])
        acc_a = scipy.signal.savgol_filter(rate, w, 2, deriv=1, delta=dt)
        rate_s = scipy.signal.savgol_filter(rate, w, 2)
        grav = _rz_t(a, f_hand)
        k = np.arange(n)[keep]
        ak, rk = acc_a[k], rate_s[k]
        z = np.zeros_like(ak)
        o = np.ones_like(ak)
        # unknowns: p_x, p_y, c_x, c_y, c_z; rows per axis
        ax = np.stack([-(rk**2), -ak, o, z, z], -1)
        ay = np.stack([ak, -(rk**2), z, o, z], -1)
        az = np.stack([z, z, z, z, o], -1)
        A = np.concatenate([ax, ay, az])
        b = np.concatenate([f_seg[k, j, 0] - grav[k, 0], f_seg[k, j, 1] - grav[k, 1],
                            f_seg[k, j, 2] - grav[k, 2]])  # fmt: skip
        x, *_ = np.linalg.lstsq(A, b, rcond=None)
        r = b - A @ x
        rms = float(np.sqrt(np.mean(r**2)))
        cov = np.linalg.inv(A.T @ A) * rms**2 * params.se_inflation**2
        se = np.sqrt(np.diag(cov)[:2]) * 1e3
        figs.update({f"{chain}.rms_ms2": rms, f"{chain}.py_se_mm": float(se[1]),
                     f"{chain}.flex_deg": flex_deg})  # fmt: skip
        if rms > params.max_rms_ms2:
            skipped.append(f"{chain} (residual {rms:.2f} m/s^2)")
            continue
        values[chain], covs[chain] = x[:2].copy(), cov[:2, :2]
    figs["chains_used"] = float(len(values))
    ok = "thumb" in values and len(values) >= params.min_chains
    reason = ("not used: " + ", ".join(skipped)) if skipped else ""
    if not ok:
        no_thumb = " (not the thumb)" if "thumb" not in values else ""
        reason = (f"{len(values)} chain(s) usable{no_thumb}, the thumb and "
                  f"{params.min_chains - 1} more needed ({reason or 'none'}): "
                  f"with the hand resting and the fingers straight, spread the fingers and "
                  f"the thumb apart and together when asked")  # fmt: skip
    return SpreadEstimate(values if ok else {}, covs if ok else {},
                          Quality("spread", ok, figs, reason))  # fmt: skip
