"""The compiled solve (`oolglove.solver.kernel`) equals the numpy reference mathematics.

The reference below composes the documented numpy modules (`solver.heading`, `solver.chains`,
`solver.split`, `hand.kinematics`) the way the kernels' docstrings describe, vectorised over
frames, on sessions with missing modules, a missing hand, gaps, saturation and the mount-yaw
state; then the kernels run as plain Python (OOLGLOVE_NO_JIT) and must give the same numbers,
and inputs of other layouts must not compile a second version.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from oolglove import HandTracker, rotations
from oolglove.sim.calibrated import CalibrationResidual, calibrated_profile
from oolglove.sim.simulator import simulate
from oolglove.solver import kernel
from oolglove.solver.chains import angles_from, decompose, flexion_sum
from oolglove.solver.heading import HeadingFilter, HeadingParams, correct, evidence
from oolglove.solver.solve import HandSolver
from oolglove.solver.split import SplitEstimator, SplitParams, midpoint_orientations
from oolglove.solver.split_filter import SplitFilter
from oolglove.tracker import TrackerParams


def _hold(values, valid, initial):
    out = np.empty_like(values)
    last = np.array(initial, float)
    for k in range(values.shape[0]):
        last = np.where(valid[k], values[k], last)
        out[k] = last
    return out


def reference_solve(setup, t, q_WS, accel, ok, solved, q_sensor_seg):
    """Joint angles (n, 20), heading corrections (n, 5) and keypoints (n, 21, 3) by the numpy
    modules, for one batch from a fresh start."""
    c, kin = setup.chains, setup.kinematics
    n = t.shape[0]
    R_WS = rotations.to_matrix(q_WS)
    R_Wseg = R_WS @ rotations.to_matrix(q_sensor_seg)
    hf = HeadingFilter(setup.heading)
    delta, psi = np.empty((n, 5)), np.empty((n, 5))
    for k in range(n):
        if setup.heading is not None and solved[k] and hf.due(float(t[k])):
            ev = evidence(R_Wseg[k, 0], R_Wseg[k, 1:], c.abd_sign)
            hf.step(float(t[k]), [e.tolist() for e in ev], ok[k, 1:].tolist())
        delta[k], psi[k] = hf.delta, hf.psi
    rows = np.flatnonzero(solved)
    R_HW = np.swapaxes(R_Wseg[rows, 0], -1, -2)
    R_rel = R_HW[:, None] @ correct(R_Wseg[rows, 1:], delta[rows], psi[rows])
    abd, beta, _ = decompose(R_rel, c.abd_sign, c.beta_centre, with_twist=False)
    u = flexion_sum(c, beta)
    f1, f3 = c.flex_functions(u)
    flex1 = None
    if setup.split is not None:
        q_mid = midpoint_orientations(t[rows], q_WS[rows], ok[rows], setup.split.max_dt)
        f_W = (rotations.to_matrix(q_mid) @ accel[rows][..., None])[..., 0]
        cd, sd = np.cos(delta[rows]), np.sin(delta[rows])
        fx, fy = f_W[:, 1:, 0].copy(), f_W[:, 1:, 1].copy()
        f_W[:, 1:, 0] = cd * fx + sd * fy
        f_W[:, 1:, 1] = cd * fy - sd * fx
        cls = SplitFilter if setup.split.method == "filter" else SplitEstimator
        split = cls(c, kin, setup.r_sensor, setup.p_hand_sensor, setup.split)
        flex1 = split.run(t[rows], R_Wseg[rows, 0], R_rel, abd * c.abd_sign, beta, f_W,
                          ok[rows, 1:] & (c.bone == 1), f1)  # fmt: skip
    q = np.zeros((n, 20))
    q[rows] = angles_from(c, abd, u, f1, f3, flex1)
    q = _hold(q, np.repeat(solved[:, None] & ok[:, 1:], 4, axis=1), np.zeros(20))
    return q, delta, kin.fk(q).keypoints  # (the numpy one: keypoints() is the kernel's)


def _session(preset, seed):
    r = simulate(preset, 12.0, imu="bmi270", seed=seed)
    profile = calibrated_profile(r.true_profile, CalibrationResidual.sensors_only())
    rng = np.random.default_rng(seed)
    keep = np.ones(len(r.t), bool)
    keep[rng.choice(np.arange(300, len(r.t)), 60, replace=False)] = False
    keep[1200:1240] = False  # a 0.2 s gap: breaks the split's second differences
    t, a, g = r.t[keep], r.accel[keep].copy(), r.gyro[keep].copy()
    present = rng.random((len(t), 6)) > 0.02
    present[:4, 0] = False
    present[900:980, 2] = False
    a[~present] = np.nan
    sat = np.zeros((len(t), 6, 2), bool)
    sat[rng.random(len(t)) < 0.02, 1, 0] = True
    return profile, t, a, g, present, sat


class _Capture(HandSolver):
    """The tracker's solver, keeping what it was given (to feed the reference the same)."""

    calls: list

    def step(self, t, q_WS, accel, ok, solved, q_sensor_seg, R_sensor_seg):
        if t.shape[0]:
            self.calls.append((t, q_WS, accel, ok, solved, q_sensor_seg.copy()))
        return super().step(t, q_WS, accel, ok, solved, q_sensor_seg, R_sensor_seg)


