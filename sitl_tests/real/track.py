"""What the vehicle really did, measured from SITL's own position stream against the source DEM.

Independent of the product: the DEM is read here with rasterio and sampled bilinearly at each
GLOBAL_POSITION_INT fix (pixel centres, the raster's own CRS, EPSG:4326 for the shipped crop).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rasterio

from sitl_tests.real.sitl import Sample


class Dem:
    def __init__(self, path: str | Path) -> None:
        with rasterio.open(path) as ds:
            if ds.crs is None or ds.crs.to_epsg() != 4326:
                raise ValueError(f"{path}: expected a lat/lon (EPSG:4326) raster, got {ds.crs}")
            self.h = ds.read(1, masked=True).astype(float).filled(np.nan)
            self.inv = ~ds.transform

    def bilinear(self, lat_deg: float, lon_deg: float) -> float:
        t = self.inv
        col, row = t.a * lon_deg + t.b * lat_deg + t.c, t.d * lon_deg + t.e * lat_deg + t.f
        c, r = col - 0.5, row - 0.5  # pixel centres
        c0, r0 = int(math.floor(c)), int(math.floor(r))
        fc, fr = c - c0, r - r0
        ny, nx = self.h.shape
        if not (0 <= r0 < ny - 1 and 0 <= c0 < nx - 1):
            raise ValueError(f"{lat_deg:.6f}, {lon_deg:.6f} outside the DEM")
        q = self.h[r0:r0 + 2, c0:c0 + 2]
        return float((q[0, 0] * (1 - fc) + q[0, 1] * fc) * (1 - fr) + (q[1, 0] * (1 - fc) + q[1, 1] * fc) * fr)


@dataclass(frozen=True, slots=True)
class Clearance:
    least_m: float
    at_lat_deg: float
    at_lon_deg: float
    samples: int


def least_clearance(samples: Sequence[Sample], dem: Dem) -> Clearance:
    """Least height above the DEM (bilinear) over ``samples`` (AMSL altitude minus ground)."""
    best = (math.inf, 0.0, 0.0)
    for s in samples:
        c = s.alt_amsl_m - dem.bilinear(s.lat_deg, s.lon_deg)
        if c < best[0]:
            best = (c, s.lat_deg, s.lon_deg)
    return Clearance(least_m=best[0], at_lat_deg=best[1], at_lon_deg=best[2], samples=len(samples))


def between(samples: Sequence[Sample], t0_wall: float, t1_wall: float) -> list[Sample]:
    return [s for s in samples if t0_wall <= s.t_wall <= t1_wall]


def ground_speeds(samples: Sequence[Sample]) -> np.ndarray:
    return np.array([math.hypot(s.vx_m_s, s.vy_m_s) for s in samples])


def distance_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    r = 6371008.8
    p1, p2 = math.radians(lat1), math.radians(lat2)
    a = math.sin((p2 - p1) / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(math.radians(lon2 - lon1) / 2) ** 2
    return 2 * r * math.asin(math.sqrt(a))
