"""MavlinkLink and the blocking MissionClient over real loopback sockets."""

from __future__ import annotations

import socket
import time

import pytest

from gdgaco_mav.config import LinkParams
from gdgaco_mav.errors import LinkError, MissionTransferError
from gdgaco_mav.link.client import MissionClient
from gdgaco_mav.link.connection import MavlinkLink, _split_serial
from gdgaco_mav.link.mavlink import mavlink, new_codec
from gdgaco_mav.link.results import MissionResult
from gdgaco_mav.link.verify import readback_differences
from gdgaco_mav.mission.mission import Mission
from tests.link._peers import HOME, ArduPilotLikeServer, SocketServer, waypoints


def open_link(port: int, **kw) -> MavlinkLink:
    return MavlinkLink.open(f"udpout:127.0.0.1:{port}", **kw)


def test_link__waits_for_heartbeat_then_uploads_and_verifies_over_udp():
    with SocketServer() as srv, open_link(srv.port) as link:
        link.wait_heartbeat(timeout_s=5)
        assert link.telemetry.state.is_ardupilot and link.telemetry.state.vehicle_type == mavlink.MAV_TYPE_QUADROTOR
        client = MissionClient(link)
        items = waypoints(30)
        seen = []
        client.upload(items, verify=True, progress=seen.append)
        assert seen[-1].done == seen[-1].total == 30
        got = client.download()
        assert got[0] == HOME and readback_differences(items, got) == []
        assert srv.server.uploads_done == 1


def test_link__upload_of_a_mission_object_and_clear_and_set_current():
    with SocketServer() as srv, open_link(srv.port) as link:
        link.wait_heartbeat(timeout_s=5)
        client = MissionClient(link)
        mission = Mission(items=tuple(waypoints(5)), autopilot="ardupilot", vehicle_type=2,
                          home_lat_deg=-35.363261, home_lon_deg=149.16523, home_alt_amsl_m=584.0)
        client.upload(mission, verify=True)
        client.set_current(2)
        assert srv.server.current == 2
        client.clear()
        assert client.download() == (HOME,)


def test_link__failed_upload_raises_with_the_result_name():
    server = ArduPilotLikeServer(nack_seq=2)
    with SocketServer(server) as srv, open_link(srv.port) as link:
        link.wait_heartbeat(timeout_s=5)
        with pytest.raises(MissionTransferError, match="MAV_MISSION_INVALID_PARAM5_X") as err:
            MissionClient(link).upload(waypoints(4))
        assert err.value.result is MissionResult.INVALID_PARAM5_X


def test_link__verify_reports_a_mismatch():
    class Rewriting(ArduPilotLikeServer):
        def _readback(self, seq):
            from dataclasses import replace
            it = super()._readback(seq)
            return replace(it, z=it.z + 1.0) if seq == 3 else it

    with SocketServer(Rewriting()) as srv, open_link(srv.port) as link:
        link.wait_heartbeat(timeout_s=5)
        with pytest.raises(MissionTransferError, match="item 3: z") as err:
            MissionClient(link).upload(waypoints(5), verify=True)
        assert err.value.result is MissionResult.VERIFY_MISMATCH


@pytest.mark.slow
def test_link__upload_with_20_percent_loss_over_udp():
    with SocketServer(loss=0.2, seed=5) as srv, open_link(srv.port) as link:
        link.wait_heartbeat(timeout_s=10)
        client = MissionClient(link, retries=15, item_timeout_s=0.05)
        items = waypoints(50)
        client.upload(items, verify=True)
        assert srv.server.uploads_done >= 1


def test_link__sends_onboard_controller_heartbeats_with_our_identity():
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(2.0)
    codec = new_codec(1, 1)
    with open_link(rx.getsockname()[1], params=LinkParams(system_id=42, component_id=191)) as link:
        link.recv(0.01)
        data, _ = rx.recvfrom(4096)
    rx.close()
    hb = codec.parse_buffer(data)[0]
    assert hb.get_type() == "HEARTBEAT" and hb.type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (42, 191)
    assert data[0] == 0xFD  # MAVLink 2 magic


def test_link__drops_messages_addressed_to_another_ground_station():
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    vehicle = new_codec(1, 1)
    with open_link(rx.getsockname()[1], params=LinkParams(system_id=255, component_id=190)) as link:
        link.recv(0.01)  # our heartbeat tells the peer where we are
        _, addr = rx.recvfrom(4096)
        for msg in (mavlink.MAVLink_mission_request_message(254, 190, 0, 0),  # other GCS
                    mavlink.MAVLink_mission_request_message(255, 1, 0, 0),  # other component
                    mavlink.MAVLink_mission_request_message(255, 190, 7, 0)):  # ours
            rx.sendto(msg.pack(vehicle), addr)
        got = []
        deadline = time.monotonic() + 2
        while time.monotonic() < deadline and not got:
            m = link.recv(0.1)
            if m is not None and m.get_type() == "MISSION_REQUEST":
                got.append(m)
        assert [m.seq for m in got] == [7]
        assert link.dropped_foreign == 2
    rx.close()


