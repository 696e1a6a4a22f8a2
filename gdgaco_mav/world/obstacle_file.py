"""Obstacle files (TOML, positions in WGS84) → obstacles in the local frame.

The format is documented in ``docs/scenarios.md``. In short, arrays of tables::

    [[cylinder]]   id, lat_deg, lon_deg, radius_m, [bottom_*/top_*]
    [[sphere]]     id, lat_deg, lon_deg, alt_amsl_m | alt_agl_m, radius_m
    [[box]]        id, south_deg, west_deg, north_deg, east_deg, [bottom_*/top_*]
    [[polygon]]    id, vertices = [[lat, lon], ...], [bottom_*/top_*]   (a no-go area)
    [[moving]]     id | icao_address, lat_deg, lon_deg, [alt_amsl_m | alt_agl_m],
                   vx_m_s + vy_m_s | heading_deg + speed_m_s, [vz_m_s], radius_m,
                   [height_m], [start_time_s], [callsign]

Altitudes are metres above mean sea level (``*_amsl_m``) or above the terrain (``*_agl_m``,
resolved with the terrain: a point against the terrain under it; a bottom against the lowest and
a top against the highest terrain under the footprint). A vertical range left out is unbounded,
so a shape without ``bottom``/``top`` is a no-go area at any height. A moving obstacle without an
altitude is a column at any height (ground traffic, people); with one it is a sphere, or with
``height_m`` a vertical cylinder of that height centred on the altitude.

Parsing (:func:`parse_obstacles`) gives geodetic *specs* that keep the file and line they came
from; :func:`materialise` turns specs into the :mod:`gdgaco_mav.world.obstacles` shapes.
The scenario loader reuses both on the same tables.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Union

import numpy as np

from gdgaco_mav.config import ThreatParams, TrafficParams
from gdgaco_mav.errors import WorldFileError
from gdgaco_mav.geo.frame import LocalFrame
from gdgaco_mav.world.obstacles import Box, Cylinder, MovingObstacle, Obstacle, Polygon, Sphere
from gdgaco_mav.world.tomlfile import Table, TomlDoc, check_latlon, tables

if TYPE_CHECKING:
    from gdgaco_mav.geo.terrain import Terrain

_RANGE_KEYS = frozenset({"bottom_amsl_m", "bottom_agl_m", "top_amsl_m", "top_agl_m"})
KINDS = ("cylinder", "sphere", "box", "polygon", "moving")

# --- what an obstacle file may say (plausibility, the same bounds as traffic reports) -------
_TRAFFIC, _THREAT = TrafficParams(), ThreatParams()
#: altitudes AMSL (and bottoms/tops) a file may give: those of a plausible traffic report
ALT_AMSL_RANGE_M = (_TRAFFIC.min_altitude_m, _TRAFFIC.max_altitude_m)
#: heights above the terrain: from a cellar to the top of the airspace
ALT_AGL_RANGE_M = (-1_000.0, _TRAFFIC.max_altitude_m)
#: fastest moving obstacle (horizontal and vertical), as for traffic reports
MAX_SPEED_M_S = _THREAT.max_plausible_speed_m_s
#: largest radius / height of one shape (a no-go area larger than this is a box or a polygon)
MAX_RADIUS_M = 100_000.0
#: when a moving obstacle may be at its given position: within a day of the mission start
START_TIME_RANGE_S = (-86_400.0, 86_400.0)
#: vertices of one polygon (the self-intersection check is quadratic)
MAX_VERTICES = 2_000
#: an obstacle this far outside the terrain is a typing error (a sign, swapped lat/lon)
MAX_OFF_TERRAIN_M = 100_000.0


@dataclass(frozen=True, slots=True, kw_only=True)
class VerticalRange:
    """Bottom and top of a shape: each AMSL, AGL or unbounded (None)."""

    bottom_amsl_m: float | None = None
    bottom_agl_m: float | None = None
    top_amsl_m: float | None = None
    top_agl_m: float | None = None

    @property
    def needs_terrain(self) -> bool:
        return self.bottom_agl_m is not None or self.top_agl_m is not None

    def resolve(self, ground_min_m: float, ground_max_m: float) -> tuple[float, float]:
        lo = -math.inf
        hi = math.inf
        if self.bottom_amsl_m is not None:
            lo = self.bottom_amsl_m
        elif self.bottom_agl_m is not None:
            lo = ground_min_m + self.bottom_agl_m
        if self.top_amsl_m is not None:
            hi = self.top_amsl_m
        elif self.top_agl_m is not None:
            hi = ground_max_m + self.top_agl_m
        return lo, hi


@dataclass(frozen=True, slots=True, kw_only=True)
class CylinderSpec:
    id: str
    lat_deg: float
    lon_deg: float
    radius_m: float
    vertical: VerticalRange
    where: str = ""


@dataclass(frozen=True, slots=True, kw_only=True)
class SphereSpec:
    id: str
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float | None
    alt_agl_m: float | None
    radius_m: float
    where: str = ""


@dataclass(frozen=True, slots=True, kw_only=True)
class BoxSpec:
    id: str
    south_deg: float
    west_deg: float
    north_deg: float
    east_deg: float
    vertical: VerticalRange
    where: str = ""


@dataclass(frozen=True, slots=True, kw_only=True)
class PolygonSpec:
    id: str
    vertices_deg: tuple[tuple[float, float], ...]  #: (lat, lon) pairs
    vertical: VerticalRange
    where: str = ""


@dataclass(frozen=True, slots=True, kw_only=True)
class MovingSpec:
    """A moving obstacle as the file gives it: velocity east/north/up in m/s."""

    id: str
    icao_address: int | None
    callsign: str
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float | None
    alt_agl_m: float | None
    vx_m_s: float  #: east
    vy_m_s: float  #: north
    vz_m_s: float  #: up
    radius_m: float
    height_m: float | None
    start_time_s: float
    where: str = ""

    @property
    def horizontal_speed_m_s(self) -> float:
        return math.hypot(self.vx_m_s, self.vy_m_s)

    @property
    def heading_deg(self) -> float:
        """Course over ground, degrees clockwise from north."""
        return math.degrees(math.atan2(self.vx_m_s, self.vy_m_s)) % 360.0

    def with_horizontal_speed(self, speed_m_s: float) -> "MovingSpec":
        """The same obstacle on the same course at another horizontal speed."""
        h = self.horizontal_speed_m_s
        if h == 0.0:
            raise WorldFileError(f"{self.where}: a moving obstacle at rest has no course to give a speed to")
        k = speed_m_s / h
        return replace(self, vx_m_s=self.vx_m_s * k, vy_m_s=self.vy_m_s * k)


ObstacleSpec = Union[CylinderSpec, SphereSpec, BoxSpec, PolygonSpec, MovingSpec]


# --- parsing ------------------------------------------------------------------------------
def _vertical(t: Table) -> VerticalRange:
    for end in ("bottom", "top"):
        if t.has(f"{end}_amsl_m") and t.has(f"{end}_agl_m"):
            raise t.error(f"{end}_agl_m", f"give {end}_amsl_m or {end}_agl_m, not both")
    lo, hi = ALT_AMSL_RANGE_M
    glo, ghi = ALT_AGL_RANGE_M
    vr = VerticalRange(bottom_amsl_m=t.float("bottom_amsl_m", lo=lo, hi=hi),
                       bottom_agl_m=t.float("bottom_agl_m", lo=glo, hi=ghi),
                       top_amsl_m=t.float("top_amsl_m", lo=lo, hi=hi), top_agl_m=t.float("top_agl_m", lo=glo, hi=ghi))
    if vr.bottom_amsl_m is not None and vr.top_amsl_m is not None and not vr.bottom_amsl_m < vr.top_amsl_m:
        raise t.error("top_amsl_m", "must be above bottom_amsl_m")
    if vr.bottom_agl_m is not None and vr.top_agl_m is not None and not vr.bottom_agl_m < vr.top_agl_m:
        raise t.error("top_agl_m", "must be above bottom_agl_m")
    return vr


def _id(t: Table, default: str) -> str:
    return t.str("id", default, name=True)  # type: ignore[return-value]


def _radius(t: Table) -> float:
    return t.float("radius_m", required=True, lo=0.0, lo_open=True, hi=MAX_RADIUS_M)  # type: ignore[return-value]


def _lat(t: Table, key: str = "lat_deg") -> float:
    return t.float(key, required=True, lo=-90.0, hi=90.0)  # type: ignore[return-value]


def _lon(t: Table, key: str = "lon_deg") -> float:
    return t.float(key, required=True, lo=-180.0, hi=180.0)  # type: ignore[return-value]


def _point_alt(t: Table, *, required: bool) -> tuple[float | None, float | None]:
    if t.has("alt_amsl_m") and t.has("alt_agl_m"):
        raise t.error("alt_agl_m", "give alt_amsl_m or alt_agl_m, not both")
    amsl = t.float("alt_amsl_m", lo=ALT_AMSL_RANGE_M[0], hi=ALT_AMSL_RANGE_M[1])
    agl = t.float("alt_agl_m", lo=ALT_AGL_RANGE_M[0], hi=ALT_AGL_RANGE_M[1])
    if required and amsl is None and agl is None:
        raise t.error(None, "alt_amsl_m or alt_agl_m: missing required key")
    return amsl, agl


def _parse_cylinder(t: Table) -> CylinderSpec:
    t.check_keys({"id", "lat_deg", "lon_deg", "radius_m"} | _RANGE_KEYS)
    return CylinderSpec(id=_id(t, f"cylinder{t.index + 1}"), lat_deg=_lat(t), lon_deg=_lon(t),
                        radius_m=_radius(t), vertical=_vertical(t), where=t.where())


def _parse_sphere(t: Table) -> SphereSpec:
    t.check_keys({"id", "lat_deg", "lon_deg", "alt_amsl_m", "alt_agl_m", "radius_m"})
    amsl, agl = _point_alt(t, required=True)
    return SphereSpec(id=_id(t, f"sphere{t.index + 1}"), lat_deg=_lat(t), lon_deg=_lon(t), alt_amsl_m=amsl,
                      alt_agl_m=agl, radius_m=_radius(t), where=t.where())


def _parse_box(t: Table) -> BoxSpec:
    t.check_keys({"id", "south_deg", "west_deg", "north_deg", "east_deg"} | _RANGE_KEYS)
    s, n = _lat(t, "south_deg"), _lat(t, "north_deg")
    w, e = _lon(t, "west_deg"), _lon(t, "east_deg")
    if not s < n:
        raise t.error("north_deg", f"must be north of south_deg ({n} <= {s})")
    if not w < e:
        raise t.error("east_deg", f"must be east of west_deg ({e} <= {w}; boxes across the antimeridian are not supported)")
    return BoxSpec(id=_id(t, f"box{t.index + 1}"), south_deg=s, west_deg=w, north_deg=n, east_deg=e,
                   vertical=_vertical(t), where=t.where())


def _parse_polygon(t: Table) -> PolygonSpec:
    t.check_keys({"id", "vertices"} | _RANGE_KEYS)
    raw = t.values.get("vertices")
    if raw is None:
        raise t.error(None, "vertices: missing required key ([[lat_deg, lon_deg], ...])")
    if not isinstance(raw, list) or len(raw) < 3:
        raise t.error("vertices", "expected at least 3 [lat_deg, lon_deg] pairs")
    if len(raw) > MAX_VERTICES:
        raise t.error("vertices", f"{len(raw)} vertices, at most {MAX_VERTICES}")
    verts = tuple(check_latlon(t, "vertices", v) for v in raw)
    if len(verts) > 3 and verts[0] == verts[-1]:
        verts = verts[:-1]  # a closed ring: drop the repeated vertex
    if len(set(verts)) < 3:
        raise t.error("vertices", "need at least 3 distinct vertices")
    problem = ring_problem(verts)
    if problem:
        raise t.error("vertices", problem)
    return PolygonSpec(id=_id(t, f"polygon{t.index + 1}"), vertices_deg=verts, vertical=_vertical(t),
                       where=t.where())


_MOVING_KEYS = frozenset({"id", "icao_address", "callsign", "lat_deg", "lon_deg", "alt_amsl_m", "alt_agl_m",
                          "vx_m_s", "vy_m_s", "vz_m_s", "heading_deg", "speed_m_s", "radius_m", "height_m",
                          "start_time_s"})


def _parse_moving(t: Table) -> MovingSpec:
    t.check_keys(_MOVING_KEYS)
    icao = t.int("icao_address", lo=0, hi=0xFFFFFF)
    ident = t.str("id", name=True)
    if ident is None and icao is None:
        raise t.error(None, "id or icao_address: missing required key")
    if ident is None:
        ident = f"{icao:06X}"
    callsign = t.str("callsign", "") or ""
    if len(callsign) > 8 or not callsign.isascii():
        raise t.error("callsign", f"at most 8 ASCII characters, got {callsign!r}")
    amsl, agl = _point_alt(t, required=False)
    has_xy = t.has("vx_m_s") or t.has("vy_m_s")
    has_hs = t.has("heading_deg") or t.has("speed_m_s")
    if has_xy and has_hs:
        raise t.error("heading_deg" if t.has("heading_deg") else "speed_m_s",
                      "give vx_m_s/vy_m_s or heading_deg/speed_m_s, not both")
    if has_xy:
        for k in ("vx_m_s", "vy_m_s"):
            if not t.has(k):
                raise t.error(None, f"{k}: missing required key (vx_m_s and vy_m_s go together)")
        vx = t.float("vx_m_s", lo=-MAX_SPEED_M_S, hi=MAX_SPEED_M_S)
        vy = t.float("vy_m_s", lo=-MAX_SPEED_M_S, hi=MAX_SPEED_M_S)
    elif has_hs:
        for k in ("heading_deg", "speed_m_s"):
            if not t.has(k):
                raise t.error(None, f"{k}: missing required key (heading_deg and speed_m_s go together)")
        hdg = math.radians(t.float("heading_deg", lo=0.0, hi=360.0))  # type: ignore[arg-type]
        spd = t.float("speed_m_s", lo=0.0, hi=MAX_SPEED_M_S)
        vx, vy = spd * math.sin(hdg), spd * math.cos(hdg)  # type: ignore[operator]
    else:
        raise t.error(None, "velocity: give vx_m_s and vy_m_s, or heading_deg and speed_m_s")
    if math.hypot(vx, vy) > MAX_SPEED_M_S:  # type: ignore[arg-type]
        raise t.error("vy_m_s", f"horizontal speed {math.hypot(vx, vy):g} m/s above {MAX_SPEED_M_S:g} m/s")  # type: ignore[arg-type]
    height = t.float("height_m", lo=0.0, lo_open=True, hi=ALT_AMSL_RANGE_M[1] - ALT_AMSL_RANGE_M[0])
    if height is not None and amsl is None and agl is None:
        raise t.error("height_m", "needs alt_amsl_m or alt_agl_m (without an altitude the obstacle spans all heights)")
    return MovingSpec(id=ident, icao_address=icao, callsign=callsign, lat_deg=_lat(t), lon_deg=_lon(t),
                      alt_amsl_m=amsl, alt_agl_m=agl, vx_m_s=float(vx), vy_m_s=float(vy),  # type: ignore[arg-type]
                      vz_m_s=t.float("vz_m_s", 0.0, lo=-MAX_SPEED_M_S, hi=MAX_SPEED_M_S),  # type: ignore[arg-type]
                      radius_m=_radius(t), height_m=height,
                      start_time_s=t.float("start_time_s", 0.0, lo=START_TIME_RANGE_S[0], hi=START_TIME_RANGE_S[1]),  # type: ignore[arg-type]
                      where=t.where())


_PARSERS = {"cylinder": _parse_cylinder, "sphere": _parse_sphere, "box": _parse_box,
            "polygon": _parse_polygon, "moving": _parse_moving}


def parse_obstacle_tables(doc: TomlDoc) -> tuple[ObstacleSpec, ...]:
    """The obstacle specs of ``doc``'s ``[[cylinder]]``...``[[moving]]`` tables, in file order."""
    found: list[tuple[int, ObstacleSpec]] = []
    seen: dict[str, str] = {}
    for kind in KINDS:
        for t in tables(doc, kind):
            spec = _PARSERS[kind](t)
            if spec.id in seen:
                raise t.error("id", f"duplicate id {spec.id!r} (first at {seen[spec.id]})")
            seen[spec.id] = t.where()
            found.append((t.line or 0, spec))
    found.sort(key=lambda p: p[0])
    return tuple(s for _, s in found)


