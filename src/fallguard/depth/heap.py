"""Keep freed heap memory mapped between frames (glibc's malloc only).

The depth path allocates and frees a few megabytes of temporaries per 640x480 frame. By
default glibc hands the freed top of the heap back to the kernel, and the next frame
page-faults it in again: measured 500-1300 minor page faults per frame, 1-3 ms of CPU.
Asking malloc to keep a pad of ``HEAP_TOP_PAD_BYTES`` at the top of the heap removes them.
The setting is process-wide and only bounds how much freed memory stays mapped (the
process's resident size grows by at most the pad); it is applied once, on the first frame.
"""

from __future__ import annotations

import ctypes
import functools
import sys

# Larger than one frame's temporaries (about 3 MB at 640x480), small next to the robot's RAM.
HEAP_TOP_PAD_BYTES = 16 * 1024 * 1024
_M_TOP_PAD = -2  # mallopt parameter number in glibc's <malloc.h>


@functools.cache
def keep_heap_pad() -> bool:
    """Ask malloc to keep ``HEAP_TOP_PAD_BYTES`` free at the heap top; True when it did.

    A no-op (False) where the C library has no ``mallopt`` (non-Linux, musl).
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_TOP_PAD, HEAP_TOP_PAD_BYTES))
