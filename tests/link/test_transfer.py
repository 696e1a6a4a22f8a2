"""The mission transfer state machine against a fake clock: every message is fed by hand."""

from __future__ import annotations

import math

import pytest

from gdgaco_mav.errors import MissionTransferError, MissionValidationError
from gdgaco_mav.link.mavlink import mavlink
from gdgaco_mav.link.results import MissionResult
from gdgaco_mav.link.transfer import MissionTransferClient, Operation, Step, item_to_msg
from gdgaco_mav.mission.items import MissionItem
from tests.link._peers import HOME, Wire, waypoints


@pytest.fixture
def wire() -> Wire:
    return Wire()


@pytest.fixture
def client() -> MissionTransferClient:
    return MissionTransferClient(own_system=255, own_component=190, target_system=1, target_component=1)


def request(wire: Wire, seq: int, *, deprecated: bool = True, mission_type: int = 0):
    cls = mavlink.MAVLink_mission_request_message if deprecated else mavlink.MAVLink_mission_request_int_message
    return wire.to_gcs(cls(255, 190, seq, mission_type))


def ack(wire: Wire, result: int, *, mission_type: int = 0):
    return wire.to_gcs(mavlink.MAVLink_mission_ack_message(255, 190, result, mission_type))


def types(msgs) -> list[str]:
    return [m.get_type() for m in msgs]


def upload_through(client, wire, items, upto: int):
    """Start an upload and answer requests 0..upto-1."""
    out = client.start_upload(0.0, items)
    for s in range(upto):
        out = client.on_message(0.01 * (s + 1), request(wire, s))
    return out


# --- upload -------------------------------------------------------------------------------
def test_upload__sends_count_then_item_int_for_each_mission_request_then_accepts(client, wire):
    items = waypoints(4)
    out = client.start_upload(0.0, items)
    assert types(out) == ["MISSION_COUNT"] and out[0].count == 4 and out[0].target_system == 1
    for s in range(4):
        out = client.on_message(0.1 * s, request(wire, s, deprecated=True))
        assert types(out) == ["MISSION_ITEM_INT"] and out[0].seq == s
        assert out[0].x == items[s].x and out[0].z == pytest.approx(items[s].z)
    assert client.on_message(0.5, ack(wire, 0)) == []
    assert client.finished and client.result is MissionResult.ACCEPTED
    assert client.raise_for_result().ok
    assert client.progress.done == client.progress.total == 4


def test_upload__answers_mission_request_int_too(client, wire):
    client.start_upload(0.0, waypoints(2))
    out = client.on_message(0.1, request(wire, 0, deprecated=False))
    assert types(out) == ["MISSION_ITEM_INT"] and out[0].seq == 0


def test_upload__resends_count_on_timeout(client):
    client.start_upload(0.0, waypoints(3))
    assert client.on_tick(1.0) == []  # before 1.5 s
    out = client.on_tick(1.5)
    assert types(out) == ["MISSION_COUNT"]
    assert client.deadline_s == pytest.approx(3.0)


def test_upload__times_out_after_retries_with_timeout_result(client):
    client.start_upload(0.0, waypoints(3))
    t, sent = 0.0, 0
    while not client.finished:
        t = client.deadline_s
        sent += len(client.on_tick(t))
    assert sent == 5 + 1  # five resends, then give up (and cancel on the vehicle)
    assert client.result is MissionResult.TIMEOUT
    assert t == pytest.approx(1.5 * 6)
    with pytest.raises(MissionTransferError) as err:
        client.raise_for_result()
    assert err.value.result is MissionResult.TIMEOUT and "TIMEOUT" in str(err.value)
    assert err.value.exit_code == 4


def test_upload__resends_last_item_after_item_timeout(client, wire):
    upload_through(client, wire, waypoints(3), upto=2)  # items 0, 1 sent
    fired_s = client.deadline_s
    assert fired_s == pytest.approx(0.02 + 0.25)  # item 1 went out at 0.02
    out = client.on_tick(fired_s)
    assert types(out) == ["MISSION_ITEM_INT"] and out[0].seq == 1
    assert client.deadline_s == pytest.approx(fired_s + 0.25)  # the next timeout, one item wait later


