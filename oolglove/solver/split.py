"""MCP/PIP split from the accelerometers' lever arm.

A module on a chain's second bone (a finger's middle phalanx, the thumb's proximal phalanx)
measures that bone's orientation, so only the sum ``u`` of the chain's first two flexions
(MCP + PIP) is known. The split ``flex1 = m * u`` moves the sensor: with the same bone
orientation, a larger MCP share puts the PIP joint, and the sensor with it, elsewhere. So the
sensor's acceleration carries the split while the finger moves.

For each chain and frame, with the coupling prior's first flexion ``th0 = f1(u)`` (the learned
prior or the fixed share, `oolglove.solver.chains`), the split is ``flex1 = th0 + dm * u``:

- predicted relative acceleration of the chain's sensor and the hand's sensor (world frame)
  ``a_pred(dm) = d^2/dt^2 [R_WH (p_H(dm) - p_H,hand)]`` (the hand is rigid, so its translation
  and gravity cancel), by a second difference over three frames, linearised at dm = 0:
  ``a_pred(dm) ~ a_pred(0) + J dm``;
- measured relative acceleration ``R_WS f - R_WS0 f0`` (specific forces rotated to W);
- over the rows before the frame (rows up to the previous frame, so the estimate is causal),
  weighted by ``decay = 1 - 1/window`` per row of age (an exponential window of ``window``
  rows; its sums update by one linear filter for any number of rows), least squares for
  ``dm`` with a free constant offset per axis (it absorbs the gravity leakage of small tilt
  errors) and a ridge ``ridge * window`` pulling dm to 0:
  ``dm = sum(J~ . r~) / (sum(J~ . J~) + ridge * window)`` (~: centred, weighted sums).
- ``flex1 = th0 + clip(dm, -max_share_change, max_share_change) * u``.

The specific forces are rotated to W by each module's orientation half-way between its
previous and its current sample (`midpoint_orientations`), not by the current one: the
fusion integrates each sample's gyro reading over the interval before it (zero-order hold),
so its orientation runs half an interval ahead of the sample's instant while the finger
turns, and the gravity that half interval's rotation leaks into the measured relative
acceleration (``g dt/2 w``, ~0.1 m/s^2 at 5 rad/s, 200 Hz) looks like a split that follows
the motion. On the simulator's model-consistent sessions this leak was most of what the
split filter added to the exact prior's error (tools/bench_tracker.py (a): flex_extend 1.07
-> 0.49 mm with it removed).

The prior is the process model and the lever arm the measurement: a still finger gives J = 0
and so the prior's split; a moving one pulls it toward what the accelerations say.
`SplitEstimator.run` computes any number of frames at once and continues across calls,
so one frame at a time and a whole batch give the same result.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from oolglove.solver.chains import ChainSetup


def midpoint_orientations(t: np.ndarray, q_WS: np.ndarray, ok: np.ndarray,
                          max_dt: float) -> np.ndarray:  # fmt: skip
    """Each module's orientation (n, 6, 4) wxyz half-way between its sample and its
    previous present one (the normalised sum of the two unit quaternions, on one
    hemisphere), for the frames t (n,) s with orientations q_WS (n, 6, 4) and presence
    ok (n, 6); a module's first sample, or one more than ``max_dt`` s after the previous,
    keeps its own. The numpy statement of what `oolglove.solver.kernel.prepare` rotates
    the specific forces by (from a fresh state)."""
    out = np.array(q_WS, float, copy=True)
    for i in range(q_WS.shape[1]):
        rows = np.flatnonzero(ok[:, i])
        if rows.size < 2:
            continue
        prev, cur = rows[:-1], rows[1:]
        near = t[cur] - t[prev] <= max_dt
        a, b = q_WS[prev[near], i], q_WS[cur[near], i]
        m = b + np.where((a * b).sum(-1, keepdims=True) >= 0.0, 1.0, -1.0) * a
        out[cur[near], i] = m / np.linalg.norm(m, axis=-1, keepdims=True)
    return out


@dataclass(frozen=True)
class SplitParams:
    """Split estimator settings.

    window: effective length of the exponential least-squares window, rows (frames): a row's
        weight falls by 1/window per row of age. Default 100 (0.5 s at 200 Hz).
    ridge: pull of dm toward 0 per row, (m/s^2)^2 per unit share^2. Default 8 (best mean
        fingertip error on real recorded motion, tools/bench_realmotion.py; 1 to 32 all
        within 0.25 mm of it).
    max_share_change: bound of |dm|, the change of the first flexion's share of u from the
        prior's. Default 0.5 (hook grasps need ~0.45; real recordings never reached 0.3).
    max_dt: frame intervals above this (s) break the second difference. Default 0.05.
    method: ``"filter"`` (default): the per-chain extended Kalman filter of
        `oolglove.solver.split_filter` (the split's rate and acceleration modelled, the share
        free to change within a grasp); ``"window"``: this module's windowed least squares
        (one share per 0.5 s window). On real recorded motion (tools/bench_realmotion.py,
        cross-validated) the filter gives fingertip / pinch RMS 6.8 / 4.8 mm against the
        window's 9.2 / 6.1, and no recording worse than the fixed coupling (the window: one);
        on the simulator's model-consistent sessions (tools/bench_tracker.py (a)) it strays
        from the exact prior by 0.3 mm more than the window (0.54 mm mean, worst preset 0.84,
        0.8 over 10 minutes; the window 0.20 / 0.29 / 0.5; docs/tracker.md).
    jerk, tau, rate_tau, offset_rw, accel_sd, min_rate, offset_tau: the filter's settings
        (`oolglove.solver.split_filter`): white jerk of the share deviation, 1/s^5 per s
        (default 3e4); the deviation's decay toward the prior, s (3); its rate's and
        acceleration's decay toward 0, s (0.15); the relative-acceleration offset's driving
        noise, (m/s^2)^2 per s (0.0167), and its decay toward 0, s (0.3: the fusion's
        orientation errors leak gravity that changes with the motion); measurement noise,
        m/s^2 per axis (0.15); the chain's bone rotation rate (rad/s, relative to W) below
        which the filter does not update (0.5: a still chain cannot tell a split from an
        offset). Chosen on tools/bench_realmotion.py together with the simulator's
        scenarios (tools/bench_tracker.py), the same settings for both (docs/tracker.md).
    tilt_sd, tilt_tau: the chain sensor's orientation error the filter estimates beside the
        split, stationary sd (rad, default 0.01; 0 turns it off) and decay time (s, 3). It
        stands for what an uncalibrated cross-axis sensitivity (about 0.5-1 % on a BMI270,
        which the wizard does not estimate) makes of the fused orientation while the finger
        turns: on simulated grasps with a profile without the sensitivity matrices 1.83 ->
        1.50 mm; on real recorded motion without them pinch 5.04 -> 4.93 mm, with them 4.76 ->
        4.83 (docs/tracker.md).
    """

    window: int = 100
    ridge: float = 8.0
    max_share_change: float = 0.5
    max_dt: float = 0.05
    method: str = "filter"
    jerk: float = 3e4
    tau: float = 3.0
    rate_tau: float = 0.15
    offset_rw: float = 0.0167
    accel_sd: float = 0.15
    min_rate: float = 0.5
    offset_tau: float = 0.3
    tilt_sd: float = 0.01
    tilt_tau: float = 3.0

    def __post_init__(self) -> None:
        if self.method not in ("window", "filter"):
            raise ValueError(f"method: expected 'window' or 'filter', got {self.method!r}")
        for name in (
            "jerk",
            "tau",
            "rate_tau",
            "offset_rw",
            "accel_sd",
            "max_dt",
            "min_rate",
            "offset_tau",
            "tilt_tau",
        ):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ValueError(f"{name}: expected a positive number, got {v!r}")
        v = self.tilt_sd
        if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
            raise ValueError(f"tilt_sd: expected a number >= 0 (rad), got {v!r}")


class SplitEstimator:
    """Per-chain MCP/PIP share from the lever-arm accelerations (see module docstring)."""

    def __init__(self, setup: ChainSetup, kin, r_sensor: np.ndarray, p_hand_sensor: np.ndarray,
                 params: SplitParams | None = None) -> None:  # fmt: skip
        """setup: the chains; kin: HandKinematics (bases, bone lengths, m, in H);
        r_sensor (5, 3): each chain module's position on its bone, m in the bone frame;
        p_hand_sensor (3,): the hand module's position in H, m."""
        self.setup = setup
        self.params = params or SplitParams()
        self._base = kin.base  # (5, 3)
        self._l0 = kin.lengths[:, 0]  # (5,) first bone
        self._r = np.asarray(r_sensor, float)
        self._p0 = np.asarray(p_hand_sensor, float)
        self._base_p0 = self._base - self._p0  # (5, 3)
        self.reset()

    def reset(self) -> None:
        self._frames: np.ndarray | None = None  # last two frames, packed (see run)
        self._ema = np.zeros(45)  # exponentially weighted sums of the rows so far

    def _weighted_sums(self, fresh: np.ndarray) -> np.ndarray:
        """(m + 1, 45): the weighted sums before the fresh rows (m, 45) and after each, with
        weight ``decay`` per row of age (one linear filter over the rows, any m)."""
        lam = 1.0 - 1.0 / max(self.params.window, 1)
        if not fresh.shape[0]:
            return self._ema[None]
        y, _ = lfilter([1.0], [1.0, -lam], fresh, axis=0, zi=lam * self._ema[None])
        return np.concatenate([self._ema[None], y])

    def _dm(self, S: np.ndarray) -> np.ndarray:
        """Share corrections dm (n, 5) from window sums S (n, 45)."""
        p = self.params
        n = S.shape[0]
        cnt = S[:, 40:45]  # weighted count of usable rows
        c = np.maximum(cnt, 1.0)
        sJ = S[:, 10:25].reshape(n, 5, 3)
        sr = S[:, 25:40].reshape(n, 5, 3)
        num = S[:, 0:5] - (sJ * sr).sum(-1) / c
        den = S[:, 5:10] - (sJ * sJ).sum(-1) / c + p.ridge * p.window
        dm = np.where(cnt >= 1.5, num / den, 0.0)  # at least two rows
        return np.minimum(np.maximum(dm, -p.max_share_change), p.max_share_change)

    # frame columns: t | X (5x3) | DX (5x3) | dA (5x3) | valid (5)
    _T, _X, _DX, _DA, _V = 0, slice(1, 16), slice(16, 31), slice(31, 46), slice(46, 51)

    def _rows_from(self, F: np.ndarray) -> np.ndarray:
        """Second-difference rows centred on frames 1..n-2 of packed frames F (n, 51).

        Row columns: J.r (5) | J.J (5) | J (5x3) | r (5x3) | usable (5)."""
        t = F[:, self._T]
        h1 = (t[1:-1] - t[:-2])[:, None]
        h2 = (t[2:] - t[1:-1])[:, None]
        w = 2.0 / (h1 + h2)
        V = F[:, self._V]
        ok = V[:-2] * V[1:-1] * V[2:] * ((h1 <= self.params.max_dt) & (h2 <= self.params.max_dt))
        XD = F[:, 1:31]  # X and DX together: their second differences in one pass
        d2 = w * ((XD[2:] - XD[1:-1]) / h2 - (XD[1:-1] - XD[:-2]) / h1)
        ok3 = np.repeat(ok, 3, axis=1)
        J = d2[:, 15:] * ok3
        r = (F[1:-1, self._DA] - d2[:, :15]) * ok3
        n = J.shape[0]
        Jr = (J * r).reshape(n, 5, 3).sum(-1)
        JJ = (J * J).reshape(n, 5, 3).sum(-1)
        return np.concatenate([Jr, JJ, J, r, ok], axis=1)

    def run(self, t, R_WH, R_rel, sa, beta, f_W, valid, th0) -> np.ndarray:
        """First flexions (n, 5) rad for n new frames.

        t (n,) s; R_WH (n, 3, 3); R_rel (n, 5, 3, 3) corrected chain bones in H; sa (n, 5)
        signed abduction (s * abd) and beta (n, 5) cumulative flexion of the IMU bones, rad;
        f_W (n, 6, 3) specific forces rotated to W, m/s^2; valid (n, 5) chain usable;
        th0 (n, 5) the prior's first flexion, rad.
        """
        n = t.shape[0]
        th = th0
        cs, sn = np.cos(sa), np.sin(sa)
        cth, sth = np.cos(th), np.sin(th)
        # sensor position in H at the prior's split, and its derivative in dm (both (n, 5, 3), m)
        p_H = np.empty((n, 2, 5, 3))
        p_H[:, 0] = (R_rel @ self._r[:, :, None])[..., 0] + self._base_p0
        L, Lb = self._l0, self._l0 * beta
        p_H[:, 0, :, 0] += L * (cs * cth)
        p_H[:, 0, :, 1] += L * (sn * cth)
        p_H[:, 0, :, 2] -= L * sth
        p_H[:, 1, :, 0] = -Lb * (cs * sth)
        p_H[:, 1, :, 1] = -Lb * (sn * sth)
        p_H[:, 1, :, 2] = -Lb * cth
        k0 = 0 if self._frames is None else self._frames.shape[0]  # first new frame in F
        F = np.empty((k0 + n, 51))
        if k0:
            F[:k0] = self._frames
        new = F[k0:]
        new[:, 0] = t
        new[:, 1:31] = (p_H.reshape(n, 10, 3) @ np.swapaxes(R_WH, -1, -2)).reshape(n, 30)
        new[:, 31:46] = (f_W[:, 1:] - f_W[:, :1]).reshape(n, 15)
        new[:, 46:51] = valid
        if not np.isfinite(new).all():  # missing modules hold NaN; their rows are masked
            F[k0:] = np.nan_to_num(new)
        self._frames = F[-2:]
        if F.shape[0] < 3:
            return th0 + self._dm(np.broadcast_to(self._ema, (n, 45))) * beta
        fresh = self._rows_from(F)  # row j is centred on F[j + 1]
        # new frame i uses the rows centred on frames before it: the first k0 - 1 + i fresh
        sums = self._weighted_sums(fresh)
        S = sums[np.clip(k0 - 1 + np.arange(n), 0, fresh.shape[0])]
        self._ema = sums[-1]
        return th0 + self._dm(S) * beta
