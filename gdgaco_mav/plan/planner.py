"""``plan()``: the one entry point, checking the request before running a planner."""

from __future__ import annotations

import time
from typing import Literal

from gdgaco_mav.config import PlannerParams
from gdgaco_mav.errors import InvalidProblemError
from gdgaco_mav.plan.astar import plan_astar
from gdgaco_mav.plan.gdgaco import plan_gdgaco
from gdgaco_mav.plan.maco import plan_maco
from gdgaco_mav.plan.metaheuristics import METAHEURISTICS, plan_metaheuristic
from gdgaco_mav.plan.problem import Problem
from gdgaco_mav.plan.result import PlanResult, PlanStatus, empty_result
from gdgaco_mav.plan.termination import Termination

PLANNERS = ("gdgaco", "astar", "maco") + METAHEURISTICS  #: the paper's baselines: docs/experiments.md


def plan(problem: Problem, *, planner: Literal["gdgaco", "astar", "maco", "mga", "fa", "gwo"] = "gdgaco",
         params: PlannerParams | None = None,
         seed: int = 0, warm_start: PlanResult | None = None, time_budget_s: float | None = None,
         termination: Termination | None = None) -> PlanResult:
    """Plan a path on ``problem``; always terminates and returns a :class:`PlanResult`.

    ``params`` overrides the problem's colony parameters (ants, iterations, mode, ...; the edge
    costs — ``g1``, ``g2``, ``energy_weight`` — were fixed by :func:`build_problem`),
    ``time_budget_s`` their ``time_budget_s`` (measured on the wall clock by a
    :class:`~gdgaco_mav.plan.termination.Termination`); ``termination`` replaces that condition
    (cancellable; without a clock the run depends on the seed only, as the simulation needs);
    ``warm_start`` seeds GDGACO's pheromone with an earlier result's (same graph). Same seed and
    same problem give the same path.
    """
    t_start = time.perf_counter()
    if planner not in PLANNERS:
        raise InvalidProblemError(f"planner: expected one of {', '.join(PLANNERS)}, got {planner!r}")
    params = params if params is not None else problem.params
    if params.ants < 1 or params.iterations < 1:
        raise InvalidProblemError(f"params: ants and iterations must be >= 1, got ants={params.ants}, "
                                  f"iterations={params.iterations}")
    budget = params.time_budget_s if time_budget_s is None else float(time_budget_s)
    if not budget > 0:
        raise InvalidProblemError(f"time_budget_s: must be > 0, got {time_budget_s!r}")
    seed = int(seed)

    def fail(status: PlanStatus, reason: str) -> PlanResult:
        return empty_result(status=status, reason=reason, planner=planner, seed=seed, problem=problem,
                            plan_time_s=time.perf_counter() - t_start)

    if problem.start == problem.goal:
        return fail(PlanStatus.INVALID_INPUT, "start_equals_goal")
    if not problem.traversable[problem.start]:
        return fail(PlanStatus.NO_PATH, "start_not_traversable")
    if not problem.traversable[problem.goal]:
        return fail(PlanStatus.NO_PATH, "goal_not_traversable")
    if planner == "astar":
        return plan_astar(problem, seed=seed, t_start=t_start)
    if termination is None:
        termination = Termination(budget_s=budget, clock=time.perf_counter)
    if planner == "maco":
        return plan_maco(problem, params=params, seed=seed, warm_start=warm_start, t_start=t_start,
                         termination=termination.restart())
    if planner in METAHEURISTICS:
        return plan_metaheuristic(problem, algorithm=planner, params=params, seed=seed, t_start=t_start,
                                  termination=termination.restart())
    return plan_gdgaco(problem, params=params, seed=seed, warm_start=warm_start, t_start=t_start,
                       termination=termination.restart())
