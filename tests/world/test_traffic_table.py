"""Traffic table: reports → local tracks; flags, tslc, expiry, plausibility, own vehicle, Remote ID."""

from __future__ import annotations

import math
from collections import Counter

import pytest

from gdgaco_mav.config import ThreatParams
from gdgaco_mav.geo.frame import LocalFrame
from gdgaco_mav.world.traffic import AdsbFlags, AltitudeType, Outcome, RemoteIdReport, TrafficReport, TrafficTable

FRAME = LocalFrame(origin_lat_deg=50.0, origin_lon_deg=8.0)
ALL = 0x1FF


def adsb(*, icao=0xABC123, north_m=0.0, east_m=0.0, alt_m=500.0, heading_deg=90.0, speed_m_s=10.0,
         climb_m_s=0.0, flags=ALL, tslc=0, sys=1, comp=156):
    if abs(north_m) > 1e7:  # not a place on Earth: build the out-of-range latitude directly
        lat, lon = 50.0 + north_m / 111_000.0, 8.0
    else:
        lat, lon, _ = (float(v) for v in FRAME.to_geodetic(east_m, north_m))
    return TrafficReport(icao_address=icao, lat_e7=round(lat * 1e7), lon_e7=round(lon * 1e7),
                         altitude_mm=round(alt_m * 1000), heading_cdeg=round(heading_deg * 100) % 36000,
                         hor_velocity_cm_s=round(speed_m_s * 100), ver_velocity_cm_s=round(climb_m_s * 100),
                         flags=flags, tslc_s=tslc, source_system=sys, source_component=comp)


def table(**kw) -> TrafficTable:
    return TrafficTable(FRAME, params=ThreatParams(), **kw)


def test_report__becomes_a_local_track_with_velocity_from_heading_and_speed():
    t = table()
    assert t.ingest(adsb(north_m=1000.0, heading_deg=90.0, speed_m_s=10.0, climb_m_s=-2.0), 5.0) is Outcome.NEW_TRACK
    (tr,) = t.tracks(5.0)
    assert tr.key == "adsb:ABC123" and tr.y_m == pytest.approx(1000.0, abs=0.05) and abs(tr.x_m) < 0.05
    assert (tr.vx_m_s, tr.vy_m_s, tr.vz_m_s) == (pytest.approx(10.0), pytest.approx(0.0, abs=1e-9), -2.0)
    assert tr.z_m == 500.0 and tr.altitude_type == AltitudeType.PRESSURE_QNH and tr.velocity == "reported"
    ob = tr.to_obstacle(30.0)
    assert ob.radius_m == 30.0 and ob.height_m is None and ob.t0_s == 5.0


def test_tslc__dates_the_position_and_stale_reports_are_rejected():
    t = table()
    t.ingest(adsb(tslc=3), 10.0)
    assert t.tracks(10.0)[0].t_s == 7.0
    assert t.ingest(adsb(icao=2, tslc=11), 10.0) is Outcome.STALE and t.rejected["stale"] == 1


def test_tracks_expire_ten_seconds_after_their_last_position():
    t = table()
    t.ingest(adsb(), 0.0)
    assert len(t.tracks(10.0)) == 1 and t.tracks(10.01) == []


@pytest.mark.parametrize("missing, check", [
    (AdsbFlags.VALID_COORDS, lambda t, o: o is Outcome.NO_POSITION and t.rejected["no_position"] == 1),
    (AdsbFlags.VALID_ALTITUDE, lambda t, o: math.isnan(t.tracks(0.0)[0].z_m)
     and t.tracks(0.0)[0].to_obstacle(5.0).height_m == math.inf),
    (AdsbFlags.VALID_HEADING, lambda t, o: t.tracks(0.0)[0].velocity == "unknown"),
    (AdsbFlags.VALID_VELOCITY, lambda t, o: t.tracks(0.0)[0].speed_m_s == 0.0),
])
def test_validity_flags_are_honoured(missing, check):
    t = table()
    o = t.ingest(adsb(flags=ALL & ~missing), 0.0)
    assert check(t, o)


def test_velocity_without_flags__estimated_from_successive_positions():
    t = table()
    flags = ALL & ~AdsbFlags.VALID_HEADING
    t.ingest(adsb(flags=flags, east_m=0.0), 0.0)
    assert t.ingest(adsb(flags=flags, east_m=50.0), 2.0) is Outcome.ACCEPTED
    tr = t.tracks(2.0)[0]
    assert tr.velocity == "estimated" and tr.vx_m_s == pytest.approx(25.0, rel=1e-3)


def test_implausible_reports_are_rejected_and_counted():
    t = table(world_bounds_local=(-20_000.0, -20_000.0, 20_000.0, 20_000.0))
    t.ingest(adsb(east_m=0.0, heading_deg=90.0, speed_m_s=10.0), 0.0)
    outcomes = [
        t.ingest(adsb(east_m=10_000.0), 1.0),  # 10 km in 1 s: 10 000 m/s > 350
        t.ingest(adsb(east_m=50.0, north_m=500.0), 5.0),  # 100 m/s, but east at 10 m/s: 500 m off its own velocity
        t.ingest(adsb(east_m=0.0), -1.0),  # older than the track
        t.ingest(adsb(icao=7, east_m=30_000.0), 1.0),  # outside the world
        t.ingest(adsb(icao=8, north_m=1.1e7), 1.0),  # latitude 149°: out of range
    ]
    assert [o.value for o in outcomes] == ["jump", "inconsistent", "out_of_order", "outside_world", "bad_coords"]
    assert sum(t.rejected.values()) == 5 and len(t.tracks(5.0)) == 1
    assert t.tracks(5.0)[0].t_s == 0.0  # the track kept its last good report
    assert t.ingest(adsb(east_m=50.0), 5.0) is Outcome.ACCEPTED  # 10 m/s as reported: fine


