"""The one place that compiles numerical kernels: numba's ``njit`` with the project's settings.

Kernels are plain Python functions over numpy arrays and floats (loops, no objects), compiled
on first call and cached on disk (numba's cache: ``__pycache__`` beside the module, or a user
cache folder where that is not writable), so only the first process after an install pays
the compile time. ``OOLGLOVE_NO_JIT=1`` runs them as plain Python (slow; for debugging a
kernel with pdb or coverage).

Settings: ``cache=True``; ``nogil=True`` (a kernel touches only its own arrays, so two gloves
tracked on two threads run their kernels at the same time); ``error_model="numpy"`` (a
division by zero gives inf/nan as in numpy, no exception check in the inner loops);
``fastmath`` stays off, so results are the IEEE ones and a kernel can be compared to numpy
code to rounding.
"""

from __future__ import annotations

import os

__all__ = ["njit"]

if os.environ.get("OOLGLOVE_NO_JIT"):

    def njit(fn):
        return fn

else:
    import numba

    def njit(fn):
        """Compile ``fn`` with numba (nopython mode, cached on disk, without the GIL)."""
        return numba.njit(cache=True, nogil=True, error_model="numpy")(fn)
