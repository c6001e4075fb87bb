"""Closure poses: the thumb tip touching a fingertip constrains the two chains' geometry.

In a closure pose (thumb tip on the index, middle, ring or little fingertip, the hand at rest)
the two tips coincide. With the joint angles ``q`` the tracker measures during the hold
(its segment orientations), each tip is linear in the geometry:
``tip_c = base_c + sum_j l_cj * R_cj(q) x``, so ``tip_thumb(q) - tip_f(q) = 0`` is a linear
equation in the thumb CMC, the finger's MCP and both chains' bone lengths. Several closures
(different fingers, hence different angles) pin the thumb CMC and bones relative to the
finger MCPs, which the shake's lever arms and the flex accelerations leave wide
(:mod:`calibration.leverarm`: the CMC prior is 10 mm). A shift of every base together cancels
in the difference: the closure cannot see where the MCPs sit relative to the wrist (the
hand length measurement pins that).

:func:`fit_closure` is a linear least-squares update of a prior geometry (the lever-arm
geometry, with :class:`ClosureSD`) by the closures; its :class:`Quality` says whether the
person touched (each closure's gap with the prior geometry, the fit's residual).

Not modelled: the contact is pad to pad, not keypoint to keypoint (the tip keypoints of a
real pinch sit a few millimetres apart: ``contact_m`` in the residual's standard error), and
the tracker's joint angles carry its coupling prior's error (the unmeasured MCP/PIP split and
DIP of each chain), which biases the fit the same way for every hold of a person.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calibration.session import CalibrationError, Quality
from oolglove.hand.kinematics import HandKinematics
from oolglove.hand.names import CHAINS, FINGERTIP_KEYPOINTS, N_JOINTS
from oolglove.profile import HandGeometry, ProfileError

#: Fingers the thumb can touch (chain names).
CLOSURE_FINGERS = ("index", "middle", "ring", "little")


@dataclass(frozen=True)
class ClosureSD:
    """1-sigma uncertainties (m, or a fraction for bones): ``mcp_m`` each finger MCP
    coordinate of the prior, ``cmc_m`` the thumb CMC, ``bone_frac`` finger bones,
    ``thumb_bone_frac`` thumb bones, ``contact_m`` each coordinate of a closure's tip gap
    (pad contact, the tracker's angle errors). ``max_gap_m``: a hold whose gap with the prior
    geometry is larger was not a closure (the thumb did not touch); ``max_rms_m``: the fit's
    gap rms above this fails (inconsistent holds); ``min_closures``: fewer usable holds fail."""

    mcp_m: float = 0.002
    cmc_m: float = 0.006
    bone_frac: float = 0.04
    thumb_bone_frac: float = 0.06
    contact_m: float = 0.003
    max_gap_m: float = 0.025
    max_rms_m: float = 0.006
    min_closures: int = 2


DEFAULT_CLOSURE = ClosureSD()


@dataclass(frozen=True)
class ClosureEstimate:
    geometry: HandGeometry
    quality: Quality


def _tip_rows(kin: HandKinematics, q: np.ndarray, c: int) -> tuple[np.ndarray, np.ndarray]:
    """(3, 3) bone directions of chain c (rows: bone j's direction in H) and its tip (m, H)
    with the kinematics' geometry."""
    dirs = kin.chain_rotations(q)[c][:, :, 0]  # (3 bones, 3)
    return dirs, kin.keypoints(q)[FINGERTIP_KEYPOINTS[c]]


def _pack(g: HandGeometry) -> np.ndarray:
    mcp = [np.asarray(g.mcp_positions[f], float) for f in CLOSURE_FINGERS]
    bones = [np.asarray(g.bone_lengths[c], float) for c in CHAINS]
    return np.concatenate([np.asarray(g.thumb_cmc, float), *mcp, *bones])


def _unpack(x: np.ndarray) -> HandGeometry:
    cmc = tuple(x[0:3])
    mcp = {f: tuple(x[3 + 3 * k : 6 + 3 * k]) for k, f in enumerate(CLOSURE_FINGERS)}
    bones = {c: tuple(x[15 + 3 * k : 18 + 3 * k]) for k, c in enumerate(CHAINS)}
    return HandGeometry(mcp, cmc, bones)


def fit_closure(
    prior: HandGeometry,
    side: str,
    holds: list[tuple[str, np.ndarray]],
    sd: ClosureSD = DEFAULT_CLOSURE,
) -> ClosureEstimate:
    """The geometry that best fits ``holds`` (pairs of a finger name and the tracker's mean
    joint angles (20,) rad during that closure) and the prior (see the module docstring).
    Holds whose gap with the prior is over ``sd.max_gap_m`` are left out (named in the
    reason). Fails (the prior geometry returned) with fewer than ``sd.min_closures`` usable
    holds or a fit whose gap rms is over ``sd.max_rms_m``."""
    if side not in ("right", "left"):
        raise CalibrationError(f"side: expected 'right' or 'left', got {side!r}")
    if not isinstance(prior, HandGeometry):
        raise CalibrationError(f"prior: expected a HandGeometry, got {prior!r}")
    kin = HandKinematics(prior, side)
    x0 = _pack(prior)
    n = x0.size
    # prior standard deviations in x's order
    s0 = np.empty(n)
    s0[0:3] = sd.cmc_m
    s0[3:15] = sd.mcp_m
    s0[15:18] = np.abs(x0[15:18]) * sd.thumb_bone_frac
    s0[18:] = np.abs(x0[18:]) * sd.bone_frac
    fixed = np.zeros(n, bool)
    k_mid = CLOSURE_FINGERS.index("middle")
    fixed[3 + 3 * k_mid + 1 : 6 + 3 * k_mid] = True  # the middle MCP lies on H's +x
    rows, rhs, gaps, used, dropped = [], [], [], [], []
    for finger, q in holds:
        if finger not in CLOSURE_FINGERS:
            raise CalibrationError(f"closure finger: expected one of {CLOSURE_FINGERS}, got "
                                   f"{finger!r}")  # fmt: skip
        q = np.asarray(q, float)
        if q.shape != (N_JOINTS,) or not np.all(np.isfinite(q)):
            raise CalibrationError(f"closure {finger}: joint angles must be ({N_JOINTS},) "
                                   f"finite radians, got shape {q.shape}")  # fmt: skip
        c = CHAINS.index(finger)
        dt, tip_t = _tip_rows(kin, q, 0)
        df, tip_f = _tip_rows(kin, q, c)
        gap = tip_t - tip_f
        if np.linalg.norm(gap) > sd.max_gap_m:
            dropped.append(f"{finger} {np.linalg.norm(gap) * 1e3:.0f} mm")
            continue
        a = np.zeros((3, n))
        a[:, 0:3] = np.eye(3)
        a[:, 15:18] = dt.T
        kf = CLOSURE_FINGERS.index(finger)
        a[:, 3 + 3 * kf : 6 + 3 * kf] = -np.eye(3)
        a[:, 15 + 3 * c : 18 + 3 * c] = -df.T
        rows.append(a)
        rhs.append(np.zeros(3))
        gaps.append(gap)
        used.append(finger)
    figs = {"closures": float(len(used)), "gap_prior_rms_mm": np.nan, "gap_fit_rms_mm": np.nan,
            "cmc_shift_mm": np.nan}  # fmt: skip
    if len(used) < sd.min_closures:
        why = f"{len(used)} closure(s) usable, {sd.min_closures} needed"
        if dropped:
            why += f" (the thumb did not touch: {', '.join(dropped)})"
        return ClosureEstimate(
            prior, Quality("closure", False, figs, why + ": touch the thumb tip to each fingertip")
        )
    A = np.concatenate(rows) / sd.contact_m
    b = np.concatenate(rhs) / sd.contact_m
    free = ~fixed
    # x = x0 + dx; closure: A (x0 + dx) = 0; prior: dx / s0 = 0
    Af = np.concatenate([A[:, free], np.diag(1.0 / s0[free])])
    bf = np.concatenate([b - A @ x0, np.zeros(free.sum())])
    dx = np.zeros(n)
    dx[free] = np.linalg.lstsq(Af, bf, rcond=None)[0]
    x = x0 + dx
    fit_gap = (A @ x) * sd.contact_m
    figs["gap_prior_rms_mm"] = float(np.sqrt(np.mean(np.square(gaps))) * 1e3 * np.sqrt(3))
    figs["gap_fit_rms_mm"] = float(np.sqrt(np.mean(fit_gap**2)) * 1e3 * np.sqrt(3))
    figs["cmc_shift_mm"] = float(np.linalg.norm(dx[0:3]) * 1e3)
    try:
        geom = _unpack(x)
    except ProfileError as e:
        return ClosureEstimate(prior, Quality("closure", False, figs, f"impossible hand: {e}"))
    ok = figs["gap_fit_rms_mm"] <= sd.max_rms_m * 1e3
    reason = "" if ok else (f"closures inconsistent (gap rms {figs['gap_fit_rms_mm']:.1f} mm "
                            f"after the fit): redo, thumb tip on each fingertip")  # fmt: skip
    if ok and dropped:
        reason = f"not used: {', '.join(dropped)}"
    return ClosureEstimate(geom if ok else prior, Quality("closure", ok, figs, reason))
