"""Seeded random encounters on real terrain windows (the suite flies them through the daemon).

An encounter is built so that the vehicle's *first* plan meets trouble: the route is planned
without the moving obstacles, a time t* on it is drawn, and each obstacle is placed so that it
is at the route's position at t* (up to a small lateral offset) coming from a direction set by
the kind of encounter:

* ``crossing``: from the side (90° ± 20° off the route's course);
* ``head_on``: against the course (180° ± 10°);
* ``overtaking``: along the course, slower than the vehicle (it is overtaken) or faster (it
  overtakes the vehicle from behind);
* ``multi``: two or three of the above at different t*;
* ``simultaneous``: two or three of the above from different directions, all meeting the route
  within a few seconds of the same t* (several threats at once).

Every encounter is then flown three ways through the daemon's policy
(:func:`gdgaco_mav.experiments.flight.run_encounter`, above this layer):

* ``closed``: the daemon with the scenario's sensing range, re-planning and safe actions;
* ``open``: the first plan flown open loop (its collisions show the suite is hard);
* ``oracle``: the closed loop with unlimited sensing (every obstacle known from t = 0). A
  collision-free oracle run *witnesses* that a collision-free route exists; the target is no
  collision of the closed loop wherever such a witness exists.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from gdgaco_mav.config import PlannerParams, ThreatParams, VehicleProfile
from gdgaco_mav.geo.terrain import Terrain
from gdgaco_mav.plan import build_problem, plan
from gdgaco_mav.plan.waypoints import path_to_waypoints
from gdgaco_mav.sim.scenario import ReplanSettings, Scenario, ScenarioWorld
from gdgaco_mav.world.obstacles import MovingObstacle

KINDS = ("crossing", "head_on", "overtaking", "multi", "simultaneous")


def _scenario(name: str, profile: VehicleProfile, *, tick_s: float, max_time_s: float, threat: ThreatParams,
              planner: PlannerParams) -> Scenario:
    return Scenario(path=Path(f"<encounter {name}>"), name=name, vehicle=profile.name,
                    terrain_files=(), start_lat_lon=(0.0, 0.0), goal_lat_lon=(0.0, 0.0), tick_s=tick_s,
                    max_time_s=max_time_s, threat=threat, replan=ReplanSettings(min_interval_s=1.0, time_budget_s=2.0),
                    planner_params=planner)


def _course(route_p: np.ndarray, route_t: np.ndarray, t: float) -> tuple[np.ndarray, float]:
    t = float(np.clip(t, route_t[0], route_t[-1]))
    pos = np.array([np.interp(t, route_t, route_p[:, k]) for k in range(3)])
    j = int(np.clip(np.searchsorted(route_t, t, side="right"), 1, len(route_t) - 1))
    d = route_p[j] - route_p[j - 1]
    return pos, math.atan2(d[0], d[1])  # course: clockwise from north


def make_encounter(terrain: Terrain, profile: VehicleProfile, rng: np.random.Generator, *, kind: str,
                   index: int = 0, planner_params: PlannerParams | None = None,
                   threat: ThreatParams | None = None, tick_s: float = 1.0) -> ScenarioWorld | None:
    """A random encounter on ``terrain`` (a window), or None when no first plan exists there."""
    if kind not in KINDS:
        raise ValueError(f"kind: expected one of {KINDS}, got {kind!r}")
    params = planner_params or PlannerParams(ants=10, iterations=30, stall_iterations=8)
    x0, y0, x1, y1 = terrain.bounds_local
    w, h = x1 - x0, y1 - y0
    margin = 0.12
    # start and goal on opposite sides, at least 60 % of the window apart
    for _ in range(20):
        a = rng.uniform(0, 2 * math.pi)
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        r = 0.5 * min(w, h) * (1 - 2 * margin)
        jitter = rng.uniform(-0.1, 0.1, 4) * min(w, h)
        start = (cx - r * math.sin(a) + jitter[0], cy - r * math.cos(a) + jitter[1])
        goal = (cx + r * math.sin(a) + jitter[2], cy + r * math.cos(a) + jitter[3])
        pb = build_problem(terrain, profile, start, goal, params=params)
        first = plan(pb, planner="astar", seed=index)
        if first.ok:
            break
    else:
        return None
    # the route the daemon's first mission flies (waypoints of the optimal path), timed by the one model
    wr = path_to_waypoints(np.asarray(first.xyz_m), terrain=terrain, profile=profile, start_xy=start, goal_xy=goal)
    route_p, route_t = np.asarray(wr.xyz_m), np.asarray(wr.times_s)
    v_veh = profile.vehicle.cruise_speed_m_s
    air = profile.is_air
    if kind in ("multi", "simultaneous"):
        kinds = list(rng.choice(["crossing", "head_on", "overtaking"], size=int(rng.integers(2, 4)),
                                replace=kind == "multi"))
    else:
        kinds = [kind]
    obstacles = []
    t_end = float(route_t[-1])
    t_common = float(rng.uniform(0.3, 0.7) * t_end)
    for k, sub in enumerate(kinds):
        t_star = float(rng.uniform(0.25, 0.75) * t_end)
        if kind == "multi":  # spread them out along the route
            t_star = float((0.2 + 0.6 * (k + rng.uniform(0.1, 0.9)) / len(kinds)) * t_end)
        elif kind == "simultaneous":  # all at once, a few seconds apart
            t_star = t_common + float(rng.uniform(-3.0, 3.0))
        pos, course = _course(route_p, route_t, t_star)
        if air:
            speed = float(rng.uniform(4.0, 15.0))
            radius = float(rng.uniform(8.0, 20.0))
        else:
            speed = float(rng.uniform(0.5, 1.2))  # the paper's Table 6 range
            radius = float(rng.uniform(0.5, 3.0))
        if sub == "crossing":
            heading = course + rng.choice([-1, 1]) * math.radians(90 + rng.uniform(-20, 20))
        elif sub == "head_on":
            heading = course + math.pi + math.radians(rng.uniform(-10, 10))
        else:
            heading = course + math.radians(rng.uniform(-10, 10))
            speed = float(v_veh * (rng.uniform(0.3, 0.6) if rng.random() < 0.5 else rng.uniform(1.5, 2.0)))
        vx, vy = speed * math.sin(heading), speed * math.cos(heading)
        # lateral offset of the meeting point: well inside the safety radius
        safety = radius + profile.vehicle.radius_m + profile.vehicle.clearance_m
        off = rng.uniform(-0.3, 0.3) * safety
        ox, oy = pos[0] + off * math.cos(course), pos[1] - off * math.sin(course)
        height = None if air else math.inf
        oz = float(pos[2] + (rng.uniform(-3, 3) if air else 0.0))
        obstacles.append(MovingObstacle(id=f"{sub}{k}", x_m=ox - vx * t_star, y_m=oy - vy * t_star, z_m=oz,
                                        vx_m_s=vx, vy_m_s=vy, radius_m=radius, t0_s=0.0, height_m=height))
    # detection horizons: the vehicle profile's [avoidance] (closing-speed C_Id and time to CPA)
    threat = threat or ThreatParams(sensing_range_m=2000.0 if air else 400.0)
    sc = _scenario(f"{kind}-{index}", profile, tick_s=tick_s, max_time_s=3.0 * t_end + 60.0, threat=threat,
                   planner=params)
    return ScenarioWorld(scenario=sc, terrain=terrain, profile=profile, start_xy=start, goal_xy=goal,
                         static_obstacles=(), moving_obstacles=tuple(obstacles), moving_specs=())


def random_window(terrain: Terrain, rng: np.random.Generator, size: int) -> Terrain:
    """A random ``size``×``size`` window of ``terrain`` (the whole grid when smaller)."""
    ny, nx = terrain.shape
    sy, sx = min(size, ny), min(size, nx)
    r0 = int(rng.integers(0, ny - sy + 1))
    c0 = int(rng.integers(0, nx - sx + 1))
    return terrain.window(r0, r0 + sy, c0, c0 + sx)