def test_upload__retries_reset_when_sequence_advances(client, wire):
    client.start_upload(0.0, waypoints(3))
    client.on_message(0.0, request(wire, 0))
    for _ in range(5):  # five timeouts on item 0 leave it alive
        assert client.on_tick(client.deadline_s)
    assert client.busy
    client.on_message(client.deadline_s - 0.1, request(wire, 1))  # sequence advances
    for _ in range(5):
        assert client.on_tick(client.deadline_s)
    assert client.busy
    client.on_tick(client.deadline_s)  # the sixth timeout at item 1
    assert client.result is MissionResult.TIMEOUT


def test_upload__re_requests_are_answered_but_do_not_restart_the_timer(client, wire):
    client.start_upload(0.0, waypoints(3))
    client.on_message(0.0, request(wire, 0))
    timer_s = client.deadline_s
    out = client.on_message(0.1, request(wire, 0))  # the vehicle asks again (its copy was lost)
    assert types(out) == ["MISSION_ITEM_INT"] and out[0].seq == 0
    assert client.deadline_s == timer_s  # answered, but no progress: the timer runs on


def test_upload__a_peer_re_requesting_forever_times_out_like_a_silent_one(client, wire):
    client.start_upload(0.0, waypoints(3))
    now, answered = 0.0, 0
    while client.busy and answered < 100_000:
        answered += len(client.on_message(now, request(wire, 0)))
        now += 0.001
    assert client.result is MissionResult.TIMEOUT
    # the patience for one item: (retries + 1) item timeouts after the last progress (t = 0)
    assert now == pytest.approx((client.retries + 1) * client.item_timeout_s, abs=0.01)


def test_upload__total_deadline_is_fixed_at_start_and_ends_the_transfer(client, wire):
    client.start_upload(0.0, waypoints(3))
    give_up_s = client.give_up_s
    assert give_up_s == pytest.approx((client.retries + 1) * (client.timeout_s + 3 * client.item_timeout_s))
    client.on_message(1.0, request(wire, 0))
    client.on_message(2.0, request(wire, 1))
    assert client.give_up_s == give_up_s and client.deadline_s <= give_up_s
    client.give_up_s = 2.1  # as if the peer had used the whole budget with slow progress
    client.deadline_s = min(client.deadline_s, 2.1)
    out = client.on_tick(2.1)
    assert client.result is MissionResult.TIMEOUT and "deadline" in client.outcome.detail
    assert types(out) == ["MISSION_ACK"] and out[0].type == mavlink.MAV_MISSION_OPERATION_CANCELLED


def test_upload__invalid_sequence_ack_mid_upload_is_not_fatal(client, wire):
    upload_through(client, wire, waypoints(3), upto=2)
    assert client.on_message(0.1, ack(wire, mavlink.MAV_MISSION_INVALID_SEQUENCE)) == []
    assert client.busy
    out = client.on_message(1.1, request(wire, 2))  # ArduPilot re-asks after ~1 s
    assert out[0].seq == 2
    client.on_message(1.2, ack(wire, 0))
    assert client.result is MissionResult.ACCEPTED


def test_upload__stale_accepted_ack_before_all_items_is_ignored(client, wire):
    client.start_upload(0.0, waypoints(3))
    assert client.on_message(0.01, ack(wire, 0)) == []  # the previous transfer's ACK
    assert client.busy
    client.on_message(0.02, request(wire, 0))
    client.on_message(0.03, ack(wire, 0))
    assert client.busy, "ACK after item 0 of 3 cannot be this upload's"


def test_upload__request_beyond_next_sequence_is_ignored(client, wire):
    client.start_upload(0.0, waypoints(5))
    assert client.on_message(0.01, request(wire, 3)) == []  # stale request of an older upload
    out = client.on_message(0.02, request(wire, 0))
    assert out[0].seq == 0
    assert client.on_message(0.03, request(wire, 9)) == []  # beyond the count