def parse_obstacles(path: str | Path) -> tuple[ObstacleSpec, ...]:
    """Read an obstacle file into geodetic specs; every table must be an obstacle kind."""
    doc = TomlDoc.read(path)
    for key in doc.data:
        if key not in KINDS:
            line = doc.line_of(key, -1) or doc.line_of(key, 0) or doc.line_of("", -1, key)
            raise WorldFileError(f"{doc.path}{':' + str(line) if line else ''}: {key}: unknown table "
                                 f"(known: {', '.join(f'[[{k}]]' for k in KINDS)})")
    return parse_obstacle_tables(doc)


def ring_problem(vertices_deg: "tuple[tuple[float, float], ...]") -> str:
    """Why a polygon ring (lat, lon pairs, not closed) is not a simple polygon, or ``""``.

    Two edges that are not neighbours must not touch, and the ring must enclose an area: a
    bow tie or a figure eight has no inside that the planner and the checker agree on. Tested
    on a local equirectangular projection (exact enough for areas a vehicle plans around).
    """
    v = np.asarray(vertices_deg, dtype=float)
    lat0 = math.radians(float(v[:, 0].mean()))
    xy = np.column_stack([v[:, 1] * math.cos(lat0), v[:, 0]])  # degrees of latitude as the unit
    a, b = xy, np.roll(xy, -1, axis=0)
    n = len(xy)
    def cross(o: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        return (p[..., 0] - o[..., 0]) * (q[..., 1] - o[..., 1]) - (p[..., 1] - o[..., 1]) * (q[..., 0] - o[..., 0])

    for i in range(n - 2):
        j = np.arange(i + 2, n if i > 0 else n - 1)  # edges that do not share a vertex with edge i
        if j.size == 0:
            continue
        c, d = a[j], b[j]
        d1, d2 = cross(a[i], b[i], c), cross(a[i], b[i], d)
        d3, d4 = cross(c, d, a[i]), cross(c, d, b[i])
        hit = (((d1 > 0) & (d2 < 0)) | ((d1 < 0) & (d2 > 0))) & (((d3 > 0) & (d4 < 0)) | ((d3 < 0) & (d4 > 0)))
        touch = (d1 == 0) | (d2 == 0) | (d3 == 0) | (d4 == 0)
        if touch.any():  # collinear or touching: check the bounding boxes overlap
            lo = np.minimum(c, d)
            hi = np.maximum(c, d)
            ilo, ihi = np.minimum(a[i], b[i]), np.maximum(a[i], b[i])
            overlap = np.all((lo <= ihi) & (hi >= ilo), axis=1)
            hit |= touch & overlap
        if hit.any():
            k = int(j[np.argmax(hit)])
            return f"the polygon crosses itself (edge {i + 1} and edge {k + 1})"
    area2 = float(np.sum(a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]))
    extent = float(np.ptp(xy, axis=0).max())
    if abs(area2) <= 1e-12 * max(extent, 1e-9) ** 2:
        return "the vertices enclose no area (collinear)"
    return ""


