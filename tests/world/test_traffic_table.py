"""Traffic table: SI observations → local tracks; datums, validity, expiry, plausibility, own ship."""

from __future__ import annotations

import math
from collections import Counter

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gdgaco_mav.config import ThreatParams, TrafficParams, TrafficSourceParams
from gdgaco_mav.geo.frame import LocalFrame
from gdgaco_mav.world.traffic import (Altitude, AltitudeDatum, Outcome, TrafficObservation, TrafficTable,
                                      pressure_to_qnh_altitude_m)

FRAME = LocalFrame(origin_lat_deg=50.0, origin_lon_deg=8.0)


def adsb(*, icao=0xABC123, north_m=0.0, east_m=0.0, alt_m=500.0, datum=AltitudeDatum.QNH, heading_deg=90.0,
         speed_m_s=10.0, climb_m_s=0.0, h_valid=True, v_valid=True, age_s=0.0, sys=1, comp=156, altitudes=None):
    lat, lon, _ = (float(v) for v in FRAME.to_geodetic(east_m, north_m))
    h = math.radians(heading_deg)
    alts = (Altitude(value_m=alt_m, datum=datum),) if altitudes is None else altitudes
    return TrafficObservation(source="adsb", ident=f"{icao:06X}", icao_address=icao, lat_deg=lat, lon_deg=lon,
                              altitudes=alts, velocity_east_m_s=speed_m_s * math.sin(h) if h_valid else 0.0,
                              velocity_north_m_s=speed_m_s * math.cos(h) if h_valid else 0.0,
                              velocity_up_m_s=climb_m_s if v_valid else 0.0, horizontal_velocity_valid=h_valid,
                              vertical_velocity_valid=v_valid, age_s=age_s, source_system=sys, source_component=comp)


def rid(ident="0102", *, altitudes=(), sys=5, comp=1, local=False, lat=50.001, lon=8.0):
    return TrafficObservation(source="remote_id", ident=ident, lat_deg=lat, lon_deg=lon, altitudes=altitudes,
                              from_local_system=local, source_system=sys, source_component=comp)


def table(traffic: TrafficParams | None = None, **kw) -> TrafficTable:
    return TrafficTable(FRAME, params=ThreatParams(), traffic=traffic, **kw)


def test_observation__becomes_a_local_track_with_its_velocity_and_datum():
    t = table()
    assert t.ingest(adsb(north_m=1000.0, heading_deg=90.0, speed_m_s=10.0, climb_m_s=-2.0), 5.0) is Outcome.NEW_TRACK
    (tr,) = t.tracks(5.0)
    assert tr.key == "adsb:ABC123" and tr.y_m == pytest.approx(1000.0, abs=0.05) and abs(tr.x_m) < 0.05
    assert (tr.vx_m_s, tr.vy_m_s, tr.vz_m_s) == (pytest.approx(10.0), pytest.approx(0.0, abs=1e-9), -2.0)
    assert tr.z_m == 500.0 and tr.altitude_datum == "qnh" and tr.velocity == "reported"
    ob = tr.to_obstacle(30.0)
    assert ob.radius_m == 30.0 and ob.height_m is None and ob.t0_s == 5.0


def test_age_dates_the_position_and_stale_reports_are_rejected():
    t = table()
    t.ingest(adsb(age_s=3.0), 10.0)
    assert t.tracks(10.0)[0].t_s == 7.0
    assert t.ingest(adsb(icao=2, age_s=11.0), 10.0) is Outcome.STALE and t.rejected["stale"] == 1


def test_tracks_expire_ten_seconds_after_their_last_position():
    t = table()
    t.ingest(adsb(), 0.0)
    t.ingest(adsb(icao=2), 5.0)
    assert len(t.tracks(10.0)) == 2 and [x.key for x in t.tracks(10.01)] == ["adsb:000002"]
    assert t.tracks(15.01) == [] and len(t) == 0


def test_expiry_follows_the_latest_position_of_each_track():
    t = table()
    for k in range(30):  # one track updated every second: never expires while it reports
        assert t.ingest(adsb(east_m=10.0 * k), float(k)).value in ("new_track", "accepted")
        assert len(t.tracks(float(k))) == 1
    assert len(t._expiry) <= 4 * len(t) + 64  # superseded heap entries are compacted


