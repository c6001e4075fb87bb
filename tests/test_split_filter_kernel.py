"""The split filter's compiled per-frame loop (`oolglove.solver.split_filter._filter_frames`)
against a plain-numpy reference of the same model, on the inputs a tracker session gives it
(missing modules, a gap), in one batch and in uneven chunks; and the share model's limits."""

from __future__ import annotations

import itertools
from types import SimpleNamespace

import numpy as np
import pytest

from oolglove import HandTracker
from oolglove.sim import Simulator
from oolglove.solver import kernel
from oolglove.solver import split_filter as sf
from oolglove.solver.solve import HandSolver
from oolglove.solver.split import SplitParams
from oolglove.tracker import TrackerParams

PARAMS = SplitParams(method="filter")


class NumpyReference:
    """The filter of `oolglove.solver.split_filter`, vectorised over chains with numpy, one
    Python step per frame (the implementation before the compiled loop, with the share
    state)."""

    def __init__(self, filt: sf.SplitFilter) -> None:
        self.p = filt.params
        self.lims = filt._lims
        self.l0, self.r, self.base_p0 = filt._geo[:, 0], filt._geo[:, 1:4], filt._geo[:, 4:7]
        self.cumulative = filt.setup.cumulative
        self.x = np.zeros((5, 9))
        t2 = self.p.tilt_sd**2
        p0 = np.diag([0.05, 1.0, 10.0, 1.0, 1.0, 1.0, t2, t2, t2])
        self.P = np.broadcast_to(p0, (5, 9, 9)).copy()
        self.hist: list = []
        self.t_state = None

    def frames(self, t, R_WH, R_rel, sa, beta, f_W, valid, th0) -> tuple:
        """The recursion's per-frame inputs (t, A, M, th0, y, u, ok, Hd) of n frames; Hd
        (n, 5, 3, 3) the measurement's derivative in the chain bone's tilt, -[f_c]x R_WB."""
        n = t.shape[0]
        cs, sn = np.cos(sa), np.sin(sa)
        Rz = np.zeros((n, 5, 3, 3))
        Rz[..., 0, 0], Rz[..., 0, 1], Rz[..., 1, 0], Rz[..., 1, 1] = cs, -sn, sn, cs
        Rz[..., 2, 2] = 1.0
        M = self.l0[None, :, None, None] * (R_WH[:, None] @ Rz)  # (n, 5, 3, 3)
        A_H = (R_rel @ self.r[:, :, None])[..., 0] + self.base_p0  # (n, 5, 3)
        A = A_H @ np.swapaxes(R_WH, -1, -2)  # rows: R_WH A_H
        y = f_W[:, 1:] - f_W[:, :1]
        u = beta / self.cumulative
        ok = np.asarray(valid, bool) & np.isfinite(y).all(-1) & np.isfinite(A).all(-1)
        R_WB = R_WH[:, None] @ R_rel  # (n, 5, 3, 3) chain bone to W
        Hd = -np.cross(f_W[:, 1:, :, None], R_WB, axis=2)  # columns: -f_c x (bone axis)
        ok &= np.isfinite(M).all((-1, -2)) & np.isfinite(u) & np.isfinite(th0)
        ok &= np.isfinite(Hd).all((-1, -2))
        return t, A, M, th0, y, u, ok, Hd

    def predict(self, dt: float) -> None:
        p = self.p
        a, ar = np.exp(-dt / p.tau), np.exp(-dt / p.rate_tau)
        F = np.eye(9)
        F[:3, :3] = [[a, dt, 0.5 * dt * dt], [0.0, ar, dt], [0.0, 0.0, ar]]
        F[3:6, 3:6] *= np.exp(-dt / p.offset_tau)
        F[6:, 6:] *= np.exp(-dt / p.tilt_tau)
        Q = np.zeros((9, 9))
        Q[:3, :3] = p.jerk * np.array([[dt**5 / 20, dt**4 / 8, dt**3 / 6],
                                        [dt**4 / 8, dt**3 / 3, dt**2 / 2],
                                        [dt**3 / 6, dt**2 / 2, dt]])  # fmt: skip
        Q[3:6, 3:6] = p.offset_rw * dt * np.eye(3)
        Q[6:, 6:] = 2.0 * p.tilt_sd**2 / p.tilt_tau * dt * np.eye(3)
        self.x = self.x @ F.T
        ms = self.p.max_share_change
        self.x[:, 0] = np.minimum(np.maximum(self.x[:, 0], -ms), ms)
        self.P = F @ self.P @ F.T + Q

    def update(self, F0, F1, F2) -> None:
        h1, h2 = F1[0] - F0[0], F2[0] - F1[0]

        def d1(a, b, c):
            return (h1 * h1 * (c - b) + h2 * h2 * (b - a)) / (h1 * h2 * (h1 + h2))

        def d2(a, b, c):
            return 2.0 / (h1 + h2) * ((c - b) / h2 - (b - a) / h1)

        with np.errstate(invalid="ignore"):
            A2 = d2(F0[1], F1[1], F2[1])
            M, M1, M2 = F1[2], d1(F0[2], F1[2], F2[2]), d2(F0[2], F1[2], F2[2])
            th0, th01, th02 = F1[3], d1(F0[3], F1[3], F2[3]), d2(F0[3], F1[3], F2[3])
            u, u1, u2 = F1[5], d1(F0[5], F1[5], F2[5]), d2(F0[5], F1[5], F2[5])
            x = self.x
            th = th0 + x[:, 0] * u
            t1d = th01 + x[:, 1] * u + x[:, 0] * u1
            t2d = th02 + x[:, 2] * u + 2.0 * x[:, 1] * u1 + x[:, 0] * u2
            c, s = np.cos(th), np.sin(th)
            v = np.stack([c, np.zeros_like(c), -s], -1)
            vt = np.stack([-s, np.zeros_like(c), -c], -1)
            Mv, Mvt = (M @ v[..., None])[..., 0], (M @ vt[..., None])[..., 0]
            M1v, M1vt = (M1 @ v[..., None])[..., 0], (M1 @ vt[..., None])[..., 0]
            M2v, M2vt = (M2 @ v[..., None])[..., 0], (M2 @ vt[..., None])[..., 0]
            a1, a2 = t1d[:, None], t2d[:, None]
            Hd = 0.5 * (F1[7] + F2[7])  # (5, 3, 3) at the measurement's time
            h = A2 + M2v + 2.0 * M1vt * a1 - Mv * a1 * a1 + Mvt * a2 + x[:, 3:6]
            h = h + (Hd @ x[:, 6:, None])[..., 0]
            dth = M2vt - 2.0 * M1v * a1 - Mvt * a1 * a1 - Mv * a2
            dth1 = 2.0 * M1vt - 2.0 * Mv * a1
            dth2 = Mvt
            H = np.zeros((5, 3, 9))
            H[:, :, 0] = dth * u[:, None] + dth1 * u1[:, None] + dth2 * u2[:, None]
            H[:, :, 1] = dth1 * u[:, None] + 2.0 * dth2 * u1[:, None]
            H[:, :, 2] = dth2 * u[:, None]
            H[:, :, 3:6] = np.eye(3)
            H[:, :, 6:] = Hd
            rate = np.sqrt((M1 * M1).sum((-1, -2))) / np.sqrt((M * M).sum((-1, -2)))
            ok = F0[6] & F1[6] & F2[6] & (rate + np.abs(th01) > self.p.min_rate)
            PHt = self.P @ np.swapaxes(H, 1, 2)
            S = H @ PHt + self.p.accel_sd**2 * np.eye(3)
            K = PHt @ np.linalg.inv(np.where(ok[:, None, None], S, np.eye(3)))
            dx = (K @ (0.5 * (F1[4] + F2[4]) - h)[..., None])[..., 0]
            Pn = self.P - K @ H @ self.P
            held = x.copy()
            held[:, 1:3] = 0.0
            self.x = np.where(ok[:, None], x + dx, held)
            self.P = np.where(ok[:, None, None], Pn, self.P)
            lo1, hi1, lo2, hi2 = self.lims
            ms = self.p.max_share_change
            big = np.abs(u) > 1e-3
            us = np.where(big, u, 1.0)
            a_ = (np.maximum(lo1, u - hi2) - th0) / us
            b_ = (np.minimum(hi1, u - lo2) - th0) / us
            lo = np.where(big, np.maximum(np.minimum(a_, b_), -ms), -ms)
            hi = np.where(big, np.minimum(np.maximum(a_, b_), ms), ms)
            m = np.minimum(np.maximum(self.x[:, 0], lo), hi)
            self.x[:, 0] = np.where(ok, m, self.x[:, 0])

    def run(self, *args) -> np.ndarray:
        t, A, M, th0, y, u, ok, Hd = self.frames(*args)
        out = np.empty((t.shape[0], 5))
        for k in range(t.shape[0]):
            self.hist = [*self.hist[-2:], (t[k], A[k], M[k], th0[k], y[k], u[k], ok[k], Hd[k])]
            if len(self.hist) == 3:
                F0, F1, F2 = self.hist
                if self.t_state is not None and F1[0] > self.t_state:
                    self.predict(F1[0] - self.t_state)
                self.t_state = F1[0]
                if F1[0] - F0[0] <= self.p.max_dt and F2[0] - F1[0] <= self.p.max_dt:
                    self.update(F0, F1, F2)
            out[k] = th0[k] + self.x[:, 0] * u[k]
        return out


