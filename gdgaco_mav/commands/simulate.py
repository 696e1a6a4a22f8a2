"""``gdgaco-mav simulate``: the daemon's policy flying a simulated vehicle through a scenario.

Each run is :func:`gdgaco_mav.experiments.flight.fly`: the companion daemon's own decisions
(assess, re-plan in its worker, re-check, upload, safe action, resume) against a simulated
vehicle and traffic feed, so the figures printed are the product's.
"""

from __future__ import annotations

import argparse
import json
import sys


from gdgaco_mav.commands._args import integer

PLANNER_CHOICES = ("gdgaco", "astar", "maco", "mga", "fa", "gwo")


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "simulate", help="fly a scenario through the daemon's policy",
        description="Fly a scenario (docs/scenarios.md) through the companion daemon's policy against a "
                    "simulated vehicle and traffic: plan, upload, sense, assess, re-plan, safe action. "
                    "Simulated time; every run seeded.")
    p.add_argument("--scenario", required=True, metavar="FILE", help="scenario TOML file")
    p.add_argument("--planner", choices=PLANNER_CHOICES, help="planner (default: the scenario's)")
    p.add_argument("--runs", type=integer(1), default=1, metavar="N", help="number of runs (seeds seed..seed+N-1)")
    p.add_argument("--seed", type=integer(0), metavar="N", help="seed of the first run (default: the scenario's)")
    p.add_argument("--no-replan", action="store_true", help="fly the first plan open loop (baseline)")
    p.add_argument("--sensing", choices=("truth", "adsb"), default="truth",
                   help="obstacles as they are, or as quantised ADS-B reports through the traffic table")
    p.add_argument("--json", action="store_true", help="print one JSON object per run")
    p.add_argument("--plot", metavar="OUT.png", help="draw run 0: flown track, re-plans, obstacle tracks")
    return p


def run(args: argparse.Namespace) -> int:
    from gdgaco_mav.errors import NoPathError
    from gdgaco_mav.experiments.flight import fly
    from gdgaco_mav.sim.scenario import load_scenario

    if args.plot:  # an output that cannot be written fails now, not after the runs
        from gdgaco_mav.errors import UsageError
        from gdgaco_mav.fileio import check_output_path

        check_output_path(args.plot, error=UsageError, what="--plot", suffixes=(".png",))
    sc = load_scenario(args.scenario)
    terrain = sc.load_terrain()
    if terrain.latlon_to_cell(*sc.start_lat_lon, what="[start]") == terrain.latlon_to_cell(*sc.goal_lat_lon,
                                                                                          what="[goal]"):
        from gdgaco_mav.errors import UsageError

        # the rule of every command (gdgaco_mav/errors.py): a request the planner refuses is bad
        # input, exit 2 -- as `plan` says for the same start and goal
        raise UsageError(f"{args.scenario}: [start] and [goal] lie in the same cell: start_equals_goal "
                         f"(the planner refuses the request)")
    base = sc.seed if args.seed is None else args.seed
    results = []
    for i in range(args.runs):
        world = sc.materialise(seed=base + i, terrain=terrain)
        res = fly(world, planner=args.planner, seed=base + i, run=i,
                  replanning=False if args.no_replan else None, sensing=args.sensing)
        results.append(res)
        m = res.metrics
        if args.json:
            print(json.dumps(m.to_json(), sort_keys=False), flush=True)
        if i == 0 and args.plot:
            from gdgaco_mav.errors import UsageError

            if not res.trace.xyz_m:
                raise UsageError(f"--plot {args.plot}: run 0 has no track to draw ({m.status})")
            plot_run(world, res, args.plot)
    if not args.json:
        _print_table([r.metrics for r in results], sc.name)
    if all(r.metrics.status.startswith("no_initial_path") for r in results):
        raise NoPathError(f"{args.scenario}: no initial path in any run ({results[0].metrics.status})",
                          reason=results[0].metrics.status.split(": ", 1)[-1])
    return 0


