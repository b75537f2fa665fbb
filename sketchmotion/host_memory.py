"""How the process's C allocator treats large host (CPU) buffers: kept for reuse, not unmapped.

glibc serves every allocation above 32 MB with its own ``mmap`` and gives it back with
``munmap`` when freed. A CPU step of LiveSketch's network allocates its two flat layers'
gradients (``N·H × H`` floats each: 108 MB for the horse at 8 frames) and their backward buffers
afresh, so every step page-faults a few hundred MB of new zero pages. Measured on one CPU thread
(`bench/latency.py`): the horse network's backward took 0.54 s per step that way and 0.10 s with
the memory kept for reuse; the result is the same bit for bit (only where the bytes live changes).

:func:`keep_freed_memory` turns glibc's per-allocation ``mmap`` off (``M_MMAP_MAX = 0``: large
blocks come from the heap, freed ones are reused) and keeps up to 2 GiB of freed heap before
trimming (``M_TRIM_THRESHOLD``). Peak memory is unchanged; memory freed late in a run is returned
to the system when the process ends rather than at once. Threads other than the main one keep
glibc's behaviour for blocks larger than their arena. It changes process-wide state, so the
library never calls it by itself: the CLI's commands and the batch workers do, and
``SKETCHMOTION_SYSTEM_MALLOC=1`` leaves the allocator as it is. No-op off glibc (macOS, Windows, musl).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

OPT_OUT_VARIABLE = "SKETCHMOTION_SYSTEM_MALLOC"
"""Set to ``1`` to keep the C allocator's own settings."""

TRIM_THRESHOLD_BYTES = 2**31 - 1
"""Freed heap kept before glibc returns memory to the system (the largest value mallopt takes)."""

_M_TRIM_THRESHOLD = -1
_M_MMAP_MAX = -4
_applied: bool | None = None


def keep_freed_memory() -> bool:
    """Keep large freed host buffers for reuse (see the module docstring); True when applied.

    Idempotent; returns False off Linux/glibc or when :data:`OPT_OUT_VARIABLE` is set.
    """
    global _applied
    if _applied is not None:
        return _applied
    _applied = False
    if os.environ.get(OPT_OUT_VARIABLE, "").strip() not in ("", "0") or not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
        gnu_get_libc_version = libc.gnu_get_libc_version  # glibc only: musl's mallopt does nothing
    except (OSError, AttributeError):
        return False
    del gnu_get_libc_version
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    _applied = bool(mallopt(_M_MMAP_MAX, 0)) and bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))
    return _applied
