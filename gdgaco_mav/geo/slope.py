"""Slope (eq. 4 of the paper) and the traversability mask of §3.3.1.

* :func:`edge_slope` is eq. 4, θ(V_i, V_j) = h / pd: rise over planar run between two grid
  points. Sign convention: **positive uphill from i to j** (θ = (h_j − h_i) / pd). The paper's
  eq. 2 writes h = Z_i − Z_j; only the magnitude enters the band test, and the energy model
  needs "uphill positive", so we fix the sign that way.
* :func:`slope_deg` is the per-cell steepest slope: the largest |eq. 4| over the cell's 8
  neighbours (planar run = resolution, or resolution·√2 on diagonals; neighbours outside the grid
  are ignored), converted to degrees with atan. This is the slope an ant leaving the cell would
  meet on its steepest edge, i.e. the estimator consistent with the planner's 8-connected graph.
* :func:`traversable_mask` applies §3.3.1: cells whose slope is inside the vehicle's band
  ``[min_slope_deg, max_slope_deg]`` are "surpassing" (traversable, True); outside it they are
  "searching" (treated as obstacles, False). The paper writes the surpassing band with strict
  inequalities and the searching set as θ ∉ [z, z̄]; we read both edges as traversable (closed band)
  so a flat cell (0°) is traversable with ``min_slope_deg = 0``. The planner no longer uses this
  cell mask (it judges each edge as the rover meets it, :func:`ground_leg`); the ``terrain``
  command's summary and picture still do.
* :func:`ground_leg` is what a rover meets on a straight leg over the **source raster**: the grade
  between samples, eq. 4 end to end, the cross slope, voids (:class:`GroundLeg`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gdgaco_mav.geo.terrain import Terrain

#: the 8 neighbour offsets (drow, dcol)
NEIGHBOURS_8: tuple[tuple[int, int], ...] = (
    (-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))


def edge_slope(h_i_m: np.ndarray | float, h_j_m: np.ndarray | float,
               planar_m: np.ndarray | float) -> np.ndarray:
    """Eq. 4: rise over planar run from point i to point j (dimensionless, positive uphill i→j)."""
    return (np.asarray(h_j_m, dtype=float) - np.asarray(h_i_m, dtype=float)) / np.asarray(planar_m, dtype=float)


def slope_deg(terrain: Terrain | np.ndarray, resolution_m: float | None = None) -> np.ndarray:
    """Per-cell steepest slope in degrees: max over the 8 neighbours of atan(|eq. 4|).

    ``terrain`` is a :class:`Terrain` or a 2-D height array (then ``resolution_m`` is required).
    Returns float32 of the grid's shape; a 1×1 grid has slope 0.
    """
    if isinstance(terrain, Terrain):
        z = terrain.elevation_m
        res = terrain.resolution_m
    else:
        z = np.asarray(terrain)
        if resolution_m is None:
            raise ValueError("slope_deg of a bare array needs resolution_m")
        res = float(resolution_m)
    if z.ndim != 2:
        raise ValueError(f"heights must be 2-D, got shape {z.shape}")
    # float32 heights (a Terrain) stay float32: the difference of two float32 heights is exact
    # enough (< 1 mm); anything else is computed in float64
    zf = z if z.dtype == np.float32 else z.astype(np.float64, copy=False)
    ny, nx = zf.shape
    steepest = np.zeros((ny, nx), dtype=zf.dtype)
    inv_diag = zf.dtype.type(1.0 / math.sqrt(2.0))
    # each neighbour pair once: east, south, south-east, south-west differences, then credit both ends
    pairs = (
        ((slice(None), slice(1, None)), (slice(None), slice(None, -1)), 1),
        ((slice(1, None), slice(None)), (slice(None, -1), slice(None)), 1),
        ((slice(1, None), slice(1, None)), (slice(None, -1), slice(None, -1)), 0),
        ((slice(1, None), slice(None, -1)), (slice(None, -1), slice(1, None)), 0),
    )
    for a, b, straight in pairs:
        d = np.abs(zf[a] - zf[b])
        if not straight:
            d *= inv_diag
        if d.size:
            np.maximum(steepest[a], d, out=steepest[a])
            np.maximum(steepest[b], d, out=steepest[b])
    steepest /= zf.dtype.type(res)
    return np.degrees(np.arctan(steepest)).astype(np.float32, copy=False)


def _band(vehicle) -> tuple[float, float]:
    v = getattr(vehicle, "vehicle", vehicle)  # a VehicleProfile or its VehicleParams
    return float(v.min_slope_deg), float(v.max_slope_deg)


def traversable_mask(terrain_or_slope: Terrain | np.ndarray, vehicle) -> np.ndarray:
    """§3.3.1: True where the slope lies inside the vehicle's band ("surpassing"), else False.

    ``terrain_or_slope`` is a :class:`Terrain` (its :func:`slope_deg` is computed) or a slope
    array in degrees. ``vehicle`` is a :class:`~gdgaco_mav.config.VehicleParams` (or a
    ``VehicleProfile``, whose ``.vehicle`` is used).
    """
    lo, hi = _band(vehicle)
    s = slope_deg(terrain_or_slope) if isinstance(terrain_or_slope, Terrain) else np.asarray(terrain_or_slope)
    return (s >= lo) & (s <= hi)


@dataclass(frozen=True, slots=True, kw_only=True)
class GroundLeg:
    """What a rover meets driving straight from p to q over the source raster."""

    grade_max_deg: float  #: steepest grade between consecutive samples (eq. 4 at the source spacing)
    grade_end_deg: float  #: eq. 4 between the end points, magnitude
    cross_max_deg: float  #: steepest slope across the direction of travel (roll)
    void: bool  #: a sample's bilinear support holds a filled void

    def within(self, vehicle, *, use_void: bool | None = None) -> bool:
        """The §3.3.1 band on the grade, the roll limit, and (``void_policy = "unknown"``) no void."""
        v = getattr(vehicle, "vehicle", vehicle)
        lo, hi = _band(v)
        voids_block = (v.void_policy == "unknown") if use_void is None else use_void
        tol = 1e-3  # degrees: the planner's kernel decided its edges with the same samples (see ground_leg)
        return (self.grade_max_deg <= hi + tol and lo - tol <= self.grade_end_deg <= hi + tol
                and self.cross_max_deg <= float(v.max_cross_slope_deg) + tol and not (voids_block and self.void))


def ground_leg(surface, p_xy, q_xy, *, step_m: float | None = None) -> GroundLeg:
    """Sample the straight leg p→q on ``surface`` (a :class:`~gdgaco_mav.geo.source.SourceSurface`)
    every half source pixel, as the planner does (``step_m``: every ``step_m`` metres instead):
    grade between samples, eq. 4 end to end, cross slope from the bilinear surface's gradient
    (Jacobian: mean of the two ends'), voids. The planner's ground kernel
    (``plan._build_kernels.ground_terrain_ok``) computes the same for each graph edge."""
    from gdgaco_mav.geo.source import bilinear, bilinear_grad, touches

    horizontal = float(math.hypot(q_xy[0] - p_xy[0], q_xy[1] - p_xy[1]))
    if horizontal <= 0:
        return GroundLeg(grade_max_deg=0.0, grade_end_deg=0.0, cross_max_deg=0.0,
                         void=bool(surface.void_at(p_xy[0], p_xy[1])))
    from gdgaco_mav.geo.source import GROUND_STEP_PX

    n = surface.n_samples(p_xy, q_xy, step_m=step_m, step_px=GROUND_STEP_PX)
    s = np.linspace(0.0, 1.0, n)
    x = p_xy[0] + (q_xy[0] - p_xy[0]) * s
    y = p_xy[1] + (q_xy[1] - p_xy[1]) * s
    u, v = surface.uv(x, y)
    z = surface.raster.heights_m
    h = bilinear(z, u, v)
    ds = horizontal / (n - 1)
    grade = float(np.max(np.abs(np.diff(h)))) / ds
    gu, gv = bilinear_grad(z, u, v)
    jac = 0.5 * (surface.jacobian(p_xy[0], p_xy[1]) + surface.jacobian(q_xy[0], q_xy[1]))  # as the kernel
    gx = gu * jac[0] + gv * jac[2]
    gy = gu * jac[1] + gv * jac[3]
    ex, ey = (q_xy[0] - p_xy[0]) / horizontal, (q_xy[1] - p_xy[1]) / horizontal
    cross = float(np.max(np.abs(gx * -ey + gy * ex)))
    return GroundLeg(grade_max_deg=math.degrees(math.atan(grade)),
                     grade_end_deg=math.degrees(math.atan(abs(h[-1] - h[0]) / horizontal)),
                     cross_max_deg=math.degrees(math.atan(cross)),
                     void=bool(np.any(touches(surface.raster.void_mask, u, v))))
