"""Obstacle files: WGS84 tables → local-frame obstacles; bad input names file, line and key."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gdgaco_mav.errors import WorldFileError
from gdgaco_mav.geo.frame import LocalFrame
from gdgaco_mav.geo.terrain import Terrain
from gdgaco_mav.world.obstacle_file import load_obstacles, parse_obstacles, ring_problem
from gdgaco_mav.world.obstacles import Box, Cylinder, MovingObstacle, Polygon, Sphere

FRAME = LocalFrame(origin_lat_deg=50.0, origin_lon_deg=8.0)
# 1e-3 degree of latitude is about 111.2 m; of longitude at 50°N about 71.7 m
GOOD = """
# a mast, a balloon, a building, a no-go area and two moving obstacles
[[cylinder]]
id = "mast"
lat_deg = 50.001
lon_deg = 8.0
radius_m = 15
top_agl_m = 80

[[sphere]]
id = "balloon"
lat_deg = 50.0
lon_deg = 8.001
alt_amsl_m = 300
radius_m = 10

[[box]]
id = "hall"
south_deg = 49.999
west_deg = 7.999
north_deg = 49.9995
east_deg = 7.9995
bottom_amsl_m = 100
top_amsl_m = 130

[[polygon]]
id = "nfz"
vertices = [[50.002, 8.002], [50.002, 8.003], [50.003, 8.003], [50.002, 8.002]]

[[moving]]
icao_address = 0xABC123
callsign = "TFC1"
lat_deg = 50.0
lon_deg = 8.0
alt_agl_m = 50
heading_deg = 90
speed_m_s = 20
radius_m = 30
start_time_s = 5