# --- to the local frame -------------------------------------------------------------------
def _ground(terrain: "Terrain | None", x: np.ndarray, y: np.ndarray, where: str, key: str) -> tuple[float, float]:
    if terrain is None:
        raise WorldFileError(f"{where}: {key} needs terrain to resolve (give altitudes as *_amsl_m instead)")
    h = np.asarray(terrain.height_at(x, y), dtype=float)
    return float(h.min()), float(h.max())


def _footprint_samples(xs: np.ndarray, ys: np.ndarray, n: int = 12) -> tuple[np.ndarray, np.ndarray]:
    gx, gy = np.meshgrid(np.linspace(xs.min(), xs.max(), n), np.linspace(ys.min(), ys.max(), n))
    return np.concatenate([xs, gx.ravel()]), np.concatenate([ys, gy.ravel()])


def _range(vr: VerticalRange, terrain: "Terrain | None", xs: np.ndarray, ys: np.ndarray, where: str) -> tuple[float, float]:
    if not vr.needs_terrain:
        return vr.resolve(0.0, 0.0)
    lo, hi = _ground(terrain, xs, ys, where, "bottom_agl_m/top_agl_m")
    z0, z1 = vr.resolve(lo, hi)
    if not z0 < z1:
        raise WorldFileError(f"{where}: resolved bottom {z0:.1f} m is not below top {z1:.1f} m AMSL")
    return z0, z1


