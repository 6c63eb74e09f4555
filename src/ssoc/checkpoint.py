"""Atomic checkpoint files, loaded with ``torch.load(..., weights_only=True)``."""

from __future__ import annotations

import json
import os
import re
import tempfile
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

import torch

from ssoc.errors import UserError

CHECKPOINT_FORMAT = 1  # the trainer's checkpoint.pt and best.pt


class CheckpointError(UserError):
    """A checkpoint that cannot be read (missing, truncated, not ours): the CLI exits with code 2."""


def mismatch_summary(error: BaseException, limit: int = 400) -> str:
    """``error`` (torch's multi-line "Error(s) in loading state_dict ..." or a KeyError) as one line of at most
    ``limit`` characters, for a :class:`CheckpointError` message: the CLI prints errors on one line."""
    text = " ".join(str(error).split())
    return text if len(text) <= limit else text[: limit - 3].rstrip() + "..."


def write_atomic(path: str | os.PathLike, write: Callable[[BinaryIO], None]) -> None:
    """Call ``write`` on a temporary file in ``path``'s folder, fsync it, then rename it over ``path``: a reader
    sees either the old file or the new one, never a half-written file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json_atomic(path: str | os.PathLike, obj: Any) -> None:
    """Write JSON so that ``path`` holds either the old or the new text, whatever happens (config.json is
    rewritten on every resume, and a run cannot resume without it)."""
    text = json.dumps(obj, indent=2, default=str) + "\n"
    write_atomic(path, lambda f: f.write(text.encode()))


def save_atomic(obj: Any, path: str | os.PathLike) -> None:
    """Write ``obj`` with torch.save atomically (:func:`write_atomic`)."""
    write_atomic(path, lambda f: torch.save(obj, f))


def unreadable_reason(e: Exception) -> str:
    """Why torch.load refused a file, in one line. torch's own weights-only message runs to many lines and advises
    ``weights_only=False``, which ssoc never does (it would run pickled code): keep only what names the cause."""
    text = re.sub(r"\x1b\[[0-9;]*m", "", str(e))
    found = re.search(r"Unsupported global: GLOBAL (\S+)", text)
    if found:
        return f"it holds a pickled object ({found.group(1)}), and ssoc loads only tensors and plain data"
    found = re.search(r"WeightsUnpickler error:\s*(.+)", text)
    if found:
        return f"not a torch checkpoint ({found.group(1).strip()})"
    if isinstance(e, OSError | KeyError | EOFError) or "PytorchStreamReader" in text or "zip archive" in text:
        return f"truncated or not a torch file ({type(e).__name__}: {text.splitlines()[0] if text else ''})"
    return f"{type(e).__name__}: {text.splitlines()[0] if text else ''}"


def load_checkpoint(path: str | os.PathLike, map_location: str | torch.device = "cpu") -> dict:
    """Load a checkpoint written by :func:`save_atomic` (weights only: no pickled code is executed)."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
    try:
        obj = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as e:  # noqa: BLE001 - any unpickling error means an unreadable file
        raise CheckpointError(f"unreadable checkpoint {path}: {unreadable_reason(e)}") from e
    if not isinstance(obj, dict) or "format" not in obj:
        raise CheckpointError(f"{path} is not an ssoc checkpoint")
    return obj


class RunDirBusy(UserError):
    """Another live process trains in the run directory: the CLI exits with code 2 and nothing is written."""


class RunDirLock:
    """An exclusive lock on a run directory (``flock`` on ``RUN_DIR/.lock``) held while a process trains there.

    Two processes training in one directory would overwrite each other's checkpoint, and a resume replaces the
    CSV logs that the other process still appends to. The kernel drops the lock when its holder exits, however it
    exits, so a crashed or killed run never leaves a stale lock behind. Where ``fcntl`` does not exist (Windows)
    this is a no-op."""

    def __init__(self, run_dir: str | os.PathLike) -> None:
        self.path = Path(run_dir) / ".lock"
        self._file: Any = None

    def acquire(self) -> RunDirLock:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return self
        f = open(self.path, "a+")  # noqa: SIM115 - held open for the lock's lifetime
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.seek(0)
            holder = f.read().strip() or "unknown"
            f.close()
            raise RunDirBusy(
                f"{self.path.parent} is in use by another training process (pid {holder}); wait for it to end, "
                "or stop it first (SIGTERM checkpoints at the end of its episode)"
            ) from None
        f.seek(0)
        f.truncate()
        f.write(str(os.getpid()))
        f.flush()
        self._file = f
        return self

    def release(self) -> None:
        if self._file is not None:
            self._file.close()  # closing the descriptor drops the flock
            self._file = None


def first_nonfinite_tensor(tree: Any, prefix: str = "") -> str | None:
    """Dotted name of the first floating-point tensor in ``tree`` (nested dicts and lists, e.g. a state dict)
    that holds a NaN or inf, or None: one host-device sync per device, not one per tensor."""
    named: list[tuple[str, torch.Tensor]] = []

    def walk(x: Any, name: str) -> None:
        if isinstance(x, torch.Tensor):
            if x.is_floating_point() or x.is_complex():
                named.append((name, x))
        elif isinstance(x, dict):
            for k, v in x.items():
                walk(v, f"{name}.{k}" if name else str(k))
        elif isinstance(x, list | tuple):
            for i, v in enumerate(x):
                walk(v, f"{name}.{i}" if name else str(i))

    walk(tree, prefix)
    by_device: dict[torch.device, list[torch.Tensor]] = defaultdict(list)
    for _, t in named:
        by_device[t.device].append(torch.isfinite(t).all())
    if all(bool(torch.stack(flags).all()) for flags in by_device.values()):
        return None
    return next(name for name, t in named if not bool(torch.isfinite(t).all()))
