"""Property tests of the ArduPilot and PX4 mission servers: any message sequence keeps the store sane."""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings, strategies as st
import pytest

from gdgaco_mav.link.mavlink import mavlink as A
from gdgaco_mav.mission.items import MissionItem
from sitl_tests.gcs import item_int_msg, route
from sitl_tests.mock_mission import MissionServer, Px4MissionServer, ap_store

pytestmark = pytest.mark.sitl

HOME = (501200000, 85000000, 120.0)
ROUTE = route(8)

ops = st.lists(st.one_of(
    st.tuples(st.just("count"), st.integers(0, 9), st.sampled_from([255, 254])),
    st.tuples(st.just("item"), st.integers(0, 9), st.sampled_from([255, 254])),
    st.tuples(st.just("bad_item"), st.integers(0, 9), st.sampled_from([255, 254])),
    st.tuples(st.just("request_list"), st.just(0), st.sampled_from([255, 254])),
    st.tuples(st.just("request"), st.integers(0, 9), st.sampled_from([255, 254])),
    st.tuples(st.just("ack"), st.just(0), st.sampled_from([255, 254])),
    st.tuples(st.just("clear"), st.just(0), st.sampled_from([255, 254])),
    st.tuples(st.just("partial"), st.integers(0, 9), st.sampled_from([255, 254])),
    st.tuples(st.just("wait"), st.integers(1, 30), st.just(0)),
), max_size=40)


def _item(seq: int, bad: bool = False) -> MissionItem:
    base = ROUTE[min(seq, len(ROUTE) - 1)]
    return MissionItem(seq=seq, frame=1 if bad else base.frame, command=16, x=base.x, y=base.y, z=base.z)


def _apply(server, op, now: float) -> tuple[float, list]:
    kind, n, sysid = op
    if kind == "wait":
        out = []
        for _ in range(n):
            now += 0.1
            out += server.update(now)
        return now, out
    msg = {
        "count": lambda: A.MAVLink_mission_count_message(1, 1, n, 0),
        "item": lambda: item_int_msg(_item(n)),
        "bad_item": lambda: item_int_msg(_item(n, bad=True)),
        "request_list": lambda: A.MAVLink_mission_request_list_message(1, 1, 0),
        "request": lambda: A.MAVLink_mission_request_int_message(1, 1, n, 0),
        "ack": lambda: A.MAVLink_mission_ack_message(1, 1, 0, 0),
        "clear": lambda: A.MAVLink_mission_clear_all_message(1, 1, 0),
        "partial": lambda: A.MAVLink_mission_write_partial_list_message(1, 1, n, min(n + 1, 9), 0),
    }[kind]()
    return now, server.handle(msg, sysid, 190, now)


def _complete_upload(server, items, now: float) -> int | None:
    got = server.handle(A.MAVLink_mission_count_message(1, 1, len(items), 0), 255, 190, now)
    for _ in range(len(items) + 1):
        acks = [m.type for m in got if m.get_type() == "MISSION_ACK" and m.target_system == 255]
        reqs = [m for m in got if m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT")]
        if reqs:
            got = server.handle(item_int_msg(items[reqs[-1].seq]), 255, 190, now)
        elif acks:
            return acks[-1]
        else:
            return None
    return None


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ops)
def test_ardupilot_server__any_sequence_keeps_a_contiguous_store_with_home_first(sequence):
    server = MissionServer(autopilot="ardupilot", home=lambda: HOME)
    now = 0.0
    for op in sequence:
        now, out = _apply(server, op, now)
        assert all(it.seq == i for i, it in enumerate(server.items))
        if server.items:
            assert (server.items[0].frame, server.items[0].x, server.items[0].y) == (0, HOME[0], HOME[1])
        for m in out:  # every answer goes to a station that spoke
            assert getattr(m, "target_system", 255) in (255, 254)
    # whatever happened, after 9 s of silence a clean upload from one station succeeds
    for _ in range(90):
        now += 0.1
        server.update(now)
    assert _complete_upload(server, ROUTE, now) == A.MAV_MISSION_ACCEPTED
    assert server.items[1:] == [ap_store(it) for it in ROUTE[1:]]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ops)
def test_px4_server__the_stored_mission_is_always_one_that_was_uploaded_whole(sequence):
    server = Px4MissionServer(autopilot="px4", home=lambda: HOME)
    now = 0.0
    for op in sequence:
        kind, n, _ = op
        before = list(server.items)
        now, out = _apply(server, op, now)
        assert all(it.seq == i for i, it in enumerate(server.items))
        if server.items != before:  # changed only by a completed upload (or a clear)
            accepted = [m for m in out if m.get_type() == "MISSION_ACK" and m.type == A.MAV_MISSION_ACCEPTED]
            assert accepted or kind == "clear"
    for _ in range(60):
        now += 0.1
        server.update(now)
    items = [_item(i) for i in range(5)]
    assert _complete_upload(server, items, now) == A.MAV_MISSION_ACCEPTED
    assert server.items == items
