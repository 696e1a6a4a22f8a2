"""Test peers for the link: a wire of two real MAVLink 2 codecs, an ArduPilot-like mission server
with no I/O, a deterministic lossy event simulation, and a socket thread serving the same server.

The server follows what ArduPilot 4.7 SITL does on the wire (``../shared/captures``): it asks
with MISSION_REQUEST, answers a wrong seq with INVALID_SEQUENCE and re-asks after 1 s, cancels
an upload after 8 s without answers, rejects a second uploader with DENIED, returns item 0 as
home in frame 0 and the ``_INT`` frames as their float twins on read-back.
"""

from __future__ import annotations

import heapq
import math
import random
import socket
import threading
import time
from dataclasses import replace
from typing import Any

from gdgaco_mav.link.mavlink import mavlink, new_codec
from gdgaco_mav.link.transfer import item_from_msg, item_to_msg
from gdgaco_mav.link.verify import stored_item
from gdgaco_mav.mission.items import MissionItem

GCS = (255, 190)
VEHICLE = (1, 1)
HOME = MissionItem(seq=0, frame=0, command=16, x=-353632610, y=1491652299, z=584.0899658203125)  # float32, as on the wire


class Wire:
    """Encode with the sender's codec, decode with the receiver's: messages get real headers."""

    def __init__(self, gcs: tuple[int, int] = GCS, vehicle: tuple[int, int] = VEHICLE) -> None:
        self.gcs = new_codec(*gcs)
        self.vehicle = new_codec(*vehicle)

    def _through(self, src: Any, dst: Any, msg: Any) -> Any:
        out = dst.parse_buffer(msg.pack(src))
        assert out and len(out) == 1, "one message in, one out"
        return out[0]

    def to_gcs(self, msg: Any) -> Any:
        return self._through(self.vehicle, self.gcs, msg)

    def to_vehicle(self, msg: Any) -> Any:
        return self._through(self.gcs, self.vehicle, msg)

    def from_other(self, msg: Any, sysid: int, compid: int) -> Any:
        return self._through(new_codec(sysid, compid), self.gcs, msg)


def waypoints(n: int, *, ardupilot: bool = True) -> list[MissionItem]:
    """``n`` items: a home placeholder (ArduPilot) and waypoints in frame 6 around Canberra SITL."""
    items = []
    for i in range(n):
        if ardupilot and i == 0:
            items.append(MissionItem(seq=0, frame=5, command=16, x=HOME.x, y=HOME.y, z=0.0))
        else:
            items.append(MissionItem(seq=i, frame=6, command=16, param4=math.nan if i % 3 == 0 else 0.0,
                                     x=-353632610 + 1000 * i, y=1491652299 + 700 * (i % 7),
                                     z=20.0 + 0.25 * i))
    return items


