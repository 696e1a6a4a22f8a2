"""Terrain loading benchmark: full SRTM3 and SRTM1 tiles → local grid at native resolution.

Each case runs in a fresh subprocess that reports its own wall time for ``load_terrain`` (first
call, then best of the repeats) and its peak resident memory (``ru_maxrss`` of the process,
imports included). Targets (issue 2): SRTM3 ≤ 2 s, SRTM1 ≤ 10 s, peak memory < 500 MB.

There is no SRTM1 tile in ../shared/data: the SRTM1 case synthesises ``N50E008.hgt`` at
3601×3601 (int16 big-endian, the real SRTM1 layout and name) in a temporary directory by
bilinear resampling of the real SRTM3 tile N50E008 (voids kept as voids).

Run: ``.venv/bin/python benchmarks/bench_terrain.py`` (needs ../shared/data).
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "srtm3"
REPEATS = 3


def _peak_rss_mb() -> float:
    """Peak resident memory of this process: VmHWM (per address space, so a parent's peak does not
    leak in across fork+exec as it does for ``ru_maxrss`` on Linux), else ru_maxrss."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _child(paths: list[str]) -> None:
    from gdgaco_mav.geo import load_terrain

    base_mb = _peak_rss_mb()  # after imports
    times = []
    rss_mb = 0.0
    for i in range(REPEATS):
        t0 = time.perf_counter()
        t = load_terrain(paths)
        times.append(time.perf_counter() - t0)
        if i == 0:  # peak of one load in a fresh process (imports included)
            rss_mb = _peak_rss_mb()
        shape, res, voids = t.shape, t.resolution_m, t.voids_filled
        if i == 0:
            from gdgaco_mav.geo.slope import slope_deg

            t0 = time.perf_counter()
            slope_deg(t)
            slope_s = time.perf_counter() - t0
        del t
    print(json.dumps({"first_s": times[0], "best_s": min(times), "peak_rss_mb": rss_mb,
                      "import_rss_mb": base_mb, "slope_s": slope_s, "shape": list(shape), "resolution_m": res, "voids": voids}))


def synth_srtm1(src: Path, out_dir: Path) -> Path:
    """SRTM3 tile → a same-named SRTM1-sized tile (3601², int16 big-endian) by bilinear resampling."""
    from scipy import ndimage

    z = np.fromfile(src, dtype=">i2").reshape(1201, 1201)
    void = z == -32768
    zf = np.where(void, 0, z).astype(np.float32)
    coords = np.linspace(0, 1200, 3601)
    rr, cc = np.meshgrid(coords, coords, indexing="ij")
    up = ndimage.map_coordinates(zf, [rr, cc], order=1)
    vup = ndimage.map_coordinates(void.astype(np.float32), [rr, cc], order=0) > 0.5
    out = np.where(vup, -32768, np.round(up)).astype(">i2")
    path = out_dir / src.name
    out.tofile(path)
    return path


def _run_case(name: str, paths: list[Path]) -> dict:
    proc = subprocess.run([sys.executable, __file__, "--child", *map(str, paths)],
                          capture_output=True, text=True, check=True)
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    print(f"{name:28s} first {res['first_s']:.2f} s  best {res['best_s']:.2f} s  "
          f"peak RSS {res['peak_rss_mb']:.0f} MB (imports {res['import_rss_mb']:.0f})  grid {res['shape'][0]}x{res['shape'][1]} "
          f"@ {res['resolution_m']:.1f} m  voids {res['voids']}  slope_deg {res['slope_s']:.2f} s")
    return res


