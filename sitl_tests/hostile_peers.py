"""Hostile MAVLink peers on a loopback TCP port: what a broken or malicious autopilot might do.

Each :class:`Behaviour` answers the mission protocol in its own wrong way; :class:`HostilePeer`
serves one on ``tcp:127.0.0.1:<free port>`` in a thread, sending an ArduCopter HEARTBEAT at
1 Hz and a position on the shipped Taunus crop at 5 Hz (so the commands get as far as the
transfer, and the companion as far as planning). The sane parts reuse
:class:`tests.link._peers.ArduPilotLikeServer`.

Behaviours (``BEHAVIOURS``): random bytes, never answers, re-requests forever, out-of-range
requests and items, an ACK with every MAV_MISSION_RESULT error, closes mid-transfer, floods
traffic (while otherwise answering correctly), sends items no upload would accept.
"""

from __future__ import annotations

import math
import random
import socket
import threading
import time
from typing import Any

from gdgaco_mav.link.mavlink import mavlink, new_codec
from gdgaco_mav.link.transfer import item_to_msg
from gdgaco_mav.mission.items import MissionItem
from tests.link._peers import ArduPilotLikeServer

VEHICLE = (1, 1)
#: where the peer says it is: on the shipped crop (gdgaco_mav/data), as the demo's start
LAT_DEG, LON_DEG, ALT_AMSL_M = 50.20, 8.47, 300.0
HOME = MissionItem(seq=0, frame=0, command=16, x=int(LAT_DEG * 1e7), y=int(LON_DEG * 1e7), z=ALT_AMSL_M)
CLOSE = object()  #: a behaviour returns this to drop the connection


def _stocked_server() -> ArduPilotLikeServer:
    """An ArduPilot-like server already holding home and four waypoints (something to download)."""
    server = ArduPilotLikeServer(home=HOME)
    server.items = [HOME] + [MissionItem(seq=i, frame=3, command=16, x=HOME.x + 1000 * i, y=HOME.y, z=30.0)
                             for i in range(1, 5)]
    return server


def _to(msg: Any) -> tuple[int, int]:
    return msg.get_srcSystem(), msg.get_srcComponent()


class Behaviour:
    """Answers to one peer's messages; ``on_tick`` runs every 10 ms."""

    name = "base"

    def __init__(self, rng: random.Random) -> None:
        self.rng = rng

    def on_message(self, now: float, msg: Any) -> list[Any]:
        return []

    def on_tick(self, now: float) -> list[Any]:
        return []


class RandomBytes(Behaviour):
    """Bursts of random bytes between the heartbeats; never a mission answer."""

    name = "random_bytes"

    def on_tick(self, now: float) -> list[Any]:
        return [bytes(self.rng.getrandbits(8) for _ in range(self.rng.randint(1, 300)))]


class Silent(Behaviour):
    """Heartbeats and positions, but never a word of the mission protocol."""

    name = "never_answers"


class RerequestForever(Behaviour):
    """Upload: asks for item 0 after every message. Download: sends item 0 whatever is asked."""

    name = "rerequests_forever"

    def on_message(self, now: float, msg: Any) -> list[Any]:
        kind, (s, c) = msg.get_type(), _to(msg)
        if kind in ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM"):
            return [mavlink.MAVLink_mission_request_message(s, c, 0, 0)] * 3
        if kind == "MISSION_REQUEST_LIST":
            return [mavlink.MAVLink_mission_count_message(s, c, 3, 0)]
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return [item_to_msg(HOME, s, c)] * 3
        return []


