"""`oolglove._jit`: the compiled kernels' disk cache is keyed on the kernel modules' sources,
so an edit of one module cannot leave another module's cached kernel calling its old code."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

from oolglove import _jit

PACKAGE = Path(_jit.__file__).resolve().parent


def _copy(tmp_path: Path) -> Path:
    root = tmp_path / "pkg"
    shutil.copytree(PACKAGE, root, ignore=shutil.ignore_patterns("__pycache__"))
    return root


def test_digest_follows_kernel_sources_only(tmp_path):
    root = _copy(tmp_path)
    before = _jit.kernel_sources_digest(root)
    assert before == _jit.kernel_sources_digest(PACKAGE)
    # a module without kernels: same digest
    (root / "cli" / "__init__.py").write_text((root / "cli" / "__init__.py").read_text() + "\n#\n")
    assert _jit.kernel_sources_digest(root) == before
    # a kernel module that another one calls into (the split filter, called by the solve)
    callee = root / "solver" / "split_filter.py"
    callee.write_text(callee.read_text() + "\n# edited\n")
    edited = _jit.kernel_sources_digest(root)
    assert edited != before and len(edited) == 16


def _cache_dir_in_child(env: dict) -> str:
    code = "import numba, oolglove._jit as j; print(numba.config.CACHE_DIR)"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True, timeout=120)  # fmt: skip
    return out.stdout.strip()


def test_cache_folder_is_per_digest_and_numba_cache_dir_wins(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "OOLGLOVE_NO_JIT")}
    env["XDG_CACHE_HOME"] = str(tmp_path / "xdg")
    want = tmp_path / "xdg" / "oolglove" / "numba" / _jit.kernel_sources_digest()
    assert Path(_cache_dir_in_child(env)) == want
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "mine")
    assert Path(_cache_dir_in_child(env)) == tmp_path / "mine"
