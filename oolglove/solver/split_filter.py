"""MCP/PIP split from the lever arm by a per-chain extended Kalman filter (the tracker's
default, ``SplitParams(method="filter")``).

`oolglove.solver.split` fits a share correction that it holds constant over a 0.5 s window.
On real grasps the split changes faster than that, and the relative acceleration it explains
is then mostly the split's own rate and acceleration, which that model leaves out. This
filter models them: per chain (IMU on the chain's second bone), with ``u`` the observed
flexion sum (MCP + PIP) and ``th0 = f1(u)`` the coupling prior's first flexion, the first
flexion is ``th = th0 + m u`` (``m``: the deviation of the MCP share from the prior's), and
the state is

    x = [m, m', m'', b_x, b_y, b_z, e_x, e_y, e_z]

(share, 1/s, 1/s^2; b, m/s^2, an offset of the measured relative acceleration: gravity
leaking through the orientation errors of the fusion, which change with the motion; e, rad,
a small rotation error of the chain sensor's fused orientation, in the chain bone's frame:
its gravity leak ``-[f_c]x R_WB e`` turns with the bone, which a W-frame offset cannot
follow; a random walk decaying with ``tilt_tau`` s, stationary sd ``tilt_sd`` rad). The
deviation is a share, as in the window estimator: a straight finger (u ~ 0) has no split to
get wrong, and its first flexion is the prior's whatever the filter believes (a deviation in
radians let spread and abduction motion push straight fingers into a hyperextended MCP). The
process model is a constant-acceleration model with white jerk (``jerk``, 1/s^5 per s) whose
deviation decays toward 0 (the prior) with time constant ``tau`` s and its rate and
acceleration with ``rate_tau`` (factors exp(-dt/tau)), and an offset that decays toward 0
with time constant ``offset_tau`` (0.3 s) driven by white noise ``offset_rw``
((m/s^2)^2 per s; stationary sd ``sqrt(offset_rw offset_tau / 2)``): coloured measurement
noise, so that the filter does not take correlated orientation errors for a split. The
measurement is the chain sensor's acceleration relative to the hand sensor's, both rotated
to W (gravity and the hand's translation cancel):

    a_rel = A'' + d^2/dt^2 [M(t) v(th)],   M = L0 R_WH Rz(s abd),   v(th) = (cos th, 0, -sin th)

with ``A`` the sensor's offset from the PIP joint and the hand sensor (from the bone's
orientation, known) and ``L0`` the first bone's length: nonlinear in the state (through
``th``, ``th' = th0' + m' u + m u'`` and ``th'' = th0'' + m'' u + 2 m' u' + m u''``),
linearised at the estimate (EKF), with noise ``accel_sd`` m/s^2 per axis (it stands mostly
for the orientation errors' gravity leakage: with true orientations the model's residual on
the simulator is ~0.002 m/s^2, with the fusion's ~0.05). The derivatives of ``A``, ``M``,
``u`` and ``th0`` are second differences over three frames, so the measurement is centred on
the previous frame: frame k's first flexion is ``th0_k + m u_k`` with ``m`` updated through
frame k - 1 (causal, 5 ms behind at 200 Hz). Time alignment: the fused orientations run half
a sample interval ahead of their sample's instant (zero-order hold of the gyro reading), and
so do ``A``, ``M`` and ``u``, which come from them; the measured side is therefore the mean of
frames k - 1's and k's relative accelerations (each rotated at its own instant,
`oolglove.solver.split.midpoint_orientations`), the same half interval later. Without the
two alignments the filter took the half interval's gravity leak for a split that follows
the motion: 1.07 instead of 0.47 mm on the simulator's model-consistent flex_extend.

A frame interval above ``max_dt``, a missing module, the first frames, and a chain whose
bone turns slower than ``min_rate`` rad/s (a
still chain cannot tell a split from an acceleration offset) skip the update: the deviation
holds (and decays), its rate and acceleration are set to 0. ``m`` is kept within
``max_share_change`` (after every step) and, at each update, within what leaves both
flexions inside their limits.

`SplitFilter.run` has `SplitEstimator.run`'s signature and is one compiled call
(`_filter_frames`, `oolglove._jit.njit`): each frame's quantities, then the recursion, with
the last three frames kept between calls, so one frame at a time and a batch give the same
result (about 7 us for a one-frame call).
"""

from __future__ import annotations

import math

import numpy as np

from oolglove._jit import njit
from oolglove.hand.limits import JOINT_LOWER, JOINT_UPPER
from oolglove.solver.chains import ChainSetup

