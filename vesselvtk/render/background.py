"""Background reconstruction of the 3D view (S4, seed paper section 3.4; VSS-like).

The empty space around the vessels gets a depth by pull-push of the foreground depth
(Lichtenberg et al., VCBM 2019, section 3.4 and Fig. 5; after the "Void Space Surfaces" of
Kreiser, Hermosilla & Ropinski 2018, which use inverse distance weighting instead):

* depth only (positions would collapse toward the centroid): foreground ``w = 1``, background
  ``w = 0`` (or ``w_B = 0.01`` holding the previous frame's value), B-spline push, ``k = 25``,
  pull ``h = 1/|A-|`` (``pull_h="mean"``: with ``h = 1`` and binary weights ``k`` has no effect,
  see :mod:`vesselvtk.render.pyramid`);
* unproject through the camera; normals from the cross product of the first derivatives of the
  reconstructed positions (pitfall P7: the seed's "second derivative");
* pseudo-chromadepth colouring (red near to blue far, Ropinski, Steinicke & Hinrichs 2006;
  the exact ramp is not published, a matplotlib diverging map is used) and depth isolines.

This module works on numpy arrays ``(H, W)`` in camera order (row 0 at the bottom, as
:class:`vesselvtk.camera.Camera`). :func:`reconstruct_background` runs the whole 3D-view
background on a traced G-buffer; :func:`layout_background` gives every pixel of the 2D
layout view a 3D position (the seed's 2D-view background). Until the tracer's G-buffer exists,
:func:`vesselvtk.testing.synthetic_depth` makes z-buffers of analytic spheres and capsules.
"""

from __future__ import annotations

from ..camera import as_camera

import numpy as np

from vesselvtk.camera import Camera

__all__ = ["background_normals", "chromadepth", "depth_isolines", "layout_background",
           "rasterize_layout", "reconstruct_background", "reconstruct_depth",
           "shade_background", "unproject_depth"]


def reconstruct_depth(depth, mask, *, k=25.0, previous=None, w_B=0.01, push="bspline",
                      pull_h="mean"):
    """Fill the background depth by pull-push (seed section 3.4).

    Parameters
    ----------
    depth : (H, W) array_like
        z-buffer depth in [0, 1]; only the foreground is read.
    mask : (H, W) array_like of bool
        Foreground (vessel) pixels, ``w = 1``.
    k : float, default: 25.0
        Blend exponent (seed Fig. 5: 1 vs 25).
    previous : (H, W) array_like, optional
        Last frame's reconstructed depth: background pixels start from it with ``w = w_B``
        (frame coherence, seed section 3.7).
    w_B : float, default: 0.01
    push, pull_h : str
        See :func:`vesselvtk.render.pyramid.pull_push`.

    Returns
    -------
    (H, W) float32 ndarray

    Examples
    --------
    >>> from vesselvtk.testing import synthetic_depth
    >>> from vesselvtk.render.background import reconstruct_depth
    >>> depth, mask, cam = synthetic_depth(64, 48)
    >>> full = reconstruct_depth(depth, mask)
    >>> bool((full[mask] == depth[mask].astype("float32")).all()), full.shape
    (True, (48, 64))
    """
    from vesselvtk.render.pyramid import pull_push

    mask = np.asarray(mask, bool)
    g = np.where(mask, np.asarray(depth, float), 0.0)
    w = mask.astype(float)
    if previous is not None:
        g = np.where(mask, g, previous)
        w = np.where(mask, 1.0, w_B)
    return pull_push(g, w, k=k, push=push, pull_h=pull_h)[0]


def unproject_depth(depth, camera):
    """World positions (H, W, 3) of every pixel at its (reconstructed) depth.

    Examples
    --------
    >>> from vesselvtk.testing import synthetic_depth
    >>> from vesselvtk.render.background import unproject_depth
    >>> depth, mask, cam = synthetic_depth(32, 24)
    >>> unproject_depth(depth, cam).shape
    (24, 32, 3)
    """
    h, w = depth.shape
    j, i = np.mgrid[0:h, 0:w].astype(float)
    return camera.unproject(i, j, depth)


def background_normals(positions, camera=None):
    """Unit normals ``normalize(dp/dx x dp/dy)`` by central differences (pitfall P7),
    turned toward the camera when one is given.

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.render.background import background_normals
    >>> y, x = np.mgrid[0:4, 0:5].astype(float)
    >>> plane = np.stack([x, y, np.zeros_like(x)], axis=-1)     # the plane z = 0
    >>> background_normals(plane)[2, 2].round(6).tolist()
    [0.0, 0.0, 1.0]
    """
    dx = np.gradient(positions, axis=1)
    dy = np.gradient(positions, axis=0)
    n = np.cross(dx, dy)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-30)
    if camera is not None:
        view = np.asarray(camera.position, float) - positions
        n *= np.where(np.einsum("ijc,ijc->ij", n, view) < 0, -1.0, 1.0)[..., None]
    return n


