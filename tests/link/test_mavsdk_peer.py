"""MAVSDK as an independent peer: its MissionRawServer (an autopilot-side mission server written
against the MAVLink spec, not by us) receives our uploads, and the items it gets equal ours."""

from __future__ import annotations

import math
import socket
import time

import pytest

mavsdk = pytest.importorskip("mavsdk")
from mavsdk.plugins.mission_raw_server import MissionRawServer, MissionRawServerResult  # noqa: E402

from gdgaco_mav.link.client import MissionClient  # noqa: E402
from gdgaco_mav.link.connection import MavlinkLink  # noqa: E402
from gdgaco_mav.mission.items import MissionItem  # noqa: E402
from tests.link._peers import waypoints  # noqa: E402


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@pytest.fixture
def mavsdk_autopilot():
    """A MAVSDK autopilot listening on a free UDP port; yields (port, received plans)."""
    port = free_udp_port()
    m = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.AUTOPILOT))
    assert m.add_any_connection(f"udpin://127.0.0.1:{port}") == mavsdk.ConnectionResult.SUCCESS
    server = MissionRawServer(m.server_component())
    received: list = []  # errors inside MAVSDK callbacks are only printed: collect, assert outside
    server.subscribe_incoming_mission(lambda result, plan, _ud: received.append((result, plan)))
    yield port, received
    m.destroy()


def as_ours(it) -> MissionItem:
    return MissionItem(seq=it.seq, frame=it.frame, command=it.command, current=it.current,
                       autocontinue=it.autocontinue, param1=it.param1, param2=it.param2,
                       param3=it.param3, param4=it.param4, x=it.x, y=it.y, z=it.z,
                       mission_type=it.mission_type)


def wait_for(received: list, link: MavlinkLink, n: int, timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    while len(received) < n and time.monotonic() < deadline:
        link.recv(0.05)


@pytest.mark.parametrize("n", [1, 25])
def test_mavsdk_mission_raw_server__receives_our_upload_item_for_item(mavsdk_autopilot, n):
    port, received = mavsdk_autopilot
    items = waypoints(n, ardupilot=False)  # a PX4-style mission: no home item
    items[0] = MissionItem(seq=0, frame=6, command=22, param1=0.0, param4=math.nan,  # takeoff, NaN yaw
                           x=items[0].x, y=items[0].y, z=15.0)
    with MavlinkLink.open(f"udpout:127.0.0.1:{port}", system_id=255, component_id=190) as link:
        link.wait_heartbeat(timeout_s=5)
        outcome = MissionClient(link).upload(items)
        assert outcome.ok
        wait_for(received, link, 1)
    assert len(received) == 1
    result, plan = received[0]
    assert result == MissionRawServerResult.SUCCESS
    assert [as_ours(it) for it in plan.mission_items] == items  # float32-exact values, NaN == NaN


def test_mavsdk_mission_raw_server__second_upload_replaces_the_first(mavsdk_autopilot):
    port, received = mavsdk_autopilot
    first, second = waypoints(5, ardupilot=False), waypoints(3, ardupilot=False)
    with MavlinkLink.open(f"udpout:127.0.0.1:{port}", system_id=255, component_id=190) as link:
        link.wait_heartbeat(timeout_s=5)
        client = MissionClient(link)
        client.upload(first)
        wait_for(received, link, 1)
        client.upload(second)
        wait_for(received, link, 2)
    assert [len(plan.mission_items) for _, plan in received] == [5, 3]
    assert [as_ours(it) for it in received[1][1].mission_items] == second
