"""The local metric frame: WGS84 latitude/longitude/altitude ↔ x east, y north, z up (metres).

The frame is an azimuthal-equidistant projection on the WGS84 ellipsoid centred on an origin
chosen from the area of interest. Distances and bearings from the origin are exact, and the
scale error stays below 0.02 % within 100 km, which is what a planner on a grid needs.
``z`` is the altitude above mean sea level unchanged (terrain heights are EGM96 metres, as SRTM
gives them); mission altitude frames are handled at the mission edge, not here.

Transformers are built once per origin (pyproj's advice) and cached for the process.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import pyproj

from gdgaco_mav.errors import TerrainBoundsError

ArrayLike = float | np.ndarray


@functools.lru_cache(maxsize=64)
def _transformers(lat0: float, lon0: float) -> tuple[pyproj.Transformer, pyproj.Transformer, pyproj.CRS]:
    crs = pyproj.CRS.from_proj4(
        f"+proj=aeqd +lat_0={lat0!r} +lon_0={lon0!r} +x_0=0 +y_0=0 +datum=WGS84 +units=m +no_defs"
    )
    fwd = pyproj.Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    inv = pyproj.Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    return fwd, inv, crs


@dataclass(frozen=True, slots=True, kw_only=True)
class LocalFrame:
    """A local east-north-up metric frame centred on (``origin_lat_deg``, ``origin_lon_deg``)."""

    origin_lat_deg: float
    origin_lon_deg: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.origin_lat_deg) and -89.0 <= self.origin_lat_deg <= 89.0):
            raise TerrainBoundsError(f"frame origin latitude {self.origin_lat_deg!r}: must be within ±89°")
        if not (math.isfinite(self.origin_lon_deg) and -180.0 <= self.origin_lon_deg <= 180.0):
            raise TerrainBoundsError(f"frame origin longitude {self.origin_lon_deg!r}: must be within ±180°")

    @property
    def crs(self) -> pyproj.CRS:
        """The projected CRS of the frame (azimuthal equidistant, metres)."""
        return _transformers(self.origin_lat_deg, self.origin_lon_deg)[2]

    def to_local(self, lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike = 0.0
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """WGS84 degrees (and altitude AMSL, m) → (x east m, y north m, z m). Arrays broadcast."""
        fwd = _transformers(self.origin_lat_deg, self.origin_lon_deg)[0]
        x, y = fwd.transform(np.asarray(lon_deg, dtype=float), np.asarray(lat_deg, dtype=float))
        return np.asarray(x), np.asarray(y), np.asarray(alt_m, dtype=float) + np.zeros_like(np.asarray(x))

    def to_geodetic(self, x_m: ArrayLike, y_m: ArrayLike, z_m: ArrayLike = 0.0
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x east m, y north m, z m) → (latitude deg, longitude deg, altitude AMSL m)."""
        inv = _transformers(self.origin_lat_deg, self.origin_lon_deg)[1]
        lon, lat = inv.transform(np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float))
        return np.asarray(lat), np.asarray(lon), np.asarray(z_m, dtype=float) + np.zeros_like(np.asarray(lat))
