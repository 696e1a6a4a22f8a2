"""The daemon's policy flying a simulated vehicle among simulated traffic: the second driver of the one policy.

:func:`fly` composes, in simulated time,

* the **policy**: :class:`~gdgaco_mav.companion.daemon.Daemon` with its planner
  (:class:`~gdgaco_mav.companion.planning.RoutePlanner`), the validity checker on the scenario's
  terrain and static obstacles, and an :class:`~gdgaco_mav.companion.worker.InlineWorker`
  (the plan is answered at the next tick; no wall clock decides anything, so a run depends on
  its seed only);
* a **simulated vehicle** (:class:`~gdgaco_mav.sim.vehicle.SimVehicle`) that flies what is
  uploaded — the mission's own route items, converted back from lat/lon/alt-in-frame — after an
  upload latency, and carries out the safe actions and resumes;
* a **traffic feed**: the obstacles' true state (``sensing="truth"``), or quantised ADS-B reports
  at ``adsb_rate_hz`` simulated through a :class:`~gdgaco_mav.world.traffic.TrafficTable`, made
  protected volumes (``sensing="adsb"``) — exactly what the runner gives the daemon.

The vehicle's state reaches the daemon as a :class:`~gdgaco_mav.link.telemetry.VehicleState` in
lat/lon, as over MAVLink. True separations are measured along the flown track (``substeps`` per
tick) against the obstacles' true shapes: every figure is a figure of the product's policy.

``gdgaco-mav simulate``, the encounter suite (:func:`run_encounter`) and the experiments call it.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass, field

import numpy as np

from gdgaco_mav.companion.daemon import Daemon, DaemonParams, DaemonState, Resume, SafeAction, Upload
from gdgaco_mav.companion.planning import RoutePlanner
from gdgaco_mav.companion.worker import InlineWorker
from gdgaco_mav.energy.feasibility import UploadEnergyCheck
from gdgaco_mav.energy.models import ground_edge_energy_j, multirotor_edge_energy_j
from gdgaco_mav.link.telemetry import VehicleState
from gdgaco_mav.mission.items import MAV_CMD_NAV_WAYPOINT
from gdgaco_mav.mission.mission import Mission
from gdgaco_mav.plan.validity import ValidityChecker
from gdgaco_mav.sim.scenario import ScenarioWorld
from gdgaco_mav.sim.vehicle import SimVehicle, Waypoint
from gdgaco_mav.world.obstacles import MovingObstacle
from gdgaco_mav.world.threat import ThreatLevel, protected_tracks

log = logging.getLogger(__name__)

_MODE_OF = {"brake": "BRAKE", "loiter": "LOITER", "hold": "HOLD", "climb": "GUIDED", "descend": "GUIDED",
            "sidestep": "GUIDED",
            "rtl": "RTL", "land": "LAND"}


@dataclass(frozen=True, slots=True, kw_only=True)
class RunMetrics:
    """What one run measured (``simulate --json`` prints these)."""

    run: int
    seed: int
    planner: str
    replanning: bool
    status: str  #: "reached_goal", "timeout" or "no_initial_path: <reason>"
    reached_goal: bool
    executed_length_m: float
    energy_j: float
    min_separation_m: float  #: surface to surface (true shapes), least over every obstacle and time
    min_separation_by_obstacle_m: dict[str, float]
    collisions: int  #: separation dropping below zero (one per obstacle and contact)
    replans: int  #: re-routes uploaded
    failed_replans: int  #: re-plan answers with no candidate passing the checks
    threats: int  #: ticks at which some track was a current HIGH threat
    logged_threats: int  #: ticks with a LOW level only (C_Id below threshold, route clear): logged
    planning_time_s: float  #: planner time measured, initial plan included
    initial_plan_time_s: float
    replan_time_s: tuple[float, ...]  #: per re-plan request (all planner calls of it summed)
    mission_time_s: float  #: simulated time at the goal (or when the run stopped)
    safe_actions: int = 0  #: safe actions taken (brake / hold / climb ...)
    min_agl_m: float = math.nan  #: copter: least true height above the terrain in flight
    events: tuple[tuple[float, str, str], ...] = ()  #: the daemon's decisions that acted (t, what, reason)

    def to_json(self) -> dict:
        d = dataclasses.asdict(self)
        d["replan_time_s"] = list(self.replan_time_s)
        d["events"] = [list(e) for e in self.events]
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


@dataclass(slots=True)
class RunTrace:
    """What a plot needs: the flown track, the routes, the re-plans and the obstacles' tracks."""

    times_s: list[float] = field(default_factory=list)
    xyz_m: list[np.ndarray] = field(default_factory=list)
    routes: list[np.ndarray] = field(default_factory=list)  #: each uploaded route (N, 3)
    replan_xyz_m: list[np.ndarray] = field(default_factory=list)
    obstacle_xy_m: dict[str, list[tuple[float, float]]] = field(default_factory=dict)


