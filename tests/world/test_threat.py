"""Threat assessment: C_Id AND a route conflict make a threat; levels rise at once, fall after the hold."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gdgaco_mav.config import ThreatParams
from gdgaco_mav.world.encounter import route_from
from gdgaco_mav.world.obstacles import MovingObstacle
from gdgaco_mav.world.threat import ThreatLevel, ThreatMonitor, assess

PARAMS = ThreatParams(dt_s=1.0, cid_threshold=30.0, warn_time_s=0.0, hold_s=5.0, sensing_range_m=2000.0)
# the vehicle flies east along y = 0 at 10 m/s, 40 s of route: x from 0 to 400 m
ROUTE = np.array([[0.0, 0.0, 100.0], [400.0, 0.0, 100.0]])
TIMES = np.array([0.0, 40.0])
V_VEH = np.array([10.0, 0.0, 0.0])


def ob(x, y, vx, vy, *, z=100.0, r=5.0, height=None, id="o"):
    return MovingObstacle(id=id, x_m=x, y_m=y, z_m=z, vx_m_s=vx, vy_m_s=vy, radius_m=r, height_m=height)


def run(o, t=0.0):
    p, tt = route_from(ROUTE, TIMES, t)
    return assess(o, t, p[0], V_VEH, p, tt, params=PARAMS, vehicle_radius_m=0.5, clearance_m=2.0)


# name, obstacle, expected raw level, C_Id (V_Ob = closing speed |v_o - v_v|, the default)
R2 = math.sqrt(2.0)
TABLE = [
    ("crossing, meets the route at x=200 at t=20", ob(200, -200, 0, 10), ThreatLevel.HIGH,
     (math.hypot(200, 200) - 5.5) / (10 * R2)),
    ("crossing, passes 100 m ahead of the vehicle", ob(250, -150, 0, 10), ThreatLevel.LOW,
     (math.hypot(250, 150) - 5.5) / (10 * R2)),
    ("head-on along the route: closing at 20 m/s", ob(280, 0, -10, 0), ThreatLevel.HIGH, (280 - 5.5) / 20),
    ("head-on but far: C_Id 46 > 30", ob(700, 0, -5, 0), ThreatLevel.NONE, (700 - 5.5) / 15),
    ("diverging", ob(50, 0, 30, 0), ThreatLevel.LOW, None),
    ("at rest on the route: the vehicle closes on it", ob(200, 0, 0, 0), ThreatLevel.HIGH, (200 - 5.5) / 10),
    ("vertical: 50 m above, head-on", ob(280, 0, -10, 0, z=150.0), ThreatLevel.LOW, (math.hypot(280, 50) - 5.5) / 20),
    ("vertical: a column ignores the height", ob(280, 0, -10, 0, z=150.0, height=math.inf), ThreatLevel.HIGH,
     (280 - 5.5) / 20),
    ("beyond sensing range", ob(5000, 0, -100, 0), ThreatLevel.NONE, math.inf),
]


def test_assess__paper_reading_uses_the_obstacle_speed_and_flags_later():
    import dataclasses

    p, tt = route_from(ROUTE, TIMES, 0.0)
    paper = dataclasses.replace(PARAMS, cid_mode="paper")
    a = assess(ob(280, 0, -10, 0), 0.0, p[0], V_VEH, p, tt, params=paper, vehicle_radius_m=0.5, clearance_m=2.0)
    assert a.cid == pytest.approx((280 - 5.5) / 10)
    rest = assess(ob(200, 0, 0, 0), 0.0, p[0], V_VEH, p, tt, params=paper, vehicle_radius_m=0.5, clearance_m=2.0)
    assert rest.cid == math.inf and rest.raw_level == ThreatLevel.NONE  # blind to an obstacle at rest


def test_assess__time_to_closest_approach_flags_a_conflict_the_cid_misses():
    import dataclasses

    p, tt = route_from(ROUTE, TIMES, 0.0)
    kw = dict(vehicle_radius_m=0.5, clearance_m=2.0)
    o = ob(280, 0, -10, 0)  # CPA with the route at t = 14 s, C_Id 13.7
    warn = dataclasses.replace(PARAMS, cid_threshold=5.0, warn_time_s=20.0)
    a = assess(o, 0.0, p[0], V_VEH, p, tt, params=warn, **kw)
    assert a.raw_level == ThreatLevel.HIGH and a.time_to_conflict_s == pytest.approx(14.0)
    late = dataclasses.replace(PARAMS, cid_threshold=5.0, warn_time_s=10.0)
    assert assess(o, 0.0, p[0], V_VEH, p, tt, params=late, **kw).raw_level == ThreatLevel.NONE


def test_protected__airborne_tracks_become_cylinders_surface_tracks_columns():
    from gdgaco_mav.world.threat import protected

    air, ground = protected([ob(0, 0, 1, 0), ob(0, 0, 1, 0, height=math.inf)], PARAMS)
    assert (air.radius_m, air.height_m) == (PARAMS.traffic_radius_m, 2 * PARAMS.traffic_half_height_m)
    assert ground.radius_m == PARAMS.surface_traffic_radius_m and math.isinf(ground.height_m)
    # 150 m above a 100 m half-height cylinder: clear vertically, however close horizontally
    assert float(air.signed_distance_at(0.0, 0.0, 0.0, 250.0)) == pytest.approx(50.0)


@pytest.mark.parametrize("name, o, level, cid", TABLE, ids=[r[0] for r in TABLE])
def test_assess__hand_checked_encounters(name, o, level, cid):
    a = run(o)
    assert a.raw_level == level
    if cid is not None:
        assert a.cid == pytest.approx(cid)
    if level != ThreatLevel.NONE:
        assert a.route_conflict == (level == ThreatLevel.HIGH)


def test_assess__head_on_conflict_at_the_meeting_time():
    a = run(ob(280, 0, -10, 0))
    assert a.approach.t_s == pytest.approx(280 / 20) and a.miss_m == pytest.approx(0.0, abs=1e-9)
    assert a.in_cone and a.safety_radius_m == pytest.approx(7.5)
    assert a.vehicle_approach.t_s == pytest.approx(14.0) and a.vehicle_approach.horizontal_m == pytest.approx(0.0)


def test_monitor__rises_at_once_falls_after_hold_and_acts_only_on_current_conflict():
    mon = ThreatMonitor(PARAMS)
    threat = run(ob(200, -200, 0, 10))
    clear = run(ob(250, -150, 0, 10))  # same id, a LOW raw level
    (a,) = mon.update([threat], 0.0)
    assert a.level == ThreatLevel.HIGH and a.act
    (a,) = mon.update([clear], 1.0)
    assert a.level == ThreatLevel.HIGH and not a.act  # held, but the route is clear: not acted on
    (a,) = mon.update([clear], 4.9)
    assert a.level == ThreatLevel.HIGH
    (a,) = mon.update([clear], 6.0)
    assert a.level == ThreatLevel.LOW
    (a,) = mon.update([threat], 6.5)
    assert a.level == ThreatLevel.HIGH and a.act  # rises again at once


def test_assess_all__cuts_the_route_at_now_and_skips_static_obstacles():
    from gdgaco_mav.world.obstacles import Cylinder
    from gdgaco_mav.world.threat import assess_all

    obs = [ob(280, 0, -10, 0, id="a"), Cylinder(x_m=0, y_m=0, radius_m=5), ob(250, -150, 0, 10, id="b")]
    out = assess_all(obs, 0.0, ROUTE[0], V_VEH, ROUTE, TIMES, params=PARAMS, vehicle_radius_m=0.5, clearance_m=2.0)
    assert [(a.obstacle_id, a.raw_level) for a in out] == [("a", ThreatLevel.HIGH), ("b", ThreatLevel.LOW)]
    later = assess_all(obs[:1], 20.0, np.array([200.0, 0, 100]), V_VEH, ROUTE, TIMES, params=PARAMS,
                       vehicle_radius_m=0.5, clearance_m=2.0)
    assert later[0].approach.t_s >= 20.0  # only the route still ahead counts


def test_protected_tracks__by_emitter_category():
    from types import SimpleNamespace

    from gdgaco_mav.world.threat import protected_tracks

    def track(cat, z):
        return SimpleNamespace(emitter_type=cat, z_m=z, to_obstacle=lambda r, h=None: (r, h))

    air, car, unknown_ground, uav_no_alt = protected_tracks(
        [track(14, 100.0), track(18, 90.0), track(0, math.nan), track(14, math.nan)], PARAMS)
    assert air == (100.0, 200.0) and car == (5.0, 10.0)
    assert unknown_ground == (5.0, 10.0) and uav_no_alt == (100.0, 200.0)