@pytest.mark.parametrize("result", [
    MissionResult.UNSUPPORTED_FRAME, MissionResult.UNSUPPORTED, MissionResult.NO_SPACE,
    MissionResult.INVALID_PARAM1, MissionResult.INVALID_PARAM4, MissionResult.INVALID_PARAM5_X,
    MissionResult.INVALID_PARAM6_Y, MissionResult.INVALID_PARAM7, MissionResult.DENIED,
    MissionResult.OPERATION_CANCELLED, MissionResult.ERROR, MissionResult.INVALID,
])
def test_upload__each_ardupilot_error_ack_ends_the_upload_with_its_result(client, wire, result):
    upload_through(client, wire, waypoints(4), upto=2)
    client.on_message(0.5, ack(wire, int(result)))
    assert client.finished and client.result is result
    with pytest.raises(MissionTransferError, match=result.mav_name) as err:
        client.raise_for_result()
    assert err.value.result is result


def test_upload__no_space_answers_the_count(client, wire):
    client.start_upload(0.0, waypoints(3))
    client.on_message(0.01, ack(wire, mavlink.MAV_MISSION_NO_SPACE))
    assert client.result is MissionResult.NO_SPACE


def test_upload__lost_final_ack_then_error_means_accepted_with_ack_lost(client, wire):
    upload_through(client, wire, waypoints(3), upto=3)  # last item sent, its ACK is lost
    out = client.on_tick(client.deadline_s)
    assert types(out) == ["MISSION_ITEM_INT"] and out[0].seq == 2
    client.on_message(client.deadline_s - 0.2, ack(wire, mavlink.MAV_MISSION_ERROR))  # "not receiving"
    assert client.result is MissionResult.ACCEPTED and client.outcome.ack_lost


def test_upload__error_on_the_final_item_is_unconfirmed_and_needs_a_read_back(client, wire):
    # ERROR to the last item is what ArduPilot says to a network duplicate of it after it
    # finished: the upload most likely succeeded, MissionClient verifies by read-back
    upload_through(client, wire, waypoints(3), upto=3)
    client.on_message(0.1, ack(wire, mavlink.MAV_MISSION_ERROR))
    assert client.result is MissionResult.ACCEPTED and client.outcome.ack_lost


def test_upload__empty_mission_is_count_zero_and_accepted(client, wire):
    out = client.start_upload(0.0, [])
    assert out[0].count == 0
    client.on_message(0.01, ack(wire, 0))
    assert client.result is MissionResult.ACCEPTED


def test_upload__ignores_other_systems_other_gcs_and_other_mission_types(client, wire):
    client.start_upload(0.0, waypoints(2))
    other_vehicle = wire.from_other(mavlink.MAVLink_mission_request_message(255, 190, 0, 0), 2, 1)
    other_gcs = wire.to_gcs(mavlink.MAVLink_mission_request_message(254, 190, 0, 0))
    other_comp = wire.to_gcs(mavlink.MAVLink_mission_request_message(255, 191, 0, 0))
    fence = request(wire, 0, mission_type=1)
    for msg in (other_vehicle, other_gcs, other_comp, fence):
        assert client.on_message(0.01, msg) == []
    assert client.step is Step.WAIT_FIRST_REQUEST
    client.on_message(0.01, wire.from_other(mavlink.MAVLink_mission_ack_message(255, 190, 14, 0), 2, 1))
    assert client.busy


def test_upload__cancel_sends_operation_cancelled(client, wire):
    upload_through(client, wire, waypoints(3), upto=1)
    out = client.cancel(0.2)
    assert types(out) == ["MISSION_ACK"] and out[0].type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert client.result is MissionResult.CANCELLED
    assert client.on_message(0.3, request(wire, 1)) == []  # nothing after the end
    assert client.cancel(0.4) == []


def test_upload__one_transfer_at_a_time(client):
    client.start_upload(0.0, waypoints(2))
    with pytest.raises(RuntimeError, match="in progress"):
        client.start_download(0.1)


