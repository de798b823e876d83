"""SkeletonSDF (OpenCL) against the numpy float64 oracle ``exact_sdf``."""

import os

import numpy as np
import pytest

from sdf_trees import BRAVA, duck_tree, load_swc, make_tree, random_tree

from vesselvtk.render.trace import trace as vv_trace
from vesselvtk.errors import TreeError
from vesselvtk.geometry import _pair_distance, exact_sdf, tree_segments

pytest.importorskip("pyopencl")
from vesselvtk.sdf import SkeletonSDF, VolumeTooLargeError  # noqa: E402

TOL = 1e-4
FAR_BOUND = 7.0  # proven: exact - sdf <= 7 voxel diagonals outside the exact region


def _second_gap(tree, pts, seg):
    """Distance gap between the best and the second-best edge at each point."""
    a, b, ra, rb, ids = tree_segments(tree)
    d = b - a
    s = np.linalg.norm(d, axis=1)
    gaps = np.empty(len(pts))
    for i0 in range(0, len(pts), 2000):
        q = pts[i0:i0 + 2000]
        v = _pair_distance(q[:, None] - a[None], d[None], s[None], ra[None], rb[None])
        v.sort(axis=1)
        gaps[i0:i0 + 2000] = v[:, 1] - v[:, 0] if v.shape[1] > 1 else np.inf
    return gaps


def check(sdf, tree, subset=None):
    """Assert every accuracy property on all voxels (or a subset); return far-field stats."""
    vol = sdf.volume
    got = np.asarray(vol.point_data["sdf"], np.float64)
    gseg = np.asarray(vol.point_data["segment"])
    pts = sdf.points()
    if subset is not None:
        got, gseg, pts = got[subset], gseg[subset], pts[subset]
    ref, rseg = exact_sdf(tree, pts)
    band = np.abs(ref) < sdf.band
    err = got - ref
    clear = np.abs(ref) > 1e-5                           # voxels on the surface: either sign
    bad = clear & (np.sign(got) != np.sign(ref))
    assert not bad.any(), f"{bad.sum()} sign errors"
    if band.any():
        assert np.abs(err[band]).max() <= TOL, np.abs(err[band]).max()
    inside = ref < 0
    if inside.any():
        assert np.abs(err[inside]).max() <= TOL      # |sdf| <= |exact| + tol inside (exact there)
    assert err.max() <= TOL                              # conservative everywhere
    under = -err[~band] / sdf.voxel_diagonal if (~band).any() else np.zeros(1)
    assert under.max() <= FAR_BOUND + 1e-3
    # nearest edge where it is unique by more than the tolerance
    cand = np.flatnonzero(band & (gseg != rseg))
    if cand.size:
        gaps = _second_gap(tree, pts[cand], rseg[cand])
        assert np.all(gaps <= TOL), gaps.max()
    return under.max(), float(np.median(under))


@pytest.fixture(scope="module")
def small_tree():
    return random_tree(60, seed=0)


def test_small_tree_full_grid(small_tree):
    sdf = SkeletonSDF(small_tree, resolution=48)
    worst, med = check(sdf, small_tree)
    assert worst > 0          # the far field is really a bound, not exact
    t = sdf.timings
    assert set(t) >= {"bin_count", "scan", "bin_fill", "edt", "refine", "total"}


@pytest.mark.parametrize("seed", [1, 2])
def test_random_trees_unaligned_dims(seed):
    tree = random_tree(30, seed=seed, step=(0.5, 5.0))
    sdf = SkeletonSDF(tree, dims=(37, 29, 23))          # rows not a multiple of 4
    assert sdf.volume.dimensions == (37, 29, 23)
    check(sdf, tree)


def test_single_edge_and_spacing():
    tree = make_tree([[0, 0, 0], [10, 0, 0]], [2.0, 1.0], [-1, 0])
    sdf = SkeletonSDF(tree, spacing=0.4)
    assert np.allclose(sdf.spacing, 0.4)
    check(sdf, tree)
    assert set(np.unique(sdf.volume.point_data["segment"])) == {1}


