"""Convolution surfaces (Oeltze & Preim 2004/2005) and the surface comparison tool."""

from __future__ import annotations

import math

import numpy as np
import pytest

import vesselvtk as vv
from vesselvtk.cli.compare import compare_command, format_comparison
from vesselvtk.compare import branch_nodes, compare_surface, straight_edges
from vesselvtk.geometry import sphere_cone_distance, tree_segments, union_distance
from vesselvtk.sdf import sdf_mesh
from vesselvtk.convolution import (convolution_field, convolution_field_cl,
                                   convolution_segments, convolution_surface,
                                   convolution_volume, cutoff_radius)


def _y_tree():
    """A tapered trunk, a bifurcation with unequal children, a short stub and a bend."""
    pts = [[0, 0, 0], [6, 0, 0], [10, 0.5, 0], [14, 4, 0.5], [14.5, -4, -1], [18, 7, 1],
           [16, -7, -1.5], [10.2, 0.5, 0.1]]
    rad = [2.0, 1.8, 1.5, 1.0, 0.7, 0.8, 0.4, 1.5]
    par = [-1, 0, 1, 2, 2, 3, 4, 2]
    return vv.VesselTree(pts, rad, par)


def test_segments_interpolate_radius():
    t = vv.VesselTree([[0, 0, 0], [10, 0, 0]], [2.0, 1.0], [-1, 0])
    a, b, r, e = convolution_segments(t)
    assert len(r) == 16 and np.all(e == 1)
    assert np.allclose(a[0], 0) and np.allclose(b[-1], [10, 0, 0])
    assert np.allclose(b[:-1], a[1:])
    assert np.all(np.diff(r) < 0) and r[0] < 2.0 and r[-1] > 1.0
    a, b, r, e = convolution_segments(t, radius="mean")
    assert len(r) == 1 and r[0] == pytest.approx(1.5)


def test_segments_branch_radius():
    """Edges leaving a bifurcation take their child's radius ("branch", the default)."""
    tree = _y_tree()
    a, b, r, e = convolution_segments(tree)
    for edge in (3, 4, 7):  # children of the bifurcation node 2
        assert np.allclose(r[e == edge], tree.radii[edge])
    assert np.all(r[e == 1] > tree.radii[1]) and np.all(r[e == 1] < tree.radii[0])
    _, _, ri, ei = convolution_segments(tree, radius="interpolate")
    assert ri[ei == 4].max() > tree.radii[2] * 0.9
    with pytest.raises(ValueError, match="radius must be 'branch'.*got 'nope'"):
        convolution_segments(tree, radius="nope")


def test_infinite_segment_normalisation():
    """Unit normalisation: far from the ends F = exp(-d rho^2), so F(R) = 1/2."""
    t = vv.VesselTree([[0, 0, -60], [0, 0, 60]], [1.3, 1.3], [-1, 0])
    rho = np.linspace(0, 3, 13)
    f = convolution_field(t, np.c_[rho, 0 * rho, 0 * rho], truncate=False)
    assert np.allclose(f, np.exp(-math.log(2) / 1.3 ** 2 * rho ** 2), rtol=1e-12, atol=1e-15)
    assert convolution_field(t, [[1.3, 0, 0]])[0] == pytest.approx(0.5, abs=1e-12)
    # on the axis at an open end the field is halved
    assert convolution_field(t, [[0, 0, 60]])[0] == pytest.approx(0.5, abs=1e-12)


def test_kernel_matches_reference_points():
    tree = _y_tree()
    rng = np.random.default_rng(3)
    p = rng.uniform([-5, -10, -5], [22, 10, 5], (5000, 3))
    ref = convolution_field(tree, p)
    got = convolution_field_cl(tree, p)
    big = ref > 1e-3
    assert big.sum() > 1000
    rel = np.abs(got[big] - ref[big]) / ref[big]
    assert rel.max() < 1e-5
    assert np.abs(got - ref).max() < 1e-6


def test_volume_matches_reference_and_binning_is_complete():
    """Grid evaluation through the cell lists equals brute force with the cut-off."""
    tree = _y_tree()
    img = convolution_volume(tree, resolution=48)
    assert all(d % 4 == 0 for d in img.dimensions)
    f = np.asarray(img.point_data["field"])
    pts = np.asarray(img.points)
    ref = convolution_field(tree, pts)
    # 1e-5 relative where F is large, 2e-6 absolute where it is small (a segment missing
    # from a cell's list would leave an error of at least cutoff * iso = 5e-4 somewhere)
    assert np.all(np.abs(f - ref) <= 1e-5 * np.maximum(ref, 0.2))
    # the cut-off changes the field by less than cutoff * iso per overlapping segment
    full = convolution_field(tree, pts[::7], truncate=False)
    n_seg = len(convolution_segments(tree)[0])
    assert np.abs(full - ref[::7]).max() < n_seg * 1e-3 * 0.5
    assert float(cutoff_radius(1.0)) == pytest.approx(math.sqrt(math.log(2000) / math.log(2)))