@pytest.fixture(scope="module")
def recorded_inputs():
    """The split filter's inputs in a tracker session (grasp motion, the index module
    missing for 0.2 s, a 0.1 s gap), as `SplitFilter.run` takes them, and a filter."""
    r = Simulator(preset="manipulate", hand_motion="free", imu="bmi270", seed=5).run(6.0)
    t, accel, gyro = r.t.copy(), r.accel.copy(), r.gyro.copy()
    present = np.ones(accel.shape[:2], bool)
    present[400:440, 2] = False
    keep = np.ones(t.size, bool)
    keep[700:720] = False
    t, accel, gyro, present = t[keep], accel[keep], gyro[keep], present[keep]
    tracker = HandTracker(r.true_profile, TrackerParams(split=PARAMS))
    calls = []
    orig = HandSolver.step

    def spy(self, *args):
        if args[0].shape[0]:
            calls.append([np.array(a, copy=True) for a in args])
        return orig(self, *args)

    HandSolver.step = spy
    try:
        tracker.process(t, accel, gyro, present)
    finally:
        HandSolver.step = orig
    assert len(calls) == 1
    # the filter's inputs: the solve kernel's first stage on the same frames, solved rows
    t, q_WS, a, ok, solved, _, R_sensor_seg = calls[0]
    fresh = HandSolver(tracker._solver_setup)
    k, c = fresh._k, tracker._solver_setup.chains
    R_WH, R_rel, abd, beta, _, f1, _, f_W, _ = kernel.prepare(
        t, q_WS, a, ok, solved, k.C, k.G, k.P, R_sensor_seg, k.knots, k.coef, fresh.state
    )
    rows = np.flatnonzero(solved)
    args = [t[rows], R_WH[rows], R_rel[rows], abd[rows] * c.abd_sign, beta[rows], f_W[rows],
            ok[rows, 1:] & (c.bone == 1), f1[rows]]  # fmt: skip
    return fresh._filter, args


