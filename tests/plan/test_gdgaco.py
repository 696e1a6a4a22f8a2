"""plan(): GDGACO and A* through the public API, statuses, determinism, warm starts, obstacles."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gdgaco_mav.config import PlannerParams
from gdgaco_mav.errors import InvalidProblemError
from gdgaco_mav.plan import PlanStatus, build_problem, path_cost, plan
from gdgaco_mav.world.obstacles import Box, Cylinder, MovingObstacle, Sphere


def assert_valid_path(problem, result):
    cells = result.cells
    assert result.ok
    assert tuple(cells[0]) == problem.start_cell and tuple(cells[-1]) == problem.goal_cell
    steps = np.abs(np.diff(cells, axis=0))
    assert (steps.max(axis=1) == 1).all()  # 8- (or 26-) connected, no repeats in place
    nodes = np.array([problem.node_of(*c) for c in cells])
    assert problem.traversable[nodes].all()
    assert len(set(nodes.tolist())) == len(nodes)  # no cycles
    assert math.isfinite(path_cost(problem, nodes))


def test_astar_and_gdgaco__find_the_same_optimum_on_smooth_hills(hills_terrain, xy_of, ugv):
    t = hills_terrain(40, seed=0)
    p = build_problem(t, ugv, xy_of(t, 2, 3), xy_of(t, 37, 35))
    ref = plan(p, planner="astar")
    res = plan(p, seed=1)
    assert ref.status is PlanStatus.EXACT
    assert_valid_path(p, res)
    assert res.length_m == pytest.approx(ref.length_m, rel=0.03)
    assert res.energy_j == pytest.approx(ref.energy_j, rel=0.03)


def test_same_seed_same_problem__same_path(hills_terrain, xy_of, ugv):
    t = hills_terrain(30, seed=4)
    p = build_problem(t, ugv, xy_of(t, 0, 0), xy_of(t, 29, 20))
    for mode in ("default", "paper"):
        params = PlannerParams(mode=mode, iterations=15)
        a, b = plan(p, seed=7, params=params), plan(p, seed=7, params=params)
        np.testing.assert_array_equal(a.cells, b.cells)
        assert a.history[-1][0] == b.history[-1][0]


def test_result__times_follow_cumulative_length_at_cruise_speed(hills_terrain, xy_of, ugv):
    t = hills_terrain(20, seed=5)
    p = build_problem(t, ugv, xy_of(t, 0, 0), xy_of(t, 19, 19), start_time_s=100.0)
    r = plan(p, seed=0)
    seg = np.linalg.norm(np.diff(r.xyz_m, axis=0), axis=1)
    np.testing.assert_allclose(r.times_s, 100.0 + np.concatenate([[0], np.cumsum(seg)]) / 1.5, rtol=1e-5)
    assert r.length_m == pytest.approx(seg.sum(), rel=1e-5)
    np.testing.assert_allclose(r.xyz_m[:, 2], t.elevation_m[r.cells[:, 0], r.cells[:, 1]], rtol=1e-6)
    assert r.min_clearance_m == math.inf and r.iterations == len(r.history) >= 1


def test_start_equals_goal__is_invalid_input(terrain_of, xy_of, ugv):
    t = terrain_of(np.zeros((5, 5)))
    p = build_problem(t, ugv, xy_of(t, 2, 2), xy_of(t, 2, 2))
    for planner in ("gdgaco", "astar"):
        r = plan(p, planner=planner)
        assert r.status is PlanStatus.INVALID_INPUT and r.reason == "start_equals_goal" and not r.ok
        assert len(r.cells) == 0


@pytest.mark.parametrize("blocked,reason", [((0, 0), "start_not_traversable"), ((9, 9), "goal_not_traversable")])
def test_non_traversable_endpoint__no_path_with_reason(terrain_of, xy_of, ugv, blocked, reason):
    z = np.zeros((10, 10))
    z[blocked] = 50.0  # far too steep
    t = terrain_of(z)
    p = build_problem(t, ugv, xy_of(t, 0, 0), xy_of(t, 9, 9))
    for planner in ("gdgaco", "astar"):
        r = plan(p, planner=planner)
        assert r.status is PlanStatus.NO_PATH and r.reason == reason and len(r.cells) == 0


def test_goal_behind_a_wall__goal_unreachable_never_a_fake_path(terrain_of, xy_of, ugv):
    t = terrain_of(np.zeros((10, 10)), res=10.0)
    wall = Box(x_min_m=-10.0, x_max_m=110.0, y_min_m=45.0, y_max_m=55.0)
    p = build_problem(t, ugv, xy_of(t, 0, 0), xy_of(t, 9, 9), obstacles=[wall])
    for planner in ("gdgaco", "astar"):
        r = plan(p, planner=planner)
        assert r.status is PlanStatus.NO_PATH and r.reason == "goal_unreachable" and not r.ok


def test_no_ant_reaching_the_goal__no_path_budget_out(hills_terrain, xy_of, ugv):
    t = hills_terrain(120, seed=1, amp_m=10.0)
    p = build_problem(t, ugv, xy_of(t, 0, 0), xy_of(t, 119, 119))
    r = plan(p, params=PlannerParams(mode="paper", ants=1, iterations=1, gain=False), seed=0)
    assert r.status is PlanStatus.NO_PATH and r.reason == "budget_out" and len(r.cells) == 0
    assert r.iterations == 1 and r.pheromone is not None


def test_time_budget__stops_the_colony(hills_terrain, xy_of, ugv):
    t = hills_terrain(60, seed=2)
    p = build_problem(t, ugv, xy_of(t, 0, 0), xy_of(t, 59, 59))
    r = plan(p, params=PlannerParams(mode="paper", iterations=1000, stall_iterations=1000), time_budget_s=1e-6)
    assert r.iterations == 1


def test_bad_planner_name__raises(terrain_of, xy_of, ugv):
    t = terrain_of(np.zeros((5, 5)))
    p = build_problem(t, ugv, xy_of(t, 0, 0), xy_of(t, 4, 4))
    with pytest.raises(InvalidProblemError, match="planner"):
        plan(p, planner="dijkstra")


def test_warm_start_from_a_cell_on_the_previous_path__reuses_pheromone(hills_terrain, xy_of, ugv):
    t = hills_terrain(50, seed=6)
    p = build_problem(t, ugv, xy_of(t, 1, 1), xy_of(t, 48, 45))
    first = plan(p, seed=0)
    assert first.pheromone is not None and first.pheromone.shape == p.cost.shape
    r, c = first.cells[len(first.cells) // 3]
    q = p.with_start(xy_of(t, int(r), int(c)), start_time_s=float(first.times_s[len(first.cells) // 3]))
    warm = plan(q, seed=1, warm_start=first)
    cold = plan(q, seed=1)
    ref = plan(q, planner="astar")
    assert warm.ok and warm.iterations <= cold.iterations
    assert warm.length_m == pytest.approx(ref.length_m, rel=0.03)


def test_moving_obstacle__is_avoided_where_it_will_be_at_arrival(terrain_of, xy_of, ugv):
    t = terrain_of(np.zeros((30, 30)), res=10.0)
    start, goal = xy_of(t, 15, 0), xy_of(t, 15, 29)
    # crosses the straight line y = 145 m around x = 150 m when the vehicle gets there (~100 s)
    mov = MovingObstacle(id="truck", x_m=150.0, y_m=145.0 - 1.5 * 100.0, z_m=0.0, vx_m_s=0.0, vy_m_s=1.5,
                         radius_m=15.0, height_m=10.0)
    p = build_problem(t, ugv, start, goal, obstacles=[mov])
    sep = ugv.vehicle.radius_m + ugv.vehicle.clearance_m
    for planner in ("gdgaco", "astar"):
        r = plan(p, planner=planner, seed=0)
        assert r.ok
        d = mov.signed_distance_at(r.times_s, r.xyz_m[:, 0], r.xyz_m[:, 1], r.xyz_m[:, 2])
        assert d.min() >= sep and r.min_clearance_m == pytest.approx(d.min())
        assert r.length_m > 290.0 + 1.0  # had to deviate from the straight line
    free = plan(build_problem(t, ugv, start, goal), planner="astar")
    assert free.length_m == pytest.approx(290.0)


def test_static_obstacle__path_keeps_clearance(terrain_of, xy_of, ugv):
    t = terrain_of(np.zeros((30, 30)), res=10.0)
    cyl = Cylinder(x_m=150.0, y_m=150.0, radius_m=40.0)
    p = build_problem(t, ugv, xy_of(t, 15, 0), xy_of(t, 14, 29), obstacles=[cyl])
    sep = ugv.vehicle.radius_m + ugv.vehicle.clearance_m
    for planner in ("gdgaco", "astar"):
        r = plan(p, planner=planner, seed=3)
        assert r.ok and r.min_clearance_m >= sep
        assert r.min_clearance_m == pytest.approx(cyl.signed_distance(r.xyz_m[:, 0], r.xyz_m[:, 1]).min())


def test_air_path__flies_the_layers_around_a_sphere(hills_terrain, xy_of, copter):
    t = hills_terrain(20, seed=8, amp_m=30.0)
    x, y = xy_of(t, 10, 10)
    ball = Sphere(x_m=x, y_m=y, z_m=float(t.elevation_m[10, 10]) + 60.0, radius_m=70.0)
    p = build_problem(t, copter, xy_of(t, 10, 0), xy_of(t, 10, 19), obstacles=[ball])
    sep = copter.vehicle.radius_m + copter.vehicle.clearance_m
    for planner in ("gdgaco", "astar"):
        r = plan(p, planner=planner, seed=0)
        assert_valid_path(p, r)
        assert r.cells.shape[1] == 3 and r.min_clearance_m >= sep
        agl = r.xyz_m[:, 2] - t.elevation_m[r.cells[:, 0], r.cells[:, 1]]
        assert (agl >= copter.air.min_agl_m - 1e-6).all() and (agl <= copter.air.max_agl_m + 1e-6).all()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 10_000), n=st.integers(4, 14), mode=st.sampled_from(["default", "paper"]),
       amp=st.floats(0.0, 12.0))
def test_gdgaco_path__always_valid_or_an_honest_no_path(terrain_of, xy_of, ugv, seed, n, mode, amp):
    rng = np.random.default_rng(seed)
    z = rng.uniform(0, amp, (n, n))
    t = terrain_of(z, res=10.0)
    a, b = rng.integers(0, n, 2), rng.integers(0, n, 2)
    p = build_problem(t, ugv, xy_of(t, *a), xy_of(t, *b))
    r = plan(p, params=PlannerParams(mode=mode, iterations=10, ants=5), seed=seed)
    ref = plan(p, planner="astar")
    if r.ok:
        assert_valid_path(p, r)
        assert ref.ok and r.history[-1][0] >= path_cost(p, [p.node_of(*c) for c in ref.cells]) - 1e-6
    else:
        assert len(r.cells) == 0 and r.reason in (
            "start_equals_goal", "start_not_traversable", "goal_not_traversable", "goal_unreachable", "budget_out")
        if r.reason != "budget_out":
            assert ref.reason == r.reason


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 10_000), n=st.integers(3, 8))
def test_air_gdgaco_path__always_valid_and_never_cheaper_than_astar(terrain_of, xy_of, copter, seed, n):
    rng = np.random.default_rng(seed)
    t = terrain_of(rng.uniform(0, 60, (n, n)), res=30.0)
    a, b = rng.integers(0, n, 2), rng.integers(0, n, 2)
    p = build_problem(t, copter, xy_of(t, *a), xy_of(t, *b))
    r = plan(p, params=PlannerParams(iterations=10, ants=5), seed=seed)
    ref = plan(p, planner="astar")
    if p.start == p.goal:
        assert r.status is PlanStatus.INVALID_INPUT
    elif r.ok:
        assert_valid_path(p, r)
        assert r.history[-1][0] >= path_cost(p, [p.node_of(*c) for c in ref.cells]) - 1e-6
    else:
        assert len(r.cells) == 0 and (r.reason == "budget_out" or r.reason == ref.reason)
