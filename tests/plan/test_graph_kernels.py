"""Graph kernels against slow obvious references (heapq Dijkstra, scipy csgraph)."""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from gdgaco_mav.plan import _graph_kernels as gk
from gdgaco_mav.plan import build_problem, path_cost, plan
from gdgaco_mav.plan.astar import heuristic_scale
from gdgaco_mav.world.obstacles import MovingObstacle


def slow_cost_to_go(nbr, cost, goal):
    """Dijkstra on the reversed edges with heapq, written the obvious way."""
    n = nbr.shape[0]
    rev = [[] for _ in range(n)]
    for i in range(n):
        for d in range(nbr.shape[1]):
            if nbr[i, d] >= 0:
                rev[nbr[i, d]].append((i, cost[i, d]))
    h = [math.inf] * n
    h[goal] = 0.0
    queue = [(0.0, goal)]
    while queue:
        dist, j = heapq.heappop(queue)
        if dist > h[j]:
            continue
        for i, c in rev[j]:
            if dist + c < h[i]:
                h[i] = dist + c
                heapq.heappush(queue, (h[i], i))
    return np.array(h)


def to_csr(problem):
    nbr = problem.neighbour_table()
    rows, dirs = np.nonzero(nbr >= 0)
    return csr_matrix((problem.cost[rows, dirs], (rows, nbr[rows, dirs])),
                      shape=(problem.n_nodes, problem.n_nodes))


def random_problem(terrain_of, xy_of, ugv, seed, n, amp):
    rng = np.random.default_rng(seed)
    t = terrain_of(rng.uniform(0, amp, (n, n)), res=10.0)
    a, b = rng.integers(0, n, 2), rng.integers(0, n, 2)
    return build_problem(t, ugv, xy_of(t, *a), xy_of(t, *b))


def test_cost_to_go__matches_slow_dijkstra(hills_terrain, xy_of, ugv):
    t = hills_terrain(15, seed=9, amp_m=60.0)
    p = build_problem(t, ugv, xy_of(t, 0, 0), xy_of(t, 7, 9))
    h = gk.cost_to_go(p.cost, p.offsets, p.opp, p.goal)
    np.testing.assert_allclose(h, slow_cost_to_go(p.neighbour_table(), p.cost, p.goal), rtol=1e-12)
    assert h[p.goal] == 0.0


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 100_000), n=st.integers(2, 12), amp=st.floats(0.0, 8.0))
def test_astar_cost__equals_scipy_dijkstra(terrain_of, xy_of, ugv, seed, n, amp):
    p = random_problem(terrain_of, xy_of, ugv, seed, n, amp)
    ref = dijkstra(to_csr(p), indices=p.start)[p.goal]
    r = plan(p, planner="astar")
    if p.start == p.goal:
        assert not r.ok
    elif math.isfinite(ref):
        cost = path_cost(p, [p.node_of(*c) for c in r.cells])
        assert cost == pytest.approx(ref, rel=1e-9)
    else:
        assert not r.ok


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 100_000), n=st.integers(2, 12), amp=st.floats(0.0, 8.0))
def test_cost_to_go__equals_scipy_dijkstra_on_the_transposed_graph(terrain_of, xy_of, ugv, seed, n, amp):
    p = random_problem(terrain_of, xy_of, ugv, seed, n, amp)
    ref = dijkstra(to_csr(p).T.tocsr(), indices=p.goal)
    h = p.cost_to_go()
    np.testing.assert_allclose(h, ref, rtol=1e-9)
    greedy = gk.greedy_descent(p.cost, p.offsets, h, p.start, p.goal, p.n_nodes)
    if math.isfinite(h[p.start]):
        assert greedy[0] == p.start and greedy[-1] == p.goal
        assert path_cost(p, greedy) == pytest.approx(h[p.start], rel=1e-9, abs=1e-12)
    else:
        assert len(greedy) == 0


