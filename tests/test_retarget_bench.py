"""tools/bench_retarget.py measures what it says: its forward kinematics is the retargeter's,
its reachability and collision checks tell reachable from unreachable and apart from
penetrating, its metrics are zero for a perfect result, and dex-retargeting's angles are read
back by name (when its cached environment exists)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("placo")

from oolglove.retarget import DexHandRetargeter, load_config

_PATH = Path(__file__).resolve().parents[1] / "tools" / "bench_retarget.py"
_spec = importlib.util.spec_from_file_location("bench_retarget", _PATH)
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)


@pytest.fixture(scope="module")
def hand():
    cfg = load_config("oolglove_hand_right")
    rt = DexHandRetargeter(cfg)
    return cfg, rt, bench.Evaluator(rt)


def _keypoints_for(rt, cfg, q: np.ndarray) -> np.ndarray:
    """Keypoints (m, H) whose scaled targets are the robot's own frames at angles q."""
    tg = np.zeros((21, 3))
    tg[:, 2] = np.linspace(0.0, 0.15, 21)
    for tasks in (cfg.fingertips, cfg.intermediates):
        tg[[t.keypoint for t in tasks]] = rt.frame_positions([t.frame for t in tasks], q)
    for c in cfg.chains:
        tg[list(c.keypoints)] = rt.frame_positions(list(c.frames), q)
    return rt.keypoints_for(tg)


def test_forward_kinematics_is_the_retargeters(hand):
    cfg, rt, ev = hand
    rng = np.random.default_rng(0)
    q = rt.lower + (rt.upper - rt.lower) * rng.uniform(0, 1, (5, len(rt.lower)))
    tips, _, _ = ev.evaluate(q)
    for qi, ti in zip(q, tips, strict=True):
        np.testing.assert_allclose(ti, rt.frame_positions([t.frame for t in cfg.fingertips], qi),
                                   atol=1e-9)  # fmt: skip


def test_collision_check_sees_penetration(hand):
    _cfg, rt, ev = hand
    q = np.zeros((2, len(rt.joint_names)))
    names = list(rt.joint_names)
    q[1, names.index("right_finger2_joint2")] = -0.37  # index and middle abducted together
    q[1, names.index("right_finger3_joint2")] = 0.37
    _, dmin, mesh = ev.evaluate(q)
    assert dmin[0] > 0 > dmin[1]
    assert mesh is None  # primitives only: no meshes to check


def test_perfect_result_scores_zero_and_reach_is_told_apart(hand):
    cfg, rt, ev = hand
    q = 0.5 * (rt.lower + rt.upper) / 2 * np.ones(len(rt.lower))
    kp = np.stack([_keypoints_for(rt, cfg, q)] * 4)
    far = kp[0].copy()
    far[8] = [0.3, 0.1, 0.0]  # index target 30 cm out
    kp = np.concatenate([kp, far[None]])
    reach_err = bench.reach_errors(cfg, kp)
    reach = reach_err < bench.REACH_TOL_M
    assert reach[:4].all() and not reach[4, 1] and reach_err[4, 1] > 0.1
    res = dict(q=np.tile(q, (5, 1)), wall=np.full(5, 1e-4), cpu=np.full(5, 1e-4), failed=0)
    ref = dict(targets=rt.targets(kp), pinch_scale=np.ones(5))
    m = bench.metrics(ev, res, kp, reach_err, ref, bench.human_postures(rt, kp))
    # mm; not exactly 0: a finger's base-to-PIP length changes by microns with its abduction
    assert m["tip_reach"] < 0.05 and m["coll"] == 0 and m["limits"] == 0
    assert m["reach_share"] == pytest.approx(24 / 25)  # all but frame 4's index
    assert m["tip_all"] * 25 > 20  # the loose column keeps the unreachable pair (> 20 mm off)
    assert m["jump"] == 0.0
    # the human's joint angles read off keypoints made from the robot's pose at q: q again
    # (the posture column scores 0 for a robot that holds the human's mapped angles)
    assert m["posture"] < 0.05
    assert m["p50"] == pytest.approx(0.1)


def test_reference_counts_only_collision_free_witnesses(hand):
    """Targets on the tips of a penetrating pose: that pose, given as a start, reaches them
    exactly but is no witness; the reference's own poses never penetrate, and the fingers
    the penetration does not concern stay reachable."""
    cfg, rt, ev = hand
    names = list(rt.joint_names)
    q = np.zeros(len(names))
    q[names.index("right_finger2_joint2")] = -0.37  # index and middle abducted together
    q[names.index("right_finger3_joint2")] = 0.37
    tips, dmin, _ = ev.evaluate(q[None])
    assert dmin[0] < -1e-3  # really penetrating
    targets = np.repeat(tips, 3, axis=0)
    r = bench.reference(bench.Reference(cfg, ev), targets, {"penetrating": np.tile(q, (3, 1))})
    _, dmin_ref, _ = ev.evaluate(r["q"])
    assert (dmin_ref >= 0).all() and not r["none"].any()
    assert (r["err"][:, [1, 2]].max(axis=1) > 1e-3).all()  # index or middle: not both
    assert r["err"][:, [3, 4]].max() < 1e-4  # ring, little: reached
    assert r["err"][:, 0].max() < bench.REACH_TOL_M  # the thumb, next to the index: reachable


