"""Telemetry and traffic parsers: hand-made messages, and a replay of real ArduCopter SITL traffic."""

from __future__ import annotations

import pytest

from gdgaco_mav.link.mavlink import mavlink, mavutil
from gdgaco_mav.link.telemetry import Telemetry, message_interval_command
from gdgaco_mav.world.traffic import AltitudeDatum, TrafficObservation
from tests.link._peers import Wire


@pytest.fixture
def wire() -> Wire:
    return Wire()


def test_heartbeat__mode_armed_autopilot_type(wire):
    t = Telemetry()
    hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                           mavlink.MAV_MODE_FLAG_SAFETY_ARMED | 1, 3, 4, 3)
    t.update(5.0, wire.to_gcs(hb))
    s = t.state
    assert (s.mode, s.armed, s.is_ardupilot, s.vehicle_type, s.heartbeat_s) == ("AUTO", True, True, 2, 5.0)


def test_heartbeat__of_a_gcs_or_another_vehicle_is_ignored(wire):
    t = Telemetry()
    t.update(1.0, wire.from_other(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), 255, 190))
    t.update(1.0, wire.from_other(mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3), 2, 1))
    assert t.state.heartbeat_s is None


def test_position__ignored_while_lat_lon_zero_then_converted(wire):
    t = Telemetry()
    t.update(1.0, wire.to_gcs(mavlink.MAVLink_global_position_int_message(1, 0, 0, 5000, 0, 0, 0, 0, 65535)))
    assert not t.state.has_position and t.ignored_positions == 1
    t.update(2.0, wire.to_gcs(mavlink.MAVLink_global_position_int_message(
        2, -353632610, 1491652299, 604090, 20000, 150, -250, -100, 9000)))
    s = t.state
    assert s.lat_deg == pytest.approx(-35.363261) and s.alt_amsl_m == pytest.approx(604.09)
    assert s.rel_alt_m == pytest.approx(20.0) and s.vel_ned_m_s == (1.5, -2.5, -1.0) and s.heading_deg == 90.0


def test_battery__power_is_voltage_times_current(wire):
    t = Telemetry()
    bat = mavlink.MAVLink_battery_status_message(0, 0, 0, 2500, [12600] + [65535] * 9, 1550, -1, -1, 80)
    t.update(1.0, wire.to_gcs(bat))
    assert t.state.voltage_v == pytest.approx(12.6) and t.state.current_a == pytest.approx(15.5)
    assert t.state.power_w == pytest.approx(12.6 * 15.5) and t.state.battery_remaining_pct == 80
    sys_status = mavlink.MAVLink_sys_status_message(0, 0, 0, 0, 11000, 1000, 50, 0, 0, 0, 0, 0, 0)
    t.update(2.0, wire.to_gcs(sys_status))  # BATTERY_STATUS keeps precedence while fresh
    assert t.state.voltage_v == pytest.approx(12.6)
    t.update(9.0, wire.to_gcs(sys_status))
    assert t.state.power_w == pytest.approx(110.0)


def test_sys_status__unknown_current_gives_no_power(wire):
    t = Telemetry()
    t.update(1.0, wire.to_gcs(mavlink.MAVLink_sys_status_message(0, 0, 0, 0, 11000, -1, -1, 0, 0, 0, 0, 0, 0)))
    assert t.state.voltage_v == pytest.approx(11.0) and t.state.power_w is None


def test_mission_current_and_reached(wire):
    t = Telemetry()
    t.update(1.0, wire.to_gcs(mavlink.MAVLink_mission_current_message(3, 5)))
    t.update(1.0, wire.to_gcs(mavlink.MAVLink_mission_item_reached_message(2)))
    assert (t.state.mission_seq, t.state.mission_total, t.state.reached_seq) == (3, 5, 2)