def test_isolated_straight_segment_radius():
    """Mean surface radius within 1 % of R away from the caps (default resolution)."""
    R, L = 1.0, 20.0
    tree = vv.VesselTree([[0, 0, 0], [0, 0, L]], [R, R], [-1, 0])
    mesh = convolution_surface(tree, resolution=128)
    p = np.asarray(mesh.points)
    z, rho = p[:, 2], np.hypot(p[:, 0], p[:, 1])
    mid = (z > 3 * R) & (z < L - 3 * R)
    assert mid.sum() > 500
    assert abs(rho[mid].mean() / R - 1) < 0.01
    assert abs(rho[mid] / R - 1).max() < 0.02
    # caps: rounded and shortened, ending near the end nodes
    assert z.min() == pytest.approx(0.0, abs=0.1) and z.max() == pytest.approx(L, abs=0.1)
    res = compare_surface(mesh, tree)
    assert abs(res["radius_rel_error_mean"]) < 0.01 or math.isnan(res["radius_rel_error_mean"])


def test_tapered_chain_radius():
    """A straight chain whose radius grows: the surface follows the sphere-cones."""
    z = np.linspace(0, 40, 11)
    r = 1.0 * np.exp(0.02 * z)
    tree = vv.VesselTree(np.c_[0 * z, 0 * z, z], r, np.arange(-1, 10))
    mesh = convolution_surface(tree, spacing=0.1)
    res = compare_surface(mesh, tree)
    assert res["radius_edges"] >= 3
    assert abs(res["radius_rel_error_mean"]) < 0.01


def test_mesh_point_data():
    tree = _y_tree()
    mesh = convolution_surface(tree, resolution=64)
    assert mesh.n_points > 1000
    seg = np.asarray(mesh.point_data["segment"])
    rad = np.asarray(mesh.point_data["Radius"])
    assert set(np.unique(seg)) <= set(tree.edge_ids.tolist())
    assert rad.min() >= tree.radii.min() - 1e-6 and rad.max() <= tree.radii.max() + 1e-6
    # the nearest edge of the sphere-cone union (computed in float32 on the device): where
    # float64 picks another edge, the two are at the same distance up to float32 rounding
    pts = np.asarray(mesh.points, np.float64)
    d, s = vv.exact_sdf(tree, pts)
    assert (seg == s).mean() > 0.97
    a, b, ra, rb, ids = tree_segments(tree)
    row = np.searchsorted(ids, seg)
    d_seg = np.array([sphere_cone_distance(p[None], a[k], b[k], ra[k], rb[k])[0]
                      for p, k in zip(pts, row)])
    assert np.abs(d_seg - d).max() < 1e-5
    # Radius: the labelled edge's radius at the vertex's projection on its axis
    dv = b[row] - a[row]
    u = np.clip(np.einsum("ij,ij->i", pts - a[row], dv) / np.einsum("ij,ij->i", dv, dv), 0, 1)
    assert np.allclose(rad, ra[row] + u * (rb[row] - ra[row]), atol=1e-5)


def test_labels_are_the_nearest_edge_on_a_random_tree():
    """The device labels (``conv_label``) on a 300-edge tree with thin vessels: the nearest
    edge of the exact union at every vertex, up to float32 rounding of near ties."""
    tree = vv.samples.liver_tree(n_edges=300, seed=3)
    mesh = convolution_surface(tree, spacing=0.5)
    pts = np.asarray(mesh.points, np.float64)
    seg = np.asarray(mesh.point_data["segment"])
    d, s = vv.exact_sdf(tree, pts)
    assert mesh.n_points > 20000 and (seg == s).mean() > 0.97
    a, b, ra, rb, ids = tree_segments(tree)
    row = np.searchsorted(ids, seg)
    bad = np.flatnonzero(seg != s)
    d_seg = np.array([sphere_cone_distance(pts[i][None], a[k], b[k], ra[k], rb[k])[0]
                      for i, k in zip(bad, row[bad])])
    assert len(bad) == 0 or np.abs(d_seg - d[bad]).max() < 1e-4


