"""The reference planner: A* on the same graph and objective as GDGACO (the exact optimum)."""

from __future__ import annotations

import math
import time

import numpy as np

from gdgaco_mav.plan import _graph_kernels as gk
from gdgaco_mav.plan.problem import Problem
from gdgaco_mav.plan.result import PlanResult, PlanStatus, empty_result, path_result


def heuristic_scale(problem: Problem) -> float:
    """Least objective per metre of planar progress over all edges: ``h = scale × planar
    distance`` is then an admissible, consistent A* heuristic. Cached on the problem."""
    key = ("h_scale",)
    scale = problem._cache.get(key)
    if scale is None:
        scale = math.inf
        res = problem.terrain.resolution_m
        for d, (dr, dc, _dl) in enumerate(problem.dirs.tolist()):
            planar = res * math.hypot(dr, dc)
            if planar <= 0:
                continue
            col = problem.cost[:, d]
            finite = col[np.isfinite(col)]
            if finite.size:
                scale = min(scale, float(finite.min()) / planar)
        scale = 0.0 if not math.isfinite(scale) else scale * (1.0 - 1e-12)
        problem._cache[key] = scale
    return scale


def plan_astar(problem: Problem, *, seed: int, t_start: float) -> PlanResult:
    """Optimal path by A*; moving obstacles rejected at the arrival time of the relaxed path."""
    t = problem.terrain
    parent, g, expanded, rejected = gk.astar(
        problem.cost, problem.offsets, problem.planar_m, problem.start, problem.goal, heuristic_scale(problem),
        t.shape[1], problem.n_layers, t.x_min_m, t.y_max_m, t.resolution_m, problem.node_z_m,
        problem.moving, problem.separation_m, problem.speed_m_s, problem.start_time_s)
    elapsed = time.perf_counter() - t_start
    if not math.isfinite(g[problem.goal]):
        return empty_result(status=PlanStatus.NO_PATH, reason="goal_unreachable", planner="astar", seed=seed,
                            problem=problem, plan_time_s=elapsed, iterations=int(expanded))
    nodes = gk.trace_path(parent, problem.start, problem.goal)
    status = PlanStatus.EXACT if rejected == 0 else PlanStatus.APPROXIMATE
    return path_result(problem, nodes, status=status, planner="astar", seed=seed, plan_time_s=elapsed,
                       iterations=int(expanded), history=((float(g[problem.goal]), elapsed),))
