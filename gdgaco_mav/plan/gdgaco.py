"""GDGACO (Algorithm 2 of the paper): the colony loop around the kernels of ``_aco_kernels``.

Two modes share the machinery (eq. 22 transition probability with n_j, eq. 25 deposit,
evaporation ρ, eq. 18–21 gain applied by eq. 20 on every ant's trail):

* ``paper``: η = 1/d_ij (eq. 23), progress by the straight-line distances of eq. 11, deposit as
  eq. 25 (normalised), pheromone bounded below only (the gain may subtract more than there is).
* ``default``: progress and η (``heuristic = "cost_to_go"``; ``"distance"`` keeps eq. 23's
  η = 1/d_ij) from the exact cost-to-go field of the problem (one reverse
  Dijkstra from the goal, cached on the problem and shared by in-flight re-plans), deposit scaled
  by the ant's quality, the best-so-far ant deposits too (elitist), pheromone in
  [tau_min, tau_max].

Termination: iteration budget, ``stall_iterations`` without improvement, the best path reaching
the cost-to-go lower bound ("the shortest path is obtained"), or the injected
:class:`~gdgaco_mav.plan.termination.Termination` (cancelled, or its time budget on its own
clock): the colony reads no clock itself to decide (``plan_time_s`` is only measured).
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np

from gdgaco_mav.config import PlannerParams
from gdgaco_mav.plan import _aco_kernels as ak
from gdgaco_mav.plan import _graph_kernels as gk
from gdgaco_mav.plan.problem import Problem
from gdgaco_mav.plan.result import Pheromone, PlanResult, PlanStatus, empty_result, lazy_zeros, path_result
from gdgaco_mav.plan.termination import Termination

log = logging.getLogger(__name__)

#: an ant gives up after this many steps per grid side (rows + cols), at least ``_MIN_STEPS``
_STEPS_PER_SIDE = 4
_MIN_STEPS = 256


def _initial_pheromone(problem: Problem, params: PlannerParams, warm, tau_min: float,
                       tau_max: float) -> tuple[np.ndarray, float]:
    """``(tau, tau_init)``: a :func:`lazy_zeros` table (a row of zeros holds ``tau_init``, see
    ``_aco_kernels``) with the warm start's written rows, clipped to [tau_min, tau_max]."""
    shape = problem.cost.shape
    tau = lazy_zeros(shape, np.float32)
    ph = warm.pheromone if warm is not None else None
    if ph is not None:
        if ph.shape == shape:
            rows = ph.written()
            tau[rows] = np.clip(ph.values[rows], tau_min, tau_max)
            return tau, float(np.clip(np.float32(ph.rest), tau_min, tau_max))
        log.warning("warm start ignored: pheromone shape %s does not match the graph %s", ph.shape, shape)
    return tau, float(np.float32(params.tau0))