def materialise_one(spec: ObstacleSpec, frame: LocalFrame, terrain: "Terrain | None" = None) -> Obstacle:
    """One spec → its obstacle in ``frame`` (altitudes AGL resolved with ``terrain``)."""
    try:
        if isinstance(spec, CylinderSpec):
            x, y, _ = frame.to_local(spec.lat_deg, spec.lon_deg)
            ang = np.linspace(0.0, 2 * math.pi, 16, endpoint=False)
            xs = np.append(float(x) + spec.radius_m * np.cos(ang), float(x))
            ys = np.append(float(y) + spec.radius_m * np.sin(ang), float(y))
            z0, z1 = _range(spec.vertical, terrain, xs, ys, spec.where)
            return Cylinder(id=spec.id, x_m=float(x), y_m=float(y), radius_m=spec.radius_m, z_min_m=z0, z_max_m=z1)
        if isinstance(spec, SphereSpec):
            x, y, _ = frame.to_local(spec.lat_deg, spec.lon_deg)
            if spec.alt_amsl_m is not None:
                z = spec.alt_amsl_m
            else:
                z = _ground(terrain, np.asarray([x]), np.asarray([y]), spec.where, "alt_agl_m")[0] + spec.alt_agl_m
            return Sphere(id=spec.id, x_m=float(x), y_m=float(y), z_m=float(z), radius_m=spec.radius_m)
        if isinstance(spec, BoxSpec):
            lat = np.array([spec.south_deg, spec.south_deg, spec.north_deg, spec.north_deg])
            lon = np.array([spec.west_deg, spec.east_deg, spec.east_deg, spec.west_deg])
            xs, ys, _ = frame.to_local(lat, lon)
            z0, z1 = _range(spec.vertical, terrain, *_footprint_samples(xs, ys), spec.where)
            return Box(id=spec.id, x_min_m=float(xs.min()), y_min_m=float(ys.min()), x_max_m=float(xs.max()),
                       y_max_m=float(ys.max()), z_min_m=z0, z_max_m=z1)
        if isinstance(spec, PolygonSpec):
            lat = np.array([v[0] for v in spec.vertices_deg])
            lon = np.array([v[1] for v in spec.vertices_deg])
            xs, ys, _ = frame.to_local(lat, lon)
            z0, z1 = _range(spec.vertical, terrain, *_footprint_samples(xs, ys), spec.where)
            return Polygon(id=spec.id, vertices_m=tuple((float(a), float(b)) for a, b in zip(xs, ys)),
                           z_min_m=z0, z_max_m=z1)
        if isinstance(spec, MovingSpec):
            x, y, _ = frame.to_local(spec.lat_deg, spec.lon_deg)
            height = spec.height_m
            if spec.alt_amsl_m is not None:
                z = spec.alt_amsl_m
            elif spec.alt_agl_m is not None:
                z = _ground(terrain, np.asarray([x]), np.asarray([y]), spec.where, "alt_agl_m")[0] + spec.alt_agl_m
            else:
                z, height = 0.0, math.inf  # a column at every height
            return MovingObstacle(id=spec.id, x_m=float(x), y_m=float(y), z_m=float(z), vx_m_s=spec.vx_m_s,
                                  vy_m_s=spec.vy_m_s, vz_m_s=spec.vz_m_s, radius_m=spec.radius_m,
                                  t0_s=spec.start_time_s, height_m=height)
    except ValueError as exc:
        if isinstance(exc, WorldFileError):
            raise
        raise WorldFileError(f"{spec.where}: {exc}") from None
    raise TypeError(f"not an obstacle spec: {spec!r}")  # a bug, not user input


