"""Dexterous-hand retargeting benchmark: ours (placo) beside dex-retargeting, same keypoints,
same hand, same run.

    .venv/bin/python tools/bench_retarget.py                  # both hands, all recordings
    .venv/bin/python tools/bench_retarget.py --quick          # a smoke run
    .venv/bin/python tools/bench_retarget.py --no-dex         # ours only (no extra venv)
    .venv/bin/python tools/bench_retarget.py --variant collision.margin_m=0.0005  # + a row

Inputs: the real recordings in ``../shared/data/handmotion/`` (``--data``; optical motion
capture at 120 Hz, keypoints turned into the hand frame H as DESIGN.md section 3 defines it)
and simulated glove sessions (``oolglove.sim``: a realistic simulated hand and IMUs, keypoints
from `HandTracker` at 200 Hz, i.e. what a live glove publishes). Hands: the project's own
``oolglove_hand_right`` and, when ``--robots`` holds ``wuji_hand/``, the real WUJI hand.

Methods, each fed the same targets in the robot's base frame (ours' `targets()`, per-finger
scaled, frame by frame as our run's bone-length median stood; dex-retargeting gets them with
``scaling_factor`` 1), and no temporal filter (filters trade lag for smoothness; this measures
the retargeting itself):
- ``ours``: `oolglove.retarget.DexHandRetargeter` with the hand's shipped config;
- ``ours-nocoll``: the same without self-collision avoidance (what the constraint costs);
- ``reference``: the collision-free reachability reference (below), its chosen pose per
  frame: how close a configuration that never self-collides and stays within the joint
  limits comes to the targets (not a real-time method: no times);
- ``dex-vector`` and ``dex-dexpilot``: dex-retargeting's vector and DexPilot optimizers
  (nlopt SLSQP), wrist-to-fingertip vectors (DexPilot: also thumb-to-finger vectors), in their
  own virtual environment (``~/.cache/oolglove/bench-dexretarget``, made on first use with
  ``pip install --no-deps dex-retargeting`` and its real dependencies listed explicitly;
  ``--torch-index-url`` picks a CPU-only torch index), run in a subprocess: npz in, npz out.

Every method's joint angles (by name) are evaluated with our forward kinematics (Pinocchio on
the same URDF):
- time per frame (ms) p50 / p99, wall clock around each method's per-frame call (and the CPU
  time of that thread, which the other processes on a shared machine do not inflate);
- fingertip error (mm), the issue's metric "for reachable targets": distance of each robot
  tip to its scaled target, over the (frame, finger) pairs whose target is reachable and
  whose finger is not in a pinch the human engages (thumb-finger distance under the
  [[mapping.pinch]]'s ``engage_m``; the thumb: any of its pinches: there the pinch task
  takes over by design, and the pinch column scores it), the same pairs for every method,
  their share of all pairs in brackets. A target is reachable when a verified collision-free
  pose gets its tip within REACH_TOL_M (0.5 mm): the reference tries, per frame, its own
  previous pose and every method's pose (ours, ours-nocoll, dex-vector, DexPilot; clipped
  into the joint limits), each as it is and after a tip-only solve toward the targets from
  it (up to 40 QP steps whose joint bound shrinks from 0.05 to 0.002 rad, joint limits, the
  capsules kept 0.1 mm apart: `Reference`); a candidate is a witness only if every listed
  capsule pair is at a signed distance >= 0 (Pinocchio/coal, exact) and, on a description
  with meshes, no listed mesh pair touches; per tip the closest witness counts (a frame
  without any witness: none of its tips is reachable; the reference row's "failed" counts
  such frames). The tolerance: a target reachable only in contact is missed by the
  reference by about its 0.1 mm margin times the lever of the joints that keep the pair
  apart (a few tenths of a mm); a target it misses by more lies inside another finger,
  where a collision-free method has to stay off by up to the tolerance and a penetrating
  one does not. The reference's misses form a continuum (0.05 to 5 mm on the contact-heavy
  recordings), so the second table shows the column at 0.2 / 0.5 / 1 / 2 mm. Two loose
  columns: the mean over all pairs (reachable or not, pinch or not) and its p95;
- pinch error (mm): on frames where the human thumb-index distance is under 30 mm, the
  robot's thumb-index tip distance vs the scaled human distance (floored at the config's
  ``min_distance_m``, the closest two tip capsules can come);
- self-collisions: frames in which some capsule pair of the config's list penetrates (signed
  distance < 0, Pinocchio/coal on the capsules), and the deepest penetration (mm); and, for a
  description with mesh collision geometry (the real WUJI hand), frames in which the real
  meshes of those link pairs (a link 4 with its fingertip link) touch or penetrate
  (Pinocchio's collision check, BVH: microseconds where a mesh distance takes ~100 ms);
- limit excess: the largest excursion past a joint limit (mrad; dex-retargeting works in
  float32, so its SLSQP bounds show up to ~1 mrad);
- posture: the mean absolute difference (rad) between the robot's angles and the human's
  joint angles (read off the keypoints) mapped by name through [mapping.joint_map], over
  the mapped joints and frames; max jump: the largest frame-to-frame change of any joint
  (rad).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data" / "handmotion"
ROBOTS = REPO.parent / "shared" / "robots"
VENV = (
    Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    / "oolglove"
    / ("bench-dexretarget")
)
DEX_VERSION = "0.5.0"
# dex-retargeting's runtime imports (its metadata omits six; torch is only used for a loss)
DEX_DEPS = ["anytree", "lxml", "nlopt", "numpy", "pin", "pytransform3d", "pyyaml", "six"]
TORCH = "torch==2.13.0"
#: a target is reachable when a verified collision-free pose (`reference`) gets its tip this
#: close (m): the headline tip-error column; the sensitivity table shows REACH_TOLS_M
REACH_TOL_M = 0.0005
REACH_TOLS_M = (0.0002, 0.0005, 0.001, 0.002)
#: the collision-free reference: QP steps per start, each step's joint bound (rad) shrinking
#: from the first to the second, the capsule margin its constraint keeps (m; every pose it
#: returns is then verified at distance >= 0 exactly)
REF_STEPS = 40
REF_STEP_RAD = (0.05, 0.002)
REF_MARGIN_M = 1e-4
PINCH_HUMAN_M = 0.030
SIM_PRESETS = ("pinch", "grasp", "manipulate")


# -- inputs -------------------------------------------------------------------------------


def recordings(data: Path, max_frames: int | None) -> dict[str, np.ndarray]:
    """name -> keypoints (N, 21, 3) m in H of each recording (all right hands, see README)."""
    from oolglove.sim.recorded import hand_frames

    out = {}
    for f in sorted(data.glob("*.npz")):
        kpw = np.load(f)["keypoints"].astype(float)[:max_frames]
        R = hand_frames(kpw, "right")
        out[f.stem] = np.einsum("nji,nkj->nki", R, kpw - kpw[:, :1])
    return out


def glove_sessions(duration_s: float) -> dict[str, np.ndarray]:
    """name -> tracker keypoints (N, 21, 3) m in H of simulated realistic glove sessions."""
    from oolglove import CalibrationProfile, HandTracker
    from oolglove.sim.simulator import simulate

    out = {}
    for k, preset in enumerate(SIM_PRESETS):
        r = simulate(preset, duration_s, realism="realistic", seed=k)
        kp = HandTracker(CalibrationProfile.default("right")).process(r.t, r.accel, r.gyro)
        out[f"sim-{preset}"] = kp[int(1.5 * 200) :]  # after the still start
    return out


# -- our methods --------------------------------------------------------------------------


def _unfiltered(cfg, collision: bool = True):
    from oolglove.retarget.config import FilterConfig

    c = dataclasses.replace(cfg, filter=FilterConfig(kind="none"))
    if not collision:
        c = dataclasses.replace(c, collision=dataclasses.replace(c.collision, enabled=False))
    return c


def variant(cfg, spec: str):
    """cfg with values changed: ``"section.key=value"``, several joined by ``;`` (section: a
    dataclass field of the config, e.g. solver or collision; value: a Python literal)."""
    import ast

    for item in spec.split(";"):
        path, _, value = item.partition("=")
        section, _, key = path.strip().partition(".")
        sub = getattr(cfg, section, None)
        if not value or not dataclasses.is_dataclass(sub) or not hasattr(sub, key):
            raise SystemExit(f"--variant {spec!r}: expected section.key=value of the config")
        try:
            v = ast.literal_eval(value.strip())
        except (ValueError, SyntaxError):
            raise SystemExit(f"--variant {spec!r}: {value!r} is not a Python literal") from None
        cfg = dataclasses.replace(cfg, **{section: dataclasses.replace(sub, **{key: v})})
    return cfg


def run_ours(cfg, kp: np.ndarray, fs: float) -> dict:
    """Joint angles (N, n) by cfg.joints, wall and CPU time per frame (s), statuses."""
    from oolglove.retarget import DexHandRetargeter

    rt = DexHandRetargeter(cfg)
    q = np.empty((len(kp), len(rt.joint_names)))
    wall, cpu = np.empty(len(kp)), np.empty(len(kp))
    targets = np.empty_like(kp)
    pinch_scale = np.empty(len(kp))
    for i in range(len(kp)):
        t0, c0 = time.perf_counter(), time.thread_time()
        r = rt.retarget(kp[i], cfg.side, t=i / fs)
        wall[i], cpu[i] = time.perf_counter() - t0, time.thread_time() - c0
        q[i] = r.positions
        # the targets this frame was solved for (the bone-length median as it stood)
        targets[i] = rt.targets(kp[i])
        pinch_scale[i] = rt._pinch_scale((4, 8))
    s = rt.stats
    return dict(names=rt.joint_names, q=q, wall=wall, cpu=cpu, targets=targets,
                pinch_scale=pinch_scale, failed=s.failed,
                not_converged=s.not_converged)  # fmt: skip


def reach_errors(cfg, kp: np.ndarray, targets: np.ndarray | None = None) -> np.ndarray:
    """(N, tips) m: how close a verified collision-free pose gets each tip to its target
    (`reference`, started from its own previous pose and from ours' result; ``targets``
    (N, 21, 3) m in the base frame, default the retargeter's own for kp)."""
    from oolglove.retarget import DexHandRetargeter

    ours = run_ours(_unfiltered(cfg), kp, 120.0)
    tg = ours["targets"] if targets is None else np.asarray(targets, float)
    ref = Reference(cfg, Evaluator(DexHandRetargeter(cfg)))
    tips = tg[:, [t.keypoint for t in cfg.fingertips]]
    return reference(ref, tips, {"ours": ours["q"]})["err"]


def reachable(cfg, kp: np.ndarray, targets: np.ndarray | None = None,
              tol_m: float = REACH_TOL_M) -> np.ndarray:  # fmt: skip
    """(N, tips) bool: the target is reachable (`reach_errors` under ``tol_m``)."""
    return reach_errors(cfg, kp, targets) < tol_m


# -- dex-retargeting in its own environment -----------------------------------------------


def ensure_dex_venv(torch_index_url: str | None) -> Path:
    """The cached venv's python, made (once) if missing."""
    py = VENV / "bin" / "python"
    probe = [str(py), "-c", "import dex_retargeting, torch, nlopt"]
    if py.exists() and subprocess.run(probe, capture_output=True).returncode == 0:
        return py
    print(f"making {VENV} (dex-retargeting {DEX_VERSION}) ...", file=sys.stderr)
    subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True)
    pip = [str(py), "-m", "pip", "install", "-q"]
    subprocess.run([*pip, "--no-deps", f"dex-retargeting=={DEX_VERSION}"], check=True)
    subprocess.run([*pip, *DEX_DEPS], check=True)
    torch_cmd = [*pip, TORCH] + (["--index-url", torch_index_url] if torch_index_url else [])
    subprocess.run(torch_cmd, check=True)
    subprocess.run(probe, check=True)
    return py


