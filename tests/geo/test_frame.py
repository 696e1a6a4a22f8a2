"""LocalFrame: the lat/lon/alt ↔ x/y/z round trip and the azimuthal-equidistant property."""

from __future__ import annotations

import numpy as np
import pyproj
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gdgaco_mav.errors import TerrainBoundsError
from gdgaco_mav.geo import LocalFrame

GEOD = pyproj.Geod(ellps="WGS84")

origins = st.tuples(st.floats(-85.0, 85.0), st.floats(-180.0, 180.0))
offsets = st.tuples(st.floats(0.0, 360.0), st.floats(0.0, 100_000.0), st.floats(-500.0, 9000.0))


@settings(max_examples=200, deadline=None)
@given(origin=origins, offset=offsets)
def test_round_trip__within_1_cm_anywhere_within_100_km(origin, offset):
    lat0, lon0 = origin
    az, dist, alt = offset
    frame = LocalFrame(origin_lat_deg=lat0, origin_lon_deg=lon0)
    lon, lat, _ = GEOD.fwd(lon0, lat0, az, dist)
    x, y, z = frame.to_local(lat, lon, alt)
    # azimuthal equidistant: the distance from the origin is the geodesic distance
    assert float(np.hypot(x, y)) == pytest.approx(dist, abs=1e-3)
    lat2, lon2, alt2 = frame.to_geodetic(x, y, z)
    _, _, err_m = GEOD.inv(lon, lat, float(lon2), float(lat2))
    assert err_m < 0.01
    assert float(alt2) == pytest.approx(alt)
    # and local → geodetic → local
    x3, y3, _ = frame.to_local(lat2, lon2)
    assert float(np.hypot(x3 - x, y3 - y)) < 0.01


def test_axes__x_points_east_and_y_north():
    f = LocalFrame(origin_lat_deg=50.0, origin_lon_deg=8.0)
    x, y, _ = f.to_local(50.0, 8.01)
    assert x > 700 and abs(y) < 5
    x, y, _ = f.to_local(50.01, 8.0)
    assert y > 1100 and abs(x) < 1e-6


def test_arrays__broadcast():
    f = LocalFrame(origin_lat_deg=-33.5, origin_lon_deg=18.5)
    x, y, z = f.to_local(np.array([-33.5, -33.4]), np.array([18.5, 18.6]), 12.0)
    assert x.shape == y.shape == z.shape == (2,)
    assert (z == 12.0).all()


@pytest.mark.parametrize("lat,lon", [(91.0, 0.0), (0.0, 181.0), (float("nan"), 0.0)])
def test_origin__must_be_a_valid_position(lat, lon):
    with pytest.raises(TerrainBoundsError):
        LocalFrame(origin_lat_deg=lat, origin_lon_deg=lon)
