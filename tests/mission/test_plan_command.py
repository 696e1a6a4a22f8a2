"""Specs of ``gdgaco-mav plan`` (issue 4), run through the real CLI on real terrain."""

from __future__ import annotations

import json

import pytest

from gdgaco_mav.cli import main
from gdgaco_mav.mission import read_mission
from gdgaco_mav.mission.items import MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_WAYPOINT

REPORT_KEYS = {"planner", "seed", "vehicle", "autopilot", "status", "length_m", "energy_j", "turns",
               "min_clearance_m", "plan_time_s", "n_waypoints", "alt_frame", "waypoints"}


@pytest.fixture(scope="module")
def dem(sample_dir):
    return str(sample_dir / "taunus_srtm3_N50E008_crop.tif")


def _plan(*args):
    return main(["plan", *map(str, args)])


def test_ugv_waypoints_file_and_report(tmp_path, dem, capsys):
    out, rep = tmp_path / "ugv.waypoints", tmp_path / "ugv.json"
    rc = _plan("--dem", dem, "--start", "50.10,8.50", "--goal", "50.06,8.60", "--planner", "astar",
               "--out", out, "--report", rep)
    assert rc == 0
    assert "wrote" in capsys.readouterr().out
    report = json.loads(rep.read_text())
    assert REPORT_KEYS <= report.keys()
    assert (report["planner"], report["vehicle"], report["autopilot"], report["status"]) == ("astar", "ugv", "ardupilot", "exact")
    mission = read_mission(out)
    wps = [it for it in mission.route_items if it.command == MAV_CMD_NAV_WAYPOINT]
    assert report["n_waypoints"] == len(wps) + 1  # the start is where the vehicle already is
    assert [round(w.lat_deg, 7) for w in wps] == [w[0] for w in report["waypoints"][1:]]
    assert (mission.home_lat_deg, mission.home_lon_deg) == (50.10, 8.50)
    assert report["length_m"] > 0 and report["energy_j"] > 0
    assert report["length_m"] <= report["path"]["length_m"] + 1e-6  # shortcuts never lengthen


def test_copter_plan_file_report_and_picture(tmp_path, dem):
    out, rep, png = tmp_path / "c.plan", tmp_path / "c.json", tmp_path / "c.png"
    rc = _plan("--dem", dem, "--start", "50.20,8.47", "--goal", "50.15,8.60", "--vehicle", "copter",
               "--planner", "astar", "--autopilot", "ardupilot", "--alt-frame", "terrain", "--out", out,
               "--report", rep, "--plot", png, "--quiet")
    assert rc == 0
    doc = json.loads(out.read_text())
    assert doc["mission"]["firmwareType"] == 3 and doc["mission"]["vehicleType"] == 2
    mission = read_mission(out)
    assert mission.items[1].command == MAV_CMD_NAV_TAKEOFF and mission.items[1].frame == 10
    report = json.loads(rep.read_text())
    assert report["min_agl_m"] >= 20.0 - 1e-6
    assert report["route_valid"] is True
    assert report["alt_frame"] == "terrain"
    assert all(w[2] >= 40.0 - 0.01 for w in report["waypoints"])  # cruise height above terrain
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


def test_px4_copter_plan_has_no_home_item(tmp_path, dem):
    out = tmp_path / "px4.plan"
    assert _plan("--dem", dem, "--start", "50.20,8.47", "--goal", "50.15,8.60", "--vehicle", "copter",
                 "--planner", "astar", "--autopilot", "px4", "--alt-frame", "amsl", "--out", out, "--quiet") == 0
    mission = read_mission(out)
    assert mission.autopilot == "px4" and mission.items[0].command == MAV_CMD_NAV_TAKEOFF
    assert mission.items[0].frame == 0 and mission.items[0].z > 400.0  # AMSL over the Taunus


def test_unreachable_goal_exits_3_and_writes_nothing(tmp_path, dem, capsys):
    obstacles = tmp_path / "walls.toml"
    obstacles.write_text('[[cylinder]]\nid = "ring"\nlat_deg = 50.06\nlon_deg = 8.60\nradius_m = 400.0\n')
    out = tmp_path / "x.waypoints"
    rc = _plan("--dem", dem, "--start", "50.10,8.50", "--goal", "50.06,8.60", "--planner", "astar",
               "--obstacles", obstacles, "--out", out, "--report", tmp_path / "r.json")
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 3
    assert len(err) == 1 and "no path" in err[0] and "goal_not_traversable" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["walls.toml"]


def test_goal_walled_in_exits_3_goal_unreachable(tmp_path, dem, capsys):
    # four thin no-go boxes around the goal: the goal cell itself is free but cannot be reached
    walls = tmp_path / "walls.toml"
    s, n, w, e, t = 50.05, 50.07, 8.585, 8.615, 0.004
    boxes = [(s, w, s + t, e), (n - t, w, n, e), (s, w, n, w + t * 1.6), (s, e - t * 1.6, n, e)]
    walls.write_text("".join(f"[[box]]\nsouth_deg = {a}\nwest_deg = {b}\nnorth_deg = {c}\neast_deg = {d}\n"
                             for a, b, c, d in boxes))
    rc = _plan("--dem", dem, "--start", "50.10,8.50", "--goal", "50.06,8.60", "--planner", "astar",
               "--obstacles", walls, "--out", tmp_path / "x.plan")
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 3 and len(err) == 1
    assert "no path" in err[0] and "goal_unreachable" in err[0]
    assert not (tmp_path / "x.plan").exists()