def _normalise(depth, lo=None, hi=None):
    lo = float(np.min(depth)) if lo is None else lo
    hi = float(np.max(depth)) if hi is None else hi
    return np.clip((depth - lo) / max(hi - lo, 1e-30), 0.0, 1.0)


def chromadepth(depth, *, lo=None, hi=None, cmap="RdYlBu"):
    """Pseudo-chromadepth RGB (H, W, 3): red near, blue far, over [lo, hi] of the depth.

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.render.background import chromadepth
    >>> rgb = chromadepth(np.array([[0.0, 1.0]]))
    >>> bool(rgb[0, 0, 0] > rgb[0, 0, 2]), bool(rgb[0, 1, 2] > rgb[0, 1, 0])   # red near, blue far
    (True, True)
    """
    import matplotlib

    return matplotlib.colormaps[cmap](_normalise(depth, lo, hi))[..., :3]


def depth_isolines(depth, n=12, *, lo=None, hi=None):
    """Boolean (H, W): pixels where the depth crosses one of ``n`` equally spaced levels.

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.render.background import depth_isolines
    >>> ramp = np.tile(np.linspace(0, 1, 50), (3, 1))
    >>> int(depth_isolines(ramp, n=4)[1].sum()) >= 3
    True
    """
    b = np.floor(_normalise(depth, lo, hi) * n)
    out = np.zeros(depth.shape, bool)
    out[:, 1:] |= b[:, 1:] != b[:, :-1]
    out[1:, :] |= b[1:, :] != b[:-1, :]
    return out


def shade_background(depth, mask, camera, *, k=25.0, isolines=12):
    """RGB picture (H, W, 3) in camera order: chromadepth + isolines + Lambert shading of the
    reconstructed background, foreground in grey Lambert shading.

    Examples
    --------
    >>> from vesselvtk.testing import synthetic_depth
    >>> from vesselvtk.render.background import shade_background
    >>> depth, mask, cam = synthetic_depth(32, 24)
    >>> shade_background(depth, mask, cam).shape
    (24, 32, 3)
    """
    full = reconstruct_depth(depth, mask, k=k).astype(np.float64)
    n = background_normals(unproject_depth(full, camera), camera)
    lam = np.abs(n @ (-camera.direction))
    lo, hi = float(full.min()), float(full.max())
    rgb = chromadepth(full, lo=lo, hi=hi) * (0.55 + 0.45 * lam[..., None])
    rgb[depth_isolines(full, isolines, lo=lo, hi=hi) & ~mask] *= 0.35
    rgb[mask] = (0.25 + 0.7 * lam[mask])[:, None] * np.array([0.85, 0.85, 0.85])
    return np.clip(rgb, 0.0, 1.0)


def _gbuffer_arrays(gbuffer):
    w, h = int(gbuffer.dimensions[0]), int(gbuffer.dimensions[1])
    pd = gbuffer.point_data
    depth = np.asarray(pd["depth"], float).reshape(h, w)
    if "mask" in pd:
        mask = np.asarray(pd["mask"]).reshape(h, w) > 0
    else:
        mask = np.asarray(pd["segment"]).reshape(h, w) >= 0
    return depth, mask, (w, h)


