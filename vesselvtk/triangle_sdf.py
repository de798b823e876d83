"""Signed distance volumes of closed triangle meshes (the liver, the tumours) by OpenCL.

The triangle counterpart of the vessel SDF (step S1, :mod:`vesselvtk.sdf`), for the
"SDF features" of Lichtenberg et al. (VCBM 2019, section 5, Fig. 11): the organ and the
tumours as distance volumes on the vessels' grid, ready for Boolean carving
(:mod:`vesselvtk.scene`). The same design as the vessel SDF (after Krayer & Mueller 2019):

1. **Binning** into cells of 4^3 voxels: a cell lists a triangle whose exact distance at
   the cell centre is at most ``T = max(1.5 |h| + band, 4.01 h_max)`` (``|h|`` the voxel
   diagonal, the band ``2 |h|``); count with atomics, scan on the device, scatter.
2. **Distance transform**: the exact separable EDT on the cell grid gives each cell the
   distance to the nearest "core" cell (a triangle within the cell's half diagonal) and so
   a conservative far-field bound, exactly as for the vessels.
3. **Sign**: the angle-weighted pseudonormal of the closest feature (face, edge or vertex;
   Baerentzen & Aanaes, "Signed distance computation using the angle weighted
   pseudonormal", IEEE TVCG 11(3), 2005) at every listed cell's centre, carried through the
   empty cells along the EDT's three row passes (an empty cell has no surface within
   ``T >= 4 h`` of its centre, so it shares its neighbours' sign), and at the voxels within
   ``|v - c|`` of the surface from their own closest triangle.
4. **Refine**: each voxel evaluates the exact point-triangle distance (Ericson,
   *Real-Time Collision Detection* 5.1.5, one square root a voxel) over its cell's list.

Accuracy (float32 in coordinates local to the grid origin): where ``|d| < T - |v - c|``
(containing the band of two voxel diagonals) the value is the exact signed distance up to
float32 rounding (about 1e-5 mm on the sample liver); elsewhere its magnitude is a lower
bound (at most seven voxel diagonals below the truth), with the exact sign. The float64
numpy oracle is :func:`mesh_sdf_reference` (and :func:`winding_number` for signs).

Examples
--------
>>> import pyvista as pv
>>> import vesselvtk as vv
>>> ball = pv.Icosphere(radius=10.0, nsub=4)
>>> img = vv.mesh_sdf(ball, spacing=1.0)
>>> d = img.point_data["sdf"]
>>> d.dtype, float(d[img.find_closest_point((12, 0, 0))])   # exact in the band
(dtype('float32'), 2.0)
>>> float(d[img.find_closest_point((0, 0, 0))]) < 0          # far inside: a lower bound
True
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from .cl import DeviceMemoryError, available_memory, nd_range
from .cl.cellgrid import (CELL, DeviceBuild, bin_into_cells, cell_grid, cell_ranges,
                          kernel_scalars, maxn_option, row_sizes)
from .geometry import column_bounds, cross3, dot3
from .io import as_dataset

__all__ = ["MeshError", "MeshSDF", "MeshVolumeTooLargeError", "mesh_sdf", "mesh_sdf_reference",
           "mesh_triangles", "winding_number"]

_CHUNK_PAIRS = 1 << 15


class MeshError(ValueError):
    """A mesh is not a closed, consistently oriented, manifold triangle surface (or is
    empty); the message gives the count of offending edges."""


class MeshVolumeTooLargeError(DeviceMemoryError):
    """The requested mesh SDF volume would not fit in memory (a MemoryError and ValueError,
    like :class:`vesselvtk.VolumeTooLargeError`); raised before allocating."""


# --------------------------------------------------------------------------------------
# the mesh


def mesh_triangles(mesh, *, what="mesh"):
    """Vertices and triangles of a closed, consistently oriented manifold triangle mesh.

    Polygons are triangulated (on a copy); triangles that repeat a vertex are dropped. The
    orientation is made outward (the faces are flipped when the enclosed volume comes out
    negative); the input is never modified.

    Parameters
    ----------
    mesh : pyvista.PolyData or vtkPolyData
    what : str
        How the messages name the mesh.

    Returns
    -------
    vertices : (n, 3) float64 ndarray
    faces : (m, 3) int64 ndarray, counter-clockwise seen from outside

    Raises
    ------
    MeshError
        Empty mesh (no triangles), open edges (used by one triangle), non-manifold edges
        (more than two), inconsistent orientation (an edge traversed twice in the same
        direction), or a zero enclosed volume; the message gives the edge count.

    Examples
    --------
    >>> import pyvista as pv
    >>> from vesselvtk.triangle_sdf import mesh_triangles
    >>> v, f = mesh_triangles(pv.Cube().triangulate())
    >>> v.shape, f.shape
    ((8, 3), (12, 3))
    """
    surf = _checked_triangles(mesh, what)
    return surf.v, surf.faces


class _Surface(NamedTuple):
    """A checked mesh (:func:`_checked_triangles`): its vertices (n, 3) and outward faces
    (m, 3), the opposite half-edge of each half-edge (:func:`_twins`), the corners a, b, c
    of the faces as (3, 3, m) rows (corner, axis, face) and the mesh's largest extent."""
    v: np.ndarray
    faces: np.ndarray
    twin: np.ndarray
    corners: np.ndarray
    extent: float