def test_heuristic_scale__is_a_lower_bound_of_cost_per_planar_metre(hills_terrain, xy_of, ugv):
    t = hills_terrain(10, seed=1)
    p = build_problem(t, ugv, xy_of(t, 0, 0), xy_of(t, 9, 9))
    planar = t.resolution_m * np.hypot(p.dirs[:, 0], p.dirs[:, 1])
    ratios = p.cost / planar[None, :]
    assert 0 < heuristic_scale(p) <= ratios[np.isfinite(ratios)].min()


@pytest.mark.parametrize("height", [None, 8.0])
def test_moving_signed_distance__matches_the_world_obstacle(height):
    obs = [MovingObstacle(id="a", x_m=1.0, y_m=2.0, z_m=3.0, vx_m_s=0.5, vy_m_s=-1.0, vz_m_s=0.2, radius_m=4.0,
                          t0_s=2.0, height_m=height),
           MovingObstacle(id="b", x_m=-20.0, y_m=5.0, z_m=0.0, vx_m_s=2.0, vy_m_s=0.0, radius_m=1.0)]
    mov = np.array([(o.x_m, o.y_m, o.z_m, o.vx_m_s, o.vy_m_s, o.vz_m_s, o.radius_m, o.t0_s,
                     math.nan if o.height_m is None else o.height_m) for o in obs])
    rng = np.random.default_rng(0)
    for _ in range(200):
        t, x, y, z = rng.uniform(-10, 10, 4) * (2, 10, 10, 10)
        want = min(float(o.signed_distance_at(t, x, y, z)) for o in obs)
        assert gk.moving_signed_distance(mov, t, x, y, z) == pytest.approx(want, abs=1e-9)
    assert gk.moving_signed_distance(np.zeros((0, 9)), 0.0, 0.0, 0.0, 0.0) == math.inf


def test_trace_path_and_path_edges__round_trip(hills_terrain, xy_of, ugv):
    t = hills_terrain(12, seed=2)
    p = build_problem(t, ugv, xy_of(t, 0, 0), xy_of(t, 11, 5))
    parent, g, _, _ = gk.astar(p.cost, p.offsets, p.planar_m, p.start, p.goal, heuristic_scale(p), 12, 1,
                               t.x_min_m, t.y_max_m, t.resolution_m, p.node_z_m, p.moving, 0.0, 1.0, 0.0)
    nodes = gk.trace_path(parent, p.start, p.goal)
    dirs = gk.path_edges(p.cost, p.dirs, 12, 1, nodes)
    assert nodes[0] == p.start and nodes[-1] == p.goal and (dirs >= 0).all()
    assert p.cost[nodes[:-1], dirs].sum() == pytest.approx(g[p.goal])
    assert len(gk.trace_path(np.full(p.n_nodes, -1, np.int32), p.start, p.goal)) == 0


def _mov_array(obs):
    return np.array([(o.x_m, o.y_m, o.z_m, o.vx_m_s, o.vy_m_s, o.vz_m_s, o.radius_m, o.t0_s,
                      math.nan if o.height_m is None else o.height_m) for o in obs])


def test_moving_edge_distance__sphere_is_the_exact_minimum_along_the_edge():
    # the slow reference: sample the edge densely and take the smallest world distance
    obs = [MovingObstacle(id="a", x_m=40.0, y_m=-30.0, z_m=5.0, vx_m_s=0.0, vy_m_s=3.0, radius_m=6.0, t0_s=1.0),
           MovingObstacle(id="b", x_m=-50.0, y_m=0.0, z_m=0.0, vx_m_s=1.5, vy_m_s=0.5, vz_m_s=0.1, radius_m=2.0)]
    mov = _mov_array(obs)
    rng = np.random.default_rng(3)
    s = np.linspace(0.0, 1.0, 4001)
    for _ in range(100):
        ti = rng.uniform(0, 20)
        tj = ti + rng.uniform(1, 30)
        pi = rng.uniform(-60, 60, 3) * (1, 1, 0.1)
        pj = rng.uniform(-60, 60, 3) * (1, 1, 0.1)
        pts = pi[None, :] + s[:, None] * (pj - pi)[None, :]
        ts = ti + s * (tj - ti)
        want = min(float(np.min(o.signed_distance_at(ts, pts[:, 0], pts[:, 1], pts[:, 2]))) for o in obs)
        got = gk.moving_edge_distance(mov, ti, *pi, tj, *pj)
        assert got <= want + 1e-9  # never misses the closest approach
        assert got == pytest.approx(want, abs=0.05)  # and is that closest approach


