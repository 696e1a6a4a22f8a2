"""DEM files → one :class:`~gdgaco_mav.geo.terrain.Terrain` on a local metric grid.

``load_terrain`` reads SRTM ``.hgt`` tiles (SRTM1 3601² and SRTM3 1201², plain, ``.hgt.zip``
or ``.hgt.gz``) and GeoTIFF (or any GDAL raster) DEMs/DSMs in any CRS, and returns heights on the
grid of a :class:`~gdgaco_mav.geo.frame.LocalFrame` centred on the area of interest.

Pipeline (see ``docs/terrain.md``):

1. **Open and validate** every file (missing, truncated/wrong-sized ``.hgt``, ``.hgt`` name without
   coordinates, unreadable or un-georeferenced raster: :class:`TerrainFileError` naming the file).
2. **Area of interest**: ``bounds_wgs84`` (W, S, E, N degrees), or ``start_goal`` plus
   ``margin_m``, or the whole extent of the files. The frame origin is the centre of that area.
3. **Mosaic** per *grid group*: files sharing CRS, pixel size and pixel alignment (all SRTM3 tiles,
   say) are pasted onto one common pixel grid, so the edge row/column neighbouring SRTM tiles share
   (pixel-is-point) lands on the same pixel: no gap, no duplicate. Only the window the local grid
   needs (plus a small pad) is read from each file. Where two files give the same pixel the first
   valid value wins.
4. **Voids** (the file's nodata, -32768 for SRTM, or NaN) are filled by inverse-distance
   interpolation from the valid neighbours (``rasterio.fill.fillnodata``) *before* resampling, so a
   void never enters a height. Sea (0) and negative heights are valid.
5. **Reproject** each group with ``rasterio.warp.reproject`` (bilinear) onto the local grid; groups
   are composited in the order the files were given. The void mask follows with ``max``
   resampling, so a local cell is marked when any void source pixel fell into it.

Native resolution (the default) is the **north-south pixel size in metres** of the finest file
(SRTM3: 3″ ≈ 92.6 m; SRTM1: 1″ ≈ 30.9 m; a projected GeoTIFF: its y pixel size).
"""

from __future__ import annotations

import contextlib
import gzip
import logging
import math
import os
import re
import struct
import zipfile
import zlib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pyproj
import rasterio
import rasterio.errors
import rasterio.fill
import rasterio.warp
import rasterio.windows
from affine import Affine
from rasterio._err import CPLE_BaseError as RasterioCPLError
from rasterio.enums import Resampling

from gdgaco_mav.errors import AllVoidError, TerrainBoundsError, TerrainFileError, UsageError
from gdgaco_mav.geo.frame import LocalFrame
from gdgaco_mav.geo.source import SourceRaster
from gdgaco_mav.geo.terrain import PLAUSIBLE_MAX_M, PLAUSIBLE_MIN_M, Terrain, implausible

log = logging.getLogger(__name__)

#: SRTM tile sizes: samples per side → name
SRTM_SIDES = {1201: "SRTM3", 3601: "SRTM1"}
SRTM_VOID = -32768
_HGT_NAME = re.compile(r"^([NS])(\d{2})([EW])(\d{3})", re.IGNORECASE)
#: pixels read around the needed window (bilinear kernel + void-fill context)
_PAD_PX = 8
#: block size (pixels) used to box void clusters before filling
_FILL_BLOCK = 64
_UNREACHED = np.float32(-1e30)
#: GDAL warper working memory per reprojection (MB)
_WARP_MEM_MB = 32
#: largest local grid accepted (cells)
MAX_CELLS = 60_000_000
_WGS84 = pyproj.CRS.from_epsg(4326)
#: what rasterio/GDAL raise on unreadable files (CPLE_* errors are not RasterioError subclasses)
#: what rasterio raises for a file it cannot read (a damaged header may also hold a CRS string
#: that is not UTF-8: UnicodeDecodeError from rasterio's read_crs, found by make fuzz)
_GDAL_ERRORS: tuple[type[BaseException], ...] = (rasterio.errors.RasterioError, RasterioCPLError, UnicodeError)
_GEOD = pyproj.Geod(ellps="WGS84")

PathLike = str | os.PathLike[str]


# --- opening and validating files ---------------------------------------------------------------
@dataclass(slots=True, kw_only=True)
class _Source:
    """One opened DEM file."""

    path: str  #: as the user gave it (for messages)
    gdal_path: str  #: what rasterio opens
    crs: pyproj.CRS
    transform: Affine
    width: int
    height: int
    nodata: float | None
    ds: rasterio.io.DatasetReader = field(repr=False)

    @property
    def res(self) -> tuple[float, float]:
        return abs(self.transform.a), abs(self.transform.e)


def _hgt_kind(name: str) -> str | None:
    low = name.lower()
    for suffix in (".hgt.zip", ".hgt.gz", ".hgt"):
        if low.endswith(suffix):
            return suffix
    return None


def _check_hgt_name(path: str, name: str) -> None:
    if not _HGT_NAME.match(name):
        raise TerrainFileError(
            f"{path}: SRTM .hgt name must start with the tile's south-west corner like N50E008 "
            f"(the georeference comes from the name), got {name!r}")


