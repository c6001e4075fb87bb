"""Hand tracker on real recorded hand motion: IMU streams synthesised from optical mocap.

    .venv/bin/python tools/bench_realmotion.py                      # the shared recordings
    .venv/bin/python tools/bench_realmotion.py A.npz B.npz --imu ideal
    .venv/bin/python tools/bench_realmotion.py --filter-set accel_sd=0.3,jerk=1e5

For each recording (``.npz``: ``keypoints`` (N, 21, 3) m, ``fs`` Hz; default
``../shared/data/handmotion/*.npz``) the hand model is fitted to it (`oolglove.sim.recorded`),
whole-hand motion is added (the simulator's ``free`` motion: rotations up to ~70 degrees,
translations up to 15 cm), and the six modules' signals are generated at 200 Hz with the
IMU error model (default BMI270; DESIGN mounts). The profile is the fitted hand with the
sensors' biases and scales as a calibration measures them. Scored over the recorded part (not
the flat start), against the fitted model's keypoints:

- tip: fingertip RMS, mean over the five tips (mm); mean: mean keypoint RMS (mm);
- pinch: RMS error of the thumb-index tip distance (mm);
- worst: the largest per-joint RMS flexion error (deg); max: the largest flexion error of any
  joint at any frame (deg; mostly an unseen DIP); sum max: the largest error of a chain's
  observed flexion sum MCP + PIP (deg; a wrap past 180 degrees would show here).

Variants: ``tracker`` (defaults: learned coupling prior + the lever-arm split filter),
``prior only`` (the learned prior, no lever arm), ``fixed`` (fixed coupling MCP share 0.5,
DIP = 2/3 PIP, with the windowed lever-arm split: the tracker before the learned prior, the
baseline), ``split filter`` (the tracker's filter,
``SplitParams(method="filter")``, whose fields ``--filter-set name=value,...`` overrides),
``window split`` (the learned prior with the windowed lever-arm split,
``SplitParams(method="window")``), and two oracle bounds from the true
segment orientations: ``oracle fixed`` (fixed coupling) and ``oracle split`` (true MCP/PIP split,
the unseen third flexion from the learned prior). Cross-validated: the prior used on recording
k is fitted on the other recordings only. The tracker's profile has the sensors' calibrated
sensitivity matrices (`CalibrationResidual.sensors_only`); ``--no-sensor-matrices`` leaves
them out, as the calibration wizard does (only each accelerometer's scale per axis).

``--pinch-detail`` also prints, per recording, where the tracker's pinch error comes from: its
RMS when the unseen joints of one group (index MCP/PIP split, index DIP, thumb CMC/MCP split,
thumb IP, ...) are replaced by the truth, everything else the tracker's; and an experiment that
is not in the tracker: the thumb's and index's unseen joints corrected by a ridge regression on
three thumb-index distances of the tracker's own estimate (`geometry_correction`, fitted on the
other recordings' joint angles only).
"""

from __future__ import annotations

import argparse
import glob
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from oolglove import HandTracker, rotations
from oolglove.hand.coupling import fit_prior, split_within_limits
from oolglove.hand.kinematics import HandKinematics
from oolglove.hand.limits import clip_to_limits
from oolglove.hand.names import FINGERTIP_KEYPOINTS, INDEX_TIP, THUMB_TIP
from oolglove.sim import Simulator
from oolglove.sim.calibrated import CalibrationResidual, calibrated_profile
from oolglove.sim.recorded import RecordedMotion, RecordingError, load_recording
from oolglove.solver.chains import ChainSetup, decompose, joint_angles
from oolglove.solver.split import SplitParams
from oolglove.tracker import TrackerParams

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling bench's option parser
from bench_tracker import split_params

DEFAULT_DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "handmotion"
TIPS = list(FINGERTIP_KEYPOINTS)
FLEX = [i for i in range(20) if i % 4 != 1]  # every flexion joint (not the abductions)


