"""What the real-SITL tests do, the same for ArduCopter and Rover."""

from __future__ import annotations

import re
import time
from dataclasses import dataclass, replace
from pathlib import Path

from gdgaco_mav.cli import main
from gdgaco_mav.config import load_vehicle
from gdgaco_mav.link.client import MissionClient
from gdgaco_mav.link.connection import MavlinkLink
from gdgaco_mav.link.vehicle import VehicleControl
from gdgaco_mav.link.verify import readback_differences
from gdgaco_mav.mission.files import read_mission
from gdgaco_mav.mission.items import MAV_CMD_NAV_WAYPOINT, deg_to_e7
from sitl_tests.real.conftest import DEM_PATH
from sitl_tests.real.sitl import RealSitl, Sample
from sitl_tests.real.track import Clearance, Dem, between, distance_m, ground_speeds, least_clearance


def plan_upload_download(sitl: RealSitl, tmp: Path, *, vehicle: str, start: tuple[float, float],
                         goal: tuple[float, float], fmt: str, frame: str) -> list[str]:
    """``gdgaco-mav plan`` → ``upload --verify`` → ``download``; the read-back differences (empty = equal)."""
    path = tmp / f"m-{frame}.{fmt}"
    assert main(["plan", "--dem", str(DEM_PATH), "--start", f"{start[0]},{start[1]}", "--goal", f"{goal[0]},{goal[1]}",
                 "--vehicle", vehicle, "--alt-frame", frame, "--margin", "500", "--out", str(path), "-q"]) == 0
    assert main(["upload", "--connect", sitl.product_url, str(path), "--verify", "--timeout", "30"]) == 0
    back = tmp / f"back-{frame}.{fmt}"
    assert main(["download", "--connect", sitl.product_url, "--out", str(back)]) == 0
    sent, got = read_mission(path), read_mission(back)
    return readback_differences(list(sent.items), list(got.items), autopilot="ardupilot")


@dataclass(frozen=True, slots=True)
class Flight:
    code: int
    summary: str
    route: list[Sample]  #: GLOBAL_POSITION_INT from the take-off item reached to the last waypoint reached
    clearance: Clearance
    speed_p50_m_s: float
    end_to_goal_m: float
    wall_s: float


def fly_companion(sitl: RealSitl, capsys, dem: Dem, *, vehicle: str, goal: tuple[float, float],
                  max_time_s: float = 150.0, extra: tuple[str, ...] = ()) -> Flight:
    """``gdgaco-mav companion --arm-and-start`` from start to its end; what SITL reported meanwhile."""
    mon = sitl.monitor
    mon.reset_battery()
    time.sleep(0.5)
    t0 = time.time()
    code = main(["companion", "--connect", sitl.product_url, "--dem", str(DEM_PATH), "--goal", f"{goal[0]},{goal[1]}",
                 "--vehicle", vehicle, "--arm-and-start", "--max-time", f"{max_time_s:g}", "--margin", "600",
                 *extra])
    out = capsys.readouterr().out
    m = re.search(r"^companion: .*$", out, re.M)
    time.sleep(1.0)  # SERIAL0 may bring the last MISSION_ITEM_REACHED a moment after the product's port
    reached = [(w, s) for w, s in list(mon.reached) if w >= t0]
    assert reached, f"the vehicle reached no mission item: {out[-2000:]}"
    t_first = reached[0][0] if load_vehicle(vehicle).is_air else t0
    t_last = max(reached, key=lambda r: r[1])[0]
    route = between(mon.samples_since(0), t_first, t_last)
    assert route, f"no position between the take-off and the last waypoint (reached {reached}): {out[-3000:]}"
    speeds = ground_speeds(route)
    end = route[-1]
    return Flight(code=code, summary=m.group(0) if m else out[-500:], route=route,
                  clearance=least_clearance(route, dem), speed_p50_m_s=float(sorted(speeds)[len(speeds) // 2]),
                  end_to_goal_m=distance_m(end.lat_deg, end.lon_deg, goal[0], goal[1]), wall_s=time.time() - t0)


@dataclass(frozen=True, slots=True)
class Replacement:
    plan_ranges: tuple
    items_written: int
    transfer_s: float
    restarts: int
    reached_new_wp_m: float  #: distance from the vehicle to the new waypoint when it reported it reached


def replace_in_flight(sitl: RealSitl, *, vehicle: str, moved_by_deg: tuple[float, float] = (-0.001, 0.002)) -> Replacement:
    """Plan → upload → start; while it flies to its first waypoint, move that waypoint and the next
    (``MissionClient.replace``: partial writes); the vehicle must fly to the new waypoint."""
    start = sitl.home[:2]
    goal = (start[0] + 0.006, start[1] + 0.008) if vehicle == "copter" else (start[0] + 0.0012, start[1] + 0.0016)
    tmp = sitl.workdir / "replace"
    tmp.mkdir(exist_ok=True)
    path = tmp / "m.plan"
    assert main(["plan", "--dem", str(DEM_PATH), "--start", f"{start[0]},{start[1]}", "--goal", f"{goal[0]},{goal[1]}",
                 "--vehicle", vehicle, "--margin", "500", "--out", str(path), "-q"]) == 0
    mission = read_mission(path)
    with MavlinkLink.open(sitl.product_url) as link:
        link.wait_heartbeat(30)
        link.request_streams()
        client, vc = MissionClient(link), VehicleControl(link)
        client.upload(mission, verify=True)
        vc.start_mission(client, mission, is_air=vehicle == "copter")
        first_wp = next(it.seq for it in mission.items[1:] if it.command == MAV_CMD_NAV_WAYPOINT)  # 0 is home
        end = time.time() + 60
        while time.time() < end and link.telemetry.state.mission_seq != first_wp:
            vc.wait(0.2)
        vc.wait(1.0)
        dlat, dlon = moved_by_deg
        moved = [replace(it, x=it.x + deg_to_e7(dlat), y=it.y + deg_to_e7(dlon)) if it.seq == first_wp else it
                 for it in mission.items]
        t_mark = time.time()
        client.replace(moved, current_seq=link.telemetry.state.mission_seq)
        transfer_s = time.time() - t_mark
        client.verify(moved)
        plan = client.last_replace
        target = moved[first_wp]
        end = time.time() + 90
        while time.time() < end and not any(w >= t_mark and s == first_wp for w, s in list(sitl.monitor.reached)):
            vc.wait(0.2)
        at = [w for w, s in list(sitl.monitor.reached) if w >= t_mark and s == first_wp]
        assert at, "the replaced waypoint was never reached"
        pos = min(sitl.monitor.samples_since(0), key=lambda s: abs(s.t_wall - at[0]))
        vc.set_mode("RTL" if vehicle == "copter" else "HOLD", is_air=vehicle == "copter")
    restarts = sum(1 for t in sitl.monitor.texts_since(t_mark - 0.05) if "restarted command" in t)
    return Replacement(plan_ranges=plan.ranges, items_written=plan.items_written, transfer_s=transfer_s,
                       restarts=restarts,
                       reached_new_wp_m=distance_m(pos.lat_deg, pos.lon_deg, target.x / 1e7, target.y / 1e7))