def bench_octree(shared: Path) -> None:
    """Memory of the occupancy representations for one 1000×1000×32 volume at 30 m.

    (a) obstacle volumes in the air (300 towers, 30 no-fly spheres, 20 restricted boxes, random
    but seeded) in the linear octree; (b) the 2.5-D terrain of N50E008 (30 km square at 30 m,
    every voxel whose centre is below the ground occupied) in the same octree, against the dense
    bool, bit-packed and int16-heightmap forms of the same volume.
    """
    from gdgaco_mav.geo import load_terrain
    from gdgaco_mav.geo.octree import Octree

    res, n, nz = 30.0, 1000, 32
    dense_b, packed_b, height_b = n * n * nz, n * n * nz // 8, n * n * 2
    rng = np.random.default_rng(7)
    t = Octree.covering((0, 0, 0), (n * res, n * res, nz * res), res)
    t0 = time.perf_counter()
    for _ in range(300):
        t.insert_cylinder(rng.uniform(0, n * res), rng.uniform(0, n * res), rng.uniform(15, 60), 0.0,
                          rng.uniform(100, 300))
    for _ in range(30):
        t.insert_sphere((rng.uniform(0, n * res), rng.uniform(0, n * res), rng.uniform(0, 600)),
                        rng.uniform(200, 1000))
    for _ in range(20):
        x, y = rng.uniform(0, n * res, 2)
        w, h = rng.uniform(500, 2000, 2)
        t.insert_box((x, y, 0), (x + w, y + h, rng.uniform(150, 500)))
    t_ins = time.perf_counter() - t0
    t0 = time.perf_counter()
    win = t.dense_window((0.0, n * res, 0.0), (nz, n, n), res)
    t_win = time.perf_counter() - t0
    print(f"octree, air obstacles (350 shapes), {n}x{n}x{nz} voxels @ {res:g} m: insert {t_ins:.2f} s, "
          f"{t.n_cubes} cubes {t.cubes_per_level()[:6]}, nbytes {t.nbytes / 1e6:.2f} MB; "
          f"dense_window of the whole volume {t_win:.2f} s ({win.mean():.1%} occupied)")
    print(f"  dense bool {dense_b / 1e6:.1f} MB, bit-packed {packed_b / 1e6:.1f} MB, "
          f"int16 heightmap {height_b / 1e6:.1f} MB")
    terr = load_terrain(shared / "N50E008.hgt", start_goal=((50.3, 8.4), (50.3, 8.4)),
                        margin_m=n * res / 2, resolution_m=res)
    h = terr.elevation_m[:n, :n] - terr.elevation_m.min() + res  # ground above the volume's floor
    kmax = np.clip(np.floor(h / res + 0.5).astype(np.int64), 0, nz)  # voxels with centre below ground
    rows, cols = np.nonzero(kmax > 0)
    reps = kmax[rows, cols]
    iz = np.arange(reps.sum()) - np.repeat(np.cumsum(reps) - reps, reps)
    ix, iy = np.repeat(cols, reps), np.repeat(n - 1 - rows, reps)
    g = Octree.covering((0, 0, 0), (n * res, n * res, nz * res), res)
    t0 = time.perf_counter()
    g.insert_leaves(ix, iy, iz)
    print(f"octree, 2.5-D terrain N50E008 ({terr.shape[0]}x{terr.shape[1]} @ {res:g} m, relief "
          f"{float(np.ptp(terr.elevation_m)):.0f} m, {reps.sum() / dense_b:.1%} of the volume solid): "
          f"{g.n_cubes} cubes, nbytes {g.nbytes / 1e6:.2f} MB (build {time.perf_counter() - t0:.1f} s)"
          f" vs int16 heightmap {height_b / 1e6:.1f} MB")


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        _child(sys.argv[2:])
        return 0
    if len(sys.argv) > 1 and sys.argv[1] == "--clearance-child":
        name, tile, start, goal, vehicle, resolution = json.loads(sys.argv[2])
        print(json.dumps(_clearance_child(name, tile, tuple(start), tuple(goal), vehicle, resolution)))
        return 0
    if len(sys.argv) > 1 and sys.argv[1] == "--build-child":
        print(json.dumps(_build_child(sys.argv[2], sys.argv[3])))
        return 0
    if not SHARED.is_dir():
        print(f"skipped: {SHARED} not found")
        return 0
    if len(sys.argv) > 1 and sys.argv[1] == "--clearance":
        res = float(sys.argv[2]) if len(sys.argv) > 2 else None
        print(f"copter/ugv missions, A*, clearance measured on the raw .hgt (resolution {res or 'native'})")
        bench_clearance(res)
        return 0
    if len(sys.argv) > 1 and sys.argv[1] == "--build":
        bench_build()
        return 0
    if not SHARED.is_dir():
        print(f"skipped: {SHARED} not found")
        return 0
    print(f"load_terrain, native resolution; {REPEATS} calls per fresh process (first, best);"
          " peak RSS = VmHWM after the first call")
    _run_case("SRTM3 N50E008 (1201^2)", [SHARED / "N50E008.hgt"])
    _run_case("SRTM3 N50E008+N50E009", [SHARED / "N50E008.hgt", SHARED / "N50E009.hgt"])
    _run_case("SRTM3 S33E018 (278 voids)", [SHARED / "S33E018.hgt"])
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        p = synth_srtm1(SHARED / "N50E008.hgt", Path(tmp))
        print(f"(synthesised SRTM1 {p.name}, {p.stat().st_size} bytes, in {time.perf_counter() - t0:.1f} s)")
        _run_case("SRTM1 N50E008 (3601^2, synth)", [p])
    bench_octree(SHARED)
    return 0