def test_validity__unknown_altitude_spans_every_height_and_missing_velocity_is_estimated():
    t = table()
    t.ingest(adsb(altitudes=(), h_valid=False, v_valid=False, east_m=0.0), 0.0)
    tr = t.tracks(0.0)[0]
    assert math.isnan(tr.z_m) and tr.to_obstacle(5.0).height_m == math.inf and tr.velocity == "unknown"
    assert t.ingest(adsb(altitudes=(), h_valid=False, v_valid=False, east_m=50.0), 2.0) is Outcome.ACCEPTED
    tr = t.tracks(2.0)[0]
    assert tr.velocity == "estimated" and tr.vx_m_s == pytest.approx(25.0, rel=1e-3) and tr.vz_m_s == 0.0


def test_vertical_velocity__used_only_when_valid():
    t = table()
    t.ingest(adsb(climb_m_s=4.0, v_valid=False), 0.0)
    assert t.tracks(0.0)[0].vz_m_s == 0.0
    t.ingest(adsb(icao=2, climb_m_s=4.0, v_valid=True, h_valid=False), 0.0)
    assert t.tracks(0.0)[0].vz_m_s == 4.0 and t.tracks(0.0)[0].velocity == "unknown"


def test_implausible_reports_are_rejected_and_counted():
    t = table(world_bounds_local=(-20_000.0, -20_000.0, 20_000.0, 20_000.0))
    t.ingest(adsb(east_m=0.0, heading_deg=90.0, speed_m_s=10.0), 0.0)
    outcomes = [
        t.ingest(adsb(east_m=10_000.0), 1.0),  # 10 km in 1 s: 10 000 m/s > 350
        t.ingest(adsb(east_m=50.0, north_m=500.0), 5.0),  # 100 m/s, but east at 10 m/s: 500 m off its own velocity
        t.ingest(adsb(east_m=0.0), -1.0),  # older than the track
        t.ingest(adsb(icao=7, east_m=30_000.0), 1.0),  # outside the world
    ]
    assert [o.value for o in outcomes] == ["jump", "inconsistent", "out_of_order", "outside_world"]
    assert sum(t.rejected.values()) == 4 and len(t.tracks(5.0)) == 1
    assert t.tracks(5.0)[0].t_s == 0.0  # the track kept its last good report
    assert t.ingest(adsb(east_m=50.0), 5.0) is Outcome.ACCEPTED  # 10 m/s as reported: fine


@pytest.mark.parametrize("obs, outcome", [
    (adsb(speed_m_s=655.0), Outcome.IMPLAUSIBLE_SPEED),  # #10: a first report at 655 m/s became a track
    (adsb(h_valid=False, climb_m_s=400.0), Outcome.IMPLAUSIBLE_SPEED),
    (adsb(alt_m=31_000.0), Outcome.IMPLAUSIBLE_ALTITUDE),
    (adsb(alt_m=-1_000.0), Outcome.IMPLAUSIBLE_ALTITUDE),
])
def test_a_first_report_with_an_impossible_speed_or_altitude_is_rejected_like_a_later_one(obs, outcome):
    t = table()
    assert t.ingest(obs, 0.0) is outcome and t.rejected[outcome.value] == 1 and t.tracks(0.0) == []
    t.ingest(adsb(), 0.0)
    assert t.ingest(obs, 1.0) is outcome and t.rejected[outcome.value] == 2


def test_track_restarts_after_consecutive_rejections():
    t = table()
    t.ingest(adsb(east_m=0.0), 0.0)  # one bad first report...
    outs = [t.ingest(adsb(east_m=20_000.0 + 10 * k), 1.0 + k) for k in range(3)]  # ...then a consistent stream
    assert outs == [Outcome.JUMP, Outcome.JUMP, Outcome.RESET]
    assert t.tracks(3.0)[0].x_m == pytest.approx(20_020.0, rel=1e-3)


