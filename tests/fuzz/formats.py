"""The file formats the product reads, as fuzz targets with the product's promises.

Each target takes the bytes of one file, writes them to a scratch file with the right
extension and reads it through the product's own reader. The promise is the same for all:

* either a typed error (:class:`~gdgaco_mav.errors.GdgacoError`) whose text is one line that
  names the file, or a result every number of which is finite and within the bounds the format
  allows (a mission passes ``validate_items`` and reads back equal after writing, obstacles are
  finite shapes, a scenario's ticks are bounded, a DEM gives a finite height grid);
* never another exception, never a hang.

Used by ``tests/fuzz/test_file_fuzz.py`` (hypothesis, a short run in ``make test``) and by
``tests/fuzz/run_fuzz.py`` (``make fuzz``: atheris, coverage-guided, or hypothesis with many
examples). ``SEEDS`` are real files of each format (the shipped missions, obstacle files,
scenarios, config and DEM crop), the starting points of mutation.
"""

from __future__ import annotations

import atexit
import dataclasses
import math
import os
import shutil
import signal
import tempfile
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from gdgaco_mav.errors import GdgacoError

REPO = Path(__file__).resolve().parents[2]
#: a per-case watchdog: a case still running after this long is a hang, not a slow case
HANG_S = 60

_SCRATCH = Path(tempfile.mkdtemp(prefix="gdgaco-fuzz-"))
atexit.register(shutil.rmtree, _SCRATCH, ignore_errors=True)


class PromiseBroken(AssertionError):
    """The reader returned something it promised never to return."""


@contextmanager
def watchdog(seconds: int = HANG_S):
    """Raise PromiseBroken if the block runs longer than ``seconds`` (main thread only)."""
    def fire(signum, frame):  # noqa: ARG001
        raise PromiseBroken(f"no answer within {seconds} s: a hang")

    if hasattr(signal, "SIGALRM"):
        old = signal.signal(signal.SIGALRM, fire)
        signal.alarm(seconds)
    try:
        yield
    finally:
        if hasattr(signal, "SIGALRM"):
            signal.alarm(0)
            signal.signal(signal.SIGALRM, old)


def _scratch(name: str, data: bytes) -> Path:
    path = _SCRATCH / name
    path.write_bytes(data)
    return path


def _check_error(exc: GdgacoError, path: Path, *, names_file: bool = True) -> None:
    text = str(exc)
    if not text or "\n" in text:
        raise PromiseBroken(f"error text is not one line: {text!r}")
    if names_file and path.name not in text and str(path) not in text:
        raise PromiseBroken(f"error does not name the file: {text!r}")


def _finite(value: object, what: str) -> None:
    """Every float inside ``value`` (dataclasses, tuples, arrays) is finite."""
    if isinstance(value, bool) or value is None or isinstance(value, (str, int, Path)):
        return
    if isinstance(value, float):
        if not math.isfinite(value):
            raise PromiseBroken(f"{what} is {value}")
        return
    if isinstance(value, np.ndarray):
        if value.dtype.kind == "f" and not np.isfinite(value).all():
            raise PromiseBroken(f"{what} holds non-finite values")
        return
    if dataclasses.is_dataclass(value):
        for f in dataclasses.fields(value):
            _finite(getattr(value, f.name), f"{what}.{f.name}")
        return
    if isinstance(value, (tuple, list)):
        for i, v in enumerate(value):
            _finite(v, f"{what}[{i}]")


# --- targets --------------------------------------------------------------------------------
def _mission(data: bytes, suffix: str) -> bool:
    from gdgaco_mav.link.transfer import validate_items
    from gdgaco_mav.mission.files import read_mission, write_mission

    path = _scratch(f"m{suffix}", data)
    try:
        mission = read_mission(path)
    except GdgacoError as exc:
        _check_error(exc, path)
        return False
    try:  # upload's own check: what it refuses, it refuses in one line naming the file
        validate_items(mission.items, source=str(path))
    except GdgacoError as exc:
        _check_error(exc, path)
    for v in (mission.home_lat_deg, mission.home_lon_deg, mission.home_alt_amsl_m,
              mission.cruise_speed_m_s, mission.hover_speed_m_s):
        if not math.isfinite(v):
            raise PromiseBroken(f"mission home/speeds not finite: {mission}")
    for it in mission.items:
        if not math.isfinite(it.z):
            raise PromiseBroken(f"item {it.seq}: altitude {it.z}")
    back = read_mission(write_mission(_SCRATCH / f"back{suffix}", mission))
    if back.items != mission.items:
        raise PromiseBroken("a mission read from a file does not read back equal after writing")
    return True


def target_plan(data: bytes) -> bool:
    """QGroundControl ``.plan`` (JSON)."""
    return _mission(data, ".plan")


def target_wpl(data: bytes) -> bool:
    """QGC WPL 110 ``.waypoints``."""
    return _mission(data, ".waypoints")