def test_degenerate_edges_and_zero_radii():
    # zero-length edge, contained sphere, internally tangent, radius-0 tips
    pts = [[0, 0, 0], [0, 0, 0], [1, 0, 0], [2, 0, 0], [8, 3, 0], [8, 3, 0], [12, 6, 1]]
    rad = [3.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0]
    par = [-1, 0, 0, 0, 3, 4, 5]
    tree = duck_tree(pts, rad, par)
    sdf = SkeletonSDF(tree, resolution=40)
    check(sdf, tree)


def test_far_offset_precision(small_tree):
    off = np.array([1e5, -2e5, 1e5])
    moved = duck_tree(np.asarray(small_tree.points) + off, small_tree.radii, small_tree.parents)
    a = SkeletonSDF(small_tree, resolution=40)
    b = SkeletonSDF(moved, resolution=40)
    assert np.allclose(b.origin - a.origin, off)
    assert np.abs(np.asarray(a.volume["sdf"]) - np.asarray(b.volume["sdf"])).max() <= 1e-4
    check(b, moved, subset=np.arange(0, b.n_voxels, 7))


def test_anisotropic_dims_and_bounds(small_tree):
    lo = np.asarray(small_tree.points).min(0) - 3
    hi = np.asarray(small_tree.points).max(0) + 3
    bounds = tuple(np.ravel(np.stack([lo, hi], 1)))
    sdf = SkeletonSDF(small_tree, dims=(40, 24, 33), bounds=bounds)
    assert np.allclose(sdf.bounds, bounds)
    assert not np.allclose(sdf.spacing, sdf.spacing[0])
    check(sdf, small_tree)


def test_bounds_cutting_the_tree(small_tree):
    # the surface leaves the grid: the far field must stay conservative
    lo = np.asarray(small_tree.points).min(0)
    hi = np.asarray(small_tree.points).max(0)
    mid = 0.5 * (lo + hi)
    bounds = tuple(np.ravel(np.stack([lo + 0.3 * (mid - lo), hi - 0.3 * (hi - mid)], 1)))
    sdf = SkeletonSDF(small_tree, resolution=36, bounds=bounds)
    assert sdf._outside
    check(sdf, small_tree)


def test_reference_image(small_tree):
    import pyvista as pv
    ref = pv.ImageData(dimensions=(30, 20, 25), spacing=(1.5, 1.2, 1.0),
                       origin=tuple(np.asarray(small_tree.points).min(0) - 2))
    sdf = SkeletonSDF(small_tree, reference_image=ref)
    vol = sdf.volume
    assert vol.dimensions == ref.dimensions
    assert np.allclose(vol.spacing, ref.spacing) and np.allclose(vol.origin, ref.origin)
    check(sdf, small_tree)


def test_volume_is_a_copy_and_saved(small_tree, tmp_path):
    """`sdf.volume` hands out a copy: changing it changes neither the SDF's later volumes
    nor what the tracer reads."""
    import pyvista as pv
    sdf = SkeletonSDF(small_tree, resolution=32)
    vol = sdf.volume
    before = np.array(vol.point_data["sdf"])
    vol.point_data["sdf"][:] = 99.0
    vol.point_data["extra"] = np.zeros(vol.n_points)
    vol.origin = (1.0, 2.0, 3.0)
    again = sdf.volume
    assert again is not vol and "extra" not in again.point_data
    assert np.array_equal(np.asarray(again.point_data["sdf"]), before)
    assert np.allclose(again.origin, sdf.origin)
    vol = again
    assert vol.point_data["sdf"].dtype == np.float32
    assert vol.point_data["segment"].dtype == np.int32
    assert set(np.unique(vol.point_data["segment"])) <= set(np.asarray(small_tree.parents).nonzero()[0]) | set(range(1, 60))
    out = sdf.save(tmp_path / "x.vti")
    back = pv.read(out)
    assert np.array_equal(back.point_data["sdf"], vol.point_data["sdf"])
    assert np.array_equal(back.point_data["segment"], vol.point_data["segment"])
    assert np.allclose(back.origin, vol.origin)


def _assert_exact_distance(sdf, tree, pts):
    """``sdf.distance`` equals the float64 exact distance at ``pts``, and its segment is
    the exact one or ties with it."""
    d, seg = sdf.distance(pts, return_segment=True)
    ref, rseg = exact_sdf(tree, pts)
    assert np.abs(d - ref).max() <= TOL
    mism = np.flatnonzero(seg != rseg)
    if mism.size:
        assert np.all(_second_gap(tree, pts[mism], rseg[mism]) <= TOL)


