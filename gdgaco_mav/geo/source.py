"""The source raster under a :class:`~gdgaco_mav.geo.terrain.Terrain`: the heights as the DEM file
gives them, at the file's own pixel spacing, with the voids that were filled.

The planning grid is a resampled copy (a local metric grid with square cells), and resampling
cuts ridges and fills gorges. Every terrain check that guards a vehicle is therefore made on
*this* surface, never on the grid:

* :meth:`SourceSurface.height_at`: bilinear between source pixel centres (what ArduPilot's
  terrain code does with its own grid), clamped at the raster's edge;
* :meth:`SourceSurface.guard_at`: ``max(bilinear, nearest pixel)`` of the **guard raster**, i.e.
  the source heights raised by ``void_extra_m`` on filled voids and dilated by a grey-scale
  maximum over a disc of radius ``lateral_margin_m`` (the vehicle's cross-track error). It is
  never lower than the source data under any point within the margin;
* :meth:`SourceSurface.void_at`: a point whose bilinear support (its four surrounding pixels)
  holds a filled void.

Positions are local metres of the terrain's frame; they map to fractional pixel coordinates
``(u, v)`` (``u`` along the raster's columns, ``v`` along its rows, pixel centre ``(i, j)`` at
``u = i, v = j``) by pyproj and the raster's affine transform. :meth:`grid_uv` gives the pixel
coordinates of every grid cell centre (transformed on a coarse lattice and interpolated, which
is exact to < 1e-3 pixel), the input of the planner's kernels.

A terrain built from an array (tests, synthetic grids) has no file behind it:
:func:`surface_of` then uses the grid itself as its source (pixel = cell), so every caller has
one code path.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field

import numpy as np
import pyproj
from affine import Affine

from gdgaco_mav.geo.terrain import Terrain

#: coarse lattice step (cells) on which grid centres are transformed before interpolation
_LATTICE = 16
#: rows of the grid per block in :meth:`SourceSurface.grid_jacobian`
_JAC_ROWS = 64
#: sampling step along segments, in source pixels: clearance (4 samples per pixel crossed) ...
SAMPLE_STEP_PX = 0.25
#: ... and a rover's grade and cross slope (eq. 4 between samples half a pixel apart)
GROUND_STEP_PX = 0.5


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class SourceRaster:
    """One source window: filled heights on the file's pixel grid and where voids were."""

    heights_m: np.ndarray  #: (rows, cols) float32, voids filled, metres AMSL
    void_mask: np.ndarray  #: (rows, cols) bool, True where the file had a void
    transform: Affine  #: pixel-corner transform in ``crs``
    crs: pyproj.CRS
    label: str  #: file name(s), for reports
    pixel_size_m: tuple[float, float]  #: (along columns/E-W, along rows/N-S) metres at the area centre

    def __post_init__(self) -> None:
        if self.heights_m.ndim != 2 or self.heights_m.shape != self.void_mask.shape:
            raise ValueError("heights_m and void_mask must be 2-D arrays of one shape")
        if not np.isfinite(self.heights_m).all():
            raise ValueError("source heights hold NaN or infinite values (voids must be filled)")


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Profile:
    """Samples of the source along one straight segment (local metres)."""

    x_m: np.ndarray
    y_m: np.ndarray
    height_m: np.ndarray  #: bilinear source height
    surface_m: np.ndarray  #: max(bilinear, nearest pixel) of the source (what ``min_agl`` is measured on)
    guard_m: np.ndarray  #: the guard raster (voids raised, laterally dilated) at the samples
    void: np.ndarray  #: bool, the sample's bilinear support holds a filled void
    horizontal_m: float
    #: the nearest-pixel surface exactly (:func:`nearest_chords`) of the source and of the guard raster
    chords: tuple[np.ndarray, np.ndarray, np.ndarray] = ()
    guard_chords: tuple[np.ndarray, np.ndarray, np.ndarray] = ()

    def clearance_m(self, z0_m: float, z1_m: float, *, guard: bool = False) -> float:
        """Least height of the straight line from altitude ``z0_m`` to ``z1_m`` above the source
        (``guard``: above the guard raster): bilinear at the samples, nearest pixel exactly."""
        s = np.linspace(0.0, 1.0, self.x_m.size)
        alt = z0_m + (z1_m - z0_m) * s
        ta, tb, h = self.guard_chords if guard else self.chords
        low = np.minimum(z0_m + (z1_m - z0_m) * ta, z0_m + (z1_m - z0_m) * tb)
        return float(min(np.min(alt - (self.guard_m if guard else self.height_m)), np.min(low - h)))