def _checked_triangles(mesh, what="mesh") -> _Surface:
    """:func:`mesh_triangles` with what the SDF builds take of it (a :class:`_Surface`)."""
    import pyvista as pv

    mesh = as_dataset(mesh, what, "a triangle mesh (pyvista.PolyData)", MeshError)
    if not isinstance(mesh, pv.PolyData):
        raise MeshError(f"{what}: expected a triangle surface (pyvista.PolyData), got "
                        f"{type(mesh).__name__}; use .extract_surface()")
    if mesh.n_points == 0 or mesh.GetNumberOfPolys() == 0:
        raise MeshError(f"{what} is empty: no triangles ({mesh.n_points} points, "
                        f"{mesh.n_cells} cells)")
    if not mesh.is_all_triangles:
        mesh = mesh.triangulate()
    try:  # the polygons' connectivity as (m, 3), without pyvista's legacy face array
        faces = np.asarray(mesh.regular_faces, dtype=np.int64)
    except ValueError:
        faces = np.empty((0, 0), np.int64)
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise MeshError(f"{what}: triangulation left non-triangle faces")
    rep = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
    faces = faces[~rep]
    if len(faces) == 0:
        raise MeshError(f"{what} is empty: every triangle repeats a vertex")
    v = np.asarray(mesh.points, dtype=np.float64)
    if not np.all(np.isfinite(v)):
        raise MeshError(f"{what}: {int((~np.isfinite(v)).any(1).sum())} points are not finite")
    twin = _twins(faces, len(v))
    if twin is None:
        raise _edge_defects(faces, len(v), what)
    corners = _corners(v, faces)
    a, b, c = corners
    vol = float(np.sum(dot3(a, cross3(b, c)))) / 6.0
    scale = _extent(v)
    if abs(vol) <= 1e-12 * scale ** 3:
        raise MeshError(f"{what} encloses no volume")
    if vol < 0:  # flipped: half-edge k of a triangle (ab, bc, ca) becomes 2 - k (ac, cb, ba)
        faces = faces[:, [0, 2, 1]]
        flip = np.arange(len(twin))
        flip += 2 - 2 * (flip % 3)
        twin = twin[flip]
        twin += 2 - 2 * (twin % 3)
        corners = corners[[0, 2, 1]]
    return _Surface(v, np.ascontiguousarray(faces), twin, corners, scale)


def _twins(faces, n_vertices):
    """The opposite half-edge of each half-edge of triangles ``faces`` (half-edge ``3 t + k``
    is ab, bc, ca of triangle t for k = 0, 1, 2), or None unless the faces form a closed,
    consistently oriented manifold (every edge used once in each direction; then
    :func:`_edge_defects` says what is wrong). One sort of (edge, half-edge) keys."""
    m3 = 3 * len(faces)
    a = faces.ravel()
    b = faces[:, [1, 2, 0]].ravel()
    key = np.minimum(a, b) * (n_vertices + 1) + np.maximum(a, b)
    if m3 % 2:
        return None
    if (n_vertices + 1) ** 2 * m3 < 2 ** 62:   # the half-edge in the key's low digits
        s = np.sort(key * m3 + np.arange(m3))
        k = s // m3
        order = s - k * m3
    else:
        order = np.argsort(key)
        k = key[order]
    if not (np.array_equal(k[0::2], k[1::2]) and np.all(k[2::2] != k[1:-1:2])):
        return None                            # an edge not used exactly twice
    h0, h1 = order[0::2], order[1::2]
    if not np.array_equal(a[h0], b[h1]):       # an edge used twice in the same direction
        return None
    twin = np.empty(m3, np.int64)
    twin[h0], twin[h1] = h1, h0
    return twin


