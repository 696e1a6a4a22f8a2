"""MACO, the authors' earlier gain-based ACO (Sangeetha et al. 2019), as the paper describes it.

It is GDGACO's paper rule (``mode = "paper"``: η = 1/d_ij, progress by the straight-line
distances of eq. 11, eq. 25 deposit, gain of eq. 18–21) *without the energy and obstacle terms*
in the pheromone: the deposit's energy and clearance terms are constants and the gain's
progress has no obstacle penalty. The ants still pick the best path by the same objective (the
problem's edge costs), and the returned metrics (length, energy, clearance) are those of the real
problem, so MACO is scored exactly like every other planner.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from gdgaco_mav.config import PlannerParams
from gdgaco_mav.plan.gdgaco import plan_gdgaco
from gdgaco_mav.plan.problem import Problem
from gdgaco_mav.plan.result import PlanResult, path_result
from gdgaco_mav.plan.termination import Termination


def pheromone_view(problem: Problem) -> Problem:
    """The problem as MACO's pheromone update sees it: no clearance and no energy (the same graph,
    costs and cost-to-go cache otherwise; empty clearance and energy model are the kernels' "none",
    so the view allocates nothing per node)."""
    return dataclasses.replace(problem, clearance_m=np.zeros(0), energy_model=np.zeros(0), _cache=problem._cache)


def plan_maco(problem: Problem, *, params: PlannerParams, seed: int, warm_start: PlanResult | None,
              t_start: float, termination: Termination) -> PlanResult:
    view = pheromone_view(problem)
    p = dataclasses.replace(params, mode="paper", gain=True)
    res = plan_gdgaco(view, params=p, seed=seed, warm_start=warm_start, t_start=t_start, termination=termination)
    if not res.ok:
        return dataclasses.replace(res, planner="maco")
    cells = np.asarray(res.cells, dtype=np.int64)
    nx = problem.terrain.shape[1]
    nodes = (cells[:, 0] * nx + cells[:, 1]) * problem.n_layers + (cells[:, 2] if cells.shape[1] > 2 else 0)
    return path_result(problem, nodes, status=res.status, planner="maco", seed=seed, plan_time_s=res.plan_time_s,
                       iterations=res.iterations, history=res.history, pheromone=res.pheromone)