@dataclass(frozen=True, slots=True, kw_only=True)
class RunResult:
    metrics: RunMetrics
    trace: RunTrace


def _piece_energy_j(world: ScenarioWorld, p: np.ndarray) -> float:
    """Energy of the flown polyline ``p`` at cruise speed (the profile's power model)."""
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


def mission_route(mission: Mission, world: ScenarioWorld) -> list[Waypoint]:
    """The mission's NAV_WAYPOINT items as local waypoints (what an autopilot would fly)."""
    frame = world.terrain.frame
    out = []
    for it in mission.items:
        if it.command != MAV_CMD_NAV_WAYPOINT:
            continue
        x, y, _ = frame.to_local(it.lat_deg, it.lon_deg, 0.0)
        x, y = float(x), float(y)
        if it.frame == 3:  # MAV_FRAME_GLOBAL_RELATIVE_ALT
            z = mission.home_alt_amsl_m + it.z
        elif it.frame == 10:  # MAV_FRAME_GLOBAL_TERRAIN_ALT
            z = float(world.terrain.height_at(x, y)) + it.z
        else:
            z = float(it.z)
        out.append(Waypoint(seq=it.seq, xyz_m=(x, y, z)))
    return out


class _Feed:
    """The traffic the daemon sees: true state, or ADS-B reports through a traffic table."""

    def __init__(self, world: ScenarioWorld, sensing: str, rate_hz: float) -> None:
        if sensing not in ("truth", "adsb"):
            raise ValueError(f"sensing: expected 'truth' or 'adsb', got {sensing!r}")
        self.world = world
        self.sensing = sensing
        self.period_s = 1.0 / rate_hz
        self.next_s = 0.0
        self.table = None
        if sensing == "adsb":
            from gdgaco_mav.sim.adsb_feed import adsb_report, icao_for
            from gdgaco_mav.world.traffic import TrafficTable

            self._report = adsb_report
            self.table = TrafficTable(world.terrain.frame, params=world.scenario.threat)
            specs = {s.id: s for s in world.moving_specs}
            self.icao = {o.id: icao_for(i, specs[o.id].icao_address if o.id in specs else None)
                         for i, o in enumerate(world.moving_obstacles)}

    def tracks(self, t: float) -> list[MovingObstacle]:
        if self.table is None:
            return list(self.world.moving_obstacles)
        frame = self.world.terrain.frame
        while self.next_s <= t + 1e-9:
            for o in self.world.moving_obstacles:
                self.table.ingest(self._report(o, self.next_s, frame, icao_address=self.icao[o.id]), self.next_s)
            self.next_s += self.period_s
        return protected_tracks(self.table.tracks(t), self.world.scenario.threat)


