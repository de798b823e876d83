"""Guiding field (seed section 3.5) and the 2D-view background (section 3.4).

Figures measured when these tests were written (PoCL CPU):
* OpenCL vs float64 reference, synthetic 96x64 scene: median angle 0.002 deg, max 0.03 deg.
* traced straight tube (r = 9 px, 160x120, perspective): on its side contour pixels median
  1.6 deg, 95 % 3.4 deg, max 4.2 deg from the projected axis; within 3 px of them the same;
  background neighbour-to-neighbour change: median 0.02 deg, 99 % 4.8 deg (the larger jumps are
  the line field's singular points off the tube ends).
"""

import numpy as np
import pytest

import vesselvtk as vv
from vesselvtk.camera import Camera
from vesselvtk.render.background import background_normals, unproject_depth
from vesselvtk.testing import synthetic_depth
from vesselvtk.render.guiding import (GuidingField, _eigen, contour_pixels, full_positions,
                                      guiding_field, guiding_field_reference)


def _line_angle(f, g):
    """Angle in degrees between line directions (sign ignored)."""
    c = np.abs(np.sum(f * g, axis=-1)) / (np.linalg.norm(f, axis=-1) * np.linalg.norm(g, axis=-1))
    return np.degrees(np.arccos(np.clip(c, 0.0, 1.0)))


@pytest.fixture(scope="module")
def scene():
    depth, mask, cam = synthetic_depth(96, 64)
    pos = unproject_depth(depth, cam)
    nrm = background_normals(pos, cam)
    pos = np.where(mask[..., None], pos, np.nan)
    full = full_positions(depth, mask, pos, cam)
    return depth, mask, cam, nrm, full


@pytest.fixture(scope="module")
def tube():
    from vesselvtk.render.trace import trace

    tree = vv.VesselTree([[-7, -2, 0], [7, 3, 0]], [1.2, 1.2], [-1, 0])
    sdf = vv.SkeletonSDF(tree, resolution=64)
    w, h = 160, 120
    cam = Camera(position=(0, 0, 30), focal_point=(0, 0, 0), clipping_range=(10, 50),
                 size=(w, h))
    g = trace(sdf, cam, size=(w, h))
    d = g.point_data["depth"].reshape(h, w)
    m = g.point_data["mask"].reshape(h, w) > 0
    n = g.point_data["normal"].reshape(h, w, 3)
    p = g.point_data["position"].reshape(h, w, 3)
    f = guiding_field(d, n, p, m, cam)
    x, y, _ = cam.project(tree.points)
    ax = np.array([x[1] - x[0], y[1] - y[0]])
    length = np.linalg.norm(ax)
    ax /= length
    j, i = np.mgrid[0:h, 0:w]
    s = (i - x[0]) * ax[0] + (j - y[0]) * ax[1]
    rpx = 1.2 / (2 * np.tan(np.radians(15)) * 30 / h)
    away = (s > 2 * rpx) & (s < length - 2 * rpx)  # away from the round caps
    c, _ = contour_pixels(d, m, cam, bbox_size=np.linalg.norm(np.ptp(p[m], 0)))
    return dict(depth=d, mask=m, normal=n, position=p, cam=cam, field=f, axis=ax, away=away,
                contour=c)


def test_kernel_equals_reference(scene):
    depth, mask, cam, nrm, full = scene
    f = guiding_field(depth, nrm, full, mask, cam, bbox_size=20.0)
    r, T, w, c = guiding_field_reference(depth, nrm, full, mask, cam, bbox_size=20.0,
                                         return_tensor=True)
    assert f.shape == (64, 96, 2) and f.dtype == np.float32
    assert c.sum() > 100
    ang = _line_angle(f, r)
    assert np.median(ang) < 0.01
    assert ang.max() < 0.5
    # the tensor itself
    gf = GuidingField((96, 64))
    bufs = [gf.upload(np.nan_to_num(a)) for a in (depth, nrm, full, mask.astype(np.float32))]
    gf.run(*bufs, cam, bbox_size=20.0)
    Tk, _ = gf.read_tensor()
    np.testing.assert_allclose(Tk, T, atol=2e-4)


def test_unit_everywhere_and_orientations(scene):
    depth, mask, cam, nrm, full = scene
    f = guiding_field(depth, nrm, full, mask, cam)
    assert np.isfinite(f).all()
    np.testing.assert_allclose(np.linalg.norm(f, axis=-1), 1.0, atol=1e-5)
    g = guiding_field(depth, nrm, full, mask, cam, orientation="normal")
    np.testing.assert_allclose(np.sum(f * g, axis=-1), 0.0, atol=1e-5)


