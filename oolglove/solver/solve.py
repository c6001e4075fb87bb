"""The hand solve: module orientations in, joint angles and keypoints out, for any number of frames.

One code path for `HandTracker.update` (one frame) and `HandTracker.process` (N frames): the
compiled kernels of `oolglove.solver.kernel` loop over the frames one after the other, and
their state (heading filter, split window, last joint angles and hand orientation) carries
over between calls in one flat array, so N frames at once and N single frames give the same
result. Per frame:

1. relative heading of each chain module to the hand module (`solver.heading`), stepped at
   the filter's own update times;
2. chain bones in H, corrected, decomposed into abduction and flexion sum (`solver.chains`);
3. the unseen joints from the coupling (the learned prior or the fixed split), corrected by
   the lever-arm split (the filter of `solver.split_filter`, or `solver.split`'s window);
4. missing chains hold their last joint angles; frames without the hand module hold all;
5. forward kinematics to the 21 keypoints in H (`hand.kinematics`).

The numpy modules named above hold the reference mathematics (tests compare the kernels with
them); this module packs their constants for the kernels.

Units: quaternions wxyz, rotations as matrices, t in s, specific forces m/s^2, angles rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oolglove.hand.limits import JOINT_LOWER, JOINT_UPPER
from oolglove.hand.names import N_JOINTS
from oolglove.solver import kernel as K  # noqa: N812 (the kernels' layout constants)
from oolglove.solver.chains import ChainSetup
from oolglove.solver.heading import HeadingParams
from oolglove.solver.split import SplitParams
from oolglove.solver.split_filter import SplitFilter


@dataclass(frozen=True)
class SolverSetup:
    """What the solve needs of the profile and the settings.

    chains: the chain constants; kinematics: the hand's HandKinematics; r_sensor (5, 3):
    each chain module's position on its bone (m, bone frame); p_hand_sensor (3,): the hand
    module's position in H (m); heading: filter settings or None (no drift correction);
    split: lever-arm estimator settings or None (the coupling alone).
    """

    chains: ChainSetup
    kinematics: object
    r_sensor: np.ndarray
    p_hand_sensor: np.ndarray
    heading: HeadingParams | None
    split: SplitParams | None


@dataclass(frozen=True)
class _Packed:
    """The kernels' constants (layouts in `oolglove.solver.kernel`)."""

    C: np.ndarray  # (5, N_CH) chain constants
    G: np.ndarray  # (4, 5, 3) geometry, m
    P: np.ndarray  # (N_P,) parameters
    knots: np.ndarray  # (K,) coupling knots, rad
    coef: np.ndarray  # (10, K - 1, 4) coupling cubic coefficients


def _pack(setup: SolverSetup) -> _Packed:
    c, kin = setup.chains, setup.kinematics
    lo, hi = JOINT_LOWER.reshape(5, 4), JOINT_UPPER.reshape(5, 4)
    C = np.empty((5, K.N_CH))
    C[:, K.CH_ABD_SIGN] = c.abd_sign
    C[:, K.CH_CUMULATIVE] = c.cumulative
    C[:, K.CH_BETA_CENTRE] = c.beta_centre
    C[:, K.CH_U_LO], C[:, K.CH_U_HI] = c.u_lo, c.u_hi
    C[:, K.CH_SPLIT] = c.bone == 1  # the split estimators model bone-1 mounts
    C[:, K.CH_LO0], C[:, K.CH_HI0] = lo[:, 0], hi[:, 0]
    C[:, K.CH_LO2], C[:, K.CH_HI2] = lo[:, 2], hi[:, 2]
    G = np.empty((4, 5, 3))
    G[K.G_R] = setup.r_sensor
    G[K.G_BASE_P0] = kin.base - setup.p_hand_sensor
    G[K.G_BASE] = kin.base
    G[K.G_LEN] = kin.lengths
    P = np.zeros(K.N_P)
    h = setup.heading
    if h is not None:
        P[K.P_HEADING] = 1.0
        P[[K.P_PERIOD, K.P_DRIFT, K.P_MOUNT, K.P_MOUNT_DRIFT, K.P_TWIST, K.P_ABD_PRIOR,
           K.P_ABD_SIGMA, K.P_THUMB_ABD_SIGMA, K.P_MIN_SLOPE, K.P_GATE]] = [
            h.period_s, h.drift_sigma, h.mount_sigma, h.mount_drift_sigma, h.twist_sigma,
            h.abd_prior, h.abd_sigma, h.thumb_abd_sigma, h.min_slope, h.gate]  # fmt: skip
    s = setup.split
    if s is not None:
        P[K.P_SPLIT] = K.SPLIT_WINDOW if s.method == "window" else K.SPLIT_FILTER
        P[[K.P_WINDOW, K.P_RIDGE, K.P_MAX_SHARE, K.P_MAX_DT]] = [
            s.window, s.ridge, s.max_share_change, s.max_dt]  # fmt: skip
    curves = c.curves
    return _Packed(C, G, P, np.ascontiguousarray(curves.knots),
                   np.ascontiguousarray(curves.coef))  # fmt: skip


