"""The per-frame solve, compiled: segment orientations in, joint angles and keypoints out.

`HandSolver.step` (`oolglove.solver.solve`) runs these kernels for any number of frames, one
frame after the other in one loop, so `HandTracker.update` (one frame) and
`HandTracker.process` (N frames) go through literally the same code. Per solved frame:

1. module and segment orientations from the filters' quaternions;
2. the relative-heading filter (`oolglove.solver.heading`: its evidence and EKF step) when
   an update is due, then the corrected chain bones in H;
3. decomposition into abduction and flexion sum (`oolglove.solver.chains`), and the
   coupling curves (`oolglove.hand.coupling.Curves`) at the sum;
4. the lever-arm split: the per-chain EKF (`oolglove.solver.split_filter`, its compiled
   loop), or the windowed least squares (`oolglove.solver.split`: its rows and exponentially
   weighted sums), or none (the coupling alone);
5. joint angles within the limits, held for missing chains; forward kinematics (21
   keypoints in H, `oolglove.hand.kinematics.frame_keypoints`, the one keypoint kernel).

Everything here is plain float arithmetic over numpy arrays, compiled by `oolglove._jit`.
The constants and the state travel as flat float arrays whose layouts `solver.solve` builds
(`pack_constants`, `State`); the numpy modules named above document the mathematics and
stay the reference the tests compare against.

Units: t s, rotations as matrices (quaternions wxyz), specific forces m/s^2, angles rad,
lengths m.
"""

from __future__ import annotations

import math

import numpy as np

from oolglove._jit import njit
from oolglove.hand.kinematics import frame_keypoints
from oolglove.solver.split_filter import _filter_frames

# ---------------------------------------------------------------- layouts (flat arrays)
# chain constants C_CH (5, 10): one row per chain
CH_ABD_SIGN, CH_CUMULATIVE, CH_BETA_CENTRE, CH_U_LO, CH_U_HI = 0, 1, 2, 3, 4
CH_SPLIT, CH_LO0, CH_HI0, CH_LO2, CH_HI2 = 5, 6, 7, 8, 9
N_CH = 10
# geometry G (5, 5, 3): r_sensor, base - p_hand_sensor, base, bone lengths (3 per chain)
G_R, G_BASE_P0, G_BASE, G_LEN = 0, 1, 2, 3
# parameters P (16,)
P_HEADING, P_PERIOD, P_DRIFT, P_MOUNT, P_MOUNT_DRIFT, P_TWIST = 0, 1, 2, 3, 4, 5
P_ABD_PRIOR, P_ABD_SIGMA, P_THUMB_ABD_SIGMA, P_MIN_SLOPE, P_GATE = 6, 7, 8, 9, 10
P_SPLIT, P_WINDOW, P_RIDGE, P_MAX_SHARE, P_MAX_DT = 11, 12, 13, 14, 15
N_P = 16
# P[P_SPLIT]: which split
SPLIT_NONE, SPLIT_WINDOW, SPLIT_FILTER = 0.0, 1.0, 2.0
# state S (flat)
S_HEAD = 0  # (5, 5): delta, psi, p_dd, p_dp, p_pp per chain
S_T_LAST = 25  # last heading update time, s (nan: none yet)
S_REJECTED = 26  # gated-out constraint measurements
S_NBUF = 27  # frames in the split buffer (0, 1, 2)
S_BUF = 28  # (2, 51): the split's last two packed frames
S_EMA = 130  # (45,): the split's exponentially weighted row sums
S_Q = 175  # (20,): last joint angles
S_QWH = 195  # (4,): last hand orientation q_WH
S_QPREV = 199  # (6, 4): each module's last q_WS (for the specific forces' midpoint rotation)
S_TPREV = 223  # (6,): its time, s (nan: none yet)
N_S = 229
# a packed split frame: t | X (5x3) | DX (5x3) | dA (5x3) | valid (5)
F_T, F_X, F_DX, F_DA, F_V, N_F = 0, 1, 16, 31, 46, 51