def test_variant_changes_only_what_it_names(hand):
    cfg, _, _ = hand
    v = bench.variant(cfg, "collision.margin_m=0.0003; solver.iterations=3")
    assert v.collision.margin_m == 0.0003 and v.solver.iterations == 3
    assert v.collision.pairs == cfg.collision.pairs and v.fingertips == cfg.fingertips
    for bad in ("collision.nope=1", "margin_m=1", "solver.iterations=three", "solver.iterations"):
        with pytest.raises(SystemExit, match="--variant"):
            bench.variant(cfg, bad)


def test_pinch_engaged_marks_the_thumb_and_that_finger(hand):
    cfg, rt, ev = hand
    q = 0.5 * (rt.lower + rt.upper) / 2 * np.ones(len(rt.lower))
    kp = np.stack([_keypoints_for(rt, cfg, q)] * 2)
    kp[1, 8] = kp[1, 4] + [0.01, 0, 0]  # index tip 10 mm from the thumb tip
    far = [np.linalg.norm(kp[0, 4] - kp[0, k]) for k in (8, 12, 16, 20)]
    assert min(far) > max(p.engage_m for p in cfg.pinches)
    got = bench.pinch_engaged(cfg, kp)
    assert not got[0].any()
    assert got[1].tolist() == [True, True, False, False, False]
    # the columns without those pairs: a result on the targets scores 0 there too
    res = dict(q=np.tile(q, (2, 1)), wall=np.full(2, 1e-4), cpu=np.full(2, 1e-4), failed=0)
    ref = dict(targets=rt.targets(kp), pinch_scale=np.ones(2))
    reach_err = np.zeros((2, 5))
    m = bench.metrics(ev, res, kp, reach_err, ref, bench.human_postures(rt, kp))
    assert m["tip_reach"] < 0.05 and m["reach_share"] == 0.8
    assert m["tip_all"] > m["tip_reach"]  # frame 1's index target moved, the robot did not
    # the reach tolerance: a pair the reference misses by 1.5 mm counts only at 2 mm
    reach_err[0, 2] = 0.0015
    m = bench.metrics(ev, res, kp, reach_err, ref, bench.human_postures(rt, kp))
    shares = {tol: share for tol, (_, share) in m["tip_by_tol"].items()}
    assert shares == {0.0002: 0.7, 0.0005: 0.7, 0.001: 0.7, 0.002: 0.8}


def test_our_run_reports_by_name(hand):
    cfg, rt, ev = hand
    q = 0.5 * (rt.lower + rt.upper) / 2 * np.ones(len(rt.lower))
    kp = np.stack([_keypoints_for(rt, cfg, q)] * 20)
    res = bench.run_ours(bench._unfiltered(cfg), kp, 120.0)
    assert res["names"] == cfg.joints and res["q"].shape == (20, 20)
    m = bench.metrics(ev, res, kp, bench.reach_errors(cfg, kp, res["targets"]), res,
                      bench.human_postures(rt, kp))  # fmt: skip
    assert m["tip_reach"] < 2.0 and m["failed"] == 0


@pytest.mark.skipif(
    not (bench.VENV / "bin" / "python").exists(), reason="dex-retargeting venv not made"
)
def test_dex_retargeting_angles_come_back_by_name(hand):
    cfg, rt, ev = hand
    q = 0.5 * (rt.lower + rt.upper) / 2 * np.ones(len(rt.lower))
    kp = np.stack([_keypoints_for(rt, cfg, q)] * 10)
    targets = rt.targets(kp)
    res = bench.run_dex(bench.VENV / "bin" / "python", "vector", rt, cfg, targets)
    assert res["q"].shape == (10, 20)
    tips, _, _ = ev.evaluate(res["q"][-1:])
    target = targets[-1][[t.keypoint for t in cfg.fingertips]]
    # its optimum puts the tips on the targets, so the names were matched correctly
    assert np.linalg.norm(tips[0] - target, axis=1).max() < 0.005


WUJI = bench.ROBOTS / "wuji_hand" / "urdf" / "right.urdf"


@pytest.mark.skipif(not WUJI.is_file(), reason="../shared/robots/wuji_hand absent")
def test_real_meshes_are_checked_where_they_exist():
    rt = DexHandRetargeter(load_config("wuji_hand_right", [bench.ROBOTS]))
    ev = bench.Evaluator(rt)
    assert ev.meshes is not None
    q = np.zeros((2, len(rt.joint_names)))
    names = list(rt.joint_names)
    q[1, names.index("right_finger2_joint2")] = -0.37
    q[1, names.index("right_finger3_joint2")] = 0.37
    _, dmin, mesh = ev.evaluate(q)
    assert list(mesh) == [False, True] and dmin[1] < 0