def test_distance_queries(small_tree):
    sdf = SkeletonSDF(small_tree, resolution=40)
    rng = np.random.default_rng(4)
    lo, hi = np.asarray(small_tree.points).min(0), np.asarray(small_tree.points).max(0)
    pts = np.concatenate([rng.uniform(lo - 15, hi + 15, (3000, 3)),          # many outside
                          np.asarray(small_tree.points) + rng.normal(size=(60, 3))])
    _assert_exact_distance(sdf, small_tree, pts)
    assert sdf.distance(pts[:1]).shape == (1,)


def test_no_edges():
    with pytest.raises(TreeError, match="no edges"):
        SkeletonSDF(duck_tree([[0, 0, 0]], [1.0], [-1]))
    with pytest.raises(ValueError, match="no edges"):
        SkeletonSDF(duck_tree(np.zeros((0, 3)), [], []))


def test_memory_refusal(small_tree):
    with pytest.raises(VolumeTooLargeError, match=r"needs \d+\.\d GiB") as err:
        SkeletonSDF(small_tree, resolution=20000)
    assert isinstance(err.value, MemoryError) and isinstance(err.value, ValueError)


def test_bad_grid_arguments(small_tree):
    import pyvista as pv
    with pytest.raises(ValueError, match="resolution must be at least 7, got 2"):
        SkeletonSDF(small_tree, resolution=2)
    with pytest.raises(ValueError, match="spacing must be positive, got -1.0"):
        SkeletonSDF(small_tree, spacing=-1.0)
    with pytest.raises(ValueError, match="reference_image excludes dims"):
        SkeletonSDF(small_tree, reference_image=pv.ImageData(dimensions=(4, 4, 4)), dims=(8, 8, 8))


def _sample_tree(n):
    try:
        import vesselvtk as vv
        return vv.samples.liver_tree(n_edges=n, seed=0)
    except Exception as exc:  # noqa: BLE001
        pytest.skip(f"vesselvtk.samples not available: {exc}")


def _subset(sdf, rng, n_band=6000, n_far=3000):
    """Voxel indices: a sample of those near the surface (cheap test: the kernel's value)
    and random ones."""
    v = np.asarray(sdf.volume["sdf"])
    near = np.flatnonzero(np.abs(v) < 1.5 * sdf.band)
    near = rng.choice(near, min(n_band, near.size), replace=False)
    far = rng.choice(sdf.n_voxels, n_far, replace=False)
    return np.unique(np.concatenate([near, far]))


def test_sample_liver_tree():
    tree = _sample_tree(1000)
    sdf = SkeletonSDF(tree, resolution=64)
    worst, med = check(sdf, tree, subset=_subset(sdf, np.random.default_rng(0)))
    assert worst <= FAR_BOUND


def test_brava_tree():
    if not BRAVA.is_file():
        pytest.skip(f"{BRAVA} not found")
    tree = load_swc(BRAVA)
    sdf = SkeletonSDF(tree, resolution=64)
    check(sdf, tree, subset=_subset(sdf, np.random.default_rng(1), n_band=4000, n_far=2000))


def test_runtime_devices_and_errors(monkeypatch):
    from vesselvtk import cl
    names = cl.list_devices()
    assert names and all(isinstance(n, str) for n in names)
    rt = cl.get_runtime()
    assert cl.get_runtime() is rt                     # one per process
    with pytest.raises(cl.KernelBuildError, match="error"):
        rt.build("__kernel void broken(__global float* x) { x[0] = undefined_name; }")
    prg = rt.program("sdf.cl", ["-DVV_TEST_CACHE"])
    assert rt.program("sdf.cl", ["-DVV_TEST_CACHE"]) is prg
    monkeypatch.setenv("VESSELVTK_DEVICE", "no-such-device-xyz")
    with pytest.raises(RuntimeError, match="no OpenCL device matches"):
        cl.get_runtime()
    dev = rt.device.name.split()[0][:6]
    monkeypatch.setenv("VESSELVTK_DEVICE", dev)
    assert cl.get_runtime() is rt


