"""Ending the processes a test starts: whatever happens, none is left running after it."""

from __future__ import annotations

import subprocess

import pytest


def finish(proc: subprocess.Popen, timeout_s: float = 20.0, what: str = "the command"):
    """(stdout rest, stderr) once ``proc`` ends by itself within ``timeout_s`` s (it was sent
    a signal, or its input ended); a process that does not end is killed and the test fails
    saying so (with the end of its stderr)."""
    try:
        return proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
        pytest.fail(f"{what} did not end within {timeout_s:g} s; stderr: {(err or '')[-2000:]}")