def scores(kp, q, kp_true, q_true) -> dict:
    err = np.linalg.norm(kp - kp_true, axis=-1)
    rms = np.sqrt((err**2).mean(0)) * 1e3
    pinch = np.linalg.norm(kp[:, THUMB_TIP] - kp[:, INDEX_TIP], axis=-1)
    pinch_true = np.linalg.norm(kp_true[:, THUMB_TIP] - kp_true[:, INDEX_TIP], axis=-1)
    dq = np.degrees(np.abs(q - q_true)[:, FLEX])
    du = np.degrees(np.abs((q - q_true)[:, 0::4] + (q - q_true)[:, 2::4]))
    return {"tip": float(rms[TIPS].mean()), "mean": float(rms.mean()),
            "pinch": float(np.sqrt(np.mean((pinch - pinch_true) ** 2)) * 1e3),
            "worst": float(np.sqrt((dq**2).mean(0)).max()), "max": float(dq.max()),
            "sum max": float(du.max())}  # fmt: skip


#: Unseen joints (JOINT_NAMES indices) per group, for the pinch attribution.
PINCH_GROUPS = {
    "index split": [4, 6], "index DIP": [7], "index unseen": [4, 6, 7],
    "thumb split": [0, 2], "thumb IP": [3], "thumb unseen": [0, 2, 3],
    "both unseen": [0, 2, 3, 4, 6, 7],
}  # fmt: skip
#: Keypoint pairs (thumb, index) whose distances condition `geometry_correction`: IP-DIP,
#: tip-tip, MCP-PIP.
GEO_PAIRS = ((3, 7), (THUMB_TIP, INDEX_TIP), (2, 6))


def pinch_rms_mm(kp, kp_true) -> float:
    """RMS error (mm) of the thumb-index tip distance of keypoints (N, 21, 3) m."""
    d = np.linalg.norm(kp[:, THUMB_TIP] - kp[:, INDEX_TIP], axis=-1)
    d_true = np.linalg.norm(kp_true[:, THUMB_TIP] - kp_true[:, INDEX_TIP], axis=-1)
    return float(np.sqrt(np.mean((d - d_true) ** 2)) * 1e3)


def pinch_attribution(kin, q, q_true) -> dict:
    """Pinch RMS (mm) of joint angles q (N, 20) against q_true, as they are ("as is") and
    with each PINCH_GROUPS group's joints replaced by the truth (kin: HandKinematics)."""
    kp_true = kin.keypoints(q_true)
    out = {"as is": pinch_rms_mm(kin.keypoints(q), kp_true)}
    for name, idx in PINCH_GROUPS.items():
        qq = q.copy()
        qq[:, idx] = q_true[:, idx]
        out[name] = pinch_rms_mm(kin.keypoints(qq), kp_true)
    return out


def _geo_features(kin, q, c: int) -> np.ndarray:
    """(N, 12) features of chain c (0 thumb, 1 index) for `geometry_correction`."""
    kp = kin.keypoints(q)
    g = np.stack([np.linalg.norm(kp[:, a] - kp[:, b], axis=-1) for a, b in GEO_PAIRS], 1)
    g = 10.0 * (g - 0.07)  # dm, about 0 at a typical aperture
    u = (q[:, 4 * c] + q[:, 4 * c + 2])[:, None]
    return np.concatenate([u * g, u * u * g, u * g * g, u], axis=1)


def geometry_correction(kins, qs, prior, ridge: float = 1e-4):
    """Fit, on recordings' joint angles qs (each (N, 20) rad, with their HandKinematics
    kins), a correction of the thumb's and index's unseen joints (first flexion, third
    flexion) on top of ``prior``: a ridge regression of the truth minus the prior on
    `_geo_features` of the prior's estimate. Returns ``apply(kin, q) -> q`` (sum kept)."""
    W = {}
    for c in (0, 1):
        X, y = [], []
        for kin, q in zip(kins, qs, strict=True):
            u = q.reshape(-1, 5, 4)[..., 0] + q.reshape(-1, 5, 4)[..., 2]
            f1, f3 = prior.evaluate(u)
            qp = q.copy()
            qp[:, 4 * c], qp[:, 4 * c + 2], qp[:, 4 * c + 3] = (
                f1[:, c],
                u[:, c] - f1[:, c],
                f3[:, c],
            )
            qp = clip_to_limits(qp)
            X.append(_geo_features(kin, qp, c))
            y.append(np.stack([q[:, 4 * c] - qp[:, 4 * c], q[:, 4 * c + 3] - qp[:, 4 * c + 3]], 1))
        X, y = np.concatenate(X), np.concatenate(y)
        A = X.T @ X + ridge * X.shape[0] * np.eye(X.shape[1])
        W[c] = np.linalg.solve(A, X.T @ y)

    def apply(kin, q):
        q = q.copy()
        d = {c: _geo_features(kin, q, c) @ W[c] for c in (0, 1)}  # features of the input
        qc = q.reshape(-1, 5, 4)
        u = qc[..., 0] + qc[..., 2]
        f1 = qc[..., 0].copy()
        for c in (0, 1):
            f1[:, c] += d[c][:, 0]
            qc[:, c, 3] += d[c][:, 1]
        f1 = split_within_limits(u, f1)  # the sum kept, both flexions within their limits
        qc[..., 0], qc[..., 2] = f1, u - f1
        return clip_to_limits(q)

    return apply


