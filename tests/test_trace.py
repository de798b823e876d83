"""Hybrid sphere tracer (S3): against the float64 reference tracer, against a VTK render of
a fine tessellation, the thin-vessel case (seed Fig. 4), shading, views and the CLI."""

from __future__ import annotations

import numpy as np
import pytest
import pyvista as pv
from scipy import ndimage

import vesselvtk as vv
from vesselvtk.camera import Camera
from vesselvtk.geometry import sphere_cone_distance, tree_segments
from vesselvtk.render.trace import Tracer, trace
from vesselvtk.render.trace_reference import trace_reference
from vesselvtk.camera import default_camera

KERNELS = ["pixel", "tile", "grid", "cast"]


@pytest.fixture(scope="module")
def small():
    tree = vv.samples.liver_tree(n_edges=150)
    return tree, vv.SkeletonSDF(tree, resolution=128)


def _silhouette_zone(mask, t, width=1):
    """Pixels next to an outer silhouette or a depth discontinuity (inner silhouette)."""
    m = mask.astype(bool)
    edge = ndimage.binary_dilation(m, iterations=width) & ~ndimage.binary_erosion(
        m, iterations=width, border_value=1)
    tt = np.where(m, t, np.nan)
    tmax = ndimage.maximum_filter(np.nan_to_num(tt, nan=-np.inf), size=2 * width + 1)
    tmin = ndimage.minimum_filter(np.nan_to_num(tt, nan=np.inf), size=2 * width + 1)
    jump = m & (tmax - tmin > 2.0)
    return edge | jump


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("view", [(0, 0, 2.5), (70, 35, 3.0)])
def test_trace_matches_reference(small, kernel, view):
    tree, sdf = small
    size = (192, 192)
    cam = default_camera(sdf.bounds, size, azimuth=view[0], elevation=view[1], zoom=view[2])
    g = trace(sdf, cam, size=size, kernel=kernel)
    mask = g.point_data["mask"].astype(bool)
    t = np.asarray(g.point_data["t"], np.float64)
    assert mask.sum() > 1000
    zone = _silhouette_zone(mask.reshape(192, 192), t.reshape(192, 192)).ravel()
    o, d = cam.rays()
    o, d = o.reshape(-1, 3), d.reshape(-1, 3)
    rng = np.random.default_rng(1)
    idx = np.concatenate([rng.choice(np.flatnonzero(mask), 1200, replace=False),
                          rng.choice(len(o), 800, replace=False)])
    ref = trace_reference(tree, o[idx], d[idx], eps=1e-6)
    agree = ref["hit"] == mask[idx]
    assert np.all(agree | zone[idx]), f"{np.sum(~agree & ~zone[idx])} hit/miss disagreements"
    assert agree.mean() > 0.98
    both = ref["hit"] & mask[idx] & ~zone[idx]
    assert both.sum() > 500
    err = np.abs(t[idx][both] - ref["t"][both])
    assert err.max() <= 0.01, f"depth error {err.max():.4g} mm"
    # the segment at the hit: the reference's nearest edge, or one touching the same point
    seg = g.point_data["segment"][idx][both]
    same = seg == ref["segment"][both]
    if not same.all():
        a, b, ra, rb, ids = tree_segments(tree)
        where = np.searchsorted(ids, seg[~same])
        p = ref["position"][both][~same]
        dd = np.array([sphere_cone_distance(p[k:k + 1], a[w:w + 1], b[w:w + 1], ra[w:w + 1],
                                            rb[w:w + 1])[0] for k, w in enumerate(where)])
        assert np.abs(dd).max() < 1e-3
    assert same.mean() > 0.95
    # normals: unit gradients agreeing with the reference's central differences
    nd = np.einsum("ij,ij->i", g.point_data["normal"][idx][both], ref["normal"][both])
    assert np.median(nd) > 0.9999
    # depth is VTK's z-buffer value of the hit
    dep = cam.depth_of_distance(o[idx][both], d[idx][both], ref["t"][both])
    assert np.abs(dep - g.point_data["depth"][idx][both]).max() < 1e-4
    # background
    assert np.all(g.point_data["segment"][~mask] == -1)
    assert np.all(g.point_data["depth"][~mask] == 1.0)