class HandSolver:
    """The solve's state (one flat array, `oolglove.solver.kernel`) and its step."""

    def __init__(self, setup: SolverSetup) -> None:
        self.setup = setup
        self._k = _pack(setup)
        # the split filter's state; with another split, unused placeholders of the same types
        # (so the solve kernel has one compiled version)
        s = setup.split
        params = s if s is not None and s.method == "filter" else SplitParams()
        self._filter = SplitFilter(setup.chains, setup.kinematics, setup.r_sensor,
                                   setup.p_hand_sensor, params)  # fmt: skip
        self.reset()
        self._warm_up()

    def _warm_up(self) -> None:
        """Load (or compile, the first time after an install) the kernels now, with zero
        frames, so the first tracked frame does not wait for them."""
        eye = np.tile(np.eye(3), (6, 1, 1))
        q0 = np.tile([1.0, 0.0, 0.0, 0.0], (6, 1))
        self.step(np.zeros(0), np.zeros((0, 6, 4)), np.zeros((0, 6, 3)),
                  np.zeros((0, 6), bool), np.zeros(0, bool), q0, eye)  # fmt: skip

    def reset(self) -> None:
        S = K.initial_state()
        h = self.setup.heading or HeadingParams()
        # The flat-pose start aligns the sensor, so a mount yaw error psi shows up as an equal
        # and opposite heading offset: delta + psi ~ 0 is known well, each alone is not.
        m2 = h.mount_sigma**2
        head = S[K.S_HEAD : K.S_HEAD + 25].reshape(5, 5)
        head[:, 2:] = [h.initial_sigma**2 + m2, -m2, m2]
        self.state = S
        self._filter.reset()
        self._filter_state = self._filter.kernel_state()

    @property
    def q(self) -> np.ndarray:
        """(20,) the last joint angles, rad."""
        return self.state[K.S_Q : K.S_Q + N_JOINTS].copy()

    def step(self, t: np.ndarray, q_WS: np.ndarray, accel: np.ndarray, ok: np.ndarray,
             solved: np.ndarray, q_sensor_seg: np.ndarray,
             R_sensor_seg: np.ndarray) -> dict:  # fmt: skip
        """Solve n frames.

        t (n,) s; q_WS (n, 6, 4) module orientations (rows of missing modules may hold NaN);
        accel (n, 6, 3) calibrated specific forces, m/s^2; ok (n, 6) modules present; solved
        (n,) frames to solve (the hand module present, after the start), the others hold the
        last joint angles; q_sensor_seg (6, 4) and R_sensor_seg (6, 3, 3) the mounts
        (segment -> S_i), as quaternions and matrices.
        Returns joint_angles (n, 20) rad, heading_offsets (n, 5) rad, keypoints (n, 21, 3)
        m in H, hand_orientation (n, 4) q_WH.
        """
        k, S = self._k, self.state
        # the kernels are compiled for C-contiguous, writable float64 / bool arrays: anything
        # else (a read-only view of a message buffer, a strided slice) would compile a second
        # version in the middle of a stream
        t = _exact(t, np.float64)
        args = (_exact(q_WS, np.float64), _exact(accel, np.float64), _exact(ok, np.bool_),
                _exact(solved, np.bool_))  # fmt: skip
        R_sensor_seg, q_sensor_seg = (
            _exact(R_sensor_seg, np.float64),
            _exact(q_sensor_seg, np.float64),
        )
        q, delta, kp, q_WH = K.solve(t, *args, k.C, k.G, k.P, R_sensor_seg, q_sensor_seg[0],
                                     k.knots, k.coef, JOINT_LOWER, JOINT_UPPER, S,
                                     *self._filter_state)  # fmt: skip
        return {"joint_angles": q, "heading_offsets": delta, "keypoints": kp,
                "hand_orientation": q_WH}  # fmt: skip


def _exact(a, dtype) -> np.ndarray:
    return np.require(a, dtype, ("C_CONTIGUOUS", "WRITEABLE", "ALIGNED"))
