"""Numba kernels that build the planner's graph (arrays and scalars only).

Nodes are ``(row * nx + col) * L + layer``; ``dirs[d] = (dr, dc, dl)``.

* :func:`air_terrain_ok` / :func:`ground_terrain_ok` judge every edge against the **source
  raster** (``gdgaco_mav.geo.source``): the straight line between two cell centres is sampled in
  source pixel coordinates ``(u, v)`` every ``step_px`` pixels. Air: the line's altitude minus
  ``max(bilinear, nearest)`` of the guard raster is at least ``min_agl_m`` at every sample.
  Ground: the grade between consecutive samples (eq. 4 at the source's spacing) and the slope
  across the edge (the bilinear surface's gradient, perpendicular to the edge) stay inside the
  vehicle's limits, eq. 4 between the end points is inside the band, and (optionally) no sample
  touches a filled void.
* :func:`edge_costs` fills the edge objective ``cost[i, d]`` (+inf where there is no edge: off
  the grid, not traversable at either end, or refused by the terrain check) from the surface
  length (eq. 3) and the energy model, and the out-degree of every node. No neighbour table and
  no energy table are kept (see ``_graph_kernels``).

``tests/plan/test_problem.py`` compares each kernel with a slow numpy reference.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from gdgaco_mav.plan._graph_kernels import edge_length_energy


@njit(cache=True)
def _corners(rows, cols, u, v):
    """The four pixel centres around pixel coordinates (u, v) (clamped to the raster) and the
    fractions along them: (r0, c0, r1, c1, tr, tc)."""
    uc = min(max(u, 0.0), cols - 1.0)
    vc = min(max(v, 0.0), rows - 1.0)
    c0 = min(int(math.floor(uc)), max(cols - 2, 0))
    r0 = min(int(math.floor(vc)), max(rows - 2, 0))
    c1 = min(c0 + 1, cols - 1)
    r1 = min(r0 + 1, rows - 1)
    return r0, c0, r1, c1, vc - r0, uc - c0


@njit(cache=True)
def _bilinear(z, u, v):
    rows, cols = z.shape
    r0, c0, r1, c1, tr, tc = _corners(rows, cols, u, v)
    top = z[r0, c0] * (1.0 - tc) + z[r0, c1] * tc
    bot = z[r1, c0] * (1.0 - tc) + z[r1, c1] * tc
    return top * (1.0 - tr) + bot * tr


@njit(cache=True)
def cell_heights(z, uu, vv, tie, upper, out):
    """``out[i]``: the bilinear height of ``z`` at (uu[i], vv[i]), or (``upper``) max(bilinear,
    nearest pixel) as ``gdgaco_mav.geo.source.upper`` (ties to the higher pixel)."""
    for i in range(uu.shape[0]):
        b = _bilinear(z, uu[i], vv[i])
        if upper:
            nn = _nearest_tie(z, uu[i], vv[i], tie)
            b = b if b > nn else nn
        out[i] = b


@njit(cache=True)
def _nearest_tie(z, u, v, tie):
    rows, cols = z.shape
    ca = min(max(int(math.floor(u + 0.5 - tie)), 0), cols - 1)
    cb = min(max(int(math.floor(u + 0.5 + tie)), 0), cols - 1)
    ra = min(max(int(math.floor(v + 0.5 - tie)), 0), rows - 1)
    rb = min(max(int(math.floor(v + 0.5 + tie)), 0), rows - 1)
    return max(max(z[ra, ca], z[ra, cb]), max(z[rb, ca], z[rb, cb]))


@njit(cache=True)
def _chords(z, u0, v0, du, dv, tie, tt, ta, tb, hh):
    """The nearest-pixel surface along (u0, v0) + s (du, dv), exactly, as
    ``gdgaco_mav.geo.source.nearest_chords``: chords [ta, tb] and their pixel heights; returns
    the number of chords (``tt`` is scratch)."""
    n = 0
    tt[n] = 0.0
    n += 1
    tt[n] = 1.0
    n += 1
    for axis in range(2):
        a = u0 if axis == 0 else v0
        d = du if axis == 0 else dv
        if d == 0.0:
            continue
        b = a + d
        lo = min(a, b)
        hi = max(a, b)
        k = math.ceil(lo - 0.5)
        while k + 0.5 <= hi and n < tt.shape[0]:
            t = (k + 0.5 - a) / d
            tt[n] = min(max(t, 0.0), 1.0)
            n += 1
            k += 1
    tt[:n].sort()
    m = 0
    for i in range(n - 1):
        if tt[i + 1] - tt[i] <= 0.0:
            continue
        tm = 0.5 * (tt[i] + tt[i + 1])
        ta[m] = tt[i]
        tb[m] = tt[i + 1]
        hh[m] = _nearest_tie(z, u0 + du * tm, v0 + dv * tm, tie)
        m += 1
    return m


@njit(cache=True)
def _n_samples(du, dv, step_px):
    span = max(abs(du), abs(dv))
    return max(2, int(math.ceil(span / step_px - 1e-9)) + 1)


@njit(cache=True)
def air_terrain_ok(guard, uu, vv, node_z, ny, nx, n_layers, dirs, step_px, tie_px, min_agl_m, ok):
    """``ok[i, d]``: the straight edge i→j keeps ``min_agl_m`` above the guard surface: its
    bilinear reading at every sample, its nearest-pixel reading exactly on every chord
    (``uu``/``vv``: (ny*nx,) pixel coordinates of the cell centres)."""
    n_dirs = dirs.shape[0]
    buf = np.empty(64, dtype=np.float64)
    tt = np.empty(256, dtype=np.float64)
    ta = np.empty(256, dtype=np.float64)
    tb = np.empty(256, dtype=np.float64)
    hh = np.empty(256, dtype=np.float64)
    for cell in range(ny * nx):
        r = cell // nx
        c = cell - r * nx
        for d in range(n_dirs):
            dr = dirs[d, 0]
            dc = dirs[d, 1]
            dl = dirs[d, 2]
            r2 = r + dr
            c2 = c + dc
            if r2 < 0 or r2 >= ny or c2 < 0 or c2 >= nx:
                for layer in range(n_layers):
                    ok[cell * n_layers + layer, d] = False
                continue
            cell2 = r2 * nx + c2
            u0 = uu[cell]
            v0 = vv[cell]
            du = uu[cell2] - u0
            dv = vv[cell2] - v0
            ns = _n_samples(du, dv, step_px)
            if ns > buf.shape[0]:
                buf = np.empty(2 * ns, dtype=np.float64)
            for k in range(ns):
                s = k / (ns - 1.0)
                buf[k] = _bilinear(guard, u0 + du * s, v0 + dv * s)
            nc = _chords(guard, u0, v0, du, dv, tie_px, tt, ta, tb, hh)
            for layer in range(n_layers):
                i = cell * n_layers + layer
                l2 = layer + dl
                if l2 < 0 or l2 >= n_layers:
                    ok[i, d] = False
                    continue
                zi = node_z[i]
                zj = node_z[cell2 * n_layers + l2]
                good = True
                for k in range(ns):
                    s = k / (ns - 1.0)
                    if zi + (zj - zi) * s - buf[k] < min_agl_m - 1e-6:
                        good = False
                        break
                if good:
                    for k in range(nc):
                        za = zi + (zj - zi) * ta[k]
                        zb = zi + (zj - zi) * tb[k]
                        if min(za, zb) - hh[k] < min_agl_m - 1e-6:
                            good = False
                            break
                ok[i, d] = good


@njit(cache=True)
def _sample(height, void, u, v):
    """Bilinear height, its gradient (dh/du, dh/dv) and whether the support holds a void, at once."""
    rows, cols = height.shape
    r0, c0, r1, c1, tr, tc = _corners(rows, cols, u, v)
    z00 = height[r0, c0]
    z01 = height[r0, c1]
    z10 = height[r1, c0]
    z11 = height[r1, c1]
    h = (z00 * (1.0 - tc) + z01 * tc) * (1.0 - tr) + (z10 * (1.0 - tc) + z11 * tc) * tr
    gu = 0.0 if c1 == c0 else (z01 - z00) * (1.0 - tr) + (z11 - z10) * tr
    gv = 0.0 if r1 == r0 else (z10 - z00) * (1.0 - tc) + (z11 - z01) * tc
    vd = void[r0, c0] or void[r0, c1] or void[r1, c0] or void[r1, c1]
    return h, gu, gv, vd


@njit(cache=True)
def ground_terrain_ok(height, void, use_void, uu, vv, jac, gentle, ny, nx, dirs, opp, res, step_px,
                      tan_min, tan_max, tan_cross, ok):
    """``ok[cell, d]``: the rover meets grades within [.., tan_max] between samples, eq. 4 between
    the end points within [tan_min, tan_max], cross slope at most ``tan_cross`` and (``use_void``)
    no filled void. ``jac``: (ny*nx, 4) du/dx, du/dy, dv/dx, dv/dy per cell (pixels per metre);
    an edge uses the mean of its end cells' (so i→j and j→i agree, and each edge is computed once)."""
    n_dirs = dirs.shape[0]
    ok[:, :] = False
    for cell in range(ny * nx):
        r = cell // nx
        c = cell - r * nx
        for d in range(n_dirs):
            dr = dirs[d, 0]
            dc = dirs[d, 1]
            if not (dr > 0 or (dr == 0 and dc > 0)):
                continue  # the reverse edge is filled from its other end
            r2 = r + dr
            c2 = c + dc
            if r2 < 0 or r2 >= ny or c2 < 0 or c2 >= nx:
                continue
            cell2 = r2 * nx + c2
            planar = res * math.sqrt(dr * dr + dc * dc)
            u0 = uu[cell]
            v0 = vv[cell]
            du = uu[cell2] - u0
            dv = vv[cell2] - v0
            ns = _n_samples(du, dv, step_px)
            ds = planar / (ns - 1.0)
            # unit normal to the edge in local metres (x east, y north; rows run south)
            nxm = dr * res / planar
            nym = dc * res / planar
            j0 = 0.5 * (jac[cell, 0] + jac[cell2, 0])
            j1 = 0.5 * (jac[cell, 1] + jac[cell2, 1])
            j2 = 0.5 * (jac[cell, 2] + jac[cell2, 2])
            j3 = 0.5 * (jac[cell, 3] + jac[cell2, 3])
            if gentle[cell] and gentle[cell2]:
                # no slope near either end reaches the limits and no void is near (see
                # gentle_cells): only eq. 4's lower band edge needs the end heights
                g4 = abs(_bilinear(height, u0 + du, v0 + dv) - _bilinear(height, u0, v0)) / planar
                good = g4 >= tan_min - 1e-9
                ok[cell, d] = good
                ok[cell2, opp[d]] = good
                continue
            good = True
            h_prev = 0.0
            h_first = 0.0
            lim = tan_max * ds + 1e-9
            for k in range(ns):
                s = k / (ns - 1.0)
                h, gu, gv, vd = _sample(height, void, u0 + du * s, v0 + dv * s)
                if k == 0:
                    h_first = h
                elif abs(h - h_prev) > lim:
                    good = False
                    break
                h_prev = h
                if use_void and vd:
                    good = False
                    break
                gx = gu * j0 + gv * j2
                gy = gu * j1 + gv * j3
                if abs(gx * nxm + gy * nym) > tan_cross + 1e-9:
                    good = False
                    break
            if good:
                g4 = abs(h_prev - h_first) / planar
                good = g4 >= tan_min - 1e-9 and g4 <= tan_max + 1e-9
            ok[cell, d] = good
            ok[cell2, opp[d]] = good


