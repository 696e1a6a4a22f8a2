"""Planner benchmark: GDGACO vs the exact optimum (A*, scipy Dijkstra) on real SRTM3 windows.

Prints, per window, the median over seeds of GDGACO's length / energy / objective divided by the
optimum's, their spread, and the plan time next to A* and scipy's csgraph Dijkstra on the same
graph in the same run; then a full-tile run (start and goal >= 60 km apart, peak memory of a
fresh process) and the first-plan compile cost in a fresh process.

    .venv/bin/python benchmarks/bench_planner.py              # windows + full tile + compile
    .venv/bin/python benchmarks/bench_planner.py --ablation   # + the ablation table
    .venv/bin/python benchmarks/bench_planner.py --quick      # 5 seeds, windows only

Figures are noisy on a shared 2-core machine; medians are reported.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data" / "srtm3"

#: (label, tile, (row0, col0) of the 100x100 window in the loaded tile grid)
WINDOWS = [
    ("flat N52E021", "N52E021.hgt", (550, 550)),
    ("rolling N50E008", "N50E008.hgt", (300, 250)),
    ("hilly N44W072", "N44W072.hgt", (400, 500)),
    ("mountainous N44W072", "N44W072.hgt", (550, 450)),  # about half the cells beyond 15 degrees
]
FULL_TILES = ("N50E008.hgt", "S33E018.hgt")  # rolling; coast + 23 % sea, the largest metric grid


def _load(tile: str):
    from gdgaco_mav.geo.dem import load_terrain
    return load_terrain(DATA / tile)


def _endpoints(terrain, profile, corners):
    """Cells nearest to the two corners inside the largest 8-connected traversable component."""
    from scipy import ndimage

    from gdgaco_mav.geo.slope import traversable_mask
    mask = traversable_mask(terrain, profile.vehicle)
    labels, n = ndimage.label(mask, structure=np.ones((3, 3), dtype=bool))
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    sizes[0] = 0
    rr, cc = np.nonzero(labels == int(np.argmax(sizes)))
    out = []
    for r0, c0 in corners:
        k = int(np.argmin((rr - r0) ** 2 + (cc - c0) ** 2))
        x, y = terrain.cell_center_xy(int(rr[k]), int(cc[k]))
        out.append((float(x), float(y)))
    return out[0], out[1]


def _scipy_dijkstra(problem):
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra
    nbr = problem.neighbour_table()  # the benchmark's reference only: the planners hold no table
    rows, dirs = np.nonzero(nbr >= 0)
    g = csr_matrix((problem.cost[rows, dirs], (rows, nbr[rows, dirs])),
                   shape=(problem.n_nodes, problem.n_nodes))
    t0 = time.perf_counter()
    dist = dijkstra(g, indices=problem.start, min_only=True)
    return float(dist[problem.goal]), time.perf_counter() - t0


def _runs(problem, params, seeds, ref):
    from gdgaco_mav.plan import path_cost, plan
    rows = []
    for s in seeds:
        r = plan(problem, params=params, seed=s)
        if not r.ok:
            rows.append(dict(ok=False, time=r.plan_time_s, it=r.iterations))
            continue
        nodes = np.array([problem.node_of(*c) for c in r.cells])
        rows.append(dict(ok=True, L=r.length_m / ref.length_m, E=r.energy_j / ref.energy_j,
                         C=path_cost(problem, nodes) / path_cost(problem, [problem.node_of(*c) for c in ref.cells]),
                         length=r.length_m, energy=r.energy_j, turns=r.turns, time=r.plan_time_s, it=r.iterations))
    return rows


def _summary(rows):
    ok = [r for r in rows if r["ok"]]
    out = dict(success=f"{len(ok)}/{len(rows)}", time_ms=1e3 * statistics.median(r["time"] for r in rows),
               it=statistics.median(r["it"] for r in rows))
    if ok:
        lengths = [r["length"] for r in ok]
        out.update(L=statistics.median(r["L"] for r in ok), E=statistics.median(r["E"] for r in ok),
                   C=statistics.median(r["C"] for r in ok),
                   std_pct=100 * statistics.pstdev(lengths) / statistics.mean(lengths),
                   turns=statistics.median(r["turns"] for r in ok),
                   energy_kj=statistics.median(r["energy"] for r in ok) / 1e3)
    return out


def _fmt(name, s):
    if "L" not in s:
        return f"  {name:<22} success {s['success']}, time {s['time_ms']:.1f} ms, it {s['it']:.0f}"
    return (f"  {name:<22} L/opt {s['L']:.4f}  E/opt {s['E']:.4f}  cost/opt {s['C']:.4f}  std {s['std_pct']:.2f}%"
            f"  turns {s['turns']:.0f}  time {s['time_ms']:.1f} ms  it {s['it']:.0f}  ok {s['success']}")


def window_bench(seeds, ablation, only=None):
    from gdgaco_mav.config import PlannerParams, load_vehicle
    from gdgaco_mav.plan import build_problem, plan
    ugv = load_vehicle("ugv")
    base = PlannerParams()
    variants = {"default": base}
    if ablation:
        variants.update({
            "paper": dataclasses.replace(base, mode="paper"),
            "default, eta = 1/d": dataclasses.replace(base, heuristic="distance"),
            "default, gain off": dataclasses.replace(base, gain=False),
            "paper, gain off": dataclasses.replace(base, mode="paper", gain=False),
            "default, energy off": dataclasses.replace(base, energy_weight=0.0),
            "paper, energy off": dataclasses.replace(base, mode="paper", energy_weight=0.0),
        })
    table = []
    for label, tile, (r0, c0) in WINDOWS:
        if only and only not in label:
            continue
        full = _load(tile)
        t = full.window(r0, r0 + 100, c0, c0 + 100)
        from gdgaco_mav.geo.slope import traversable_mask
        blocked = 1.0 - traversable_mask(t, ugv.vehicle).mean()
        relief = float(t.elevation_m.max() - t.elevation_m.min())
        start, goal = _endpoints(t, ugv, ((3, 3), (96, 96)))
        print(f"\n{label}: 100x100 x {t.resolution_m:.1f} m, relief {relief:.0f} m, "
              f"{100 * blocked:.1f} % cells outside the slope band")
        for vname, params in variants.items():
            t0 = time.perf_counter()
            p = build_problem(t, ugv, start, goal, params=params)
            build_s = time.perf_counter() - t0
            p.cost_to_go()
            astar_t = []
            for _ in range(5):
                ref = plan(p, planner="astar")
                astar_t.append(ref.plan_time_s)
            sp_cost, sp_t = _scipy_dijkstra(p)
            rows = _runs(p, params, seeds, ref)
            s = _summary(rows)
            if vname == "default":
                print(f"  optimum: length {ref.length_m:.0f} m, energy {ref.energy_j / 1e3:.1f} kJ, "
                      f"{len(ref.cells)} cells; A* {1e3 * statistics.median(astar_t):.1f} ms, "
                      f"scipy dijkstra {1e3 * sp_t:.1f} ms (same cost: "
                      f"{math.isclose(sp_cost, ref.history[0][0], rel_tol=1e-9)}); build_problem {1e3 * build_s:.1f} ms")
            print(_fmt(vname, s))
            table.append(dict(window=label, variant=vname, **s, astar_ms=1e3 * statistics.median(astar_t),
                              scipy_ms=1e3 * sp_t))
    return table


def air_bench(seeds):
    """Copter on the rolling window: 5 layers, 26-connected, towers and a no-fly sphere."""
    from gdgaco_mav.config import load_vehicle
    from gdgaco_mav.plan import build_problem, plan
    from gdgaco_mav.world.obstacles import Cylinder, Sphere
    copter = load_vehicle("copter")
    label, tile, (r0, c0) = WINDOWS[1]
    t = _load(tile).window(r0, r0 + 100, c0, c0 + 100)
    xy = lambda r, c: tuple(float(v) for v in t.cell_center_xy(r, c))  # noqa: E731
    obstacles = [Cylinder(x_m=xy(50, 50)[0], y_m=xy(50, 50)[1], radius_m=600.0),
                 Cylinder(x_m=xy(30, 30)[0], y_m=xy(30, 30)[1], radius_m=300.0),
                 Sphere(x_m=xy(70, 70)[0], y_m=xy(70, 70)[1], z_m=float(t.elevation_m[70, 70]) + 60.0,
                        radius_m=500.0)]
    t0 = time.perf_counter()
    p = build_problem(t, copter, xy(3, 3), xy(96, 96), obstacles=obstacles)
    build_s = time.perf_counter() - t0
    mem_mb = p.graph_nbytes / 2 ** 20
    ref = plan(p, planner="astar")
    rows = _runs(p, p.params, seeds, ref)
    s = _summary(rows)
    print(f"\nair: copter on {label}, 100x100x{p.n_layers} layers ({p.layers_agl_m.min():.0f}-"
          f"{p.layers_agl_m.max():.0f} m AGL), 26-connected, 3 obstacles; build_problem {1e3 * build_s:.0f} ms, "
          f"graph {mem_mb:.0f} MB ({p.n_nodes} nodes)")
    print(f"  optimum: length {ref.length_m:.0f} m, energy {ref.energy_j / 1e3:.1f} kJ; A* {1e3 * ref.plan_time_s:.1f} ms")
    print(_fmt("gdgaco default", s))


def moving_bench(seeds):
    """A moving obstacle crossing the free optimum where the vehicle will be (flat 200x200)."""
    from gdgaco_mav.config import PlannerParams, load_vehicle
    from gdgaco_mav.plan import build_problem, plan
    from gdgaco_mav.world.obstacles import MovingObstacle
    ugv = load_vehicle("ugv")
    t = _load("N52E021.hgt").window(500, 700, 500, 700)
    xy = lambda r, c: tuple(float(v) for v in t.cell_center_xy(r, c))  # noqa: E731
    start, goal = xy(100, 5), xy(100, 194)
    free = plan(build_problem(t, ugv, start, goal), planner="astar")
    k = len(free.cells) // 2
    xm, ym, zm = free.xyz_m[k]
    tm = float(free.times_s[k])
    print(f"\nmoving obstacle crossing the route (flat N52E021 200x200, free optimum {free.length_m:.0f} m);"
          f" L/opt against time-aware A*, {len(seeds)} seeds:")
    variants = {"default": PlannerParams(), "no local search": PlannerParams(local_search=False),
                "stall 5": PlannerParams(stall_iterations=5), "paper": PlannerParams(mode="paper")}
    for radius, v in ((300.0, 1.0), (800.0, 1.5), (1500.0, 1.0), (800.0, -1.0)):
        ob = MovingObstacle(id="x", x_m=xm, y_m=ym - v * tm, z_m=zm, vx_m_s=0.0, vy_m_s=v, radius_m=radius,
                            height_m=500.0)
        p = build_problem(t, ugv, start, goal, obstacles=[ob])
        ref = plan(p, planner="astar")
        cells = []
        for name, params in variants.items():
            rows = _runs(p, params, seeds, ref)
            s_ = _summary(rows)
            cells.append(f"{name}: " + (f"{s_['L']:.3f} / {s_['time_ms']:.0f} ms / {s_['it']:.0f} it / {s_['success']}"
                                        if "L" in s_ else f"ok {s_['success']}"))
        print(f"  r {radius:.0f} m, v {v:+.1f} m/s: A* {ref.length_m:.0f} m ({1e3 * ref.plan_time_s:.0f} ms, "
              f"{ref.status.value}); " + "; ".join(cells))


def warm_replan_bench():
    """200x200 window: a first plan, then re-plans from cells along it, warm-started."""
    import statistics as st

    from gdgaco_mav.config import load_vehicle
    from gdgaco_mav.plan import build_problem, plan
    ugv = load_vehicle("ugv")
    label, tile, (r0, c0) = WINDOWS[1]
    t = _load(tile).window(r0, r0 + 200, c0, c0 + 200)
    start, goal = _endpoints(t, ugv, ((5, 5), (194, 194)))
    p = build_problem(t, ugv, start, goal)
    first = plan(p, seed=0)
    ref = plan(p, planner="astar")
    warm, cold, rebuilt, ratio = [], [], [], []
    idx = list(range(5, len(first.cells) - 5, max(1, len(first.cells) // 20)))
    for k in idx:
        r, c = (int(v) for v in first.cells[k])
        xy = tuple(float(v) for v in t.cell_center_xy(r, c))
        q = p.with_start(xy, start_time_s=float(first.times_s[k]))
        a = plan(q, seed=k, warm_start=first)
        warm.append(a.plan_time_s)
        cold.append(plan(q, seed=k).plan_time_s)
        t0 = time.perf_counter()
        plan(build_problem(t, ugv, xy, goal), seed=k, warm_start=first)
        rebuilt.append(time.perf_counter() - t0)
        ratio.append(a.length_m / plan(q, planner="astar").length_m)
    print(f"\nwarm re-plan, 200x200 {label}: first plan {1e3 * first.plan_time_s:.1f} ms "
          f"(L/opt {first.length_m / ref.length_m:.4f}); {len(idx)} re-plans from cells along it:")
    print(f"  Problem.with_start + warm_start: median {1e3 * st.median(warm):.2f} ms (max {1e3 * max(warm):.2f}),"
          f" L/opt median {st.median(ratio):.4f}; cold (no pheromone) {1e3 * st.median(cold):.2f} ms;"
          f" build_problem again + warm plan {1e3 * st.median(rebuilt):.1f} ms")


def full_tile(seeds_n: int, tile: str):
    """Run in a fresh process so that ru_maxrss is this run's peak."""
    from gdgaco_mav.config import PlannerParams, load_vehicle
    from gdgaco_mav.plan import build_problem, plan
    ugv = load_vehicle("ugv")
    t = _load(tile)
    ny, nx = t.shape
    start, goal = _endpoints(t, ugv, ((20, 20), (ny - 21, nx - 21)))
    dist_km = math.dist(start, goal) / 1e3
    rss = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # noqa: E731
    rss_loaded = rss()
    import gc
    import tracemalloc
    gc.collect()
    tracemalloc.start()
    t0 = time.perf_counter()
    p = build_problem(t, ugv, start, goal)
    build_s = time.perf_counter() - t0
    first = plan(p, seed=0)  # pays the cost-to-go (reverse Dijkstra) of this problem
    _cur, traced_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss_gdgaco = rss()
    t0 = time.perf_counter()
    p._cache.clear()
    p.cost_to_go()
    h_s = time.perf_counter() - t0
    graph_mb = p.graph_nbytes / 2 ** 20
    ref = plan(p, planner="astar")
    rows = _runs(p, PlannerParams(), list(range(seeds_n)), ref)
    rss_planned = rss()
    sp_cost, sp_t = _scipy_dijkstra(p)
    s = _summary(rows)
    return dict(shape=[ny, nx], res=t.resolution_m, dist_km=dist_km, build_s=build_s, h_s=h_s,
                first_plan_s=first.plan_time_s, astar_s=ref.plan_time_s, scipy_s=sp_t,
                scipy_same=math.isclose(sp_cost, ref.history[0][0], rel_tol=1e-9),
                opt_len_km=ref.length_m / 1e3, summary=s, rss_loaded_mb=rss_loaded, rss_planned_mb=rss_planned,
                rss_final_mb=rss(), rss_gdgaco_mb=rss_gdgaco, graph_mb=graph_mb, traced_peak_mb=traced_peak / 2 ** 20, cells=len(ref.cells))