def reconstruct_background(gbuffer, camera, *, k=25.0, isolines=12, previous=None,
                           w_B=0.01):
    """Background of a traced G-buffer (seed section 3.4, Fig. 5): depth by pull-push,
    positions, normals, and the chromadepth + isolines picture.

    Lichtenberg et al., VCBM 2019, section 3.4: reconstruct the depth only (foreground
    ``w = 1``, background ``w = 0`` or ``w_B`` with the previous frame's depth), B-spline push,
    ``k = 25``; unproject; normals from the first derivatives of the positions (pitfall P7).

    Parameters
    ----------
    gbuffer : pyvista.ImageData
        Output of :func:`vesselvtk.render.trace.trace` (point data ``depth`` and ``mask`` or
        ``segment``), ``w x h x 1``, row 0 at the bottom.
    camera : vesselvtk.camera.Camera, pyvista.Camera, vtkCamera or pyvista.Plotter
        The camera the G-buffer was traced with.
    k : float, default: 25.0
    isolines : int, default: 12
        Number of depth levels of the isolines.
    previous : (H, W) array_like, optional
        Last frame's reconstructed depth (frame coherence, weight ``w_B``).
    w_B : float, default: 0.01

    Returns
    -------
    dict
        ``depth`` (H, W) float64 reconstructed z-buffer depth (foreground unchanged),
        ``position`` (H, W, 3) world positions of every pixel, ``normal`` (H, W, 3) unit
        normals of the reconstructed surface turned toward the camera (the G-buffer's own
        normals on the foreground when it has them), ``mask`` (H, W) bool, ``rgb`` (H, W, 3)
        chromadepth + isolines + Lambert shading (:func:`shade_background`'s picture).

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.camera import Camera
    >>> from vesselvtk.render.trace import trace
    >>> from vesselvtk.render.background import reconstruct_background
    >>> tree = vv.VesselTree([[-5, 0, 0], [5, 0, 0]], [1.0, 1.0], [-1, 0])
    >>> cam = Camera(position=(0, 0, 30), focal_point=(0, 0, 0), clipping_range=(1, 100))
    >>> g = trace(vv.SkeletonSDF(tree, resolution=32), cam, size=(32, 24))
    >>> bg = reconstruct_background(g, cam)
    >>> bg["rgb"].shape, bool(np.isfinite(bg["position"]).all())
    ((24, 32, 3), True)
    """

    depth, mask, size = _gbuffer_arrays(gbuffer)
    cam = as_camera(camera, size)
    if mask.any():
        full = reconstruct_depth(depth, mask, k=k, previous=previous,
                                 w_B=w_B).astype(np.float64)
        full[mask] = depth[mask]
    else:
        full = np.ones(depth.shape)
    pos = unproject_depth(full, cam)
    nrm = background_normals(pos, cam)
    if "normal" in gbuffer.point_data:
        gn = np.asarray(gbuffer.point_data["normal"], float).reshape(depth.shape + (3,))
        ok = mask & np.isfinite(gn).all(-1)
        nrm[ok] = gn[ok]
    lam = np.abs(nrm @ (-cam.direction))
    lo, hi = float(full.min()), float(full.max())
    rgb = chromadepth(full, lo=lo, hi=hi) * (0.55 + 0.45 * lam[..., None])
    rgb[depth_isolines(full, isolines, lo=lo, hi=hi) & ~mask] *= 0.35
    rgb[mask] = (0.25 + 0.7 * lam[mask])[:, None] * np.array([0.85, 0.85, 0.85])
    return {"depth": full, "position": pos, "normal": nrm, "mask": mask,
            "rgb": np.clip(rgb, 0.0, 1.0)}


# ---------------------------------------------------------------------------------------
# background of the 2D layout view
# ---------------------------------------------------------------------------------------
def _layout_transform(xy, size, margin):
    w, h = size
    lo, hi = xy.min(0), xy.max(0)
    ext = np.maximum(hi - lo, 1e-12)
    avail = np.array([w - 1.0, h - 1.0]) * (1.0 - 2.0 * margin)
    s = float(np.min(avail / ext))
    centre_px = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    off = centre_px - s * (lo + hi) / 2.0
    return np.array([[s, 0.0, off[0]], [0.0, s, off[1]], [0.0, 0.0, 1.0]])


