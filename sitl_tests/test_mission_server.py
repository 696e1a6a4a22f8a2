"""The mission-protocol server and the vehicle against a fake clock (no socket, no sleeping)."""

from __future__ import annotations

import math

import pytest

from gdgaco_mav.config import load_vehicle
from gdgaco_mav.geo.frame import LocalFrame
from gdgaco_mav.link.mavlink import mavlink
from gdgaco_mav.mission.items import MissionItem
from sitl_tests.gcs import FakeClockGcs, as_read_back, item_int_msg, route
from sitl_tests.mock_core import build_core
from sitl_tests.mock_vehicle import MISSION_STATE_ACTIVE, MISSION_STATE_COMPLETE, flat_ground

pytestmark = pytest.mark.sitl

HOME_ALT_M = 120.0
A = mavlink


def make(autopilot: str = "ardupilot", vehicle: str = "copter", **kw) -> FakeClockGcs:
    core = build_core(profile=load_vehicle(vehicle), frame=LocalFrame(origin_lat_deg=50.12, origin_lon_deg=8.50),
                      home_xy=(0.0, 0.0), ground_height=flat_ground(HOME_ALT_M), autopilot=autopilot,
                      ekf_delay_s=0.5, **kw)
    g = FakeClockGcs(core)
    g.advance(0.6)
    return g


def types(msgs) -> list[str]:
    return [m.get_type() for m in msgs]


def acks(msgs) -> list[int]:
    return [m.type for m in msgs if m.get_type() == "MISSION_ACK"]


def test_upload__silence_reasks_every_second_and_cancels_after_8_s():
    g = make()
    first = g.send(A.MAVLink_mission_count_message(1, 1, 4, 0))
    assert types(first) == ["MISSION_REQUEST"] and first[0].seq == 0
    g.advance(9.0)
    requests = [t for t, m in g.out if m.get_type() == "MISSION_REQUEST"]
    # asked at 0 s, then re-asked about once a second until the cancel at 8 s
    assert 7 <= len(requests) <= 9
    assert all(0.9 <= b - a <= 1.2 for a, b in zip(requests, requests[1:]))
    cancel = [(t, m) for t, m in g.out if m.get_type() == "MISSION_ACK"]
    assert [m.type for _, m in cancel] == [A.MAV_MISSION_OPERATION_CANCELLED]
    assert 8.0 <= cancel[0][0] - requests[0] <= 8.2
    assert max(requests) < cancel[0][0]  # quiet after the cancel


def test_upload__wrong_seq_is_invalid_sequence_and_the_transfer_continues():
    g = make()
    items = route(3)
    g.send(A.MAVLink_mission_count_message(1, 1, 4, 0))
    g.send(item_int_msg(items[0]))
    bad = g.send(item_int_msg(items[2]))  # seq 1 was asked
    assert acks(bad) == [A.MAV_MISSION_INVALID_SEQUENCE]
    again = g.advance(1.2)
    assert [m.seq for m in again if m.get_type() == "MISSION_REQUEST"] == [1]
    g.send(item_int_msg(items[1]))
    g.send(item_int_msg(items[2]))
    assert acks(g.send(item_int_msg(items[3]))) == [A.MAV_MISSION_ACCEPTED]


@pytest.mark.parametrize("bad, result", [
    (dict(frame=1), A.MAV_MISSION_UNSUPPORTED_FRAME),
    (dict(x=950_000_000), A.MAV_MISSION_INVALID_PARAM5_X),
    (dict(y=1_850_000_000), A.MAV_MISSION_INVALID_PARAM6_Y),
    (dict(command=9999), A.MAV_MISSION_UNSUPPORTED),
    (dict(command=178, param1=math.nan), A.MAV_MISSION_INVALID_PARAM1),
    (dict(param2=math.inf), A.MAV_MISSION_INVALID_PARAM2),
    (dict(z=math.nan), A.MAV_MISSION_INVALID_PARAM7),
])
def test_upload__ardupilot_error_cases_abort_with_the_right_result(bad, result):
    g = make()
    items = route(4)
    fields = {f: getattr(items[2], f) for f in MissionItem.__dataclass_fields__}
    fields.update(bad)
    items[2] = MissionItem(**fields)
    assert g.upload(items) == result
    assert not g.core.mission.receiving
    late = g.send(item_int_msg(items[3]))  # after the abort an item is an error
    assert acks(late) == [A.MAV_MISSION_ERROR]