def dex_worker(inp: str, out: str) -> None:
    """Runs inside the dex-retargeting venv: numpy and dex_retargeting only."""
    from dex_retargeting.retargeting_config import RetargetingConfig

    d = np.load(inp, allow_pickle=False)
    kp = d["keypoints"]  # (N, 21, 3) in the robot base frame, unscaled
    tips, base = [str(x) for x in d["tips"]], str(d["base"])
    cfg = dict(type=str(d["kind"]), urdf_path=str(d["urdf"]), scaling_factor=float(d["scale"]),
               low_pass_alpha=-1.0)  # fmt: skip
    if cfg["type"] == "vector":
        cfg.update(target_origin_link_names=[base] * len(tips), target_task_link_names=tips,
                   target_link_human_indices=[[0] * len(tips), [4, 8, 12, 16, 20]])  # fmt: skip
    else:
        cfg.update(wrist_link_name=base, finger_tip_link_names=tips)
    retargeting = RetargetingConfig.from_dict(cfg).build()
    idx = retargeting.optimizer.target_link_human_indices
    q, wall, cpu = [], [], []
    for frame in kp:
        ref = frame[idx[1]] - frame[idx[0]]
        t0, c0 = time.perf_counter(), time.thread_time()
        q.append(retargeting.retarget(ref))
        wall.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
    np.savez(out, q=np.array(q), names=np.array(retargeting.joint_names), wall=np.array(wall),
             cpu=np.array(cpu))  # fmt: skip