class ArduPilotLikeServer:
    """An in-memory mission server; ``on_message``/``on_tick`` return messages for the GCS."""

    REREQUEST_S = 1.0
    UPLOAD_TIMEOUT_S = 8.0

    def __init__(self, *, max_items: int = 700, home: MissionItem = HOME, nack_seq: int | None = None,
                 nack_result: int = mavlink.MAV_MISSION_INVALID_PARAM5_X, flying: bool = False,
                 px4: bool = False) -> None:
        self.px4 = px4  # PX4 flavour: MISSION_REQUEST_INT, no home item, frames read back as sent
        self.items: list[MissionItem] = [] if px4 else [home]
        self.home = home
        self.max_items = max_items
        self.nack_seq = nack_seq
        self.nack_result = nack_result
        self.flying = flying
        self.receiving = False
        self.uploader: tuple[int, int] | None = None
        self.expected = 0
        self.count = 0
        self.end = 0
        self.last_request_s = 0.0
        self.started_s = 0.0
        self.current = 0
        self.uploads_done = 0
        self.log: list[str] = []

    def _to(self, msg: Any) -> tuple[int, int]:
        return msg.get_srcSystem(), msg.get_srcComponent()

    def _ack(self, dst: tuple[int, int], result: int) -> Any:
        return mavlink.MAVLink_mission_ack_message(dst[0], dst[1], result, 0)

    def _request(self, now: float) -> Any:
        self.last_request_s = now
        cls = mavlink.MAVLink_mission_request_int_message if self.px4 else mavlink.MAVLink_mission_request_message
        return cls(self.uploader[0], self.uploader[1], self.expected, 0)

    def on_tick(self, now: float) -> list[Any]:
        if not self.receiving:
            return []
        if now - self.started_s > self.UPLOAD_TIMEOUT_S:
            self.receiving = False
            return [self._ack(self.uploader, mavlink.MAV_MISSION_OPERATION_CANCELLED)]
        if now >= self.next_deadline():
            return [self._request(now)]
        return []

    def next_deadline(self) -> float:
        return self.last_request_s + self.REREQUEST_S if self.receiving else math.inf

    def on_message(self, now: float, msg: Any) -> list[Any]:
        kind = msg.get_type()
        src = self._to(msg)
        if getattr(msg, "target_system", 1) not in (0, 1):
            return []
        if kind in ("MISSION_COUNT", "MISSION_WRITE_PARTIAL_LIST"):
            if self.receiving and src != self.uploader:
                return [self._ack(src, mavlink.MAV_MISSION_DENIED)]
            if kind == "MISSION_COUNT":
                if msg.count > self.max_items:
                    return [self._ack(src, mavlink.MAV_MISSION_NO_SPACE)]
                if msg.count == 0:
                    self.items = [] if self.px4 else [self.home]
                    return [self._ack(src, mavlink.MAV_MISSION_ACCEPTED)]
                self.expected, self.end = 0, msg.count - 1
                self.count = msg.count
            else:
                self.expected, self.end = msg.start_index, msg.end_index
                self.count = len(self.items)
            self.receiving, self.uploader = True, src
            self.started_s = now
            self.staged = list(self.items)
            return [self._request(now)]
        if kind == "MISSION_ITEM_INT":
            if not self.receiving or src != self.uploader:
                return [self._ack(src, mavlink.MAV_MISSION_ERROR)]
            if msg.seq != self.expected:
                return [self._ack(src, mavlink.MAV_MISSION_INVALID_SEQUENCE)]
            if msg.frame not in (0, 3, 5, 6, 10, 11, 2):
                self.receiving = False
                return [self._ack(src, mavlink.MAV_MISSION_UNSUPPORTED_FRAME)]
            if self.nack_seq is not None and msg.seq == self.nack_seq:
                self.receiving = False
                return [self._ack(src, self.nack_result)]
            item = item_from_msg(msg)
            # ArduPilot stores in place: no rollback when the upload fails later
            while len(self.items) <= msg.seq:
                self.items.append(item)
            self.items[msg.seq] = item
            self.started_s = now
            if msg.seq == self.end:
                if self.count and len(self.items) > self.count:
                    del self.items[self.count:]
                self.receiving = False
                self.uploads_done += 1
                return [self._ack(src, mavlink.MAV_MISSION_ACCEPTED)]
            self.expected += 1
            return [self._request(now)]
        if kind == "MISSION_REQUEST_LIST":
            return [mavlink.MAVLink_mission_count_message(src[0], src[1], len(self.items), 0)]
        if kind == "MISSION_REQUEST_INT":
            if msg.seq >= len(self.items):
                return [self._ack(src, mavlink.MAV_MISSION_INVALID_SEQUENCE)]
            return [item_to_msg(self._readback(msg.seq), src[0], src[1])]
        if kind == "MISSION_CLEAR_ALL":
            if self.flying:
                return [self._ack(src, mavlink.MAV_MISSION_ERROR)]
            self.items = [] if self.px4 else [self.home]
            return [self._ack(src, mavlink.MAV_MISSION_ACCEPTED)]
        if kind == "MISSION_SET_CURRENT":
            if msg.seq < len(self.items):
                self.current = msg.seq
                return [mavlink.MAVLink_mission_current_message(msg.seq, len(self.items) - 1)]
            return []
        if kind == "MISSION_ACK":
            if msg.type == mavlink.MAV_MISSION_OPERATION_CANCELLED and self.receiving and src == self.uploader:
                self.receiving = False
            return []
        return []

    def _readback(self, seq: int) -> MissionItem:
        if self.px4:
            return self.items[seq]
        if seq == 0:
            return self.home
        return stored_item(self.items[seq], autopilot="ardupilot")  # ArduPilot's storage rules