def initial_state() -> np.ndarray:
    """A fresh state S: no heading update yet, empty split window, joints at zero, q_WH the
    identity; the heading covariance is set by the caller."""
    s = np.zeros(N_S)
    s[S_T_LAST] = np.nan
    s[S_QWH] = 1.0
    s[S_TPREV : S_TPREV + 6] = np.nan
    return s


# ---------------------------------------------------------------- small pieces
@njit
def _midpoint(q0, q1, out):
    """out = the rotation half-way between unit quaternions q0 and q1 (their normalised sum,
    q0 taken on q1's hemisphere)."""
    s = 1.0 if q0[0] * q1[0] + q0[1] * q1[1] + q0[2] * q1[2] + q0[3] * q1[3] >= 0.0 else -1.0
    for i in range(4):
        out[i] = q1[i] + s * q0[i]
    norm = math.sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2] + out[3] * out[3])
    for i in range(4):
        out[i] /= norm


@njit
def _quat_to_matrix(q, out):
    w, x, y, z = q[0], q[1], q[2], q[3]
    out[0, 0] = 1 - 2 * (y * y + z * z)
    out[0, 1] = 2 * (x * y - w * z)
    out[0, 2] = 2 * (x * z + w * y)
    out[1, 0] = 2 * (x * y + w * z)
    out[1, 1] = 1 - 2 * (x * x + z * z)
    out[1, 2] = 2 * (y * z - w * x)
    out[2, 0] = 2 * (x * z - w * y)
    out[2, 1] = 2 * (y * z + w * x)
    out[2, 2] = 1 - 2 * (x * x + y * y)


@njit
def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit
def _kalman(x, innov, h1, h2, r, gate2):
    """Scalar-measurement update of the 2-state (d, m) in x = [d, m, p_dd, p_dp, p_pp]
    (in place); False when the innovation is gated out."""
    ph1 = x[2] * h1 + x[3] * h2
    ph2 = x[3] * h1 + x[4] * h2
    s = h1 * ph1 + h2 * ph2 + r
    if innov * innov > gate2 * s:
        return False
    k1, k2 = ph1 / s, ph2 / s
    x[0] += k1 * innov
    x[1] += k2 * innov
    x[2] -= k1 * ph1
    x[3] -= k1 * ph2
    x[4] -= k2 * ph2
    return True


