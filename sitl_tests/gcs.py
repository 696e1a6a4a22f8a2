"""A small raw-pymavlink ground station for the tests (bounded waits everywhere), and fake-clock helpers.

:class:`RawGcs` talks to a :class:`~sitl_tests.mock_autopilot.MockAutopilot` over its socket;
:class:`FakeClockGcs` drives an :class:`~sitl_tests.mock_core.AutopilotCore` directly with a fake
clock (no socket, no sleeping), for the timer behaviours (re-ask every second, cancel after 8 s).
"""

from __future__ import annotations

import math
import time
from typing import Callable, Iterable

from gdgaco_mav.link.mavlink import mavlink, mavutil
from gdgaco_mav.mission.items import MissionItem
from sitl_tests.mock_mission import ap_store

GCS_SYSID, GCS_COMPID = 255, 190


def item_int_msg(item: MissionItem, target_system: int = 1, target_component: int = 1) -> object:
    return mavlink.MAVLink_mission_item_int_message(
        target_system, target_component, item.seq, item.frame, item.command, item.current, item.autocontinue,
        item.param1, item.param2, item.param3, item.param4, item.x, item.y, item.z, item.mission_type)


def msg_to_item(msg: object) -> MissionItem:
    return MissionItem(seq=msg.seq, frame=msg.frame, command=msg.command, current=msg.current,
                       autocontinue=msg.autocontinue, param1=msg.param1, param2=msg.param2,
                       param3=msg.param3, param4=msg.param4, x=int(msg.x), y=int(msg.y), z=msg.z,
                       mission_type=msg.mission_type)


def route(n: int, *, lat0: float = 50.12, lon0: float = 8.50, step_deg: float = 0.0004, alt_m: float = 40.0,
          with_home: bool = True, frame: int = 6) -> list[MissionItem]:
    """A mission of ``n`` route waypoints (plus a home placeholder at seq 0 when ``with_home``)."""
    items = []
    if with_home:
        items.append(MissionItem(seq=0, frame=5, command=16, x=int(lat0 * 1e7), y=int(lon0 * 1e7), z=0.0))
    for i in range(n):
        lat = lat0 + step_deg * (i + 1)
        lon = lon0 + step_deg * ((i % 3) - 1)
        items.append(MissionItem(seq=len(items), frame=frame, command=16, x=int(round(lat * 1e7)),
                                 y=int(round(lon * 1e7)), z=alt_m + (i % 5)))
    return items


def as_read_back(item: MissionItem) -> MissionItem:
    """What ArduPilot stores and returns for a route item (AP_Mission's storage, ``ap_store``)."""
    return ap_store(item)