def test_upload__nan_yaw_of_a_waypoint_is_allowed_and_reads_back_as_0():
    g = make()
    items = route(2)
    items[1] = MissionItem(seq=1, frame=6, command=16, param4=math.nan, x=items[1].x, y=items[1].y, z=30.0)
    assert g.upload(items) == A.MAV_MISSION_ACCEPTED
    assert g.core.mission.read_back(1).param4 == 0.0


def test_upload__too_many_items_is_no_space():
    g = make()
    got = g.send(A.MAVLink_mission_count_message(1, 1, 30000, 0))
    assert acks(got) == [A.MAV_MISSION_NO_SPACE]


def test_upload__failure_is_not_rolled_back():
    g = make()
    old = route(5, alt_m=40.0)
    assert g.upload(old) == A.MAV_MISSION_ACCEPTED
    new = route(5, alt_m=70.0)
    broken = list(new)
    broken[3] = MissionItem(seq=3, frame=1, command=16, x=new[3].x, y=new[3].y, z=70.0)
    assert g.upload(broken) == A.MAV_MISSION_UNSUPPORTED_FRAME
    stored = g.core.mission.items
    assert [it.z for it in stored[1:3]] == [new[1].z, new[2].z]  # new items so far
    assert [it.z for it in stored[3:]] == [old[3].z, old[4].z, old[5].z]  # old ones after them


def test_upload__second_uploader_is_denied_and_the_first_completes():
    g = make()
    items = route(3)
    g.send(A.MAVLink_mission_count_message(1, 1, len(items), 0))
    g.send(item_int_msg(items[0]))
    denied = g.send(A.MAVLink_mission_count_message(1, 1, 2, 0), sysid=254)
    assert acks(denied) == [A.MAV_MISSION_DENIED] and denied[0].target_system == 254
    assert acks(g.send(A.MAVLink_mission_request_list_message(1, 1, 0), sysid=254)) == [A.MAV_MISSION_DENIED]
    g.send(item_int_msg(items[1]))
    g.send(item_int_msg(items[2]))
    assert acks(g.send(item_int_msg(items[3]))) == [A.MAV_MISSION_ACCEPTED]


def test_read_back__ardupilot_item_0_is_home_and_int_frames_become_float_frames():
    g = make()
    items = route(3)
    assert g.upload(items) == A.MAV_MISSION_ACCEPTED
    server = g.core.mission
    home = server.read_back(0)
    assert (home.frame, home.command, home.z) == (0, 16, HOME_ALT_M)
    assert (home.x, home.y) == (501200000, 85000000)
    assert [server.read_back(i) for i in range(1, 4)] == [as_read_back(it) for it in items[1:]]


def test_mission_current__total_leaves_home_out():
    g = make()
    assert g.upload(route(5)) == A.MAV_MISSION_ACCEPTED
    assert "MISSION_CURRENT" not in types(g.advance(0.5))  # not streamed until asked
    g.command(511, 42, 100000)
    current = [m for m in g.advance(0.3) if m.get_type() == "MISSION_CURRENT"]
    # total leaves home out; seq is 0 until the mission starts, as in the capture
    assert current and (current[-1].total, current[-1].seq, current[-1].mission_state) == (5, 0, 2)


def test_px4__requests_with_request_int_has_no_home_and_reads_int_frames():
    g = make("px4")
    items = route(3, with_home=False, frame=3)
    got = g.send(A.MAVLink_mission_count_message(1, 1, 3, 0))
    assert types(got) == ["MISSION_REQUEST_INT"]
    assert g.upload(items) == A.MAV_MISSION_ACCEPTED
    back = [g.core.mission.read_back(i) for i in range(3)]
    assert [b.frame for b in back] == [6, 6, 6]
    assert [(b.x, b.y, b.z) for b in back] == [(i.x, i.y, i.z) for i in items]


