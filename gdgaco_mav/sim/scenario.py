"""Scenario files: terrain, vehicle, start, goal, obstacles and the closed-loop settings in one TOML.

The format is documented in ``docs/scenarios.md`` (examples in ``config/scenarios/``). Loading
(:func:`load_scenario`) reads and validates the file only; :meth:`Scenario.materialise` loads the
terrain and the vehicle profile, converts every obstacle to the terrain's local frame and applies
the obstacle-speed mode of the run (uniform 0.5 m/s, random 0.5–1.2 m/s as in the paper's Table 6,
or the scripted velocities of the file). Obstacle tables have exactly the form of an obstacle
file (:mod:`gdgaco_mav.world.obstacle_file`), so one can be pasted into the other.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

import numpy as np

from gdgaco_mav.config import PlannerParams, ThreatParams, VehicleProfile, load_vehicle
from gdgaco_mav.errors import ConfigError, WorldFileError
from gdgaco_mav.geo.terrain import Terrain
from gdgaco_mav.world.obstacle_file import (KINDS, MAX_SPEED_M_S, MovingSpec, ObstacleSpec, materialise,
                                            parse_obstacle_tables, parse_obstacles)
from gdgaco_mav.world.obstacles import MovingObstacle, StaticObstacle
from gdgaco_mav.world.tomlfile import Table, TomlDoc, table

SpeedMode = Literal["uniform", "random", "scripted"]
_SPEED_MODES = ("uniform", "random", "scripted")
_TABLES = ("scenario", "terrain", "start", "goal", "threat", "replan", "planner") + KINDS


@dataclass(frozen=True, slots=True, kw_only=True)
class ReplanSettings:
    """When and how the closed loop re-plans."""

    enabled: bool = True
    warm_start: bool = True  #: start from the previous pheromone
    min_interval_s: float = 2.0  #: no new re-plan sooner than this after the last one
    time_budget_s: float = 1.0  #: planner budget per re-plan (simulated time does not advance)
    iterations: int = 0  #: planner iterations per re-plan (0 = the [planner] setting)
    ants: int = 0  #: ants per re-plan (0 = the [planner] setting)
    stall_iterations: int = 0  #: stop a re-plan after this many iterations without gain (0 = [planner])

    def __post_init__(self) -> None:
        if self.min_interval_s < 0 or self.time_budget_s <= 0 or min(self.iterations, self.ants,
                                                                     self.stall_iterations) < 0:
            raise ValueError("min_interval_s >= 0, time_budget_s > 0 and iterations/ants/stall_iterations >= 0 "
                             "required")

    def planner_params(self, base: PlannerParams) -> PlannerParams:
        """``base`` with this section's re-plan overrides."""
        changes = {k: getattr(self, k) for k in ("iterations", "ants", "stall_iterations") if getattr(self, k)}
        return dataclasses.replace(base, **changes) if changes else base


#: most simulation ticks one run may take (max_time_s / tick_s), checked when the file is read
MAX_TICKS = 50_000


