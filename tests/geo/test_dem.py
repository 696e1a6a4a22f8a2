"""load_terrain / read_mosaic on real SRTM tiles, the Delft DSM, the shipped sample and synthetic files."""

from __future__ import annotations

import gzip
import shutil
import zipfile

import numpy as np
import pyproj
import pytest
import rasterio
from affine import Affine

from gdgaco_mav.errors import AllVoidError, GdgacoError, TerrainBoundsError, TerrainFileError, UsageError
from gdgaco_mav.geo import load_terrain, read_mosaic
from tests.geo._synthetic import rolling_tile, write_geotiff, write_hgt

SAMPLE = "taunus_srtm3_N50E008_crop.tif"
SRTM3_NS_M = 92.6  # 3 arc-seconds of latitude, metres (approx.)


def _tile(shared_data, name):
    return shared_data / "srtm3" / f"{name}.hgt"


def _raw_hgt(path) -> np.ndarray:
    return np.fromfile(path, dtype=">i2").reshape(1201, 1201)


# --- real tiles -----------------------------------------------------------------------------
def test_mosaic__n50e008_n50e009_shares_the_seam_column_once(shared_data):
    a, b = _tile(shared_data, "N50E008"), _tile(shared_data, "N50E009")
    m = read_mosaic([a, b])
    assert m.heights_m.shape == (1201, 2401)  # 1201 + 1201 - 1 shared column
    ra, rb = _raw_hgt(a), _raw_hgt(b)
    va, vb = ra != -32768, rb != -32768
    left, right = m.heights_m[:, :1201], m.heights_m[:, 1200:]
    assert np.array_equal(left[va], ra[va].astype(np.float32))
    assert np.array_equal(right[vb], rb[vb].astype(np.float32))
    assert not np.isnan(m.heights_m).any()  # no gap
    assert m.void_mask.sum() == (~va).sum() + (~vb).sum() - (~va[:, -1] & ~vb[:, 0]).sum()


