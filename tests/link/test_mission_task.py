"""MissionTask: a mission operation driven from the caller's own receive loop (the companion
runner's pump), on a fake clock against the in-memory ArduPilot-like server: the caller gets
control back after every message, unrelated messages do not disturb the transfer, and the result
is what the blocking call gives."""

from __future__ import annotations

import heapq
import itertools

import pytest

from gdgaco_mav.errors import LinkError, MissionTransferError
from gdgaco_mav.link.client import MissionClient
from gdgaco_mav.link.mavlink import mavlink
from gdgaco_mav.link.results import MissionResult
from tests.link._peers import ArduPilotLikeServer, Wire, waypoints


class _State:
    is_px4 = False
    has_home = True


class _Telemetry:
    def __init__(self) -> None:
        self.state = _State()


class SlowLink:
    """The link API MissionClient uses: every answer of the server arrives ``delay_s`` later on a
    fake clock (a slow radio); ``extra`` messages are delivered in between (telemetry)."""

    system_id, component_id, target_system, target_component = 255, 190, 1, 1

    def __init__(self, server: ArduPilotLikeServer, delay_s: float = 0.05) -> None:
        self.server, self.wire, self.delay_s = server, Wire(), delay_s
        self.now = 0.0
        self.queue: list = []
        self._n = itertools.count()
        self.telemetry = _Telemetry()
        self.sent: list[str] = []
        self.broken = False

    def clock(self) -> float:
        return self.now

    def _post(self, msgs, at: float) -> None:
        for m in msgs:
            heapq.heappush(self.queue, (at, next(self._n), self.wire.to_gcs(m)))

    def send_all(self, msgs) -> None:
        for m in msgs:
            if self.broken:
                raise LinkError("link: send failed: broken pipe")
            self.sent.append(m.get_type())
            self._post(self.server.on_message(self.now, self.wire.to_vehicle(m)), self.now + self.delay_s)

    def recv(self, timeout_s: float):
        until = self.now + max(timeout_s, 0.0)
        if self.queue and self.queue[0][0] <= until:
            at, _, msg = heapq.heappop(self.queue)
            self.now = max(self.now, at)
            return msg
        self.now = until
        self._post(self.server.on_tick(self.now), self.now + self.delay_s)
        return None


def _drive(link: SlowLink, task, *, heartbeat_every: int = 0) -> int:
    """The caller's loop (as the runner's pump): returns how often it had control."""
    loops = 0
    heartbeat = link.wire.to_gcs(mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3))
    while not task.done:
        loops += 1
        if heartbeat_every and loops % heartbeat_every == 0:
            task.on_message(heartbeat)  # telemetry between the transfer's messages: not for it
        msg = link.recv(min(0.05, max(0.0, task.deadline_s - link.clock())))
        if msg is not None:
            task.on_message(msg)
        else:
            task.on_tick()
        assert loops < 10_000
    return loops


def test_task__upload_and_read_back_from_the_callers_loop_as_the_blocking_call_does():
    items = waypoints(12)
    server = ArduPilotLikeServer()
    link = SlowLink(server)
    client = MissionClient(link)
    task = client.start(client.upload_steps(items, verify=True))
    assert not task.done and link.sent == ["MISSION_COUNT"]  # the first message went out at once
    loops = _drive(link, task, heartbeat_every=3)
    outcome = task.result()
    assert outcome.ok and task.operation == "done"
    # on the vehicle (and ``ok`` with verify: the read-back compared equal)
    assert [(it.x, it.y, it.z) for it in server.items[1:]] == [(it.x, it.y, it.z) for it in items[1:]]
    # 12 items up, 12 read back: the caller had control between every one (~2 × 12 × 0.05 s)
    assert loops > 2 * len(items) and link.now > 2 * len(items) * link.delay_s
    assert client.on_vehicle == tuple(items)
    # the blocking call is the same generator driven to its end
    server2 = ArduPilotLikeServer()
    MissionClient(SlowLink(server2)).upload(items, verify=True)
    assert server2.items == server.items


def test_task__cancel_mid_way_tells_the_vehicle_and_ends_cancelled():
    server = ArduPilotLikeServer()
    link = SlowLink(server)
    client = MissionClient(link)
    task = client.start(client.upload_steps(waypoints(12)))
    for _ in range(6):
        msg = link.recv(0.05)
        task.on_message(msg) if msg is not None else task.on_tick()
    assert not task.done and task.operation == "upload"
    task.cancel("a safe action")
    assert link.sent[-1] == "MISSION_ACK"
    with pytest.raises(MissionTransferError) as e:
        task.result()
    assert e.value.result is MissionResult.CANCELLED and not client.machine.busy
    client.start(client.download_steps())  # the client is free for the next operation


def test_task__a_transport_failure_under_it_is_a_connection_error():
    link = SlowLink(ArduPilotLikeServer())
    client = MissionClient(link)
    task = client.start(client.upload_steps(waypoints(6)))
    link.broken = True
    _drive(link, task)
    with pytest.raises(MissionTransferError) as e:
        task.result()
    assert e.value.result is MissionResult.CONNECTION_ERROR and not client.machine.busy


class NotReadyAtFirst(ArduPilotLikeServer):
    """Answers the first two MISSION_COUNTs with NO_SPACE (ArduPilot's storage right after boot)."""

    refusals = 2

    def on_message(self, now, msg):
        if msg.get_type() == "MISSION_COUNT" and self.refusals:
            self.refusals -= 1
            return [self._ack(self._to(msg), mavlink.MAV_MISSION_NO_SPACE)]
        return super().on_message(now, msg)


def test_task__waits_between_not_ready_retries_without_blocking_the_caller():
    server = NotReadyAtFirst()
    link = SlowLink(server)
    link.telemetry.state.has_home = False  # just booted
    client = MissionClient(link, not_ready_wait_s=1.0)
    task = client.start(client.upload_steps(waypoints(4)))
    seen = set()
    while not task.done:
        seen.add(task.operation)
        msg = link.recv(min(0.05, max(0.0, task.deadline_s - link.clock())))
        task.on_message(msg) if msg is not None else task.on_tick()
    assert task.result().ok and "wait" in seen and link.sent.count("MISSION_COUNT") == 3
    assert link.now >= 2.0  # two waits of 1 s, the caller receiving all along
