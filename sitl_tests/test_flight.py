"""A whole flight on the fake autopilot over a socket: arm, takeoff, AUTO over the terrain, traffic."""

from __future__ import annotations

import json
import math

import pytest

from gdgaco_mav.geo.frame import LocalFrame
from gdgaco_mav.link.mavlink import mavlink
from gdgaco_mav.mission.items import MissionItem, deg_to_e7
from gdgaco_mav.sim.scenario import load_scenario
from sitl_tests.conftest import COPTER_SCENARIO
from sitl_tests.gcs import RawGcs

pytestmark = pytest.mark.sitl


def _route_from_start(lat0: float, lon0: float, n: int, spacing_m: float) -> list[MissionItem]:
    frame = LocalFrame(origin_lat_deg=lat0, origin_lon_deg=lon0)
    items = [MissionItem(seq=0, frame=5, command=16, x=deg_to_e7(lat0), y=deg_to_e7(lon0), z=0.0)]
    for i in range(n):
        lat, lon, _ = frame.to_geodetic(spacing_m * (i + 1) * 0.7, spacing_m * (i + 1) * 0.7)
        items.append(MissionItem(seq=i + 1, frame=11, command=16, x=deg_to_e7(float(lat)),
                                 y=deg_to_e7(float(lon)), z=40.0))  # 40 m above the terrain
    return items


@pytest.mark.slow
def test_flight__arm_takeoff_auto_reaches_items_in_order_drains_battery_and_reports_traffic(start_autopilot, tmp_path):
    truth = tmp_path / "truth.jsonl"
    ap = start_autopilot(COPTER_SCENARIO, speedup=25.0, truth=truth)
    sc = load_scenario(COPTER_SCENARIO)
    world = sc.materialise()
    lat0, lon0 = sc.start_lat_lon
    items = _route_from_start(lat0, lon0, 3, 60.0)
    with RawGcs(ap.url) as gcs:
        gcs.wait_heartbeat()
        gcs.request_streams({33: 0.2, 42: 0.5, 147: 0.5, 1: 0.5, 246: 1.0})
        assert gcs.command(512, 242).result == 0
        assert gcs.expect("HOME_POSITION", timeout_s=3) is not None
        assert gcs.upload(items)[0] == mavlink.MAV_MISSION_ACCEPTED
        assert gcs.command(176, 1, 4).result == 0  # GUIDED
        assert gcs.command(400, 1).result == 0
        assert gcs.command(22, 0, 0, 0, 0, 0, 0, 20.0).result == 0
        up = gcs.expect("GLOBAL_POSITION_INT", timeout_s=5, where=lambda m: m.relative_alt > 19000)
        assert up is not None
        battery_start = gcs.expect("BATTERY_STATUS", timeout_s=3)
        assert gcs.command(176, 1, 3).result == 0  # AUTO
        reached = []
        while len(reached) < 3:
            msg = gcs.expect("MISSION_ITEM_REACHED", timeout_s=8)
            assert msg is not None, f"reached so far {reached}"
            reached.append(msg.seq)
        battery_end = gcs.expect("BATTERY_STATUS", timeout_s=3)
        sys_status = gcs.expect("SYS_STATUS", timeout_s=3)
        current = gcs.expect("MISSION_CURRENT", timeout_s=3)
        adsb = [m for m in gcs.log if m.get_type() == "ADSB_VEHICLE"]
        t_sim = ap.call(lambda core: core.vehicle.sim_time_s)
        pos = gcs.expect("GLOBAL_POSITION_INT", timeout_s=2)
    assert reached == [1, 2, 3]
    assert current.total == 3 and current.mission_state == 5  # complete
    assert battery_end.current_consumed > battery_start.current_consumed > 0
    assert battery_end.battery_remaining < 100 and sys_status.current_battery > 0
    # the last waypoint is 40 m above the terrain under it (frame 11) and the vehicle is there
    terrain_there = float(world.terrain.height_at(*world.terrain.frame.to_local(pos.lat / 1e7, pos.lon / 1e7)[:2]))
    assert abs(pos.alt / 1000.0 - (terrain_there + 40.0)) < 3.0

    # ADS-B: one ICAO per scenario mover, MAVLink units, close to where the scenario puts it
    by_icao = {m.ICAO_address: m for m in adsb}
    expected = {s.icao_address: s for s in world.traffic_at(t_sim)}
    assert set(by_icao) == set(expected)
    for icao, msg in by_icao.items():
        s = expected[icao]
        assert msg.flags == 0x1FF and msg.altitude_type == 0 and msg.callsign == s.callsign
        assert msg.hor_velocity == round(s.speed_m_s * 100)  # cm/s
        assert msg.heading == round(s.heading_deg * 100) % 36000  # cdeg
        assert msg.ver_velocity == round(s.climb_m_s * 100)
        # reported within the last few simulated seconds: within 25 s of flight at its speed
        dist = math.dist(world.terrain.frame.to_local(msg.lat / 1e7, msg.lon / 1e7)[:2],
                         world.terrain.frame.to_local(s.lat_deg, s.lon_deg)[:2])
        assert dist <= s.speed_m_s * 25.0 * 2 + 1.0
        assert abs(msg.altitude / 1000.0 - s.alt_amsl_m) < 50.0  # mm, AMSL

    rows = [json.loads(line) for line in truth.read_text().splitlines()]
    assert len(rows) > 20
    assert rows[-1]["t_s"] > rows[0]["t_s"]
    assert {s["id"] for s in rows[-1]["separations"]} == {ob.id for ob in world.moving_obstacles}
    assert all(r["min_separation_m"] is not None for r in rows)
    mast = world.static_obstacles[0]  # the scenario's radio mast, far from this route
    assert all(r["static_clearance_m"] > 100.0 for r in rows)
    assert abs(rows[0]["static_clearance_m"] - (float(mast.signed_distance(rows[0]["x_m"], rows[0]["y_m"],
                                                                          rows[0]["alt_amsl_m"])) - 0.5)) < 0.01
    assert rows[-1]["energy_used_j"] > rows[0]["energy_used_j"]