@pytest.mark.parametrize("kernel", ["tile", "grid", "cast"])
def test_pixel_and_tile_kernels_agree(small, kernel):
    _, sdf = small
    cam = default_camera(sdf.bounds, (96, 80), azimuth=20, zoom=1.5)
    a = trace(sdf, cam, size=(96, 80), kernel="pixel")
    b = trace(sdf, cam, size=(96, 80), kernel=kernel)
    ma, mb = a.point_data["mask"].astype(bool), b.point_data["mask"].astype(bool)
    assert (ma != mb).mean() < 0.003
    both = ma & mb
    assert np.median(np.abs(a.point_data["t"][both] - b.point_data["t"][both])) < 1e-3


def test_mask_matches_vtk_render_of_fine_tessellation():
    tree = vv.samples.liver_tree(n_edges=30)
    fine = vv.SkeletonSDF(tree, resolution=256)
    mesh = fine.volume.contour([0.0], scalars="sdf")
    sdf = vv.SkeletonSDF(tree, resolution=96)
    size = (160, 120)
    pl = pv.Plotter(off_screen=True, window_size=size)
    pl.render_window.SetMultiSamples(0)
    pl.add_mesh(mesh, color="white", lighting=False)
    cam = default_camera(tree.surface_bounds, size, azimuth=30, elevation=20, zoom=2.5)
    vc = pl.camera
    vc.position, vc.focal_point, vc.up = cam.position, cam.focal_point, cam.view_up
    pl.show(auto_close=False)
    z = pl.get_image_depth(fill_value=np.nan)  # row 0 at the top
    vtk_mask = np.isfinite(z)[::-1]
    g = trace(sdf, pl, size=size)
    pl.close()
    mask = g.point_data["mask"].reshape(size[1], size[0]).astype(bool)
    assert vtk_mask.sum() > 200
    near = ndimage.binary_dilation(vtk_mask, iterations=2) & ~ndimage.binary_erosion(
        vtk_mask, iterations=2, border_value=1)
    diff = (mask != vtk_mask) & ~near
    assert diff.sum() == 0, f"{diff.sum()} pixels differ away from silhouettes"
    assert (mask != vtk_mask).sum() < 0.2 * near.sum()


def test_thin_vessel_hybrid_hits_trilinear_misses():
    r = 0.2  # voxel 1.0: the vessel is thinner than a voxel (seed Fig. 4)
    tree = vv.VesselTree([[0, 0, 0], [20, 0, 0]], [r, r], [-1, 0])
    sdf = vv.SkeletonSDF(tree, spacing=1.0, bounds=(-2, 22, -4.5, 4.5, -4.5, 4.5))
    assert np.allclose(sdf.spacing, 1.0)
    # the axis lies between voxel rows: no voxel value is below 0.5
    assert float(np.min(sdf.volume.point_data["sdf"])) > 0.45
    cam = Camera(position=(10, 0, 40), focal_point=(10, 0, 0), view_up=(0, 1, 0),
                 view_angle=20, clipping_range=(1, 100), size=(96, 96))
    hyb = trace(sdf, cam, size=(96, 96))
    tri = trace(sdf, cam, size=(96, 96), hybrid=False)
    assert hyb.point_data["mask"].sum() > 50
    assert tri.point_data["mask"].sum() == 0
    p = hyb.point_data["position"][hyb.point_data["mask"] > 0]
    assert np.all(p[:, 2] > 0)  # the near side of the tube, on its surface
    rho = np.hypot(p[:, 1], p[:, 2])
    inner = (p[:, 0] > 0) & (p[:, 0] < 20)
    assert np.abs(rho[inner] - r).max() < 1e-3
    # a thick vessel is seen by both
    tree2 = vv.VesselTree([[0, 0, 0], [20, 0, 0]], [2.0, 2.0], [-1, 0])
    sdf2 = vv.SkeletonSDF(tree2, spacing=1.0, bounds=(-3, 23, -4.5, 4.5, -4.5, 4.5))
    assert trace(sdf2, cam, size=(96, 96), hybrid=False).point_data["mask"].sum() > 500


