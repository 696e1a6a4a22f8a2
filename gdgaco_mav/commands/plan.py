"""``gdgaco-mav plan``: DEM tiles + start + goal → a mission file QGC, Mission Planner and MAVProxy load.

Pipeline: load the terrain around start and goal → (obstacles) → planning problem → GDGACO or A*
→ path → waypoints (merged, shortcut, re-checked, copter altitudes) → mission items → file;
optionally a JSON report and a PNG picture. An unreachable goal exits with code 3 and writes
nothing.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import threading
import time
from pathlib import Path

from gdgaco_mav.commands._args import integer, latlon, positive

log = logging.getLogger(__name__)


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "plan", help="plan a route on DEM tiles and write a mission file (.plan or .waypoints)",
        description="Plan an energy-efficient, collision-free route from --start to --goal on real "
                    "terrain (GDGACO or the A* reference) and write it as a MAVLink mission: "
                    "QGroundControl .plan, or QGC WPL 110 .waypoints/.txt (Mission Planner, MAVProxy).")
    p.add_argument("--dem", nargs="+", required=True, metavar="FILE",
                   help="DEM file(s): SRTM .hgt(.zip/.gz) or GeoTIFF (mosaicked)")
    p.add_argument("--start", required=True, type=latlon, metavar="LAT,LON", help="start (decimal degrees)")
    p.add_argument("--goal", required=True, type=latlon, metavar="LAT,LON", help="goal (decimal degrees)")
    p.add_argument("--vehicle", default="ugv", help="vehicle profile: ugv, copter or a .toml file (default ugv)")
    p.add_argument("--planner", default="gdgaco", choices=("gdgaco", "astar"), help="planner (default gdgaco)")
    p.add_argument("--seed", type=integer(0), default=0, help="random seed of GDGACO (default 0)")
    p.add_argument("--config", metavar="FILE", help="TOML overriding config/default.toml")
    p.add_argument("--autopilot", default="ardupilot", choices=("ardupilot", "px4"),
                   help="mission conventions: ArduPilot (home at seq 0) or PX4 (default ardupilot)")
    p.add_argument("--alt-frame", default="relative", choices=("relative", "terrain", "amsl"),
                   help="altitude frame of the items (default relative to home)")
    p.add_argument("--obstacles", metavar="FILE", help="static and moving obstacles (TOML, see docs/scenarios.md)")
    p.add_argument("--out", required=True, metavar="FILE", help="mission file: .plan, .waypoints or .txt")
    p.add_argument("--report", metavar="FILE.json", help="write a JSON report of the plan")
    p.add_argument("--plot", metavar="FILE.png", help="write a picture of the plan")
    p.add_argument("--margin", type=positive(), default=2000.0, metavar="M",
                   help="terrain margin around start and goal, metres (default 2000)")
    p.add_argument("--max-margin", type=positive(), default=20000.0, metavar="M",
                   help="widen the margin (x3 each time) up to this when no path exists inside it (default 20000)")
    p.add_argument("--resolution", type=positive(), metavar="M", help="grid spacing in metres (default native)")
    p.add_argument("--time-budget", type=positive(), metavar="S", help="planner time budget in seconds")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress or summary output")
    return p


class _Progress:
    """Prints a line on stderr every second while a long step runs (never for steps under 1 s)."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet

    def run(self, label: str, fn, *args, **kwargs):
        if self.quiet:
            return fn(*args, **kwargs)
        done = threading.Event()
        t0 = time.monotonic()

        def tick() -> None:
            while not done.wait(1.0):
                print(f"gdgaco-mav plan: {label}... {time.monotonic() - t0:.0f} s", file=sys.stderr, flush=True)

        thread = threading.Thread(target=tick, daemon=True)
        thread.start()
        try:
            return fn(*args, **kwargs)
        finally:
            done.set()
            thread.join()
            elapsed = time.monotonic() - t0
            if elapsed >= 1.0:
                print(f"gdgaco-mav plan: {label} took {elapsed:.1f} s", file=sys.stderr, flush=True)