def test_union_distance_is_exact():
    tree = vv.samples.liver_tree(n_edges=150, seed=2)
    rng = np.random.default_rng(0)
    lo, hi = np.asarray(tree.surface_bounds).reshape(3, 2).T
    p = np.concatenate([rng.uniform(lo - 10, hi + 10, (1500, 3)),
                        tree.points[rng.integers(0, tree.n_nodes, 1500)]
                        + rng.normal(0, 1.0, (1500, 3))])
    d0, s0 = vv.exact_sdf(tree, p)
    d1, s1 = union_distance(tree, p)
    assert np.array_equal(d0, d1) or np.abs(d0 - d1).max() < 1e-12
    assert np.array_equal(s0, s1)


def test_straight_edges_and_branch_nodes():
    tree = _y_tree()
    assert set(branch_nodes(tree).tolist()) == {2}
    z = np.linspace(0, 40, 11)
    chain = vv.VesselTree(np.c_[0 * z, 0 * z, z], np.ones(11), np.arange(-1, 10))
    st = straight_edges(chain)
    assert len(st) > 0 and st.min() >= 2 and st.max() <= 9


@pytest.fixture(scope="module")
def sample_at_half_mm():
    """The 1000-edge sample at 0.5 mm: both surfaces and their comparisons (a few s)."""
    tree = vv.samples.liver_tree(n_edges=1000)
    conv = convolution_surface(tree, spacing=0.5, label=False)
    sdf = vv.SkeletonSDF(tree, spacing=0.5)
    smesh = sdf_mesh(sdf)
    return tree, conv, smesh, compare_surface(conv, tree, min_radius=0.75), \
        compare_surface(smesh, tree, min_radius=0.75)


def test_sample_median_distance(sample_at_half_mm):
    tree, conv, smesh, rc, rs = sample_at_half_mm
    assert rc["n_vertices"] > 10000 and rs["n_vertices"] > 10000
    assert rc["abs_median"] < 0.1      # the bound (measured 0.031 mm)
    assert rs["abs_median"] < 0.1      # (measured 0.003 mm)
    assert rc["edges_covered"] > 0.95 and rs["edges_covered"] > 0.95
    # radius fidelity on resolved straight parts (r >= 1.5 voxels)
    assert rc["radius_edges"] > 20
    assert abs(rc["radius_rel_error_mean"]) < 0.01
    assert abs(rs["radius_rel_error_mean"]) < 0.02


def test_sample_bulges_reported(sample_at_half_mm):
    """Bulges at bifurcations are measured: finite, and the convolution surface bulges."""
    tree, conv, smesh, rc, rs = sample_at_half_mm
    for r in (rc, rs):
        assert r["bulge_nodes"] >= 0.8 * len(branch_nodes(tree))
        for k in ("bulge_median", "bulge_max", "bulge_mean", "bulge_rel_median", "cap_median"):
            assert np.isfinite(r[k]), k
        assert len(r["bulge_heights"]) == r["bulge_nodes"]
        assert len(r["distance"]) == r["n_vertices"]
    assert rc["bulge_median"] > 0 and rc["bulge_max"] > rc["bulge_median"]
    # blending of kernels bulges outwards; the SDF's surface stays within about a voxel
    assert rc["bulge_median"] > 2 * rs["bulge_median"]
    assert rs["bulge_max"] < 0.5
    # open ends of a convolution surface are shortened (negative cap distances)
    assert rc["cap_median"] < 0
    table = format_comparison({"convolution": rc, "sdf": rs})
    assert "bulge median" in table and "convolution" in table.splitlines()[0]


def test_sdf_mesh_segment(sample_at_half_mm):
    tree, conv, smesh, rc, rs = sample_at_half_mm
    seg = np.asarray(smesh.point_data["segment"])
    assert (seg == rs["segment"]).mean() > 0.9


def test_compare_command(tmp_path):
    tree = vv.samples.liver_tree(n_edges=60, seed=1)
    path = tmp_path / "t.swc"
    vv.write_tree(tree, path)
    text = compare_command(path, resolution=64, write_prefix=tmp_path / "out")
    assert "convolution" in text and "sdf" in text and "|d| median" in text
    import pyvista as pv
    for name in ("convolution", "sdf"):
        mesh = pv.read(tmp_path / f"out_{name}.vtp")
        assert mesh.n_points > 0
        for arr in ("error", "segment", "Radius"):
            assert arr in mesh.point_data