def test_tracer_reuses_buffers_and_contour_fields(small):
    _, sdf = small
    tr = Tracer(sdf, (64, 64))
    bufs = dict(tr.buffers)
    for az in (0, 40):
        tr.run(default_camera(sdf.bounds, (64, 64), azimuth=az, zoom=1.5))
        assert tr.kernel_ms > 0
    assert all(tr.buffers[k] is bufs[k] for k in bufs)
    g = tr.gbuffer()
    for name in ("depth", "position", "normal", "segment", "mask", "dmin", "dmin_position",
                 "contour_dmin", "contour_position"):
        assert name in g.point_data
    m = g.point_data["mask"] > 0
    assert np.all(np.isnan(g.point_data["position"][~m]))
    n = np.linalg.norm(g.point_data["normal"][m], axis=1)
    assert np.allclose(n, 1, atol=1e-4)
    miss = ~m & np.isfinite(g.point_data["dmin"])
    assert np.all(g.point_data["dmin"][miss] > 0)


def test_shading(small):
    from vesselvtk.render.shading import edge_colors, shade

    tree, sdf = small
    g = trace(sdf, default_camera(sdf.bounds, (80, 64), zoom=1.5), size=(80, 64))
    for cb in ("layout", "radius", "strahler", np.arange(len(tree.parents), dtype=float)):
        col = edge_colors(tree, cb)
        assert col.shape == (len(tree.parents), 3) and np.all((col >= 0) & (col <= 1))
    plain = shade(g, edge_colors(tree, "radius"))
    assert plain.shape == (64, 80, 4) and plain.dtype == np.uint8
    m = g.point_data["mask"].reshape(64, 80)[::-1] > 0
    assert np.all(plain[m, 3] == 255) and np.all(plain[~m, 3] == 0)
    sil = shade(g, silhouette=2.0)
    ring = (sil[..., 3] == 255) & ~m
    assert ring.sum() > 0 and np.all(sil[ring, :3] == 0)
    shadow = shade(g, depth_shadows=True)
    assert np.all(shadow[m, :3].astype(int) <= shade(g)[m, :3].astype(int))
    contour = shade(g, contours=True)
    assert contour.shape == plain.shape
    with pytest.raises(ValueError, match="color_by must be one of .* got 'nonsense'"):
        edge_colors(tree, "nonsense")


def test_traced_view_updates_on_camera_change():
    from vesselvtk.render.view3d import TracedView

    tree = vv.samples.liver_tree(n_edges=40)
    view = TracedView(tree, size=64, off_screen=True, resolution=64)
    rgba = view.update()
    assert rgba.shape == (64, 64, 4) and view.frames == 1 and (rgba[..., 3] > 0).any()
    view.plotter.show(auto_close=False)
    view.plotter.render()
    assert view.frames == 1  # same camera: no re-trace
    view.plotter.camera.azimuth = 45
    view.plotter.render()
    assert view.frames == 2
    shot = view.plotter.screenshot(return_img=True)
    assert (shot[..., :3] < 200).any()  # the traced image is in the window
    view.close()


@pytest.mark.parametrize("opts", [dict(silhouette=2.0),
                                  dict(silhouette=1.5, contours=True, depth_shadows=True)])
