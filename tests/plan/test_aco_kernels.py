"""GDGACO kernels against slow, obvious Python references (same random stream, eager evaporation)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gdgaco_mav.config import PlannerParams
from gdgaco_mav.energy.models import ground_edge_energy_rise_j
from gdgaco_mav.plan import _aco_kernels as ak
from gdgaco_mav.plan import build_problem, plan
from gdgaco_mav.plan.result import Pheromone
from gdgaco_mav.world.obstacles import Cylinder, MovingObstacle

MASK64 = (1 << 64) - 1


class XorShift:
    """xorshift64* exactly as the kernel (Python ints)."""

    def __init__(self, state: int) -> None:
        self.state = state

    def random(self) -> float:
        x = self.state
        x ^= x >> 12
        x ^= (x << 25) & MASK64
        x ^= x >> 27
        self.state = x
        return (((x * 2685821657736338717) & MASK64) >> 11) / 2.0 ** 53


def node_xy(p, i):
    return p.xyz_of(np.array([i]))[0]


_S = np.linspace(0.0, 1.0, 2001)


def edge_blocked(p, i, j, t_i, t_j):
    """True when a moving obstacle comes within the separation anywhere along edge i → j
    (sampled densely: the slow, obvious form of the kernel's closed-form closest approach)."""
    a, b = node_xy(p, i), node_xy(p, j)
    pts = a[None, :] + _S[:, None] * (b - a)[None, :]
    ts = t_i + _S * (t_j - t_i)
    return min(float(np.min(o.signed_distance_at(ts, pts[:, 0], pts[:, 1], pts[:, 2])))
               for o in p.moving_obstacles) < p.separation_m


def slow_energy(p, i, d):
    """Edge energy from the numpy model (float64 rise and length)."""
    j = int(p.neighbour_table()[i, d])
    dz = float(p.node_z_m[j] - p.node_z_m[i])
    length = math.hypot(float(p.planar_m[d]), dz)
    return ground_edge_energy_rise_j(length, dz, speed_m_s=p.speed_m_s, mass_kg=p.profile.vehicle.mass_kg,
                                     params=p.profile.ground_energy)


def slow_construct(p, h, tau, mode, alpha, beta, rng, n_ants, max_nodes):
    """Eq. 22 written out: weights over allowed unvisited neighbours, roulette wheel."""
    lengths = p.length_m
    nbr = p.neighbour_table()
    out = []
    for _ in range(n_ants):
        cur, visited, trail, l_acc, c_acc = p.start, {p.start}, [p.start], 0.0, 0.0
        ok = False
        while len(trail) < max_nodes:
            weights = []
            for d in range(nbr.shape[1]):
                j = int(nbr[cur, d])
                if j < 0 or j in visited:
                    weights.append(0.0)
                    continue
                if len(p.moving_obstacles):
                    t = p.start_time_s + (l_acc + float(lengths[cur, d])) / p.speed_m_s
                    if edge_blocked(p, cur, j, p.start_time_s + l_acc / p.speed_m_s, t):
                        weights.append(0.0)
                        continue
                n_j = p.deg_count[j] - 1
                nfac = 1.0 if j == p.goal else n_j / (n_j + 1.0)
                if nfac <= 0:
                    weights.append(0.0)
                    continue
                if mode == ak.MODE_DEFAULT:
                    eta = 1.0 / (2.0 * p.cost[cur, d] + h[j] - h[cur] + 1e-12)
                else:
                    eta = 1.0 / float(lengths[cur, d])
                weights.append(float(tau[cur, d]) ** alpha * eta ** beta * nfac)
            total = sum(weights)
            if total <= 0:
                break
            u = rng.random() * total
            acc, pick = 0.0, -1
            for d, wd in enumerate(weights):
                if wd > 0:
                    pick = d
                    acc += wd
                    if u < acc:
                        break
            c_acc += p.cost[cur, pick]
            l_acc += float(lengths[cur, pick])
            cur = int(nbr[cur, pick])
            trail.append(cur)
            visited.add(cur)
            if cur == p.goal:
                ok = True
                break
        out.append((trail, ok, c_acc))
    return out


def slow_progress(p, h, i, mode, obs_weight):
    prog = []
    gx, gy, gz = node_xy(p, p.goal)
    nbr = p.neighbour_table()
    for d in range(nbr.shape[1]):
        j = int(nbr[i, d])
        if j < 0:
            prog.append(math.inf)
        elif mode == ak.MODE_DEFAULT:
            prog.append((p.cost[i, d] + h[j]) / h[i] if h[i] > 0 and h[j] < math.inf else math.inf)
        else:
            xi, yi, zi = node_xy(p, i)
            xj, yj, zj = node_xy(p, j)
            di = math.dist((xi, yi, zi), (gx, gy, gz))
            cl = float(p.clearance_of([j])[0])
            pen = 0.0 if not cl < math.inf else obs_weight * p.terrain.resolution_m * min(1.0, p.separation_m / cl)
            prog.append((math.dist((xj, yj, zj), (gx, gy, gz)) + pen) / di)
    return prog


def slow_update(p, h, tau, ants, mode, rho, lam, tau_min, tau_max, lower_bound, d_ref, e_ref, obs_weight,
                elite, elite_weight):
    """Eager eq. 20 on every edge: evaporate, deposit eq. 25 (normalised), gain, clamp."""
    lengths = p.length_m
    nbr = p.neighbour_table()
    tau = tau.astype(np.float64) * (1.0 - rho)
    n_ants = len(ants)
    deposits = [(trail, (min(1.0, lower_bound / cost) / n_ants) if mode == ak.MODE_DEFAULT else 1.0)
                for trail, ok, cost in ants if ok]
    if elite is not None and elite_weight > 0:
        deposits.append((elite, elite_weight / n_ants if mode == ak.MODE_DEFAULT else elite_weight))
    for trail, q in deposits:
        for i, j in zip(trail[:-1], trail[1:]):
            d = int(np.flatnonzero(nbr[i] == j)[0])
            cl = float(p.clearance_of([i])[0])
            obs = 1.0 if not cl < math.inf else cl / (cl + p.separation_m)
            tau[i, d] += q * (d_ref / float(lengths[i, d]) + e_ref / slow_energy(p, i, d) + obs) / 3.0
    for trail, _ok, _c in ants:
        for i in trail:
            if i == p.goal:
                continue
            prog = slow_progress(p, h, i, mode, obs_weight)
            best = min(prog)
            if best == math.inf:
                continue
            for d, pr in enumerate(prog):
                if pr < math.inf:
                    g = 1.0 / (1.0 + math.exp(-lam * pr))
                    tau[i, d] += g if pr <= best + 1e-12 * (1 + abs(best)) else -g
    touched = {i for trail, _o, _c in ants for i in trail} | set(elite or [])
    out = np.maximum(tau, tau_min)  # untouched edges are only evaporated: the lower bound alone
    for i in touched:
        out[i] = np.clip(tau[i], tau_min, tau_max)
    return out


def run_kernels(p, h, tau, tau_init, last, it, mode, alpha, beta, rho, lam, tau_min, tau_max, state, n_ants,
                max_nodes, lower_bound, d_ref, e_ref, obs_weight, elite, elite_weight):
    n = p.n_nodes
    decay = (1.0 - rho) ** np.arange(10)
    t = p.terrain
    trails = np.zeros((n_ants, max_nodes), np.int32)
    dirs = np.zeros((n_ants, max_nodes), np.int32)
    tl = np.zeros(n_ants, np.int64)
    reached = np.zeros(n_ants, np.bool_)
    costs, lens = np.zeros(n_ants), np.zeros(n_ants)
    rng_state = np.array([state], dtype=np.uint64)
    ak.construct_ants(p.cost, p.offsets, p.planar_m, p.deg_count, h, tau, tau_init, last, it, decay, tau_min,
                      p.start, p.goal, mode, alpha, beta, t.shape[1], 1, t.x_min_m, t.y_max_m, t.resolution_m,
                      p.node_z_m, p.moving, p.separation_m, p.speed_m_s, p.start_time_s, rng_state,
                      np.zeros(n, np.int32), 1, trails, dirs, tl, reached, costs, lens)
    goal_xyz = node_xy(p, p.goal)
    el = np.array(elite if elite is not None else [], np.int32)
    nbr = p.neighbour_table()
    el_dirs = np.array([int(np.flatnonzero(nbr[i] == j)[0]) for i, j in zip(el[:-1], el[1:])], np.int32)
    ak.update_pheromone(p.cost, p.offsets, p.planar_m, p.energy_model, h, p.clearance_m, tau, tau_init, last, it,
                        decay, tau_min, tau_max, rho, lam, True, mode, trails, dirs, tl, reached, costs, lower_bound, d_ref, e_ref,
                        p.separation_m, obs_weight, t.shape[1], 1, t.x_min_m, t.y_max_m, t.resolution_m, p.node_z_m,
                        goal_xyz, p.goal, el, el_dirs, len(el), elite_weight, np.zeros(n, np.int32))
    ants = [(trails[k, :tl[k]].tolist(), bool(reached[k]), costs[k]) for k in range(n_ants)]
    rest = ak.settle(tau, tau_init, last, it, decay, tau_min)
    return ants, Pheromone(tau, float(rest)).dense()


@pytest.mark.parametrize("mode", [ak.MODE_DEFAULT, ak.MODE_PAPER])
@pytest.mark.parametrize("alpha,beta", [(1.0, 2.0), (1.5, 1.0)])
def test_one_iteration__matches_the_slow_reference(hills_terrain, xy_of, ugv, mode, alpha, beta):
    t = hills_terrain(9, seed=11, amp_m=30.0)
    obstacles = [Cylinder(x_m=140.0, y_m=130.0, radius_m=15.0),
                 MovingObstacle(id="m", x_m=45.0, y_m=225.0, z_m=100.0, vx_m_s=0.3, vy_m_s=-0.3, radius_m=20.0,
                                height_m=200.0)]
    p = build_problem(t, ugv, xy_of(t, 0, 0), xy_of(t, 8, 7), obstacles=obstacles)
    h = p.cost_to_go()
    rng = np.random.default_rng(5)
    tau0 = rng.uniform(0.05, 2.0, p.cost.shape).astype(np.float32)
    # every third node never written (a row of zeros holds tau_init): the lazy table's convention
    tau_init = float(np.float32(0.7))
    lazy = tau0.copy()
    lazy[::3] = 0.0
    tau0[::3] = tau_init
    state = 0x9E3779B97F4A7C15
    params = dict(rho=0.5, lam=0.5, tau_min=0.01, tau_max=5.0, d_ref=30.0, e_ref=p.e_ref_j_m * 30.0,
                  obs_weight=1.0, lower_bound=float(h[p.start]))
    elite = None
    ants, tau_fast = run_kernels(p, h, lazy, tau_init, np.zeros(p.n_nodes, np.int32), 1, mode, alpha, beta,
                                 state=state, n_ants=20, max_nodes=60, elite=elite, elite_weight=1.0, **params)
    ref_ants = slow_construct(p, h, tau0, mode, alpha, beta, XorShift(state), 20, 60)  # 20: some ant reaches
    assert [a[0] for a in ants] == [a[0] for a in ref_ants]
    assert [a[1] for a in ants] == [a[1] for a in ref_ants] and any(a[1] for a in ants)
    ref_tau = slow_update(p, h, tau0, ref_ants, mode, elite=elite, elite_weight=1.0,
                          **{k: v for k, v in params.items()})
    np.testing.assert_allclose(tau_fast, ref_tau, rtol=2e-6, atol=1e-6)  # float32 sums


def test_lazy_evaporation__equals_eager_evaporation_over_iterations():
    rho, tau_min = 0.3, 0.05
    tau = np.array([[1.0, 0.2], [3.0, 0.06]], np.float32)
    last = np.array([0, 2], np.int32)  # node 1 was touched at the end of iteration 2
    decay = (1.0 - rho) ** np.arange(10)
    got = np.empty_like(tau)
    ak.materialise(tau, last, 5, decay, tau_min, got)
    eager = tau.astype(float).copy()
    for it in range(1, 6):
        if it > 0:
            eager[0] = np.maximum(eager[0] * (1 - rho), tau_min)
        if it > 2:
            eager[1] = np.maximum(eager[1] * (1 - rho), tau_min)
    np.testing.assert_allclose(got, eager, rtol=1e-6)
    # with an upper bound of the stored values, fully decayed rows are filled without being read
    bounded = np.empty_like(tau)
    ak.materialise(tau, np.array([0, 2], np.int32), 5, decay, tau_min, bounded, 3.0)
    np.testing.assert_allclose(bounded, eager, rtol=1e-6)
    many = np.full((3, 2), 3.0, np.float32)
    out = np.empty_like(many)
    ak.materialise(many, np.array([0, 9, 10], np.int32), 10, 0.5 ** np.arange(12), tau_min, out, 3.0)
    np.testing.assert_allclose(out[0], tau_min)  # 3 * 0.5**10 < tau_min: filled
    np.testing.assert_allclose(out[1], 1.5)
    np.testing.assert_allclose(out[2], 3.0)


def test_sigmoid_gain__eq_19_bounds():
    assert ak.sigmoid_gain(0.0, 0.5) == pytest.approx(0.5)
    assert 0.5 < ak.sigmoid_gain(1.0, 0.5) < ak.sigmoid_gain(3.0, 0.5) < 1.0
    assert ak.sigmoid_gain(1.0, 0.5) == pytest.approx(1 / (1 + math.exp(-0.5)))


def test_rng__is_the_documented_xorshift64_star():
    state = np.array([12345], dtype=np.uint64)
    ref = XorShift(12345)
    draws = []
    for _ in range(5):
        draws.append(_draw(state))
    assert draws == pytest.approx([ref.random() for _ in range(5)], abs=0)
    assert all(0 <= d < 1 for d in draws)


def _draw(state):
    from numba import njit

    @njit
    def one(s):
        return ak._rand(s)

    return one(state)


def slow_tail_repair(p, h, trail):
    """Every prefix of the path completed by the time-aware greedy descent; the cheapest wins."""
    nbr = p.neighbour_table()

    def edge(i, j):
        return int(np.flatnonzero(nbr[i] == j)[0])

    def blocked(i, j, t_i, t_j):
        return edge_blocked(p, i, j, t_i, t_j)

    lengths = p.length_m
    best_cost = sum(p.cost[i, edge(i, j)] for i, j in zip(trail[:-1], trail[1:]))
    best = None
    for k in range(len(trail) - 1):
        path = list(trail[:k + 1])
        c = sum(p.cost[i, edge(i, j)] for i, j in zip(path[:-1], path[1:]))
        length = sum(float(lengths[i, edge(i, j)]) for i, j in zip(path[:-1], path[1:]))
        ok = True
        while path[-1] != p.goal:
            cur = path[-1]
            options = []
            for d in range(nbr.shape[1]):
                j = int(nbr[cur, d])
                if j >= 0 and j not in path and not blocked(cur, j, p.start_time_s + length / p.speed_m_s,
                                                               p.start_time_s + (length + float(lengths[cur, d])) / p.speed_m_s):
                    options.append((p.cost[cur, d] + h[j], d, j))
            if not options or len(path) > 500:
                ok = False
                break
            _v, d, j = min(options)
            c += p.cost[cur, d]
            length += float(lengths[cur, d])
            path.append(j)
        if ok and c < best_cost * (1 - 1e-12):
            best_cost, best = c, path
    return best, best_cost


def test_tail_repair__finds_the_cheapest_greedy_completion_around_a_moving_obstacle(terrain_of, xy_of, ugv):
    t = terrain_of(np.zeros((20, 20)), res=10.0)
    mov = MovingObstacle(id="x", x_m=100.0, y_m=40.0, z_m=0.0, vx_m_s=0.0, vy_m_s=1.0, radius_m=25.0, height_m=10.0)
    p = build_problem(t, ugv, xy_of(t, 10, 0), xy_of(t, 10, 19), obstacles=[mov])
    h = p.cost_to_go()
    # the input: one ant of one iteration, without local search
    r = plan(p, params=PlannerParams(local_search=False, iterations=1, ants=1), seed=3)
    assert r.ok
    trail = np.array([p.node_of(*c) for c in r.cells], dtype=np.int32)
    out = np.zeros(p.n_nodes, dtype=np.int64)
    got, got_cost = ak.tail_repair(p.cost, p.offsets, p.dirs, p.planar_m, h, trail, len(trail), p.goal, p.moving,
                                   p.separation_m, p.speed_m_s, p.start_time_s, 20, 1, t.x_min_m, t.y_max_m,
                                   t.resolution_m, p.node_z_m, np.zeros(p.n_nodes, np.int32), 0, out)
    ref, ref_cost = slow_tail_repair(p, h, trail.tolist())
    assert ref is not None  # the single ant's path is far from the best one
    assert got > 0 and got_cost == pytest.approx(ref_cost, rel=1e-9)
    assert out[:got].tolist() == ref
    assert got_cost < r.history[-1][0]
    lengths = p.length_m
    nbr = p.neighbour_table()
    steps = [float(lengths[i, np.flatnonzero(nbr[i] == j)[0]]) for i, j in zip(ref[:-1], ref[1:])]
    times = p.start_time_s + np.concatenate([[0.0], np.cumsum(steps)]) / p.speed_m_s
    xyz = p.xyz_of(np.array(ref))
    assert mov.signed_distance_at(times, xyz[:, 0], xyz[:, 1], xyz[:, 2]).min() >= p.separation_m