#: Columns of a frame's record per chain (`_filter_frames`' ``hist``).
_T, _A, _M, _TH0, _Y, _U, _OK, _HD, _NCOL = 0, 1, 4, 13, 14, 17, 18, 19, 28
#: State size: share deviation, rate, acceleration (3), offset (3), tilt (3).
NX = 9


@njit
def _inv3(S, out):
    """out = inverse of the 3 x 3 matrix S (adjugate over determinant)."""
    a, b, c = S[0, 0], S[0, 1], S[0, 2]
    d, e, f = S[1, 0], S[1, 1], S[1, 2]
    g, h, i = S[2, 0], S[2, 1], S[2, 2]
    c00, c01, c02 = e * i - f * h, f * g - d * i, d * h - e * g
    r = 1.0 / (a * c00 + b * c01 + c * c02)
    out[0, 0], out[0, 1], out[0, 2] = c00 * r, (c * h - b * i) * r, (b * f - c * e) * r
    out[1, 0], out[1, 1], out[1, 2] = c01 * r, (a * i - c * g) * r, (c * d - a * f) * r
    out[2, 0], out[2, 1], out[2, 2] = c02 * r, (b * g - a * h) * r, (a * e - b * d) * r


@njit
def _record(j, t, R_WH, R_rel, sa, beta, f_W, valid, th0, geo, rec):
    """Frame j's record per chain into rec (5, _NCOL): t, A = R_WH (R_rel r + base - p0),
    M = L0 R_WH Rz(sa) (row-major), th0, y = f_W chain - f_W hand, u = beta / cumulative,
    ok (valid and everything finite)."""
    for c in range(5):
        l0 = geo[c, 0]
        cs, sn = math.cos(sa[j, c]), math.sin(sa[j, c])
        ah = [geo[c, 4 + i] + R_rel[j, c, i, 0] * geo[c, 1] + R_rel[j, c, i, 1] * geo[c, 2]
              + R_rel[j, c, i, 2] * geo[c, 3] for i in range(3)]  # fmt: skip
        rec[c, _T] = t[j]
        for i in range(3):
            rec[c, _A + i] = R_WH[j, i, 0] * ah[0] + R_WH[j, i, 1] * ah[1] + R_WH[j, i, 2] * ah[2]
            rec[c, _Y + i] = f_W[j, c + 1, i] - f_W[j, 0, i]
            rec[c, _M + 3 * i] = l0 * (R_WH[j, i, 0] * cs + R_WH[j, i, 1] * sn)
            rec[c, _M + 3 * i + 1] = l0 * (R_WH[j, i, 1] * cs - R_WH[j, i, 0] * sn)
            rec[c, _M + 3 * i + 2] = l0 * R_WH[j, i, 2]
        rec[c, _TH0] = th0[j, c]
        rec[c, _U] = beta[j, c] / geo[c, 7]
        f0, f1, f2 = f_W[j, c + 1, 0], f_W[j, c + 1, 1], f_W[j, c + 1, 2]
        for q in range(3):  # column q of -[f_c]x R_WB: the bone's axis q crossed into f_c
            b0 = R_WH[j, 0, 0] * R_rel[j, c, 0, q] + R_WH[j, 0, 1] * R_rel[j, c, 1, q]
            b0 += R_WH[j, 0, 2] * R_rel[j, c, 2, q]
            b1 = R_WH[j, 1, 0] * R_rel[j, c, 0, q] + R_WH[j, 1, 1] * R_rel[j, c, 1, q]
            b1 += R_WH[j, 1, 2] * R_rel[j, c, 2, q]
            b2 = R_WH[j, 2, 0] * R_rel[j, c, 0, q] + R_WH[j, 2, 1] * R_rel[j, c, 1, q]
            b2 += R_WH[j, 2, 2] * R_rel[j, c, 2, q]
            rec[c, _HD + q] = -(f1 * b2 - f2 * b1)
            rec[c, _HD + 3 + q] = -(f2 * b0 - f0 * b2)
            rec[c, _HD + 6 + q] = -(f0 * b1 - f1 * b0)
        fin = True
        for q in range(_NCOL):
            if q != _OK and not math.isfinite(rec[c, q]):
                fin = False
        rec[c, _OK] = 1.0 if (fin and valid[j, c]) else 0.0