def test_traced_view_device_shading_matches_numpy(opts):
    """The interactive view shades on the device (frame.cl); the picture equals
    shading.shade of the same G-buffer, silhouettes, contours and depth shadows included."""
    from vesselvtk.render.shading import shade
    from vesselvtk.render.view3d import TracedView

    tree = vv.samples.liver_tree(n_edges=120)
    view = TracedView(tree, size=(96, 80), off_screen=True, resolution=64, zoom=1.5, **opts)
    rgba = view.update()
    ref = shade(view._tracer.gbuffer(), view.colors, background=(255, 255, 255, 0), **opts)
    d = np.abs(rgba.astype(int) - ref.astype(int)).max(-1)
    assert (d > 2).mean() < 1e-3
    if opts.get("contours"):  # the options do something
        plain = shade(view._tracer.gbuffer(), view.colors, background=(255, 255, 255, 0))
        assert (np.abs(plain.astype(int) - ref.astype(int)).max(-1) > 2).mean() > 0.005
    view.close()


def test_render_command(tmp_path):
    import argparse

    from vesselvtk.cli.render import add_render_command

    tree = vv.samples.liver_tree(n_edges=40)
    src = tmp_path / "tree.swc"
    vv.write_tree(tree, src)
    parser = argparse.ArgumentParser()
    add_render_command(parser.add_subparsers())
    out = tmp_path / "tree.png"
    args = parser.parse_args(["render", str(src), "-o", str(out), "--size", "64",
                              "--silhouette", "2", "--depth-shadows", "--resolution", "48",
                              "--color-by", "strahler"])
    assert args.func(args) == 0
    img = pv.read(out)
    assert img.dimensions[:2] == (64, 64)
    before = src.read_bytes()
    args = parser.parse_args(["render", str(src), "-o", str(src)])
    with pytest.raises(Exception, match="refusing to overwrite"):
        args.func(args)
    assert src.read_bytes() == before
    with pytest.raises(Exception, match="suffix"):
        args = parser.parse_args(["render", str(src), "-o", str(tmp_path / "x.jpg")])
        args.func(args)


def test_fine_grid_bound_is_lower_bound(small):
    """Kernel grid's far-field bound at the fine cell centres never exceeds the float64 exact
    distance there (the listed cells hold the exact minimum of their list)."""
    from vesselvtk.geometry import exact_sdf
    from vesselvtk.render.trace import FineGrid

    tree, sdf = small
    diag = float(np.linalg.norm(sdf.spacing))
    g = FineGrid(sdf)
    nfx, nfy, nfz = g.dims
    rng = np.random.default_rng(3)
    sel = rng.choice(nfx * nfy * nfz, 3000, replace=False)
    fz, r = np.divmod(sel, nfx * nfy)
    fy, fx = np.divmod(r, nfx)
    c = (2 * np.column_stack([fx, fy, fz]) + 0.5) * np.asarray(sdf.spacing) + sdf.origin
    ex = np.asarray(exact_sdf(tree, c)[0], np.float64).ravel()
    assert np.all(g.bound[sel] <= ex + 1e-4 * diag)
    listed = g.lengths[sel] > 0
    assert listed.sum() > 50
    np.testing.assert_allclose(g.bound[sel][listed], ex[listed], atol=1e-4 * diag + 1e-5)


def _view(sdf, size, parallel, scale, **kw):
    """default_camera, or the same view in parallel projection (half-height ``scale`` times
    the x extent of the bounds)."""
    import dataclasses

    cam = default_camera(sdf.bounds, size, **kw)
    if parallel:
        cam = dataclasses.replace(cam, parallel_projection=True,
                                  parallel_scale=scale * (sdf.bounds[1] - sdf.bounds[0]))
    return cam