def fly(world: ScenarioWorld, *, planner: str | None = None, seed: int | None = None, run: int = 0,
        replanning: bool | None = None, sensing: str = "truth", substeps: int = 4,
        upload_latency_s: float | None = None, adsb_rate_hz: float = 1.0,
        daemon_params: DaemonParams | None = None) -> RunResult:
    """One seeded flight of a materialised scenario through the daemon's policy (module docstring).

    ``planner`` defaults to the scenario's (``gdgaco``, ``astar`` or another name :func:`plan`
    knows), ``seed`` to the scenario's seed + ``run``, ``replanning`` to ``[replan] enabled``
    (False flies the first mission open loop: no re-plan, no safe action). ``upload_latency_s``
    (default one tick) is the simulated time from an upload's start to the mission being current.
    """
    sc = world.scenario
    planner = planner or sc.planner
    seed = sc.seed + run if seed is None else seed
    replanning = sc.replan.enabled if replanning is None else replanning
    prof = world.profile
    veh = prof.vehicle
    terrain = world.terrain
    frame = terrain.frame
    feed = _Feed(world, sensing, adsb_rate_hz)
    start_ground = float(terrain.height_at(*world.start_xy))
    slat, slon, _ = frame.to_geodetic(world.start_xy[0], world.start_xy[1], start_ground)
    glat, glon, _ = frame.to_geodetic(world.goal_xy[0], world.goal_xy[1], 0.0)
    rp = RoutePlanner(terrain, prof, goal_latlon=(float(glat), float(glon)),
                      home=(float(slat), float(slon), start_ground), params=sc.planner_params,
                      replan_params=sc.replan.planner_params(sc.planner_params), threat=sc.threat,
                      static_obstacles=world.static_obstacles, seed=seed, planner=planner,
                      replan_time_budget_s=sc.replan.time_budget_s)
    params = daemon_params or DaemonParams(
        threat=sc.threat, avoidance=prof.avoidance, vehicle_radius_m=veh.radius_m, clearance_m=veh.clearance_m,
        min_interval_s=sc.replan.min_interval_s, replanning=replanning, is_air=prof.is_air,
        min_agl_m=prof.air.min_agl_m if prof.is_air else 0.0)
    checker = ValidityChecker(terrain, prof, world.static_obstacles)
    daemon = Daemon(rp, to_local=frame.to_local, goal_xy=world.goal_xy, params=params, worker=InlineWorker(),
                    checker=checker, energy_check=UploadEnergyCheck(prof))
    vehicle = SimVehicle(terrain, prof, np.array([world.start_xy[0], world.start_xy[1], start_ground]))
    tick = sc.tick_s
    latency = tick if upload_latency_s is None else upload_latency_s
    trace = RunTrace()
    min_sep = {o.id: math.inf for o in world.obstacles}
    in_contact = {o.id: False for o in world.obstacles}
    collisions = 0
    length = energy = 0.0
    min_agl = math.inf
    logged = 0
    started = False
    upload_due: tuple[float, Upload] | None = None
    t = 0.0
    status = "timeout"

    def state_now(now: float) -> VehicleState:
        lat, lon, _ = frame.to_geodetic(vehicle.pos[0], vehicle.pos[1], vehicle.pos[2])
        v = vehicle.vel
        return VehicleState(system_id=1, lat_deg=float(lat), lon_deg=float(lon), alt_amsl_m=float(vehicle.pos[2]),
                            position_s=now, vel_ned_m_s=(float(v[1]), float(v[0]), float(-v[2])),
                            mode=vehicle.mode, armed=started, mission_seq=vehicle.mission_seq,
                            reached_seq=vehicle.reached_seq)

    def separation(oid: str, sep: np.ndarray) -> None:
        nonlocal collisions
        min_sep[oid] = min(min_sep[oid], float(sep.min()))
        contact = sep < 0.0
        prev = np.concatenate([[in_contact[oid]], contact[:-1]])
        collisions += int(np.sum(contact & ~prev))
        in_contact[oid] = bool(contact[-1])

    while t <= sc.max_time_s + 1e-9:
        if upload_due is not None and t >= upload_due[0] - 1e-9:
            up = upload_due[1]
            upload_due = None
            route = mission_route(up.mission, world)
            if not started:  # take-off is not simulated: the vehicle starts on its first route point
                first = np.asarray(daemon.pending.route_xyz_m[0], dtype=float)
                vehicle.pos = first.copy() if prof.is_air else vehicle.pos
                vehicle.home = vehicle.pos.copy()
                vehicle.set_mode("AUTO")
                started = True
            vehicle.load(route, up.first_seq)
            trace.routes.append(np.array([w.xyz_m for w in route]))
            if up.reason != "initial":
                trace.replan_xyz_m.append(vehicle.pos.copy())
            daemon.upload_done(t, True, state_now(t))
        tracks = feed.tracks(t)
        actions = daemon.step(t, state_now(t), tracks)
        if any(a.raw_level == ThreatLevel.LOW for a in daemon.last_assessments):
            logged += 1
        for a in actions:
            if isinstance(a, Upload):
                upload_due = (t + latency, a)
            elif isinstance(a, SafeAction):
                vehicle.set_mode(_MODE_OF[a.kind], None if a.target_xyz_m is None else np.asarray(a.target_xyz_m))
            elif isinstance(a, Resume):
                vehicle.set_mode("AUTO")
        if daemon.state == DaemonState.DONE or (started and vehicle.done):
            status = "reached_goal"
            break
        if not started and upload_due is None and any(e[1] == "initial_rejected" for e in daemon.events):
            status = f"no_initial_path: {rp.last_reason or 'no safe route'}"
            break
        if t >= sc.max_time_s - 1e-9:
            break
        t1 = min(t + tick, sc.max_time_s)
        if started:
            p0 = vehicle.pos.copy()
            pts = vehicle.advance(t1 - t, substeps)
            ts = t + (t1 - t) * np.arange(1, substeps + 1) / substeps
            allp = np.vstack([p0, pts])
            length += float(np.sum(np.linalg.norm(np.diff(allp, axis=0), axis=1)))
            energy += _piece_energy_j(world, allp)
            x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
            for o in world.static_obstacles:
                separation(o.id, np.asarray(o.signed_distance(x, y, z), dtype=float) - veh.radius_m)
            for o in world.moving_obstacles:
                separation(o.id, np.asarray(o.signed_distance_at(ts, x, y, z), dtype=float) - veh.radius_m)
            if prof.is_air:
                min_agl = min(min_agl, float(np.min(z - np.asarray(terrain.height_at(x, y), dtype=float))))
        t = t1
        trace.times_s.append(t)
        trace.xyz_m.append(vehicle.pos.copy())
        for o in world.moving_obstacles:
            ox, oy, _ = o.position_at(t)
            trace.obstacle_xy_m.setdefault(o.id, []).append((float(ox), float(oy)))
    daemon.close()
    times = list(rp.plan_times)
    initial = times[0] if times else 0.0
    m = RunMetrics(run=run, seed=seed, planner=planner, replanning=replanning, status=status,
                   reached_goal=status == "reached_goal", executed_length_m=length, energy_j=energy,
                   min_separation_m=min(min_sep.values(), default=math.inf), min_separation_by_obstacle_m=min_sep,
                   collisions=collisions, replans=daemon.counters.replans_uploaded,
                   failed_replans=daemon.counters.replans_rejected, threats=daemon.counters.high_ticks,
                   logged_threats=logged, planning_time_s=float(sum(times)), initial_plan_time_s=initial,
                   replan_time_s=tuple(times[1:]), mission_time_s=t, safe_actions=daemon.counters.actions,
                   min_agl_m=min_agl if math.isfinite(min_agl) else math.nan, events=tuple(daemon.events))
    return RunResult(metrics=m, trace=trace)


