"""Keep freed memory inside the process while the evaluator runs (glibc's ``mallopt``).

The batched evaluator allocates and frees many arrays of a few hundred kB per step (one float per
running episode). With glibc's defaults, blocks that large are served by ``mmap`` and handed back to
the kernel when freed, so every step faults the same pages in again; in a virtual machine a page fault
is expensive, and two workers faulting at once slow each other down (measured: 10⁶ episodes of
HC (2 Phase) with two workers, 3.2–3.6 s with the defaults, 2.4–2.8 s with the settings below;
``benchmarks/bench_eval.py --no-tune-malloc`` measures the default).

:func:`tune_malloc` raises the ``mmap`` threshold to its maximum (32 MiB on 64-bit glibc), so these
blocks come from the heap, and stops the heap from being trimmed until 512 MiB are free at its top,
with 64 MiB of padding per growth. It changes only where memory comes from, never a result, and memory
is returned to the system when the process exits. It is a no-op where glibc is not the C library.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

_M_TRIM_THRESHOLD = -1
_M_TOP_PAD = -2
_M_MMAP_THRESHOLD = -3

MMAP_THRESHOLD = 32 * 1024 * 1024
TRIM_THRESHOLD = 512 * 1024 * 1024
TOP_PAD = 64 * 1024 * 1024

_done = False


def tune_malloc() -> bool:
    """Apply the allocator settings of the module docstring to this process (once).

    :returns: whether the settings are in effect (False where ``mallopt`` is unavailable).
    """
    global _done
    if _done:
        return True
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    ok = all(
        mallopt(param, value) == 1
        for param, value in (
            (_M_MMAP_THRESHOLD, MMAP_THRESHOLD),
            (_M_TRIM_THRESHOLD, TRIM_THRESHOLD),
            (_M_TOP_PAD, TOP_PAD),
        )
    )
    _done = ok
    return ok
