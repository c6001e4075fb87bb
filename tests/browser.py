"""Headless Chromium for tests: screenshots of a page (Debian's ``chromium``, apt).

The flags are the ones this closed network needs (without them Chromium stalls on background
fetches); every run gets a fresh profile directory.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None, reason="Debian's chromium is not installed (apt-get install chromium)"
)
FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--hide-scrollbars",
         "--enable-unsafe-swiftshader")  # fmt: skip


def screenshot(url: str, out: Path, size=(900, 600), wait_ms: int = 6000, *, attempts: int = 3,
               timeout_s: float = 40.0) -> np.ndarray:  # fmt: skip
    """Load ``url``, let it run ``wait_ms`` of virtual time, save a PNG; (H, W, 3) uint8.

    A headless Chromium that hangs (it does, rarely, under virtual time: one run in several
    dozen here) is killed with its whole process group and started again with a fresh
    profile, up to ``attempts`` times; a page that loads but shows the wrong thing is not
    retried here (the caller's assertions see it)."""
    from PIL import Image

    errors = []
    for _ in range(attempts):
        out.unlink(missing_ok=True)  # never a stale picture from a killed attempt
        with tempfile.TemporaryDirectory(prefix="chromium-") as profile:
            cmd = [CHROMIUM, *FLAGS, f"--user-data-dir={profile}",
                   f"--window-size={size[0]},{size[1]}", f"--virtual-time-budget={wait_ms}",
                   f"--screenshot={out}", url]  # fmt: skip
            proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                    text=True, start_new_session=True)  # fmt: skip
            try:
                _, err = proc.communicate(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.communicate()
                errors.append(f"timed out after {timeout_s:g} s")
                continue
        if out.exists():
            return np.asarray(Image.open(out).convert("RGB"))
        errors.append(f"rc {proc.returncode}: {err[-1000:]}")
    raise AssertionError(f"chromium wrote no screenshot of {url}: " + "; ".join(errors))


def pixels_of_colour(image: np.ndarray, rgb, min_share: float = 0.15,
                     min_cos: float = 0.985) -> np.ndarray:  # fmt: skip
    """Boolean mask of the pixels that show ``rgb`` blended over a white background: their
    distance from white points the way rgb's does (cosine >= ``min_cos``), with at least
    ``min_share`` of rgb's strength. Chromium builds differ in how much they blend small
    anti-aliased points (156.0.8078.159 draws the viewer's spheres at 20-45 % strength,
    .149 at full), so a test must not ask for the exact colour; grey and white (the grid,
    the panels) and the other chain colours stay out."""
    d = 255.0 - image.astype(float)
    r = 255.0 - np.asarray(rgb, float)
    along = d @ r
    norm = np.linalg.norm(d, axis=-1) * np.linalg.norm(r)
    return (along >= min_cos * norm) & (along >= min_share * (r @ r)) & (norm > 0)
