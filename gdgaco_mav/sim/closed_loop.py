"""The closed loop: plan → move → sense → assess → re-plan, in simulated time.

A kinematic vehicle follows the planned route at the profile's cruise speed (the planner's
arrival times), the moving obstacles move at constant velocity (their speeds set by the
scenario's speed mode), and every ``tick_s``:

1. the vehicle advances along its route; separations to every obstacle are sampled on the way
   (``substeps`` points per tick) and a collision is counted when one drops below zero (surface
   to surface, i.e. centre distance below the sum of the radii);
2. the moving obstacles within ``sensing_range_m`` are sensed (position and velocity, then the
   constant-velocity prediction) — their true state, or with ``sensing="adsb"`` quantised
   ADS-B reports of them through a :class:`~gdgaco_mav.world.traffic.TrafficTable`;
3. each sensed obstacle is assessed against the remaining route
   (:func:`gdgaco_mav.world.threat.assess`); when one is a current threat (``act``) and
   re-planning is on and ``min_interval_s`` has passed, :func:`gdgaco_mav.sim.replan.replan_route`
   re-plans from the current position, warm-started from the previous result's pheromone; the
   new route is adopted only if it passes its own conflict check (or, failing every candidate,
   is predicted safer than the current route and out of contact), else the failure is counted.

No wall clock drives anything: simulated time advances by ``tick_s``; planning time is measured
(``plan_time_s`` of the planner) and reported, not simulated.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass, field

import numpy as np

from gdgaco_mav.energy.models import ground_edge_energy_j, multirotor_edge_energy_j
from gdgaco_mav.plan import PlanResult, Problem, build_problem, plan
from gdgaco_mav.sim.adsb_feed import adsb_report, icao_for
from gdgaco_mav.sim.replan import replan_route, route_velocity
from gdgaco_mav.sim.scenario import ScenarioWorld
from gdgaco_mav.world.encounter import route_from
from gdgaco_mav.world.obstacles import MovingObstacle
from gdgaco_mav.world.threat import Assessment, ThreatLevel, ThreatMonitor, assess
from gdgaco_mav.world.traffic import TrafficTable

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True, kw_only=True)
class RunMetrics:
    """What one closed-loop run measured (``simulate --json`` prints these)."""

    run: int
    seed: int
    planner: str
    replanning: bool
    status: str  #: "reached_goal", "timeout" or "no_initial_path: <reason>"
    reached_goal: bool
    executed_length_m: float
    energy_j: float
    min_separation_m: float  #: surface to surface, least over every obstacle and time
    min_separation_by_obstacle_m: dict[str, float]
    collisions: int  #: separation dropping below zero (one per obstacle and contact)
    replans: int  #: re-plans adopted
    failed_replans: int  #: re-plans attempted whose route was not adopted
    threats: int  #: ticks at which some obstacle was a current threat (act)
    logged_threats: int  #: LOW levels raised (C_Id below threshold, route clear): logged only
    planning_time_s: float  #: total, initial plan included
    initial_plan_time_s: float
    replan_time_s: tuple[float, ...]  #: per attempted re-plan (all planner calls of it summed)
    mission_time_s: float  #: simulated time at the goal (or when the run stopped)

    def to_json(self) -> dict:
        d = dataclasses.asdict(self)
        d["replan_time_s"] = list(self.replan_time_s)
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


@dataclass(slots=True)
class RunTrace:
    """What a plot needs: the flown track, the routes, the re-plans and the obstacles' tracks."""

    times_s: list[float] = field(default_factory=list)
    xyz_m: list[np.ndarray] = field(default_factory=list)
    routes: list[np.ndarray] = field(default_factory=list)  #: each adopted route (N, 3)
    replan_xyz_m: list[np.ndarray] = field(default_factory=list)
    obstacle_xy_m: dict[str, list[tuple[float, float]]] = field(default_factory=dict)


@dataclass(frozen=True, slots=True, kw_only=True)
class RunResult:
    metrics: RunMetrics
    trace: RunTrace


