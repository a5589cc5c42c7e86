"""Which code made a result: biodream's version, its git commit and where it was imported
from, and the libraries. Run directories keep one record per training session
(``timing.json``, ``code``); encoders keep one in ``encoder.json``."""

from __future__ import annotations

import platform
import subprocess
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import torch


def provenance() -> dict[str, Any]:
    """biodream version and git commit (``-dirty`` when the tree has changes), libraries."""
    try:
        ver = version("biodream")
    except PackageNotFoundError:
        ver = None
    here = Path(__file__).resolve().parents[1]  # src/biodream
    commit = None
    try:
        git = ["git", "-C", str(here)]
        commit = subprocess.run(
            [*git, "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            [*git, "status", "--porcelain", "--", "."], capture_output=True, text=True, timeout=10
        ).stdout.strip()
        commit += "-dirty" if dirty else ""
    except (OSError, subprocess.SubprocessError):
        pass
    try:
        ale = version("ale-py")
    except PackageNotFoundError:
        ale = None
    return {
        "biodream": ver,
        "commit": commit,
        "package": str(here),  # where biodream was imported from (a worktree or the checkout)
        "torch": torch.__version__,
        "ale_py": ale,
        "python": platform.python_version(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