def test_no_platform_message(monkeypatch):
    import pyopencl
    from vesselvtk.cl import runtime
    monkeypatch.setattr(pyopencl, "get_platforms", lambda: [])
    with pytest.raises(RuntimeError, match="pip install pocl-binary-distribution"):
        runtime.list_devices()


def test_portable_kernel_path(small_tree, monkeypatch):
    """The plain OpenCL C path (GPUs: sqrt, atomic_inc, vstore16) gives the same field."""
    monkeypatch.setenv("VESSELVTK_CL_PORTABLE", "1")
    sdf = SkeletonSDF(small_tree, dims=(45, 30, 26))
    assert not sdf.runtime.is_pocl
    check(sdf, small_tree)


def test_zero_copy_volume_and_peak_memory(tmp_path):
    """The volume is a copy of the device memory (changing it cannot change the SDF the
    tracer reads); peak memory of a 256^3-class build with that copy stays below 3x the
    output volume (measured in a fresh process)."""
    import subprocess
    import sys
    import textwrap
    code = textwrap.dedent("""
        import resource, sys, numpy as np
        sys.path.insert(0, %r)
        from sdf_trees import random_tree
        from vesselvtk.sdf import SkeletonSDF
        tree = random_tree(200, seed=7)
        SkeletonSDF(tree, resolution=24).volume        # imports, kernel builds
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        sdf = SkeletonSDF(tree, resolution=224)
        vol = sdf.volume
        after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        out = 8 * sdf.n_voxels
        shared = np.shares_memory(vol.point_data["sdf"], sdf._host[0]) if sdf.runtime.is_cpu else False
        vol.point_data["sdf"][:] = 0
        print(after - before, out, int(shared) + 2 * int(float(sdf.volume["sdf"].min()) < 0))
    """) % str(os.path.dirname(__file__))
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         cwd=os.path.dirname(os.path.dirname(__file__)))
    assert res.returncode == 0, res.stderr[-2000:]
    grow, out, flags = (int(v) for v in res.stdout.split()[-3:])
    assert flags == 2                       # not shared; the SDF unchanged by the change
    assert grow <= 3 * out, (grow / out)


def test_volume_outlives_its_builder(small_tree):
    """`vol = SkeletonSDF(tree).volume`: the image keeps its memory after the builder dies."""
    import gc
    ref = np.array(SkeletonSDF(small_tree, resolution=40).volume["sdf"])
    vol = SkeletonSDF(small_tree, resolution=40).volume
    gc.collect()
    junk = [SkeletonSDF(small_tree, resolution=40).finish() for _ in range(3)]  # reuse memory
    junk += [np.full(len(ref), 7.0, np.float32) for _ in range(3)]
    assert np.array_equal(np.asarray(vol["sdf"]), ref)
    del junk
    # a builder dropped while its kernels still run must not crash or corrupt anything
    for _ in range(3):
        SkeletonSDF(small_tree, resolution=64)
    gc.collect()


def test_property_random_small_trees():
    """Hypothesis: any small tree (radii 0, coincident nodes, contained spheres) and any
    small grid keep every accuracy property."""
    hyp = pytest.importorskip("hypothesis")
    from hypothesis import strategies as st

    @hyp.settings(max_examples=40, deadline=None, derandomize=True)
    @hyp.given(n=st.integers(2, 7), seed=st.integers(0, 10**6),
               dims=st.tuples(st.integers(6, 26), st.integers(6, 26), st.integers(6, 26)),
               snap=st.booleans())
    def run(n, seed, dims, snap):
        rng = np.random.default_rng(seed)
        pts = rng.uniform(-6, 6, (n, 3))
        if snap:                                  # coincident / grid-aligned nodes
            pts = np.round(pts)
            pts[-1] = pts[0]
        rad = rng.choice([0.0, 0.3, 1.0, 2.5], n) * rng.uniform(0.5, 1.0, n)
        par = np.array([-1] + [int(rng.integers(0, i)) for i in range(1, n)])
        tree = duck_tree(pts, rad, par)
        check(SkeletonSDF(tree, dims=dims), tree)

    run()