def test_own_vehicle_is_never_a_track():
    t = table(TrafficParams(own_remote_id="OWN-UAS"), own_icao=0xABC123)
    assert t.ingest(adsb(icao=0xABC123), 0.0) is Outcome.OWN
    assert t.ingest(rid("aa", sys=1), 0.0) is Outcome.NEW_TRACK  # another UA, relayed by the own autopilot
    assert t.ingest(rid("OWN-UAS", sys=9), 0.0) is Outcome.OWN
    assert t.ingest(rid("local-9-1", sys=9, local=True), 0.0) is Outcome.OWN
    assert [x.key for x in t.tracks(0.0)] == ["rid:aa"] and not t.rejected and t.own == 3


def test_own_icao_learnt_later_drops_its_track():
    t = table()
    t.ingest(adsb(icao=0x123456), 0.0)
    t.add_own_icao(0x123456)
    assert t.tracks(0.0) == [] and t.ingest(adsb(icao=0x123456), 1.0) is Outcome.OWN
    assert table(TrafficParams(own_icao=0x123456)).ingest(adsb(icao=0x123456), 0.0) is Outcome.OWN


def test_altitude_offset_per_source_component_beats_per_system():
    tp = TrafficParams(sources=(TrafficSourceParams(system=1, altitude_offset_m=100.0),
                                TrafficSourceParams(system=1, component=156, altitude_offset_m=584.0)))
    t = table(tp)
    t.ingest(adsb(icao=1, alt_m=50.0, sys=1, comp=156), 0.0)
    t.ingest(adsb(icao=2, alt_m=50.0, sys=1, comp=1), 0.0)
    t.ingest(adsb(icao=3, alt_m=50.0, sys=2, comp=1), 0.0)
    assert [tr.z_m for tr in t.tracks(0.0)] == [634.0, 150.0, 50.0]


def test_source_reference_home__heights_above_the_vehicles_home():
    tp = TrafficParams(sources=(TrafficSourceParams(system=1, altitude_reference="home"),))
    t = table(tp)
    t.ingest(adsb(icao=1, alt_m=50.0, datum=AltitudeDatum.QNH), 0.0)  # home not known yet: refused, a column
    assert math.isnan(t.tracks(0.0)[0].z_m) and t.altitude_refused["home"] == 1
    t.set_home_altitude(493.0)
    t.ingest(adsb(icao=1, alt_m=50.0, east_m=10.0), 1.0)
    tr = t.tracks(1.0)[0]
    assert tr.z_m == 543.0 and tr.altitude_datum == "home"


def test_remote_id__ellipsoid_height_refused_without_a_geoid_undulation_never_taken_as_amsl():
    alts = (Altitude(value_m=348.0, datum=AltitudeDatum.WGS84_ELLIPSOID),
            Altitude(value_m=300.0, datum=AltitudeDatum.PRESSURE),
            Altitude(value_m=60.0, datum=AltitudeDatum.TAKEOFF))
    t = table()
    assert t.ingest(rid(altitudes=alts), 1.0) is Outcome.NEW_TRACK
    (tr,) = t.tracks(1.0)
    assert tr.key == "rid:0102" and tr.source == "remote_id" and math.isnan(tr.z_m) and tr.altitude_datum == ""
    assert t.altitude_refused == {"wgs84_ellipsoid": 1, "pressure": 1, "takeoff": 1}
    t2 = table(TrafficParams(geoid_undulation_m=47.5))  # EGM2008 near Frankfurt
    t2.ingest(rid(altitudes=alts), 1.0)
    assert t2.tracks(1.0)[0].z_m == pytest.approx(300.5) and t2.tracks(1.0)[0].altitude_datum == "wgs84_ellipsoid"
    t3 = table(TrafficParams(qnh_hpa=1013.25))
    t3.ingest(rid(altitudes=alts), 1.0)
    assert t3.tracks(1.0)[0].z_m == pytest.approx(300.0) and t3.tracks(1.0)[0].altitude_datum == "pressure"


def test_pressure_altitude_on_qnh__isa_formula():
    assert pressure_to_qnh_altitude_m(0.0, 1013.25) == pytest.approx(0.0, abs=1e-9)
    assert pressure_to_qnh_altitude_m(300.0, 1023.25) == pytest.approx(300.0 + 10 * 8.3, abs=2.0)
    assert pressure_to_qnh_altitude_m(1000.0, 1003.25) == pytest.approx(1000.0 - 10 * 8.2, abs=1.0)  # ~27 ft/hPa


