"""plan layer: the planning problem, GDGACO, the A* reference planner, results.

``build_problem`` → :class:`Problem`; ``plan(problem, planner="gdgaco"|"astar")`` →
:class:`PlanResult` with a :class:`PlanStatus`.
"""

from gdgaco_mav.plan.planner import PLANNERS, plan
from gdgaco_mav.plan.problem import Problem, build_problem
from gdgaco_mav.plan.result import PlanResult, PlanStatus, count_turns, path_cost

__all__ = ["PLANNERS", "PlanResult", "PlanStatus", "Problem", "build_problem", "count_turns", "path_cost", "plan"]
