"""The daemon's planner: terrain → plan → waypoints → mission, for the first plan and each re-plan.

The same pipeline as ``gdgaco-mav plan`` (:mod:`gdgaco_mav.commands.plan`): the planning problem
from the vehicle's position to the goal, GDGACO, :func:`~gdgaco_mav.plan.waypoints.path_to_waypoints`
(merged, shortcut, re-checked against terrain and obstacles, copter altitudes), then
:func:`~gdgaco_mav.mission.build.build_mission`. Re-plans go through
:func:`gdgaco_mav.sim.replan.replan_route` (from the current position, warm-started from the
previous pheromone, adopted only if it passes its own conflict check). Pure computation.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Sequence

import numpy as np

from gdgaco_mav.companion.daemon import Candidate
from gdgaco_mav.companion.footprint import cap_mmap_threshold, skip_numba_blas_probe, trim_heap
from gdgaco_mav.companion.worker import LazyCandidates
from gdgaco_mav.config import PlannerParams, ThreatParams, VehicleProfile
from gdgaco_mav.geo.terrain import Terrain
from gdgaco_mav.mission.build import altitude_in_frame, build_mission, wire_alt_m
from gdgaco_mav.mission.items import MAV_CMD_NAV_WAYPOINT
from gdgaco_mav.plan import PlanResult, Problem, build_problem, plan
from gdgaco_mav.plan.termination import Termination
from gdgaco_mav.plan.waypoints import path_to_waypoints
from gdgaco_mav.sim.replan import replan_route
from gdgaco_mav.world.obstacles import MovingObstacle

log = logging.getLogger(__name__)


class RoutePlanner:
    """Plans on one terrain to one goal; keeps the problem and the last result (its pheromone)."""

    def __init__(self, terrain: Terrain, profile: VehicleProfile, *, goal_latlon: tuple[float, float],
                 home: tuple[float, float, float], params: PlannerParams, replan_params: PlannerParams | None = None,
                 threat: ThreatParams, static_obstacles: Sequence = (), autopilot: str = "ardupilot",
                 alt_frame: str = "relative", seed: int = 0, time_budget_s: float | None = None,
                 replan_time_budget_s: float = 1.0, planner: str = "gdgaco") -> None:
        skip_numba_blas_probe()  # before the first kernel: numba without scipy.linalg (companion/footprint.py)
        self.planner_name = planner
        self.terrain = terrain
        self.profile = profile
        self.frame = terrain.frame
        self.goal_latlon = goal_latlon
        gx, gy, _ = self.frame.to_local(goal_latlon[0], goal_latlon[1], 0.0)
        self.goal_xy = (float(gx), float(gy))
        self.home = home  #: (lat_deg, lon_deg, alt_amsl_m)
        self.params = params
        self.replan_params = replan_params or params
        self.threat = threat
        self.static = tuple(o for o in static_obstacles if not isinstance(o, MovingObstacle))
        self.autopilot = autopilot
        self.alt_frame = alt_frame
        self.seed = seed
        self.time_budget_s = time_budget_s
        self.replan_time_budget_s = replan_time_budget_s
        self.problem: Problem | None = None
        self.result: PlanResult | None = None
        self.calls = 0
        self.plan_times: list[float] = []  #: planner time of each initial plan / re-plan (measured)
        self.last_reason = ""  #: why the last plan failed

    def initial(self, now_s: float, position_xyz: np.ndarray, tracks: Sequence[MovingObstacle], *,
                termination: Termination | None = None) -> Candidate | None:
        start_xy = (float(position_xyz[0]), float(position_xyz[1]))
        cap_mmap_threshold()  # freed arrays leave the process (companion/footprint.py: -12 MB peak on a full tile)
        self.problem = build_problem(self.terrain, self.profile, start_xy, self.goal_xy,
                                     obstacles=self.static + tuple(tracks), start_time_s=now_s, params=self.params)
        trim_heap()  # the build's freed temporaries back to the OS before the colony allocates (companion/footprint.py)
        res = plan(self.problem, planner=self.planner_name, params=self.params, seed=self.seed,
                   time_budget_s=self.time_budget_s, termination=termination)
        self.calls += 1
        self.plan_times.append(float(res.plan_time_s))
        if not res.ok:
            self.last_reason = res.reason or res.status.name.lower()
            log.warning("initial plan failed: %s (%s)", res.reason, res.status.value)
            return None
        self.result = res
        log.info("initial plan: %.0f m, %.2f s planning", res.length_m, res.plan_time_s)
        return self.candidate(now_s, position_xyz, np.asarray(res.xyz_m, dtype=float), tracks)

    def replan(self, now_s: float, position_xyz: np.ndarray, remaining_xyz_m: np.ndarray, remaining_t_s: np.ndarray,
               tracks: Sequence[MovingObstacle], *, termination: Termination | None = None) -> Sequence[Candidate]:
        """Candidates for the adopted re-plan, best first: its waypoints shortcut, then every turn
        point kept (closer to the path the conflict check passed). Empty when none was adopted.
        A :class:`~gdgaco_mav.companion.worker.LazyCandidates`: each is built when first reached
        (the keep-every-turn fallback only when the shortcut one is rejected)."""
        if self.problem is None:
            c = self.initial(now_s, position_xyz, tracks, termination=termination)
            return [] if c is None else [c]
        veh = self.profile.vehicle
        out = replan_route(self.problem, self.result, now_s=now_s, position_xyz=position_xyz,
                           route_xyz_m=remaining_xyz_m, route_t_s=remaining_t_s, sensed=list(tracks),
                           planner=self.planner_name, params=self.replan_params, seed=self.seed + 1 + self.calls,
                           warm_start=True, time_budget_s=self.replan_time_budget_s, threat=self.threat,
                           vehicle_radius_m=veh.radius_m, clearance_m=veh.clearance_m, termination=termination)
        self.calls += out.attempts
        self.plan_times.append(float(out.plan_time_s))
        if not out.adopted:
            log.info("re-plan not adopted (best margin %.1f m, current %.1f m, %.3f s)", out.margin_m,
                     out.current_margin_m, out.plan_time_s)
            return []
        self.result = out.result
        log.info("re-plan: margin %.1f m (was %.1f m), %.3f s planning", out.margin_m, out.current_margin_m,
                 out.plan_time_s)
        route = out.route_xyz_m
        return LazyCandidates(  # the fallback is built only if the daemon rejects the first
            functools.partial(self.candidate, now_s, position_xyz, route, tracks, shortcut=s) for s in (True, False))

    def candidate(self, now_s: float, position_xyz: np.ndarray, path_xyz_m: np.ndarray,
                  tracks: Sequence[MovingObstacle], *, shortcut: bool = True) -> Candidate | None:
        """Waypoints and mission for a path from the vehicle's position (its first point) to the goal."""
        pos = np.asarray(position_xyz, dtype=float)
        path = np.asarray(path_xyz_m, dtype=float).copy()
        path[0] = pos
        route = path_to_waypoints(path, terrain=self.terrain, profile=self.profile,
                                  obstacles=self.static + tuple(tracks), start_time_s=now_s,
                                  start_xy=(float(pos[0]), float(pos[1])), goal_xy=self.goal_xy,
                                  shortcut=shortcut)
        if route.n_waypoints < 2:
            return None
        home_lat, home_lon, home_alt = self.home
        home_alt = wire_alt_m(home_alt)
        lat, lon, _ = self.frame.to_geodetic(route.xyz_m[:, 0], route.xyz_m[:, 1], route.xyz_m[:, 2])
        alts = altitude_in_frame(route.xyz_m[:, 2], frame=self.alt_frame, home_alt_amsl_m=home_alt,
                                 ground_amsl_m=route.ground_m)
        lat, lon = list(map(float, lat)), list(map(float, lon))
        lat[-1], lon[-1] = self.goal_latlon
        waypoints = [(a, b, float(c)) for a, b, c in zip(lat, lon, alts)]
        mission = build_mission(waypoints, profile=self.profile, autopilot=self.autopilot, alt_frame=self.alt_frame,
                                home_lat_deg=home_lat, home_lon_deg=home_lon, home_alt_amsl_m=home_alt)
        seqs = tuple(it.seq for it in mission.route_items if it.command == MAV_CMD_NAV_WAYPOINT)
        if len(seqs) != route.n_waypoints - 1:
            raise AssertionError(f"{len(seqs)} waypoint items for {route.n_waypoints - 1} route points")
        return Candidate(mission=mission, route_xyz_m=np.asarray(route.xyz_m, dtype=float),
                         route_t_s=np.asarray(route.times_s, dtype=float),
                         route_seqs=seqs,
                         clearance_ok=bool(route.safe), problems=tuple(route.problems), planned_from_t_s=now_s,
                         speed_m_s=float(self.profile.vehicle.cruise_speed_m_s))