# --- helpers ------------------------------------------------------------------------------
def _route_position(route_p: np.ndarray, route_t: np.ndarray, t: np.ndarray) -> np.ndarray:
    t = np.clip(np.asarray(t, dtype=float), route_t[0], route_t[-1])
    return np.stack([np.interp(t, route_t, route_p[:, k]) for k in range(3)], axis=-1)


def _piece_energy_j(world: ScenarioWorld, p: np.ndarray) -> float:
    """Energy of flying/driving the polyline ``p`` at cruise speed (the profile's power model)."""
    if len(p) < 2:
        return 0.0
    d = np.diff(p, axis=0)
    h = np.hypot(d[:, 0], d[:, 1])
    dz = d[:, 2]
    keep = (h > 0) | (dz != 0)
    h, dz = h[keep], dz[keep]
    if len(h) == 0:
        return 0.0
    veh = world.profile.vehicle
    if world.profile.is_air:
        air = world.profile.air
        e = multirotor_edge_energy_j(h, dz, speed_m_s=veh.cruise_speed_m_s, climb_rate_m_s=air.climb_rate_m_s,
                                     descent_rate_m_s=air.descent_rate_m_s, mass_kg=veh.mass_kg,
                                     params=world.profile.multirotor_energy)
    else:
        e = ground_edge_energy_j(np.hypot(h, dz), np.arctan2(dz, np.maximum(h, 1e-12)), speed_m_s=veh.cruise_speed_m_s,
                                 mass_kg=veh.mass_kg, params=world.profile.ground_energy)
    return float(np.sum(e))


