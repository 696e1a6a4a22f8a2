"""The source raster under the grid: bilinear/nearest heights, the guard surface, voids, plausible heights."""

from __future__ import annotations

import math

import numpy as np
import pytest
from affine import Affine

from gdgaco_mav.errors import TerrainFileError
from gdgaco_mav.geo import load_terrain
from gdgaco_mav.geo.source import NEAREST_TIE_PX, bilinear, nearest, surface_of, upper
from gdgaco_mav.geo.terrain import Terrain
from gdgaco_mav.geo.frame import LocalFrame
from tests.geo._synthetic import write_geotiff, write_hgt

STEP = 1 / 1200  # 3 arc-seconds


def _tif(tmp_path, z, *, west=8.0, north=46.05, nodata=None, name="t.tif"):
    return write_geotiff(tmp_path / name, z, crs="EPSG:4326", transform=Affine(STEP, 0, west, 0, -STEP, north),
                         nodata=nodata)


def test_pointwise__bilinear_between_centres_nearest_with_ties_to_the_higher():
    z = np.array([[0.0, 100.0], [0.0, 100.0]], dtype=np.float32)
    assert bilinear(z, 0.5, 0.0) == pytest.approx(50.0)
    assert nearest(z, 0.49, 0.0) == 0.0 and nearest(z, 0.51, 0.0) == 100.0
    assert nearest(z, 0.5 - NEAREST_TIE_PX / 2, 0.0) == 100.0  # on the border: the higher pixel
    assert upper(z, 0.3, 0.5) == pytest.approx(30.0) and upper(z, 0.6, 0.5) == 100.0


def test_source_surface__is_the_file_not_the_resampled_grid(tmp_path):
    z = np.full((40, 60), 500.0, dtype=np.float32)
    z[:, 30] = 800.0  # a one-pixel ridge (64 m wide at 46 N) that the 92.6 m grid cannot hold
    t = load_terrain([_tif(tmp_path, z)])
    s = surface_of(t)
    assert t.source is not None and t.source.heights_m.shape == (40, 60)
    assert t.elevation_m.max() < 790.0
    # the ridge line in local metres: pixel centre column 30
    lat = 46.05 - 20.5 * STEP
    lon = 8.0 + 30.5 * STEP
    x, y, _ = t.frame.to_local(lat, lon)
    assert float(s.height_at(x, y)) == pytest.approx(800.0, abs=0.5)
    px, py = t.source.pixel_size_m
    assert px == pytest.approx(64.3, abs=0.5) and py == pytest.approx(92.6, abs=0.3)
    prof = s.profile((float(x) - 300.0, float(y)), (float(x) + 300.0, float(y)))
    assert prof.surface_m.max() == 800.0 and np.all(np.diff(prof.x_m) <= s.step_m + 1e-9)
    assert "source raster t.tif" in s.describe()


def test_grid_uv__interpolated_lattice_matches_the_direct_transform(tmp_path):
    rng = np.random.default_rng(1)
    z = rng.uniform(100, 900, (300, 400)).astype(np.float32)
    t = load_terrain([_tif(tmp_path, z)])
    s = surface_of(t)
    u, v = s.grid_uv(t)
    rr, cc = np.meshgrid(np.arange(0, t.shape[0], 5), np.arange(0, t.shape[1], 3), indexing="ij")
    ud, vd = s.uv(*t.cell_center_xy(rr, cc))
    assert np.abs(ud - u[rr, cc]).max() < NEAREST_TIE_PX / 2 and np.abs(vd - v[rr, cc]).max() < NEAREST_TIE_PX / 2


def test_guard_raster__raises_voids_and_dilates_by_the_lateral_margin(tmp_path):
    z = np.full((30, 30), 100.0, dtype=np.float32)
    z[15, 15] = 300.0
    z[5, 5] = -32767  # a void, filled from its neighbours
    t = load_terrain([_tif(tmp_path, z, nodata=-32767)])
    s = surface_of(t)
    g0 = s.guard_raster()
    assert g0[15, 15] == 300.0 and g0[15, 16] == 100.0
    assert s.raster.void_mask[5, 5] and g0[5, 5] == pytest.approx(100.0)
    g = s.guard_raster(lateral_margin_m=40.0, void_extra_m=25.0)
    assert g[5, 5] == pytest.approx(125.0)
    # 40 m reaches the next pixel east-west (64 m pixels: 32 m to its edge), not north-south (46 m)
    assert g[15, 16] == 300.0 and g[15, 14] == 300.0 and g[14, 15] == 100.0 and g[15, 17] == 100.0
    assert s.guard_raster(lateral_margin_m=40.0, void_extra_m=25.0) is g  # cached


