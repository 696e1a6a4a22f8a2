"""What a planner returns: status vocabulary (after OMPL's PlannerStatus) and the path metrics."""

from __future__ import annotations

import enum
import math
import mmap
from dataclasses import dataclass

import numpy as np

from gdgaco_mav.plan import _graph_kernels as gk


class PlanStatus(enum.Enum):
    """``EXACT``: a full path to the goal, optimal on the graph (A*, or GDGACO reaching the
    exact lower bound); ``APPROXIMATE``: a full path to the goal, not proven optimal (GDGACO's
    best ant, or A* around moving obstacles); ``NO_PATH``: none (``reason`` says why, no cells);
    ``INVALID_INPUT``: the request itself is unusable (e.g. start = goal)."""

    EXACT = "exact"
    APPROXIMATE = "approximate"
    NO_PATH = "no_path"
    INVALID_INPUT = "invalid_input"


#: arrays from this size on get a mapping of their own in :func:`lazy_zeros` (below it the
#: mapping's page faults cost more than the memory saved: 0.8 ms in a 8 ms plan on a 240x240 grid;
#: numpy advises blocks from 4 MiB into huge pages)
LAZY_MIN_BYTES = 4 << 20


def lazy_zeros(shape: tuple[int, ...], dtype) -> np.ndarray:
    """A zero-filled array; from :data:`LAZY_MIN_BYTES` on, on an anonymous private memory
    mapping of its own, where a page becomes resident only when written, 4 KB at a time.
    (``np.zeros`` of a large array may come from a reused heap block, memset whole, and numpy
    advises large blocks into 2 MB transparent huge pages, which a single write fills whole: a
    colony's scattered writes would make all of it resident.)"""
    count = int(np.prod(shape, dtype=np.int64))
    nbytes = count * np.dtype(dtype).itemsize
    if nbytes < LAZY_MIN_BYTES:
        return np.zeros(shape, dtype=dtype)
    private = getattr(mmap, "MAP_PRIVATE", None)  # a shared mapping would allocate a page on every read
    buf = mmap.mmap(-1, max(nbytes, 1)) if private is None else mmap.mmap(-1, max(nbytes, 1), flags=private)
    return np.frombuffer(buf, dtype=dtype, count=count).reshape(shape)


@dataclass(frozen=True, slots=True, eq=False)
class Pheromone:
    """GDGACO's pheromone at the end of a run, per edge slot (n, D): ``values[i]`` for the nodes
    the colony wrote (every value >= tau_min > 0), a row of zeros for all others, which hold
    ``rest``. The unwritten rows are never resident (``values`` is a :func:`lazy_zeros` array)."""

    values: np.ndarray  #: (n, D) float32
    rest: float  #: pheromone of every unwritten edge (a float32 value)

    @property
    def shape(self) -> tuple[int, ...]:
        return self.values.shape

    def written(self) -> np.ndarray:
        """Ids of the nodes with a row of their own."""
        return np.flatnonzero(self.values[:, 0])

    def dense(self) -> np.ndarray:
        """(n, D) float32 value of every edge slot (a full copy: for tests and figures)."""
        out = np.full(self.values.shape, self.rest, dtype=np.float32)
        rows = self.written()
        out[rows] = self.values[rows]
        return out


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class PlanResult:
    status: PlanStatus
    reason: str  #: "" or start_not_traversable, goal_not_traversable, goal_unreachable, budget_out, start_equals_goal
    planner: str
    seed: int
    cells: np.ndarray  #: (n, 2) int [row, col] on the ground; (n, 3) [row, col, layer] in the air
    xyz_m: np.ndarray  #: (n, 3) local x, y, z (AMSL)
    times_s: np.ndarray  #: (n,) arrival time at each node
    length_m: float
    energy_j: float
    turns: int
    min_clearance_m: float
    plan_time_s: float
    iterations: int
    history: tuple[tuple[float, float], ...]  #: (best cost, elapsed s) per iteration
    pheromone: Pheromone | None = None  #: GDGACO / MACO: the colony's pheromone, for warm starts

    @property
    def ok(self) -> bool:
        """True when the result holds a full path from the start to the goal."""
        return self.status in (PlanStatus.EXACT, PlanStatus.APPROXIMATE) and len(self.cells) >= 2


def count_turns(cells: np.ndarray) -> int:
    """Number of direction changes between consecutive steps of a cell path."""
    cells = np.asarray(cells, dtype=np.int64)
    if len(cells) < 3:
        return 0
    steps = np.diff(cells, axis=0)
    return int(np.any(steps[1:] != steps[:-1], axis=1).sum())


def path_cost(problem, nodes: np.ndarray) -> float:
    """Objective (sum of edge costs) of a node path on ``problem``; +inf if not a valid path."""
    nodes = np.asarray(nodes, dtype=np.int64)
    if len(nodes) < 2:
        return 0.0 if len(nodes) == 1 else math.inf
    dirs = gk.path_edges(problem.cost, problem.dirs, problem.terrain.shape[1], problem.n_layers, nodes)
    if (dirs < 0).any():
        return math.inf
    return float(problem.cost[nodes[:-1], dirs].astype(np.float64).sum())


def empty_result(*, status: PlanStatus, reason: str, planner: str, seed: int, problem, plan_time_s: float,
                 iterations: int = 0, history=(), pheromone=None) -> PlanResult:
    width = 2 if problem.kind == "ground" else 3
    return PlanResult(status=status, reason=reason, planner=planner, seed=seed,
                      cells=np.zeros((0, width), dtype=np.int64), xyz_m=np.zeros((0, 3)),
                      times_s=np.zeros(0), length_m=math.nan, energy_j=math.nan, turns=0,
                      min_clearance_m=math.inf, plan_time_s=plan_time_s, iterations=iterations,
                      history=tuple(history), pheromone=pheromone)


def path_result(problem, nodes: np.ndarray, *, status: PlanStatus, planner: str, seed: int, plan_time_s: float,
                iterations: int, history=(), pheromone=None, reason: str = "") -> PlanResult:
    """A :class:`PlanResult` for a node path, with every metric computed from the problem."""
    nodes = np.asarray(nodes, dtype=np.int64)
    dirs = gk.path_edges(problem.cost, problem.dirs, problem.terrain.shape[1], problem.n_layers, nodes)
    if (dirs < 0).any():
        raise AssertionError("planner produced a path with a step that is not an edge")  # a bug
    seg_len = problem.edge_lengths(nodes[:-1], dirs)
    seg_e = problem.edge_energies(nodes[:-1], dirs)
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    times = problem.start_time_s + cum / problem.speed_m_s
    xyz = problem.xyz_of(nodes)
    clear = problem.clearance_of(nodes)
    min_clear = float(clear.min()) if len(clear) else math.inf
    for ob in problem.moving_obstacles:
        d = np.asarray(ob.signed_distance_at(times, xyz[:, 0], xyz[:, 1], xyz[:, 2]), dtype=float)
        min_clear = min(min_clear, float(d.min()))
    cells = problem.cells_of(nodes)
    return PlanResult(status=status, reason=reason, planner=planner, seed=seed, cells=cells, xyz_m=xyz,
                      times_s=times, length_m=float(cum[-1]), energy_j=float(seg_e.sum()),
                      turns=count_turns(cells), min_clearance_m=min_clear, plan_time_s=plan_time_s,
                      iterations=iterations, history=tuple(history), pheromone=pheromone)