@njit(cache=True)
def edge_costs(node_z, traversable, terrain_ok, ny, nx, n_layers, dirs, planar, ev, phi, has_phi, g1, g2, w, e_ref,
               cost, deg_count):
    """``cost[i, d] = G2 ((1 - w) d + w max(E, 0) / e_ref) + G1 d phi_j`` for the edge (i, d) → j,
    +inf where there is no edge (off the grid or the layers, not traversable at either end, or
    refused by the terrain check); ``d`` is the surface length (eq. 3) and ``E`` the edge energy
    (``_graph_kernels.edge_length_energy``, both as float32), ``deg_count[i]`` the edges leaving i."""
    n_dirs = dirs.shape[0]
    for i in range(cost.shape[0]):
        cell = i // n_layers
        layer = i - cell * n_layers
        r = cell // nx
        c = cell - r * nx
        count = 0
        for d in range(n_dirs):
            r2 = r + dirs[d, 0]
            c2 = c + dirs[d, 1]
            l2 = layer + dirs[d, 2]
            if r2 < 0 or r2 >= ny or c2 < 0 or c2 >= nx or l2 < 0 or l2 >= n_layers:
                cost[i, d] = np.inf
                continue
            j = (r2 * nx + c2) * n_layers + l2
            if not (traversable[i] and traversable[j] and terrain_ok[i, d]):
                cost[i, d] = np.inf
                continue
            ln64, en = edge_length_energy(ev, planar, node_z, i, j, d)
            ln = np.float32(ln64)
            e = en if en > 0.0 else 0.0
            cc = g2 * ((1.0 - w) * ln + w * e / e_ref)
            if has_phi:
                cc += g1 * ln * phi[j]
            lo = 1e-9 * ln
            cost[i, d] = cc if cc > lo else lo
            count += 1
        deg_count[i] = count