def test_moving_edge_distance__cylinder_matches_dense_sampling():
    obs = [MovingObstacle(id="c", x_m=0.0, y_m=0.0, z_m=10.0, vx_m_s=2.0, vy_m_s=-1.0, radius_m=5.0, height_m=6.0)]
    mov = _mov_array(obs)
    rng = np.random.default_rng(4)
    s = np.linspace(0.0, 1.0, 4001)
    for _ in range(100):
        ti, tj = 0.0, rng.uniform(1, 30)
        pi = rng.uniform(-40, 40, 3) * (1, 1, 0.2) + (0, 0, 10)
        pj = rng.uniform(-40, 40, 3) * (1, 1, 0.2) + (0, 0, 10)
        pts = pi[None, :] + s[:, None] * (pj - pi)[None, :]
        want = float(np.min(obs[0].signed_distance_at(ti + s * (tj - ti), pts[:, 0], pts[:, 1], pts[:, 2])))
        got = gk.moving_edge_distance(mov, ti, *pi, tj, *pj)
        if want > 0.0:
            assert got == pytest.approx(want, abs=0.01)
        else:  # inside: only the sign matters to a caller
            assert got <= 0.01


def _edge_and_node_clearance(ob, xyz, times):
    s = np.linspace(0.0, 1.0, 400)
    edge = math.inf
    for k in range(len(times) - 1):
        a, b = xyz[k], xyz[k + 1]
        pts = a[None, :] + s[:, None] * (b - a)[None, :]
        ts = times[k] + s * (times[k + 1] - times[k])
        edge = min(edge, float(ob.signed_distance_at(ts, pts[:, 0], pts[:, 1], pts[:, 2]).min()))
    node = float(ob.signed_distance_at(times, xyz[:, 0], xyz[:, 1], xyz[:, 2]).min())
    return edge, node


def test_planner_keeps_clear_of_an_obstacle_that_crosses_between_nodes(hills_terrain, xy_of, ugv):
    # A fast, narrow obstacle sweeping north across the straight route half-way between two
    # nodes, at the moment the vehicle is there: at every node time it is elsewhere.
    t = hills_terrain(30, seed=5, amp_m=1.0)
    start, goal = xy_of(t, 15, 0), xy_of(t, 15, 29)
    free = plan(build_problem(t, ugv, start, goal), planner="astar")
    k = len(free.times_s) // 2
    (x0, y0, _), (x1, y1, _) = free.xyz_m[k], free.xyz_m[k + 1]
    t_cross = 0.5 * (free.times_s[k] + free.times_s[k + 1])
    v_north = 2.0 * ugv.vehicle.cruise_speed_m_s
    ob = MovingObstacle(id="sweeper", x_m=0.5 * (x0 + x1), y_m=0.5 * (y0 + y1) - v_north * t_cross, z_m=0.0,
                        vx_m_s=0.0, vy_m_s=v_north, radius_m=0.2 * t.resolution_m, height_m=1e6)
    p = build_problem(t, ugv, start, goal, obstacles=[ob])
    edge, node = _edge_and_node_clearance(ob, free.xyz_m, free.times_s)
    assert node > p.separation_m and edge < 0.0  # the premise: node checks alone would pass it
    for planner in ("astar", "gdgaco"):
        r = plan(p, planner=planner, seed=1)
        assert r.ok, r.reason
        edge, _ = _edge_and_node_clearance(ob, r.xyz_m, r.times_s)
        assert edge >= p.separation_m - 0.05, (planner, edge)
