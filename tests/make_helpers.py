"""Shared helpers of the tests that run ``make`` on a copy of the project (test_pipeline.py, test_outputs_make.py)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def copy_project(root: Path) -> None:
    """Copy the Makefile, mk/, pyproject.toml, uv.lock and the cwstab sources (with their mtimes) into ``root``;
    mark the venv as installed (``.stamp``: the commands come from the venv running the tests)."""
    shutil.copy2(REPO / "Makefile", root / "Makefile")
    shutil.copy2(REPO / "pyproject.toml", root / "pyproject.toml")
    shutil.copy2(REPO / "uv.lock", root / "uv.lock")
    shutil.copytree(REPO / "mk", root / "mk")
    shutil.copytree(REPO / "cwstab", root / "cwstab", ignore=shutil.ignore_patterns("__pycache__"))
    (root / ".stamp").touch()
    # the venv's uv, behind a wrapper made now: uv links its files from its cache, so the venv's own uv binary
    # can be older than the copied mk/uv-requirements.txt (a fresh clone's checkout time), and make would then
    # bootstrap build/uv in the copy (seen in the clean-clone make test)
    wrapper = root / ".uv"
    wrapper.write_text(f'#!/bin/sh\nexec "{Path(sys.executable).parent / "uv"}" "$@"\n')
    wrapper.chmod(0o755)


def run_make(root: Path, *args: str, extra_env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    """Run make in ``root`` with the test's venv, ``LOGS=logs`` and no firmware build, then ``args`` (variables
    and targets); the parent make's flags are not passed on."""
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}
    env.update(extra_env or {})
    cmd = [
        "make",
        "--no-print-directory",
        "-C",
        str(root),
        f"BIN={Path(sys.executable).parent}",
        f"STAMP={root / '.stamp'}",
        f"UV={root / '.uv' if (root / '.uv').exists() else Path(sys.executable).parent / 'uv'}",  # nothing to bootstrap
        "LOGS=logs",
        "FIRMWARE_ARG=",  # no cross-compilation here, even where arm-none-eabi-gcc is installed
        *args,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600, check=False)