def oracle_angles(r, setup: ChainSetup, true_split: bool) -> np.ndarray:
    """Joint angles from the true segment orientations: abduction and flexion sum exact,
    the rest from ``setup``'s coupling, or (true_split) the true first two flexions."""
    prof = r.true_profile
    R_WS = rotations.to_matrix(r.q_WS)
    R_seg_S = rotations.to_matrix(prof.q_segment_sensor())
    R_Wseg = np.einsum("nmij,mkj->nmik", R_WS, R_seg_S)  # R_WS R_seg_S^T
    R_rel = np.einsum("nji,ncjk->ncik", R_Wseg[:, 0], R_Wseg[:, 1:])
    abd, beta, _ = decompose(R_rel, setup.abd_sign, setup.beta_centre)
    q = joint_angles(setup, abd, beta)
    if true_split:
        for c in range(5):
            q[:, 4 * c] = r.joint_angles[:, 4 * c]
            q[:, 4 * c + 2] = r.joint_angles[:, 4 * c + 2]
    return q


def run_recording(k: int, fits, imu: str, seed: int, detail: dict | None = None,
                  filter_split: SplitParams | None = None,
                  matrices: bool = True) -> dict:  # fmt: skip
    """Scores of every variant on recording k (prior fitted on the others); ``detail``: a
    dict that receives the pinch attribution and the geometry-correction experiment;
    ``filter_split``: the "split filter" variant's settings (default
    ``SplitParams(method="filter")``); ``matrices``: whether the profile has the sensors'
    calibrated sensitivity matrices (`CalibrationResidual.matrices`)."""
    fit = fits[k]
    others = [clip_to_limits(f.joint_angles) for j, f in enumerate(fits) if j != k]
    prior = fit_prior(others)  # never sees recording k
    motion = RecordedMotion(fit)
    sim = Simulator(recording=motion, hand_motion="free", imu=imu, seed=seed)
    r = sim.run(motion.recording_span_s[1])
    residual = replace(CalibrationResidual.sensors_only(), matrices=matrices)
    profile = calibrated_profile(r.true_profile, residual, seed=seed)
    t0 = motion.recording_span_s[0]
    keep = r.t >= t0
    kp_true, q_true = r.keypoints[keep], r.joint_angles[keep]
    kin = HandKinematics.from_profile(r.true_profile)
    out = {}
    variants = {
        "tracker": TrackerParams(coupling_prior=prior),
        "prior only": TrackerParams(coupling_prior=prior, estimate_split=False),
        # the baseline stays the tracker before the learned prior (its window split)
        "fixed": TrackerParams(coupling="fixed", split=SplitParams(method="window")),
        "split filter": TrackerParams(
            coupling_prior=prior, split=filter_split or SplitParams(method="filter")
        ),
        "window split": TrackerParams(coupling_prior=prior, split=SplitParams(method="window")),
    }
    for name, params in variants.items():
        st = HandTracker(profile, params).process_states(r.t, r.accel, r.gyro)
        out[name] = scores(st["keypoints"][keep], st["joint_angles"][keep], kp_true, q_true)
        if name == "tracker" and detail is not None:
            q_est = st["joint_angles"][keep]
            detail.update(pinch_attribution(kin, q_est, q_true))
            kins = [HandKinematics(f.geometry, f.side) for j, f in enumerate(fits) if j != k]
            q_geo = geometry_correction(kins, others, prior)(kin, q_est)
            detail["+geo pinch"] = pinch_rms_mm(kin.keypoints(q_geo), kp_true)
            detail["+geo tip"] = scores(kin.keypoints(q_geo), q_geo, kp_true, q_true)["tip"]
    fixed_setup = ChainSetup.from_profile(r.true_profile)
    prior_setup = ChainSetup.from_profile(r.true_profile, prior.adjusted(profile.coupling))
    for name, setup, split in (("oracle fixed", fixed_setup, False),
                               ("oracle split", prior_setup, True)):  # fmt: skip
        q = oracle_angles(r, setup, split)[keep]
        out[name] = scores(kin.keypoints(q), q, kp_true, q_true)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recordings", nargs="*", help=".npz recordings (default: shared data)")
    ap.add_argument("--imu", default="bmi270", help="bmi270, icm42688p, lsm6dso or ideal")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--pinch-detail",
        action="store_true",
        help="also print where the pinch error comes from (see the docstring)",
    )
    ap.add_argument("--filter-set", default="", metavar="NAME=VALUE,...",
                    help="override SplitParams fields of the 'split filter' variant")  # fmt: skip
    ap.add_argument("--no-sensor-matrices", action="store_true",
                    help="profiles without the sensors' sensitivity matrices (what the wizard "
                         "measures: CalibrationResidual.matrices=False)")  # fmt: skip
    args = ap.parse_args(argv)
    try:
        filter_split = split_params("filter", args.filter_set, "--filter-set")
    except ValueError as exc:
        ap.error(str(exc))
    paths = args.recordings or sorted(glob.glob(str(DEFAULT_DATA / "*.npz")))
    if len(paths) < 2:
        print("bench_realmotion: need at least two recordings (cross-validation)", file=sys.stderr)
        return 2
    try:
        fits = [load_recording(p) for p in paths]
    except RecordingError as exc:
        print(f"bench_realmotion: {exc}", file=sys.stderr)
        return 2
    print(f"IMU {args.imu}, 200 Hz, leave-one-recording-out prior; errors vs the fitted model")
    print(f"split filter: {filter_split}")
    print(f"{'recording':22s} {'variant':13s} {'tip mm':>7s} {'mean mm':>8s} {'pinch mm':>9s}"
          f" {'worst deg':>10s} {'max deg':>8s} {'sum max':>8s}")  # fmt: skip
    table, details = [], []
    for k, fit in enumerate(fits):
        detail = {} if args.pinch_detail else None
        res = run_recording(k, fits, args.imu, args.seed, detail, filter_split,
                            not args.no_sensor_matrices)  # fmt: skip
        table.append(res)
        details.append(detail)
        for name, s in res.items():
            label = f"{fit.name[:22]:22s}" if name == "tracker" else " " * 22
            print(f"{label} {name:13s} {s['tip']:7.2f} {s['mean']:8.2f} {s['pinch']:9.2f}"
                  f" {s['worst']:10.1f} {s['max']:8.1f} {s['sum max']:8.1f}")  # fmt: skip
        print(f"{'':22s} (fit of the model to the recording: {fit.fit_rms_m * 1e3:.1f} mm RMS)")
    print("mean over recordings")
    for name in table[0]:
        m = {key: np.mean([row[name][key] for row in table]) for key in table[0][name]}
        print(f"{'':22s} {name:13s} {m['tip']:7.2f} {m['mean']:8.2f} {m['pinch']:9.2f}"
              f" {m['worst']:10.1f} {m['max']:8.1f} {m['sum max']:8.1f}")  # fmt: skip
    for variant in ("tracker", "split filter", "window split"):
        worse = [f.name for f, row in zip(fits, table, strict=True)
                 if row[variant]["tip"] > row["fixed"]["tip"]]  # fmt: skip
        print(f"recordings where {variant} is worse than the fixed coupling: {worse or 'none'}")
    if args.pinch_detail:
        print(
            "\npinch RMS (mm) of the tracker with one group of unseen joints set to the truth;"
            "\n+geo: the thumb-index geometry correction (an experiment, not in the tracker)"
        )
        names = list(details[0])
        print(f"{'recording':22s} " + " ".join(f"{n[:12]:>12s}" for n in names))
        for fit, d in zip(fits, details, strict=True):
            print(f"{fit.name[:22]:22s} " + " ".join(f"{d[n]:12.2f}" for n in names))
        print(f"{'mean':22s} " + " ".join(f"{np.mean([d[n] for d in details]):12.2f}"
                                          for n in names))  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