@njit
def _heading_step(t, R_Wseg, ok, C, P, S):
    """One relative-heading filter update at stream time t (s) from one frame's segment
    orientations R_Wseg (6, 3, 3) (`oolglove.solver.heading`: evidence, then the EKF)."""
    t_last = S[S_T_LAST]
    dt = 0.0 if math.isnan(t_last) else t - t_last
    S[S_T_LAST] = t
    q_d = P[P_DRIFT] * P[P_DRIFT] * dt
    q_p = P[P_MOUNT_DRIFT] * P[P_MOUNT_DRIFT] * dt if P[P_MOUNT] > 0 else 0.0
    gate2 = P[P_GATE] * P[P_GATE]
    r_twist = P[P_TWIST] * P[P_TWIST]
    min_slope = P[P_MIN_SLOPE]
    H = R_Wseg[0]
    x = np.empty(5)
    for c in range(5):
        for j in range(5):
            x[j] = S[S_HEAD + 5 * c + j]
        x[2] += q_d
        x[4] += q_p
        if ok[c + 1]:
            B = R_Wseg[c + 1]
            # evidence: w = hand z, the bone's x and y axes, all in W
            w0, w1, w2 = H[0, 2], H[1, 2], H[2, 2]
            bx0, bx1, bx2 = B[0, 0], B[1, 0], B[2, 0]
            by0, by1, by2 = B[0, 1], B[1, 1], B[2, 1]
            Px, Qx, Sx = bx0 * w0 + bx1 * w1, bx1 * w0 - bx0 * w1, bx2 * w2
            Py, Qy, Sy = by0 * w0 + by1 * w1, by1 * w0 - by0 * w1, by2 * w2
            # 1. zero-twist constraint, exact value and Jacobian at (d, m)
            d, m = x[0], x[1]
            cd, sd, cm, sm = math.cos(d), math.sin(d), math.cos(m), math.sin(m)
            hx = Px * cd + Qx * sd + Sx
            hy = Py * cd + Qy * sd + Sy
            h = sm * hx + cm * hy
            j_d = sm * (Qx * cd - Px * sd) + cm * (Qy * cd - Py * sd)
            j_p = cm * hx - sm * hy
            informative = j_d * j_d + j_p * j_p > min_slope * min_slope
            if informative and not _kalman(x, -h, j_d, j_p, r_twist, gate2):
                S[S_REJECTED] += 1.0
            # 2. abduction prior, linearised at zero correction
            sign = C[c, CH_ABD_SIGN]
            y0 = H[0, 0] * by0 + H[1, 0] * by1 + H[2, 0] * by2
            y1 = H[0, 1] * by0 + H[1, 1] * by1 + H[2, 1] * by2
            n2 = y0 * y0 + y1 * y1
            abd0 = math.atan2(-y0, y1) * sign
            # slopes of atan2(-Y0, Y1): Rz(-delta) turns bone y at (by1, -by0, 0); Rz(-psi)
            # at bone x
            hx_t = H[0, 0] * by1 - H[1, 0] * by0
            hy_t = H[0, 1] * by1 - H[1, 1] * by0
            g_d = (y0 * hy_t - y1 * hx_t) / n2 * sign
            hx_b = H[0, 0] * bx0 + H[1, 0] * bx1 + H[2, 0] * bx2
            hy_b = H[0, 1] * bx0 + H[1, 1] * bx1 + H[2, 1] * bx2
            g_p = (y0 * hy_b - y1 * hx_b) / n2 * sign
            sigma = P[P_THUMB_ABD_SIGMA] if c == 0 else P[P_ABD_SIGMA]
            if abs(g_d) > min_slope:
                innov = P[P_ABD_PRIOR] - (abd0 + g_d * x[0] + g_p * x[1])
                _kalman(x, innov, g_d, g_p, sigma * sigma, math.inf)
        x[0] = _wrap(x[0])
        x[1] = _wrap(x[1])
        for j in range(5):
            S[S_HEAD + 5 * c + j] = x[j]


@njit
def _curve(knots, coef, c, u):
    """Coupling curve c (`Curves`) at u, rad: held beyond the end knots, Horner's rule."""
    K = knots.shape[0]
    u = min(max(u, knots[0]), knots[K - 1])
    i = np.searchsorted(knots, u, side="right") - 1
    if i > K - 2:
        i = K - 2
    s = (u - knots[i]) / (knots[i + 1] - knots[i])
    return coef[c, i, 0] + s * (coef[c, i, 1] + s * (coef[c, i, 2] + s * coef[c, i, 3]))