def test_link__no_heartbeat_is_a_link_error_with_exit_code_4():
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    with open_link(rx.getsockname()[1]) as link:
        with pytest.raises(LinkError, match="no heartbeat") as err:
            link.wait_heartbeat(timeout_s=0.3)
    rx.close()
    assert err.value.exit_code == 4


def test_link__request_streams_sends_set_message_interval():
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(2.0)
    codec = new_codec(1, 1)
    with open_link(rx.getsockname()[1]) as link:
        link.request_streams({mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 4.0})
        cmds = []
        while not cmds:
            for m in codec.parse_buffer(rx.recvfrom(4096)[0]) or []:
                if m.get_type() == "COMMAND_LONG":
                    cmds.append(m)
    rx.close()
    assert cmds[0].command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
    assert cmds[0].param1 == mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT and cmds[0].param2 == 250000


def test_split_serial__device_with_baud():
    assert _split_serial("/dev/ttyUSB0,57600", 115200) == ("/dev/ttyUSB0", 57600)
    assert _split_serial("/dev/ttyACM0", 115200) == ("/dev/ttyACM0", 115200)
    assert _split_serial("tcp:127.0.0.1:5760", 57600) == ("tcp:127.0.0.1:5760", 57600)


def test_open__bad_url_is_a_link_error():
    with pytest.raises(LinkError, match="--connect"):
        MavlinkLink.open("tcp:127.0.0.1:1")  # nothing listens on port 1


def test_link__signing_key_in_config_signs_outgoing_and_persists_timestamp(tmp_path):
    key = tmp_path / "k.key"
    key.write_text("ab" * 32)
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(2.0)
    params = LinkParams(signing_key_file=str(key), require_signing=True)
    with open_link(rx.getsockname()[1], params=params) as link:
        link.recv(0.01)
        data, _ = rx.recvfrom(4096)
        assert link.signing is not None and link.signing.require_signing
    rx.close()
    assert data[0] == 0xFD and data[2] & 0x01  # MAVLink 2, signed
    assert int((tmp_path / "k.key.timestamp").read_text()) > 0


def test_mission_client__takes_timing_from_link_params():
    class FakeLink:
        system_id, component_id, target_system, target_component = 255, 190, 1, 1

    params = LinkParams(retries=9, item_timeout_s=0.1, transfer_timeout_s=2.0,
                        adaptive_item_timeout=True, min_item_timeout_s=0.03)
    m = MissionClient(FakeLink(), params=params).machine
    assert (m.retries, m.item_timeout_s, m.timeout_s, m.adaptive_timeout, m.min_item_timeout_s) == \
        (9, 0.1, 2.0, True, 0.03)
    assert MissionClient(FakeLink(), params=params, retries=3).machine.retries == 3


def test_mission_client__interrupted_upload_cancels_on_the_vehicle():
    class InterruptingLink:
        system_id, component_id, target_system, target_component = 255, 190, 1, 1

        def __init__(self):
            self.sent = []
            self.t = 0.0

        def clock(self):
            self.t += 0.01
            return self.t

        def send_all(self, msgs):
            self.sent.extend(msgs)

        def recv(self, timeout_s):
            raise KeyboardInterrupt

    link = InterruptingLink()
    mission = Mission(items=tuple(waypoints(3)), autopilot="ardupilot", vehicle_type=2,
                      home_lat_deg=-35.363261, home_lon_deg=149.16523, home_alt_amsl_m=584.0)
    with pytest.raises(KeyboardInterrupt):
        MissionClient(link).upload(mission)
    assert [m.get_type() for m in link.sent] == ["MISSION_COUNT", "MISSION_ACK"]
    assert link.sent[-1].type == mavlink.MAV_MISSION_OPERATION_CANCELLED


def test_link__tcp_peer_closing_mid_transfer_is_connection_error():
    import threading

    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    port = srv.getsockname()[1]
    codec = new_codec(1, 1)

    def vehicle():
        conn, _ = srv.accept()
        hb = mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 3, 3)
        conn.sendall(hb.pack(codec))
        data = b""
        while b"\xfd" not in data or len(data) < 20:  # wait for the MISSION_COUNT (or anything)
            data += conn.recv(4096)
        time.sleep(0.2)
        conn.close()

    t = threading.Thread(target=vehicle, daemon=True)
    t.start()
    with MavlinkLink.open(f"tcp:127.0.0.1:{port}") as link:
        link.wait_heartbeat(timeout_s=5)
        t0 = time.monotonic()
        with pytest.raises(MissionTransferError, match="CONNECTION_ERROR") as err:
            MissionClient(link).upload(waypoints(3))
        assert time.monotonic() - t0 < 1.4  # not a timeout
    assert err.value.result is MissionResult.CONNECTION_ERROR and err.value.exit_code == 4
    t.join(timeout=2)
    srv.close()