def test_background_positions_filled(scene):
    depth, mask, cam, nrm, full = scene
    pos = np.where(mask[..., None], full, np.nan)
    f1 = guiding_field(depth, nrm, pos, mask, cam, bbox_size=20.0)
    f2 = guiding_field(depth, nrm, full, mask, cam, bbox_size=20.0)
    assert np.median(_line_angle(f1, f2)) < 0.01


def test_tube_parallel_to_contour(tube):
    ang = _line_angle(tube["field"], tube["axis"])
    side = tube["contour"] & tube["away"]
    assert side.sum() > 100
    assert np.median(ang[side]) < 3.0 and np.percentile(ang[side], 95) < 5.0
    assert ang[side].max() < 5.0
    from scipy import ndimage

    near = ndimage.binary_dilation(tube["contour"], iterations=3) & tube["away"]
    assert near.sum() > 3 * side.sum()
    assert np.percentile(ang[near], 95) < 5.0 and ang[near].max() < 5.0


def test_tube_background_smooth(tube):
    f = tube["field"]
    bg = ~tube["mask"]
    th = np.arctan2(f[..., 1], f[..., 0])

    def dang(a, b):
        d = np.abs(a - b) % np.pi
        return np.degrees(np.minimum(d, np.pi - d))

    dx = dang(th[:, 1:], th[:, :-1])[bg[:, 1:] & bg[:, :-1]]
    dy = dang(th[1:], th[:-1])[bg[1:] & bg[:-1]]
    d = np.concatenate([dx, dy])
    assert np.median(d) < 0.5
    assert np.percentile(d, 99) < 6.0
    assert np.mean(d > 20.0) < 0.005


def test_isotropic_fallback_reference():
    T = np.zeros((3, 4, 3))
    T[..., 0] = 1.0                       # direction (1, 0) everywhere
    T[1, 2] = (0.25, 0.0, 0.25)           # isotropic: equal eigenvalues
    T[1, 1] = (0.0, 0.0, 1.0)             # its left neighbour: (0, 1)
    e = _eigen(T, 1e-4)
    np.testing.assert_allclose(e[1, 2], (0.0, 1.0), atol=1e-12)
    np.testing.assert_allclose(e[0, 0], (1.0, 0.0), atol=1e-12)
    assert np.allclose(_eigen(np.zeros((2, 2, 3)), 1e-4), (1.0, 0.0))


def test_isotropic_fallback_kernel():
    import pyopencl as cl

    gf = GuidingField((4, 3), orientation="normal")
    T = np.zeros((3, 4, 3), np.float32)
    T[..., 0] = 1.0
    T[1, 2] = (0.25, 0.0, 0.25)
    T[1, 1] = (0.0, 0.0, 1.0)
    T[0, 3] = 0.0                         # no data, all neighbours (1, 0)
    cl.enqueue_copy(gf.queue, gf.tensor, T)
    gf._eigen(gf.queue, (4, 3), None, gf.tensor, np.int32(4), np.int32(3), gf.field)
    f = gf.read()
    np.testing.assert_allclose(f[1, 2], (0.0, 1.0), atol=1e-6)
    np.testing.assert_allclose(f[0, 3], (1.0, 0.0), atol=1e-6)
    np.testing.assert_allclose(f[2, 0], (1.0, 0.0), atol=1e-6)


@pytest.mark.parametrize("w", [16, 32])  # a partial span and a full one (fused path)
def test_empty_image_gives_default_direction(w):
    cam = Camera(position=(0, 0, 30), focal_point=(0, 0, 0), size=(w, 8))
    depth = np.ones((8, w))
    mask = np.zeros((8, w), bool)
    pos = np.full((8, w, 3), np.nan)
    f = guiding_field(depth, np.zeros((8, w, 3)), pos, mask, cam)
    np.testing.assert_allclose(f, np.broadcast_to((0.0, 1.0), f.shape), atol=1e-6)


