"""Marching cubes on the device (``kernels/contour.cl``): the iso-surface of a scalar grid
(any size) already in a device buffer, over only the cells of 4^3 voxels that can hold
it, with VTK's case table (``kernels/mc_cases.h``), so the triangles are those of
``vtkFlyingEdges3D`` (the same cases, vertices, winding; shared vertices, normals from the
gradient).

Two kernels and two scans: classify every voxel of the processed cells (edge mask, cube
case, counts; a row of 4 voxels a work-item), exclusive scans of the vertex and triangle
counts, then one kernel writes each voxel's vertices and its cube's triangles. Only the
totals come back to the host before the outputs are allocated.

Examples
--------
>>> import numpy as np, pyopencl as cl
>>> from vesselvtk.cl import get_runtime
>>> from vesselvtk.cl.contour import marching_cubes, read_mesh
>>> rt = get_runtime()
>>> x, y, z = np.meshgrid(*[np.arange(8.0)] * 3, indexing="ij")
>>> f = (9.0 - (x - 3.5) ** 2 - (y - 3.5) ** 2 - (z - 3.5) ** 2).T.astype(np.float32)
>>> buf = cl.Buffer(rt.context, cl.mem_flags.COPY_HOST_PTR, hostbuf=f)
>>> cells = [[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)]
>>> mc = marching_cubes(rt, buf, (8, 8, 8), cells, 0.0, (1.0, 1.0, 1.0))
>>> pts, nrm, tri = read_mesh(rt, mc)
>>> round(float(np.linalg.norm(pts - 3.5, axis=1).mean()), 1), tri.shape[1]
(3.0, 3)
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .cellgrid import CELL
from .runtime import nd_range, profile_ms

__all__ = ["marching_cubes", "read_mesh", "processed_cells", "marked_cells", "to_polydata"]



def processed_cells(cells, dims) -> tuple[np.ndarray, np.ndarray]:
    """The cells a cube touching ``cells`` can start in: ``cells`` and their neighbours at
    -1 in x, y, z. ``cells``: the marked cells of 4^3 voxels (the last ones along an axis
    may be partial), as (K, 3) cell indices or a bool array (ncz, ncy, ncx); mark those
    holding a value at or above the iso-value, or those holding a value below it (a cube
    with triangles has a corner on each side: mark the rarer side).

    Returns ``procs`` (P, 4) int32 (cx, cy, cz, 0; z, y, x order) and ``cellmap``, the
    processed index of every grid cell or -1 (int32, x fastest).

    Examples
    --------
    >>> from vesselvtk.cl.contour import processed_cells
    >>> procs, cmap = processed_cells([[1, 1, 1]], (8, 8, 8))
    >>> len(procs), int(cmap[1 + 2 * (1 + 2 * 1)]), int((cmap >= 0).sum())
    (8, 7, 8)
    """
    nc = -(-np.asarray(dims, np.int64) // CELL)
    c = np.asarray(cells)
    if c.dtype == bool:
        mark = c.reshape(tuple(nc[::-1])).copy()
    else:
        c = c.astype(np.int64).reshape(-1, 3)
        mark = np.zeros(tuple(nc[::-1]), bool)        # (z, y, x)
        mark[c[:, 2], c[:, 1], c[:, 0]] = True
    for ax in range(3):                           # grown by one cell towards -x, -y, -z
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[ax], hi[ax] = slice(None, -1), slice(1, None)
        mark[tuple(lo)] |= mark[tuple(hi)]
    lin = np.flatnonzero(mark)
    procs = np.zeros((len(lin), 4), np.int32)
    procs[:, 0] = lin % nc[0]
    procs[:, 1] = (lin // nc[0]) % nc[1]
    procs[:, 2] = lin // (nc[0] * nc[1])
    cellmap = np.full(int(np.prod(nc)), -1, np.int32)
    cellmap[lin] = np.arange(len(lin), dtype=np.int32)
    return procs, cellmap


def marked_cells(rt, field, dims, iso: float, below: bool = True,
                 wait_for=None) -> np.ndarray:
    """The cells of 4^3 voxels of the float32 grid in the device buffer ``field`` that hold
    a value below ``iso`` (or at or above it: ``below=False``), found on the device
    (``mc_mark``): the ``cells`` argument of :func:`marching_cubes` when the host does not
    know them. One pass over the grid; returns a bool array (ncz, ncy, ncx).

    Examples
    --------
    >>> import numpy as np, pyopencl as cl
    >>> from vesselvtk.cl import get_runtime
    >>> from vesselvtk.cl.contour import marked_cells
    >>> rt = get_runtime()
    >>> f = np.ones((6, 5, 9), np.float32); f[1, 2, 7] = -1.0     # (z, y, x): voxel (7, 2, 1)
    >>> buf = cl.Buffer(rt.context, cl.mem_flags.COPY_HOST_PTR, hostbuf=f)
    >>> np.argwhere(marked_cells(rt, buf, (9, 5, 6), 0.0)).tolist()  # (cz, cy, cx)
    [[0, 0, 1]]
    """
    import pyopencl as cl

    nx, ny, nz = (int(v) for v in dims)
    nc = [-(-v // CELL) for v in (nx, ny, nz)]
    ncells = nc[0] * nc[1] * nc[2]
    out = np.empty(ncells, np.uint8)
    buf = cl.Buffer(rt.context, cl.mem_flags.WRITE_ONLY, max(ncells, 1))
    ev = rt.kernel(rt.program("contour.cl"), "mc_mark")(
        rt.queue, *nd_range((ncells,)), field, np.int32(nx), np.int32(ny), np.int32(nz),
        *(np.int32(v) for v in nc), np.float32(iso), np.int32(bool(below)), buf,
        wait_for=wait_for)
    cl.enqueue_copy(rt.queue, out, buf, wait_for=[ev]).wait()
    return out.reshape(nc[2], nc[1], nc[0]).astype(bool)


def marching_cubes(rt, field, dims, cells, iso: float, spacing,
                   wait_for=None) -> dict[str, Any]:
    """Enqueue marching cubes of the float32 grid in the device buffer ``field`` (``dims``
    = (nx, ny, nz), x fastest) at ``iso``, over the cells that a cube touching ``cells``
    can start in (:func:`processed_cells`: give the cells of 4^3 voxels holding a value at
    or above ``iso``, or those holding one below it; :func:`marked_cells` finds either).

    Returns a dict: device buffers ``pos`` and ``nrm`` (float32, 3 a vertex; positions in
    grid-local coordinates, voxel (i, j, k) at (i, j, k) * spacing; unit normals pointing
    to lower values) and ``tri`` (int32, 3 a triangle), the counts ``n_points`` and
    ``n_triangles``, ``events`` (the last: the outputs are written) and ``kernel_ms``
    (a callable: the device time of the launches). The totals are read back (one wait).

    Examples
    --------
    See the module's example.
    """
    import pyopencl as cl
    import pyopencl.array as cla

    nx, ny, nz = (int(v) for v in dims)
    if min(nx, ny, nz) < 2:
        raise ValueError(f"marching_cubes needs at least 2 voxels along each axis, got {dims}")
    procs, cellmap = processed_cells(cells, dims)
    ctx, q = rt.context, rt.queue
    mf = cl.mem_flags
    prg = rt.program("contour.cl")
    n = 64 * len(procs)
    out: dict[str, Any] = {"n_points": 0, "n_triangles": 0, "events": [], "pos": None,
                           "nrm": None, "tri": None, "kernel_ms": lambda: 0.0}
    if n == 0:
        return out
    if n >= 2 ** 31 // 3:  # the kernels index voxels and vertices with 32-bit integers
        raise ValueError(f"marching cubes takes fewer than {2 ** 31 // 3 // 64:,} cells of "
                         f"4^3 voxels at once, got {len(procs):,}: use a coarser grid")
    rt.check_memory(f"marching cubes over {len(procs):,} cells", 6 * n, 2 * n)
    geo = (np.int32(nx), np.int32(ny), np.int32(nz), np.float32(iso))
    procs_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=procs)
    cmap_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=cellmap)
    info = cl.Buffer(ctx, mf.READ_WRITE, 2 * n)
    nrow = n // 4                   # the counts and offsets are per row of 4 voxels
    counts = [cla.empty(q, nrow + 1, np.uint32) for _ in range(2)]
    offs = [cla.empty(q, nrow + 1, np.uint32) for _ in range(2)]
    ev_c = rt.kernel(prg, "mc_classify")(
        q, *nd_range((nrow,)), field, procs_buf, np.int32(n), *geo, info, counts[0].data,
        counts[1].data, wait_for=wait_for)
    ev_s = []
    totals = np.zeros(2, np.uint32)
    for k in range(2):
        cl.enqueue_fill_buffer(q, counts[k].data, np.uint32(0), 4 * nrow, 4, wait_for=[ev_c])
        ev_s.append(rt.exclusive_scan(counts[k], offs[k], nrow + 1))
    for k in range(2):
        cl.enqueue_copy(q, totals[k:k + 1], offs[k].data, src_offset=4 * nrow,
                        wait_for=[ev_s[k]])
    q.finish()
    nv, nt = int(totals[0]), int(totals[1])
    out.update(n_points=nv, n_triangles=nt)
    if nt == 0 and nv == 0:
        out["kernel_ms"] = lambda: profile_ms(ev_c, *ev_s)
        return out
    rt.check_memory(f"a surface of {nv:,} vertices and {nt:,} triangles", 24 * nv + 12 * nt,
                    max(12 * nv, 12 * nt))
    pos = cl.Buffer(ctx, mf.READ_WRITE, max(12 * nv, 12))
    nrm = cl.Buffer(ctx, mf.READ_WRITE, max(12 * nv, 12))
    tri = cl.Buffer(ctx, mf.READ_WRITE, max(12 * nt, 12))
    ev_e = rt.kernel(prg, "mc_emit")(
        q, *nd_range((nrow,)), field, procs_buf, np.int32(n), *geo,
        *(np.float32(h) for h in spacing), cmap_buf, np.int32(-(-nx // CELL)),
        np.int32(-(-ny // CELL)), info, offs[0].data, offs[1].data, pos, nrm, tri)
    out.update(pos=pos, nrm=nrm, tri=tri, events=[ev_e],
               kernel_ms=lambda: profile_ms(ev_c, *ev_s, ev_e))
    return out


def read_mesh(rt, mc: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The vertices (V, 3), normals (V, 3) (float32) and triangles (T, 3) (int32) of a
    :func:`marching_cubes` result, read back from the device.

    Examples
    --------
    See the module's example.
    """
    import pyopencl as cl

    nv, nt = mc["n_points"], mc["n_triangles"]
    pos = np.empty((nv, 3), np.float32)
    nrm = np.empty((nv, 3), np.float32)
    tri = np.empty((nt, 3), np.int32)
    q = rt.queue
    if nv:
        cl.enqueue_copy(q, pos, mc["pos"], wait_for=mc["events"])
        cl.enqueue_copy(q, nrm, mc["nrm"], wait_for=mc["events"])
    if nt:
        cl.enqueue_copy(q, tri, mc["tri"], wait_for=mc["events"])
    q.finish()
    return pos, nrm, tri