def _print_table(ms, name: str) -> None:
    out = sys.stdout
    out.write(f"scenario {name}: {len(ms)} run(s), planner {ms[0].planner}, "
              f"re-planning {'on' if ms[0].replanning else 'off'}\n")
    out.write(f"{'run':>3} {'seed':>5} {'goal':>4} {'length_m':>9} {'energy_kJ':>9} {'min_sep_m':>9} "
              f"{'coll':>4} {'replans':>7} {'actions':>7} {'plan_s':>7} {'time_s':>8}  status\n")
    for m in ms:
        out.write(f"{m.run:>3} {m.seed:>5} {'yes' if m.reached_goal else 'no':>4} {m.executed_length_m:>9.1f} "
                  f"{m.energy_j / 1000:>9.1f} {m.min_separation_m:>9.2f} {m.collisions:>4} "
                  f"{m.replans:>3}/{m.replans + m.failed_replans:<3} {m.safe_actions:>7} {m.planning_time_s:>7.3f} "
                  f"{m.mission_time_s:>8.1f}  {m.status}\n")
    if len(ms) > 1:
        reached = sum(m.reached_goal for m in ms)
        coll = sum(m.collisions for m in ms)
        out.write(f"reached goal {reached}/{len(ms)}, collisions {coll}, "
                  f"min separation {min(m.min_separation_m for m in ms):.2f} m\n")


def plot_run(world, result, out) -> None:
    """Terrain hillshade, static obstacles, moving obstacles' tracks, routes, flown track, re-plans."""
    import numpy as np

    from gdgaco_mav.commands.plotting import _pyplot, hillshade, save_figure_atomic
    from gdgaco_mav.world.obstacles import Box, Cylinder, Polygon, Sphere

    plt = _pyplot()
    from matplotlib.patches import Circle, Rectangle
    from matplotlib.patches import Polygon as MplPolygon

    terrain = world.terrain
    x0, y0, x1, y1 = terrain.bounds_local
    extent = (x0, x1, y0, y1)
    fig, ax = plt.subplots(figsize=(9, 7))
    ax.imshow(terrain.elevation_m, cmap="terrain", extent=extent, origin="upper", interpolation="nearest")
    ax.imshow(hillshade(terrain.elevation_m, terrain.resolution_m), cmap="gray", extent=extent, origin="upper",
              alpha=0.35)
    for o in world.static_obstacles:
        style = dict(facecolor="red", alpha=0.35, edgecolor="darkred")
        if isinstance(o, Cylinder):
            ax.add_patch(Circle((o.x_m, o.y_m), o.radius_m, **style))
        elif isinstance(o, Sphere):
            ax.add_patch(Circle((o.x_m, o.y_m), o.radius_m, **style))
        elif isinstance(o, Box):
            ax.add_patch(Rectangle((o.x_min_m, o.y_min_m), o.x_max_m - o.x_min_m, o.y_max_m - o.y_min_m, **style))
        elif isinstance(o, Polygon):
            ax.add_patch(MplPolygon(np.asarray(o.vertices_m), closed=True, **style))
    tr = result.trace
    for k, route in enumerate(tr.routes):
        ax.plot(route[:, 0], route[:, 1], "--", lw=0.8, color="white" if k == 0 else "yellow", alpha=0.8,
                label="first plan" if k == 0 else ("re-planned routes" if k == 1 else None))
    for oid, pts in tr.obstacle_xy_m.items():
        p = np.asarray(pts)
        ax.plot(p[:, 0], p[:, 1], "-", lw=1.2, color="magenta", alpha=0.8)
        ax.plot(p[-1, 0], p[-1, 1], "o", ms=3, color="magenta")
        ax.annotate(oid, (p[0, 0], p[0, 1]), fontsize=7, color="magenta")
    xyz = np.asarray(tr.xyz_m)
    ax.plot(xyz[:, 0], xyz[:, 1], "-", lw=2.0, color="black", label="flown track")
    if tr.replan_xyz_m:
        rp = np.asarray(tr.replan_xyz_m)
        ax.plot(rp[:, 0], rp[:, 1], "x", ms=8, mew=2, color="orange", label="re-plan")
    ax.plot(*world.start_xy, "s", color="blue", label="start")
    ax.plot(*world.goal_xy, "*", ms=12, color="gold", markeredgecolor="k", label="goal")
    ax.plot([], [], "-", color="magenta", label="moving obstacles")
    m = result.metrics
    ax.set_title(f"{world.scenario.name} (run {m.run}, seed {m.seed}): {m.status}, "
                 f"{m.replans} re-plan(s), min separation {m.min_separation_m:.1f} m, {m.collisions} collision(s)",
                 fontsize=9)
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.legend(loc="best", fontsize=7)
    save_figure_atomic(fig, out)