def test_flight__rtl_returns_home_lands_and_disarms(start_autopilot):
    ap = start_autopilot(speedup=40.0)
    with RawGcs(ap.url) as gcs:
        gcs.wait_heartbeat()
        gcs.request_streams({33: 0.2})
        assert gcs.command(512, 242).result == 0
        assert gcs.expect("HOME_POSITION", timeout_s=3) is not None
        assert gcs.command(176, 1, 4).result == 0
        assert gcs.command(400, 1).result == 0
        assert gcs.command(22, 0, 0, 0, 0, 0, 0, 10.0).result == 0
        assert gcs.expect("GLOBAL_POSITION_INT", timeout_s=5, where=lambda m: m.relative_alt > 9000) is not None
        assert gcs.command(20).result == 0  # NAV_RETURN_TO_LAUNCH
        hb = gcs.expect("HEARTBEAT", timeout_s=8, where=lambda m: not m.base_mode & 128)
    assert hb is not None and hb.custom_mode == 6  # disarmed on the ground, still in RTL
    assert ap.call(lambda core: core.vehicle.landed)


def test_adsb__ground_traffic_of_the_ugv_scenario_is_a_surface_emitter_on_the_terrain(start_autopilot):
    scenario = COPTER_SCENARIO.parent / "taunus_ugv_crossing.toml"
    ap = start_autopilot(scenario)
    world = load_scenario(scenario).materialise()
    with RawGcs(ap.url) as gcs:
        hb = gcs.wait_heartbeat()
        assert hb.type == 10  # the scenario's rover
        gcs.request_streams({246: 1.0})
        got = gcs.log + gcs.collect(1.6)
    adsb = [m for m in got if m.get_type() == "ADSB_VEHICLE"]
    assert len(adsb) >= 3
    assert {m.callsign for m in adsb} == {(s.callsign or s.id)[:8] for s in world.traffic_at(0.0)}  # id when no callsign
    for m in adsb:
        x, y, _ = world.terrain.frame.to_local(m.lat / 1e7, m.lon / 1e7)
        assert m.emitter_type == 19  # surface vehicle
        assert abs(m.altitude / 1000.0 - float(world.terrain.height_at(x, y))) < 1.0  # on the ground, mm