def run_dex(py: Path, kind: str, rt, cfg, targets: np.ndarray) -> dict:
    """dex-retargeting on our targets (N, 21, 3) m in the base frame (the same per-finger
    scaled points ours tracks; wrist at the origin, scaling_factor 1)."""
    with tempfile.TemporaryDirectory() as tmp:
        inp, out = Path(tmp, "in.npz"), Path(tmp, "out.npz")
        base_kp = np.asarray(targets) - np.asarray(targets)[:, :1]
        urdf = cfg.description
        np.savez(inp, keypoints=base_kp, tips=np.array([t.frame for t in cfg.fingertips]),
                 base=cfg.base_frame, kind=kind, urdf=str(urdf), scale=1.0)  # fmt: skip
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
        subprocess.run([str(py), str(Path(__file__).resolve()), "--dex-worker", str(inp),
                        str(out)], check=True, env=env, cwd=tmp)  # fmt: skip
        d = np.load(out)
        names = [str(x) for x in d["names"]]
        missing = [j for j in cfg.joints if j not in names]
        if missing:
            raise RuntimeError(f"dex-retargeting did not return joints {missing}")
        # by name, never by order
        q = d["q"][:, [names.index(j) for j in cfg.joints]]
        return dict(names=cfg.joints, q=q, wall=d["wall"], cpu=d["cpu"], failed=0,
                    not_converged=0)  # fmt: skip