def test_load_terrain__random_bytes_hgt_is_refused_naming_the_file(tmp_path):
    rng = np.random.default_rng(0)
    path = write_hgt(tmp_path / "N46E008.hgt", rng.integers(-32767, 32767, (1201, 1201)))
    with pytest.raises(TerrainFileError, match=r"N46E008\.hgt: .* heights outside the plausible -500\.\.9000 m"):
        load_terrain([path])


@pytest.mark.parametrize("value", [1e30, -1e4, 12000.0])
def test_load_terrain__implausible_heights_are_refused_naming_the_file(tmp_path, value):
    z = np.full((20, 20), 300.0, dtype=np.float32)
    z[3, 4] = value
    path = _tif(tmp_path, z, name="odd.tif")
    with pytest.raises(TerrainFileError, match="odd.tif: 1 heights outside the plausible"):
        load_terrain([path])


def test_load_terrain__a_plausible_extreme_and_a_declared_nodata_are_fine(tmp_path):
    z = np.full((20, 20), 8848.0, dtype=np.float32)
    z[0, 0] = -420.0
    z[5, 5] = -1e30
    t = load_terrain([_tif(tmp_path, z, nodata=-1e30)])
    assert t.voids_filled >= 1 and float(t.elevation_m.max()) <= 8848.0


def test_terrain__refuses_implausible_arrays():
    with pytest.raises(ValueError, match="plausible"):
        Terrain(elevation_m=np.full((3, 3), 1e30, dtype=np.float32), resolution_m=30.0, x_min_m=0.0,
                y_max_m=90.0, frame=LocalFrame(origin_lat_deg=46.0, origin_lon_deg=8.0))


def test_surface_of__an_array_terrain_is_its_own_source():
    z = np.arange(12, dtype=np.float32).reshape(3, 4) * 10
    t = Terrain(elevation_m=z, resolution_m=30.0, x_min_m=0.0, y_max_m=90.0,
                frame=LocalFrame(origin_lat_deg=46.0, origin_lon_deg=8.0))
    s = surface_of(t)
    assert s.identity and surface_of(t) is s
    x, y = t.cell_center_xy(np.array([0, 1, 2]), np.array([0, 2, 3]))
    np.testing.assert_allclose(s.height_at(x, y), z[[0, 1, 2], [0, 2, 3]])
    assert math.isclose(float(s.height_at(45.0, 75.0)), float(t.height_at(45.0, 75.0)))


def test_nearest_chords__find_every_pixel_a_line_crosses_like_dense_sampling():
    from gdgaco_mav.geo.source import nearest_chords

    rng = np.random.default_rng(3)
    z = rng.uniform(0, 1000, (12, 12))
    for _ in range(200):
        u0, v0, u1, v1 = rng.uniform(0, 11, 4)
        ta, tb, h = nearest_chords(z, u0, v0, u1, v1)
        assert ta[0] == 0.0 and tb[-1] == 1.0 and np.all(tb > ta)
        s = np.linspace(0, 1, 20001)
        uu, vv = u0 + (u1 - u0) * s, v0 + (v1 - v0) * s
        dense = z[np.floor(vv + 0.5).astype(int), np.floor(uu + 0.5).astype(int)]  # no tie rule
        k = np.clip(np.searchsorted(tb, s), 0, len(tb) - 1)  # the chord holding each sample
        assert np.all(h[k] >= dense)  # never below the pixel the line is in (ties take the higher)


