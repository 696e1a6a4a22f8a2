"""Specs of waypoints → mission items (issue 4, "Path → waypoints → items")."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from gdgaco_mav.config import load_vehicle
from gdgaco_mav.mission import altitude_in_frame, build_mission, route_waypoints, wire_alt_m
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
)

ROUTE = [(-33.95, 18.88, 40.0), (-33.9512345, 18.8823456, 45.5), (-33.953, 18.884, 41.25)]
COPTER = load_vehicle("copter")
UGV = load_vehicle("ugv")


def _commands(mission):
    return [it.command for it in mission.items]


def test_copter_ardupilot__home_then_takeoff_speed_waypoints_rtl():
    m = build_mission(ROUTE, profile=COPTER, autopilot="ardupilot", home_alt_amsl_m=120.0)
    assert _commands(m) == [MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_TAKEOFF, MAV_CMD_DO_CHANGE_SPEED,
                            MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_RETURN_TO_LAUNCH]
    home = m.items[0]
    assert (home.seq, home.frame, home.z) == (0, MAV_FRAME_GLOBAL, 120.0)
    assert (home.x, home.y) == (-339500000, 188800000)
    assert [it.seq for it in m.items] == list(range(6))
    assert m.has_home_item and m.route_items[0].command == MAV_CMD_NAV_TAKEOFF
    assert m.route_items[0].current == 1 and sum(it.current for it in m.items) == 1


def test_copter_px4__no_home_item_route_from_seq_0():
    m = build_mission(ROUTE, profile=COPTER, autopilot="px4", home_alt_amsl_m=120.0)
    assert m.items[0].command == MAV_CMD_NAV_TAKEOFF and m.items[0].seq == 0
    assert len(m.items) == 5
    assert (m.home_lat_deg, m.home_lon_deg, m.home_alt_amsl_m) == (-33.95, 18.88, 120.0)


def test_takeoff_climbs_to_first_altitude_and_waypoints_follow_route():
    m = build_mission(ROUTE, profile=COPTER, home_alt_amsl_m=120.0)
    takeoff = m.items[1]
    assert takeoff.z == 40.0 and takeoff.frame == MAV_FRAME_GLOBAL_RELATIVE_ALT
    assert math.isnan(takeoff.param4)  # yaw unchanged
    wps = [it for it in m.items[2:] if it.command == MAV_CMD_NAV_WAYPOINT]
    assert [(it.x, it.y) for it in wps] == [(-339512345, 188823456), (-339530000, 188840000)]
    assert [it.z for it in wps] == [45.5, 41.25]


def test_change_speed_item_sets_ground_speed_to_cruise():
    m = build_mission(ROUTE, profile=COPTER, home_alt_amsl_m=120.0)
    speed = next(it for it in m.items if it.command == MAV_CMD_DO_CHANGE_SPEED)
    assert speed.frame == MAV_FRAME_MISSION
    assert (speed.param1, speed.param2, speed.param3) == (1.0, COPTER.vehicle.cruise_speed_m_s, -1.0)
    assert m.cruise_speed_m_s == COPTER.vehicle.cruise_speed_m_s
    assert m.hover_speed_m_s == COPTER.air.hover_speed_m_s


def test_copter_end_action_land__lands_at_the_goal():
    prof = dataclasses.replace(COPTER, air=dataclasses.replace(COPTER.air, end_action="land"))
    m = build_mission(ROUTE, profile=prof, home_alt_amsl_m=120.0)
    land = m.items[-1]
    assert land.command == MAV_CMD_NAV_LAND
    assert (land.x, land.y, land.z) == (-339530000, 188840000, 0.0)


def test_ugv__speed_then_waypoints_no_takeoff_or_land():
    m = build_mission(ROUTE, profile=UGV, autopilot="ardupilot", home_alt_amsl_m=120.0)
    assert _commands(m) == [MAV_CMD_NAV_WAYPOINT, MAV_CMD_DO_CHANGE_SPEED, MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_WAYPOINT]
    assert m.vehicle_type == 10 and m.items[1].param2 == UGV.vehicle.cruise_speed_m_s
    assert m.hover_speed_m_s == 0.0


@pytest.mark.parametrize("frame,mav_frame", [("relative", MAV_FRAME_GLOBAL_RELATIVE_ALT),
                                              ("terrain", MAV_FRAME_GLOBAL_TERRAIN_ALT),
                                              ("amsl", MAV_FRAME_GLOBAL)])
def test_alt_frames_map_to_mav_frames(frame, mav_frame):
    m = build_mission(ROUTE, profile=COPTER, alt_frame=frame, home_alt_amsl_m=120.0)
    positional = [it for it in m.route_items if it.command in (MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_WAYPOINT)]
    assert {it.frame for it in positional} == {mav_frame}


def test_altitude_in_frame__relative_uses_home_terrain_uses_ground():
    amsl = np.array([500.0, 530.0])
    ground = np.array([460.0, 470.0])
    np.testing.assert_allclose(altitude_in_frame(amsl, frame="relative", home_alt_amsl_m=455.0, ground_amsl_m=ground),
                               [45.0, 75.0])
    np.testing.assert_allclose(altitude_in_frame(amsl, frame="terrain", home_alt_amsl_m=455.0, ground_amsl_m=ground),
                               [40.0, 60.0])
    np.testing.assert_allclose(altitude_in_frame(amsl, frame="amsl", home_alt_amsl_m=455.0, ground_amsl_m=ground), amsl)
    assert altitude_in_frame(500.0, frame="relative", home_alt_amsl_m=455.0, ground_amsl_m=0.0) == 45.0


def test_altitudes_survive_float32_and_centimetres():
    assert wire_alt_m(41.2345) == float(np.float32(41.23))
    m = build_mission([(0.0, 0.0, 12.3456), (0.001, 0.001, 7.0)], profile=UGV, home_alt_amsl_m=3.14159)
    assert m.home_alt_amsl_m == float(np.float32(3.14))
    assert route_waypoints(m) == [(0.001, 0.001, 7.0)]


def test_negative_coordinates_are_exact_deg_e7():
    m = build_mission([(-33.9876543, -70.1234567, 10.0), (-33.99, -70.13, 10.0)], profile=UGV, home_alt_amsl_m=0.0)
    assert (m.items[0].x, m.items[0].y) == (-339876543, -701234567)


@pytest.mark.parametrize("route,match", [([(0.0, 0.0, 1.0)], "at least 2"),
                                         ([(0.0, 0.0, 1.0), (91.0, 0.0, 1.0)], "out of range"),
                                         ([(0.0, 0.0, 1.0), (0.0, float("nan"), 1.0)], "finite"),
                                         ([(0.0, 0.0, 1.0), (0.0, 1.0)], "expected")])
def test_bad_routes_are_rejected(route, match):
    with pytest.raises(ValueError, match=match):
        build_mission(route, profile=UGV, home_alt_amsl_m=0.0)


def test_bad_frame_or_autopilot_rejected():
    with pytest.raises(ValueError, match="alt frame"):
        build_mission(ROUTE, profile=UGV, alt_frame="agl", home_alt_amsl_m=0.0)
    with pytest.raises(ValueError, match="autopilot"):
        build_mission(ROUTE, profile=UGV, autopilot="inav", home_alt_amsl_m=0.0)
