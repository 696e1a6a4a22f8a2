"""In-flight calibration: battery power, speed and grade from telemetry feed the RLS; the estimate
recovers the true model (not the profile's) and becomes the profile later plans use."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from gdgaco_mav.companion.energy_feed import EnergyCalibrator, apply_energy_params
from gdgaco_mav.config import load_vehicle
from gdgaco_mav.energy.models import ground_power_w, multirotor_power_w
from gdgaco_mav.link.telemetry import VehicleState


def _state(t: float, power: float, vn: float, ve: float, vd: float, rel_alt: float = 40.0) -> VehicleState:
    return VehicleState(system_id=1, armed=True, battery_s=t, power_w=power, vel_ned_m_s=(vn, ve, vd),
                        rel_alt_m=rel_alt)


def test_multirotor__recovers_hover_power_and_drag_of_the_true_airframe():
    prof = load_vehicle("copter")
    e = prof.multirotor_energy
    true = dataclasses.replace(e, hover_power_w=e.hover_power_w * 1.25, drag_area_m2=e.drag_area_m2 * 1.6)
    rng = np.random.default_rng(4)
    cal = EnergyCalibrator(prof, forgetting=1.0, min_samples=30)
    for k in range(300):
        v = rng.uniform(2.0, 14.0)
        vz = rng.uniform(-1.0, 2.0)
        p = float(multirotor_power_w(v, vz, mass_kg=prof.vehicle.mass_kg, params=true)) * (1 + rng.normal(0, 0.02))
        hd = rng.uniform(0, 2 * math.pi)
        assert cal.sample(_state(float(k), p, v * math.cos(hd), v * math.sin(hd), -vz))
    est = cal.estimate()
    assert abs(est["hover_power_w"] / true.hover_power_w - 1) < 0.02
    assert abs(est["drag_area_m2"] / true.drag_area_m2 - 1) < 0.05
    cp = cal.calibrated_profile()
    assert cp is not None and abs(cp.multirotor_energy.hover_power_w - est["hover_power_w"]) < 1e-9
    assert cal.rms_w is not None and cal.rms_w < 0.05 * true.hover_power_w


def test_ground__eq8_with_known_grade_recovers_onboard_power_and_internal_resistance():
    prof = load_vehicle("ugv")
    g = prof.ground_energy
    true = dataclasses.replace(g, onboard_power_w=g.onboard_power_w + 20.0, internal_resistance_n=g.internal_resistance_n + 15.0)
    rng = np.random.default_rng(5)
    cal = EnergyCalibrator(prof, forgetting=1.0, min_samples=30)
    used = 0
    v_prev = None
    for k in range(400):  # one BATTERY_STATUS a second; speed changes smoothly, grade with the terrain
        v = 1.2 + 0.6 * math.sin(k / 7.0) + 0.3 * math.sin(k / 2.3)
        accel = 0.0 if v_prev is None else v - v_prev
        v_prev = v
        grade = 0.09 + 0.1 * math.sin(k / 11.0) + rng.normal(0, 0.01)  # uphill and level: no regeneration
        p = float(ground_power_w(v, grade, accel, mass_kg=prof.vehicle.mass_kg, params=true))
        vh, vz = v * math.cos(grade), v * math.sin(grade)
        used += cal.sample(_state(float(k), p, vh, 0.0, -vz, rel_alt=0.0))
    assert used > 300
    est = cal.estimate()
    assert abs(est["onboard_power_w"] - true.onboard_power_w) < 0.03 * true.onboard_power_w + 1.0
    assert abs(est["internal_resistance_n"] - true.internal_resistance_n) < 0.05 * true.internal_resistance_n + 2.0


def test_samples__only_new_in_flight_power_readings_count():
    cal = EnergyCalibrator(load_vehicle("copter"), min_samples=2)
    s = _state(1.0, 200.0, 5.0, 0.0, 0.0)
    assert cal.sample(s)
    assert not cal.sample(s)  # the same BATTERY_STATUS again
    assert not cal.sample(dataclasses.replace(s, battery_s=2.0, armed=False))
    assert not cal.sample(dataclasses.replace(s, battery_s=3.0, power_w=None))
    assert not cal.sample(dataclasses.replace(s, battery_s=4.0, rel_alt_m=0.5, vel_ned_m_s=(0.0, 0.0, 0.0)))  # landed
    assert cal.samples == 1 and cal.calibrated_profile() is None  # fewer than min_samples


def test_apply_energy_params__saved_estimates_into_the_profile():
    prof = load_vehicle("copter")
    got = apply_energy_params(prof, {"hover_power_w": 201.0, "drag_area_m2": 0.05, "unknown": 3})
    assert got.multirotor_energy.hover_power_w == 201.0 and got.multirotor_energy.drag_area_m2 == 0.05


def test_calibrated_profile__not_applied_when_one_cruise_speed_cannot_separate_hover_and_drag():
    """At one speed the samples fix ``p0 + k v³`` only: a fit with lagged readings (power of one
    moment, velocity of another, as two telemetry messages are) put hover at 124 W instead of 180 W
    in the demo. Such an estimate is not applied; the same flight with speeds that vary is."""
    prof = load_vehicle("copter")
    e = prof.multirotor_energy
    rng = np.random.default_rng(7)

    def fly(speeds) -> EnergyCalibrator:
        cal = EnergyCalibrator(prof, forgetting=1.0, min_samples=30)
        for k, v in enumerate(speeds):
            vz = 0.5 * math.sin(k / 3.0)
            lag_vz = 0.5 * math.sin((k - 1.5) / 3.0)  # the velocity message 1.5 s older than the power
            p = float(multirotor_power_w(v, vz, mass_kg=prof.vehicle.mass_kg, params=e))
            assert cal.sample(_state(float(k), p, v, 0.0, -lag_vz))
        return cal

    one_speed = fly(8.0 + rng.normal(0.0, 0.15, 60))
    assert one_speed.calibrated_profile() is None
    assert np.max(one_speed.relative_std()) > 0.10
    varied = fly(np.clip(8.0 + 5.0 * np.sin(np.arange(60) / 4.0), 1.0, None))
    cp = varied.calibrated_profile()
    assert cp is not None
    assert abs(cp.multirotor_energy.hover_power_w / e.hover_power_w - 1) < 0.1
