"""The planning problem: the graph, its costs, the start, the goal and the obstacles.

Every terrain check is made on the **source raster** (:mod:`gdgaco_mav.geo.source`), not on the
resampled grid: each edge is sampled between its cell centres every quarter source pixel (clearance)
or half pixel (a rover's grade and cross slope).

Ground (``profile.vehicle.kind == "ground"``): one node per terrain cell, 8-connected, at the
bilinear source height of the cell centre. An edge i→j has the surface length of eq. 3/16/24
``d_ij = sqrt(pd² + (z_j − z_i)²)``, the grade ``atan(eq. 4)`` and the energy of the ground power
model (eq. 5–9) at cruise speed. It exists when the rover meets it inside the slope band of §3.3.1
(the grade between consecutive samples at most ``max_slope_deg``, eq. 4 end to end inside the
band), the slope across it at most ``max_cross_slope_deg``, and (``void_policy = "unknown"``) no
filled void under it — so a rover on a steep cell can leave it along any edge within the band. A
cell is blocked within ``radius + clearance`` of a static obstacle, and counts as not traversable
when no edge leaves it.

Air: ``layers`` altitude layers per cell at heights above the **guard surface** (source heights,
+``void_extra_clearance_m`` over filled voids, dilated by ``lateral_margin_m``; ``max(bilinear,
nearest pixel)`` at the cell centre) evenly spaced from ``air.min_agl_m`` to ``air.max_agl_m``
(terrain following), 26-connected. An edge exists when the straight line keeps ``min_agl_m`` above
the guard surface at every sample; a node is blocked within ``radius + clearance`` of a static
obstacle (rasterised directly with ``static_signed_distance`` on the node centres).

Edge cost (the objective of eq. 13, made additive along the path, see ``docs/algorithm.md``)::

    c_ij = G2 · ((1 − w) · d_ij + w · E_ij / e_ref) + G1 · d_ij · min(1, sep / clearance_j)

with ``w = energy_weight``, ``e_ref`` the energy per metre on flat ground / in level flight at
cruise speed (so both target-seeking terms are in metres), ``sep = radius + clearance`` and
``clearance_j`` the signed distance of node j to the nearest static obstacle (eq. 10).

Memory: the graph is the (n, D) float32 cost table and nothing else per edge. The neighbour of
node i in direction d is ``i + offsets[d]`` where ``cost[i, d]`` is finite (there is no neighbour
table: :meth:`Problem.neighbour_table` builds one for tests and reports), and an edge's energy is
priced by the energy model when a planner needs it (there is no energy table either:
:meth:`Problem.edge_energies`). On a full SRTM3 tile (907 643 nodes x 8) that is 29 MB instead of
87 MB. ``clearance_m`` is empty when there are no static obstacles.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Sequence

import numpy as np

from gdgaco_mav.config import PlannerParams, VehicleProfile
from gdgaco_mav.energy.models import (ground_edge_energy_j, ground_energy_vector, multirotor_edge_energy_j,
                                      multirotor_energy_vector)
from gdgaco_mav.errors import InvalidProblemError
from gdgaco_mav.geo.slope import ground_leg
from gdgaco_mav.geo.source import GROUND_STEP_PX, NEAREST_TIE_PX, SAMPLE_STEP_PX, dilate_max, surface_of
from gdgaco_mav.geo.terrain import Terrain, implausible
from gdgaco_mav.plan import _build_kernels as bk
from gdgaco_mav.plan import _graph_kernels as gk
from gdgaco_mav.world.obstacles import MovingObstacle, Obstacle, static_signed_distance

if TYPE_CHECKING:
    from gdgaco_mav.geo.octree import Octree

log = logging.getLogger(__name__)

#: ground neighbour offsets (drow, dcol, dlayer); opposite of d is 7 - d
GROUND_DIRS = np.array([(-1, -1, 0), (-1, 0, 0), (-1, 1, 0), (0, -1, 0),
                        (0, 1, 0), (1, -1, 0), (1, 0, 0), (1, 1, 0)], dtype=np.int64)
#: air neighbour offsets: all 26 non-zero (drow, dcol, dlayer) in {-1, 0, 1}³
AIR_DIRS = np.array([(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)
                     if (a, b, c) != (0, 0, 0)], dtype=np.int64)
#: largest graph (nodes × degree) build_problem accepts (about 5 bytes per edge slot while it
#: builds: the cost table and the terrain checks' flags; 4 after, plus ~10 bytes per node)
MAX_EDGE_SLOTS = 16_000_000
#: nodes per chunk of the numpy steps of build_problem over all nodes
_ENERGY_CHUNK = 1 << 17


def _opposites(dirs: np.ndarray) -> np.ndarray:
    index = {tuple(v): k for k, v in enumerate(dirs.tolist())}
    return np.array([index[tuple((-dirs[k]).tolist())] for k in range(len(dirs))], dtype=np.int64)


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Problem:
    """A planning problem on a fixed-degree graph (see the module docstring).

    Build it with :func:`build_problem`; :meth:`with_start` re-targets the same graph from a
    new start (in-flight re-plans) without rebuilding it.
    """

    terrain: Terrain
    profile: VehicleProfile
    params: PlannerParams
    kind: str  #: "ground" or "air"
    n_layers: int
    layers_agl_m: np.ndarray  #: (L,) heights above ground of the layers (ground: [0])
    start: int  #: node id
    goal: int
    start_xy: tuple[float, float]
    goal_xy: tuple[float, float]
    start_time_s: float
    cost: np.ndarray = field(repr=False)  #: (n, D) float32 edge objective, +inf where no edge
    offsets: np.ndarray = field(repr=False)  #: (D,) int64 node id step of each direction (module docstring)
    planar_m: np.ndarray = field(repr=False)  #: (D,) planar run of each direction (eq. 1)
    energy_model: np.ndarray = field(repr=False)  #: energy parameter vector (energy.models.edge_energy_j)
    opp: np.ndarray = field(repr=False)  #: (D,) index of the opposite direction
    dirs: np.ndarray = field(repr=False)  #: (D, 3) offsets (drow, dcol, dlayer)
    deg_count: np.ndarray = field(repr=False)  #: (n,) uint8 number of allowed neighbours
    node_z_m: np.ndarray = field(repr=False)  #: (n,) float64 altitude AMSL of every node
    #: (n,) float64 static signed distance, or empty when there are no static obstacles (+inf
    #: everywhere): read it through :meth:`clearance_of`
    clearance_m: np.ndarray = field(repr=False)
    traversable: np.ndarray = field(repr=False)  #: (n,) bool
    static_obstacles: tuple = ()
    moving_obstacles: tuple[MovingObstacle, ...] = ()
    moving: np.ndarray = field(default_factory=lambda: np.zeros((0, 9)), repr=False)  #: (m, 9)
    separation_m: float = 0.0  #: vehicle radius + clearance
    speed_m_s: float = 1.0  #: cruise speed
    e_ref_j_m: float = 1.0  #: energy per metre on the flat / level at cruise speed
    _cache: dict = field(default_factory=dict, repr=False)  #: cost-to-go fields per goal

    # --- the implicit graph: neighbours, lengths (eq. 3) and energies, computed, not stored ----
    def neighbours(self, nodes: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Node id at the other end of the edges (node, direction), -1 where there is no edge."""
        nodes = np.asarray(nodes, dtype=np.int64)
        dirs = np.asarray(dirs, dtype=np.int64)
        return np.where(np.isfinite(self.cost[nodes, dirs]), nodes + self.offsets[dirs], -1)

    def neighbour_table(self) -> np.ndarray:
        """(n, D) int32 neighbour node id or -1, built on each call (4 bytes per edge slot): for
        tests and reports only. The planners and the daemon never build it; they step by
        ``i + offsets[d]`` where ``cost[i, d]`` is finite."""
        n = self.n_nodes
        ids = np.arange(n, dtype=np.int64)[:, None] + self.offsets[None, :]
        return np.where(np.isfinite(self.cost), ids, -1).astype(np.int32)

    def edge_lengths(self, nodes: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Surface/flight length (m) of the edges (node, direction); eq. 3 (the planar run where
        there is no edge)."""
        nodes = np.asarray(nodes, dtype=np.int64)
        dirs = np.asarray(dirs, dtype=np.int64)
        j = self.neighbours(nodes, dirs)
        dz = np.where(j >= 0, self.node_z_m[np.maximum(j, 0)] - self.node_z_m[nodes], 0.0)
        return np.sqrt(self.planar_m[dirs] ** 2 + dz ** 2)

    def edge_energies(self, nodes: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Energy (J, float64 of the float32 values the edge objective holds) of the edges
        (node, direction), priced by the vehicle's energy model (eq. 5-9 / multirotor); every
        (node, direction) must be an edge of the graph."""
        nodes = np.ascontiguousarray(nodes, dtype=np.int64)
        dirs = np.ascontiguousarray(dirs, dtype=np.int64)
        if nodes.size and not np.isfinite(self.cost[nodes, dirs]).all():
            raise ValueError("edge_energies: a (node, direction) pair is not an edge of the graph")
        out = np.empty(nodes.shape[0], dtype=np.float32)
        gk.edge_energies(self.energy_model, self.planar_m, self.node_z_m, self.offsets, nodes, dirs, out)
        return out.astype(np.float64)

    @property
    def length_m(self) -> np.ndarray:
        """(n, D) float64 length of every edge slot (planar run where there is no edge); built on
        each access (about 8 bytes per slot), for tests and reports, not for the planners."""
        n, n_dirs = self.cost.shape
        nodes = np.repeat(np.arange(n), n_dirs)
        dirs = np.tile(np.arange(n_dirs), n)
        return self.edge_lengths(nodes, dirs).reshape(n, n_dirs)

    def energy_table(self) -> np.ndarray:
        """(n, D) float32 energy of every edge (NaN where there is no edge), built on each call:
        for tests and reports, not for the planners."""
        nodes, dirs = np.nonzero(np.isfinite(self.cost))
        out = np.full(self.cost.shape, np.nan, dtype=np.float32)
        out[nodes, dirs] = self.edge_energies(nodes, dirs)
        return out

    def clearance_of(self, nodes: np.ndarray) -> np.ndarray:
        """(m,) float64 static signed distance of the nodes (+inf without static obstacles)."""
        nodes = np.asarray(nodes, dtype=np.int64)
        if self.clearance_m.size == 0:
            return np.full(nodes.shape, np.inf)
        return self.clearance_m[nodes].astype(np.float64)

    @property
    def graph_nbytes(self) -> int:
        """Bytes of the per-node and per-edge arrays the problem holds (cost table, node heights,
        clearances, degrees, traversability); the cost-to-go cache not included."""
        return int(sum(a.nbytes for a in (self.cost, self.node_z_m, self.clearance_m, self.deg_count,
                                           self.traversable)))

    # --- shape helpers ----------------------------------------------------------------------
    @property
    def n_nodes(self) -> int:
        return int(self.cost.shape[0])

    @property
    def grid_shape(self) -> tuple[int, int]:
        return self.terrain.shape

    def node_of(self, row: int, col: int, layer: int = 0) -> int:
        return (row * self.terrain.shape[1] + col) * self.n_layers + layer

    def cells_of(self, nodes: np.ndarray) -> np.ndarray:
        """(n, 2) [row, col] on the ground, (n, 3) [row, col, layer] in the air."""
        nodes = np.asarray(nodes, dtype=np.int64)
        nx = self.terrain.shape[1]
        cell = nodes // self.n_layers
        rows, cols = cell // nx, cell % nx
        if self.kind == "ground":
            return np.stack([rows, cols], axis=1)
        return np.stack([rows, cols, nodes % self.n_layers], axis=1)

    def xyz_of(self, nodes: np.ndarray) -> np.ndarray:
        cells = self.cells_of(nodes)
        x, y = self.terrain.cell_center_xy(cells[:, 0], cells[:, 1])
        return np.stack([np.asarray(x, float), np.asarray(y, float), self.node_z_m[np.asarray(nodes, np.int64)]], axis=1)

    @property
    def start_cell(self) -> tuple[int, ...]:
        return tuple(int(v) for v in self.cells_of(np.array([self.start]))[0])

    @property
    def goal_cell(self) -> tuple[int, ...]:
        return tuple(int(v) for v in self.cells_of(np.array([self.goal]))[0])

    def cost_to_go(self) -> np.ndarray:
        """Exact cost-to-go to the goal over the static graph (reverse Dijkstra, cached)."""
        h = self._cache.get(("h", self.goal))
        if h is None:
            h = gk.cost_to_go(self.cost, self.offsets, self.opp, self.goal)
            self._cache[("h", self.goal)] = h
        return h

    def with_start(self, start_xy: tuple[float, float], *, start_time_s: float | None = None,
                   moving_obstacles: Sequence[MovingObstacle] | None = None) -> "Problem":
        """The same graph and goal from a new start (and optionally new moving obstacles).

        Shares the graph arrays and the cached cost-to-go field, so an in-flight re-plan costs
        only the colony's iterations.
        """
        start = _node_for(self.terrain, self.profile, self.layers_agl_m, start_xy, "start_xy")
        changes: dict = dict(start=start, start_xy=(float(start_xy[0]), float(start_xy[1])))
        if start_time_s is not None:
            changes["start_time_s"] = float(start_time_s)
        if moving_obstacles is not None:
            mov = tuple(moving_obstacles)
            changes["moving_obstacles"] = mov
            changes["moving"] = _moving_array(mov)
        return dataclasses.replace(self, **changes)


# --- building -------------------------------------------------------------------------------
def _gentle_cells(surf, uu: np.ndarray, vv: np.ndarray, tan_limit: float, use_void: bool, *, reach_px: float
                  ) -> np.ndarray:
    """(ny*nx,) True where every bilinear square up to ``ceil(reach_px)`` squares from the cell
    centre's has a gradient bounded below ``tan_limit`` (and, with ``use_void``, no void pixel).
    ``reach_px`` is half the longest edge in pixels, so an edge whose two ends are gentle lies in
    such squares only: no grade between its samples and no cross slope can exceed the limit.

    Bound of a square with corners z00, z01, z10, z11: |dh/du| <= max(|z01 - z00|, |z11 - z10|),
    |dh/dv| <= max(|z10 - z00|, |z11 - z01|), so |grad h| <= hypot(those / pixel size in metres);
    a 3 % margin covers the pixel size's change over the area (cos latitude) and the frame's
    distortion.

    Small memory: the bound in float64 a block of rows at a time, one bool raster of steep
    squares, its square dilation (:func:`~gdgaco_mav.geo.source.dilate_max`, no scipy) and the
    cell lookups in chunks."""
    h = surf.raster.heights_m
    rows, cols = h.shape
    n = uu.shape[0]
    if rows < 2 or cols < 2:
        return np.zeros(n, dtype=bool)
    px, py = surf.raster.pixel_size_m
    limit = 0.97 * tan_limit
    steep = np.empty((rows - 1, cols - 1), dtype=bool)  # (rows-1, cols-1) squares
    for r0 in range(0, rows - 1, _GENTLE_ROWS):
        r1 = min(rows - 1, r0 + _GENTLE_ROWS)
        hb = h[r0:r1 + 1].astype(np.float64)
        du = np.abs(np.diff(hb, axis=1))
        dv = np.abs(np.diff(hb, axis=0))
        gu = np.maximum(du[:-1, :], du[1:, :]) / px
        gv = np.maximum(dv[:, :-1], dv[:, 1:]) / py
        np.greater_equal(np.hypot(gu, gv), limit, out=steep[r0:r1])
    if use_void and surf.raster.void_mask.any():
        vm = surf.raster.void_mask
        steep |= vm[:-1, :-1]
        steep |= vm[:-1, 1:]
        steep |= vm[1:, :-1]
        steep |= vm[1:, 1:]
    k = int(math.ceil(reach_px))  # a point within reach_px of an end lies in a square <= k away from the end's
    near = dilate_max(steep, np.ones((2 * k + 1, 2 * k + 1), dtype=bool))
    del steep
    out = np.empty(n, dtype=bool)
    for a in range(0, n, _ENERGY_CHUNK):
        b = min(n, a + _ENERGY_CHUNK)
        r = np.clip(np.floor(vv[a:b]).astype(np.int64), 0, rows - 2)
        c = np.clip(np.floor(uu[a:b]).astype(np.int64), 0, cols - 2)
        np.logical_not(near[r, c], out=out[a:b])
    return out


#: rows of source squares per block in :func:`_gentle_cells`
_GENTLE_ROWS = 64


def _tan(deg: float) -> float:
    return math.inf if deg >= 90.0 else math.tan(math.radians(deg))


def _moving_array(moving: Sequence[MovingObstacle]) -> np.ndarray:
    rows = [(m.x_m, m.y_m, m.z_m, m.vx_m_s, m.vy_m_s, m.vz_m_s, m.radius_m, m.t0_s,
             math.nan if m.height_m is None else m.height_m) for m in moving]
    return np.array(rows, dtype=np.float64).reshape(len(rows), 9)


def _check_xy(terrain: Terrain, xy, what: str) -> tuple[int, int]:
    try:
        x, y = float(xy[0]), float(xy[1])
    except (TypeError, ValueError, IndexError):
        raise InvalidProblemError(f"{what}: expected (x, y) in metres, got {xy!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise InvalidProblemError(f"{what}: must be finite, got ({x}, {y})")
    r, c = terrain.xy_to_cell(x, y)
    r, c = int(r), int(c)
    if not terrain.contains_cell(r, c):
        x0, y0, x1, y1 = terrain.bounds_local
        raise InvalidProblemError(f"{what} ({x:.1f}, {y:.1f}) m is outside the terrain grid "
                                  f"(x {x0:.1f}..{x1:.1f}, y {y0:.1f}..{y1:.1f})")
    return r, c


def _cruise_layer(profile: VehicleProfile, layers_agl_m: np.ndarray) -> int:
    if profile.air is None:
        return 0
    return int(np.argmin(np.abs(layers_agl_m - profile.air.cruise_agl_m)))


def _node_for(terrain: Terrain, profile: VehicleProfile, layers_agl_m: np.ndarray, xy, what: str) -> int:
    r, c = _check_xy(terrain, xy, what)
    n_layers = len(layers_agl_m)
    return (r * terrain.shape[1] + c) * n_layers + (_cruise_layer(profile, layers_agl_m) if profile.is_air else 0)


def build_problem(terrain: Terrain, profile: VehicleProfile, start_xy: tuple[float, float],
                  goal_xy: tuple[float, float], *, obstacles: Sequence[Obstacle] = (),
                  start_time_s: float = 0.0, params: PlannerParams | None = None,
                  occupancy: "Octree | None" = None) -> Problem:
    """Build the graph and costs of a planning problem (see the module docstring).

    ``occupancy`` (optional, :class:`gdgaco_mav.geo.octree.Octree`): extra occupied volume, e.g.
    obstacle volumes already rasterised (and inflated) by whoever built the octree; a node whose
    centre (x, y, z AMSL) falls in an occupied cube is not traversable. It does not enter the
    clearance term of the objective (only ``obstacles`` do).

    Raises :class:`InvalidProblemError` for a start or goal outside the grid, a NaN in the
    terrain, invalid parameters or a graph too large for memory. A start or goal that is not
    traversable is *not* an error here: :func:`plan` reports it as ``NO_PATH`` with a reason.
    """
    params = params if params is not None else PlannerParams()
    if not isinstance(params, PlannerParams):
        raise InvalidProblemError(f"params: expected PlannerParams, got {type(params).__name__}")
    if params.ants < 1 or params.iterations < 1:
        raise InvalidProblemError(f"params: ants and iterations must be >= 1, got ants={params.ants}, "
                                  f"iterations={params.iterations}")
    elev = np.asarray(terrain.elevation_m)
    if not np.isfinite(elev).all():
        bad = np.argwhere(~np.isfinite(elev))[0]
        raise InvalidProblemError(f"terrain: elevation holds NaN/inf (first at row {bad[0]}, col {bad[1]})")
    if implausible(elev).any():
        bad = np.argwhere(implausible(elev))[0]
        raise InvalidProblemError(f"terrain: implausible height {float(elev[bad[0], bad[1]]):g} m "
                                  f"at row {bad[0]}, col {bad[1]}")
    if not math.isfinite(start_time_s):
        raise InvalidProblemError(f"start_time_s: must be finite, got {start_time_s!r}")
    _check_xy(terrain, start_xy, "start_xy")
    _check_xy(terrain, goal_xy, "goal_xy")
    static = tuple(o for o in obstacles if not isinstance(o, MovingObstacle))
    moving = tuple(o for o in obstacles if isinstance(o, MovingObstacle))
    veh = profile.vehicle
    sep = float(veh.radius_m + veh.clearance_m)
    ny, nx = terrain.shape
    res = float(terrain.resolution_m)
    surf = surface_of(terrain)
    uu, vv = (a.ravel() for a in surf.grid_uv(terrain))

    if profile.is_air:
        air = profile.air
        n_layers = int(air.layers)
        layers = np.linspace(air.min_agl_m, air.max_agl_m, n_layers) if n_layers > 1 else np.array([air.cruise_agl_m])
        dirs = AIR_DIRS
    else:
        n_layers = 1
        layers = np.zeros(1)
        dirs = GROUND_DIRS
    n = ny * nx * n_layers
    if n * len(dirs) > MAX_EDGE_SLOTS:
        raise InvalidProblemError(
            f"terrain: a {ny}x{nx}x{n_layers} {'air' if profile.is_air else 'ground'} graph has "
            f"{n * len(dirs):,} edge slots (limit {MAX_EDGE_SLOTS:,}); plan on a smaller window")

    z_cells = np.empty(ny * nx)
    if profile.is_air:
        guard = surf.guard_raster(lateral_margin_m=profile.air.lateral_margin_m,
                                  void_extra_m=profile.air.void_extra_clearance_m)
        bk.cell_heights(guard, uu, vv, NEAREST_TIE_PX, True, z_cells)  # = geo.source.upper
    else:
        bk.cell_heights(surf.raster.heights_m, uu, vv, NEAREST_TIE_PX, False, z_cells)  # = geo.source.bilinear
    node_z = (z_cells[:, None] + layers[None, :]).ravel()
    del z_cells  # 8 bytes a cell, not held through the terrain checks
    # static obstacle clearance (eq. 10) on node centres
    if static:
        rr, cc = np.divmod(np.arange(ny * nx), nx)
        xs, ys = terrain.cell_center_xy(rr, cc)
        xs = np.repeat(np.asarray(xs, float), n_layers)
        ys = np.repeat(np.asarray(ys, float), n_layers)
        clearance = np.asarray(static_signed_distance(static, xs, ys, node_z), dtype=np.float64)
        traversable = clearance >= sep
    else:
        clearance = np.zeros(0)  # no static obstacle: +inf everywhere (Problem.clearance_of)
        traversable = np.ones(n, dtype=bool)
    terrain_ok = np.empty((n, len(dirs)), dtype=np.bool_)
    dirs_c = np.ascontiguousarray(dirs)
    if profile.is_air:
        bk.air_terrain_ok(guard, uu, vv, node_z, ny, nx, n_layers, dirs_c, SAMPLE_STEP_PX, NEAREST_TIE_PX,
                          float(profile.air.min_agl_m), terrain_ok)
    else:
        use_void = veh.void_policy == "unknown"
        jac = surf.grid_jacobian(terrain, (uu, vv))  # (n, 4) float32, built in blocks of rows
        gentle = _gentle_cells(surf, uu, vv, min(_tan(veh.max_slope_deg), _tan(veh.max_cross_slope_deg)),
                               use_void, reach_px=max(float(jac.max()), -float(jac.min())) * res * math.sqrt(2) / 2)
        bk.ground_terrain_ok(surf.raster.heights_m, surf.raster.void_mask, use_void, uu, vv,
                             jac, gentle, ny, nx, dirs_c, _opposites(dirs), res, GROUND_STEP_PX,
                             math.tan(math.radians(veh.min_slope_deg)), _tan(veh.max_slope_deg),
                             _tan(veh.max_cross_slope_deg), terrain_ok)
        del jac, gentle
    del uu, vv  # the cells' pixel coordinates end here (14 MB on a full tile): not held through the tables
    if occupancy is not None:
        rr, cc = np.divmod(np.arange(ny * nx), nx)
        xs, ys = terrain.cell_center_xy(rr, cc)
        xs = np.repeat(np.asarray(xs, float), n_layers)
        ys = np.repeat(np.asarray(ys, float), n_layers)
        traversable &= ~np.asarray(occupancy.occupied(xs, ys, node_z), dtype=bool)

    n_dirs = len(dirs)
    speed = float(veh.cruise_speed_m_s)
    cost = np.empty((n, n_dirs), dtype=np.float32)
    deg_count = np.empty(n, dtype=np.uint8)
    phi = (np.where(np.isfinite(clearance), np.minimum(1.0, sep / np.maximum(clearance, 1e-9)), 0.0)
           if static else np.zeros(1))
    if profile.is_air:
        air = profile.air
        mr = dict(speed_m_s=speed, climb_rate_m_s=air.climb_rate_m_s, descent_rate_m_s=air.descent_rate_m_s,
                  mass_kg=veh.mass_kg, params=profile.multirotor_energy)
        e_ref = float(multirotor_edge_energy_j(1.0, 0.0, **mr))
        energy_model = multirotor_energy_vector(**mr)
    else:
        gp = dict(speed_m_s=speed, mass_kg=veh.mass_kg, params=profile.ground_energy)
        e_ref = float(ground_edge_energy_j(1.0, 0.0, **gp))
        energy_model = ground_energy_vector(**gp)
    if not e_ref > 0:
        e_ref = 1.0
    planar = res * np.hypot(dirs[:, 0], dirs[:, 1]).astype(np.float64)
    bk.edge_costs(node_z, traversable, terrain_ok, ny, nx, n_layers, dirs_c, planar, energy_model, phi, bool(static),
                  params.g1, params.g2, params.energy_weight, e_ref, cost, deg_count)
    del terrain_ok
    traversable &= deg_count > 0  # a node no edge leaves cannot be used

    start = _node_for(terrain, profile, layers, start_xy, "start_xy")
    goal = _node_for(terrain, profile, layers, goal_xy, "goal_xy")
    return Problem(
        terrain=terrain, profile=profile, params=params, kind="air" if profile.is_air else "ground",
        n_layers=n_layers, layers_agl_m=layers, start=start, goal=goal,
        start_xy=(float(start_xy[0]), float(start_xy[1])), goal_xy=(float(goal_xy[0]), float(goal_xy[1])),
        start_time_s=float(start_time_s), cost=cost, offsets=(dirs[:, 0] * nx + dirs[:, 1]) * n_layers + dirs[:, 2],
        planar_m=planar, energy_model=energy_model, opp=_opposites(dirs), dirs=dirs, deg_count=deg_count,
        node_z_m=node_z, clearance_m=clearance, traversable=traversable, static_obstacles=static,
        moving_obstacles=moving, moving=_moving_array(moving), separation_m=sep, speed_m_s=speed,
        e_ref_j_m=e_ref)


def describe_unusable(problem: Problem, which: str) -> str:
    """Why the start or goal (``which``) cannot be used, with the measured slopes of its edges
    (rover) or clearance (copter) and the nearest usable cell; for error messages."""
    node = problem.start if which == "start" else problem.goal
    cell = problem.cells_of(np.array([node]))[0]
    r, c = int(cell[0]), int(cell[1])
    t = problem.terrain
    parts = []
    clear = float(problem.clearance_of(np.array([node]))[0])
    if not clear >= problem.separation_m:
        parts.append(f"within {problem.separation_m:g} m of an obstacle ({clear:.1f} m)")
    elif problem.kind == "ground":
        surf = surface_of(t)
        p = t.cell_center_xy(r, c)
        legs = []
        for dr, dc, _ in GROUND_DIRS.tolist():
            if t.contains_cell(r + dr, c + dc):
                legs.append(ground_leg(surf, p, t.cell_center_xy(r + dr, c + dc)))
        v = problem.profile.vehicle
        if legs:
            best = min(legs, key=lambda g: max(g.grade_max_deg, g.cross_max_deg))
            parts.append(f"no edge leaves it within the limits: the least steep meets a grade of "
                         f"{best.grade_max_deg:.1f} deg (band {v.min_slope_deg:g}-{v.max_slope_deg:g}) and a cross slope "
                         f"of {best.cross_max_deg:.1f} deg (limit {v.max_cross_slope_deg:g})"
                         + ("; its edges cross filled DEM voids (void_policy unknown)"
                            if all(g.void for g in legs) and v.void_policy == "unknown" else ""))
    else:
        parts.append("no edge leaves it keeping the minimum clearance above the source terrain")
    ok_cells = np.flatnonzero(problem.traversable.reshape(-1, problem.n_layers).any(axis=1))
    if ok_cells.size:
        rr, cc = np.divmod(ok_cells, t.shape[1])
        k = int(np.argmin((rr - r) ** 2 + (cc - c) ** 2))
        x, y = t.cell_center_xy(int(rr[k]), int(cc[k]))
        lat, lon, _ = t.frame.to_geodetic(x, y)
        dist = math.hypot(float(x) - t.cell_center_xy(r, c)[0], float(y) - t.cell_center_xy(r, c)[1])
        parts.append(f"nearest usable cell ({int(rr[k])}, {int(cc[k])}) at {float(lat):.6f},{float(lon):.6f}, "
                     f"{dist:.0f} m away")
    else:
        parts.append("no usable cell in the area read")
    return f"{which} cell ({r}, {c}): " + "; ".join(parts)