def test_distance_queries_offset_and_far_points(small_tree):
    off = np.array([1e5, 2e5, -1e5])
    moved = duck_tree(np.asarray(small_tree.points) + off, small_tree.radii, small_tree.parents)
    sdf = SkeletonSDF(moved, resolution=32)
    rng = np.random.default_rng(9)
    lo, hi = np.asarray(moved.points).min(0), np.asarray(moved.points).max(0)
    pts = np.concatenate([rng.uniform(lo - 5, hi + 5, (800, 3)),
                          rng.uniform(lo - 200, hi + 200, (200, 3)),      # device brute force
                          lo + rng.normal(size=(20, 3)) * 1e4])          # numpy float64
    _assert_exact_distance(sdf, moved, pts)


def test_scan_variants_agree(small_tree, monkeypatch):
    """pyopencl.scan (GPUs) and the one-work-item device scan (CPUs, or without mako) give
    the same offsets, and the SDF built with either is the same."""
    pytest.importorskip("mako")
    import pyopencl.array as cla
    a = SkeletonSDF(small_tree, resolution=32)           # the CPU device: the serial scan
    rt = a.runtime
    counts = cla.to_device(rt.queue, np.random.default_rng(0).integers(0, 50, 5000)
                           .astype(np.uint32))
    serial = cla.empty(rt.queue, 5000, np.uint32)
    rt.exclusive_scan(counts, serial, 5000).wait()
    monkeypatch.setattr(rt, "_scan", None)
    monkeypatch.setattr(rt, "is_cpu", False)          # take the GPU branch for the scan
    generic = cla.empty(rt.queue, 5000, np.uint32)
    rt.exclusive_scan(counts, generic, 5000).wait()
    assert rt._scan                                   # pyopencl.scan was used
    expect = np.concatenate([[0], np.cumsum(counts.get())[:-1]])
    assert np.array_equal(serial.get(), expect) and np.array_equal(generic.get(), expect)
    b = SkeletonSDF(small_tree, resolution=32)
    assert np.array_equal(a._cells.offsets_array(), b._cells.offsets_array())
    assert np.array_equal(np.asarray(a.volume["sdf"]), np.asarray(b.volume["sdf"]))


def test_to_mesh_exports(tmp_path):
    import pyvista as pv

    import vesselvtk as vv

    tree = vv.VesselTree([[0, 0, 0], [10, 0, 0], [15, 5, 0]], [2.0, 1.5, 1.0], [-1, 0, 1])
    mesh = SkeletonSDF(tree, resolution=48).to_mesh()
    assert mesh.n_cells > 0 and set(np.unique(mesh.point_data["segment"])) <= {1, 2}
    d, _ = vv.exact_sdf(tree, mesh.points)
    assert np.median(np.abs(d)) < 0.05
    for suffix in (".vtp", ".stl"):
        mesh.save(tmp_path / f"vessels{suffix}")
        assert pv.read(tmp_path / f"vessels{suffix}").n_cells == mesh.n_cells