@pytest.mark.parametrize("bad, words", [
    (MissionItem(seq=1, frame=6, command=16, x=950_000_000, y=0, z=10.0), "latitude"),
    (MissionItem(seq=1, frame=6, command=16, x=0, y=1_900_000_000, z=10.0), "longitude"),
    (MissionItem(seq=1, frame=77, command=16, x=1, y=1, z=10.0), "unknown frame 77"),
    (MissionItem(seq=1, frame=6, command=9999, x=1, y=1, z=10.0), "unknown command 9999"),
    (MissionItem(seq=1, frame=6, command=16, x=1, y=1, z=math.nan), "z"),
    (MissionItem(seq=1, frame=6, command=16, param1=math.inf, x=1, y=1, z=1.0), "param1"),
    (MissionItem(seq=2, frame=6, command=16, x=1, y=1, z=1.0), "seq is 2, expected 1"),
    (MissionItem(seq=1, frame=6, command=16, x=1, y=1, z=1.0, mission_type=1), "mission_type"),
])
def test_upload__items_failing_checks_raise_before_anything_is_sent(client, bad, words):
    with pytest.raises(MissionValidationError, match=words):
        client.start_upload(0.0, [HOME, bad])
    assert not client.busy and client.outcome is None


# --- partial write ---------------------------------------------------------------------------
def test_partial_write__sends_range_and_answers_its_requests(client, wire):
    items = [MissionItem(seq=s, frame=6, command=16, x=-353629017, y=1491656705, z=22.0) for s in (3, 4)]
    out = client.start_partial_write(0.0, items)
    assert types(out) == ["MISSION_WRITE_PARTIAL_LIST"] and (out[0].start_index, out[0].end_index) == (3, 4)
    assert client.on_message(0.01, request(wire, 0)) == []  # outside the range
    assert client.on_message(0.02, request(wire, 3))[0].seq == 3
    assert client.on_message(0.03, request(wire, 4))[0].seq == 4
    client.on_message(0.04, ack(wire, 0))
    assert client.result is MissionResult.ACCEPTED and client.outcome.operation is Operation.PARTIAL_WRITE


# --- download --------------------------------------------------------------------------------
def readback(wire: Wire, item: MissionItem):
    return wire.to_gcs(item_to_msg(item, 255, 190))


def test_download__requests_each_item_and_acks(client, wire):
    items = [HOME] + waypoints(3)[1:]
    out = client.start_download(0.0)
    assert types(out) == ["MISSION_REQUEST_LIST"]
    out = client.on_message(0.01, wire.to_gcs(mavlink.MAVLink_mission_count_message(255, 190, 3, 0)))
    assert types(out) == ["MISSION_REQUEST_INT"] and out[0].seq == 0
    for s in range(3):
        out = client.on_message(0.02 + s, readback(wire, items[s]))
    assert types(out) == ["MISSION_ACK"] and out[0].type == 0
    assert client.result is MissionResult.ACCEPTED
    assert list(client.outcome.items) == items  # NaN params compare equal


def test_download__re_requests_on_item_timeout_and_ignores_duplicates(client, wire):
    items = waypoints(3)
    client.start_download(0.0)
    client.on_message(0.0, wire.to_gcs(mavlink.MAVLink_mission_count_message(255, 190, 3, 0)))
    client.on_message(0.01, readback(wire, items[0]))
    out = client.on_tick(client.deadline_s)
    assert types(out) == ["MISSION_REQUEST_INT"] and out[0].seq == 1
    assert client.on_message(0.4, readback(wire, items[0])) == []  # late duplicate
    client.on_message(0.5, readback(wire, items[1]))
    client.on_message(0.6, readback(wire, items[2]))
    assert [it.seq for it in client.outcome.items] == [0, 1, 2]


def test_download__resends_request_list_when_count_is_lost(client, wire):
    client.start_download(0.0)
    assert types(client.on_tick(1.5)) == ["MISSION_REQUEST_LIST"]


def test_download__empty_mission_is_acked(client, wire):
    client.start_download(0.0)
    out = client.on_message(0.01, wire.to_gcs(mavlink.MAVLink_mission_count_message(255, 190, 0, 0)))
    assert types(out) == ["MISSION_ACK"] and client.result is MissionResult.ACCEPTED
    assert client.outcome.items == ()


def test_download__denied_ack_ends_it(client, wire):
    client.start_download(0.0)
    client.on_message(0.01, wire.to_gcs(mavlink.MAVLink_mission_count_message(255, 190, 3, 0)))
    client.on_message(0.02, ack(wire, mavlink.MAV_MISSION_DENIED))
    assert client.result is MissionResult.DENIED and client.outcome.items == ()