# --- clearance against the source DEM (issue 11) ---------------------------------------------
#: copter missions on held-out mountain tiles and over voids, and a rover on a steep start
CLEARANCE_CASES = (
    ("copter White Mountains", "N44W072", (44.22, -71.40), (44.30, -71.25), "copter"),
    ("copter Everest/Khumbu", "N27E086", (27.86, 86.70), (27.93, 86.80), "copter"),
    ("copter Everest, long", "N27E086", (27.80, 86.60), (27.98, 86.88), "copter"),
    ("copter Taunus voids", "N50E008", (50.03, 8.52), (50.06, 8.64), "copter"),
    ("copter West Coast voids", "S33E018", (-32.70, 18.53), (-32.78, 18.63), "copter"),
    ("ugv White Mountains, steep start", "N44W072", (44.2775, -71.29073), (44.25916, -71.34407), "ugv"),
)


def _hgt_sampler(path: Path):
    """Independent of the product: the raw .hgt (numpy) and pyproj's geodesy. Returns
    f(lat, lon) -> (bilinear with samples touching a void skipped (NaN), nearest pixel, void)."""
    z = np.fromfile(path, dtype=">i2").reshape(1201, 1201).astype(float)
    void = z == -32768
    name = path.name
    lat0 = int(name[1:3]) * (1 if name[0] in "Nn" else -1)
    lon0 = int(name[4:7]) * (1 if name[3] in "Ee" else -1)

    def sample(lat, lon):
        fr = (lat0 + 1 - lat) * 1200.0
        fc = (lon - lon0) * 1200.0
        r0 = np.clip(np.floor(fr).astype(int), 0, 1199)
        c0 = np.clip(np.floor(fc).astype(int), 0, 1199)
        tr, tc = fr - r0, fc - c0
        corners = [z[r0, c0], z[r0, c0 + 1], z[r0 + 1, c0], z[r0 + 1, c0 + 1]]
        vd = void[r0, c0] | void[r0, c0 + 1] | void[r0 + 1, c0] | void[r0 + 1, c0 + 1]
        bil = (corners[0] * (1 - tc) + corners[1] * tc) * (1 - tr) + (corners[2] * (1 - tc) + corners[3] * tc) * tr
        bil = np.where(vd, np.nan, bil)
        rn = np.clip(np.floor(fr + 0.5).astype(int), 0, 1200)
        cn = np.clip(np.floor(fc + 0.5).astype(int), 0, 1200)
        near = np.where(void[rn, cn], np.nan, z[rn, cn])
        return bil, near, vd

    return sample


def _source_clearance(xyz: np.ndarray, frame, sampler, step_m: float = 5.0):
    """Least height of a route above the raw source (bilinear, nearest) and metres over voids."""
    import pyproj

    crs = (f"+proj=aeqd +lat_0={frame.origin_lat_deg!r} +lon_0={frame.origin_lon_deg!r} +x_0=0 +y_0=0 "
           "+datum=WGS84 +units=m +no_defs")
    inv = pyproj.Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    worst_b = worst_n = np.inf
    void_m = 0.0
    below = 0
    for p, q in zip(xyz[:-1], xyz[1:]):
        h = float(np.hypot(*(q[:2] - p[:2])))
        s = np.linspace(0, 1, max(2, int(h / step_m) + 1))
        x, y, alt = (p[k] + (q[k] - p[k]) * s for k in range(3))
        lon, lat = inv.transform(x, y)
        bil, near, vd = sampler(np.asarray(lat), np.asarray(lon))
        cb, cn = np.nanmin(alt - bil) if np.isfinite(bil).any() else np.inf, np.nanmin(alt - near)
        worst_b, worst_n = min(worst_b, cb), min(worst_n, cn)
        below += int(cb < 20.0 - 1e-6)
        void_m += h * float(vd.mean())
    return worst_b, worst_n, below, void_m


