"""Suite-wide set-up: Ctrl-C reaches the processes the tests start, and the compiled kernels
are built (or loaded from numba's disk cache) once, before any test starts a process that
needs them.

A suite started in the background by a non-interactive shell (``(make test &)``) inherits
SIGINT ignored, and so would every process it starts: the CLIs' Ctrl-C tests (the summary on
Ctrl-C, no partial profile) would then fail for a reason that is not theirs.
`pytest_configure` gives the suite the default handler back, which its children then inherit
as the default action.

On a clean clone the first `HandTracker` compiles the tracker's kernels (about 15 s idle,
more on a loaded machine) and the first `DexHandRetargeter` the retargeter's. A test that
starts `oolglove stream` or `oolglove retarget` in a subprocess and waits 20 s for its first
message would spend that time compiling and fail. One frame through each here puts every
kernel in the on-disk cache, which later processes load in well under a second.
"""

from __future__ import annotations

import signal

import numpy as np
import pytest


def pytest_configure(config):
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels():
    from oolglove import CalibrationProfile, HandTracker
    from oolglove.hand.kinematics import HandKinematics
    from oolglove.solver.split import SplitParams
    from oolglove.tracker import TrackerParams

    profile = CalibrationProfile.default("right")
    accel = np.tile([0.0, 0.0, 9.81], (3, 6, 1))
    gyro = np.zeros((3, 6, 3))
    for method in ("filter", "window"):
        tracker = HandTracker(profile, TrackerParams(split=SplitParams(method=method)))
        tracker.update(0.0, accel[0], gyro[0])
        tracker.process(np.array([0.005, 0.010]), accel[1:], gyro[1:])
    from oolglove.retarget.dexhand import DexHandRetargeter

    try:
        retargeter = DexHandRetargeter("oolglove_hand_right")
    except ImportError:  # placo (the teleop extra) absent: the retargeter's tests skip anyway
        return
    retargeter.retarget(HandKinematics(profile.geometry, "right").keypoints(np.zeros(20)), "right")