class _Loop:
    """State of one run (kept in one object so the steps stay small functions)."""

    def __init__(self, world: ScenarioWorld, *, planner: str, seed: int, run: int, replanning: bool,
                 substeps: int, sensing: str = "truth") -> None:
        if sensing not in ("truth", "adsb"):
            raise ValueError(f"sensing: expected 'truth' or 'adsb', got {sensing!r}")
        self.world = world
        self.sensing = sensing
        self.table = TrafficTable(world.terrain.frame, params=world.scenario.threat) if sensing == "adsb" else None
        specs = {s.id: s for s in world.moving_specs}
        self.icao = {o.id: icao_for(i, specs[o.id].icao_address if o.id in specs else None)
                     for i, o in enumerate(world.moving_obstacles)}
        self.radius_by_key = {f"adsb:{self.icao[o.id]:06X}": o.radius_m for o in world.moving_obstacles}
        self.sc = world.scenario
        self.planner = planner
        self.seed = seed
        self.run = run
        self.replanning = replanning
        self.substeps = max(1, substeps)
        veh = world.profile.vehicle
        self.vehicle_radius_m = veh.radius_m
        self.clearance_m = veh.clearance_m
        self.speed_m_s = veh.cruise_speed_m_s
        self.params = self.sc.planner_params
        rp = self.sc.replan
        self.replan_params = rp.planner_params(self.params)
        self.monitor = ThreatMonitor(self.sc.threat)
        self.trace = RunTrace()
        self.min_sep = {o.id: math.inf for o in world.obstacles}
        self.in_contact = {o.id: False for o in world.obstacles}
        self.collisions = 0
        self.replans = 0
        self.failed = 0
        self.threat_ticks = 0
        self.logged = 0
        self.replan_times: list[float] = []
        self.last_replan_s = -math.inf
        self.length_m = 0.0
        self.energy_j = 0.0
        self.problem: Problem | None = None
        self.result: PlanResult | None = None
        self.route_p = np.zeros((0, 3))
        self.route_t = np.zeros(0)
        self.n_plans = 0

    # sensing -----------------------------------------------------------------------------
    def sensed(self, t: float, pos: np.ndarray) -> list[MovingObstacle]:
        """The moving obstacles within sensing range: their true state, or (``sensing="adsb"``)
        the traffic table's tracks built from quantised ADS-B reports of them."""
        rng = self.sc.threat.sensing_range_m
        out = []
        for o in self.world.moving_obstacles:
            d = float(o.signed_distance_at(t, pos[0], pos[1], pos[2])) - self.vehicle_radius_m
            if d <= rng:
                out.append(o)
        if self.table is None:
            return out
        frame = self.world.terrain.frame
        for o in out:
            self.table.ingest(adsb_report(o, t, frame, icao_address=self.icao[o.id]), t)
        return [tr.to_obstacle(self.radius_by_key.get(tr.key, self.sc.threat.traffic_radius_m))
                for tr in self.table.tracks(t)]

    # planning ----------------------------------------------------------------------------
    def initial_plan(self) -> PlanResult:
        w = self.world
        start_xyz = np.array([w.start_xy[0], w.start_xy[1], float(w.terrain.height_at(*w.start_xy))])
        sensed = self.sensed(0.0, start_xyz)
        self.problem = build_problem(w.terrain, w.profile, w.start_xy, w.goal_xy,
                                     obstacles=tuple(w.static_obstacles) + tuple(sensed), start_time_s=0.0,
                                     params=self.params)
        res = plan(self.problem, planner=self.planner, params=self.params, seed=self.seed)
        self.n_plans += 1
        if res.ok:
            self.result = res
            self.route_p = np.asarray(res.xyz_m, dtype=float)
            self.route_t = np.asarray(res.times_s, dtype=float)
            self.trace.routes.append(self.route_p.copy())
        return res

    def replan(self, t: float, pos: np.ndarray, sensed: list[MovingObstacle]) -> bool:
        """Try to replace the route (:func:`gdgaco_mav.sim.replan.replan_route`); True when adopted."""
        assert self.problem is not None
        out = replan_route(self.problem, self.result, now_s=t, position_xyz=pos, route_xyz_m=self.route_p,
                           route_t_s=self.route_t, sensed=sensed, planner=self.planner, params=self.replan_params,
                           seed=self.seed + 1 + self.n_plans, warm_start=self.sc.replan.warm_start,
                           time_budget_s=self.sc.replan.time_budget_s, threat=self.sc.threat,
                           vehicle_radius_m=self.vehicle_radius_m, clearance_m=self.clearance_m)
        self.n_plans += out.attempts
        self.replan_times.append(out.plan_time_s)
        self.last_replan_s = t
        if out.adopted:
            self.result = out.result
            self.route_p, self.route_t = out.route_xyz_m, out.route_t_s
            self.replans += 1
            self.trace.routes.append(self.route_p.copy())
            self.trace.replan_xyz_m.append(pos.copy())
            log.info("t=%.1f s: re-planned around %s (margin %.1f m, %.3f s planning)", t,
                     ", ".join(o.id for o in sensed), out.margin_m, out.plan_time_s)
        else:
            self.failed += 1
            log.info("t=%.1f s: re-plan failed (best margin %.1f m), keeping the route", t, out.margin_m)
        return out.adopted

    # moving and measuring -----------------------------------------------------------------
    def advance(self, t0: float, t1: float) -> np.ndarray:
        """Move along the route from t0 to t1; account length, energy, separations."""
        inner = self.route_t[(self.route_t > t0) & (self.route_t < t1)]
        ts = np.unique(np.concatenate([np.linspace(t0, t1, self.substeps + 1), inner]))
        pts = _route_position(self.route_p, self.route_t, ts)
        seg = np.diff(pts, axis=0)
        self.length_m += float(np.sum(np.linalg.norm(seg, axis=1)))
        self.energy_j += _piece_energy_j(self.world, pts)
        x, y, z = pts[1:, 0], pts[1:, 1], pts[1:, 2]
        for o in self.world.static_obstacles:
            self._separation(o.id, np.asarray(o.signed_distance(x, y, z), dtype=float) - self.vehicle_radius_m)
        for o in self.world.moving_obstacles:
            self._separation(o.id, np.asarray(o.signed_distance_at(ts[1:], x, y, z), dtype=float) - self.vehicle_radius_m)
        return pts[-1]

    def _separation(self, oid: str, sep: np.ndarray) -> None:
        self.min_sep[oid] = min(self.min_sep[oid], float(sep.min()))
        contact = sep < 0.0
        prev = np.concatenate([[self.in_contact[oid]], contact[:-1]])
        self.collisions += int(np.sum(contact & ~prev))
        self.in_contact[oid] = bool(contact[-1])

    def record(self, t: float, pos: np.ndarray) -> None:
        self.trace.times_s.append(t)
        self.trace.xyz_m.append(pos.copy())
        for o in self.world.moving_obstacles:
            x, y, _ = o.position_at(t)
            self.trace.obstacle_xy_m.setdefault(o.id, []).append((float(x), float(y)))

    def metrics(self, status: str, reached: bool, t: float, initial_s: float) -> RunMetrics:
        min_all = min(self.min_sep.values(), default=math.inf)
        return RunMetrics(run=self.run, seed=self.seed, planner=self.planner, replanning=self.replanning,
                          status=status, reached_goal=reached, executed_length_m=self.length_m,
                          energy_j=self.energy_j, min_separation_m=min_all,
                          min_separation_by_obstacle_m=dict(self.min_sep), collisions=self.collisions,
                          replans=self.replans, failed_replans=self.failed, threats=self.threat_ticks,
                          logged_threats=self.logged, planning_time_s=initial_s + sum(self.replan_times),
                          initial_plan_time_s=initial_s, replan_time_s=tuple(self.replan_times), mission_time_s=t)


