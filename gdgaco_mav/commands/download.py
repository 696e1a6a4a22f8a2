"""``gdgaco-mav download``: read the vehicle's mission and write it as a mission file."""

from __future__ import annotations

import argparse
from gdgaco_mav.commands._linkargs import ProgressLine, add_link_arguments, open_link

_EXTENSIONS = (".plan", ".waypoints", ".txt")


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "download", help="download the vehicle's mission to a .plan or .waypoints file",
        description="Download the mission over MAVLink and write it as a QGroundControl .plan or "
                    "QGC WPL .waypoints file (written atomically).")
    add_link_arguments(p)
    p.add_argument("--out", required=True, metavar="FILE", help="output file (.plan, .waypoints or .txt)")
    return p


def _home(link, items, autopilot: str, timeout_s: float) -> tuple[float, float, float]:
    """ArduPilot: item 0 is home (frame 0, AMSL). PX4: HOME_POSITION, asked for if not yet seen."""
    from gdgaco_mav.errors import LinkError
    from gdgaco_mav.link.mavlink import mavlink

    if autopilot == "ardupilot" and items and items[0].frame == 0:
        return items[0].lat_deg, items[0].lon_deg, items[0].z
    state = link.telemetry.state
    if not state.has_home:
        link.send(mavlink.MAVLink_command_long_message(link.target_system, link.target_component,
                                                       mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                                       float(mavlink.MAVLINK_MSG_ID_HOME_POSITION), 0, 0, 0, 0, 0, 0))
        deadline = link.clock() + timeout_s
        while not link.telemetry.state.has_home and link.clock() < deadline:
            link.recv(0.1)
        state = link.telemetry.state
    if not state.has_home:
        raise LinkError(f"{link.url}: the vehicle sent no HOME_POSITION within {timeout_s:g} s; "
                        "the mission file needs the home position")
    return state.home_lat_deg, state.home_lon_deg, state.home_alt_amsl_m


def run(args: argparse.Namespace) -> int:
    from gdgaco_mav.errors import UsageError
    from gdgaco_mav.fileio import check_output_path
    from gdgaco_mav.link.client import MissionClient
    from gdgaco_mav.mission.files import write_mission
    from gdgaco_mav.mission.mission import Mission

    # a name that cannot be written fails now, not after the whole transfer
    out = check_output_path(args.out, error=UsageError, what="--out", suffixes=_EXTENSIONS)
    link, cfg = open_link(args)
    with link:
        state = link.telemetry.state
        autopilot = "px4" if state.is_px4 else "ardupilot"
        progress = ProgressLine("download")
        try:
            items = MissionClient(link, params=cfg.link).download(progress=progress)
        finally:
            progress.end()
        lat, lon, alt = _home(link, items, autopilot, min(args.timeout, 3.0))
    mission = Mission(items=tuple(items), autopilot=autopilot, vehicle_type=state.vehicle_type or 0,
                      home_lat_deg=lat, home_lon_deg=lon, home_alt_amsl_m=alt)
    path = write_mission(out, mission)
    print(f"downloaded {len(items)} items from system {link.target_system} to {path}")
    return 0
