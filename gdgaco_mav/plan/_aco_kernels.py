"""Numba kernels of GDGACO: one colony iteration (forward moves, then the pheromone update).

Arrays and scalars only; randomness from a xorshift64* state (``rng_state[0]``, uint64) that the
caller seeds from a ``numpy.random.Generator``. Equation numbers refer to the paper.

Pheromone is evaporated lazily: ``tau[i, :]`` is exact at the end of iteration ``last[i]``; its
value at the end of iteration ``t`` is ``max(tau_min, tau[i, :] * (1 - rho) ** (t - last[i]))``
(identical to evaporating and clamping every edge every iteration, since only the lower bound
can bind while a node is untouched). Only the nodes the ants visit are touched. A row of zeros
is a node never written: it holds ``tau_init`` (every pheromone value is >= tau_min > 0 once
written), so the colony allocates ``tau`` with ``np.zeros`` and only the pages of the nodes the
ants reach ever become resident (on a full SRTM3 tile: a few MB instead of 28).

The graph is ``cost`` and the offsets ``off`` (no neighbour table, see ``_graph_kernels``); edge
energies come from the energy model (``ev``, :func:`~gdgaco_mav.plan._graph_kernels.edge_energy`;
an empty ``ev`` means no energy term, as MACO's pheromone sees it); ``clearance`` may be empty
(no static obstacles).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from gdgaco_mav.plan._graph_kernels import (clearance_at, edge_dir, edge_length, edge_length_energy,
                                            moving_edge_distance, node_xy)

INF = math.inf

MODE_DEFAULT = 0  #: progress and heuristic from the cost-to-go field
MODE_PAPER = 1  #: progress by straight-line (eq. 11) distance, eta = 1/d (eq. 23)


@njit(cache=True, inline="always")
def _rand(state):
    """Uniform double in [0, 1) from a xorshift64* generator (state updated in place)."""
    x = state[0]
    x ^= x >> np.uint64(12)
    x ^= x << np.uint64(25)
    x ^= x >> np.uint64(27)
    state[0] = x
    return float((x * np.uint64(2685821657736338717)) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True, inline="always")
def sigmoid_gain(progress, lam):
    """Eq. 19/21: Gain = 1 / (1 + exp(-lambda * progress))."""
    return 1.0 / (1.0 + math.exp(-lam * progress))


@njit(cache=True)
def progress_values(i, cost, off, h, mode, nx, n_layers, x_min, y_max, res, node_z, goal_xyz,
                    clearance, sep_m, obs_weight, out):
    """Eq. 18 progress of every neighbour j of i (``out[d]``, +inf where no edge).

    default: ``(c_ij + h_j) / h_i`` (cost-to-go; 1 on optimal edges);
    paper:   ``(delta_jDest + p_obs_j) / d_iDest`` with delta and d the eq. 11 distances and
             ``p_obs_j = obs_weight * res * min(1, sep / clearance_j)`` the obstacle term.
    """
    deg = cost.shape[1]
    if mode == MODE_DEFAULT:
        hi = h[i]
        for d in range(deg):
            c = cost[i, d]
            if not c < INF or hi <= 0.0:
                out[d] = INF
                continue
            j = i + off[d]
            if not h[j] < INF:
                out[d] = INF
            else:
                out[d] = (c + h[j]) / hi
    else:
        ix, iy = node_xy(i, nx, n_layers, x_min, y_max, res)
        di = math.sqrt((ix - goal_xyz[0]) ** 2 + (iy - goal_xyz[1]) ** 2 + (node_z[i] - goal_xyz[2]) ** 2)
        if di <= 0.0:
            di = 1e-9
        for d in range(deg):
            if not cost[i, d] < INF:
                out[d] = INF
                continue
            j = i + off[d]
            jx, jy = node_xy(j, nx, n_layers, x_min, y_max, res)
            dj = math.sqrt((jx - goal_xyz[0]) ** 2 + (jy - goal_xyz[1]) ** 2 + (node_z[j] - goal_xyz[2]) ** 2)
            cl = clearance_at(clearance, j)
            pen = 0.0
            if cl < INF:
                pen = obs_weight * res * min(1.0, sep_m / max(cl, 1e-9))
            out[d] = (dj + pen) / di


@njit(cache=True)
def construct_ants(cost, off, planar, deg_count, h, tau, tau_init, last, it, decay, tau_min,
                   start, goal, mode, alpha, beta, nx, n_layers, x_min, y_max, res, node_z,
                   mov, sep_m, speed_m_s, t0_s, rng_state, stamp, stamp0,
                   trails, trail_dirs, trail_len, reached, ant_cost, ant_len):
    """Forward moves of every ant (eq. 22 node transition probability).

    Ant k walks from ``start`` choosing among allowed, unvisited neighbours j with probability
    proportional to ``tau_ij^alpha * eta_ij^beta * n_j / (n_j + 1)`` (n_j: allowed onward
    neighbours of j besides i; the goal always counts 1). eta is eq. 23 ``1 / d_ij`` in paper
    mode and ``1 / (c_ij + regret_ij)`` in default mode (regret = c_ij + h_j - h_i >= 0). A
    neighbour is not allowed if a moving obstacle is within ``sep_m`` of it at the ant's arrival
    time. An ant stops at the goal, at a dead end, or after ``trails.shape[1] - 1`` steps.
    Its objective and length are summed; its energy is not (the colony ranks ants by objective,
    and the result prices the best path's energy once).
    """
    n_ants, max_nodes = trails.shape
    deg = cost.shape[1]
    w = np.empty(deg)
    has_mov = mov.shape[0] > 0
    fast = alpha == 1.0 and beta == 2.0
    for k in range(n_ants):
        s = stamp0 + k
        cur = start
        stamp[cur] = s
        trails[k, 0] = cur
        nsteps = 0
        c_acc = 0.0
        l_acc = 0.0
        ok = False
        while nsteps < max_nodes - 1:
            total = 0.0
            fdecay = decay[it - 1 - last[cur]]
            for d in range(deg):
                w[d] = 0.0
                c = cost[cur, d]
                if not c < INF:
                    continue
                j = cur + off[d]
                if stamp[j] == s:
                    continue
                if has_mov:
                    jx, jy = node_xy(j, nx, n_layers, x_min, y_max, res)
                    cx, cy = node_xy(cur, nx, n_layers, x_min, y_max, res)
                    t = t0_s + (l_acc + edge_length(planar, node_z, cur, j, d)) / speed_m_s
                    if moving_edge_distance(mov, t0_s + l_acc / speed_m_s, cx, cy, node_z[cur],
                                            t, jx, jy, node_z[j]) < sep_m:
                        continue
                if j == goal:
                    nfac = 1.0
                else:
                    nj = np.int64(deg_count[j]) - 1
                    nfac = nj / (nj + 1.0)
                    if nfac <= 0.0:
                        continue
                if mode == MODE_DEFAULT:
                    eta = 1.0 / (2.0 * c + h[j] - h[cur] + 1e-12)
                else:
                    eta = 1.0 / edge_length(planar, node_z, cur, j, d)
                ta = tau[cur, d]
                if ta == 0.0:
                    ta = tau_init  # never written
                ta = ta * fdecay  # as of the end of iteration it - 1 (lazy evaporation)
                if ta < tau_min:
                    ta = tau_min
                if fast:
                    v = ta * eta * eta * nfac
                else:
                    v = (ta ** alpha) * (eta ** beta) * nfac
                w[d] = v
                total += v
            if total <= 0.0 or not total < INF:
                break  # dead end
            u = _rand(rng_state) * total
            pick = -1
            acc = 0.0
            for d in range(deg):
                if w[d] > 0.0:
                    pick = d
                    acc += w[d]
                    if u < acc:
                        break
            j = cur + off[pick]
            trail_dirs[k, nsteps] = pick
            c_acc += cost[cur, pick]
            l_acc += edge_length(planar, node_z, cur, j, pick)
            nsteps += 1
            trails[k, nsteps] = j
            stamp[j] = s
            cur = j
            if j == goal:
                ok = True
                break
        trail_len[k] = nsteps + 1
        reached[k] = ok
        ant_cost[k] = c_acc
        ant_len[k] = l_acc


@njit(cache=True, inline="always")
def _touch(tau, tau_init, last, i, it, decay, tau_min, rho):
    """Bring node i's pheromone to the end of iteration ``it - 1`` and evaporate once (eq. 20)."""
    if last[i] < it:
        f = decay[it - 1 - last[i]]
        for d in range(tau.shape[1]):
            v = tau[i, d]
            if v == 0.0:
                v = tau_init  # never written
            v = v * f
            if v < tau_min:
                v = tau_min
            tau[i, d] = v * (1.0 - rho)
        last[i] = it


@njit(cache=True)
def update_pheromone(cost, off, planar, ev, h, clearance, tau, tau_init, last, it, decay, tau_min, tau_max,
                     rho, lam, gain_on, mode, trails, trail_dirs, trail_len, reached, ant_cost,
                     quality_ref, d_ref, e_ref, sep_m, obs_weight, nx, n_layers, x_min, y_max, res,
                     node_z, goal_xyz, goal, elite_trail, elite_dirs, elite_len, elite_weight, visits):
    """Backward moves: evaporation, deposit (eq. 25) and gain (eq. 18-21, applied by eq. 20).

    * Deposit (successful ants only, plus the best-so-far ant with ``elite_weight``): eq. 25's
      three terms made dimensionless and averaged, ``(d_ref/d_ij + e_ref/E_ij + c_i/(c_i+sep))/3``;
      in default mode multiplied by the ant's quality ``quality_ref / cost_k`` (<= 1) and divided
      by the number of ants (the colony deposits at most about one unit per edge, so the gain,
      which is computed from the exact cost-to-go, dominates the stochastic evidence).
    * Gain (every ant's trail, successful or not, when ``gain_on``): at each trail node i the
      neighbours of least progress (eq. 18) get ``+Gain_ij`` and all others ``-Gain_ij`` (eq. 20).
    * Finally every touched edge is clamped to ``[tau_min, tau_max]``.

    ``visits`` is an int32 scratch array of the node count, all zeros (left all zeros).
    """
    n_ants = trails.shape[0]
    deg = cost.shape[1]
    prog = np.empty(deg)
    # evaporation of touched nodes
    for k in range(n_ants):
        for s in range(trail_len[k]):
            _touch(tau, tau_init, last, trails[k, s], it, decay, tau_min, rho)
    for s in range(elite_len):
        _touch(tau, tau_init, last, elite_trail[s], it, decay, tau_min, rho)
    # deposit eq. 25
    for k in range(n_ants + 1):
        if k < n_ants:
            if not reached[k]:
                continue
            m = trail_len[k] - 1
            q = 1.0
            if mode == MODE_DEFAULT and ant_cost[k] > 0.0:
                q = min(1.0, quality_ref / ant_cost[k]) / n_ants
        else:
            m = elite_len - 1
            q = elite_weight / n_ants if mode == MODE_DEFAULT else elite_weight
            if m <= 0 or q <= 0.0:
                continue
        for s in range(m):
            if k < n_ants:
                i = trails[k, s]
                d = trail_dirs[k, s]
            else:
                i = elite_trail[s]
                d = elite_dirs[s]
            j = i + off[d]
            cl = clearance_at(clearance, i)
            obs_term = 1.0 if not cl < INF else cl / (cl + sep_m)
            ln, e = edge_length_energy(ev, planar, node_z, i, j, d)
            e_term = e_ref / e if e > 0.0 else 1.0
            tau[i, d] += q * (d_ref / ln + e_term + obs_term) / 3.0
    # gain eq. 18-21 on every ant's trail: a node passed by c ants gets c times its gain, computed
    # once (the gain of a node does not depend on the ant)
    if gain_on:
        for k in range(n_ants):
            for s in range(trail_len[k]):
                visits[trails[k, s]] += 1
        for k in range(n_ants):
            for s in range(trail_len[k]):
                i = trails[k, s]
                count = visits[i]
                if count == 0:
                    continue
                visits[i] = 0
                if i == goal:
                    continue
                progress_values(i, cost, off, h, mode, nx, n_layers, x_min, y_max, res, node_z,
                                goal_xyz, clearance, sep_m, obs_weight, prog)
                best = INF
                for d in range(deg):
                    if prog[d] < best:
                        best = prog[d]
                if not best < INF:
                    continue
                tol = 1e-12 * (1.0 + abs(best))
                for d in range(deg):
                    if prog[d] < INF:
                        g = count * sigmoid_gain(prog[d], lam)
                        if prog[d] <= best + tol:
                            tau[i, d] += g
                        else:
                            tau[i, d] -= g
    # bounds
    for k in range(n_ants):
        for s in range(trail_len[k]):
            i = trails[k, s]
            for d in range(deg):
                v = tau[i, d]
                if v < tau_min:
                    tau[i, d] = tau_min
                elif v > tau_max:
                    tau[i, d] = tau_max
    for s in range(elite_len):
        i = elite_trail[s]
        for d in range(deg):
            v = tau[i, d]
            if v < tau_min:
                tau[i, d] = tau_min
            elif v > tau_max:
                tau[i, d] = tau_max


@njit(cache=True)
def materialise(tau, last, it, decay, tau_min, out, tau_max=INF):
    """Write the pheromone of every edge as of the end of iteration ``it`` into ``out`` (may be
    ``tau`` itself). ``tau_max`` (an upper bound of every stored value) lets rows that have
    decayed below ``tau_min`` be filled without being read."""
    n, deg = tau.shape
    for i in range(n):
        f = decay[it - last[i]]
        if f * tau_max <= tau_min:
            for d in range(deg):
                out[i, d] = tau_min
        elif f == 1.0:
            for d in range(deg):
                v = tau[i, d]
                out[i, d] = v if v > tau_min else tau_min
        else:
            for d in range(deg):
                v = tau[i, d] * f
                out[i, d] = v if v > tau_min else tau_min
        last[i] = it


@njit(cache=True, inline="always")
def _settled(v, f, tau_min, tau_max):
    """One value of :func:`materialise`."""
    if f * tau_max <= tau_min:
        return tau_min
    if f != 1.0:
        v = v * f
    return v if v > tau_min else tau_min


@njit(cache=True)
def settle(tau, tau_init, last, it, decay, tau_min, tau_max=INF):
    """:func:`materialise` in place for the rows that were written (not the rows of zeros, which
    stay unwritten and unresident); returns the value of every unwritten row as of the end of
    iteration ``it`` (float32, like a written one)."""
    n, deg = tau.shape
    for i in range(n):
        if tau[i, 0] == 0.0:
            continue
        f = decay[it - last[i]]
        for d in range(deg):
            tau[i, d] = _settled(tau[i, d], f, tau_min, tau_max)
        last[i] = it
    return np.float32(_settled(tau_init, decay[it], tau_min, tau_max))


@njit(cache=True)
def tail_repair(cost, off, dirs, planar, h, trail, m, goal, mov, sep_m, speed_m_s, t0_s, nx, n_layers, x_min,
                y_max, res, node_z, stamp, stamp_id, out):
    """Local search on one ant's path (``trail[:m]``, start to goal) around moving obstacles.

    For each k, keep the path up to node k and complete it by a time-aware greedy descent of the
    cost-to-go (at each node the unvisited neighbour j with least ``c_ij + h_j`` that no moving
    obstacle occupies at the arrival time). Writes the cheapest valid result into ``out`` and
    returns ``(length, cost)`` (length 0 when nothing beats the input). A tail that meets no
    obstacle costs exactly ``h``, and no later k can then do better (``h`` is a cost-to-go), so
    the scan stops there.
    """
    deg = cost.shape[1]
    max_nodes = out.shape[0]
    pre_c = 0.0
    pre_l = 0.0
    total_in = 0.0
    for s in range(m - 1):
        i = trail[s]
        d = edge_dir(cost, dirs, nx, n_layers, i, trail[s + 1])
        if d >= 0:
            total_in += cost[i, d]
    best_total = total_in * (1.0 - 1e-12)
    best_len = 0
    work = np.empty(max_nodes, dtype=np.int64)
    sid = stamp_id
    for k in range(m - 1):
        if k > 0:
            i = trail[k - 1]
            d = edge_dir(cost, dirs, nx, n_layers, i, trail[k])
            if d >= 0:
                pre_c += cost[i, d]
                pre_l += edge_length(planar, node_z, i, trail[k], d)
        if pre_c + h[trail[k]] >= best_total:
            continue
        sid += 1
        for s in range(k + 1):
            stamp[trail[s]] = sid
            work[s] = trail[s]
        cur = trail[k]
        c_acc = pre_c
        l_acc = pre_l
        n_w = k + 1
        met = False
        ok = True
        while cur != goal:
            if n_w >= max_nodes or c_acc + h[cur] >= best_total:
                ok = False
                break
            pick = -1
            best_v = INF
            best_plain = INF
            for d in range(deg):
                c = cost[cur, d]
                if not c < INF:
                    continue
                j = cur + off[d]
                v = c + h[j]
                if v < best_plain:
                    best_plain = v
                if stamp[j] == sid:
                    continue
                if v < best_v:
                    jx, jy = node_xy(j, nx, n_layers, x_min, y_max, res)
                    cx, cy = node_xy(cur, nx, n_layers, x_min, y_max, res)
                    t = t0_s + (l_acc + edge_length(planar, node_z, cur, j, d)) / speed_m_s
                    if moving_edge_distance(mov, t0_s + l_acc / speed_m_s, cx, cy, node_z[cur],
                                            t, jx, jy, node_z[j]) < sep_m:
                        continue
                    best_v = v
                    pick = d
            if pick < 0 or not best_v < INF:
                ok = False
                break
            if best_v > best_plain:
                met = True
            j = cur + off[pick]
            c_acc += cost[cur, pick]
            l_acc += edge_length(planar, node_z, cur, j, pick)
            stamp[j] = sid
            work[n_w] = j
            n_w += 1
            cur = j
        if ok and c_acc < best_total:
            best_total = c_acc
            best_len = n_w
            for s in range(n_w):
                out[s] = work[s]
        if ok and not met:
            break
    return best_len, best_total