# -- evaluation ---------------------------------------------------------------------------


class Evaluator:
    """Forward kinematics and capsule distances of one hand (Pinocchio), for any method."""

    def __init__(self, rt) -> None:
        import pinocchio as pin

        self.rt, self.pin = rt, pin
        self.model = pin.buildModelFromUrdf(str(rt.config.description))
        self.data = self.model.createData()
        self.idx = [self.model.joints[self.model.getJointId(j)].idx_q for j in rt.joint_names]
        cfg = rt.config
        self.tips = [self.model.getFrameId(t.frame) for t in cfg.fingertips]
        self.base = self.model.getFrameId(cfg.base_frame)
        # the retargeter's own capsules and pairs, on a model without a floating base
        geom = pin.GeometryModel()
        src = rt.robot.collision_model
        index = {}
        for k in range(src.ngeoms):
            g = src.geometryObjects[k]
            if not g.name.startswith("capsule:"):
                continue
            frame = rt.robot.model.frames[g.parentFrame]
            fid = self.model.getFrameId(frame.name)
            f = self.model.frames[fid]
            # capsule pose relative to its frame, moved onto this model's joint
            placement = f.placement * frame.placement.inverse() * g.placement
            go = pin.GeometryObject(g.name, f.parentJoint, fid, placement, g.geometry)
            index[g.name.removeprefix("capsule:")] = geom.addGeometryObject(go)
        for a, b in cfg.collision.pairs:
            geom.addCollisionPair(pin.CollisionPair(index[a], index[b]))
        self.geom, self.gdata = geom, pin.GeometryData(geom)
        self.meshes = self._mesh_model()

    def _mesh_model(self):
        """The description's own mesh collision geometry with the config's link pairs (a
        link 4 also stands for its fingertip link), or None if it has no meshes."""
        pin, model, cfg = self.pin, self.model, self.rt.config
        urdf = cfg.description
        cwd = os.getcwd()
        try:
            os.chdir(urdf.parent)  # mesh paths are relative to the URDF
            geom = pin.buildGeomFromUrdf(
                model, str(urdf), pin.COLLISION, package_dirs=[str(urdf.parent)]
            )
        except (ValueError, RuntimeError):
            return None
        finally:
            os.chdir(cwd)
        objects = {}
        for k, g in enumerate(geom.geometryObjects):
            if Path(g.meshPath).suffix.lower() in (".stl", ".dae", ".obj", ".ply"):
                objects.setdefault(model.frames[g.parentFrame].name, []).append(k)
        if not objects:
            return None

        def with_tip(link: str) -> list[int]:
            tip = link.replace("_link4", "_tip_link") if link.endswith("_link4") else None
            return objects.get(link, []) + (objects.get(tip, []) if tip else [])

        for a, b in cfg.collision.pairs:
            for i in with_tip(a):
                for j in with_tip(b):
                    geom.addCollisionPair(pin.CollisionPair(i, j))
        return geom, pin.GeometryData(geom)

    def evaluate(self, q_named: np.ndarray):
        """(tips (N, k, 3) m in base, min capsule distance (N,) m, mesh collision (N,) bool or
        None) for angles (N, n)."""
        pin, model, data = self.pin, self.model, self.data
        q = pin.neutral(model)
        tips = np.empty((len(q_named), len(self.tips), 3))
        dmin = np.full(len(q_named), np.inf)
        mesh_hit = None if self.meshes is None else np.zeros(len(q_named), bool)
        for i, qi in enumerate(q_named):
            q[self.idx] = qi
            pin.framesForwardKinematics(model, data, q)
            inv = data.oMf[self.base].inverse()
            tips[i] = [inv.act(data.oMf[f].translation) for f in self.tips]
            if self.geom.collisionPairs:
                pin.computeDistances(model, data, self.geom, self.gdata, q)
                dmin[i] = min(r.min_distance for r in self.gdata.distanceResults)
            if self.meshes is not None:
                mesh_hit[i] = pin.computeCollisions(model, data, *self.meshes, q, True)
        return tips, dmin, mesh_hit