# ---------------------------------------------------------------- stage 1: geometry
@njit
def prepare(t, q_WS, accel, ok, solved, C, G, P, R_sensor_seg, knots, coef, S):
    """Heading filter and chain geometry of n frames.

    t (n,) s; q_WS (n, 6, 4) module orientations (NaN rows: missing); accel (n, 6, 3)
    calibrated specific forces, m/s^2; ok (n, 6) modules present; solved (n,) frames to
    solve. Returns, per frame (rows of unsolved frames are not computed): R_WH (n, 3, 3),
    R_rel (n, 5, 3, 3) corrected chain bones in H, abd, beta, u, f1, f3 (n, 5) rad,
    f_W (n, 6, 3) specific forces in W with each chain module's heading correction, m/s^2,
    delta (n, 5) rad (the heading corrections after each frame).
    """
    n = t.shape[0]
    R_WS = np.empty((6, 3, 3))
    R_Wseg = np.empty((6, 3, 3))
    R_WH = np.full((n, 3, 3), np.nan)
    R_rel = np.full((n, 5, 3, 3), np.nan)
    abd = np.full((n, 5), np.nan)
    beta = np.full((n, 5), np.nan)
    u = np.full((n, 5), np.nan)
    f1 = np.full((n, 5), np.nan)
    f3 = np.full((n, 5), np.nan)
    f_W = np.full((n, 6, 3), np.nan)
    delta = np.empty((n, 5))
    heading = P[P_HEADING] > 0
    period = P[P_PERIOD] - 1e-9
    L = np.empty((3, 3))
    Rm = np.empty((3, 3))
    qm = np.empty(4)
    max_dt = P[P_MAX_DT]
    for k in range(n):
        if solved[k]:
            for i in range(6):
                _quat_to_matrix(q_WS[k, i], R_WS[i])
                for r in range(3):
                    for j in range(3):
                        R_Wseg[i, r, j] = (R_WS[i, r, 0] * R_sensor_seg[i, 0, j]
                                           + R_WS[i, r, 1] * R_sensor_seg[i, 1, j]
                                           + R_WS[i, r, 2] * R_sensor_seg[i, 2, j])  # fmt: skip
            if heading:
                t_last = S[S_T_LAST]
                if math.isnan(t_last) or t[k] - t_last >= period:
                    _heading_step(t[k], R_Wseg, ok[k], C, P, S)
            R_WH[k] = R_Wseg[0]
            for c in range(5):
                d = S[S_HEAD + 5 * c]
                psi = S[S_HEAD + 5 * c + 1]
                cd, sd = math.cos(d), math.sin(d)
                B = R_Wseg[c + 1]
                for j in range(3):  # Rz(-delta) @ B
                    L[0, j] = cd * B[0, j] + sd * B[1, j]
                    L[1, j] = cd * B[1, j] - sd * B[0, j]
                    L[2, j] = B[2, j]
                if psi != 0.0:  # @ Rz(-psi): x' = c x + s y, y' = c y - s x
                    cp, sp = math.cos(psi), math.sin(psi)
                    for i in range(3):
                        x_, y_ = L[i, 0], L[i, 1]
                        L[i, 0] = cp * x_ + sp * y_
                        L[i, 1] = cp * y_ - sp * x_
                Rr = R_rel[k, c]
                for i in range(3):  # R_HW @ L
                    for j in range(3):
                        Rr[i, j] = (R_WH[k, 0, i] * L[0, j] + R_WH[k, 1, i] * L[1, j]
                                    + R_WH[k, 2, i] * L[2, j])  # fmt: skip
                # decomposition Rz(s abd) Ry(beta) Rx(twist) (chains.decompose)
                sa = math.atan2(-Rr[0, 1], Rr[1, 1])
                r00 = math.cos(sa) * Rr[0, 0] + math.sin(sa) * Rr[1, 0]
                b = math.atan2(-Rr[2, 0], r00)
                centre = C[c, CH_BETA_CENTRE]
                b = centre + (b - centre + math.pi) % (2.0 * math.pi) - math.pi
                abd[k, c] = sa * C[c, CH_ABD_SIGN]
                beta[k, c] = b
                uc = min(max(b / C[c, CH_CUMULATIVE], C[c, CH_U_LO]), C[c, CH_U_HI])
                u[k, c] = uc
                f1[k, c] = _curve(knots, coef, c, uc)
                f3[k, c] = _curve(knots, coef, c + 5, uc)
            # specific forces in W, each rotated by its module's orientation at the middle of
            # the sample interval (`split.midpoint_orientations`); chain modules' turned by
            # Rz(-delta)
            for i in range(6):
                if not ok[k, i]:
                    continue
                qp = S[S_QPREV + 4 * i : S_QPREV + 4 * i + 4]
                tp = S[S_TPREV + i]
                if t[k] - tp <= max_dt:  # (false for nan: no earlier sample)
                    _midpoint(qp, q_WS[k, i], qm)
                    _quat_to_matrix(qm, Rm)
                else:
                    Rm[:] = R_WS[i]
                qp[:] = q_WS[k, i]
                S[S_TPREV + i] = t[k]
                for r in range(3):
                    f_W[k, i, r] = (Rm[r, 0] * accel[k, i, 0] + Rm[r, 1] * accel[k, i, 1]
                                    + Rm[r, 2] * accel[k, i, 2])  # fmt: skip
            for c in range(5):
                d = S[S_HEAD + 5 * c]
                cd, sd = math.cos(d), math.sin(d)
                fx, fy = f_W[k, c + 1, 0], f_W[k, c + 1, 1]
                f_W[k, c + 1, 0] = cd * fx + sd * fy
                f_W[k, c + 1, 1] = cd * fy - sd * fx
        for c in range(5):
            delta[k, c] = S[S_HEAD + 5 * c]
    return R_WH, R_rel, abd, beta, u, f1, f3, f_W, delta