# --- the encounter suite through the one policy --------------------------------------------
@dataclass(frozen=True, slots=True, kw_only=True)
class EncounterResult:
    index: int
    kind: str
    vehicle: str
    terrain: str
    closed: RunMetrics
    open: RunMetrics
    oracle: RunMetrics | None = None

    @property
    def free_route_exists(self) -> bool:
        """A collision-free route was flown (by the oracle or the closed loop)."""
        o = self.oracle
        return (o is not None and o.reached_goal and o.collisions == 0) or \
            (self.closed.reached_goal and self.closed.collisions == 0)


def run_encounter(world: ScenarioWorld, *, index: int, kind: str, terrain_name: str = "",
                  planner: str = "gdgaco", seed: int = 0, sensing: str = "truth",
                  oracle: bool = True) -> EncounterResult:
    """Fly one encounter through the daemon's policy (``sensing`` as in :func:`fly`), the same first
    mission open loop, and (``oracle``) with every obstacle known from t = 0."""
    closed = fly(world, planner=planner, seed=seed, replanning=True, sensing=sensing).metrics
    open_ = fly(world, planner=planner, seed=seed, replanning=False).metrics
    orc = None
    if oracle:
        sc = world.scenario
        all_seeing = dataclasses.replace(sc, threat=dataclasses.replace(sc.threat, sensing_range_m=1e9,
                                                                        cid_threshold=1e9, warn_time_s=1e9))
        orc = fly(dataclasses.replace(world, scenario=all_seeing), planner=planner, seed=seed,
                  replanning=True).metrics
    return EncounterResult(index=index, kind=kind, vehicle=world.profile.name, terrain=terrain_name,
                           closed=closed, open=open_, oracle=orc)
