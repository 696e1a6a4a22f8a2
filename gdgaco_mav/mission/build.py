"""Waypoints → MAVLink mission items: takeoff, speed, waypoints, land or RTL, in a chosen frame.

The route is a list of ``(lat_deg, lon_deg, alt_m)`` where ``alt_m`` is already in the chosen
altitude frame (:func:`altitude_in_frame` converts AMSL altitudes). The first waypoint is where
the vehicle starts, the last the goal.

* copter: ``NAV_TAKEOFF`` (to the first waypoint's altitude), ``DO_CHANGE_SPEED`` (cruise
  speed), ``NAV_WAYPOINT`` for waypoints 2..n, then ``NAV_LAND`` at the goal or
  ``NAV_RETURN_TO_LAUNCH`` (the profile's ``air.end_action``);
* UGV: ``DO_CHANGE_SPEED`` then ``NAV_WAYPOINT`` for waypoints 2..n.

Route items use the frames the issue and the ground stations name: MAV_FRAME_GLOBAL_RELATIVE_ALT
(3), MAV_FRAME_GLOBAL_TERRAIN_ALT (10) or MAV_FRAME_GLOBAL (0), sent in MISSION_ITEM_INT with degE7
coordinates (the ``*_INT`` frame variants 5/6/11 are deprecated in MAVLink's common.xml and are
what Mission Planner and QGroundControl do not write). ArduPilot missions get the home position as
item 0 (``MAV_FRAME_GLOBAL``, AMSL altitude, as ArduPilot itself reports it on read-back) and the
route from seq 1; PX4 missions have no home
item. The first route item is marked ``current`` (as QGroundControl and MAVSDK do). Latitudes and
longitudes are degE7 integers; altitudes are rounded to 1 cm and stored as float32 values, so
that a mission survives MISSION_ITEM_INT (float32 ``z``) and every file format bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np

from gdgaco_mav.config import VehicleProfile
from gdgaco_mav.mission.items import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT,
    MAV_FRAME_MISSION,
    MissionItem,
    deg_to_e7,
)
from gdgaco_mav.mission.mission import AUTOPILOT_IDS, Mission

AltFrame = Literal["relative", "terrain", "amsl"]

#: ``--alt-frame`` name → MAV_FRAME of the route items
ALT_FRAMES: dict[str, int] = {
    "relative": MAV_FRAME_GLOBAL_RELATIVE_ALT,
    "terrain": MAV_FRAME_GLOBAL_TERRAIN_ALT,
    "amsl": MAV_FRAME_GLOBAL,
}

#: DO_CHANGE_SPEED param1: speed type 1 = ground speed
SPEED_TYPE_GROUND = 1.0

NAN = float("nan")


def wire_alt_m(alt_m: float) -> float:
    """An altitude as it survives MISSION_ITEM_INT: rounded to 1 cm, then float32."""
    return float(np.float32(round(float(alt_m), 2)))


def altitude_in_frame(alt_amsl_m: float | np.ndarray, *, frame: AltFrame, home_alt_amsl_m: float,
                      ground_amsl_m: float | np.ndarray) -> float | np.ndarray:
    """Convert an AMSL altitude (m) to the mission frame: relative to home, above terrain, or AMSL."""
    if frame == "relative":
        return np.asarray(alt_amsl_m) - home_alt_amsl_m if np.ndim(alt_amsl_m) else float(alt_amsl_m) - home_alt_amsl_m
    if frame == "terrain":
        out = np.asarray(alt_amsl_m, dtype=float) - np.asarray(ground_amsl_m, dtype=float)
        return float(out) if out.ndim == 0 else out
    if frame == "amsl":
        return alt_amsl_m if np.ndim(alt_amsl_m) else float(alt_amsl_m)
    raise ValueError(f"alt frame: expected 'relative', 'terrain' or 'amsl', got {frame!r}")


def _check_waypoints(waypoints: Sequence[Sequence[float]]) -> list[tuple[float, float, float]]:
    out = []
    for i, wp in enumerate(waypoints):
        if len(wp) != 3:
            raise ValueError(f"waypoint {i}: expected (lat_deg, lon_deg, alt_m), got {len(wp)} values")
        lat, lon, alt = (float(v) for v in wp)
        if not (math.isfinite(lat) and math.isfinite(lon) and math.isfinite(alt)):
            raise ValueError(f"waypoint {i}: coordinates must be finite, got {wp!r}")
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise ValueError(f"waypoint {i}: latitude/longitude out of range: {lat}, {lon}")
        out.append((lat, lon, alt))
    if len(out) < 2:
        raise ValueError(f"a route needs at least 2 waypoints (start and goal), got {len(out)}")
    return out


def build_mission(waypoints: Sequence[Sequence[float]], *, profile: VehicleProfile,
                  autopilot: Literal["ardupilot", "px4"] = "ardupilot", alt_frame: AltFrame = "relative",
                  home_lat_deg: float | None = None, home_lon_deg: float | None = None,
                  home_alt_amsl_m: float) -> Mission:
    """Build the mission for ``waypoints`` (``(lat_deg, lon_deg, alt_m in alt_frame)``, start first).

    ``home_*``: the home position (defaults to the first waypoint's latitude/longitude; the
    altitude is the ground's AMSL altitude there and is required). Raises ``ValueError`` on a
    malformed route.
    """
    if autopilot not in AUTOPILOT_IDS:
        raise ValueError(f"autopilot: expected 'ardupilot' or 'px4', got {autopilot!r}")
    if alt_frame not in ALT_FRAMES:
        raise ValueError(f"alt frame: expected 'relative', 'terrain' or 'amsl', got {alt_frame!r}")
    route = _check_waypoints(waypoints)
    # home to degE7 precision, as every file and the wire carry it
    home_lat = deg_to_e7(route[0][0] if home_lat_deg is None else float(home_lat_deg)) / 1e7
    home_lon = deg_to_e7(route[0][1] if home_lon_deg is None else float(home_lon_deg)) / 1e7
    home_alt = wire_alt_m(home_alt_amsl_m)
    frame = ALT_FRAMES[alt_frame]
    veh = profile.vehicle

    specs: list[dict] = []
    if autopilot == "ardupilot":
        specs.append(dict(frame=MAV_FRAME_GLOBAL, command=MAV_CMD_NAV_WAYPOINT, x=deg_to_e7(home_lat),
                          y=deg_to_e7(home_lon), z=home_alt))
    speed = dict(frame=MAV_FRAME_MISSION, command=MAV_CMD_DO_CHANGE_SPEED, param1=SPEED_TYPE_GROUND,
                 param2=float(np.float32(veh.cruise_speed_m_s)), param3=-1.0, param4=0.0)

    def nav(command: int, wp: tuple[float, float, float], *, z: float | None = None) -> dict:
        return dict(frame=frame, command=command, param4=NAN, x=deg_to_e7(wp[0]), y=deg_to_e7(wp[1]),
                    z=wire_alt_m(wp[2] if z is None else z))

    first_route = len(specs)
    if profile.is_air:
        assert profile.air is not None
        specs.append(nav(MAV_CMD_NAV_TAKEOFF, route[0]))
        specs.append(speed)
        specs.extend(nav(MAV_CMD_NAV_WAYPOINT, wp) for wp in route[1:])
        if profile.air.end_action == "land":
            specs.append(nav(MAV_CMD_NAV_LAND, route[-1], z=0.0))
        else:
            specs.append(dict(frame=MAV_FRAME_MISSION, command=MAV_CMD_NAV_RETURN_TO_LAUNCH))
    else:
        specs.append(speed)
        specs.extend(nav(MAV_CMD_NAV_WAYPOINT, wp) for wp in route[1:])
    specs[first_route]["current"] = 1

    items = tuple(MissionItem(seq=i, **spec) for i, spec in enumerate(specs))
    hover = profile.air.hover_speed_m_s if profile.air is not None else 0.0
    return Mission(items=items, autopilot=autopilot, vehicle_type=veh.mav_type, home_lat_deg=home_lat,
                   home_lon_deg=home_lon, home_alt_amsl_m=home_alt,
                   cruise_speed_m_s=float(veh.cruise_speed_m_s), hover_speed_m_s=float(hover))


def route_waypoints(mission: Mission) -> list[tuple[float, float, float]]:
    """The ``(lat_deg, lon_deg, alt_m)`` of the positional route items (takeoff, waypoints, land)."""
    positional = (MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LAND)
    return [(it.lat_deg, it.lon_deg, it.z) for it in mission.route_items if it.command in positional]
