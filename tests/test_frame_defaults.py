"""FramePipeline with the library's defaults (issue 18): the period from the screen-space rule
(at least 8 px at the focal point, per frame) and the quality of both U and V on random views
of random trees, through a plain ``FramePipeline(sdf, size)`` as a user would call it.

Measured as ``tests/test_ssp.py`` ``quality()`` does (sign-aligned central differences,
interior pixels), for V too: the mean angle of grad V to the guide's normal and the CV of V's
world period.
"""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from sdf_trees import random_tree
from ssp_quality import quality_uv

SIZE = (256, 256)


def frame_arrays(img, size):
    W, H = size
    g = {k: np.asarray(img.point_data[k]).reshape(H, W, -1) for k in ("position", "normal", "guide")}
    g["mask"] = np.asarray(img.point_data["mask"]).reshape(H, W) > 0
    U = np.asarray(img.point_data["U"]).reshape(H, W)
    V = np.asarray(img.point_data["V"]).reshape(H, W)
    return g, U, V


def _trees():
    import vesselvtk as vv

    return {"random 80 nodes seed 1": random_tree(80, seed=1),
            "random 150 nodes seed 7": random_tree(150, seed=7, r_root=3.0),
            "liver 300 edges": vv.samples.liver_tree(n_edges=300)}


def _views(seed, n=2):
    rng = np.random.default_rng(seed)
    return [(float(rng.uniform(0, 360)), float(rng.uniform(-60, 60)), float(rng.choice([1.0, 2.5])))
            for _ in range(n)]


def default_quality(tree, view, size=SIZE, frames=3, resolution=96):
    """quality_uv of a plain ``FramePipeline(sdf, size)`` (library defaults) after ``frames``
    frames of the same view (reprojection on); returns (period, period px, quality)."""
    import vesselvtk as vv
    from vesselvtk.camera import default_camera
    from vesselvtk.render.frame import FramePipeline

    sdf = vv.SkeletonSDF(tree, resolution=resolution)
    az, el, zoom = view
    cam = default_camera(tree.surface_bounds, size, azimuth=az, elevation=el, zoom=zoom)
    fp = FramePipeline(sdf, size)
    for _ in range(frames):
        img = fp.render(cam)
    g, U, V = frame_arrays(img, size)
    return fp.period, fp.period / cam.focal_footprint(), quality_uv(g, cam, U, V)


@pytest.fixture(scope="module")
def trees():
    return _trees()


def test_default_period_is_the_screen_rule(trees):
    """No period given: at least 8 px at the focal point, per frame, and the median-radius rule
    where that is larger (a close view)."""
    import vesselvtk as vv
    from vesselvtk.camera import default_camera
    from vesselvtk.render.frame import FramePipeline
    from vesselvtk.render.ssp import screen_period

    tree = trees["random 80 nodes seed 1"]
    sdf = vv.SkeletonSDF(tree, resolution=48)
    fp = FramePipeline(sdf, (96, 96), pattern=None)
    far = default_camera(tree.surface_bounds, (96, 96))
    fp.render(far, readback=False)
    assert fp.period == pytest.approx(screen_period(far, tree), rel=1e-9)
    assert fp.period / far.focal_footprint() == pytest.approx(8.0, rel=1e-6)
    # rotating about the focal point keeps it exactly (the reprojected phases stay valid)
    first = fp.period
    for az in (1.0, 2.0, 3.0):
        fp.render(default_camera(tree.surface_bounds, (96, 96), azimuth=az), readback=False)
        assert fp.period == first
    # zooming in 4x: 8 px is now a quarter of the former period, so the period follows
    near = default_camera(tree.surface_bounds, (96, 96), zoom=4.0)
    fp.render(near, readback=False)
    assert fp.period == pytest.approx(screen_period(near, tree), rel=1e-9)
    assert fp.period / near.focal_footprint() >= 8.0 - 1e-6
    # a small zoom keeps the period (hysteresis: the reprojected phases stay valid)
    before = fp.period
    fp.render(default_camera(tree.surface_bounds, (96, 96), zoom=4.2), readback=False)
    assert fp.period == before
    # an explicit period is kept whatever the view
    fixed = FramePipeline(sdf, (96, 96), period=0.7, pattern=None)
    fixed.render(far, readback=False)
    assert fixed.period == 0.7
    with pytest.raises(ValueError, match="period must be a positive"):
        FramePipeline(sdf, (96, 96), period=-1.0)
    with pytest.raises(ValueError, match="period_pixels"):
        FramePipeline(sdf, (96, 96), period_pixels=-2)


