"""Specs of path → waypoints: straight runs merged, line-of-sight shortcuts, every segment valid."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gdgaco_mav.geo.slope import traversable_mask
from gdgaco_mav.plan.waypoints import count_heading_changes, path_to_waypoints
from gdgaco_mav.world.obstacles import Cylinder, MovingObstacle, static_signed_distance


def _cells_path(terrain, cells):
    x, y = terrain.cell_center_xy(np.array([c[0] for c in cells]), np.array([c[1] for c in cells]))
    return np.column_stack([x, y])


def _staircase(n):
    """A grid path from (0, 0) to (n, n) in unit right/down steps (what an 8-connected planner
    without diagonals would give): many turn points, one straight line of sight."""
    cells = [(0, 0)]
    for _ in range(n):
        r, c = cells[-1]
        cells.append((r, c + 1))
        cells.append((r + 1, c + 1))
    return cells


def test_straight_run_becomes_two_waypoints(terrain_of, ugv):
    t = terrain_of(np.full((20, 20), 50.0))
    path = _cells_path(t, [(5, c) for c in range(2, 18)])
    route = path_to_waypoints(path, terrain=t, profile=ugv)
    assert route.n_waypoints == 2
    assert route.length_m == pytest.approx(15 * 30.0)
    assert route.valid and route.turns == 0


def test_merge_only_keeps_turn_points(terrain_of, ugv):
    t = terrain_of(np.full((20, 20), 50.0))
    cells = [(5, c) for c in range(2, 10)] + [(r, 9) for r in range(6, 15)]
    route = path_to_waypoints(_cells_path(t, cells), terrain=t, profile=ugv, shortcut=False)
    assert route.n_waypoints == 3
    assert route.turns == 1


def test_line_of_sight_shortcuts_a_staircase_on_flat_ground(terrain_of, ugv):
    t = terrain_of(np.full((30, 30), 50.0))
    path = _cells_path(t, _staircase(20))
    route = path_to_waypoints(path, terrain=t, profile=ugv)
    assert route.n_waypoints == 2
    assert route.length_m == pytest.approx(math.hypot(20, 20) * 30.0, rel=1e-6)
    raw = np.sum(np.hypot(*np.diff(path, axis=0).T))
    assert route.length_m < raw


def test_ugv_shortcut_never_crosses_a_too_steep_wall(terrain_of, ugv):
    z = np.full((30, 30), 50.0)
    z[5:25, 14:16] = 400.0  # a steep ridge across the middle, except a gap at the bottom rows
    t = terrain_of(z)
    cells = [(4, c) for c in range(2, 28)]  # path skirts the ridge on row 4 ... then down
    cells = [(r, 2) for r in range(20, 3, -1)] + [(3, c) for c in range(2, 28)] + [(r, 27) for r in range(4, 21)]
    route = path_to_waypoints(_cells_path(t, cells), terrain=t, profile=ugv)
    mask = traversable_mask(t, ugv.vehicle)
    assert route.valid
    assert route.n_waypoints >= 3  # the straight line (20,2)→(20,27) would cross the ridge
    for a, b in zip(route.xyz_m[:-1], route.xyz_m[1:]):
        s = np.linspace(0, 1, 400)
        r, c = t.xy_to_cell(a[0] + (b[0] - a[0]) * s, a[1] + (b[1] - a[1]) * s)
        assert mask[np.clip(r, 0, 29), np.clip(c, 0, 29)].all()


def test_shortcut_keeps_obstacle_clearance(terrain_of, ugv):
    t = terrain_of(np.full((40, 40), 50.0))
    post = Cylinder(x_m=20 * 30.0 + 15, y_m=t.y_max_m - (20 * 30.0 + 15), radius_m=40.0)
    cells = [(20, c) for c in range(2, 15)] + [(r, 15) for r in range(21, 28)] + [(27, c) for c in range(16, 26)] \
        + [(r, 25) for r in range(26, 19, -1)] + [(20, c) for c in range(26, 38)]
    route = path_to_waypoints(_cells_path(t, cells), terrain=t, profile=ugv, obstacles=[post])
    sep = ugv.vehicle.radius_m + ugv.vehicle.clearance_m
    assert route.min_clearance_m >= sep
    for a, b in zip(route.xyz_m[:-1], route.xyz_m[1:]):
        s = np.linspace(0, 1, 500)
        d = static_signed_distance([post], a[0] + (b[0] - a[0]) * s, a[1] + (b[1] - a[1]) * s, 50.0)
        assert d.min() >= sep - 1e-6
    assert route.n_waypoints < len(cells) // 4


def test_moving_obstacle_is_checked_where_it_will_be(terrain_of, ugv):
    t = terrain_of(np.full((30, 30), 50.0))
    path = _cells_path(t, _staircase(20))
    mid = path[len(path) // 2]
    v = ugv.vehicle.cruise_speed_m_s
    # the straight diagonal passes the middle at t ≈ L/2/v: park a crossing pedestrian there then
    half_time = math.hypot(*(mid - path[0])) / v
    walker = MovingObstacle(id="w", x_m=float(mid[0]) - 50.0 * 0.5, y_m=float(mid[1]), z_m=50.0, vx_m_s=0.5,
                            vy_m_s=0.0, radius_m=3.0, t0_s=half_time - 50.0, height_m=2.0)
    free = path_to_waypoints(path, terrain=t, profile=ugv)
    route = path_to_waypoints(path, terrain=t, profile=ugv, obstacles=[walker])
    assert free.n_waypoints == 2
    assert route.n_waypoints > 2  # the direct shortcut would meet the walker
    # ... while the same walker an hour later does not matter
    late = MovingObstacle(id="w", x_m=walker.x_m, y_m=walker.y_m, z_m=50.0, vx_m_s=0.5, vy_m_s=0.0, radius_m=3.0,
                          t0_s=walker.t0_s + 3600.0, height_m=2.0)
    assert path_to_waypoints(path, terrain=t, profile=ugv, obstacles=[late]).n_waypoints == 2


def test_copter_clearance_along_every_segment_not_only_waypoints(terrain_of, copter):
    z = np.full((40, 40), 100.0)
    z[:, 19:21] = 180.0  # a sharp 80 m ridge the straight segment crosses between waypoints
    t = terrain_of(z)
    path = _cells_path(t, [(20, c) for c in range(2, 38)])
    route = path_to_waypoints(path, terrain=t, profile=copter)
    assert route.valid
    assert route.min_agl_m >= copter.air.min_agl_m - 1e-6
    for a, b in zip(route.xyz_m[:-1], route.xyz_m[1:]):
        s = np.linspace(0, 1, 2000)
        x, y = a[0] + (b[0] - a[0]) * s, a[1] + (b[1] - a[1]) * s
        agl = a[2] + (b[2] - a[2]) * s - t.height_at(x, y)
        assert agl.min() >= copter.air.min_agl_m - 0.05
    # waypoints fly at least at cruise height above their ground
    assert np.all(route.xyz_m[:, 2] - route.ground_m >= copter.air.cruise_agl_m - 1e-6)


def test_copter_low_plateau_edges_get_raised(terrain_of, copter):
    # two waypoints at cruise AGL over flat ground with a narrow 35 m spike between them: the
    # segment is a planner edge (no shortcut to refuse), so its ends must be raised
    z = np.full((10, 10), 100.0)
    z[5, 5] = 135.0
    t = terrain_of(z, res=30.0)
    path = _cells_path(t, [(5, 4), (5, 6)])
    route = path_to_waypoints(path, terrain=t, profile=copter)
    assert route.min_agl_m >= copter.air.min_agl_m - 1e-6
    assert np.all(route.xyz_m[:, 2] > 100.0 + copter.air.cruise_agl_m)


def test_energy_and_length_follow_the_models(terrain_of, ugv, copter):
    from gdgaco_mav.energy import ground_edge_energy_j, multirotor_edge_energy_j

    t = terrain_of(np.full((20, 20), 50.0))
    path = _cells_path(t, [(5, c) for c in range(2, 12)])
    r = path_to_waypoints(path, terrain=t, profile=ugv)
    v = ugv.vehicle
    assert r.energy_j == pytest.approx(ground_edge_energy_j(270.0, 0.0, speed_m_s=v.cruise_speed_m_s, mass_kg=v.mass_kg,
                                                            params=ugv.ground_energy))
    assert r.times_s[-1] == pytest.approx(270.0 / v.cruise_speed_m_s)
    rc = path_to_waypoints(path, terrain=t, profile=copter)
    c, a = copter.vehicle, copter.air
    kw = dict(speed_m_s=c.cruise_speed_m_s, climb_rate_m_s=a.climb_rate_m_s, descent_rate_m_s=a.descent_rate_m_s,
              mass_kg=c.mass_kg, params=copter.multirotor_energy)
    expected = multirotor_edge_energy_j(270.0, 0.0, **kw) + multirotor_edge_energy_j(0.0, a.cruise_agl_m, **kw)
    assert rc.energy_j == pytest.approx(expected)
    assert rc.length_m == pytest.approx(270.0)


def test_exact_start_and_goal_replace_cell_centres(terrain_of, ugv):
    t = terrain_of(np.full((20, 20), 50.0))
    path = _cells_path(t, [(5, c) for c in range(2, 12)])
    route = path_to_waypoints(path, terrain=t, profile=ugv, start_xy=(70.0, 440.0), goal_xy=(350.0, 445.0))
    assert tuple(route.xyz_m[0, :2]) == (70.0, 440.0) and tuple(route.xyz_m[-1, :2]) == (350.0, 445.0)


def test_on_real_hills_the_route_is_valid_and_shorter_than_the_path(hills_terrain, ugv):
    t = hills_terrain(40, seed=3, amp_m=30.0)
    path = _cells_path(t, _staircase(35))
    route = path_to_waypoints(path, terrain=t, profile=ugv)
    assert route.valid
    assert route.max_slope_deg <= ugv.vehicle.max_slope_deg
    assert 2 <= route.n_waypoints < 20


def test_heading_changes_and_bad_input():
    xy = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [3, 2]], dtype=float)
    assert count_heading_changes(xy) == 2
    with pytest.raises(ValueError, match="shape"):
        path_to_waypoints(np.zeros((3, 4)), terrain=None, profile=None)
    with pytest.raises(ValueError, match="finite"):
        path_to_waypoints(np.array([[0.0, np.nan]]), terrain=None, profile=None)


def _trench(terrain_of, depth_m):
    yy, xx = np.mgrid[0:30, 0:30].astype(float)
    z = 100.0 - depth_m * np.exp(-((xx - 15.0) ** 2) / (2 * 2.0**2)) * (yy <= 9)  # a trench, rows 0..9
    return terrain_of(z)


def _detour():
    # (5, 3) → down-right to (12, 10) → along row 12 → up-right to (5, 27): around the trench's end
    return [(5 + k, 3 + k) for k in range(8)] + [(12, c) for c in range(11, 21)] + [(12 - k, 20 + k) for k in range(1, 8)]


def test_shortcut_that_costs_more_energy_is_refused(terrain_of, ugv):
    t = _trench(terrain_of, 14.0)  # climbing out of it costs more than the detour around it
    path = _cells_path(t, _detour())
    route = path_to_waypoints(path, terrain=t, profile=ugv)
    planned = path_to_waypoints(path, terrain=t, profile=ugv, shortcut=False)
    assert route.energy_j <= planned.energy_j * (1 + 1e-9)
    assert route.ground_m.min() > 99.0 and route.n_waypoints >= 3  # it does not cross the trench
    shallow = _trench(terrain_of, 1.0)  # a dip of 1 m: the straight line is cheaper and taken
    assert path_to_waypoints(_cells_path(shallow, _detour()), terrain=shallow, profile=ugv).n_waypoints == 2


@pytest.mark.parametrize("vehicle", ["ugv", "copter"])
def test_on_planned_paths_every_segment_is_valid_and_never_costs_more(hills_terrain, xy_of, vehicle, request):
    """Property over seeded random hills: A*'s path → waypoints is valid end to end, keeps start
    and goal, is no longer and needs no more energy than the planner's own polyline."""
    from gdgaco_mav.plan import build_problem, plan

    profile = request.getfixturevalue(vehicle)
    rng = np.random.default_rng(42)
    checked = 0
    for seed in range(6):
        t = hills_terrain(36, seed=seed, amp_m=60.0)
        start = xy_of(t, *rng.integers(1, 8, 2))
        goal = xy_of(t, *rng.integers(28, 35, 2))
        obstacles = [Cylinder(x_m=0.5 * (start[0] + goal[0]), y_m=0.5 * (start[1] + goal[1]), radius_m=60.0)]
        res = plan(build_problem(t, profile, start, goal, obstacles=obstacles), planner="astar")
        if not res.ok:
            continue
        route = path_to_waypoints(res.xyz_m, terrain=t, profile=profile, obstacles=obstacles)
        polyline = path_to_waypoints(res.xyz_m, terrain=t, profile=profile, obstacles=obstacles, shortcut=False)
        assert route.valid, f"seed {seed}"
        assert np.allclose(route.xyz_m[0, :2], res.xyz_m[0, :2]) and np.allclose(route.xyz_m[-1, :2], res.xyz_m[-1, :2])
        assert route.energy_j <= polyline.energy_j * (1 + 1e-6) + 1e-6
        assert route.n_waypoints <= polyline.n_waypoints
        sep = profile.vehicle.radius_m + profile.vehicle.clearance_m
        assert route.min_clearance_m >= sep - 1e-6
        checked += 1
    assert checked >= 4