class Reference:
    """The collision-free reachability reference of one hand: for each frame, the best of
    several collision-free tip-only solves and witnesses; see `reference`."""

    def __init__(self, cfg, ev: Evaluator, margin_m: float = REF_MARGIN_M) -> None:
        from oolglove.retarget import DexHandRetargeter

        c = _unfiltered(cfg)
        c = dataclasses.replace(
            c, intermediates=(), pinches=(), vectors=(),
            solver=dataclasses.replace(c.solver, iterations=1, velocity_limits=True,
                                       adaptive_iterations=False, posture_weight=0.0,
                                       regularization=1e-6),
            collision=dataclasses.replace(c.collision, margin_m=margin_m),
        )  # fmt: skip
        self.rt = rt = DexHandRetargeter(c)
        # every joint's "velocity" limit is 1 rad/s, so solver.dt is each step's bound (rad)
        for j in rt.joint_names:
            rt.robot.set_velocity_limit(j, 1.0)
        self.ev = ev
        self.T = rt._T_world_base
        self.lo, self.hi = rt.lower, rt.upper
        self.failed = 0  # starts whose QP raised (e.g. infeasible from a penetrating pose)

    def solve(self, tips: np.ndarray, q0: np.ndarray) -> np.ndarray | None:
        """Tip targets (tips, 3) m in the base frame, start angles (n,) -> the angles after
        up to REF_STEPS QP steps whose joint bound shrinks geometrically from
        REF_STEP_RAD[0] to REF_STEP_RAD[1] rad (small steps near the end: the collision
        constraint is linearised, a small last step cannot overshoot it far); None if the QP
        raised."""
        rt, T = self.rt, self.T
        world = tips @ T[:3, :3].T + T[:3, 3]
        for task, w in zip(rt._tip_tasks, world, strict=True):
            task.target_world = w
        q_prev = np.clip(q0, self.lo, self.hi)
        rt._set_q(q_prev)
        hi_step, lo_step = REF_STEP_RAD
        shrink = (lo_step / hi_step) ** (1.0 / max(REF_STEPS - 1, 1))
        try:
            for k in range(REF_STEPS):
                rt.solver.dt = max(lo_step, hi_step * shrink**k)
                rt.solver.solve(True)
                rt.robot.update_kinematics()
                q = rt._get_q()
                if np.abs(q - q_prev).max() < 1e-7:
                    break
                q_prev = q
        except RuntimeError:
            self.failed += 1
            return None
        return np.clip(q, self.lo, self.hi) if np.isfinite(q).all() else None


