"""The paper's baselines: MACO (plan/maco.py) and MGA, FA, GWO (plan/metaheuristics.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gdgaco_mav.config import PlannerParams
from gdgaco_mav.errors import InvalidProblemError
from gdgaco_mav.plan import PLANNERS, PlanStatus, build_problem, path_cost, plan
from gdgaco_mav.plan import metaheuristics as mh
from gdgaco_mav.plan.maco import pheromone_view
from gdgaco_mav.world.obstacles import Cylinder, MovingObstacle

PARAMS = PlannerParams(ants=12, iterations=40, stall_iterations=15)


def _nodes(pb, res):
    c = np.asarray(res.cells, dtype=np.int64)
    return c[:, 0] * pb.terrain.shape[1] + c[:, 1]


@pytest.fixture(scope="module")
def problem(ugv):
    from tests.plan.conftest import center, hills

    t = hills(30, seed=3)
    return build_problem(t, ugv, center(t, 27, 2), center(t, 2, 26),
                         obstacles=(Cylinder(x_m=center(t, 15, 14)[0], y_m=center(t, 15, 14)[1], radius_m=90.0),),
                         params=PARAMS)


def test_registered():
    assert {"maco", "mga", "fa", "gwo"} <= set(PLANNERS)


@pytest.mark.parametrize("seed", range(5))
def test_decode_is_an_8_connected_walk_from_start_to_goal(seed):
    rng = np.random.default_rng(seed)
    ny, nx = 25, 40
    x = rng.uniform(0, [ny - 1, nx - 1] * 4)
    out = np.zeros((1000, 2), dtype=np.int64)
    m = mh.decode(x, 24, 0, 0, 39, ny, nx, out)
    cells = out[:m]
    assert tuple(cells[0]) == (24, 0) and tuple(cells[-1]) == (0, 39)
    steps = np.abs(np.diff(cells, axis=0))
    assert steps.max() == 1 and (steps.sum(axis=1) >= 1).all()
    cps = np.clip(np.round(x.reshape(-1, 2)), 0, [ny - 1, nx - 1]).astype(int)
    on = {tuple(c) for c in cells.tolist()}
    assert all(tuple(c) in on for c in cps.tolist())  # the walk passes every control point


def test_score_equals_the_objective_on_a_valid_path_and_counts_blocked_steps(problem):
    ref = plan(problem, planner="astar")
    cells = np.asarray(ref.cells, dtype=np.int64)
    o = mh._Objective(problem)
    t = problem.terrain
    args = (problem.cost, problem.planar_m, problem.node_z_m, o.nx, t.x_min_m, t.y_max_m, o.res,
            problem.moving, problem.separation_m, problem.speed_m_s, 0.0, 1000.0)
    c, bad = mh.score_cells(cells, len(cells), *args)
    assert bad == 0 and c == pytest.approx(path_cost(problem, _nodes(problem, ref)), rel=1e-6)
    # the straight line crosses the no-go cylinder: blocked steps, each penalised
    m = mh.decode(np.zeros(0), *o.ends, o.ny, o.nx, o.work)
    c2, bad2 = mh.score_cells(o.work, m, *args)
    assert bad2 > 0 and c2 > 1000.0 * bad2


def test_moving_obstacle_on_the_route_is_an_infeasible_step(problem):
    ref = plan(problem, planner="astar")
    cells = np.asarray(ref.cells, dtype=np.int64)
    k = len(cells) // 2
    x, y, _ = ref.xyz_m[k]
    blocker = MovingObstacle(x_m=float(x), y_m=float(y), z_m=0.0, vx_m_s=0.0, vy_m_s=0.0, vz_m_s=0.0,
                             radius_m=20.0, t0_s=0.0, height_m=math.inf, id="m")
    pb = problem.with_start(problem.start_xy, moving_obstacles=[blocker])
    o = mh._Objective(pb)
    t = pb.terrain
    _c, bad = mh.score_cells(cells, len(cells), pb.cost, pb.planar_m, pb.node_z_m, o.nx, t.x_min_m,
                             t.y_max_m, o.res, pb.moving, pb.separation_m, pb.speed_m_s, 0.0, 1000.0)
    assert bad >= 1


def test_remove_loops():
    assert mh.remove_loops(np.array([1, 2, 3, 2, 4, 5, 4, 6])).tolist() == [1, 2, 4, 6]
    assert mh.remove_loops(np.array([1, 2, 3])).tolist() == [1, 2, 3]


@pytest.mark.parametrize("name", ["mga", "fa", "gwo"])
def test_cores_minimise_a_sphere(name):
    rng = np.random.default_rng(0)
    lo, hi = np.full(6, -5.0), np.full(6, 5.0)
    core = mh._CORES[name](rng, lo, hi, 20)

    def f(x):
        return np.sum((x - 1.0) ** 2, axis=1)

    core.init(f)
    first = float(core.f.min())
    for it in range(60):
        core.step(f, it / 59)
    assert float(core.f.min()) < 0.05 * first and float(core.f.min()) < 0.5


@pytest.mark.parametrize("name", ["mga", "fa", "gwo", "maco"])
def test_baselines_plan_valid_paths_no_better_than_the_optimum_and_repeatably(problem, name):
    ref = plan(problem, planner="astar")
    a = plan(problem, planner=name, seed=4)
    b = plan(problem, planner=name, seed=4)
    assert a.planner == name and a.ok, a.reason
    assert np.array_equal(a.cells, b.cells)
    cost = path_cost(problem, _nodes(problem, a))
    assert math.isfinite(cost) and cost >= path_cost(problem, _nodes(problem, ref)) * (1 - 1e-6)
    assert a.energy_j > 0 and a.length_m >= ref.length_m * (1 - 1e-6)
    assert len(a.history) == a.iterations >= 1
    assert problem.traversable[_nodes(problem, a)].all()


def test_no_feasible_route_is_no_path(ugv):
    from tests.plan.conftest import center, make_terrain

    z = np.full((20, 20), 100.0)
    z[:, 9:11] = 400.0  # a wall too steep to cross, with no gap
    z[0:1, 9:11] = 100.0  # except one row at the very top: not found by a straight-segment encoding in 2 gens
    t = make_terrain(z)
    pb = build_problem(t, ugv, center(t, 18, 2), center(t, 18, 17), params=PlannerParams(ants=4, iterations=2))
    r = plan(pb, planner="gwo", seed=0)
    assert r.status in (PlanStatus.NO_PATH, PlanStatus.APPROXIMATE)
    if r.status == PlanStatus.NO_PATH:
        assert r.reason in ("no_feasible_route", "goal_unreachable") and len(r.cells) == 0
    else:
        assert pb.traversable[_nodes(pb, r)].all()


def test_maco_pheromone_sees_neither_energy_nor_obstacles_but_reports_both(problem):
    view = pheromone_view(problem)
    assert view.clearance_m.size == 0 and np.isinf(view.clearance_of(np.arange(view.n_nodes))).all()
    assert view.energy_model.size == 0 and view.cost is problem.cost  # empty: no energy, nothing allocated
    r = plan(problem, planner="maco", seed=1, params=PARAMS)
    nodes = _nodes(problem, r)
    nbr = problem.neighbour_table()
    dirs = [int(np.flatnonzero(nbr[i] == j)[0]) for i, j in zip(nodes[:-1], nodes[1:])]
    assert r.energy_j == pytest.approx(float(problem.energy_table()[nodes[:-1], dirs].astype(float).sum()), rel=1e-6)
    assert r.min_clearance_m < math.inf


def test_metaheuristics_refuse_air_problems(copter):
    from tests.plan.conftest import center, hills

    t = hills(12, seed=1)
    pb = build_problem(t, copter, center(t, 10, 1), center(t, 1, 10))
    r = plan(pb, planner="mga")
    assert r.status == PlanStatus.INVALID_INPUT and r.reason == "ground_only"


def test_unknown_planner():
    with pytest.raises(InvalidProblemError):
        plan(None, planner="pso")  # type: ignore[arg-type]


@pytest.mark.parametrize("name", ["mga", "fa", "gwo", "maco"])
def test_baselines_stop_on_the_injected_termination(problem, name):
    from gdgaco_mav.plan.termination import Termination

    r = plan(problem, planner=name, seed=2, params=PlannerParams(ants=8, iterations=50, stall_iterations=50),
             termination=Termination(max_iterations=3))
    assert 1 <= r.iterations <= 3 and len(r.history) == r.iterations
