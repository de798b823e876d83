"""Exact sphere-cone distances in numpy float64: the oracle of the OpenCL kernels.

Each edge of a vessel tree is a *sphere-cone*: the convex hull of the spheres at its two
nodes (a "round cone"). The vessel surface is the union of all sphere-cones and its signed
distance is the minimum over the edges, negative inside (Lichtenberg et al., "Distance
Field Visualization and 2D Abstraction of Vessel Tree Structures with on-the-fly
Parameterization", VCBM 2019, DOI 10.2312/vcbm.20191251, Eq. 1-2).

The seed's Eq. 2 has a typo (the axes must be ``i = (l, -r_d)/s`` and ``j = (r_d, l)/s``)
and its degenerate branch of Eq. 1 is wrong; this module implements the corrected form
(``shared/reference/algorithms.md`` section 1, pitfalls P1 and P1b):

* regular case ``s > |r_d|``: with ``q = (x, rho)`` the axial and radial coordinates of the
  query point relative to sphere ``a``, ``l = sqrt(s**2 - r_d**2)``, ``n = (r_d, l)/s``,
  ``t = (l, -r_d)/s`` and ``u = <t, q>``:
  ``u < 0 -> |q| - r_a``; ``u > l -> |q - (s, 0)| - r_b``; else ``<n, q> - r_a``;
* degenerate case ``s <= |r_d|`` (one sphere contains the other, or a zero-length edge):
  the signed distance of the larger sphere.

Everything here is float64 and vectorised; :func:`exact_sdf` works in chunks so that its
memory stays bounded whatever the number of points.
"""

from __future__ import annotations

import numpy as np

from .errors import TreeError

__all__ = ["exact_sdf", "ray_sphere_cone", "sphere_cone_distance", "tree_segments",
           "union_distance", "label_points", "as_points", "column_bounds", "segment_boxes",
           "dot3", "cross3", "segment_records", "segment_clusters",
           "float32_margin"]

#: Default number of (point, edge) pairs evaluated at once by :func:`exact_sdf`
#: (about 20 float64 temporaries each: ~100 MB).
DEFAULT_CHUNK_PAIRS = 1 << 19


def column_bounds(x):
    """Per-column minimum and maximum of an (N, k) array, as two (k,) float64 arrays.

    The same as ``x.min(axis=0), x.max(axis=0)`` on a transposed copy: numpy's axis-0
    reductions over rows of three are about 10x slower than contiguous row reductions (the
    host setup of the SDF builds).

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.geometry import column_bounds
    >>> lo, hi = column_bounds(np.array([[0.0, 5.0, -1.0], [2.0, 3.0, 4.0]]))
    >>> lo.tolist(), hi.tolist()
    ([0.0, 3.0, -1.0], [2.0, 5.0, 4.0])
    """
    xt = np.ascontiguousarray(np.asarray(x, np.float64).T)
    return xt.min(axis=1), xt.max(axis=1)


def dot3(x, y):
    """Dot products of vectors given as their three coordinate arrays (``x[0]``, ``x[1]``,
    ``x[2]``: a (3, ...) array or a list of three arrays); numpy's reductions over rows of
    three, ``(x * y).sum(-1)``, are several times slower.

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.geometry import dot3
    >>> dot3(np.array([[1.0, 2.0], [0.0, 1.0], [2.0, 0.0]]), np.ones((3, 2))).tolist()
    [3.0, 3.0]
    """
    return x[0] * y[0] + x[1] * y[1] + x[2] * y[2]


def cross3(x, y):
    """Cross products of vectors given as their three coordinate arrays, as their three
    coordinate arrays (a tuple; ``np.array`` of it is (3, ...)), as ``np.cross`` computes
    them on (..., 3) rows (bit for bit).

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.geometry import cross3
    >>> np.array(cross3([1.0, 0.0, 0.0], [0.0, 1.0, 0.0])).tolist()
    [0.0, 0.0, 1.0]
    """
    return (x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0])


