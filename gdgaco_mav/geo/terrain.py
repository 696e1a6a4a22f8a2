"""The terrain grid every layer above ``geo`` plans on: heights on a regular local metric grid.

Conventions (used by every layer; do not reinvent them):

* ``elevation_m[row, col]``, ``float32``, metres above mean sea level (EGM96), no voids left.
* Row 0 is the **northern** row (raster convention); column 0 the western one.
* Cell (row, col) covers ``x ∈ [x_min_m + col·res, x_min_m + (col+1)·res)`` and
  ``y ∈ (y_max_m − (row+1)·res, y_max_m − row·res]``; its centre is what the planner uses.
* ``frame`` converts local (x, y, z) to WGS84 and back.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from gdgaco_mav.errors import TerrainBoundsError
from gdgaco_mav.geo.frame import LocalFrame

if TYPE_CHECKING:
    from gdgaco_mav.geo.source import SourceRaster

#: heights outside this range (m AMSL) are not terrain: the Dead Sea shore is at -430 m, Everest
#: 8849 m; a DEM holding others is corrupt, in feet, or not a DEM
PLAUSIBLE_MIN_M = -500.0
PLAUSIBLE_MAX_M = 9000.0


def implausible(heights: np.ndarray) -> np.ndarray:
    """True where a (finite or not) height lies outside [PLAUSIBLE_MIN_M, PLAUSIBLE_MAX_M]."""
    h = np.asarray(heights)
    return ~((h >= PLAUSIBLE_MIN_M) & (h <= PLAUSIBLE_MAX_M))


@dataclass(frozen=True, slots=True, kw_only=True, eq=False, weakref_slot=True)
class Terrain:
    """A heightmap on the local metric grid of ``frame``."""

    elevation_m: np.ndarray
    resolution_m: float
    x_min_m: float
    y_max_m: float
    frame: LocalFrame
    voids_filled: int = 0
    sources: tuple[str, ...] = ()
    #: heights that were voids before filling, same shape (``None`` when there were none)
    void_mask: np.ndarray | None = field(default=None, repr=False)
    #: the file's own pixels under the grid (``None``: built from an array, the grid is its own source);
    #: every terrain check that guards a vehicle is made on it (:mod:`gdgaco_mav.geo.source`)
    source: "SourceRaster | None" = field(default=None, repr=False)

    def __post_init__(self) -> None:
        elev = self.elevation_m
        if elev.ndim != 2 or min(elev.shape) < 1:
            raise ValueError(f"elevation_m must be a non-empty 2-D array, got shape {elev.shape}")
        if not np.isfinite(elev).all():
            raise ValueError("elevation_m holds NaN or infinite values")
        bad = implausible(elev)
        if bad.any():
            r, c = np.argwhere(bad)[0]
            raise ValueError(f"elevation_m holds {int(bad.sum())} heights outside the plausible "
                             f"{PLAUSIBLE_MIN_M:g}..{PLAUSIBLE_MAX_M:g} m (first {float(elev[r, c]):g} m at row {r}, col {c})")
        if not self.resolution_m > 0:
            raise ValueError(f"resolution_m must be > 0, got {self.resolution_m!r}")

    # --- geometry -----------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        return self.elevation_m.shape  # type: ignore[return-value]

    @property
    def x_max_m(self) -> float:
        return self.x_min_m + self.shape[1] * self.resolution_m

    @property
    def y_min_m(self) -> float:
        return self.y_max_m - self.shape[0] * self.resolution_m

    def cell_center_xy(self, row: np.ndarray | int, col: np.ndarray | int) -> tuple[np.ndarray, np.ndarray]:
        """Local (x, y) in metres of the centre of cell(s) (row, col)."""
        res = self.resolution_m
        return (self.x_min_m + (np.asarray(col) + 0.5) * res,
                self.y_max_m - (np.asarray(row) + 0.5) * res)

    def xy_to_cell(self, x_m: np.ndarray | float, y_m: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) of the cell(s) holding local point(s) (x, y); may fall outside the grid."""
        res = self.resolution_m
        col = np.floor((np.asarray(x_m) - self.x_min_m) / res).astype(np.int64)
        row = np.floor((self.y_max_m - np.asarray(y_m)) / res).astype(np.int64)
        return row, col

    def contains_cell(self, row: int, col: int) -> bool:
        return 0 <= row < self.shape[0] and 0 <= col < self.shape[1]

    def latlon_to_cell(self, lat_deg: float, lon_deg: float, *, what: str = "point") -> tuple[int, int]:
        """(row, col) of a WGS84 position; :class:`TerrainBoundsError` naming ``what`` if outside."""
        x, y, _ = self.frame.to_local(lat_deg, lon_deg)
        row, col = self.xy_to_cell(x, y)
        row, col = int(row), int(col)
        if not self.contains_cell(row, col):
            w, s, e, n = self.bounds_wgs84
            raise TerrainBoundsError(
                f"{what} {lat_deg:.6f},{lon_deg:.6f} is outside the terrain "
                f"(lat {s:.4f}..{n:.4f}, lon {w:.4f}..{e:.4f})")
        return row, col

    def height_at(self, x_m: np.ndarray | float, y_m: np.ndarray | float) -> np.ndarray:
        """Terrain height (m AMSL) at local point(s), bilinear between cell centres, clamped at edges."""
        res = self.resolution_m
        ny, nx = self.shape
        fc = (np.asarray(x_m, dtype=float) - self.x_min_m) / res - 0.5
        fr = (self.y_max_m - np.asarray(y_m, dtype=float)) / res - 0.5
        fc = np.clip(fc, 0.0, nx - 1.0)
        fr = np.clip(fr, 0.0, ny - 1.0)
        c0 = np.minimum(np.floor(fc).astype(np.int64), max(nx - 2, 0))
        r0 = np.minimum(np.floor(fr).astype(np.int64), max(ny - 2, 0))
        c1 = np.minimum(c0 + 1, nx - 1)
        r1 = np.minimum(r0 + 1, ny - 1)
        tc = fc - c0
        tr = fr - r0
        z = self.elevation_m
        top = z[r0, c0] * (1 - tc) + z[r0, c1] * tc
        bot = z[r1, c0] * (1 - tc) + z[r1, c1] * tc
        return top * (1 - tr) + bot * tr

    @property
    def bounds_local(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) in metres."""
        return self.x_min_m, self.y_min_m, self.x_max_m, self.y_max_m

    @property
    def bounds_wgs84(self) -> tuple[float, float, float, float]:
        """(west, south, east, north) in degrees of the grid's outline (densified edges)."""
        x0, y0, x1, y1 = self.bounds_local
        t = np.linspace(0.0, 1.0, 21)
        xs = np.concatenate([x0 + (x1 - x0) * t, np.full_like(t, x1), x1 - (x1 - x0) * t, np.full_like(t, x0)])
        ys = np.concatenate([np.full_like(t, y0), y0 + (y1 - y0) * t, np.full_like(t, y1), y1 - (y1 - y0) * t])
        lat, lon, _ = self.frame.to_geodetic(xs, ys)
        return float(lon.min()), float(lat.min()), float(lon.max()), float(lat.max())

    def window(self, row0: int, row1: int, col0: int, col1: int) -> "Terrain":
        """The sub-grid rows [row0, row1) × cols [col0, col1) as a new Terrain (a view, no copy)."""
        ny, nx = self.shape
        if not (0 <= row0 < row1 <= ny and 0 <= col0 < col1 <= nx):
            raise TerrainBoundsError(f"window rows {row0}:{row1} cols {col0}:{col1} outside grid {ny}x{nx}")
        res = self.resolution_m
        vm = None if self.void_mask is None else self.void_mask[row0:row1, col0:col1]
        return Terrain(
            elevation_m=self.elevation_m[row0:row1, col0:col1], resolution_m=res,
            x_min_m=self.x_min_m + col0 * res, y_max_m=self.y_max_m - row0 * res, frame=self.frame,
            voids_filled=int(vm.sum()) if vm is not None else 0, sources=self.sources, void_mask=vm,
            source=self.source)