def reference(ref: Reference, targets: np.ndarray,
              starts: dict[str, np.ndarray] | None = None) -> dict:  # fmt: skip
    """The collision-free reference for tip targets (N, tips, 3) m in the base frame.

    Candidates per frame: the reference's own previous pose (the first frame: the rest
    pose, with four times the steps) and each of ``starts`` (label -> angles (N, n): the
    methods' own results), each as it is and after `Reference.solve` toward the targets.
    A candidate is a witness only if it is verified collision-free: every capsule pair of
    the config's list at a signed distance >= 0 (Pinocchio/coal, exact) and, on a
    description with meshes, no mesh pair touching. Returns ``err`` (N, tips) m: per tip,
    the closest any witness gets it to its target (inf when a frame has no witness),
    ``q`` (N, n): the frame's chosen witness (least summed tip error; the next frame
    starts from it), ``none`` (N,) bool: frames without a witness (then the previous
    frame's choice carries on)."""
    ev, rt = ref.ev, ref.rt
    n_frames = len(targets)
    q_sel = np.empty((n_frames, len(rt.joint_names)))
    err = np.full(targets.shape[:2], np.inf)
    none = np.zeros(n_frames, bool)
    prev = ref.rt._neutral.copy()
    for i in range(n_frames):
        tg = targets[i]
        cands = [prev]
        for _ in range(4 if i == 0 else 1):  # the first frame converges from the rest pose
            q = ref.solve(tg, cands[-1])
            if q is not None:
                cands.append(q)
        for s in (starts or {}).values():
            cands.append(np.clip(s[i], ref.lo, ref.hi))  # dex-retargeting: ~1 mrad over
            q = ref.solve(tg, s[i])
            if q is not None:
                cands.append(q)
        qs = np.array(cands)
        tips, dmin, mesh = ev.evaluate(qs)
        ok = dmin >= 0 if mesh is None else (dmin >= 0) & ~mesh
        if not ok.any():
            none[i] = True
            q_sel[i] = prev
            continue
        e = np.linalg.norm(tips[ok] - tg, axis=-1)  # (witnesses, tips)
        err[i] = e.min(axis=0)
        prev = q_sel[i] = qs[ok][int(e.sum(axis=1).argmin())]
    return dict(q=q_sel, err=err, none=none, failed=ref.failed)


def human_postures(rt, kp: np.ndarray) -> np.ndarray:
    """(N, n) the human's joint angles (read off the keypoints) mapped onto the robot's joints
    by name through [mapping.joint_map] (NaN for joints it does not map)."""
    from oolglove.retarget.human import joint_angles_from_keypoints

    out = np.full((len(kp), len(rt.joint_names)), np.nan)
    for i, frame in enumerate(kp):
        for name, v in rt.human_posture(joint_angles_from_keypoints(frame, rt.side)).items():
            out[i, rt.joint_names.index(name)] = v
    return out


def pinch_engaged(cfg, kp: np.ndarray) -> np.ndarray:
    """(N, tips) bool: the fingertip takes part in a [[mapping.pinch]] that the human engages
    (its two keypoints closer than the pinch's engage_m) in that frame."""
    tip_index = {t.frame: k for k, t in enumerate(cfg.fingertips)}
    out = np.zeros((len(kp), len(cfg.fingertips)), bool)
    for p in cfg.pinches:
        d = np.linalg.norm(kp[:, p.keypoints[0]] - kp[:, p.keypoints[1]], axis=-1)
        for f in p.frames:
            if f in tip_index:
                out[:, tip_index[f]] |= d < p.engage_m
    return out