def _edge_defects(faces, n_vertices, what):
    """The :class:`MeshError` of faces that :func:`_twins` refused: open, non-manifold or
    inconsistently oriented edges, with their counts."""
    he = np.stack([faces, np.roll(faces, -1, axis=1)], axis=-1).reshape(-1, 2)
    key = np.minimum(he[:, 0], he[:, 1]) * (n_vertices + 1) + np.maximum(he[:, 0], he[:, 1])
    _, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    n_open = int(np.sum(counts == 1))
    if n_open:
        return MeshError(f"{what} is not closed: {n_open} open edges (used by one triangle); "
                         f"a closed surface is needed (try .fill_holes() or .clean())")
    n_nonmanifold = int(np.sum(counts > 2))
    if n_nonmanifold:
        return MeshError(f"{what} is not manifold: {n_nonmanifold} edges are shared by more "
                         f"than two triangles")
    forward = np.bincount(inv, weights=(he[:, 0] < he[:, 1]).astype(np.float64))
    return MeshError(f"{what} has inconsistent orientation: {int(np.sum(forward != 1))} edges "
                     f"are traversed twice in the same direction (flipped triangles; try "
                     f".compute_normals(auto_orient_normals=True))")


def _corners(v, faces):
    """The corners a, b, c of triangles ``faces`` as (3, 3, m) rows (corner, axis, face):
    numpy's ops over rows of three are slow (the host setup of MeshSDF), and ``np.take``
    gathers 4x faster than fancy indexing."""
    return np.take(np.ascontiguousarray(v.T), faces.T, axis=1).transpose(1, 0, 2)


def _extent(v):
    """The largest extent of the points ``v`` (1 for a single point)."""
    lo, hi = column_bounds(v)
    return float((hi - lo).max()) or 1.0


def _face_normals(surf):
    """Unit face normals (m, 3) float64 of a :class:`_Surface` and their "degenerate" flag
    (zero area: normal 0)."""
    a, b, c = surf.corners
    n = np.array(cross3(b - a, c - a))
    area2 = np.sqrt(dot3(n, n))
    degenerate = area2 <= 1e-14 * surf.extent * surf.extent
    n *= np.where(degenerate, 0.0, 1.0) / np.where(degenerate, 1.0, area2)
    return np.ascontiguousarray(n.T), degenerate


def _pseudonormals(surf, normals=None):
    """Per triangle (m, 7, 3) float64: face normal, edge ab, bc, ca pseudonormals (sums of
    the two faces' normals), vertex a, b, c pseudonormals (angle-weighted), and the
    per-triangle "degenerate" flag (zero area), of a :class:`_Surface`; ``normals``: its
    :func:`_face_normals` when already computed."""
    n, degenerate = _face_normals(surf) if normals is None else normals
    m = len(n)
    out = np.empty((m, 7, 3))
    out[:, 0] = n
    # edges: the sum of the normals of the two faces sharing it
    rep = np.repeat(n, 3, axis=0)
    out[:, 1:4] = (rep + np.take(rep, surf.twin, axis=0)).reshape(-1, 3, 3)
    # vertices: angle-weighted sums of the incident face normals (the corner angles)
    P = surf.corners
    ang = np.empty((m, 3))
    for k in range(3):
        e1, e2 = P[(k + 1) % 3] - P[k], P[(k + 2) % 3] - P[k]
        l12 = np.sqrt(dot3(e1, e1) * dot3(e2, e2))
        ang[:, k] = dot3(e1, e2) / np.maximum(l12, 1e-300)
    np.arccos(np.clip(ang, -1.0, 1.0, out=ang), out=ang)
    corner_vertex, w = surf.faces.ravel(), ang.ravel()
    vsum = np.stack([np.bincount(corner_vertex, weights=w * rep[:, k], minlength=len(surf.v))
                     for k in range(3)], axis=1)
    out[:, 4:7] = np.take(vsum, surf.faces, axis=0)
    return out, degenerate


def _closest(points, a, ba, ac, n, qab, qbc, qca, inv):
    """Squared distances (P, T) from points (P, 3) to triangles (T, ...): the float64 form
    of TRI_D2 (``kernels/mesh_sdf.cl``), one (P, T) array per coordinate."""
    pa = [points[:, k, None] - a[None, :, k] for k in range(3)]
    pb = [pa[k] - ba[None, :, k] for k in range(3)]
    pc = [pa[k] + ac[None, :, k] for k in range(3)]

    def dot(u, w):
        return u[0] * w[None, :, 0] + u[1] * w[None, :, 1] + u[2] * w[None, :, 2]

    out = (dot(pa, qab) > 0) | (dot(pb, qbc) > 0) | (dot(pc, qca) > 0)
    cb = -(ba + ac)
    best = None
    for vec, pq, iv in ((ba, pa, inv[:, 0]), (cb, pb, inv[:, 1]), (ac, pc, inv[:, 2])):
        t = np.clip(dot(pq, vec) * iv[None], 0.0, 1.0)
        d2 = sum((vec[None, :, k] * t - pq[k]) ** 2 for k in range(3))
        best = d2 if best is None else np.minimum(best, d2)
    fn = dot(pa, n)
    return np.where(out, best, fn * fn)


