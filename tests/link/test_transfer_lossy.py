"""Upload then download round trips through real codecs against an ArduPilot-like server, with
simulated loss and time (deterministic, seeded): the shape of MAVSDK's mission_transfer_lossy."""

from __future__ import annotations

import pytest

from gdgaco_mav.link.mavlink import mavlink
from gdgaco_mav.link.results import MissionResult
from gdgaco_mav.link.transfer import MissionTransferClient
from gdgaco_mav.link.verify import readback_differences
from gdgaco_mav.mission.items import MissionItem
from tests.link._peers import HOME, ArduPilotLikeServer, LossySim, waypoints


def make_client(retries: int = 5) -> MissionTransferClient:
    return MissionTransferClient(own_system=255, own_component=190, target_system=1, target_component=1,
                                 retries=retries)


def upload(sim: LossySim, items) -> MissionResult:
    sim.run(sim.client.start_upload(sim.now, items))
    return sim.client.result


def download(sim: LossySim) -> tuple[MissionItem, ...]:
    sim.run(sim.client.start_download(sim.now))
    assert sim.client.result is MissionResult.ACCEPTED, sim.client.outcome
    return sim.client.outcome.items


@pytest.mark.parametrize("n", [1, 2, 50, 600])
def test_round_trip__without_loss_reads_back_with_ardupilot_rewrites(n):
    sim = LossySim(make_client(), ArduPilotLikeServer(), loss=0.0)
    items = waypoints(n)
    assert upload(sim, items) is MissionResult.ACCEPTED
    got = download(sim)
    assert got[0] == HOME  # item 0 comes back as the real home, frame 0
    assert all(it.frame == 3 for it in got[1:])  # 6 -> 3 on read-back
    assert readback_differences(items, got, autopilot="ardupilot") == []
    assert sim.client.outcome.resends == 0


def test_round_trip__with_20_percent_loss_50_uploads_in_a_row_succeed():
    sim = LossySim(make_client(retries=10), ArduPilotLikeServer(), loss=0.2, seed=7)
    for k in range(50):
        items = [HOME] + [MissionItem(seq=i, frame=6, command=16, x=-353632610 + 1000 * i + k,
                                      y=1491652299, z=25.0) for i in range(1, 20)]
        assert upload(sim, items) is MissionResult.ACCEPTED, (k, sim.client.outcome)
        assert readback_differences(items, download(sim)) == [], k


def test_lossy_upload__resends_and_still_ends_in_one_place():
    sim = LossySim(make_client(retries=10), ArduPilotLikeServer(), loss=0.3, seed=3)
    items = waypoints(40)
    assert upload(sim, items) is MissionResult.ACCEPTED
    assert sim.client.outcome.resends > 0
    assert readback_differences(items, download(sim)) == []


def test_nack_of_item_k__fails_and_vehicle_keeps_a_mix_so_reupload_fixes_it():
    server = ArduPilotLikeServer()
    sim = LossySim(make_client(), server)
    old = waypoints(6)
    assert upload(sim, old) is MissionResult.ACCEPTED
    new = [HOME] + [MissionItem(seq=i, frame=6, command=16, x=-353600000 + i, y=1491600000, z=50.0)
                    for i in range(1, 6)]
    server.nack_seq, server.nack_result = 3, mavlink.MAV_MISSION_INVALID_PARAM5_X
    assert upload(sim, new) is MissionResult.INVALID_PARAM5_X
    mixed = download(sim)
    assert mixed[1:3] == tuple(new[1:3]) or readback_differences(new[:3], mixed[:3]) == []
    assert readback_differences(new, mixed) != []  # not rolled back, not the new mission either
    server.nack_seq = None
    assert upload(sim, new) is MissionResult.ACCEPTED
    assert readback_differences(new, download(sim)) == []


def test_items_never_arrive__vehicle_cancels_after_8_s_and_client_reports_it():
    server = ArduPilotLikeServer()
    sim = LossySim(make_client(retries=100), server)
    client = sim.client
    post = sim._post
    seen = []

    def lossy_uplink(direction, msgs):  # only the MISSION_COUNT reaches the vehicle
        if direction == "to_vehicle":
            msgs = [m for m in msgs if not seen and not seen.append(m)]
        post(direction, msgs)

    sim._post = lossy_uplink
    elapsed = sim.run(client.start_upload(0.0, waypoints(3)))
    assert client.result is MissionResult.OPERATION_CANCELLED
    assert 8.0 <= elapsed < 9.0


def test_second_uploader__is_denied_while_the_first_uploads():
    server = ArduPilotLikeServer()
    first = LossySim(make_client(), server)
    first.client.start_upload(0.0, waypoints(5))
    first.run([mavlink.MAVLink_mission_count_message(1, 1, 5, 0)], until_s=0.01)  # COUNT reaches it
    from tests.link._peers import Wire
    second = LossySim(MissionTransferClient(own_system=254, own_component=190, target_system=1),
                      server, wire=Wire(gcs=(254, 190)))
    assert upload(second, waypoints(5)) is MissionResult.DENIED


def test_too_many_items__no_space():
    sim = LossySim(make_client(), ArduPilotLikeServer(max_items=10))
    assert upload(sim, waypoints(11)) is MissionResult.NO_SPACE


def test_clear_refused_in_flight__error():
    sim = LossySim(make_client(), ArduPilotLikeServer(flying=True))
    sim.run(sim.client.start_clear(0.0))
    assert sim.client.result is MissionResult.ERROR


def test_partial_write__replaces_items_in_place():
    server = ArduPilotLikeServer()
    sim = LossySim(make_client(), server)
    items = waypoints(6)
    assert upload(sim, items) is MissionResult.ACCEPTED
    patch = [MissionItem(seq=s, frame=6, command=16, x=-353629017, y=1491656705, z=22.0) for s in (3, 4)]
    sim.run(sim.client.start_partial_write(sim.now, patch))
    assert sim.client.result is MissionResult.ACCEPTED
    expected = items[:3] + patch + items[5:]
    assert readback_differences(expected, download(sim)) == []


def test_set_current__round_trip():
    sim = LossySim(make_client(), ArduPilotLikeServer())
    upload(sim, waypoints(5))
    sim.run(sim.client.start_set_current(sim.now, 3))
    assert sim.client.result is MissionResult.ACCEPTED and sim.server.current == 3


@pytest.mark.parametrize("loss", [0.0, 0.2])
def test_px4_flavour__request_int_no_home_item_frames_as_sent(loss):
    sim = LossySim(make_client(retries=10), ArduPilotLikeServer(px4=True), loss=loss, seed=2)
    items = waypoints(30, ardupilot=False)
    assert upload(sim, items) is MissionResult.ACCEPTED
    got = download(sim)
    assert list(got) == items
    assert readback_differences(items, got, autopilot="px4") == []
