"""The rover's gentle-cell shortcut in small memory, and the daemon's path without scipy.ndimage.

``_gentle_cells`` was a handful of float64 rasters and ``scipy.ndimage.maximum_filter``; it is now
row blocks, one bool raster and :func:`~gdgaco_mav.geo.source.dilate_max`. The reference below is
the former implementation, kept here as the slow oracle: the two must agree exactly.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from gdgaco_mav.geo import load_terrain
from gdgaco_mav.geo.source import surface_of
from gdgaco_mav.plan.problem import _gentle_cells


def _gentle_reference(surf, uu, vv, tan_limit, use_void, *, reach_px):
    from scipy import ndimage

    h = surf.raster.heights_m.astype(np.float64)
    rows, cols = h.shape
    if rows < 2 or cols < 2:
        return np.zeros(uu.shape[0], dtype=bool)
    px, py = surf.raster.pixel_size_m
    du = np.abs(np.diff(h, axis=1))
    dv = np.abs(np.diff(h, axis=0))
    gu = np.maximum(du[:-1, :], du[1:, :]) / px
    gv = np.maximum(dv[:, :-1], dv[:, 1:]) / py
    steep = np.hypot(gu, gv) >= 0.97 * tan_limit
    if use_void and surf.raster.void_mask.any():
        vm = surf.raster.void_mask
        steep |= vm[:-1, :-1] | vm[:-1, 1:] | vm[1:, :-1] | vm[1:, 1:]
    k = int(math.ceil(reach_px))
    near = ndimage.maximum_filter(steep, size=2 * k + 1, mode="nearest")
    r = np.clip(np.floor(vv).astype(np.int64), 0, rows - 2)
    c = np.clip(np.floor(uu).astype(np.int64), 0, cols - 2)
    return ~near[r, c]


def _check_same(t, cases):
    surf = surface_of(t)
    uu, vv = (a.ravel() for a in surf.grid_uv(t))
    for deg, use_void, reach in cases:
        tan = math.inf if deg >= 90 else math.tan(math.radians(deg))
        got = _gentle_cells(surf, uu, vv, tan, use_void, reach_px=reach)
        want = _gentle_reference(surf, uu, vv, tan, use_void, reach_px=reach)
        assert got.dtype == bool and np.array_equal(got, want), (deg, use_void, reach)
        if deg < 90:
            assert 0 < got.sum() < got.size  # a test that can tell


def test_gentle_cells__equal_the_former_scipy_version_on_the_shipped_crop_with_voids(sample_dir):
    t = load_terrain([sample_dir / "taunus_srtm3_N50E008_crop.tif"])
    assert t.source is not None and t.source.void_mask.any()
    _check_same(t, [(15.0, True, 1.1), (15.0, False, 1.1), (8.0, True, 0.4), (20.0, True, 2.6), (12.0, False, 6.0),
                    (90.0, True, 1.1)])


def test_gentle_cells__equal_the_former_scipy_version_on_a_full_tile(shared_data):
    t = load_terrain([shared_data / "srtm3" / "S33E018.hgt"], start_goal=((-32.6, 18.3), (-32.3, 18.7)),
                     margin_m=150000)
    _check_same(t, [(15.0, True, 1.1)])


def test_daemon_path__plans_and_checks_without_importing_scipy_ndimage(sample_dir):
    """load_terrain (voids filled) + build_problem + plan + path_to_waypoints, rover and copter,
    in a fresh interpreter: scipy.ndimage (~5 MB) stays out. (numba itself imports scipy and
    scipy.linalg for its BLAS bindings: that part is not ours to drop.)"""
    code = f"""
import sys
import numpy as np
from gdgaco_mav.config import PlannerParams, load_vehicle
from gdgaco_mav.geo import load_terrain
from gdgaco_mav.plan import build_problem, plan
from gdgaco_mav.plan.waypoints import path_to_waypoints
t = load_terrain([{str(sample_dir / "taunus_srtm3_N50E008_crop.tif")!r}])
assert t.voids_filled > 0
ny, nx = t.shape
s, g = (tuple(float(v) for v in t.cell_center_xy(r, c)) for r, c in ((5, 5), (ny // 3, nx // 3)))
for veh in ("ugv", "copter"):
    prof = load_vehicle(veh)
    r = plan(build_problem(t, prof, s, g), planner="astar", params=PlannerParams())
    assert r.ok, r.reason
    w = path_to_waypoints(np.asarray(r.xyz_m, float), terrain=t, profile=prof, start_xy=s, goal_xy=g)
    assert w.n_waypoints >= 2
print(sorted(m for m in sys.modules if m.startswith("scipy.ndimage")))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "[]"


@pytest.mark.parametrize("shape", [(1, 5), (5, 1), (2, 2)])
def test_gentle_cells__degenerate_rasters(shape):
    from gdgaco_mav.geo.frame import LocalFrame
    from gdgaco_mav.geo.terrain import Terrain

    z = np.arange(shape[0] * shape[1], dtype=np.float32).reshape(shape) * 40.0 + 100.0
    t = Terrain(elevation_m=z, resolution_m=30.0, x_min_m=0.0, y_max_m=shape[0] * 30.0,
                frame=LocalFrame(origin_lat_deg=50.0, origin_lon_deg=8.0))
    surf = surface_of(t)  # the array terrain is its own source
    uu, vv = (a.ravel() for a in surf.grid_uv(t))
    for reach in (0.5, 3.0):
        got = _gentle_cells(surf, uu, vv, math.tan(math.radians(45.0)), True, reach_px=reach)
        assert np.array_equal(got, _gentle_reference(surf, uu, vv, math.tan(math.radians(45.0)), True,
                                                      reach_px=reach))
