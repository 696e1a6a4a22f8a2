"""Population baselines of the paper's §4.4: MGA, FA and GWO on a control-point encoding.

A candidate route is ``K`` control points (row, col), continuous inside the grid. It is decoded
to a cell path by joining start → control points → goal with 8-connected Bresenham lines, so
every step is one of the graph's directions, and scored on the *same* edge costs as GDGACO and
A* (:mod:`gdgaco_mav.plan.problem`), plus a penalty for every infeasible step (into a cell that
is not traversable, or closer than the separation to a moving obstacle at the arrival time,
checked by the same exact edge check the ant colony uses). The best candidate, with its loops
cut, is returned as a path when it has no infeasible step; otherwise ``NO_PATH``
(``reason = "no_feasible_route"``).

The optimiser cores are small and written here (numpy, one ``Generator`` per run), rather than
taken from niapy: the budget (population = ``params.ants``, generations = ``params.iterations``,
``stall_iterations``, ``time_budget_s``), the convergence history per generation and the seeding
must be exactly those of the colony for the comparison to be paired, which niapy's task/stopping
machinery does not give without wrapping every algorithm. They stop on the same injected
:class:`~gdgaco_mav.plan.termination.Termination` as the colony. Each core is the textbook form:

* **MGA** (after Elhoseny et al. 2018's modified GA: elitism, tournament selection, blend
  crossover, Gaussian mutation whose step shrinks over the generations);
* **FA** (Yang's firefly algorithm: attractiveness ``β0·exp(−γ r²)``, randomisation α decaying
  by 0.97 per generation; each firefly moves towards every brighter one);
* **GWO** (Mirjalili's grey wolf optimiser: α, β, δ leaders, ``a`` from 2 to 0).

Ground problems only (the encoding is planar); an air problem is ``INVALID_INPUT``.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from gdgaco_mav.config import PlannerParams
from gdgaco_mav.plan._graph_kernels import edge_length, moving_edge_distance, node_xy
from gdgaco_mav.plan.problem import Problem
from gdgaco_mav.plan.result import PlanResult, PlanStatus, empty_result, path_result
from gdgaco_mav.plan.termination import Termination

#: control points per candidate route
CONTROL_POINTS = 4
#: penalty per infeasible step, in multiples of the grid resolution (metres of objective)
PENALTY_CELLS = 20.0
METAHEURISTICS = ("mga", "fa", "gwo")


@njit(cache=True)
def _ground_dir(dr, dc):
    k = (dr + 1) * 3 + (dc + 1)
    return k if k < 4 else k - 1


@njit(cache=True)
def decode(x, start_r, start_c, goal_r, goal_c, ny, nx, out):
    """Cells (row, col) of the route start → control points ``x = [r0, c0, r1, c1, ...]`` →
    goal, Bresenham-joined (8-connected); written to ``out`` ((m, 2) int64), returns m."""
    k = x.shape[0] // 2
    m = 0
    pr, pc = start_r, start_c
    out[0, 0] = pr
    out[0, 1] = pc
    m = 1
    for w in range(k + 1):
        if w < k:
            qr = min(ny - 1, max(0, int(round(x[2 * w]))))
            qc = min(nx - 1, max(0, int(round(x[2 * w + 1]))))
        else:
            qr, qc = goal_r, goal_c
        dr = abs(qr - pr)
        dc = abs(qc - pc)
        sr = 1 if qr > pr else -1
        sc = 1 if qc > pc else -1
        err = dc - dr
        r, c = pr, pc
        while r != qr or c != qc:
            e2 = 2 * err
            if e2 > -dr:
                err -= dr
                c += sc
            if e2 < dc:
                err += dc
                r += sr
            if m >= out.shape[0]:
                return m
            out[m, 0] = r
            out[m, 1] = c
            m += 1
        pr, pc = qr, qc
    return m


@njit(cache=True)
def score_cells(cells, m, cost, planar, node_z, nx, x_min, y_max, res, mov, sep_m, speed_m_s, t0_s, penalty):
    """Objective of a decoded route: edge costs, plus ``penalty`` per infeasible step.

    Returns (objective, infeasible steps). A step is infeasible when it has no edge (the target
    cell is not traversable) or comes within ``sep_m`` of a moving obstacle (exact edge check,
    the vehicle at cruise speed from ``t0_s``)."""
    total = 0.0
    bad = 0
    l_acc = 0.0
    has_mov = mov.shape[0] > 0
    for s in range(m - 1):
        i = cells[s, 0] * nx + cells[s, 1]
        j = cells[s + 1, 0] * nx + cells[s + 1, 1]
        dr = cells[s + 1, 0] - cells[s, 0]
        dc = cells[s + 1, 1] - cells[s, 1]
        if max(abs(dr), abs(dc)) != 1:  # not a neighbour (decode never makes one)
            total += penalty
            bad += 1
            l_acc += res * math.hypot(dr, dc)
            continue
        d = _ground_dir(dr, dc)
        if not cost[i, d] < math.inf:  # no edge i -> j
            total += penalty
            bad += 1
            l_acc += planar[d]
            continue
        el = edge_length(planar, node_z, i, j, d)
        total += cost[i, d]
        if has_mov:
            ix, iy = node_xy(i, nx, 1, x_min, y_max, res)
            jx, jy = node_xy(j, nx, 1, x_min, y_max, res)
            if moving_edge_distance(mov, t0_s + l_acc / speed_m_s, ix, iy, node_z[i],
                                    t0_s + (l_acc + el) / speed_m_s, jx, jy, node_z[j]) < sep_m:
                total += penalty
                bad += 1
        l_acc += el
    return total, bad


@njit(cache=True)
def score_population(pop, start_r, start_c, goal_r, goal_c, ny, nx, cost, planar, node_z, x_min, y_max,
                     res, mov, sep_m, speed_m_s, t0_s, penalty, work, costs, bads):
    for p in range(pop.shape[0]):
        m = decode(pop[p], start_r, start_c, goal_r, goal_c, ny, nx, work)
        c, b = score_cells(work, m, cost, planar, node_z, nx, x_min, y_max, res, mov, sep_m, speed_m_s,
                           t0_s, penalty)
        costs[p] = c
        bads[p] = b


def remove_loops(nodes: np.ndarray) -> np.ndarray:
    """The node path with every cycle cut (each node kept once, at its last visit's exit)."""
    out: list[int] = []
    where: dict[int, int] = {}
    for v in nodes.tolist():
        if v in where:
            k = where[v]
            for u in out[k + 1:]:
                del where[u]
            del out[k + 1:]
        else:
            where[v] = len(out)
            out.append(v)
    return np.asarray(out, dtype=np.int64)


class _Objective:
    """Vectorised objective of a population for one problem (scratch arrays kept)."""

    def __init__(self, problem: Problem) -> None:
        t = problem.terrain
        self.p = problem
        self.ny, self.nx = t.shape
        sr, sc = problem.start_cell[:2]
        gr, gc = problem.goal_cell[:2]
        self.ends = (sr, sc, gr, gc)
        self.res = float(t.resolution_m)
        self.penalty = PENALTY_CELLS * self.res
        self.work = np.zeros(((CONTROL_POINTS + 1) * (self.ny + self.nx) * 2 + 2, 2), dtype=np.int64)
        self.evaluations = 0

    def __call__(self, pop: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p, t = self.p, self.p.terrain
        costs = np.empty(len(pop))
        bads = np.empty(len(pop), dtype=np.int64)
        score_population(np.ascontiguousarray(pop, dtype=np.float64), *self.ends, self.ny, self.nx, p.cost,
                         p.planar_m, p.node_z_m, t.x_min_m, t.y_max_m, self.res, p.moving, p.separation_m,
                         p.speed_m_s, p.start_time_s, self.penalty, self.work, costs, bads)
        self.evaluations += len(pop)
        return costs, bads

    def nodes(self, x: np.ndarray) -> tuple[np.ndarray, int]:
        p, t = self.p, self.p.terrain
        m = decode(np.asarray(x, dtype=np.float64), *self.ends, self.ny, self.nx, self.work)
        cells = self.work[:m]
        _c, bad = score_cells(cells, m, p.cost, p.planar_m, p.node_z_m, self.nx, t.x_min_m, t.y_max_m,
                              self.res, p.moving, p.separation_m, p.speed_m_s, p.start_time_s, self.penalty)
        return cells[:, 0] * self.nx + cells[:, 1], int(bad)


# --- optimiser cores (minimisation in the box [lo, hi]) -----------------------------------
class _GA:
    """Modified GA: elitism (2), binary tournaments, BLX-0.5 crossover (p = 0.9), Gaussian mutation
    (per gene p = 1/dim) with σ shrinking linearly from 10 % to 1 % of the range."""

    def __init__(self, rng, lo, hi, n):
        self.rng, self.lo, self.hi, self.n = rng, lo, hi, n

    def init(self, f):
        self.x = self.rng.uniform(self.lo, self.hi, size=(self.n, len(self.lo)))
        self.f = f(self.x)

    def step(self, f, frac):
        rng, n, dim = self.rng, self.n, len(self.lo)
        order = np.argsort(self.f, kind="stable")
        elite = self.x[order[:2]]
        a = rng.integers(0, n, size=(n, 2))
        b = rng.integers(0, n, size=(n, 2))
        pa = np.where(self.f[a[:, 0]] <= self.f[a[:, 1]], a[:, 0], a[:, 1])
        pb = np.where(self.f[b[:, 0]] <= self.f[b[:, 1]], b[:, 0], b[:, 1])
        x1, x2 = self.x[pa], self.x[pb]
        lo_, hi_ = np.minimum(x1, x2), np.maximum(x1, x2)
        span = hi_ - lo_
        child = rng.uniform(lo_ - 0.5 * span, hi_ + 0.5 * span)
        cross = rng.random(n) < 0.9
        child = np.where(cross[:, None], child, x1)
        sigma = (0.1 - 0.09 * frac) * (self.hi - self.lo)
        mut = rng.random((n, dim)) < 1.0 / dim
        child = child + mut * rng.normal(0.0, 1.0, (n, dim)) * sigma
        child[:2] = elite
        self.x = np.clip(child, self.lo, self.hi)
        self.f = f(self.x)


class _FA:
    """Firefly algorithm (Yang 2008): β0 = 1, γ = 1 / range², α = 0.2·range·0.97^t; firefly i moves
    towards every brighter j (in order), evaluated once per generation."""

    def __init__(self, rng, lo, hi, n):
        self.rng, self.lo, self.hi, self.n = rng, lo, hi, n
        self.scale = hi - lo
        self.gamma = 1.0 / float(np.mean(self.scale)) ** 2
        self.alpha = 0.2

    def init(self, f):
        self.x = self.rng.uniform(self.lo, self.hi, size=(self.n, len(self.lo)))
        self.f = f(self.x)

    def step(self, f, frac):
        rng, dim = self.rng, len(self.lo)
        x_old, f_old = self.x, self.f
        new = x_old.copy()
        for i in range(self.n):
            for j in np.flatnonzero(f_old < f_old[i]).tolist():
                r2 = float(np.sum((new[i] - x_old[j]) ** 2))
                beta = math.exp(-self.gamma * r2)
                new[i] += beta * (x_old[j] - new[i]) + self.alpha * self.scale * (rng.random(dim) - 0.5)
        best = int(np.argmin(f_old))
        new[best] += self.alpha * self.scale * (rng.random(dim) - 0.5) * 0.1  # the brightest walks randomly
        new = np.clip(new, self.lo, self.hi)
        fn = f(new)
        keep = fn <= f_old  # a firefly keeps its position when the move made it dimmer
        self.x = np.where(keep[:, None], new, x_old)
        self.f = np.where(keep, fn, f_old)
        self.alpha *= 0.97


class _GWO:
    """Grey wolf optimiser (Mirjalili et al. 2014)."""

    def __init__(self, rng, lo, hi, n):
        self.rng, self.lo, self.hi, self.n = rng, lo, hi, n

    def init(self, f):
        self.x = self.rng.uniform(self.lo, self.hi, size=(self.n, len(self.lo)))
        self.f = f(self.x)
        order = np.argsort(self.f, kind="stable")[:3]
        self.lead = self.x[order].copy()
        self.lead_f = self.f[order].copy()

    def step(self, f, frac):
        rng, n, dim = self.rng, self.n, len(self.lo)
        a = 2.0 * (1.0 - frac)
        parts = []
        for k in range(3):
            r1, r2 = rng.random((n, dim)), rng.random((n, dim))
            big_a, c = 2.0 * a * r1 - a, 2.0 * r2
            d = np.abs(c * self.lead[k] - self.x)
            parts.append(self.lead[k] - big_a * d)
        self.x = np.clip((parts[0] + parts[1] + parts[2]) / 3.0, self.lo, self.hi)
        self.f = f(self.x)
        allx = np.vstack([self.lead, self.x])
        allf = np.concatenate([self.lead_f, self.f])
        order = np.argsort(allf, kind="stable")[:3]
        self.lead, self.lead_f = allx[order].copy(), allf[order].copy()


_CORES = {"mga": _GA, "fa": _FA, "gwo": _GWO}


def plan_metaheuristic(problem: Problem, *, algorithm: str, params: PlannerParams, seed: int,
                       t_start: float, termination: Termination | None = None) -> PlanResult:
    """Run one population baseline (``"mga"``, ``"fa"``, ``"gwo"``) on ``problem``.

    Population ``params.ants``, at most ``params.iterations`` generations, stop after
    ``params.stall_iterations`` without improvement or when ``termination`` says so (a wall-clock
    budget for an interactive plan, none in the simulation). ``history`` holds the best penalised
    objective after each generation.
    """
    termination = termination if termination is not None else Termination()
    if problem.kind != "ground":
        return empty_result(status=PlanStatus.INVALID_INPUT, reason="ground_only", planner=algorithm, seed=seed,
                            problem=problem, plan_time_s=time.perf_counter() - t_start)
    h = problem.cost_to_go()
    if not math.isfinite(float(h[problem.start])):
        return empty_result(status=PlanStatus.NO_PATH, reason="goal_unreachable", planner=algorithm, seed=seed,
                            problem=problem, plan_time_s=time.perf_counter() - t_start)
    rng = np.random.default_rng(seed)
    obj = _Objective(problem)
    lo = np.zeros(2 * CONTROL_POINTS)
    hi = np.tile([obj.ny - 1.0, obj.nx - 1.0], CONTROL_POINTS)
    pop_n = max(4, int(params.ants))

    def f(x):
        c, _b = obj(x)
        return c

    core = _CORES[algorithm](rng, lo, hi, pop_n)
    core.init(f)
    best_x = core.x[int(np.argmin(core.f))].copy()
    best_f = float(np.min(core.f))
    history: list[tuple[float, float]] = []
    stall, it = 0, 0
    for it in range(1, params.iterations + 1):
        core.step(f, (it - 1) / max(1, params.iterations - 1))
        k = int(np.argmin(core.f))
        if core.f[k] < best_f - 1e-9 * max(1.0, abs(best_f)):
            best_f, best_x = float(core.f[k]), core.x[k].copy()
            stall = 0
        else:
            stall += 1
        elapsed = time.perf_counter() - t_start
        history.append((best_f, elapsed))
        if stall >= params.stall_iterations or termination.reason(it):
            break
    nodes, bad = obj.nodes(best_x)
    elapsed = time.perf_counter() - t_start
    if bad:
        return empty_result(status=PlanStatus.NO_PATH, reason="no_feasible_route", planner=algorithm, seed=seed,
                            problem=problem, plan_time_s=elapsed, iterations=it, history=history)
    nodes = nodes.astype(np.int64)
    cut = remove_loops(nodes)
    if len(cut) < len(nodes):
        m = len(cut)
        cells = np.stack([cut // obj.nx, cut % obj.nx], axis=1)
        _c, bad_cut = score_cells(cells, m, problem.cost, problem.planar_m, problem.node_z_m, obj.nx,
                                  problem.terrain.x_min_m, problem.terrain.y_max_m, obj.res, problem.moving,
                                  problem.separation_m, problem.speed_m_s, problem.start_time_s, obj.penalty)
        if bad_cut == 0:
            nodes = cut
    return path_result(problem, nodes, status=PlanStatus.APPROXIMATE, planner=algorithm, seed=seed,
                       plan_time_s=elapsed, iterations=it, history=history)
