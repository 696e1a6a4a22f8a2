"""Warm-started re-plan on a 200×200 real terrain window (target: ≤ 50 ms median, issue 5).

What the closed loop does on a threat: the same graph and goal from a new start
(``Problem.with_start``) with the sensed moving obstacles, GDGACO warm-started from the previous
result's pheromone. The benchmark walks the vehicle along its route and re-plans every few
nodes around a crossing obstacle placed ahead of it; it times ``plan()`` (its own
``plan_time_s``) warm and cold (no pheromone) on the same problems, and reports the one-off
graph build and JIT compile apart.

Terrain: a 200×200 window of SRTM3 N50E008 (../shared/data) at 92.7 m, else the shipped crop
resampled so that a 200×200 window fits. Vehicles: UGV (8-connected) and copter (5 layers,
26-connected). Planner parameters: the defaults of config/default.toml and a "fast" setting
(10 ants, 30 iterations, stall 8) as the example scenarios use, and a "replan" setting (10 ants,
20 iterations, stall 4: the ``[replan] ants/iterations/stall_iterations`` a warm start allows).
The first plan of every case uses the same parameters as its re-plans.

Run: ``.venv/bin/python benchmarks/bench_replan.py``.
"""

from __future__ import annotations

import dataclasses
import math
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from gdgaco_mav.config import PlannerParams, load_config, load_vehicle
from gdgaco_mav.geo import load_terrain
from gdgaco_mav.plan import build_problem, plan
from gdgaco_mav.world.obstacles import MovingObstacle

ROOT = Path(__file__).resolve().parents[1]
TILE = ROOT.parent / "shared" / "data" / "srtm3" / "N50E008.hgt"
N_REPLANS = 20


def _window():
    if TILE.exists():
        t = load_terrain(TILE)
        name = "SRTM3 N50E008"
    else:
        t = load_terrain(ROOT / "gdgaco_mav" / "data" / "taunus_srtm3_N50E008_crop.tif", resolution_m=65.0)
        name = "shipped crop at 65 m"
    ny, nx = t.shape
    r0, c0 = max(0, (ny - 200) // 2), max(0, (nx - 200) // 2)
    return t.window(r0, r0 + 200, c0, c0 + 200), name


def _case(terrain, vehicle: str, params: PlannerParams, label: str) -> dict:
    prof = load_vehicle(vehicle)
    x0, y0, x1, y1 = terrain.bounds_local
    m = 0.05 * (x1 - x0)
    start, goal = (x0 + m, y0 + m), (x1 - m, y1 - m)
    t = time.perf_counter()
    pb = build_problem(terrain, prof, start, goal, params=params)
    build_s = time.perf_counter() - t
    t = time.perf_counter()
    first = plan(pb, planner="gdgaco", params=params, seed=0)
    first_s = time.perf_counter() - t
    if not first.ok:
        return dict(label=label, vehicle=vehicle, error=f"first plan failed: {first.reason}")
    warm_ms, cold_ms, ok_warm, ok_cold = [], [], 0, 0
    prev = first
    route, times = np.asarray(first.xyz_m), np.asarray(first.times_s)
    speed = prof.vehicle.cruise_speed_m_s
    step = max(1, len(route) // (N_REPLANS + 2))
    for k in range(1, N_REPLANS + 1):
        j = min(k * step, len(route) - 3)
        here, t_here = route[j], float(times[j])
        # a crossing obstacle that would meet the route ~8 nodes ahead
        a = min(j + 8, len(route) - 1)
        d = route[min(a + 1, len(route) - 1)] - route[a - 1]
        course = math.atan2(d[0], d[1]) + math.pi / 2
        v = (4.0 if prof.is_air else 1.0)
        t_meet = float(times[a])
        ob = MovingObstacle(id=f"x{k}", x_m=float(route[a, 0] - v * math.sin(course) * (t_meet - t_here)),
                            y_m=float(route[a, 1] - v * math.cos(course) * (t_meet - t_here)), z_m=float(route[a, 2]),
                            vx_m_s=v * math.sin(course), vy_m_s=v * math.cos(course), radius_m=10.0 if prof.is_air else 2.0,
                            t0_s=t_here, height_m=None if prof.is_air else math.inf)
        sub = pb.with_start((float(here[0]), float(here[1])), start_time_s=t_here, moving_obstacles=[ob])
        w = plan(sub, planner="gdgaco", params=params, seed=k, warm_start=prev)
        c = plan(sub, planner="gdgaco", params=params, seed=k)
        warm_ms.append(1000 * w.plan_time_s)
        cold_ms.append(1000 * c.plan_time_s)
        ok_warm += w.ok
        ok_cold += c.ok
        if w.ok:
            prev = w
    return dict(label=label, vehicle=vehicle, nodes=pb.n_nodes, build_s=build_s, first_s=first_s,
                warm_p50=statistics.median(warm_ms), warm_p90=float(np.percentile(warm_ms, 90)),
                cold_p50=statistics.median(cold_ms), ok_warm=ok_warm, ok_cold=ok_cold, speed=speed)


def main() -> int:
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    terrain, name = _window()
    default = load_config().planner
    fast = dataclasses.replace(default, ants=10, iterations=30, stall_iterations=8)
    replan = dataclasses.replace(default, ants=10, iterations=20, stall_iterations=4)
    print(f"warm-started re-plan, 200x200 window of {name} ({terrain.shape[0]}x{terrain.shape[1]} @ "
          f"{terrain.resolution_m:.1f} m), {N_REPLANS} re-plans per case, commit {commit}")
    print(f"{'params':<8} {'vehicle':<7} {'nodes':>7} {'build_s':>7} {'first_s*':>8} | {'warm p50 ms':>11} "
          f"{'p90':>6} {'ok':>3} | {'cold p50 ms':>11} {'ok':>3}")
    for vehicle in ("ugv", "copter"):
        for label, params in (("default", default), ("fast", fast), ("replan", replan)):
            r = _case(terrain, vehicle, params, label)
            if "error" in r:
                print(f"{label:<8} {vehicle:<7} {r['error']}")
                continue
            print(f"{label:<8} {vehicle:<7} {r['nodes']:>7} {r['build_s']:>7.2f} {r['first_s']:>8.2f} | "
                  f"{r['warm_p50']:>11.1f} {r['warm_p90']:>6.1f} {r['ok_warm']:>3} | {r['cold_p50']:>11.1f} "
                  f"{r['ok_cold']:>3}")
    print("* first plan of each case; the very first includes numba JIT compile/cache load")
    return 0


if __name__ == "__main__":
    sys.exit(main())
