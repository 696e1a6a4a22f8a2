"""Eq. 4 slope, the per-cell steepest-slope estimator and §3.3.1 traversability vs slow references."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gdgaco_mav.config import load_vehicle
from gdgaco_mav.geo import LocalFrame, Terrain
from gdgaco_mav.geo.slope import edge_slope, slope_deg, traversable_mask


def _terrain(z, res=10.0):
    return Terrain(elevation_m=np.asarray(z, dtype=np.float32), resolution_m=res, x_min_m=0.0,
                   y_max_m=0.0, frame=LocalFrame(origin_lat_deg=50.0, origin_lon_deg=8.0))


def slow_slope_deg(z, res):
    ny, nx = z.shape
    out = np.zeros((ny, nx))
    for r in range(ny):
        for c in range(nx):
            best = 0.0
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    if (dr, dc) == (0, 0) or not (0 <= r + dr < ny and 0 <= c + dc < nx):
                        continue
                    run = res * math.hypot(dr, dc)
                    best = max(best, abs(float(z[r + dr, c + dc]) - float(z[r, c])) / run)
            out[r, c] = math.degrees(math.atan(best))
    return out


def test_edge_slope__is_rise_over_run_positive_uphill():
    assert edge_slope(100.0, 110.0, 50.0) == pytest.approx(0.2)
    assert edge_slope(110.0, 100.0, 50.0) == pytest.approx(-0.2)
    np.testing.assert_allclose(edge_slope(np.array([0.0, 5.0]), np.array([3.0, 5.0]), np.array([3.0, 7.0])),
                               [1.0, 0.0])


def test_slope_deg__of_a_tilted_plane_is_its_angle():
    res = 30.0
    x = np.arange(20) * res
    z = np.tile(x * math.tan(math.radians(10.0)), (15, 1))
    np.testing.assert_allclose(slope_deg(_terrain(z, res)), 10.0, atol=1e-3)


def test_slope_deg__flat_and_single_cell_are_zero():
    assert (slope_deg(_terrain(np.full((5, 7), 123.0))) == 0).all()
    assert slope_deg(_terrain([[5.0]])).tolist() == [[0.0]]


@settings(max_examples=60, deadline=None)
@given(z=arrays(np.float64, st.tuples(st.integers(1, 9), st.integers(1, 9)),
                elements=st.floats(-500, 3000, allow_nan=False)),
       res=st.floats(1.0, 200.0))
def test_slope_deg__matches_slow_reference(z, res):
    np.testing.assert_allclose(slope_deg(z, resolution_m=res), slow_slope_deg(z, res), atol=1e-3)


def test_traversable_mask__closed_slope_band_of_the_vehicle():
    ugv = load_vehicle("ugv")
    s = np.array([[0.0, 14.99, 15.0, 15.01, 40.0]])
    assert traversable_mask(s, ugv.vehicle).tolist() == [[True, True, True, False, False]]
    assert traversable_mask(s, ugv).tolist() == [[True, True, True, False, False]]  # a profile works too
    assert traversable_mask(s, load_vehicle("copter").vehicle).all()


def test_traversable_mask__min_slope_excludes_flat_cells():
    from dataclasses import replace

    v = replace(load_vehicle("ugv").vehicle, min_slope_deg=2.0)
    assert traversable_mask(np.array([0.0, 1.99, 2.0, 9.0]), v).tolist() == [False, False, True, True]


def test_traversable_mask__of_terrain_equals_reference(sample_dir):
    from gdgaco_mav.geo import load_terrain

    t = load_terrain(sample_dir / "taunus_srtm3_N50E008_crop.tif")
    t = t.window(0, 60, 0, 60)
    ref = slow_slope_deg(t.elevation_m.astype(np.float64), t.resolution_m)
    v = load_vehicle("ugv").vehicle
    got = traversable_mask(t, v)
    exp = (ref >= v.min_slope_deg) & (ref <= v.max_slope_deg)
    borderline = np.abs(ref - v.max_slope_deg) < 1e-3
    assert np.array_equal(got[~borderline], exp[~borderline])
    assert not got.all()  # the Taunus crop has cells steeper than 15° at native resolution
