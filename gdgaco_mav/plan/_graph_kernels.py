"""Numba kernels on the planner's fixed-degree graph (arrays and scalars only).

The graph is held as ``cost[n, D]`` only (float32, the objective of an edge, +inf where there is
no edge; sums of costs are accumulated in float64): there is no neighbour table. Node ids are
``(row * nx + col) * L + layer``; the neighbour of i in direction d = (dr, dc, dl) is
``i + off[d]`` with ``off[d] = (dr * nx + dc) * L + dl``, and the edge exists iff ``cost[i, d]``
is finite. The builder puts +inf on every slot that leaves the grid or the layer stack, so a
finite cost certifies that ``i + off[d]`` is i's real neighbour (no wrap-around at the borders):
kernels test the cost **before** they use ``i + off[d]``. Two directions may share an offset (with
2 layers, (0, 0, +1) and (0, +1, -1) both give +1), but at most one of them is an edge at a given
node, so a finite cost is never ambiguous; :func:`edge_dir` finds the direction of a step from the
cells of its two nodes.

Cell centres follow :class:`Terrain`: ``x = x_min + (col + 0.5) res``, ``y = y_max - (row + 0.5) res``.
An edge's energy is not stored either: :func:`edge_energy` prices it with the vehicle's energy
model (:func:`gdgaco_mav.energy.models.edge_energy_j`, its parameters passed as a vector ``ev``).
Static clearances come as ``clearance[n]`` or an empty array when there are no static obstacles
(every node then has clearance +inf: :func:`clearance_at`).

Moving obstacles come as ``mov[m, 9]`` rows ``x, y, z, vx, vy, vz, radius, t0, height`` (height
NaN for a sphere), the same geometry as :class:`gdgaco_mav.world.obstacles.MovingObstacle`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from gdgaco_mav.energy.models import edge_energy_j

INF = math.inf


# --- indexed binary min-heap (decrease-key), keys in a separate array ------------------------
@njit(cache=True, inline="always")
def _sift_up(heap, pos, keys, k):
    node = heap[k]
    key = keys[node]
    while k > 0:
        parent = (k - 1) >> 1
        pn = heap[parent]
        if keys[pn] <= key:
            break
        heap[k] = pn
        pos[pn] = k
        k = parent
    heap[k] = node
    pos[node] = k


@njit(cache=True, inline="always")
def _sift_down(heap, pos, keys, k, size):
    node = heap[k]
    key = keys[node]
    while True:
        child = 2 * k + 1
        if child >= size:
            break
        if child + 1 < size and keys[heap[child + 1]] < keys[heap[child]]:
            child += 1
        cn = heap[child]
        if keys[cn] >= key:
            break
        heap[k] = cn
        pos[cn] = k
        k = child
    heap[k] = node
    pos[node] = k


@njit(cache=True)
def _heap_push_or_decrease(heap, pos, keys, size, node, key):
    """Insert ``node`` with ``key`` or lower its key; returns the new size."""
    keys[node] = key
    if pos[node] < 0:
        heap[size] = node
        pos[node] = size
        _sift_up(heap, pos, keys, size)
        return size + 1
    _sift_up(heap, pos, keys, pos[node])
    return size


@njit(cache=True)
def _heap_pop(heap, pos, keys, size):
    """Remove the minimum; returns (node, new size). ``pos`` of a popped node becomes -2."""
    top = heap[0]
    size -= 1
    if size > 0:
        heap[0] = heap[size]
        pos[heap[0]] = 0
        _sift_down(heap, pos, keys, 0, size)
    pos[top] = -2
    return top, size


# --- geometry helpers ---------------------------------------------------------------------------
@njit(cache=True, inline="always")
def node_xy(i, nx, n_layers, x_min, y_max, res):
    cell = i // n_layers
    r = cell // nx
    c = cell - r * nx
    return x_min + (c + 0.5) * res, y_max - (r + 0.5) * res


@njit(cache=True, inline="always")
def edge_length(planar, node_z, i, j, d):
    """Surface / flight length of edge (i, d) → j (eq. 3): ``sqrt(planar[d]² + (z_j − z_i)²)``."""
    dz = node_z[j] - node_z[i]
    p = planar[d]
    return math.sqrt(p * p + dz * dz)


@njit(cache=True, inline="always")
def clearance_at(clearance, i):
    """Static signed distance of node i (+inf when ``clearance`` is empty: no static obstacles)."""
    return clearance[i] if clearance.shape[0] > 0 else INF


@njit(cache=True, inline="always")
def edge_length_energy(ev, planar, node_z, i, j, d):
    """``(length, energy)`` of the edge (i, d) → j: :func:`edge_length` (float64) and the energy
    (J, a float32 value) of the model of ``ev`` on the float32 rise and surface length the edge
    objective was built from (``_build_kernels.edge_costs``), so the colony's energy is exactly
    the one folded into ``cost``."""
    h = node_z[j] - node_z[i]
    p = planar[d]
    length = math.sqrt(p * p + h * h)
    e = edge_energy_j(ev, p, np.float64(np.float32(h)), np.float64(np.float32(length)))
    return length, np.float32(e)


@njit(cache=True)
def edge_energy(ev, planar, node_z, i, j, d):
    """The energy of :func:`edge_length_energy`."""
    return edge_length_energy(ev, planar, node_z, i, j, d)[1]


@njit(cache=True)
def edge_energies(ev, planar, node_z, off, nodes, dirs, out):
    """``out[k]``: :func:`edge_energy` of the edge (nodes[k], dirs[k]) (an edge of the graph)."""
    for k in range(nodes.shape[0]):
        i = nodes[k]
        d = dirs[k]
        out[k] = edge_energy(ev, planar, node_z, i, i + off[d], d)


@njit(cache=True)
def edge_dir(cost, dirs, nx, n_layers, i, j):
    """Direction d of the step i → j from the cells and layers of i and j, or -1 when j is not a
    neighbour of i or the edge (i, d) is not in the graph (infinite cost)."""
    ci = i // n_layers
    cj = j // n_layers
    ri = ci // nx
    rj = cj // nx
    dr = rj - ri
    dc = (cj - rj * nx) - (ci - ri * nx)
    dl = (j - cj * n_layers) - (i - ci * n_layers)
    for d in range(dirs.shape[0]):
        if dirs[d, 0] == dr and dirs[d, 1] == dc and dirs[d, 2] == dl:
            return d if cost[i, d] < INF else -1
    return -1


@njit(cache=True)
def moving_signed_distance(mov, t, x, y, z):
    """Smallest signed distance (m) from (x, y, z) to the moving obstacles at time ``t``."""
    best = INF
    for k in range(mov.shape[0]):
        dt = t - mov[k, 7]
        ox = mov[k, 0] + mov[k, 3] * dt
        oy = mov[k, 1] + mov[k, 4] * dt
        oz = mov[k, 2] + mov[k, 5] * dt
        rad = mov[k, 6]
        height = mov[k, 8]
        if math.isnan(height):
            d = math.sqrt((x - ox) ** 2 + (y - oy) ** 2 + (z - oz) ** 2) - rad
        else:
            hh = math.hypot(x - ox, y - oy) - rad
            vv = abs(z - oz) - 0.5 * height
            if hh > 0.0 or vv > 0.0:
                d = math.hypot(max(hh, 0.0), max(vv, 0.0))
            else:
                d = max(hh, vv)
        if d < best:
            best = d
    return best


@njit(cache=True)
def _column_distance(ax, ay, az, bx, by, bz, sc, rad, half):
    """Signed distance of the offset a + s·b from a vertical cylinder (radius, half height)."""
    hh = math.hypot(ax + sc * bx, ay + sc * by) - rad
    vv = abs(az + sc * bz) - half
    if hh > 0.0 or vv > 0.0:
        return math.hypot(max(hh, 0.0), max(vv, 0.0))
    return max(hh, vv)


@njit(cache=True)
def moving_edge_distance(mov, t_i, xi, yi, zi, t_j, xj, yj, zj):
    """Smallest signed distance (m) to the moving obstacles along the straight edge i → j.

    The vehicle moves uniformly from (xi, yi, zi) at ``t_i`` to (xj, yj, zj) at ``t_j`` and each
    obstacle at constant velocity, so their offset is linear in the edge parameter s ∈ [0, 1] and
    the closest approach has a closed form (exact for spheres; for vertical cylinders the
    vertical span checked, then a golden-section search of the convex distance where needed).
    Checking only the arrival node misses obstacles that cross an edge between two nodes.
    """
    best = INF
    for k in range(mov.shape[0]):
        vx = mov[k, 3]
        vy = mov[k, 4]
        vz = mov[k, 5]
        di = t_i - mov[k, 7]
        ax = xi - (mov[k, 0] + vx * di)
        ay = yi - (mov[k, 1] + vy * di)
        az = zi - (mov[k, 2] + vz * di)
        dt = t_j - t_i
        bx = (xj - xi) - vx * dt
        by = (yj - yi) - vy * dt
        bz = (zj - zi) - vz * dt
        rad = mov[k, 6]
        height = mov[k, 8]
        if math.isnan(height):
            bb = bx * bx + by * by + bz * bz
            sc = 0.0 if bb <= 0.0 else min(1.0, max(0.0, -(ax * bx + ay * by + az * bz) / bb))
            d = math.sqrt((ax + sc * bx) ** 2 + (ay + sc * by) ** 2 + (az + sc * bz) ** 2) - rad
        else:
            half = 0.5 * height
            bb = bx * bx + by * by
            sh = 0.0 if bb <= 0.0 else min(1.0, max(0.0, -(ax * bx + ay * by) / bb))
            if abs(az) <= half and abs(az + bz) <= half:
                # inside the height span all along (|z| is convex, so both ends decide): the
                # distance is the horizontal one, smallest at the horizontal closest approach
                # (inside the cylinder it is negative, which is all a caller needs to know)
                d = math.hypot(ax + sh * bx, ay + sh * by) - rad
            else:
                # signed distance to a convex set along a straight relative path is convex in
                # s: golden-section search, 2 mm or better for edges up to a few hundred metres
                lo = 0.0
                hi = 1.0
                g = 0.6180339887498949
                for _ in range(28):
                    m1 = hi - g * (hi - lo)
                    m2 = lo + g * (hi - lo)
                    if _column_distance(ax, ay, az, bx, by, bz, m1, rad, half) <= \
                            _column_distance(ax, ay, az, bx, by, bz, m2, rad, half):
                        hi = m2
                    else:
                        lo = m1
                d = min(_column_distance(ax, ay, az, bx, by, bz, 0.5 * (lo + hi), rad, half),
                        _column_distance(ax, ay, az, bx, by, bz, 0.0, rad, half),
                        _column_distance(ax, ay, az, bx, by, bz, 1.0, rad, half))
        if d < best:
            best = d
    return best


# --- reverse Dijkstra: cost-to-go to the goal ---------------------------------------------------
@njit(cache=True)
def cost_to_go(cost, off, opp, goal):
    """Exact cost-to-go ``h[i]`` (min objective from i to ``goal``), +inf where unreachable.

    Relaxes an edge i → j only when j → i is an edge too (the graph is symmetric by construction;
    this keeps the field the same should a floating-point tie make an air edge one-way)."""
    n, deg = cost.shape
    h = np.full(n, INF)
    heap = np.empty(n, dtype=np.int32)
    pos = np.full(n, -1, dtype=np.int32)
    size = _heap_push_or_decrease(heap, pos, h, 0, goal, 0.0)
    while size > 0:
        j, size = _heap_pop(heap, pos, h, size)
        hj = h[j]
        for d in range(deg):
            if not cost[j, opp[d]] < INF:
                continue  # no edge j -> i
            i = j + off[opp[d]]
            ci = cost[i, d]
            if pos[i] == -2 or not ci < INF:
                continue
            cand = hj + ci
            if cand < h[i]:
                size = _heap_push_or_decrease(heap, pos, h, size, i, cand)
    return h


# --- A* with time-aware moving obstacles -----------------------------------------------------
@njit(cache=True)
def astar(cost, off, planar, start, goal, h_scale, nx, n_layers, x_min, y_max, res, node_z,
          mov, sep_m, speed_m_s, t0_s):
    """A* from ``start`` to ``goal``; heuristic ``h_scale`` × planar distance (admissible).

    An edge is rejected when a moving obstacle comes within ``sep_m`` of the vehicle anywhere
    along it, the vehicle's times being ``t0_s + path length / speed_m_s`` of the path being relaxed. Returns
    ``(parent, g, expanded, rejected)``; ``g[goal]`` is +inf when the goal was not reached.
    """
    n, deg = cost.shape
    has_mov = mov.shape[0] > 0
    g = np.full(n, INF)
    f = np.full(n, INF)
    glen = np.zeros(n if has_mov else 1)  # path length, only needed for arrival times
    parent = np.full(n, -1, dtype=np.int32)
    heap = np.empty(n, dtype=np.int32)
    pos = np.full(n, -1, dtype=np.int32)
    gx, gy = node_xy(goal, nx, n_layers, x_min, y_max, res)
    sx, sy = node_xy(start, nx, n_layers, x_min, y_max, res)
    g[start] = 0.0
    size = _heap_push_or_decrease(heap, pos, f, 0, start, h_scale * math.hypot(sx - gx, sy - gy))
    expanded = 0
    rejected = 0
    while size > 0:
        i, size = _heap_pop(heap, pos, f, size)
        expanded += 1
        if i == goal:
            break
        gi = g[i]
        for d in range(deg):
            c = cost[i, d]
            if not c < INF:
                continue
            j = i + off[d]
            if pos[j] == -2:
                continue
            cand = gi + c
            if cand < g[j]:
                jx, jy = node_xy(j, nx, n_layers, x_min, y_max, res)
                if has_mov:
                    jl = glen[i] + edge_length(planar, node_z, i, j, d)
                    ix, iy = node_xy(i, nx, n_layers, x_min, y_max, res)
                    if moving_edge_distance(mov, t0_s + glen[i] / speed_m_s, ix, iy, node_z[i],
                                            t0_s + jl / speed_m_s, jx, jy, node_z[j]) < sep_m:
                        rejected += 1
                        continue
                    glen[j] = jl
                g[j] = cand
                parent[j] = i
                size = _heap_push_or_decrease(heap, pos, f, size, j,
                                              cand + h_scale * math.hypot(jx - gx, jy - gy))
    return parent, g, expanded, rejected


@njit(cache=True)
def trace_path(parent, start, goal):
    """Nodes from ``start`` to ``goal`` following ``parent`` (empty when not connected)."""
    count = 1
    k = goal
    while k != start:
        k = parent[k]
        if k < 0:
            return np.empty(0, dtype=np.int64)
        count += 1
    out = np.empty(count, dtype=np.int64)
    k = goal
    for idx in range(count - 1, -1, -1):
        out[idx] = k
        if idx > 0:
            k = parent[k]
    return out


@njit(cache=True)
def path_edges(cost, dirs, nx, n_layers, nodes):
    """Direction index of each step of a node path (-1 where a step is not an edge: :func:`edge_dir`)."""
    m = nodes.shape[0]
    out = np.full(max(m - 1, 0), -1, dtype=np.int64)
    for k in range(m - 1):
        out[k] = edge_dir(cost, dirs, nx, n_layers, nodes[k], nodes[k + 1])
    return out


@njit(cache=True)
def greedy_descent(cost, off, h, start, goal, max_nodes):
    """Follow ``argmin_j c_ij + h_j`` from ``start``: an optimal path when ``h`` is the exact
    cost-to-go. Returns the nodes (empty if the goal is not reached within ``max_nodes``)."""
    out = np.empty(max_nodes, dtype=np.int64)
    cur = start
    out[0] = cur
    m = 1
    while cur != goal:
        if m >= max_nodes:
            return out[:0]
        best = INF
        pick = -1
        for d in range(cost.shape[1]):
            c = cost[cur, d]
            if c < INF:
                j = cur + off[d]
                v = c + h[j]
                if v < best:
                    best = v
                    pick = j
        if pick < 0 or not best < INF:
            return out[:0]
        cur = pick
        out[m] = cur
        m += 1
    return out[:m]
