"""The one validity checker: segments and timed routes against terrain and obstacles."""

from __future__ import annotations

import numpy as np
import pytest

from gdgaco_mav.plan.validity import ValidityChecker
from gdgaco_mav.world.obstacles import Cylinder, MovingObstacle


def test_segment__moving_obstacle_met_between_samples_is_caught(terrain_of, ugv):
    """An obstacle crossing the segment is met at the closest approach, not only at samples."""
    t = terrain_of(np.full((20, 20), 50.0))
    p, q = np.array([15.0, 300.0, 50.0]), np.array([585.0, 300.0, 50.0])
    dur = 570.0 / ugv.vehicle.cruise_speed_m_s
    # crossing at x=300 at t = dur/2, coming from the south
    ob = MovingObstacle(id="w", x_m=300.0, y_m=300.0 - 1.0 * dur / 2, z_m=50.0, vx_m_s=0.0, vy_m_s=1.0,
                        radius_m=1.0, height_m=2.0)
    chk = ValidityChecker(t, ugv, [ob])
    seg = chk.segment(p, q, 0.0)
    assert seg.clearance_m < 0 and not chk.obstacles_ok(seg)
    # the same obstacle an hour later is far away
    late = chk.with_obstacles([ob], start_time_s=3600.0)
    assert late.obstacles_ok(late.segment(p, q, 0.0))


def test_terrain_ok__copter_below_min_agl_fails_and_is_unsafe(terrain_of, copter):
    z = np.full((20, 20), 50.0)
    z[:, 10] = 200.0  # a ridge across the segment
    t = terrain_of(z)
    chk = ValidityChecker(t, copter)
    alt = 50.0 + copter.air.cruise_agl_m
    seg = chk.segment(np.array([15.0, 300.0, alt]), np.array([585.0, 300.0, alt]), 0.0)
    assert not chk.terrain_ok(seg) and not chk.terrain_safe(seg)
    rc = chk.check_route(np.array([[15.0, 300.0, alt], [585.0, 300.0, alt]]))
    assert not rc.safe and "above terrain" in rc.problems[0]


def test_check_route__static_clearance_and_clean_route(terrain_of, ugv):
    t = terrain_of(np.full((20, 20), 50.0))
    mast = Cylinder(x_m=300.0, y_m=300.0, radius_m=5.0)
    chk = ValidityChecker(t, ugv, [mast])
    blocked = chk.check_route(np.array([[15.0, 300.0, 0.0], [585.0, 300.0, 0.0]]))
    assert not blocked.safe and blocked.min_clearance_m == pytest.approx(-5.0, abs=0.5)
    clear = chk.check_route(np.array([[15.0, 100.0, 0.0], [585.0, 100.0, 0.0]]))
    assert clear.safe and clear.min_clearance_m == pytest.approx(195.0, abs=1.0)