def target_obstacles(data: bytes) -> bool:
    """Obstacle TOML, parsed and placed in a local frame."""
    from gdgaco_mav.geo.frame import LocalFrame
    from gdgaco_mav.world.obstacle_file import materialise, parse_obstacles

    path = _scratch("o.toml", data)
    try:
        specs = parse_obstacles(path)
        frame = LocalFrame(origin_lat_deg=50.08, origin_lon_deg=8.55)
        obstacles = materialise([s for s in specs if not _needs_terrain(s)], frame)
    except GdgacoError as exc:
        _check_error(exc, path)
        return False
    _finite(specs, "spec")
    for ob in obstacles:
        for f in dataclasses.fields(ob):
            v = getattr(ob, f.name)
            # unbounded vertical ranges and columns are +-inf on purpose; positions never are
            if f.name in ("z_min_m", "z_max_m", "height_m"):
                if isinstance(v, float) and math.isnan(v):
                    raise PromiseBroken(f"{ob.id}: {f.name} is NaN")
                continue
            _finite(v, f"{ob.id}.{f.name}")
    return True


def _needs_terrain(spec: object) -> bool:
    vr = getattr(spec, "vertical", None)
    return bool(getattr(spec, "alt_agl_m", None) is not None or (vr is not None and vr.needs_terrain))


def target_scenario(data: bytes) -> bool:
    """Scenario TOML (parsed and validated; the terrain is not read)."""
    from gdgaco_mav.sim.scenario import MAX_TICKS, load_scenario

    path = _scratch("s.toml", data)
    try:
        sc = load_scenario(path)
    except GdgacoError as exc:
        _check_error(exc, path)
        return False
    _finite((sc.margin_m, sc.tick_s, sc.max_time_s, sc.uniform_speed_m_s, sc.random_speed_m_s,
             sc.start_lat_lon, sc.goal_lat_lon, sc.obstacles), "scenario")
    if not (sc.tick_s > 0 and sc.max_time_s / sc.tick_s <= MAX_TICKS):
        raise PromiseBroken(f"unbounded run: tick_s {sc.tick_s}, max_time_s {sc.max_time_s}")
    return True


def target_config(data: bytes) -> bool:
    """A user configuration TOML over config/default.toml."""
    from gdgaco_mav.config import load_config

    path = _scratch("c.toml", data)
    try:
        cfg = load_config(path)
    except GdgacoError as exc:
        _check_error(exc, path)
        return False
    _finite(cfg, "config")
    return True


def target_dem(data: bytes) -> bool:
    """A GeoTIFF DEM (header and values), read onto the local grid."""
    from gdgaco_mav.geo.dem import load_terrain

    path = _scratch("d.tif", data)
    try:
        terrain = load_terrain([path], resolution_m=None)
    except GdgacoError as exc:
        # (terrain errors about the area -- "smaller than one cell" -- speak of "the files")
        _check_error(exc, path, names_file=False)
        return False
    if not np.isfinite(terrain.elevation_m).all():
        raise PromiseBroken("terrain holds non-finite heights")
    return True


#: each returns True when the file was accepted, False for a (checked) typed error
TARGETS: dict[str, Callable[[bytes], bool]] = {
    "plan": target_plan, "wpl": target_wpl, "obstacles": target_obstacles,
    "scenario": target_scenario, "config": target_config, "dem": target_dem,
}


def _seed_scenarios() -> list[bytes]:
    out = []
    for p in sorted((REPO / "config" / "scenarios").glob("taunus_*.toml")):
        text = p.read_text()
        # absolute paths, so the scratch copy finds the DEM and the obstacle files it names
        text = text.replace('"../../', f'"{REPO}/').replace("\"obstacles_", f"\"{p.parent}/obstacles_")
        out.append(text.encode())
    return out


def seeds(name: str) -> list[bytes]:
    """Real files of each format: the starting points of mutation."""
    if name == "plan":
        return [p.read_bytes() for p in sorted((REPO / "missions").glob("*.plan"))]
    if name == "wpl":
        return [p.read_bytes() for p in sorted((REPO / "missions").glob("*.waypoints"))]
    if name == "obstacles":
        return [(REPO / "missions" / "obstacles_taunus.toml").read_bytes()]
    if name == "scenario":
        return _seed_scenarios()
    if name == "config":
        return [(REPO / "config" / "default.toml").read_bytes(), b"[planner]\nants = 40\n[link]\nretries = 3\n"]
    if name == "dem":
        return [small_geotiff()]
    raise KeyError(name)


def small_geotiff(heights: np.ndarray | None = None, *, nodata: float | None = -32768.0,
                  dtype: str = "int16", pixel_deg: float = 1 / 1200, west: float = 8.5, north: float = 50.1) -> bytes:
    """A small GeoTIFF in EPSG:4326 (SRTM3-like pixels), as bytes."""
    import rasterio
    from affine import Affine

    if heights is None:
        y, x = np.mgrid[0:24, 0:24]
        heights = (200 + 3 * x + 2 * y).astype(dtype)
    path = _SCRATCH / f"seed-{os.getpid()}.tif"
    with rasterio.open(path, "w", driver="GTiff", width=heights.shape[1], height=heights.shape[0], count=1,
                       dtype=dtype, crs="EPSG:4326", transform=Affine(pixel_deg, 0.0, west, 0.0, -pixel_deg, north),
                       nodata=nodata) as dst:
        dst.write(heights.astype(dtype), 1)
    return path.read_bytes()


def run_case(name: str, data: bytes) -> bool:
    """One case of target ``name`` under the hang watchdog; True when the file was accepted."""
    with watchdog():
        return TARGETS[name](data)
