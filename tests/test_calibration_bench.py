"""tools/bench_calibration.py runs (a one-hand smoke run) and prints its tables."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_bench_calibration_smoke():
    out = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "bench_calibration.py"), "--n", "1",
         "--presets", "grasp", "--duration", "2", "--no-realmotion", "--timing", "fast"],
        capture_output=True, text=True, timeout=120, check=True, cwd=ROOT,
    ).stdout  # fmt: skip
    assert "1 of 1 sessions passed" in out and "grasp: mean ratio estimated / true" in out
    assert "split method 'filter'" in out and "palm length 3 mm" in out
    row = next(line.split() for line in out.splitlines() if line.strip().startswith("0 "))
    assert row[1] == "yes" and int(row[2]) == 6  # passed, no take redone
    wizard_s, mount_deg, gyro_dps = float(row[3]), float(row[5]), float(row[6])
    assert 10 < wizard_s < 120 and mount_deg < 2.0 and gyro_dps < 0.05


def test_bench_calibration_decompose_and_closure_smoke():
    out = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "bench_calibration.py"), "--n", "1",
         "--presets", "grasp", "--duration", "3", "--no-realmotion", "--timing", "fast",
         "--decompose", "--closure", "--geometry-sensitivity"],
        capture_output=True, text=True, timeout=300, check=True, cwd=ROOT,
    ).stdout  # fmt: skip
    lines = out.splitlines()
    k = next(k for k, line in enumerate(lines) if line.startswith("decomposition"))
    names = lines[k + 1].split()[2:]  # est, then one column per group
    row = dict(zip(names, map(float, lines[k + 2].split()[2:]), strict=True))
    assert row["est"] > 1.0 and len(names) == 15
    assert row["geometry"] < row["est"]  # the true geometry is better than the estimate
    assert abs(row["all"] - 1.0) < 1e-3  # every group together is the true profile
    k = next(k for k, line in enumerate(lines) if line.startswith("geometry sensitivity"))
    sens = [float(v) for v in lines[k + 2].split()[3:]]  # 0.25, 0.5, 1, 2 mm
    assert len(sens) == 4 and sens[-1] > max(1.2, sens[0])  # 2 mm off costs more than 0.25
    k = next(k for k, line in enumerate(lines) if line.startswith("closure experiment"))
    cl = lines[k + 2].split()
    assert cl[0] == "0" and cl[2] in ("yes", "no") and lines[k + 3].startswith("mean")