# ---------------------------------------------------------------- stage 2: the split
@njit
def _pack_frame(t, R_WH, R_rel, sa, beta, f_W, valid, th0, G, out):
    """The split's packed frame (`split.SplitEstimator.run`): sensor positions at the prior's
    split and their derivative in the share change, rotated to W; relative specific forces;
    validity. Non-finite entries (missing modules) become 0."""
    out[F_T] = t
    p0 = np.empty(3)
    p1 = np.empty(3)
    for c in range(5):
        cs, sn = math.cos(sa[c]), math.sin(sa[c])
        cth, sth = math.cos(th0[c]), math.sin(th0[c])
        l0 = G[G_LEN, c, 0]
        lb = l0 * beta[c]
        for i in range(3):
            p0[i] = (R_rel[c, i, 0] * G[G_R, c, 0] + R_rel[c, i, 1] * G[G_R, c, 1]
                     + R_rel[c, i, 2] * G[G_R, c, 2]) + G[G_BASE_P0, c, i]  # fmt: skip
        p0[0] += l0 * (cs * cth)
        p0[1] += l0 * (sn * cth)
        p0[2] -= l0 * sth
        p1[0] = -lb * (cs * sth)
        p1[1] = -lb * (sn * sth)
        p1[2] = -lb * cth
        for i in range(3):
            out[F_X + 3 * c + i] = R_WH[i, 0] * p0[0] + R_WH[i, 1] * p0[1] + R_WH[i, 2] * p0[2]
            out[F_DX + 3 * c + i] = R_WH[i, 0] * p1[0] + R_WH[i, 1] * p1[1] + R_WH[i, 2] * p1[2]
            out[F_DA + 3 * c + i] = f_W[c + 1, i] - f_W[0, i]
        out[F_V + c] = 1.0 if valid[c] else 0.0
    for j in range(N_F):
        if not math.isfinite(out[j]):
            out[j] = 0.0


@njit
def _add_row(a, b, c, max_dt, lam, ema):
    """The second-difference row centred on packed frame b (between a and c) added to the
    exponentially weighted sums: ema = lam * ema + row (`split.SplitEstimator._rows_from`).
    Row layout: J.r (5) | J.J (5) | J (5x3) | r (5x3) | usable (5)."""
    h1 = b[F_T] - a[F_T]
    h2 = c[F_T] - b[F_T]
    w = 2.0 / (h1 + h2)
    gap_ok = 1.0 if (h1 <= max_dt and h2 <= max_dt) else 0.0
    for j in range(45):
        ema[j] *= lam
    for ch in range(5):
        ok = a[F_V + ch] * b[F_V + ch] * c[F_V + ch] * gap_ok
        jr = 0.0
        jj = 0.0
        for i in range(3):
            x = F_X + 3 * ch + i
            dx = F_DX + 3 * ch + i
            d2x = w * ((c[x] - b[x]) / h2 - (b[x] - a[x]) / h1)
            J = w * ((c[dx] - b[dx]) / h2 - (b[dx] - a[dx]) / h1) * ok
            r = (b[F_DA + 3 * ch + i] - d2x) * ok
            jr += J * r
            jj += J * J
            ema[10 + 3 * ch + i] += J
            ema[25 + 3 * ch + i] += r
        ema[ch] += jr
        ema[5 + ch] += jj
        ema[40 + ch] += ok


