"""Traffic report value types: MAVLink units kept, built field by field from real MAVLink messages."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mav

from gdgaco_mav.world.traffic import AdsbFlags, RemoteIdReport, TrafficReport


def test_traffic_report__from_adsb_vehicle_message_keeps_mavlink_units():
    msg = mav.MAVLink_adsb_vehicle_message(
        ICAO_address=0xABC123, lat=-353632610, lon=1491652300, altitude_type=0, altitude=50_000,
        heading=9000, hor_velocity=2500, ver_velocity=-100, callsign=b"SIM01\x00\x00\x00\x00",
        emitter_type=1, tslc=2, flags=0x1FF, squawk=1200)
    r = TrafficReport.from_fields(msg, source_system=1, source_component=156)
    assert (r.icao_address, r.lat_e7, r.lon_e7, r.altitude_mm) == (0xABC123, -353632610, 1491652300, 50_000)
    assert (r.heading_cdeg, r.hor_velocity_cm_s, r.ver_velocity_cm_s, r.tslc_s) == (9000, 2500, -100, 2)
    assert r.callsign == "SIM01" and r.source_component == 156
    assert r.has(AdsbFlags.VALID_VELOCITY) and r.has(AdsbFlags.VALID_COORDS)


def test_traffic_report__rejects_out_of_range_fields():
    with pytest.raises(ValueError, match="heading_cdeg"):
        TrafficReport(icao_address=1, lat_e7=0, lon_e7=0, altitude_mm=0, heading_cdeg=-1)
    with pytest.raises(ValueError, match="tslc_s"):
        TrafficReport(icao_address=1, lat_e7=0, lon_e7=0, altitude_mm=0, tslc_s=300)


def test_remote_id_report__from_open_drone_id_location_message():
    msg = mav.MAVLink_open_drone_id_location_message(
        target_system=0, target_component=0, id_or_mac=bytes(range(1, 21)), status=2, direction=18000,
        speed_horizontal=300, speed_vertical=-50, latitude=500000000, longitude=86000000,
        altitude_barometric=-1000.0, altitude_geodetic=250.5, height_reference=1, height=30.0,
        horizontal_accuracy=0, vertical_accuracy=0, barometer_accuracy=0, speed_accuracy=0,
        timestamp=1234.5, timestamp_accuracy=0)
    r = RemoteIdReport.from_fields(msg, source_system=3)
    assert r.key == bytes(range(1, 21)).hex()
    assert (r.direction_cdeg, r.speed_horizontal_cm_s, r.speed_vertical_cm_s) == (18000, 300, -50)
    assert r.altitude_geodetic_m == 250.5 and r.height_reference == 1


def test_remote_id_report__needs_an_identity():
    with pytest.raises(ValueError, match="id_or_mac or uas_id"):
        RemoteIdReport(lat_e7=1, lon_e7=1)
