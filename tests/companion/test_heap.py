"""companion.heap: the daemon hands freed heap memory back to the OS (glibc)."""

from __future__ import annotations

import ctypes
import sys

import numpy as np
import pytest

from gdgaco_mav.companion.heap import MMAP_THRESHOLD_BYTES, cap_mmap_threshold, trim_heap

glibc = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc only")


class _MallInfo2(ctypes.Structure):
    _fields_ = [(k, ctypes.c_size_t) for k in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks",
                                               "fsmblks", "uordblks", "fordblks", "keepcost")]


def _mapped_bytes() -> int:
    libc = ctypes.CDLL("libc.so.6")
    if not hasattr(libc, "mallinfo2"):
        pytest.skip("glibc without mallinfo2 (< 2.33)")
    libc.mallinfo2.restype = _MallInfo2
    return int(libc.mallinfo2().hblkhd)


@glibc
def test_cap_mmap_threshold__a_freed_large_array_does_not_send_later_arrays_to_the_heap():
    assert cap_mmap_threshold() is True and cap_mmap_threshold() is True  # once per process
    big = np.ones(20 << 17)  # 20 MB: without the cap, freeing it raises glibc's threshold to 20 MB
    del big
    before = _mapped_bytes()
    a = np.ones(MMAP_THRESHOLD_BYTES)  # 1 MB (8 x the threshold): mapped on its own, returned when freed
    assert _mapped_bytes() - before >= a.nbytes
    del a
    assert _mapped_bytes() <= before


@glibc
def test_trim_heap__runs_and_says_whether_it_released_memory():
    chunks = [np.ones(1000) for _ in range(5000)]  # small blocks in the heap
    del chunks[::2]
    assert isinstance(trim_heap(), bool)