def _sign_at(points, tri_index, v, faces, pn):
    """Pseudonormal signs (+1 / -1) at points from their nearest triangles (float64)."""
    f = faces[tri_index]
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    N = pn[tri_index]
    n = N[:, 0]
    pa = points - a
    cands = []
    for k, (p0, p1) in enumerate(((a, b), (b, c), (c, a))):
        e = p1 - p0
        t_raw = np.einsum("ij,ij->i", points - p0, e) / np.maximum(np.einsum("ij,ij->i", e, e), 1e-300)
        t = np.clip(t_raw, 0.0, 1.0)
        w = points - (p0 + t[:, None] * e)
        feat = np.where(t <= 0, 4 + k, np.where(t >= 1, 4 + (k + 1) % 3, 1 + k))
        cands.append(((w * w).sum(1), w, feat))
    d2 = np.stack([x[0] for x in cands], 1)
    k = np.argmin(d2, axis=1)
    rows = np.arange(len(points))
    w = np.stack([x[1] for x in cands], 1)[rows, k]
    feat = np.stack([x[2] for x in cands], 1)[rows, k]
    qab = np.cross(b - a, n)
    qbc = np.cross(c - b, n)
    qca = np.cross(a - c, n)
    out = ((pa * qab).sum(1) > 0) | (((points - b) * qbc).sum(1) > 0) | (((points - c) * qca).sum(1) > 0)
    s_face = (pa * n).sum(1)
    s_feat = (w * N[rows, feat]).sum(1)
    s = np.where(out, s_feat, s_face)
    return np.where(s >= 0, 1.0, -1.0)