def _clearance_child(name: str, tile: str, start, goal, vehicle: str, resolution: float | None) -> dict:
    import dataclasses

    from gdgaco_mav.config import load_vehicle
    from gdgaco_mav.geo import load_terrain
    from gdgaco_mav.plan import build_problem, plan
    from gdgaco_mav.plan.waypoints import path_to_waypoints

    path = SHARED / f"{tile}.hgt"
    prof = load_vehicle(vehicle)
    t0 = time.perf_counter()
    terr = load_terrain([path], start_goal=(start, goal), margin_m=2000.0, resolution_m=resolution)
    load_s = time.perf_counter() - t0
    sx, sy, _ = terr.frame.to_local(*start)
    gx, gy, _ = terr.frame.to_local(*goal)
    t0 = time.perf_counter()
    p = build_problem(terr, prof, (float(sx), float(sy)), (float(gx), float(gy)))
    build_s = time.perf_counter() - t0
    r = plan(p, planner="astar")
    out = dict(case=name, vehicle=vehicle, grid=list(terr.shape), res_m=round(terr.resolution_m, 1),
               load_s=round(load_s, 3), build_s=round(build_s, 3), status=r.status.value, reason=r.reason)
    if r.ok:
        t0 = time.perf_counter()
        route = path_to_waypoints(r.xyz_m, terrain=terr, profile=prof, start_xy=(float(sx), float(sy)),
                                  goal_xy=(float(gx), float(gy)))
        out.update(wp_s=round(time.perf_counter() - t0, 3), plan_s=round(r.plan_time_s, 3),
                   length_m=round(route.length_m, 1), energy_kj=round(route.energy_j / 1000, 1),
                   waypoints=route.n_waypoints, reported_min_agl_m=round(route.min_agl_m, 2), safe=route.safe,
                   reported_void_m=round(getattr(route, "void_length_m", float("nan")), 1),
                   max_slope_deg=round(route.max_slope_deg, 1))
        if prof.is_air:
            b, n, below, void_m = _source_clearance(route.xyz_m, terr.frame, _hgt_sampler(path))
            out.update(src_bilinear_min_agl_m=round(b, 2), src_nearest_min_agl_m=round(n, 2),
                       segments_below_min_agl=below, n_segments=route.n_waypoints - 1, void_m=round(void_m, 1))
        else:
            from gdgaco_mav.geo.slope import slope_deg

            r0, c0 = terr.latlon_to_cell(*start)
            out.update(start_cell_steepest_of_8_deg=round(float(slope_deg(terr)[r0, c0]), 1))
    out["peak_rss_mb"] = round(_peak_rss_mb(), 0)
    return out


def bench_clearance(resolution: float | None = None) -> list[dict]:
    """Each case in a fresh process (numba cache warm): one JSON row per case."""
    rows = []
    for case in CLEARANCE_CASES:
        arg = json.dumps([*case, resolution])
        proc = subprocess.run([sys.executable, __file__, "--clearance-child", arg], capture_output=True, text=True)
        if proc.returncode != 0:
            rows.append(dict(case=case[0], error=proc.stderr.strip().splitlines()[-1]))
        else:
            rows.append(json.loads(proc.stdout.strip().splitlines()[-1]))
        print(json.dumps(rows[-1]), flush=True)
    return rows


def _build_child(tile: str, vehicle: str) -> dict:
    from gdgaco_mav.config import load_vehicle
    from gdgaco_mav.geo import load_terrain
    from gdgaco_mav.plan import build_problem

    terr = load_terrain([SHARED / f"{tile}.hgt"])
    prof = load_vehicle(vehicle)
    ny, nx = terr.shape
    s = tuple(float(v) for v in terr.cell_center_xy(5, 5))
    g = tuple(float(v) for v in terr.cell_center_xy(ny - 6, nx - 6))
    times, cpu = [], []
    for _ in range(REPEATS + 1):
        t0, c0 = time.perf_counter(), time.process_time()
        build_problem(terr, prof, s, g)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    # CPU seconds too: on a machine shared with other jobs wall time measures the queue
    return dict(tile=tile, vehicle=vehicle, grid=[ny, nx], first_s=round(times[0], 3),
                best_s=round(min(times[1:]), 3), first_cpu_s=round(cpu[0], 3), best_cpu_s=round(min(cpu[1:]), 3),
                peak_rss_mb=round(_peak_rss_mb(), 0))


def bench_build() -> None:
    """build_problem on full SRTM3 tiles (UGV graph, 8-connected), fresh process, numba cache warm."""
    for tile in ("N50E008", "N44W072", "N27E086"):
        proc = subprocess.run([sys.executable, __file__, "--build-child", tile, "ugv"], capture_output=True,
                              text=True, check=True)
        print(proc.stdout.strip().splitlines()[-1], flush=True)


if __name__ == "__main__":
    sys.exit(main())
