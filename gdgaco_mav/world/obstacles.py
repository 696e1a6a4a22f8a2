"""Static and moving obstacles in the local frame (metres, seconds; z = altitude AMSL).

Every obstacle answers ``signed_distance(x, y, z)``: the distance in metres from point(s) to its
surface, negative inside. Arrays broadcast, so a planner can evaluate a whole grid at once.
Shapes with an altitude range (cylinder, box, polygon) extend from ``z_min_m`` to ``z_max_m``;
by default from -inf to +inf, i.e. a no-go area at any height. A moving obstacle is a sphere (or,
with ``height_m`` set, a vertical cylinder) at constant velocity from its position at ``t0_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Union

import numpy as np

ArrayLike = Union[float, np.ndarray]
_INF = math.inf


def _vertical_gap(z: np.ndarray, z_min: float, z_max: float) -> np.ndarray:
    """Signed vertical distance to a slab [z_min, z_max]: negative inside."""
    return np.maximum(z_min - z, z - z_max)


def _combine(horizontal: np.ndarray, vertical: np.ndarray) -> np.ndarray:
    """Signed distance of a prism from its horizontal and vertical signed distances."""
    outside = np.hypot(np.maximum(horizontal, 0.0), np.maximum(vertical, 0.0))
    inside = np.minimum(np.maximum(horizontal, vertical), 0.0)
    return outside + inside


def _check_finite(**values: float) -> None:
    for name, v in values.items():
        if not math.isfinite(v):
            raise ValueError(f"{name} must be finite, got {v!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class Cylinder:
    """Vertical cylinder (tower, tree, no-fly circle)."""

    x_m: float
    y_m: float
    radius_m: float
    z_min_m: float = -_INF
    z_max_m: float = _INF
    id: str = ""

    def __post_init__(self) -> None:
        _check_finite(x_m=self.x_m, y_m=self.y_m, radius_m=self.radius_m)
        if self.radius_m <= 0 or not self.z_min_m < self.z_max_m:
            raise ValueError("cylinder: need radius_m > 0 and z_min_m < z_max_m")

    def signed_distance(self, x: ArrayLike, y: ArrayLike, z: ArrayLike = 0.0) -> np.ndarray:
        h = np.hypot(np.asarray(x) - self.x_m, np.asarray(y) - self.y_m) - self.radius_m
        return _combine(h, _vertical_gap(np.asarray(z, dtype=float), self.z_min_m, self.z_max_m))


@dataclass(frozen=True, slots=True, kw_only=True)
class Sphere:
    x_m: float
    y_m: float
    z_m: float
    radius_m: float
    id: str = ""

    def __post_init__(self) -> None:
        _check_finite(x_m=self.x_m, y_m=self.y_m, z_m=self.z_m, radius_m=self.radius_m)
        if self.radius_m <= 0:
            raise ValueError("sphere: need radius_m > 0")

    def signed_distance(self, x: ArrayLike, y: ArrayLike, z: ArrayLike = 0.0) -> np.ndarray:
        d = np.sqrt((np.asarray(x) - self.x_m) ** 2 + (np.asarray(y) - self.y_m) ** 2
                    + (np.asarray(z, dtype=float) - self.z_m) ** 2)
        return d - self.radius_m


@dataclass(frozen=True, slots=True, kw_only=True)
class Box:
    """Axis-aligned box (building block) in the local frame."""

    x_min_m: float
    y_min_m: float
    x_max_m: float
    y_max_m: float
    z_min_m: float = -_INF
    z_max_m: float = _INF
    id: str = ""

    def __post_init__(self) -> None:
        _check_finite(x_min_m=self.x_min_m, y_min_m=self.y_min_m, x_max_m=self.x_max_m, y_max_m=self.y_max_m)
        if not (self.x_min_m < self.x_max_m and self.y_min_m < self.y_max_m and self.z_min_m < self.z_max_m):
            raise ValueError("box: need min < max on every axis")

    def signed_distance(self, x: ArrayLike, y: ArrayLike, z: ArrayLike = 0.0) -> np.ndarray:
        dx = np.maximum(self.x_min_m - np.asarray(x), np.asarray(x) - self.x_max_m)
        dy = np.maximum(self.y_min_m - np.asarray(y), np.asarray(y) - self.y_max_m)
        h = _combine(dx, dy)
        return _combine(h, _vertical_gap(np.asarray(z, dtype=float), self.z_min_m, self.z_max_m))


@dataclass(frozen=True, slots=True, kw_only=True)
class Polygon:
    """A no-go area: simple polygon (x, y vertices in metres, either winding) with a height range."""

    vertices_m: tuple[tuple[float, float], ...]
    z_min_m: float = -_INF
    z_max_m: float = _INF
    id: str = ""

    def __post_init__(self) -> None:
        if len(self.vertices_m) < 3:
            raise ValueError("polygon: need at least 3 vertices")
        for vx, vy in self.vertices_m:
            _check_finite(vertex_x=vx, vertex_y=vy)
        if not self.z_min_m < self.z_max_m:
            raise ValueError("polygon: need z_min_m < z_max_m")

    def signed_distance(self, x: ArrayLike, y: ArrayLike, z: ArrayLike = 0.0) -> np.ndarray:
        px = np.asarray(x, dtype=float)
        py = np.asarray(y, dtype=float)
        px, py = np.broadcast_arrays(px, py)
        v = np.asarray(self.vertices_m, dtype=float)
        a = v
        b = np.roll(v, -1, axis=0)
        dist = np.full(px.shape, np.inf)
        inside = np.zeros(px.shape, dtype=bool)
        for (ax, ay), (bx, by) in zip(a, b):
            ex, ey = bx - ax, by - ay
            t = np.clip(((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey), 0.0, 1.0)
            dist = np.minimum(dist, np.hypot(px - (ax + t * ex), py - (ay + t * ey)))
            crosses = (ay > py) != (by > py)
            with np.errstate(divide="ignore", invalid="ignore"):
                x_cross = ax + (py - ay) * ex / (by - ay)
            inside ^= crosses & (px < x_cross)
        h = np.where(inside, -dist, dist)
        return _combine(h, _vertical_gap(np.asarray(z, dtype=float), self.z_min_m, self.z_max_m))


@dataclass(frozen=True, slots=True, kw_only=True)
class MovingObstacle:
    """An obstacle at constant velocity: at ``t0_s`` it is at (x, y, z) and moves at (vx, vy, vz).

    Without ``height_m`` it is a sphere of ``radius_m``; with it, a vertical cylinder of that
    height centred on z (a ground vehicle, a person).
    """

    id: str
    x_m: float
    y_m: float
    z_m: float
    vx_m_s: float
    vy_m_s: float
    vz_m_s: float = 0.0
    radius_m: float = 1.0
    t0_s: float = 0.0
    height_m: float | None = None

    def __post_init__(self) -> None:
        _check_finite(x_m=self.x_m, y_m=self.y_m, z_m=self.z_m, vx_m_s=self.vx_m_s, vy_m_s=self.vy_m_s,
                      vz_m_s=self.vz_m_s, radius_m=self.radius_m, t0_s=self.t0_s)
        if self.radius_m <= 0:
            raise ValueError("moving obstacle: need radius_m > 0")
        if self.height_m is not None and not self.height_m > 0:
            raise ValueError("moving obstacle: height_m must be > 0")

    @property
    def speed_m_s(self) -> float:
        return math.sqrt(self.vx_m_s ** 2 + self.vy_m_s ** 2 + self.vz_m_s ** 2)

    def position_at(self, t_s: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Predicted (x, y, z) at time(s) ``t_s`` (constant-velocity prediction)."""
        dt = np.asarray(t_s, dtype=float) - self.t0_s
        return self.x_m + self.vx_m_s * dt, self.y_m + self.vy_m_s * dt, self.z_m + self.vz_m_s * dt

    def signed_distance_at(self, t_s: ArrayLike, x: ArrayLike, y: ArrayLike, z: ArrayLike = 0.0) -> np.ndarray:
        """Signed distance from point(s) to the obstacle where it will be at time(s) ``t_s``."""
        ox, oy, oz = self.position_at(t_s)
        if self.height_m is None:
            d = np.sqrt((np.asarray(x) - ox) ** 2 + (np.asarray(y) - oy) ** 2 + (np.asarray(z, dtype=float) - oz) ** 2)
            return d - self.radius_m
        h = np.hypot(np.asarray(x) - ox, np.asarray(y) - oy) - self.radius_m
        half = self.height_m / 2.0
        v = np.abs(np.asarray(z, dtype=float) - oz) - half
        return _combine(h, v)


StaticObstacle = Union[Cylinder, Sphere, Box, Polygon]
Obstacle = Union[Cylinder, Sphere, Box, Polygon, MovingObstacle]


def static_signed_distance(obstacles: "list[StaticObstacle] | tuple[StaticObstacle, ...]",
                           x: ArrayLike, y: ArrayLike, z: ArrayLike = 0.0) -> np.ndarray:
    """Signed distance (m) from point(s) to the nearest of ``obstacles``; +inf when there are none."""
    out = np.full(np.broadcast(np.asarray(x), np.asarray(y), np.asarray(z)).shape, np.inf)
    for ob in obstacles:
        out = np.minimum(out, ob.signed_distance(x, y, z))
    return out
