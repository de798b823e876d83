"""Signed distance field volume of a vessel tree, built from its skeleton by OpenCL kernels.

Implements step S1 of Lichtenberg et al., "Distance Field Visualization and 2D Abstraction
of Vessel Tree Structures with on-the-fly Parameterization" (VCBM 2019, section 3.2,
DOI 10.2312/vcbm.20191251), which adapts the GPU distance-field generation of Krayer &
Mueller ("Generating signed distance fields on the GPU with ray maps", The Visual Computer
35, 2019) to sphere-cone skeletons. All three stages run on the OpenCL device:

1. **Binning** into a uniform grid of cells of 4^3 voxels. One work-item per segment visits
   the cells whose centre lies within ``T`` of the segment's bounding box (16 cells at a
   time as float16 lanes) and lists the segment in a cell when its exact distance at the
   cell centre is at most ``T = 1.5 |h| + band`` (``|h|`` the voxel diagonal; 1.5 |h| is
   the largest voxel-to-centre distance, the band is 2 |h|). Each hit takes a slot with an
   atomic increment; an exclusive prefix sum on the device (:mod:`pyopencl.scan` on GPUs;
   on a CPU device a one-work-item scan, 4x faster there) gives the list offsets; a
   scatter fills the lists (no second evaluation).
2. **Distance transform**: an *exact* separable squared Euclidean distance transform
   (Felzenszwalb & Huttenlocher's lower envelope of parabolas, one pass per axis, not jump
   flooding) on the coarse cell grid gives every cell its nearest "core" cell (a cell
   whose box may hold surface: some segment within the box half-diagonal ``2 |h|`` of its
   centre) and from it a far-field bound per cell.
3. **Refine**: every voxel evaluates the exact sphere-cone distance to the segments in its
   own cell's list (a work-item takes 16 x 4 voxels: four 4 x 4 tiles, each the 16 lanes
   of a ``float16`` sharing one list, transposed into full 64-byte row stores) and keeps
   the minimum and its edge id. Since the distance is 1-Lipschitz, the own list holds the
   nearest segment of every voxel closer than ``T - |v - c|`` to the surface; no
   neighbouring cells are needed.

Accuracy (everything float32 in coordinates local to the grid origin, so 1e5 mm offsets
cost nothing):

* where ``d < T - |v - c|`` (this contains the whole band ``|d| < 2`` voxel diagonals and
  every voxel inside the vessels) the value is the exact union distance ``min_e d_e``, up to
  float32 rounding (~2e-5 mm measured), and ``segment`` is the nearest edge;
* elsewhere (the far field) the value is a guaranteed **lower bound** of the true distance,
  ``max(T, D - 2|h|) - |v - c|`` (``D``: distance from the voxel's cell centre ``c`` to the
  nearest core cell centre; every surface point lies in a core cell's box), so sphere
  tracing with it never overshoots. It is at most ``4 |h| + 2 |v - c| <= 7 |h|`` (seven
  voxel diagonals) below the truth; measured on the sample trees and BraVa at 128^3: at
  most 6.9, 95 % below 5.3, median 3.3 voxel diagonals (the value is 0.24 to 1 times the
  truth, median 0.65). There ``segment`` is an approximation: the edge nearest to the
  centre of the nearest core cell.

Examples
--------
>>> import vesselvtk as vv
>>> tree = vv.VesselTree([[0, 0, 0], [10, 0, 0], [15, 5, 0]], [2.0, 1.5, 1.0], [-1, 0, 1])
>>> sdf = vv.SkeletonSDF(tree, resolution=64)           # doctest: +SKIP
>>> img = sdf.volume                                    # doctest: +SKIP
>>> img.point_data["sdf"].dtype, img.dimensions         # doctest: +SKIP
(dtype('float32'), (64, 39, 26))
>>> sdf.distance([[5.0, 4.0, 0.0]]).round(4)            # doctest: +SKIP
array([2.245])
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import functools
import math
import weakref

import numpy as np

from .cl import DeviceMemoryError, get_runtime, gib, nd_range
from .cl.cellgrid import (CELL, DeviceBuild, bin_into_cells, cell_grid, cell_ranges,
                          kernel_scalars, maxn_option, row_sizes)
from .errors import warn
from .geometry import (as_points, column_bounds, exact_sdf, float32_margin, segment_boxes,
                       segment_clusters, segment_records, tree_segments,
                       vanished_thin_edges)
from .progress import progress

if TYPE_CHECKING:  # annotations only
    import pyvista as pv


__all__ = ["SkeletonSDF", "VolumeTooLargeError", "segment_records", "sdf_mesh", "check_volume",
           "MAX_VOXELS"]

_CLOSEST_KEEP = 1 << 21  # closest_segment keeps its device buffers for calls up to this size


class VolumeTooLargeError(DeviceMemoryError):
    """The requested volume would not fit in memory; raised before anything is allocated."""


def _aligned_empty(n, dtype, align=4096):
    """An uninitialised 1D array whose data starts on an ``align``-byte boundary."""
    dtype = np.dtype(dtype)
    raw = np.empty(n * dtype.itemsize + align, np.uint8)
    off = (-raw.ctypes.data) % align
    return raw[off:off + n * dtype.itemsize].view(dtype)


def _release(event, keep):
    """Finalizer: the device may still be writing into host memory (``USE_HOST_PTR``);
    wait for it before that memory can be freed."""
    try:
        event.wait()
    except Exception:  # noqa: BLE001 - at interpreter exit the context may be gone
        pass
    del keep


#: The most voxels a SkeletonSDF (or a piece of one) holds: its kernels index voxels in int.
MAX_VOXELS = 2**31 - 64


def check_volume(n_voxels: int, *, what: str | None = None, need: int | None = None,
                 copies: int = 1, runtime=None, device=None, memory: bool = True,
                 hint: str = "lower the resolution or increase the spacing") -> None:
    """Refuse a volume of ``n_voxels`` before anything is allocated
    (:class:`VolumeTooLargeError`): more than :data:`MAX_VOXELS`, or (``memory``) ``need``
    bytes (default the build's 8 bytes a voxel) times ``copies`` beyond what the host and
    the device hold. Callers that keep copies of the volume (a ParaView output) pass them;
    ``hint`` ends the message (what to change, in the caller's terms).

    Examples
    --------
    >>> from vesselvtk.sdf import check_volume, VolumeTooLargeError
    >>> check_volume(128 ** 3)
    >>> try:
    ...     check_volume(3 * 10 ** 9)
    ... except VolumeTooLargeError as err:
    ...     print(str(err).split(": ")[1].split(";")[0])
    more than 2^31 voxels is not supported
    """
    n = int(n_voxels)
    what = what or f"a volume of {n:,} voxels"
    need = (8 * n if need is None else int(need)) * int(copies)
    if n >= MAX_VOXELS:
        raise VolumeTooLargeError(f"{what} needs {gib(need)}: more than 2^31 voxels is not "
                                  f"supported; {hint}")
    if memory:
        rt = runtime if runtime is not None else get_runtime(device)
        rt.check_memory(what, need, 4 * n, error=VolumeTooLargeError, hint=hint)


class SkeletonSDF(DeviceBuild):
    """Signed distance field of a vessel tree's sphere-cones on a regular grid (OpenCL).

    Parameters
    ----------
    tree : VesselTree (or any object with ``points``, ``radii``, ``parents``)
        The skeleton. Edge ``e`` runs from ``parents[e]`` to node ``e``; ``segment`` values
        are these edge ids.
    resolution : int, default 128
        Voxels along the longest axis, cubic voxels (ignored when ``dims``, ``spacing`` or
        ``reference_image`` is given).
    dims : (nx, ny, nz), optional
        Grid size; the spacing may then differ per axis.
    bounds : (xmin, xmax, ymin, ymax, zmin, zmax), optional
        The box the grid covers (first to last voxel). Default: the tree's bounding box
        grown by ``padding`` (default 2 x the largest radius) plus two voxels on each side.
    spacing : float or (3,) floats, optional
        Voxel size; the grid then covers ``bounds``.
    padding : float, optional
        World-unit margin added to each side of the bounds (default 2 x the largest
        radius when ``bounds`` is not given, else 0).
    reference_image : pyvista.ImageData or vtkImageData, optional
        Take origin, spacing and dimensions from this image (as VMTK does).
    device : str, optional
        OpenCL device (see :func:`vesselvtk.cl.get_runtime`); default ``VESSELVTK_DEVICE``,
        else the first GPU, else the CPU.
    extent : (i0, i1, j0, j1, k0, k1), optional
        Build only these voxels (inclusive index ranges of the whole grid, VTK's extent):
        the grid, its cells, lists and far field are the whole tree's, so every voxel equals
        the whole build's bit for bit; :attr:`volume` then covers the extent only (origin
        ``origin + (i0, j0, k0) * spacing``). For pieces of a volume too large for one
        process (ParaView's pipeline, Dask bricks). Such an SDF cannot be traced.
    fit_memory : bool, default False
        Where the volume would not fit in memory, build on a coarser grid over the same
        box (twice the spacing until it fits, with a warning) instead of raising
        :class:`VolumeTooLargeError`. For rendering a tree too large for a volume at the
        requested resolution: the default tracer (``kernel="cast"``) intersects every
        ray exactly with the segments binned on its tile, so thin vessels stay; only tiles
        with more than ``bin_max`` segments fall back to sphere tracing through the
        (coarser) volume and its exact lists, which is slower but still exact.
    progress_bar : bool, default False
        Show a progress bar over the build's stages (pyvista's keyword; ``tqdm``): worth it
        for large trees and volumes (10^5 edges, 512^3 voxels take seconds).

    Attributes
    ----------
    origin, spacing : (3,) float64 ndarray
        World position of voxel (0, 0, 0) and the voxel size.
    dims : tuple of 3 ints
    cell_dims : tuple of 3 ints
        Cells of 4^3 voxels along each axis (``ceil(dims / 4)``).
    band, list_threshold, box_half_diagonal : float
        ``2 |h|``, ``T = 1.5 |h| + band`` and ``RB = 2 |h|`` (world units).
    timings : dict of str to float
        Kernel time of each stage in ms (event profiling): ``upload``, ``bin_count``,
        ``scan``, ``bin_fill``, ``edt``, ``refine`` and their ``total``.
    runtime : vesselvtk.cl.Runtime
    Device buffers, kept alive for the tracer (issue 4), all in local coordinates
    (world = ``origin`` + local):

    segments_buf : float16 per segment (the record of ``kernels/sphere_cone.h``)
    cell_offsets_buf : uint32 (ncells + 1), the list of cell ``c`` is
        ``cell_lists_buf[offsets[c]:offsets[c+1]]`` (cell index ``cx + ncx (cy + ncy cz)``)
    cell_lists_buf : int32 indices into ``segments_buf`` (in no particular order), with
        ``cell_listd_buf``, the float32 distance of each listed segment at the cell centre
    cell_bound_buf : float32 per cell, ``G`` (the far-field value is ``G - |v - c|``)
    cell_segment_buf : int32 per cell, far-field segment of an empty cell (-1 otherwise)
    sdf_buf, segment_buf : float32 / int32 per voxel, VTK order (x fastest)

    Raises
    ------
    TreeError
        For a tree without edges.
    VolumeTooLargeError
        (a MemoryError and ValueError) when the volume would not fit in memory; the message
        gives the estimate. Nothing is allocated then.

    Examples
    --------
    >>> import vesselvtk as vv
    >>> tree = vv.VesselTree([[0, 0, 0], [10, 0, 0]], [2.0, 1.0], [-1, 0])
    >>> sdf = vv.SkeletonSDF(tree, resolution=32)       # doctest: +SKIP
    >>> sdf.volume.point_data["segment"].max()          # doctest: +SKIP
    1
    >>> sdf.save("vessel.vti")                          # doctest: +SKIP
    """

    def __init__(self, tree, resolution=128, *, dims=None, bounds=None, spacing=None,
                 padding=None, reference_image=None, device=None, progress_bar=False,
                 extent=None, fit_memory=False):
        bar = progress(8, "SkeletonSDF", enabled=progress_bar)
        a, b, ra, rb, ids = tree_segments(tree)
        self.tree = tree
        self.n_segments = len(ids)
        self._grid(tree, a, b, ra, rb, resolution, dims, bounds, spacing, padding,
                   reference_image)
        self.extent = self._extent(extent)
        self._box_info = self._boxes()
        self.runtime = get_runtime(device)
        while True:
            try:
                self._check_memory()
                break
            except VolumeTooLargeError as err:
                if not fit_memory or extent is not None or max(self.dims) < 16:
                    raise
                # a coarser grid over the same box: the tracer's cast kernel intersects
                # the segments exactly, so the picture keeps every vessel
                warn(f"{err}; building at twice the spacing instead (fit_memory)")
                bb = self.bounds
                self._grid(tree, a, b, ra, rb, None, None, bb, 2.0 * float(max(self.spacing)),
                           0.0, None)
                self._box_info = self._boxes()
        self._volume = None
        bar.update(2)
        self._build(segment_records(a, b, ra, rb, ids, self.origin), a, b, ra, rb)
        if progress_bar:  # wait stage by stage (the queue runs them in order anyway)
            for name in ("upload", "bin_count", "scan", "bin_fill", "edt", "refine"):
                bar.set_postfix_str(name)
                last = self._events[name][-1]
                (last[1] if isinstance(last, tuple) else last).wait()
                bar.update(1)
        bar.close()

    @staticmethod
    def grid_of(tree, resolution=128, *, dims=None, bounds=None, spacing=None, padding=None,
                reference_image=None) -> tuple:
        """The grid ``SkeletonSDF(tree, ...)`` with these arguments would build on, without
        building anything: ``(origin, spacing, dims)`` (float64 (3,), float64 (3,), 3 ints).

        Examples
        --------
        >>> import vesselvtk as vv
        >>> tree = vv.VesselTree([[0, 0, 0], [10, 0, 0]], [2.0, 1.0], [-1, 0])
        >>> origin, h, dims = vv.SkeletonSDF.grid_of(tree, resolution=32)
        >>> dims == vv.SkeletonSDF(tree, resolution=32).dims
        True
        """
        plan = object.__new__(SkeletonSDF)
        a, b, ra, rb, _ = tree_segments(tree)
        plan._grid(tree, a, b, ra, rb, resolution, dims, bounds, spacing, padding,
                   reference_image)
        return plan.origin.copy(), plan.spacing.copy(), plan.dims

    # -- grid ------------------------------------------------------------------------------
    def _grid(self, tree, a, b, ra, rb, resolution, dims, bounds, spacing, padding, ref):
        if ref is not None:
            if dims is not None or bounds is not None or spacing is not None:
                raise ValueError("reference_image excludes dims, bounds and spacing")
            origin = np.asarray(ref.GetOrigin(), np.float64)
            h = np.asarray(ref.GetSpacing(), np.float64)
            n = np.asarray(ref.GetDimensions(), np.int64)
        else:
            default_bounds = bounds is None
            if default_bounds:
                (alo, ahi), (blo, bhi) = column_bounds(a), column_bounds(b)
                lo, hi = np.minimum(alo, blo), np.maximum(ahi, bhi)
                pad = 2.0 * float(max(ra.max(), rb.max())) if padding is None else float(padding)
            else:
                bb = np.asarray(bounds, np.float64).reshape(3, 2)
                lo, hi = bb[:, 0], bb[:, 1]
                if np.any(hi < lo) or not np.all(np.isfinite(bb)):
                    raise ValueError(f"invalid bounds {tuple(bounds)}")
                pad = 0.0 if padding is None else float(padding)
            lo, hi = lo - pad, hi + pad
            ext = hi - lo
            extra = 2 if default_bounds else 0  # two voxels each side around default bounds
            if dims is not None:
                n = np.asarray(dims, np.int64).reshape(3)
                if np.any(n < 2 + 2 * extra):
                    raise ValueError(f"dims must be at least {2 + 2 * extra} per axis, got {tuple(n)}")
                h = ext / (n - 1 - 2 * extra)
                h = np.where(ext > 0, h, np.max(h) if np.max(h) > 0 else 1.0)
            else:
                if spacing is not None:
                    h = np.broadcast_to(np.asarray(spacing, np.float64), (3,)).copy()
                    if np.any(h <= 0) or not np.all(np.isfinite(h)):
                        raise ValueError(f"spacing must be positive, got {spacing}")
                else:
                    res = int(resolution)
                    if res < 2 + 2 * extra + 1:
                        raise ValueError(f"resolution must be at least {3 + 2 * extra}, got {resolution}")
                    emax = float(ext.max())
                    hh = emax / (res - 1 - 2 * extra) if emax > 0 else 1.0
                    h = np.full(3, hh)
                n = np.ceil(ext / h - 1e-9).astype(np.int64) + 1 + 2 * extra
                if spacing is None:
                    n = np.minimum(n, int(resolution))
                if default_bounds:
                    # rows of a multiple of 16 voxels: aligned full 64-byte stores (the
                    # extra voxels only widen the margin; never beyond `resolution`)
                    n16 = -(-n[0] // 16) * 16
                    if spacing is not None or n16 <= n.max():
                        n[0] = n16
            centre = 0.5 * (lo + hi)
            origin = centre - 0.5 * (n - 1) * h
        (self.origin, self.spacing, self.dims, self.cell_dims, self.voxel_diagonal, self.band,
         self.box_half_diagonal, lo_box, hi_box) = cell_grid(origin, h, n)
        diag = self.voxel_diagonal
        # small relative margins for float32 rounding in the kernels' tests
        self.list_threshold = (1.5 * diag + self.band) * (1 + 1e-5) + 1e-4 * diag
        # each segment's surface box (kept for _boxes); does the surface reach outside
        # the cell boxes?
        self._seg_lo, self._seg_hi = segment_boxes(a, b, ra, rb)
        slo = column_bounds(self._seg_lo)[0] - self.origin
        shi = column_bounds(self._seg_hi)[1] - self.origin
        self._outside = bool((slo < lo_box).any() or (shi > hi_box).any())

    @property
    def n_voxels(self):
        """Voxels of the whole grid (:attr:`dims`)."""
        return int(np.prod(self.dims))

    def _extent(self, extent):
        if extent is None:
            return None
        try:
            e = [int(v) for v in extent]
        except (TypeError, ValueError) as err:
            raise ValueError(f"extent must be 6 voxel indices (i0, i1, j0, j1, k0, k1), "
                             f"got {extent!r}") from err
        if len(e) != 6 or any(not (0 <= e[2 * a] <= e[2 * a + 1] < self.dims[a])
                              for a in range(3)):
            raise ValueError(f"extent {tuple(extent)} is not a voxel range inside the grid's "
                             f"dims {self.dims} (i0 <= i1 < nx, ...)")
        return tuple(e)

    @property
    def out_dims(self) -> tuple:
        """Voxels per axis of :attr:`volume`: the :attr:`extent`'s, else :attr:`dims`."""
        if self.extent is None:
            return self.dims
        e = self.extent
        return tuple(e[2 * a + 1] - e[2 * a] + 1 for a in range(3))

    @property
    def out_origin(self) -> np.ndarray:
        """World position of the first voxel of :attr:`volume`."""
        if self.extent is None:
            return self.origin
        return self.origin + np.asarray(self.extent[0::2]) * self.spacing

    @property
    def bounds(self):
        """(xmin, xmax, ymin, ymax, zmin, zmax) of the voxel positions."""
        hi = self.origin + (np.asarray(self.dims) - 1) * self.spacing
        return tuple(float(v) for pair in zip(self.origin, hi) for v in pair)

    def memory_estimate(self):
        """Bytes the build needs: the volume (sdf + segment), per-cell arrays, the hit
        records of the binning (upper bound: the cells of every segment's box) and lists."""
        ncells = math.prod(self.cell_dims)
        hits = int(self._box_info[2])
        return 8 * math.prod(self.out_dims) + 30 * ncells + 20 * hits + 72 * self.n_segments

    def _check_memory(self):
        need = self.memory_estimate()
        nvox = math.prod(self.out_dims)
        what = f"SkeletonSDF with dims {self.out_dims} ({nvox:,} voxels)"
        where = f"{what} needs {gib(need)}"
        check_volume(nvox, what=what, need=need, runtime=self.runtime, memory=False)
        if self._box_info[2] >= 2**32:
            raise VolumeTooLargeError(f"{where}: the segments' boxes cover more than 2^32 cells")
        if max(self.cell_dims) > 1024:
            raise VolumeTooLargeError(f"{where}: at most {CELL * 1024} voxels per axis")
        self.runtime.check_memory(what, need, 4 * nvox, error=VolumeTooLargeError,
                                  hint="lower the resolution or increase the spacing")

    # -- device build ----------------------------------------------------------------------
    @property
    def kernel_options(self) -> tuple:
        """The build options of the kernels that read this SDF's grid (``-DMAXN``: the
        longest cell axis rounded up to a power of two, at least 64)."""
        return (maxn_option(self.cell_dims),)

    def _build(self, rec, a, b, ra, rb):
        import pyopencl as cl

        rt = self.runtime
        ctx, q = rt.context, rt.queue
        mf = cl.mem_flags
        prg = rt.program("sdf.cl", self.kernel_options)
        self.program = prg
        K = functools.partial(rt.kernel, prg)
        nx, ny, nz, ncx, ncy, ncz, hx, hy, hz, T, RB = kernel_scalars(self)
        ncells = ncx * ncy * ncz
        nseg = len(rec)
        ev = {}

        g = cl.Buffer(ctx, mf.READ_WRITE, 4 * ncells)
        idx = cl.Buffer(ctx, mf.READ_WRITE, 4 * ncells)
        cw = [np.float32(CELL * v) for v in self.spacing]
        self.cell_bound_buf = cl.Buffer(ctx, mf.READ_WRITE, 4 * ncells)
        self.cell_segment_buf = cl.Buffer(ctx, mf.READ_WRITE, 4 * ncells)
        ex0, ey0, ez0 = (0, 0, 0) if self.extent is None else self.extent[0::2]
        enx, eny, enz = self.out_dims
        nvox = enx * eny * enz
        if rt.is_cpu:
            # host memory the CPU device writes in place (zero-copy read back); numpy's
            # large allocations use transparent huge pages, so first touch costs ~1/3
            self._host = (_aligned_empty(nvox, np.float32), _aligned_empty(nvox, np.int32))
            flags = mf.READ_WRITE | mf.USE_HOST_PTR
            self.sdf_buf = cl.Buffer(ctx, flags, hostbuf=self._host[0])
            self.segment_buf = cl.Buffer(ctx, flags, hostbuf=self._host[1])
        else:
            self.sdf_buf = cl.Buffer(ctx, mf.READ_WRITE, 4 * nvox)
            self.segment_buf = cl.Buffer(ctx, mf.READ_WRITE, 4 * nvox)
        self.segments_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=rec)
        boxes, hitoff, n_hits_cap = self._box_info
        cells = bin_into_cells(rt, prg, self.segments_buf, nseg, boxes, hitoff, n_hits_cap,
                               self.cell_dims, self.spacing, T, RB)
        ev.update(cells.events)
        offsets, core = cells.offsets, cells.core
        self._cells = cells
        self.cell_offsets_buf = offsets
        self.cell_lists_buf, self.cell_listd_buf = cells.lists, cells.listd
        e1 = K('edt_x')(q, *row_sizes(ncy, ncz), core, offsets, self.cell_lists_buf,
                        self.cell_listd_buf, np.int32(ncx), np.int32(ncy), np.int32(ncz),
                        cw[0], g, idx, self.segments_buf, self.cell_segment_buf)
        e2 = K('edt_y')(q, *row_sizes(ncx, ncz), g, idx, np.int32(ncx), np.int32(ncy),
                       np.int32(ncz), cw[1])
        e3 = K('edt_z')(q, *row_sizes(ncx, ncy), g, idx, np.int32(ncx), np.int32(ncy),
                       np.int32(ncz), cw[2], offsets, hx, hy, hz, T, RB,
                       np.int32(self._outside),
                       self.cell_bound_buf, self.cell_segment_buf)
        ev["edt"] = [e1, e2, e3]
        # the tiles (16 x 4 voxels, cell aligned) that cover the output voxels
        ox, oy = ex0 - ex0 % 16, ey0 - ey0 % 4
        tx = -(-(ex0 + enx - ox) // 16)
        lx = min(tx, 16)
        gsize = (-(-tx // lx) * lx, -(-(ey0 + eny - oy) // 4), enz)
        ev["refine"] = [K('refine')(
            q, gsize, (lx, 1, 1), self.segments_buf, offsets, self.cell_lists_buf,
            self.cell_bound_buf, self.cell_segment_buf, np.int32(nx), np.int32(ny),
            np.int32(nz), np.int32(ncx), np.int32(ncy), hx, hy, hz, self.sdf_buf,
            self.segment_buf, *(np.int32(v) for v in (ox, oy, ez0, ex0, ey0, ez0,
                                                       enx, eny, enz)))]
        self._events = ev
        self._done = ev["refine"][0]
        if rt.is_cpu:
            weakref.finalize(self, _release, self._done, self._host)
        # the temporaries (counts, core flags, hit records, EDT arrays) are released now:
        # OpenCL keeps a buffer alive until the commands using it have completed

    def _boxes(self):
        """Per segment the cell range (x0, y0, z0, x1, y1, z1) whose centres lie within T of
        its bounding box, the offsets of its part of the hit arrays and their total size."""
        o, T = self.origin, self.list_threshold
        return cell_ranges(self._seg_lo - o - T, self._seg_hi - o + T, self.spacing,
                           self.cell_dims)

    @property
    def n_list_entries(self) -> int:
        """Entries of the cells' segment lists (all cells together)."""
        return self._cells.n_entries


    # -- results ---------------------------------------------------------------------------
    def _read(self):
        import pyopencl as cl
        q = self.runtime.queue
        n = int(np.prod(self.out_dims))
        out = []
        for k, (buf, dt) in enumerate(((self.sdf_buf, np.float32), (self.segment_buf, np.int32))):
            if self.runtime.is_cpu:
                # the device wrote into our host memory (USE_HOST_PTR); a map makes it
                # coherent. The image then owns that memory (it outlives the buffers).
                mapped, _ = cl.enqueue_map_buffer(q, buf, cl.map_flags.READ, 0, (n,), dt,
                                                  wait_for=[self._done], is_blocking=True)
                arr = self._host[k]
                if mapped.ctypes.data != arr.ctypes.data:  # an implementation that copies
                    arr[...] = mapped
                del mapped                                   # unmap
            else:
                arr = np.empty(n, dt)
                cl.enqueue_copy(q, arr, buf, wait_for=[self._done])
            out.append(arr)
        return out

    @property
    def arrays(self):
        """``(sdf, segment)`` as flat numpy arrays in VTK order: copies, as :attr:`volume`."""
        sdf, seg = self._read()
        return sdf.copy(), seg.copy()

    def _image(self):
        """The cached ImageData over the mapped device memory, for this module's own reads
        (never handed out: :attr:`volume` copies it)."""
        if self._volume is None:
            import pyvista as pv
            sdf, seg = self._read()
            img = pv.ImageData(dimensions=self.out_dims, spacing=tuple(self.spacing),
                               origin=tuple(self.out_origin))
            img.point_data["sdf"] = sdf
            img.point_data["segment"] = seg
            img.set_active_scalars("sdf")
            self._volume = img
        return self._volume

    @property
    def volume(self):
        """pyvista.ImageData with point data ``sdf`` (float32, negative inside) and
        ``segment`` (int32 edge id), computed on the device.

        A new deep copy on every access, so that changing it (its arrays, origin or added
        arrays) never changes this SDF, whose device buffers the tracer keeps reading; keep
        the returned image rather than asking again in a loop.
        """
        return self._image().copy(deep=True)

    def to_mesh(self, level=0.0, *, min_radius=None):
        """The zero level set (or the ``level`` offset surface) as a ``pyvista.PolyData``.

        The triangles of VTK's flying edges on :attr:`volume`, made on the device
        (:func:`sdf_mesh`); point data ``segment`` from the nearest voxel (93 % of the
        sample's vertices name the exactly nearest edge, the rest a neighbour within a
        voxel; ``sdf.closest_segment(mesh.points)`` gives the exact ones, at 3-6x the
        mesh's time).
        Save it with ``mesh.save("vessels.vtp")`` or ``.stl``. Vessels thinner than the
        grid's voxels break up or vanish from a level set sampled on it (a warning says how
        many edges got no vertex); ``min_radius="voxel"`` keeps them one voxel thick
        (:func:`sdf_mesh`).

        Examples
        --------
        >>> import vesselvtk as vv
        >>> tree = vv.VesselTree([[0, 0, 0], [10, 0, 0]], [2.0, 1.0], [-1, 0])
        >>> mesh = vv.SkeletonSDF(tree, resolution=32).to_mesh()
        >>> mesh.n_points > 0, sorted(set(mesh.point_data["segment"].tolist()))
        (True, [1])
        """
        return _skeleton_mesh(self, float(level), min_radius)

    def save(self, filename):
        """Write :attr:`volume` to a VTK image file (``.vti``)."""
        self._image().save(str(filename))
        return filename

    def points(self):
        """(nvox, 3) float64 world coordinates of the voxels of :attr:`volume`, VTK order."""
        nx, ny, nz = self.out_dims
        k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
        idx = np.stack([i.ravel(), j.ravel(), k.ravel()], axis=1)
        return self.out_origin + idx * self.spacing

    def distance(self, points, *, return_segment=False):
        """Exact signed distance (and nearest edge id) at arbitrary points.

        Hybrid lookup (seed section 3.2): each point evaluates the list of its nearest cell
        on the device; where that cannot be proven exact (far from the surface or outside
        the grid) it falls back to brute force over all segments (on the device near the
        grid, :func:`vesselvtk.exact_sdf` in float64 far from it). Accurate to ~1e-5 mm.

        Returns
        -------
        distance : (M,) float64 ndarray
        segment : (M,) int64 ndarray, only with ``return_segment=True``
        """
        import pyopencl as cl
        p = as_points(points)
        m = len(p)
        dist = np.empty(m, np.float64)
        seg = np.empty(m, np.int64)
        if m:
            rt = self.runtime
            ctx, q = rt.context, rt.queue
            mf = cl.mem_flags
            loc = np.ascontiguousarray(p - self.origin, dtype=np.float32)
            pbuf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=loc)
            dbuf = cl.Buffer(ctx, mf.WRITE_ONLY, 4 * m)
            sbuf = cl.Buffer(ctx, mf.WRITE_ONLY, 4 * m)
            cbuf = cl.Buffer(ctx, mf.WRITE_ONLY, 4 * m)
            ncx, ncy, ncz = self.cell_dims
            self.runtime.kernel(self.program, "query")(
                q, *nd_range((m,)), pbuf, np.int32(m), self.segments_buf,
                self.cell_offsets_buf, self.cell_lists_buf, np.int32(ncx), np.int32(ncy),
                np.int32(ncz), *(np.float32(v) for v in self.spacing),
                np.float32(self.list_threshold), dbuf, sbuf, cbuf, wait_for=[self._done])
            d32 = np.empty(m, np.float32)
            s32 = np.empty(m, np.int32)
            c32 = np.empty(m, np.int32)
            cl.enqueue_copy(q, d32, dbuf)
            cl.enqueue_copy(q, s32, sbuf)
            cl.enqueue_copy(q, c32, cbuf, is_blocking=True)
            dist[:] = d32
            seg[:] = s32
            bad = c32 == 0
            if bad.any():
                dist[bad], seg[bad] = self._brute(p[bad], loc[bad])
        return (dist, seg) if return_segment else dist

    def _brute(self, p, loc):
        """Exact distances by brute force over all segments: on the device (float32) for
        points near the grid, in numpy float64 (:func:`exact_sdf`) for far ones, where
        float32 local coordinates would cost precision."""
        import pyopencl as cl
        ext = float(np.max(np.asarray(self.dims) * self.spacing))
        near = np.max(np.abs(loc), axis=1) < max(4.0 * ext, 1.0) if len(loc) else np.zeros(0, bool)
        near &= np.max(np.abs(loc), axis=1) < 2000.0
        dist = np.empty(len(p))
        seg = np.empty(len(p), np.int64)
        far = ~near
        if far.any():
            dist[far], seg[far] = exact_sdf(self.tree, p[far])
        m = int(near.sum())
        if m:
            rt = self.runtime
            ctx, q = rt.context, rt.queue
            mf = cl.mem_flags
            nb = -(-m // 16)
            xyz = np.zeros((3, nb * 16), np.float32)
            xyz[:, :m] = loc[near].T
            bufs = [cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=xyz[k]) for k in range(3)]
            dbuf = cl.Buffer(ctx, mf.WRITE_ONLY, 64 * nb)
            sbuf = cl.Buffer(ctx, mf.WRITE_ONLY, 64 * nb)
            rt.kernel(self.program, "query_brute")(
                q, *nd_range((nb,)), *bufs, np.int32(nb), self.segments_buf,
                np.int32(self.n_segments), dbuf, sbuf)
            d32 = np.empty(nb * 16, np.float32)
            s32 = np.empty(nb * 16, np.int32)
            cl.enqueue_copy(q, d32, dbuf)
            cl.enqueue_copy(q, s32, sbuf, is_blocking=True)
            dist[near] = d32[:m]
            seg[near] = s32[:m]
        return dist, seg

    def __repr__(self):
        return (f"SkeletonSDF({self.n_segments} segments, dims={self.dims}, "
                f"spacing={tuple(round(float(v), 6) for v in self.spacing)})")

    def closest_segment(self, points):
        """The nearest vessel edge and its exact signed wall distance at arbitrary points.

        The seed's closest-segment look-up (section 5, Fig. 11 left) made exact, on the
        device (``kernels/closest.cl``). Every cell of 4^3 voxels that holds query points
        gets a candidate list (built on the first call that brings points there, kept on the
        SDF): the segments whose exact distance at the cell centre is at most the nearest
        one's plus twice the cell's half diagonal, sorted by that distance (so the nearest
        segment of every point of the cell is in it: the distance is 1-Lipschitz). Per call
        the points are grouped by cell on the device (a counting sort without atomics:
        per-chunk ranks, a scan of the padded counts, a scatter), a work-item takes 16
        points of one cell as float16 lanes and walks the cell's sorted list until no lane
        can improve; points the list cannot certify (outside the grid's cells) fall back to
        a pruned search over all edges (clusters of 16 along a Morton order with bounding
        spheres), points far outside the grid (beyond twice its extent) to float64
        :func:`vesselvtk.exact_sdf`. Equal to brute force up to exact ties (e.g. points
        nearest to a node sphere shared by two edges) and float32 rounding (~2e-5 mm at 220
        mm from the grid origin, relative ~1e-7 beyond). The lists of all cells take ~40 ms
        to build for 1000 edges at 128^3, a small point set builds only its own cells; the
        device buffers of a call (~110 bytes a point) are kept for the next one up to 2^21
        points. 10^6 points on the 1000-edge liver sample at 128^3 take ~60 ms on two CPU
        cores (PoCL; ``benchmarks/bench_transfer.py``).

        Parameters
        ----------
        points : (M, 3) array_like

        Returns
        -------
        ids : (M,) int64 ndarray
            Edge ids (``tree`` child node ids), as in the volume's ``segment``.
        distance : (M,) float64 ndarray
            Signed distance to the nearest wall (negative inside a vessel).

        Examples
        --------
        >>> import vesselvtk as vv
        >>> tree = vv.VesselTree([[0, 0, 0], [10, 0, 0], [10, 10, 0]], [1.0, 1.0, 1.0], [-1, 0, 1])
        >>> ids, d = vv.SkeletonSDF(tree, resolution=32).closest_segment([[5, 3, 0], [12, 8, 0]])
        >>> ids.tolist(), d.round(3).tolist()
        ([1, 2], [2.0, 1.0])
        """
        import threading

        p = as_points(points)
        m = len(p)
        if m == 0:
            return np.zeros(0, np.int64), np.zeros(0)
        if m >= 2**31 - 2**24:
            raise ValueError(f"closest_segment takes fewer than 2^31 - 2^24 points at once, "
                             f"got {m:,}: split them")
        lock = self.__dict__.setdefault("_closest_lock", threading.Lock())
        with lock:
            seg, dist, far = self._closest_run(np.ascontiguousarray(p))
        if far:  # far from the grid float32 local coordinates lose precision: float64 there
            lim = self._closest_state()["lim"]
            idx = np.flatnonzero(np.max(np.abs(p - self.origin), axis=1) > lim)
            if len(idx):
                dist[idx], seg[idx] = exact_sdf(self.tree, p[idx])
        return seg, dist

    def _closest_state(self):
        """The device state of :meth:`closest_segment`, made on first use: the segment
        records in a Morton order of their midpoints, their bounding spheres, clusters of
        16 with bounding spheres; the cells' sorted candidate lists follow per call for the
        cells holding points (:meth:`_closest_lists`)."""
        st = getattr(self, "_closest", None)
        if st is not None:
            return st
        import pyopencl as cl

        rt = self.runtime
        ctx, q = rt.context, rt.queue
        mf = cl.mem_flags
        fp64 = ("cl_khr_fp64" in rt.device.extensions
                and getattr(self, "_closest_fp64", True))  # (tests turn it off)
        opts = tuple(self.kernel_options) + (("-DVV_FP64",) if fp64 else ())
        prg = rt.program("closest.cl", opts)
        a, b, ra, rb, ids = tree_segments(self.tree)
        n = len(ids)
        diag = self.voxel_diagonal
        extent = float(np.max(np.asarray(self.dims) * self.spacing))
        eps = float32_margin(self.spacing, self.dims)  # float32 rounding of the distances
        cl_ = segment_clusters(a, b, ra, rb, ids, self.origin, eps, len(self.tree.points))
        rec, sph, clus, index = (cl_[k] for k in ("records", "spheres", "clusters", "index"))

        def buf(arr):
            return cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=arr)

        segs, sph_buf, clus_buf, index_buf = buf(rec), buf(sph), buf(clus), buf(index)
        ncx, ncy, ncz = self.cell_dims
        ncells = ncx * ncy * ncz
        rp = 2.0 * diag * (1 + 1e-5)                 # the cell box's half diagonal
        pad = np.float32(2.0 * rp + 4.0 * eps)
        common = (segs, sph_buf, clus_buf, np.int32(len(clus)), np.int32(n))
        built = cl.Buffer(ctx, mf.READ_WRITE, ncells)
        cl.enqueue_fill_buffer(q, built, np.uint8(0), 0, ncells)
        st = self._closest = dict(
            program=prg, fp64=fp64, common=common, index=index_buf, pad=pad,
            built=built, want=cl.Buffer(ctx, mf.READ_WRITE, ncells),
            missing=cl.Buffer(ctx, mf.READ_WRITE, 4), cell_l=None, offsets=None,
            entries=None, n_entries=0, eps=np.float32(eps), lim=2.0 * extent + 10.0 * diag,
            build_events=[], scratch=None, events={})
        return st

    def _closest_lists(self, st):
        """(Re)build the sorted candidate lists of the cells flagged in ``st["want"]`` (the
        cells holding points of this or an earlier call; the others get empty lists)."""
        import pyopencl as cl
        import pyopencl.array as cla

        rt = self.runtime
        ctx, q = rt.context, rt.queue
        mf = cl.mem_flags
        prg, common = st["program"], st["common"]
        ncx, ncy, ncz = self.cell_dims
        ncells = ncx * ncy * ncz
        h32 = [np.float32(v) for v in self.spacing]
        cells = (np.int32(ncx), np.int32(ncy), np.int32(ncz))
        gsize = (-(-ncx // 4), -(-ncy // 4), ncz)
        want = st["want"]
        cell_l = cl.Buffer(ctx, mf.READ_WRITE, 4 * ncells)
        counts = cla.empty(q, ncells + 1, np.uint32)
        ev = [cl.enqueue_fill_buffer(q, counts.data, np.uint32(0), 0, 4 * (ncells + 1))]
        ev.append(rt.kernel(prg, "closest_dmin")(
            q, *nd_range(gsize), *common, want, self.cell_segment_buf, st["index"], *cells, *h32,
            st["pad"], cell_l, wait_for=[self._done]))
        ev.append(rt.kernel(prg, "closest_count")(
            q, *nd_range(gsize), *common, want, *cells, *h32, cell_l, counts.data))
        offsets = cla.empty(q, ncells + 1, np.uint32)
        scan = rt.exclusive_scan(counts, offsets, ncells + 1)
        ev.append((ev[-1], scan))
        total = np.empty(1, np.uint32)
        cl.enqueue_copy(q, total, offsets.data, src_offset=4 * ncells, wait_for=[scan])
        n_entries = int(total[0])
        entries = cl.Buffer(ctx, mf.READ_WRITE, 8 * max(n_entries, 1))
        ev.append(rt.kernel(prg, "closest_fill")(
            q, *nd_range(gsize), *common, want, *cells, *h32, cell_l, offsets.data, entries))
        ev.append(rt.kernel(prg, "closest_sort")(
            q, *nd_range((ncells,)), offsets.data, np.int32(ncells), entries))
        ev.append(cl.enqueue_copy(q, st["built"], want))
        st.update(cell_l=cell_l, offsets=offsets, entries=entries, n_entries=n_entries)
        st["build_events"].extend(ev)

    def _closest_scratch(self, m):
        """Device buffers of the grouping for up to ``m`` points, kept between calls."""
        import pyopencl as cl
        import pyopencl.array as cla

        st = self._closest_state()
        sc = st["scratch"]
        ncells = int(np.prod(self.cell_dims))
        if sc is not None and sc["m"] >= m:
            return sc
        rt = self.runtime
        ctx, q = rt.context, rt.queue
        m = max(m, 1024)
        cap = 16 * (-(-m // 16)) + 16 * min(ncells, m)   # the padded total is smaller
        rt.check_memory(f"closest_segment of {m:,} points", 60 * m + 28 * cap + 64 * ncells,
                        16 * cap, hint="pass the points in parts")
        mf = cl.mem_flags

        keep = []

        def rw(nbytes):
            if not rt.is_cpu or nbytes < 1 << 21:
                return cl.Buffer(ctx, mf.READ_WRITE, nbytes)
            # on a CPU device: numpy memory (transparent huge pages: these buffers are
            # read and written at random, 4 KiB pages would miss the TLB)
            host = _aligned_empty(nbytes, np.uint8, align=1 << 21)
            keep.append(host)
            return cl.Buffer(ctx, mf.READ_WRITE | mf.USE_HOST_PTR, hostbuf=host)

        nb = -(-m // 16)
        # chunks of the ranking (a row of ncells counters each): up to 64, 16 MiB of rows
        nchunks = 1 << min(4, int(np.log2(max(1, (1 << 22) // ncells))),
                           int(np.log2(max(1, m // 4096))))
        sc = st["scratch"] = dict(
            m=m, cap=cap, pts=None if rt.is_cpu else rw(24 * m), lx=rw(64 * nb),
            ly=rw(64 * nb), lz=rw(64 * nb), lc=rw(64 * nb),
            nchunks=nchunks, cnt=rw(4 * nchunks * ncells),
            slot=rw(64 * nb), sorted=rw(16 * cap), result=rw(8 * cap),
            bcell=rw(4 * (cap // 16)), far=rw(4),
            counts=cla.empty(q, ncells + 1, np.uint32),
            padded=cla.empty(q, ncells + 1, np.uint32),
            poff=cla.empty(q, ncells + 1, np.uint32), host=keep)
        return sc

    def _closest_run(self, p):
        """Enqueue the grouping and the query of the (M, 3) float64 points ``p``; returns
        ``(ids, distance, far)`` (``far``: some point lies far outside the grid)."""
        import pyopencl as cl

        st = self._closest_state()
        rt = self.runtime
        ctx, q = rt.context, rt.queue
        mf = cl.mem_flags
        m = len(p)
        sc = self._closest_scratch(m)
        ncx, ncy, ncz = self.cell_dims
        ncells = ncx * ncy * ncz
        h32 = [np.float32(v) for v in self.spacing]
        cells = (np.int32(ncx), np.int32(ncy), np.int32(ncz))
        if st["fp64"]:  # the device subtracts the origin in float64
            pin, org = p, [np.float64(v) for v in self.origin]
        else:
            pin, org = np.asarray(p - self.origin, np.float32), [np.float32(0)] * 3
        # the last m % 16 points as one block of 16 (copies of its first point after them)
        nfull, rest = divmod(m, 16)
        tail = np.empty((16, 3), pin.dtype)
        tail[:] = pin[16 * nfull] if rest else pin[-1]
        tail[:rest] = pin[16 * nfull:]
        tbuf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=tail)
        if nfull == 0:
            pbuf, copy = tbuf, None
        elif rt.is_cpu:  # the device reads the caller's array in place (zero-copy)
            if not (pin.flags.aligned and pin.flags.writeable):
                pin = pin.copy()
            pbuf = cl.Buffer(ctx, mf.READ_ONLY | mf.USE_HOST_PTR, hostbuf=pin)
            copy = None
        else:
            pbuf = sc["pts"]
            copy = cl.enqueue_copy(q, pbuf, pin, is_blocking=False)
        dt, it = (np.float64, np.int64) if st["fp64"] else (np.float32, np.int32)
        if rt.is_cpu:  # the device writes the results in place (zero-copy)
            dist, seg = _aligned_empty(m, dt), _aligned_empty(m, it)
            dbuf = cl.Buffer(ctx, mf.WRITE_ONLY | mf.USE_HOST_PTR, hostbuf=dist)
            sbuf = cl.Buffer(ctx, mf.WRITE_ONLY | mf.USE_HOST_PTR, hostbuf=seg)
        else:
            dist, seg = np.empty(m, dt), np.empty(m, it)
            dbuf = cl.Buffer(ctx, mf.WRITE_ONLY, dist.nbytes)
            sbuf = cl.Buffer(ctx, mf.WRITE_ONLY, seg.nbytes)
        ev = {"upload": [copy] if copy is not None else [],
              "fill": [cl.enqueue_fill_buffer(q, sc["far"], np.int32(0), 0, 4)]}
        k = lambda name: rt.kernel(st["program"], name)  # noqa: E731
        g16 = (-(-m // 16),)
        gc = (ncells + 1,)
        chunk = -(-m // sc["nchunks"])
        nch = -(-m // chunk)
        ev["fill"].append(cl.enqueue_fill_buffer(q, sc["cnt"], np.uint32(0), 0,
                                                 4 * nch * ncells))
        ev["bin"] = [k("closest_locate")(
            q, *nd_range(g16), pbuf, tbuf, np.int32(nfull), np.int32(m), *org, *h32, *cells,
            np.float32(st["lim"]),
            sc["lx"], sc["ly"], sc["lz"], sc["lc"], sc["far"], wait_for=[self._done])]
        ev["rank"] = [k("closest_rank")(q, (nch,), (1,), sc["lc"], np.int32(m),
                                        np.int32(chunk), np.int32(ncells), sc["cnt"],
                                        sc["slot"])]
        ev["pad"] = [k("closest_prefix")(q, *nd_range(gc), sc["cnt"], np.int32(nch),
                                         np.int32(ncells), sc["counts"].data,
                                         sc["padded"].data)]
        scan = rt.exclusive_scan(sc["padded"], sc["poff"], ncells + 1)
        ev["scan"] = [(ev["pad"][0], scan)]
        ev["scatter"] = [k("closest_place")(
            q, *nd_range((m,)), sc["lx"], sc["ly"], sc["lz"], sc["lc"],
            sc["slot"], np.int32(m), np.int32(chunk), np.int32(ncells), sc["cnt"],
            sc["poff"].data, sc["sorted"])]
        ev["blocks"] = [k("closest_blocks")(q, *nd_range(gc), sc["poff"].data, np.int32(ncells),
                                            sc["bcell"])]
        # every cell holding points needs its list: (re)build them where some lack one
        ev["fill"].append(cl.enqueue_fill_buffer(q, st["missing"], np.int32(0), 0, 4))
        ev["missing"] = [k("closest_missing")(q, *nd_range(gc), sc["counts"].data, st["built"],
                                              np.int32(ncells), st["want"], st["missing"])]
        missing = np.zeros(1, np.int32)
        cl.enqueue_copy(q, missing, st["missing"], wait_for=ev["missing"])
        if missing[0]:
            self._closest_lists(st)
        ev["query"] = [k("closest_query")(
            q, *nd_range((sc["cap"] // 16,)), sc["sorted"], sc["bcell"],
            sc["counts"].data, sc["poff"].data, np.int32(ncells), np.int32(ncx), np.int32(ncy),
            *h32, st["eps"], st["entries"], st["offsets"].data, st["cell_l"], *st["common"][:3],
            np.int32(st["common"][3]), np.int32(st["common"][4]), sc["result"])]
        ev["gather"] = [k("closest_gather")(
            q, *nd_range((m,)), sc["slot"], sc["result"], np.int32(m), dbuf, sbuf)]
        st["events"] = ev
        far = np.zeros(1, np.int32)
        cl.enqueue_copy(q, far, sc["far"], wait_for=ev["gather"])
        if rt.is_cpu:
            for buf, arr in ((dbuf, dist), (sbuf, seg)):
                mapped, _ = cl.enqueue_map_buffer(q, buf, cl.map_flags.READ, 0, (m,), arr.dtype,
                                                  is_blocking=True)
                if mapped.ctypes.data != arr.ctypes.data:  # an implementation that copies
                    arr[...] = mapped
                del mapped
        else:
            cl.enqueue_copy(q, dist, dbuf)
            cl.enqueue_copy(q, seg, sbuf, is_blocking=True)
        q.finish()
        if sc["m"] > _CLOSEST_KEEP:  # keep the buffers of up to 2^21 points (~230 MB)
            st["scratch"] = None
        if not st["fp64"]:
            dist, seg = dist.astype(np.float64), seg.astype(np.int64)
        return seg, dist, bool(far[0])


def sdf_mesh(sdf_or_volume: "SkeletonSDF | pv.ImageData", level: float = 0.0, *,
             min_radius: "float | str | None" = None) -> "pv.PolyData":
    """The zero level set of a SkeletonSDF volume as a mesh (the triangles of VTK's flying
    edges: computed on the device for a SkeletonSDF, by VTK for an image).

    Parameters
    ----------
    sdf_or_volume : SkeletonSDF or pyvista.ImageData
        A :class:`vesselvtk.SkeletonSDF` or its ``.volume`` (point data ``"sdf"``, optional
        ``"segment"``).
    level : float, default 0.0
        Iso-value of the signed distance (0: the vessel surface; > 0 an offset surface).
    min_radius : float or "voxel", optional
        Draw every edge at least this thick (a SkeletonSDF only): the mesh is the level set
        of the tree with the radii ``max(r, min_radius)``, built again on the same grid and
        device. ``"voxel"``: the grid's largest spacing. A level set sampled on a grid
        loses the vessels thinner than its voxels (a tube of radius under half a voxel can
        miss every voxel centre): the 1000-edge sample at resolution 128 (1.74 mm voxels)
        gives 207 pieces and 371 edges without a vertex exactly, one connected surface
        with ``min_radius`` from 0.8 voxel. Default: the exact level set, with a warning
        when edges thinner than a voxel got no vertex (a whole grid only).

    Returns
    -------
    pyvista.PolyData
        Triangles with normals; point data ``segment`` (int32) sampled from the voxel
        nearest to each vertex when the volume has a ``segment`` array.

    Examples
    --------
    >>> import vesselvtk as vv
    >>> tree = vv.VesselTree([[0, 0, 0], [10, 0, 0]], [2.0, 1.0], [-1, 0])
    >>> from vesselvtk.sdf import sdf_mesh
    >>> mesh = sdf_mesh(vv.SkeletonSDF(tree, resolution=32))   # doctest: +SKIP
    >>> mesh.point_data["segment"][:3]                          # doctest: +SKIP
    pyvista_ndarray([1, 1, 1], dtype=int32)
    """
    if isinstance(sdf_or_volume, SkeletonSDF):
        return _skeleton_mesh(sdf_or_volume, float(level), min_radius)
    if min_radius is not None:
        raise ValueError("min_radius needs a SkeletonSDF (an image has no tree to thicken)")
    img = sdf_or_volume
    mesh = img.contour([float(level)], scalars="sdf", method="flying_edges",
                       compute_normals=True, compute_scalars=False)
    if "segment" in img.point_data and mesh.n_points:
        mesh.point_data["segment"] = _voxel_segment(img, mesh.points)
    return mesh


def _skeleton_mesh(sdf, level, min_radius):
    """:func:`sdf_mesh` of a SkeletonSDF: the exact level set (warning where thin edges
    vanished) or that of the thickened tree."""
    if min_radius is not None:
        return _device_mesh(_thickened(sdf, min_radius), level)
    mesh = _device_mesh(sdf, level)
    _warn_vanished(sdf, mesh, level)
    return mesh


def _thickened(sdf, min_radius):
    """``sdf`` itself, or the SDF of its tree with the radii ``max(r, min_radius)`` on the
    same grid, extent and device (``min_radius="voxel"``: the largest spacing)."""
    if isinstance(min_radius, str):
        if min_radius != "voxel":
            raise ValueError(f'min_radius must be a number or "voxel", got {min_radius!r}')
        r = float(np.max(sdf.spacing))
    else:
        r = float(min_radius)
        if not math.isfinite(r) or r < 0:
            raise ValueError(f"min_radius must be a finite number >= 0, got {min_radius!r}")
    radii = np.asarray(sdf.tree.radii, np.float64)
    if radii.size == 0 or radii.min() >= r:
        return sdf
    import pyvista as pv

    grid = pv.ImageData(dimensions=tuple(int(v) for v in sdf.dims), spacing=tuple(sdf.spacing),
                        origin=tuple(sdf.origin))
    return SkeletonSDF(sdf.tree.copy(radii=np.maximum(radii, r)), reference_image=grid,
                       extent=sdf.extent, device=sdf.runtime.device)


def _warn_vanished(sdf, mesh, level):
    """Warn when edges thinner than a voxel (radius + ``level`` under the largest spacing)
    have no vertex in ``mesh``, the exact level set of a whole grid (a piece's mesh lacks
    the edges outside it anyway)."""
    if sdf.extent is not None or not mesh.n_points:   # (an empty mesh: the level's doing)
        return
    segments = tree_segments(sdf.tree)
    _, _, ra, rb, edges = segments
    h = float(np.max(sdf.spacing))
    lost = vanished_thin_edges(segments, mesh.point_data["segment"], h, level)
    if lost.size:
        warn(
            f"{lost.size} of {edges.size} edges have no surface in the mesh: their radius "
            f"(down to {min(ra.min(), rb.min()):.3g}) is under the grid's voxel size {h:.3g}, and the thin "
            f"vessels that remain may be broken into pieces; min_radius='voxel' keeps them "
            f"one voxel thick, a finer spacing keeps them exact")


def _voxel_segment(img, points):
    """The ``segment`` of the voxel nearest to each point (int32)."""
    dims = np.asarray(img.dimensions)
    idx = np.rint((np.asarray(points) - np.asarray(img.origin))
                  / np.asarray(img.spacing)).astype(np.int64)
    idx = np.clip(idx, 0, dims - 1)
    flat = idx[:, 0] + dims[0] * (idx[:, 1] + dims[1] * idx[:, 2])
    return np.asarray(img.point_data["segment"])[flat].astype(np.int32)


def _device_mesh(sdf, level):
    """:func:`sdf_mesh` of a SkeletonSDF on its device buffer: the cells holding voxels
    below ``level`` (the build's core cells near the surface, else found on the device),
    marching cubes with VTK's case table over them
    (:mod:`vesselvtk.cl.contour`: the triangles, vertices and normals of flying edges on the
    volume), only the mesh read back; ``segment`` from the nearest voxel as on the host."""
    from .cl.contour import marching_cubes, marked_cells, read_mesh, to_polydata

    rt = sdf.runtime
    dims = tuple(int(v) for v in sdf.out_dims)
    same_cells = tuple(sdf.cell_dims) == tuple(-(-d // CELL) for d in dims)
    if sdf.extent is None and same_cells and level <= 0.25 * sdf.voxel_diagonal:
        # the build's core cells (a segment within 2 |h| of the centre) hold every voxel
        # below the level: d_e(v) < level gives d_e(centre) < level + 1.5 |h|
        import pyopencl as cl

        ncx, ncy, ncz = sdf.cell_dims
        core = np.empty(ncx * ncy * ncz, np.uint8)
        cl.enqueue_copy(rt.queue, core, sdf._cells.core, wait_for=[sdf._done]).wait()
        cells = core.reshape(ncz, ncy, ncx).astype(bool)
    else:
        cells = marked_cells(rt, sdf.sdf_buf, dims, level, below=True, wait_for=[sdf._done])
    mc = marching_cubes(rt, sdf.sdf_buf, dims, cells, level, sdf.spacing)
    pos, nrm, tri = read_mesh(rt, mc)
    points = (pos.astype(np.float64) + np.asarray(sdf.out_origin)).astype(np.float32)
    return to_polydata(points, nrm, tri, segment=_voxel_segment(sdf._image(), points))