def compile_cost(cold: bool = False):
    """First and second build + plan in a fresh process. ``cold``: with an empty numba cache
    directory (what a fresh clone pays once); otherwise the on-disk cache of earlier runs."""
    import os
    import tempfile
    code = (
        "import time,numpy as np\n"
        "t0=time.perf_counter()\n"
        "from gdgaco_mav.config import load_vehicle\n"
        "from gdgaco_mav.geo.terrain import Terrain\n"
        "from gdgaco_mav.geo.frame import LocalFrame\n"
        "from gdgaco_mav.plan import build_problem, plan\n"
        "imp=time.perf_counter()-t0\n"
        "z=np.add.outer(np.arange(100.),np.arange(100.)).astype(np.float32)\n"
        "t=Terrain(elevation_m=z,resolution_m=90.,x_min_m=0,y_max_m=9000,frame=LocalFrame(origin_lat_deg=50,origin_lon_deg=8))\n"
        "ugv=load_vehicle('ugv')\n"
        "out=[]\n"
        "for k in range(2):\n"
        "    t0=time.perf_counter(); p=build_problem(t,ugv,(45,8955),(8955,45)); b=time.perf_counter()-t0\n"
        "    t0=time.perf_counter(); plan(p,seed=0); g=time.perf_counter()-t0\n"
        "    t0=time.perf_counter(); plan(p,planner='astar'); a=time.perf_counter()-t0\n"
        "    out += [b, g, a]\n"
        "print(imp,*out)\n")
    env = dict(os.environ)
    with tempfile.TemporaryDirectory() as tmp:
        if cold:
            env["NUMBA_CACHE_DIR"] = tmp
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True,
                             env=env)
    v = list(map(float, res.stdout.split()))
    return dict(import_s=v[0], first=v[1:4], second=v[4:7])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--ablation", action="store_true")
    ap.add_argument("--quick", action="store_true", help="5 seeds, windows only")
    ap.add_argument("--window", help="only the windows whose label contains this text")
    ap.add_argument("--full-tile-only", metavar="TILE", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.full_tile_only:
        print(json.dumps(full_tile(args.seeds, args.full_tile_only)))
        return 0
    seeds = list(range(5 if args.quick else args.seeds))
    # warm the JIT once so that no window pays the compilation
    compile_info = compile_cost()
    window_bench(seeds, args.ablation, args.window)
    if args.quick:
        return 0
    air_bench(seeds)
    moving_bench(seeds[:10])
    warm_replan_bench()
    for tile in FULL_TILES:
        print(f"\nfull tile {tile} (fresh process, {args.seeds} seeds):")
        res = subprocess.run([sys.executable, __file__, "--full-tile-only", tile, "--seeds", str(args.seeds)],
                             capture_output=True, text=True, cwd=REPO)
        if res.returncode != 0:
            print(res.stderr)
            return 1
        f = json.loads(res.stdout.strip().splitlines()[-1])
        print(f"  grid {f['shape'][0]}x{f['shape'][1]} x {f['res']:.1f} m, start-goal {f['dist_km']:.1f} km, "
              f"optimum {f['opt_len_km']:.1f} km over {f['cells']} cells")
        print(f"  build_problem {f['build_s']:.2f} s, cost-to-go (reverse Dijkstra) {f['h_s']:.2f} s, "
              f"A* {f['astar_s']:.2f} s, scipy dijkstra {f['scipy_s']:.2f} s (same cost: {f['scipy_same']})")
        print(f"  gdgaco first plan on the new problem (cost-to-go included) {f['first_plan_s']:.2f} s")
        print(_fmt("gdgaco default", f["summary"]) + " (later seeds reuse the cached cost-to-go)")
        print(f"  peak RSS: after loading the tile {f['rss_loaded_mb']:.0f} MB, after build + GDGACO "
              f"{f['rss_gdgaco_mb']:.0f} MB, + A* {f['rss_planned_mb']:.0f} MB, "
              f"+ scipy's CSR copy {f['rss_final_mb']:.0f} MB; "
              f"graph arrays {f['graph_mb']:.0f} MB; peak of the planner's own allocations (tracemalloc, "
              f"build_problem + first plan) {f['traced_peak_mb']:.0f} MB")
    print("\nfirst build + plan (100x100) in a fresh process: build_problem, gdgaco, astar (s)")
    for name, c in (("numba cache present", compile_info), ("empty numba cache", compile_cost(cold=True))):
        extra = sum(c["first"]) - sum(c["second"])
        print(f"  {name:<20} import {c['import_s']:.2f}; first {c['first'][0]:.3f} {c['first'][1]:.3f} "
              f"{c['first'][2]:.3f}; second {c['second'][0]:.4f} {c['second'][1]:.4f} {c['second'][2]:.4f}; "
              f"extra on first use {extra:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
