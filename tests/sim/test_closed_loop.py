"""The closed loop: re-planning avoids what the open loop hits; metrics add up; runs are seeded."""

from __future__ import annotations

import math

import pytest

from gdgaco_mav.sim.closed_loop import run_closed_loop
from gdgaco_mav.sim.scenario import load_scenario


@pytest.fixture(scope="module")
def copter_world(repo_root):
    return load_scenario(repo_root / "config" / "scenarios" / "taunus_copter_traffic.toml").materialise()


def test_closed_loop__replans_around_the_overtaken_drone_the_open_loop_hits(copter_world):
    open_loop = run_closed_loop(copter_world, replanning=False).metrics
    closed = run_closed_loop(copter_world, replanning=True).metrics
    assert open_loop.collisions >= 1 and open_loop.min_separation_by_obstacle_m["3C6A11"] < 0
    assert open_loop.threats > 0 and open_loop.replans == 0
    assert closed.collisions == 0 and closed.min_separation_m > 0
    assert closed.replans >= 1 and closed.reached_goal
    assert len(closed.replan_time_s) == closed.replans + closed.failed_replans
    assert closed.planning_time_s == pytest.approx(closed.initial_plan_time_s + sum(closed.replan_time_s))


def test_closed_loop__metrics_are_consistent_with_the_kinematics(copter_world):
    m = run_closed_loop(copter_world, replanning=False).metrics
    speed = copter_world.profile.vehicle.cruise_speed_m_s
    assert m.reached_goal and m.status == "reached_goal"
    assert m.mission_time_s == pytest.approx(m.executed_length_m / speed, rel=1e-6)
    straight = math.dist(copter_world.start_xy, copter_world.goal_xy)
    assert straight <= m.executed_length_m < 1.5 * straight
    assert m.energy_j > 0 and set(m.min_separation_by_obstacle_m) == {o.id for o in copter_world.obstacles}


def test_closed_loop__same_seed_same_run(copter_world):
    a = run_closed_loop(copter_world, seed=5).metrics
    b = run_closed_loop(copter_world, seed=5).metrics
    assert (a.executed_length_m, a.replans, a.min_separation_m) == (b.executed_length_m, b.replans, b.min_separation_m)


def test_closed_loop__timeout_is_reported_not_faked(copter_world):
    import dataclasses

    short = dataclasses.replace(copter_world, scenario=dataclasses.replace(copter_world.scenario, max_time_s=60.0))
    m = run_closed_loop(short).metrics
    assert not m.reached_goal and m.status == "timeout" and m.mission_time_s == pytest.approx(60.0)
    assert m.executed_length_m == pytest.approx(60.0 * copter_world.profile.vehicle.cruise_speed_m_s, rel=1e-6)


def test_closed_loop__sensing_through_adsb_reports_and_the_traffic_table_also_avoids(copter_world):
    m = run_closed_loop(copter_world, sensing="adsb").metrics
    assert m.collisions == 0 and m.replans >= 1 and m.reached_goal


def test_closed_loop__unknown_sensing_mode_is_refused(copter_world):
    with pytest.raises(ValueError, match="sensing"):
        run_closed_loop(copter_world, sensing="radar")