def _check_output(option: str, path: str, suffixes: tuple[str, ...] | None = None) -> Path:
    from gdgaco_mav.errors import UsageError
    from gdgaco_mav.fileio import check_output_path

    return check_output_path(path, error=UsageError, what=option, suffixes=suffixes)


def _write_json_atomic(path: Path, doc: dict) -> None:
    from gdgaco_mav.errors import UsageError
    from gdgaco_mav.fileio import atomic_write_text

    atomic_write_text(path, json.dumps(doc, indent=2, allow_nan=False) + "\n", error=UsageError, what="--report")


def _finite_or_none(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def run(args: argparse.Namespace) -> int:
    from gdgaco_mav.config import load_config, load_vehicle
    from gdgaco_mav.errors import NoPathError
    from gdgaco_mav.mission.files import PLAN_EXTENSIONS, WPL_EXTENSIONS

    if args.autopilot == "px4" and args.alt_frame == "terrain":
        from gdgaco_mav.errors import UsageError

        raise UsageError("--alt-frame terrain: PX4 missions do not accept terrain-relative items "
                         "(MAV_FRAME_GLOBAL_TERRAIN_ALT); use relative or amsl with --autopilot px4")
    out = _check_output("--out", args.out, PLAN_EXTENSIONS + WPL_EXTENSIONS)
    report_path = _check_output("--report", args.report) if args.report else None
    plot_path = _check_output("--plot", args.plot, (".png",)) if args.plot else None
    cfg = load_config(args.config)
    profile = load_vehicle(args.vehicle)
    progress = _Progress(args.quiet)

    from gdgaco_mav.geo.dem import load_terrain

    from gdgaco_mav.plan import build_problem, plan
    from gdgaco_mav.plan.waypoints import path_to_waypoints

    # the corridor grows: when the goal cannot be reached inside the area read, read a wider one
    # (margin x 3 each time, up to --max-margin and what the tiles hold) before reporting no path
    margin = float(args.margin)
    reads: list[dict] = []
    while True:
        terrain = progress.run("reading terrain", load_terrain, args.dem, start_goal=(args.start, args.goal),
                               margin_m=margin, resolution_m=args.resolution)
        start_cell = terrain.latlon_to_cell(*args.start, what="--start")
        goal_cell = terrain.latlon_to_cell(*args.goal, what="--goal")
        frame = terrain.frame
        sx, sy, _ = frame.to_local(*args.start, 0.0)
        gx, gy, _ = frame.to_local(*args.goal, 0.0)
        start_xy, goal_xy = (float(sx), float(sy)), (float(gx), float(gy))

        obstacles: tuple = ()
        if args.obstacles:
            from gdgaco_mav.world.obstacle_file import load_obstacles

            obstacles = tuple(load_obstacles(args.obstacles, frame, terrain))

        problem = progress.run("building the graph", build_problem, terrain, profile, start_xy, goal_xy,
                               obstacles=obstacles, params=cfg.planner)
        result = progress.run(f"planning with {args.planner}", plan, problem, planner=args.planner,
                              seed=args.seed, time_budget_s=args.time_budget)
        w, s_, e, n = terrain.bounds_wgs84
        reads.append({"margin_m": margin, "shape": list(terrain.shape), "status": result.status.value,
                      "bounds_wgs84": [round(w, 6), round(s_, 6), round(e, 6), round(n, 6)]})
        wider = min(margin * 3.0, float(args.max_margin))
        x0, y0, x1, y1 = terrain.bounds_local
        sides = (min(sx, gx) - x0, min(sy, gy) - y0, x1 - max(sx, gx), y1 - max(sy, gy))
        room = any(side > margin - 2 * terrain.resolution_m for side in sides)  # a side not clipped to the tiles
        if result.ok or result.reason != "goal_unreachable" or wider <= margin or not room:
            break
        log.warning("no path inside a %.0f m margin around start and goal: reading %.0f m", margin, wider)
        margin = wider
    if result.status.value == "invalid_input":
        from gdgaco_mav.errors import UsageError

        raise UsageError(f"--start {args.start[0]},{args.start[1]} / --goal {args.goal[0]},{args.goal[1]}: "
                         f"{result.reason or 'invalid input'} (the planner refused the request)")
    if not result.ok:
        detail = ""
        if result.reason in ("start_not_traversable", "goal_not_traversable"):
            from gdgaco_mav.plan.problem import describe_unusable

            detail = f": {describe_unusable(problem, result.reason.partition('_')[0])}"
        elif result.reason == "goal_unreachable":
            detail = f" (read {len(reads)} area(s), last with a {margin:.0f} m margin, {terrain.shape[0]}x{terrain.shape[1]} cells)"
        raise NoPathError(f"no path from {args.start[0]},{args.start[1]} to {args.goal[0]},{args.goal[1]}: "
                          f"{result.reason or result.status.value} ({result.status.value}){detail}",
                          reason=result.reason or result.status.value)

    route = path_to_waypoints(result.xyz_m, terrain=terrain, profile=profile, obstacles=obstacles,
                              start_xy=start_xy, goal_xy=goal_xy)
    if not route.safe:  # never write a mission that fails its own clearance checks
        raise NoPathError(f"no safe route: the planned path fails between its cells: {route.problems[0]}"
                          f"{f' (and {len(route.problems) - 1} more)' if len(route.problems) > 1 else ''}",
                          reason="route_conflict")
    for warning in route.problems:  # (not `problem`: that name is the planning problem, drawn below)
        log.warning("%s", warning)
    from gdgaco_mav.energy.feasibility import check_energy

    energy = check_energy(route.energy_j, profile.battery)
    if energy.refuse:
        raise NoPathError(f"energy: the mission {energy.message} (vehicle {profile.name}; "
                          "[battery] on_exceed = \"warn\" writes it anyway)", reason="energy")
    if not energy.feasible:
        log.warning("energy: the mission %s: written anyway (on_exceed = warn)", energy.message)

    from gdgaco_mav.mission.build import altitude_in_frame, build_mission, wire_alt_m
    from gdgaco_mav.mission.files import write_mission

    home_alt = wire_alt_m(float(route.ground_m[0]))  # the source raster under the start
    lat, lon, _ = frame.to_geodetic(route.xyz_m[:, 0], route.xyz_m[:, 1], route.xyz_m[:, 2])
    alts = altitude_in_frame(route.xyz_m[:, 2], frame=args.alt_frame, home_alt_amsl_m=home_alt,
                             ground_amsl_m=route.ground_m)
    lat = list(map(float, lat))
    lon = list(map(float, lon))
    lat[0], lon[0] = args.start
    lat[-1], lon[-1] = args.goal
    waypoints = [(la, lo, float(al)) for la, lo, al in zip(lat, lon, alts)]
    mission = build_mission(waypoints, profile=profile, autopilot=args.autopilot, alt_frame=args.alt_frame,
                            home_lat_deg=args.start[0], home_lon_deg=args.start[1], home_alt_amsl_m=home_alt)

    from gdgaco_mav.mission.build import route_waypoints

    report = {
        "planner": args.planner,
        "seed": args.seed,
        "vehicle": profile.name,
        "autopilot": args.autopilot,
        "status": result.status.value,
        "reason": result.reason,
        "length_m": round(route.length_m, 2),
        "energy_j": round(route.energy_j, 1),
        "turns": route.turns,
        "min_clearance_m": _finite_or_none(round(route.min_clearance_m, 2)),  # null: no obstacle
        "plan_time_s": round(result.plan_time_s, 4),
        "n_waypoints": route.n_waypoints,
        "alt_frame": args.alt_frame,
        "waypoints": [[round(a, 7), round(b, 7), round(c, 2) + 0.0] for a, b, c in waypoints],
        "mission_items": len(mission.items),
        "mission_waypoints": [[round(a, 7), round(b, 7), c] for a, b, c in route_waypoints(mission)],
        "route_valid": route.valid,
        "route_problems": list(route.problems),
        "min_agl_m": round(route.min_agl_m, 2) if profile.is_air else None,
        "min_agl_measured": route.terrain_measure,  # how min_agl_m / max_slope_deg were measured
        "void_length_m": round(route.void_length_m, 1),  # route over filled DEM voids
        "battery_share": None if not energy.checked else round(energy.share, 4),
        "energy_check": {"feasible": energy.feasible, "message": energy.message,
                         "usable_j": energy.usable_j, "reserve_j": energy.reserve_j},
        "max_agl_m": round(route.max_agl_m, 2) if profile.is_air else None,
        "max_slope_deg": round(route.max_slope_deg, 2),
        "duration_s": round(float(route.times_s[-1] - route.times_s[0]), 1),
        "path": {"cells": int(result.cells.shape[0]), "length_m": round(result.length_m, 2),
                 "energy_j": round(result.energy_j, 1), "turns": result.turns,
                 "min_clearance_m": _finite_or_none(result.min_clearance_m), "iterations": result.iterations},
        "start": list(args.start),
        "goal": list(args.goal),
        "home_alt_amsl_m": home_alt,
        "terrain": {"files": [str(p) for p in args.dem], "shape": list(terrain.shape),
                    "resolution_m": round(float(terrain.resolution_m), 3),
                    "start_cell": list(start_cell), "goal_cell": list(goal_cell),
                    "source": (terrain.source.label if terrain.source is not None else None),
                    "voids_filled": int(terrain.voids_filled), "read": reads},
        "obstacles": len(obstacles),
        "mission": str(out),
    }
    from gdgaco_mav.fileio import staged_outputs

    with staged_outputs():  # mission, report and picture appear together or not at all
        write_mission(out, mission)
        if report_path is not None:
            _write_json_atomic(report_path, report)
        if plot_path is not None:
            progress.run("drawing", plot_plan, plot_path, terrain=terrain, problem=problem, result=result,
                         route=route, profile=profile, obstacles=obstacles, start_xy=start_xy, goal_xy=goal_xy,
                         title=f"{profile.name} · {args.planner} seed {args.seed} · {route.n_waypoints} "
                               f"waypoints · {route.length_m / 1000:.2f} km · {route.energy_j / 1000:.1f} kJ")
    if not args.quiet:
        extra = "".join(f", {k} {v}" for k, v in (("report", report_path), ("plot", plot_path)) if v is not None)
        print(f"wrote {out}: {len(mission.items)} items, {route.n_waypoints} waypoints, "
              f"{route.length_m:.0f} m, {route.energy_j / 1000:.1f} kJ ({result.status.value}, "
              f"{result.plan_time_s:.2f} s){extra}")
    return 0


# --- the picture --------------------------------------------------------------------------
def _draw_obstacles(ax, obstacles, route) -> list:
    """Static shapes filled; moving ones at their start, their predicted track (dotted) while the
    vehicle drives the route, and their closest approach to it (dashed, annotated)."""
    import numpy as np
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Rectangle
    from matplotlib.patches import Polygon as MplPolygon

    from gdgaco_mav.world.obstacles import Box, Cylinder, MovingObstacle, Polygon, Sphere

    style = dict(fill=True, facecolor=(0.2, 0.2, 0.2, 0.35), edgecolor="black", linewidth=1.0)
    handles = []
    n_static = n_moving = 0
    for ob in obstacles:
        if isinstance(ob, (Cylinder, Sphere)):
            ax.add_patch(Circle((ob.x_m, ob.y_m), ob.radius_m, **style))
            n_static += 1
        elif isinstance(ob, Box):
            ax.add_patch(Rectangle((ob.x_min_m, ob.y_min_m), ob.x_max_m - ob.x_min_m, ob.y_max_m - ob.y_min_m, **style))
            n_static += 1
        elif isinstance(ob, Polygon):
            ax.add_patch(MplPolygon(np.asarray(ob.vertices_m), closed=True, **style))
            n_static += 1
        elif isinstance(ob, MovingObstacle):
            n_moving += 1
            t_end = float(route.times_s[-1])
            tt = np.linspace(float(route.times_s[0]), t_end, 400)
            vx = np.interp(tt, route.times_s, route.xyz_m[:, 0])
            vy = np.interp(tt, route.times_s, route.xyz_m[:, 1])
            px, py, _ = ob.position_at(tt)
            k = int(np.argmin(np.hypot(px - vx, py - vy)))
            ax.plot(px, py, ":", color="magenta", linewidth=1.0)  # its predicted track during the route
            ax.plot(ob.x_m, ob.y_m, "o", markerfacecolor="none", markeredgecolor="magenta", markersize=8)
            ax.add_patch(Circle((ob.x_m, ob.y_m), ob.radius_m, fill=False, edgecolor="magenta", linewidth=1.2))
            ax.plot(px[k], py[k], "o", markerfacecolor="none", markeredgecolor="magenta", markersize=8,
                    linestyle="")
            ax.plot([px[k], vx[k]], [py[k], vy[k]], "--", color="magenta", linewidth=1.0)
            ax.annotate(f"{ob.id or 'moving'}: closest {np.hypot(px[k] - vx[k], py[k] - vy[k]) - ob.radius_m:.0f} m "
                        f"at t={tt[k]:.0f} s", (px[k], py[k]), textcoords="offset points", xytext=(6, -10),
                        fontsize=7, color="magenta")
    if n_static:
        handles.append(Line2D([], [], marker="s", linestyle="", markerfacecolor=(0.2, 0.2, 0.2, 0.35),
                              markeredgecolor="black", label=f"obstacles ({n_static})"))
    if n_moving:
        handles.append(Line2D([], [], marker="o", linestyle="", markerfacecolor="none", markeredgecolor="magenta",
                              label=f"moving ({n_moving}): start, track, closest approach"))
    return handles


def plot_plan(out, *, terrain, problem, result, route, profile, obstacles, start_xy, goal_xy, title: str = ""):
    """Hillshade, non-traversable cells, obstacles, planned cells, waypoints, start/goal, metres
    axes and a scale bar; copters also get the elevation profile (terrain, flight altitude and
    the minimum-clearance margin). Written atomically."""
    import numpy as np
    from matplotlib.colors import ListedColormap
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    from gdgaco_mav.commands.plotting import _pyplot, hillshade, save_figure_atomic

    plt = _pyplot()
    air = profile.is_air
    if air:
        fig, (ax, axp) = plt.subplots(2, 1, figsize=(8, 10), gridspec_kw=dict(height_ratios=[3, 1.2]))
    else:
        fig, ax = plt.subplots(figsize=(8, 7.5))
        axp = None
    x0, y0, x1, y1 = terrain.bounds_local
    extent = (x0, x1, y0, y1)
    z = terrain.elevation_m
    im = ax.imshow(z, cmap="terrain", extent=extent, origin="upper", interpolation="nearest")
    ax.imshow(hillshade(z, terrain.resolution_m), cmap="gray", extent=extent, origin="upper", alpha=0.35,
              interpolation="bilinear")
    handles = []
    ny, nx = terrain.shape
    trav = np.asarray(problem.traversable).reshape(problem.n_layers, ny, nx) if air else \
        np.asarray(problem.traversable).reshape(ny, nx)
    blocked = ~trav.any(axis=0) if air else ~trav
    if blocked.any():
        ax.imshow(np.where(blocked, 1.0, np.nan), cmap=ListedColormap(["red"]), extent=extent, origin="upper",
                  alpha=0.55, interpolation="nearest", vmin=0, vmax=1)
        handles.append(Patch(color="red", alpha=0.55, label=f"non-traversable ({blocked.mean():.1%})"))
    from gdgaco_mav.commands.plotting import draw_voids

    handles += draw_voids(ax, terrain)
    handles += _draw_obstacles(ax, obstacles, route)
    path = np.asarray(result.xyz_m)
    ax.plot(path[:, 0], path[:, 1], color="orange", linewidth=1.0, alpha=0.9)
    handles.append(Line2D([], [], color="orange", label=f"planned cells ({path.shape[0]})"))
    wp = route.xyz_m
    ax.plot(wp[:, 0], wp[:, 1], "-o", color="blue", markersize=4, linewidth=1.6)
    handles.append(Line2D([], [], color="blue", marker="o", markersize=4, label=f"waypoints ({wp.shape[0]})"))
    ax.plot(*start_xy, marker="^", color="lime", markeredgecolor="black", markersize=11, linestyle="")
    ax.plot(*goal_xy, marker="*", color="red", markeredgecolor="black", markersize=14, linestyle="")
    handles.append(Line2D([], [], marker="^", color="lime", markeredgecolor="black", linestyle="", label="start"))
    handles.append(Line2D([], [], marker="*", color="red", markeredgecolor="black", linestyle="", label="goal"))
    width = x1 - x0
    bar = 10 ** math.floor(math.log10(max(width / 4, 1.0)))
    for k in (5, 2):
        if k * bar <= width / 4:
            bar *= k
            break
    ax.add_artist(AnchoredSizeBar(ax.transData, bar, f"{bar / 1000:g} km" if bar >= 1000 else f"{bar:g} m",
                                  "lower left", pad=0.5, color="black", frameon=True, size_vertical=width / 300))
    ax.legend(handles=handles, loc="best", fontsize=7, framealpha=0.85)
    fig.colorbar(im, ax=ax, label="elevation (m AMSL)", shrink=0.8)
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=9)
    if axp is not None:
        from gdgaco_mav.geo.source import surface_of

        source = surface_of(terrain)
        dist, ground, alt = [], [], []
        d0 = 0.0
        for a, b in zip(wp[:-1], wp[1:]):
            h = math.hypot(b[0] - a[0], b[1] - a[1])
            s = np.linspace(0.0, 1.0, max(2, int(h / (0.5 * terrain.resolution_m)) + 1))
            dist.append(d0 + h * s)
            ground.append(source.height_at(a[0] + (b[0] - a[0]) * s, a[1] + (b[1] - a[1]) * s))
            alt.append(a[2] + (b[2] - a[2]) * s)
            d0 += h
        dist, ground, alt = (np.concatenate(v) for v in (dist, ground, alt))
        floor = float(ground.min()) - 20.0
        axp.fill_between(dist, floor, ground, color="saddlebrown", alpha=0.5, label="terrain")
        axp.plot(dist, ground + profile.air.min_agl_m, "--", color="red", linewidth=1.0,
                 label=f"clearance margin ({profile.air.min_agl_m:g} m AGL)")
        axp.plot(dist, alt, color="blue", linewidth=1.5, label="flight altitude")
        wd = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(wp[:, :2], axis=0).T))])
        axp.plot(wd, wp[:, 2], "o", color="blue", markersize=4)
        axp.set_xlabel("distance along route (m)")
        axp.set_ylabel("altitude (m AMSL)")
        axp.set_ylim(bottom=floor)
        axp.legend(loc="upper right", fontsize=7)
        axp.set_title(f"elevation profile (source raster): least clearance {route.min_agl_m:.1f} m above the source"
                      f"{f', {route.void_length_m:.0f} m over filled voids' if route.void_length_m > 0 else ''}",
                      fontsize=9)
    fig.tight_layout()
    return save_figure_atomic(fig, out)
