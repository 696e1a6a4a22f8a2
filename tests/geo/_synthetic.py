"""Synthetic DEM files for the tests (written into tmp_path)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rasterio
from affine import Affine


def write_hgt(path: Path, heights: np.ndarray) -> Path:
    """Write ``heights`` as a raw SRTM .hgt (big-endian int16, row 0 north)."""
    np.asarray(heights, dtype=">i2").tofile(path)
    return path


def rolling_tile(side: int = 1201, *, base: float = 300.0, amp: float = 200.0, seed: int = 0) -> np.ndarray:
    """Smooth, real-looking-ish heights (sum of a few sines), int16."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:side, 0:side] / (side - 1)
    z = np.full((side, side), base)
    for _ in range(4):
        fx, fy, ph = rng.uniform(1, 6), rng.uniform(1, 6), rng.uniform(0, 6.3)
        z += amp / 4 * np.sin(2 * np.pi * (fx * x + fy * y) + ph)
    return np.round(z).astype(np.int16)


def write_geotiff(path: Path, heights: np.ndarray, *, crs: str | None, transform: Affine,
                  nodata: float | None = None) -> Path:
    prof = dict(driver="GTiff", width=heights.shape[1], height=heights.shape[0], count=1,
                dtype=str(heights.dtype), transform=transform, nodata=nodata)
    if crs is not None:
        prof["crs"] = crs
    with rasterio.open(path, "w", **prof) as dst:
        dst.write(heights, 1)
    return path