def run_closed_loop(world: ScenarioWorld, *, planner: str | None = None, seed: int | None = None, run: int = 0,
                    replanning: bool | None = None, substeps: int = 4, sensing: str = "truth") -> RunResult:
    """One closed-loop run of a materialised scenario (see the module docstring).

    ``planner`` defaults to the scenario's, ``seed`` to the scenario's seed + ``run``,
    ``replanning`` to ``[replan] enabled`` (False flies the first plan open loop).
    ``sensing``: ``"truth"`` (the obstacles' exact state within range) or ``"adsb"`` (quantised
    ADS-B reports of them through a :class:`~gdgaco_mav.world.traffic.TrafficTable`).
    """
    sc = world.scenario
    planner = planner or sc.planner
    seed = sc.seed + run if seed is None else seed
    replanning = sc.replan.enabled if replanning is None else replanning
    L = _Loop(world, planner=planner, seed=seed, run=run, replanning=replanning, substeps=substeps, sensing=sensing)
    first = L.initial_plan()
    if not first.ok:
        m = L.metrics(f"no_initial_path: {first.reason or first.status.name.lower()}", False, 0.0, first.plan_time_s)
        return RunResult(metrics=m, trace=L.trace)
    t = 0.0
    pos = L.route_p[0].copy()
    L.record(t, pos)
    tick = sc.tick_s
    reached = False
    while t < sc.max_time_s:
        t1 = min(t + tick, sc.max_time_s)
        pos = L.advance(t, t1)
        t = t1
        L.record(t, pos)
        if t >= L.route_t[-1]:
            reached = True
            t = float(L.route_t[-1])
            break
        sensed = L.sensed(t, pos)
        if not sensed:
            L.monitor.update([], t)
            continue
        rest_p, rest_t = route_from(L.route_p, L.route_t, t)
        vel = route_velocity(L.route_p, L.route_t, t)
        raw = [assess(o, t, pos, vel, rest_p, rest_t, params=sc.threat, vehicle_radius_m=L.vehicle_radius_m,
                      clearance_m=L.clearance_m) for o in sensed]
        before = {a.obstacle_id: L.monitor.level_of(a.obstacle_id) for a in raw}
        held: list[Assessment] = L.monitor.update(raw, t)
        L.logged += sum(1 for a in held if a.raw_level == ThreatLevel.LOW and before[a.obstacle_id] < ThreatLevel.LOW)
        if any(a.act for a in held):
            L.threat_ticks += 1
            if replanning and t - L.last_replan_s >= sc.replan.min_interval_s:
                L.replan(t, pos, sensed)
    status = "reached_goal" if reached else "timeout"
    return RunResult(metrics=L.metrics(status, reached, t, first.plan_time_s), trace=L.trace)