PARAMS = {
    "default": TrackerParams(),  # the window split
    "split-filter": TrackerParams(split=SplitParams(method="filter")),
    "fixed-split": TrackerParams(estimate_split=False),
    "mount-yaw": TrackerParams(heading=HeadingParams(mount_sigma=0.07)),
    "no-heading": TrackerParams(heading_correction=False),
}


@pytest.mark.parametrize("name", PARAMS)
@pytest.mark.parametrize("preset", ["grasp", "fist"])
def test_kernel_equals_numpy_reference(preset, name, monkeypatch):
    profile, t, a, g, present, sat = _session(preset, 7)
    tracker = HandTracker(profile, PARAMS[name])
    solver = _Capture(tracker._solver_setup)
    solver.calls = []
    tracker._solver = solver
    out = tracker.process_states(t, a, g, present, sat)
    (args,) = solver.calls
    q, delta, kp = reference_solve(tracker._solver_setup, *args)
    np.testing.assert_allclose(out["joint_angles"], q, atol=1e-9)
    np.testing.assert_allclose(out["heading_offsets"], delta, atol=1e-9)
    np.testing.assert_allclose(out["keypoints"], kp, atol=1e-9)
    assert np.ptp(q, axis=0).max() > 0.5  # the session moved the fingers


_NO_JIT_SCRIPT = """
import json, sys
import numpy as np
from oolglove import HandTracker
from oolglove.sim.calibrated import CalibrationResidual, calibrated_profile
from oolglove.sim.simulator import simulate
r = simulate("grasp", 2.0, imu="bmi270", seed=4)
p = calibrated_profile(r.true_profile, CalibrationResidual.sensors_only())
out = HandTracker(p).process_states(r.t, r.accel, r.gyro)
json.dump({k: out[k].tolist() for k in ("joint_angles", "keypoints")}, sys.stdout)
"""


def _run_script(env_extra):
    env = {**os.environ, **env_extra}
    r = subprocess.run([sys.executable, "-c", _NO_JIT_SCRIPT], capture_output=True, text=True,
                       env=env, timeout=300, check=True)  # fmt: skip
    return {k: np.array(v) for k, v in json.loads(r.stdout).items()}


def test_kernels_run_as_plain_python_with_the_same_results():
    jit = _run_script({})
    plain = _run_script({"OOLGLOVE_NO_JIT": "1"})
    for k in jit:
        np.testing.assert_allclose(plain[k], jit[k], atol=1e-12)


def test_read_only_and_strided_input_use_the_one_compiled_version():
    profile, t, a, g, _, _ = _session("grasp", 3)
    tracker = HandTracker(profile)
    before = len(kernel.solve.signatures)
    t_ro = t.copy()
    t_ro.flags.writeable = False
    strided = np.repeat(a, 2, axis=1)[:, ::2]  # the same values, not contiguous
    assert not strided.flags.c_contiguous and np.array_equal(strided, a, equal_nan=True)
    tracker.process(t_ro[:100], a[:100], g[:100])
    tracker.update(float(t_ro[100]), a[100], g[100])
    tracker.process(t_ro[101:200], strided[101:200], g[101:200])
    assert len(kernel.solve.signatures) == before == 1
