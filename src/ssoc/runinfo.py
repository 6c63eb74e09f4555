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


_LOADED: dict[str, str | None] = {}


def loaded_commit() -> str | None:
    """The commit of the code this process runs: :func:`git_commit` as of its first call in the process, the same
    on every later call even if the checkout has changed since. A process that trains several runs (``ssoc
    reproduce`` or ``ssoc sweep`` with one job, a notebook) keeps running the modules it imported, so a later
    commit would misname them; sweeps import every agent module before their first run
    (:func:`ssoc.agents.import_all`) and call this at the same moment."""
    if "commit" not in _LOADED:
        _LOADED["commit"] = git_commit()
    return _LOADED["commit"]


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
        "git_commit": loaded_commit(),
        "command": sys.argv,
        "host": platform.node(),
        "malloc": allocator_state(),  # ssoc.allocator: "tuned" unless turned off
    }