def _fly_auto(g: FakeClockGcs, items) -> None:
    assert g.upload(items) == A.MAV_MISSION_ACCEPTED
    g.advance(0.1)
    if g.core.autopilot == "px4":
        assert g.command(400, 1).result == 0
        assert g.command(176, 1, 4, 4).result == 0  # AUTO.MISSION
    else:
        assert g.command(176, 1, 4).result == 0  # GUIDED
        assert g.command(400, 1).result == 0
        assert g.command(22, 0, 0, 0, 0, 0, 0, 20).result == 0
        assert g.fly_until(lambda: g.core.vehicle.relative_alt_m > 19.0, max_s=30)
        assert g.command(176, 1, 3).result == 0  # AUTO


def test_arm__refused_until_the_ekf_has_an_origin():
    core = build_core(profile=load_vehicle("copter"), frame=LocalFrame(origin_lat_deg=50.12, origin_lon_deg=8.5),
                      home_xy=(0.0, 0.0), ground_height=flat_ground(HOME_ALT_M), ekf_delay_s=5.0)
    g = FakeClockGcs(core)
    g.advance(1.0)
    assert g.command(400, 1).result == 4
    g.advance(4.5)
    assert g.command(400, 1).result == 0


def test_clear_all__refused_while_flying_a_mission_accepted_on_the_ground():
    g = make()
    _fly_auto(g, route(4, step_deg=0.002))
    g.advance(2.0)
    assert acks(g.send(A.MAVLink_mission_clear_all_message(1, 1, 0))) == [A.MAV_MISSION_ERROR]
    ground = make()
    assert ground.upload(route(2)) == A.MAV_MISSION_ACCEPTED
    assert acks(ground.send(A.MAVLink_mission_clear_all_message(1, 1, 0))) == [A.MAV_MISSION_ACCEPTED]
    assert ground.core.mission.count == 1  # home stays


