"""mission layer: waypoints → MAVLink mission items, and the mission files GCSs read."""

from gdgaco_mav.mission.build import ALT_FRAMES, altitude_in_frame, build_mission, route_waypoints, wire_alt_m
from gdgaco_mav.mission.files import read_mission, write_mission
from gdgaco_mav.mission.items import MissionItem
from gdgaco_mav.mission.mission import Mission

__all__ = ["ALT_FRAMES", "Mission", "MissionItem", "altitude_in_frame", "build_mission", "read_mission",
           "route_waypoints", "wire_alt_m", "write_mission"]
