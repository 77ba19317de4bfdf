"""glibc's heap kept for the activations of a seed stack, instead of fresh pages on every minibatch.

A stack's activations are a few hundred kB to a few MB each. glibc's ``malloc`` hands back the free memory
at the top of its heap as soon as more than its trim threshold is free (at most twice the largest block
freed so far), so after every minibatch's backward pass the heap shrinks, and the next forward pass takes
fresh pages from the kernel: a page fault and a zeroed page per 4 kB. A stack of 3 seeds of the learned
configuration took about 220 000 such faults in 200 episodes, a lone run about 1 400, since its
activations stay under the trim threshold (docs/benchmarks.md, "Seeds stacked").

:func:`keep_freed_memory` raises the thresholds through ``mallopt`` (glibc's own interface for them, the
same settings as its ``MALLOC_*_`` environment variables, which must be set before the process starts):
the process then keeps up to ``TRIM_THRESHOLD`` (256 MiB) of freed memory for its next allocations. The floats are
the same either way (torch aligns every tensor to 64 bytes itself). It is a setting of the whole process
and lasts until the process ends; glibc gives no way to read or restore the earlier values.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import platform

# glibc's malloc.h
M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_THRESHOLD = -1, -2, -3
MIB = 1 << 20
# Blocks under 32 MiB come from the heap (glibc's upper bound for the mmap threshold on 64-bit machines);
# up to 256 MiB freed stays in the process; the heap grows 64 MiB at a time.
MMAP_THRESHOLD, TRIM_THRESHOLD, TOP_PAD = 32 * MIB, 256 * MIB, 64 * MIB
# The environment variables that set the same thresholds: where one is set, the user's choice stands.
USER_SETTINGS = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_TOP_PAD_")

_applied = False


def user_chose_heap_settings(environ: dict[str, str] | None = None) -> bool:
    """Whether the process's environment sets glibc's heap thresholds itself (``MALLOC_*_`` variables or a
    ``glibc.malloc`` tunable)."""
    environ = os.environ if environ is None else environ
    return any(name in environ for name in USER_SETTINGS) or "glibc.malloc" in environ.get("GLIBC_TUNABLES", "")


def keep_freed_memory() -> bool:
    """Raise glibc's trim, top-pad and mmap thresholds for this process (the module docstring); once per
    process. Returns whether they are raised: False where the C library is not glibc (macOS, musl, Windows)
    or where the environment sets them already (that choice stands)."""
    global _applied
    if _applied:
        return True
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc" or user_chose_heap_settings():
        return False
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
    _applied = all(libc.mallopt(parameter, value) == 1 for parameter, value in (
        (M_MMAP_THRESHOLD, MMAP_THRESHOLD), (M_TRIM_THRESHOLD, TRIM_THRESHOLD), (M_TOP_PAD, TOP_PAD)))
    return _applied