def _fresh(filt):
    """A new filter with the same setup as ``filt``."""
    geo = filt._geo
    kin = SimpleNamespace(lengths=np.repeat(geo[:, :1], 4, 1), base=geo[:, 4:7])
    return sf.SplitFilter(filt.setup, kin, geo[:, 1:4], np.zeros(3), filt.params)


def test_compiled_loop_equals_the_numpy_reference(recorded_inputs):
    filt, args = recorded_inputs
    ref_filter = NumpyReference(filt)
    ok = ref_filter.frames(*args)[6]
    assert not ok.all() and ok.any()  # the missing module is in there
    ref = ref_filter.run(*args)
    out = _fresh(filt).run(*args)
    fin = np.isfinite(ref)
    assert np.array_equal(fin, np.isfinite(out))
    assert np.abs(out[fin] - ref[fin]).max() < 1e-9
    # the filter did move away from the prior (the comparison is not of two zeros)
    assert np.abs(out[fin] - args[7][fin]).max() > np.radians(1.0)


def test_chunks_equal_one_batch(recorded_inputs):
    filt, args = recorded_inputs
    whole = _fresh(filt).run(*args)
    chunked = _fresh(filt)
    n = args[0].shape[0]
    edges = [0, 1, 2, 3, 10, 11, 250, 251, 600, n]
    parts = [chunked.run(*(a[i:j] for a in args)) for i, j in itertools.pairwise(edges)]
    np.testing.assert_allclose(np.concatenate(parts), whole, rtol=0, atol=1e-12)


def test_share_and_limits_hold(recorded_inputs):
    filt, args = recorded_inputs
    _, _, _, th0, _, u, ok, _ = NumpyReference(filt).frames(*args)
    out = _fresh(filt).run(*args)
    m = (out - th0)[ok] / np.where(np.abs(u[ok]) > 1e-9, u[ok], 1.0)
    assert np.all(np.abs(m) <= PARAMS.max_share_change + 1e-12)


def test_a_straight_finger_keeps_the_priors_split(recorded_inputs):
    """The deviation is a share of the flexion sum: whatever the state, u = 0 gives th0."""
    filt, args = recorded_inputs
    f = _fresh(filt)
    f.run(*(a[:300] for a in args))
    f.x[:, 0] = 0.4  # a large share deviation
    straight = [a[300:310].copy() for a in args]
    straight[4][:] = 0.0  # beta: every chain straight
    out = f.run(*straight)
    assert np.array_equal(out, straight[7])