@pytest.mark.parametrize("name", ["random 80 nodes seed 1", "random 150 nodes seed 7",
                                  "liver 300 edges"])
def test_default_quality_random_views(trees, name):
    """The issue's standard for U and V with the library's defaults on random views: mean
    angle of grad U to the guide and of grad V to its normal under 10 deg, world-period CV
    of both under 0.25 where the period is defined (away from the field's singularities,
    and, alone, without the under 1 % of pixels whose local period exceeds 3 medians),
    the measured period that of the pipeline."""
    tree = trees[name]
    for view in _views(zlib.crc32(name.encode())):
        per, px, q = default_quality(tree, view)
        print(f"{name}, view az/el/zoom {view[0]:.0f}/{view[1]:.0f}/{view[2]}: period "
              f"{per:.3f} ({px:.1f} px): " + ", ".join(
                  f"{f} {q['angle_' + f]:.1f} deg CV {q['cv_' + f]:.3f} (regular "
                  f"{q['cv_reg_' + f]:.3f}, {100 * q['dropped_' + f]:.1f} % dropped; "
                  f"{q['cv_trim_' + f]:.3f} without the {100 * q['trimmed_' + f]:.2f} % "
                  f"over 3 medians)"
                  for f in "UV") + f", {q['pixels']} px")
        assert px >= 8.0 - 1e-6
        assert q["pixels"] > 300
        assert q["angle_U"] < 10.0 and q["angle_V"] < 10.0
        assert q["cv_reg_U"] < 0.25 and q["cv_reg_V"] < 0.25
        assert q["dropped_U"] < 0.1 and q["dropped_V"] < 0.1
        # the plain CV is that of every pixel; a handful (under 1 %) where the phase's
        # gradient vanishes (local period over 3 medians, up to ~100) decide it alone
        assert q["cv_trim_U"] < 0.25 and q["cv_trim_V"] < 0.25
        assert q["trimmed_U"] < 0.01 and q["trimmed_V"] < 0.01
        assert q["period_U"] == pytest.approx(per, rel=0.15)
        assert q["period_V"] == pytest.approx(per, rel=0.15)


def test_l_p_is_the_paper_name_of_lp():
    import vesselvtk as vv
    tree = vv.VesselTree([[-5, 0, 0], [5, 0, 0]], [1.0, 1.0], [-1, 0])
    sdf = vv.SkeletonSDF(tree, resolution=32)
    assert vv.FramePipeline(sdf, size=(32, 32), l_p=2).lp == 2
    with pytest.raises(ValueError, match="give lp or l_p, not both"):
        vv.FramePipeline(sdf, size=(32, 32), lp=1, l_p=2)


