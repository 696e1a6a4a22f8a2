"""``gdgaco-mav companion``: the companion-computer daemon (docs/companion.md).

Connects to the autopilot, waits for the vehicle's position and home, plans from there to
``--goal`` on the DEM tiles, uploads the mission (verified), then monitors the ADS-B traffic and
re-plans around HIGH threats until the vehicle reaches the end of the mission or ``--max-time``.
"""

from __future__ import annotations

import argparse
import logging

from gdgaco_mav.commands._args import integer, latlon, positive
from gdgaco_mav.commands._linkargs import add_link_arguments

log = logging.getLogger(__name__)


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "companion", help="run the companion daemon: plan, upload, monitor traffic, re-plan",
        description="Plan from the vehicle's position to --goal on DEM tiles, upload the mission with "
                    "read-back verification, then watch ADS-B traffic and re-plan around HIGH threats "
                    "(a mission is never replaced by one that fails its own checks).")
    add_link_arguments(p)
    p.add_argument("--dem", nargs="+", required=True, metavar="FILE", help="DEM file(s): SRTM .hgt or GeoTIFF")
    p.add_argument("--goal", required=True, type=latlon, metavar="LAT,LON", help="goal (decimal degrees)")
    p.add_argument("--vehicle", default="ugv", help="vehicle profile: ugv, copter or a .toml file (default ugv)")
    p.add_argument("--autopilot", default="ardupilot", choices=("ardupilot",),
                   help="mission conventions (default ardupilot)")
    p.add_argument("--obstacles", metavar="FILE", help="static obstacles (TOML, docs/scenarios.md)")
    p.add_argument("--margin", type=positive(), default=2000.0, metavar="M",
                   help="terrain margin around start and goal, metres (default 2000)")
    p.add_argument("--resolution", type=positive(), metavar="M", help="grid spacing in metres (default native)")
    p.add_argument("--seed", type=integer(0), default=0, help="random seed of GDGACO (default 0)")
    p.add_argument("--max-time", type=positive("seconds"), metavar="S", help="stop after S seconds (wall clock)")
    p.add_argument("--replan-interval", type=positive("seconds"), default=2.0, metavar="S",
                   help="least time between two re-plan attempts (default 2 s)")
    p.add_argument("--arm-and-start", action="store_true",
                   help="after the first upload: GUIDED, arm, AUTO (for SITL and tests)")
    p.add_argument("--time-scale", type=positive(), default=1.0, help=argparse.SUPPRESS)  # simulators' speed-up
    return p


def run(args: argparse.Namespace) -> int:
    import time

    from gdgaco_mav.commands._linkargs import open_link
    from gdgaco_mav.companion.daemon import Daemon, DaemonParams
    from gdgaco_mav.companion.planning import RoutePlanner
    from gdgaco_mav.companion.runner import Runner
    from gdgaco_mav.config import load_vehicle
    from gdgaco_mav.geo.dem import load_terrain
    from gdgaco_mav.link.client import MissionClient
    from gdgaco_mav.world.traffic import TrafficTable

    profile = load_vehicle(args.vehicle)
    scale = args.time_scale
    link, cfg = open_link(args)
    with link:
        link.request_streams()
        client = MissionClient(link, params=cfg.link)
        t0 = time.monotonic()

        def clock() -> float:
            return (time.monotonic() - t0) * scale

        runner = Runner(None, link, client, None, clock=clock)  # daemon and table once the terrain is read
        runner.wait_position(timeout_s=max(args.timeout, 30.0))
        s = link.telemetry.state
        start = (s.lat_deg, s.lon_deg)
        terrain = load_terrain(args.dem, start_goal=(start, args.goal), margin_m=args.margin,
                               resolution_m=args.resolution)
        terrain.latlon_to_cell(*start, what="vehicle position")
        terrain.latlon_to_cell(*args.goal, what="--goal")
        frame = terrain.frame
        static: tuple = ()
        if args.obstacles:
            from gdgaco_mav.world.obstacle_file import load_obstacles

            static = tuple(load_obstacles(args.obstacles, frame, terrain))
        veh = profile.vehicle
        planner = RoutePlanner(terrain, profile, goal_latlon=args.goal,
                               home=(s.home_lat_deg, s.home_lon_deg, s.home_alt_amsl_m),
                               params=cfg.planner, threat=cfg.threat, static_obstacles=static,
                               autopilot=args.autopilot, seed=args.seed)
        daemon = Daemon(planner, to_local=frame.to_local, goal_xy=planner.goal_xy,
                        params=DaemonParams(threat=cfg.threat, vehicle_radius_m=veh.radius_m,
                                            clearance_m=veh.clearance_m, min_interval_s=args.replan_interval))
        runner.daemon = daemon
        runner.table = TrafficTable(frame, params=cfg.threat)
        t_run = time.monotonic()
        if args.arm_and_start:
            runner.run(max_time_s=args.max_time, until_mission=True)
            if daemon.active is not None:
                runner.arm_and_start(is_air=profile.is_air, is_ardupilot=s.is_ardupilot)
        left = None if args.max_time is None else max(0.0, args.max_time - (time.monotonic() - t_run))
        summary = runner.run(max_time_s=left)
    print(f"companion: {summary.state}, {summary.uploads} uploads ({summary.replans_uploaded} re-plans uploaded, "
          f"{summary.replans_rejected} rejected, {summary.uploads_failed} failed uploads)")
    if daemon.active is None:
        from gdgaco_mav.errors import NoPathError

        raise NoPathError(f"no mission uploaded: {daemon.hold_reason or 'stopped before a plan'}",
                          reason="no_mission")
    return 0 if summary.state == "done" else 1