def test_adsb__becomes_si_observations_from_any_source(wire):
    t = Telemetry()
    adsb = mavlink.MAVLink_adsb_vehicle_message(0xABCDEF, -353600000, 1491600000, 0, 700000, 9000, 5000,
                                                -100, b"QFA12\x00\x00\x00\x00", 1, 1, 0x1FF, 1200)
    t.update(1.0, wire.from_other(adsb, 1, 156))
    reports = t.drain_traffic()
    assert len(reports) == 1 and isinstance(reports[0], TrafficObservation)
    r = reports[0]
    assert (r.icao_address, r.lat_deg, r.callsign, r.source_component, r.age_s) == \
        (0xABCDEF, -35.36, "QFA12", 156, 1.0)
    assert r.altitudes[0].value_m == 700.0 and r.altitudes[0].datum is AltitudeDatum.QNH
    # heading 90 deg at 50 m/s, 1 m/s down; both velocity parts valid with flags 0x1FF
    assert r.velocity_east_m_s == pytest.approx(50.0) and abs(r.velocity_north_m_s) < 1e-9
    assert r.velocity_up_m_s == -1.0 and r.horizontal_velocity_valid and r.vertical_velocity_valid
    assert t.drain_traffic() == [] and "adsb:ABCDEF" in t.traffic_latest


def test_open_drone_id_location__decoded_with_ellipsoid_and_pressure_datums(wire):
    t = Telemetry()
    rid = mavlink.MAVLink_open_drone_id_location_message(
        0, 0, bytes(range(1, 21)), 2, 18000, 500, -150, 501000000, 85000000, 390.0, 437.0, 0, 60.0,
        0, 0, 0, 0, 1800.0, 0)
    t.update(2.0, wire.from_other(rid, 7, 236))
    (r,) = t.drain_traffic()
    assert r.source == "remote_id" and r.ident == bytes(range(1, 21)).hex() and r.key.startswith("rid:")
    assert (r.lat_deg, r.lon_deg) == (50.1, 8.5) and not r.from_local_system
    assert [(a.value_m, a.datum) for a in r.altitudes] == [
        (437.0, AltitudeDatum.WGS84_ELLIPSOID), (390.0, AltitudeDatum.PRESSURE), (60.0, AltitudeDatum.TAKEOFF)]
    assert r.velocity_north_m_s == pytest.approx(-5.0) and r.velocity_up_m_s == -1.5


def test_corrupt_traffic_is_dropped_and_counted(wire):
    t = Telemetry()
    bad = mavlink.MAVLink_adsb_vehicle_message(1, 2_000_000_000, 0, 0, 0, 0, 0, 0, b"", 0, 0, 0x1FF, 0)  # 200 deg
    t.update(1.0, wire.from_other(bad, 1, 156))
    rid = mavlink.MAVLink_open_drone_id_location_message(
        0, 0, b"\x01" * 20, 2, 0, 0, 0, 501000000, 85000000, -1000.0, float("inf"), 0, -1000.0,
        0, 0, 0, 0, 0.0, 0)
    t.update(1.0, wire.from_other(rid, 1, 1))
    assert t.drain_traffic() == [] and t.traffic_dropped == {"ADSB_VEHICLE": 1, "OPEN_DRONE_ID_LOCATION": 1}


def test_message_interval_command__rate_to_microseconds():
    cmd = message_interval_command(1, 1, 33, 5.0)
    assert (cmd.command, cmd.param1, cmd.param2) == (511, 33.0, 200000.0)
    assert message_interval_command(1, 1, 33, 0).param2 == -1.0


def test_replay_of_arducopter_sitl_tlog(shared_captures):
    """The real capture: boot with lat = lon = 0, home, battery, mission progress, 11 ADS-B aircraft."""
    log = mavutil.mavlink_connection(str(shared_captures / "arducopter-sitl-flight.tlog"))
    t = Telemetry(system_id=1, component_id=1)
    modes, n = set(), 0
    while (msg := log.recv_match()) is not None:
        t.update(msg._timestamp, msg)
        modes.add(t.state.mode)
        n += 1
    s = t.state
    assert n > 4000
    assert s.is_ardupilot and s.vehicle_type == mavlink.MAV_TYPE_QUADROTOR
    assert (s.home_lat_deg, s.home_lon_deg) == (pytest.approx(-35.363261, abs=1e-6), pytest.approx(149.165230, abs=1e-6))
    assert s.home_alt_amsl_m == pytest.approx(584.0, abs=0.5)
    assert t.ignored_positions > 0  # before the EKF origin
    assert s.has_position and abs(s.lat_deg - -35.3632) < 0.01
    assert s.voltage_v is not None and s.voltage_v > 0
    assert {"AUTO", "RTL"} <= modes
    assert s.reached_seq is not None and s.reached_seq >= 4
    assert len(t.traffic_latest) == 11
    assert all(r.horizontal_velocity_valid and r.vertical_velocity_valid and r.simulated
               for r in t.traffic_latest.values())