class RawGcs:
    """A pymavlink ground station (sysid 255, compid 190) with bounded waits."""

    def __init__(self, url: str, *, sysid: int = GCS_SYSID, compid: int = GCS_COMPID) -> None:
        self.conn = mavutil.mavlink_connection(url, source_system=sysid, source_component=compid)
        self.sysid, self.compid = sysid, compid
        self.mav = self.conn.mav
        self.log: list[object] = []

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> "RawGcs":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def heartbeat(self) -> None:
        self.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def wait_heartbeat(self, timeout_s: float = 5.0) -> object:
        self.heartbeat()  # makes a udpout peer known to a udpin autopilot
        return self.expect("HEARTBEAT", timeout_s=timeout_s)

    def for_me(self, msg: object) -> bool:
        ts = getattr(msg, "target_system", None)
        return ts is None or ts in (0, self.sysid)

    def expect(self, types: str | Iterable[str], *, timeout_s: float = 3.0,
               where: Callable[[object], bool] = lambda m: True, mine: bool = True) -> object | None:
        """The first message of ``types`` (for us, matching ``where``) within ``timeout_s``, else None."""
        types = {types} if isinstance(types, str) else set(types)
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            msg = self.conn.recv_match(blocking=True, timeout=min(left, 0.2))
            if msg is None:
                continue
            self.log.append(msg)
            if msg.get_type() in types and (not mine or self.for_me(msg)) and where(msg):
                return msg
        return None

    def collect(self, duration_s: float) -> list[object]:
        out = []
        deadline = time.monotonic() + duration_s
        while (left := deadline - time.monotonic()) > 0:
            msg = self.conn.recv_match(blocking=True, timeout=min(left, 0.2))
            if msg is not None and msg.get_type() != "BAD_DATA":
                out.append(msg)
        return out

    def command(self, command: int, *params: float, timeout_s: float = 3.0) -> object | None:
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.command_long_send(1, 1, command, 0, *p)
        return self.expect("COMMAND_ACK", timeout_s=timeout_s, where=lambda m: m.command == command)

    def request_streams(self, intervals: dict[int, float]) -> None:
        for mid, interval_s in intervals.items():
            ack = self.command(511, mid, interval_s * 1e6)
            assert ack is not None and ack.result == 0, f"SET_MESSAGE_INTERVAL {mid}: {ack}"

    # --- mission protocol (simple, no retries: the server behaviour is what is under test) ---
    def upload(self, items: list[MissionItem], *, timeout_s: float = 3.0) -> tuple[int | None, list[str]]:
        """Answer every request; returns (MISSION_ACK type or None, request message types seen)."""
        self.mav.mission_count_send(1, 1, len(items), 0)
        kinds = []
        while True:
            msg = self.expect(("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"), timeout_s=timeout_s)
            if msg is None:
                return None, kinds
            if msg.get_type() == "MISSION_ACK":
                return msg.type, kinds
            kinds.append(msg.get_type())
            self.mav.send(item_int_msg(items[msg.seq]))

    def download(self, *, timeout_s: float = 3.0) -> list[MissionItem] | None:
        self.mav.mission_request_list_send(1, 1, 0)
        count = self.expect("MISSION_COUNT", timeout_s=timeout_s)
        if count is None:
            return None
        items = []
        for seq in range(count.count):
            self.mav.mission_request_int_send(1, 1, seq, 0)
            msg = self.expect("MISSION_ITEM_INT", timeout_s=timeout_s, where=lambda m, s=seq: m.seq == s)
            if msg is None:
                return None
            items.append(msg_to_item(msg))
        self.mav.mission_ack_send(1, 1, 0, 0)
        return items


class FakeClockGcs:
    """Drives an :class:`AutopilotCore` directly: messages in, messages out, time advanced by hand."""

    def __init__(self, core: object, *, sysid: int = GCS_SYSID, compid: int = GCS_COMPID) -> None:
        self.core = core
        self.sysid, self.compid = sysid, compid
        self.now_s = 0.0
        self.out: list[tuple[float, object]] = []
        self.core.tick(self.now_s)

    def send(self, msg: object, *, sysid: int | None = None, compid: int | None = None) -> list[object]:
        got = self.core.handle(msg, sysid or self.sysid, compid or self.compid, self.now_s)
        msgs = [m for _, m in got]
        self.out += [(self.now_s, m) for m in msgs]
        return msgs

    def advance(self, seconds: float, step_s: float = 0.05) -> list[object]:
        msgs = []
        n = max(1, int(math.ceil(seconds / step_s - 1e-9)))
        for _ in range(n):
            self.now_s += seconds / n
            got = [m for _, m in self.core.tick(self.now_s)]
            self.out += [(self.now_s, m) for m in got]
            msgs += got
        return msgs

    def command(self, command: int, *params: float) -> object:
        p = list(params) + [0.0] * (7 - len(params))
        got = self.send(mavlink.MAVLink_command_long_message(1, 1, command, 0, *p))
        acks = [m for m in got if m.get_type() == "COMMAND_ACK"]
        assert acks, f"no COMMAND_ACK for {command}"
        return acks[0]

    def upload(self, items: list[MissionItem]) -> int | None:
        """A complete, prompt upload; returns the final MISSION_ACK type."""
        got = self.send(mavlink.MAVLink_mission_count_message(1, 1, len(items), 0))
        for _ in range(len(items) + 1):
            reqs = [m for m in got if m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT")]
            acks = [m for m in got if m.get_type() == "MISSION_ACK"]
            if acks:
                return acks[-1].type
            if not reqs:
                return None
            got = self.send(item_int_msg(items[reqs[-1].seq]))
        return None

    def fly_until(self, cond: Callable[[], bool], *, max_s: float, step_s: float = 0.1) -> bool:
        t_end = self.now_s + max_s
        while self.now_s < t_end:
            self.advance(step_s, step_s)
            if cond():
                return True
        return False