@dataclass(frozen=True, slots=True, kw_only=True)
class Scenario:
    """A validated scenario file (geodetic; nothing loaded yet)."""

    path: Path
    name: str
    description: str = ""
    seed: int = 0
    vehicle: str = "ugv"  #: shipped profile name, or a path (resolved against the scenario file)
    planner: str = "gdgaco"
    terrain_files: tuple[Path, ...]
    bounds_wgs84: tuple[float, float, float, float] | None = None
    margin_m: float = 2000.0
    resolution_m: float | None = None
    start_lat_lon: tuple[float, float]
    goal_lat_lon: tuple[float, float]
    obstacles: tuple[ObstacleSpec, ...] = ()
    tick_s: float = 1.0
    max_time_s: float = 3600.0
    obstacle_speed: SpeedMode = "scripted"
    uniform_speed_m_s: float = 0.5
    random_speed_m_s: tuple[float, float] = (0.5, 1.2)
    threat: ThreatParams = field(default_factory=ThreatParams)
    replan: ReplanSettings = field(default_factory=ReplanSettings)
    planner_params: PlannerParams = field(default_factory=PlannerParams)

    @property
    def moving_specs(self) -> tuple[MovingSpec, ...]:
        return tuple(s for s in self.obstacles if isinstance(s, MovingSpec))

    @property
    def static_specs(self) -> tuple[ObstacleSpec, ...]:
        return tuple(s for s in self.obstacles if not isinstance(s, MovingSpec))

    def moving_for_run(self, rng: np.random.Generator) -> tuple[MovingSpec, ...]:
        """The moving obstacles with this run's speeds (the obstacle-speed mode applied)."""
        specs = self.moving_specs
        if self.obstacle_speed == "uniform":
            return tuple(s.with_horizontal_speed(self.uniform_speed_m_s) for s in specs)
        if self.obstacle_speed == "random":
            lo, hi = self.random_speed_m_s
            return tuple(s.with_horizontal_speed(float(rng.uniform(lo, hi))) for s in specs)
        return specs

    def load_terrain(self) -> Terrain:
        from gdgaco_mav.geo import load_terrain  # rasterio: imported only when terrain is needed

        if self.bounds_wgs84 is not None:
            return load_terrain(self.terrain_files, bounds_wgs84=self.bounds_wgs84, resolution_m=self.resolution_m)
        return load_terrain(self.terrain_files, start_goal=(self.start_lat_lon, self.goal_lat_lon),
                            margin_m=self.margin_m, resolution_m=self.resolution_m)

    def load_profile(self) -> VehicleProfile:
        try:
            return load_vehicle(self.vehicle)
        except ConfigError as exc:
            raise WorldFileError(f"{self.path}: [scenario] vehicle: {exc}") from None

    def materialise(self, *, seed: int | None = None, terrain: Terrain | None = None) -> "ScenarioWorld":
        """Load terrain and vehicle, convert obstacles to the local frame, apply the speed mode.

        ``seed`` (default: the scenario's) draws the random obstacle speeds; ``terrain`` reuses an
        already loaded grid (several runs of one scenario).
        """
        rng = np.random.default_rng(self.seed if seed is None else seed)
        terrain = terrain if terrain is not None else self.load_terrain()
        frame = terrain.frame
        moving_specs = self.moving_for_run(rng)
        static = materialise(self.static_specs, frame, terrain)
        moving = materialise(moving_specs, frame, terrain)
        sx, sy, _ = frame.to_local(*self.start_lat_lon)
        gx, gy, _ = frame.to_local(*self.goal_lat_lon)
        for what, (lat, lon) in (("start", self.start_lat_lon), ("goal", self.goal_lat_lon)):
            try:
                terrain.latlon_to_cell(lat, lon, what=what)
            except ValueError as exc:
                raise WorldFileError(f"{self.path}: [{what}]: {exc}") from None
        return ScenarioWorld(scenario=self, terrain=terrain, profile=self.load_profile(),
                             start_xy=(float(sx), float(sy)), goal_xy=(float(gx), float(gy)),
                             static_obstacles=static,  # type: ignore[arg-type]
                             moving_obstacles=moving, moving_specs=moving_specs)  # type: ignore[arg-type]


@dataclass(frozen=True, slots=True, kw_only=True)
class TrafficState:
    """Where one moving obstacle is at a time, at the WGS84 edge (what an ADS-B emitter would send)."""

    id: str
    icao_address: int | None
    callsign: str
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float  #: ground traffic (no altitude in the file): the terrain height under it
    heading_deg: float  #: course over ground, clockwise from north
    speed_m_s: float  #: horizontal
    climb_m_s: float  #: vertical, positive up
    radius_m: float


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class ScenarioWorld:
    """A scenario made concrete for one run: terrain, profile, local start/goal and obstacles."""

    scenario: Scenario
    terrain: Terrain
    profile: VehicleProfile
    start_xy: tuple[float, float]
    goal_xy: tuple[float, float]
    static_obstacles: tuple[StaticObstacle, ...]
    moving_obstacles: tuple[MovingObstacle, ...]
    moving_specs: tuple[MovingSpec, ...]

    @property
    def obstacles(self) -> tuple:
        return self.static_obstacles + self.moving_obstacles

    def traffic_at(self, t_s: float) -> list[TrafficState]:
        """Every moving obstacle's state at simulated time ``t_s`` (the fake autopilot's ADS-B)."""
        out = []
        frame = self.terrain.frame
        for ob, spec in zip(self.moving_obstacles, self.moving_specs):
            x, y, z = (float(v) for v in ob.position_at(t_s))
            if ob.height_m is not None and math.isinf(ob.height_m):
                z = float(self.terrain.height_at(x, y))
            lat, lon, _ = frame.to_geodetic(x, y)
            out.append(TrafficState(id=ob.id, icao_address=spec.icao_address, callsign=spec.callsign,
                                    lat_deg=float(lat), lon_deg=float(lon), alt_amsl_m=z,
                                    heading_deg=spec.heading_deg, speed_m_s=spec.horizontal_speed_m_s,
                                    climb_m_s=ob.vz_m_s, radius_m=ob.radius_m))
        return out