def segment_boxes(a, b, ra, rb):
    """Axis-aligned boxes (lo, hi), each (M, 3), of the sphere-cones of segments
    ``a``-``b`` (M, 3) with end radii ``ra``, ``rb`` (M,).

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.geometry import segment_boxes
    >>> lo, hi = segment_boxes(np.zeros((1, 3)), np.array([[10.0, 0, 0]]), np.array([2.0]),
    ...                        np.array([1.0]))
    >>> lo.tolist(), hi.tolist()
    ([[-2.0, -2.0, -2.0]], [[11.0, 2.0, 2.0]])
    """
    return (np.minimum(a - ra[:, None], b - rb[:, None]),
            np.maximum(a + ra[:, None], b + rb[:, None]))


def tree_segments(tree):
    """Return ``(a, b, ra, rb, edge_ids)`` for the edges of ``tree``.

    ``tree`` is anything with ``points`` (N, 3), ``radii`` (N,) and ``parents`` (N,)
    (-1 for the root). Edge ``e`` runs from node ``parents[e]`` (``a``) to node ``e``
    (``b``); ``edge_ids`` are the child node ids, ascending.

    Raises
    ------
    TreeError
        If the tree has no edges, or its arrays do not fit together.
    """
    try:
        points = np.asarray(tree.points, dtype=np.float64)
        radii = np.asarray(tree.radii, dtype=np.float64)
        parents = np.asarray(tree.parents, dtype=np.int64)
    except AttributeError as err:
        raise TypeError(f"expected a tree with points, radii and parents, got {type(tree).__name__}") from err
    n = len(points)
    if points.ndim != 2 or points.shape[1:] != (3,) or radii.shape != (n,) or parents.shape != (n,):
        raise TreeError(f"tree arrays do not fit: points {points.shape}, radii {radii.shape}, "
                        f"parents {parents.shape}")
    ids = np.flatnonzero(parents >= 0).astype(np.int64)
    if ids.size == 0:
        raise TreeError("the tree has no edges (it needs at least two nodes joined by an edge)")
    if parents.max() >= n:
        raise TreeError("parent index out of range", nodes=np.flatnonzero(parents >= n))
    par = parents[ids]
    return points[par], points[ids], radii[par], radii[ids], ids


def vanished_thin_edges(segments, seen, h, level=0.0) -> np.ndarray:
    """The edges thinner than a voxel (both end radii + ``level`` under ``h``) that have no
    vertex in a mesh: ``segments`` from :func:`tree_segments`, ``seen`` the mesh's
    ``segment`` point data. What a level set sampled at ``h`` loses.

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.geometry import tree_segments, vanished_thin_edges
    >>> t = vv.VesselTree([[0, 0, 0], [10, 0, 0], [20, 0, 0]], [2.0, 2.0, 0.2], [-1, 0, 1])
    >>> vanished_thin_edges(tree_segments(t), [1, 1], h=1.0).tolist()
    []
    >>> t = vv.VesselTree([[0, 0, 0], [10, 0, 0], [20, 0, 0]], [2.0, 0.3, 0.2], [-1, 0, 1])
    >>> vanished_thin_edges(tree_segments(t), [1, 1], h=1.0).tolist()
    [2]
    """
    _, _, ra, rb, edges = segments
    thin = edges[np.maximum(ra, rb) + level < h]
    seen = np.asarray(seen, np.int64)
    if not thin.size or not seen.size:
        return thin
    hit = np.zeros(max(int(edges.max()), int(seen.max())) + 1, bool)   # (no sort: O(n))
    hit[seen[seen >= 0]] = True
    return thin[~hit[thin]]