def mesh_sdf_reference(mesh, points, *, chunk=_CHUNK_PAIRS, return_triangle=False):
    """Exact signed distance to a closed triangle mesh in numpy float64 (the oracle).

    Brute force over all triangles, in chunks of about ``chunk`` (point, triangle) pairs:
    the same closest-point classification as the kernel (Ericson 5.1.5) and the sign of
    the closest feature's angle-weighted pseudonormal (Baerentzen & Aanaes 2005).

    Parameters
    ----------
    mesh : pyvista.PolyData
        Closed, consistently oriented triangle mesh (see :func:`mesh_triangles`).
    points : (M, 3) array_like
    return_triangle : bool, default False
        Also return the index of the nearest triangle (in :func:`mesh_triangles` order).

    Returns
    -------
    (M,) float64 ndarray, negative inside (and the triangle indices)

    Examples
    --------
    >>> import pyvista as pv
    >>> from vesselvtk.triangle_sdf import mesh_sdf_reference
    >>> cube = pv.Cube(x_length=2, y_length=2, z_length=2)
    >>> mesh_sdf_reference(cube, [[0, 0, 0], [3, 0, 0], [2, 2, 1]]).round(6).tolist()
    [-1.0, 2.0, 1.414214]
    """
    surf = _checked_triangles(mesh)
    v, faces = surf.v, surf.faces
    pn, degenerate = _pseudonormals(surf)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    keep = np.flatnonzero(~degenerate)
    f = faces[keep]
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    ba, cb, ac = b - a, c - b, a - c
    n = pn[keep, 0]
    qab, qbc, qca = np.cross(ba, n), np.cross(cb, n), np.cross(ac, n)
    inv = 1.0 / np.stack([(ba * ba).sum(1), (cb * cb).sum(1), (ac * ac).sum(1)], 1)
    best = np.full(len(p), np.inf)
    arg = np.zeros(len(p), np.int64)
    step = max(1, chunk // max(len(keep), 1))
    tstep = max(1, chunk)
    for i in range(0, len(p), step):
        q = p[i:i + step]
        for j in range(0, len(keep), tstep):
            sl = slice(j, j + tstep)
            d2 = _closest(q, a[sl], ba[sl], ac[sl], n[sl], qab[sl], qbc[sl], qca[sl], inv[sl])
            k = np.argmin(d2, axis=1)
            m = d2[np.arange(len(q)), k]
            better = m < best[i:i + step]
            best[i:i + step][better] = m[better]
            arg[i:i + step][better] = (k + j)[better]
    tri = keep[arg]
    sign = _sign_at(p, tri, v, faces, pn) if len(p) else np.zeros(0)
    d = sign * np.sqrt(best)
    return (d, tri) if return_triangle else d


def winding_number(mesh, points, *, chunk=_CHUNK_PAIRS):
    """Generalized winding number of a triangle mesh at points (float64): the sum of the
    triangles' signed solid angles over 4 pi (Van Oosterom & Strackee 1983; Jacobson et
    al. 2013): 1 inside a closed outward-oriented mesh, 0 outside.

    Examples
    --------
    >>> import pyvista as pv
    >>> from vesselvtk.triangle_sdf import winding_number
    >>> winding_number(pv.Cube(), [[0, 0, 0], [2, 0, 0]]).round(6).tolist()
    [1.0, 0.0]
    """
    v, faces = mesh_triangles(mesh)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    A, B, C = v[faces[:, 0]], v[faces[:, 1]], v[faces[:, 2]]
    out = np.zeros(len(p))
    step = max(1, chunk // len(faces))
    for i in range(0, len(p), step):
        q = p[i:i + step, None, :]
        a, b, c = A[None] - q, B[None] - q, C[None] - q
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        det = np.einsum("ptk,ptk->pt", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("ptk,ptk->pt", a, b) * lc
               + np.einsum("ptk,ptk->pt", b, c) * la + np.einsum("ptk,ptk->pt", c, a) * lb)
        out[i:i + step] = np.arctan2(det, den).sum(1) / (2.0 * np.pi)
    return out


# --------------------------------------------------------------------------------------
# the OpenCL build


def _grid_of(like):
    """(origin, spacing, dims) of a SkeletonSDF, a MeshSDF or a (vtk/pyvista) ImageData."""
    if hasattr(like, "dims") and hasattr(like, "origin") and hasattr(like, "spacing"):
        return (np.asarray(like.origin, np.float64), np.asarray(like.spacing, np.float64),
                tuple(int(x) for x in like.dims))
    if hasattr(like, "GetDimensions"):
        return (np.asarray(like.GetOrigin(), np.float64), np.asarray(like.GetSpacing(), np.float64),
                tuple(int(x) for x in like.GetDimensions()))
    raise TypeError(f"like= takes a SkeletonSDF or an ImageData, got {type(like).__name__}")


class MeshSDF(DeviceBuild):
    """Signed distance volume of a closed triangle mesh on a regular grid (OpenCL).

    Parameters
    ----------
    mesh : pyvista.PolyData
        Closed, consistently oriented manifold triangle mesh (checked, see
        :func:`mesh_triangles`); inside-out meshes are flipped.
    like : SkeletonSDF, MeshSDF or pyvista.ImageData, optional
        Take the grid (origin, spacing, dimensions) from it; the result then combines with
        it voxel by voxel (:mod:`vesselvtk.scene`).
    resolution : int, default 128
        Voxels along the longest axis of the default grid (the mesh's bounds, grown by
        ``padding`` plus two voxels a side), cubic voxels.
    spacing : float or (3,) floats, optional
        Voxel size of the default grid instead of ``resolution``.
    bounds : (xmin, xmax, ymin, ymax, zmin, zmax), optional
        The box of the default grid instead of the mesh's bounds.
    padding : float, default 0
        World-unit margin added to each side of the bounds.
    device : str, optional
        OpenCL device (see :func:`vesselvtk.cl.get_runtime`).

    Attributes
    ----------
    origin, spacing : (3,) float64 ndarray
    dims, cell_dims : tuple of 3 ints
    band, list_threshold : float
        ``2 |h|`` and ``T`` (world units).
    n_triangles, n_list_entries : int
    timings : dict of str to float
        Kernel ms per stage (``upload``, ``bin_count``, ``scan``, ``bin_fill``, ``edt``,
        ``refine``) and their ``total``.

    Raises
    ------
    MeshError
        For an empty, open, non-manifold or inconsistently oriented mesh.
    MeshVolumeTooLargeError
        (a MemoryError and ValueError) when the volume would not fit; nothing is allocated.

    Examples
    --------
    >>> import pyvista as pv
    >>> from vesselvtk.triangle_sdf import MeshSDF
    >>> m = MeshSDF(pv.Icosphere(radius=5.0, nsub=3), resolution=32)
    >>> m.dims, sorted(m.timings)[-1]
    ((32, 32, 32), 'upload')
    """

    def __init__(self, mesh, *, like=None, resolution=128, spacing=None, bounds=None,
                 padding=None, device=None):
        surf = _checked_triangles(mesh)
        self.n_triangles = len(surf.faces)
        self._grid(surf.v, like, resolution, spacing, bounds, padding)
        normals = _face_normals(surf)
        self._prepare(surf.corners, *normals)
        self._check_memory()
        from .cl import get_runtime
        self.runtime = get_runtime(device)
        self._volume = None
        self._v, self._faces = surf.v, surf.faces
        # the pseudonormals (only the distance transform and refine read them) are computed
        # while the device bins the triangles
        self._build(lambda: _pseudonormals(surf, normals)[0])

    # -- grid ------------------------------------------------------------------------------
    def _grid(self, v, like, resolution, spacing, bounds, padding):
        if like is not None:
            if spacing is not None or bounds is not None:
                raise ValueError("like= excludes spacing= and bounds=")
            origin, h, n = _grid_of(like)
            n = np.asarray(n, np.int64)
        else:
            if bounds is None:
                lo, hi = column_bounds(v)
                extra = 2
            else:
                bb = np.asarray(bounds, np.float64).reshape(3, 2)
                if np.any(bb[:, 1] < bb[:, 0]) or not np.all(np.isfinite(bb)):
                    raise ValueError(f"invalid bounds {tuple(bounds)}")
                lo, hi = bb[:, 0], bb[:, 1]
                extra = 0
            pad = 0.0 if padding is None else float(padding)
            lo, hi = lo - pad, hi + pad
            ext = hi - lo
            if spacing is not None:
                h = np.broadcast_to(np.asarray(spacing, np.float64), (3,)).copy()
                if np.any(h <= 0) or not np.all(np.isfinite(h)):
                    raise ValueError(f"spacing must be positive, got {spacing}")
                n = np.ceil(ext / h - 1e-9).astype(np.int64) + 1 + 2 * extra
            else:
                res = int(resolution)
                if res < 3 + 2 * extra:
                    raise ValueError(f"resolution must be at least {3 + 2 * extra}, got {resolution}")
                emax = float(ext.max())
                hh = emax / (res - 1 - 2 * extra) if emax > 0 else 1.0
                h = np.full(3, hh)
                n = np.minimum(np.ceil(ext / h - 1e-9).astype(np.int64) + 1 + 2 * extra, res)
            origin = 0.5 * (lo + hi) - 0.5 * (n - 1) * h
        (self.origin, self.spacing, self.dims, self.cell_dims, self.voxel_diagonal, self.band,
         self.box_half_diagonal, lo_box, hi_box) = cell_grid(origin, h, n)
        diag = self.voxel_diagonal
        T = max(1.5 * diag + self.band, 4.01 * float(self.spacing.max()))
        self.list_threshold = T * (1 + 1e-5) + 1e-4 * diag
        self.sign_margin = 1e-3 * diag
        loc = v - self.origin
        llo, lhi = column_bounds(loc)
        self._outside = bool((llo < lo_box).any() or (lhi > hi_box).any())

    @property
    def n_voxels(self) -> int:
        return int(np.prod(self.dims))

    @property
    def bounds(self):
        """(xmin, xmax, ymin, ymax, zmin, zmax) of the voxel positions."""
        hi = self.origin + (np.asarray(self.dims) - 1) * self.spacing
        return tuple(float(x) for pair in zip(self.origin, hi) for x in pair)

    def _prepare(self, corners, n, degenerate):
        """Triangle records (float32, local coordinates) and the cell boxes, from the
        corners (3, 3, m) and the unit face normals ``n`` (on (3, m) rows: numpy's ops over
        rows of three are slow)."""
        a, b, c = corners - self.origin[:, None]
        nt = np.ascontiguousarray(n.T)
        ba, cb, ac = b - a, c - b, a - c
        rec = np.zeros((32, len(n)), np.float64)
        rec[0:3], rec[3:6], rec[6:9], rec[9:12] = a, ba, ac, nt
        rec[12:15] = cross3(ba, nt)
        rec[16:19], rec[19:22], rec[22:25] = cb, cross3(cb, nt), cross3(ac, nt)
        with np.errstate(divide="ignore"):
            for k, e in enumerate((ba, cb, ac)):
                ee = dot3(e, e)
                rec[25 + k] = np.where(ee > 0, 1.0 / np.where(ee > 0, ee, 1.0), 0.0)
        self._records = np.ascontiguousarray(rec.T, np.float32)
        self._records[:, 15] = np.arange(len(n), dtype=np.int32).view(np.float32)
        T = self.list_threshold
        lo = (np.minimum(np.minimum(a, b), c) - T).T
        hi = (np.maximum(np.maximum(a, b), c) + T).T
        # degenerate triangles are never listed
        self._boxes, self._hitoff, self._n_hits = cell_ranges(lo, hi, self.spacing,
                                                              self.cell_dims, degenerate)

    def memory_estimate(self) -> int:
        """Bytes the build needs: the volume, per-cell arrays, hit records and lists."""
        ncells = int(np.prod(self.cell_dims))
        return 4 * self.n_voxels + 26 * ncells + 20 * self._n_hits + 256 * self.n_triangles

    def _check_memory(self):
        need = self.memory_estimate()
        where = (f"mesh SDF with dims {self.dims} ({self.n_voxels:,} voxels) needs "
                 f"{need / 2**30:.1f} GiB")
        avail = available_memory()
        if avail is not None and need > 0.8 * avail:
            raise MeshVolumeTooLargeError(f"{where}, but only {avail / 2**30:.1f} GiB of memory "
                                          "is available; lower the resolution or increase the "
                                          "spacing")
        if self.n_voxels >= 2**31 - 64 or self._n_hits >= 2**32:
            raise MeshVolumeTooLargeError(f"{where}: more than 2^31 voxels (or 2^32 hits) is "
                                          "not supported")
        if max(self.cell_dims) > 1024:
            raise MeshVolumeTooLargeError(f"{where}: at most {CELL * 1024} voxels per axis")

    def _build(self, pseudonormals):
        """Enqueue the build; ``pseudonormals()`` gives the (m, 7, 3) pseudonormals, called
        once the binning is enqueued."""
        import pyopencl as cl

        rt = self.runtime
        ctx, q = rt.context, rt.queue
        mf = cl.mem_flags
        prg = rt.program("mesh_sdf.cl", (maxn_option(self.cell_dims),))
        K = functools.partial(rt.kernel, prg)
        nx, ny, nz, ncx, ncy, ncz, hx, hy, hz, T, RB = kernel_scalars(self)
        ncells = ncx * ncy * ncz
        ntri = self.n_triangles
        ev = {}
        self.triangles_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=self._records)
        cells = bin_into_cells(rt, prg, self.triangles_buf, ntri, self._boxes, self._hitoff,
                               self._n_hits, self.cell_dims, self.spacing, T, RB)
        pnf = np.zeros((ntri, 24), np.float32)
        pnf[:, :21] = pseudonormals().reshape(-1, 21)
        self.pseudonormals_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=pnf)
        ev.update(cells.events)
        offsets, core, listd = cells.offsets, cells.core, cells.listd
        self.n_list_entries = n_lists = cells.n_entries
        self.cell_offsets_buf = offsets
        self.cell_lists_buf = cells.lists
        sign0 = 1
        if n_lists == 0:  # no cell near the surface: one sign for the whole grid
            centre = self.origin + 0.5 * (np.asarray(self.dims) - 1) * self.spacing
            wn = winding_number(_as_polydata(self._v, self._faces), centre[None])[0]
            sign0 = -1 if wn > 0.5 else 1
        g = cl.Buffer(ctx, mf.READ_WRITE, 4 * ncells)
        idx = cl.Buffer(ctx, mf.READ_WRITE, 4 * ncells)
        self.cell_sign_buf = cl.Buffer(ctx, mf.READ_WRITE, ncells)
        self.cell_bound_buf = cl.Buffer(ctx, mf.READ_WRITE, 4 * ncells)

        e1 = K("edt_x")(q, *row_sizes(ncy, ncz), core, offsets, self.cell_lists_buf, listd,
                        self.triangles_buf, self.pseudonormals_buf, np.int32(ncx), np.int32(ncy),
                        np.int32(ncz), hx, hy, hz, g, idx, self.cell_sign_buf)
        e2 = K("edt_y")(q, *row_sizes(ncx, ncz), g, idx, self.cell_sign_buf, np.int32(ncx),
                        np.int32(ncy), np.int32(ncz), np.float32(CELL * self.spacing[1]))
        e3 = K("edt_z")(q, *row_sizes(ncx, ncy), g, idx, self.cell_sign_buf, np.int32(ncx),
                        np.int32(ncy), np.int32(ncz), np.float32(CELL * self.spacing[2]),
                        hx, hy, hz, T, RB, np.int32(self._outside), np.int32(sign0),
                        self.cell_bound_buf)
        ev["edt"] = [e1, e2, e3]
        nvox = self.n_voxels
        self._host = np.empty(nvox, np.float32)
        if rt.is_cpu:
            self.sdf_buf = cl.Buffer(ctx, mf.READ_WRITE | mf.USE_HOST_PTR, hostbuf=self._host)
        else:
            self.sdf_buf = cl.Buffer(ctx, mf.READ_WRITE, 4 * nvox)
        ev["refine"] = [K("refine")(
            q, *nd_range((ncx, ncy, nz)), self.triangles_buf, self.pseudonormals_buf, offsets,
            self.cell_lists_buf, self.cell_bound_buf, self.cell_sign_buf, np.int32(nx),
            np.int32(ny), np.int32(nz), np.int32(ncx), np.int32(ncy), hx, hy, hz,
            np.float32(self.sign_margin), self.sdf_buf)]
        self._events = ev
        self._done = ev["refine"][0]

    def _read(self):
        import pyopencl as cl
        q = self.runtime.queue
        if self.runtime.is_cpu:
            mapped, _ = cl.enqueue_map_buffer(q, self.sdf_buf, cl.map_flags.READ, 0,
                                              (self.n_voxels,), np.float32,
                                              wait_for=[self._done], is_blocking=True)
            if mapped.ctypes.data != self._host.ctypes.data:
                self._host[...] = mapped
            del mapped
            return self._host
        arr = np.empty(self.n_voxels, np.float32)
        cl.enqueue_copy(q, arr, self.sdf_buf, wait_for=[self._done])
        return arr

    @property
    def volume(self):
        """pyvista.ImageData with point data ``sdf`` (float32, negative inside); read back
        once and cached."""
        if self._volume is None:
            import pyvista as pv
            img = pv.ImageData(dimensions=self.dims, spacing=tuple(self.spacing),
                               origin=tuple(self.origin))
            img.point_data["sdf"] = self._read()
            img.set_active_scalars("sdf")
            self._volume = img
        return self._volume

    def points(self) -> np.ndarray:
        """(nvox, 3) float64 world coordinates of the voxels, VTK order."""
        nx, ny, nz = self.dims
        k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
        return self.origin + np.stack([i.ravel(), j.ravel(), k.ravel()], 1) * self.spacing

    def __repr__(self):
        return (f"MeshSDF({self.n_triangles} triangles, dims={self.dims}, "
                f"spacing={tuple(round(float(x), 6) for x in self.spacing)})")


