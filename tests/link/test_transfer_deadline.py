"""No peer can keep a transfer alive: whatever the vehicle sends, and however fast, an upload or a
download ends by its total deadline, which nothing the peer sends moves (hypothesis, fake clock)."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from gdgaco_mav.link.mavlink import mavlink
from gdgaco_mav.link.results import MissionResult
from gdgaco_mav.link.transfer import MissionTransferClient, item_to_msg
from gdgaco_mav.mission.items import MissionItem
from tests.link._peers import Wire, waypoints

N_ITEMS = 6


def _message(kind: str, value: int):
    if kind == "request":
        return mavlink.MAVLink_mission_request_message(255, 190, value, 0)
    if kind == "request_int":
        return mavlink.MAVLink_mission_request_int_message(255, 190, value, 0)
    if kind == "ack":
        return mavlink.MAVLink_mission_ack_message(255, 190, value, 0)
    if kind == "count":
        return mavlink.MAVLink_mission_count_message(255, 190, value, 0)
    item = MissionItem(seq=value, frame=3, command=16, x=473_977_420, y=85_455_940, z=30.0)
    return item_to_msg(item, 255, 190)


#: what a hostile vehicle sends: any mission message with any small seq / count / result,
#: after any pause from nothing to a little over the item timeout
peer_messages = st.lists(st.tuples(
    st.sampled_from(["request", "request_int", "ack", "count", "item"]),
    st.integers(0, 16),
    st.floats(0.0, 0.3),
), min_size=1, max_size=400)


def _drive(client: MissionTransferClient, wire: Wire, script, now: float) -> float:
    """Feed the script (repeated) until the client finishes; returns the time it finished."""
    give_up = client.give_up_s
    steps = 0
    while client.busy:
        kind, value, pause = script[steps % len(script)]
        steps += 1
        now += max(pause, 1e-4)  # a link delivers at most 10 000 messages a second
        if now >= client.deadline_s:  # the caller's loop wakes the machine at its deadline
            due = client.deadline_s
            client.on_tick(due)
            now = due
            continue
        if kind == "count" and client.operation.value != "download":
            kind = "ack"
        key = (kind, value)
        if key not in _decoded:  # encoded and decoded once through real codecs, then reused
            _decoded[key] = wire.to_gcs(_message(kind, value))
        client.on_message(now, _decoded[key])
        if client.operation.value == "upload":
            assert client.give_up_s == give_up  # nothing the vehicle sends moves the deadline
        assert steps < 1_000_000
    return now


_decoded: dict = {}


@settings(max_examples=80, deadline=None)
@given(script=peer_messages)
def test_upload__ends_by_its_total_deadline_whatever_the_vehicle_sends(script):
    client = MissionTransferClient(own_system=255, own_component=190, target_system=1, target_component=1)
    client.start_upload(0.0, waypoints(N_ITEMS))
    give_up = client.give_up_s
    assert give_up == (client.retries + 1) * (client.timeout_s + N_ITEMS * client.item_timeout_s)
    end = _drive(client, Wire(), script, 0.0)
    assert client.finished and end <= give_up + 0.3
    assert client.result is not None


@settings(max_examples=80, deadline=None)
@given(script=peer_messages)
def test_download__ends_by_its_total_deadline_whatever_the_vehicle_sends(script):
    client = MissionTransferClient(own_system=255, own_component=190, target_system=1, target_component=1)
    client.start_download(0.0)
    end = _drive(client, Wire(), script, 0.0)
    # the deadline is fixed when the count arrives: at most the patience for 16 items
    assert client.finished and end <= (client.retries + 1) * (client.timeout_s + 16 * client.item_timeout_s) + 0.3
    if client.result is MissionResult.ACCEPTED:
        assert all(it.frame == 3 for it in client.outcome.items)