@pytest.mark.parametrize("n_edges, resolution", [(300, 96), (1000, 200)])
def test_device_binning_matches_the_host_reference(n_edges, resolution):
    """The cell lists binned on the device hold every entry of the numpy reference
    (``_bin``), in its order, plus at most a few at the threshold's float32 margin, and the
    field built from them is bit for bit the field built from the reference's lists."""
    import pyopencl as cl

    from vesselvtk import convolution as C
    from vesselvtk.cl import get_runtime, nd_range

    rt = get_runtime()
    prg = rt.program("convolution.cl")
    tree = vv.samples.liver_tree(n_edges=n_edges, seed=4)
    a, b, r, edge = convolution_segments(tree)
    rc = cutoff_radius(r, 0.5, 1e-3)
    origin, h, dims = C._grid(a, b, r, resolution, None, None)
    cells, counts, lists = C._bin(a, b, rc, origin, h, dims)
    thr = (rc + 1.5 * float(np.linalg.norm(h))) * (1 + 1e-5) + 1e-4 * float(h[0])
    rec = C._records(a, b, r, edge, origin, rc, thr)
    mf = cl.mem_flags

    def up(x):
        return cl.Buffer(rt.context, mf.READ_ONLY | mf.COPY_HOST_PTR,
                         hostbuf=np.ascontiguousarray(x))

    rec_buf = up(rec)
    c2, n2, lists_buf, _, ev = C._bin_on_device(rt, prg, rec_buf, a, b, thr, origin, h, dims)
    l2 = np.empty(int(n2.sum()), np.int32)
    cl.enqueue_copy(rt.queue, l2, lists_buf, wait_for=[ev[-1]])
    assert np.array_equal(c2[:, :3], cells[:, :3])
    extra = 0
    for (cx, cy, cz, s0), n0, s1, n1 in zip(cells, counts, c2[:, 3], n2):
        ref, dev = lists[s0:s0 + n0], l2[s1:s1 + n1]
        assert np.all(np.diff(dev) > 0) and np.isin(ref, dev).all()
        extra += n1 - n0
    assert extra <= 1e-3 * len(lists)

    def field(cl_cells, cl_counts, cl_lists):
        nvox = dims[0] * dims[1] * dims[2]
        out = cl.Buffer(rt.context, mf.READ_WRITE, 4 * nvox)
        cl.enqueue_fill_buffer(rt.queue, out, np.float32(0), 0, 4 * nvox)
        rt.kernel(prg, "conv_field")(
            rt.queue, *nd_range((4 * len(cells),)), rec_buf, cl_cells, cl_counts, cl_lists,
            np.int32(len(cells)), np.int32(dims[0]), np.int32(dims[1]),
            *(np.float32(v) for v in h), out)
        f = np.empty(nvox, np.float32)
        cl.enqueue_copy(rt.queue, f, out)
        return f

    f_ref = field(up(cells), up(counts), up(lists))
    f_dev = field(up(c2), up(n2), lists_buf)
    assert f_ref.max() > 0.5 and np.array_equal(f_ref, f_dev)


def test_too_fine_a_grid_is_refused_before_allocating():
    tree = vv.samples.liver_tree(n_edges=60, seed=1)
    with pytest.raises(MemoryError, match=r"convolution grid \(\d+, \d+, \d+\) needs [\d.]+ GiB"):
        convolution_surface(tree, spacing=0.01)


def test_a_tree_of_zero_length_edges_is_refused():
    tree = vv.VesselTree([[1, 2, 3], [1, 2, 3]], [1.0, 1.0], [-1, 0])
    with pytest.raises(ValueError, match="every edge of the tree has zero length"):
        convolution_surface(tree)


def test_thin_vessels_lost_by_the_convolution_surface_are_counted():
    # edges thinner than the voxel that get no vertex: one warning with their count, as the
    # SDF mesh says, pointing at the caller; none where the grid resolves every vessel
    import warnings

    from vesselvtk.geometry import tree_segments, vanished_thin_edges

    tree = vv.VesselTree([[0, 0, 0], [10, 0, 0], [20, 0, 0], [30, 0, 0], [30, 6, 0]],
                         [2.0, 2.0, 0.15, 0.15, 0.15], [-1, 0, 1, 2, 3])
    tim = {}
    with pytest.warns(UserWarning, match="edges have no surface in the convolution mesh") as rec:
        mesh = convolution_surface(tree, resolution=32, timings=tim)
    lost = vanished_thin_edges(tree_segments(tree), mesh.point_data["segment"], tim["spacing"])
    assert lost.size >= 1 and str(rec[0].message).startswith(f"{lost.size} of 4 edges")
    assert rec[0].filename == __file__
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fine = convolution_surface(tree, spacing=0.1)
    assert set(np.unique(fine.point_data["segment"]).tolist()) == {1, 2, 3, 4}