def test_fast_crossing_between_samples_is_caught_by_closest_approach(terrain_of, ugv):
    t = terrain_of(np.full((20, 20), 50.0), res=100.0)  # samples every 50 m, i.e. every 33 s
    path = _cells_path(t, [(10, c) for c in range(2, 18)])
    y_route = float(path[0, 1])
    x_mid = float(path[len(path) // 2, 0]) + 25.0  # halfway between two samples
    t_mid = (x_mid - path[0, 0]) / ugv.vehicle.cruise_speed_m_s
    # a 3 m wide car doing 20 m/s across the route: it spends only 0.3 s on it
    car = MovingObstacle(id="car", x_m=x_mid, y_m=y_route - 20.0 * t_mid, z_m=0.0, vx_m_s=0.0, vy_m_s=20.0,
                         radius_m=3.0, height_m=math.inf)
    route = path_to_waypoints(path, terrain=t, profile=ugv, obstacles=[car])
    assert not route.safe and not route.valid
    assert route.min_clearance_m < 0.0
    assert "obstacle clearance" in route.problems[0]


def test_clear_route_has_no_problems(terrain_of, ugv):
    t = terrain_of(np.full((20, 20), 50.0))
    route = path_to_waypoints(_cells_path(t, [(5, c) for c in range(2, 12)]), terrain=t, profile=ugv)
    assert route.safe and route.valid and route.problems == ()


def test_times_count_from_the_start_time_like_the_planner_s(terrain_of, ugv):
    # mid-flight re-plans pass the current time; the route's times must be on that clock, as
    # PlanResult.times_s is, or they are compared with traffic predictions at the wrong times
    t = terrain_of(np.full((20, 20), 50.0))
    path = _cells_path(t, [(5, c) for c in range(2, 18)])
    route = path_to_waypoints(path, terrain=t, profile=ugv, start_time_s=1000.0)
    assert route.times_s[0] == pytest.approx(1000.0)
    assert route.times_s[-1] == pytest.approx(1000.0 + 15 * 30.0 / ugv.vehicle.cruise_speed_m_s)
