"""Missions benchmark: path → waypoints, mission files, the plan command end to end.

Prints figures (never asserted). Needs ../shared/data for the full-tile case.

    .venv/bin/python benchmarks/bench_missions.py
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data"


def _best(fn, n=3):
    times = []
    out = None
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def bench_waypoints() -> None:
    from gdgaco_mav.config import load_vehicle
    from gdgaco_mav.geo import load_terrain
    from gdgaco_mav.plan import build_problem, plan
    from gdgaco_mav.plan.waypoints import path_to_waypoints

    tile = SHARED / "srtm3" / "N50E008.hgt"
    if not tile.exists():
        print("path->waypoints: skipped (no ../shared/data)")
        return
    cases = [("ugv", "N50E008 full tile", tile, (50.05, 8.05), (50.90, 8.90)),
             ("copter", "N44W072 window", SHARED / "srtm3" / "N44W072.hgt", (44.22, -71.40), (44.30, -71.25))]
    print("| case | vehicle | path cells | waypoints | path→waypoints (best of 3) | length route/path | energy route/path |")
    print("|---|---|---|---|---|---|---|")
    for veh, label, path, start, goal in cases:
        prof = load_vehicle(veh)
        if label.endswith("tile"):
            terrain = load_terrain(path)
        else:
            terrain = load_terrain(path, start_goal=(start, goal), margin_m=2000.0)
        sx, sy, _ = terrain.frame.to_local(*start, 0.0)
        gx, gy, _ = terrain.frame.to_local(*goal, 0.0)
        problem = build_problem(terrain, prof, (float(sx), float(sy)), (float(gx), float(gy)))
        res = plan(problem, planner="astar")
        if not res.ok:
            print(f"| {label} | {veh} | no path ({res.reason}) | | | | |")
            continue
        t, route = _best(lambda: path_to_waypoints(res.xyz_m, terrain=terrain, profile=prof,
                                                   start_xy=(float(sx), float(sy)), goal_xy=(float(gx), float(gy))))
        print(f"| {label} {terrain.shape[0]}×{terrain.shape[1]} | {veh} | {res.cells.shape[0]} | {route.n_waypoints} | "
              f"{t * 1000:.0f} ms | {route.length_m / res.length_m:.3f} | {route.energy_j / res.energy_j:.3f} |")


def bench_files() -> None:
    from gdgaco_mav.config import load_vehicle
    from gdgaco_mav.mission import build_mission, read_mission, write_mission

    rng = np.random.default_rng(0)
    n = 1000
    lat = 50.0 + np.cumsum(rng.normal(0, 1e-4, n))
    lon = 8.0 + np.cumsum(rng.normal(0, 1e-4, n))
    alt = 40.0 + rng.uniform(0, 50, n)
    mission = build_mission(list(zip(lat, lon, alt)), profile=load_vehicle("copter"), home_alt_amsl_m=120.0)
    print(f"\n{len(mission.items)} items:")
    print("| format | write (best of 5) | read (best of 5) | size |")
    print("|---|---|---|---|")
    with tempfile.TemporaryDirectory() as d:
        for ext in (".plan", ".waypoints"):
            p = Path(d) / f"m{ext}"
            tw, _ = _best(lambda: write_mission(p, mission), 5)
            tr, back = _best(lambda: read_mission(p, hover_speed_m_s=mission.hover_speed_m_s), 5)
            assert back == mission
            print(f"| {ext} | {tw * 1000:.1f} ms | {tr * 1000:.1f} ms | {p.stat().st_size / 1024:.0f} KiB |")


def bench_command() -> None:
    dem = REPO / "gdgaco_mav" / "data" / "taunus_srtm3_N50E008_crop.tif"
    exe = REPO / ".venv" / "bin" / "gdgaco-mav"
    print("\nplan command end to end (fresh process, shipped 240×240 terrain):")
    print("| vehicle | planner | extras | wall time |")
    print("|---|---|---|---|")
    with tempfile.TemporaryDirectory() as d:
        for veh, planner, extra in [("ugv", "astar", []), ("ugv", "gdgaco", []), ("copter", "gdgaco", []),
                                    ("copter", "gdgaco", ["--report", f"{d}/r.json", "--plot", f"{d}/p.png"])]:
            start, goal = ("50.20,8.47", "50.15,8.60") if veh == "copter" else ("50.10,8.50", "50.06,8.60")
            cmd = [str(exe), "plan", "--dem", str(dem), "--start", start, "--goal", goal,
                   "--vehicle", veh, "--planner", planner, "--out", f"{d}/m.plan", "--quiet", *extra]
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True)
            print(f"| {veh} | {planner} | {' '.join(x for x in extra if x.startswith('--')) or '-'} | "
                  f"{time.perf_counter() - t0:.2f} s |")


if __name__ == "__main__":
    bench_waypoints()
    bench_files()
    bench_command()
    sys.exit(0)