def segment_records(a, b, ra, rb, ids, origin):
    """Pack segments into the kernels' float16 records (see ``kernels/sphere_cone.h``).

    Coordinates are made local (``- origin``) in float64 before the cast to float32.
    The larger sphere becomes end ``a``; an edge where one sphere contains the other (or
    of zero length) becomes that sphere.

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.geometry import segment_records
    >>> rec = segment_records([[0, 0, 0]], [[10, 0, 0]], [1.0], [2.0], [1], np.zeros(3))
    >>> rec[0, :3].tolist(), float(rec[0, 6]), rec[0, 15:].view(np.int32).tolist()
    ([10.0, 0.0, 0.0], 10.0, [1])
    """
    a = np.asarray(a, np.float64) - origin
    b = np.asarray(b, np.float64) - origin
    ra = np.asarray(ra, np.float64)
    rb = np.asarray(rb, np.float64)
    swap = rb > ra
    if swap.any():
        a[swap], b[swap] = b[swap], a[swap].copy()
        ra, rb = np.maximum(ra, rb), np.minimum(ra, rb)
    d = b - a
    s = np.sqrt(np.einsum("ij,ij->i", d, d))
    rd = ra - rb  # >= 0
    aa = np.abs(a)  # the largest coordinate, column by column (axis-1 reductions are slow)
    scale = np.maximum(np.maximum(np.maximum(aa[:, 0], aa[:, 1]), aa[:, 2]), 1.0)
    regular = (s > rd) & (s > 1e-12 * scale)
    rec = np.zeros((len(ids), 16), np.float32)
    rec[:, 0:3] = a
    rec[:, 7] = ra
    if regular.all():  # the common case: no selects
        l = np.sqrt(s * s - rd * rd)
        rec[:, 3:6] = d / s[:, None]
        rec[:, 6], rec[:, 8], rec[:, 9], rec[:, 10] = s, rb, rd / s, l / s
        rec[:, 11], rec[:, 12] = l * l, rd * rd
    else:
        s1 = np.where(regular, s, 1.0)
        rec[:, 3:6] = np.where(regular[:, None], d / s1[:, None], np.array([1.0, 0.0, 0.0]))
        l = np.sqrt(np.maximum(s1 * s1 - rd * rd, 0.0))
        rec[:, 6] = np.where(regular, s, 0.0)
        rec[:, 8] = np.where(regular, rb, ra)
        rec[:, 9] = np.where(regular, rd / s1, 1.0)
        rec[:, 10] = np.where(regular, l / s1, 0.0)
        rec[:, 11] = np.where(regular, l * l, 0.0)
        rec[:, 12] = np.where(regular, rd * rd, 1.0)
    rec[:, 15] = np.asarray(ids, np.int32).view(np.float32)
    return rec


def float32_margin(spacing, dims) -> float:
    """The float32 rounding margin of the kernels' distances on a grid (local coordinates):
    1e-4 of a voxel diagonal plus 4e-6 of the grid's extent.

    Examples
    --------
    >>> from vesselvtk.geometry import float32_margin
    >>> round(float32_margin([1.0, 1.0, 1.0], (100, 50, 50)), 6)
    0.000573
    """
    h = np.asarray(spacing, np.float64)
    return 1e-4 * float(np.linalg.norm(h)) + 4e-6 * float(np.max(np.asarray(dims) * h))


