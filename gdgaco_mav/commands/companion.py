"""``gdgaco-mav companion``: the companion-computer daemon (docs/companion.md, docs/service.md).

Connects to the autopilot (reconnecting with back-off), waits for the vehicle's position and
home, takes the intent (``--goal``, or the operator's mission on the vehicle with
``--goal-from-mission``), plans on the DEM tiles, uploads the mission (verified), then monitors
the ADS-B traffic and re-plans around threats until the vehicle reaches the end of the mission,
a signal (SIGTERM/SIGINT: stops between transfers) or ``--max-time``. Every event goes to the
log, to ``--events FILE.jsonl`` and, one line each, to stdout (docs/events.md). Everything can
be set in the ``[companion]`` section of ``--config``; options given here win.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from gdgaco_mav.commands._args import integer, latlon, positive
from gdgaco_mav.commands._trafficargs import add_traffic_arguments, with_traffic_args

log = logging.getLogger(__name__)


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "companion", help="run the companion daemon: plan, upload, monitor traffic, re-plan",
        description="Plan from the vehicle's position to --goal (or through the mission the operator uploaded, "
                    "--goal-from-mission) on DEM tiles, upload the mission with read-back verification, then watch "
                    "ADS-B traffic and re-plan around threats (a mission is never replaced by one that fails its own "
                    "checks). Settings: [companion] in --config; options given here override them.")
    p.add_argument("--connect", metavar="URL",
                   help="tcp:HOST:PORT, tcpin:HOST:PORT, udpin:HOST:PORT, udpout:HOST:PORT or a serial device")
    p.add_argument("--baud", type=int, default=57600, help="serial baud rate (default 57600)")
    p.add_argument("--config", metavar="FILE", help="TOML overriding config/default.toml ([companion], [link], ...)")
    p.add_argument("--timeout", type=positive("seconds"), default=10.0, metavar="S",
                   help="how long to wait for the vehicle's heartbeat per attempt (default 10 s)")
    p.add_argument("--dem", nargs="+", metavar="FILE", help="DEM file(s): SRTM .hgt or GeoTIFF")
    goal = p.add_mutually_exclusive_group()
    goal.add_argument("--goal", type=latlon, metavar="LAT,LON", help="goal (decimal degrees)")
    goal.add_argument("--goal-from-mission", action="store_true", default=None,
                      help="read the mission on the vehicle (uploaded from QGC / Mission Planner): its waypoints are "
                           "via points, its last position the goal; replace it by the planned route through them")
    p.add_argument("--vehicle", help="vehicle profile: ugv, copter or a .toml file (default ugv)")
    p.add_argument("--autopilot", choices=("auto", "ardupilot", "px4"),
                   help="mission conventions (default auto: from the heartbeat)")
    p.add_argument("--obstacles", metavar="FILE", help="static obstacles (TOML, docs/scenarios.md)")
    p.add_argument("--margin", type=positive(), metavar="M", help="terrain margin around the route, metres (2000)")
    p.add_argument("--resolution", type=positive(), metavar="M", help="grid spacing in metres (default native)")
    p.add_argument("--seed", type=integer(0), help="random seed of GDGACO (default 0)")
    p.add_argument("--max-time", type=positive("seconds"), metavar="S", help="stop after S seconds (wall clock)")
    p.add_argument("--replan-interval", type=positive("seconds"), metavar="S",
                   help="least time between two re-plan attempts (default 2 s)")
    p.add_argument("--arm-and-start", action="store_true", default=None,
                   help="after the first upload: arm and start the mission (SITL and tests)")
    p.add_argument("--dry-run", action="store_true", default=None,
                   help="plan, check and record events; write nothing to the vehicle")
    p.add_argument("--events", metavar="FILE.jsonl", help="append every event as a JSON line (docs/events.md)")
    p.add_argument("--state-dir", metavar="DIR", help="lock, last mission, signing timestamp, energy model "
                                                      "(default $STATE_DIRECTORY or ~/.local/state/gdgaco-mav)")
    p.add_argument("--quiet", action="store_true", help="no event lines on stdout (the summary line stays)")
    p.add_argument("--time-scale", type=positive(), default=1.0, help=argparse.SUPPRESS)  # simulators' speed-up
    add_traffic_arguments(p)
    return p


def _path(value: str, base: Path | None) -> str:
    if not value:
        return value
    p = Path(value).expanduser()
    return str(p if p.is_absolute() or base is None else base / p)


def options(args: argparse.Namespace, cfg) -> "ServiceOptions":
    """``[companion]`` of the config, overridden by the options given; relative paths in the
    config file are taken from its directory."""
    from gdgaco_mav.commands._args import latlon as parse_latlon
    from gdgaco_mav.companion.supervisor import ServiceOptions
    from gdgaco_mav.errors import UsageError

    c = cfg.companion
    base = Path(args.config).resolve().parent if args.config else None

    def pick(arg, conf):
        return conf if arg is None else arg

    connect = args.connect or c.connect
    if not connect:
        raise UsageError("--connect URL is required (or [companion] connect in --config)")
    dem = tuple(args.dem) if args.dem else tuple(_path(d, base) for d in c.dem)
    if not dem:
        raise UsageError("--dem FILE... is required (or [companion] dem in --config)")
    from_mission = bool(pick(args.goal_from_mission, c.goal_from_mission)) and args.goal is None
    goal = args.goal
    if goal is None and not from_mission:
        if not c.goal:
            raise UsageError("--goal LAT,LON or --goal-from-mission is required (or [companion] goal in --config)")
        try:
            goal = parse_latlon(c.goal)
        except argparse.ArgumentTypeError as exc:
            raise UsageError(f"[companion] goal: {exc}") from None
    vehicle = args.vehicle or (c.vehicle if not c.vehicle.endswith(".toml") else _path(c.vehicle, base))
    max_time = pick(args.max_time, c.max_time_s or None)
    return ServiceOptions(
        connect=connect, dem=dem, goal=goal, goal_from_mission=from_mission, vehicle=vehicle,
        autopilot=pick(args.autopilot, c.autopilot), obstacles=args.obstacles or _path(c.obstacles, base),
        margin_m=pick(args.margin, c.margin_m), resolution_m=pick(args.resolution, c.resolution_m or None),
        seed=pick(args.seed, c.seed), tick_s=c.tick_s, replan_interval_s=pick(args.replan_interval, c.replan_interval_s),
        max_time_s=max_time, arm_and_start=bool(pick(args.arm_and_start, c.arm_and_start)),
        dry_run=bool(pick(args.dry_run, c.dry_run)), statustext=c.statustext,
        statustext_interval_s=c.statustext_interval_s, reconnect_initial_s=c.reconnect_initial_s,
        reconnect_max_s=c.reconnect_max_s, reconnect_give_up_s=c.reconnect_give_up_s,
        position_interval_s=c.position_interval_s, energy_calibration=c.energy_calibration,
        energy_min_samples=c.energy_min_samples, energy_forgetting=c.energy_forgetting,
        heartbeat_timeout_s=args.timeout, baud=args.baud, time_scale=args.time_scale)


def run(args: argparse.Namespace) -> int:
    from gdgaco_mav.companion.events import EventLog, format_event
    from gdgaco_mav.companion.service import StateDir, StopFlag, VehicleLock, default_state_dir
    from gdgaco_mav.companion.supervisor import CompanionService
    from gdgaco_mav.config import load_config
    from gdgaco_mav.errors import EXIT_UNFINISHED, NoPathError

    cfg = with_traffic_args(load_config(args.config), args)
    opts = options(args, cfg)
    c = cfg.companion
    base = Path(args.config).resolve().parent if args.config else None
    state = StateDir(args.state_dir or _path(c.state_dir, base) or default_state_dir())
    events_file = args.events or _path(c.events, base) or None
    stop = StopFlag().install()
    events = EventLog(events_file)
    if not args.quiet:
        def show(rec: dict) -> None:
            print(format_event(rec), flush=True)

        events.add_listener(show)
    try:
        with VehicleLock(state.path, cfg.link.target_system):
            svc = CompanionService(opts, cfg, state=state, events=events, stop=stop)
            try:
                svc.run()
            except Exception as exc:
                events("error", what=type(exc).__name__, error=str(exc))
                raise
            finally:
                svc.close()
    finally:
        stop.restore()
        events.close()
    d = svc.daemon
    r = svc.runner
    if d is None:
        print(f"companion: stopped ({svc.stop_reason}) before a plan", file=sys.stderr)
        return 0 if svc.stop_reason.startswith("signal") else EXIT_UNFINISHED
    c = d.counters
    print(f"companion: {d.state.value}, {r.uploads} uploads ({c.replans_uploaded} re-plans uploaded, "
          f"{c.replans_rejected} rejected, {c.uploads_failed} failed uploads)"
          + (" [dry run: nothing written]" if opts.dry_run else ""))
    if d.active is None:
        why = d.hold_reason or (f"a plan was made but all {c.uploads_failed} uploads of it failed (the log says why)"
                                if c.uploads_failed else "stopped before a plan")
        raise NoPathError(f"no mission uploaded: {why}", reason="no_mission")
    if svc.stop_reason.startswith("signal"):
        return 0
    return 0 if d.state.value == "done" else EXIT_UNFINISHED