@pytest.mark.parametrize("parallel", [False, True])
def test_tile_culling_is_conservative(small, parallel):
    """Per-tile culling (kernel "grid"): every hit lies past its tile's ray start, the rays of
    a culled tile stay farther than the band from the surface (sampled along each ray with
    the exact distance), and the culled tracer draws what the unculled one draws."""
    import pyopencl as cl

    from vesselvtk.geometry import exact_sdf

    tree, sdf = small
    size = (96, 80)
    cam = _view(sdf, size, parallel, 0.25, azimuth=30, elevation=10, zoom=2.0)
    a = Tracer(sdf, size, kernel="grid", cull_band=None)
    b = Tracer(sdf, size, kernel="grid")
    assert b.cull_band == 8.0
    a.run(cam)
    b.run(cam)
    ra, rb = a.read(), b.read()
    ntx, nty = -(-size[0] // 4), -(-size[1] // 4)
    tt = np.empty(ntx * nty, np.float32)
    cl.enqueue_copy(sdf.runtime.queue, tt, b._tile_t)
    j, i = np.divmod(np.arange(size[0] * size[1]), size[0])
    tile = tt[(i // 4) + ntx * (j // 4)]
    hit = rb["segment"] >= 0
    assert 100 < hit.sum() and (tt > 1e37).any()
    assert np.all(tile[hit] <= rb["t"][hit])
    assert np.all(tile[ra["segment"] >= 0] <= ra["t"][ra["segment"] >= 0])
    # rays of culled tiles: the exact distance along them stays above the band
    o, d = cam.rays()
    o, d = o.reshape(-1, 3), d.reshape(-1, 3)
    culled = np.flatnonzero(tile > 1e37)
    pick = np.random.default_rng(0).choice(culled, min(60, culled.size), replace=False)
    lo, hi = np.asarray(sdf.origin), np.asarray(sdf.origin) + np.asarray(sdf.spacing) * (
        np.asarray(sdf.dims) - 1)
    ts = np.linspace(0, np.linalg.norm(hi - lo) + np.linalg.norm(o[0] - (lo + hi) / 2), 300)
    pts = o[pick, None, :] + ts[None, :, None] * d[pick, None, :]
    inside = np.all((pts >= lo) & (pts <= hi), axis=-1)
    dist = exact_sdf(tree, pts[inside])[0]
    fp0, fp1 = float(b._cull_host[5]), float(b._cull_host[6])
    band = 8.0 * (fp0 + fp1 * np.broadcast_to(ts, inside.shape)[inside])
    assert np.all(dist > band * 0.999), float((dist - band).min())
    # the same picture as without culling, up to the silhouette pixels
    ma, mb = ra["segment"] >= 0, rb["segment"] >= 0
    zone = _silhouette_zone(ma.reshape(size[1], size[0]),
                            np.where(ma, ra["t"], np.nan).reshape(size[1], size[0])).ravel()
    assert np.all((ma == mb) | zone)
    both = ma & mb & ~zone
    assert np.median(np.abs(ra["t"][both] - rb["t"][both])) < 1e-3


@pytest.mark.parametrize("parallel", [False, True])
def test_cast_full_bins_go_to_sphere_tracing(small, parallel):
    """Kernel "cast": tiles with more than bin_max segments are sphere traced, and the picture
    does not change (up to silhouette pixels) whatever the limit, in both projections."""
    _, sdf = small
    size = (96, 80)
    cam = _view(sdf, size, parallel, 0.3, azimuth=20, zoom=1.5)
    full = Tracer(sdf, size, kernel="cast")
    tiny = Tracer(sdf, size, kernel="cast", bin_max=2)
    full.run(cam)
    tiny.run(cam)
    a, b = full.read(), tiny.read()
    ma, mb = a["segment"] >= 0, b["segment"] >= 0
    assert (ma != mb).mean() < 0.003
    both = ma & mb
    assert np.median(np.abs(a["t"][both] - b["t"][both])) < 1e-3
    # the overflowing tiles did march (steps count iterations there, bin sizes elsewhere)
    assert b["steps"][mb].mean() > 3 and tiny.bin_max == 2
    with pytest.raises(ValueError, match="cull_band"):
        Tracer(sdf, size, kernel="cast", cull_band=None)


def test_cast_dmin_is_the_closest_approach(small):
    """Kernel "cast": on missed rays near the surface, dmin is the least exact distance along
    the ray (sampled densely with the numpy oracle) to 0.02 mm, where sphere tracing only
    gets the least of its step lengths."""
    from vesselvtk.geometry import exact_sdf

    tree, sdf = small
    size = (128, 128)
    cam = default_camera(sdf.bounds, size, azimuth=70, elevation=35, zoom=3.0)
    tr = Tracer(sdf, size, kernel="cast")
    tr.run(cam)
    g = tr.read()
    fp = float(tr._cull_host[5] + tr._cull_host[6] * 300.0)
    near = np.flatnonzero((g["segment"] < 0) & (g["dmin"] < 3 * fp))
    assert near.size > 50
    idx = np.random.default_rng(0).choice(near, 50, replace=False)
    o, d = cam.rays()
    o, d = o.reshape(-1, 3)[idx], d.reshape(-1, 3)[idx]
    ts = np.linspace(0, 600, 12001)
    true = np.array([exact_sdf(tree, o[k] + ts[:, None] * d[k])[0].min() for k in range(50)])
    assert np.abs(g["dmin"][idx] - true).max() < 0.02


def test_cast_camera_inside_a_vessel():
    """Kernel "cast": rays that start inside a vessel (the near plane cuts it) hit at once,
    as the sphere tracer's negative distance does, instead of seeing through its wall."""
    tree = vv.VesselTree([[-50, 0, 0], [50, 0, 0]], [5.0, 5.0], [-1, 0])
    sdf = vv.SkeletonSDF(tree, resolution=64)
    cam = Camera(position=(0, 0, 2), focal_point=(0, 0, -10), view_up=(0, 1, 0),
                 clipping_range=(0.5, 300), size=(32, 32))
    g = trace(sdf, cam, size=(32, 32), kernel="cast")
    assert np.all(g.point_data["mask"] == 1)
    assert np.allclose(g.point_data["t"], 0.0)


def test_thin_vessels_are_drawn_whole_by_default():
    # a vessel a tenth of a pixel thick, tilted across the picture: pixel-centre hits alone
    # draw it dashed; the default silhouette (1.5 px) draws it whole
    from vesselvtk.render.view3d import render_image

    tree = vv.VesselTree([[-60, -8, 0], [0, 0, 0], [1, 0, 0], [60, 9, 0]],
                         [4.0, 4.0, 0.05, 0.05], [-1, 0, 1, 2])
    cols = {}
    for sil in (None, 0.0):
        kw = {} if sil is None else {"silhouette": sil}
        img = render_image(tree, size=256, resolution=96, **kw)
        drawn = (img[..., :3] < 250).any(-1) & (img[..., 3] > 0)
        cols[sil] = drawn.any(axis=0)
    span = np.flatnonzero(cols[None])
    thin = slice(128 + 8, span[-1] - 3)    # the thin edge's columns (the thick one ends
    assert span[-1] > 230                  # at the centre)
    assert cols[None][thin].all(), np.flatnonzero(~cols[None][thin])
    assert not cols[0.0][thin].all()       # (what the default mends)


def test_coincident_surfaces_take_one_label():
    # a zero-length leaf edge (2) on the end sphere of its parent (1), as dense centerlines
    # have: the cap belongs to both at float32 rounding; it is drawn as the lower id, not as
    # salt and pepper of both
    tree = vv.VesselTree([[0, 0, 0], [10, 0, 0], [10, 0, 0]], [2.0, 2.0, 2.0], [-1, 0, 1])
    sdf = vv.SkeletonSDF(tree, resolution=64)
    cam = default_camera(tree.surface_bounds, (96, 96), azimuth=90, zoom=1.5)  # from +x
    g = trace(sdf, cam, size=(96, 96))
    mask = g.point_data["mask"].astype(bool).reshape(96, 96)
    inner = ndimage.binary_erosion(mask, iterations=2)   # grazing rays at the outline: the
    seg = np.asarray(g.point_data["segment"]).reshape(96, 96)   # two spheres' t drift apart
    assert inner.sum() > 500
    assert set(np.unique(seg[inner]).tolist()) == {1}, np.unique(seg[inner], return_counts=True)
    assert (seg[mask] == 1).mean() > 0.98
