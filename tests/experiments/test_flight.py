"""The daemon's policy flying simulated vehicles (experiments.flight): the one decision path behind
``simulate``, the encounter suite and the experiments. Real terrain (the shipped Taunus crop)."""

from __future__ import annotations

import numpy as np
import pytest

from gdgaco_mav.config import load_vehicle
from gdgaco_mav.experiments.flight import fly, mission_route, run_encounter
from gdgaco_mav.geo import load_terrain
from gdgaco_mav.sim.encounters import make_encounter, random_window
from gdgaco_mav.sim.scenario import load_scenario


@pytest.fixture(scope="module")
def taunus(sample_dir):
    return load_terrain(sample_dir / "taunus_srtm3_N50E008_crop.tif")


@pytest.fixture(scope="module")
def copter_world(repo_root):
    return load_scenario(repo_root / "config" / "scenarios" / "taunus_copter_traffic.toml").materialise()


def _encounter(taunus, vehicle, kind, seed):
    rng = np.random.default_rng(seed)
    prof = load_vehicle(vehicle)
    win = random_window(taunus, rng, 40 if vehicle == "copter" else 24)
    w = make_encounter(win, prof, rng, kind=kind, index=seed, tick_s=1.0 if vehicle == "copter" else 2.0)
    assert w is not None
    return w


@pytest.mark.parametrize("vehicle, kind, seed", [("copter", "head_on", 10_002), ("ugv", "head_on", 10_003),
                                                 ("ugv", "crossing", 10_001)])
def test_encounter__open_loop_collides_the_daemon_keeps_true_separation_positive(taunus, vehicle, kind, seed):
    w = _encounter(taunus, vehicle, kind, seed)
    r = run_encounter(w, index=0, kind=kind, seed=seed, oracle=False)
    assert r.open.collisions >= 1 and r.open.min_separation_m < 0  # the encounter discriminates
    assert r.closed.collisions == 0 and r.closed.min_separation_m > 0 and r.closed.reached_goal
    assert r.closed.replans + r.closed.safe_actions >= 1
    assert any(e[1] in ("upload", "action:hold", "action:brake", "action:climb") for e in r.closed.events)


def test_fly__the_vehicle_flies_the_uploaded_mission_items_and_metrics_add_up(copter_world):
    res = fly(copter_world, replanning=False)
    m = res.metrics
    assert m.reached_goal and m.status == "reached_goal" and m.replans == 0 and m.safe_actions == 0
    first = res.trace.routes[0]
    assert np.allclose(first[-1, :2], copter_world.goal_xy, atol=0.5)  # the goal item, from lat/lon back
    straight = float(np.hypot(*(np.subtract(copter_world.goal_xy, copter_world.start_xy))))
    assert straight <= m.executed_length_m < 1.5 * straight
    assert m.min_agl_m >= copter_world.profile.air.min_agl_m - 1.0  # true AGL over the scenario terrain
    assert m.energy_j > 0 and set(m.min_separation_by_obstacle_m) == {o.id for o in copter_world.obstacles}


def test_fly__same_seed_same_run(copter_world):
    a = fly(copter_world, seed=5).metrics
    b = fly(copter_world, seed=5).metrics
    assert (a.executed_length_m, a.replans, a.min_separation_m) == (b.executed_length_m, b.replans, b.min_separation_m)


def test_fly__timeout_is_reported_not_faked(copter_world):
    import dataclasses

    short = dataclasses.replace(copter_world, scenario=dataclasses.replace(copter_world.scenario, max_time_s=60.0))
    m = fly(short).metrics
    assert not m.reached_goal and m.status == "timeout" and m.mission_time_s == pytest.approx(60.0)


def test_fly__adsb_sensing_through_the_table_and_protected_volumes_also_avoids(copter_world):
    m = fly(copter_world, sensing="adsb").metrics
    assert m.collisions == 0 and m.min_separation_m > 0 and m.reached_goal
    with pytest.raises(ValueError, match="sensing"):
        fly(copter_world, sensing="radar")


def test_mission_route__relative_altitudes_come_back_amsl(copter_world):
    from gdgaco_mav.mission.build import build_mission

    prof = copter_world.profile
    lat, lon, _ = copter_world.terrain.frame.to_geodetic(*copter_world.start_xy, 0.0)
    m = build_mission([(float(lat), float(lon), 40.0)] * 2, profile=prof, autopilot="ardupilot",
                      home_lat_deg=float(lat), home_lon_deg=float(lon), home_alt_amsl_m=300.0)
    wp = mission_route(m, copter_world)[-1]
    assert wp.xyz_m[2] == pytest.approx(340.0) and np.allclose(wp.xyz_m[:2], copter_world.start_xy, atol=0.05)


def test_fly__a_late_seen_crossing_walker_is_met_with_hold_then_a_checked_reroute(repo_root):
    """No re-route can be on the vehicle in time (the walker is seen 50 m out, 28 s from the
    conflict, under the UGV's 40 s action time): the policy stops (Rover HOLD) at once, uploads
    the re-route it then finds, resumes; open loop the same walker is hit."""
    import dataclasses

    from gdgaco_mav.world.obstacles import MovingObstacle

    w = load_scenario(repo_root / "config" / "scenarios" / "taunus_ugv_head_on.toml").materialise()
    first = fly(w, replanning=False)
    t = np.array(first.trace.times_s)
    p = np.array(first.trace.xyz_m)[int(np.searchsorted(t, 400.0))]
    walker = MovingObstacle(id="walker-crossing", x_m=float(p[0]), y_m=float(p[1]) - 400.0, z_m=0.0, vx_m_s=0.0,
                            vy_m_s=1.0, radius_m=1.0, height_m=float("inf"))  # at the route at t = 400 s
    sc = dataclasses.replace(w.scenario, threat=dataclasses.replace(w.scenario.threat, sensing_range_m=50.0))
    late = dataclasses.replace(w, scenario=sc, moving_obstacles=(walker,), moving_specs=())
    assert fly(late, replanning=False).metrics.collisions == 1
    m = fly(late).metrics
    kinds = [e[1] for e in m.events]
    assert "action:hold" in kinds and "resume" in kinds and kinds.index("action:hold") < kinds.index("resume")
    assert m.safe_actions >= 1 and m.collisions == 0 and m.min_separation_m > 0 and m.reached_goal
    hold = next(e for e in m.events if e[1] == "action:hold")
    assert "no checked re-route on the vehicle" in hold[2]
