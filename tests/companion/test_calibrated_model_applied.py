"""The calibrated energy model is used by later plans: the planner's next problem has its costs."""

from __future__ import annotations

import dataclasses
import types
from pathlib import Path

import numpy as np

from gdgaco_mav.companion.events import EventLog
from gdgaco_mav.companion.planning import RoutePlanner
from gdgaco_mav.companion.supervisor import CompanionService, PlanEvents
from gdgaco_mav.config import load_config, load_vehicle
from gdgaco_mav.geo.dem import load_terrain

DEM = Path(__file__).resolve().parents[2] / "gdgaco_mav" / "data" / "taunus_srtm3_N50E008_crop.tif"


def test_later_plans_use_the_calibrated_profile():
    cfg = load_config()
    prof = load_vehicle("copter")
    start, goal = (50.12, 8.50), (50.14, 8.53)
    terrain = load_terrain(DEM, start_goal=(start, goal), margin_m=500.0, resolution_m=90.0)
    rp = RoutePlanner(terrain, prof, goal_latlon=goal, home=(*start, 136.0), params=cfg.planner, threat=cfg.threat)
    seen = []
    ev = EventLog()
    ev.add_listener(seen.append)
    planner = PlanEvents(rp, ev, terrain.frame, energy_model="profile")
    x, y, _ = terrain.frame.to_local(*start, 0.0)
    pos = np.array([float(x), float(y), float(terrain.height_at(x, y)) + 40.0])
    assert planner.initial(0.0, pos, []) is not None
    e_profile = seen[-1]["energy_j"]
    heavier = dataclasses.replace(prof, multirotor_energy=dataclasses.replace(
        prof.multirotor_energy, hover_power_w=2 * prof.multirotor_energy.hover_power_w))
    svc = types.SimpleNamespace(planner=planner, profile=prof)
    assert CompanionService._apply_profile(svc, heavier)
    assert rp.profile is heavier and rp.problem is None  # the next re-plan builds its problem anew
    assert planner.initial(0.0, pos, []) is not None
    assert seen[-1]["energy_j"] > 1.5 * e_profile  # hover power dominates a copter's energy
