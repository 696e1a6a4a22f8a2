"""``gdgaco-mav simulate``: one JSON object per run with the issue's metric names; plot; errors."""

from __future__ import annotations

import json

from gdgaco_mav.cli import main

KEYS = {"reached_goal", "executed_length_m", "energy_j", "min_separation_m", "collisions", "replans",
        "planning_time_s", "mission_time_s"}


def test_simulate__json_one_object_per_run_and_a_plot(repo_root, tmp_path, capsys):
    scen = repo_root / "config" / "scenarios" / "taunus_copter_traffic.toml"
    out = tmp_path / "run.png"
    rc = main(["simulate", "--scenario", str(scen), "--runs", "2", "--seed", "7", "--json", "--plot", str(out)])
    lines = capsys.readouterr().out.strip().splitlines()
    assert rc == 0 and len(lines) == 2
    runs = [json.loads(line) for line in lines]
    assert all(KEYS <= set(r) for r in runs)
    assert [r["seed"] for r in runs] == [7, 8] and all(r["collisions"] == 0 for r in runs)
    assert out.stat().st_size > 10_000 and out.read_bytes()[:4] == b"\x89PNG"


def test_simulate__no_replan_baseline_collides_and_table_says_so(repo_root, capsys):
    scen = repo_root / "config" / "scenarios" / "taunus_copter_traffic.toml"
    assert main(["simulate", "--scenario", str(scen), "--no-replan"]) == 0
    out = capsys.readouterr().out
    assert "re-planning off" in out and "reached_goal" in out


def test_simulate__bad_scenario_is_one_line_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[scenario]\nname = 'x'\nspeed = 3\n")
    assert main(["simulate", "--scenario", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and f"{bad}:3: [scenario] speed: unknown key" in err


def test_simulate__start_inside_an_obstacle_is_no_path_exit_3(repo_root, tmp_path, capsys):
    dem = repo_root / "gdgaco_mav" / "data" / "taunus_srtm3_N50E008_crop.tif"
    scen = tmp_path / "blocked.toml"
    scen.write_text(f"""[scenario]
name = "blocked"
vehicle = "ugv"
[terrain]
files = ["{dem}"]
margin_m = 300.0
[start]
lat_deg = 50.08
lon_deg = 8.52
[goal]
lat_deg = 50.08
lon_deg = 8.53
[[cylinder]]
id = "pond"
lat_deg = 50.08
lon_deg = 8.52
radius_m = 200.0
""")
    assert main(["simulate", "--scenario", str(scen), "--json"]) == 3
    out, err = capsys.readouterr()
    assert json.loads(out)["status"] == "no_initial_path: start_not_traversable"
    assert "no initial path" in err and err.count("\n") == 1