def _check_hgt_size(path: str, nbytes: int) -> None:
    sides = [s for s in SRTM_SIDES if s * s * 2 == nbytes]
    if not sides:
        expected = " or ".join(f"{s * s * 2} ({SRTM_SIDES[s]} {s}x{s})" for s in SRTM_SIDES)
        raise TerrainFileError(f"{path}: {nbytes} bytes, expected {expected}: truncated or not an SRTM tile")


def _gdal_path(path: str) -> str:
    """Validate an ``.hgt``-family file and return the GDAL path to open (plain files unchanged)."""
    base = os.path.basename(path)
    kind = _hgt_kind(base)
    if kind is None:
        return path
    if kind == ".hgt":
        _check_hgt_name(path, base)
        _check_hgt_size(path, os.path.getsize(path))
        return path
    if kind == ".hgt.gz":
        inner = base[: -len(".gz")]
        _check_hgt_name(path, inner)
        try:
            with open(path, "rb") as fh:
                magic = fh.read(2)
                fh.seek(-4, os.SEEK_END)
                isize = struct.unpack("<I", fh.read(4))[0]
        except OSError as exc:
            raise TerrainFileError(f"{path}: cannot read ({exc.strerror or exc})") from None
        if magic != b"\x1f\x8b":
            raise TerrainFileError(f"{path}: not a gzip file")
        _check_hgt_size(path, isize)
        _check_stream(path, lambda: gzip.open(path, "rb"))
        # GDAL's SRTMHGT driver identifies tiles by name: /vsigzip/ of a name ending in .hgt.gz is
        # not recognised, so open the gzip stream under the inner name via the SRTMHGT driver.
        return f"/vsigzip/{os.path.abspath(path)}"
    # .hgt.zip
    try:
        with zipfile.ZipFile(path) as zf:
            members = [m for m in zf.infolist() if m.filename.lower().endswith(".hgt")]
    except (zipfile.BadZipFile, OSError) as exc:
        raise TerrainFileError(f"{path}: not a readable zip archive ({exc})") from None
    if len(members) != 1:
        raise TerrainFileError(f"{path}: expected exactly one .hgt inside the zip, found {len(members)}")
    inner = members[0]
    _check_hgt_name(path, os.path.basename(inner.filename))
    _check_hgt_size(f"{path}!{inner.filename}", inner.file_size)
    _check_stream(path, lambda: _zip_member(path, inner))
    return f"/vsizip/{os.path.abspath(path)}/{inner.filename}"


@contextlib.contextmanager
def _zip_member(path: str, member: zipfile.ZipInfo):
    with zipfile.ZipFile(path) as zf, zf.open(member) as fh:
        yield fh


def _check_stream(path: str, opener) -> None:
    """Decompress a whole member once so its CRC is checked: GDAL's /vsizip/ and /vsigzip/ hand
    out garbage heights from a corrupt deflate stream without an error."""
    try:
        with opener() as fh:
            while fh.read(1 << 22):
                pass
    except (OSError, EOFError, zlib.error, zipfile.BadZipFile) as exc:
        raise TerrainFileError(f"{path}: corrupt compressed data ({_one_line(exc)})") from None


def _open_source(path: PathLike) -> _Source:
    p = os.fspath(path)
    if not os.path.exists(p):
        raise TerrainFileError(f"{p}: no such file")
    if os.path.isdir(p):
        raise TerrainFileError(f"{p}: is a directory, expected a DEM file")
    gpath = _gdal_path(p)
    kwargs = {}
    if gpath.startswith("/vsigzip/"):
        kwargs["driver"] = "SRTMHGT"
    try:
        ds = rasterio.open(gpath, **kwargs)
    except _GDAL_ERRORS as exc:
        if gpath.startswith("/vsigzip/"):
            # Older/newer GDALs differ in recognising SRTM names inside /vsigzip/: decompress to
            # memory instead (a tile is at most 26 MB) under its inner name.
            ds = _open_hgt_gz_in_memory(p)
        else:
            raise TerrainFileError(f"{p}: not a readable raster ({_one_line(exc)})") from None
    if ds.crs is None or ds.transform == Affine.identity():
        ds.close()
        raise TerrainFileError(f"{p}: not georeferenced (no CRS or geotransform)")
    if ds.count < 1:
        ds.close()
        raise TerrainFileError(f"{p}: has no raster band")
    t = ds.transform
    if not all(math.isfinite(v) for v in (t.a, t.b, t.c, t.d, t.e, t.f)):  # a damaged header (make fuzz)
        ds.close()
        raise TerrainFileError(f"{p}: invalid geotransform (non-finite values)")
    if t.b != 0 or t.d != 0:
        ds.close()
        raise TerrainFileError(f"{p}: rotated geotransforms are not supported")
    if t.a <= 0 or t.e >= 0:
        ds.close()
        raise TerrainFileError(f"{p}: only north-up rasters are supported (pixel size {t.a:g}, {t.e:g})")
    nodata = ds.nodata
    if nodata is None and _hgt_kind(os.path.basename(p)):
        nodata = float(SRTM_VOID)
    try:  # a CRS that PROJ cannot convert to WGS84 is as unusable as none (found by make fuzz)
        crs = pyproj.CRS.from_user_input(ds.crs.to_wkt())
        pyproj.Transformer.from_crs(crs, _WGS84, always_xy=True)
    except (pyproj.exceptions.CRSError, pyproj.exceptions.ProjError) as exc:
        ds.close()
        raise TerrainFileError(f"{p}: unusable CRS ({_one_line(exc)})") from None
    return _Source(path=p, gdal_path=gpath, crs=crs,
                   transform=t, width=ds.width, height=ds.height, nodata=nodata, ds=ds)