class LossySim:
    """Deterministic discrete-event run of a client state machine against a server, with loss.

    Every message goes through real codecs (``Wire``), is dropped with probability ``loss`` in
    each direction, and is delivered after ``latency_s``. Returns the simulated elapsed time.
    """

    def __init__(self, client: Any, server: Any, *, loss: float = 0.0, seed: int = 0,
                 latency_s: float = 0.002, wire: Wire | None = None, duplicate: float = 0.0,
                 jitter_s: float = 0.0) -> None:
        self.client, self.server = client, server
        self.loss, self.rng, self.latency_s = loss, random.Random(seed), latency_s
        self.duplicate, self.jitter_s = duplicate, jitter_s  # jitter > 0 reorders messages
        self.wire = wire or Wire()
        self.queue: list[tuple[float, int, str, Any]] = []
        self._n = 0
        self.sent_by_client: list[Any] = []
        self.now = 0.0

    def _post(self, direction: str, msgs: list[Any]) -> None:
        for m in msgs:
            if direction == "to_vehicle":
                self.sent_by_client.append(m)
            if self.rng.random() < self.loss:
                continue
            copies = 2 if self.rng.random() < self.duplicate else 1
            for _ in range(copies):
                decoded = self.wire.to_vehicle(m) if direction == "to_vehicle" else self.wire.to_gcs(m)
                self._n += 1
                delay = self.latency_s + self.rng.uniform(0.0, self.jitter_s)
                heapq.heappush(self.queue, (self.now + delay, self._n, direction, decoded))

    def run(self, first: list[Any], *, until_s: float = 120.0) -> float:
        start = self.now
        self._post("to_vehicle", first)
        while not self.client.finished and self.now - start < until_s:
            t_msg = self.queue[0][0] if self.queue else math.inf
            t_next = min(t_msg, self.client.deadline_s, self.server.next_deadline())
            if t_next == math.inf:
                break
            self.now = max(self.now, t_next)
            if t_msg <= self.now:
                _, _, direction, msg = heapq.heappop(self.queue)
                if direction == "to_vehicle":
                    self._post("to_gcs", self.server.on_message(self.now, msg))
                else:
                    self._post("to_vehicle", self.client.on_message(self.now, msg))
            self._post("to_gcs", self.server.on_tick(self.now))
            self._post("to_vehicle", self.client.on_tick(self.now))
        # deliver what is still in flight (the final ACK of a download, late duplicates)
        while self.queue:
            self.now, _, direction, msg = heapq.heappop(self.queue)
            if direction == "to_vehicle":
                self._post("to_gcs", self.server.on_message(self.now, msg))
        return self.now - start


class SocketServer:
    """Serve an :class:`ArduPilotLikeServer` on a loopback UDP socket in a thread.

    Sends a 1 Hz HEARTBEAT as ArduCopter (QUADROTOR, ARDUPILOTMEGA) to the last peer; drops
    ``loss`` of the messages in each direction. ``port`` is chosen free.
    """

    def __init__(self, server: ArduPilotLikeServer | None = None, *, loss: float = 0.0, seed: int = 1,
                 autopilot: int = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA) -> None:
        self.server = server or ArduPilotLikeServer()
        self.loss, self.rng = loss, random.Random(seed)
        self.autopilot = autopilot
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.01)
        self.port = self.sock.getsockname()[1]
        self.codec = new_codec(*VEHICLE)
        self.peer: tuple[str, int] | None = None
        self.stop = threading.Event()
        self.extra: list[Any] = []  # messages to send once a peer is known (telemetry)
        self.thread = threading.Thread(target=self._loop, daemon=True)

    def __enter__(self) -> "SocketServer":
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.thread.join(timeout=2)
        self.sock.close()

    def _send(self, msgs: list[Any]) -> None:
        for m in msgs:
            if self.peer is None or self.rng.random() < self.loss:
                continue
            self.sock.sendto(m.pack(self.codec), self.peer)

    def _loop(self) -> None:
        next_hb = 0.0
        while not self.stop.is_set():
            now = time.monotonic()
            if self.peer is not None and now >= next_hb:
                next_hb = now + 1.0
                hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, self.autopilot,
                                                       mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0, 3, 3)
                self.sock.sendto(hb.pack(self.codec), self.peer)
                extra, self.extra = self.extra, []
                for m in extra:
                    self.sock.sendto(m.pack(self.codec), self.peer)
            try:
                data, addr = self.sock.recvfrom(65536)
            except (TimeoutError, socket.timeout):
                self._send(self.server.on_tick(time.monotonic()))
                continue
            except OSError:
                return
            self.peer = addr
            for msg in self.codec.parse_buffer(data) or []:
                if self.rng.random() < self.loss:
                    continue
                self._send(self.server.on_message(time.monotonic(), msg))
            self._send(self.server.on_tick(time.monotonic()))
