"""Convolution surfaces of vessel trees (Oeltze & Preim), the reference for smooth bifurcations.

The field is a sum over skeleton segments of a Gaussian integrated along each segment
(Bloomenthal & Shoemake 1991), as in

* S. Oeltze, B. Preim, "Visualization of Anatomic Tree Structures with Convolution
  Surfaces", Joint Eurographics-IEEE TCVG Symposium on Visualization (VisSym) 2004;
* S. Oeltze, B. Preim, "Visualization of Vasculature with Convolution Surfaces: Method,
  Validation and Evaluation", IEEE Transactions on Medical Imaging 24(4), 2005.

For a segment from ``a`` to ``b = a + L e`` with kernel width ``d``::

    F_e(x) = integral_0^L c exp(-d |x - a - s e|^2) ds
           = 1/2 exp(-d rho^2) [erf(sqrt(d) (L - t)) + erf(sqrt(d) t)]

where ``t = <x - a, e>`` and ``rho`` is the distance of ``x`` to the segment's line. With the
normalisation ``c = sqrt(d / pi)`` an isolated infinite segment gives ``F = exp(-d rho^2)``,
so with ``d = ln 2 / r^2`` the iso-surface ``F = 1/2`` is the cylinder of radius ``r``
(``shared/reference/algorithms.md`` section 9). Open ends are rounded and shortened (on the
axis at an end ``F`` is halved: the surface crosses the axis at the end node, where the
sphere-cone union has a hemispherical cap of radius ``r``). Where kernels of different
width blend (bifurcations) the surface bulges; :mod:`vesselvtk.compare` measures it.

Choices made here (documented, and the parameters of :func:`convolution_surface`):

* **Radius per segment** (``radius="branch"``, default): the paper assumes short
  voxel-to-voxel segments with one radius each, the local vessel radius. Our edges are a few
  millimetres long, so each edge is cut into ``n = ceil(|r_a - r_b| / (max_step *
  min(r_a, r_b)))`` equal pieces (``max_step = 0.05``, at most ``max_pieces = 16``), each with
  the linearly interpolated radius at its midpoint. At a bifurcation node the tree stores
  the parent vessel's radius, so the first edge of each child branch would start with the
  parent's (much wider) kernel, which spills into the parent and bulges: with ``"branch"``
  that edge uses its child node's radius (the branch's own). On the 1000-edge sample at
  0.5 mm this lowers the median bulge at branch nodes from 0.30 to 0.18 mm and the median
  vertex distance from 0.048 to 0.031 mm, with the same radius fidelity on straight parts
  (0.1 %). ``"interpolate"`` interpolates on every edge, ``"mean"`` uses one piece with the
  mean of the two node radii, ``"child"`` the child node's radius on every edge (2 % thin on
  tapered vessels). Radii are clamped below at 1e-3 x the largest radius (zero radii occur
  in real data).
* **Cut-off** (``cutoff=1e-3``): segment ``e`` contributes nothing at points farther than
  ``R_c = r sqrt(ln(1 / (cutoff * iso)) / ln 2)`` (3.3 r for the defaults) from the segment.
  Since ``F_e(x) <= exp(-d D^2)`` at distance ``D`` from the segment, the truncation changes
  the field by less than ``cutoff * iso`` per segment; the bounded support is also what keeps
  unrelated nearby branches from blending (Oeltze & Preim's "unwanted blending").
* **Binning**: the grid is cut into cells of 4^3 voxels; a segment is listed in every cell
  whose centre lies within ``R_c + 1.5 |h|`` of it (``|h|`` the voxel diagonal), so every voxel
  of the cell inside the support finds the segment. Only cells with a list are evaluated and
  the cost grows with the band around the vessels, not with voxels x segments. The lists are
  built on the device (``bin_count``, a scan, ``bin_fill``, sorted per cell; only the offsets
  come back); ``_bin`` is their numpy reference (``tests/test_convolution.py``: the same
  entries in the same order, bit-identical field).
* **Evaluation**: the OpenCL kernel ``cl/kernels/convolution.cl`` (16 voxels per work-item as
  one ``float16``; ``erfc`` by the Numerical Recipes Chebyshev fit, relative error < 1.2e-7, and
  ``exp`` written with operators because PoCL's built-ins are calls). :func:`convolution_field`
  is the float64 numpy reference of the same equations (``scipy.special.erf``).
* **Polygonisation**: marching cubes on the device (:mod:`vesselvtk.cl.contour`) with VTK's
  case table, over the active cells and their neighbours only: the triangles, vertices and
  normals of ``vtkFlyingEdges3D`` at ``iso`` (``tests/test_contour.py``), without reading the
  field back.
* **Point data** on the mesh: ``segment`` is the id of the exactly nearest sphere-cone of the
  tree (``conv_label`` in ``kernels/convolution.cl``: the edges listed in the vertex's cell
  give an upper bound, then cluster pruning over all edges; float32, so where two edges are
  at the same distance up to rounding either may be chosen), not the largest contributing
  kernel, so it agrees with the SDF's ``segment``; ``Radius`` is the tree's radius
  interpolated along that edge at the vertex's projection (clamped to the edge).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import functools
import math
import time

import numpy as np

from .cl import nd_range
from .errors import warn
from .geometry import (column_bounds, dot3, float32_margin, segment_clusters, tree_segments,
                       vanished_thin_edges)
from .progress import progress

if TYPE_CHECKING:  # annotations only
    import pyvista as pv

    from .tree import VesselTree


__all__ = ["convolution_field", "convolution_volume", "convolution_surface",
           "convolution_segments", "cutoff_radius"]

#: Voxels per cell edge of the binning grid (the kernel assumes 4).
CELL = 4
LN2 = math.log(2.0)


def cutoff_radius(r, iso=0.5, cutoff=1e-3):
    """Distance from a segment beyond which its kernel is dropped.

    ``R_c = r sqrt(ln(1 / (cutoff * iso)) / ln 2)``: there the Gaussian ``exp(-d R_c^2)``
    (``d = ln 2 / r^2``) equals ``cutoff * iso``.

    Examples
    --------
    >>> from vesselvtk.convolution import cutoff_radius
    >>> round(float(cutoff_radius(1.0)), 3)
    3.311
    """
    if not (0.0 < cutoff * iso < 1.0):
        raise ValueError(f"cutoff * iso must lie in (0, 1), got {cutoff * iso}")
    return np.asarray(r, np.float64) * math.sqrt(math.log(1.0 / (cutoff * iso)) / LN2)


def convolution_segments(tree, *, radius="branch", max_step=0.05, max_pieces=16):
    """The kernel segments of a tree: ``(a, b, r, edge_id)``.

    Parameters
    ----------
    tree : VesselTree
    radius : {"branch", "interpolate", "mean", "child"}
        ``"interpolate"``: each edge is cut into pieces over which the radius changes by at
        most ``max_step`` (relative to the smaller node radius), at most ``max_pieces``, each
        with the interpolated radius at its midpoint. ``"branch"`` (default): the same, but
        an edge leaving a bifurcation node uses its child node's radius throughout.
        ``"mean"``: one piece, mean radius. ``"child"``: one piece, child node radius.

    Returns
    -------
    a, b : (M, 3) float64
    r : (M,) float64
        Kernel radius (``d = ln 2 / r^2``).
    edge : (M,) int64
        Edge id (child node id) of each piece. Zero-length edges are dropped.

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.convolution import convolution_segments
    >>> t = vv.VesselTree([[0, 0, 0], [10, 0, 0]], [2.0, 1.0], [-1, 0])
    >>> a, b, r, e = convolution_segments(t)
    >>> len(r), float(r[0]).__round__(4)
    (16, 1.9688)
    """
    return _pieces(tree, tree_segments(tree), radius, max_step, max_pieces)


def _pieces(tree, segments, radius, max_step=0.05, max_pieces=16):
    """:func:`convolution_segments` from the tree's edges ``segments``
    (:func:`vesselvtk.geometry.tree_segments`)."""
    pa, pb, ra, rb, ids = segments
    rmax = float(max(ra.max(), rb.max()))
    floor = 1e-3 * rmax if rmax > 0 else 1e-3
    ra = np.maximum(ra, floor)
    rb = np.maximum(rb, floor)
    d = pb - pa
    keep = np.einsum("ij,ij->i", d, d) > (1e-9 * max(1.0, rmax)) ** 2
    if not keep.all():
        pa, pb, ra, rb, ids, d = pa[keep], pb[keep], ra[keep], rb[keep], ids[keep], d[keep]
    if radius == "mean":
        return pa, pb, 0.5 * (ra + rb), ids
    if radius == "child":
        return pa, pb, rb, ids
    if radius == "branch":
        # the first edge of each child branch of a bifurcation takes the branch's own radius
        par = np.asarray(tree.parents)
        nchild = np.bincount(par[par >= 0], minlength=len(par))
        first = nchild[par[ids]] >= 2
        ra = np.where(first, rb, ra)
    elif radius != "interpolate":
        raise ValueError("radius must be 'branch', 'interpolate', 'mean' or 'child', "
                         f"got {radius!r}")
    n = np.ceil(np.abs(ra - rb) / (max_step * np.minimum(ra, rb)) - 1e-9).astype(np.int64)
    n = np.clip(n, 1, int(max_pieces))

    def each(x):   # a value of every edge, for each of its n pieces
        return np.repeat(x, n, axis=0)
    n_k = each(n)
    k = np.arange(len(n_k)) - each(np.cumsum(n) - n)   # the piece's index on its edge
    u0 = k / n_k
    u1 = (k + 1) / n_k
    um = 0.5 * (u0 + u1)
    pa_k, d_k, ra_k = each(pa), each(d), each(ra)
    a = pa_k + u0[:, None] * d_k
    b = pa_k + u1[:, None] * d_k
    r = ra_k + um * (each(rb) - ra_k)
    return a, b, r, each(ids)


def convolution_field(tree, points, *, iso=0.5, cutoff=1e-3, radius="branch",
                      truncate=True, chunk=1 << 20):
    """Float64 numpy reference of the convolution field (the oracle of the OpenCL kernel).

    ``F(x) = sum_e 1/2 exp(-d_e rho_e^2) [erf(sqrt(d_e)(L_e - t_e)) + erf(sqrt(d_e) t_e)]``,
    ``d_e = ln 2 / r_e^2``, each term dropped beyond the segment's cut-off radius
    (:func:`cutoff_radius`) when ``truncate``. Brute force over all segments: for tests.

    Parameters
    ----------
    tree : VesselTree
    points : (P, 3) array_like
    iso, cutoff, radius
        As in :func:`convolution_surface`.
    truncate : bool
        Apply the cut-off (as the kernel does).

    Returns
    -------
    (P,) float64 ndarray

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.convolution import convolution_field
    >>> t = vv.VesselTree([[0, 0, -50], [0, 0, 50]], [1.0, 1.0], [-1, 0])
    >>> convolution_field(t, [[0, 0, 0], [1, 0, 0], [0, 0, 50]]).round(6)
    array([1. , 0.5, 0.5])
    """
    from scipy.special import erf

    a, b, r, _ = convolution_segments(tree, radius=radius)
    p = np.atleast_2d(np.asarray(points, np.float64))
    if p.shape[1:] != (3,):
        raise ValueError(f"points must have shape (P, 3), got {p.shape}")
    ref = a.min(axis=0)
    a = a - ref
    p = p - ref
    dv = b - ref - a
    length = np.linalg.norm(dv, axis=1)
    e = dv / length[:, None]
    dk = LN2 / r ** 2
    sd = np.sqrt(dk)
    rc2 = cutoff_radius(r, iso, cutoff) ** 2
    out = np.zeros(len(p))
    step = max(1, int(chunk) // max(1, len(a)))
    for i in range(0, len(p), step):
        w = p[i:i + step, None, :] - a[None]
        t = np.sum(w * e[None], axis=-1)
        c = np.cross(w, e[None])
        rho2 = np.sum(c * c, axis=-1)
        val = 0.5 * np.exp(-dk * rho2) * (erf(sd * (length - t)) + erf(sd * t))
        if truncate:
            tb = t - length
            d2 = np.where(t < 0, t * t + rho2, np.where(tb > 0, tb * tb + rho2, rho2))
            val = np.where(d2 <= rc2, val, 0.0)
        out[i:i + step] = val.sum(axis=1)
    return out


# ------------------------------------------------------------------------------------------
# grid, binning and the device evaluation


def _upload(ctx, x):
    """A read-only device copy of the array ``x`` (an empty array as 4 zeros: OpenCL has
    no empty buffers)."""
    import pyopencl as cl

    x = np.ascontiguousarray(x)
    if x.size == 0:
        x = np.zeros(4, x.dtype)
    return cl.Buffer(ctx, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR, hostbuf=x)


def _grid(a, b, r, resolution, spacing, padding):
    """Origin, spacing, dims (multiples of CELL) around the kernel segments.

    Same convention as :class:`vesselvtk.sdf.SkeletonSDF`: the skeleton's box grown by
    ``padding`` (default 2 x the largest radius) plus two voxels each side, ``resolution``
    voxels along the longest axis, cubic voxels; then each axis is rounded up to a multiple
    of 4 voxels (so a few more voxels than ``resolution`` on some axes).
    """
    lo, hi = column_bounds(np.concatenate([a, b]))
    pad = 2.0 * float(r.max()) if padding is None else float(padding)
    lo, hi = lo - pad, hi + pad
    ext = hi - lo
    if spacing is not None:
        h = float(spacing)
        if not (h > 0 and math.isfinite(h)):
            raise ValueError(f"spacing must be positive, got {spacing}")
    else:
        res = int(resolution)
        if res < 8:
            raise ValueError(f"resolution must be at least 8, got {resolution}")
        h = float(ext.max()) / (res - 5)
    n = np.ceil(ext / h - 1e-9).astype(np.int64) + 5
    n = -(-n // CELL) * CELL
    origin = 0.5 * (lo + hi) - 0.5 * (n - 1) * h
    return origin, np.full(3, h), tuple(int(v) for v in n)


def _bin(a, b, rc, origin, h, dims):
    """Cell lists: a segment is listed in each cell whose centre is within rc + 1.5|h|
    (float64, the reference of :func:`_bin_on_device`).

    Returns ``cells`` (K, 4) int32 (cx, cy, cz, list start), ``counts`` (K,) int32 and the
    concatenated ``lists`` (int32 segment indices), cells ordered by z, y, x.
    """
    # on (3, N) rows: numpy's ops over rows of three are slow
    ncell = (np.asarray(dims) // CELL)[:, None]
    hh = np.asarray(h, np.float64)[:, None]
    rv = 1.5 * float(np.sqrt(np.sum(h ** 2)))
    thr = rc + rv
    la = np.ascontiguousarray((a - origin).T)
    lb = np.ascontiguousarray((b - origin).T)
    lo = np.minimum(la, lb) - thr
    hi = np.maximum(la, lb) + thr
    # cell centre of cell c along an axis: (4c + 1.5) h
    f0 = np.ceil((lo / hh - 1.5) / CELL)
    f1 = np.floor((hi / hh - 1.5) / CELL)
    c0 = np.clip(f0, 0, ncell - 1).astype(np.int64)
    c1 = np.clip(f1, 0, ncell - 1).astype(np.int64)
    size = np.maximum(c1 - c0 + 1, 0)
    size[:, (f1 < 0).any(axis=0) | (f0 > ncell - 1).any(axis=0)] = 0
    cnt = size[0] * size[1] * size[2]
    dvs = lb - la
    seg_all, cell_all = [], []
    # process in chunks to bound memory
    budget = 1 << 22
    i = 0
    csum = np.cumsum(cnt)
    while i < len(cnt):
        base = csum[i - 1] if i else 0
        j = int(np.searchsorted(csum, base + budget, side="right"))
        j = max(j, i + 1)
        n_sl = cnt[i:j]
        seg = np.repeat(np.arange(i, j), n_sl)
        k = np.arange(len(seg)) - np.repeat(np.cumsum(n_sl) - n_sl, n_sl)
        sx, sy = size[0, seg], size[1, seg]
        ix = c0[0, seg] + k % sx
        iy = c0[1, seg] + (k // sx) % sy
        iz = c0[2, seg] + k // (sx * sy)
        w = [(c * CELL + 1.5) * hh[d, 0] - la[d, seg] for d, c in enumerate((ix, iy, iz))]
        dv = [dvs[d, seg] for d in range(3)]
        L2 = np.maximum(dot3(dv, dv), 1e-300)
        tt = np.clip(dot3(w, dv) / L2, 0.0, 1.0)
        q = [w[d] - tt * dv[d] for d in range(3)]
        dist = np.sqrt(dot3(q, q))
        ok = dist <= thr[seg] * (1 + 1e-6)
        seg_all.append(seg[ok].astype(np.int32))
        cell_all.append(ix[ok] + ncell[0, 0] * (iy[ok] + ncell[1, 0] * iz[ok]))
        i = j
    seg = np.concatenate(seg_all) if seg_all else np.zeros(0, np.int32)
    cid = np.concatenate(cell_all) if cell_all else np.zeros(0, np.int64)
    o = np.argsort(cid, kind="stable")
    seg, cid = seg[o], cid[o]
    ucell, start, counts = np.unique(cid, return_index=True, return_counts=True)
    cx = ucell % ncell[0, 0]
    cy = (ucell // ncell[0, 0]) % ncell[1, 0]
    cz = ucell // (ncell[0, 0] * ncell[1, 0])
    cells = np.stack([cx, cy, cz, start], axis=1).astype(np.int32)
    return cells, counts.astype(np.int32), seg.astype(np.int32)


def _bin_on_device(rt, prg, rec_buf, a, b, thr, origin, h, dims):
    """The cell lists of :func:`_bin` built on the device (``bin_count``, the scan,
    ``bin_fill``, ``conv_sort_lists`` in ``kernels/convolution.cl``), with the threshold
    ``thr`` per segment (grown past float32 rounding: the lists hold at least ``_bin``'s
    entries, in the same order). Only the offsets come back, for the active cells.

    Returns ``cells`` (K, 4) int32 (cx, cy, cz, list start), ``counts`` (K,) int32, the
    device buffers of the lists and of every cell's offsets (uint32, ncells + 1) and the
    events (the last: the lists are sorted).
    """
    from .cl.cellgrid import bin_into_cells, cell_ranges

    nc = tuple(int(v) for v in np.asarray(dims) // CELL)
    la, lb = a - origin, b - origin
    boxes, hitoff, n_hits = cell_ranges(np.minimum(la, lb) - thr[:, None],
                                        np.maximum(la, lb) + thr[:, None], h, nc)
    ncells = nc[0] * nc[1] * nc[2]
    rt.check_memory(f"the convolution surface's cell lists ({n_hits:,} candidate cells)",
                    20 * n_hits + 9 * ncells, 4 * n_hits,
                    hint="lower the resolution or increase the spacing")
    lists = bin_into_cells(rt, prg, rec_buf, len(a), boxes, hitoff, n_hits, nc, h, 0.0, -1.0)
    ev_sort = rt.kernel(prg, "conv_sort_lists")(
        rt.queue, *nd_range((ncells,)), lists.offsets, np.int32(ncells), lists.lists,
        wait_for=[lists.events["bin_fill"][0]])
    offsets = lists.offsets_array().astype(np.int64)
    counts = np.diff(offsets)
    active = np.flatnonzero(counts)
    cells = np.empty((len(active), 4), np.int32)
    cells[:, 0] = active % nc[0]
    cells[:, 1] = (active // nc[0]) % nc[1]
    cells[:, 2] = active // (nc[0] * nc[1])
    cells[:, 3] = offsets[active]
    ev = lists.events
    events = [*ev["upload"], *ev["bin_count"], *ev["scan"], *ev["bin_fill"], ev_sort]
    return cells, counts[active].astype(np.int32), lists.lists, lists.offsets, events


def _records(a, b, r, edge, origin, rc, thr=None):
    la = a - origin
    dv = b - a
    length = np.linalg.norm(dv, axis=1)
    e = dv / length[:, None]
    d = LN2 / r ** 2
    rec = np.zeros((len(a), 16), np.float32)
    rec[:, 0:3] = la
    rec[:, 3:6] = e
    rec[:, 6] = length
    rec[:, 7] = d
    rec[:, 8] = np.sqrt(d)
    rec[:, 9] = (rc * (1 + 1e-6)) ** 2
    rec[:, 10] = r
    if thr is not None:
        rec[:, 11] = thr
    rec[:, 15] = edge.astype(np.int32).view(np.float32)
    return rec


def convolution_field_cl(tree, points, *, iso=0.5, cutoff=1e-3, radius="branch",
                         device=None):
    """The OpenCL kernel's field at arbitrary points (brute force over segments, float32).

    For tests against :func:`convolution_field`; use :func:`convolution_volume` for grids.
    """
    import pyopencl as cl

    from .cl import get_runtime

    a, b, r, edge = convolution_segments(tree, radius=radius)
    p = np.atleast_2d(np.asarray(points, np.float64))
    origin = a.min(axis=0)
    rc = cutoff_radius(r, iso, cutoff)
    rec = _records(a, b, r, edge, origin, rc)
    n = len(p)
    m = -(-max(n, 1) // 16) * 16
    q = np.zeros((m, 3), np.float32)
    q[:n] = p - origin
    rt = get_runtime(device)
    mf = cl.mem_flags
    ctx = rt.context
    bufs = [_upload(ctx, x) for x in (rec, q[:, 0], q[:, 1], q[:, 2])]
    out = cl.Buffer(ctx, mf.WRITE_ONLY, m * 4)
    k = rt.kernel(rt.program("convolution.cl"), "conv_points")
    k(rt.queue, *nd_range((m // 16,)), bufs[0], np.int32(len(rec)), bufs[1], bufs[2], bufs[3],
      out, np.int32(m // 16))
    res = np.empty(m, np.float32)
    cl.enqueue_copy(rt.queue, res, out)
    return res[:n].astype(np.float64)


def _device_field(tree, resolution, spacing, padding, iso, cutoff, radius, device, tim):
    """The convolution field on the grid, enqueued into a device buffer (see
    :func:`convolution_volume`); returns the grid, the cell lists and the buffers."""
    import pyopencl as cl

    from .cl import get_runtime

    t0 = time.perf_counter()
    segments = tree_segments(tree)
    a, b, r, edge = _pieces(tree, segments, radius)
    if len(a) == 0:
        raise ValueError("every edge of the tree has zero length: a convolution surface "
                         "needs at least one edge between two distinct positions")
    rc = cutoff_radius(r, iso, cutoff)
    origin, h, dims = _grid(a, b, r, resolution, spacing, padding)
    nvox = dims[0] * dims[1] * dims[2]
    if nvox * 4 > 8 * 2 ** 30:
        raise MemoryError(f"convolution grid {dims} needs {nvox * 4 / 2**30:.1f} GiB; "
                          "lower the resolution or increase the spacing")
    rt = get_runtime(device)
    ctx, q = rt.context, rt.queue
    mf = cl.mem_flags
    prg = rt.program("convolution.cl")

    upload = functools.partial(_upload, ctx)
    # the binning threshold, grown past float32 rounding (see bin_count in convolution.cl)
    thr = (rc + 1.5 * float(np.linalg.norm(h))) * (1 + 1e-5) + 1e-4 * float(h[0])
    rec = _records(a, b, r, edge, origin, rc, thr)
    rec_buf = upload(rec)
    cells, counts, lists_buf, offsets_buf, bin_events = _bin_on_device(
        rt, prg, rec_buf, a, b, thr, origin, h, dims)
    t1 = time.perf_counter()
    tim["segments"] = len(rec)
    tim["active_cells"] = len(cells)
    tim["pairs"] = int(counts.sum()) * CELL ** 3
    tim["bin_ms"] = (t1 - t0) * 1e3

    nb = -(-nvox * 4 // 64) * 64   # whole 64-byte words: one zeroing kernel
    rt.check_memory(f"a convolution grid of {dims[0]} x {dims[1]} x {dims[2]} voxels", nb, nb,
                    hint="lower the resolution or increase the spacing")
    field_buf = cl.Buffer(ctx, mf.READ_WRITE, nb)
    ev_fill = rt.zero(field_buf, nb)
    ev_k = None
    bufs = {"cells": upload(cells), "counts": upload(counts), "lists": lists_buf,
            "offsets": offsets_buf}
    if len(cells):
        ev_k = rt.kernel(prg, "conv_field")(
            q, *nd_range((4 * len(cells),)), rec_buf, bufs["cells"], bufs["counts"],
            bufs["lists"], np.int32(len(cells)), np.int32(dims[0]), np.int32(dims[1]),
            *(np.float32(v) for v in h), field_buf, wait_for=[ev_fill, bin_events[-1]])
    return dict(rt=rt, field=field_buf, events=(*bin_events, ev_fill, ev_k),
                done=ev_k or ev_fill,
                origin=origin, h=h, dims=dims, cells=cells, edge=edge, bufs=bufs, t1=t1,
                segments=segments)


def convolution_volume(tree, resolution=128, *, spacing=None, padding=None, iso=0.5,
                       cutoff=1e-3, radius="branch", device=None, timings=None):
    """The convolution field sampled on a grid, computed by the OpenCL kernel.

    Parameters are those of :func:`convolution_surface`.

    Returns
    -------
    pyvista.ImageData
        Point data ``"field"`` (float32, ``iso`` on the surface, larger inside).

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.convolution import convolution_volume
    >>> t = vv.VesselTree([[0, 0, 0], [10, 0, 0]], [1.0, 1.0], [-1, 0])
    >>> img = convolution_volume(t, resolution=32)
    >>> img.dimensions
    (32, 16, 16)
    """
    import pyopencl as cl
    import pyvista as pv

    from .cl import profile_ms

    tim = {} if timings is None else timings
    st = _device_field(tree, resolution, spacing, padding, iso, cutoff, radius, device, tim)
    dims = st["dims"]
    field = np.empty(dims[0] * dims[1] * dims[2], np.float32)
    cl.enqueue_copy(st["rt"].queue, field, st["field"], wait_for=[st["done"]])
    t2 = time.perf_counter()
    tim["kernel_ms"] = profile_ms(*st["events"])
    tim["field_wall_ms"] = (t2 - st["t1"]) * 1e3
    img = pv.ImageData(dimensions=dims, spacing=tuple(st["h"]), origin=tuple(st["origin"]))
    img.point_data["field"] = field
    img.set_active_scalars("field")
    return img


def convolution_surface(tree: VesselTree, resolution: int = 128, *,
                        spacing: float | None = None, padding: float | None = None,
                        iso: float = 0.5, cutoff: float = 1e-3, radius: str = "branch",
                        label: bool = True, device: str | None = None,
                        timings: dict | None = None, progress_bar: bool = False) -> pv.PolyData:
    """Convolution surface of a vessel tree (Oeltze & Preim 2004, 2005) as a triangle mesh.

    Parameters
    ----------
    tree : VesselTree
    resolution : int, default 128
        Voxels along the longest axis of the sampling grid (cubic voxels; each axis is then
        rounded up to a multiple of 4). Ignored when ``spacing`` is given.
    spacing : float, optional
        Voxel size in the tree's units (e.g. 0.5 for 0.5 mm).
    padding : float, optional
        Margin around the skeleton's box (default 2 x the largest radius; two more voxels
        are always added).
    iso : float, default 0.5
        Iso-value; with the unit normalisation an isolated straight segment of radius ``r``
        gives its surface at distance ``r`` for ``iso = 0.5``.
    cutoff : float, default 1e-3
        Kernel support: a segment is dropped where its Gaussian falls below
        ``cutoff * iso`` (distance ``3.3 r`` for the defaults; :func:`cutoff_radius`).
    radius : {"branch", "interpolate", "mean", "child"}
        Radius per kernel segment (:func:`convolution_segments`).
    label : bool, default True
        Add point data ``segment`` (nearest edge id of the exact sphere-cone union) and
        ``Radius`` (the tree's interpolated radius there). With labels, a warning counts
        the edges thinner than a voxel that got no vertex (they vanish, or their vessels
        break into blobs).
    device : optional
        OpenCL device (see :func:`vesselvtk.cl.get_runtime`).
    timings : dict, optional
        Filled with the stages' times in ms and sizes (``bin_ms``, ``kernel_ms`` (the
        field's kernels), ``field_wall_ms``, ``contour_ms``, ``contour_kernel_ms``,
        ``label_ms``, ``label_kernel_ms``, ``kernels_ms`` (all device time), ``total_ms``,
        ``segments``, ``active_cells``, ``pairs``).
    progress_bar : bool, default False
        Show a progress bar over the stages (field, contour, labels; ``tqdm``).

    Returns
    -------
    pyvista.PolyData
        Triangles with normals, point data ``segment`` (int32) and ``Radius`` (float32).

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.convolution import convolution_surface
    >>> tree = vv.VesselTree([[0, 0, 0], [10, 0, 0], [15, 5, 0], [15, -5, 0]],
    ...                      [1.0, 1.0, 0.8, 0.8], [-1, 0, 1, 1])
    >>> mesh = convolution_surface(tree, resolution=64)
    >>> sorted(set(mesh.point_data["segment"].tolist()))
    [1, 2, 3]
    """
    from .cl import profile_ms
    from .cl.contour import marching_cubes, read_mesh, to_polydata

    tim = {} if timings is None else timings
    bar = progress(3, "convolution surface", enabled=progress_bar)
    t0 = time.perf_counter()
    st = _device_field(tree, resolution, spacing, padding, iso, cutoff, radius, device, tim)
    rt, h, cells = st["rt"], st["h"], st["cells"]
    # while the field's kernels run: the labels' inputs on the host, then the contour
    lab = _label_inputs(tree, st) if label else None
    bar.update(1)
    t1 = time.perf_counter()
    tim["field_wall_ms"] = (t1 - st["t1"]) * 1e3
    mc = marching_cubes(rt, st["field"], st["dims"], cells[:, :3], iso, h,
                        wait_for=[st["done"]])
    ev_label = None
    if lab is not None and mc["n_points"]:
        ev_label, seg_buf, rad_buf = _enqueue_labels(rt, lab, mc)
    pos, nrm, tri = read_mesh(rt, mc)
    bar.update(1)
    t2 = time.perf_counter()
    tim["kernel_ms"] = profile_ms(*st["events"])
    tim["contour_ms"] = (t2 - t1) * 1e3
    tim["contour_kernel_ms"] = mc["kernel_ms"]()
    points = pos.astype(np.float64) + st["origin"]
    arrays: dict[str, np.ndarray] = {}
    if label:
        seg = np.empty(mc["n_points"], np.int32)
        rad = np.empty(mc["n_points"], np.float32)
        if ev_label is not None:
            import pyopencl as cl

            cl.enqueue_copy(rt.queue, seg, seg_buf, wait_for=[ev_label])
            cl.enqueue_copy(rt.queue, rad, rad_buf).wait()
        arrays.update(segment=seg, Radius=rad)
        _, _, ra, rb, edges = st["segments"]
        lost = vanished_thin_edges(st["segments"], seg, float(np.max(h)))
        if lost.size and seg.size:   # (an empty surface has another cause: iso, cutoff)
            warn(f"{lost.size} of {edges.size} edges have no surface in the convolution "
                 f"mesh: their radius (down to {min(ra.min(), rb.min()):.3g}) is under the "
                 f"grid's voxel size {float(np.max(h)):.3g}, and the thin vessels that remain "
                 f"may be strings of blobs; a finer spacing keeps them")
    mesh = to_polydata(points, nrm, tri, **arrays)
    bar.update(1)
    bar.close()
    t3 = time.perf_counter()
    tim["label_ms"] = (t3 - t2) * 1e3
    tim["label_kernel_ms"] = profile_ms(ev_label)
    tim["kernels_ms"] = tim["kernel_ms"] + tim["contour_kernel_ms"] + tim["label_kernel_ms"]
    tim["total_ms"] = (t3 - t0) * 1e3
    tim["dims"] = st["dims"]
    tim["spacing"] = float(h[0])
    return mesh


def _label_inputs(tree, st):
    """The device inputs of ``conv_label`` for the grid of ``st`` (:func:`_device_field`):
    the tree's exact records in clusters (:func:`vesselvtk.geometry.segment_clusters`) and
    the binning's cell lists, which give the first bound."""
    rt, h, dims = st["rt"], st["h"], st["dims"]
    a, b, ra, rb, ids = st["segments"]
    clu = segment_clusters(a, b, ra, rb, ids, st["origin"], float32_margin(h, dims),
                           tree.n_nodes)
    up = functools.partial(_upload, rt.context)
    bufs = st["bufs"]
    return (up(clu["records"]), up(clu["spheres"]), up(clu["clusters"]),
            np.int32(len(clu["clusters"])), np.int32(len(ids)), up(clu["index"]),
            bufs["offsets"], bufs["lists"], up(st["edge"].astype(np.int32)),
            *(np.int32(v) for v in np.asarray(dims) // CELL),
            *(np.float32(1.0 / (CELL * v)) for v in h))


def _enqueue_labels(rt, lab, mc):
    """Enqueue the vertex labels (``conv_label`` in ``kernels/convolution.cl``): the exactly
    nearest edge of the tree's sphere-cone union at each vertex and its radius there
    (float32, on the device); ``lab`` from :func:`_label_inputs`."""
    import pyopencl as cl

    nv = mc["n_points"]
    seg_buf = cl.Buffer(rt.context, cl.mem_flags.WRITE_ONLY, 4 * nv)
    rad_buf = cl.Buffer(rt.context, cl.mem_flags.WRITE_ONLY, 4 * nv)
    ev = rt.kernel(rt.program("convolution.cl"), "conv_label")(
        rt.queue, *nd_range((-(-nv // 16),)), mc["pos"], np.int32(nv), *lab, seg_buf,
        rad_buf, wait_for=mc["events"])
    return ev, seg_buf, rad_buf
