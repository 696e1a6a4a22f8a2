"""Scenario files: shipped examples load on the shipped terrain; speed modes; located errors."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

from gdgaco_mav.errors import WorldFileError
from gdgaco_mav.sim.scenario import load_scenario

SCENARIOS = ["taunus_ugv_crossing.toml", "taunus_copter_traffic.toml"]


@pytest.fixture
def scenario_dir(repo_root):
    return repo_root / "config" / "scenarios"


@pytest.mark.parametrize("name", SCENARIOS)
def test_shipped_scenarios__load_and_materialise_on_shipped_terrain(scenario_dir, name):
    sc = load_scenario(scenario_dir / name)
    assert all("gdgaco_mav/data" in str(f) for f in sc.terrain_files)  # no ../shared needed
    world = sc.materialise()
    assert world.terrain.shape[0] > 10 and world.moving_obstacles
    x0, y0, x1, y1 = world.terrain.bounds_local
    for x, y in (world.start_xy, world.goal_xy):
        assert x0 < x < x1 and y0 < y < y1


def test_uniform_mode__every_mover_at_half_a_metre_per_second_on_its_course(scenario_dir):
    sc = load_scenario(scenario_dir / "taunus_ugv_crossing.toml")
    assert sc.obstacle_speed == "uniform"
    world = sc.materialise()
    for ob, spec in zip(world.moving_obstacles, world.moving_specs):
        assert math.hypot(ob.vx_m_s, ob.vy_m_s) == pytest.approx(0.5)
    walker = next(o for o in world.moving_obstacles if o.id == "walker-north")
    assert walker.vy_m_s == pytest.approx(-0.5) and walker.vx_m_s == pytest.approx(0.0, abs=1e-9)


def test_random_mode__speeds_in_table6_range_and_reproducible_by_seed(scenario_dir, tmp_path):
    text = (scenario_dir / "taunus_ugv_crossing.toml").read_text().replace(
        'obstacle_speed = "uniform"', 'obstacle_speed = "random"')
    text = text.replace("../../gdgaco_mav", str(scenario_dir.parents[1] / "gdgaco_mav"))
    p = tmp_path / "random.toml"
    p.write_text(text)
    sc = load_scenario(p)
    terrain = sc.load_terrain()
    speeds = {seed: [o.speed_m_s for o in sc.materialise(seed=seed, terrain=terrain).moving_obstacles]
              for seed in (1, 1, 2)}
    assert all(0.5 <= s <= 1.2 for s in speeds[1] + speeds[2])
    assert speeds[1] == [o.speed_m_s for o in sc.materialise(seed=1, terrain=terrain).moving_obstacles]
    assert speeds[1] != speeds[2]


def test_traffic_at__gives_geodetic_state_with_icao_for_the_fake_autopilot(scenario_dir):
    world = load_scenario(scenario_dir / "taunus_copter_traffic.toml").materialise()
    (a0, *_), (a1, *_) = world.traffic_at(0.0), world.traffic_at(10.0)
    assert a0.icao_address == 0xC0FFEE and a0.callsign == "CROSS1"
    assert a0.heading_deg == pytest.approx(120.0) and a0.speed_m_s == pytest.approx(12.0)
    x0, y0, _ = world.terrain.frame.to_local(a0.lat_deg, a0.lon_deg)
    x1, y1, _ = world.terrain.frame.to_local(a1.lat_deg, a1.lon_deg)
    assert math.hypot(x1 - x0, y1 - y0) == pytest.approx(120.0, rel=1e-3)
    assert a0.alt_amsl_m == pytest.approx(float(world.terrain.height_at(x0, y0)) + 40.0, abs=0.5)


BASE = """[scenario]
name = "t"
vehicle = "ugv"

[terrain]
files = ["{dem}"]

[start]
lat_deg = 50.08
lon_deg = 8.52

