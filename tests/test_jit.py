"""The compile cache is keyed by the whole package's sources, so an edit to a
compiled function called from another file can never leave stale machine code."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import heli2dof

SHOW = "import heli2dof.jit as j; print(j._CACHE_DIR)"


def cache_dir(root: Path, **env: str) -> str:
    environ = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    environ |= {"PYTHONPATH": str(root)} | env
    return subprocess.run(
        [sys.executable, "-c", SHOW], env=environ, capture_output=True, text=True, check=True
    ).stdout.strip()


def test_any_source_edit_moves_the_cache(tmp_path) -> None:
    copy = tmp_path / "heli2dof"
    shutil.copytree(
        Path(heli2dof.__file__).parent, copy, ignore=shutil.ignore_patterns("__pycache__")
    )
    before = cache_dir(tmp_path)
    assert before.startswith(str(copy / "__pycache__" / "numba-"))
    with open(copy / "controllers" / "step.py", "a") as fh:
        fh.write("\n# an edit in a file that run_samples calls into\n")
    after = cache_dir(tmp_path)
    assert after != before and after.startswith(str(copy / "__pycache__" / "numba-"))
    assert cache_dir(tmp_path) == after  # stable while nothing changes


def test_a_user_cache_dir_is_respected(tmp_path) -> None:
    assert cache_dir(Path(heli2dof.__file__).parents[1], NUMBA_CACHE_DIR=str(tmp_path)) == ""