def segment_clusters(a, b, ra, rb, ids, origin, eps: float, n_nodes: int) -> dict:
    """The segments' records in a Morton order of their midpoints, grouped in clusters of 16
    with bounding spheres: what the kernels' cluster pruning walks (``kernels/clusters.h``).

    A segment's sphere (centre: its midpoint, radius: half its length plus its larger
    radius) holds its sphere-cone; a cluster's sphere holds its members' spheres. Both are
    grown by ``eps`` (the float32 rounding of the distances in the kernels) and a relative
    1e-5, so a segment or cluster whose sphere is farther than a bound from a point cannot
    come nearer.

    Returns a dict: ``records`` (N, 16) float32 (:func:`segment_records`, in Morton order),
    ``spheres`` (N, 4) and ``clusters`` (ceil(N / 16), 4) float32 (centre, radius; local
    coordinates ``- origin``), ``index`` (``n_nodes``,) int32: the row of each edge id (-1
    for the root).

    Examples
    --------
    >>> import numpy as np, vesselvtk as vv
    >>> from vesselvtk.geometry import segment_clusters, tree_segments
    >>> t = vv.VesselTree([[0, 0, 0], [10, 0, 0], [20, 0, 0]], [1.0, 1.0, 1.0], [-1, 0, 1])
    >>> c = segment_clusters(*tree_segments(t), np.zeros(3), 1e-4, t.n_nodes)
    >>> c["clusters"].shape, c["index"].tolist()
    ((1, 4), [-1, 0, 1])
    """
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    n = len(ids)
    mid = 0.5 * (a + b) - origin
    rho = ((0.5 * np.linalg.norm(b - a, axis=1) + np.maximum(ra, rb)) * (1 + 1e-5) + 1e-4
           + eps)
    # clusters of 16 segments consecutive along a Morton order of their midpoints
    lo, hi = column_bounds(mid)
    qm = np.clip((mid - lo) / max(float((hi - lo).max()), 1e-9) * 1023, 0, 1023).astype(np.int64)
    code = np.zeros(n, np.int64)
    for k in range(3):  # bit b of axis k to bit 3 b + k (the magic-number bit spread)
        v = np.ascontiguousarray(qm[:, k])
        v = (v | (v << 16)) & 0x030000FF
        v = (v | (v << 8)) & 0x0300F00F
        v = (v | (v << 4)) & 0x030C30C3
        v = (v | (v << 2)) & 0x09249249
        code |= v << k
    perm = np.argsort(code, kind="stable")
    rec = segment_records(a, b, ra, rb, ids, origin)[perm]
    pm, pr = mid[perm], rho[perm]
    sph = np.zeros((n, 4), np.float32)
    sph[:, :3], sph[:, 3] = pm, pr
    starts = np.arange(0, n, 16)
    pmt = np.ascontiguousarray(pm.T)   # (reductions along rows of three are slow)
    centre = 0.5 * (np.minimum.reduceat(pmt, starts, axis=1)
                    + np.maximum.reduceat(pmt, starts, axis=1)).T
    owner = np.arange(n) // 16
    reach = np.linalg.norm(pm - centre[owner], axis=1) + pr
    clus = np.zeros((len(starts), 4), np.float32)
    clus[:, :3] = centre
    clus[:, 3] = np.maximum.reduceat(reach, starts) * (1 + 1e-5) + 1e-4 + eps
    index = np.full(int(n_nodes), -1, np.int32)
    index[np.asarray(ids)[perm]] = np.arange(n, dtype=np.int32)
    return {"records": rec, "spheres": sph, "clusters": clus, "index": index}