def test_track_restarts_after_consecutive_rejections():
    t = table()
    t.ingest(adsb(east_m=0.0), 0.0)  # one bad first report...
    outs = [t.ingest(adsb(east_m=20_000.0 + 10 * k), 1.0 + k) for k in range(3)]  # ...then a consistent stream
    assert outs == [Outcome.JUMP, Outcome.JUMP, Outcome.RESET]
    assert t.tracks(3.0)[0].x_m == pytest.approx(20_020.0, rel=1e-3)


def test_own_vehicle_is_never_a_track():
    t = table(own_icao=0xABC123, own_system_id=1)
    assert t.ingest(adsb(icao=0xABC123), 0.0) is Outcome.OWN
    rid = RemoteIdReport(uas_id="OWN", lat_e7=500000000, lon_e7=80000000, source_system=1)
    assert t.ingest(rid, 0.0) is Outcome.OWN
    assert t.tracks(0.0) == [] and not t.rejected


def test_altitude_offset_per_source_component_beats_per_system():
    t = table(altitude_offset_m={1: 100.0, (1, 156): 584.0})
    t.ingest(adsb(icao=1, alt_m=50.0, sys=1, comp=156), 0.0)
    t.ingest(adsb(icao=2, alt_m=50.0, sys=1, comp=1), 0.0)
    t.ingest(adsb(icao=3, alt_m=50.0, sys=2, comp=1), 0.0)
    assert [tr.z_m for tr in t.tracks(0.0)] == [634.0, 150.0, 50.0]


def test_remote_id__geodetic_altitude_preferred_and_unknown_sentinels_honoured():
    t = table()
    r = RemoteIdReport(id_or_mac=b"\x01\x02", lat_e7=500010000, lon_e7=80000000, direction_cdeg=18000,
                       speed_horizontal_cm_s=500, speed_vertical_cm_s=6300, altitude_barometric_m=300.0,
                       altitude_geodetic_m=348.0, source_system=5)
    assert t.ingest(r, 1.0) is Outcome.NEW_TRACK
    (tr,) = t.tracks(1.0)
    assert tr.key == "rid:0102" and tr.source == "remote_id" and tr.z_m == 348.0
    assert tr.altitude_type == AltitudeType.GEOMETRIC and tr.vy_m_s == pytest.approx(-5.0) and tr.vz_m_s == 0.0
    t2 = table()
    t2.ingest(RemoteIdReport(uas_id="X", lat_e7=500010000, lon_e7=80000000, altitude_barometric_m=300.0), 0.0)
    tr2 = t2.tracks(0.0)[0]
    assert tr2.z_m == 300.0 and tr2.altitude_type == AltitudeType.PRESSURE_QNH and tr2.velocity == "unknown"
    assert t2.ingest(RemoteIdReport(uas_id="Y"), 0.0) is Outcome.NO_POSITION


def test_real_sitl_capture__every_adsb_report_accepted_with_the_home_offset(shared_captures):
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(shared_captures / "arducopter-sitl-flight.tlog"))
    home_amsl_m = 584.0  # README: heights relative to home although labelled QNH
    t = TrafficTable(LocalFrame(origin_lat_deg=-35.363261, origin_lon_deg=149.165230),
                     altitude_offset_m={1: home_amsl_m})
    outcomes: Counter[str] = Counter()
    seen = set()
    t0 = None
    while (msg := log.recv_match(type="ADSB_VEHICLE")) is not None:
        t0 = msg._timestamp if t0 is None else t0
        rep = TrafficReport.from_fields(msg, source_system=msg.get_srcSystem(), source_component=msg.get_srcComponent())
        outcomes[t.ingest(rep, msg._timestamp - t0).value] += 1
        seen.add(rep.icao_address)
        tr = next(x for x in t.tracks(msg._timestamp - t0) if x.icao_address == rep.icao_address)
        assert tr.z_m == pytest.approx(rep.altitude_mm / 1000 + home_amsl_m)
    assert len(seen) == 11 and outcomes["new_track"] == 11
    assert sum(t.rejected.values()) == 0 and outcomes["accepted"] + outcomes["new_track"] == sum(outcomes.values())


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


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


@settings(max_examples=100, deadline=None)
@given(lat=st.integers(-2**31, 2**31 - 1), lon=st.integers(-2**31, 2**31 - 1), flags=st.integers(0, 65535),
       tslc=st.integers(0, 255), now=st.floats(-1e6, 1e6))
def test_any_report_is_either_a_track_or_a_counted_outcome(lat, lon, flags, tslc, now):
    t = table()
    rep = TrafficReport(icao_address=1, lat_e7=lat, lon_e7=lon, altitude_mm=0, flags=flags, tslc_s=tslc)
    out = t.ingest(rep, now)
    assert out is Outcome.NEW_TRACK or (out.rejected and sum(t.rejected.values()) == 1)
