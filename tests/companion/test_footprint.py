"""companion.footprint: the daemon hands freed heap memory back to the OS (glibc) and loads numba
without scipy.linalg."""

from __future__ import annotations

import ctypes
import sys

import numpy as np
import pytest

from gdgaco_mav.companion.footprint import trim_heap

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


_CAP_IN_FRESH_PROCESS = """
import sys
import numpy as np
import tests.companion.test_footprint as t
from gdgaco_mav.companion.footprint import MMAP_THRESHOLD_BYTES, cap_mmap_threshold
if sys.argv[1] == "cap":
    assert cap_mmap_threshold() is True and cap_mmap_threshold() is True  # once per process
big = np.ones(20 << 17)  # 20 MB: without the cap, freeing it raises glibc's threshold to 20 MB
del big
before = t._mapped_bytes()
a = np.ones(MMAP_THRESHOLD_BYTES)  # 1 MB (8 x the threshold)
print(t._mapped_bytes() - before >= a.nbytes)
"""


@glibc
def test_cap_mmap_threshold__a_freed_large_array_does_not_send_later_arrays_to_the_heap(repo_root):
    import subprocess

    _mapped_bytes()  # skips without mallinfo2
    got = {}
    for mode in ("cap", "default"):  # a fresh interpreter: glibc serves a request from free heap chunks first
        out = subprocess.run([sys.executable, "-c", _CAP_IN_FRESH_PROCESS, mode], capture_output=True, text=True,
                             timeout=60, cwd=repo_root)
        assert out.returncode == 0, out.stderr[-2000:]
        got[mode] = out.stdout.split()[-1]
    assert got == {"cap": "True", "default": "False"}  # mapped on its own only with the cap


@glibc
def test_trim_heap__runs_and_says_whether_it_released_memory():
    chunks = [np.ones(1000) for _ in range(5000)]  # small blocks in the heap
    del chunks[::2]
    assert isinstance(trim_heap(), bool)


_PLAN_IN_FRESH_PROCESS = """
import hashlib, sys
if sys.argv[1] == "probe":
    import scipy.linalg  # numba's BLAS probe then finds it, as without skip_numba_blas_probe
import numpy as np
from gdgaco_mav.companion.planning import RoutePlanner
from gdgaco_mav.sim.scenario import load_scenario
w = load_scenario(sys.argv[2]).materialise()
sc = w.scenario
planner = RoutePlanner(w.terrain, w.profile, goal_latlon=sc.goal_lat_lon,
                       home=(*sc.start_lat_lon, float(w.terrain.height_at(*w.start_xy))), params=sc.planner_params,
                       threat=sc.threat, static_obstacles=w.static_obstacles, seed=sc.seed)
c = planner.initial(0.0, np.array([*w.start_xy, float(w.terrain.height_at(*w.start_xy))]), [])
print(hashlib.sha1(np.ascontiguousarray(c.route_xyz_m).tobytes()).hexdigest(),
      "scipy.linalg" in sys.modules, "scipy.ndimage" in sys.modules)
"""


def test_daemon_planner__loads_numba_without_scipy_linalg_and_plans_the_same(repo_root):
    import subprocess

    scenario = str(repo_root / "config" / "scenarios" / "taunus_copter_traffic.toml")
    out = {}
    for mode in ("skip", "probe"):
        got = subprocess.run([sys.executable, "-c", _PLAN_IN_FRESH_PROCESS, mode, scenario], capture_output=True,
                             text=True, timeout=120, cwd=repo_root)
        assert got.returncode == 0, got.stderr[-2000:]
        out[mode] = got.stdout.split()
    assert out["skip"][1:] == ["False", "False"]  # neither scipy.linalg nor scipy.ndimage in the daemon's planner
    assert out["probe"][1] == "True"  # (the test can tell)
    assert out["skip"][0] == out["probe"][0]  # the same route


def test_skip_numba_blas_probe__is_harmless_once_numba_is_loaded():
    from gdgaco_mav.companion.footprint import skip_numba_blas_probe

    import numba.np.arraymath  # noqa: F401  (this test process: loaded by the planner tests or here)

    assert skip_numba_blas_probe() is False
    assert "scipy.linalg" not in sys.modules or sys.modules["scipy.linalg"] is not None
