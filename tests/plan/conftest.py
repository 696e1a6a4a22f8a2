"""Synthetic terrains for the planner tests (real windows are used in the benchmark)."""

from __future__ import annotations

import numpy as np
import pytest

from gdgaco_mav.config import load_vehicle
from gdgaco_mav.geo.frame import LocalFrame
from gdgaco_mav.geo.terrain import Terrain


def make_terrain(z: np.ndarray, res: float = 30.0) -> Terrain:
    z = np.asarray(z, dtype=np.float32)
    return Terrain(elevation_m=z, resolution_m=res, x_min_m=0.0, y_max_m=z.shape[0] * res,
                   frame=LocalFrame(origin_lat_deg=50.0, origin_lon_deg=8.0))


def hills(n: int = 40, *, seed: int = 0, amp_m: float = 40.0, res: float = 30.0) -> Terrain:
    """Smooth random hills (a sum of a few Gaussian bumps), all traversable for the UGV."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:n, 0:n].astype(float)
    z = np.full((n, n), 100.0)
    for _ in range(6):
        cy, cx = rng.uniform(0, n, 2)
        s = rng.uniform(n / 8, n / 3)
        z += rng.uniform(-1, 1) * amp_m * np.exp(-((yy - cy) ** 2 + (xx - cx) ** 2) / (2 * s * s))
    return make_terrain(z, res)


def center(t: Terrain, row: int, col: int) -> tuple[float, float]:
    x, y = t.cell_center_xy(row, col)
    return float(x), float(y)


@pytest.fixture(scope="session")
def ugv():
    return load_vehicle("ugv")


@pytest.fixture(scope="session")
def copter():
    return load_vehicle("copter")


@pytest.fixture(scope="session")
def terrain_of():
    """``terrain_of(z, res=30.0)``: a Terrain from a height array."""
    return make_terrain


@pytest.fixture(scope="session")
def hills_terrain():
    """``hills_terrain(n=40, seed=0, amp_m=40.0, res=30.0)``: smooth random hills."""
    return hills


@pytest.fixture(scope="session")
def xy_of():
    """``xy_of(terrain, row, col)``: local (x, y) of a cell centre."""
    return center
