"""A second ground station while the product replaces the mission in flight (real SITL and fake).

:func:`gcs_sees_replacement` connects the product (``MissionClient`` + ``VehicleControl`` on one
link) and a plain pymavlink "GCS" (system 255, another link, asking for MISSION_CURRENT the way
Mission Planner does: REQUEST_DATA_STREAM EXTENDED_STATUS at 2 Hz). The product uploads a straight
mission (home, take-off, six waypoints 150 m apart), starts it and, while it flies in AUTO:

1. changes the last waypoint (same item count: a partial write) and says so with the daemon's
   own STATUSTEXT (``text_for`` of an upload event, sent on the product's link);
2. appends a waypoint (the count grows: a partial write at the end).

The GCS feeds everything it receives to a :class:`MissionChangeWatcher`, then downloads the
mission. The result says which change signals the GCS got after each step and whether its
download is the product's final mission (ArduPilot's read-back rules applied).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field, replace

from gdgaco_mav.companion.gcs import PREFIX, MissionChangeWatcher, text_for
from gdgaco_mav.link.client import MissionClient
from gdgaco_mav.link.connection import MavlinkLink
from gdgaco_mav.link.mavlink import mavutil
from gdgaco_mav.link.telemetry import statustext_message
from gdgaco_mav.link.vehicle import VehicleControl
from gdgaco_mav.link.verify import readback_differences
from gdgaco_mav.mission.items import MissionItem, deg_to_e7
from sitl_tests.gcs import RawGcs

GCS_SYSID, GCS_COMPID = 255, 190
FOREIGN = ("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK", "MISSION_ITEM_INT", "MISSION_COUNT", "COMMAND_ACK")


@dataclass
class GcsView:
    kinds_after_same_count: set[str] = field(default_factory=set)
    kinds_after_grow: set[str] = field(default_factory=set)
    texts: list[str] = field(default_factory=list)
    #: the product's transfer and command answers seen here (MISSION_REQUEST/ACK/ITEM_INT, COMMAND_ACK
    #: for another system): ArduPilot sends them on the asking link only
    foreign_answers: int = 0
    download_differences: list[str] | None = None
    downloaded: int = 0
    final: int = 0
    error: str | None = None


def straight_mission(lat_deg: float, lon_deg: float, *, n_wp: int = 6, step_m: float = 150.0,
                     alt_m: float = 80.0) -> list[MissionItem]:
    items = [MissionItem(seq=0, frame=0, command=16, x=deg_to_e7(lat_deg), y=deg_to_e7(lon_deg), z=0.0),
             MissionItem(seq=1, frame=3, command=22, x=0, y=0, z=alt_m)]
    for i in range(n_wp):
        north = step_m * (i + 1)
        items.append(MissionItem(seq=len(items), frame=3, command=16, x=deg_to_e7(lat_deg + north / 111_320.0),
                                 y=deg_to_e7(lon_deg), z=alt_m))
    return items


def gcs_sees_replacement(product_url: str, gcs_url: str, *, settle_s: float = 2.0, alt_m: float = 80.0,
                         timeout_s: float = 90.0) -> GcsView:
    view = GcsView()
    watcher = MissionChangeWatcher()
    station = RawGcs(gcs_url, sysid=GCS_SYSID, compid=GCS_COMPID)
    gcs = station.conn
    lock = threading.Lock()
    phase = {"name": "before", "done": False}
    final: list[MissionItem] = []

    def product() -> None:
        try:
            with MavlinkLink.open(product_url) as link:
                link.wait_heartbeat(30)
                link.request_streams()
                client, vc = MissionClient(link), VehicleControl(link)
                vc.wait_position_and_home(60)
                home = link.telemetry.state
                items = straight_mission(home.home_lat_deg, home.home_lon_deg, alt_m=alt_m)
                client.upload(items, verify=True)
                vc.start_mission(client, items, is_air=True)
                end = time.monotonic() + timeout_s
                seq = lambda: link.telemetry.state.mission_seq  # noqa: E731  (the state is replaced, not updated)
                while time.monotonic() < end and (seq() or 0) < 2:
                    vc.wait(0.2)
                vc.wait(0.5)
                moved = [replace(it, y=it.y + deg_to_e7(0.001)) if it.seq == len(items) - 1 else it for it in items]
                with lock:
                    phase["name"] = "same_count"
                client.replace(moved, current_seq=seq())
                text, severity = text_for({"event": "upload", "result": "ok", "reason": "replan",
                                           "items": len(moved)})
                link.send(statustext_message(PREFIX + text, severity))
                vc.wait(settle_s)
                last = moved[-1]
                grown = moved + [replace(last, seq=len(moved), x=last.x + deg_to_e7(150.0 / 111_320.0))]
                with lock:
                    phase["name"] = "grow"
                client.replace(grown, current_seq=seq())
                vc.wait(settle_s)
                final.extend(grown)
                vc.set_mode("RTL", is_air=True)
        except Exception as exc:  # the GCS side reports it
            view.error = repr(exc)
        finally:
            with lock:
                phase["done"] = True

    try:
        gcs.wait_heartbeat(timeout=30)
        gcs.mav.request_data_stream_send(1, 1, mavutil.mavlink.MAV_DATA_STREAM_EXTENDED_STATUS, 2, 1)
        th = threading.Thread(target=product, name="product", daemon=True)
        th.start()
        last_hb = 0.0
        while True:
            with lock:
                done = phase["done"]
            if done:
                break
            if time.monotonic() - last_hb > 1.0:
                gcs.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                last_hb = time.monotonic()
            m = gcs.recv_match(blocking=True, timeout=0.1)
            if m is None or m.get_type() == "BAD_DATA":
                continue
            with lock:  # the phase when the message arrived (the product may have moved on meanwhile)
                name = phase["name"]
            sig = watcher.update(time.monotonic(), m)
            if m.get_type() == "STATUSTEXT":
                view.texts.append(m.text)
            if m.get_type() in FOREIGN and getattr(m, "target_system", GCS_SYSID) != GCS_SYSID:
                view.foreign_answers += 1
            if sig is not None and name == "same_count":
                view.kinds_after_same_count.add(sig.kind)
            elif sig is not None and name == "grow":
                view.kinds_after_grow.add(sig.kind)
        th.join(timeout=5)
        if view.error is None:
            got = station.download()
            assert got is not None, "the station's download did not complete"
            view.downloaded, view.final = len(got), len(final)
            view.download_differences = readback_differences(final, got, autopilot="ardupilot")
    finally:
        station.close()
    return view


def request_answers(url: str, msg_ids=(0, 148, 242, 9999), params=("MIS_TOTAL", "NO_SUCH_PARAM"),
                    wait_s: float = 1.0) -> dict:
    """What an autopilot answers a station's MAV_CMD_REQUEST_MESSAGE (per id: the COMMAND_ACK result
    and whether the message came within ``wait_s``) and PARAM_REQUEST_READ (per name: the
    (value, type, index) of the PARAM_VALUE, or None)."""
    station = RawGcs(url, sysid=GCS_SYSID, compid=GCS_COMPID)
    gcs = station.conn
    out: dict = {}
    try:
        gcs.wait_heartbeat(timeout=30)
        for mid in msg_ids:
            gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, 0, mid, 0, 0, 0, 0, 0, 0)
            ack, came = None, False
            end = time.monotonic() + wait_s
            while time.monotonic() < end and not (ack is not None and came):
                m = gcs.recv_match(blocking=True, timeout=0.05)
                if m is None or m.get_srcSystem() != 1 or m.get_srcComponent() != 1:
                    continue
                if m.get_type() == "COMMAND_ACK" and m.command == mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE:
                    ack = m.result
                elif m.get_msgId() == mid:
                    came = True
            out[mid] = (ack, came)
        for name in params:
            gcs.mav.param_request_read_send(1, 1, name.encode(), -1)
            got = None
            end = time.monotonic() + wait_s
            while time.monotonic() < end and got is None:
                m = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.05)
                if m is not None and m.param_id == name:
                    got = (m.param_value, m.param_type, m.param_index)
            out[name] = got
    finally:
        station.close()
    return out
