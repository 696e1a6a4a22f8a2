"""One re-plan: adopted only when it keeps every sensed obstacle's safety radius (or is safer and
out of contact); otherwise the current route stays."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gdgaco_mav.config import PlannerParams, ThreatParams, load_vehicle
from gdgaco_mav.geo.frame import LocalFrame
from gdgaco_mav.geo.terrain import Terrain
from gdgaco_mav.plan import build_problem, plan
from gdgaco_mav.sim.replan import replan_route, route_margin_m
from gdgaco_mav.world.obstacles import MovingObstacle

FRAME = LocalFrame(origin_lat_deg=50.0, origin_lon_deg=8.0)
PARAMS = PlannerParams(ants=10, iterations=30, stall_iterations=8)
THREAT = ThreatParams()


@pytest.fixture(scope="module")
def setup():
    terrain = Terrain(elevation_m=np.full((21, 41), 100.0, dtype=np.float32), resolution_m=30.0,
                      x_min_m=-615.0, y_max_m=315.0, frame=FRAME)
    prof = load_vehicle("ugv")
    pb = build_problem(terrain, prof, (-585.0, 0.0), (585.0, 0.0), params=PARAMS)
    first = plan(pb, planner="gdgaco", seed=1)
    assert first.ok and np.allclose(first.xyz_m[:, 1], 0.0)  # straight along y = 0
    return pb, first, prof


def kw(prof):
    return dict(planner="gdgaco", params=PARAMS, seed=5, warm_start=True, time_budget_s=2.0, threat=THREAT,
                vehicle_radius_m=prof.vehicle.radius_m, clearance_m=prof.vehicle.clearance_m)


def test_replan__goes_around_a_head_on_obstacle_and_the_new_route_is_clear(setup):
    pb, first, prof = setup
    t = 100.0  # the vehicle is 150 m along, at x = -435
    pos = np.array([-435.0, 0.0, 100.0])
    ob = MovingObstacle(id="h", x_m=0.0, y_m=0.0, z_m=100.0, vx_m_s=-1.0, vy_m_s=0.0, radius_m=2.0, t0_s=t,
                        height_m=math.inf)
    out = replan_route(pb, first, now_s=t, position_xyz=pos, route_xyz_m=first.xyz_m, route_t_s=first.times_s,
                       sensed=[ob], **kw(prof))
    assert out.current_margin_m < 0 <= out.margin_m and out.adopted and out.attempts >= 1
    assert out.route_t_s[0] == t and np.allclose(out.route_xyz_m[0], pos)
    assert np.allclose(out.route_xyz_m[-1], first.xyz_m[-1])  # same goal
    again = route_margin_m(out.route_xyz_m, out.route_t_s, t, pos, [ob], threat=THREAT,
                           vehicle_radius_m=prof.vehicle.radius_m, clearance_m=prof.vehicle.clearance_m)
    assert again == pytest.approx(out.margin_m)


def test_replan__keeps_the_route_when_the_goal_itself_is_blocked(setup):
    pb, first, prof = setup
    t = 100.0
    pos = np.array([-435.0, 0.0, 100.0])
    squatter = MovingObstacle(id="s", x_m=585.0, y_m=0.0, z_m=100.0, vx_m_s=0.01, vy_m_s=0.0, radius_m=20.0,
                              t0_s=t, height_m=math.inf)
    out = replan_route(pb, first, now_s=t, position_xyz=pos, route_xyz_m=first.xyz_m, route_t_s=first.times_s,
                       sensed=[squatter], **kw(prof))
    assert not out.adopted and out.result is None
    assert out.route_xyz_m is not None and np.array_equal(out.route_xyz_m, first.xyz_m)
