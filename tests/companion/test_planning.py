"""The daemon's planner on the shipped Taunus tile: candidates are timed on the daemon's clock,
start where the vehicle is, end at the goal, and their mission seqs match their route points."""

from __future__ import annotations

import numpy as np
import pytest

from gdgaco_mav.companion.daemon import Daemon, DaemonParams
from gdgaco_mav.companion.planning import RoutePlanner
from gdgaco_mav.sim.scenario import load_scenario
from gdgaco_mav.world.obstacles import MovingObstacle


@pytest.fixture(scope="module")
def world(repo_root):
    return load_scenario(repo_root / "config" / "scenarios" / "taunus_copter_traffic.toml").materialise()


def _planner(world) -> RoutePlanner:
    sc = world.scenario
    lat0, lon0 = sc.start_lat_lon
    return RoutePlanner(world.terrain, world.profile, goal_latlon=sc.goal_lat_lon,
                        home=(lat0, lon0, float(world.terrain.height_at(*world.start_xy))),
                        params=sc.planner_params, threat=sc.threat, static_obstacles=world.static_obstacles,
                        seed=sc.seed)


def test_candidates__are_timed_from_now_start_at_the_vehicle_and_end_at_the_goal(world):
    planner = _planner(world)
    now = 400.0
    start = np.array([*world.start_xy, float(world.terrain.height_at(*world.start_xy))])
    c = planner.initial(now, start, [])
    assert c is not None and c.clearance_ok
    assert c.route_t_s[0] == pytest.approx(now) and np.all(np.diff(c.route_t_s) > 0)
    assert np.allclose(c.route_xyz_m[0, :2], world.start_xy)
    assert np.allclose(c.route_xyz_m[-1, :2], world.goal_xy, atol=1e-6)
    assert c.first_seq == 3 and len(c.route_seqs) == len(c.route_xyz_m) - 1
    assert [c.mission.items[s].command for s in c.route_seqs] == [16] * len(c.route_seqs)
    goal_item = c.mission.items[c.last_seq]
    assert (goal_item.x, goal_item.y) == (round(world.scenario.goal_lat_lon[0] * 1e7),
                                          round(world.scenario.goal_lat_lon[1] * 1e7))


def test_replan__around_a_track_on_the_route_gives_a_candidate_the_daemon_accepts(world):
    planner = _planner(world)
    start = np.array([*world.start_xy, float(world.terrain.height_at(*world.start_xy))])
    first = planner.initial(0.0, start, [])
    # 60 s into the flight, a slow drone sits on the route 600 m ahead, coming towards the vehicle
    now = 60.0
    pos = first.route_xyz_m[0] + (first.route_xyz_m[1] - first.route_xyz_m[0]) * min(
        1.0, 480.0 / np.linalg.norm(first.route_xyz_m[1] - first.route_xyz_m[0]))
    d = (first.route_xyz_m[1] - pos) / np.linalg.norm(first.route_xyz_m[1] - pos)
    ahead = pos + 600.0 * d
    track = MovingObstacle(id="adsb:3C6A11", x_m=float(ahead[0]), y_m=float(ahead[1]), z_m=float(pos[2]),
                           vx_m_s=float(-5.0 * d[0]), vy_m_s=float(-5.0 * d[1]), radius_m=30.0, t0_s=now)
    daemon = Daemon(planner, to_local=world.terrain.frame.to_local, goal_xy=planner.goal_xy,
                    params=DaemonParams(threat=world.scenario.threat, vehicle_radius_m=0.5, clearance_m=10.0))
    rest_p = np.vstack([pos, first.route_xyz_m[1:]])
    rest_t = now + np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(rest_p, axis=0), axis=1))]) / 8.0
    assert "conflict" in daemon.check(first, now, pos, [track])  # the current route runs into it
    cands = planner.replan(now, pos, rest_p, rest_t, [track])
    assert cands, "the re-plan was not adopted"
    for c in cands:
        assert c.route_t_s[0] == pytest.approx(now) and np.allclose(c.route_xyz_m[0, :2], pos[:2])
    assert any(daemon.check(c, now, pos, [track]) == "" for c in cands)
