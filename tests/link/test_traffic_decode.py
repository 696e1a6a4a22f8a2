"""ADSB_VEHICLE and OPEN_DRONE_ID_LOCATION → SI observations: units, flags, sentinels and datums."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mav

from gdgaco_mav.errors import TrafficDecodeError
from gdgaco_mav.link.traffic_decode import AdsbFlags, decode_adsb, decode_remote_id, own_icao_from_param
from gdgaco_mav.world.traffic import AltitudeDatum

ALL = 0x1FF


def adsb_msg(*, flags=ALL, altitude_type=0, heading=9000, lat=-353632610, tslc=2, sys=1, comp=156):
    m = mav.MAVLink_adsb_vehicle_message(
        ICAO_address=0xABC123, lat=lat, lon=1491652300, altitude_type=altitude_type, altitude=50_000,
        heading=heading, hor_velocity=2500, ver_velocity=-100, callsign=b"SIM01\x00\x00\x00\x00",
        emitter_type=1, tslc=tslc, flags=flags, squawk=1200)
    m._header = mav.MAVLink_header(m.id, srcSystem=sys, srcComponent=comp)
    return m


def rid_msg(*, id_or_mac=bytes(range(1, 21)), direction=18000, speed_h=300, speed_v=-50, lat=500000000,
            lon=86000000, baro=-1000.0, geodetic=250.5, height_ref=1, height=30.0, sys=3, comp=1):
    m = mav.MAVLink_open_drone_id_location_message(
        target_system=0, target_component=0, id_or_mac=id_or_mac, status=2, direction=direction,
        speed_horizontal=speed_h, speed_vertical=speed_v, latitude=lat, longitude=lon,
        altitude_barometric=baro, altitude_geodetic=geodetic, height_reference=height_ref, height=height,
        horizontal_accuracy=0, vertical_accuracy=0, barometer_accuracy=0, speed_accuracy=0,
        timestamp=1234.5, timestamp_accuracy=0)
    m._header = mav.MAVLink_header(m.id, srcSystem=sys, srcComponent=comp)
    return m


def test_adsb__si_units_and_the_altitude_datum_from_altitude_type():
    o = decode_adsb(adsb_msg())
    assert (o.ident, o.icao_address, o.key) == ("ABC123", 0xABC123, "adsb:ABC123")
    assert (o.lat_deg, o.lon_deg) == (-35.363261, 149.16523)
    assert [(a.value_m, a.datum) for a in o.altitudes] == [(50.0, AltitudeDatum.QNH)]
    assert o.velocity_east_m_s == pytest.approx(25.0) and abs(o.velocity_north_m_s) < 1e-9
    assert o.velocity_up_m_s == -1.0 and o.age_s == 2.0 and o.callsign == "SIM01"
    assert (o.source_system, o.source_component, o.emitter_type, o.simulated) == (1, 156, 1, True)
    assert decode_adsb(adsb_msg(altitude_type=1)).altitudes[0].datum is AltitudeDatum.AMSL


@pytest.mark.parametrize("missing, check", [
    (AdsbFlags.VALID_COORDS, lambda o: o.lat_deg is None and not o.has_position),
    (AdsbFlags.VALID_ALTITUDE, lambda o: o.altitudes == ()),
    (AdsbFlags.VALID_HEADING, lambda o: not o.horizontal_velocity_valid and o.velocity_east_m_s == 0.0),
    (AdsbFlags.VALID_VELOCITY, lambda o: not o.horizontal_velocity_valid),
    (AdsbFlags.VERTICAL_VELOCITY_VALID, lambda o: not o.vertical_velocity_valid and o.velocity_up_m_s == 0.0),
    (AdsbFlags.VALID_CALLSIGN, lambda o: o.callsign == ""),
])
def test_adsb__each_validity_flag_is_honoured(missing, check):
    assert check(decode_adsb(adsb_msg(flags=ALL & ~missing)))


def test_adsb__values_no_sender_can_mean_are_typed_errors():
    with pytest.raises(TrafficDecodeError, match="latitude 214"):
        decode_adsb(adsb_msg(lat=2**31 - 1))
    with pytest.raises(TrafficDecodeError, match="heading 600"):
        decode_adsb(adsb_msg(heading=60000))
    assert decode_adsb(adsb_msg(heading=60000, flags=ALL & ~AdsbFlags.VALID_HEADING)).horizontal_velocity_valid is False


def test_remote_id__geodetic_is_ellipsoid_height_barometric_is_pressure_altitude():
    o = decode_remote_id(rid_msg(baro=210.0))
    assert o.key == "rid:" + bytes(range(1, 21)).hex() and not o.from_local_system
    assert [(a.value_m, a.datum) for a in o.altitudes] == [
        (250.5, AltitudeDatum.WGS84_ELLIPSOID), (210.0, AltitudeDatum.PRESSURE), (30.0, AltitudeDatum.GROUND)]
    assert o.velocity_north_m_s == pytest.approx(-3.0) and o.velocity_up_m_s == -0.5
    assert decode_remote_id(rid_msg(height_ref=0)).altitudes[-1].datum is AltitudeDatum.TAKEOFF


def test_remote_id__unknown_sentinels_and_the_local_system():
    o = decode_remote_id(rid_msg(direction=36100, speed_v=6300, geodetic=-1000.0, height=-1000.0, lat=0, lon=0))
    assert not o.horizontal_velocity_valid and not o.vertical_velocity_valid and o.altitudes == ()
    assert not o.has_position
    own = decode_remote_id(rid_msg(id_or_mac=b"\x00" * 20, sys=1, comp=1))
    assert own.from_local_system and own.ident == "local-1-1"


@pytest.mark.parametrize("field, value", [("altitude_geodetic", math.inf), ("altitude_barometric", math.nan),
                                          ("height", -math.inf)])
def test_remote_id__non_finite_altitudes_are_typed_errors(field, value):
    m = rid_msg()
    setattr(m, field, value)
    with pytest.raises(TrafficDecodeError, match=field):
        decode_remote_id(m)


def test_remote_id__direction_between_360_and_the_sentinel_is_an_error():
    with pytest.raises(TrafficDecodeError, match="direction"):
        decode_remote_id(rid_msg(direction=36050))


@pytest.mark.parametrize("value, icao", [(0.0, None), (-1.0, None), (None, None), (11259375.0, 0xABCDEF),
                                         (2.0 ** 24, None), (12.5, None), (math.nan, None)])
def test_own_icao_from_the_adsb_icao_id_parameter(value, icao):
    assert own_icao_from_param(value) == icao


class _ParamLink:
    """A link whose autopilot answers PARAM_REQUEST_READ ADSB_ICAO_ID (or stays silent)."""

    target_system, target_component = 1, 1

    def __init__(self, value):
        self.value, self.t, self.sent, self._queue = value, 0.0, [], []

    def clock(self):
        return self.t

    def send(self, msg):
        self.sent.append(msg)
        if msg.get_type() == "PARAM_REQUEST_READ" and self.value is not None:
            self._queue.append(mav.MAVLink_param_value_message(b"ADSB_ICAO_ID", self.value, 6, 900, 12))

    def recv(self, timeout_s):
        self.t += timeout_s
        return self._queue.pop(0) if self._queue else None


def test_traffic_table__own_icao_from_the_autopilot_parameter_and_the_config():
    import dataclasses

    from gdgaco_mav.config import Config, TrafficParams
    from gdgaco_mav.geo.frame import LocalFrame
    from gdgaco_mav.link.traffic_decode import traffic_table
    from gdgaco_mav.world.traffic import Outcome

    frame = LocalFrame(origin_lat_deg=-35.36, origin_lon_deg=149.16)
    cfg = dataclasses.replace(Config(), traffic=TrafficParams(own_icao=0x000001))
    link = _ParamLink(float(0xABC123))
    table = traffic_table(frame, cfg, link=link)
    assert link.sent[0].param_id == "ADSB_ICAO_ID" and table.own_icaos == {0x000001, 0xABC123}
    own = decode_adsb(adsb_msg())  # ICAO ABC123
    assert table.ingest(own, 0.0) is Outcome.OWN and table.tracks(0.0) == []
    silent = _ParamLink(None)
    assert traffic_table(frame, cfg, link=silent, param_timeout_s=0.5).own_icaos == {0x000001}
    assert silent.t >= 0.5  # waited its bounded time, then went on


def test_companion_traffic_options_override_the_config():
    import argparse

    from gdgaco_mav.commands._args import traffic_source
    from gdgaco_mav.commands._trafficargs import add_traffic_arguments, with_traffic_args
    from gdgaco_mav.config import load_config
    from gdgaco_mav.errors import UsageError

    p = argparse.ArgumentParser()
    add_traffic_arguments(p)
    args = p.parse_args(["--traffic-source", "1=home", "--traffic-source", "1:156=amsl+584", "--own-icao", "abc123",
                         "--geoid-undulation", "47.5"])
    cfg = with_traffic_args(load_config(), args)
    t = cfg.traffic
    assert t.own_icao == 0xABC123 and t.geoid_undulation_m == 47.5 and t.qnh_hpa is None
    assert [(s.system, s.component, s.altitude_reference, s.altitude_offset_m) for s in t.sources] == \
        [(1, 0, "home", 0.0), (1, 156, "amsl", 584.0)]
    assert traffic_source("7=reported-12.5")["altitude_offset_m"] == -12.5
    for bad in ("1", "1=bogus", "300=home", "1=home+x", "a:b=home"):
        with pytest.raises(argparse.ArgumentTypeError, match="SYS\\[:COMP\\]=REFERENCE"):
            traffic_source(bad)
    with pytest.raises(UsageError, match="geoid_undulation_m"):
        with_traffic_args(load_config(), p.parse_args(["--geoid-undulation", "500"]))


@pytest.mark.parametrize("timestamp, utc, age", [
    (1800.0, 7 * 3600 + 1803.5, 3.5),  # 3.5 s old
    (3599.0, 8 * 3600 + 1.0, 2.0),  # across the full hour
    (1800.0, None, 0.0),  # no UTC yet: dated on receipt
    (65535.0, 7 * 3600 + 1800.0, 0.0),  # 0xFFFF: unknown
    (1805.0, 7 * 3600 + 1800.0, 0.0),  # 5 s in the future (clock skew): dated on receipt
])
def test_remote_id_age_from_its_timestamp_and_utc(timestamp, utc, age):
    from gdgaco_mav.link.traffic_decode import remote_id_age_s

    assert remote_id_age_s(timestamp, utc) == pytest.approx(age)


def test_telemetry__remote_id_dated_by_the_vehicles_system_time():
    from gdgaco_mav.link.mavlink import new_codec
    from gdgaco_mav.link.telemetry import Telemetry

    t = Telemetry(system_id=1)
    rx = new_codec(255, 190)
    utc_us = 1_765_800_000_000_000 + 1_000_000 * 1234  # some hour + 1234 s... as seconds after the hour below
    st = rx.parse_buffer(mav.MAVLink_system_time_message(utc_us, 5000).pack(new_codec(1, 1)))[0]
    t.update(100.0, st)
    after_hour = (utc_us / 1e6) % 3600.0
    m = rid_msg()
    m.timestamp = after_hour - 4.0
    t.update(102.0, m)  # 2 s later on our clock: the position is 6 s old
    (o,) = t.drain_traffic()
    assert o.age_s == pytest.approx(6.0, abs=1e-3)
    assert Telemetry().utc_s(5.0) is None