@njit
def _filter_frames(t, R_WH, R_rel, sa, beta, f_W, valid, th0, geo, hist, n_hist, x, P,
                   t_state, prm, lims, out):  # fmt: skip
    """Step the filter over n new frames: t (n,), R_WH (n,3,3), R_rel (n,5,3,3), sa, beta
    (n,5), f_W (n,6,3), valid (n,5) bool, th0 (n,5) (`SplitFilter.run`'s arguments).
    geo (5, 8): per chain the first bone's length, the sensor's position on its bone (3),
    the chain base minus the hand sensor in H (3) and ``cumulative``. hist (3, 5, _NCOL):
    the records (`_record`) of the last frames, the newest last, n_hist (1,) how many of
    them are set; x (5, NX), P (5, NX, NX), t_state (1,) (NaN: none yet) are updated in place;
    out (n, 5) receives the first flexions. prm: jerk, tau, rate_tau, offset_rw, accel_sd,
    min_rate, max_dt, max_share, offset_tau; lims (4, 5): lo1, hi1, lo2, hi2."""
    jerk, tau, rate_tau, offset_rw = prm[0], prm[1], prm[2], prm[3]
    r2, min_rate, max_dt, max_share = prm[4] * prm[4], prm[5], prm[6], prm[7]
    Fm = np.zeros((NX, NX))
    Q = np.zeros((NX, NX))
    H = np.zeros((3, NX))
    PHt = np.zeros((NX, 3))
    S = np.zeros((3, 3))
    Si = np.zeros((3, 3))
    K = np.zeros((NX, 3))
    KH = np.zeros((NX, NX))
    T6 = np.zeros((NX, NX))
    Pn = np.zeros((NX, NX))
    tilt_sd, tilt_tau = prm[9], prm[10]
    Md = np.zeros((3, 3, 3))  # M, M', M'' of one chain
    vs = np.zeros((2, 3))  # v, dv/dth
    MV = np.zeros((3, 2, 3))  # (M, M', M'') @ (v, vt)
    h = np.zeros(3)
    nu = np.zeros(3)
    for j in range(t.shape[0]):
        hist[0] = hist[1]
        hist[1] = hist[2]
        _record(j, t, R_WH, R_rel, sa, beta, f_W, valid, th0, geo, hist[2])
        n_hist[0] = min(n_hist[0] + 1, 3)
        if n_hist[0] == 3:
            F0, F1, F2 = hist[0], hist[1], hist[2]
            t0, t1, t2 = F0[0, _T], F1[0, _T], F2[0, _T]
            h1, h2 = t1 - t0, t2 - t1
            if not math.isnan(t_state[0]) and t1 > t_state[0]:
                dt = t1 - t_state[0]
                a, ar = math.exp(-dt / tau), math.exp(-dt / rate_tau)
                for i in range(NX):
                    for q in range(NX):
                        Fm[i, q] = 1.0 if (i == q and i >= 3) else 0.0
                        Q[i, q] = 0.0
                Fm[0, 0], Fm[0, 1], Fm[0, 2] = a, dt, 0.5 * dt * dt
                Fm[1, 1], Fm[1, 2], Fm[2, 2] = ar, dt, ar
                ab = math.exp(-dt / prm[8])
                for i in range(3, 6):
                    Fm[i, i] = ab
                q5, q4, q3 = jerk * dt**5 / 20, jerk * dt**4 / 8, jerk * dt**3 / 6
                q3b, q2, q1 = jerk * dt**3 / 3, jerk * dt**2 / 2, jerk * dt
                Q[0, 0], Q[0, 1], Q[0, 2] = q5, q4, q3
                Q[1, 0], Q[1, 1], Q[1, 2] = q4, q3b, q2
                Q[2, 0], Q[2, 1], Q[2, 2] = q3, q2, q1
                for i in range(3, 6):
                    Q[i, i] = offset_rw * dt
                at = math.exp(-dt / tilt_tau)
                for i in range(6, 9):
                    Fm[i, i] = at
                    Q[i, i] = 2.0 * tilt_sd * tilt_sd / tilt_tau * dt
                for c in range(5):
                    x0, x1, x2 = x[c, 0], x[c, 1], x[c, 2]
                    m0 = a * x0 + dt * x1 + 0.5 * dt * dt * x2
                    x[c, 0] = min(max(m0, -max_share), max_share)
                    x[c, 1] = ar * x1 + dt * x2
                    x[c, 2] = ar * x2
                    for i in range(3, 6):
                        x[c, i] *= ab
                    for i in range(6, 9):
                        x[c, i] *= at
                    for i in range(NX):  # T6 = F P
                        for q in range(NX):
                            s = 0.0
                            for m in range(NX):
                                s += Fm[i, m] * P[c, m, q]
                            T6[i, q] = s
                    for i in range(NX):  # P = T6 F^T + Q
                        for q in range(NX):
                            s = 0.0
                            for m in range(NX):
                                s += T6[i, m] * Fm[q, m]
                            P[c, i, q] = s + Q[i, q]
            t_state[0] = t1
            if h1 <= max_dt and h2 <= max_dt:
                w = 2.0 / (h1 + h2)
                g0 = -h2 * h2 / (h1 * h2 * (h1 + h2))  # first-difference weights
                g2 = h1 * h1 / (h1 * h2 * (h1 + h2))
                g1 = -g0 - g2
                s0, s2 = w / h1, w / h2  # second-difference weights
                s1 = -s0 - s2
                for c in range(5):
                    if F0[c, _OK] == 0.0 or F1[c, _OK] == 0.0 or F2[c, _OK] == 0.0:
                        x[c, 1] = 0.0
                        x[c, 2] = 0.0
                        continue
                    n0, n1 = 0.0, 0.0
                    for i in range(3):
                        for q in range(3):
                            col = _M + 3 * i + q
                            mm0, mm1, mm2 = F0[c, col], F1[c, col], F2[c, col]
                            Md[0, i, q] = mm1
                            Md[1, i, q] = g0 * mm0 + g1 * mm1 + g2 * mm2
                            Md[2, i, q] = s0 * mm0 + s1 * mm1 + s2 * mm2
                            n0 += mm1 * mm1
                            n1 += Md[1, i, q] * Md[1, i, q]
                    uu = F1[c, _U]
                    u1 = g0 * F0[c, _U] + g1 * uu + g2 * F2[c, _U]
                    u2 = s0 * F0[c, _U] + s1 * uu + s2 * F2[c, _U]
                    t0c = F1[c, _TH0]
                    t01 = g0 * F0[c, _TH0] + g1 * t0c + g2 * F2[c, _TH0]
                    t02 = s0 * F0[c, _TH0] + s1 * t0c + s2 * F2[c, _TH0]
                    # only while the chain moves: a still one cannot tell a split from an offset
                    if not (math.sqrt(n1) / math.sqrt(n0) + abs(t01) > min_rate):
                        x[c, 1] = 0.0
                        x[c, 2] = 0.0
                        continue
                    m, m1d, m2d = x[c, 0], x[c, 1], x[c, 2]
                    th = t0c + m * uu
                    td1 = t01 + m1d * uu + m * u1
                    td2 = t02 + m2d * uu + 2.0 * m1d * u1 + m * u2
                    cs, sn = math.cos(th), math.sin(th)
                    vs[0, 0], vs[0, 1], vs[0, 2] = cs, 0.0, -sn
                    vs[1, 0], vs[1, 1], vs[1, 2] = -sn, 0.0, -cs
                    for d in range(3):
                        for q in range(2):
                            for i in range(3):
                                MV[d, q, i] = (Md[d, i, 0] * vs[q, 0] + Md[d, i, 1] * vs[q, 1]
                                               + Md[d, i, 2] * vs[q, 2])  # fmt: skip
                    tt = td1 * td1
                    for i in range(3):
                        A2 = s0 * F0[c, _A + i] + s1 * F1[c, _A + i] + s2 * F2[c, _A + i]
                        h[i] = A2 + MV[2, 0, i] + 2.0 * MV[1, 1, i] * td1 + x[c, 3 + i]
                        h[i] += -MV[0, 0, i] * tt + MV[0, 1, i] * td2
                        # derivatives in th, th', th''; then in m, m', m'' (chain rule)
                        d0 = MV[2, 1, i] - 2.0 * MV[1, 0, i] * td1 - MV[0, 1, i] * tt
                        d0 -= MV[0, 0, i] * td2
                        dd1 = 2.0 * MV[1, 1, i] - 2.0 * MV[0, 0, i] * td1
                        dd2 = MV[0, 1, i]
                        H[i, 0] = d0 * uu + dd1 * u1 + dd2 * u2
                        H[i, 1] = dd1 * uu + 2.0 * dd2 * u1
                        H[i, 2] = dd2 * uu
                        for q in range(3, 6):
                            H[i, q] = 1.0 if q - 3 == i else 0.0
                        for q in range(3):  # the tilt: -[f_c]x R_WB, at the measurement's time
                            hd = 0.5 * (F1[c, _HD + 3 * i + q] + F2[c, _HD + 3 * i + q])
                            H[i, 6 + q] = hd
                            h[i] += hd * x[c, 6 + q]
                        nu[i] = 0.5 * (F1[c, _Y + i] + F2[c, _Y + i]) - h[i]
                    for i in range(NX):
                        for q in range(3):
                            s = 0.0
                            for m in range(NX):
                                s += P[c, i, m] * H[q, m]
                            PHt[i, q] = s
                    for i in range(3):
                        for q in range(3):
                            s = 0.0
                            for m in range(NX):
                                s += H[i, m] * PHt[m, q]
                            S[i, q] = s + (r2 if i == q else 0.0)
                    _inv3(S, Si)
                    for i in range(NX):
                        for q in range(3):
                            K[i, q] = PHt[i, 0] * Si[0, q] + PHt[i, 1] * Si[1, q]
                            K[i, q] += PHt[i, 2] * Si[2, q]
                    for i in range(NX):
                        x[c, i] += K[i, 0] * nu[0] + K[i, 1] * nu[1] + K[i, 2] * nu[2]
                    for i in range(NX):
                        for q in range(NX):
                            KH[i, q] = K[i, 0] * H[0, q] + K[i, 1] * H[1, q] + K[i, 2] * H[2, q]
                    for i in range(NX):
                        for q in range(NX):
                            s = 0.0
                            for m in range(NX):
                                s += KH[i, m] * P[c, m, q]
                            Pn[i, q] = P[c, i, q] - s
                    for i in range(NX):
                        for q in range(NX):
                            P[c, i, q] = Pn[i, q]
                    # m within max_share and what leaves both flexions inside their limits
                    lo, hi = -max_share, max_share
                    if abs(uu) > 1e-3:
                        e_lo = max(lims[0, c], uu - lims[3, c]) - t0c
                        e_hi = min(lims[1, c], uu - lims[2, c]) - t0c
                        a_, b_ = e_lo / uu, e_hi / uu
                        lo, hi = max(min(a_, b_), lo), min(max(a_, b_), hi)
                    x[c, 0] = min(max(x[c, 0], lo), hi)
        for c in range(5):  # (NaN rows: masked by the solve)
            out[j, c] = th0[j, c] + x[c, 0] * beta[j, c] / geo[c, 7]