# ---------------------------------------------------------------------------------------
# fused planar path (impl="fused") against the generic one, at widths that are multiples of
# 32 and at widths whose last span is partial (odd, a multiple of 16 only, under 32)
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("shape,opts", [
    ((96, 64), {}),
    ((100, 64), {}),                                    # the last 32-span has 4 columns
    ((97, 61), dict(push="bspline", k=3.0)),            # odd width and height
    ((48, 33), dict(orientation="normal")),             # a multiple of 16, not of 32
    ((21, 40), dict(mask="segment")),                   # one partial span a row
    ((1000, 70), {}),
    ((64, 5), {}),                                      # odd height: the last row has no y1
    ((33, 5), dict(push="bspline", k=2.0)),
    ((128, 75), dict(push="bspline", k=3.0)),           # odd height, B-spline, k > 1
    ((64, 161), dict(orientation="normal", t=0.1)),    # taller than wide, odd height
    ((192, 96), dict(mask="segment", w_f=0.5)),         # int32 segment ids as the mask
])
def test_fused_equals_generic(shape, opts):
    w, h = shape
    depth, mask, cam = synthetic_depth(w, h, seed=5)
    pos = unproject_depth(depth, cam)
    nrm = background_normals(pos, cam)
    full = full_positions(depth, mask, np.where(mask[..., None], pos, np.nan), cam)
    m = np.where(mask, 7, -1).astype(np.int32) if opts.get("mask") == "segment" else mask
    out = {}
    for impl in ("generic", "fused"):
        gf = GuidingField(shape, impl=impl, **opts)
        assert gf.impl == impl
        bufs = [gf.upload(np.nan_to_num(a)) for a in (depth, nrm, full)] + [gf.upload(m)]
        gf.run(*bufs, cam, bbox_size=20.0)
        out[impl] = (gf.read(), *gf.read_tensor())
    (fg, Tg, Wg), (ff, Tf, Wf) = out["generic"], out["fused"]
    assert Tg[..., 0].max() > 0.5                     # there is data
    np.testing.assert_allclose(Tf, Tg, rtol=0, atol=1e-5 * np.abs(Tg).max())
    np.testing.assert_allclose(Wf, Wg, rtol=0, atol=1e-6)
    ang = _line_angle(ff, fg)
    assert np.median(ang) < 1e-3 and ang.max() < 0.1
    np.testing.assert_allclose(np.linalg.norm(ff, axis=-1), 1.0, atol=1e-5)


@pytest.mark.parametrize("impl", ["generic", "fused"])
def test_thin_vessels_keep_their_contours(impl):
    """Vessels one or two pixels wide (vertical, horizontal, diagonal) are silhouettes on
    every pixel: the Sobel sum with the far value on both sides cancelled (and, in float32,
    absorbed the depths beside it), so the kernels lost these contours."""
    w, h = 64, 40
    cam = Camera(position=(0, 0, 30), focal_point=(0, 0, 0), clipping_range=(10, 50),
                 size=(w, h))
    mask = np.zeros((h, w), bool)
    mask[5:35, 10] = True                      # one pixel wide, vertical
    mask[20, 14:60] = True                     # one pixel wide, horizontal
    mask[5:35, 30:32] = True                   # two pixels wide
    k = np.arange(25)
    mask[8 + k, 36 + k] = True                 # diagonal
    depth = np.where(mask, 0.5, 1.0)
    pos = unproject_depth(depth, cam)
    nrm = background_normals(pos, cam)
    full = full_positions(depth, mask, np.where(mask[..., None], pos, np.nan), cam)
    c, tau = contour_pixels(depth, mask, cam, bbox_size=20.0)
    assert c[mask].all() and np.isinf(tau[mask]).all()
    f_ref, T_ref, w_ref, c_ref = guiding_field_reference(depth, nrm, full, mask, cam,
                                                         bbox_size=20.0, return_tensor=True)
    assert (w_ref[mask] > 0).all()
    gf = GuidingField((w, h), impl=impl)
    bufs = [gf.upload(np.nan_to_num(a)) for a in (depth, nrm, full)] + [gf.upload(mask)]
    gf.run(*bufs, cam, bbox_size=20.0)
    T, _ = gf.read_tensor()
    np.testing.assert_allclose(T, T_ref, rtol=0, atol=1e-5 * np.abs(T_ref).max())


