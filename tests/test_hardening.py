"""Every case of issue #13 as a user types it: one clear line, the documented exit code, no file
half-written (the link cases against hostile peers are in sitl_tests/test_hostile_peers.py)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from gdgaco_mav.cli import main
from gdgaco_mav.errors import ConfigError, MissionFileError, WorldFileError, user_message
from gdgaco_mav.mission.files import read_mission

REPO = Path(__file__).resolve().parents[1]
DEM = REPO / "gdgaco_mav" / "data" / "taunus_srtm3_N50E008_crop.tif"
PLAN = REPO / "missions" / "copter_white_mountains.plan"
WPL = REPO / "missions" / "ugv_spessart.waypoints"
ROUTE = ["--dem", str(DEM), "--start", "50.10,8.50", "--goal", "50.06,8.60"]


def _line(capsys, command: str) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith(f"gdgaco-mav {command}: ")]
    assert len(lines) == 1, err
    return lines[0]


# --- the one place: exit codes -----------------------------------------------------------------
def test_user_message__one_line_and_the_documented_code_for_every_kind_of_exception():
    assert user_message(MissionFileError("a.plan: line 3:\n  bad"), "upload") == (
        "gdgaco-mav upload: error: a.plan: line 3: bad", 2)
    assert user_message(KeyboardInterrupt(), "plan") == ("gdgaco-mav plan: interrupted", 130)
    assert user_message(BrokenPipeError(), "plan") == ("", 141)
    line, code = user_message(ZeroDivisionError("float division by zero"), "plan")
    assert code == 1 and line.startswith("gdgaco-mav plan: internal error: ZeroDivisionError") and "\n" not in line


# --- --connect ----------------------------------------------------------------------------------
@pytest.mark.parametrize("url, code, says", [
    ("tcp:127.0.0.1:99999", 2, "port must be a number in 1..65535"),
    ("", 2, "empty"),
    ("/dev/nonexistent", 4, "no such serial device"),
    ("bogus:1:2", 2, "unknown scheme"),
])
def test_connect__bad_urls_are_one_line(url, code, says, tmp_path, capsys):
    assert main(["download", "--connect", url, "--out", str(tmp_path / "x.plan"), "--timeout", "1"]) == code
    assert says in _line(capsys, "download")


# --- output names and partial output ---------------------------------------------------------------
def test_long_output_names_fail_before_any_work(tmp_path, capsys):
    long = str(tmp_path / ("a" * 300 + ".plan"))
    assert main(["download", "--connect", "tcp:127.0.0.1:9", "--out", long]) == 2
    assert "file name too long" in _line(capsys, "download")
    assert main(["plan", *ROUTE, "--out", str(tmp_path / "r.plan"), "--report", long[:-5] + ".json", "-q"]) == 2
    assert "file name too long" in _line(capsys, "plan")


@pytest.mark.slow
def test_plan__a_failing_report_leaves_no_mission(tmp_path, capsys):
    out = tmp_path / "r.plan"
    assert main(["plan", *ROUTE, "--out", str(out), "--report", "/proc/r.json", "-q"]) == 2
    assert "--report /proc/r.json: cannot write" in _line(capsys, "plan")
    assert not out.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_plan__plot_of_a_route_with_warnings(tmp_path, monkeypatch, capsys):
    import gdgaco_mav.plan.waypoints as wp

    real = wp.path_to_waypoints

    def with_a_warning(*a, **kw):
        return dataclasses.replace(real(*a, **kw), problems=("segment 1: a warning to log",))

    monkeypatch.setattr(wp, "path_to_waypoints", with_a_warning)
    code = main(["plan", *ROUTE, "--out", str(tmp_path / "r.plan"), "--plot", str(tmp_path / "r.png"), "-q"])
    assert code == 0, capsys.readouterr().err  # was: AttributeError 'str' object has no attribute 'traversable'
    assert (tmp_path / "r.png").stat().st_size > 1000 and (tmp_path / "r.plan").exists()


# --- mission files ---------------------------------------------------------------------------------
def _plan_with(tmp_path, change) -> Path:
    doc = json.loads(PLAN.read_text())
    change(doc)
    p = tmp_path / "m.plan"
    p.write_text(json.dumps(doc))
    return p


def _wpl_with(tmp_path, col: int, value: str) -> Path:
    lines = WPL.read_text().splitlines()
    cols = lines[2].split("\t")
    cols[col] = value
    lines[2] = "\t".join(cols)
    p = tmp_path / "m.waypoints"
    p.write_text("\n".join(lines) + "\n")
    return p


@pytest.mark.parametrize("case, says", [
    ("null_lat", "expected a number, got NaN/null"),
    ("lat_10e400", "number too large"),
    ("cruise_nan", "field 'cruiseSpeed': expected a number"),
    ("deep", "nested too deeply"),
])
def test_plan_files__bad_values_are_refused_naming_the_file(case, says, tmp_path, capsys):
    def items(d):
        return d["mission"]["items"]

    if case == "deep":
        p = tmp_path / "m.plan"
        p.write_text("[" * 100_000 + "]" * 100_000)
    else:
        change = {"null_lat": lambda d: items(d)[1]["params"].__setitem__(4, None),
                  "lat_10e400": lambda d: items(d)[1]["params"].__setitem__(4, "BIG"),
                  "cruise_nan": lambda d: d["mission"].__setitem__("cruiseSpeed", "NaN")}[case]
        p = _plan_with(tmp_path, change)
        if case == "lat_10e400":
            p.write_text(p.read_text().replace('"BIG"', "1" + "0" * 400))
    with pytest.raises(MissionFileError, match=says):
        read_mission(p)
    assert main(["upload", "--connect", "tcp:127.0.0.1:9", str(p)]) == 2  # before any connection
    assert str(p) in _line(capsys, "upload")


@pytest.mark.parametrize("col, value", [(8, "NaN"), (8, "5_0.15"), (9, "nan"), (4, "inf"), (10, "1e39")])
def test_wpl_files__nan_underscores_and_overflow_are_refused(col, value, tmp_path):
    with pytest.raises(MissionFileError, match="line 3"):
        read_mission(_wpl_with(tmp_path, col, value))


def test_upload__validation_errors_name_the_file(tmp_path, capsys):
    p = _plan_with(tmp_path, lambda d: d["mission"]["items"][1].__setitem__("frame", 99))
    assert main(["upload", "--connect", "tcp:127.0.0.1:9", str(p)]) == 2
    assert f"{p}: mission item 2: unknown frame 99" in _line(capsys, "upload")


# --- obstacle files, scenario, config ----------------------------------------------------------------
@pytest.mark.parametrize("text, says", [
    ("x = " + "[" * 3000 + "]" * 3000, "nested too deeply"),
    ('[[polygon]]\nid="bow"\nvertices=[[50.10,8.50],[50.12,8.52],[50.10,8.52],[50.12,8.50]]', "crosses itself"),
    ('[[cylinder]]\nid=""\nlat_deg=50.1\nlon_deg=8.5\nradius_m=10', "id: expected a name"),
    ('[[moving]]\nid="m"\nlat_deg=50.1\nlon_deg=8.5\nvx_m_s=1e12\nvy_m_s=0\nradius_m=10', "vx_m_s: must be <= 350"),
    ('[[moving]]\nid="m"\nlat_deg=50.1\nlon_deg=8.5\nvx_m_s=1\nvy_m_s=0\nradius_m=10\nstart_time_s=-1e300',
     "start_time_s: must be >= -86400"),
])
def test_obstacle_files__impossible_obstacles_are_refused(text, says, tmp_path):
    from gdgaco_mav.world.obstacle_file import parse_obstacles

    p = tmp_path / "o.toml"
    p.write_text(text + "\n")
    with pytest.raises(WorldFileError, match=says) as err:
        parse_obstacles(p)
    assert str(p) in str(err.value) and "\n" not in str(err.value)


def test_plan__an_obstacle_far_off_the_dem_is_refused(tmp_path, capsys):
    p = tmp_path / "far.toml"
    p.write_text('[[cylinder]]\nid="far"\nlat_deg=-33\nlon_deg=150\nradius_m=10\n')
    assert main(["plan", *ROUTE, "--obstacles", str(p), "--out", str(tmp_path / "r.plan"), "-q"]) == 2
    assert "outside the terrain" in _line(capsys, "plan")


def test_config__sizes_are_limited_up_front(tmp_path):
    from gdgaco_mav.config import load_config

    p = tmp_path / "c.toml"
    p.write_text("[planner]\nants = 100000000\n")
    with pytest.raises(ConfigError, match="ants: must be in 1..10000"):
        load_config(p)


@pytest.mark.parametrize("tick", ["1e-9", "0.001"])
def test_scenario__a_tick_that_would_hang_is_refused(tick, tmp_path):
    from gdgaco_mav.sim.scenario import load_scenario

    src = REPO / "config" / "scenarios" / "taunus_ugv_crossing.toml"
    text = src.read_text().replace('"../../', f'"{REPO}/')
    lines = [f"tick_s = {tick}" if ln.startswith("tick_s") else ln for ln in text.splitlines()]
    p = tmp_path / "s.toml"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(WorldFileError, match="tick_s: must be >= 0.05"):
        load_scenario(p)


# --- messages ----------------------------------------------------------------------------------
def test_plan__a_tiny_resolution_says_so_in_a_short_line(tmp_path, capsys):
    assert main(["plan", *ROUTE, "--resolution", "1e-300", "--out", str(tmp_path / "r.plan"), "-q"]) == 2
    line = _line(capsys, "plan")
    assert "too many cells" in line and len(line) < 200


@pytest.mark.parametrize("extra", [["--margin", "0.5"], ["--resolution", "5000"]])
def test_plan__start_and_goal_stay_inside_the_grid_for_any_margin(extra, tmp_path, capsys):
    code = main(["plan", *ROUTE, *extra, "--out", str(tmp_path / "r.plan"), "-q"])
    assert code in (0, 3), capsys.readouterr().err  # never "the start is outside the terrain"
    assert "outside the terrain" not in capsys.readouterr().err


def test_plan__a_corrupt_tiff_is_one_line_without_gdal_noise(tmp_path, capsys):
    bad = tmp_path / "corrupt.tif"
    bad.write_bytes(DEM.read_bytes()[:3000])
    assert main(["plan", "--dem", str(bad), "--start", "50.10,8.50", "--goal", "50.06,8.60",
                 "--out", str(tmp_path / "r.plan"), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("gdgaco-mav plan: error: ") and str(bad) in err[0]


def test_start_equal_to_goal__exit_2_for_plan_and_simulate(tmp_path, capsys):
    assert main(["plan", "--dem", str(DEM), "--start", "50.08,8.52", "--goal", "50.08,8.52",
                 "--out", str(tmp_path / "r.plan"), "-q"]) == 2
    assert "start_equals_goal" in _line(capsys, "plan")
    src = REPO / "config" / "scenarios" / "taunus_ugv_crossing.toml"
    text = src.read_text().replace('"../../', f'"{REPO}/')
    goal = text[text.index("[goal]"):].split("\n\n")[0]
    start = text[text.index("[start]"):].split("\n\n")[0]
    p = tmp_path / "same.toml"
    p.write_text(text.replace(goal, start.replace("[start]", "[goal]")))
    assert main(["simulate", "--scenario", str(p)]) == 2
    assert "start_equals_goal" in _line(capsys, "simulate")
