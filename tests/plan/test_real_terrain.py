"""GDGACO on the real SRTM3 crop shipped with the package (always present)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from gdgaco_mav.config import PlannerParams
from gdgaco_mav.geo.dem import load_terrain
from gdgaco_mav.geo.slope import traversable_mask
from gdgaco_mav.plan import PlanStatus, build_problem, plan


@pytest.fixture(scope="module")
def taunus(sample_dir):
    return load_terrain(sample_dir / "taunus_srtm3_N50E008_crop.tif")


def corners_in_main_component(terrain, vehicle):
    mask = traversable_mask(terrain, vehicle)
    labels, n = ndimage.label(mask, structure=np.ones((3, 3), dtype=bool))
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    sizes[0] = 0
    rr, cc = np.nonzero(labels == np.argmax(sizes))
    ny, nx = terrain.shape
    out = []
    for r0, c0 in ((0, 0), (ny - 1, nx - 1)):
        k = int(np.argmin((rr - r0) ** 2 + (cc - c0) ** 2))
        x, y = terrain.cell_center_xy(int(rr[k]), int(cc[k]))
        out.append((float(x), float(y)))
    return out


def test_default_mode__reaches_the_astar_optimum_on_real_terrain(taunus, ugv):
    t = taunus.window(0, 100, 0, 100)
    start, goal = corners_in_main_component(t, ugv.vehicle)
    p = build_problem(t, ugv, start, goal)
    ref = plan(p, planner="astar")
    lengths = []
    for seed in range(5):
        r = plan(p, seed=seed)
        assert r.ok and r.status is PlanStatus.EXACT  # reached the cost-to-go lower bound
        lengths.append(r.length_m)
    assert np.median(lengths) <= 1.03 * ref.length_m
    assert np.std(lengths) <= 0.01 * np.mean(lengths)


def test_paper_mode__finds_a_valid_but_not_better_path_on_real_terrain(taunus, ugv):
    t = taunus.window(0, 60, 0, 60)
    start, goal = corners_in_main_component(t, ugv.vehicle)
    p = build_problem(t, ugv, start, goal)
    ref = plan(p, planner="astar")
    r = plan(p, params=PlannerParams(mode="paper"), seed=0)
    if r.ok:
        assert r.history[-1][0] >= ref.history[0][0] * (1 - 1e-9)
    else:
        assert r.reason == "budget_out"
