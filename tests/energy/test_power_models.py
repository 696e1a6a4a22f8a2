"""Specs of the power models of eq. 5-9 and the multirotor model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from gdgaco_mav.config import GroundEnergyParams, MultirotorEnergyParams, load_vehicle
from gdgaco_mav.energy import (
    G_M_S2,
    ground_edge_energy_j,
    ground_power_linear_w,
    ground_power_w,
    multirotor_edge_energy_j,
    multirotor_power_w,
)

GROUND = GroundEnergyParams(rolling_resistance=0.05, internal_resistance_n=5.0, onboard_power_w=20.0)
AIR = MultirotorEnergyParams(hover_power_w=180.0, climb_efficiency=0.7, drag_area_m2=0.04,
                             air_density_kg_m3=1.225, onboard_power_w=10.0)


def test_ground_power__flat_ground_is_rolling_plus_internal_resistance_plus_onboard():
    p = ground_power_w(1.5, 0.0, mass_kg=50.0, params=GROUND)
    assert p == pytest.approx((0.05 * 50.0 * G_M_S2 + 5.0) * 1.5 + 20.0)


def test_ground_power__eq5_by_hand_uphill_with_acceleration():
    g, v, a, m = math.radians(10.0), 2.0, 0.3, 40.0
    w = m * G_M_S2
    expected = (w * math.sin(g) + 0.05 * w * math.cos(g) + m * a + 5.0) * v + 20.0
    assert ground_power_w(v, g, a, mass_kg=m, params=GROUND) == pytest.approx(expected)


def test_ground_power__downhill_without_regen_draws_only_onboard_power():
    p = ground_power_w(1.5, math.radians(-12.0), mass_kg=50.0, params=GROUND)
    assert p == pytest.approx(20.0)


def test_ground_power__regen_fraction_recovers_that_share_of_negative_traction():
    params = GroundEnergyParams(rolling_resistance=0.05, internal_resistance_n=5.0, onboard_power_w=20.0,
                                regen_fraction=0.4)
    g, v, m = math.radians(-12.0), 1.5, 50.0
    w = m * G_M_S2
    traction = (w * math.sin(g) + 0.05 * w * math.cos(g) + 5.0) * v
    assert traction < 0
    assert ground_power_w(v, g, mass_kg=m, params=params) == pytest.approx(0.4 * traction + 20.0)


def test_ground_power__vectorised_and_broadcasts():
    speeds = np.array([0.5, 1.0, 1.5])
    grades = np.radians(np.array([[0.0], [5.0]]))
    p = ground_power_w(speeds, grades, mass_kg=50.0, params=GROUND)
    assert p.shape == (2, 3)
    assert np.all(np.diff(p, axis=1) > 0)  # faster costs more power
    assert np.all(p[1] > p[0])  # uphill costs more


def test_linearised_power__matches_eq5_within_4_percent_up_to_15_degrees():
    grades = np.radians(np.linspace(0.0, 15.0, 16))
    exact = ground_power_w(1.5, grades, mass_kg=50.0, params=GROUND)
    linear = ground_power_linear_w(1.5, grades, mass_kg=50.0, params=GROUND)
    assert np.all(np.abs(linear - exact) / exact < 0.04)
    assert linear[-1] != pytest.approx(exact[-1], rel=1e-6)  # really the linearised form


def test_ground_edge_energy__is_power_times_travel_time():
    e = ground_edge_energy_j(np.array([30.0, 42.4]), 0.05, speed_m_s=1.5, mass_kg=50.0, params=GROUND)
    p = ground_power_w(1.5, 0.05, mass_kg=50.0, params=GROUND)
    np.testing.assert_allclose(e, p * np.array([30.0, 42.4]) / 1.5)


def test_ground_edge_energy__rejects_zero_speed():
    with pytest.raises(ValueError, match="speed_m_s"):
        ground_edge_energy_j(10.0, 0.0, speed_m_s=0.0, mass_kg=50.0, params=GROUND)


@given(length=st.floats(0.0, 1e4), grade_deg=st.floats(-15.0, 15.0))
def test_ground_edge_energy__never_negative_without_regen(length, grade_deg):
    e = ground_edge_energy_j(length, math.radians(grade_deg), speed_m_s=1.5, mass_kg=50.0, params=GROUND)
    assert e >= 0.0


def test_multirotor_power__hover_is_hover_plus_onboard():
    assert multirotor_power_w(0.0, 0.0, mass_kg=2.0, params=AIR) == pytest.approx(190.0)


def test_multirotor_power__climb_and_parasitic_terms():
    p = multirotor_power_w(8.0, 2.0, mass_kg=2.0, params=AIR)
    expected = 180.0 + 2.0 * G_M_S2 * 2.0 / 0.7 + 0.5 * 1.225 * 0.04 * 8.0**3 + 10.0
    assert p == pytest.approx(expected)


def test_multirotor_power__descent_recovery_lowers_power_only_when_set():
    assert multirotor_power_w(0.0, -1.5, mass_kg=2.0, params=AIR) == pytest.approx(190.0)
    rec = MultirotorEnergyParams(hover_power_w=180.0, climb_efficiency=0.7, drag_area_m2=0.04,
                                 air_density_kg_m3=1.225, onboard_power_w=10.0, descent_recovery=0.5)
    assert multirotor_power_w(0.0, -1.5, mass_kg=2.0, params=rec) == pytest.approx(190.0 - 0.5 * 2 * G_M_S2 * 1.5)


def test_multirotor_edge_energy__level_edge_takes_horizontal_time():
    e = multirotor_edge_energy_j(80.0, 0.0, speed_m_s=8.0, climb_rate_m_s=2.5, descent_rate_m_s=1.5,
                                 mass_kg=2.0, params=AIR)
    assert e == pytest.approx(multirotor_power_w(8.0, 0.0, mass_kg=2.0, params=AIR) * 10.0)


def test_multirotor_edge_energy__steep_climb_is_limited_by_climb_rate():
    # 10 m horizontal, 50 m up: 20 s at 2.5 m/s climb, horizontal speed 0.5 m/s
    e = multirotor_edge_energy_j(10.0, 50.0, speed_m_s=8.0, climb_rate_m_s=2.5, descent_rate_m_s=1.5,
                                 mass_kg=2.0, params=AIR)
    assert e == pytest.approx(multirotor_power_w(0.5, 2.5, mass_kg=2.0, params=AIR) * 20.0)


def test_multirotor_edge_energy__vectorised_zero_edge_costs_nothing():
    e = multirotor_edge_energy_j(np.array([0.0, 80.0]), np.array([0.0, -30.0]), speed_m_s=8.0,
                                 climb_rate_m_s=2.5, descent_rate_m_s=1.5, mass_kg=2.0, params=AIR)
    assert e[0] == 0.0
    assert e[1] == pytest.approx(multirotor_power_w(4.0, -1.5, mass_kg=2.0, params=AIR) * 20.0)


def test_shipped_profiles_give_plausible_cruise_power():
    ugv = load_vehicle("ugv")
    copter = load_vehicle("copter")
    p_ugv = ground_power_w(ugv.vehicle.cruise_speed_m_s, 0.0, mass_kg=ugv.vehicle.mass_kg, params=ugv.ground_energy)
    p_cop = multirotor_power_w(copter.vehicle.cruise_speed_m_s, 0.0, mass_kg=copter.vehicle.mass_kg,
                               params=copter.multirotor_energy)
    assert 20.0 < p_ugv < 500.0
    assert 150.0 < p_cop < 1000.0


def test_ground_edge_energy_from_the_rise__equals_the_angle_form():
    from gdgaco_mav.energy.models import ground_edge_energy_rise_j

    ugv = load_vehicle("ugv")
    run = np.array([30.0, 42.4, 30.0, 92.6, 10.0])
    rise = np.array([0.0, 5.0, -8.0, 40.0, -10.0])
    length = np.hypot(run, rise)
    kw = dict(speed_m_s=1.5, mass_kg=ugv.vehicle.mass_kg, params=ugv.ground_energy)
    np.testing.assert_allclose(ground_edge_energy_rise_j(length, rise, **kw),
                               ground_edge_energy_j(length, np.arctan2(rise, run), **kw), rtol=1e-12)