def test_download__stale_error_ack_of_a_duplicate_final_item_is_not_fatal(client, wire):
    items = waypoints(2)
    client.start_download(0.0)
    client.on_message(0.01, wire.to_gcs(mavlink.MAVLink_mission_count_message(255, 190, 2, 0)))
    assert client.on_message(0.02, ack(wire, mavlink.MAV_MISSION_ERROR)) == []
    client.on_message(0.03, readback(wire, items[0]))
    client.on_message(0.04, readback(wire, items[1]))
    assert client.result is MissionResult.ACCEPTED


def test_download__error_then_silence_reports_the_error(client, wire):
    client.start_download(0.0)
    client.on_message(0.01, ack(wire, mavlink.MAV_MISSION_ERROR))
    while not client.finished:
        client.on_tick(client.deadline_s)
    assert client.result is MissionResult.ERROR


def test_upload__stale_error_ack_before_the_first_request_is_not_fatal(client, wire):
    client.start_upload(0.0, waypoints(2))
    assert client.on_message(0.001, ack(wire, mavlink.MAV_MISSION_ERROR)) == []
    client.on_message(0.01, request(wire, 0))
    client.on_message(0.02, request(wire, 1))
    client.on_message(0.03, ack(wire, 0))
    assert client.result is MissionResult.ACCEPTED


def test_download__stale_count_while_receiving_items_is_ignored(client, wire):
    client.start_download(0.0)
    client.on_message(0.01, wire.to_gcs(mavlink.MAVLink_mission_count_message(255, 190, 2, 0)))
    assert client.on_message(0.02, wire.to_gcs(mavlink.MAVLink_mission_count_message(255, 190, 9, 0))) == []
    client.on_message(0.03, readback(wire, waypoints(2)[0]))
    client.on_message(0.04, readback(wire, waypoints(2)[1]))
    assert len(client.outcome.items) == 2


def test_download__accepts_float_mission_item_and_converts_to_degE7(client, wire):
    client.start_download(0.0)
    client.on_message(0.0, wire.to_gcs(mavlink.MAVLink_mission_count_message(255, 190, 1, 0)))
    msg = wire.to_gcs(mavlink.MAVLink_mission_item_message(255, 190, 0, 3, 16, 0, 1, 0, 0, 0, 0,
                                                           -35.3632610, 149.1652299, 20.0, 0))
    client.on_message(0.1, msg)
    item = client.outcome.items[0]
    assert abs(item.x - (-353632610)) <= 40 and abs(item.y - 1491652299) <= 80  # float32 degrees


# --- clear / set current --------------------------------------------------------------------
def test_clear__accepted(client, wire):
    assert types(client.start_clear(0.0)) == ["MISSION_CLEAR_ALL"]
    client.on_message(0.01, ack(wire, 0))
    assert client.result is MissionResult.ACCEPTED


def test_clear__refused_in_flight_is_error(client, wire):
    client.start_clear(0.0)
    client.on_message(0.01, ack(wire, mavlink.MAV_MISSION_ERROR))
    assert client.result is MissionResult.ERROR


def test_set_current__done_when_mission_current_reports_it(client, wire):
    out = client.start_set_current(0.0, 3)
    assert types(out) == ["MISSION_SET_CURRENT"] and out[0].seq == 3
    assert client.on_message(0.01, wire.to_gcs(mavlink.MAVLink_mission_current_message(2, 5))) == []
    assert client.busy
    client.on_message(0.02, wire.to_gcs(mavlink.MAVLink_mission_current_message(3, 5)))
    assert client.result is MissionResult.ACCEPTED


def test_set_current__times_out(client):
    client.start_set_current(0.0, 3)
    while not client.finished:
        client.on_tick(client.deadline_s)
    assert client.result is MissionResult.TIMEOUT


def test_from_params__uses_link_config():
    from gdgaco_mav.config import LinkParams
    c = MissionTransferClient.from_params(LinkParams(system_id=7, retries=2, item_timeout_s=0.1))
    assert (c.own_system, c.retries, c.item_timeout_s, c.timeout_s) == (7, 2, 0.1, 1.5)