@njit
def _share_change(ema, P, dm):
    """Share corrections dm (5,) from the window sums (`split.SplitEstimator._dm`)."""
    ridge = P[P_RIDGE] * P[P_WINDOW]
    lim = P[P_MAX_SHARE]
    for ch in range(5):
        cnt = ema[40 + ch]
        cc = max(cnt, 1.0)
        num = ema[ch]
        den = ema[5 + ch] + ridge
        for i in range(3):
            sJ = ema[10 + 3 * ch + i]
            num -= sJ * ema[25 + 3 * ch + i] / cc
            den -= sJ * sJ / cc
        v = num / den if cnt >= 1.5 else 0.0
        dm[ch] = min(max(v, -lim), lim)


@njit
def window_split(t, solved, R_WH, R_rel, abd, beta, f_W, ok, f1, C, G, P, S):
    """First flexions (n, 5) rad of the lever-arm split for the solved frames (NaN
    elsewhere), continuing the window in S. Each frame uses the rows centred on the frames
    before it, so the estimate is causal."""
    n = t.shape[0]
    out = np.full((n, 5), np.nan)
    window = P[P_WINDOW]
    lam = 1.0 - 1.0 / max(window, 1.0)
    max_dt = P[P_MAX_DT]
    older = S[S_BUF : S_BUF + N_F]  # the split buffer's two frames, oldest first
    newer = S[S_BUF + N_F : S_BUF + 2 * N_F]
    ema = S[S_EMA : S_EMA + 45]
    sa = np.empty(5)
    valid = np.empty(5, np.bool_)
    frame = np.empty(N_F)
    dm = np.empty(5)
    for k in range(n):
        if not solved[k]:
            continue
        for c in range(5):
            sa[c] = abd[k, c] * C[c, CH_ABD_SIGN]
            valid[c] = ok[k, c + 1] and C[c, CH_SPLIT] > 0
        _pack_frame(t[k], R_WH[k], R_rel[k], sa, beta[k], f_W[k], valid, f1[k], G, frame)
        nbuf = int(S[S_NBUF])
        if nbuf == 2:
            _add_row(older, newer, frame, max_dt, lam, ema)
            older[:] = newer
            newer[:] = frame
        else:
            if nbuf == 0:
                older[:] = frame
            else:
                newer[:] = frame
            S[S_NBUF] = nbuf + 1
        _share_change(ema, P, dm)
        for c in range(5):
            out[k, c] = f1[k, c] + dm[c] * beta[k, c]
    return out


# ---------------------------------------------------------------- stage 3: angles, keypoints
@njit
def finish(solved, ok, abd, u, f1, f3, flex1, C, G, jlo, jhi, S):
    """Joint angles (n, 20) rad within the limits, held for missing chains and unsolved
    frames (from the last ones in S), and keypoints (n, 21, 3) m in H.

    flex1 (n, 5): the split's first flexions for chains with their IMU on bone 1 (or NaN
    rows to use the coupling's f1 everywhere)."""
    n = solved.shape[0]
    q = np.empty((n, 20))
    kp = np.empty((n, 21, 3))
    last = S[S_Q : S_Q + 20]
    abd_sign = C[:, CH_ABD_SIGN].copy()
    for k in range(n):
        for c in range(5):
            if solved[k] and ok[k, c + 1]:
                uc = u[k, c]
                a = f1[k, c]
                if C[c, CH_SPLIT] > 0 and not math.isnan(flex1[k, c]):
                    a = flex1[k, c]
                # the sum kept whole: flex1 where both it and u - flex1 are within limits
                lower = max(C[c, CH_LO0], uc - C[c, CH_HI2])
                a = min(max(a, lower), min(C[c, CH_HI0], uc - C[c, CH_LO2]))
                vals = (a, abd[k, c], uc - a, f3[k, c])
                for j in range(4):
                    i = 4 * c + j
                    last[i] = min(max(vals[j], jlo[i]), jhi[i])
            for j in range(4):
                q[k, 4 * c + j] = last[4 * c + j]
        frame_keypoints(q[k], abd_sign, G[G_BASE], G[G_LEN], kp[k])
    return q, kp


