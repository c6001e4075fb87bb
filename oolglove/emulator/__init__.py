"""The glove firmware, emulated: a transport-agnostic core and its front ends.

- `core.DeviceCore`: commands in, messages out, injectable clock (pure logic).
- `motion`: what the IMUs feel (`MotionSource`, `RestingHandMotion`); `oolglove.sim` plugs
  in richer sources.
- `faults`: seeded link faults (drop, corrupt, delete, duplicate, reorder) and clock faults.
- `pty.PtyEmulator`: serial front end on a pseudo-terminal (``oolglove emulate --pty``).
- `sim_device.SimDevice`: in-process front end behind ``sim://`` URLs.
- `slcan` (CAN engineer): slcan front end (``oolglove emulate --slcan``).
"""

from oolglove.emulator.core import DeviceConfig, DeviceCore
from oolglove.emulator.faults import FaultConfig, FrameFaults
from oolglove.emulator.motion import MotionSource, RestingHandMotion

__all__ = [
    "DeviceConfig",
    "DeviceCore",
    "FaultConfig",
    "FrameFaults",
    "MotionSource",
    "RestingHandMotion",
]
