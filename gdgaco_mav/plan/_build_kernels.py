"""Numba kernels that build the planner's graph (arrays and scalars only).

Nodes are ``(row * nx + col) * L + layer``; ``dirs[d] = (dr, dc, dl)``. :func:`edge_geometry`
fills ``nbr[i, d]`` (neighbour id, or -1 when off the grid, not traversable at either end, or —
in the air — when a diagonal's midpoint passes below ``min_agl_m`` over the mean height of its
2×2 cells) and the rise and surface length of every edge (eq. 3/4) in direction-major arrays
(so that the energy model can be applied to one contiguous direction at a time);
:func:`edge_cost` combines length and energy into the edge objective, row by row.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def edge_geometry(z_cells, node_z, traversable, ny, nx, n_layers, dirs, res, check_diag, min_agl_m,
                  nbr, dz_t, length_t, first):
    """Nodes ``first .. first + dz_t.shape[1] - 1``; ``dz_t[d, i - first]``, ``length_t[d, i - first]``."""
    n_dirs = dirs.shape[0]
    for i in range(first, first + dz_t.shape[1]):
        o = i - first
        cell = i // n_layers
        layer = i - cell * n_layers
        r = cell // nx
        c = cell - r * nx
        for d in range(n_dirs):
            dr = dirs[d, 0]
            dc = dirs[d, 1]
            planar = res * math.sqrt(dr * dr + dc * dc)
            dz_t[d, o] = 0.0
            length_t[d, o] = planar
            r2 = r + dr
            c2 = c + dc
            l2 = layer + dirs[d, 2]
            if r2 < 0 or r2 >= ny or c2 < 0 or c2 >= nx or l2 < 0 or l2 >= n_layers:
                nbr[i, d] = -1
                continue
            j = (r2 * nx + c2) * n_layers + l2
            if not (traversable[i] and traversable[j]):
                nbr[i, d] = -1
                continue
            if check_diag and dr != 0 and dc != 0:
                h4 = 0.25 * (z_cells[r * nx + c] + z_cells[r2 * nx + c2] + z_cells[r * nx + c2]
                             + z_cells[r2 * nx + c])
                if 0.5 * (node_z[i] + node_z[j]) - h4 < min_agl_m - 1e-9:
                    nbr[i, d] = -1
                    continue
            nbr[i, d] = j
            h = node_z[j] - node_z[i]
            dz_t[d, o] = h
            length_t[d, o] = math.sqrt(planar * planar + h * h)


@njit(cache=True)
def edge_cost(nbr, length_t, energy32, phi, has_phi, g1, g2, w, e_ref, cost, first):
    """``c = G2 ((1 - w) d + w max(E, 0) / e_ref) + G1 d phi_j`` (+inf where there is no edge),
    for the nodes ``first .. first + length_t.shape[1] - 1``."""
    n_dirs = nbr.shape[1]
    for i in range(first, first + length_t.shape[1]):
        for d in range(n_dirs):
            j = nbr[i, d]
            ln = length_t[d, i - first]
            en = energy32[i, d]
            if j < 0:
                cost[i, d] = np.inf
                continue
            e = en if en > 0.0 else 0.0
            c = g2 * ((1.0 - w) * ln + w * e / e_ref)
            if has_phi:
                c += g1 * ln * phi[j]
            lo = 1e-9 * ln
            cost[i, d] = c if c > lo else lo
