"""MissionClient over an in-memory link on a fake clock: a lost final ACK forces a read-back."""

from __future__ import annotations

from collections import deque

from gdgaco_mav.link.client import MissionClient
from gdgaco_mav.mission.items import MissionItem
from tests.link._peers import ArduPilotLikeServer, Wire, waypoints


class _State:
    is_px4 = False


class _Telemetry:
    state = _State()


class FakeLink:
    """The link API MissionClient uses, wired to an ArduPilotLikeServer; drops the first
    MISSION_ACK(ACCEPTED) that ends a partial write."""

    system_id, component_id, target_system, target_component = 255, 190, 1, 1

    def __init__(self, server: ArduPilotLikeServer) -> None:
        self.server, self.wire = server, Wire()
        self.now = 0.0
        self.inbox: deque = deque()
        self.telemetry = _Telemetry()
        self.sent: list[str] = []
        self.partial = False
        self.dropped_ack = False

    def clock(self) -> float:
        return self.now

    def send_all(self, msgs) -> None:
        for m in msgs:
            self.sent.append(m.get_type())
            self.partial = self.partial or m.get_type() == "MISSION_WRITE_PARTIAL_LIST"
            for reply in self.server.on_message(self.now, self.wire.to_vehicle(m)):
                if (self.partial and not self.dropped_ack and reply.get_type() == "MISSION_ACK"
                        and reply.type == 0):
                    self.dropped_ack = True  # the vehicle accepted; its ACK is lost on the way
                    continue
                self.inbox.append(self.wire.to_gcs(reply))

    def recv(self, timeout_s: float):
        if not self.inbox:
            self.now += max(timeout_s, 0.001)
            for reply in self.server.on_tick(self.now):
                self.inbox.append(self.wire.to_gcs(reply))
        return self.inbox.popleft() if self.inbox else None


def test_write_partial__lost_final_ack_forces_a_read_back():
    server = ArduPilotLikeServer()
    link = FakeLink(server)
    client = MissionClient(link)
    items = waypoints(5)
    client.upload(items)
    new3 = MissionItem(seq=3, frame=6, command=16, x=items[3].x + 500, y=items[3].y, z=77.0)
    link.sent.clear()
    outcome = client.write_partial([new3])  # verify not asked for
    assert link.dropped_ack and outcome.ack_lost
    assert "MISSION_REQUEST_LIST" in link.sent  # unconfirmed, so it was read back (and matched)