def test_fused_isotropic_fallback():
    """Level 1 set by hand: isotropic (0.25, 0, 0.25) everywhere but two coarse pixels; the
    box push makes level-0 pixels away from them exactly isotropic, and those next to the
    anisotropic ones take their neighbour's vector (also across a 16-lane boundary)."""
    import pyopencl as cl

    from vesselvtk.render.pyramid import _push_axis

    W, H = 64, 8
    gf = GuidingField((W, H), orientation="normal", impl="fused")
    meta = gf._meta_np
    lv = np.zeros(gf._levels.size // 4, np.float32)
    h1, w1 = gf.shapes[1]
    T1 = np.zeros((h1, w1, 3))
    T1[...] = (0.25, 0.0, 0.25)
    T1[1, 5] = (1.0, 0.0, 0.0)
    T1[2, 8] = (0.2, 0.3, 0.8)
    for lvl in range(1, len(gf.shapes)):
        off, pitch, ww, hh, n = meta[lvl][:5]
        planes = lv[off:off + 7 * n].reshape(7, n)
        img = planes[:, :pitch * hh].reshape(7, hh, pitch)
        img[0, :, :ww] = 1.0
        if lvl == 1:
            img[1:4, :, :ww] = np.moveaxis(T1, -1, 0)
    cl.enqueue_copy(gf.queue, gf._levels, lv)
    cl.enqueue_fill_buffer(gf.queue, gf._flag, np.int32(0), 0, gf._flag.size)
    gf._final(gf.upload(np.zeros((H, W, 3))), 0)
    f = gf.read()
    px, nx, hpx, hnx = _push_axis(W, w1, "box")
    py, ny, hpy, hny = _push_axis(H, h1, "box")
    T0 = np.zeros((H, W, 3))
    for yy, hy in ((py, hpy), (ny, hny)):
        for xx, hx in ((px, hpx), (nx, hnx)):
            T0 += (hy[:, None] * hx[None, :])[..., None] * T1[yy[:, None], xx[None, :]]
    A, B, C = np.moveaxis(T0, -1, 0)
    iso = (A - C) ** 2 + 4 * B ** 2 <= 1e-8 * (A + C) ** 2 + 1e-30
    e = _eigen(T0, 1e-4)
    fell_back = iso & (np.abs(e[..., 0] - 1.0) > 1e-3)   # took a neighbour's vector
    assert iso.sum() > 100 and fell_back.sum() >= 8
    np.testing.assert_allclose(f, e, atol=1e-5)


def test_bad_options(scene):
    depth, mask, cam, nrm, full = scene
    with pytest.raises(ValueError):
        guiding_field(depth, nrm, full, mask, cam, orientation="along")
    with pytest.raises(ValueError):
        guiding_field(depth, nrm, full, mask, cam, w_f=0.0)


# ---------------------------------------------------------------------------------------
# 2D-view background (layout_background) and the traced 3D background
# ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def layout():
    tree = vv.samples.liver_tree(n_edges=200)
    return vv.layout_tree(tree)


def test_layout_background_keeps_segments(layout):
    from vesselvtk.render.background import layout_background, rasterize_layout

    size = (200, 160)
    pos, mask, T = layout_background(layout, size)
    raster, seg, T2 = rasterize_layout(layout, size)
    np.testing.assert_array_equal(mask, seg >= 0)
    np.testing.assert_array_equal(pos[mask], raster[mask])
    # the raster value is the exact interpolation at the pixel centre's projection
    poly = layout.to_polydata("linear")
    xy = np.asarray(poly.points)[:, :2] @ T[:2, :2].T + T[:2, 2]
    lines = np.asarray(poly.lines).reshape(-1, 3)[:, 1:]
    eid = np.asarray(poly.cell_data["segment"])
    row = {int(e): r for r, e in enumerate(eid)}
    p3 = layout.tree.points
    jj, ii = np.nonzero(mask)
    for j, i in list(zip(jj, ii))[::37]:
        a, b = lines[row[int(seg[j, i])]]
        d = xy[b] - xy[a]
        t = np.clip(np.dot((i, j) - xy[a], d) / max(np.dot(d, d), 1e-300), 0, 1)
        np.testing.assert_allclose(pos[j, i], p3[a] + t * (p3[b] - p3[a]), atol=1e-9)
        assert np.linalg.norm(xy[a] + t * d - (i, j)) <= 0.75  # the pixel is on the segment
    # 2D -> pixel transform puts the nodes inside the image
    assert (xy >= 0).all() and (xy[:, 0] <= size[0] - 1).all() and (xy[:, 1] <= size[1] - 1).all()


def test_layout_background_fills_within_bounds(layout):
    from vesselvtk.render.background import layout_background

    for mode in ("linear", "radial"):
        pos, mask, _ = layout_background(layout, (128, 128), mode)
        assert np.isfinite(pos).all()
        assert 0.005 < mask.mean() < 0.5
        lo, hi = layout.tree.points.min(0), layout.tree.points.max(0)
        assert (pos >= lo - 1e-4).all() and (pos <= hi + 1e-4).all()
        # the fill is continuous: no pixel jumps more than a fraction of the tree's size
        step = np.abs(np.diff(pos, axis=1)).max()
        assert step < 0.25 * np.linalg.norm(hi - lo)


def test_reconstruct_background_traced():
    from vesselvtk.render.background import reconstruct_background
    from vesselvtk.render.trace import trace

    tree = vv.VesselTree([[-6, -2, -3], [0, 0, 0], [6, 3, 4], [2, 5, -2]], [1.0] * 4,
                         [-1, 0, 1, 1])
    cam = Camera(position=(0, 0, 30), focal_point=(0, 0, 0), clipping_range=(10, 50),
                 size=(96, 72))
    g = trace(vv.SkeletonSDF(tree, resolution=48), cam, size=(96, 72))
    bg = reconstruct_background(g, cam)
    m = bg["mask"]
    assert m.any() and not m.all()
    d0 = g.point_data["depth"].reshape(72, 96)
    np.testing.assert_array_equal(bg["depth"][m], d0[m])
    assert np.isfinite(bg["position"]).all() and np.isfinite(bg["normal"]).all()
    assert (bg["depth"][~m] < 1.0).all()          # the background is no longer the far plane
    assert bg["rgb"].shape == (72, 96, 3) and 0 <= bg["rgb"].min() <= bg["rgb"].max() <= 1
