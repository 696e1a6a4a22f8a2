"""``make demo``: the product's main job, end to end, in under a minute.

Starts the fake autopilot (a copter on the shipped Taunus terrain, one crossing ADS-B intruder:
``config/scenarios/taunus_copter_crossing.toml``) at ``--speedup`` times real time, then the
companion daemon as its own process (``gdgaco-mav companion ... --arm-and-start``), whose events
are shown live (one line each). At the end it draws the first planned route, every re-planned
route that was uploaded, the flown track and the intruder's track (both from the fake's truth
log, not from the daemon) over the hillshaded terrain, and says where the picture is and what
the truth log says (least separation from the intruder, least height above the fake's terrain).

    python -m sitl_tests.demo [--out out] [--speedup 30]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCENARIO = REPO / "config" / "scenarios" / "taunus_copter_crossing.toml"
DEM = REPO / "gdgaco_mav" / "data" / "taunus_srtm3_N50E008_crop.tif"
GOAL = "50.14,8.53"

#: the daemon's settings for the demo ([companion] and friends; see docs/service.md)
CONFIG = """
[planner]
ants = 10
iterations = 30
stall_iterations = 8

[threat]
sensing_range_m = 2000.0

[companion]
position_interval_s = 60.0   # daemon-clock seconds between progress lines
energy_min_samples = 20
"""


def _warm_up(out: Path) -> None:
    """Compile the planner's kernels before the clock runs (a fresh clone's first plan spends several
    seconds in numba; the cache on disk makes every later process start warm): the same route
    planned offline, which is also what ``make demo-offline`` does."""
    from gdgaco_mav.cli import main as cli

    t = time.monotonic()
    cli(["plan", "--dem", str(DEM), "--start", "50.12,8.50", "--goal", GOAL, "--vehicle", "copter",
         "--margin", "1000", "--resolution", "90", "--out", str(out / "demo_offline.plan"), "--quiet"])
    print(f"planner warm ({time.monotonic() - t:.1f} s; offline mission of the same route: "
          f"{out / 'demo_offline.plan'})", flush=True)


def sped_up_profile(out: Path, speedup: float, name: str = "copter") -> Path:
    """A shipped vehicle profile with the plan-age limit stretched by a simulator's speed-up: at 30x
    one 0.2 s tick of the daemon is already 6 simulated seconds, and a 0.3 s plan 9 s, older than the
    5 s a plan may be (every candidate is still re-checked from where the vehicle is before upload)."""
    import re

    from gdgaco_mav.config import load_vehicle

    text = Path(load_vehicle(name).source).read_text()
    age = max(5.0, 0.6 * speedup)
    text = re.sub(r"(?m)^max_plan_age_s\s*=.*$", f"max_plan_age_s = {age:g}", text)
    if f"max_plan_age_s = {age:g}" not in text:
        text = text.replace("[avoidance]", f"[avoidance]\nmax_plan_age_s = {age:g}", 1)
    path = out / f"{name}_x{speedup:g}.toml"
    path.write_text(text)
    return path


def _read_jsonl(path: Path) -> list[dict]:
    out = []
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                pass
    return out


def routes_from_events(events: list[dict]) -> tuple[list | None, list[list]]:
    """(first uploaded route, re-planned routes uploaded) as [lat, lon, alt] lists."""
    first, replans = None, []
    for e in events:
        if e.get("event") != "upload" or e.get("result") != "ok" or not e.get("route"):
            continue
        if first is None:
            first = e["route"]
        elif e.get("reason") in ("replan", "retry", "resume"):
            replans.append(e["route"])
    return first, replans


def draw(out_png: Path, events: list[dict], truth: list[dict], *, start: tuple[float, float]) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gdgaco_mav.commands.plotting import hillshade, save_figure_atomic
    from gdgaco_mav.geo.dem import load_terrain

    gl = tuple(float(v) for v in GOAL.split(","))
    terrain = load_terrain(DEM, start_goal=(start, gl), margin_m=1500.0)
    f = terrain.frame

    def xy(lat, lon):
        x, y, _ = f.to_local(lat, lon, 0.0)
        return x, y

    x0, y0, x1, y1 = terrain.bounds_local
    fig, ax = plt.subplots(figsize=(9, 8))
    ax.imshow(terrain.elevation_m, cmap="terrain", extent=(x0, x1, y0, y1), origin="upper", alpha=0.8)
    ax.imshow(hillshade(terrain.elevation_m, terrain.resolution_m), cmap="gray", extent=(x0, x1, y0, y1),
              origin="upper", alpha=0.35)
    first, replans = routes_from_events(events)
    if first:
        px, py = zip(*(xy(p[0], p[1]) for p in first))
        ax.plot(px, py, "--o", color="tab:blue", ms=3, lw=1.5, label="planned route (first upload)")
    for i, r in enumerate(replans):
        px, py = zip(*(xy(p[0], p[1]) for p in r))
        ax.plot(px, py, "-o", color="tab:orange", ms=5, lw=4.0, alpha=0.75, zorder=3,
                label="re-planned route (uploaded)" if i == 0 else None)
    flown = [(r["lat_deg"], r["lon_deg"]) for r in truth if r.get("armed")]
    if flown:
        fx, fy = zip(*(xy(a, b) for a, b in flown))
        ax.plot(fx, fy, "-", color="black", lw=1.2, zorder=4, label="flown track (fake's truth)")
    tracks: dict[str, list] = {}
    for r in truth:
        if not r.get("armed"):
            continue
        for s in r.get("separations", []):
            if "lat_deg" in s:
                tracks.setdefault(s["id"], []).append((s["lat_deg"], s["lon_deg"]))
    for oid, pts in tracks.items():
        ox, oy = zip(*(xy(a, b) for a, b in pts))
        ax.plot(ox, oy, "-", color="red", lw=1.5, label=f"intruder {oid} (truth)")
        ax.annotate("", xy=(ox[-1], oy[-1]), xytext=(ox[-2], oy[-2]),
                    arrowprops=dict(arrowstyle="->", color="red")) if len(ox) > 1 else None
    # closest approach, from the truth log
    best = None
    for r in truth:
        for s in r.get("separations", []):
            if best is None or s["separation_m"] < best[0]:
                best = (s["separation_m"], r, s)
    if best is not None and "lat_deg" in best[2]:
        sep, r, s = best
        vx, vy = xy(r["lat_deg"], r["lon_deg"])
        ox, oy = xy(s["lat_deg"], s["lon_deg"])
        ax.plot([vx, ox], [vy, oy], ":", color="purple", lw=1.5, label=f"closest approach {sep:.0f} m")
    sx, sy = xy(*start)
    gx, gy = xy(*gl)
    ax.plot(sx, sy, "^", color="green", ms=10, label="start")
    ax.plot(gx, gy, "*", color="gold", mec="black", ms=14, label="goal")
    pad = 600.0
    xs = [sx, gx] + ([p for p in fx] if flown else [])
    ys = [sy, gy] + ([p for p in fy] if flown else [])
    ax.set_xlim(min(xs) - pad, max(xs) + pad)
    ax.set_ylim(min(ys) - pad, max(ys) + pad)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title("gdgaco-mav companion: planned, re-planned and flown, with the crossing intruder")
    ax.legend(loc="lower right", fontsize=8)
    ax.set_aspect("equal")
    save_figure_atomic(fig, out_png)
    # least height above the fake's terrain en route (away from the take-off and the goal)
    def far(r) -> bool:
        x, y = xy(r["lat_deg"], r["lon_deg"])
        return math.hypot(x - sx, y - sy) > 300.0 and math.hypot(x - gx, y - gy) > 300.0

    en_route = [r for r in truth if r.get("armed") and not r.get("landed") and far(r)]
    return dict(min_separation_m=best[0] if best else None, replans=len(replans),
                min_agl_m=min((r["agl_m"] for r in en_route), default=None))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sitl_tests.demo", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out", help="output directory (default out)")
    ap.add_argument("--speedup", type=float, default=15.0, help="simulated seconds per wall second (default 15)")
    ap.add_argument("--max-time", type=float, default=50.0, help="wall seconds the daemon may take (default 50)")
    args = ap.parse_args(argv)
    import logging

    logging.basicConfig(level=logging.WARNING)
    from sitl_tests.mock_autopilot import MockAutopilot

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    truth_path, events_path = out / "demo_truth.jsonl", out / "demo_events.jsonl"
    for p in (truth_path, events_path):
        p.unlink(missing_ok=True)
    cfg = out / "demo_companion.toml"
    cfg.write_text(CONFIG)
    vehicle = sped_up_profile(out, args.speedup)
    t0 = time.monotonic()
    _warm_up(out)
    ap_ = MockAutopilot.from_scenario(SCENARIO, listen="tcp:127.0.0.1:0", speedup=args.speedup, truth=truth_path,
                                      ekf_delay_s=0.5)
    # the scenario's traffic times count from arming: the crossing happens whatever the start-up took
    ap_.call(lambda core: setattr(core, "traffic_from_arming", True))
    ap_.start()
    print(f"fake ArduCopter on tcp:127.0.0.1:{ap_.port} (x{args.speedup:g}), scenario {SCENARIO.name}", flush=True)
    cmd = [sys.executable, "-m", "gdgaco_mav.cli", "companion", "--connect", ap_.url, "--dem", str(DEM),
           "--goal", GOAL, "--vehicle", str(vehicle), "--config", str(cfg), "--margin", "1000", "--resolution", "90",
           "--seed", "3", "--arm-and-start", "--time-scale", str(args.speedup), "--max-time", str(args.max_time),
           "--events", str(events_path), "--state-dir", str(out / "demo_state")]
    print("daemon: gdgaco-mav " + " ".join(cmd[3:]), flush=True)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(cmd, env=env)
    try:
        code = proc.wait()
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(10)
        ap_.stop()
    truth = _read_jsonl(truth_path)
    events = _read_jsonl(events_path)
    start = next(((r["lat_deg"], r["lon_deg"]) for r in truth), (50.12, 8.50))
    png = out / "demo_companion.png"
    facts = draw(png, events, truth, start=start)
    sep = facts["min_separation_m"]
    agl = facts["min_agl_m"]
    print(f"\npicture (planned, re-planned, flown, intruder): {png}")
    print(f"events: {events_path}   truth log of the fake autopilot: {truth_path}")
    print(f"truth: {facts['replans']} re-planned route(s) flown; least separation from the intruder "
          f"{'?' if sep is None else f'{sep:.1f} m'}; least height above the fake's terrain en route "
          f"{'?' if agl is None else f'{agl:.1f} m'}; daemon exit {code}; {time.monotonic() - t0:.0f} s")
    return code


if __name__ == "__main__":
    sys.exit(main())