def test_read_assembles_on_the_device_and_keeps_results():
    """FramePipeline.read: the arrays come from one device pass into mapped buffers; a kept
    result is never overwritten by the next frame, a dropped one's memory is reused, and
    the values are those of the buffers (mask = every hit, U and V split from the pairs,
    positions in world coordinates)."""
    import pyopencl as cl
    import vesselvtk as vv
    from vesselvtk.camera import default_camera
    from vesselvtk.render.frame import FramePipeline

    tree = vv.samples.liver_tree(n_edges=120)
    sdf = vv.SkeletonSDF(tree, resolution=64)
    fp = FramePipeline(sdf, (96, 64))
    cams = [default_camera(tree.surface_bounds, (96, 64), azimuth=a) for a in (0, 30, 60)]
    first = fp.render(cams[0])
    keep = {k: np.array(first.point_data[k]) for k in first.point_data.keys()}
    second = fp.render(cams[1])
    for k, v in keep.items():       # the first frame's arrays are untouched
        assert np.array_equal(np.asarray(first.point_data[k]), v, equal_nan=True), k
    n = 96 * 64
    seg = np.empty(n, np.int32)
    uv = np.empty((n, 2), np.float32)
    pos = np.empty((n, 3), np.float32)
    cl.enqueue_copy(fp.queue, seg, fp.tracer.buffers["segment"])
    cl.enqueue_copy(fp.queue, uv, fp.ssp.uv_buffer)
    cl.enqueue_copy(fp.queue, pos, fp.buffers["position"], is_blocking=True)
    pd = second.point_data
    assert np.array_equal(pd["segment"], seg)
    assert np.array_equal(pd["mask"], (seg != -1).astype(np.uint8))
    assert np.array_equal(pd["U"], uv[:, 0]) and np.array_equal(pd["V"], uv[:, 1])
    assert np.allclose(pd["position"], pos + sdf.origin.astype(np.float32))
    assert pd["rgba"].shape == (n, 4) and pd["normal"].shape == (n, 3)
    del first, keep, pd
    third = fp.render(cams[2], arrays=("U", "segment", "U"))
    assert sorted(third.point_data.keys()) == ["U", "segment"]


@pytest.mark.parametrize("size", [(100, 37), (16, 9), (160, 64)])
def test_background_unprojection_equals_numpy(size):
    """S4's bg_unproject (16 lanes a work-item, per pixel at the rows' ends): the background
    pixels' positions are the reconstructed depth unprojected and their normals the cross
    product of central differences turned to the eye, as render.background's numpy
    functions (interior pixels: the border's one-sided differences are scaled otherwise)."""
    import pyopencl as cl
    import vesselvtk as vv
    from vesselvtk.camera import default_camera
    from vesselvtk.render.background import background_normals, unproject_depth
    from vesselvtk.render.frame import FramePipeline

    tree = vv.samples.liver_tree(n_edges=80)
    sdf = vv.SkeletonSDF(tree, resolution=48)
    fp = FramePipeline(sdf, size, pattern=None)
    cam = default_camera(tree.surface_bounds, size, azimuth=25.0, elevation=15.0)
    fp.render(cam, readback=False)
    w, h = size
    n = w * h
    full = np.empty(n, np.float32)
    seg = np.empty(n, np.int32)
    pos = np.empty((n, 3), np.float32)
    nrm = np.empty((n, 3), np.float32)
    for a, b in ((full, fp.buffers["full_depth"]), (seg, fp.tracer.buffers["segment"]),
                 (pos, fp.buffers["position"]), (nrm, fp.buffers["normal"])):
        cl.enqueue_copy(fp.queue, a, b)
    fp.queue.finish()
    world = unproject_depth(full.reshape(h, w).astype(np.float64), fp.camera)
    ref_n = background_normals(world, fp.camera)
    bg = (seg.reshape(h, w) == -1)
    bg[0, :] = bg[-1, :] = bg[:, 0] = bg[:, -1] = False
    assert bg.sum() > 0.2 * n
    scale = float(np.ptp(np.asarray(sdf.bounds).reshape(3, 2), axis=1).max())
    got = pos.reshape(h, w, 3)[bg] + sdf.origin
    assert np.abs(got - world[bg]).max() < 1e-4 * scale
    dots = np.einsum("ij,ij->i", nrm.reshape(h, w, 3)[bg], ref_n[bg])
    assert np.percentile(dots, 1) > 0.999