def test_load_terrain__mosaic_equals_one_raster_of_both_tiles(shared_data, tmp_path):
    a, b = _tile(shared_data, "N50E008"), _tile(shared_data, "N50E009")
    ra, rb = _raw_hgt(a), _raw_hgt(b)
    one = np.hstack([ra, rb[:, 1:]])  # the seam column once
    step = 1 / 1200
    ref = write_geotiff(tmp_path / "both.tif", one, crs="EPSG:4326", nodata=-32768,
                        transform=Affine(step, 0, 8 - step / 2, 0, -step, 51 + step / 2))
    bounds = (8.85, 50.4, 9.15, 50.6)  # straddles lon 9
    got = load_terrain([a, b], bounds_wgs84=bounds)
    exp = load_terrain(ref, bounds_wgs84=bounds)
    assert got.shape == exp.shape
    np.testing.assert_allclose(got.elevation_m, exp.elevation_m, atol=1e-3)
    # no step at the seam: the column-to-column change there is like everywhere else
    x_seam = got.frame.to_local(50.5, 9.0)[0]
    col = int((x_seam - got.x_min_m) // got.resolution_m)
    d = np.abs(np.diff(got.elevation_m, axis=1))
    assert d[:, col - 1:col + 1].mean() < 3 * d.mean()


def test_load_terrain__s33e018_voids_filled_and_nothing_below_minus_50(shared_data):
    t = load_terrain(_tile(shared_data, "S33E018"))
    assert t.voids_filled > 0
    assert t.void_mask is not None and int(t.void_mask.sum()) == t.voids_filled
    assert np.isfinite(t.elevation_m).all()
    assert t.elevation_m.min() >= -50.0
    assert (np.abs(t.elevation_m) < 0.5).mean() > 0.1  # the sea (0) stays a valid height
    assert t.elevation_m[t.void_mask].min() >= -50.0


def test_load_terrain__full_srtm3_tile_at_native_ns_resolution(shared_data):
    t = load_terrain(_tile(shared_data, "N50E008"))
    assert t.resolution_m == pytest.approx(SRTM3_NS_M, rel=0.005)
    w, s, e, n = t.bounds_wgs84
    assert 7.99 < w < 8.01 and 49.99 < s < 50.01 and 8.99 < e < 9.01 and 50.99 < n < 51.01
    assert t.shape[0] == pytest.approx(1200, abs=3)
    assert 60 <= t.elevation_m.min() and t.elevation_m.max() <= 890


def test_load_terrain__delft_dsm_in_its_own_crs(shared_data):
    path = shared_data / "urban" / "tud-dsm-5m.tif"
    t = load_terrain(path)
    assert t.resolution_m == pytest.approx(5.0)
    w, s, e, n = t.bounds_wgs84
    assert 4.34 < w < e < 4.41 and 51.98 < s < n < 52.02
    with rasterio.open(path) as ds:
        assert ds.crs.to_epsg() == 28992
        raw = ds.read(1)
        tr = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:28992", always_xy=True)
        rng = np.random.default_rng(1)
        rows = rng.integers(0, t.shape[0], 300)
        cols = rng.integers(0, t.shape[1], 300)
        x, y = t.cell_center_xy(rows, cols)
        lat, lon, _ = t.frame.to_geodetic(x, y)
        ex, ey = tr.transform(lon, lat)
        inv = ~ds.transform
        sc = np.floor(inv.a * ex + inv.b * ey + inv.c).astype(int)
        sr = np.floor(inv.d * ex + inv.e * ey + inv.f).astype(int)
        src = raw[sr, sc]
    assert np.median(np.abs(t.elevation_m[rows, cols] - src)) < 0.5
    assert raw.min() - 0.01 <= t.elevation_m.min() and t.elevation_m.max() <= raw.max() + 0.01


def test_load_terrain__geotiff_and_hgt_of_the_same_area_agree(shared_data, sample_dir):
    bounds = (8.47, 50.06, 8.63, 50.21)
    tif = load_terrain(sample_dir / SAMPLE, bounds_wgs84=bounds)
    hgt = load_terrain(_tile(shared_data, "N50E008"), bounds_wgs84=bounds)
    assert tif.shape == hgt.shape and tif.resolution_m == pytest.approx(hgt.resolution_m)
    assert tif.x_min_m == pytest.approx(hgt.x_min_m) and tif.y_max_m == pytest.approx(hgt.y_max_m)
    np.testing.assert_allclose(tif.elevation_m, hgt.elevation_m, atol=1e-3)


def test_sample__equals_its_source_window(shared_data, sample_dir):
    with rasterio.open(sample_dir / SAMPLE) as ds:
        crop = ds.read(1)
        assert ds.crs.to_epsg() == 4326 and ds.nodata == -32768
    assert crop.shape == (240, 240)
    assert np.array_equal(crop, _raw_hgt(_tile(shared_data, "N50E008"))[920:1160, 540:780])


def test_sample__loads_without_shared_data(sample_dir):
    t = load_terrain(sample_dir / SAMPLE)
    assert t.voids_filled > 0
    assert 80 < t.elevation_m.min() < 200 and 800 < t.elevation_m.max() < 890


def test_load_terrain__zip_and_gz_read_like_plain_hgt(shared_data, tmp_path):
    src = _tile(shared_data, "N50E009")
    z = tmp_path / "N50E009.SRTMGL3.hgt.zip"
    with zipfile.ZipFile(z, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.write(src, "N50E009.hgt")
    g = tmp_path / "N50E009.hgt.gz"
    with open(src, "rb") as fi, gzip.open(g, "wb", compresslevel=1) as fo:
        shutil.copyfileobj(fi, fo)
    bounds = (9.3, 50.3, 9.5, 50.5)
    ref = load_terrain(src, bounds_wgs84=bounds)
    for p in (z, g):
        t = load_terrain(p, bounds_wgs84=bounds)
        np.testing.assert_array_equal(t.elevation_m, ref.elevation_m)


def test_load_terrain__start_goal_area_holds_both_with_margin(shared_data):
    start, goal = (50.20, 8.40), (50.25, 8.55)
    t = load_terrain(_tile(shared_data, "N50E008"), start_goal=(start, goal), margin_m=1500.0)
    for what, (la, lo) in (("start", start), ("goal", goal)):
        r, c = t.latlon_to_cell(la, lo, what=what)
        x, y, _ = t.frame.to_local(la, lo)
        assert min(x - t.x_min_m, t.x_max_m - x, y - t.y_min_m, t.y_max_m - y) >= 1500.0 - t.resolution_m


def test_load_terrain__chosen_resolution(sample_dir):
    t = load_terrain(sample_dir / SAMPLE, resolution_m=250.0)
    assert t.resolution_m == 250.0
    assert t.shape == (pytest.approx(88, abs=1), pytest.approx(56, abs=1))


# --- synthetic: valid heights, errors ---------------------------------------------------------
def test_load_terrain__negative_heights_and_zero_are_heights_not_voids(tmp_path):
    z = np.full((1201, 1201), 0, dtype=np.int16)
    z[:600] = -424  # Dead Sea shore level
    path = write_hgt(tmp_path / "N31E035.hgt", z)
    t = load_terrain(path, bounds_wgs84=(35.2, 31.3, 35.8, 31.7))
    assert t.voids_filled == 0 and t.void_mask is None
    assert t.elevation_m.min() == pytest.approx(-424.0)
    assert t.elevation_m.max() == pytest.approx(0.0)


def test_load_terrain__isolated_void_is_interpolated_from_neighbours(tmp_path):
    z = np.full((1201, 1201), 500, dtype=np.int16)
    z[590:610, 590:610] = -32768
    t = load_terrain(write_hgt(tmp_path / "N10E010.hgt", z), bounds_wgs84=(10.4, 10.4, 10.6, 10.6))
    assert t.voids_filled > 0
    np.testing.assert_allclose(t.elevation_m, 500.0, atol=1e-3)


@pytest.mark.parametrize("nbytes", [1000, 1200 * 1200 * 2, 1201 * 1201 * 2 - 2])
def test_load_terrain__wrong_sized_hgt_names_the_file(tmp_path, nbytes):
    p = tmp_path / "N50E008.hgt"
    p.write_bytes(b"\0" * nbytes)
    with pytest.raises(TerrainFileError, match=rf"N50E008\.hgt: {nbytes} bytes"):
        load_terrain(p)


def test_load_terrain__hgt_name_without_coordinates(tmp_path):
    p = write_hgt(tmp_path / "tile.hgt", np.zeros((1201, 1201), np.int16))
    with pytest.raises(TerrainFileError, match=r"tile\.hgt: .*N50E008"):
        load_terrain(p)


def test_load_terrain__missing_file(tmp_path):
    with pytest.raises(TerrainFileError, match=r"nothere\.hgt: no such file"):
        load_terrain(tmp_path / "nothere.hgt")


def test_load_terrain__corrupt_geotiff(tmp_path, sample_dir):
    junk = tmp_path / "junk.tif"
    junk.write_bytes(b"II*\x00" + b"\x07" * 500)
    with pytest.raises(TerrainFileError, match=r"junk\.tif: not a readable raster"):
        load_terrain(junk)
    half = tmp_path / "half.tif"
    data = (sample_dir / SAMPLE).read_bytes()
    half.write_bytes(data[: len(data) // 2])
    with pytest.raises(TerrainFileError, match=r"half\.tif"):
        load_terrain(half)


def test_load_terrain__geotiff_without_crs(tmp_path):
    p = write_geotiff(tmp_path / "nocrs.tif", np.ones((20, 20), np.float32), crs=None,
                      transform=Affine(1, 0, 0, 0, -1, 20))
    with pytest.raises(TerrainFileError, match=r"nocrs\.tif: not georeferenced"):
        load_terrain(p)


def test_load_terrain__bad_zip(tmp_path):
    p = tmp_path / "N50E008.hgt.zip"
    with zipfile.ZipFile(p, "w") as zf:
        zf.writestr("readme.txt", "no tile here")
    with pytest.raises(TerrainFileError, match=r"exactly one \.hgt"):
        load_terrain(p)
    q = tmp_path / "N50E009.hgt.zip"
    q.write_bytes(b"PK but not really")
    with pytest.raises(TerrainFileError, match="not a readable zip"):
        load_terrain(q)


def test_load_terrain__bounds_outside_the_tiles(tmp_path):
    p = write_hgt(tmp_path / "N10E010.hgt", rolling_tile())
    with pytest.raises(TerrainBoundsError, match=r"extend outside the tiles"):
        load_terrain(p, bounds_wgs84=(10.5, 10.5, 11.5, 10.8))
    with pytest.raises(TerrainBoundsError, match=r"start .* outside the tiles"):
        load_terrain(p, start_goal=((12.0, 10.5), (10.5, 10.5)))
    with pytest.raises(UsageError, match="bounds_wgs84"):
        load_terrain(p, bounds_wgs84=(11, 10, 10, 11))


def test_load_terrain__tiles_that_do_not_touch_leave_a_gap_error(tmp_path):
    a = write_hgt(tmp_path / "N10E010.hgt", rolling_tile(seed=1))
    b = write_hgt(tmp_path / "N10E012.hgt", rolling_tile(seed=2))
    with pytest.raises(TerrainBoundsError, match="not fully covered"):
        load_terrain([a, b], resolution_m=2000.0)


def test_load_terrain__all_void_tile(tmp_path):
    p = write_hgt(tmp_path / "N10E010.hgt", np.full((1201, 1201), -32768, np.int16))
    with pytest.raises(AllVoidError, match="no valid elevation"):
        load_terrain(p, bounds_wgs84=(10.2, 10.2, 10.4, 10.4))


def test_load_terrain__all_void_area_inside_a_valid_tile(tmp_path):
    z = rolling_tile()
    z[100:700, 100:700] = -32768
    p = write_hgt(tmp_path / "N10E010.hgt", z)
    with pytest.raises(AllVoidError):
        load_terrain(p, bounds_wgs84=(10.2, 10.55, 10.45, 10.75))


def test_load_terrain__bad_resolution_and_no_files(sample_dir):
    with pytest.raises(UsageError, match="resolution_m"):
        load_terrain(sample_dir / SAMPLE, resolution_m=-5)
    with pytest.raises(UsageError, match="no DEM file"):
        load_terrain([])


def test_errors__are_gdgaco_errors_with_exit_code_2():
    for cls in (TerrainFileError, TerrainBoundsError, AllVoidError):
        assert issubclass(cls, GdgacoError) and cls.exit_code == 2


def test_mosaic__latitude_seam_shares_the_row_once(tmp_path):
    south = rolling_tile(seed=3)
    north = rolling_tile(seed=4)
    north[-1, :] = south[0, :]  # SRTM neighbours share the edge row, values equal
    a = write_hgt(tmp_path / "N10E010.hgt", south)
    b = write_hgt(tmp_path / "N11E010.hgt", north)
    m = read_mosaic([a, b])
    assert m.heights_m.shape == (2401, 1201)
    assert np.array_equal(m.heights_m[:1201], north.astype(np.float32))
    assert np.array_equal(m.heights_m[1200:], south.astype(np.float32))
    t = load_terrain([a, b], bounds_wgs84=(10.3, 10.8, 10.7, 11.2))  # straddles lat 11
    assert np.isfinite(t.elevation_m).all() and t.voids_filled == 0


def test_load_terrain__a_void_in_one_tile_is_taken_from_its_neighbour(tmp_path):
    west, east = rolling_tile(seed=5), rolling_tile(seed=6)
    east[:, 0] = west[:, -1]
    west[500:510, -1] = -32768  # void on the shared column in the west tile only
    a = write_hgt(tmp_path / "N10E010.hgt", west)
    b = write_hgt(tmp_path / "N10E011.hgt", east)
    m = read_mosaic([a, b])
    assert not m.void_mask.any()
    assert np.array_equal(m.heights_m[500:510, 1200], east[500:510, 0].astype(np.float32))


def test_load_terrain__files_in_different_crs_are_composited_in_order(shared_data, tmp_path):
    """A UTM GeoTIFF of part of N50E008 first, the .hgt second: the .hgt fills the rest."""
    hgt = _tile(shared_data, "N50E008")
    from rasterio.warp import calculate_default_transform, reproject

    with rasterio.open(hgt) as src:
        win = rasterio.windows.from_bounds(8.3, 50.3, 8.5, 50.5, transform=src.transform)
        win = win.round_offsets().round_lengths()  # whole pixels, or the copy is misregistered
        data = src.read(1, window=win).astype(np.float32)
        data[data == -32768] = np.nan
        st = src.window_transform(win)
        tr, w, h = calculate_default_transform(src.crs, "EPSG:32632", data.shape[1], data.shape[0],
                                               *rasterio.windows.bounds(win, src.transform), resolution=90.0)
        utm = np.full((h, w), np.nan, np.float32)
        reproject(data, utm, src_transform=st, src_crs=src.crs, dst_transform=tr, dst_crs="EPSG:32632",
                  src_nodata=np.nan, dst_nodata=np.nan, resampling=rasterio.enums.Resampling.bilinear)
    tif = write_geotiff(tmp_path / "utm.tif", utm, crs="EPSG:32632", transform=tr, nodata=np.nan)
    bounds = (8.4, 50.35, 8.6, 50.45)  # half inside the UTM file, half only in the tile
    both = load_terrain([tif, hgt], bounds_wgs84=bounds, resolution_m=92.0)
    only = load_terrain(hgt, bounds_wgs84=bounds, resolution_m=92.0)
    assert load_terrain([tif, hgt], bounds_wgs84=bounds).resolution_m == pytest.approx(90.0)  # finest
    assert both.shape == only.shape and np.isfinite(both.elevation_m).all()
    x_edge = both.frame.to_local(50.4, 8.5)[0]
    xs, _ = both.cell_center_xy(0, np.arange(both.shape[1]))
    east = xs > x_edge + 500  # only the .hgt there: identical
    np.testing.assert_allclose(both.elevation_m[:, east], only.elevation_m[:, east], atol=1e-3)
    west = xs < x_edge - 500  # the UTM file (twice resampled): close
    diff = both.elevation_m[:, west] - only.elevation_m[:, west]
    assert np.median(np.abs(diff)) < 1.5 and abs(float(diff.mean())) < 0.5
    assert not np.array_equal(both.elevation_m[:, west], only.elevation_m[:, west])  # really the UTM file


def test_open__hgt_gz_in_memory_fallback_reads_like_gdal(shared_data, tmp_path):
    from gdgaco_mav.geo import dem

    src = _tile(shared_data, "N50E009")
    g = tmp_path / "n50e009.hgt.gz"
    with open(src, "rb") as fi, gzip.open(g, "wb", compresslevel=1) as fo:
        shutil.copyfileobj(fi, fo)
    ds = dem._open_hgt_gz_in_memory(str(g))
    with rasterio.open(src) as ref:
        assert ds.bounds == pytest.approx(ref.bounds)
        assert np.array_equal(ds.read(1), ref.read(1))
    ds.close()


def test_load_terrain__srtm1_tile_is_recognised_at_30_m(tmp_path):
    u = np.linspace(0, 6 * np.pi, 3601)
    z = np.round(400 + 80 * np.sin(u)[:, None] + 60 * np.cos(1.7 * u)[None, :]).astype(np.int16)  # cheap, smooth
    p = write_hgt(tmp_path / "N10E010.hgt", z)
    t = load_terrain(p, bounds_wgs84=(10.40, 10.40, 10.45, 10.45))
    assert t.resolution_m == pytest.approx(30.7, abs=0.1)  # 1 arc-second of latitude at 10° N
    with rasterio.open(p) as ds:
        assert ds.shape == (3601, 3601)
    lat, lon, _ = t.frame.to_geodetic(*t.cell_center_xy(10, 10))
    row, col = (11 - float(lat)) * 3600, (float(lon) - 10) * 3600
    assert float(t.elevation_m[10, 10]) == pytest.approx(
        float(z[int(round(row)), int(round(col))]), abs=3.0)


def test_load_terrain__corrupt_zip_or_gz_stream_is_an_error_not_garbage(shared_data, tmp_path):
    src = _tile(shared_data, "N50E008")
    z = tmp_path / "N50E008.hgt.zip"
    with zipfile.ZipFile(z, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.write(src, "N50E008.hgt")
    data = bytearray(z.read_bytes())
    data[5000:6000] = b"\x01" * 1000  # inside the deflate stream: GDAL alone would read garbage
    z.write_bytes(bytes(data))
    with pytest.raises(TerrainFileError, match=r"N50E008\.hgt\.zip: corrupt compressed data"):
        load_terrain(z)
    g = tmp_path / "N50E008.hgt.gz"
    raw = gzip.compress(src.read_bytes(), compresslevel=1)
    g.write_bytes(raw[: len(raw) // 2] + raw[-4:])  # truncated stream, trailer still says 2884802 bytes
    with pytest.raises(TerrainFileError, match=r"N50E008\.hgt\.gz: corrupt compressed data"):
        load_terrain(g)


def test_load_terrain__south_up_raster_is_refused(tmp_path):
    p = write_geotiff(tmp_path / "southup.tif", np.ones((20, 20), np.float32), crs="EPSG:4326",
                      transform=Affine(0.01, 0, 8.0, 0, 0.01, 50.0))
    with pytest.raises(TerrainFileError, match=r"southup\.tif: only north-up"):
        load_terrain(p)


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=12, deadline=None)
@given(w=st.floats(8.451, 8.60), s=st.floats(50.035, 50.19), dw=st.floats(0.01, 0.04), ds=st.floats(0.01, 0.04),
       res=st.sampled_from([None, 50.0, 140.0]))
def test_load_terrain__any_bounds_inside_the_sample_give_a_full_grid_within_the_source_range(
        sample_dir, w, s, dw, ds, res):
    sample = sample_dir / SAMPLE
    with rasterio.open(sample) as src:
        raw = src.read(1)
    valid = raw[raw != -32768]
    t = load_terrain(sample, bounds_wgs84=(w, s, w + dw, s + ds), resolution_m=res)
    assert np.isfinite(t.elevation_m).all()
    assert valid.min() - 1e-3 <= t.elevation_m.min() and t.elevation_m.max() <= valid.max() + 1e-3
    bw, bs, be, bn = t.bounds_wgs84
    assert w - 1e-6 <= bw and bs >= s - 1e-6 and be <= w + dw + 1e-6 and bn <= s + ds + 1e-6  # inside the request
    # and it fills the request to within one cell
    x0, y0, _ = t.frame.to_local(s, w)
    x1, y1, _ = t.frame.to_local(s + ds, w + dw)
    assert (x1 - x0) - t.shape[1] * t.resolution_m < 2.5 * t.resolution_m + 30


def test_fill_voids__void_clusters_boxed_like_scipy_label_and_find_objects():
    from scipy import ndimage  # the slow reference (the product does not import it)

    from gdgaco_mav.geo.dem import _clusters

    rng = np.random.default_rng(11)
    for _ in range(300):
        blocks = rng.random(tuple(int(k) for k in rng.integers(1, 25, 2))) < rng.uniform(0.0, 0.6)
        labels, _ = ndimage.label(blocks, structure=np.ones((3, 3), dtype=bool))
        want = [(s[0].start, s[0].stop, s[1].start, s[1].stop) for s in ndimage.find_objects(labels)]
        assert _clusters(blocks) == want  # same boxes, same order (the fill of one box feeds the next)
