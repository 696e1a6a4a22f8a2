"""Occupancy octree vs a dense reference: insertion, pruning, point queries, dense windows."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gdgaco_mav.geo.octree import (Octree, box_sdf, cylinder_sdf, morton_decode, morton_encode,
                                   sphere_sdf)

RES = 2.0
DEPTH = 5  # 32 leaves per axis
ORIGIN = (100.0, -50.0, 10.0)


def _leaf_centres(tree):
    n = 1 << tree.depth
    i = np.arange(n)
    ox, oy, oz = tree.origin_xyz_m
    z, y, x = np.meshgrid(oz + (i + 0.5) * tree.resolution_m, oy + (i + 0.5) * tree.resolution_m,
                          ox + (i + 0.5) * tree.resolution_m, indexing="ij")
    return x, y, z


def _dense_reference(tree, sdfs, inflate):
    """(occupied, borderline): borderline leaves have a centre within 1e-9 m of the surface, where
    float rounding may legitimately decide either way."""
    x, y, z = _leaf_centres(tree)
    occ = np.zeros(x.shape, dtype=bool)
    border = np.zeros(x.shape, dtype=bool)
    for f in sdfs:
        d = f(x, y, z) - inflate
        occ |= d <= 0
        border |= np.abs(d) < 1e-9
    return occ, border


shape_st = st.one_of(
    st.tuples(st.just("sphere"), st.floats(95, 175), st.floats(-55, 25), st.floats(5, 85), st.floats(0.5, 30)),
    st.tuples(st.just("box"), st.floats(90, 170), st.floats(-60, 20), st.floats(0, 80), st.floats(0.5, 40)),
    st.tuples(st.just("cyl"), st.floats(95, 175), st.floats(-55, 25), st.floats(0, 80), st.floats(0.5, 20)),
)


def _insert(tree, spec, inflate):
    kind, a, b, c, r = spec
    if kind == "sphere":
        tree.insert_sphere((a, b, c), r, inflate_m=inflate)
        return sphere_sdf((a, b, c), r)
    if kind == "box":
        lo, hi = (a, b, c), (a + r, b + r / 2, c + r / 3)
        tree.insert_box(lo, hi, inflate_m=inflate)
        return box_sdf(lo, hi)
    tree.insert_cylinder(a, b, r, c, c + 2 * r, inflate_m=inflate)
    return cylinder_sdf(a, b, r, c, c + 2 * r)


def test_morton__round_trip():
    rng = np.random.default_rng(0)
    ix, iy, iz = (rng.integers(0, 2**21, 1000) for _ in range(3))
    jx, jy, jz = morton_decode(morton_encode(ix, iy, iz))
    assert np.array_equal(ix, jx) and np.array_equal(iy, jy) and np.array_equal(iz, jz)
    assert int(morton_encode(np.array([1]), np.array([0]), np.array([0]))[0]) == 1
    assert int(morton_encode(np.array([0]), np.array([0]), np.array([1]))[0]) == 4


@settings(max_examples=40, deadline=None)
@given(shapes=st.lists(shape_st, min_size=1, max_size=4), inflate=st.sampled_from([0.0, RES * math.sqrt(3) / 2, 3.0]))
def test_insert__equals_dense_reference_at_every_leaf(shapes, inflate):
    tree = Octree(origin_xyz_m=ORIGIN, resolution_m=RES, depth=DEPTH)
    sdfs = [_insert(tree, s, inflate) for s in shapes]
    ref, border = _dense_reference(tree, sdfs, inflate)
    x, y, z = _leaf_centres(tree)
    got = tree.occupied(x, y, z)
    assert np.array_equal(got[~border], ref[~border])
    assert tree.occupied_leaves == int(got.sum())
    # the dense window over the whole root at leaf resolution is the same array, rows flipped
    n = 1 << DEPTH
    win = tree.dense_window((ORIGIN[0], ORIGIN[1] + n * RES, ORIGIN[2]), (n, n, n), RES)
    assert np.array_equal(win, got[:, ::-1, :])


def test_prune__aligned_block_becomes_one_cube():
    tree = Octree(origin_xyz_m=(0, 0, 0), resolution_m=1.0, depth=4)
    tree.insert_box((8, 0, 0), (16, 8, 8))  # exactly the level-3 cube (1, 0, 0)
    assert tree.n_cubes == 1 and tree.cubes_per_level()[3] == 1 and tree.occupied_leaves == 512
    tree.insert_box((-5, -5, -5), (50, 50, 50))
    assert tree.cubes_per_level() == [0, 0, 0, 0, 1] and tree.nbytes == 8


def test_prune__leaf_by_leaf_insertion_collapses_like_one_box():
    a = Octree(origin_xyz_m=(0, 0, 0), resolution_m=1.0, depth=3)
    for i in range(4):
        for j in range(4):
            for k in range(4):
                a.insert_box((i + 0.2, j + 0.2, k + 0.2), (i + 0.8, j + 0.8, k + 0.8))
    b = Octree(origin_xyz_m=(0, 0, 0), resolution_m=1.0, depth=3)
    b.insert_box((0, 0, 0), (4, 4, 4))
    assert a.cubes_per_level() == b.cubes_per_level() == [0, 0, 1, 0]


def test_insert__order_does_not_matter():
    s1 = ("sphere", 130.0, -20.0, 40.0, 17.0)
    s2 = ("box", 120.0, -30.0, 30.0, 25.0)
    a = Octree(origin_xyz_m=ORIGIN, resolution_m=RES, depth=DEPTH)
    b = Octree(origin_xyz_m=ORIGIN, resolution_m=RES, depth=DEPTH)
    _insert(a, s1, 0.0), _insert(a, s2, 0.0)
    _insert(b, s2, 0.0), _insert(b, s1, 0.0)
    assert all(np.array_equal(p, q) for p, q in zip(a._levels, b._levels))


def test_occupied__outside_the_root_is_free_and_arrays_broadcast():
    tree = Octree(origin_xyz_m=(0, 0, 0), resolution_m=1.0, depth=3)
    tree.insert_box((-100, -100, -100), (100, 100, 100))
    assert tree.occupied(4.0, 4.0, 4.0)
    assert not tree.occupied(-0.1, 4.0, 4.0) and not tree.occupied(4.0, 8.0, 4.0)
    assert tree.occupied(np.array([1.0, 9.0]), 1.0, np.array([[1.0], [2.0]])).shape == (2, 2)


def test_cylinder__unbounded_column_fills_every_layer():
    tree = Octree(origin_xyz_m=(0, 0, 0), resolution_m=1.0, depth=4)
    tree.insert_cylinder(8.0, 8.0, 2.5)
    win = tree.dense_window((0.0, 16.0, 0.0), (16, 16, 16), 1.0)
    assert (win == win[0]).all() and win[0].sum() > 0
    # row 0 is north: the column at y = 8 sits at rows 5..10 (centres 10.5 .. 5.5)
    assert win[0, 7, 8] and not win[0, 0, 8]


def test_dense_window__other_resolution_is_point_queries_at_centres():
    tree = Octree(origin_xyz_m=ORIGIN, resolution_m=RES, depth=DEPTH)
    tree.insert_sphere((140.0, -10.0, 40.0), 20.0)
    res, shape, corner = 3.0, (7, 9, 11), (110.0, 20.0, 15.0)
    win = tree.dense_window(corner, shape, res)
    k, r, c = np.meshgrid(*(np.arange(n) for n in shape), indexing="ij")
    exp = tree.occupied(corner[0] + (c + 0.5) * res, corner[1] - (r + 0.5) * res, corner[2] + (k + 0.5) * res)
    assert win.shape == shape and np.array_equal(win, exp) and win.any()


def test_covering__root_spans_the_box():
    t = Octree.covering((0, 0, 0), (30_000, 30_000, 930), 30.0)
    assert t.depth == 10 and t.size_m >= 30_000
    with pytest.raises(ValueError):
        Octree(origin_xyz_m=(0, 0, 0), resolution_m=1.0, depth=22)
    with pytest.raises(ValueError):
        Octree(origin_xyz_m=(0, 0, float("nan")), resolution_m=1.0, depth=3)


def test_insert_leaves__marks_exactly_those_and_prunes():
    tree = Octree(origin_xyz_m=(0, 0, 0), resolution_m=1.0, depth=3)
    i = np.arange(2)
    x, y, z = np.meshgrid(i, i, i, indexing="ij")
    assert tree.insert_leaves(x, y, z) == 8
    tree.insert_leaves(np.array([7, 99]), np.array([7, 0]), np.array([7, 0]))  # 99 is outside: ignored
    assert tree.cubes_per_level() == [1, 1, 0, 0]
    assert tree.occupied(np.array([0.5, 1.5, 2.5, 7.5]), np.array([0.5, 1.5, 0.5, 7.5]),
                         np.array([0.5, 1.5, 0.5, 7.5])).tolist() == [True, True, False, True]


def test_insert_sdf__world_obstacles_equal_their_dense_reference():
    """The world layer's obstacles plug in through their ``signed_distance`` (geo never imports world)."""
    from gdgaco_mav.world.obstacles import Box, Cylinder, Polygon

    obstacles = [
        Cylinder(x_m=130.0, y_m=-20.0, radius_m=9.0, z_min_m=10.0, z_max_m=60.0),
        Box(x_min_m=105.0, y_min_m=-45.0, x_max_m=121.0, y_max_m=-30.0, z_min_m=30.0, z_max_m=70.0),
        Polygon(vertices_m=((140.0, 0.0), (160.0, 5.0), (150.0, 12.0)), z_min_m=20.0, z_max_m=40.0),
    ]
    tree = Octree(origin_xyz_m=ORIGIN, resolution_m=RES, depth=DEPTH)
    for ob in obstacles:
        tree.insert_sdf(ob.signed_distance)
    ref, border = _dense_reference(tree, [ob.signed_distance for ob in obstacles], 0.0)
    x, y, z = _leaf_centres(tree)
    got = tree.occupied(x, y, z)
    assert ref.sum() > 1000 and np.array_equal(got[~border], ref[~border])