# --- small-memory versions of whole-raster operations: identical to the scipy/numpy reference ---
def _symmetric_footprints(rng):
    """Guard-raster ellipses (as guard_raster builds them), squares, and symmetric footprints
    whose rows are not intervals."""
    for _ in range(40):
        rv, ru = (int(k) for k in rng.integers(0, 5, 2))
        dv, du = np.mgrid[-rv:rv + 1, -ru:ru + 1]
        px, py = rng.uniform(1, 100, 2)
        yield np.hypot(np.maximum(np.abs(du) - 0.5, 0) * px, np.maximum(np.abs(dv) - 0.5, 0) * py) <= rng.uniform(0, 300)
        yield np.ones((2 * rv + 1, 2 * ru + 1), dtype=bool)
        q = rng.random((rv + 1, ru + 1)) < 0.5
        q[0, 0] = True
        yield np.block([[q[::-1, ::-1], q[::-1, 1:]], [q[1:, ::-1], q[1:, 1:]]])


def test_dilate_max__equals_scipy_grey_dilation_with_edges_replicated():
    from scipy import ndimage  # the slow reference (the product does not import it)

    from gdgaco_mav.geo.source import dilate_max

    rng = np.random.default_rng(5)
    for foot in _symmetric_footprints(rng):
        rows, cols = (int(k) for k in rng.integers(1, 30, 2))
        z = rng.normal(300.0, 80.0, (rows, cols)).astype(np.float32)
        got = dilate_max(z, foot)
        assert got.dtype == np.float32 and np.array_equal(got, ndimage.grey_dilation(z, footprint=foot, mode="nearest"))
        b = rng.random((rows, cols)) < 0.05
        got = dilate_max(b, foot)
        assert got.dtype == bool and np.array_equal(got, ndimage.maximum_filter(b, footprint=foot, mode="nearest"))
    with pytest.raises(ValueError, match="symmetric"):
        dilate_max(np.zeros((3, 3)), np.array([[1, 0, 0], [0, 1, 0], [0, 0, 0]], dtype=bool))


def test_grid_jacobian__float32_of_whole_grid_differences_built_in_row_blocks(tmp_path):
    from gdgaco_mav.geo import source

    rng = np.random.default_rng(2)
    z = rng.uniform(100, 900, (2 * source._JAC_ROWS + 40, 90)).astype(np.float32)  # several row blocks
    t = load_terrain([_tif(tmp_path, z)])
    s = surface_of(t)
    u, v = s.grid_uv(t)
    assert t.shape[0] > 2 * source._JAC_ROWS
    res = t.resolution_m
    want = np.stack([np.gradient(u, axis=1) / res, -np.gradient(u, axis=0) / res,
                     np.gradient(v, axis=1) / res, -np.gradient(v, axis=0) / res], axis=-1).reshape(-1, 4)
    got = s.grid_jacobian(t)
    assert got.dtype == np.float32 and np.array_equal(got, want.astype(np.float32))
    assert np.array_equal(s.grid_jacobian(t, (u.ravel(), v.ravel())), got)  # the caller's (u, v), raveled
    # and the point derivative agrees (finite differences of the transform, not of the lattice)
    k = 77 * t.shape[1] + 40
    assert got[k] == pytest.approx(s.jacobian(*t.cell_center_xy(77, 40)), rel=1e-3)


def test_bilinear_grad__float32_raster_reads_like_its_float64_copy():
    from gdgaco_mav.geo.source import bilinear_grad

    rng = np.random.default_rng(4)
    z = rng.uniform(0, 3000, (40, 30)).astype(np.float32)
    u, v = rng.uniform(-2, 32, 500), rng.uniform(-2, 42, 500)
    for a, b in zip(bilinear_grad(z, u, v), bilinear_grad(z.astype(np.float64), u, v)):
        assert a.dtype == np.float64 and np.array_equal(a, b)


def test_dilate_max__memory_does_not_grow_with_the_footprint():
    import tracemalloc

    from gdgaco_mav.geo.source import dilate_max

    z = np.random.default_rng(6).uniform(0, 500, (300, 300)).astype(np.float32)
    dv, du = np.mgrid[-15:16, -15:16]
    foot = np.hypot(du, dv) <= 15.0  # 16 different row widths
    tracemalloc.start()
    try:
        dilate_max(z, foot)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 4 * z.nbytes  # the padded copy, one running maximum, the output