def to_polydata(points, normals, triangles, **point_data):
    """A ``pyvista.PolyData`` of triangles with point data ``Normals`` (the active normals)
    and the given arrays, empty ones included (an empty surface keeps its arrays, as VTK's
    contour filters give them).

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.cl.contour import to_polydata
    >>> m = to_polydata(np.eye(3), np.eye(3), np.array([[0, 1, 2]]), segment=np.ones(3))
    >>> m.n_cells, m.point_data.active_normals_name, sorted(m.point_data.keys())
    (1, 'Normals', ['Normals', 'segment'])
    """
    import pyvista as pv

    points = np.asarray(points, np.float32)
    tri = np.asarray(triangles, np.int64).reshape(-1, 3)
    if hasattr(pv.PolyData, "from_regular_faces"):
        mesh = pv.PolyData.from_regular_faces(points, tri)
    else:  # older pyvista
        mesh = pv.PolyData(points, np.column_stack([np.full(len(tri), 3, np.int64),
                                                    tri]).ravel())
    pd = mesh.GetPointData()   # VTK's own calls: pyvista refuses empty arrays
    for name, arr in {"Normals": normals, **point_data}.items():
        pd.AddArray(pv.convert_array(np.ascontiguousarray(arr), name=name, deep=True))
    pd.SetActiveNormals("Normals")
    return mesh