def _check_near_terrain(spec: ObstacleSpec, ob: Obstacle, terrain: "Terrain") -> None:
    """An obstacle more than MAX_OFF_TERRAIN_M outside the terrain is a typing error."""
    x0, y0, x1, y1 = terrain.bounds_local
    if isinstance(ob, Box):
        cx, cy = (ob.x_min_m + ob.x_max_m) / 2, (ob.y_min_m + ob.y_max_m) / 2
        r = math.hypot(ob.x_max_m - ob.x_min_m, ob.y_max_m - ob.y_min_m) / 2
    elif isinstance(ob, Polygon):
        vs = np.asarray(ob.vertices_m)
        cx, cy = (float(vs[:, 0].min()) + float(vs[:, 0].max())) / 2, (float(vs[:, 1].min()) + float(vs[:, 1].max())) / 2
        r = float(np.hypot(vs[:, 0] - cx, vs[:, 1] - cy).max())
    else:
        cx, cy, r = ob.x_m, ob.y_m, ob.radius_m  # type: ignore[union-attr]
    dx = max(x0 - cx, 0.0, cx - x1)
    dy = max(y0 - cy, 0.0, cy - y1)
    off = math.hypot(dx, dy) - r
    if not off <= MAX_OFF_TERRAIN_M:
        raise WorldFileError(f"{spec.where}: the obstacle lies {off / 1000:.0f} km outside the terrain "
                             f"(more than {MAX_OFF_TERRAIN_M / 1000:g} km: check its latitude/longitude)")


def materialise(specs: "tuple[ObstacleSpec, ...] | list[ObstacleSpec]", frame: LocalFrame,
                terrain: "Terrain | None" = None) -> tuple[Obstacle, ...]:
    """Specs → obstacles; with ``terrain``, one far outside it is refused (:data:`MAX_OFF_TERRAIN_M`)."""
    out = []
    for spec in specs:
        ob = materialise_one(spec, frame, terrain)
        if terrain is not None:
            _check_near_terrain(spec, ob, terrain)
        out.append(ob)
    return tuple(out)


def load_obstacles(path: str | Path, frame: LocalFrame, terrain: "Terrain | None" = None) -> tuple[Obstacle, ...]:
    """Read an obstacle file and convert it to ``frame`` (see the module docstring for the format).

    Bad input raises :class:`~gdgaco_mav.errors.WorldFileError` naming the file, line and key.
    """
    return materialise(parse_obstacles(path), frame, terrain)
