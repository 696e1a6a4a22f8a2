"""A 3-D occupancy octree for obstacle volumes in the air (numpy, no external library).

The paper (§3.3.2.1) holds the environment in an octree. For 2.5-D terrain an octree does not
pay (a heightmap is smaller, see ``docs/performance.md``), so gdgaco-mav keeps the terrain as a
:class:`~gdgaco_mav.geo.terrain.Terrain` heightmap and uses this octree for what is really 3-D:
obstacle volumes in the air (towers, no-fly spheres and boxes). The planner takes a dense bool
window out of it with :meth:`Octree.dense_window`.

Representation: a *linear* octree. The root is a cube of ``resolution_m · 2**depth`` metres on
each side with its minimum corner at ``origin_xyz_m``. Level 0 cubes are the leaves (voxels of
``resolution_m``); a level-L cube covers 2**L leaves per axis. Only **occupied** cubes are stored,
as sorted Morton keys (uint64, bits ``…z1y1x1z0y0x0`` of the cube's integer coordinates at its
level), one array per level. Invariants after every insertion:

* no stored cube lies inside another stored cube (redundant children are dropped);
* no 8 siblings are all stored (they are *pruned* into their parent, recursively).

Everything not stored is free; there is no "unknown" state. Points outside the root are free.

Insertion rasterises a shape by its **signed distance** (negative inside, metres, 1-Lipschitz:
the true distance or an under-estimate of its magnitude). A leaf is occupied when the signed
distance at its centre is ≤ ``inflate_m`` (use ``inflate_m = resolution_m·√3/2`` to mark every
voxel the shape touches, or the vehicle's radius + clearance to inflate). The tree is refined
breadth-first: a cube whose centre distance shows it entirely inside is stored whole, one
entirely outside is dropped, and only mixed cubes are split, so the work follows the surface.

This module is in ``geo`` and must not import ``world``: :meth:`Octree.insert_sdf` takes any
vectorised callable ``sdf(x, y, z)`` (an obstacle's ``signed_distance`` fits), and
:meth:`insert_box`, :meth:`insert_sphere`, :meth:`insert_cylinder` take plain parameters.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

SdfFn = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]

MAX_DEPTH = 21  # 3 × 21 bits fit a uint64 Morton key
_SQRT3 = math.sqrt(3.0)


# --- Morton keys -------------------------------------------------------------------------------
def _spread3(v: np.ndarray) -> np.ndarray:
    """Spread the low 21 bits of ``v`` so that bit i lands on bit 3i."""
    v = v.astype(np.uint64) & np.uint64(0x1FFFFF)
    v = (v | (v << np.uint64(32))) & np.uint64(0x1F00000000FFFF)
    v = (v | (v << np.uint64(16))) & np.uint64(0x1F0000FF0000FF)
    v = (v | (v << np.uint64(8))) & np.uint64(0x100F00F00F00F00F)
    v = (v | (v << np.uint64(4))) & np.uint64(0x10C30C30C30C30C3)
    v = (v | (v << np.uint64(2))) & np.uint64(0x1249249249249249)
    return v


def _compact3(v: np.ndarray) -> np.ndarray:
    """Inverse of :func:`_spread3`."""
    v = v.astype(np.uint64) & np.uint64(0x1249249249249249)
    v = (v ^ (v >> np.uint64(2))) & np.uint64(0x10C30C30C30C30C3)
    v = (v ^ (v >> np.uint64(4))) & np.uint64(0x100F00F00F00F00F)
    v = (v ^ (v >> np.uint64(8))) & np.uint64(0x1F0000FF0000FF)
    v = (v ^ (v >> np.uint64(16))) & np.uint64(0x1F00000000FFFF)
    v = (v ^ (v >> np.uint64(32))) & np.uint64(0x1FFFFF)
    return v.astype(np.int64)


def morton_encode(ix: np.ndarray, iy: np.ndarray, iz: np.ndarray) -> np.ndarray:
    """Morton key (uint64) of integer cube coordinates (each < 2**21)."""
    return _spread3(np.asarray(ix)) | (_spread3(np.asarray(iy)) << np.uint64(1)) | (
        _spread3(np.asarray(iz)) << np.uint64(2))


def morton_decode(key: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ix, iy, iz) of Morton key(s)."""
    k = np.asarray(key, dtype=np.uint64)
    return _compact3(k), _compact3(k >> np.uint64(1)), _compact3(k >> np.uint64(2))


