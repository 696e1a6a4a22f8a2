"""The planning problem: graph, edge lengths (eq. 3), energy (eq. 5-9), traversability, obstacles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gdgaco_mav.config import PlannerParams
from gdgaco_mav.energy.models import ground_edge_energy_j, multirotor_edge_energy_j
from gdgaco_mav.errors import InvalidProblemError
from gdgaco_mav.plan import build_problem, plan
from gdgaco_mav.plan.problem import AIR_DIRS, GROUND_DIRS
from gdgaco_mav.world.obstacles import Cylinder, MovingObstacle


def test_ground_edges__length_is_surface_distance_and_energy_from_the_model(terrain_of, xy_of, ugv):
    z = np.array([[0.0, 3.0, 0.0], [1.0, 2.0, 4.0], [0.0, 0.0, 0.0]])
    t = terrain_of(z, res=30.0)
    p = build_problem(t, ugv, xy_of(t, 0, 0), xy_of(t, 2, 2))
    lengths = p.length_m
    nbr, energy = p.neighbour_table(), p.energy_table()
    i = p.node_of(1, 1)
    for d, (dr, dc, _) in enumerate(GROUND_DIRS.tolist()):
        j = p.node_of(1 + dr, 1 + dc)
        assert nbr[i, d] == j
        planar = 30.0 * math.hypot(dr, dc)
        dz = z[1 + dr, 1 + dc] - z[1, 1]
        assert lengths[i, d] == pytest.approx(math.sqrt(planar ** 2 + dz ** 2), rel=1e-6)
        e = ground_edge_energy_j(math.sqrt(planar ** 2 + dz ** 2), math.atan2(dz, planar), speed_m_s=1.5,
                                 mass_kg=ugv.vehicle.mass_kg, params=ugv.ground_energy)
        assert energy[i, d] == pytest.approx(e, rel=1e-5)


def test_graph__is_symmetric_and_costs_positive(hills_terrain, xy_of, ugv):
    t = hills_terrain(12, seed=3)
    p = build_problem(t, ugv, xy_of(t, 0, 0), xy_of(t, 11, 11))
    nbr = p.neighbour_table()
    for i in range(p.n_nodes):
        for d in range(nbr.shape[1]):
            j = nbr[i, d]
            if j >= 0:
                assert nbr[j, p.opp[d]] == i
                assert 0 < p.cost[i, d] < math.inf
            else:
                assert p.cost[i, d] == math.inf


def test_edges_outside_the_slope_band__are_removed_but_a_cell_beside_them_can_be_left(terrain_of, xy_of, ugv):
    z = np.zeros((6, 6))
    z[3, 3] = 30.0  # 45 degrees to every neighbour at 30 m resolution
    t = terrain_of(z)
    p = build_problem(t, ugv, xy_of(t, 2, 3), xy_of(t, 0, 0))
    trav = p.traversable.reshape(6, 6)
    assert not trav[3, 3] and (p.neighbour_table()[p.node_of(3, 3)] == -1).all()  # no way off the spike
    d_in = next(k for k, v in enumerate(p.dirs.tolist()) if v == [1, 0, 0])
    d_out = next(k for k, v in enumerate(p.dirs.tolist()) if v == [-1, 0, 0])
    assert p.neighbour_table()[p.node_of(2, 3), d_in] == -1  # 45 deg up to the spike
    assert p.neighbour_table()[p.node_of(2, 3), d_out] == p.node_of(1, 3)  # flat away from it
    assert trav[2, 3] and trav[2, 2] and trav[4, 4]
    r = plan(p, planner="astar")  # a rover standing beside a 45 deg drop drives away
    assert r.ok


def test_ground_edge__limited_by_the_cross_slope(terrain_of, xy_of, ugv):
    yy = np.arange(8, dtype=float)[:, None] * np.ones((1, 8))
    t = terrain_of(yy * 30.0 * math.tan(math.radians(17.0)))  # a 17 deg side slope falling north
    p = build_problem(t, ugv, xy_of(t, 4, 1), xy_of(t, 4, 6))
    east = next(k for k, v in enumerate(p.dirs.tolist()) if v == [0, 1, 0])
    north = next(k for k, v in enumerate(p.dirs.tolist()) if v == [-1, 0, 0])
    assert p.neighbour_table()[p.node_of(4, 1), north] == -1  # 17 deg grade > 15 deg band
    assert p.neighbour_table()[p.node_of(4, 1), east] == p.node_of(4, 2)  # along the contour: 0 grade, 17 deg roll <= 20
    import dataclasses
    strict = dataclasses.replace(ugv, vehicle=dataclasses.replace(ugv.vehicle, max_cross_slope_deg=10.0))
    q = build_problem(t, strict, xy_of(t, 4, 1), xy_of(t, 4, 6))
    assert q.neighbour_table()[q.node_of(4, 1), east] == -1 and not q.traversable[q.start]


def test_static_obstacle__blocks_cells_within_radius_plus_vehicle_separation(terrain_of, xy_of, ugv):
    t = terrain_of(np.zeros((20, 20)), res=10.0)
    cyl = Cylinder(x_m=100.0, y_m=100.0, radius_m=20.0)
    p = build_problem(t, ugv, xy_of(t, 0, 0), xy_of(t, 19, 19), obstacles=[cyl])
    sep = ugv.vehicle.radius_m + ugv.vehicle.clearance_m
    rows, cols = np.divmod(np.arange(400), 20)
    x, y = t.cell_center_xy(rows, cols)
    dist = np.hypot(x - 100.0, y - 100.0) - 20.0
    np.testing.assert_array_equal(p.traversable, dist >= sep)
    np.testing.assert_allclose(p.clearance_m, dist, atol=1e-9)


def test_moving_obstacles__are_kept_apart_from_the_static_graph(terrain_of, xy_of, ugv):
    t = terrain_of(np.zeros((10, 10)))
    mov = MovingObstacle(id="a", x_m=50.0, y_m=50.0, z_m=0.0, vx_m_s=1.0, vy_m_s=0.0, radius_m=5.0)
    p = build_problem(t, ugv, xy_of(t, 0, 0), xy_of(t, 9, 9), obstacles=[mov])
    assert p.traversable.all()
    assert p.moving.shape == (1, 9) and p.moving[0, 3] == 1.0 and math.isnan(p.moving[0, 8])


@pytest.mark.parametrize("xy,what", [((-5.0, 10.0), "start_xy"), ((10.0, 1e6), "start_xy")])
def test_start_outside_the_grid__raises_naming_the_argument(terrain_of, xy_of, ugv, xy, what):
    t = terrain_of(np.zeros((5, 5)))
    with pytest.raises(InvalidProblemError, match=what):
        build_problem(t, ugv, xy, xy_of(t, 1, 1))


def test_goal_outside_the_grid__raises(terrain_of, xy_of, ugv):
    t = terrain_of(np.zeros((5, 5)))
    with pytest.raises(InvalidProblemError, match="goal_xy"):
        build_problem(t, ugv, xy_of(t, 1, 1), (float("nan"), 3.0))


def test_nan_in_terrain__raises(terrain_of, xy_of, ugv):
    t = terrain_of(np.zeros((5, 5)))
    t.elevation_m[2, 3] = np.nan  # corrupted after construction
    with pytest.raises(InvalidProblemError, match="row 2, col 3"):
        build_problem(t, ugv, xy_of(t, 0, 0), xy_of(t, 4, 4))


def test_zero_ants__raises(terrain_of, xy_of, ugv):
    t = terrain_of(np.zeros((5, 5)))
    params = PlannerParams()
    object.__setattr__(params, "ants", 0)  # bypassing the dataclass's own validation
    with pytest.raises(InvalidProblemError, match="ants"):
        build_problem(t, ugv, xy_of(t, 0, 0), xy_of(t, 4, 4), params=params)


def test_air_problem__has_layers_above_terrain_and_26_neighbours(hills_terrain, xy_of, copter):
    t = hills_terrain(8, seed=1)
    p = build_problem(t, copter, xy_of(t, 0, 0), xy_of(t, 7, 7))
    air = copter.air
    assert p.kind == "air" and p.n_layers == air.layers and p.neighbour_table().shape == (8 * 8 * air.layers, 26)
    np.testing.assert_allclose(p.layers_agl_m, np.linspace(air.min_agl_m, air.max_agl_m, air.layers))
    assert len(AIR_DIRS) == 26
    cell = p.cells_of(np.array([p.node_of(3, 4, 2)]))[0]
    assert tuple(cell) == (3, 4, 2)
    assert p.node_z_m[p.node_of(3, 4, 2)] == pytest.approx(t.elevation_m[3, 4] + p.layers_agl_m[2])
    cruise_layer = int(np.argmin(np.abs(p.layers_agl_m - air.cruise_agl_m)))
    assert p.start_cell == (0, 0, cruise_layer)


def test_air_diagonal_over_a_ridge_corner__is_removed_when_midpoint_too_low(terrain_of, xy_of, copter):
    z = np.zeros((2, 2))
    z[0, 1] = z[1, 0] = 40.0  # the diagonal (0,0)-(1,1) passes between two high cells
    t = terrain_of(z)
    p = build_problem(t, copter, xy_of(t, 0, 0), xy_of(t, 1, 1))
    d = next(k for k, v in enumerate(p.dirs.tolist()) if v == [1, 1, 0])
    assert p.neighbour_table()[p.node_of(0, 0, 0), d] == -1  # 20 m AGL at the ends, 20 m over the 20 m saddle mean
    assert p.neighbour_table()[p.node_of(0, 0, 2), d] == p.node_of(1, 1, 2)  # 70 m AGL clears it
    d_flat = next(k for k, v in enumerate(p.dirs.tolist()) if v == [0, 1, 0])
    assert p.neighbour_table()[p.node_of(0, 0, 0), d_flat] == -1  # level at 20 m towards a 40 m cell: the nearest pixel is 40 m


def test_air_edges__keep_min_agl_above_the_source_not_the_resampled_grid(tmp_path, copter):
    from gdgaco_mav.geo import load_terrain
    from gdgaco_mav.geo.source import surface_of
    from affine import Affine

    from tests.geo._synthetic import write_geotiff

    # a 1-pixel-wide north-south ridge 300 m high on 3" pixels: a 92 m grid warped from it lowers it
    z = np.full((40, 60), 500.0, dtype=np.float32)
    z[:, 30] = 800.0
    step = 1 / 1200  # 3 arc-seconds
    path = write_geotiff(tmp_path / "ridge.tif", z, crs="EPSG:4326", transform=Affine(step, 0, 8.0, 0, -step, 46.05))
    t = load_terrain([path])
    assert float(t.elevation_m.max()) < 790.0  # the grid has lost the ridge top
    p = build_problem(t, copter, t.cell_center_xy(10, 2), t.cell_center_xy(10, t.shape[1] - 3))
    surf = surface_of(t)
    nodes = np.arange(p.n_nodes)
    xyz = p.xyz_of(nodes)
    for i in nodes[::7]:
        for d in range(p.neighbour_table().shape[1]):
            j = p.neighbour_table()[i, d]
            if j < 0:
                continue
            prof = surf.profile(xyz[i, :2], xyz[j, :2], step_m=2.0)
            s = np.linspace(0.0, 1.0, prof.x_m.size)
            alt = xyz[i, 2] + (xyz[j, 2] - xyz[i, 2]) * s
            assert np.min(alt - prof.surface_m) >= copter.air.min_agl_m - 1e-3  # densely sampled


def test_with_start__shares_the_graph_and_the_cost_to_go(hills_terrain, xy_of, ugv):
    t = hills_terrain(15, seed=2)
    p = build_problem(t, ugv, xy_of(t, 0, 0), xy_of(t, 14, 14))
    h = p.cost_to_go()
    q = p.with_start(xy_of(t, 5, 6), start_time_s=12.0)
    assert q.start == p.node_of(5, 6) and q.start_time_s == 12.0
    assert q.cost is p.cost and q.cost_to_go() is h


@pytest.mark.parametrize("vehicle", ["ugv", "copter"])
def test_build_kernels__match_a_slow_loop_over_cells_and_directions(hills_terrain, xy_of, vehicle, request):
    profile = request.getfixturevalue(vehicle)
    t = hills_terrain(7, seed=4, amp_m=80.0)
    cyl = Cylinder(x_m=100.0, y_m=110.0, radius_m=20.0, z_min_m=0.0, z_max_m=170.0)
    p = build_problem(t, profile, xy_of(t, 0, 0), xy_of(t, 6, 6), obstacles=[cyl])
    from gdgaco_mav.geo.slope import ground_leg
    from gdgaco_mav.geo.source import surface_of

    surf = surface_of(t)
    res, L = t.resolution_m, p.n_layers
    lengths = p.length_m
    nbr, energy = p.neighbour_table(), p.energy_table()
    sep = profile.vehicle.radius_m + profile.vehicle.clearance_m
    for r in range(7):
        for c in range(7):
            for layer in range(L):
                i = p.node_of(r, c, layer)
                for d, (dr, dc, dl) in enumerate(p.dirs.tolist()):
                    r2, c2, l2 = r + dr, c + dc, layer + dl
                    inside = 0 <= r2 < 7 and 0 <= c2 < 7 and 0 <= l2 < L
                    j = p.node_of(r2, c2, l2) if inside else -1
                    ok = inside and p.traversable[i] and p.traversable[j]
                    if ok and profile.is_air:  # slow reference: sample the guard surface in numpy
                        prof = surf.profile(xy_of(t, r, c), xy_of(t, r2, c2),
                                            lateral_margin_m=profile.air.lateral_margin_m,
                                            void_extra_m=profile.air.void_extra_clearance_m)
                        ok = prof.clearance_m(p.node_z_m[i], p.node_z_m[j], guard=True) >= profile.air.min_agl_m - 1e-6
                    elif ok:
                        ok = ground_leg(surf, xy_of(t, r, c), xy_of(t, r2, c2)).within(profile)
                    assert nbr[i, d] == (j if ok else -1), (r, c, layer, d)
                    if ok:
                        dz = p.node_z_m[j] - p.node_z_m[i]
                        d_ij = math.sqrt((res * math.hypot(dr, dc)) ** 2 + dz ** 2)
                        assert lengths[i, d] == pytest.approx(d_ij, rel=1e-6)
                        if profile.is_air:
                            a = profile.air
                            e = multirotor_edge_energy_j(res * math.hypot(dr, dc), dz, speed_m_s=8.0,
                                                         climb_rate_m_s=a.climb_rate_m_s,
                                                         descent_rate_m_s=a.descent_rate_m_s,
                                                         mass_kg=profile.vehicle.mass_kg,
                                                         params=profile.multirotor_energy)
                            assert energy[i, d] == pytest.approx(e, rel=1e-5)
                        phi = min(1.0, sep / p.clearance_m[j])
                        e_term = max(float(energy[i, d]), 0.0) / p.e_ref_j_m
                        want = 0.5 * (0.5 * d_ij + 0.5 * e_term) + 0.5 * d_ij * phi
                        assert p.cost[i, d] == pytest.approx(want, rel=1e-5)


def test_air_graph_too_large__raises_before_allocating(terrain_of, xy_of, copter):
    t = terrain_of(np.zeros((800, 800)))
    with pytest.raises(InvalidProblemError, match="smaller window"):
        build_problem(t, copter, xy_of(t, 0, 0), xy_of(t, 799, 799))


def test_octree_occupancy__blocks_the_air_nodes_inside_it(hills_terrain, xy_of, copter):
    from gdgaco_mav.geo.octree import Octree
    t = hills_terrain(10, seed=2, amp_m=20.0)
    tree = Octree.covering((0.0, 0.0, 0.0), (300.0, 300.0, 400.0), 10.0)
    tree.insert_box((100.0, 100.0, 0.0), (200.0, 200.0, 400.0))  # a tall block in the middle
    p = build_problem(t, copter, xy_of(t, 0, 0), xy_of(t, 9, 9), occupancy=tree)
    xyz = p.xyz_of(np.arange(p.n_nodes))
    inside = (xyz[:, 0] > 100) & (xyz[:, 0] < 200) & (xyz[:, 1] > 100) & (xyz[:, 1] < 200)
    assert inside.any()
    np.testing.assert_array_equal(p.traversable, ~inside)
    r = plan(p, planner="astar")
    assert r.ok and not ((r.xyz_m[:, 0] > 100) & (r.xyz_m[:, 0] < 200) & (r.xyz_m[:, 1] > 100)
                         & (r.xyz_m[:, 1] < 200)).any()


def _raw_hgt_heights(path, lat, lon):
    """Bilinear and nearest heights of a raw SRTM3 .hgt (numpy only, no product code)."""
    z = np.fromfile(path, dtype=">i2").reshape(1201, 1201).astype(float)
    lat0, lon0 = int(path.name[1:3]) * (1 if path.name[0] == "N" else -1), int(path.name[4:7]) * (1 if path.name[3] == "E" else -1)
    fr, fc = (lat0 + 1 - lat) * 1200.0, (lon - lon0) * 1200.0
    r0, c0 = np.floor(fr).astype(int), np.floor(fc).astype(int)
    tr, tc = fr - r0, fc - c0
    bil = ((z[r0, c0] * (1 - tc) + z[r0, c0 + 1] * tc) * (1 - tr) + (z[r0 + 1, c0] * (1 - tc) + z[r0 + 1, c0 + 1] * tc) * tr)
    near = z[np.floor(fr + 0.5).astype(int), np.floor(fc + 0.5).astype(int)]
    return bil, near


@pytest.mark.slow
@pytest.mark.shared_data
@pytest.mark.parametrize("tile,start,goal", [("N44W072", (44.22, -71.40), (44.30, -71.25)),
                                             ("N27E086", (27.86, 86.70), (27.93, 86.80))])
def test_copter_on_held_out_mountains__every_segment_keeps_min_agl_on_the_raw_source(shared_data, copter, tile,
                                                                                      start, goal):
    import pyproj

    from gdgaco_mav.geo import load_terrain
    from gdgaco_mav.plan.waypoints import path_to_waypoints

    path = shared_data / "srtm3" / f"{tile}.hgt"
    t = load_terrain([path], start_goal=(start, goal))
    s = tuple(float(v) for v in t.frame.to_local(*start)[:2])
    g = tuple(float(v) for v in t.frame.to_local(*goal)[:2])
    r = plan(build_problem(t, copter, s, g), planner="astar")
    assert r.ok
    route = path_to_waypoints(r.xyz_m, terrain=t, profile=copter, start_xy=s, goal_xy=g)
    assert route.safe
    inv = pyproj.Transformer.from_crs(f"+proj=aeqd +lat_0={t.frame.origin_lat_deg!r} +lon_0={t.frame.origin_lon_deg!r} "
                                      "+datum=WGS84 +units=m", "EPSG:4326", always_xy=True)
    worst = np.inf
    for p_, q_ in zip(route.xyz_m[:-1], route.xyz_m[1:]):
        f = np.linspace(0, 1, max(2, int(np.hypot(*(q_[:2] - p_[:2])) / 3.0) + 1))
        x, y, alt = (p_[k] + (q_[k] - p_[k]) * f for k in range(3))
        lon, lat = inv.transform(x, y)
        bil, near = _raw_hgt_heights(path, np.asarray(lat), np.asarray(lon))
        worst = min(worst, float(np.min(alt - np.maximum(bil, near))))
    assert worst >= copter.air.min_agl_m - 0.05
    assert route.min_agl_m <= worst + 0.05  # the report never claims more than the source gives


@pytest.mark.shared_data
def test_ugv_on_a_steep_start_cell__plans_along_an_edge_within_the_band(shared_data, ugv):
    from gdgaco_mav.geo import load_terrain
    from gdgaco_mav.geo.slope import slope_deg
    from gdgaco_mav.plan.waypoints import path_to_waypoints

    start, goal = (44.2775, -71.29073), (44.25916, -71.34407)
    t = load_terrain([shared_data / "srtm3" / "N44W072.hgt"], start_goal=(start, goal))
    r0, c0 = t.latlon_to_cell(*start)
    assert slope_deg(t)[r0, c0] > 25.0  # the old steepest-of-eight mask refused this start
    s = tuple(float(v) for v in t.cell_center_xy(r0, c0))  # cell centres: every segment is the planner's
    g = tuple(float(v) for v in t.cell_center_xy(*t.latlon_to_cell(*goal)))
    r = plan(build_problem(t, ugv, s, g), planner="astar")
    assert r.ok
    route = path_to_waypoints(r.xyz_m, terrain=t, profile=ugv, start_xy=s, goal_xy=g)
    assert route.max_slope_deg <= ugv.vehicle.max_slope_deg + 1e-6


def test_unusable_start__error_gives_the_measured_slope_and_the_nearest_usable_cell(terrain_of, xy_of, ugv):
    from gdgaco_mav.plan.problem import describe_unusable

    z = np.zeros((6, 6))
    z[3, 3] = 30.0
    t = terrain_of(z)
    p = build_problem(t, ugv, xy_of(t, 3, 3), xy_of(t, 0, 0))
    assert plan(p).reason == "start_not_traversable"
    why = describe_unusable(p, "start")
    assert "grade of 45.0 deg (band 0-15)" in why and "nearest usable cell (2, 3)" in why and "30 m away" in why


def test_voids__copter_keeps_extra_clearance_rover_treats_them_as_unknown(tmp_path, copter, ugv):
    from affine import Affine

    from gdgaco_mav.geo import load_terrain
    from gdgaco_mav.plan.waypoints import path_to_waypoints
    from tests.geo._synthetic import write_geotiff

    z = np.full((60, 80), 300.0, dtype=np.float32)
    z[20:40, 30:50] = -32767  # a filled void block in the middle of flat ground
    step = 1 / 1200
    path = write_geotiff(tmp_path / "void.tif", z, crs="EPSG:4326", transform=Affine(step, 0, 8.0, 0, -step, 46.1),
                         nodata=-32767)
    t = load_terrain([path])
    ny, nx = t.shape
    row = ny // 2
    s, g = (tuple(float(v) for v in t.cell_center_xy(row, 1)), tuple(float(v) for v in t.cell_center_xy(row, nx - 2)))
    pc = build_problem(t, copter, s, g)
    mid = pc.node_of(row, nx // 2, 0)
    edge = pc.node_of(row, 1, 0)
    assert pc.node_z_m[mid] - pc.node_z_m[edge] == pytest.approx(copter.air.void_extra_clearance_m, abs=0.01)
    rc = plan(pc, planner="astar")
    route = path_to_waypoints(rc.xyz_m, terrain=t, profile=copter, start_xy=s, goal_xy=g)
    assert route.void_length_m > 500.0 and route.safe  # flown over, higher
    pu = build_problem(t, ugv, s, g)
    assert not pu.traversable[pu.node_of(row, nx // 2)]
    ru = plan(pu, planner="astar")
    assert ru.ok
    ur = path_to_waypoints(ru.xyz_m, terrain=t, profile=ugv, start_xy=s, goal_xy=g)
    assert ur.void_length_m == 0.0 and ur.length_m > 1.05 * math.dist(s, g)  # driven round it


def test_cell_heights_kernel__matches_the_numpy_source_readings():
    from gdgaco_mav.geo.source import NEAREST_TIE_PX, bilinear, upper
    from gdgaco_mav.plan import _build_kernels as bk

    rng = np.random.default_rng(2)
    z = rng.uniform(0, 500, (9, 11)).astype(np.float32)
    u, v = rng.uniform(-1, 11, 500), rng.uniform(-1, 9, 500)
    u[:20] = np.round(u[:20]) + 0.5  # on pixel borders
    for flag, ref in ((False, bilinear), (True, upper)):
        out = np.empty(500)
        bk.cell_heights(z, u, v, NEAREST_TIE_PX, flag, out)
        np.testing.assert_allclose(out, ref(z, u, v), rtol=1e-6)


def test_plan_command__widens_the_corridor_before_reporting_no_path(tmp_path):
    import json

    from affine import Affine

    from gdgaco_mav.cli import main
    from tests.geo._synthetic import write_geotiff

    step = 1 / 1200
    z = np.full((200, 200), 300.0, dtype=np.float32)
    z[:150, 100] = 800.0  # a wall no rover climbs, open only in the far south
    dem = write_geotiff(tmp_path / "wall.tif", z, crs="EPSG:4326", transform=Affine(step, 0, 8.0, 0, -step, 46.2))
    lat = 46.2 - 75.5 * step
    start, goal = f"{lat:.6f},{8.0 + 90.5 * step:.6f}", f"{lat:.6f},{8.0 + 110.5 * step:.6f}"
    rep = tmp_path / "r.json"
    rc = main(["plan", "--dem", str(dem), "--start", start, "--goal", goal, "--planner", "astar", "--margin", "1000",
               "--out", str(tmp_path / "m.waypoints"), "--report", str(rep), "--quiet"])
    assert rc == 0
    reads = json.loads(rep.read_text())["terrain"]["read"]
    assert [r["margin_m"] for r in reads] == [1000.0, 3000.0, 9000.0]
    assert [r["status"] for r in reads] == ["no_path", "no_path", "exact"]
    rc = main(["plan", "--dem", str(dem), "--start", start, "--goal", goal, "--planner", "astar", "--margin", "1000",
               "--max-margin", "3000", "--out", str(tmp_path / "n.waypoints"), "--quiet"])
    assert rc == 3 and not (tmp_path / "n.waypoints").exists()


@pytest.mark.parametrize("amp_m", [4.0, 25.0])
def test_ground_kernel__gentle_shortcut_agrees_with_sampling_every_edge(hills_terrain, xy_of, ugv, amp_m):
    from gdgaco_mav.geo.slope import ground_leg
    from gdgaco_mav.geo.source import surface_of
    from gdgaco_mav.plan.problem import _gentle_cells

    t = hills_terrain(14, seed=9, amp_m=amp_m)
    z = t.elevation_m.copy()
    z[2:4, 2:4] += 25.0  # one steep spot among gentle hills
    t = type(t)(elevation_m=z, resolution_m=t.resolution_m, x_min_m=t.x_min_m, y_max_m=t.y_max_m, frame=t.frame)
    p = build_problem(t, ugv, xy_of(t, 0, 0), xy_of(t, 13, 13))
    surf = surface_of(t)
    uu, vv = (a.ravel() for a in surf.grid_uv(t))
    gentle = _gentle_cells(surf, uu, vv, math.tan(math.radians(15.0)), True, reach_px=math.sqrt(2) / 2)
    assert gentle.any() and not gentle.all()
    for r in range(14):
        for c in range(14):
            for d, (dr, dc, _) in enumerate(p.dirs.tolist()):
                if not (0 <= r + dr < 14 and 0 <= c + dc < 14):
                    continue
                want = ground_leg(surf, xy_of(t, r, c), xy_of(t, r + dr, c + dc)).within(ugv)
                assert (p.neighbour_table()[p.node_of(r, c), d] >= 0) == want, (r, c, d)