class SplitFilter:
    """Per-chain EKF of the MCP share's deviation from the prior (module docstring).
    Settings come from `oolglove.solver.split.SplitParams` (``method="filter"``)."""

    def __init__(self, setup: ChainSetup, kin, r_sensor: np.ndarray, p_hand_sensor: np.ndarray,
                 params) -> None:  # fmt: skip
        self.setup = setup
        self.params = params
        base_p0 = np.asarray(kin.base, float) - np.asarray(p_hand_sensor, float)
        self._geo = np.ascontiguousarray(np.column_stack([
            np.asarray(kin.lengths, float)[:, 0], np.asarray(r_sensor, float), base_p0,
            np.broadcast_to(np.asarray(setup.cumulative, float), (5,)),
        ]))  # fmt: skip
        lo, hi = JOINT_LOWER.reshape(5, 4), JOINT_UPPER.reshape(5, 4)
        self._lims = np.ascontiguousarray(np.stack([lo[:, 0], hi[:, 0], lo[:, 2], hi[:, 2]]))
        p = params
        self._prm = np.array([p.jerk, p.tau, p.rate_tau, p.offset_rw, p.accel_sd, p.min_rate,
                              p.max_dt, p.max_share_change, p.offset_tau, p.tilt_sd,
                              p.tilt_tau], float)  # fmt: skip
        self.reset()

    def reset(self) -> None:
        self.x = np.zeros((5, NX))
        t2 = self.params.tilt_sd**2
        p0 = np.diag([0.05, 1.0, 10.0, 1.0, 1.0, 1.0, t2, t2, t2])
        self.P = np.broadcast_to(p0, (5, NX, NX)).copy()
        self._hist = np.zeros((3, 5, _NCOL))  # the records of the last three frames
        self._n_hist = np.zeros(1, np.int64)
        self._t_state = np.array([np.nan])  # time of the state (the centre of its last update)

    def kernel_state(self) -> tuple:
        """The arrays `_filter_frames` takes after its frame arguments (constants, then the
        state it updates in place), for the solve kernel (`oolglove.solver.kernel`)."""
        return (self._geo, self._hist, self._n_hist, self.x, self.P, self._t_state, self._prm,
                self._lims)  # fmt: skip

    def run(self, t, R_WH, R_rel, sa, beta, f_W, valid, th0) -> np.ndarray:
        """First flexions (n, 5) rad for n new frames (arguments as `SplitEstimator.run`)."""
        c = np.ascontiguousarray
        out = np.empty((t.shape[0], 5))
        _filter_frames(c(t, float), c(R_WH, float), c(R_rel, float), c(sa, float),
                       c(beta, float), c(f_W, float), c(valid, bool), c(th0, float), self._geo,
                       self._hist, self._n_hist, self.x, self.P, self._t_state, self._prm,
                       self._lims, out)  # fmt: skip
        return out
