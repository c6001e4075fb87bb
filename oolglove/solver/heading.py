"""Relative-heading drift filter: keeps each chain module's heading consistent with the hand's.

Without a magnetometer every module's heading (rotation about world z) drifts on its own.
Only the difference to the hand module matters for keypoints in H, so each chain c carries
one state: delta_c, the heading error of its module relative to the hand module (rad); the
corrected bone orientation is ``Rz(-delta_c) * q_W_bone``.

Two kinds of evidence update delta_c (a scalar Kalman filter per chain):

1. The joint constraint. A chain bone is ``Rz(s abd) Ry(beta)`` in H, so its y axis stays in
   H's x-y plane: ``(R_WH z) . (Rz(-delta) R_Wbone y) = 0``. Written out this is
   ``P cos(delta) + Q sin(delta) + S = 0`` with P, Q, S from the two orientations: two
   roots, the one nearest the current estimate is the measurement. Its information is the
   slope of the constraint at the root: none when the hand is level (world z = hand z, where
   heading error looks exactly like abduction), most when the hand is tilted or on its side.
2. A weak abduction prior (abduction ~ ``abd_prior``, sigma ``abd_sigma``) that keeps the
   error bounded while the constraint is unobservable, e.g. for minutes with the palm down.

The filter runs every ``period_s`` of stream time (not per sample): drift is slow, and this
keeps `HandTracker.process` fast. `update` and `run` give identical results.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class HeadingParams:
    """Tuning of the relative-heading filter.

    period_s: stream time between filter updates, s. Default 0.05 s.
    drift_sigma: random-walk density of the relative heading error, rad/sqrt(s).
        Default 0.005 rad/sqrt(s) (0.29 deg/sqrt(s)).
    twist_sigma: noise of the zero-twist constraint (finger twist, mount error), rad.
        Default 0.05 rad (2.9 deg).
    abd_prior: abduction the prior pulls toward, rad. Default 0.
    abd_sigma: width of the abduction prior, rad. Default 0.4 rad (23 deg).
    initial_sigma: uncertainty of delta at the start (flat-pose alignment), rad. Default 0.03.
    min_slope: constraint slopes (|d constraint / d delta|) below this carry no information.
        Default 0.1.
    gate: innovations beyond ``gate`` standard deviations are rejected. Default 4.
    """

    period_s: float = 0.05
    drift_sigma: float = 0.005
    twist_sigma: float = 0.05
    abd_prior: float = 0.0
    abd_sigma: float = 0.4
    initial_sigma: float = 0.03
    min_slope: float = 0.1
    gate: float = 4.0


@dataclass
class HeadingState:
    """Per-chain estimate (rad) and variance (rad^2), and the last update time (s)."""

    delta: list[float] = field(default_factory=lambda: [0.0] * 5)
    var: list[float] = field(default_factory=lambda: [0.0] * 5)
    t_last: float | None = None
    rejected: int = 0  # gated-out measurements
    observable: list[bool] = field(default_factory=lambda: [False] * 5)


def evidence(R_WH: np.ndarray, R_Wbone: np.ndarray, abd_sign: np.ndarray) -> tuple:
    """Per-frame evidence for the filter, vectorised.

    R_WH (..., 3, 3) hand to world; R_Wbone (..., 5, 3, 3) uncorrected chain-bone
    orientations; abd_sign (5,) the chains' abduction-axis signs.
    Returns (phi, amp, s, abd0, slope), each (..., 5): the constraint
    ``amp cos(delta - phi) + s = 0`` and the abduction at delta = 0 with its slope
    d abd / d delta there (rad/rad).
    """
    w = R_WH[..., None, :, 2]  # hand z in W, (..., 1, 3)
    v = R_Wbone[..., :, 1]  # bone y in W, (..., 5, 3)
    P = v[..., 0] * w[..., 0] + v[..., 1] * w[..., 1]
    Q = v[..., 1] * w[..., 0] - v[..., 0] * w[..., 1]
    S = v[..., 2] * w[..., 2]
    # abduction from the bone y axis in H (see chains.decompose), at delta = 0 and eps
    eps = 1e-3
    c, s = math.cos(eps), math.sin(eps)
    v_eps = np.stack([c * v[..., 0] + s * v[..., 1], c * v[..., 1] - s * v[..., 0], v[..., 2]], -1)
    R_HW = np.swapaxes(R_WH, -1, -2)[..., None, :, :]
    yh0 = np.einsum("...ij,...j->...i", R_HW[..., :2, :], v)
    yh1 = np.einsum("...ij,...j->...i", R_HW[..., :2, :], v_eps)
    a0 = np.arctan2(-yh0[..., 0], yh0[..., 1])
    a1 = np.arctan2(-yh1[..., 0], yh1[..., 1])
    slope = (a1 - a0 + np.pi) % (2 * np.pi) - np.pi
    return np.arctan2(Q, P), np.hypot(P, Q), S, a0 * abd_sign, slope / eps * abd_sign


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class HeadingFilter:
    """The five chains' relative-heading filters (see module docstring)."""

    def __init__(self, params: HeadingParams | None = None) -> None:
        self.params = params or HeadingParams()
        self.state = HeadingState()
        self.reset()

    def reset(self) -> None:
        s0 = self.params.initial_sigma**2
        self.state = HeadingState(var=[s0] * 5)

    def due(self, t: float) -> bool:
        """Whether a filter update is due at stream time t (s)."""
        last = self.state.t_last
        return last is None or t - last >= self.params.period_s - 1e-9

    def due_indices(self, t: np.ndarray, candidates: np.ndarray) -> np.ndarray:
        """Indices among ``candidates`` (indices into t, s) at which successive `due` checks
        would fire, starting from the current state (does not change the state)."""
        last = self.state.t_last
        period = self.params.period_s - 1e-9
        out = []
        for k in candidates.tolist():
            tk = float(t[k])
            if last is None or tk - last >= period:
                out.append(k)
                last = tk
        return np.array(out, dtype=np.int64)

    def step(self, t: float, phi, amp, s, abd0, slope) -> None:
        """One filter update at stream time t (s) from one frame's evidence (five floats each)."""
        p = self.params
        st = self.state
        dt = 0.0 if st.t_last is None else t - st.t_last
        st.t_last = t
        q = p.drift_sigma * p.drift_sigma * dt
        gate2 = p.gate * p.gate
        for c in range(5):
            x = st.delta[c]
            P = st.var[c] + q
            observable = False
            # 1. zero-twist constraint: amp cos(x - phi) + s = 0
            a = amp[c]
            if a > 1e-9:
                ratio = -s[c] / a
                if -1.0 < ratio < 1.0:
                    half = math.acos(ratio)
                    slope_c = a * math.sin(half)
                    if slope_c > p.min_slope:
                        r1 = phi[c] + half
                        r2 = phi[c] - half
                        z = r1 if abs(_wrap(r1 - x)) <= abs(_wrap(r2 - x)) else r2
                        innov = _wrap(z - x)
                        R = (p.twist_sigma / slope_c) ** 2
                        if innov * innov <= gate2 * (P + R):
                            K = P / (P + R)
                            x += K * innov
                            P *= 1.0 - K
                            observable = True
                        else:
                            st.rejected += 1
            # 2. abduction prior, linearised at delta = 0: abd(x) ~ abd0 + slope x
            g = slope[c]
            if abs(g) > p.min_slope:
                z = (p.abd_prior - abd0[c]) / g
                R = (p.abd_sigma / g) ** 2
                innov = _wrap(z - x)
                K = P / (P + R)
                x += K * innov
                P *= 1.0 - K
            st.delta[c] = _wrap(x)
            st.var[c] = P
            st.observable[c] = observable

    @property
    def delta(self) -> np.ndarray:
        """(5,) current relative heading errors, rad."""
        return np.array(self.state.delta)


def correct(R_Wbone: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """Apply heading corrections: Rz(-delta) @ R_Wbone; R_Wbone (..., 5, 3, 3), delta (..., 5)."""
    c = np.cos(delta)
    s = np.sin(delta)
    out = np.empty(R_Wbone.shape)
    out[..., 0, :] = c[..., None] * R_Wbone[..., 0, :] + s[..., None] * R_Wbone[..., 1, :]
    out[..., 1, :] = c[..., None] * R_Wbone[..., 1, :] - s[..., None] * R_Wbone[..., 0, :]
    out[..., 2, :] = R_Wbone[..., 2, :]
    return out