[[moving]]
id = "walker"
lat_deg = 50.0
lon_deg = 8.0
vx_m_s = 0.0
vy_m_s = -0.5
radius_m = 0.5
"""


def flat_terrain(height_m: float = 120.0) -> Terrain:
    return Terrain(elevation_m=np.full((50, 50), height_m, dtype=np.float32), resolution_m=30.0,
                   x_min_m=-750.0, y_max_m=750.0, frame=FRAME)


def write(tmp_path, text: str):
    p = tmp_path / "obstacles.toml"
    p.write_text(text)
    return p


def test_load_obstacles__every_kind_converted_to_the_local_frame(tmp_path):
    obs = load_obstacles(write(tmp_path, GOOD), FRAME, flat_terrain(120.0))
    by_id = {o.id: o for o in obs}
    mast = by_id["mast"]
    assert isinstance(mast, Cylinder)
    assert mast.x_m == pytest.approx(0.0, abs=0.01) and mast.y_m == pytest.approx(111.2, abs=0.5)
    assert mast.z_min_m == -math.inf and mast.z_max_m == pytest.approx(200.0)  # 120 ground + 80 AGL
    balloon = by_id["balloon"]
    assert isinstance(balloon, Sphere) and balloon.z_m == 300.0 and balloon.x_m == pytest.approx(71.7, abs=0.5)
    hall = by_id["hall"]
    assert isinstance(hall, Box) and hall.x_max_m < 0 and hall.y_max_m < 0 and hall.z_max_m == 130.0
    assert isinstance(by_id["nfz"], Polygon) and len(by_id["nfz"].vertices_m) == 3  # closed ring de-duplicated
    tfc = by_id["ABC123"]
    assert isinstance(tfc, MovingObstacle)
    assert (tfc.vx_m_s, tfc.vy_m_s) == (pytest.approx(20.0), pytest.approx(0.0, abs=1e-9))  # heading 90 = east
    assert tfc.z_m == 170.0 and tfc.t0_s == 5.0 and tfc.height_m is None
    walker = by_id["walker"]
    assert walker.height_m == math.inf  # no altitude: a column at every height
    assert float(walker.signed_distance_at(0.0, 0.0, 1.0, 5000.0)) == pytest.approx(0.5)


def test_parse_obstacles__keeps_icao_callsign_and_file_order(tmp_path):
    specs = parse_obstacles(write(tmp_path, GOOD))
    assert [s.id for s in specs] == ["mast", "balloon", "hall", "nfz", "ABC123", "walker"]
    tfc = specs[4]
    assert tfc.icao_address == 0xABC123 and tfc.callsign == "TFC1" and tfc.heading_deg == pytest.approx(90.0)
    assert ":30:" in tfc.where  # the line of its [[moving]] header


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("[[cylinder]]\nlat_deg = 50\nlon_deg = 8\nradius_m = 5\ncolour = 'red'\n", ":5: [[cylinder]] #1 colour: unknown key"),
        ("[[cylinder]]\nlat_deg = 50\nlon_deg = 8\nradius_m = -5\n", ":4: [[cylinder]] #1 radius_m: must be > 0"),
        ("[[cylinder]]\nlat_deg = 50\nlon_deg = 8\n", ":1: [[cylinder]] #1: radius_m: missing required key"),
        ("[[sphere]]\nlat_deg = 95\nlon_deg = 8\nalt_amsl_m = 1\nradius_m = 5\n", ":2: [[sphere]] #1 lat_deg: must be <= 90"),
        ("[[sphere]]\nlat_deg = 50\nlon_deg = 8\nradius_m = 5\n", "alt_amsl_m or alt_agl_m: missing required key"),
        ("[[box]]\nsouth_deg = 50\nnorth_deg = 49\nwest_deg = 8\neast_deg = 9\n", ":3: [[box]] #1 north_deg: must be north"),
        ("[[polygon]]\nvertices = [[50, 8], [50, 9]]\n", ":2: [[polygon]] #1 vertices: expected at least 3"),
        ("[[moving]]\nlat_deg = 50\nlon_deg = 8\nspeed_m_s = 1\nheading_deg = 0\nradius_m = 1\n", "id or icao_address"),
        ("[[moving]]\nid='a'\nlat_deg = 50\nlon_deg = 8\nvx_m_s = 1\nspeed_m_s = 1\nradius_m = 1\n", "not both"),
        ("[[moving]]\nid='a'\nlat_deg = 50\nlon_deg = 8\nvx_m_s = 'fast'\nvy_m_s = 0\nradius_m = 1\n", ":5: [[moving]] #1 vx_m_s: expected a number, got str"),
        ("[[moving]]\nicao_address = 0x1000000\nlat_deg = 50\nlon_deg = 8\nvx_m_s = 1\nvy_m_s = 0\nradius_m = 1\n", "icao_address: must be in"),
        ("[[cylinder]]\nid = 'a'\nlat_deg = 50\nlon_deg = 8\nradius_m = 5\n[[cylinder]]\nid = 'a'\nlat_deg = 50\nlon_deg = 8\nradius_m = 5\n", ":7: [[cylinder]] #2 id: duplicate id"),
        ("[[tree]]\nx = 1\n", ":1: tree: unknown table"),
        ("[[cylinder]\nx = 1\n", ":1: invalid TOML"),
    ],
)
def test_bad_obstacle_file__one_line_naming_file_line_and_key(tmp_path, text, fragment):
    p = write(tmp_path, text)
    with pytest.raises(WorldFileError) as err:
        load_obstacles(p, FRAME, flat_terrain())
    msg = str(err.value)
    assert str(p) in msg and fragment in msg and "\n" not in msg


def test_agl_altitude_without_terrain_is_an_error_naming_the_table(tmp_path):
    p = write(tmp_path, "[[sphere]]\nlat_deg = 50\nlon_deg = 8\nalt_agl_m = 10\nradius_m = 5\n")
    with pytest.raises(WorldFileError, match=r":1: \[\[sphere\]\] #1: alt_agl_m needs terrain"):
        load_obstacles(p, FRAME, None)


def test_missing_obstacle_file_is_a_world_file_error(tmp_path):
    with pytest.raises(WorldFileError, match="no such file"):
        load_obstacles(tmp_path / "nope.toml", FRAME)


def test_agl_top_of_an_area_uses_the_highest_ground_under_it(tmp_path):
    elev = np.full((50, 50), 100.0, dtype=np.float32)
    elev[:, 25:] = 150.0  # the eastern half is 50 m higher
    terrain = Terrain(elevation_m=elev, resolution_m=30.0, x_min_m=-750.0, y_max_m=750.0, frame=FRAME)
    p = write(tmp_path, "[[box]]\nsouth_deg = 49.999\nnorth_deg = 50.001\nwest_deg = 7.999\neast_deg = 8.001\n"
                        "bottom_agl_m = 0\ntop_agl_m = 20\n")
    (box,) = load_obstacles(p, FRAME, terrain)
    assert box.z_min_m == pytest.approx(100.0) and box.z_max_m == pytest.approx(170.0)


from hypothesis import assume, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

xy = st.floats(-20_000, 20_000, allow_nan=False)


@settings(max_examples=30, deadline=None)
@given(cx=xy, cy=xy, r=st.floats(0.5, 500), vx=st.floats(-50, 50), vy=st.floats(-50, 50),
       px=st.lists(st.tuples(xy, xy), min_size=3, max_size=6, unique=True), t0=st.floats(0, 1000))
def test_round_trip__local_shapes_written_in_wgs84_load_back_where_they_were(tmp_path_factory, cx, cy, r, vx, vy,
                                                                             px, t0):
    lat, lon, _ = FRAME.to_geodetic(cx, cy)
    mx, my = np.mean([p[0] for p in px]), np.mean([p[1] for p in px])
    px = sorted(px, key=lambda p: math.atan2(p[1] - my, p[0] - mx))  # star-shaped: a simple polygon
    plat, plon, _ = FRAME.to_geodetic(np.array([p[0] for p in px]), np.array([p[1] for p in px]))
    assume(ring_problem(tuple(zip(plat.tolist(), plon.tolist()))) == "")  # not collinear
    verts = ", ".join(f"[{a!r}, {b!r}]" for a, b in zip(plat.tolist(), plon.tolist()))
    text = (f"[[cylinder]]\nid = 'c'\nlat_deg = {float(lat)!r}\nlon_deg = {float(lon)!r}\nradius_m = {r!r}\n"
            f"[[polygon]]\nid = 'p'\nvertices = [{verts}]\n"
            f"[[moving]]\nid = 'm'\nlat_deg = {float(lat)!r}\nlon_deg = {float(lon)!r}\nvx_m_s = {vx!r}\n"
            f"vy_m_s = {vy!r}\nradius_m = {r!r}\nalt_amsl_m = 250.0\nstart_time_s = {t0!r}\n")
    p = tmp_path_factory.mktemp("rt") / "o.toml"
    p.write_text(text)
    cyl, poly, mov = load_obstacles(p, FRAME)
    assert (cyl.x_m, cyl.y_m, cyl.radius_m) == (pytest.approx(cx, abs=1e-3), pytest.approx(cy, abs=1e-3), r)
    got = np.asarray(poly.vertices_m)
    want = np.asarray(px, dtype=float)
    if len(want) > 3 and tuple(want[0]) == tuple(want[-1]):
        want = want[:-1]
    assert got.shape == want.shape and np.allclose(got, want, atol=1e-3)
    assert (mov.x_m, mov.y_m, mov.z_m, mov.vx_m_s, mov.vy_m_s, mov.t0_s) == (
        pytest.approx(cx, abs=1e-3), pytest.approx(cy, abs=1e-3), 250.0, vx, vy, t0)
