"""Hand-tracker benchmark: keypoint accuracy on simulated sessions with ground truth, and speed.

    .venv/bin/python tools/bench_tracker.py            # full: 60 s and 10 min sessions
    .venv/bin/python tools/bench_tracker.py --quick    # a smoke run (short sessions)
    .venv/bin/python tools/bench_tracker.py --split filter --split-set accel_sd=0.3,jerk=1e5

Accuracy: mean over the 21 keypoints of the per-keypoint RMS position error (mm) and the
fingertip RMS (mean over the five tips, mm), per motion preset, for
(a) ``follow_model``: the simulated hand follows the tracker's own geometry and coupling; the
    profile has the sensors' biases and scales as a calibration measures them (residual 1 mg,
    0.02 deg/s, 0.1 %);
(b) ``realistic``: the true hand's geometry (bone lengths ~5 %, joint centres 2-4 mm), mounts
    (3 deg) and coupling (DIP/PIP and MCP share varying +-0.15 in time) differ from the model;
    the profile is what a calibration would estimate (bone lengths 2 %, positions 1 mm, mounts
    1 deg, sensors as in (a)), so geometry and coupling still differ from the truth.
Beside ours (defaults: heading drift correction and the lever-arm MCP/PIP split), ours with
the profile's fixed split, and a naive baseline: the same per-module fusion and kinematics
with the fixed split and no drift correction. IMU: BMI270 datasheet model, 200 Hz.

``--split filter`` makes "ours" use the lever-arm split filter (``SplitParams(method="filter")``)
instead of the window estimator; ``--split-set name=value,...`` overrides `SplitParams` fields
of "ours" (for either method).

Speed: ``HandTracker.update`` latency per frame (six modules) and ``process`` throughput,
beside vqf's ``updateBatch`` on the same six streams, all on one core in this process.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from oolglove import HandTracker
from oolglove.hand.names import FINGERTIP_KEYPOINTS
from oolglove.sim.calibrated import CalibrationResidual, calibrated_profile
from oolglove.sim.simulator import simulate
from oolglove.solver.split import SplitParams
from oolglove.tracker import TrackerParams


def variants(split: SplitParams | None = None) -> dict:
    """The trackers compared: ours (defaults, or the given split settings), ours with the
    fixed split, the naive baseline."""
    return {
        "ours": TrackerParams(split=split),
        "fixed split": TrackerParams(estimate_split=False),
        "naive": TrackerParams(heading_correction=False, estimate_split=False),
    }


#: The trackers compared with the default settings.
VARIANTS = variants()


def split_params(method: str, overrides: str = "", option: str = "--split-set") -> SplitParams:
    """SplitParams with ``method`` and ``overrides`` ("name=value,..."; numbers). Unknown
    names and non-numbers are ValueErrors naming them (and ``option``)."""
    kw: dict = {"method": method}
    fields = set(SplitParams.__dataclass_fields__) - {"method"}
    for item in filter(None, (x.strip() for x in overrides.split(","))):
        name, sep, value = (x.strip() for x in item.partition("="))
        if not sep or name not in fields:
            raise ValueError(f"{option}: expected name=value with name one of "
                             f"{sorted(fields)}, got {item!r}")  # fmt: skip
        try:
            kw[name] = int(value) if name == "window" else float(value)
        except ValueError:
            raise ValueError(f"{option}: {name}: expected a number, got {value!r}") from None
    return SplitParams(**kw)


PRESETS = ("still", "flex_extend", "pinch", "spread", "grasp", "typing")
TIPS = list(FINGERTIP_KEYPOINTS)


def keypoint_errors(kp: np.ndarray, truth: np.ndarray, window: slice = slice(None)):
    """(mean keypoint RMS, fingertip RMS) in mm over the frames in ``window``."""
    err = np.linalg.norm(kp[window] - truth[window], axis=-1)
    rms = np.sqrt((err**2).mean(0)) * 1000.0
    return float(rms.mean()), float(rms[TIPS].mean())


def session(preset: str, realism: str, duration_s: float, seed: int, imu: str,
            matrices: bool = True):  # fmt: skip
    """A simulated session and the profile a calibration would give (``matrices``: with the
    sensors' sensitivity matrices, `CalibrationResidual.matrices`)."""
    r = simulate(preset, duration_s, realism=realism, seed=seed, imu=imu)
    base = (
        CalibrationResidual.sensors_only() if realism == "follow_model" else CalibrationResidual()
    )
    residual = replace(base, matrices=matrices)
    return r, calibrated_profile(r.true_profile, residual, seed=seed)


def accuracy_rows(duration_s: float, seed: int, imu: str, presets=PRESETS, trackers=None,
                  matrices: bool = True):  # fmt: skip
    """Per (realism, preset): (mean, tip) errors in mm for each of ``trackers`` (default
    VARIANTS)."""
    trackers = trackers or VARIANTS
    rows = []
    for realism in ("follow_model", "realistic"):
        for preset in presets:
            r, profile = session(preset, realism, duration_s, seed, imu, matrices)
            errs = [
                keypoint_errors(HandTracker(profile, p).process(r.t, r.accel, r.gyro), r.keypoints)
                for p in trackers.values()
            ]
            rows.append((realism, preset, *errs))
    return rows


def growth_rows(duration_s: float, seed: int, imu: str, presets=("typing", "grasp"),
                trackers=None, matrices: bool = True):  # fmt: skip
    """Error over the whole, the first and the last minute of long sessions (growth?)."""
    trackers = trackers or VARIANTS
    rows = []
    n_min = 60 * 200  # frames in one minute at 200 Hz
    for realism in ("follow_model", "realistic"):
        for preset in presets:
            r, profile = session(preset, realism, duration_s, seed, imu, matrices)
            first, last = slice(0, n_min), slice(len(r.t) - n_min, None)
            for name, params in trackers.items():
                kp = HandTracker(profile, params).process(r.t, r.accel, r.gyro)
                rows.append((realism, preset, name, keypoint_errors(kp, r.keypoints),
                             keypoint_errors(kp, r.keypoints, first),
                             keypoint_errors(kp, r.keypoints, last)))  # fmt: skip
    return rows


def speed(n_frames: int, seed: int, imu: str, ours: TrackerParams | None = None) -> dict:
    """update latency (ms) and process throughput (frames/s), with and without the split
    estimator (``ours``, default the defaults), and vqf updateBatch on the same six streams
    (frames/s).

    Also ``{key}update_process_diff_m``: the largest keypoint difference (m) between the timed
    ``update`` calls and the timed ``process`` call, so the two timings are of the same work
    (``process`` equals ``update`` N times, DESIGN.md section 4)."""
    import vqf

    r, profile = session("typing", "follow_model", n_frames / 200.0, seed, imu)
    out = {"frames": len(r.t)}
    ours = ours or TrackerParams()
    for key, params in (("", ours), ("fixed_", TrackerParams(estimate_split=False))):
        tracker = HandTracker(profile, params)
        lat = np.empty(len(r.t))
        kp_update = np.empty((len(r.t), 21, 3))
        for k in range(len(r.t)):
            t0 = time.perf_counter()
            state = tracker.update(r.t[k], r.accel[k], r.gyro[k])
            lat[k] = time.perf_counter() - t0
            kp_update[k] = state.keypoints
        t0 = time.perf_counter()
        kp_process = HandTracker(profile, params).process(r.t, r.accel, r.gyro)
        out[key + "process_fps"] = len(r.t) / (time.perf_counter() - t0)
        out[key + "update_process_diff_m"] = float(np.abs(kp_process - kp_update).max())
        out[key + "update_p50_ms"] = float(np.percentile(lat, 50) * 1e3)
        out[key + "update_p99_ms"] = float(np.percentile(lat, 99) * 1e3)
    t0 = time.perf_counter()
    for i in range(6):
        vqf.VQF(1 / 200.0).updateBatch(np.ascontiguousarray(r.gyro[:, i]),
                                       np.ascontiguousarray(r.accel[:, i]))  # fmt: skip
    out["vqf_batch_fps"] = len(r.t) / (time.perf_counter() - t0)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short sessions (smoke run)")
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--imu", default="bmi270", help="bmi270, icm42688p, lsm6dso or ideal")
    ap.add_argument(
        "--split",
        choices=("window", "filter"),
        default=None,
        help="the split estimator of 'ours' (default: SplitParams' default)",
    )
    ap.add_argument("--split-set", default="", metavar="NAME=VALUE,...",
                    help="override SplitParams fields of 'ours'")  # fmt: skip
    ap.add_argument("--no-sensor-matrices", action="store_true",
                    help="profiles without the sensors' sensitivity matrices (what the wizard "
                         "measures: CalibrationResidual.matrices=False)")  # fmt: skip
    args = ap.parse_args(argv)
    try:
        split = split_params(args.split or SplitParams().method, args.split_set)
    except ValueError as exc:
        ap.error(str(exc))
    trackers = variants(split)
    short, long_ = (5.0, 70.0) if args.quick else (60.0, 600.0)
    n_speed = 1000 if args.quick else 12000

    print(f"Keypoint accuracy, {short:.0f} s sessions, IMU {args.imu}, 200 Hz, seed {args.seed}")
    print(f"ours: {split}")
    print("profiles: " + ("without" if args.no_sensor_matrices else "with")
          + " the sensors' sensitivity matrices")  # fmt: skip
    print("mean = mean over keypoints of per-keypoint RMS, tip = fingertip RMS, both mm")
    print(f"{'':26s}" + "".join(f"{name:>18s}" for name in trackers))
    print(f"{'realism':13s} {'preset':12s}" + "        mean   tip" * len(trackers))
    matrices = not args.no_sensor_matrices
    rows = accuracy_rows(short, args.seed, args.imu, trackers=trackers, matrices=matrices)
    for realism, preset, *errs in rows:
        print(f"{realism:13s} {preset:12s}" + "".join(f"{m:12.2f} {t:5.2f}" for m, t in errs))
    for realism in ("follow_model", "realistic"):
        errs = np.array([r[2:] for r in rows if r[0] == realism])  # (presets, variants, 2)
        print(f"{realism:13s} {'mean | max':12s}" + "".join(
            f"{errs[:, i, 0].mean():6.2f}|{errs[:, i, 0].max():5.2f} "
            f"{errs[:, i, 1].mean():5.2f}|{errs[:, i, 1].max():5.2f}"
            for i in range(errs.shape[1])))  # fmt: skip

    print(f"\nGrowth over a {long_ / 60:.0f} min session: whole | first minute | last minute "
          "(mean, tip; mm)")  # fmt: skip
    growth = growth_rows(long_, args.seed, args.imu, trackers=trackers, matrices=matrices)
    for realism, preset, name, whole, first, last in growth:
        print(f"{realism:13s} {preset:8s} {name:11s} {whole[0]:5.2f} {whole[1]:5.2f} | "
              f"{first[0]:5.2f} {first[1]:5.2f} | {last[0]:5.2f} {last[1]:5.2f}")  # fmt: skip

    s = speed(n_speed, args.seed, args.imu, trackers["ours"])
    rt = 200.0
    print(f"\nSpeed ({s['frames']} frames of 6 modules, one core)")
    for name, key in (("ours", ""), ("fixed split", "fixed_")):
        print(
            f"{name:12s} update p50 {s[key + 'update_p50_ms']:.3f} ms, "
            f"p99 {s[key + 'update_p99_ms']:.3f} ms; process {s[key + 'process_fps']:,.0f} "
            f"frames/s = {s[key + 'process_fps'] / rt:.0f}x real time at {rt:.0f} Hz "
            f"(process vs update: max {s[key + 'update_process_diff_m']:.1e} m)"
        )
    print(
        f"vqf updateBatch, same 6 streams: {s['vqf_batch_fps']:,.0f} frames/s "
        f"(ours process / vqf = {s['process_fps'] / s['vqf_batch_fps']:.2f})"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