def as_points(points, what: str = "points") -> np.ndarray:
    """``points`` as an (M, 3) float64 array (one point may be given as (3,)); a clear
    ``ValueError`` for any other shape and for coordinates that are not finite (naming the
    first such row).

    Examples
    --------
    >>> from vesselvtk.geometry import as_points
    >>> as_points([1, 2, 3]).shape
    (1, 3)
    >>> as_points([[0, 0, 0], [1, float("nan"), 0]])
    Traceback (most recent call last):
    ...
    ValueError: points: 1 of 2 are not finite (the first is row 1: [1.0, nan, 0.0])
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim == 1:
        p = p.reshape(1, 3)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{what} must have shape (M, 3), got {p.shape}")
    if not np.isfinite(p).all():
        bad = np.flatnonzero(~np.isfinite(p).all(axis=1))
        raise ValueError(f"{what}: {len(bad)} of {len(p)} are not finite (the first is row "
                         f"{bad[0]}: {p[bad[0]].tolist()})")
    return p


def _pair_distance(w, d, s, ra, rb):
    """Signed distance of points to sphere-cones, broadcasting.

    ``w`` = point - a (..., 3); ``d`` = b - a (..., 3); ``s`` = |d|; radii ``ra``, ``rb``.
    """
    return _pair_distance_xyz([w[..., k] for k in range(3)], [d[..., k] for k in range(3)],
                              s, ra, rb)


def _pair_distance_xyz(w, d, s, ra, rb):
    """:func:`_pair_distance` of ``w`` and ``d`` given as their three coordinate arrays
    (numpy's reductions over rows of three are slow); the same values bit for bit."""
    rd = ra - rb
    regular = s > np.abs(rd)
    s_safe = np.where(regular, s, 1.0)
    e = [dk / s_safe for dk in d]
    x = dot3(w, e)
    ww = dot3(w, w)
    # radial term as |w x e|^2 (no cancellation near the axis)
    c = cross3(w, e)
    rho = np.sqrt(dot3(c, c))
    l = np.sqrt(np.maximum(s_safe * s_safe - rd * rd, 0.0))
    u = (l * x - rd * rho) / s_safe
    dist_a = np.sqrt(ww) - ra
    wb = [w[k] - d[k] for k in range(3)]
    dist_b = np.sqrt(dot3(wb, wb)) - rb
    side = (rd * x + l * rho) / s_safe - ra
    reg = np.where(u < 0.0, dist_a, np.where(u > l, dist_b, side))
    # degenerate: the larger sphere
    big = np.where(ra >= rb, dist_a, dist_b)
    return np.where(regular, reg, big)


def sphere_cone_distance(points, a, b, ra, rb):
    """Signed distance from points to one sphere-cone (round cone).

    Parameters
    ----------
    points : (M, 3) array_like
        Query points.
    a, b : (3,) array_like
        The centres of the two spheres.
    ra, rb : float
        Their radii (0 is allowed: a cone ending in a point).

    Returns
    -------
    (M,) ndarray of float64
        Negative inside, zero on the surface, the Euclidean distance outside.

    Examples
    --------
    >>> from vesselvtk.geometry import sphere_cone_distance
    >>> d = sphere_cone_distance([[13, 0, 0], [5, 0, 0], [5, 4, 0]], (0, 0, 0), (10, 0, 0), 2.0, 1.0)
    >>> d.round(6)
    array([ 2.     , -1.5    ,  2.47995])
    """
    p = np.atleast_2d(np.asarray(points, dtype=np.float64))
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    d = b - a
    s = np.sqrt(np.sum(d * d))
    return _pair_distance(p - a, d, s, np.float64(ra), np.float64(rb))


def ray_sphere_cone(origins, directions, a, b, ra, rb):
    """First intersection of rays with one sphere-cone (round cone), float64.

    The round cone is convex, so its first boundary point along a ray is the least of the
    roots of its frustum's infinite cone whose axial coordinate lies on the frustum (the band
    between the two tangent circles) and the first roots of the two spheres (after Quilez's
    round-cone intersector, with both cone roots tested). The equations are those of
    ``SC_RAY`` in ``cl/kernels/sphere_cone.h``, whose oracle this is.

    Parameters
    ----------
    origins, directions : (M, 3) array_like
        Ray origins, and unit directions.
    a, b : (3,) array_like
        The centres of the two spheres.
    ra, rb : float
        Their radii.

    Returns
    -------
    (M,) ndarray of float64
        The ray parameter ``t >= 0`` of the first intersection, ``inf`` where the ray misses
        (or starts inside).

    Examples
    --------
    >>> from vesselvtk.geometry import ray_sphere_cone
    >>> ray_sphere_cone([[5, -10, 0], [5, -10, 5]], [[0, 1, 0], [0, 1, 0]],
    ...                 (0, 0, 0), (10, 0, 0), 2.0, 1.0).round(6)
    array([8.492443,      inf])
    """
    o = np.atleast_2d(np.asarray(origins, dtype=np.float64))
    d = np.atleast_2d(np.asarray(directions, dtype=np.float64))
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if rb > ra:  # the kernel's records keep the larger sphere at a
        a, b, ra, rb = b, a, rb, ra
    ra, rb = float(ra), float(rb)
    ba = b - a
    s2 = float(ba @ ba)
    rr = ra - rb
    oa = o - a
    m1, m2 = oa @ ba, d @ ba
    m3, m5 = np.einsum("ij,ij->i", d, oa), np.einsum("ij,ij->i", oa, oa)
    best = np.full(len(o), np.inf)
    d2 = s2 - rr * rr
    if d2 > 0:  # a frustum exists (otherwise one sphere holds the other)
        k2 = d2 - m2 * m2
        k1 = d2 * m3 - m1 * m2 + m2 * rr * ra
        k0 = d2 * m5 - m1 * m1 + 2 * m1 * rr * ra - s2 * ra * ra
        h = k1 * k1 - k0 * k2
        with np.errstate(invalid="ignore", divide="ignore"):
            sh = np.sqrt(np.maximum(h, 0.0))
            for t in ((-k1 - sh) / k2, (-k1 + sh) / k2):
                y = m1 - ra * rr + t * m2
                ok = (h >= 0) & np.isfinite(t) & (t >= 0) & (y > 0) & (y < d2)
                best = np.where(ok & (t < best), t, best)
    for c, r in ((a, ra), (b, rb)):
        oc = o - c
        mc = np.einsum("ij,ij->i", d, oc)
        hc = mc * mc - np.einsum("ij,ij->i", oc, oc) + r * r
        with np.errstate(invalid="ignore"):
            t = -mc - np.sqrt(np.maximum(hc, 0.0))
        ok = (hc >= 0) & (t >= 0)
        best = np.where(ok & (t < best), t, best)
    return best


def exact_sdf(tree, points, *, chunk: int = DEFAULT_CHUNK_PAIRS) -> tuple[np.ndarray, np.ndarray]:
    """Exact signed distance of the union of the tree's sphere-cones, and the nearest edge.

    Brute force over all edges, float64, vectorised and chunked: at most ``chunk``
    (point, edge) pairs are in memory at once. Coordinates are taken relative to the
    tree's bounding box corner, so trees far from the origin keep their precision.

    Parameters
    ----------
    tree : VesselTree or any object with ``points``, ``radii``, ``parents``
        The tree. Edge ids are child node ids.
    points : (M, 3) array_like
        Query points, in the tree's units.
    chunk : int, optional
        Number of (point, edge) pairs evaluated together.

    Returns
    -------
    distance : (M,) ndarray of float64
        ``min_e d_e(x)``: negative inside, exact outside (inside overlapping pieces
        it is the depth within the deepest single sphere-cone).
    segment : (M,) ndarray of int64
        The id of the edge attaining the minimum (the lowest id on exact ties).

    Raises
    ------
    TreeError
        If the tree has no edges.

    Examples
    --------
    >>> import vesselvtk as vv
    >>> tree = vv.VesselTree([[0, 0, 0], [10, 0, 0]], [2.0, 1.0], [-1, 0])
    >>> d, seg = vv.exact_sdf(tree, [[5, 4, 0], [-4, 0, 0]])
    >>> d.round(6), seg
    (array([2.47995, 2.     ]), array([1, 1]))
    """
    a, b, ra, rb, ids = tree_segments(tree)
    p = as_points(points)
    ref = np.minimum(a.min(axis=0), b.min(axis=0))
    a = a - ref
    d = b - ref - a
    s = np.sqrt(np.sum(d * d, axis=1))
    m, n_e = len(p), len(ids)
    dist = np.full(m, np.inf)
    seg = np.full(m, -1, dtype=np.int64)
    if m == 0:
        return dist, seg
    pts_per = max(1, int(chunk) // n_e)
    edge_per = n_e if pts_per > 1 else max(1, int(chunk))
    for i0 in range(0, m, pts_per):
        q = p[i0:i0 + pts_per] - ref
        best = np.full(len(q), np.inf)
        arg = np.zeros(len(q), dtype=np.int64)
        for e0 in range(0, n_e, edge_per):
            sl = slice(e0, e0 + edge_per)
            vals = _pair_distance(q[:, None, :] - a[None, sl], d[None, sl], s[None, sl],
                                  ra[None, sl], rb[None, sl])
            k = np.argmin(vals, axis=1)
            v = vals[np.arange(len(q)), k]
            better = v < best
            best[better] = v[better]
            arg[better] = k[better] + e0
        dist[i0:i0 + len(q)] = best
        seg[i0:i0 + len(q)] = ids[arg]
    return dist, seg


def union_distance(tree, points, *, margin: float | None = None,
                   chunk: int = 1 << 21) -> tuple[np.ndarray, np.ndarray]:
    """Exact signed distance to the tree's sphere-cone union, for points near the surface.

    Each edge's box, grown by ``margin``, is registered in a uniform grid of cells; a point
    evaluates the edges of its cell. If the exact distance ``d(x)`` is at most ``margin``
    the nearest edge is among them (``d_e(x) >= dist(x, box_e)``), so the minimum is exact;
    points whose minimum exceeds ``margin`` (or with no candidates) are recomputed by brute
    force with :func:`vesselvtk.exact_sdf`.

    Parameters
    ----------
    tree : VesselTree
    points : (P, 3) array_like
    margin : float, optional
        Default: half the largest radius or half the median edge length, whichever is
        larger. Any value gives exact results; it only trades grid work for fallbacks.

    Returns
    -------
    distance : (P,) float64
        Negative inside, as :func:`vesselvtk.exact_sdf`.
    segment : (P,) int64
        Nearest edge id.

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.geometry import union_distance
    >>> t = vv.VesselTree([[0, 0, 0], [10, 0, 0]], [2.0, 1.0], [-1, 0])
    >>> d, seg = union_distance(t, [[5, 4, 0], [-4, 0, 0]])
    >>> d.round(6), seg
    (array([2.47995, 2.     ]), array([1, 1]))
    """

    a, b, ra, rb, ids = tree_segments(tree)
    p = np.atleast_2d(np.asarray(points, np.float64))
    if p.shape[1:] != (3,):
        raise ValueError(f"points must have shape (P, 3), got {p.shape}")
    n_p = len(p)
    dist = np.full(n_p, np.inf)
    seg = np.full(n_p, -1, np.int64)
    if n_p == 0:
        return dist, seg
    ref = np.minimum(a.min(axis=0), b.min(axis=0))
    a = a - ref
    b = b - ref
    q = p - ref
    dv = b - a
    s = np.linalg.norm(dv, axis=1)
    if margin is None:
        margin = 0.5 * max(float(max(ra.max(), rb.max())), float(np.median(s)))
    m = float(margin)
    lo = np.minimum(a - ra[:, None], b - rb[:, None]) - m
    hi = np.maximum(a + ra[:, None], b + rb[:, None]) + m
    plo, phi = q.min(axis=0), q.max(axis=0)
    # cell size: about the typical grown box, but no more than ~4M cells
    cell = max(float(np.median(hi - lo)) * 0.5, float(np.prod(phi - plo + 1e-9) / 4e6) ** (1 / 3),
               1e-6)
    ncell = np.maximum(np.ceil((phi - plo) / cell).astype(np.int64), 1)
    c0 = np.floor((lo - plo) / cell).astype(np.int64)
    c1 = np.floor((hi - plo) / cell).astype(np.int64)
    inside = np.all((c1 >= 0) & (c0 <= ncell - 1), axis=1)
    c0 = np.clip(c0, 0, ncell - 1)
    c1 = np.clip(c1, 0, ncell - 1)
    size = np.where(inside[:, None], c1 - c0 + 1, 0)
    cnt = size.prod(axis=1)
    e_rep = np.repeat(np.arange(len(ids)), cnt)
    k = np.arange(len(e_rep)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    sx, sy = size[e_rep, 0], size[e_rep, 1]
    cid = ((c0[e_rep, 0] + k % sx)
           + ncell[0] * ((c0[e_rep, 1] + (k // sx) % sy)
                         + ncell[1] * (c0[e_rep, 2] + k // (sx * sy))))
    o = np.argsort(cid, kind="stable")
    cid, e_rep = cid[o], e_rep[o]
    ncells = int(np.prod(ncell))
    start = np.searchsorted(cid, np.arange(ncells))
    stop = np.searchsorted(cid, np.arange(ncells), side="right")
    pc = np.clip(np.floor((q - plo) / cell).astype(np.int64), 0, ncell - 1)
    pcid = pc[:, 0] + ncell[0] * (pc[:, 1] + ncell[1] * pc[:, 2])
    pcount = stop[pcid] - start[pcid]
    # pairs in chunks of points, gathered per coordinate
    qt, at, dvt = (np.ascontiguousarray(x.T) for x in (q, a, dv))
    cum = np.cumsum(pcount)
    i = 0
    while i < n_p:
        base = cum[i - 1] if i else 0
        j = max(int(np.searchsorted(cum, base + chunk, side="right")), i + 1)
        idx = np.arange(i, j)
        cnt_i = pcount[idx]
        tot = int(cnt_i.sum())
        if tot:
            pr = np.repeat(idx, cnt_i)
            off = np.arange(tot) - np.repeat(np.cumsum(cnt_i) - cnt_i, cnt_i)
            er = e_rep[start[pcid[pr]] + off]
            vals = _pair_distance_xyz([qt[k].take(pr) - at[k].take(er) for k in range(3)],
                                      [dvt[k].take(er) for k in range(3)], s[er], ra[er],
                                      rb[er])
            # per point minimum (lowest edge id on ties, as exact_sdf); pairs are grouped
            # by point, in point order
            heads = np.cumsum(cnt_i) - cnt_i
            has = cnt_i > 0
            pts_h = idx[has]
            heads = heads[has]
            vmin = np.minimum.reduceat(vals, heads)
            cand = np.where(vals == np.repeat(vmin, cnt_i[has]), ids[er], np.iinfo(np.int64).max)
            dist[pts_h] = vmin
            seg[pts_h] = np.minimum.reduceat(cand, heads)
        i = j
    bad = ~(dist <= m)
    if np.any(bad):
        d2, s2 = exact_sdf(tree, p[bad])
        dist[bad] = d2
        seg[bad] = s2
    return dist, seg


# ------------------------------------------------------------------------------------------
# which parts of the tree to measure


def label_points(tree, points):
    """The exactly nearest edge of each point and the radius of that edge's sphere-cone at
    the point's projection on its axis (linear between the end radii).

    Parameters
    ----------
    tree : VesselTree
    points : (M, 3) array_like

    Returns
    -------
    segment : (M,) int64
        Edge id (as :func:`exact_sdf`; lowest id on ties).
    radius : (M,) float64

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.geometry import label_points
    >>> tree = vv.VesselTree([[0, 0, 0], [10, 0, 0]], [2.0, 1.0], [-1, 0])
    >>> seg, r = label_points(tree, [[5.0, 3.0, 0.0]])
    >>> int(seg[0]), round(float(r[0]), 2)
    (1, 1.5)
    """
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    if len(pts) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.float64)
    _, seg = union_distance(tree, pts)
    pa, pb, ra, rb, ids = tree_segments(tree)
    row = np.searchsorted(ids, seg)
    dv = pb[row] - pa[row]
    l2 = np.maximum(np.sum(dv * dv, axis=1), 1e-300)
    u = np.clip(np.sum((pts - pa[row]) * dv, axis=1) / l2, 0.0, 1.0)
    return seg.astype(np.int64), ra[row] + u * (rb[row] - ra[row])
