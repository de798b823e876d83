"""SkeletonSDF.closest_segment (kernels/closest.cl: per-cell sorted candidate lists, device
grouping of the points by cell, cluster-pruned fallback) against float64 brute force."""

from __future__ import annotations

import numpy as np
import pytest

import vesselvtk as vv
from vesselvtk.geometry import _pair_distance, exact_sdf, tree_segments

from test_scene import random_tree

TOL = 5e-5  # float32 rounding in grid-local coordinates (measured ~2e-5 mm at 220 mm)


def brute(tree, pts):
    """float64 distances of every point to every edge: (M, E), and the edge ids."""
    a, b, ra, rb, ids = tree_segments(tree)
    d = b - a
    s = np.linalg.norm(d, axis=1)
    out = np.empty((len(pts), len(ids)))
    for i in range(0, len(pts), 4096):
        w = pts[i:i + 4096, None, :] - a[None]
        out[i:i + 4096] = _pair_distance(w, d[None], s[None], ra[None], rb[None])
    return out, ids


def check(sdf, pts, tol=TOL):
    """ids and distances equal brute force; differing ids only at ties (the returned edge is
    as near as the nearest, to float32 rounding)."""
    pts = np.asarray(pts, np.float64)
    ids, d = sdf.closest_segment(pts)
    assert ids.dtype == np.int64 and d.dtype == np.float64
    assert ids.shape == d.shape == (len(pts),)
    all_d, eids = brute(sdf.tree, pts)
    de = all_d.min(axis=1)
    # float32 local coordinates up to twice the grid's extent (float64 beyond)
    tol = tol + 2e-7 * np.minimum(np.abs(pts - sdf.origin).max(axis=1),
                                  2.5 * np.max(np.asarray(sdf.dims) * sdf.spacing))
    assert np.all(np.abs(d - de) < tol)
    j = np.searchsorted(eids, ids)
    assert np.all(j < len(eids)) and np.array_equal(eids[j], ids)
    mine = all_d[np.arange(len(pts)), j]
    assert np.all(np.abs(mine - de) < tol)
    return ids, d


