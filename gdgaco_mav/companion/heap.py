"""Hand freed heap memory back to the operating system (glibc), for the long-running daemon.

Building a planning problem on a full tile allocates and frees tens of MB of numpy temporaries.
glibc keeps freed chunks of its heap (and raises its mmap threshold after each large free, so
later arrays of a few MB land in the heap too) instead of returning them: the daemon's resident
memory stays that much higher through the plan that follows. Two calls, both made by the
daemon's planning step (:meth:`gdgaco_mav.companion.planning.RoutePlanner.initial`):

* :func:`cap_mmap_threshold` (before the build): allocations of 128 KiB and more are mapped and
  unmapped on their own (glibc's default threshold, no longer raised after each large free), so
  a freed array leaves the process at once;
* :func:`trim_heap` (after the build): ``malloc_trim(0)`` returns what the heap still holds free.

Measured on the N50E008 tile (whole tile in the window, UGV, daemon against the fake autopilot):
peak VmHWM 338 MB without either, 331-332 with the trim, 326-327 with both (three runs each);
build and plan CPU time unchanged. No-ops where there is no glibc.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import logging
import sys

log = logging.getLogger(__name__)


@functools.lru_cache(maxsize=1)
def _libc():
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        trim = libc.malloc_trim
    except (OSError, AttributeError):  # musl and others: no malloc_trim
        return None
    trim.argtypes = [ctypes.c_size_t]
    trim.restype = ctypes.c_int
    return libc


#: glibc's mallopt parameter number of M_MMAP_THRESHOLD, and the value set (glibc's own default)
_M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_BYTES = 128 * 1024


@functools.lru_cache(maxsize=1)
def cap_mmap_threshold() -> bool:
    """Fix glibc's mmap threshold at :data:`MMAP_THRESHOLD_BYTES` for the rest of the process
    (glibc otherwise raises it up to 32 MB after each large free). Once per process; True when set."""
    libc = _libc()
    if libc is None or not hasattr(libc, "mallopt"):
        return False
    return bool(libc.mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES))


def trim_heap() -> bool:
    """``malloc_trim(0)``: return the free pages of every malloc arena to the OS. True when
    glibc released something; False when nothing was released or there is no glibc."""
    libc = _libc()
    if libc is None:
        return False
    return bool(libc.malloc_trim(0))