def _as_polydata(v, faces):
    import pyvista as pv
    return pv.PolyData(v, faces=np.hstack([np.full((len(faces), 1), 3), faces]).ravel())


def mesh_sdf(mesh, *, like=None, resolution: int = 128, spacing=None, bounds=None,
             padding=None, device=None):
    """Signed distance volume of a closed triangle mesh (OpenCL; see :class:`MeshSDF`).

    Parameters
    ----------
    mesh : pyvista.PolyData
        A closed, consistently oriented manifold triangle surface (the liver, a tumour).
    like : SkeletonSDF or pyvista.ImageData, optional
        Use its grid (so the result combines voxel by voxel with the vessel SDF).
    resolution : int, default 128
        Voxels along the longest axis of the default grid (the mesh's bounds plus two
        voxels a side).
    spacing : float or (3,) floats, optional
    bounds : (xmin, xmax, ymin, ymax, zmin, zmax), optional
    padding : float, optional
        World units added to each side of the default bounds.
    device : str, optional

    Returns
    -------
    pyvista.ImageData
        Point data ``sdf`` (float32, negative inside): exact (to ~1e-5 mm) within two voxel
        diagonals of the surface and wherever ``|d| < T - |v - c|``, a lower bound of the
        magnitude elsewhere, with the exact sign at every voxel.

    Raises
    ------
    MeshError
        Empty, open (the message gives the count of open edges), non-manifold or
        inconsistently oriented meshes.
    MeshVolumeTooLargeError
        When the volume would not fit in memory (before anything is allocated).

    Examples
    --------
    >>> import pyvista as pv
    >>> import vesselvtk as vv
    >>> img = vv.mesh_sdf(pv.Icosphere(radius=10.0, nsub=4), spacing=1.0)
    >>> img.dimensions
    (25, 25, 25)
    >>> vv.mesh_sdf(pv.Plane())
    Traceback (most recent call last):
    ...
    vesselvtk.triangle_sdf.MeshError: mesh is not closed: 40 open edges (used by one triangle); a closed surface is needed (try .fill_holes() or .clean())
    """
    return MeshSDF(mesh, like=like, resolution=resolution, spacing=spacing, bounds=bounds,
                   padding=padding, device=device).volume
