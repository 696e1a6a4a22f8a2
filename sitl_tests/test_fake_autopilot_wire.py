"""The fake autopilot over real loopback sockets, with a raw pymavlink ground station."""

from __future__ import annotations

import time

import pytest

from gdgaco_mav.link.mavlink import mavlink
from gdgaco_mav.mission.items import MissionItem
from sitl_tests.gcs import RawGcs, as_read_back, item_int_msg, route
from sitl_tests.mock_core import INTERFERER_SYSID
from sitl_tests.mock_faults import FaultConfig

pytestmark = pytest.mark.sitl

QUIET = {"HEARTBEAT", "STATUSTEXT", "GPS_GLOBAL_ORIGIN", "HOME_POSITION"}


def test_boot__nothing_but_heartbeats_until_streams_are_requested(start_autopilot):
    ap = start_autopilot(ekf_delay_s=1.5)
    with RawGcs(ap.url) as gcs:
        hb = gcs.wait_heartbeat()
        assert hb is not None and hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.type == 2
        quiet = {m.get_type() for m in gcs.collect(0.8)}
        assert quiet <= QUIET, quiet
        gcs.request_streams({33: 0.2})
        before = [m for m in gcs.collect(0.5) if m.get_type() == "GLOBAL_POSITION_INT"]
        assert before and all(m.lat == 0 and m.lon == 0 for m in before)  # no EKF origin yet
        origin = gcs.expect("HOME_POSITION", timeout_s=3.0)
        assert origin is not None and origin.latitude != 0
        after = [m for m in gcs.collect(1.0) if m.get_type() == "GLOBAL_POSITION_INT"]
        assert 3 <= len(after) <= 7  # 5 Hz as asked
        assert all(m.lat == origin.latitude and m.lon == origin.longitude for m in after)


def test_upload__ardupilot_asks_with_mission_request_and_item_0_reads_back_as_home(start_autopilot):
    ap = start_autopilot()
    items = route(6)
    with RawGcs(ap.url) as gcs:
        gcs.wait_heartbeat()
        home = gcs.command(512, 242) and gcs.expect("HOME_POSITION", timeout_s=3)
        result, kinds = gcs.upload(items)
        assert result == mavlink.MAV_MISSION_ACCEPTED
        assert set(kinds) == {"MISSION_REQUEST"} and len(kinds) == 7
        back = gcs.download()
    assert back is not None and len(back) == 7
    assert (back[0].frame, back[0].x, back[0].y) == (0, home.latitude, home.longitude)
    assert abs(back[0].z - home.altitude / 1000.0) < 0.01
    assert back[1:] == [as_read_back(it) for it in items[1:]]


def test_upload__unsupported_frame_is_rejected_and_aborted(start_autopilot):
    ap = start_autopilot()
    items = route(3)
    items[2] = MissionItem(seq=2, frame=1, command=16, x=items[2].x, y=items[2].y, z=30.0)
    with RawGcs(ap.url) as gcs:
        gcs.wait_heartbeat()
        result, kinds = gcs.upload(items)
        assert result == mavlink.MAV_MISSION_UNSUPPORTED_FRAME and len(kinds) == 3
        gcs.mav.send(item_int_msg(items[3]))
        late = gcs.expect("MISSION_ACK", timeout_s=2)
        assert late is not None and late.type == mavlink.MAV_MISSION_ERROR


def test_upload__a_second_ground_station_is_denied_and_never_disturbs_the_first(start_autopilot):
    ap = start_autopilot()
    items = route(4)
    with RawGcs(ap.url) as first, RawGcs(ap.url, sysid=254) as second:
        first.wait_heartbeat()
        second.wait_heartbeat()
        first.mav.mission_count_send(1, 1, len(items), 0)
        req = first.expect("MISSION_REQUEST", timeout_s=2)
        assert req is not None and req.seq == 0
        second.mav.mission_count_send(1, 1, 2, 0)
        denied = second.expect("MISSION_ACK", timeout_s=2)
        assert denied is not None and denied.type == mavlink.MAV_MISSION_DENIED
        first.mav.send(item_int_msg(items[0]))
        for seq in range(1, len(items)):
            req = first.expect("MISSION_REQUEST", timeout_s=2)
            assert req is not None and req.seq == seq
            first.mav.send(item_int_msg(items[seq]))
        done = first.expect("MISSION_ACK", timeout_s=2)
        assert done is not None and done.type == mavlink.MAV_MISSION_ACCEPTED
        # the DENIED went to 254 only: the first station saw it on the wire but not as its own
        assert not [m for m in first.log if m.get_type() == "MISSION_ACK" and m.target_system == 255
                    and m.type == mavlink.MAV_MISSION_DENIED]


