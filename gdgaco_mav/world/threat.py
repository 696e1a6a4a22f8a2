"""Threat assessment per tick: C_Id, collision cone and closest approach against the remaining route.

Stages as in ArduPilot's AP_Avoidance: tracks come in (traffic table or simulation) → the pure
functions of :mod:`gdgaco_mav.world.encounter` → a level with hysteresis → an action flag.

A moving obstacle is

* ``NONE`` beyond the sensing range, or neither imminent by eq. 12 nor in conflict soon;
* ``LOW`` when ``C_Id < cid_threshold`` (the gap could close within the threshold's horizon,
  eq. 12) but the remaining route keeps clear of its safety volume: logged, not acted on;
* ``HIGH`` when the remaining route is predicted to pass within the safety volume (obstacle
  radius + vehicle radius + vehicle clearance; vertically the half-height for a cylinder) AND
  either ``C_Id < cid_threshold`` or the closest approach to the route is at most
  ``warn_time_s`` ahead (time to CPA, ArduPilot's AVD_W_TIME / TCAS's tau): this triggers a re-plan.

C_Id = d / (V_Ob · Δt) (eq. 12). With ``cid_mode = "closing"`` (default) V_Ob is the speed of the
obstacle *relative to the vehicle* |v_o − v_v|, the fastest rate at which the gap can close, so
C_Id (Δt = 1 s) is a lower bound on the seconds to contact; ``"paper"`` is the paper's literal
reading, the obstacle's own speed (blind to the vehicle's: a 5 m/s intruder head-on to an 8 m/s
copter is flagged at 150 m, 11 s before contact). Thresholds are per vehicle profile
(``[avoidance]``, :meth:`~gdgaco_mav.config.ThreatParams.for_vehicle`).

``level`` rises at once and falls only after ``hold_s`` without the higher trigger;
``act`` is the *current* HIGH condition (a threat whose route is already clear is not acted on,
even while its held level is still HIGH).

Distances: ``distance_m`` (the d of eq. 10/12) is from the vehicle's surface to the obstacle's
surface (never negative). A column obstacle (``height_m`` = inf) is compared horizontally.
"""

from __future__ import annotations

import dataclasses
import enum
import logging
import math
from dataclasses import dataclass, field

import numpy as np

from gdgaco_mav.config import ThreatParams
from gdgaco_mav.world.encounter import (Approach, closest_approach, collision_distance_index, in_collision_cone,
                                        route_approach, route_from)
from gdgaco_mav.world.obstacles import MovingObstacle

log = logging.getLogger(__name__)


class ThreatLevel(enum.IntEnum):
    """Same values as MAVLink's ``MAV_COLLISION_THREAT_LEVEL``."""

    NONE = 0
    LOW = 1
    HIGH = 2


@dataclass(frozen=True, slots=True, kw_only=True)
class Assessment:
    """One obstacle at one tick."""

    obstacle_id: str
    t_s: float
    distance_m: float  #: surface to surface, >= 0
    cid: float  #: eq. 12 (inf for an obstacle at rest)
    in_cone: bool  #: relative velocity inside the collision cone of the safety circle
    approach: Approach | None  #: closest approach to the remaining route (None when not sensed)
    vehicle_approach: Approach | None  #: closest approach to the vehicle on its current velocity
    safety_radius_m: float
    miss_m: float  #: closest predicted centre distance to the route (horizontal for columns)
    route_conflict: bool
    raw_level: ThreatLevel
    time_to_conflict_s: float = math.inf  #: to the closest approach with the route when it conflicts
    level: ThreatLevel = ThreatLevel.NONE  #: with hysteresis (ThreatMonitor)
    act: bool = False


def _is_column(ob: MovingObstacle) -> bool:
    return ob.height_m is not None and math.isinf(ob.height_m)