def plan_gdgaco(problem: Problem, *, params: PlannerParams, seed: int, warm_start: PlanResult | None,
                time_budget_s: float | None = None, t_start: float,
                termination: Termination | None = None) -> PlanResult:
    if termination is None:  # legacy callers: a wall-clock budget, decided by the condition object
        termination = Termination(budget_s=time_budget_s, clock=time.perf_counter) if time_budget_s else Termination()
    rng = np.random.default_rng(seed)
    h = problem.cost_to_go()
    lower_bound = float(h[problem.start])
    if not math.isfinite(lower_bound):
        return empty_result(status=PlanStatus.NO_PATH, reason="goal_unreachable", planner="gdgaco", seed=seed,
                            problem=problem, plan_time_s=time.perf_counter() - t_start)
    paper = params.mode == "paper"
    mode = ak.MODE_PAPER if paper else ak.MODE_DEFAULT
    eta_mode = ak.MODE_PAPER if paper or params.heuristic == "distance" else ak.MODE_DEFAULT
    tau_min = params.tau_min
    tau_max = math.inf if paper else params.tau_max
    elite_weight = 0.0 if paper else params.elite_weight
    t = problem.terrain
    ny, nx = t.shape
    n, _deg = problem.cost.shape
    max_nodes = max(_MIN_STEPS, _STEPS_PER_SIDE * (ny + nx) * problem.n_layers)
    if not paper:
        greedy = gk.greedy_descent(problem.cost, problem.offsets, h, problem.start, problem.goal, n)
        max_nodes = max(max_nodes, 3 * len(greedy))
    max_nodes = min(max_nodes, n)

    tau, tau_init = _initial_pheromone(problem, params, warm_start, tau_min, min(tau_max, 3.4e38))
    # per-node scratch: zeros, resident only where the ants go
    last = lazy_zeros((n,), np.int32)
    decay = (1.0 - params.rho) ** np.arange(params.iterations + 2, dtype=np.float64)
    stamp = lazy_zeros((n,), np.int32)
    ants = params.ants
    trails = np.zeros((ants, max_nodes), dtype=np.int32)
    trail_dirs = np.zeros((ants, max_nodes), dtype=np.int32)
    trail_len = np.zeros(ants, dtype=np.int64)
    visits = lazy_zeros((n,), np.int32)
    reached = np.zeros(ants, dtype=np.bool_)
    ant_cost = np.zeros(ants)
    ant_len = np.zeros(ants)
    rng_state = np.array([rng.integers(1, 2 ** 63 - 1)], dtype=np.uint64)
    goal_xyz = problem.xyz_of(np.array([problem.goal]))[0].astype(np.float64)
    d_ref = float(t.resolution_m)
    e_ref = problem.e_ref_j_m * d_ref
    obs_weight = params.g1 / params.g2 if params.g2 > 0 else 1.0

    local_search = params.local_search and not paper and problem.moving.shape[0] > 0
    repair_stamp = lazy_zeros((n if local_search else 1,), np.int32)
    repair_id = 0
    repair_out = np.zeros(max_nodes, dtype=np.int64)

    best_cost = math.inf
    best_trail = np.zeros(0, dtype=np.int32)
    best_dirs = np.zeros(0, dtype=np.int32)
    history: list[tuple[float, float]] = []
    stall = 0
    it = 0
    stop = "iterations"
    for it in range(1, params.iterations + 1):
        gk_args = (problem.cost, problem.offsets, problem.planar_m, problem.deg_count, h, tau, tau_init, last, it,
                   decay, tau_min, problem.start, problem.goal, eta_mode, params.alpha, params.beta, nx,
                   problem.n_layers, t.x_min_m, t.y_max_m, t.resolution_m, problem.node_z_m,
                   problem.moving, problem.separation_m, problem.speed_m_s, problem.start_time_s,
                   rng_state, stamp, 1 + (it - 1) * ants, trails, trail_dirs, trail_len, reached,
                   ant_cost, ant_len)
        ak.construct_ants(*gk_args)
        improved = False
        if reached.any():
            costs = np.where(reached, ant_cost, np.inf)
            k = int(np.argmin(costs))
            m = int(trail_len[k])
            cand_cost, cand = float(costs[k]), trails[k, :m]
            if local_search:
                got, got_cost = ak.tail_repair(
                    problem.cost, problem.offsets, problem.dirs, problem.planar_m, h, trails[k], m, problem.goal,
                    problem.moving, problem.separation_m, problem.speed_m_s, problem.start_time_s, nx, problem.n_layers,
                    t.x_min_m, t.y_max_m, t.resolution_m, problem.node_z_m, repair_stamp, repair_id, repair_out)
                repair_id += m
                if got > 0 and got_cost < cand_cost:
                    cand_cost, cand = float(got_cost), repair_out[:got]
            if cand_cost < best_cost - 1e-12 * max(1.0, abs(best_cost) if math.isfinite(best_cost) else 1.0):
                best_cost = cand_cost
                best_trail = cand.astype(np.int32)
                best_dirs = gk.path_edges(problem.cost, problem.dirs, nx, problem.n_layers,
                                          cand.astype(np.int64)).astype(np.int32)
                improved = True
        ak.update_pheromone(problem.cost, problem.offsets, problem.planar_m, problem.energy_model, h,
                            problem.clearance_m, tau, tau_init, last, it, decay, tau_min, tau_max, params.rho,
                            params.gain_lambda, params.gain, mode, trails, trail_dirs, trail_len, reached, ant_cost,
                            lower_bound, d_ref, e_ref,
                            problem.separation_m, obs_weight, nx, problem.n_layers, t.x_min_m, t.y_max_m,
                            t.resolution_m, problem.node_z_m, goal_xyz, problem.goal,
                            best_trail, best_dirs, len(best_trail), elite_weight, visits)
        elapsed = time.perf_counter() - t_start
        history.append((best_cost, elapsed))
        stall = 0 if improved else stall + 1
        if best_cost <= lower_bound * (1.0 + 1e-9) + 1e-12:
            stop = "optimum"
            break
        if math.isfinite(best_cost) and stall >= params.stall_iterations:
            stop = "stall"
            break
        why = termination.reason(it)
        if why:
            stop = why
            break
    rest = ak.settle(tau, tau_init, last, it, decay, tau_min, min(tau_max, 3.4e38))  # in place: tau is done
    pheromone = Pheromone(tau, float(rest))
    elapsed = time.perf_counter() - t_start
    log.debug("gdgaco: %d iterations, stop=%s, best=%.3f, bound=%.3f", it, stop, best_cost, lower_bound)
    if not math.isfinite(best_cost):
        return empty_result(status=PlanStatus.NO_PATH, reason="budget_out", planner="gdgaco", seed=seed,
                            problem=problem, plan_time_s=elapsed, iterations=it, history=history,
                            pheromone=pheromone)
    status = PlanStatus.EXACT if stop == "optimum" else PlanStatus.APPROXIMATE
    return path_result(problem, best_trail.astype(np.int64), status=status, planner="gdgaco", seed=seed,
                       plan_time_s=elapsed, iterations=it, history=history, pheromone=pheromone)
