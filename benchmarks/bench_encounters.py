"""Encounter suite: seeded random encounters on real terrain windows, flown through the daemon's policy.

Each encounter (see ``gdgaco_mav/sim/encounters.py``) places moving obstacles so that they meet
the vehicle's first route (crossing, head-on, overtaking, several along the route, several at once), then flies it three
ways: the closed loop (sensing + re-planning), the same first plan open loop (no re-planning:
its collisions show the suite is hard), and an all-seeing oracle (every obstacle known at t = 0)
whose collision-free run witnesses that a collision-free route exists. Target (issue 5): no
closed-loop collision wherever a collision-free route exists.

Terrain: windows of the SRTM3 tiles in ../shared/data (N50E008, N50E009, N52E021, S33E018 for
both vehicles; N27E086 — Everest — for the copter only), else of the crop shipped in
gdgaco_mav/data. Copter windows 40×40 cells (~3.7 km), UGV windows 24×24 (~2.2 km).

Run: ``.venv/bin/python benchmarks/bench_encounters.py [N] [--planner gdgaco|astar]`` (N = 200).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from gdgaco_mav.config import ThreatParams, load_vehicle
from gdgaco_mav.geo import load_terrain
from gdgaco_mav.experiments.flight import run_encounter
from gdgaco_mav.sim.encounters import KINDS, make_encounter, random_window

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data" / "srtm3"


def _terrains():
    tiles = ["N50E008", "N50E009", "N52E021", "S33E018", "N27E086"]
    found = {t: SHARED / f"{t}.hgt" for t in tiles if (SHARED / f"{t}.hgt").exists()}
    if not found:
        return {"taunus-crop": load_terrain(ROOT / "gdgaco_mav" / "data" / "taunus_srtm3_N50E008_crop.tif")}
    return {name: load_terrain(path) for name, path in found.items()}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("n", nargs="?", type=int, default=200)
    ap.add_argument("--planner", default="gdgaco", choices=("gdgaco", "astar"))
    ap.add_argument("--sensing", default="truth", choices=("truth", "adsb"),
                    help="closed loop senses true states or ADS-B reports through the traffic table")
    ap.add_argument("--ugv-cid", type=float, default=None,
                    help="C_Id threshold of UGV encounters (default: the profile's [avoidance])")
    ap.add_argument("--cid-mode", default="closing", choices=("closing", "paper"), help="V_Ob of eq. 12")
    ap.add_argument("--warn-time", type=float, default=None, help="time-to-CPA horizon (default: the profile's)")
    ap.add_argument("--no-oracle", action="store_true", help="skip the all-seeing run (faster)")
    args = ap.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    terrains = _terrains()
    names = sorted(terrains)
    profiles = {"copter": load_vehicle("copter"), "ugv": load_vehicle("ugv")}
    rows = []
    t_all = time.perf_counter()
    skipped = 0
    i = 0
    while len(rows) < args.n and i < 3 * args.n:
        rng = np.random.default_rng(10_000 + i)
        veh = "copter" if i % 2 == 0 else "ugv"
        kind = KINDS[(i // 2) % len(KINDS)]
        tname = names[(i // 8) % len(names)]
        if veh == "ugv" and tname == "N27E086":
            tname = names[0] if names[0] != "N27E086" else names[-1]
        win = random_window(terrains[tname], rng, 40 if veh == "copter" else 24)
        threat = ThreatParams(sensing_range_m=2000.0 if veh == "copter" else 400.0, cid_mode=args.cid_mode,
                              cid_threshold=args.ugv_cid if veh == "ugv" else None, warn_time_s=args.warn_time)
        world = make_encounter(win, profiles[veh], rng, kind=kind, index=i, tick_s=1.0 if veh == "copter" else 2.0,
                               threat=threat)
        i += 1
        if world is None:
            skipped += 1
            continue
        rows.append(run_encounter(world, index=i - 1, kind=kind, terrain_name=tname, planner=args.planner, seed=i,
                                  sensing=args.sensing, oracle=not args.no_oracle))
        if len(rows) % 20 == 0:
            print(f"  {len(rows)} encounters, {time.perf_counter() - t_all:.0f} s", file=sys.stderr, flush=True)
    wall = time.perf_counter() - t_all

    print(f"encounter suite: {len(rows)} encounters (+{skipped} windows without a first plan skipped), "
          f"planner {args.planner}, sensing {args.sensing}, commit {commit}, {wall:.0f} s wall")
    print(f"terrain windows from: {', '.join(names)}; cid_mode {args.cid_mode}, UGV C_Id threshold "
          f"{args.ugv_cid if args.ugv_cid is not None else profiles['ugv'].avoidance.cid_threshold:g}, copter "
          f"{profiles['copter'].avoidance.cid_threshold:g}; warn time "
          f"{args.warn_time if args.warn_time is not None else 'profile'}; through the daemon's policy")
    groups = defaultdict(list)
    for r in rows:
        groups[(r.vehicle, r.kind)].append(r)
    groups[("all", "all")] = rows
    hdr = (f"{'vehicle':<7} {'kind':<10} {'n':>4} {'free':>4} | {'closed: coll':>12} {'enc':>4} {'goal':>4} "
           f"{'min_sep_m':>9} | {'open: coll':>10} {'enc':>4} {'min_sep_m':>9} | {'replans':>7} {'replan_ms p50':>13} "
           f"{'p90':>6} {'actions':>7}")
    print(hdr)
    for key in sorted(groups, key=lambda k: (k[0] == "all", k)):
        g = groups[key]
        free = [r for r in g if r.free_route_exists]
        times = [t for r in g for t in r.closed.replan_time_s]
        p50 = 1000 * statistics.median(times) if times else float("nan")
        p90 = 1000 * float(np.percentile(times, 90)) if times else float("nan")
        print(f"{key[0]:<7} {key[1]:<10} {len(g):>4} {len(free):>4} | "
              f"{sum(r.closed.collisions for r in free):>12} {sum(r.closed.collisions > 0 for r in free):>4} "
              f"{sum(r.closed.reached_goal for r in g):>4} {min(r.closed.min_separation_m for r in g):>9.2f} | "
              f"{sum(r.open.collisions for r in g):>10} {sum(r.open.collisions > 0 for r in g):>4} "
              f"{min(r.open.min_separation_m for r in g):>9.2f} | {sum(r.closed.replans for r in g):>7} "
              f"{p50:>13.1f} {p90:>6.1f} {sum(r.closed.safe_actions for r in g):>7}")
    unsolved = [r for r in rows if not r.free_route_exists]
    print(f"collision-free route witnessed in {len(rows) - len(unsolved)}/{len(rows)} encounters; "
          f"closed-loop collisions there: {sum(r.closed.collisions for r in rows if r.free_route_exists)}; "
          f"in the rest: {sum(r.closed.collisions for r in unsolved)}")
    bad = [r for r in rows if r.free_route_exists and r.closed.collisions]
    for r in bad[:10]:
        print(f"  collision: #{r.index} {r.vehicle} {r.kind} on {r.terrain}: min sep {r.closed.min_separation_m:.2f} m, "
              f"replans {r.closed.replans}/{r.closed.replans + r.closed.failed_replans}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
