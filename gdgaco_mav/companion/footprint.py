"""The daemon's memory footprint: freed heap memory back to the OS (glibc), and no scipy.linalg
for numba's BLAS probe.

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

:func:`skip_numba_blas_probe` (when the daemon's planner is set up): numba, when its CPU target
first loads (the first kernel call), imports ``scipy.linalg`` only to learn whether BLAS exists
for the inner products of a few numpy functions (``numba/np/arraymath.py: _HAVE_BLAS``); no
kernel of ours uses them, and ``np.dot`` in a kernel would still import it when compiled. Loading
that probe without ``scipy.linalg`` saves ~13 MB (anonymous and file-backed); measured on the
N50E008 tile (UGV, whole tile): daemon peak VmHWM 306 -> 291-296 MB.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import importlib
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


def skip_numba_blas_probe() -> bool:
    """Import numba's ``numba.np.arraymath`` (where the probe runs) with ``scipy.linalg`` made
    unimportable for that moment, then restore the import system. True when the probe was
    skipped; False when it had already run or ``scipy.linalg`` was already imported (nothing to
    save), so it is harmless to call at any time."""
    if "numba.np.arraymath" in sys.modules or "scipy.linalg" in sys.modules:
        return False
    sys.modules["scipy.linalg"] = None  # type: ignore[assignment]  # import scipy.linalg.* -> ImportError
    try:
        importlib.import_module("numba.np.arraymath")
    finally:
        del sys.modules["scipy.linalg"]
    log.debug("numba loaded without scipy.linalg (BLAS probe skipped)")
    return True