@dataclass(eq=False)
class SourceSurface:
    """The source raster seen from one local frame (see the module docstring)."""

    raster: SourceRaster
    frame_crs: pyproj.CRS
    identity: bool = False  #: pixel coordinates are grid coordinates (no file behind the terrain)
    _inv: Affine = field(init=False, repr=False)
    _tr: pyproj.Transformer | None = field(init=False, repr=False)
    _guards: dict = field(init=False, repr=False, default_factory=dict)

    def __post_init__(self) -> None:
        self._inv = ~self.raster.transform
        self._tr = None if self.identity else pyproj.Transformer.from_crs(self.frame_crs, self.raster.crs,
                                                                             always_xy=True)

    # --- geometry ---------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        return self.raster.heights_m.shape  # type: ignore[return-value]

    @property
    def step_m(self) -> float:
        """Sampling step along a segment: a quarter of the finer pixel spacing, in metres."""
        return SAMPLE_STEP_PX * min(self.raster.pixel_size_m)

    def n_samples(self, p_xy, q_xy, *, step_m: float | None = None, step_px: float = SAMPLE_STEP_PX) -> int:
        """Samples (ends included) of the segment p→q: one every :data:`SAMPLE_STEP_PX` source
        pixels along its longer pixel axis, as the planner's kernels do (``step_m``: every
        ``step_m`` metres instead)."""
        if step_m is not None:
            horizontal = float(math.hypot(q_xy[0] - p_xy[0], q_xy[1] - p_xy[1]))
            return max(2, int(math.ceil(horizontal / float(step_m))) + 1)
        u, v = self.uv(np.array([p_xy[0], q_xy[0]], dtype=float), np.array([p_xy[1], q_xy[1]], dtype=float))
        span = max(abs(float(u[1] - u[0])), abs(float(v[1] - v[0])))
        return max(2, int(math.ceil(span / step_px - 1e-9)) + 1)

    def uv(self, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
        """Fractional pixel coordinates (u = column, v = row; pixel centres at integers)."""
        x, y = np.broadcast_arrays(np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float))
        if self._tr is not None:
            x, y = self._tr.transform(x, y)
            x, y = np.asarray(x), np.asarray(y)
        a = self._inv
        u = a.a * x + a.b * y + a.c - 0.5
        v = a.d * x + a.e * y + a.f - 0.5
        return u, v

    def grid_uv(self, terrain: Terrain) -> tuple[np.ndarray, np.ndarray]:
        """(u, v) of every cell centre of ``terrain``'s grid, each (ny, nx) float64.

        Not cached: the planner's build is its only user and needs it once (14 MB on a full
        SRTM3 tile that would otherwise stay for the daemon's lifetime; ~20 ms to recompute)."""
        ny, nx = terrain.shape
        rows = np.unique(np.r_[np.arange(0, ny, _LATTICE), ny - 1])
        cols = np.unique(np.r_[np.arange(0, nx, _LATTICE), nx - 1])
        rr, cc = np.meshgrid(rows, cols, indexing="ij")
        xs, ys = terrain.cell_center_xy(rr, cc)
        u_c, v_c = self.uv(xs, ys)
        # separable linear interpolation of the lattice onto every cell (rows, then columns)
        r_all, c_all = np.arange(ny), np.arange(nx)
        out = []
        for g in (u_c, v_c):
            g = np.asarray(g, dtype=float).reshape(len(rows), len(cols))
            by_row = np.empty((ny, len(cols)))
            for k in range(len(cols)):
                by_row[:, k] = np.interp(r_all, rows, g[:, k])
            full = np.empty((ny, nx))
            for r in range(ny):
                full[r] = np.interp(c_all, cols, by_row[r])
            out.append(full)
        return out[0], out[1]

    # --- heights ----------------------------------------------------------------------------
    def guard_raster(self, *, lateral_margin_m: float = 0.0, void_extra_m: float = 0.0) -> np.ndarray:
        """Source heights + ``void_extra_m`` on voids, grey-dilated over a disc of
        ``lateral_margin_m`` (an ellipse in pixels when the pixel sides differ); cached."""
        if not (math.isfinite(lateral_margin_m) and lateral_margin_m >= 0):
            raise ValueError(f"lateral_margin_m {lateral_margin_m!r}: must be >= 0")
        if not (math.isfinite(void_extra_m) and void_extra_m >= 0):
            raise ValueError(f"void_extra_m {void_extra_m!r}: must be >= 0")
        key = (float(lateral_margin_m), float(void_extra_m))
        g = self._guards.get(key)
        if g is not None:
            return g
        r = self.raster
        g = r.heights_m.astype(np.float32, copy=True)
        if void_extra_m > 0 and r.void_mask.any():
            g[r.void_mask] += np.float32(void_extra_m)
        if lateral_margin_m > 0:
            px, py = r.pixel_size_m
            # a pixel is inside the margin when some point of it is (its centre within margin + half a diagonal)
            ru = int(math.ceil(lateral_margin_m / px + 0.5))
            rv = int(math.ceil(lateral_margin_m / py + 0.5))
            dv, du = np.mgrid[-rv:rv + 1, -ru:ru + 1]
            gap = np.hypot(np.maximum(np.abs(du) - 0.5, 0) * px, np.maximum(np.abs(dv) - 0.5, 0) * py)
            foot = gap <= lateral_margin_m
            g = dilate_max(g, foot)
        self._guards[key] = g
        return g

    def height_at(self, x_m, y_m) -> np.ndarray:
        """Bilinear source height between pixel centres (clamped at the raster's edge)."""
        u, v = self.uv(x_m, y_m)
        return bilinear(self.raster.heights_m, u, v)

    def surface_at(self, x_m, y_m) -> np.ndarray:
        """``max(bilinear, nearest pixel)`` of the source: never below either reading of the data."""
        u, v = self.uv(x_m, y_m)
        return upper(self.raster.heights_m, u, v)

    def guard_at(self, x_m, y_m, *, lateral_margin_m: float = 0.0, void_extra_m: float = 0.0) -> np.ndarray:
        """``max(bilinear, nearest)`` of :meth:`guard_raster`."""
        u, v = self.uv(x_m, y_m)
        return upper(self.guard_raster(lateral_margin_m=lateral_margin_m, void_extra_m=void_extra_m), u, v)

    def void_at(self, x_m, y_m) -> np.ndarray:
        """True where one of the four pixels around a point is a filled void."""
        u, v = self.uv(x_m, y_m)
        return touches(self.raster.void_mask, u, v)

    def profile(self, p_xy, q_xy, *, lateral_margin_m: float = 0.0, void_extra_m: float = 0.0,
                step_m: float | None = None) -> Profile:
        """Samples from ``p_xy`` to ``q_xy`` (both included), :meth:`n_samples` of them."""
        horizontal = float(math.hypot(q_xy[0] - p_xy[0], q_xy[1] - p_xy[1]))
        s = np.linspace(0.0, 1.0, self.n_samples(p_xy, q_xy, step_m=step_m))
        x = p_xy[0] + (q_xy[0] - p_xy[0]) * s
        y = p_xy[1] + (q_xy[1] - p_xy[1]) * s
        u, v = self.uv(x, y)
        h = self.raster.heights_m
        g = self.guard_raster(lateral_margin_m=lateral_margin_m, void_extra_m=void_extra_m)
        ends = (float(u[0]), float(v[0]), float(u[-1]), float(v[-1]))
        return Profile(x_m=x, y_m=y, height_m=bilinear(h, u, v), surface_m=upper(h, u, v),
                       guard_m=bilinear(g, u, v), void=touches(self.raster.void_mask, u, v),
                       horizontal_m=horizontal, chords=nearest_chords(h, *ends), guard_chords=nearest_chords(g, *ends))

    def jacobian(self, x_m, y_m, *, h_m: float = 1.0) -> np.ndarray:
        """(..., 4) du/dx, du/dy, dv/dx, dv/dy (pixels per metre) at local point(s)."""
        x = np.asarray(x_m, dtype=float)
        y = np.asarray(y_m, dtype=float)
        ue, ve = self.uv(x + h_m, y)
        uw, vw = self.uv(x - h_m, y)
        un, vn = self.uv(x, y + h_m)
        us, vs = self.uv(x, y - h_m)
        return np.stack([(ue - uw) / (2 * h_m), (un - us) / (2 * h_m), (ve - vw) / (2 * h_m),
                         (vn - vs) / (2 * h_m)], axis=-1)

    def grid_jacobian(self, terrain: Terrain, uv: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """(ny*nx, 4) float32 :meth:`jacobian` of every cell centre, by central differences of
        :meth:`grid_uv` (``uv``: its result when the caller has it, 2-D or raveled).

        Built a block of rows at a time (float64 differences, as ``np.gradient`` of the whole
        grid gives them, then float32): the temporaries are a few rows, not four grids."""
        ny, nx = terrain.shape
        u, v = self.grid_uv(terrain) if uv is None else uv
        u, v = np.asarray(u, dtype=float).reshape(ny, nx), np.asarray(v, dtype=float).reshape(ny, nx)
        res = float(terrain.resolution_m)
        out = np.zeros((ny, nx, 4), dtype=np.float32)
        for r0 in range(0, ny, _JAC_ROWS):
            r1 = min(ny, r0 + _JAC_ROWS)
            a, b = max(r0 - 1, 0), min(r1 + 1, ny)  # one row of context for the differences along columns
            for k, g in enumerate((u, v)):
                if nx > 1:
                    out[r0:r1, :, 2 * k] = np.gradient(g[r0:r1], axis=1) / res
                if ny > 1:
                    out[r0:r1, :, 2 * k + 1] = -np.gradient(g[a:b], axis=0)[r0 - a:r1 - a] / res  # rows run south
        if nx == 1:  # one column: take the point derivative
            out[..., 0] = self.jacobian(*terrain.cell_center_xy(0, 0))[0]
        if ny == 1:
            out[..., 3] = self.jacobian(*terrain.cell_center_xy(0, 0))[3]
        return out.reshape(-1, 4)

    def describe(self) -> str:
        """How heights are measured, for reports."""
        px, py = self.raster.pixel_size_m
        what = "the planning grid (no source raster)" if self.identity else f"the source raster {self.raster.label}"
        return (f"on {what}, pixels {px:.1f} m x {py:.1f} m, sampled every {self.step_m:.1f} m along each "
                f"segment; height = max(bilinear between pixel centres, nearest pixel)")


# --- raster dilation ----------------------------------------------------------------------------
def dilate_max(a: np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """Grey-scale dilation of ``a`` (a maximum over ``footprint`` centred on each pixel; bool
    arrays: a logical or), edges replicated: ``scipy.ndimage.grey_dilation(a, footprint=...,
    mode="nearest")`` for a footprint symmetric about its centre (odd sides), which is what the
    guard raster and the planner's gentle-cell test use. Pure numpy (the daemon does not import
    scipy): one running maximum over columns, widened in place from the narrowest footprint row
    to the widest, serves every row that is an interval ``[-w, w]``; other rows take one pass per
    offset. Memory: the padded array, the running maximum and the output, whatever the
    footprint."""
    a = np.asarray(a)
    foot = np.asarray(footprint, dtype=bool)
    if foot.ndim != 2 or foot.shape[0] % 2 == 0 or foot.shape[1] % 2 == 0:
        raise ValueError(f"footprint: expected a 2-D array with odd sides, got shape {foot.shape}")
    if not (np.array_equal(foot, foot[::-1]) and np.array_equal(foot, foot[:, ::-1])):
        raise ValueError("footprint: must be symmetric about its centre")
    rows, cols = a.shape
    rv, ru = foot.shape[0] // 2, foot.shape[1] // 2
    if not foot.any():
        raise ValueError("footprint: empty")
    pad = np.pad(a, ((rv, rv), (ru, ru)), mode="edge")
    by_width: dict[int, list[int]] = {}  # w -> footprint rows that are the interval [-w, w]
    out = None
    for i in range(foot.shape[0]):
        ks = np.flatnonzero(foot[i]) - ru
        if ks.size == 0:
            continue
        w = int(ks[-1])
        if ks.size == 2 * w + 1:
            by_width.setdefault(w, []).append(i)
            continue
        for k in ks.tolist():  # a row with gaps: one pass per offset
            part = pad[i:i + rows, ru + k:ru + k + cols]
            out = part.copy() if out is None else np.maximum(out, part, out=out)
    # one running maximum over columns [c - w, c + w], widened in place from the narrowest row to
    # the widest: memory is the padded array, this one and the output, whatever the footprint
    span, done = None, 0
    for w in sorted(by_width):
        if span is None:
            span = pad[:, ru:ru + cols].copy()
        for k in range(done + 1, w + 1):
            np.maximum(span, pad[:, ru - k:ru - k + cols], out=span)
            np.maximum(span, pad[:, ru + k:ru + k + cols], out=span)
        done = w
        for i in by_width[w]:
            part = span[i:i + rows]
            out = part.copy() if out is None else np.maximum(out, part, out=out)
    return out


# --- pointwise evaluation (numpy; the planner's kernels mirror these in numba) ---------------
def _corners(shape, u, v):
    rows, cols = shape
    uc = np.clip(np.asarray(u, dtype=float), 0.0, cols - 1.0)
    vc = np.clip(np.asarray(v, dtype=float), 0.0, rows - 1.0)
    c0 = np.minimum(np.floor(uc).astype(np.int64), max(cols - 2, 0))
    r0 = np.minimum(np.floor(vc).astype(np.int64), max(rows - 2, 0))
    c1 = np.minimum(c0 + 1, cols - 1)
    r1 = np.minimum(r0 + 1, rows - 1)
    return uc, vc, r0, r1, c0, c1


def bilinear(z: np.ndarray, u, v) -> np.ndarray:
    """Bilinear interpolation of ``z`` at fractional pixel coordinates (clamped)."""
    uc, vc, r0, r1, c0, c1 = _corners(z.shape, u, v)
    tc, tr = uc - c0, vc - r0
    top = z[r0, c0] * (1 - tc) + z[r0, c1] * tc
    bot = z[r1, c0] * (1 - tc) + z[r1, c1] * tc
    return np.asarray(top * (1 - tr) + bot * tr, dtype=float)


#: a point this close (pixels) to the border between two pixels counts as in both (the nearest
#: pixel is ambiguous there, and the grid's pixel coordinates are interpolated to ~1e-3 px)
NEAREST_TIE_PX = 2e-3


def nearest(z: np.ndarray, u, v) -> np.ndarray:
    """The nearest pixel's value; on (within :data:`NEAREST_TIE_PX` of) a border, the higher one."""
    rows, cols = z.shape
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    out = None
    for eu in (-NEAREST_TIE_PX, NEAREST_TIE_PX):
        c = np.clip(np.floor(u + 0.5 + eu).astype(np.int64), 0, cols - 1)
        for ev in (-NEAREST_TIE_PX, NEAREST_TIE_PX):
            r = np.clip(np.floor(v + 0.5 + ev).astype(np.int64), 0, rows - 1)
            got = np.asarray(z[r, c], dtype=float)
            out = got if out is None else np.maximum(out, got)
    return out


def upper(z: np.ndarray, u, v) -> np.ndarray:
    """max(bilinear, nearest pixel)."""
    return np.maximum(bilinear(z, u, v), nearest(z, u, v))


def bilinear_grad(z: np.ndarray, u, v) -> tuple[np.ndarray, np.ndarray]:
    """(dh/du, dh/dv) of the bilinear surface (zero along an axis one pixel wide)."""
    uc, vc, r0, r1, c0, c1 = _corners(z.shape, u, v)
    tc, tr = uc - c0, vc - r0
    # the corners in float64 (not the whole raster: a float32 tile's float64 copy is 11.5 MB)
    z00, z01 = z[r0, c0].astype(float), z[r0, c1].astype(float)
    z10, z11 = z[r1, c0].astype(float), z[r1, c1].astype(float)
    dhdu = (z01 - z00) * (1 - tr) + (z11 - z10) * tr
    dhdv = (z10 - z00) * (1 - tc) + (z11 - z01) * tc
    return np.where(c1 == c0, 0.0, dhdu), np.where(r1 == r0, 0.0, dhdv)


def nearest_chords(z: np.ndarray, u0: float, v0: float, u1: float, v1: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The nearest-pixel surface along the straight line (u0, v0)→(u1, v1), exactly: the line is
    cut where it crosses a border between pixels (u or v = k + 1/2); returns the chords' start and
    end fractions ``t_a``, ``t_b`` (0..1) and the height of the pixel each chord lies in. A chord
    within :data:`NEAREST_TIE_PX` of a border takes the higher pixel (:func:`nearest`)."""
    ts = [0.0, 1.0]
    for a, b in ((u0, u1), (v0, v1)):
        if b != a:
            lo, hi = min(a, b), max(a, b)
            ks = np.arange(math.ceil(lo - 0.5), math.floor(hi - 0.5) + 1) + 0.5
            ts.extend(((ks - a) / (b - a)).tolist())
    t = np.unique(np.clip(np.asarray(ts), 0.0, 1.0))
    if t.size < 2:
        t = np.array([0.0, 1.0])
    ta, tb = t[:-1], t[1:]
    tm = 0.5 * (ta + tb)
    h = nearest(z, u0 + (u1 - u0) * tm, v0 + (v1 - v0) * tm)
    return ta, tb, h


def touches(mask: np.ndarray, u, v) -> np.ndarray:
    """True where one of the four pixels of the bilinear support is set."""
    _, _, r0, r1, c0, c1 = _corners(mask.shape, u, v)
    return mask[r0, c0] | mask[r0, c1] | mask[r1, c0] | mask[r1, c1]


# --- one surface per terrain ------------------------------------------------------------------
_SURFACES: "weakref.WeakKeyDictionary[Terrain, SourceSurface]" = weakref.WeakKeyDictionary()


def surface_of(terrain: Terrain) -> SourceSurface:
    """The terrain's :class:`SourceSurface` (its file's raster, else the grid itself); cached."""
    got = _SURFACES.get(terrain)
    if got is not None:
        return got
    src = terrain.source
    if src is not None:
        surf = SourceSurface(raster=src, frame_crs=terrain.frame.crs)
    else:
        res = float(terrain.resolution_m)
        vm = terrain.void_mask if terrain.void_mask is not None else np.zeros(terrain.shape, dtype=bool)
        raster = SourceRaster(heights_m=np.asarray(terrain.elevation_m, dtype=np.float32), void_mask=vm,
                              transform=Affine(res, 0.0, terrain.x_min_m, 0.0, -res, terrain.y_max_m),
                              crs=terrain.frame.crs, label="(planning grid)", pixel_size_m=(res, res))
        surf = SourceSurface(raster=raster, frame_crs=terrain.frame.crs, identity=True)
    _SURFACES[terrain] = surf
    return surf