def metrics(ev: Evaluator, res: dict, kp: np.ndarray, reach_err: np.ndarray, ref: dict,
            posture: np.ndarray) -> dict:  # fmt: skip
    """Scores of one method's result ``res``; ``reach_err`` (N, tips) m is the collision-free
    reference's per-tip distance (`reference`), ``ref`` our run's result (its per-frame
    targets and pinch scale are every method's), ``posture`` the human's mapped angles
    (N, n)."""
    rt, cfg = ev.rt, ev.rt.config
    tips, dmin, mesh_hit = ev.evaluate(res["q"])
    target = ref["targets"][:, [t.keypoint for t in cfg.fingertips]]
    err = np.linalg.norm(tips - target, axis=-1)
    # the metric: the pairs whose target the collision-free reference reaches (to
    # the tolerance), less the fingers in an engaged pinch (human thumb-finger distance under
    # the pinch's engage_m: there the pinch task takes over, scored by the pinch column)
    free = ~pinch_engaged(cfg, kp)
    reach = {tol: (reach_err < tol) & free for tol in REACH_TOLS_M}
    human = np.linalg.norm(kp[:, 4] - kp[:, 8], axis=-1)
    pinch = human < PINCH_HUMAN_M
    floor = cfg.pinches[0].min_distance_m if cfg.pinches else 0.0
    pinch_target = np.maximum(ref["pinch_scale"] * human, floor)
    robot_d = np.linalg.norm(tips[:, 0] - tips[:, 1], axis=-1)
    pinch_err = np.abs(robot_d - pinch_target)[pinch]
    lo, hi = rt.lower, rt.upper
    main = reach[REACH_TOL_M]
    return dict(
        p50=np.percentile(res["wall"], 50) * 1e3, p99=np.percentile(res["wall"], 99) * 1e3,
        cpu_p99=np.percentile(res["cpu"], 99) * 1e3,
        tip_reach=err[main].mean() * 1e3 if main.any() else np.nan,
        reach_share=float(main.mean()),
        tip_by_tol={tol: (err[m].mean() * 1e3 if m.any() else np.nan, float(m.mean()))
                    for tol, m in reach.items()},
        tip_all=err.mean() * 1e3, tip_p95=np.percentile(err, 95) * 1e3,
        pinch_mean=pinch_err.mean() * 1e3 if pinch.any() else np.nan, pinch_n=int(pinch.sum()),
        coll=int((dmin < 0).sum()), depth=max(0.0, -dmin.min()) * 1e3,
        mesh=None if mesh_hit is None else int(mesh_hit.sum()),
        limits=max(0.0, float((lo - res["q"]).max()), float((res["q"] - hi).max())) * 1e3,
        failed=res["failed"], frames=len(kp),
        posture=float(np.nanmean(np.abs(res["q"] - posture))),
        jump=float(np.abs(np.diff(res["q"], axis=0)).max()) if len(kp) > 1 else 0.0,
    )  # fmt: skip


def fmt_row(hand: str, data: str, method: str, m: dict) -> str:
    pinch = "-" if not m["pinch_n"] else f"{m['pinch_mean']:.1f}"
    mesh = "-" if m["mesh"] is None else str(m["mesh"])
    cells = [
        hand, data, method, *(("-" if np.isnan(m[k]) else f"{m[k]:.3f}")
                              for k in ("p50", "p99", "cpu_p99")),
        f"{m['tip_reach']:.2f} ({100 * m['reach_share']:.0f} %)",
        f"{m['tip_all']:.1f}", f"{m['tip_p95']:.1f}",
        f"{pinch} ({m['pinch_n']})",
        f"{m['coll']} ({m['depth']:.1f})", mesh, f"{m['limits']:.2f}", f"{m['posture']:.3f}",
        f"{m['jump']:.3f}", str(m["failed"]),
    ]  # fmt: skip
    return "| " + " | ".join(cells) + " |"


HEADER = (
    "| hand | data | method | p50 ms | p99 ms | cpu p99 ms | "
    f"tip err mm, reachable (reference within {REACH_TOL_M * 1e3:g} mm), no pinch "
    "(mean, share of pairs) | tip err mm, all pairs, loose (mean) | tip p95 mm, all pairs | "
    "pinch err mm (frames) | collision frames (depth mm) | mesh collision frames | "
    "limit excess mrad | posture rad (mean) | max jump rad | failed |\n"
    "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | "
    "---: | ---: | ---: | ---: |"
)
#: the sensitivity of the headline to the reach tolerance: these methods' means per tolerance
TOL_METHODS = ("ours", "dex-vector", "dex-dexpilot", "reference")


def tol_header(methods: list[str]) -> str:
    cols = [f"{1e3 * t:g} mm: share, " + " / ".join(methods) for t in REACH_TOLS_M]
    return ("| hand | data | " + " | ".join(cols) + " |\n"
            "| --- | --- | " + " | ".join("---:" for _ in cols) + " |")  # fmt: skip


