"""What every run directory records: versions, git commit, command line, host."""

from __future__ import annotations

import importlib.metadata
import platform
import subprocess
import sys
from pathlib import Path

from ssoc.allocator import allocator_state


def git_commit(path: str | Path | None = None) -> str | None:
    """The current commit of the checkout holding this package (``-dirty`` when it has changes), or None."""
    cwd = Path(path) if path else Path(__file__).resolve().parent
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, timeout=5, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=cwd,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return sha + ("-dirty" if dirty else "")


def versions() -> dict[str, str]:
    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    for pkg in ("ssoc", "torch", "gymnasium", "numpy", "panda3d", "ale-py"):
        try:
            out[pkg] = importlib.metadata.version(pkg)
        except importlib.metadata.PackageNotFoundError:
            continue
    return out


def run_info() -> dict:
    return {
        "versions": versions(),
        "git_commit": git_commit(),
        "command": sys.argv,
        "host": platform.node(),
        "malloc": allocator_state(),  # ssoc.allocator: "tuned" unless turned off
    }
