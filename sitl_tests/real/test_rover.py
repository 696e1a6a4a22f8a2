"""Real ArduPilot Rover SITL: the same checks as for the copter (no clearance: it drives on the ground;
the re-plan around traffic happens in the same drive)."""

from __future__ import annotations

import pytest

from gdgaco_mav.config import load_vehicle
from sitl_tests.real.conftest import ROVER_HOME, real_sitl_marks
from sitl_tests.real.flows import fly_companion, plan_upload_download, replace_in_flight
from sitl_tests.real.intruder import HeadOnIntruder

pytestmark = real_sitl_marks()

GOAL = (50.1125, 8.514)  # ~350 m north-east of home


@pytest.mark.parametrize("fmt", ["plan", "waypoints"])
@pytest.mark.parametrize("frame", ["relative", "amsl", "terrain"])
def test_rover__planned_mission_uploads_with_verify_and_downloads_equal(rover, tmp_path, fmt, frame):
    assert plan_upload_download(rover, tmp_path, vehicle="ugv", start=ROVER_HOME, goal=GOAL, fmt=fmt, frame=frame) == []


def test_rover__companion_drives_to_done_at_the_planned_speed_replanning_around_traffic(rover, capsys, dem):
    """One drive: ground traffic (ADS-B into SITL's SERIAL2) comes head-on along the route; the
    daemon re-plans while the rover drives in AUTO, Rover takes the new mission, DONE."""
    profile = load_vehicle("ugv")
    with HeadOnIntruder(rover, start=GOAL, toward=ROVER_HOME, speed_m_s=2.0, min_rel_alt_m=-1e9) as intruder:
        f = fly_companion(rover, capsys, dem, vehicle="ugv", goal=GOAL, max_time_s=120)
    miss = intruder.least_distance_m(rover.monitor.samples_since(0))
    print(f"\nrover: {f.summary}; exit {f.code}; {f.wall_s:.1f} s wall; ground speed p50 {f.speed_p50_m_s:.2f} m/s "
          f"(cruise {profile.vehicle.cruise_speed_m_s:g}); last waypoint {f.end_to_goal_m:.1f} m from the goal; "
          f"{intruder.sent} ADS-B reports, least distance to the intruder {miss:.0f} m")
    assert f.code == 0 and "companion: done" in f.summary
    assert int(f.summary.split("(")[1].split(" ")[0]) >= 1  # a re-plan uploaded and verified while driving
    assert f.speed_p50_m_s == pytest.approx(profile.vehicle.cruise_speed_m_s, rel=0.15)
    assert f.end_to_goal_m < 10.0
    assert miss > 30.5  # never within the default traffic radius (30 m) plus the rover's (0.5 m)


def test_rover__in_flight_replacement_is_taken_in_auto(fresh_sitl):
    r = replace_in_flight(fresh_sitl("rover", 3), vehicle="ugv", moved_by_deg=(-0.0003, 0.0005))
    print(f"\nrover replacement: ranges {r.plan_ranges}, {r.items_written} items in {r.transfer_s * 1000:.0f} ms, "
          f"{r.restarts} restarts; reached the new waypoint {r.reached_new_wp_m:.1f} m from it")
    assert r.items_written == 1
    assert r.reached_new_wp_m < 5.0