def test_flight__items_reached_in_order_and_battery_drains():
    g = make()
    items = route(3, step_deg=0.0005)
    _fly_auto(g, items)
    assert g.fly_until(lambda: g.core.vehicle.mission_state == MISSION_STATE_COMPLETE, max_s=200)
    reached = [m.seq for _, m in g.out if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == [1, 2, 3]
    assert 0.0 < g.core.vehicle.battery_remaining < 1.0
    # energy matches the multirotor model: at least hover power for the time flown
    assert g.core.vehicle.energy_used_j > 180.0 * 10


def test_reupload_in_auto__keeps_seq_and_takes_the_new_item_at_once():
    g = make()
    items = route(4, step_deg=0.003)
    _fly_auto(g, items)
    g.advance(3.0)
    v = g.core.vehicle
    assert v.current_seq == 1 and v.mission_state == MISSION_STATE_ACTIVE
    moved = route(4, step_deg=0.003, lon0=8.51)
    assert g.upload(moved) == A.MAV_MISSION_ACCEPTED
    assert v.mode == "AUTO" and v.current_seq == 1
    assert v._active == as_read_back(moved[1])  # flying to the new item 1 now


def test_reupload_shorter_than_current_seq__finishes_the_old_item():
    g = make()
    items = route(4, step_deg=0.0005)
    _fly_auto(g, items)
    assert g.fly_until(lambda: g.core.vehicle.current_seq == 3, max_s=200)
    old_target = g.core.vehicle._active
    assert g.upload(route(1)) == A.MAV_MISSION_ACCEPTED
    assert g.core.vehicle._active == old_target
    assert g.fly_until(lambda: g.core.vehicle.mission_state == MISSION_STATE_COMPLETE, max_s=100)
    assert [m.seq for _, m in g.out if m.get_type() == "MISSION_ITEM_REACHED"][-1] == 3


def test_partial_write_in_flight__takes_effect_at_once():
    g = make()
    items = route(4, step_deg=0.003)
    _fly_auto(g, items)
    g.advance(2.0)
    new1 = MissionItem(seq=1, frame=6, command=16, x=items[1].x + 10000, y=items[1].y, z=55.0)
    got = g.send(A.MAVLink_mission_write_partial_list_message(1, 1, 1, 1, 0))
    assert types(got) == ["MISSION_REQUEST"] and got[0].seq == 1
    assert acks(g.send(item_int_msg(new1))) == [A.MAV_MISSION_ACCEPTED]
    assert g.core.vehicle._active == as_read_back(new1) and g.core.mission.count == 5


def test_px4__in_flight_upload_jumps_to_the_closest_item():
    g = make("px4")
    items = route(4, with_home=False, step_deg=0.002)
    _fly_auto(g, items)
    assert g.fly_until(lambda: g.core.vehicle.current_seq == 2, max_s=300)
    # same route reversed: the closest item to the vehicle is now near the end
    rev = [MissionItem(seq=i, frame=it.frame, command=16, x=it.x, y=it.y, z=it.z)
           for i, it in enumerate(reversed(items))]
    assert g.upload(rev) == A.MAV_MISSION_ACCEPTED
    v = g.core.vehicle
    x, y, z = v._item_position(rev[v.current_seq])
    dists = [math.dist(v._item_position(it), (v.x_m, v.y_m, v.z_m)) for it in rev]
    assert v.current_seq == dists.index(min(dists)) and v.current_seq >= 1


def test_nack_fault__item_k_is_refused_once_then_accepted():
    g = make(nacks=[(2, 1)])
    items = route(3)
    assert g.upload(items) == A.MAV_MISSION_ERROR
    assert g.upload(items) == A.MAV_MISSION_ACCEPTED


def test_ugv__drives_the_mission_on_the_terrain_with_the_ground_energy_model(sample_dir):
    from gdgaco_mav.geo.dem import load_terrain
    from gdgaco_mav.energy.models import ground_power_w
    from sitl_tests.mock_vehicle import terrain_ground

    terrain = load_terrain(sample_dir / "taunus_srtm3_N50E008_crop.tif")
    profile = load_vehicle("ugv")
    core = build_core(profile=profile, frame=terrain.frame, home_xy=(0.0, 0.0),
                      ground_height=terrain_ground(terrain), ekf_delay_s=0.5, speedup=10.0)
    g = FakeClockGcs(core)
    g.advance(0.6)
    lat0, lon0, _ = (float(v) for v in terrain.frame.to_geodetic(0.0, 0.0))
    items = route(2, lat0=lat0, lon0=lon0, step_deg=0.0002, alt_m=0.0)
    assert g.upload(items) == A.MAV_MISSION_ACCEPTED
    assert g.command(22, 0, 0, 0, 0, 0, 0, 10).result == 3  # a rover does not take off
    assert g.command(400, 1).result == 0
    assert g.command(176, 1, 10).result == 0  # Rover AUTO
    v = core.vehicle
    agl, power = [], []
    while v.mission_state != MISSION_STATE_COMPLETE and g.now_s < 60:
        g.advance(0.5)
        agl.append(v.agl_m)
        if v.speed_m_s > 0.5:
            grade = math.atan2(v.vz_m_s, v.speed_m_s)
            power.append((v.power_w, float(ground_power_w(v.speed_m_s, grade, mass_kg=50.0,
                                                          params=profile.ground_energy))))
    assert v.mission_state == MISSION_STATE_COMPLETE
    assert [m.seq for _, m in g.out if m.get_type() == "MISSION_ITEM_REACHED"] == [1, 2]
    assert max(abs(a) for a in agl) < 1e-6  # on the ground all the way
    assert power and all(abs(p - q) / q < 0.35 for p, q in power)  # eq. 5 (plus the m·a term)
    assert v.mode == "HOLD" and v.battery_remaining < 1.0


def test_do_change_speed__item_and_command_change_the_kinematic_speed():
    g = make()
    items = route(3, step_deg=0.003)
    items.insert(1, MissionItem(seq=1, frame=2, command=178, param1=1, param2=3.0, param3=-1))
    items = [MissionItem(**{**{f: getattr(it, f) for f in MissionItem.__dataclass_fields__}, "seq": i})
             for i, it in enumerate(items)]
    _fly_auto(g, items)
    g.advance(3.0)
    v = g.core.vehicle
    assert v.speed_override_m_s == 3.0 and abs(v.speed_m_s - 3.0) < 0.05
    assert g.command(178, 1, 6.0, -1).result == 0
    g.advance(1.0)
    assert abs(v.speed_m_s - 6.0) < 0.05


# --- PX4 (MavlinkMissionManager) ------------------------------------------------------------
def test_px4__failed_upload_is_rolled_back_to_the_old_mission():
    g = make("px4")
    old = route(4, with_home=False, alt_m=40.0)
    assert g.upload(old) == A.MAV_MISSION_ACCEPTED
    broken = route(4, with_home=False, alt_m=70.0)
    broken[2] = MissionItem(seq=2, frame=11, command=16, x=broken[2].x, y=broken[2].y, z=70.0)  # terrain frame
    assert g.upload(broken) == A.MAV_MISSION_UNSUPPORTED_FRAME
    assert g.core.mission.items == old  # the inactive buffer was dropped


def test_px4__unexpected_seq_is_ignored_and_a_duplicate_final_item_is_accepted_again():
    g = make("px4")
    items = route(2, with_home=False)
    g.send(A.MAVLink_mission_count_message(1, 1, 2, 0))
    assert g.send(item_int_msg(items[1])) == []  # seq 0 was asked: ignored, no INVALID_SEQUENCE
    g.send(item_int_msg(items[0]))
    assert acks(g.send(item_int_msg(items[1]))) == [A.MAV_MISSION_ACCEPTED]
    assert acks(g.send(item_int_msg(items[1]))) == [A.MAV_MISSION_ACCEPTED]  # final ACK lost, re-sent
    assert acks(g.send(item_int_msg(items[0]))) == [A.MAV_MISSION_ERROR]


def test_px4__second_station_gets_error_and_silence_drops_the_upload_without_an_ack():
    g = make("px4")
    g.send(A.MAVLink_mission_count_message(1, 1, 3, 0))
    assert acks(g.send(A.MAVLink_mission_count_message(1, 1, 2, 0), sysid=254)) == [A.MAV_MISSION_ERROR]
    start = g.now_s
    g.advance(6.0)
    after = [(t, m) for t, m in g.out if t > start]
    requests = [t for t, m in after if m.get_type() == "MISSION_REQUEST_INT"]
    assert 15 <= len(requests) <= 21  # every 0.25 s for 5 s
    assert not [m for _, m in after if m.get_type() == "MISSION_ACK"]
    assert not g.core.mission.receiving


def test_px4__download_is_stateful_and_out_of_order_requests_abort_it():
    g = make("px4")
    items = route(3, with_home=False)
    assert g.upload(items) == A.MAV_MISSION_ACCEPTED
    assert g.send(A.MAVLink_mission_request_int_message(1, 1, 0, 0)) == []  # no REQUEST_LIST: ignored
    assert g.send(A.MAVLink_mission_request_list_message(1, 1, 0))[0].count == 3
    first = g.send(A.MAVLink_mission_request_int_message(1, 1, 0, 0))
    again = g.send(A.MAVLink_mission_request_int_message(1, 1, 0, 0))
    assert [m.seq for m in first + again] == [0, 0]  # the previous one is answered again
    assert acks(g.send(A.MAVLink_mission_request_int_message(1, 1, 2, 0))) == [A.MAV_MISSION_ERROR]


def test_px4__clear_all_is_accepted_in_flight():
    g = make("px4")
    _fly_auto(g, route(4, with_home=False, step_deg=0.002))
    g.advance(2.0)
    assert acks(g.send(A.MAVLink_mission_clear_all_message(1, 1, 0))) == [A.MAV_MISSION_ACCEPTED]
    assert g.core.mission.count == 0


def test_waypoint_hold__waits_param1_seconds_there_before_reporting_it_reached():
    g = make()
    items = route(2, step_deg=0.0003)
    items[1] = MissionItem(seq=1, frame=6, command=16, param1=10.0, x=items[1].x, y=items[1].y, z=items[1].z)
    _fly_auto(g, items)
    v = g.core.vehicle
    x, y, z = v._item_position(items[1])
    assert g.fly_until(lambda: math.dist((v.x_m, v.y_m, v.z_m), (x, y, z)) < 1.0, max_s=60)
    arrived = g.now_s
    assert g.fly_until(lambda: v.current_seq == 2, max_s=20)
    reached = [(t, m.seq) for t, m in g.out if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached[0][1] == 1 and 9.5 <= reached[0][0] - arrived <= 10.5


def test_upload__float_mission_item_of_an_old_station_is_stored_in_dege7():
    g = make()
    g.send(A.MAVLink_mission_count_message(1, 1, 2, 0))
    g.send(item_int_msg(route(1)[0]))
    done = g.send(A.MAVLink_mission_item_message(1, 1, 1, 3, 16, 0, 1, 0, 0, 0, 0, 50.1234567, 8.5432101, 30.0, 0))
    assert acks(done) == [A.MAV_MISSION_ACCEPTED]
    stored = g.core.mission.items[1]
    assert (stored.frame, stored.x, stored.y, stored.z) == (3, 501234567, 85432101, 30.0)
    back = g.send(A.MAVLink_mission_request_message(1, 1, 1, 0))  # float read-back for a float station
    assert back[0].get_type() == "MISSION_ITEM" and abs(back[0].x - 50.1234567) < 1e-6


def test_request_data_stream__old_style_stream_groups_start_and_stop():
    g = make()
    g.send(A.MAVLink_request_data_stream_message(1, 1, 6, 5, 1))  # MAV_DATA_STREAM_POSITION at 5 Hz
    got = [m for m in g.advance(1.0) if m.get_type() == "GLOBAL_POSITION_INT"]
    assert 4 <= len(got) <= 6
    g.send(A.MAVLink_request_data_stream_message(1, 1, 6, 5, 0))  # stop
    assert not [m for m in g.advance(1.0) if m.get_type() == "GLOBAL_POSITION_INT"]


def test_auto__refused_without_a_mission_or_on_the_ground_without_a_takeoff_item():
    g = make()
    assert g.command(176, 1, 3).result == 4  # no mission beyond home
    assert g.upload(route(2)) == A.MAV_MISSION_ACCEPTED
    assert g.command(176, 1, 4).result == 0 and g.command(400, 1).result == 0
    assert g.command(176, 1, 3).result == 4  # armed on the ground, first item is not a takeoff
    texts = [m.text for _, m in g.out if m.get_type() == "STATUSTEXT"]
    assert "Auto: Missing Takeoff Cmd" in texts
    with_takeoff = route(2)
    with_takeoff.insert(1, MissionItem(seq=1, frame=6, command=22, x=0, y=0, z=10.0))
    with_takeoff = [MissionItem(**{**{f: getattr(it, f) for f in MissionItem.__dataclass_fields__}, "seq": i})
                    for i, it in enumerate(with_takeoff)]
    assert g.upload(with_takeoff) == A.MAV_MISSION_ACCEPTED
    assert g.command(176, 1, 3).result == 0
    assert g.command(300, 0, 0).result == 0  # MISSION_START: ArduCopter waits for it on the ground
    assert g.fly_until(lambda: g.core.vehicle.relative_alt_m > 9.0, max_s=20)


def test_auto__on_the_ground_the_takeoff_must_be_the_current_item_and_mission_start_is_needed():
    g = make()
    items = route(3)
    items.insert(1, MissionItem(seq=1, frame=6, command=22, x=0, y=0, z=10.0))
    items = [MissionItem(**{**{f: getattr(it, f) for f in MissionItem.__dataclass_fields__}, "seq": i})
             for i, it in enumerate(items)]
    assert g.upload(items) == A.MAV_MISSION_ACCEPTED
    assert g.command(176, 1, 4).result == 0 and g.command(400, 1).result == 0
    g.send(A.MAVLink_mission_set_current_message(1, 1, 3))
    assert g.command(176, 1, 3).result == 4  # real ArduCopter: "Auto: Missing Takeoff Cmd" (item 3 current)
    g.send(A.MAVLink_mission_set_current_message(1, 1, 1))
    assert g.command(176, 1, 3).result == 0  # the take-off current: AUTO accepted
    g.advance(12.0)  # no MISSION_START: waits on the ground, disarms after DISARM_DELAY (10 s)
    assert not g.core.vehicle.armed and g.core.vehicle.relative_alt_m < 1.0
    assert "Disarming motors" in [m.text for _, m in g.out if m.get_type() == "STATUSTEXT"]