def tol_row(hand: str, data: str, scores: dict[str, dict]) -> str:
    cells = []
    for tol in REACH_TOLS_M:
        share = next(iter(scores.values()))["tip_by_tol"][tol][1]
        means = " / ".join(f"{m['tip_by_tol'][tol][0]:.2f}" for m in scores.values())
        cells.append(f"{100 * share:.0f} %: {means}")
    return f"| {hand} | {data} | " + " | ".join(cells) + " |"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=DATA, help="folder of the recordings (npz)")
    ap.add_argument("--robots", type=Path, default=ROBOTS, help="folder holding wuji_hand/")
    ap.add_argument("--max-frames", type=int, default=1200, help="frames per recording")
    ap.add_argument("--sim-s", type=float, default=10.0, help="seconds per simulated session")
    ap.add_argument("--quick", action="store_true", help="smoke run: 200 frames, one of each")
    ap.add_argument("--no-dex", action="store_true", help="skip dex-retargeting")
    ap.add_argument("--torch-index-url", default=os.environ.get("OOLGLOVE_TORCH_INDEX_URL"),
                    help="pip index for torch in the dex venv (e.g. the CPU-only one)")  # fmt: skip
    ap.add_argument("--hands", default="oolglove_hand_right,wuji_hand_right")
    ap.add_argument("--variant", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="an extra row: ours with config values changed (e.g. "
                    "collision.margin_m=0.0003, or solver.iterations=3;solver.adaptive_"
                    "iterations=False); repeatable; not a "
                    "start of the reference, so the other rows stay as they are")  # fmt: skip
    ap.add_argument("--dex-worker", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.dex_worker:
        dex_worker(*args.dex_worker)
        return 0

    from oolglove.retarget import DexHandRetargeter, load_config
    from oolglove.retarget.config import ConfigError

    n = 200 if args.quick else args.max_frames
    sets = {}
    if args.data.is_dir():
        recs = recordings(args.data, n)
        sets.update(dict(list(recs.items())[:1]) if args.quick else recs)
    glove = glove_sessions(2.5 if args.quick else args.sim_s)
    sets.update(dict(list(glove.items())[:1]) if args.quick else glove)
    fs = {k: (200.0 if k.startswith("sim-") else 120.0) for k in sets}

    py = None if args.no_dex else ensure_dex_venv(args.torch_index_url)
    print(HEADER)
    tol_rows: list[str] = []
    tol_methods: list[str] = []
    for hand in args.hands.split(","):
        try:
            cfg = load_config(hand, [args.robots])
        except ConfigError as e:
            print(f"skipping {hand}: {e}", file=sys.stderr)
            continue
        rt = DexHandRetargeter(cfg)
        ev = Evaluator(rt)
        for name, kp in sets.items():
            ours = run_ours(_unfiltered(cfg), kp, fs[name])
            starts = {"ours": ours["q"]}
            methods = {
                "ours": ours,
                "ours-nocoll": run_ours(_unfiltered(cfg, collision=False), kp, fs[name]),
            }
            if py is not None:
                for kind, label in (("vector", "dex-vector"), ("DexPilot", "dex-dexpilot")):
                    methods[label] = run_dex(py, kind, rt, cfg, ours["targets"])
            starts.update((k, v["q"]) for k, v in methods.items() if k != "ours")
            for spec in args.variant:
                methods[f"ours[{spec}]"] = run_ours(variant(_unfiltered(cfg), spec), kp, fs[name])
            tips = ours["targets"][:, [t.keypoint for t in cfg.fingertips]]
            ref = reference(Reference(cfg, ev), tips, starts)
            posture = human_postures(rt, kp)
            # the collision-free reference's chosen pose per frame: how close a method that
            # never self-collides can come (no time: it is not a real-time method); its
            # "failed" cell counts the frames without any verified witness
            nan = np.full(len(kp), np.nan)
            methods["reference"] = dict(names=rt.joint_names, q=ref["q"], wall=nan, cpu=nan,
                                        failed=int(ref["none"].sum()),
                                        not_converged=0)  # fmt: skip
            scores = {}
            for label, res in methods.items():
                scores[label] = m = metrics(ev, res, kp, ref["err"], ours, posture)
                print(fmt_row(hand, name, label, m), flush=True)
            tol_methods = [k for k in (*TOL_METHODS, *(f"ours[{v}]" for v in args.variant))
                           if k in scores]  # fmt: skip
            tol_rows.append(tol_row(hand, name, {k: scores[k] for k in tol_methods}))
    if tol_rows:
        print()
        print(tol_header(tol_methods))
        print("\n".join(tol_rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