def test_upload__invalid_sequence_after_a_resent_item_sends_the_next_item(client, wire):
    # request 1 was lost: the vehicle holds item 0 and waits for 1; our re-sent item 0 gets
    # INVALID_SEQUENCE, so item 1 goes out at once instead of after ArduPilot's 1 s re-ask
    upload_through(client, wire, waypoints(3), upto=1)
    assert client.on_tick(client.deadline_s)[0].seq == 0  # resend
    out = client.on_message(0.3, ack(wire, mavlink.MAV_MISSION_INVALID_SEQUENCE))
    assert types(out) == ["MISSION_ITEM_INT"] and out[0].seq == 1
    assert client.on_message(0.31, request(wire, 2))[0].seq == 2  # the vehicle carries on from there
    client.on_message(0.32, ack(wire, 0))
    assert client.result is MissionResult.ACCEPTED


def test_upload__invalid_sequence_to_a_first_copy_sends_nothing(client, wire):
    upload_through(client, wire, waypoints(3), upto=1)
    assert client.on_message(0.1, ack(wire, mavlink.MAV_MISSION_INVALID_SEQUENCE)) == []


def test_adaptive_timeout__follows_the_measured_round_trip_within_bounds(wire):
    c = MissionTransferClient(own_system=255, own_component=190, target_system=1,
                              adaptive_timeout=True, min_item_timeout_s=0.02)
    c.start_upload(0.0, waypoints(6))
    t = 0.0
    for s in range(6):
        t += 0.005  # 5 ms round trips
        c.on_message(t, request(wire, s))
    assert 0.02 <= c.deadline_s - t < 0.05  # not 0.25 s
    fixed = MissionTransferClient(own_system=255, own_component=190, target_system=1)
    fixed.start_upload(0.0, waypoints(3))
    fixed.on_message(0.005, request(wire, 0))
    fixed.on_message(0.010, request(wire, 1))
    assert fixed.deadline_s - 0.010 == pytest.approx(0.25)


def test_adaptive_timeout__resends_sooner_but_gives_up_no_sooner_than_the_spec(wire):
    c = MissionTransferClient(own_system=255, own_component=190, target_system=1,
                              adaptive_timeout=True, min_item_timeout_s=0.02)
    c.start_upload(0.0, waypoints(4))
    c.on_message(0.004, request(wire, 0))
    c.on_message(0.008, request(wire, 1))  # ~4 ms round trips measured
    t0, resends = 0.008, 0
    while not c.finished:
        t = c.deadline_s
        resends += len(c.on_tick(t))
    assert c.result is MissionResult.TIMEOUT
    assert t - t0 >= 6 * 0.25 - 1e-9  # the patience of 5 retries x 250 ms is kept
    assert resends > 5  # but it tried more often meanwhile


def test_upload__a_late_request_for_a_pushed_item_does_not_push_again(client, wire):
    upload_through(client, wire, waypoints(5), upto=1)
    client.on_tick(client.deadline_s)  # resend item 0
    assert client.on_message(0.3, ack(wire, mavlink.MAV_MISSION_INVALID_SEQUENCE))[0].seq == 1  # push 1
    assert client.on_message(0.31, request(wire, 1))[0].seq == 1  # the vehicle's late request: answered
    assert client.on_message(0.32, ack(wire, mavlink.MAV_MISSION_INVALID_SEQUENCE)) == []  # no push on
    assert client.on_message(0.33, request(wire, 2))[0].seq == 2


def test_upload__timeout_resends_everything_from_the_vehicles_last_request(client, wire):
    upload_through(client, wire, waypoints(5), upto=2)  # vehicle asked for 0 and 1
    client.on_tick(client.deadline_s)  # resend 1
    out = client.on_message(0.5, ack(wire, mavlink.MAV_MISSION_INVALID_SEQUENCE))
    assert [m.seq for m in out] == [2]  # a guess: the vehicle holds 1
    out = client.on_tick(client.deadline_s)
    assert [m.seq for m in out] == [1, 2]  # wrong guess or lost: both again, in order


def test_upload__timeout_gives_up_with_operation_cancelled_to_the_vehicle(client, wire):
    upload_through(client, wire, waypoints(3), upto=1)
    out = []
    while not client.finished:
        out = client.on_tick(client.deadline_s)
    assert client.result is MissionResult.TIMEOUT
    assert types(out) == ["MISSION_ACK"] and out[0].type == mavlink.MAV_MISSION_OPERATION_CANCELLED