def test_px4__streams_by_default_asks_with_request_int_and_has_no_home_item(start_autopilot):
    ap = start_autopilot(autopilot="px4")
    items = route(4, with_home=False, frame=6)
    with RawGcs(ap.url) as gcs:
        hb = gcs.wait_heartbeat()
        assert hb.autopilot == mavlink.MAV_AUTOPILOT_PX4
        assert gcs.expect("GLOBAL_POSITION_INT", timeout_s=2) is not None  # not asked for
        result, kinds = gcs.upload(items)
        assert result == mavlink.MAV_MISSION_ACCEPTED and set(kinds) == {"MISSION_REQUEST_INT"}
        back = gcs.download()
    assert back == [MissionItem(seq=i.seq, frame=i.frame, command=i.command, x=i.x, y=i.y, z=i.z) for i in items]


def test_udp__udpin_autopilot_answers_the_station_it_heard(start_autopilot):
    ap = start_autopilot(listen="udpin:127.0.0.1:0")
    with RawGcs(f"udpout:127.0.0.1:{ap.port}") as gcs:
        assert gcs.wait_heartbeat() is not None
        result, _ = gcs.upload(route(3))
        assert result == mavlink.MAV_MISSION_ACCEPTED
        assert len(gcs.download()) == 4


def test_faults__corrupted_frames_fail_the_crc_at_the_receiver(start_autopilot):
    ap = start_autopilot(faults=FaultConfig(corrupt_tx=1.0, seed=3))
    with RawGcs(ap.url) as gcs:
        gcs.heartbeat()
        got = [m.get_type() for m in gcs.collect(1.5)]
    assert "HEARTBEAT" not in got
    assert ap.wire.stats["corrupted"] >= 1


def test_faults__nack_of_item_k_then_the_retry_succeeds(start_autopilot):
    ap = start_autopilot(faults=FaultConfig(nack=((2, 1),)))
    items = route(3)
    with RawGcs(ap.url) as gcs:
        gcs.wait_heartbeat()
        result, kinds = gcs.upload(items)
        assert result == mavlink.MAV_MISSION_ERROR and len(kinds) == 3
        result, _ = gcs.upload(items)
        assert result == mavlink.MAV_MISSION_ACCEPTED


def test_faults__interfering_station_gets_answers_addressed_to_it_only(start_autopilot):
    ap = start_autopilot(faults=FaultConfig(interferer=True))
    items = route(20)
    with RawGcs(ap.url) as gcs:
        gcs.wait_heartbeat()
        time.sleep(0.6)
        result, _ = gcs.upload(items)
        assert result == mavlink.MAV_MISSION_ACCEPTED
        gcs.collect(0.6)
        foreign = [m for m in gcs.log if getattr(m, "target_system", 255) == INTERFERER_SYSID]
    assert {m.get_type() for m in foreign} >= {"MISSION_COUNT"}


def test_faults__loss_drops_about_the_configured_share(start_autopilot):
    ap = start_autopilot(faults=FaultConfig(drop_tx=0.5, seed=11))
    with RawGcs(ap.url) as gcs:
        gcs.wait_heartbeat(timeout_s=5)
        gcs.mav.command_long_send(1, 1, 511, 0, 33, 20000, 0, 0, 0, 0, 0)
        gcs.collect(1.5)
    sent, dropped = ap.wire.stats["sent"], ap.wire.stats["dropped_tx"]
    assert sent + dropped > 40
    assert 0.3 < dropped / (sent + dropped) < 0.7


def test_tcpout__the_fake_connects_to_a_listening_station(start_autopilot):
    import socket as _socket
    import threading

    from gdgaco_mav.link.connection import MavlinkLink

    with _socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    result = {}

    def station():
        with MavlinkLink.open(f"tcpin:127.0.0.1:{port}") as link:
            result["hb"] = link.wait_heartbeat(timeout_s=8)

    t = threading.Thread(target=station)
    t.start()
    ap = start_autopilot(listen=f"tcpout:127.0.0.1:{port}")
    t.join(timeout=15)
    assert not t.is_alive()
    assert result["hb"].autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert ap.url == f"tcpin:127.0.0.1:{port}"


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_faults__interferer_with_the_link_client_every_upload_still_succeeds(start_autopilot, autopilot):
    from gdgaco_mav.link.client import MissionClient
    from gdgaco_mav.link.connection import MavlinkLink

    ap = start_autopilot(autopilot=autopilot, faults=FaultConfig(interferer=True))
    with MavlinkLink.open(ap.url) as link:
        link.wait_heartbeat(timeout_s=5)
        client = MissionClient(link)
        for k in range(5):
            items = route(8, with_home=autopilot == "ardupilot", alt_m=30.0 + k)
            client.upload(items, verify=True)
            time.sleep(0.3)
        assert link.dropped_foreign > 0  # it saw the answers meant for the other station