def test_extent_build_equals_the_whole_build(small_tree):
    """`extent=`: any sub-box of voxels equals the same voxels of the whole build bit for
    bit (sdf and segment), with the volume's origin at the extent's first voxel."""
    full = SkeletonSDF(small_tree, dims=(45, 30, 26))
    F = np.asarray(full.volume["sdf"]).reshape(full.dims[::-1])
    S = np.asarray(full.volume["segment"]).reshape(full.dims[::-1])
    rng = np.random.default_rng(3)
    extents = [(0, 44, 0, 29, 0, 25), (0, 0, 0, 0, 0, 0), (44, 44, 29, 29, 25, 25),
               (15, 31, 3, 6, 7, 7)]
    for _ in range(6):
        lo = [int(rng.integers(0, d)) for d in full.dims]
        hi = [int(rng.integers(lo_, d)) for lo_, d in zip(lo, full.dims)]
        extents.append((lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]))
    for e in extents:
        part = SkeletonSDF(small_tree, dims=(45, 30, 26), extent=e)
        sl = (slice(e[4], e[5] + 1), slice(e[2], e[3] + 1), slice(e[0], e[1] + 1))
        vol = part.volume
        assert vol.dimensions == (e[1] - e[0] + 1, e[3] - e[2] + 1, e[5] - e[4] + 1)
        assert np.allclose(vol.origin, np.asarray(full.origin) + np.array(e[0::2]) * full.spacing)
        assert np.array_equal(np.asarray(vol["sdf"]).reshape(part.out_dims[::-1]), F[sl]), e
        assert np.array_equal(np.asarray(vol["segment"]).reshape(part.out_dims[::-1]), S[sl]), e
    with pytest.raises(ValueError, match="not a voxel range inside the grid"):
        SkeletonSDF(small_tree, dims=(45, 30, 26), extent=(0, 45, 0, 1, 0, 1))
    with pytest.raises(ValueError, match="6 voxel indices"):
        SkeletonSDF(small_tree, dims=(45, 30, 26), extent="all")
    from vesselvtk.camera import default_camera
    with pytest.raises(ValueError, match="holds only the voxels of extent"):
        vv_trace(part, default_camera(small_tree.surface_bounds, (16, 16)), size=(16, 16))
    origin, h, dims = SkeletonSDF.grid_of(small_tree, dims=(45, 30, 26))
    assert dims == full.dims and np.allclose(origin, full.origin) and np.allclose(h, full.spacing)


def test_segment_ties_are_deterministic():
    """Where two edges are at the same float32 distance the kernel names the lower edge id
    (as exact_sdf does), so repeated builds agree voxel for voxel whatever order the cell
    lists were filled in (the list fill is atomic, its order varies)."""
    import vesselvtk as vv
    # a symmetric fork: the root's two children mirror each other across x = 0
    tree = vv.VesselTree([[0, 0, 0], [0, 0, 10], [-6, 0, 18], [6, 0, 18]],
                         [1.5, 1.2, 0.8, 0.8], [-1, 0, 1, 1])
    grid = dict(bounds=(-10, 10, -4, 4, -4, 24), dims=(41, 17, 57))   # x = 0 is a voxel plane
    vols = [np.asarray(SkeletonSDF(tree, **grid).volume["segment"]) for _ in range(4)]
    assert all(np.array_equal(vols[0], v) for v in vols[1:])
    pts = SkeletonSDF(tree, **grid).points()
    on_plane = np.abs(pts[:, 0]) < 1e-9
    d, seg = vv.exact_sdf(tree, pts[on_plane])
    above = pts[on_plane][:, 2] > 18.5          # equidistant from edges 2 and 3 only
    got = vols[0][on_plane][above]
    assert above.sum() > 50
    assert set(np.unique(got)) <= {2, 3}        # the two mirrored edges (float32 decides)
    assert np.all(np.isin(seg[above], [2, 3]))


def test_fit_memory_coarsens_and_still_traces(monkeypatch):
    """A volume that does not fit is refused, or with fit_memory=True built coarser (a
    warning); the default tracer then draws the same vessels (exact from the segments)."""
    import vesselvtk as vv
    from vesselvtk.camera import default_camera
    from vesselvtk.cl import runtime
    tree = vv.samples.liver_tree(n_edges=300)
    ref = SkeletonSDF(tree, resolution=96)
    # a machine with 40 MiB available (and so at most that much free)
    monkeypatch.setattr(runtime, "available_memory", lambda: 40 * 2**20)
    monkeypatch.setattr(runtime, "_free_memory", lambda: 40 * 2**20)
    with pytest.raises(vv.VolumeTooLargeError, match="lower the resolution"):
        SkeletonSDF(tree, resolution=512)
    with pytest.warns(UserWarning, match="twice the spacing instead"):
        coarse = SkeletonSDF(tree, resolution=512, fit_memory=True)
    assert max(coarse.dims) < 512 and coarse.memory_estimate() < 0.8 * 40 * 2**20
    monkeypatch.undo()
    cam = default_camera(tree.surface_bounds, (128, 128), zoom=1.3)
    a = np.asarray(vv_trace(coarse, cam, size=(128, 128))["segment"])
    b = np.asarray(vv_trace(ref, cam, size=(128, 128))["segment"])
    assert (a >= 0).sum() > 500
    assert ((a >= 0) != (b >= 0)).mean() < 0.002       # silhouette pixels at most
