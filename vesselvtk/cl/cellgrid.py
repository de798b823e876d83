"""Host side of the cell-grid kernels of ``kernels/cell_edt.h`` that the vessel SDF
(``sdf.cl``, segments) and the mesh SDF (``mesh_sdf.cl``, triangles) share: the build options,
the binning of items into the cells' lists (count, scan, fill) and the work sizes of the
distance-transform row kernels.

Examples
--------
>>> from vesselvtk.cl.cellgrid import maxn_option, row_sizes
>>> maxn_option((40, 30, 20))
'-DMAXN=64'
>>> row_sizes(30, 20)
((32, 20), (16, 1))
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from .runtime import nd_range

__all__ = ["CELL", "CellGrid", "cell_grid", "maxn_option", "row_sizes", "CellLists",
           "bin_into_cells", "kernel_scalars", "DeviceBuild", "cell_ranges"]

CELL = 4  # voxels per cell edge (pocl-facts: 4^3 was fastest)


class CellGrid(NamedTuple):
    """A checked grid of an SDF (see :func:`cell_grid`)."""

    origin: np.ndarray
    spacing: np.ndarray
    dims: tuple
    cell_dims: tuple
    voxel_diagonal: float
    band: float
    box_half_diagonal: float
    box_lo: np.ndarray
    box_hi: np.ndarray


def cell_grid(origin, spacing, dims) -> CellGrid:
    """Check a grid and derive what the vessel and mesh SDFs keep of it: ``origin``,
    ``spacing`` (float64), ``dims``, ``cell_dims`` (cells of ``CELL^3`` voxels),
    ``voxel_diagonal``, ``band`` (two voxel diagonals), ``box_half_diagonal`` (with small
    margins for float32 rounding in the kernels), and the lower and upper corner of the
    cells' boxes in grid-local coordinates (a surface beyond them needs the kernels'
    boundary bound), in that order.

    Examples
    --------
    >>> from vesselvtk.cl.cellgrid import cell_grid
    >>> g = cell_grid((0, 0, 0), (1.0, 1.0, 1.0), (10, 9, 8))
    >>> g.cell_dims, round(g.band, 4)
    ((3, 3, 2), 3.4641)
    """
    n = np.asarray(dims, np.int64)
    h = np.asarray(spacing, np.float64)
    if np.any(n < 1) or np.any(h <= 0):
        raise ValueError(f"invalid grid: dims {tuple(n)}, spacing {tuple(h)}")
    d = tuple(int(v) for v in n)
    cd = tuple(int(-(-v // CELL)) for v in d)
    diag = float(np.sqrt(np.sum(h ** 2)))
    return CellGrid(np.asarray(origin, np.float64), h, d, cd, diag, 2.0 * diag,
                    2.0 * diag * (1 + 1e-5) + 1e-4 * diag, -0.5 * h,
                    (np.asarray(cd) * CELL - 0.5) * h)


class DeviceBuild:
    """What a build on the device (SkeletonSDF, MeshSDF) shares: its enqueued stages
    ``_events`` (name -> events, see :func:`vesselvtk.cl.profile_ms`) and its last event
    ``_done``.

    Examples
    --------
    >>> import vesselvtk as vv
    >>> tree = vv.VesselTree([[0, 0, 0], [10, 0, 0]], [2.0, 1.0], [-1, 0])
    >>> sdf = vv.SkeletonSDF(tree, resolution=32).finish()
    >>> sorted(sdf.timings)[-1], sdf.timings["total"] > 0
    ('upload', True)
    """

    _events: dict
    _done: Any

    @property
    def timings(self) -> dict:
        """Kernel time per stage in ms and their ``total`` (waits for the build)."""
        from .runtime import profile_ms

        out = {k: profile_ms(*v) for k, v in self._events.items()}
        out["total"] = sum(out.values())
        return out

    def finish(self):
        """Wait for the device build to complete; returns the build."""
        self._done.wait()
        return self

    @property
    def done_event(self):
        """The event of the build's last kernel: kernels reading this build's buffers on
        the same device can wait for it instead of the host (``wait_for=[b.done_event]``)."""
        return self._done


def cell_ranges(lo, hi, spacing, cell_dims, skip=None) -> tuple:
    """The cells whose centres lie in each item's box, for :func:`bin_into_cells`.

    ``lo``, ``hi`` (M, 3): the items' boxes in grid-local coordinates (already grown by
    the list threshold); ``skip`` (M,) bool: items never listed (an empty range). Returns
    ``(boxes, hitoff, total)``: the (M, 6) int32 cell ranges ``x0 y0 z0 x1 y1 z1``
    (inclusive, clipped to the grid; ``x1 < x0`` when empty), each item's offset into the
    hit arrays (uint32) and their total size.

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.cl.cellgrid import cell_ranges
    >>> boxes, hitoff, total = cell_ranges(np.array([[0.0, 0, 0], [4, 4, 4]]),
    ...                                    np.array([[9.0, 2, 2], [6, 6, 6]]),
    ...                                    np.ones(3), (4, 4, 4))
    >>> boxes.tolist(), hitoff.tolist(), total      # cell centres at 1.5, 5.5, 9.5, ...
    ([[0, 0, 0, 1, 0, 0], [1, 1, 1, 1, 1, 1]], [0, 2], 3)
    """
    # on (3, M) rows: numpy's ops over rows of three are slow (the SDF builds' host setup)
    h = np.asarray(spacing, np.float64)[:, None]
    top = np.asarray(cell_dims, np.float64)[:, None] - 1.0
    eps = 1e-3
    c0 = np.ceil((np.asarray(lo, np.float64).T / h - 1.5) * (1.0 / CELL) - eps)
    c1 = np.floor((np.asarray(hi, np.float64).T / h - 1.5) * (1.0 / CELL) + eps)
    np.minimum(np.maximum(c0, 0.0, out=c0), top, out=c0)
    np.minimum(np.maximum(c1, -1.0, out=c1), top, out=c1)
    ext = np.maximum(c1 - c0 + 1.0, 0.0)
    size = ext[0] * ext[1] * ext[2]
    if skip is not None:
        size[np.asarray(skip, bool)] = 0.0
    empty = size == 0
    if empty.any():
        c1[:, empty] = c0[:, empty] - 1.0
    boxes = np.empty((len(size), 6), np.int32)
    boxes[:, :3], boxes[:, 3:] = c0.T, c1.T
    size = size.astype(np.int64)
    hitoff = np.zeros(len(size), np.uint32)
    np.cumsum(size[:-1], out=hitoff[1:])
    return boxes, hitoff, int(size.sum())


def kernel_scalars(sdf) -> tuple:
    """What the cell-grid kernels take of an SDF build (a SkeletonSDF or MeshSDF):
    ``(nx, ny, nz, ncx, ncy, ncz, hx, hy, hz, T, RB)``, the voxel and cell dims as ints,
    the spacing, the list threshold ``T`` and the box half diagonal ``RB`` as float32.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> from vesselvtk.cl.cellgrid import kernel_scalars
    >>> g = SimpleNamespace(dims=(8, 8, 4), cell_dims=(2, 2, 1), spacing=(1.0, 1.0, 2.0),
    ...                     list_threshold=3.5, box_half_diagonal=2.5)
    >>> kernel_scalars(g)[:6], float(kernel_scalars(g)[8])
    ((8, 8, 4, 2, 2, 1), 2.0)
    """
    return (*(int(v) for v in sdf.dims), *(int(v) for v in sdf.cell_dims),
            *(np.float32(v) for v in sdf.spacing), np.float32(sdf.list_threshold),
            np.float32(sdf.box_half_diagonal))


def maxn_option(cell_dims) -> str:
    """``-DMAXN``: the longest cell axis rounded up to a power of two, at least 64 (the
    length of the distance transform's per-row arrays)."""
    return f"-DMAXN={max(64, 1 << int(math.ceil(math.log2(max(cell_dims)))))}"


def row_sizes(*n):
    """Global and local work sizes of a row kernel over ``n`` rows: explicit small
    work-groups of 16 (1.5x faster than PoCL's choice for these loop kernels)."""
    return nd_range(n, (16,) + (1,) * (len(n) - 1))


class CellLists:
    """The binning's result on the device: ``offsets`` (uint32 buffer, ncells + 1; cell
    ``c`` lists ``lists[offsets[c]:offsets[c + 1]]``), ``lists`` (item indices) and
    ``listd`` (their distances at the cell centre), ``core`` (uchar per cell: an item within
    RB of the centre), the events of the stages, and :attr:`n_entries`."""

    def __init__(self, queue, offsets, lists, listd, core, events, ncells):
        self.offsets, self.lists, self.listd, self.core = offsets, lists, listd, core
        self.events = events
        self._queue = queue
        self._ncells = ncells
        self._n_entries = None

    @property
    def n_entries(self) -> int:
        """The number of list entries (read from the device on first use: it waits for
        the scan)."""
        if self._n_entries is None:
            import pyopencl as cl

            total = np.empty(1, np.uint32)
            cl.enqueue_copy(self._queue, total, self.offsets, src_offset=4 * self._ncells,
                            wait_for=[self.events["scan"][0][1]])
            self._n_entries = int(total[0])
        return self._n_entries

    def offsets_array(self) -> np.ndarray:
        """The offsets read back (``ncells + 1`` uint32), for tests and inspection."""
        import pyopencl as cl

        out = np.empty(self._ncells + 1, np.uint32)
        cl.enqueue_copy(self._queue, out, self.offsets, wait_for=[self.events["scan"][0][1]])
        return out


def bin_into_cells(runtime, program, items, n_items, boxes, hitoff, n_hits, cell_dims,
                   spacing, T, RB) -> CellLists:
    """Bin ``n_items`` device records (``items``, as ``program``'s ``bin_count`` reads them)
    into the cells of ``cell_dims``: every cell whose centre is within ``T`` of an item lists
    it. ``boxes``, ``hitoff`` (int32 per item) and ``n_hits`` (their total capacity) come from
    the host's box pass. Enqueues ``bin_count``, the scan and ``bin_fill`` without waiting:
    the lists take the hits' capacity (every hit is one entry), so nothing is read back."""
    import pyopencl as cl

    ctx, q = runtime.context, runtime.queue
    mf = cl.mem_flags
    ncx, ncy, ncz = cell_dims
    ncells = ncx * ncy * ncz
    hx, hy, hz = (np.float32(v) for v in spacing)
    boxes_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=boxes)
    hitoff_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=hitoff)
    cap = max(int(n_hits), 1)
    hitcell, hitslot, hitd = (cl.Buffer(ctx, mf.READ_WRITE, 4 * cap) for _ in range(3))
    nhits = cl.Buffer(ctx, mf.READ_WRITE, 4 * max(n_items, 1))
    counts = cl.Buffer(ctx, mf.READ_WRITE, 4 * (ncells + 1))
    core = cl.Buffer(ctx, mf.READ_WRITE, max(ncells, 1))
    offsets = cl.Buffer(ctx, mf.READ_WRITE, 4 * (ncells + 1))
    lists = cl.Buffer(ctx, mf.READ_WRITE, 4 * cap)
    listd = cl.Buffer(ctx, mf.READ_WRITE, 4 * cap)
    k_count, k_fill = runtime.kernel(program, "bin_count"), runtime.kernel(program, "bin_fill")
    # everything allocated: the enqueues follow back to back (on a CPU device the host
    # thread shares the cores with the kernels it has enqueued)
    ev = {"upload": [cl.enqueue_fill_buffer(q, core, np.uint8(0), 0, ncells),
                     cl.enqueue_fill_buffer(q, counts, np.uint32(0), 0, 4 * (ncells + 1))]}
    g16 = nd_range((n_items,), (16,))
    ev["bin_count"] = [k_count(
        q, *g16, items, np.int32(n_items), boxes_buf, hitoff_buf, np.int32(ncx),
        np.int32(ncy), hx, hy, hz, np.float32(T), np.float32(RB), counts, core,
        hitcell, hitslot, hitd, nhits)]
    scan_ev = runtime.exclusive_scan(counts, offsets, ncells + 1)
    ev["scan"] = [(ev["bin_count"][0], scan_ev)]
    ev["bin_fill"] = [k_fill(
        q, *g16, np.int32(n_items), hitoff_buf, nhits, hitcell, hitslot, hitd,
        offsets, lists, listd)]
    return CellLists(q, offsets, lists, listd, core, ev, ncells)
