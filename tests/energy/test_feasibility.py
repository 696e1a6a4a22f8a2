"""Specs of the energy check: usable energy, reserve, battery state, refuse or warn."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest

from gdgaco_mav.config import BatteryParams, load_vehicle
from gdgaco_mav.energy.feasibility import (
    UploadEnergyCheck,
    check_energy,
    remaining_fraction,
    route_energy_j,
)
from gdgaco_mav.energy.models import multirotor_edge_energy_j

BAT = BatteryParams(usable_energy_wh=100.0, reserve_fraction=0.2)  # 360 kJ, 72 kJ reserve


def test_check_energy__feasible_up_to_usable_minus_reserve():
    ok = check_energy(288_000.0, BAT)
    assert ok.feasible and not ok.refuse and ok.share == pytest.approx(0.8)
    over = check_energy(288_001.0, BAT)
    assert not over.feasible and over.refuse
    assert "288.0 kJ" in over.message and "72.0 kJ reserve" in over.message


def test_check_energy__counts_only_what_is_left_in_the_battery():
    v = check_energy(100_000.0, BAT, remaining_fraction=0.5)  # 180 kJ left, 108 kJ above the reserve
    assert v.feasible and v.available_j == pytest.approx(108_000.0) and v.share == pytest.approx(100 / 180)
    assert not check_energy(110_000.0, BAT, remaining_fraction=0.5).feasible
    assert not check_energy(1.0, BAT, remaining_fraction=0.2).feasible  # at the reserve: nothing to spend


def test_check_energy__warn_lets_an_infeasible_mission_through_and_no_battery_checks_nothing():
    warn = dataclasses.replace(BAT, on_exceed="warn")
    v = check_energy(1e9, warn)
    assert not v.feasible and not v.refuse
    none = check_energy(1e9, None)
    assert none.feasible and not none.checked and math.isnan(none.share)


@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf])
def test_check_energy__rejects_impossible_requirements(bad):
    with pytest.raises(ValueError):
        check_energy(bad, BAT)


def test_remaining_fraction__from_battery_status_percent():
    assert remaining_fraction(57) == pytest.approx(0.57)
    assert remaining_fraction(-1) is None and remaining_fraction(None) is None
    assert remaining_fraction(150) == 1.0


def test_route_energy__is_the_sum_of_the_model_over_segments():
    copter = load_vehicle("copter")
    pts = np.array([[0.0, 0.0, 100.0], [300.0, 400.0, 130.0], [300.0, 400.0, 90.0]])
    a = copter.air
    kw = dict(speed_m_s=copter.vehicle.cruise_speed_m_s, climb_rate_m_s=a.climb_rate_m_s,
              descent_rate_m_s=a.descent_rate_m_s, mass_kg=copter.vehicle.mass_kg, params=copter.multirotor_energy)
    want = float(multirotor_edge_energy_j(500.0, 30.0, **kw)) + float(multirotor_edge_energy_j(0.0, -40.0, **kw))
    assert route_energy_j(pts, copter) == pytest.approx(want)


def test_upload_check__refuses_a_route_the_battery_left_cannot_fly():
    copter = load_vehicle("copter")
    chk = UploadEnergyCheck(copter)
    pts = np.array([[0.0, 0.0, 100.0], [20_000.0, 0.0, 100.0]])  # 20 km: ~ 2500 s at 8 m/s, ~ 480 kJ
    assert chk(None, pts, SimpleNamespace(battery_remaining_pct=100)).startswith("energy: needs")
    short = np.array([[0.0, 0.0, 100.0], [2_000.0, 0.0, 100.0]])
    assert chk(None, short, SimpleNamespace(battery_remaining_pct=100)) == ""
    assert chk(None, short, SimpleNamespace(battery_remaining_pct=21)).startswith("energy:")  # at the reserve
    warn = dataclasses.replace(copter, battery=dataclasses.replace(copter.battery, on_exceed="warn"))
    assert UploadEnergyCheck(warn)(None, pts, SimpleNamespace(battery_remaining_pct=100)) == ""


def test_daemon__uploads_only_what_the_battery_left_can_fly():
    from gdgaco_mav.companion.daemon import Candidate, Daemon, DaemonParams, Upload
    from gdgaco_mav.config import ThreatParams
    from gdgaco_mav.link.telemetry import VehicleState
    from gdgaco_mav.mission.build import build_mission

    copter = load_vehicle("copter")

    def candidate(now_s, length_m):
        p = np.array([[0.0, 0.0, 100.0], [length_m / 2, 0.0, 100.0], [length_m, 0.0, 100.0]])
        t = now_s + np.array([0.0, 0.5, 1.0]) * length_m / 8.0
        mission = build_mission([(50.0, 8.5, 40.0), (50.0001, 8.5, 40.0), (50.0002, 8.5, 40.0)], profile=copter,
                                autopilot="ardupilot", home_alt_amsl_m=60.0)
        seqs = tuple(it.seq for it in mission.route_items if it.command == 16)
        return Candidate(mission=mission, route_xyz_m=p, route_t_s=t, route_seqs=seqs, clearance_ok=True,
                         speed_m_s=8.0)

    class Planner:
        def __init__(self, length_m):
            self.length_m = length_m

        def initial(self, now_s, position_xyz, tracks, *, termination=None):
            return candidate(now_s, self.length_m)

        def replan(self, *a, **k):
            return []

    params = DaemonParams(threat=ThreatParams(sensing_range_m=3000.0, cid_threshold=30.0, warn_time_s=30.0),
                          vehicle_radius_m=0.5, clearance_m=10.0)
    for length_m, pct, uploads in ((5_000.0, 100, True), (30_000.0, 100, False), (5_000.0, 25, False)):
        d = Daemon(Planner(length_m), to_local=lambda la, lo, al: (lo, la, al), goal_xy=(length_m, 0.0),
                   params=params, energy_check=UploadEnergyCheck(copter))
        vs = VehicleState(system_id=1, lat_deg=0.0, lon_deg=0.0, alt_amsl_m=100.0, battery_remaining_pct=pct)
        acts = d.step(0.0, vs, []) + d.step(0.5, vs, []) + d.step(1.0, vs, [])
        assert any(isinstance(a, Upload) for a in acts) == uploads, (length_m, pct)
        if not uploads:
            assert any("energy: needs" in why for _, _, why in d.events)