[goal]
lat_deg = 50.08
lon_deg = 8.56
"""


@pytest.mark.parametrize(
    "extra, fragment",
    [
        ("\n[replan]\nenabled = 'yes'\n", ":17: [replan] enabled: expected true or false"),
        ("\n[threat]\ncid_treshold = 3\n", ":17: [threat] cid_treshold: unknown key"),
        ("\n[threat]\ndt_s = 0\n", ":16: [threat]: dt_s/cid_threshold: must be > 0"),
        ("\n[planner]\nants = 2.5\n", ":17: [planner] ants: expected an integer"),
        ("\n[weather]\nwind = 3\n", ":16: weather: unknown table"),
        ("\n[[moving]]\nid = 'x'\nlat_deg = 50.08\nlon_deg = 8.53\nvx_m_s = 0\nvy_m_s = 0\nradius_m = 1\n"
         "[[moving]]\nid = 'x'\nlat_deg = 50.08\nlon_deg = 8.53\nvx_m_s = 0\nvy_m_s = 1\nradius_m = 1\n",
         ":24: [[moving]] #2 id: duplicate id"),
    ],
)
def test_bad_scenario__names_file_line_and_key(tmp_path, sample_dir, extra, fragment):
    p = tmp_path / "s.toml"
    p.write_text(BASE.format(dem=sample_dir / "taunus_srtm3_N50E008_crop.tif") + extra)
    with pytest.raises(WorldFileError) as err:
        load_scenario(p)
    assert str(p) in str(err.value) and fragment in str(err.value)


def test_bad_scenario__missing_dem_and_bad_speed_mode(tmp_path, sample_dir):
    p = tmp_path / "s.toml"
    p.write_text(BASE.format(dem="nope.tif"))
    with pytest.raises(WorldFileError, match=r":6: \[terrain\] files: no such DEM file"):
        load_scenario(p)
    p.write_text(BASE.format(dem=sample_dir / "taunus_srtm3_N50E008_crop.tif").replace(
        'vehicle = "ugv"', 'vehicle = "ugv"\nobstacle_speed = "fast"'))
    with pytest.raises(WorldFileError, match=r":4: \[scenario\] obstacle_speed: expected one of"):
        load_scenario(p)


def test_uniform_mode_needs_a_course_for_every_mover(tmp_path, sample_dir):
    p = tmp_path / "s.toml"
    p.write_text(BASE.format(dem=sample_dir / "taunus_srtm3_N50E008_crop.tif").replace(
        'vehicle = "ugv"', 'vehicle = "ugv"\nobstacle_speed = "uniform"')
        + "\n[[moving]]\nid = 'x'\nlat_deg = 50.08\nlon_deg = 8.53\nvx_m_s = 0\nvy_m_s = 0\nradius_m = 1\n")
    with pytest.raises(WorldFileError, match=r":17: \[\[moving\]\] #1: at rest"):
        load_scenario(p)


def test_obstacle_files_are_included_relative_to_the_scenario(tmp_path, sample_dir):
    shutil.copy(sample_dir / "taunus_srtm3_N50E008_crop.tif", tmp_path / "dem.tif")
    (tmp_path / "obs.toml").write_text("[[cylinder]]\nid = 'c'\nlat_deg = 50.08\nlon_deg = 8.54\nradius_m = 30\n")
    p = tmp_path / "s.toml"
    p.write_text(BASE.format(dem="dem.tif").replace('name = "t"', 'name = "t"\nobstacle_files = ["obs.toml"]'))
    world = load_scenario(p).materialise()
    (cyl,) = world.static_obstacles
    assert cyl.id == "c" and np.isinf(cyl.z_max_m)


def test_start_outside_the_terrain_is_a_world_file_error_naming_the_table(tmp_path, sample_dir):
    p = tmp_path / "s.toml"
    p.write_text(BASE.format(dem=sample_dir / "taunus_srtm3_N50E008_crop.tif").replace(
        "[terrain]\n", "[terrain]\nbounds_wgs84 = [8.50, 50.06, 8.60, 50.10]\n").replace(
        "lat_deg = 50.08\nlon_deg = 8.52", "lat_deg = 50.20\nlon_deg = 8.52"))
    sc = load_scenario(p)
    with pytest.raises(WorldFileError, match=r"\[start\]: start 50.200000,8.520000 is outside the terrain"):
        sc.materialise()