def test_real_sitl_capture__every_adsb_report_accepted_at_heights_above_home(shared_captures):
    from pymavlink import mavutil

    from gdgaco_mav.link.telemetry import Telemetry

    path = str(shared_captures / "arducopter-sitl-flight.tlog")
    tel = Telemetry(system_id=1, component_id=1)
    log = mavutil.mavlink_connection(path)
    while (msg := log.recv_match()) is not None:  # the vehicle's home, as the runner has it before the table
        tel.update(msg._timestamp, msg)
    home_amsl_m = tel.state.home_alt_amsl_m
    assert home_amsl_m == pytest.approx(584.0, abs=0.5)
    # docs/link.md: ArduPilot SITL's traffic simulator, heights above home labelled QNH
    tp = TrafficParams(sources=(TrafficSourceParams(system=1, altitude_reference="home"),))
    t = TrafficTable(LocalFrame(origin_lat_deg=-35.363261, origin_lon_deg=149.165230), traffic=tp,
                     home_alt_amsl_m=home_amsl_m)
    tel = Telemetry(system_id=1, component_id=1)
    outcomes: Counter[str] = Counter()
    seen = set()
    t0 = None
    log = mavutil.mavlink_connection(path)
    while (msg := log.recv_match(type="ADSB_VEHICLE")) is not None:
        t0 = msg._timestamp if t0 is None else t0
        tel.update(msg._timestamp, msg)
        (obs,) = tel.drain_traffic()
        outcomes[t.ingest(obs, msg._timestamp - t0).value] += 1
        seen.add(obs.icao_address)
        tr = next(x for x in t.tracks(msg._timestamp - t0) if x.icao_address == obs.icao_address)
        assert tr.z_m == pytest.approx(obs.altitudes[0].value_m + home_amsl_m) and tr.altitude_datum == "home"
    assert len(seen) == 11 and outcomes["new_track"] == 11 and sum(outcomes.values()) > 500
    assert sum(t.rejected.values()) == 0 and outcomes["accepted"] + outcomes["new_track"] == sum(outcomes.values())


@settings(max_examples=60, deadline=None)
@given(heading=st.floats(0, 359.99), speed=st.floats(0, 300), climb=st.floats(-20, 20),
       period=st.floats(0.2, 3.0), n=st.integers(2, 12))
def test_a_consistent_constant_velocity_stream_is_always_accepted(heading, speed, climb, period, n):
    t = table()
    hr = math.radians(heading)
    outs = []
    for k in range(n):
        tk = k * period
        outs.append(t.ingest(adsb(east_m=speed * math.sin(hr) * tk, north_m=speed * math.cos(hr) * tk,
                                  alt_m=500 + climb * tk, heading_deg=heading, speed_m_s=speed, climb_m_s=climb), tk))
    assert outs[0] is Outcome.NEW_TRACK and all(o is Outcome.ACCEPTED for o in outs[1:])
    assert not t.rejected and t.tracks((n - 1) * period)[0].reports == n


def test_remote_id__ellipsoid_height_with_a_geoid_grid_and_refused_outside_it(tmp_path):
    from tests.geo.test_geoid import gtx

    grid = gtx(tmp_path / "n.gtx")  # N = 40 + (lat - 49) + 2 (lon - 7) over 49..52 N, 7..10 E
    t = table(TrafficParams(geoid_grid=str(grid)))
    alt = (Altitude(value_m=400.0, datum=AltitudeDatum.WGS84_ELLIPSOID),)
    t.ingest(rid("aa", altitudes=alt, lat=50.0, lon=8.0), 0.0)  # N = 43
    assert t.tracks(0.0)[0].z_m == pytest.approx(357.0, abs=1e-3)
    far = TrafficTable(LocalFrame(origin_lat_deg=10.0, origin_lon_deg=10.0), traffic=TrafficParams(geoid_grid=str(grid)))
    far.ingest(rid("bb", altitudes=alt, lat=10.0, lon=10.0), 0.0)
    assert math.isnan(far.tracks(0.0)[0].z_m) and far.altitude_refused["wgs84_ellipsoid"] == 1
    with pytest.raises(ValueError, match="give one of them"):
        TrafficParams(geoid_grid=str(grid), geoid_undulation_m=47.0)
