"""OOL Glove SDK: from IMU glove stream to 21 hand keypoints (metres, hand frame H).

Public API (DESIGN.md section 4)::

    from oolglove import HandTracker, CalibrationProfile, HandState

Heavy parts load lazily so ``import oolglove`` stays cheap.
"""

from __future__ import annotations

__version__ = "0.1.0"

_LAZY = {
    "HandTracker": ("oolglove.tracker", "HandTracker"),
    "HandState": ("oolglove.tracker", "HandState"),
    "CalibrationProfile": ("oolglove.profile", "CalibrationProfile"),
}

__all__ = ["CalibrationProfile", "HandState", "HandTracker", "__version__"]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        module_name, attr = _LAZY[name]
        return getattr(importlib.import_module(module_name), attr)
    raise AttributeError(f"module 'oolglove' has no attribute {name!r}")
