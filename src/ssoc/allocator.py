"""glibc malloc thresholds for training processes (a speed setting; no result changes).

A training update allocates and frees tensors of 2-10 MB many times per step. glibc serves blocks above its mmap
threshold (128 KiB at start, raised dynamically up to 32 MiB) with fresh ``mmap`` calls and gives freed heap back
to the kernel above its trim threshold, so those tensors are faulted in page by page again and again. Raising both
thresholds keeps the memory in the process: on this project's CPU benchmarks a SAC update on the pixel corridor
took ~20 % less time (docs/benchmarks.md). The price is up to ``trim`` bytes of freed memory the process keeps.

:func:`tune_allocator` is called by :func:`ssoc.trainer.setup_torch`, i.e. by every run, like the thread count it
sets. ``SSOC_MALLOC_TUNING=0`` in the environment turns it off; values already given by glibc's own variables
(``MALLOC_MMAP_THRESHOLD_``, ``MALLOC_TRIM_THRESHOLD_``) are left alone. Elsewhere than glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

M_TRIM_THRESHOLD = -1  # mallopt parameters (malloc.h)
M_MMAP_THRESHOLD = -3
TUNED = {"mmap": 32 * 1024 * 1024, "trim": 256 * 1024 * 1024}
GLIBC_DEFAULT = {"mmap": 128 * 1024, "trim": 128 * 1024}  # glibc's start values (setting them ends the dynamic rise)

_state: str = "default"


def _libc() -> ctypes.CDLL | None:
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        libc.gnu_get_libc_version  # noqa: B018  (glibc only: musl and others have no such symbol)
        return libc
    except (OSError, AttributeError):
        return None


def set_thresholds(mmap: int, trim: int) -> bool:
    """Set glibc's mmap and trim thresholds (bytes); False where there is no glibc or it refused."""
    libc = _libc()
    if libc is None:
        return False
    return bool(libc.mallopt(M_MMAP_THRESHOLD, int(mmap))) and bool(libc.mallopt(M_TRIM_THRESHOLD, int(trim)))


def tune_allocator() -> str:
    """Raise the thresholds once per process, unless turned off; returns what holds: "tuned", "off" (by
    ``SSOC_MALLOC_TUNING=0``), "environment" (glibc's own variables are set) or "unavailable" (no glibc)."""
    global _state
    if _state != "default":
        return _state
    if os.environ.get("SSOC_MALLOC_TUNING", "1") == "0":
        _state = "off"
    elif os.environ.get("MALLOC_MMAP_THRESHOLD_") or os.environ.get("MALLOC_TRIM_THRESHOLD_"):
        _state = "environment"
    else:
        _state = "tuned" if set_thresholds(**TUNED) else "unavailable"
    return _state


def allocator_state() -> str:
    """What :func:`tune_allocator` left: "default" if it was not called in this process."""
    return _state