class OutOfRange(Behaviour):
    """Requests items past the count (and 65535); a download's items carry seq the count excludes."""

    name = "out_of_range"

    def on_message(self, now: float, msg: Any) -> list[Any]:
        kind, (s, c) = msg.get_type(), _to(msg)
        if kind in ("MISSION_COUNT", "MISSION_ITEM_INT"):
            n = getattr(msg, "count", 0)
            return [mavlink.MAVLink_mission_request_int_message(s, c, q, 0) for q in (n + 5, 65535, 60000)]
        if kind == "MISSION_REQUEST_LIST":
            return [mavlink.MAVLink_mission_count_message(s, c, 3, 0)]
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            out = []
            for q in (7, 65535, 3):
                it = MissionItem(seq=q, frame=3, command=16, x=HOME.x, y=HOME.y, z=20.0)
                out.append(item_to_msg(it, s, c))
            return out
        return []


class AckEveryError(Behaviour):
    """Answers every mission message with MISSION_ACK, cycling through every error (and 200)."""

    name = "acks_every_error"
    ERRORS = list(range(1, 16)) + [200]

    def __init__(self, rng: random.Random) -> None:
        super().__init__(rng)
        self.k = 0

    def on_message(self, now: float, msg: Any) -> list[Any]:
        if not msg.get_type().startswith("MISSION_"):
            return []
        s, c = _to(msg)
        self.k += 1
        return [mavlink.MAVLink_mission_ack_message(s, c, self.ERRORS[self.k % len(self.ERRORS)], 0)]


class CloseMidTransfer(Behaviour):
    """A correct server that drops the connection after the second item either way."""

    name = "closes_mid_transfer"

    def __init__(self, rng: random.Random) -> None:
        super().__init__(rng)
        self.server = _stocked_server()
        self.items = 0

    def on_message(self, now: float, msg: Any) -> list[Any]:
        kind = msg.get_type()
        if kind in ("MISSION_ITEM_INT", "MISSION_REQUEST_INT"):
            self.items += 1
            if self.items > 2:
                return [CLOSE]
        return self.server.on_message(now, msg)

    def on_tick(self, now: float) -> list[Any]:
        return self.server.on_tick(now)


class Flood(Behaviour):
    """A correct server buried in traffic: ADS-B from 50 aircraft, foreign heartbeats, mission
    messages for another ground station, at ~2 000 messages per second."""

    name = "floods_traffic"

    def __init__(self, rng: random.Random) -> None:
        super().__init__(rng)
        self.server = _stocked_server()

    def on_message(self, now: float, msg: Any) -> list[Any]:
        return self.server.on_message(now, msg)

    def on_tick(self, now: float) -> list[Any]:
        out = self.server.on_tick(now)
        r = self.rng
        for _ in range(20):
            k = r.randrange(4)
            if k == 0:
                out.append(mavlink.MAVLink_adsb_vehicle_message(
                    r.randrange(1, 2**24), int((LAT_DEG + r.uniform(-0.05, 0.05)) * 1e7),
                    int((LON_DEG + r.uniform(-0.05, 0.05)) * 1e7), 0, r.randrange(0, 3_000_000),
                    r.randrange(36000), r.randrange(30000), r.randrange(-3000, 3000), b"FLOOD", 0, 1, 0x1F, 0))
            elif k == 1:
                out.append(("foreign", mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 3, 3), r.randrange(2, 250)))
            elif k == 2:  # a mission request for another ground station
                out.append(mavlink.MAVLink_mission_request_int_message(254, 190, r.randrange(5), 0))
            else:
                out.append(mavlink.MAVLink_mission_ack_message(254, 190, r.randrange(16), 0))
        return out


