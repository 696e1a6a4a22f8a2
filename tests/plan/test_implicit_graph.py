"""The implicit graph: neighbours by offset where the cost is finite, energies priced on the fly.

The problem holds no neighbour table and no energy table (``gdgaco_mav.plan.problem``); these
tests check both against the explicit definitions on small grids with borders.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from numba import njit

from gdgaco_mav.config import GroundEnergyParams
from gdgaco_mav.energy.models import (edge_energy_j, ground_edge_energy_rise_j, ground_energy_vector,
                                      multirotor_edge_energy_j, multirotor_energy_vector)
from gdgaco_mav.plan import _graph_kernels as gk
from gdgaco_mav.plan import build_problem, plan
from gdgaco_mav.world.obstacles import Cylinder


def explicit_table(p):
    """The old (n, D) neighbour table from its definition: the cell (and layer) in direction d
    when it is on the grid and the edge is allowed (finite cost), else -1."""
    ny, nx = p.terrain.shape
    L = p.n_layers
    out = np.full(p.cost.shape, -1, dtype=np.int64)
    for i in range(p.n_nodes):
        cell, layer = divmod(i, L)
        r, c = divmod(cell, nx)
        for d, (dr, dc, dl) in enumerate(p.dirs.tolist()):
            r2, c2, l2 = r + dr, c + dc, layer + dl
            inside = 0 <= r2 < ny and 0 <= c2 < nx and 0 <= l2 < L
            if not inside:
                assert p.cost[i, d] == math.inf, (r, c, layer, d)  # borders: never an edge, no wrap-around
                continue
            if math.isfinite(p.cost[i, d]):
                out[i, d] = (r2 * nx + c2) * L + l2
    return out


def _copter_with_layers(copter, layers):
    a = copter.air
    return dataclasses.replace(copter, air=dataclasses.replace(a, layers=layers))


@pytest.mark.parametrize("vehicle,layers", [("ugv", 1), ("copter", 1), ("copter", 2), ("copter", 5)])
def test_implicit_neighbours__equal_the_explicit_table_and_every_step_finds_its_direction(
        hills_terrain, xy_of, ugv, copter, vehicle, layers):
    prof = ugv if vehicle == "ugv" else _copter_with_layers(copter, layers)
    t = hills_terrain(6, seed=7, amp_m=60.0)
    obstacles = [Cylinder(x_m=95.0, y_m=85.0, radius_m=12.0, z_min_m=0.0, z_max_m=400.0)]
    p = build_problem(t, prof, xy_of(t, 0, 0), xy_of(t, 5, 4), obstacles=obstacles)
    assert p.n_layers == layers and p.dirs.shape[0] == (8 if vehicle == "ugv" else 26)
    ref = explicit_table(p)
    assert (ref >= 0).any() and (ref < 0).any()
    np.testing.assert_array_equal(p.neighbour_table(), ref)
    assert (p.deg_count == (ref >= 0).sum(axis=1)).all()
    nx = t.shape[1]
    for i in range(p.n_nodes):
        for d in range(p.dirs.shape[0]):
            j = ref[i, d]
            if j >= 0:
                assert gk.edge_dir(p.cost, p.dirs, nx, layers, i, j) == d
    # steps that are not edges: the same node, a node two cells away, the next row's first cell
    assert gk.edge_dir(p.cost, p.dirs, nx, layers, 0, 0) == -1
    assert gk.edge_dir(p.cost, p.dirs, nx, layers, 0, 2 * layers) == -1
    assert gk.edge_dir(p.cost, p.dirs, nx, layers, (nx - 1) * layers, nx * layers) == -1  # wrap, not (0, +1)
    if layers == 2:
        # (0, 0, +1) and (0, +1, -1) share the offset +1: the cells tell which one a step is
        up = next(k for k, v in enumerate(p.dirs.tolist()) if v == [0, 0, 1])
        across_down = next(k for k, v in enumerate(p.dirs.tolist()) if v == [0, 1, -1])
        assert p.offsets[up] == p.offsets[across_down] == 1
        i0, i1 = p.node_of(2, 2, 0), p.node_of(2, 2, 1)
        if math.isfinite(p.cost[i0, up]):
            assert gk.edge_dir(p.cost, p.dirs, nx, 2, i0, i0 + 1) == up
        if math.isfinite(p.cost[i1, across_down]):
            assert gk.edge_dir(p.cost, p.dirs, nx, 2, i1, i1 + 1) == across_down
    # the planners walk the same graph: A* and GDGACO find paths whose steps are table edges
    for planner in ("astar", "gdgaco"):
        r = plan(p, planner=planner, seed=1)
        if r.ok:
            nodes = np.array([p.node_of(*c) for c in r.cells])
            assert all(j in ref[i] for i, j in zip(nodes[:-1], nodes[1:]))


@pytest.mark.parametrize("vehicle", ["ugv", "copter"])
def test_on_the_fly_energy__equals_the_numpy_model_on_random_edges(hills_terrain, xy_of, ugv, copter, vehicle):
    prof = ugv if vehicle == "ugv" else copter
    t = hills_terrain(8, seed=3, amp_m=50.0)
    p = build_problem(t, prof, xy_of(t, 0, 0), xy_of(t, 7, 7))
    nodes, dirs = np.nonzero(np.isfinite(p.cost))
    pick = np.random.default_rng(0).choice(nodes.size, size=min(300, nodes.size), replace=False)
    nodes, dirs = nodes[pick], dirs[pick]
    got = p.edge_energies(nodes, dirs)
    j = nodes + p.offsets[dirs]
    dz = p.node_z_m[j] - p.node_z_m[nodes]
    run = p.planar_m[dirs]
    veh = prof.vehicle
    # the model on the float32 rise and length the edge objective was built from, as float32
    rise32 = dz.astype(np.float32)
    length32 = np.sqrt(run ** 2 + dz ** 2).astype(np.float32)
    if prof.is_air:
        a = prof.air
        want = multirotor_edge_energy_j(run, rise32, speed_m_s=veh.cruise_speed_m_s, climb_rate_m_s=a.climb_rate_m_s,
                                        descent_rate_m_s=a.descent_rate_m_s, mass_kg=veh.mass_kg,
                                        params=prof.multirotor_energy)
        exact = multirotor_edge_energy_j(run, dz, speed_m_s=veh.cruise_speed_m_s, climb_rate_m_s=a.climb_rate_m_s,
                                         descent_rate_m_s=a.descent_rate_m_s, mass_kg=veh.mass_kg,
                                         params=prof.multirotor_energy)
    else:
        kw = dict(speed_m_s=veh.cruise_speed_m_s, mass_kg=veh.mass_kg, params=prof.ground_energy)
        want = ground_edge_energy_rise_j(length32, rise32, **kw)
        exact = ground_edge_energy_rise_j(np.hypot(run, dz), dz, **kw)
    np.testing.assert_array_equal(got, np.asarray(want, dtype=np.float32).astype(np.float64))
    np.testing.assert_allclose(got, exact, rtol=2e-6)  # float32 rounding only
    assert (got > 0).all()


def test_energy_core__is_one_compiled_formula_for_numpy_and_numba(ugv, copter):
    rng = np.random.default_rng(1)
    run = rng.uniform(0.0, 120.0, 500)
    rise = rng.uniform(-40.0, 40.0, 500)
    length = np.hypot(run, rise)
    gp = ugv.ground_energy
    ev = ground_energy_vector(speed_m_s=1.5, mass_kg=ugv.vehicle.mass_kg, params=gp)

    @njit
    def in_a_kernel(ev, run, rise, length):
        out = np.empty(run.shape[0])
        for k in range(run.shape[0]):
            out[k] = edge_energy_j(ev, run[k], rise[k], length[k])
        return out

    np.testing.assert_array_equal(in_a_kernel(ev, run, rise, length),
                                  ground_edge_energy_rise_j(length, rise, speed_m_s=1.5, mass_kg=ugv.vehicle.mass_kg,
                                                            params=gp))
    a = copter.air
    mr = dict(speed_m_s=8.0, climb_rate_m_s=a.climb_rate_m_s, descent_rate_m_s=a.descent_rate_m_s,
              mass_kg=copter.vehicle.mass_kg, params=copter.multirotor_energy)
    np.testing.assert_array_equal(in_a_kernel(multirotor_energy_vector(**mr), run, rise, length),
                                  multirotor_edge_energy_j(run, rise, **mr))
    assert in_a_kernel(np.zeros(0), run, rise, length).max() == 0.0  # empty vector: no energy term
    # the parameters are arguments: a recalibrated model (energy/rls.py) reaches the same kernel
    hot = dataclasses.replace(gp, rolling_resistance=gp.rolling_resistance * 2.0, onboard_power_w=gp.onboard_power_w + 7)
    ev2 = ground_energy_vector(speed_m_s=1.5, mass_kg=ugv.vehicle.mass_kg, params=hot)
    np.testing.assert_array_equal(in_a_kernel(ev2, run, rise, length),
                                  ground_edge_energy_rise_j(length, rise, speed_m_s=1.5, mass_kg=ugv.vehicle.mass_kg,
                                                            params=hot))
    assert isinstance(hot, GroundEnergyParams)


def test_recalibrated_profile__prices_the_colony_energy_with_its_own_model(hills_terrain, xy_of, ugv):
    t = hills_terrain(10, seed=5, amp_m=10.0)
    ge = ugv.ground_energy
    heavy = dataclasses.replace(ugv, ground_energy=dataclasses.replace(ge, rolling_resistance=3 * ge.rolling_resistance))
    a = build_problem(t, ugv, xy_of(t, 0, 0), xy_of(t, 9, 9))
    b = build_problem(t, heavy, xy_of(t, 0, 0), xy_of(t, 9, 9))
    ra, rb = plan(a, planner="astar"), plan(b, planner="astar")
    assert ra.ok and rb.ok
    nodes = np.array([b.node_of(*c) for c in rb.cells], dtype=np.int64)
    dirs = gk.path_edges(b.cost, b.dirs, t.shape[1], 1, nodes)
    assert rb.energy_j == pytest.approx(float(b.edge_energies(nodes[:-1], dirs).sum()), rel=1e-12)
    assert rb.energy_j > ra.energy_j


def test_no_static_obstacles__no_clearance_array(hills_terrain, xy_of, ugv):
    t = hills_terrain(6, seed=1)
    p = build_problem(t, ugv, xy_of(t, 0, 0), xy_of(t, 5, 5))
    assert p.clearance_m.size == 0 and np.isinf(p.clearance_of(np.arange(p.n_nodes))).all()
    assert plan(p, planner="astar").min_clearance_m == math.inf
    q = build_problem(t, ugv, xy_of(t, 0, 0), xy_of(t, 5, 5), obstacles=[Cylinder(x_m=90.0, y_m=90.0, radius_m=5.0)])
    assert q.clearance_m.shape == (q.n_nodes,) and np.isfinite(q.clearance_of(np.arange(q.n_nodes))).all()
    assert p.graph_nbytes < q.graph_nbytes
