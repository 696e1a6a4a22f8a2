"""Encounter geometry from tables of hand-checked encounters (cf. ArduPilot AP_Avoidance tests)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gdgaco_mav.world.encounter import (closest_approach, collision_distance_index, in_collision_cone,
                                        route_approach, route_from)

# name, vehicle p, vehicle v, obstacle p, obstacle v, expected (t_s, horizontal_m, vertical_m)
CPA_TABLE = [
    ("head-on", (0, 0, 0), (10, 0, 0), (1000, 0, 0), (-10, 0, 0), (50.0, 0.0, 0.0)),
    ("head-on, 100 m offset", (0, 0, 0), (10, 0, 0), (1000, 100, 0), (-10, 0, 0), (50.0, 100.0, 0.0)),
    ("crossing, same point same time", (0, 0, 0), (10, 0, 0), (500, -500, 0), (0, 10, 0), (50.0, 0.0, 0.0)),
    ("crossing, obstacle 100 m late", (0, 0, 0), (10, 0, 0), (500, -600, 0), (0, 10, 0), (55.0, math.sqrt(5000), 0.0)),
    ("overtaking a slower one", (0, 0, 0), (20, 0, 0), (200, 0, 0), (10, 0, 0), (20.0, 0.0, 0.0)),
    ("being overtaken", (0, 0, 0), (5, 0, 0), (-300, 30, 0), (15, 0, 0), (30.0, 30.0, 0.0)),
    ("diverging", (0, 0, 0), (-10, 0, 0), (100, 0, 0), (10, 0, 0), (0.0, 100.0, 0.0)),
    ("parallel, same velocity", (0, 0, 0), (10, 0, 0), (0, 40, 0), (10, 0, 0), (0.0, 40.0, 0.0)),
    ("vertical: descending onto a hover", (0, 0, 0), (0, 0, 0), (0, 0, 100), (0, 0, -5), (20.0, 0.0, 0.0)),
    ("vertical: head-on 50 m above", (0, 0, 0), (10, 0, 0), (1000, 0, 50), (-10, 0, 0), (50.0, 0.0, 50.0)),
    ("vertical: climbing through", (0, 0, 100), (10, 0, 0), (400, 0, 0), (0, 0, 2.5), (40.0, 0.0, 0.0)),
]


@pytest.mark.parametrize("name, pv, vv, po, vo, expected", CPA_TABLE, ids=[r[0] for r in CPA_TABLE])
def test_closest_approach__hand_checked_table(name, pv, vv, po, vo, expected):
    a = closest_approach(pv, vv, po, vo)
    assert (a.t_s, a.horizontal_m, a.vertical_m) == pytest.approx(expected, abs=1e-9)
    assert a.distance_m == pytest.approx(math.hypot(a.horizontal_m, a.vertical_m))


def test_closest_approach__horizon_and_clock_offset():
    a = closest_approach((0, 0, 0), (10, 0, 0), (1000, 0, 0), (-10, 0, 0), t0_s=100.0, horizon_s=10.0)
    assert a.t_s == 110.0 and a.horizontal_m == pytest.approx(800.0)


def test_closest_approach__horizontal_only_ignores_the_vertical_in_the_time():
    # a column obstacle: 3-D time would be pulled by the 200 m height difference; horizontal is not
    a = closest_approach((0, 0, 0), (10, 0, 0), (500, -500, 200), (0, 10, -4), horizontal_only=True)
    assert a.t_s == pytest.approx(50.0) and a.horizontal_m == pytest.approx(0.0, abs=1e-9)


# name, vehicle p, v, obstacle p, v, radius, in cone?
CONE_TABLE = [
    ("head-on, miss 100 > R 50", (0, 0), (10, 0), (1000, 100), (-10, 0), 50.0, False),
    ("head-on, miss 100 < R 150", (0, 0), (10, 0), (1000, 100), (-10, 0), 150.0, True),
    ("crossing to the same point", (0, 0), (10, 0), (500, -500), (0, 10), 20.0, True),
    ("crossing, obstacle passes well ahead", (0, 0), (10, 0), (500, -100), (0, 10), 20.0, False),
    ("overtaking a slower one", (0, 0), (20, 0), (200, 5), (10, 0), 10.0, True),
    ("diverging", (0, 0), (-10, 0), (100, 0), (10, 0), 50.0, False),
    ("obstacle behind, flying away", (0, 0), (10, 0), (-100, 0), (0, 0), 20.0, False),
    ("no relative motion", (0, 0), (10, 0), (100, 0), (10, 0), 20.0, False),
    ("already inside the safety circle", (0, 0), (0, 0), (5, 0), (0, 0), 20.0, True),
    ("stationary obstacle dead ahead", (0, 0), (1.5, 0), (30, 0), (0, 0), 2.0, True),
]


@pytest.mark.parametrize("name, pv, vv, po, vo, r, expected", CONE_TABLE, ids=[r[0] for r in CONE_TABLE])
def test_collision_cone__hand_checked_table(name, pv, vv, po, vo, r, expected):
    assert bool(in_collision_cone(np.array(pv), np.array(vv), np.array(po), np.array(vo), r)) is expected


def test_collision_cone__vectorised_over_encounters():
    pv = np.array([[r[1][0], r[1][1]] for r in CONE_TABLE], dtype=float)
    vv = np.array([r[2] for r in CONE_TABLE], dtype=float)
    po = np.array([r[3] for r in CONE_TABLE], dtype=float)
    vo = np.array([r[4] for r in CONE_TABLE], dtype=float)
    rr = np.array([r[5] for r in CONE_TABLE])
    assert in_collision_cone(pv, vv, po, vo, rr).tolist() == [r[6] for r in CONE_TABLE]


coord = st.floats(-1000, 1000, allow_nan=False)
vel = st.floats(-30, 30, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(px=coord, py=coord, vx=vel, vy=vel, ox=vel, oy=vel, r=st.floats(1, 300))
def test_collision_cone__equals_closest_approach_ahead_within_radius(px, py, vx, vy, ox, oy, r):
    a = closest_approach((0, 0, 0), (vx, vy, 0), (px, py, 0), (ox, oy, 0))
    if abs(a.horizontal_m - r) < 1e-6 * (1 + r):
        return  # tangent: either answer is right
    expected = math.hypot(px, py) <= r or (a.t_s > 0 and a.horizontal_m < r)
    assert bool(in_collision_cone(np.array([0.0, 0.0]), np.array([vx, vy]), np.array([px, py]),
                                  np.array([ox, oy]), r)) is expected


@pytest.mark.parametrize("d, v, dt, expected", [
    (30.0, 1.0, 1.0, 30.0), (15.0, 0.5, 1.0, 30.0), (100.0, 0.5, 2.0, 100.0), (0.0, 3.0, 1.0, 0.0),
    (-5.0, 3.0, 1.0, 0.0), (100.0, 0.0, 1.0, math.inf),
])
def test_collision_distance_index__eq12(d, v, dt, expected):
    assert collision_distance_index(d, v, dt) == expected


def test_collision_distance_index__rejects_non_positive_dt():
    with pytest.raises(ValueError):
        collision_distance_index(1.0, 1.0, 0.0)


def _sampled_route_minimum(P, T, po, vo, to, horizontal_only):
    """The slow obvious reference: sample the route densely."""
    t = np.linspace(T[0], T[-1], 20001)
    vx = np.interp(t, T, P[:, 0]); vy = np.interp(t, T, P[:, 1]); vz = np.interp(t, T, P[:, 2])
    ob = po[None, :] + vo[None, :] * (t - to)[:, None]
    d = ob - np.stack([vx, vy, vz], axis=1)
    k = 2 if horizontal_only else 3
    return float(np.sqrt((d[:, :k] ** 2).sum(axis=1)).min())


def test_route_approach__l_shaped_route_against_a_static_and_a_moving_obstacle():
    P = np.array([[0, 0, 0], [100, 0, 0], [100, 100, 0]], dtype=float)
    T = np.array([0.0, 10.0, 20.0])
    a = route_approach(P, T, (100, 50, 0), (0, 0, 0))
    assert (a.t_s, a.horizontal_m, a.segment) == (pytest.approx(15.0), pytest.approx(0.0), 1)
    # an obstacle walking south along x = 50 reaches the first leg at t = 5 exactly when the vehicle does
    a = route_approach(P, T, (50, 50, 0), (0, -10, 0), t_o_s=0.0)
    assert a.t_s == pytest.approx(5.0) and a.horizontal_m == pytest.approx(0.0, abs=1e-9) and a.segment == 0


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), horizontal_only=st.booleans())
def test_route_approach__matches_dense_sampling(seed, horizontal_only):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 7))
    P = rng.uniform(-500, 500, (n, 3))
    T = np.cumsum(rng.uniform(5, 60, n)) - 5
    po, vo = rng.uniform(-500, 500, 3), rng.uniform(-20, 20, 3)
    a = route_approach(P, T, po, vo, t_o_s=3.0, horizontal_only=horizontal_only)
    got = a.horizontal_m if horizontal_only else a.distance_m
    ref = _sampled_route_minimum(P, T, po, vo, 3.0, horizontal_only)
    assert got <= ref + 1e-9 and got == pytest.approx(ref, abs=0.5)
    assert T[0] <= a.t_s <= T[-1]


def test_route_from__cuts_the_route_at_now():
    P = np.array([[0, 0, 0], [100, 0, 0], [100, 100, 0]], dtype=float)
    T = np.array([0.0, 10.0, 20.0])
    p, t = route_from(P, T, 5.0)
    assert p.tolist() == [[50, 0, 0], [100, 0, 0], [100, 100, 0]] and t.tolist() == [5, 10, 20]
    p, t = route_from(P, T, 10.0)
    assert p.tolist() == [[100, 0, 0], [100, 100, 0]] and t.tolist() == [10, 20]
    p, t = route_from(P, T, 30.0)
    assert p.tolist() == [[100, 100, 0]] and t.tolist() == [30.0]