def sample_points(sdf, rng, n):
    """Inside the vessels, in the band, uniform in the grid, near and far outside it."""
    a, b, ra, rb, _ = tree_segments(sdf.tree)
    k = rng.integers(0, len(a), n)
    t = rng.uniform(0, 1, n)[:, None]
    axis = a[k] + t * (b[k] - a[k])
    r = (ra[k] + t[:, 0] * (rb[k] - ra[k]))
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    inside = axis + u * (r * rng.uniform(0, 0.9, n))[:, None]
    band = axis + u * (r + rng.uniform(0, 2 * sdf.band, n))[:, None]
    lo, hi = np.array(sdf.bounds[::2]), np.array(sdf.bounds[1::2])
    grid = rng.uniform(lo, hi, (n, 3))
    near_out = rng.uniform(lo - 15, hi + 15, (n, 3))
    far_out = rng.uniform(lo - 5000, hi + 5000, (max(n // 10, 1), 3))
    return np.concatenate([inside, band, grid, near_out, far_out])


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_random_trees_and_points(seed):
    tree = random_tree(seed, n=8 + 6 * seed)
    sdf = vv.SkeletonSDF(tree, resolution=32 + 8 * seed)
    rng = np.random.default_rng(100 + seed)
    check(sdf, sample_points(sdf, rng, 600))


def test_many_edges_several_clusters():
    tree = random_tree(7, n=300, spread=6.0)
    sdf = vv.SkeletonSDF(tree, resolution=64)
    check(sdf, sample_points(sdf, np.random.default_rng(7), 1500))


def test_cell_borders_and_centres():
    tree = random_tree(11)
    sdf = vv.SkeletonSDF(tree, resolution=40)
    h, o = sdf.spacing, sdf.origin
    nc = np.asarray(sdf.cell_dims)
    rng = np.random.default_rng(3)
    c = rng.integers(0, nc + 1, (400, 3))
    borders = o + (4 * c - 0.5) * h                 # corners of the cell boxes
    faces = borders.copy()
    faces[:, 1] += rng.uniform(0, 4, 400) * h[1]    # on a face x = border
    centres = o + (4 * np.minimum(c, nc - 1) + 1.5) * h
    voxels = o + rng.integers(0, np.asarray(sdf.dims), (400, 3)) * h
    check(sdf, np.concatenate([borders, faces, centres, voxels]))


def test_single_edge_tree():
    tree = vv.VesselTree([[0, 0, 0], [10, 0, 0]], [2.0, 1.0], [-1, 0])
    sdf = vv.SkeletonSDF(tree, resolution=32)
    rng = np.random.default_rng(5)
    ids, d = check(sdf, sample_points(sdf, rng, 300))
    assert np.all(ids == 1)
    ids, d = sdf.closest_segment([5.0, 4.0, 0.0])      # one point as a (3,) array
    assert ids.tolist() == [1] and abs(d[0] - exact_sdf(tree, [[5.0, 4.0, 0.0]])[0][0]) < TOL


def test_empty_and_bad_input():
    tree = random_tree(2)
    sdf = vv.SkeletonSDF(tree, resolution=32)
    ids, d = sdf.closest_segment(np.zeros((0, 3)))
    assert ids.shape == d.shape == (0,) and ids.dtype == np.int64 and d.dtype == np.float64
    with pytest.raises(ValueError, match=r"must have shape \(M, 3\), got \(4, 2\)"):
        sdf.closest_segment(np.zeros((4, 2)))
    bad = np.zeros((5, 3))
    bad[3, 1] = np.nan
    bad[4, 0] = np.inf
    for call in (sdf.closest_segment, sdf.distance, lambda p: exact_sdf(tree, p)):
        with pytest.raises(ValueError, match=r"2 of 5 are not finite \(the first is row 3"):
            call(bad)
    import pyvista as pv
    cloud = pv.PolyData(bad)
    with pytest.raises(ValueError, match="transfer: the mesh's points: 2 of 5 are not finite"):
        vv.transfer(cloud, sdf)
    with pytest.raises(TypeError, match="transfer: expected a mesh .* got int"):
        vv.transfer(42, sdf)


def test_large_batch_device_grouping_and_reuse():
    tree = random_tree(4, n=40)
    sdf = vv.SkeletonSDF(tree, resolution=48)
    rng = np.random.default_rng(9)
    lo, hi = np.array(sdf.bounds[::2]), np.array(sdf.bounds[1::2])
    big = np.concatenate([rng.uniform(lo, hi, (90000, 3)),
                          rng.uniform(lo - 10, hi + 10, (10003, 3))])
    check(sdf, big)
    # a smaller call after a large one reuses the buffers; results must not mix
    small = sample_points(sdf, rng, 50)
    check(sdf, small)
    # clustered points: many blocks in few cells
    clustered = np.repeat(rng.uniform(lo, hi, (7, 3)), 3000, axis=0) + rng.normal(
        scale=0.3, size=(21000, 3))
    check(sdf, clustered)


def test_surface_leaving_the_grid():
    """Bounds smaller than the tree: the lists cannot certify points outside the cells, the
    fallback over all edges answers."""
    tree = random_tree(6, n=30)
    a, b, ra, rb, _ = tree_segments(tree)
    pts = np.concatenate([a, b])
    lo, hi = pts.min(0), pts.max(0)
    mid = 0.5 * (lo + hi)
    bb = np.ravel(np.stack([mid - 0.25 * (hi - lo), mid + 0.25 * (hi - lo)], 1))
    sdf = vv.SkeletonSDF(tree, resolution=24, bounds=bb)
    check(sdf, sample_points(sdf, np.random.default_rng(6), 500))


def test_without_fp64():
    """The float32 input path (devices without cl_khr_fp64): the host makes the points
    local."""
    tree = random_tree(8, n=20)
    sdf = vv.SkeletonSDF(tree, resolution=40)
    sdf._closest_fp64 = False
    check(sdf, sample_points(sdf, np.random.default_rng(8), 400))
    assert sdf._closest["fp64"] is False


def test_lists_built_on_demand():
    """The lists are built for the cells holding points; a later call in other cells
    rebuilds them for the union, earlier cells keep answering correctly."""
    tree = random_tree(12, n=25)
    sdf = vv.SkeletonSDF(tree, resolution=40)
    lo, hi = np.array(sdf.bounds[::2]), np.array(sdf.bounds[1::2])
    rng = np.random.default_rng(12)
    mid = 0.5 * (lo + hi)
    left = rng.uniform(lo, np.array([mid[0], hi[1], hi[2]]), (3000, 3))
    check(sdf, left)
    n_left = sdf._closest["n_entries"]
    check(sdf, left[:100])                        # no new cells: no rebuild
    assert sdf._closest["n_entries"] == n_left
    right = rng.uniform(np.array([mid[0], lo[1], lo[2]]), hi, (3000, 3))
    check(sdf, right)
    assert sdf._closest["n_entries"] > n_left
    check(sdf, np.concatenate([left, right]))


@pytest.mark.parametrize("m", [1, 2, 15, 16, 17, 33, 1023, 4097])
def test_partial_blocks(m):
    """Point counts around multiples of 16 (the last block comes from a padded tail)."""
    tree = random_tree(13, n=15)
    sdf = vv.SkeletonSDF(tree, resolution=32)
    pts = sample_points(sdf, np.random.default_rng(m), 1000)
    check(sdf, pts[np.random.default_rng(0).integers(0, len(pts), m)])