def assess(ob: MovingObstacle, now_s: float, vehicle_xyz: np.ndarray, vehicle_v: np.ndarray,
           route_xyz_m: np.ndarray, route_t_s: np.ndarray, *, params: ThreatParams,
           vehicle_radius_m: float, clearance_m: float) -> Assessment:
    """Raw assessment of one moving obstacle against the vehicle and its remaining route.

    ``route_xyz_m``/``route_t_s`` is the remaining route from now (see
    :func:`~gdgaco_mav.world.encounter.route_from`).
    """
    p_v = np.asarray(vehicle_xyz, dtype=float).reshape(3)
    v_v = np.asarray(vehicle_v, dtype=float).reshape(3)
    column = _is_column(ob)
    surface = float(ob.signed_distance_at(now_s, p_v[0], p_v[1], p_v[2]))
    distance = max(surface - vehicle_radius_m, 0.0)
    safety = ob.radius_m + vehicle_radius_m + clearance_m
    if distance > params.sensing_range_m:
        return Assessment(obstacle_id=ob.id, t_s=now_s, distance_m=distance, cid=math.inf, in_cone=False,
                          approach=None, vehicle_approach=None, safety_radius_m=safety, miss_m=math.inf,
                          route_conflict=False, raw_level=ThreatLevel.NONE)
    v_o = np.array([ob.vx_m_s, ob.vy_m_s, ob.vz_m_s])
    k = 2 if column else 3
    cid = collision_distance_index(distance, obstacle_speed_for_cid(v_o, v_v, column=column, mode=params.cid_mode),
                                   params.dt_s)
    p_o = np.array([float(c) for c in ob.position_at(now_s)])
    cone = bool(in_collision_cone(p_v[:k], v_v[:k], p_o[:k], v_o[:k], safety))
    appr = route_approach(route_xyz_m, route_t_s, p_o, v_o, now_s, horizontal_only=column)
    vappr = closest_approach(p_v, v_v, p_o, v_o, t0_s=now_s, horizontal_only=column)
    if column:
        miss = appr.horizontal_m
        conflict = miss < safety
    elif ob.height_m is not None:
        miss = appr.horizontal_m
        conflict = miss < safety and appr.vertical_m < ob.height_m / 2 + vehicle_radius_m + clearance_m
    else:
        miss = appr.distance_m
        conflict = miss < safety
    to_conflict = max(appr.t_s - now_s, 0.0) if conflict else math.inf
    soon = cid < params.cid_limit
    if conflict and (soon or to_conflict <= params.warn_limit_s):
        raw = ThreatLevel.HIGH
    elif soon:
        raw = ThreatLevel.LOW
    else:
        raw = ThreatLevel.NONE
    return Assessment(obstacle_id=ob.id, t_s=now_s, distance_m=distance, cid=cid, in_cone=cone, approach=appr,
                      vehicle_approach=vappr, safety_radius_m=safety, miss_m=miss, route_conflict=bool(conflict),
                      raw_level=raw, time_to_conflict_s=to_conflict)


def obstacle_speed_for_cid(v_o: np.ndarray, v_v: np.ndarray, *, column: bool, mode: str = "closing") -> float:
    """V_Ob of eq. 12: the closing speed |v_o − v_v| (``"closing"``) or the obstacle's own speed
    (``"paper"``); horizontal only against a column."""
    k = 2 if column else 3
    v = np.asarray(v_o, dtype=float)[:k] - (np.asarray(v_v, dtype=float)[:k] if mode == "closing" else 0.0)
    return float(np.linalg.norm(v))


#: ADSB_EMITTER_TYPE of surface traffic: EMERGENCY_SURFACE, SERVICE_SURFACE, POINT_OBSTACLE
SURFACE_EMITTERS = frozenset({17, 18, 19})


def protected_tracks(tracks, params: ThreatParams) -> list[MovingObstacle]:
    """Traffic-table tracks (:class:`~gdgaco_mav.world.traffic.Track`) as protected volumes, by
    ADS-B emitter category: surface traffic (17, 18, 19) a cylinder of ``surface_traffic_radius_m``
    reaching as far up and down (a car or a walker, not a 100 m volume over a road); airborne or
    unknown categories the AVD_F_DIST_XY / AVD_F_DIST_Z cylinder; a track without altitude is a
    column (every height): of the surface radius unless its category says airborne (what the
    simulation's ground traffic and a surface vehicle without a barometer send)."""
    out = []
    for t in tracks:
        cat = int(getattr(t, "emitter_type", 0))
        if cat in SURFACE_EMITTERS or (cat == 0 and math.isnan(t.z_m)):
            r = params.surface_traffic_radius_m
            out.append(t.to_obstacle(r, 2.0 * r))
        else:
            out.append(t.to_obstacle(params.traffic_radius_m, 2.0 * params.traffic_half_height_m))
    return out


