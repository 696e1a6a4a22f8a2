"""Real ArduCopter SITL: the product's missions upload, verify and download equal; the companion
daemon flies from the vehicle's position to the goal and ends DONE; the flown track keeps the
profile's clearance above the DEM; the planned speed is the flown speed; an in-flight replacement
is taken in AUTO. Figures are printed (``-s``) for docs/performance.md."""

from __future__ import annotations

import pytest

from gdgaco_mav.config import load_vehicle
from sitl_tests.real.conftest import COPTER_HOME, real_sitl_marks
from sitl_tests.real.flows import fly_companion, plan_upload_download, replace_in_flight
from sitl_tests.real.intruder import HeadOnIntruder

pytestmark = real_sitl_marks()

GOAL = (50.128, 8.532)  # 1.2 km north-east of home, over the Taunus crop


@pytest.mark.parametrize("fmt", ["plan", "waypoints"])
@pytest.mark.parametrize("frame", ["relative", "amsl", "terrain"])
def test_copter__planned_mission_uploads_with_verify_and_downloads_equal(copter, tmp_path, fmt, frame):
    assert plan_upload_download(copter, tmp_path, vehicle="copter", start=COPTER_HOME, goal=GOAL,
                                fmt=fmt, frame=frame) == []


def test_copter__companion_flies_to_done_above_the_minimum_clearance_at_the_planned_speed(copter, capsys, dem):
    profile = load_vehicle("copter")
    f = fly_companion(copter, capsys, dem, vehicle="copter", goal=GOAL)
    print(f"\ncopter: {f.summary}; exit {f.code}; {f.wall_s:.1f} s wall; least clearance {f.clearance.least_m:.1f} m "
          f"over {f.clearance.samples} fixes (min {profile.air.min_agl_m:g}); ground speed p50 {f.speed_p50_m_s:.2f} m/s "
          f"(cruise {profile.vehicle.cruise_speed_m_s:g}); last waypoint {f.end_to_goal_m:.1f} m from the goal")
    assert f.code == 0 and "companion: done" in f.summary
    assert f.clearance.least_m >= profile.air.min_agl_m
    assert f.speed_p50_m_s == pytest.approx(profile.vehicle.cruise_speed_m_s, rel=0.1)
    assert f.end_to_goal_m < 10.0


def test_copter__in_flight_replacement_is_taken_in_auto(fresh_sitl):
    r = replace_in_flight(fresh_sitl("copter", 2), vehicle="copter")
    print(f"\ncopter replacement: ranges {r.plan_ranges}, {r.items_written} items in {r.transfer_s * 1000:.0f} ms, "
          f"{r.restarts} restarts; reached the new waypoint {r.reached_new_wp_m:.1f} m from it")
    assert r.items_written == 1  # only the moved waypoint
    assert r.reached_new_wp_m < 5.0


def test_copter__daemon_replans_around_adsb_traffic_in_flight_and_the_vehicle_takes_it(fresh_sitl, capsys, dem):
    """A head-on intruder (ADS-B into SITL's SERIAL2, routed by ArduPilot to the daemon's port) on
    the route: the daemon re-plans in flight, ArduCopter takes the new mission in AUTO, DONE."""
    sitl = fresh_sitl("copter", 2)
    profile = load_vehicle("copter")
    with HeadOnIntruder(sitl, start=GOAL, toward=COPTER_HOME) as intruder:
        f = fly_companion(sitl, capsys, dem, vehicle="copter", goal=GOAL)
    texts = sitl.monitor.texts_since(0)
    miss = intruder.least_distance_m(sitl.monitor.samples_since(0))
    print(f"\ncopter re-plan: {f.summary}; exit {f.code}; {intruder.sent} ADS-B reports; least distance to the "
          f"intruder {miss:.0f} m; least clearance {f.clearance.least_m:.1f} m; "
          f"{sum('restarted command' in t for t in texts)} restarts")
    assert f.code == 0 and "companion: done" in f.summary
    replans = int(f.summary.split("(")[1].split(" ")[0])
    assert replans >= 1  # re-plans uploaded (and verified) while flying
    assert f.clearance.least_m >= profile.air.min_agl_m
    assert f.end_to_goal_m < 10.0
    assert miss > 30.5  # never within the default traffic radius (30 m) plus the copter's (0.5 m)