def rasterize_layout(layout, size=(512, 512), mode="linear", *, margin=0.05, **kwargs):
    """Rasterise the 2D layout's segments into an image carrying 3D positions.

    Every pixel whose centre is within half a pixel (max norm) of a drawn segment, visited by
    dense sampling, gets the 3D position of the point of the segment nearest to its centre,
    interpolated linearly between the segment's two tree nodes (``tree.points``); where
    segments cross, the nearest one wins.

    Parameters
    ----------
    layout : vesselvtk.layout.TreeLayout
    size : (2,) tuple of int, default: (512, 512)
        Image width and height.
    mode : {"linear", "radial"}, default: "linear"
        Passed to :meth:`TreeLayout.to_polydata` with ``kwargs``.
    margin : float, default: 0.05
        Border left free on each side, as a fraction of the image.

    Returns
    -------
    position : (H, W, 3) float64, NaN off the segments
    segment : (H, W) int64, tree edge id, -1 off the segments
    transform : (3, 3) float64
        Maps layout coordinates ``(x, y, 1)`` to pixel coordinates ``(i, j, 1)`` (column,
        row from the bottom; uniform scale, centred).

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.render.background import rasterize_layout
    >>> lay = vv.layout_tree(vv.samples.liver_tree(n_edges=50))
    >>> pos, seg, T = rasterize_layout(lay, (64, 48))
    >>> pos.shape, bool((seg >= 0).any())
    ((48, 64, 3), True)
    """
    w, h = int(size[0]), int(size[1])
    poly = layout.to_polydata(mode, **kwargs)
    xy = np.asarray(poly.points, float)[:, :2]
    lines = np.asarray(poly.lines).reshape(-1, 3)[:, 1:]
    seg_ids = np.asarray(poly.cell_data["segment"], np.int64)
    p3 = np.asarray(layout.tree.points, float)
    T = _layout_transform(xy, (w, h), margin)
    px = xy @ T[:2, :2].T + T[:2, 2]
    a, b = px[lines[:, 0]], px[lines[:, 1]]
    L = np.linalg.norm(b - a, axis=1)
    ns = np.ceil(2.0 * L).astype(int) + 2
    idx = np.repeat(np.arange(len(lines)), ns)
    start = np.concatenate([[0], np.cumsum(ns)[:-1]])
    tt = (np.arange(ns.sum()) - np.repeat(start, ns)) / np.repeat(ns - 1, ns)
    pts = a[idx] + tt[:, None] * (b - a)[idx]
    ii = np.rint(pts[:, 0]).astype(int)
    jj = np.rint(pts[:, 1]).astype(int)
    ok = (ii >= 0) & (ii < w) & (jj >= 0) & (jj < h)
    ii, jj, idx = ii[ok], jj[ok], idx[ok]
    # exact parameter of the pixel centre's projection on its segment
    ab = (b - a)[idx]
    l2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    c = np.column_stack([ii, jj]).astype(float)
    t = np.clip(np.einsum("ij,ij->i", c - a[idx], ab) / l2, 0.0, 1.0)
    dist = np.linalg.norm(c - (a[idx] + t[:, None] * ab), axis=1)
    order = np.argsort(-dist, kind="stable")  # nearest written last
    ii, jj, idx, t = ii[order], jj[order], idx[order], t[order]
    pos = np.full((h, w, 3), np.nan)
    seg = np.full((h, w), -1, np.int64)
    pa, pb = p3[lines[idx, 0]], p3[lines[idx, 1]]
    pos[jj, ii] = pa + t[:, None] * (pb - pa)
    seg[jj, ii] = seg_ids[idx]
    return pos, seg, T


def layout_background(layout, size=(512, 512), mode="linear", *, margin=0.05, k=1.0,
                      **kwargs):
    """3D position of every pixel of the 2D layout view (seed section 3.4, 2D view).

    Lichtenberg et al., VCBM 2019, section 3.4: the layout's segments are drawn into an
    image carrying the 3D positions of their nodes (:func:`rasterize_layout`), and pull-push
    with default weights (:func:`vesselvtk.render.pyramid.pull_push`: ``w = 1`` on the
    segments, 0 elsewhere, ``k = 1``, B-spline push, pull ``h = 1``) fills the rest, so every
    pixel knows a 3D position; the 2D background can then be coloured by 3D quantities, e.g.
    the distance to a tumour.

    Parameters
    ----------
    layout : vesselvtk.layout.TreeLayout
    size : (2,) tuple of int, default: (512, 512)
        Image width and height.
    mode : {"linear", "radial"}, default: "linear"
    margin : float, default: 0.05
    k : float, default: 1.0
        Blend exponent of the pull-push.
    **kwargs
        Passed to :meth:`TreeLayout.to_polydata` (``root_length``, ``spacing``).

    Returns
    -------
    position : (H, W, 3) float64
        3D positions of every pixel; exactly the interpolated node positions on the segments.
    mask : (H, W) bool
        The rasterised segments.
    transform : (3, 3) float64
        Layout ``(x, y, 1)`` to pixel ``(i, j, 1)``, row 0 at the bottom.

    Examples
    --------
    >>> import numpy as np, vesselvtk as vv
    >>> from vesselvtk.render.background import layout_background
    >>> tree = vv.samples.liver_tree(n_edges=50)
    >>> pos, mask, T = layout_background(vv.layout_tree(tree), (64, 48))
    >>> bool(np.isfinite(pos).all()), pos.shape
    (True, (48, 64, 3))
    >>> d = np.linalg.norm(pos - tree.points[0], axis=-1)   # 3D distance per 2D pixel
    """
    from vesselvtk.render.pyramid import pull_push

    raster, seg, T = rasterize_layout(layout, size, mode, margin=margin, **kwargs)
    mask = seg >= 0
    if not mask.any():
        raise ValueError("the layout has no segment inside the image")
    filled, _ = pull_push(np.where(mask[..., None], raster, 0.0), mask.astype(np.float32), k=k)
    pos = np.where(mask[..., None], raster, filled.astype(np.float64))
    return pos, mask, T
