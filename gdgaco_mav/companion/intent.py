"""The operator's intent: a goal, or the mission the operator uploaded from a ground station.

``--goal-from-mission``: the mission read from the vehicle (QGroundControl or Mission Planner put
it there) is taken as the intent: its positional route items in order are via points and the
last one is the goal (:func:`intent_from_items`). :class:`ViaPlanner` then plans the terrain-,
traffic- and energy-aware route through them, leg by leg, with one
:class:`~gdgaco_mav.companion.planning.RoutePlanner` per leg (each leg's problem ends at its via
point), and offers the daemon one mission for the whole route. A re-plan re-plans the leg being
flown (warm-started, from the vehicle's position to the next via point not yet passed) and keeps
the later legs as planned, so no via point is dropped by a re-plan. Via points are kept as turn
points (no line-of-sight shortcut across them); the route passes through each at the planner's
cell resolution.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from gdgaco_mav.errors import MissionError
from gdgaco_mav.mission.items import MissionItem, e7_to_deg

log = logging.getLogger(__name__)

#: MAV_CMD navigation commands that carry a position to fly to
_POSITIONAL = {16: "WAYPOINT", 17: "LOITER_UNLIM", 18: "LOITER_TURNS", 19: "LOITER_TIME", 21: "LAND",
               31: "LOITER_TO_ALT", 82: "SPLINE_WAYPOINT"}
#: frames with latitude/longitude in x/y (global, relative, terrain; their *_INT variants)
_GLOBAL_FRAMES = {0, 3, 5, 6, 10, 11}


@dataclass(frozen=True, slots=True, kw_only=True)
class Intent:
    goal_latlon: tuple[float, float]
    via_latlon: tuple[tuple[float, float], ...] = ()
    source: str = "goal"  #: "goal" (--goal) or "mission" (read from the vehicle)
    mission_items: int = 0


def intent_from_items(items: Sequence[MissionItem], *, autopilot: str = "ardupilot") -> Intent:
    """Via points and goal of a mission read from the vehicle (MissionError when it has no route)."""
    route = items[1:] if autopilot == "ardupilot" and items else items  # ArduPilot: seq 0 is home
    pts: list[tuple[float, float]] = []
    for it in route:
        if it.command not in _POSITIONAL or it.frame not in _GLOBAL_FRAMES:
            continue
        if it.x == 0 and it.y == 0:
            continue  # "here" (e.g. LAND at the current position): no position of its own
        p = (e7_to_deg(it.x), e7_to_deg(it.y))
        if pts and math.dist(p, pts[-1]) < 1e-7:
            continue
        pts.append(p)
    if not pts:
        raise MissionError(f"--goal-from-mission: the mission on the vehicle ({len(items)} items) has no "
                           "waypoint with a position: upload one from the ground station first")
    return Intent(goal_latlon=pts[-1], via_latlon=tuple(pts[:-1]), source="mission", mission_items=len(items))


class ViaPlanner:
    """The daemon's planner through via points: one :class:`RoutePlanner` per leg.

    ``make_leg(goal_latlon)`` builds the planner of one leg (all with the same terrain, profile,
    home, settings); ``frame`` converts the via points to the local frame; a via point counts as
    passed when the vehicle came within ``pass_radius_m`` of it."""

    def __init__(self, intent: Intent, make_leg: Callable[[tuple[float, float]], object], *, frame,
                 pass_radius_m: float) -> None:
        self.intent = intent
        targets = list(intent.via_latlon) + [intent.goal_latlon]
        self.legs = [make_leg(t) for t in targets]
        self.targets_xy = []
        for lat, lon in targets:
            x, y, _ = frame.to_local(lat, lon, 0.0)
            self.targets_xy.append((float(x), float(y)))
        self.pass_radius_m = pass_radius_m
        self.paths: list[np.ndarray | None] = [None] * len(self.legs)
        self.passed = 0  #: via points passed so far
        self.result = None  #: the last leg result (PlanResult), for the plan event

    @property
    def goal_xy(self) -> tuple[float, float]:
        return self.targets_xy[-1]

    @property
    def last(self):
        return self.legs[-1]

    def __getattr__(self, name: str):  # profile, terrain, frame ... as the last leg's planner has them
        return getattr(self.__dict__["legs"][-1], name)

    def _update_passed(self, pos: np.ndarray) -> None:
        while self.passed < len(self.legs) - 1:
            tx, ty = self.targets_xy[self.passed]
            if math.hypot(pos[0] - tx, pos[1] - ty) > self.pass_radius_m:
                break
            log.info("via point %d passed", self.passed + 1)
            self.passed += 1

    def _join(self, now_s: float, pos: np.ndarray, first: int, tracks):
        parts = [self.paths[first]]
        parts += [self.paths[k][1:] for k in range(first + 1, len(self.legs))]  # type: ignore[index]
        path = np.concatenate(parts, axis=0)
        return self.last.candidate(now_s, pos, path, tracks, shortcut=False)

    def initial(self, now_s: float, position_xyz: np.ndarray, tracks, **kw):
        pos = np.asarray(position_xyz, dtype=float)
        self._update_passed(pos)
        start = pos
        t = now_s
        total_len, total_energy, plan_time = 0.0, 0.0, 0.0
        for k in range(self.passed, len(self.legs)):
            leg = self.legs[k]
            c = leg.initial(t, start, tracks, **kw)
            if c is None or leg.result is None:
                log.warning("leg %d (to %s) has no path", k + 1, "the goal" if k == len(self.legs) - 1 else
                            f"via point {k + 1}")
                return None
            path = np.asarray(leg.result.xyz_m, dtype=float)
            self.paths[k] = path
            start = path[-1]
            t = float(leg.result.times_s[-1]) if getattr(leg.result, "times_s", None) is not None else t
            total_len += float(leg.result.length_m)
            total_energy += float(leg.result.energy_j)
            plan_time += float(leg.result.plan_time_s)
        self.result = _Summary(self.legs[-1].result, total_len, total_energy, plan_time)
        return self._join(now_s, pos, self.passed, tracks)

    def replan(self, now_s: float, position_xyz: np.ndarray, remaining_xyz_m: np.ndarray,
               remaining_t_s: np.ndarray, tracks, **kw):
        pos = np.asarray(position_xyz, dtype=float)
        self._update_passed(pos)
        k = self.passed
        leg = self.legs[k]
        if self.paths[k] is None:
            c = self.initial(now_s, pos, tracks, **kw)
            return [] if c is None else [c]
        # the leg's own remaining route: the remaining route up to its via point
        tx, ty = self.targets_xy[k]
        d = np.hypot(remaining_xyz_m[:, 0] - tx, remaining_xyz_m[:, 1] - ty)
        cut = int(np.argmin(d)) + 1 if k < len(self.legs) - 1 else len(remaining_xyz_m)
        cut = max(cut, 2)
        got = leg.replan(now_s, pos, remaining_xyz_m[:cut], remaining_t_s[:cut], tracks, **kw)
        if not got or leg.result is None:
            return []
        self.paths[k] = np.asarray(leg.result.xyz_m, dtype=float)
        self.result = leg.result
        c = self._join(now_s, pos, k, tracks)
        return [] if c is None else [c]


@dataclass(frozen=True, slots=True)
class _Summary:
    """A PlanResult-like summary of all legs, for the plan event."""

    last: object
    length_m: float
    energy_j: float
    plan_time_s: float

    @property
    def status(self):
        return getattr(self.last, "status", None)

    @property
    def ok(self) -> bool:
        return bool(getattr(self.last, "ok", True))