def _sorted_unique(a: np.ndarray) -> np.ndarray:
    """Sorted unique values (sort-based: numpy 2.4's hash-based ``np.unique`` is ~10× slower on
    millions of uint64 keys)."""
    if a.size == 0:
        return a
    a = np.sort(a)
    keep = np.empty(a.size, dtype=bool)
    keep[0] = True
    np.not_equal(a[1:], a[:-1], out=keep[1:])
    return a[keep]


def _union(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    if a.size == 0:
        return _sorted_unique(b)
    return _sorted_unique(np.concatenate([a, b]))


def _full_parents(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(parents of which all 8 children are in the sorted unique ``keys``, mask of those children)."""
    par = keys >> np.uint64(3)
    starts = np.flatnonzero(np.concatenate([[True], par[1:] != par[:-1]]))
    counts = np.diff(np.append(starts, par.size))
    full = counts == 8
    return par[starts[full]], np.repeat(full, counts)


def _isin_sorted(values: np.ndarray, sorted_keys: np.ndarray) -> np.ndarray:
    if sorted_keys.size == 0 or values.size == 0:
        return np.zeros(values.shape, dtype=bool)
    pos = np.searchsorted(sorted_keys, values)
    pos = np.minimum(pos, sorted_keys.size - 1)
    return sorted_keys[pos] == values


# --- signed distances of the plain shapes ------------------------------------------------------
def box_sdf(min_xyz_m: Sequence[float], max_xyz_m: Sequence[float]) -> SdfFn:
    """Exact signed distance of an axis-aligned box."""
    lo = np.asarray(min_xyz_m, dtype=float)
    hi = np.asarray(max_xyz_m, dtype=float)
    c = (lo + hi) / 2
    h = (hi - lo) / 2

    def sdf(x, y, z):
        q = np.stack([np.abs(np.asarray(x) - c[0]) - h[0], np.abs(np.asarray(y) - c[1]) - h[1],
                      np.abs(np.asarray(z) - c[2]) - h[2]])
        outside = np.sqrt(np.sum(np.maximum(q, 0.0) ** 2, axis=0))
        inside = np.minimum(np.max(q, axis=0), 0.0)
        return outside + inside

    return sdf


def sphere_sdf(center_xyz_m: Sequence[float], radius_m: float) -> SdfFn:
    cx, cy, cz = (float(v) for v in center_xyz_m)

    def sdf(x, y, z):
        return np.sqrt((np.asarray(x) - cx) ** 2 + (np.asarray(y) - cy) ** 2 + (np.asarray(z) - cz) ** 2) - radius_m

    return sdf


def cylinder_sdf(x_m: float, y_m: float, radius_m: float, z_min_m: float, z_max_m: float) -> SdfFn:
    """Exact signed distance of a vertical cylinder (z limits may be infinite)."""

    def sdf(x, y, z):
        hor = np.hypot(np.asarray(x) - x_m, np.asarray(y) - y_m) - radius_m
        zz = np.asarray(z, dtype=float)
        ver = np.maximum(z_min_m - zz, zz - z_max_m)
        outside = np.hypot(np.maximum(hor, 0.0), np.maximum(ver, 0.0))
        return outside + np.minimum(np.maximum(hor, ver), 0.0)

    return sdf


# --- the octree --------------------------------------------------------------------------------
class Octree:
    """Occupancy octree over a cube of ``resolution_m · 2**depth`` m from ``origin_xyz_m``."""

    def __init__(self, *, origin_xyz_m: Sequence[float], resolution_m: float, depth: int) -> None:
        if not (isinstance(depth, int) and 0 <= depth <= MAX_DEPTH):
            raise ValueError(f"depth must be an int in 0..{MAX_DEPTH}, got {depth!r}")
        if not (math.isfinite(resolution_m) and resolution_m > 0):
            raise ValueError(f"resolution_m must be > 0, got {resolution_m!r}")
        o = tuple(float(v) for v in origin_xyz_m)
        if len(o) != 3 or not all(math.isfinite(v) for v in o):
            raise ValueError(f"origin_xyz_m must be three finite numbers, got {origin_xyz_m!r}")
        self.origin_xyz_m = o
        self.resolution_m = float(resolution_m)
        self.depth = depth
        self._levels: list[np.ndarray] = [np.zeros(0, dtype=np.uint64) for _ in range(depth + 1)]

    @classmethod
    def covering(cls, min_xyz_m: Sequence[float], max_xyz_m: Sequence[float], resolution_m: float) -> "Octree":
        """The shallowest octree with leaves of ``resolution_m`` whose root covers the box."""
        span = max(float(b) - float(a) for a, b in zip(min_xyz_m, max_xyz_m))
        if not span > 0:
            raise ValueError("covering: max_xyz_m must exceed min_xyz_m on some axis")
        depth = max(0, math.ceil(math.log2(span / resolution_m - 1e-9)))
        return cls(origin_xyz_m=min_xyz_m, resolution_m=resolution_m, depth=depth)

    # --- geometry ---------------------------------------------------------------------------
    @property
    def size_m(self) -> float:
        """Edge length of the root cube."""
        return self.resolution_m * (1 << self.depth)

    def _cube_size(self, level: int) -> float:
        return self.resolution_m * (1 << level)

    def _centres(self, keys: np.ndarray, level: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ix, iy, iz = morton_decode(keys)
        s = self._cube_size(level)
        ox, oy, oz = self.origin_xyz_m
        return ox + (ix + 0.5) * s, oy + (iy + 0.5) * s, oz + (iz + 0.5) * s

    # --- size -----------------------------------------------------------------------------------
    @property
    def n_cubes(self) -> int:
        """Number of stored (occupied) cubes, all levels."""
        return int(sum(k.size for k in self._levels))

    @property
    def nbytes(self) -> int:
        """Bytes held by the stored keys (8 per occupied cube)."""
        return int(sum(k.nbytes for k in self._levels))

    def cubes_per_level(self) -> list[int]:
        return [int(k.size) for k in self._levels]

    @property
    def occupied_leaves(self) -> int:
        """Number of occupied leaf voxels (8**level per stored cube)."""
        return int(sum(k.size * (8 ** level) for level, k in enumerate(self._levels)))

    # --- insertion ------------------------------------------------------------------------------
    def insert_sdf(self, sdf: SdfFn, *, bbox_min_xyz_m: Sequence[float] | None = None,
                   bbox_max_xyz_m: Sequence[float] | None = None, inflate_m: float = 0.0) -> int:
        """Mark the leaves whose centre has ``sdf(centre) <= inflate_m``; returns cubes added.

        ``sdf`` must be vectorised and 1-Lipschitz (a true signed distance or an under-estimate of
        its magnitude). The optional bounding box (of the shape, before inflation) only speeds up
        the search; it may be infinite or larger than the root.
        """
        lo = np.array(bbox_min_xyz_m if bbox_min_xyz_m is not None else (-np.inf,) * 3, dtype=float) - inflate_m
        hi = np.array(bbox_max_xyz_m if bbox_max_xyz_m is not None else (np.inf,) * 3, dtype=float) + inflate_m
        origin = np.asarray(self.origin_xyz_m)
        new: list[list[np.ndarray]] = [[] for _ in range(self.depth + 1)]
        keys = np.zeros(1, dtype=np.uint64)
        for level in range(self.depth, -1, -1):
            if keys.size == 0:
                break
            s = self._cube_size(level)
            ix, iy, iz = morton_decode(keys)
            cmin = origin + np.stack([ix, iy, iz], axis=1) * s
            # cull by bounding box: cubes that do not meet the (inflated) box hold no leaf to mark
            meets = np.all((cmin + s >= lo) & (cmin <= hi), axis=1)
            keys, cmin = keys[meets], cmin[meets]
            if keys.size == 0:
                break
            c = cmin + s / 2
            d = np.asarray(sdf(c[:, 0], c[:, 1], c[:, 2]), dtype=float) - inflate_m
            d = np.broadcast_to(d, keys.shape)
            if level == 0:
                new[0].append(keys[d <= 0.0])
                break
            # leaf centres of this cube lie within (s/2 - res/2)·√3 of its centre
            reach = (s - self.resolution_m) / 2 * _SQRT3
            inside = d <= -reach
            outside = d > reach
            new[level].append(keys[inside])
            mixed = keys[~inside & ~outside]
            keys = ((mixed[:, None] << np.uint64(3)) | np.arange(8, dtype=np.uint64)[None, :]).ravel()
        added = 0
        for level, parts in enumerate(new):
            if parts:
                k = np.concatenate(parts)
                if k.size:
                    added += k.size
                    self._levels[level] = _union(self._levels[level], k)
        if added:
            self._normalise()
        return added

    def insert_box(self, min_xyz_m: Sequence[float], max_xyz_m: Sequence[float], *, inflate_m: float = 0.0) -> int:
        """Axis-aligned box [min, max] (metres, local frame; z altitude AMSL)."""
        return self.insert_sdf(box_sdf(min_xyz_m, max_xyz_m), bbox_min_xyz_m=min_xyz_m,
                               bbox_max_xyz_m=max_xyz_m, inflate_m=inflate_m)

    def insert_sphere(self, center_xyz_m: Sequence[float], radius_m: float, *, inflate_m: float = 0.0) -> int:
        c = np.asarray(center_xyz_m, dtype=float)
        return self.insert_sdf(sphere_sdf(c, radius_m), bbox_min_xyz_m=c - radius_m,
                               bbox_max_xyz_m=c + radius_m, inflate_m=inflate_m)

    def insert_cylinder(self, x_m: float, y_m: float, radius_m: float, z_min_m: float = -math.inf,
                        z_max_m: float = math.inf, *, inflate_m: float = 0.0) -> int:
        """Vertical cylinder; infinite z limits make it a no-go column at every height."""
        return self.insert_sdf(cylinder_sdf(x_m, y_m, radius_m, z_min_m, z_max_m),
                               bbox_min_xyz_m=(x_m - radius_m, y_m - radius_m, z_min_m),
                               bbox_max_xyz_m=(x_m + radius_m, y_m + radius_m, z_max_m), inflate_m=inflate_m)

    def insert_leaves(self, ix: np.ndarray, iy: np.ndarray, iz: np.ndarray) -> int:
        """Mark leaves by integer coordinates (0 ≤ i < 2**depth; others are ignored)."""
        ix, iy, iz = (np.asarray(v, dtype=np.int64).ravel() for v in (ix, iy, iz))
        n = 1 << self.depth
        ok = (ix >= 0) & (ix < n) & (iy >= 0) & (iy < n) & (iz >= 0) & (iz < n)
        if not ok.any():
            return 0
        keys = _sorted_unique(morton_encode(ix[ok], iy[ok], iz[ok]))
        self._levels[0] = _union(self._levels[0], keys)
        self._normalise()
        return int(keys.size)

    def clear(self) -> None:
        self._levels = [np.zeros(0, dtype=np.uint64) for _ in range(self.depth + 1)]

    def _normalise(self) -> None:
        """Drop cubes inside stored ancestors, then prune full sibling groups upwards."""
        lv = self._levels
        for level in range(self.depth - 1, -1, -1):
            keys = lv[level]
            if keys.size == 0:
                continue
            keep = np.ones(keys.size, dtype=bool)
            anc = keys
            for up in range(level + 1, self.depth + 1):
                anc = anc >> np.uint64(3)
                if lv[up].size:
                    keep &= ~_isin_sorted(anc, lv[up])
            lv[level] = keys[keep]
        for level in range(self.depth):
            keys = lv[level]
            if keys.size < 8:
                continue
            full, children = _full_parents(keys)
            if full.size:
                lv[level] = keys[~children]
                lv[level + 1] = _union(lv[level + 1], full)

    # --- queries --------------------------------------------------------------------------------
    def occupied(self, x_m: np.ndarray | float, y_m: np.ndarray | float, z_m: np.ndarray | float) -> np.ndarray:
        """True where point(s) fall in an occupied cube (False outside the root). Broadcasts."""
        x, y, z = np.broadcast_arrays(np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float),
                                      np.asarray(z_m, dtype=float))
        shape = x.shape
        ox, oy, oz = self.origin_xyz_m
        n = 1 << self.depth
        fx = np.floor((x.ravel() - ox) / self.resolution_m)
        fy = np.floor((y.ravel() - oy) / self.resolution_m)
        fz = np.floor((z.ravel() - oz) / self.resolution_m)
        inside = (fx >= 0) & (fx < n) & (fy >= 0) & (fy < n) & (fz >= 0) & (fz < n)
        out = np.zeros(fx.size, dtype=bool)
        if inside.any():
            ix, iy, iz = (f[inside].astype(np.int64) for f in (fx, fy, fz))
            leaf = morton_encode(ix, iy, iz)
            hit = np.zeros(leaf.size, dtype=bool)
            for level, keys in enumerate(self._levels):
                if keys.size:
                    hit |= _isin_sorted(leaf >> np.uint64(3 * level), keys)
            out[inside] = hit
        return out.reshape(shape)

    def dense_window(self, origin_xyz_m: Sequence[float], shape_zyx: Sequence[int], resolution_m: float
                     ) -> np.ndarray:
        """Dense bool occupancy ``occ[k, row, col]`` of a window, laid out like :class:`Terrain`.

        ``origin_xyz_m = (x_min, y_max, z_min)`` is the window's **north-west bottom** corner:
        ``col`` runs east, ``row`` runs **south** (row 0 north, as ``Terrain.elevation_m``), ``k``
        runs up. Voxel (k, row, col) is the point query at its centre
        ``(x_min + (col+½)·res, y_max − (row+½)·res, z_min + (k+½)·res)``. With a terrain's
        ``x_min_m``/``y_max_m``/``resolution_m`` the window's (row, col) are the terrain's cells.
        """
        nz, ny, nx = (int(v) for v in shape_zyx)
        if min(nz, ny, nx) < 1:
            raise ValueError(f"shape_zyx must be positive, got {tuple(shape_zyx)!r}")
        if not (math.isfinite(resolution_m) and resolution_m > 0):
            raise ValueError(f"resolution_m must be > 0, got {resolution_m!r}")
        x0, y1, z0 = (float(v) for v in origin_xyz_m)
        out = np.zeros((nz, ny, nx), dtype=bool)
        ox, oy, oz = self.origin_xyz_m
        res = float(resolution_m)
        for level, keys in enumerate(self._levels):
            if keys.size == 0:
                continue
            s = self._cube_size(level)
            ix, iy, iz = morton_decode(keys)
            cx0, cy0, cz0 = ox + ix * s, oy + iy * s, oz + iz * s
            # window voxels whose centre lies in [c0, c0 + s) on each axis (half-open, as a point query)
            c_lo = np.ceil((cx0 - x0) / res - 0.5).astype(np.int64)
            c_hi = np.ceil((cx0 + s - x0) / res - 0.5).astype(np.int64)
            r_lo = np.floor((y1 - (cy0 + s)) / res - 0.5).astype(np.int64) + 1
            r_hi = np.floor((y1 - cy0) / res - 0.5).astype(np.int64) + 1
            k_lo = np.ceil((cz0 - z0) / res - 0.5).astype(np.int64)
            k_hi = np.ceil((cz0 + s - z0) / res - 0.5).astype(np.int64)
            c_lo, c_hi = np.clip(c_lo, 0, nx), np.clip(c_hi, 0, nx)
            r_lo, r_hi = np.clip(r_lo, 0, ny), np.clip(r_hi, 0, ny)
            k_lo, k_hi = np.clip(k_lo, 0, nz), np.clip(k_hi, 0, nz)
            hit = (c_lo < c_hi) & (r_lo < r_hi) & (k_lo < k_hi)
            if not hit.any():
                continue
            c_lo, c_hi, r_lo, r_hi, k_lo, k_hi = (v[hit] for v in (c_lo, c_hi, r_lo, r_hi, k_lo, k_hi))
            mc, mr, mk = int((c_hi - c_lo).max()), int((r_hi - r_lo).max()), int((k_hi - k_lo).max())
            if c_lo.size * mc * mr * mk <= 4_000_000:
                # all cubes of this level at once: every (dk, dr, dc) offset, masked to each cube's range
                dk, dr, dc = np.meshgrid(np.arange(mk), np.arange(mr), np.arange(mc), indexing="ij")
                kk = k_lo[:, None] + dk.ravel()[None, :]
                rr = r_lo[:, None] + dr.ravel()[None, :]
                cc = c_lo[:, None] + dc.ravel()[None, :]
                ok = (kk < k_hi[:, None]) & (rr < r_hi[:, None]) & (cc < c_hi[:, None])
                out[kk[ok], rr[ok], cc[ok]] = True
            else:  # few, large cubes: one slice each
                for i in range(c_lo.size):
                    out[k_lo[i]:k_hi[i], r_lo[i]:r_hi[i], c_lo[i]:c_hi[i]] = True
        return out