@njit
def hand_orientation(q_WS0, q_sensor_seg0, solved, S):
    """q_WH (n, 4) wxyz = q_WS of the hand module * q_sensor_seg, held over unsolved frames
    (from the last one in S)."""
    n = solved.shape[0]
    out = np.empty((n, 4))
    last = S[S_QWH : S_QWH + 4]
    bw, bx, by, bz = q_sensor_seg0[0], q_sensor_seg0[1], q_sensor_seg0[2], q_sensor_seg0[3]
    for k in range(n):
        if solved[k]:
            aw, ax, ay, az = q_WS0[k, 0], q_WS0[k, 1], q_WS0[k, 2], q_WS0[k, 3]
            last[0] = aw * bw - ax * bx - ay * by - az * bz
            last[1] = aw * bx + ax * bw + ay * bz - az * by
            last[2] = aw * by - ax * bz + ay * bw + az * bx
            last[3] = aw * bz + ax * by - ay * bx + az * bw
        out[k] = last
    return out


@njit
def filter_split(t, solved, R_WH, R_rel, abd, beta, f_W, ok, f1, C, geo, hist, n_hist, x, Pf,
                 t_state, prm, lims):  # fmt: skip
    """First flexions (n, 5) rad of the split filter (`split_filter._filter_frames`, its state
    in the arrays after ``C``) for the solved frames (NaN elsewhere)."""
    n = t.shape[0]
    out = np.full((n, 5), np.nan)
    rows = np.flatnonzero(solved)
    m = rows.shape[0]
    if m == 0:
        return out
    sa = np.empty((m, 5))
    valid = np.empty((m, 5), np.bool_)
    for j in range(m):
        k = rows[j]
        for c in range(5):
            sa[j, c] = abd[k, c] * C[c, CH_ABD_SIGN]
            valid[j, c] = ok[k, c + 1] and C[c, CH_SPLIT] > 0
    got = np.empty((m, 5))
    _filter_frames(t[rows], R_WH[rows], R_rel[rows], sa, beta[rows], f_W[rows], valid,
                   f1[rows], geo, hist, n_hist, x, Pf, t_state, prm, lims, got)  # fmt: skip
    for j in range(m):
        out[rows[j]] = got[j]
    return out


@njit
def solve(t, q_WS, accel, ok, solved, C, G, P, R_sensor_seg, q_sensor_seg0, knots, coef,
          jlo, jhi, S, geo, hist, n_hist, x, Pf, t_state, prm, lims):  # fmt: skip
    """The whole solve of n frames in one call: joint angles (n, 20) rad, heading corrections
    (n, 5) rad, keypoints (n, 21, 3) m in H, hand orientation q_WH (n, 4). The split is
    P[P_SPLIT]'s; the arrays after S are the split filter's (`SplitFilter.kernel_state`;
    placeholders for the other splits)."""
    R_WH, R_rel, abd, beta, u, f1, f3, f_W, delta = prepare(
        t, q_WS, accel, ok, solved, C, G, P, R_sensor_seg, knots, coef, S
    )
    if P[P_SPLIT] == SPLIT_FILTER:
        flex1 = filter_split(t, solved, R_WH, R_rel, abd, beta, f_W, ok, f1, C, geo, hist,
                             n_hist, x, Pf, t_state, prm, lims)  # fmt: skip
    elif P[P_SPLIT] == SPLIT_WINDOW:
        flex1 = window_split(t, solved, R_WH, R_rel, abd, beta, f_W, ok, f1, C, G, P, S)
    else:
        flex1 = np.full(abd.shape, np.nan)
    q, kp = finish(solved, ok, abd, u, f1, f3, flex1, C, G, jlo, jhi, S)
    q_WH = hand_orientation(q_WS[:, 0], q_sensor_seg0, solved, S)
    return q, delta, kp, q_WH
