"""A small encounter suite on the shipped real terrain: the closed loop never collides where a
collision-free route exists, while the same encounters flown open loop do collide."""

from __future__ import annotations

import numpy as np
import pytest

from gdgaco_mav.config import load_vehicle
from gdgaco_mav.geo import load_terrain
from gdgaco_mav.experiments.flight import run_encounter
from gdgaco_mav.sim.encounters import KINDS, make_encounter, random_window


@pytest.fixture(scope="module")
def taunus(sample_dir):
    return load_terrain(sample_dir / "taunus_srtm3_N50E008_crop.tif")


def test_make_encounter__obstacle_meets_the_first_route(taunus):
    rng = np.random.default_rng(3)
    w = make_encounter(random_window(taunus, rng, 40), load_vehicle("copter"), rng, kind="head_on", index=3)
    assert w is not None and len(w.moving_obstacles) == 1
    with pytest.raises(ValueError, match="kind"):
        make_encounter(taunus, load_vehicle("copter"), rng, kind="sideways")


@pytest.mark.slow
def test_encounter_suite__ten_encounters_no_collision_where_a_free_route_exists(taunus):
    profiles = {"copter": load_vehicle("copter"), "ugv": load_vehicle("ugv")}
    results = []
    for i in range(10):
        rng = np.random.default_rng(1000 + i)
        veh = "copter" if i % 2 == 0 else "ugv"
        kind = KINDS[(i // 2) % len(KINDS)]
        win = random_window(taunus, rng, 40 if veh == "copter" else 24)
        w = make_encounter(win, profiles[veh], rng, kind=kind, index=i, tick_s=1.0 if veh == "copter" else 2.0)
        assert w is not None
        results.append(run_encounter(w, index=i, kind=kind, seed=i))
    solvable = [r for r in results if r.free_route_exists]
    assert len(solvable) >= 8
    assert sum(r.closed.collisions for r in solvable) == 0
    assert all(r.closed.reached_goal for r in solvable)
    assert sum(r.open.collisions > 0 for r in results) >= 6  # the suite is hard: open loop collides