def _open_hgt_gz_in_memory(path: str) -> rasterio.io.DatasetReader:
    from rasterio.io import MemoryFile

    try:
        with gzip.open(path, "rb") as fh:
            raw = fh.read()
    except (OSError, EOFError, zlib.error) as exc:
        raise TerrainFileError(f"{path}: corrupt gzip stream ({_one_line(exc)})") from None
    _check_hgt_size(path, len(raw))
    side = int(round(math.sqrt(len(raw) // 2)))
    m = _HGT_NAME.match(os.path.basename(path))
    assert m is not None
    lat = int(m.group(2)) * (1 if m.group(1).upper() == "N" else -1)
    lon = int(m.group(4)) * (1 if m.group(3).upper() == "E" else -1)
    step = 1.0 / (side - 1)
    arr = np.frombuffer(raw, dtype=">i2").reshape(side, side).astype(np.int16)
    mem = MemoryFile()
    ds = mem.open(driver="GTiff", width=side, height=side, count=1, dtype="int16", crs="EPSG:4326",
                  transform=Affine(step, 0, lon - step / 2, 0, -step, lat + 1 + step / 2),
                  nodata=SRTM_VOID)
    ds.write(arr, 1)
    return ds  # a writer also reads; the MemoryFile lives as long as the dataset


def _rio_crs(crs: pyproj.CRS) -> rasterio.crs.CRS:
    """A rasterio CRS for GDAL, by authority code when there is one (keeps datum shifts exact)."""
    epsg = crs.to_epsg()
    return rasterio.crs.CRS.from_epsg(epsg) if epsg else rasterio.crs.CRS.from_wkt(crs.to_wkt())


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


# --- grid groups (files on one common pixel grid) ----------------------------------------------
@dataclass(slots=True, kw_only=True)
class _Group:
    sources: list[_Source]
    crs: pyproj.CRS
    res_x: float
    res_y: float
    #: common grid: pixel (0, 0) top-left corner, size in pixels
    x0: float
    y0: float
    width: int
    height: int

    @property
    def transform(self) -> Affine:
        return Affine(self.res_x, 0.0, self.x0, 0.0, -self.res_y, self.y0)

    def offset(self, src: _Source) -> tuple[int, int]:
        """(row, col) of ``src``'s pixel (0, 0) on the common grid."""
        return (int(round((self.y0 - src.transform.f) / self.res_y)),
                int(round((src.transform.c - self.x0) / self.res_x)))


def _same_grid(a: _Source, b: _Source) -> bool:
    if a.crs != b.crs:
        return False
    (ax, ay), (bx, by) = a.res, b.res
    if not (math.isclose(ax, bx, rel_tol=1e-9) and math.isclose(ay, by, rel_tol=1e-9)):
        return False
    if a.transform.e > 0 or b.transform.e > 0 or a.transform.a < 0 or b.transform.a < 0:
        return False
    fx = (b.transform.c - a.transform.c) / ax
    fy = (b.transform.f - a.transform.f) / ay
    return abs(fx - round(fx)) < 1e-3 and abs(fy - round(fy)) < 1e-3


def _groups(sources: Sequence[_Source]) -> list[_Group]:
    buckets: list[list[_Source]] = []
    for s in sources:
        for b in buckets:
            if _same_grid(b[0], s):
                b.append(s)
                break
        else:
            buckets.append([s])
    groups = []
    for b in buckets:
        rx, ry = b[0].res
        x0 = min(s.transform.c for s in b)
        y0 = max(s.transform.f for s in b)
        x1 = max(s.transform.c + s.width * rx for s in b)
        y1 = min(s.transform.f - s.height * ry for s in b)
        groups.append(_Group(sources=b, crs=b[0].crs, res_x=rx, res_y=ry, x0=x0, y0=y0,
                             width=int(round((x1 - x0) / rx)), height=int(round((y0 - y1) / ry))))
    return groups


def _native_resolution_m(group: _Group, frame: LocalFrame) -> float:
    """North-south pixel size of ``group`` in metres, at the centre of the area of interest."""
    if group.crs.is_geographic:
        lat, lon = frame.origin_lat_deg, frame.origin_lon_deg
        half = group.res_y / 2
        _, _, dist = _GEOD.inv(lon, lat - half, lon, lat + half)
        return float(dist)
    factor = group.crs.axis_info[0].unit_conversion_factor if group.crs.axis_info else 1.0
    return float(group.res_y * factor)


def _to_wgs84(crs: pyproj.CRS, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lon, lat) of points in ``crs``."""
    tr = pyproj.Transformer.from_crs(crs, _WGS84, always_xy=True)
    lon, lat = tr.transform(x, y)
    return np.asarray(lon), np.asarray(lat)


def _outline(x0: float, y0: float, x1: float, y1: float, n: int = 33) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    t = np.linspace(0.0, 1.0, n)
    return {"west": (np.full(n, x0), y0 + (y1 - y0) * t), "east": (np.full(n, x1), y0 + (y1 - y0) * t),
            "south": (x0 + (x1 - x0) * t, np.full(n, y0)), "north": (x0 + (x1 - x0) * t, np.full(n, y1))}


def _inscribed_local_rect(frame: LocalFrame, crs: pyproj.CRS, x0: float, y0: float, x1: float, y1: float
                          ) -> tuple[float, float, float, float]:
    """Axis-aligned local rectangle inside the image of the ``crs`` rectangle (x0, y0)-(x1, y1).

    Each local edge is the innermost point of the corresponding (curved) source edge, so every
    local cell has data under it. Returns (x_min, y_min, x_max, y_max) in metres.
    """
    to_local = pyproj.Transformer.from_crs(crs, frame.crs, always_xy=True)
    edges = {k: to_local.transform(*v) for k, v in _outline(x0, y0, x1, y1).items()}
    return (float(np.max(edges["west"][0])), float(np.max(edges["south"][1])),
            float(np.min(edges["east"][0])), float(np.min(edges["north"][1])))


def _group_bounds_wgs84(g: _Group) -> tuple[float, float, float, float]:
    x1 = g.x0 + g.width * g.res_x
    y1 = g.y0 - g.height * g.res_y
    lons, lats = [], []
    for xs, ys in _outline(g.x0, y1, x1, g.y0).values():
        lo, la = _to_wgs84(g.crs, xs, ys)
        lons.append(lo)
        lats.append(la)
    lon = np.concatenate(lons)
    lat = np.concatenate(lats)
    return float(lon.min()), float(lat.min()), float(lon.max()), float(lat.max())


# --- area of interest -----------------------------------------------------------------------------
def _check_bounds(bounds: Sequence[float]) -> tuple[float, float, float, float]:
    try:
        w, s, e, n = (float(v) for v in bounds)
    except (TypeError, ValueError):
        raise UsageError(f"bounds_wgs84 {bounds!r}: expected four numbers W,S,E,N in degrees") from None
    if not all(math.isfinite(v) for v in (w, s, e, n)):
        raise UsageError(f"bounds_wgs84 {bounds!r}: must be finite")
    if not (-180 <= w < e <= 180 and -90 <= s < n <= 90):
        raise UsageError(f"bounds_wgs84 {w},{s},{e},{n}: need -180 <= W < E <= 180 and -90 <= S < N <= 90")
    return w, s, e, n


def _fmt_bounds(b: Sequence[float]) -> str:
    return f"lon {b[0]:.4f}..{b[2]:.4f}, lat {b[1]:.4f}..{b[3]:.4f}"


def _union(bs: Iterable[tuple[float, float, float, float]]) -> tuple[float, float, float, float]:
    bl = list(bs)
    return (min(b[0] for b in bl), min(b[1] for b in bl), max(b[2] for b in bl), max(b[3] for b in bl))


def _area_of_interest(groups: list[_Group], bounds_wgs84, start_goal, margin_m: float
                      ) -> tuple[LocalFrame, tuple[float, float, float, float], str]:
    """The local frame and the local rectangle (x_min, y_min, x_max, y_max) to grid, plus a label."""
    data_b = _union(_group_bounds_wgs84(g) for g in groups)
    if bounds_wgs84 is not None and start_goal is not None:
        raise UsageError("give bounds_wgs84 or start_goal, not both")
    if bounds_wgs84 is not None:
        w, s, e, n = _check_bounds(bounds_wgs84)
        tol = 1e-9
        if w < data_b[0] - tol or s < data_b[1] - tol or e > data_b[2] + tol or n > data_b[3] + tol:
            raise TerrainBoundsError(
                f"bounds {w},{s},{e},{n} extend outside the tiles (they cover {_fmt_bounds(data_b)})")
        frame = LocalFrame(origin_lat_deg=(s + n) / 2, origin_lon_deg=(w + e) / 2)
        rect = _inscribed_local_rect(frame, _WGS84, w, s, e, n)
        return frame, rect, "bounds"
    if start_goal is not None:
        if not math.isfinite(margin_m) or margin_m < 0:
            raise UsageError(f"margin_m {margin_m!r}: must be >= 0")
        try:
            (la0, lo0), (la1, lo1) = ((float(a), float(b)) for a, b in start_goal)
        except (TypeError, ValueError):
            raise UsageError(f"start_goal {start_goal!r}: expected ((lat, lon), (lat, lon))") from None
        for what, la, lo in (("start", la0, lo0), ("goal", la1, lo1)):
            if not (math.isfinite(la) and math.isfinite(lo) and -90 <= la <= 90 and -180 <= lo <= 180):
                raise UsageError(f"{what} {la},{lo}: not a valid latitude,longitude")
            if not (data_b[0] <= lo <= data_b[2] and data_b[1] <= la <= data_b[3]):
                raise TerrainBoundsError(f"{what} {la},{lo} is outside the tiles (they cover {_fmt_bounds(data_b)})")
        frame = LocalFrame(origin_lat_deg=(la0 + la1) / 2, origin_lon_deg=(lo0 + lo1) / 2)
        x, y, _ = frame.to_local(np.array([la0, la1]), np.array([lo0, lo1]))
        rect = (float(x.min()) - margin_m, float(y.min()) - margin_m,
                float(x.max()) + margin_m, float(y.max()) + margin_m)
        # Clip the margin to what the tiles hold (the start and goal themselves are inside).
        rects = []
        for g in groups:
            f0 = _inscribed_local_rect(frame, g.crs, g.x0, g.y0 - g.height * g.res_y,
                                       g.x0 + g.width * g.res_x, g.y0)
            rects.append(f0)
        data_rect = (min(r[0] for r in rects), min(r[1] for r in rects),
                     max(r[2] for r in rects), max(r[3] for r in rects))
        clipped = (max(rect[0], data_rect[0]), max(rect[1], data_rect[1]),
                   min(rect[2], data_rect[2]), min(rect[3], data_rect[3]))
        if clipped != rect:
            log.warning("margin of %.0f m around start/goal clipped to the tiles' extent", margin_m)
        return frame, clipped, "start/goal area"
    w, s, e, n = data_b
    frame = LocalFrame(origin_lat_deg=(s + n) / 2, origin_lon_deg=(w + e) / 2)
    rects = [_inscribed_local_rect(frame, g.crs, g.x0, g.y0 - g.height * g.res_y, g.x0 + g.width * g.res_x, g.y0)
             for g in groups]
    rect = (min(r[0] for r in rects), min(r[1] for r in rects), max(r[2] for r in rects), max(r[3] for r in rects))
    return frame, rect, "extent of the files"


# --- reading, void filling, reprojection ----------------------------------------------------
def _read_group_window(g: _Group, frame: LocalFrame, dst_transform: Affine, ny: int, nx: int
                       ) -> tuple[np.ndarray, np.ndarray, Affine] | None:
    """Read the part of ``g`` under the local grid: (heights float32 with NaN = not covered,
    void mask, transform). ``None`` if the group does not touch the grid."""
    # Local grid outline + a coarse interior lattice → group CRS → pixel window.
    uu, vv = np.meshgrid(np.linspace(0, nx, 17), np.linspace(0, ny, 17))
    t = dst_transform
    xs = t.a * uu.ravel() + t.b * vv.ravel() + t.c
    ys = t.d * uu.ravel() + t.e * vv.ravel() + t.f
    tr = pyproj.Transformer.from_crs(frame.crs, g.crs, always_xy=True)
    gx, gy = tr.transform(np.asarray(xs), np.asarray(ys))
    return _read_group(g, *_pixel_window(g, gx, gy, pad=_PAD_PX))


def _pixel_window(g: _Group, gx: np.ndarray, gy: np.ndarray, *, pad: int) -> tuple[int, int, int, int]:
    """Rows [row0, row1) × cols [col0, col1) of ``g``'s grid covering points (gx, gy) plus ``pad``."""
    col0 = int(math.floor((np.min(gx) - g.x0) / g.res_x + 1e-9)) - pad
    col1 = int(math.ceil((np.max(gx) - g.x0) / g.res_x - 1e-9)) + pad
    row0 = int(math.floor((g.y0 - np.max(gy)) / g.res_y + 1e-9)) - pad
    row1 = int(math.ceil((g.y0 - np.min(gy)) / g.res_y - 1e-9)) + pad
    return max(row0, 0), min(row1, g.height), max(col0, 0), min(col1, g.width)


def _read_group(g: _Group, row0: int, row1: int, col0: int, col1: int
                ) -> tuple[np.ndarray, np.ndarray, Affine] | None:
    """Paste the files of ``g`` into the common-grid window: (heights, voids, transform)."""
    if col0 >= col1 or row0 >= row1:
        return None
    h, w = row1 - row0, col1 - col0
    heights: np.ndarray | None = None  # allocated lazily: a file covering the window is used as is
    voids: np.ndarray | None = None
    covered_any = False
    for src in g.sources:
        orow, ocol = g.offset(src)
        # intersection of the window with this file, in common-grid pixels
        r0, r1 = max(row0, orow), min(row1, orow + src.height)
        c0, c1 = max(col0, ocol), min(col1, ocol + src.width)
        if r0 >= r1 or c0 >= c1:
            continue
        win = rasterio.windows.Window(c0 - ocol, r0 - orow, c1 - c0, r1 - r0)
        try:
            data = src.ds.read(1, window=win, out_dtype=np.float32)
        except _GDAL_ERRORS as exc:
            raise TerrainFileError(f"{src.path}: cannot read pixels ({_one_line(exc)})") from None
        if np.issubdtype(np.dtype(src.ds.dtypes[0]), np.floating):
            bad = ~np.isfinite(data)
            if src.nodata is not None and math.isfinite(src.nodata):
                bad |= data == np.float32(src.nodata)
        else:
            bad = data == np.float32(src.nodata) if src.nodata is not None else np.zeros(data.shape, bool)
        _check_plausible(src.path, data, bad)
        if data.shape == (h, w) and not covered_any:
            # this file covers the whole window and nothing was pasted yet: use its buffer as is
            data[bad] = 0.0
            heights, voids, covered_any = data, bad, True
            continue
        if heights is None:
            heights = np.full((h, w), np.nan, dtype=np.float32)
            voids = np.zeros((h, w), dtype=bool)
        covered_any = True
        hv = heights[r0 - row0:r1 - row0, c0 - col0:c1 - col0]  # views into the window
        vv = voids[r0 - row0:r1 - row0, c0 - col0:c1 - col0]
        # first valid value wins: fill pixels that are still uncovered or void
        take_valid = (np.isnan(hv) | vv) & ~bad
        hv[take_valid] = data[take_valid]
        vv[take_valid] = False
        mark_void = np.isnan(hv) & bad
        vv[mark_void] = True
        hv[mark_void] = 0.0  # placeholder: voids are filled (or reported) by the caller
    if heights is None:  # no file touches the window
        heights = np.full((h, w), np.nan, dtype=np.float32)
        voids = np.zeros((h, w), dtype=bool)
    transform = g.transform @ Affine.translation(col0, row0)
    return heights, voids, transform


def _check_plausible(path: str, data: np.ndarray, bad: np.ndarray) -> None:
    """Heights that are not voids must be plausible terrain (see ``PLAUSIBLE_MIN_M``/``_MAX_M``):
    random bytes, feet, or a 1e30 fill value would otherwise enter every figure downstream."""
    wrong = implausible(data) & ~bad
    if wrong.any():
        r, c = np.argwhere(wrong)[0]
        raise TerrainFileError(
            f"{path}: {int(wrong.sum())} heights outside the plausible {PLAUSIBLE_MIN_M:g}..{PLAUSIBLE_MAX_M:g} m "
            f"(e.g. {float(data[r, c]):g} m; not a DEM in metres, or a nodata value the file does not declare)")


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Mosaic:
    """Files pasted onto their common source pixel grid (no reprojection).

    ``heights_m`` is float32 with NaN where no file has data; ``void_mask`` marks the voids (their
    height is 0 unless ``filled``, then the interpolated value).
    """

    heights_m: np.ndarray
    void_mask: np.ndarray
    transform: Affine
    crs: pyproj.CRS
    filled: bool


def read_mosaic(paths: PathLike | Sequence[PathLike], *, bounds_wgs84: Sequence[float] | None = None,
                fill: bool = False) -> Mosaic:
    """Mosaic files that share one pixel grid (e.g. SRTM3 tiles) on that grid, optionally filled.

    ``bounds_wgs84`` limits the window read (the pixels covering it); default the whole extent.
    This is the first stage of :func:`load_terrain`, exposed for inspection and tests.
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    sources: list[_Source] = []
    try:
        for p in paths:
            sources.append(_open_source(p))
        groups = _groups(sources)
        if len(groups) != 1:
            raise UsageError("read_mosaic: the files do not share one pixel grid (CRS, pixel size, alignment)")
        g = groups[0]
        if bounds_wgs84 is None:
            win = (0, g.height, 0, g.width)
        else:
            w, s, e, n = _check_bounds(bounds_wgs84)
            pts = _outline(w, s, e, n)
            lon = np.concatenate([v[0] for v in pts.values()])
            lat = np.concatenate([v[1] for v in pts.values()])
            gx, gy = pyproj.Transformer.from_crs(_WGS84, g.crs, always_xy=True).transform(lon, lat)
            win = _pixel_window(g, np.asarray(gx), np.asarray(gy), pad=0)
        got = _read_group(g, *win)
        if got is None:
            raise TerrainBoundsError(f"bounds {bounds_wgs84}: outside the tiles")
        heights, voids, transform = got
        if fill:
            heights = fill_voids(heights, voids)
        return Mosaic(heights_m=heights, void_mask=voids, transform=transform, crs=g.crs, filled=fill)
    finally:
        for s_ in sources:
            s_.ds.close()


def fill_voids(heights: np.ndarray, voids: np.ndarray, *, inplace: bool = False) -> np.ndarray:
    """Fill ``voids`` in ``heights`` by inverse-distance interpolation from valid neighbours.

    ``heights`` may hold NaN for "no data here at all" (outside the files); those cells are
    neither used nor filled. Raises :class:`AllVoidError` if no valid cell exists.

    Only boxes around the void clusters are handed to ``rasterio.fill.fillnodata`` (blocks of
    ``_FILL_BLOCK`` pixels holding voids, 8-connected, plus one block of context on each side),
    so the cost follows the voids, not the tile. A void the box's context cannot reach is
    filled from the whole array.
    """
    out = heights if inplace else heights.astype(np.float32, copy=True)
    n_void = int(np.count_nonzero(voids))
    n_uncovered = int(np.count_nonzero(np.isnan(out)))  # voids hold a placeholder, never NaN
    if out.size - n_void - n_uncovered <= 0:
        raise AllVoidError("the area holds no valid elevation (all voids)")
    if not n_void:
        return out
    ny, nx = out.shape
    bs = _FILL_BLOCK
    starts_r, starts_c = np.arange(0, ny, bs), np.arange(0, nx, bs)
    blocks = np.logical_or.reduceat(np.logical_or.reduceat(voids, starts_r, axis=0), starts_c, axis=1)
    out[voids] = np.nan
    unreached = False
    for br0, br1, bc0, bc1 in _clusters(blocks):
        r0, r1 = max(br0 - 1, 0) * bs, min((br1 + 1) * bs, ny)
        c0, c1 = max(bc0 - 1, 0) * bs, min((bc1 + 1) * bs, nx)
        unreached |= _fill_box(out, voids, r0, r1, c0, c1)
    if unreached:  # a void larger than its box's context: use everything
        _fill_box(out, voids, 0, ny, 0, nx)
        left = voids & np.isnan(out)
        if left.any():  # pragma: no cover - fillnodata reaches every cell with the full distance
            from scipy import ndimage  # never reached in practice: scipy stays off the daemon's path

            idx = ndimage.distance_transform_edt(np.isnan(out), return_distances=False, return_indices=True)
            out[left] = out[tuple(i[left] for i in idx)]
    return out


def _clusters(blocks: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Bounding boxes (row0, row1, col0, col1; ends exclusive) of the 8-connected clusters of
    ``blocks`` (a small bool array: one element per block of pixels), in the order of their first
    element in raster order: ``scipy.ndimage.find_objects(label(blocks, 8-connected))``, without
    scipy (the daemon does not import it; the block grid has a few thousand elements at most)."""
    rows, cols = blocks.shape
    seen = np.zeros(blocks.shape, dtype=bool)
    out = []
    for r, c in np.argwhere(blocks).tolist():
        if seen[r, c]:
            continue
        seen[r, c] = True
        stack = [(r, c)]
        r0, r1, c0, c1 = r, r + 1, c, c + 1
        while stack:
            i, j = stack.pop()
            r0, r1, c0, c1 = min(r0, i), max(r1, i + 1), min(c0, j), max(c1, j + 1)
            for a in range(max(i - 1, 0), min(i + 2, rows)):
                for b in range(max(j - 1, 0), min(j + 2, cols)):
                    if blocks[a, b] and not seen[a, b]:
                        seen[a, b] = True
                        stack.append((a, b))
        out.append((r0, r1, c0, c1))
    return out


def _fill_box(out: np.ndarray, voids: np.ndarray, r0: int, r1: int, c0: int, c1: int) -> bool:
    """fillnodata on out[r0:r1, c0:c1]; writes back the void cells only (NaN = no value yet).

    Returns True if some void in the box could not be reached (left NaN)."""
    sub = out[r0:r1, c0:c1]
    vsub = voids[r0:r1, c0:c1]
    valid = ~np.isnan(sub)
    if not valid.any():
        return bool(vsub.any())
    src = np.where(valid, sub, _UNREACHED).astype(np.float32, copy=False)
    filled = np.asarray(rasterio.fill.fillnodata(src, mask=valid.view(np.uint8),
                                                 max_search_distance=float(max(sub.shape)),
                                                 smoothing_iterations=0), dtype=np.float32)
    # a cell fillnodata could not reach keeps the placeholder (a fill is a weighted mean of valid
    # heights, never the placeholder): leave it NaN for the caller's wider pass
    got = filled[vsub]
    miss = got == _UNREACHED
    got[miss] = np.nan
    sub[vsub] = got
    return bool(miss.any())


def load_terrain(paths: PathLike | Sequence[PathLike], *, bounds_wgs84: Sequence[float] | None = None,
                 start_goal: Sequence[Sequence[float]] | None = None, margin_m: float = 2000.0,
                 resolution_m: float | None = None) -> Terrain:
    """Read DEM file(s) into one :class:`Terrain` on a local metric grid.

    :param paths: one or more ``.hgt``/``.hgt.zip``/``.hgt.gz``/GeoTIFF files (mosaicked).
    :param bounds_wgs84: (west, south, east, north) degrees of the area of interest.
    :param start_goal: ``((lat, lon), (lat, lon))``; the area is their bounding box plus ``margin_m``
        (clipped to the tiles). Neither given: the whole extent of the files.
    :param resolution_m: grid spacing in metres; default the native N-S pixel size of the finest file.
    :raises TerrainFileError: a file is missing, truncated, wrongly named or unreadable.
    :raises TerrainBoundsError: the area of interest is not covered by the files.
    :raises AllVoidError: the area holds voids only.
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    paths = list(paths)
    if not paths:
        raise UsageError("no DEM file given")
    if resolution_m is not None and not (math.isfinite(resolution_m) and resolution_m > 0):
        raise UsageError(f"resolution_m {resolution_m!r}: must be a positive number of metres")
    sources: list[_Source] = []
    try:
        for p in paths:
            sources.append(_open_source(p))
        groups = _groups(sources)
        frame, (x0, y0, x1, y1), label = _area_of_interest(groups, bounds_wgs84, start_goal, margin_m)
        native = min(_native_resolution_m(g, frame) for g in groups)
        if not (math.isfinite(native) and native > 0):  # a damaged header: pixel size 0 divided by zero
            raise TerrainFileError(f"{', '.join(s.path for s in sources)}: pixel size {native:g} m: "
                                   "not a usable raster")
        res = float(resolution_m) if resolution_m is not None else native
        if start_goal is not None and margin_m < 1.5 * res:
            # start and goal must lie inside a cell, not on the edge of the grid: a margin under
            # a cell (--margin 0.5, --resolution 5000) said "the start is outside the terrain"
            frame, (x0, y0, x1, y1), label = _area_of_interest(groups, bounds_wgs84, start_goal, 1.5 * res)
        width, height = x1 - x0, y1 - y0
        if (width / res) * (height / res) > MAX_CELLS:  # before any integer: 1e-300 m made 600 digits
            n = (width / res) * (height / res)
            raise UsageError(f"resolution_m {res:g} gives {f'about {n:.3g}' if math.isfinite(n) else 'too many'} "
                             f"cells, more than {MAX_CELLS}")
        nx, ny = int(math.floor(width / res + 1e-9)), int(math.floor(height / res + 1e-9))
        if nx < 1 or ny < 1:
            raise TerrainBoundsError(
                f"the {label} ({width:.0f} m x {height:.0f} m) is smaller than one {res:g} m cell")
        if nx * ny > MAX_CELLS:
            raise UsageError(f"resolution_m {res:g} gives a {ny}x{nx} grid, more than {MAX_CELLS} cells")
        # centre the grid in the rectangle
        x_min = x0 + (width - nx * res) / 2
        y_max = y1 - (height - ny * res) / 2
        dst_transform = Affine(res, 0.0, x_min, 0.0, -res, y_max)
        dst_crs = _rio_crs(frame.crs)
        elev = np.full((ny, nx), np.nan, dtype=np.float32)
        vmask = np.zeros((ny, nx), dtype=bool)
        any_valid = False
        source = None
        if len(groups) > 1:
            log.warning("the DEM files lie on %d different pixel grids: terrain checks use the planning grid, "
                        "not the source rasters", len(groups))
        for g in groups:
            got = _read_group_window(g, frame, dst_transform, ny, nx)
            if got is None:
                continue
            heights, voids, src_transform = got
            try:
                filled = fill_voids(heights, voids, inplace=True)
            except AllVoidError:
                continue
            del heights
            first = not any_valid
            any_valid = True
            src_crs = _rio_crs(g.crs)
            part = elev if first else np.full((ny, nx), np.nan, dtype=np.float32)
            rasterio.warp.reproject(filled, part, src_transform=src_transform, src_crs=src_crs,
                                    src_nodata=np.nan, dst_transform=dst_transform, dst_crs=dst_crs,
                                    dst_nodata=np.nan, resampling=Resampling.bilinear, warp_mem_limit=_WARP_MEM_MB)
            if len(groups) == 1:
                source = _source_raster(g, frame, filled, voids, src_transform)
            del filled
            if voids.any():
                vpart = np.zeros((ny, nx), dtype=np.uint8)
                rasterio.warp.reproject(voids.view(np.uint8), vpart, src_transform=src_transform,
                                        src_crs=src_crs, dst_transform=dst_transform, dst_crs=dst_crs,
                                        resampling=Resampling.max, warp_mem_limit=_WARP_MEM_MB)
                vpart = vpart.view(bool)
            else:
                vpart = None
            if first:
                if vpart is not None:
                    vmask = vpart
            else:
                # a cell takes this group's height where it had none yet, or where it only had a
                # filled void and this group has a real height there
                use = ~np.isnan(part) & np.isnan(elev)
                if vmask.any():
                    use |= ~np.isnan(part) & vmask & (~vpart if vpart is not None else True)
                elev[use] = part[use]
                vmask[use] = vpart[use] if vpart is not None else False
            del part
            del voids
        if not any_valid:
            raise AllVoidError(f"the {label} holds no valid elevation in {', '.join(s.path for s in sources)} "
                               "(all voids)")
        missing = np.isnan(elev)
        if missing.any():
            raise TerrainBoundsError(
                f"the {label} is not fully covered by the tiles: {int(missing.sum())} of {elev.size} cells "
                "have no data (tiles not adjacent, or area beyond them)")
    finally:
        for s in sources:
            s.ds.close()
    nvoid = int(vmask.sum())
    if nvoid:
        log.info("filled %d void cells by interpolation", nvoid)
    return Terrain(elevation_m=elev, resolution_m=res, x_min_m=x_min, y_max_m=y_max, frame=frame,
                   voids_filled=nvoid, sources=tuple(s.path for s in sources),
                   void_mask=vmask if nvoid else None, source=source)


def _source_raster(g: _Group, frame: LocalFrame, filled: np.ndarray, voids: np.ndarray, transform: Affine
                   ) -> SourceRaster:
    """The filled source window as a :class:`SourceRaster` (pixels outside every file, in a
    gap between tiles, take the nearest covered height: they never lie under the grid)."""
    heights = filled
    if np.isnan(heights).any():
        from scipy import ndimage

        gap = np.isnan(heights)
        idx = ndimage.distance_transform_edt(gap, return_distances=False, return_indices=True)
        heights = heights[tuple(idx)]
    if g.crs.is_geographic:
        lat, lon = frame.origin_lat_deg, frame.origin_lon_deg
        _, _, px = _GEOD.inv(lon - g.res_x / 2, lat, lon + g.res_x / 2, lat)
        py = _native_resolution_m(g, frame)
    else:
        factor = g.crs.axis_info[0].unit_conversion_factor if g.crs.axis_info else 1.0
        px, py = g.res_x * factor, g.res_y * factor
    names = ", ".join(os.path.basename(s.path) for s in g.sources)
    return SourceRaster(heights_m=np.ascontiguousarray(heights, dtype=np.float32), void_mask=voids.copy(),
                        transform=transform, crs=g.crs, label=names, pixel_size_m=(float(px), float(py)))
