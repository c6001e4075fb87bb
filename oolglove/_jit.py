"""The one place that compiles numerical kernels: numba's ``njit`` with the project's settings.

Kernels are plain Python functions over numpy arrays and floats (loops, no objects), compiled
on first call and cached on disk, so only the first process after an install or an edit pays
the compile time. ``OOLGLOVE_NO_JIT=1`` runs them as plain Python (slow; for debugging a
kernel with pdb or coverage).

The cache folder is ``$XDG_CACHE_HOME/oolglove/numba/<digest>`` (``~/.cache`` without it), the
digest that of every kernel module's source (`kernel_sources_digest`). numba keys a cached
kernel on its own file's time stamp only, so a kernel that calls one in another module kept
the old callee's machine code after an edit of that module alone (an editable install after a
``git pull``); a new digest is a new, empty folder. ``NUMBA_CACHE_DIR``, when set, is used as
it is; a folder that cannot be written makes numba fall back to ``__pycache__``.

Settings: ``cache=True``; ``nogil=True`` (a kernel touches only its own arrays, so two gloves
tracked on two threads run their kernels at the same time); ``error_model="numpy"`` (a
division by zero gives inf/nan as in numpy, no exception check in the inner loops);
``fastmath`` stays off, so results are the IEEE ones and a kernel can be compared to numpy
code to rounding.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

__all__ = ["kernel_sources_digest", "njit"]

_PACKAGE = Path(__file__).resolve().parent
_MARK = b"from oolglove._jit import njit"


def kernel_sources_digest(package: Path = _PACKAGE) -> str:
    """Hex digest (16 characters) of the sources of the package's modules that compile
    kernels (those importing this module's ``njit``), names included."""
    h = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        text = path.read_bytes()
        if _MARK in text:
            h.update(path.relative_to(package).as_posix().encode() + b"\0" + text + b"\0")
    return h.hexdigest()[:16]


def _cache_dir() -> str:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return str(Path(base) / "oolglove" / "numba" / kernel_sources_digest())


if os.environ.get("OOLGLOVE_NO_JIT"):

    def njit(fn):
        return fn

else:
    import numba

    if not os.environ.get("NUMBA_CACHE_DIR"):
        numba.config.CACHE_DIR = _cache_dir()

    def njit(fn):
        """Compile ``fn`` with numba (nopython mode, cached on disk, without the GIL)."""
        return numba.njit(cache=True, nogil=True, error_model="numpy")(fn)