# --- loading ------------------------------------------------------------------------------
def _build_located(t: Table, cls: type) -> Any:
    """Build a flat frozen dataclass of float/int/bool/str/Literal fields from a located table."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.name != "source"}
    t.check_keys(names)
    kw: dict[str, Any] = {}
    for key in t.values:
        tp = hints[key]
        if get_origin(tp) in (typing.Union, types.UnionType):  # "float | None": a value given is the type
            tp = next(a for a in get_args(tp) if a is not type(None))
        if tp is float:
            kw[key] = t.float(key)
        elif tp is bool:
            kw[key] = t.bool(key, False)
        elif tp is int:
            kw[key] = t.int(key)
        elif tp is str:
            kw[key] = t.str(key)
        elif get_origin(tp) is Literal:
            kw[key] = t.str(key, choices=tuple(get_args(tp)))
        else:  # pragma: no cover - a field type this helper does not know is a bug
            raise TypeError(f"{cls.__name__}.{key}: unsupported type {tp!r}")
    try:
        return cls(**kw)
    except ValueError as exc:
        raise t.error(None, str(exc)) from None


def _point(doc: TomlDoc, name: str) -> tuple[float, float]:
    t = table(doc, name, required=True)
    t.check_keys({"lat_deg", "lon_deg"})
    return (t.float("lat_deg", required=True, lo=-90.0, hi=90.0),  # type: ignore[return-value]
            t.float("lon_deg", required=True, lo=-180.0, hi=180.0))


def _float_list(t: Table, key: str, n: int) -> tuple[float, ...] | None:
    v = t.values.get(key)
    if v is None:
        return None
    if (not isinstance(v, list) or len(v) != n
            or any(isinstance(a, bool) or not isinstance(a, (int, float)) or not math.isfinite(a) for a in v)):
        raise t.error(key, f"expected a list of {n} finite numbers, got {repr(v)[:40]}")
    return tuple(float(a) for a in v)


def _resolve(base: Path, name: str) -> Path:
    p = Path(name).expanduser()
    return p if p.is_absolute() else (base / p)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (nothing is loaded from the terrain files yet).

    :raises WorldFileError: unknown tables or keys, bad values, missing files — naming file,
        line and key.
    """
    doc = TomlDoc.read(path)
    p = doc.path
    base = p.parent
    for key in doc.data:
        if key not in _TABLES:
            line = doc.line_of(key, -1) or doc.line_of(key, 0) or doc.line_of("", -1, key)
            raise WorldFileError(f"{p}{':' + str(line) if line else ''}: {key}: unknown table or key "
                                 f"(known: {', '.join(_TABLES)})")

    sc = table(doc, "scenario", required=True)
    sc.check_keys({"name", "description", "seed", "vehicle", "planner", "tick_s", "max_time_s",
                   "obstacle_speed", "uniform_speed_m_s", "random_speed_m_s", "obstacle_files"})
    vehicle = sc.str("vehicle", "ugv")
    if vehicle.endswith(".toml") or "/" in vehicle:  # type: ignore[union-attr]
        vpath = _resolve(base, vehicle)  # type: ignore[arg-type]
        if not vpath.is_file():
            raise sc.error("vehicle", f"no such vehicle profile {vpath}")
        vehicle = str(vpath)
    rnd = _float_list(sc, "random_speed_m_s", 2) or (0.5, 1.2)
    if not 0 < rnd[0] <= rnd[1] <= MAX_SPEED_M_S:
        raise sc.error("random_speed_m_s", f"need 0 < low <= high <= {MAX_SPEED_M_S:g}, got {list(rnd)}")

    te = table(doc, "terrain", required=True)
    te.check_keys({"files", "bounds_wgs84", "margin_m", "resolution_m"})
    files = te.values.get("files")
    if isinstance(files, str):
        files = [files]
    if not files or not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        raise te.error("files" if "files" in te.values else None,
                       "files: expected a list of DEM file names (relative to the scenario file)")
    tpaths = tuple(_resolve(base, f) for f in files)
    for f in tpaths:
        if not f.exists():
            raise te.error("files", f"no such DEM file {f}")
    bounds = _float_list(te, "bounds_wgs84", 4)
    if bounds is not None and not (bounds[0] < bounds[2] and bounds[1] < bounds[3]):
        raise te.error("bounds_wgs84", "expected [west, south, east, north] with west < east and south < north")

    obstacles = list(parse_obstacle_tables(doc))
    extra = sc.values.get("obstacle_files", [])
    if isinstance(extra, str):
        extra = [extra]
    if not isinstance(extra, list) or not all(isinstance(f, str) for f in extra):
        raise sc.error("obstacle_files", "expected a list of obstacle file names")
    for f in extra:
        obstacles.extend(parse_obstacles(_resolve(base, f)))
    ids = [o.id for o in obstacles]
    dup = next((i for i in ids if ids.count(i) > 1), None)
    if dup is not None:
        raise sc.error("obstacle_files", f"obstacle id {dup!r} given twice (in the scenario and an obstacle file)")

    speed_mode = sc.str("obstacle_speed", "scripted", choices=_SPEED_MODES)
    scen = Scenario(
        path=p, name=sc.str("name", p.stem) or p.stem, description=sc.str("description", "") or "",
        seed=sc.int("seed", 0, lo=0, hi=2**63 - 1), vehicle=vehicle,  # type: ignore[arg-type]
        planner=sc.str("planner", "gdgaco", choices=("gdgaco", "astar")),  # type: ignore[arg-type]
        terrain_files=tpaths, bounds_wgs84=bounds,  # type: ignore[arg-type]
        margin_m=te.float("margin_m", 2000.0, lo=0.0),  # type: ignore[arg-type]
        resolution_m=te.float("resolution_m", None, lo=0.0, lo_open=True),
        start_lat_lon=_point(doc, "start"), goal_lat_lon=_point(doc, "goal"), obstacles=tuple(obstacles),
        # a tick shorter than 50 ms or a run longer than two days is not a scenario but a hang
        # (tick_s = 1e-9 ran on silently): refused up front, as is more than MAX_TICKS ticks
        tick_s=sc.float("tick_s", 1.0, lo=0.05, hi=60.0),  # type: ignore[arg-type]
        max_time_s=sc.float("max_time_s", 3600.0, lo=0.0, lo_open=True, hi=172_800.0),  # type: ignore[arg-type]
        obstacle_speed=speed_mode,  # type: ignore[arg-type]
        uniform_speed_m_s=sc.float("uniform_speed_m_s", 0.5, lo=0.0, lo_open=True, hi=MAX_SPEED_M_S),  # type: ignore[arg-type]
        random_speed_m_s=rnd,  # type: ignore[arg-type]
        threat=_build_located(table(doc, "threat"), ThreatParams),
        replan=_build_located(table(doc, "replan"), ReplanSettings),
        planner_params=_build_located(table(doc, "planner"), PlannerParams),
    )
    if scen.max_time_s / scen.tick_s > MAX_TICKS:
        raise sc.error("tick_s", f"max_time_s / tick_s = {scen.max_time_s / scen.tick_s:.0f} ticks, at most "
                                 f"{MAX_TICKS} (raise tick_s or lower max_time_s)")
    if speed_mode != "scripted":
        for m in scen.moving_specs:
            if m.horizontal_speed_m_s == 0.0:
                raise WorldFileError(f"{m.where}: at rest, so obstacle_speed = {speed_mode!r} has no course "
                                     "to apply its speed to (give a heading)")
    return scen