class BadItems(Behaviour):
    """A download whose items no upload would accept: latitude 200°, frame 200, command 60000,
    a MISSION_ITEM with a NaN position."""

    name = "sends_bad_items"

    def __init__(self, rng: random.Random) -> None:
        super().__init__(rng)
        self.server = ArduPilotLikeServer(home=HOME)
        self.variant = rng.randrange(4)

    def on_message(self, now: float, msg: Any) -> list[Any]:
        kind, (s, c) = msg.get_type(), _to(msg)
        if kind == "MISSION_REQUEST_LIST":
            return [mavlink.MAVLink_mission_count_message(s, c, 3, 0)]
        if kind == "MISSION_REQUEST_INT":
            if msg.seq == 0:
                return [item_to_msg(HOME, s, c)]
            if self.variant == 3:
                return [mavlink.MAVLink_mission_item_message(s, c, msg.seq, 3, 16, 0, 1, 0, 0, 0, 0,
                                                             math.nan, math.nan, 20.0, 0)]
            bad = [dict(x=2_000_000_000), dict(frame=200), dict(command=60000)][self.variant]
            it = dict(seq=msg.seq, frame=3, command=16, x=HOME.x, y=HOME.y, z=20.0) | bad
            return [item_to_msg(MissionItem(**it), s, c)]
        return self.server.on_message(now, msg)


BEHAVIOURS: dict[str, type[Behaviour]] = {b.name: b for b in (
    RandomBytes, Silent, RerequestForever, OutOfRange, AckEveryError, CloseMidTransfer, Flood, BadItems)}


class HostilePeer:
    """Serve one behaviour on a free loopback TCP port (connections accepted one after another)."""

    def __init__(self, behaviour: str, *, seed: int = 0) -> None:
        self.rng = random.Random(seed)
        self.behaviour = BEHAVIOURS[behaviour](self.rng)
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.listener.bind(("127.0.0.1", 0))
        self.listener.listen(4)
        self.listener.settimeout(0.05)
        self.port = self.listener.getsockname()[1]
        self.url = f"tcp:127.0.0.1:{self.port}"
        self.codec = new_codec(*VEHICLE)
        self.stop_event = threading.Event()
        self.received = 0
        self.sent = 0
        self.thread = threading.Thread(target=self._serve, daemon=True, name=f"hostile-{behaviour}")

    def __enter__(self) -> "HostilePeer":
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop_event.set()
        self.thread.join(timeout=5)
        self.listener.close()

    def _pack(self, m: Any) -> bytes:
        if isinstance(m, bytes):
            return m
        if isinstance(m, tuple) and m[0] == "foreign":
            return m[1].pack(new_codec(m[2], 1))
        return m.pack(self.codec)

    def _serve(self) -> None:
        while not self.stop_event.is_set():
            try:
                conn, _ = self.listener.accept()
            except (TimeoutError, socket.timeout):
                continue
            except OSError:
                return
            with conn:
                self._session(conn)

    def _session(self, conn: socket.socket) -> None:
        conn.settimeout(0.01)
        next_hb = next_pos = 0.0
        while not self.stop_event.is_set():
            now = time.monotonic()
            out: list[Any] = []
            if now >= next_hb:
                next_hb = now + 1.0
                out.append(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR,
                                                             mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                             mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0, 3, 3))
            if now >= next_pos:
                next_pos = now + 0.2
                out.append(mavlink.MAVLink_global_position_int_message(
                    int(now * 1000) % 2**32, HOME.x, HOME.y, int(ALT_AMSL_M * 1000), 0, 0, 0, 0, 0))
                out.append(mavlink.MAVLink_home_position_message(HOME.x, HOME.y, int(ALT_AMSL_M * 1000),
                                                                 0, 0, 0, [1, 0, 0, 0], 0, 0, 0))
            try:
                data = conn.recv(65536)
                if not data:
                    return  # the client closed
            except (TimeoutError, socket.timeout):
                data = b""
            except OSError:
                return
            for msg in self.codec.parse_buffer(data) or []:
                if msg.get_type() == "BAD_DATA":
                    continue
                self.received += 1
                out += self.behaviour.on_message(now, msg)
            out += self.behaviour.on_tick(now)
            if any(m is CLOSE for m in out):
                conn.shutdown(socket.SHUT_RDWR)
                return
            try:
                payload = b"".join(self._pack(m) for m in out)
                if payload:
                    conn.sendall(payload)
                    self.sent += len(out)
            except OSError:
                return