def protected(obstacles, params: ThreatParams) -> list[MovingObstacle]:
    """Traffic tracks (which carry no size) as their protected volumes: an airborne track a
    vertical cylinder of ``traffic_radius_m`` × 2 ``traffic_half_height_m`` (ArduPilot's
    AVD_F_DIST_XY / AVD_F_DIST_Z), a track without altitude a column of ``surface_traffic_radius_m``."""
    out = []
    for o in obstacles:
        if _is_column(o):
            out.append(dataclasses.replace(o, radius_m=params.surface_traffic_radius_m))
        else:
            out.append(dataclasses.replace(o, radius_m=params.traffic_radius_m,
                                           height_m=2.0 * params.traffic_half_height_m))
    return out


def assess_all(obstacles, now_s: float, vehicle_xyz: np.ndarray, vehicle_v: np.ndarray,
               route_xyz_m: np.ndarray, route_t_s: np.ndarray, *, params: ThreatParams,
               vehicle_radius_m: float, clearance_m: float) -> list[Assessment]:
    """:func:`assess` for every moving obstacle (e.g. ``TrafficTable.obstacles(now_s)``).

    The route is cut at ``now_s`` first (:func:`~gdgaco_mav.world.encounter.route_from`), so a
    whole mission's timed route can be passed every tick.
    """
    rest_p, rest_t = route_from(route_xyz_m, route_t_s, now_s)
    return [assess(o, now_s, vehicle_xyz, vehicle_v, rest_p, rest_t, params=params,
                   vehicle_radius_m=vehicle_radius_m, clearance_m=clearance_m)
            for o in obstacles if isinstance(o, MovingObstacle)]


@dataclass
class _Held:
    level: ThreatLevel = ThreatLevel.NONE
    since_s: float = -math.inf  #: last time the raw level was at least ``level``


@dataclass
class ThreatMonitor:
    """Levels with hysteresis over ticks: rise at once, fall after ``hold_s`` (time passed in)."""

    params: ThreatParams = field(default_factory=ThreatParams)
    _held: dict[str, _Held] = field(default_factory=dict)

    def update(self, assessments: list[Assessment], now_s: float) -> list[Assessment]:
        """Held levels and action flags for this tick's raw assessments (same order)."""
        out = []
        seen = set()
        for a in assessments:
            seen.add(a.obstacle_id)
            h = self._held.setdefault(a.obstacle_id, _Held())
            if a.raw_level >= h.level:
                if a.raw_level > h.level:
                    self._log_rise(a)
                h.level, h.since_s = a.raw_level, now_s
            elif now_s - h.since_s >= self.params.hold_s:
                h.level, h.since_s = a.raw_level, now_s
            out.append(_with(a, level=h.level, act=a.raw_level == ThreatLevel.HIGH))
        for key in list(self._held):  # tracks gone: fall after the hold like any other
            if key not in seen and now_s - self._held[key].since_s >= self.params.hold_s:
                del self._held[key]
        return out

    def level_of(self, obstacle_id: str) -> ThreatLevel:
        h = self._held.get(obstacle_id)
        return h.level if h else ThreatLevel.NONE

    @staticmethod
    def _log_rise(a: Assessment) -> None:
        if a.raw_level == ThreatLevel.LOW:
            log.info("t=%.1f s %s: C_Id %.1f below threshold but the route stays clear (closest %.1f m): "
                     "logged, no action", a.t_s, a.obstacle_id, a.cid, a.miss_m)
        elif a.raw_level == ThreatLevel.HIGH:
            log.info("t=%.1f s %s: threat, C_Id %.1f, route passes %.1f m from it at t=%.1f s (safety %.1f m)",
                     a.t_s, a.obstacle_id, a.cid, a.miss_m, a.approach.t_s if a.approach else math.nan,
                     a.safety_radius_m)


def _with(a: Assessment, **changes) -> Assessment:
    return dataclasses.replace(a, **changes)
