"""``gdgaco-mav upload``: send a mission file to the vehicle (MAVLink mission protocol)."""

from __future__ import annotations

import argparse

from gdgaco_mav.commands._linkargs import ProgressLine, add_link_arguments, open_link


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "upload", help="upload a mission file (.plan or .waypoints) to the vehicle",
        description="Upload a QGroundControl .plan or QGC WPL .waypoints mission over MAVLink "
                    "and optionally verify it by downloading it again. Exit code 4 with the "
                    "MAV_MISSION_RESULT name when the vehicle refuses it or stops answering.")
    p.add_argument("mission_file", metavar="MISSION_FILE", help=".plan, .waypoints or .txt (QGC WPL 110)")
    add_link_arguments(p)
    p.add_argument("--verify", action="store_true", help="download after the upload and compare")
    p.add_argument("--autopilot", choices=("ardupilot", "px4"), default=None,
                   help="how to read line 0 of a .waypoints file (default: the vehicle's autopilot)")
    return p


def run(args: argparse.Namespace) -> int:
    from gdgaco_mav.errors import MissionValidationError
    from gdgaco_mav.link.client import MissionClient
    from gdgaco_mav.link.transfer import validate_items
    from gdgaco_mav.mission.files import read_mission

    # bad input fails before any connection is made
    mission = read_mission(args.mission_file, autopilot=args.autopilot or "ardupilot")
    validate_items(mission.items, source=args.mission_file)
    link, cfg = open_link(args)
    with link:
        vehicle = "px4" if link.telemetry.state.is_px4 else "ardupilot"
        if args.autopilot is None and vehicle == "px4" and not args.mission_file.endswith(".plan"):
            mission = read_mission(args.mission_file, autopilot="px4")
        if mission.autopilot != vehicle:
            raise MissionValidationError(
                f"{args.mission_file}: mission is for {mission.autopilot} but the vehicle runs {vehicle} "
                f"(ArduPilot missions carry home as item 0, PX4 missions do not)")
        progress = ProgressLine("upload")
        try:
            outcome = MissionClient(link, params=cfg.link).upload(mission, verify=args.verify, progress=progress)
        finally:
            progress.end()
    checked = " and verified" if args.verify or outcome.ack_lost else ""
    print(f"uploaded {len(mission.items)} items to system {link.target_system}{checked}")
    return 0
