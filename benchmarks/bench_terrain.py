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


if __name__ == "__main__":
    sys.exit(main())