def test_obstacles_are_avoided(tmp_path, dem):
    obstacles = tmp_path / "ob.toml"
    obstacles.write_text('[[cylinder]]\nid = "mast"\nlat_deg = 50.08\nlon_deg = 8.55\nradius_m = 300.0\n'
                         '[[polygon]]\nid = "pond"\nvertices = [[50.095, 8.58], [50.095, 8.59], [50.09, 8.59]]\n'
                         '[[moving]]\nid = "tractor"\nlat_deg = 50.05\nlon_deg = 8.57\nheading_deg = 0.0\n'
                         'speed_m_s = 0.2\nradius_m = 20.0\n')
    rep, png = tmp_path / "r.json", tmp_path / "r.png"
    assert _plan("--dem", dem, "--start", "50.10,8.50", "--goal", "50.06,8.60", "--planner", "astar",
                 "--obstacles", obstacles, "--out", tmp_path / "o.plan", "--report", rep, "--plot", png,
                 "--quiet") == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    report = json.loads(rep.read_text())
    assert report["obstacles"] == 3
    assert report["min_clearance_m"] >= 2.5  # radius + clearance of the UGV
    assert report["n_waypoints"] >= 3


@pytest.mark.parametrize("args,match", [
    (["--start", "50.1;8.5"], "--start"),
    (["--start", "95,8.5"], "latitude must be"),
    (["--goal", "51.5,8.6"], "goal 51.5,8.6 is outside the tiles"),
    (["--out", "{tmp}/m.kml"], "unknown extension '.kml'"),
    (["--out", "{tmp}/missing/m.plan"], "does not exist"),
    (["--vehicle", "tank"], "unknown vehicle"),
    (["--autopilot", "px4", "--alt-frame", "terrain"], "PX4 missions do not accept terrain-relative"),
])
def test_bad_input_is_one_line_and_non_zero(tmp_path, dem, capsys, args, match):
    base = {"--start": "50.10,8.50", "--goal": "50.06,8.60", "--out": f"{tmp_path}/m.plan"}
    extra = []
    for k, v in zip(args[::2], args[1::2]):
        if k in base:
            base[k] = v.format(tmp=tmp_path)
        else:
            extra += [k, v]
    argv = ["--dem", dem, "--planner", "astar", *[x for kv in base.items() for x in kv], *extra]
    with pytest.raises(SystemExit) if match in ("--start", "latitude must be") else _nothing():
        rc = _plan(*argv)
        assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0]
    assert not (tmp_path / "m.plan").exists() and not (tmp_path / "m.kml").exists()


def test_start_equal_to_goal_is_bad_input(tmp_path, dem, capsys):
    rc = _plan("--dem", dem, "--start", "50.10,8.50", "--goal", "50.10,8.50", "--planner", "astar",
               "--out", tmp_path / "m.plan")
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "start_equals_goal" in err[0]
    assert not (tmp_path / "m.plan").exists()


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_missing_dem_is_one_line(tmp_path, capsys):
    rc = _plan("--dem", tmp_path / "N50E008.hgt", "--start", "50.10,8.50", "--goal", "50.06,8.60",
               "--out", tmp_path / "m.plan")
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "N50E008.hgt" in err[0]
    assert not (tmp_path / "m.plan").exists()


def test_help_lists_the_options(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["plan", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for opt in ("--dem", "--start", "--goal", "--vehicle", "--planner", "--seed", "--config", "--autopilot",
                "--alt-frame", "--obstacles", "--out", "--report", "--plot", "--quiet"):
        assert opt in out


def test_bad_obstacle_file_names_line_and_key(tmp_path, dem, capsys):
    obstacles = tmp_path / "bad.toml"
    obstacles.write_text('[[cylinder]]\nid = "a"\nlat_deg = 50.08\nlon_deg = 8.55\nradius_m = "big"\n')
    rc = _plan("--dem", dem, "--start", "50.10,8.50", "--goal", "50.06,8.60", "--planner", "astar",
               "--obstacles", obstacles, "--out", tmp_path / "m.plan")
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert "bad.toml" in err[0] and "radius_m" in err[0]
    assert not (tmp_path / "m.plan").exists()


def test_negative_coordinates_work_as_typed(tmp_path, shared_data):
    tile = shared_data / "srtm3" / "S33E018.hgt"
    if not tile.exists():
        pytest.skip(f"{tile} not present")
    out, rep = tmp_path / "cape.waypoints", tmp_path / "cape.json"
    rc = main(["plan", "--dem", str(tile), "--start", "-32.40,18.60", "--goal", "-32.43,18.64",
               "--planner", "astar", "--margin", "1000", "--out", str(out), "--report", str(rep), "--quiet"])
    assert rc == 0
    report = json.loads(rep.read_text())
    assert report["start"] == [-32.40, 18.60]
    assert read_mission(out).home_lat_deg == -32.40
