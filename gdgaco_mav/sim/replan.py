"""One re-plan around sensed moving obstacles, with the checks a new route must pass.

Shared by the closed loop and usable by the companion daemon (same inputs: the planning problem,
the previous result, where the vehicle is now, its current timed route, the sensed obstacles):

1. plan from the current position (then from the next waypoint of the current route, reached
   on the current route) with the sensed obstacles, warm-started from the previous pheromone;
2. join the new path to where the vehicle is (a straight leg at cruise speed);
3. adopt it only if it keeps every sensed obstacle's safety radius (exact closest approach,
   segment by segment: :func:`route_margin_m` >= 0). If no candidate does, ask again with the
   obstacles inflated by what the planner's node-only check can miss between two arrival times
   (half an edge, plus what the obstacle covers meanwhile), at half and then full margin;
4. failing that, adopt the best candidate only if it is predicted safer than the current route
   and out of contact (margin above −clearance); else keep the current route.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from gdgaco_mav.config import PlannerParams, ThreatParams
from gdgaco_mav.errors import InvalidProblemError
from gdgaco_mav.plan import PlanResult, Problem, plan
from gdgaco_mav.world.encounter import route_from
from gdgaco_mav.world.obstacles import MovingObstacle
from gdgaco_mav.plan.termination import Termination
from gdgaco_mav.world.threat import assess


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class ReplanOutcome:
    adopted: bool
    route_xyz_m: np.ndarray  #: the route to fly from ``now_s`` (the current one when not adopted)
    route_t_s: np.ndarray
    result: PlanResult | None  #: the planner result behind the adopted route (None when not adopted)
    margin_m: float  #: predicted margin of the adopted route (or of the best candidate)
    current_margin_m: float  #: predicted margin of the route it replaces
    plan_time_s: float  #: all planner calls summed
    attempts: int  #: planner calls


def route_velocity(route_p: np.ndarray, route_t: np.ndarray, t: float) -> np.ndarray:
    """Velocity (m/s) along a timed route at time ``t`` (zero before/after it)."""
    if len(route_t) < 2 or t >= route_t[-1] or t < route_t[0]:
        return np.zeros(3)
    j = int(np.clip(np.searchsorted(route_t, t, side="right"), 1, len(route_t) - 1))
    return (route_p[j] - route_p[j - 1]) / (route_t[j] - route_t[j - 1])


def route_margin_m(route_p: np.ndarray, route_t: np.ndarray, now_s: float, position_xyz: np.ndarray,
                   sensed: list[MovingObstacle], *, threat: ThreatParams, vehicle_radius_m: float,
                   clearance_m: float) -> float:
    """Least predicted (miss − safety radius) of a timed route over ``sensed`` (< 0: conflict; inf: none)."""
    vel = route_velocity(route_p, route_t, now_s)
    params = dataclasses.replace(threat, cid_threshold=math.inf, sensing_range_m=math.inf)
    margin = math.inf
    for o in sensed:
        a = assess(o, now_s, position_xyz, vel, route_p, route_t, params=params,
                   vehicle_radius_m=vehicle_radius_m, clearance_m=clearance_m)
        margin = min(margin, a.miss_m - a.safety_radius_m)
    return margin


def _inflated(obs: list[MovingObstacle], margin_m: float) -> list[MovingObstacle]:
    return [dataclasses.replace(o, radius_m=o.radius_m + margin_m) for o in obs] if margin_m > 0 else list(obs)


def replan_route(problem: Problem, previous: PlanResult | None, *, now_s: float, position_xyz: np.ndarray,
                 route_xyz_m: np.ndarray, route_t_s: np.ndarray, sensed: list[MovingObstacle],
                 planner: str, params: PlannerParams, seed: int, warm_start: bool, time_budget_s: float,
                 threat: ThreatParams, vehicle_radius_m: float, clearance_m: float,
                 termination: Termination | None = None) -> ReplanOutcome:
    """Re-plan around ``sensed`` (see the module docstring). Planner call *k* uses ``seed + k``."""
    pos = np.asarray(position_xyz, dtype=float).reshape(3)
    route_p = np.asarray(route_xyz_m, dtype=float)
    route_t = np.asarray(route_t_s, dtype=float)
    speed = problem.speed_m_s
    chk = dict(threat=threat, vehicle_radius_m=vehicle_radius_m, clearance_m=clearance_m)
    rest_p, rest_t = route_from(route_p, route_t, now_s)
    current = route_margin_m(rest_p, rest_t, now_s, pos, sensed, **chk)
    starts: list[tuple[np.ndarray, float, np.ndarray, np.ndarray]] = [(pos, now_s, pos[None, :], np.array([now_s]))]
    j = int(np.searchsorted(route_t, now_s, side="right"))
    if j < len(route_t) - 1:
        starts.append((route_p[j], float(route_t[j]), np.vstack([pos, route_p[j]]),
                       np.array([now_s, route_t[j]])))
    v_max = max((o.speed_m_s for o in sensed), default=0.0)
    res_m = problem.terrain.resolution_m
    spent, attempts = 0.0, 0
    best: tuple[float, PlanResult, np.ndarray, np.ndarray] | None = None
    for frac in (0.0, 0.5, 1.0):
        for sp, st, head_p, head_t in starts:
            if termination is not None and termination.cancelled:
                break
            margin = frac * 0.5 * res_m * math.sqrt(2.0) * (1.0 + v_max / speed)
            try:
                pb = problem.with_start((float(sp[0]), float(sp[1])), start_time_s=st,
                                        moving_obstacles=_inflated(sensed, margin))
            except InvalidProblemError:
                continue
            r = plan(pb, planner=planner, params=params, seed=seed + attempts, time_budget_s=time_budget_s,
                     warm_start=previous if (warm_start and planner == "gdgaco") else None,
                     termination=termination)
            attempts += 1
            spent += r.plan_time_s
            if not r.ok:
                continue
            rp = np.asarray(r.xyz_m, dtype=float)
            rt = np.asarray(r.times_s, dtype=float)
            lead = float(np.linalg.norm(rp[0] - head_p[-1])) / speed
            if lead > 0:
                new_p = np.vstack([head_p, rp])
                new_t = np.concatenate([head_t, rt - rt[0] + head_t[-1] + lead])
            else:
                new_p = np.vstack([head_p[:-1], rp])
                new_t = np.concatenate([head_t[:-1], rt - rt[0] + head_t[-1]])
            keep = np.concatenate([[True], np.diff(new_t) > 1e-9])
            new_p, new_t = new_p[keep], new_t[keep]
            m = route_margin_m(new_p, new_t, now_s, pos, sensed, **chk)
            if m >= 0.0:
                return ReplanOutcome(adopted=True, route_xyz_m=new_p, route_t_s=new_t, result=r, margin_m=m,
                                     current_margin_m=current, plan_time_s=spent, attempts=attempts)
            if best is None or m > best[0]:
                best = (m, r, new_p, new_t)
    # margin = miss − (radii + clearance): contact below −clearance
    if best is not None and best[0] > current and best[0] > -clearance_m:
        m, r, new_p, new_t = best
        return ReplanOutcome(adopted=True, route_xyz_m=new_p, route_t_s=new_t, result=r, margin_m=m,
                             current_margin_m=current, plan_time_s=spent, attempts=attempts)
    return ReplanOutcome(adopted=False, route_xyz_m=route_p, route_t_s=route_t, result=None,
                         margin_m=best[0] if best else -math.inf, current_margin_m=current, plan_time_s=spent,
                         attempts=attempts)
