"""Hybrid exact sphere tracing (S3) of a :class:`~vesselvtk.SkeletonSDF` into a G-buffer.

Sphere tracing (Hart, "Sphere tracing: a geometric method for the antialiased ray tracing
of implicit surfaces", The Visual Computer 12, 1996) with the hybrid rule of Lichtenberg
et al. (VCBM 2019, section 3.2): far from the surface a ray steps with the trilinear sample
of the SDF volume, near it with the exact sphere-cone distance of the segments listed in
the current grid cell, so vessels thinner than a voxel do not vanish (the seed's Fig. 4).
Every step is a proven lower bound of the true distance (see ``kernels/trace.cl``); a ray
hits when the exact distance falls below a fraction ``eps`` of the pixel footprint, and two
Newton steps on the exact distance then bring the depth error to about 1e-4 of a voxel.

The G-buffer keeps, per ray, the smallest distance passed (``dmin``) and where (``dmin_t``,
``dmin_position``) for silhouettes, and the same under the seed's inner-contour rule (only
where the distance would grow at the next step; ``contour_dmin``, ``contour_t``) for inner
contours and depth-dependent shadows (section 5), see :mod:`vesselvtk.render.shading`.

Examples
--------
>>> import vesselvtk as vv
>>> from vesselvtk.render.trace import trace
>>> tree = vv.VesselTree([[0, 0, 0], [10, 0, 0]], [2.0, 1.0], [-1, 0])
>>> sdf = vv.SkeletonSDF(tree, resolution=32)                    # doctest: +SKIP
>>> import pyvista as pv
>>> pl = pv.Plotter(off_screen=True, window_size=(64, 64))       # doctest: +SKIP
>>> pl.camera_position = [(5, 0, 40), (5, 0, 0), (0, 1, 0)]       # doctest: +SKIP
>>> g = trace(sdf, pl)                                           # doctest: +SKIP
>>> int(g.point_data["mask"].sum()) > 0                          # doctest: +SKIP
True
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..camera import Camera, as_camera, camera_coefficients
from ..cl import UNEVEN_LOCAL_SIZE, OutputPool, nd_range

if TYPE_CHECKING:  # annotations only
    import pyvista as pv

__all__ = ["Tracer", "CompositeTracer", "trace", "check_image_size"]
# camera_coefficients lives in vesselvtk.camera (the scene tracer needs it); importable here too

_FIELDS = (("depth", np.float32, 1), ("t", np.float32, 1), ("position", np.float32, 3),
           ("normal", np.float32, 3), ("segment", np.int32, 1), ("dmin", np.float32, 1),
           ("dmin_t", np.float32, 1), ("contour_dmin", np.float32, 1),
           ("contour_t", np.float32, 1), ("steps", np.int32, 1))
# the G-buffer arrays that gbuffer_finish (kernels/gbuffer.cl) writes
_GBUFFER = (("depth", np.float32, 1), ("t", np.float32, 1), ("position", np.float32, 3),
            ("mask", np.uint8, 1), ("dmin", np.float32, 1), ("dmin_t", np.float32, 1),
            ("dmin_position", np.float32, 3), ("contour_dmin", np.float32, 1),
            ("contour_t", np.float32, 1), ("contour_position", np.float32, 3),
            ("normal", np.float32, 3), ("segment", np.int32, 1), ("steps", np.int32, 1))
_BIG = 1.0e38
_KERNELS = ("cast", "grid", "tile", "pixel")
GRID_NEAR = 0.5  # kernel "grid": exact steps where the cell bound is below this many |h|
CULL_BAND = 8.0  # kernels cast/grid: per-tile culling keeps dmin exact below 8 px footprints
_BIG_F32 = 3.0e38  # VV_BIG
BIN_MAX = 256  # kernel "cast": a 4x4 tile with more segments is sphere traced instead
BIN_BYTES_LIMIT = 1 << 30  # kernel "cast": at most 1 GiB of tile bins


class FineGrid:
    """The tracer's own cell lists, built once per SDF on the device (``kernels/
    trace_grid.cl``): cells of 2^3 voxels listing every segment within ``TF = T - |h|`` of
    the cell centre (``T`` the SDF's list threshold, ``|h|`` the voxel diagonal), sorted by
    that distance, as ``int2`` (segment index, float bits of the distance)."""

    def __init__(self, sdf):
        import pyopencl as cl

        rt = sdf.runtime
        ctx, q = rt.context, rt.queue
        self.fk = fk = 2
        prg = rt.program("trace_grid.cl", list(sdf.kernel_options))
        ncx, ncy, ncz = sdf.cell_dims
        m = 4 // fk
        self.dims = (m * ncx, m * ncy, m * ncz)
        nf = int(np.prod(self.dims))
        diag = float(np.sqrt(np.sum(np.asarray(sdf.spacing) ** 2)))
        # rounding margin: the fine centre lies |h| from the coarse one (float32 |h|)
        off = 1.0
        self.threshold = float(sdf.list_threshold) - off * diag * (1 + 1e-5) - 1e-5 * diag
        hx, hy, hz = (np.float32(v) for v in sdf.spacing)
        common = [sdf.segments_buf, sdf.cell_offsets_buf, sdf.cell_lists_buf, np.int32(ncx),
                  np.int32(ncy), *(np.int32(v) for v in self.dims), hx, hy, hz,
                  np.float32(self.threshold)]
        mf = cl.mem_flags
        cnt = cl.Buffer(ctx, mf.READ_WRITE, 4 * nf)
        dmb = cl.Buffer(ctx, mf.READ_WRITE, 4 * nf)
        rt.kernel(prg, "fine_count")(q, *nd_range((nf,)), *common, cnt, dmb)
        counts = np.empty(nf, np.uint32)
        dmin = np.empty(nf, np.float32)
        cl.enqueue_copy(q, counts, cnt)
        cl.enqueue_copy(q, dmin, dmb)
        self.bound = self._bound(sdf, dmin, diag)
        self.bound_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=self.bound)
        off = np.zeros(nf + 1, np.uint32)
        np.cumsum(counts, out=off[1:])
        self.n_entries = int(off[-1])
        self.lengths = counts
        self.offsets_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=off)
        self.lists_buf = cl.Buffer(ctx, mf.READ_WRITE, 8 * max(self.n_entries, 1))
        rt.kernel(prg, "fine_fill")(q, *nd_range((nf,)), *common, self.offsets_buf, self.lists_buf)
        q.finish()

    def _bound(self, sdf, dmin, diag):
        """Lower bound of the distance at every fine cell centre: the list's minimum where
        the list is not empty (exact: the list holds every segment within ``TF``), else
        ``max(TF, D - |h|)`` with ``D`` the distance to the nearest centre of a fine cell
        whose box may hold surface (list minimum <= the box half diagonal ``|h|``): every
        surface point lies in such a box, within ``|h|`` of its centre."""
        from scipy import ndimage

        nfx, nfy, nfz = self.dims
        tf = self.threshold
        hd = 0.5 * self.fk * diag  # the fine box's half diagonal
        m = dmin.astype(np.float64).reshape(nfz, nfy, nfx)
        listed = m <= tf
        core = m <= hd * (1 + 1e-5) + 1e-4 * diag
        far = np.full(m.shape, tf)
        if core.any() and not getattr(sdf, "_outside", True):
            d = ndimage.distance_transform_edt(~core, sampling=float(self.fk) * np.asarray(
                sdf.spacing, np.float64)[::-1])
            far = np.maximum(far, (d - hd) * (1 - 1e-5) - 1e-4 * diag)
        return np.where(listed, m, far).astype(np.float32).ravel()


_GRIDS: dict = {}
_EXTRA_OPTIONS: list = []  # build options for experiments (benchmarks)


def fine_grid(sdf) -> FineGrid:
    """The (cached) :class:`FineGrid` of ``sdf``."""
    key = id(sdf)
    g = _GRIDS.get(key)
    if g is None or g[0] is not sdf:
        if len(_GRIDS) > 8:
            _GRIDS.clear()
        g = _GRIDS[key] = (sdf, FineGrid(sdf))
    return g[1]


MAX_IMAGE_SIDE = 32768  # pixels per image axis that the tracers and frame passes accept
BYTES_PER_PIXEL = 200  # device + host bytes of one traced pixel (buffers, G-buffer, copies)


def check_image_size(size, runtime, what: str = "an image",
                     bytes_per_pixel: int = BYTES_PER_PIXEL) -> tuple:
    """``size`` as ``(w, h)`` ints, after checking it before anything is allocated: both
    sides in 1..:data:`MAX_IMAGE_SIDE` (``ValueError``) and ``bytes_per_pixel * w * h`` within
    the host's and the device's memory (:class:`~vesselvtk.cl.DeviceMemoryError`, a
    ``MemoryError`` naming the size and the memory it needs).

    Examples
    --------
    >>> from vesselvtk.cl import get_runtime
    >>> from vesselvtk.render.trace import check_image_size
    >>> check_image_size((640, 480), get_runtime())
    (640, 480)
    >>> check_image_size((0, 480), get_runtime())
    Traceback (most recent call last):
    ...
    ValueError: an image of 0 x 480 pixels: each side must be between 1 and 32768
    """
    try:
        w, h = (int(size[0]), int(size[1]))
    except (TypeError, ValueError, IndexError) as err:
        raise ValueError(f"size must be (width, height), got {size!r}") from err
    if not (1 <= w <= MAX_IMAGE_SIDE and 1 <= h <= MAX_IMAGE_SIDE):
        raise ValueError(f"{what} of {w} x {h} pixels: each side must be between 1 and "
                         f"{MAX_IMAGE_SIDE}")
    runtime.check_memory(f"{what} of {w} x {h} pixels", bytes_per_pixel * w * h,
                         16 * w * h, hint="use a smaller size")
    return w, h


def cull_coefficients(cam: Camera, origin, coefficients=None) -> np.ndarray:
    """The 20 floats of ``tile_cull`` (``kernels/trace_grid.cl``), local coordinates: the
    view-depth row (0 on the near plane), the largest ray length per unit of view depth
    (image corners), the pixel footprint ``FP0 + FP1 t`` and rows 0, 1, 3 of the local
    view-projection matrix. ``coefficients``: the frame's :func:`camera_coefficients`, if
    already computed."""
    c = np.asarray(camera_coefficients(cam, origin) if coefficients is None else coefficients,
                   np.float64)
    vp = cam.view_projection @ np.array([[1, 0, 0, origin[0]], [0, 1, 0, origin[1]],
                                         [0, 0, 1, origin[2]], [0, 0, 0, 1.0]])
    v = np.asarray(cam.focal_point, float) - np.asarray(cam.position, float)
    v /= np.linalg.norm(v)
    out = np.zeros(20)
    out[0:3], out[3] = v, -float(v @ c[0:3])
    kedge = 1.0
    for x in (-1.0, 1.0):
        for y in (-1.0, 1.0):
            d = c[9:12] + x * c[12:15] + y * c[15:18]
            kedge = max(kedge, float(np.linalg.norm(d) / max(d @ v, 1e-12)))
    out[4], out[5], out[6] = kedge * (1 + 1e-4), c[26], c[27]
    out[8:12], out[12:16], out[16:20] = vp[0], vp[1], vp[3]
    return out.astype(np.float32)


class Tracer:
    """Device-resident tracer (exact ray casting, or hybrid sphere tracing): output buffers
    allocated once, re-used per
    frame; a frame uploads only the camera (128 bytes).

    Parameters
    ----------
    sdf : SkeletonSDF
        The distance field; its device buffers are read directly.
    size : (w, h), default (512, 512)
    hybrid : bool, default True
        ``False``: trilinear-only tracing (the volume sample is the step and the hit test),
        which misses vessels thinner than a voxel (seed Fig. 4).
    eps : float, default 0.2
        Hit threshold of the sphere-tracing kernels (and of ``cast`` on tiles that overflow)
        as a fraction of the pixel footprint at the ray's ``t``.
    max_steps : int, default 256
    hybrid_threshold : float, optional
        Kernels ``tile`` / ``pixel``: the trilinear sample value below which the exact list
        distances are used; default 1.5 voxel diagonals (where the cell lists are proven
        exact, ``list_threshold - 2 |h|``). Kernel ``grid``: the fine cell's lower bound
        (``FB - |p - c'|``, see :class:`FineGrid`) below which they are used; default
        ``GRID_NEAR`` = 0.5 voxel diagonals (measured fastest; any value is correct, every
        step being a proven lower bound).
    kernel : {"cast", "grid", "tile", "pixel"}, default "cast"
        ``"cast"``: per frame, the segments are binned onto the 4x4 pixel tiles (their
        bounding spheres, inflated by ``cull_band`` pixels, projected: ``tile_count``, the
        runtime's :meth:`~vesselvtk.cl.Runtime.exclusive_scan`, ``tile_fill`` in
        ``kernels/trace_grid.cl``); each tile then
        intersects its 16 rays exactly with the round cones of its bin (``SC_RAY`` in ``kernels/sphere_cone.h``: the first hit is
        the least first intersection, no stepping, no hit tolerance) and takes ``dmin`` /
        ``contour_dmin`` from each segment's closest approach (the ray point nearest its
        axis; on hit rays only where that segment is nearer than the hit segment, so a
        local minimum of the union distance before the hit, the inner-contour rule). A tile
        whose bin holds more than ``bin_max`` segments is sphere traced as ``"grid"``.
        The other kernels sphere trace (the hybrid rule of the seed, section 3.2):
        ``"pixel"``: one pixel per work-item (the simple version); ``"tile"``: a 4x4 pixel
        tile per work-item as the 16 lanes of ``float16`` vectors, exact steps on the SDF's
        4^3-voxel cell lists; ``"grid"``: the same tiles, exact steps on the tracer's own
        2^3-voxel lists sorted by distance (:class:`FineGrid`), each stopped early;
        Measured without gain and removed: over-relaxed steps, exact far bounds at empty
        cells, a queue of straggler rays for a second pass, 1-voxel cells (the exact list
        evaluations near grazing rays dominate sphere tracing; see ``kernel="cast"``).
    cull_band : float or None, default ``CULL_BAND`` (8 pixels)
        Kernels ``cast`` / ``grid``: per-frame tile culling (``tile_cull`` in
        ``kernels/trace_grid.cl``). The bounding sphere of every segment, inflated by this
        many pixel footprints, is projected onto the 4x4 tiles; a tile's rays start at the
        nearest view depth of the spheres over it, and a tile under none is not marched
        (background). Hits are unchanged; ``dmin`` / ``contour_dmin`` stay exact where they
        are below the band (enough for silhouettes and the depth shadows' default
        ``shadow_a`` = 8 px). ``None``: no culling (not with ``cast``).
    bin_max : int, default ``BIN_MAX`` (256)
        Kernel ``cast``: a tile whose bin holds more segments is sphere traced instead. The
        bins themselves are exact (counted, scanned, filled each frame; 4 bytes an entry).
    debug_stats : bool, default False
        Profiling build: per 4x4 tile, lanes 0-3 of ``contour_t`` receive the tile's
        iterations, iterations with exact steps, list passes and segment evaluations.

    Attributes
    ----------
    buffers : dict of str to pyopencl.Buffer
        The G-buffer on the device (``depth`` ``t`` ``position`` (local coordinates)
        ``normal`` ``segment`` ``dmin`` ``dmin_t`` ``contour_dmin`` ``contour_t`` ``steps``),
        pixel ``(i, j)`` at ``i + w j``, row 0 at the bottom.
    last_event : pyopencl.Event
        The last frame's kernel (``vesselvtk.cl.profile_ms(tracer.last_event)``).

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.render.trace import Tracer
    >>> sdf = vv.SkeletonSDF(vv.samples.liver_tree(n_edges=100))     # doctest: +SKIP
    >>> tr = Tracer(sdf, (256, 256))                                 # doctest: +SKIP
    >>> ev = tr.run(camera)                                          # doctest: +SKIP
    >>> g = tr.gbuffer()                                             # doctest: +SKIP
    """

    def __init__(self, sdf, size=(512, 512), *, hybrid=True, eps=0.2, max_steps=256,
                 hybrid_threshold=None, kernel="cast", cull_band=CULL_BAND,
                 bin_max=BIN_MAX, debug_stats=False):
        import pyopencl as cl

        if getattr(sdf, "extent", None) is not None:
            raise ValueError(f"this SkeletonSDF holds only the voxels of extent {sdf.extent}; "
                             "trace one built without extent=")
        self.sdf = sdf
        self.size = check_image_size(size, sdf.runtime, "a traced image")
        if kernel not in _KERNELS:
            raise ValueError(f"kernel must be one of {_KERNELS}, got {kernel!r}")
        if not eps > 0:
            raise ValueError(f"eps must be positive, got {eps}")
        self.hybrid = bool(hybrid)
        self.eps = float(eps)
        self.max_steps = int(max_steps)
        diag = float(np.sqrt(np.sum(np.asarray(sdf.spacing) ** 2)))
        grids = ("cast", "grid")
        if kernel in grids and not self.hybrid:
            kernel = "tile"  # trilinear-only tracing: the volume's kernel
        default = (GRID_NEAR if kernel in grids else 1.5) * diag
        self.hybrid_threshold = default if hybrid_threshold is None else float(hybrid_threshold)
        self.kernel_name = kernel
        sdf.finish()
        rt = self.runtime = sdf.runtime
        self.grid = fine_grid(sdf)
        opts = list(sdf.kernel_options) + (["-DVV_GRID"] if kernel in grids else [])
        self.cull_band = None if cull_band is None or kernel not in grids else float(cull_band)
        if kernel == "cast" and self.cull_band is None:
            raise ValueError("kernel 'cast' needs cull_band (its bins come from the culling)")
        self.bin_max = int(bin_max) if kernel == "cast" else 0
        if self.cull_band is not None:
            opts += ["-DVV_CULL"]
        if kernel == "cast":
            if self.bin_max < 0:
                raise ValueError(f"bin_max must be >= 0, got {bin_max}")
            opts += ["-DVV_CAST", f"-DVV_BIN_MAX={self.bin_max}"]
        opts += (["-DVV_TRACE_STATS"] if debug_stats else []) + list(_EXTRA_OPTIONS)
        self.program = rt.program("trace.cl", opts)
        self._kernel = rt.kernel(self.program, "trace_pixel" if kernel == "pixel" else "trace_tile")
        w, h = self.size
        n = w * h
        mf = cl.mem_flags
        if self.cull_band is not None:
            ntiles = (-(-w // 4)) * (-(-h // 4))
            prg = rt.program("trace_grid.cl", list(sdf.kernel_options))
            self._ntiles = ntiles
            if kernel != "cast":
                self._cull = rt.kernel(prg, "tile_cull")
                self._tile_t = cl.Buffer(rt.context, mf.READ_WRITE, 4 * ntiles)
            else:
                import pyopencl.array as cla

                self._kcount = rt.kernel(prg, "tile_count")
                self._kfill = rt.kernel(prg, "tile_fill")
                # one count more than tiles, left 0: the exclusive scan's last offset is the
                # number of entries
                self._bin_count = cla.empty(rt.queue, ntiles + 1, np.uint32)
                self._bin_offsets = cla.empty(rt.queue, ntiles + 1, np.uint32)
                self._bins = None
                self._bins_len = 0
                self._total = np.zeros(1, np.uint32)
            self._cull_host = np.zeros(20, np.float32)
            self._cull_buf = cl.Buffer(rt.context, mf.READ_ONLY, 20 * 4)
        self._events = ()
        self.buffers = {name: cl.Buffer(rt.context, mf.READ_WRITE | mf.ALLOC_HOST_PTR,
                                        np.dtype(dt).itemsize * k * n)
                        for name, dt, k in _FIELDS}
        self._cam_host = np.zeros(32, np.float32)
        self._cam_buf = cl.Buffer(rt.context, mf.READ_ONLY, 32 * 4)
        self.camera_buffer = self._cam_buf  # the frame's camera_coefficients (shading reads it)
        self.camera = None
        self.last_event = None
        self._kfinish = None

    def run(self, camera, wait_for=None):
        """Enqueue one frame for ``camera`` (anything :func:`as_camera` takes); returns the
        kernel's event without waiting, so later passes can chain on the device."""
        import pyopencl as cl

        sdf = self.sdf
        cam = as_camera(camera, self.size)
        self.camera = cam
        self._cam_host[:] = camera_coefficients(cam, sdf.origin)
        up = cl.enqueue_copy(self.runtime.queue, self._cam_buf, self._cam_host,
                             is_blocking=False, wait_for=wait_for)
        w, h = self.size
        nx, ny, nz = sdf.dims
        ncx, ncy, ncz = sdf.cell_dims
        b = self.buffers
        args = [sdf.sdf_buf, sdf.segment_buf, sdf.segments_buf, sdf.cell_offsets_buf,
                sdf.cell_lists_buf, self.grid.offsets_buf, self.grid.lists_buf,
                *(np.int32(v) for v in self.grid.dims), np.float32(self.grid.threshold),
                self.grid.bound_buf,
                *(np.int32(v) for v in (nx, ny, nz, ncx, ncy, ncz)),
                *(np.float32(v) for v in sdf.spacing), np.float32(sdf.list_threshold),
                np.float32(self.hybrid_threshold), np.float32(self.eps),
                np.int32(self.max_steps), np.int32(self.hybrid), np.int32(w), np.int32(h),
                self._cam_buf, *(b[name] for name, _, _ in _FIELDS)]
        if self.kernel_name != "pixel":
            gsize = (-(-w // 4), -(-h // 4))
        else:
            gsize = (w, h)
        q = self.runtime.queue
        if self.cull_band is not None:
            self._cull_host[:] = cull_coefficients(cam, sdf.origin, self._cam_host)
            cu = cl.enqueue_copy(q, self._cull_buf, self._cull_host, is_blocking=False)
            nseg = sdf.n_segments
            gseg = (nseg,)
            cargs = [sdf.segments_buf, np.int32(nseg), self._cull_buf, np.int32(w),
                     np.int32(h), np.float32(self.cull_band)]
            if self.kernel_name == "cast":
                ev = self._bin(q, gseg, cargs, cu)
                targs = [self._bin_offsets.data, self._bins]
            else:
                fill = cl.enqueue_fill_buffer(q, self._tile_t, np.float32(_BIG_F32), 0,
                                              self._tile_t.size)
                ev = [self._cull(q, *nd_range(gseg), *cargs, self._tile_t, wait_for=[cu, fill])]
                targs = [self._tile_t]
            self.last_event = self._kernel(q, *nd_range(gsize, UNEVEN_LOCAL_SIZE), *args, *targs,
                                           wait_for=[up, ev[-1]])
            self._events = (*ev, self.last_event)
            return self.last_event
        self.last_event = self._kernel(q, *nd_range(gsize, UNEVEN_LOCAL_SIZE), *args, wait_for=[up])
        self._events = (self.last_event,)
        return self.last_event

    def _bin(self, q, gseg, cargs, after):
        """Kernel "cast": count, scan and fill the tiles' bins (exact; the bin buffer grows
        to the frame's number of entries, read back after the scan)."""
        import pyopencl as cl

        cnt, off = self._bin_count, self._bin_offsets
        z = cl.enqueue_fill_buffer(q, cnt.data, np.uint32(0), 0, cnt.nbytes)
        e1 = self._kcount(q, *nd_range(gseg), *cargs, cnt.data, wait_for=[after, z])
        e2 = self.sdf.runtime.exclusive_scan(cnt, off, self._ntiles + 1)
        cl.enqueue_copy(q, self._total, off.data, src_offset=4 * self._ntiles,
                        wait_for=[e2])  # blocking: the size of the bins
        total = int(self._total[0])
        if total * 4 > BIN_BYTES_LIMIT:
            raise MemoryError(f"kernel 'cast': {total} tile bin entries ({total * 4 / 2**20:.0f}"
                              f" MiB) exceed {BIN_BYTES_LIMIT / 2**20:.0f} MiB; use a smaller "
                              f"cull_band or kernel='grid'")
        if self._bins is None or total > self._bins_len:
            self._bins_len = max(int(total * 1.25), 1024)
            self._bins = cl.Buffer(self.runtime.context, cl.mem_flags.READ_WRITE,
                                   4 * self._bins_len)
        e3 = self._kfill(q, *nd_range(gseg), *cargs, off.data, cnt.data, self._bins, wait_for=[e2])
        return [e1, e2, e3]

    def read(self, names=None) -> dict:
        """The G-buffer arrays as numpy arrays (``(h*w,)`` or ``(h*w, 3)``), after the last
        frame; ``position`` in world coordinates, NaN on background."""
        from vesselvtk.cl import read_buffers

        w, h = self.size
        out = read_buffers(self.runtime.queue, self.buffers, _FIELDS, w * h, names,
                           [self.last_event])
        if "segment" in out or "position" in out:
            seg = out["segment"] if "segment" in out else None
        if "position" in out:
            pos = out["position"].astype(np.float64) + self.sdf.origin
            if seg is not None:
                pos[seg < 0] = np.nan
            out["position"] = pos
        return out

    def gbuffer(self):
        """The last frame as a ``pyvista.ImageData`` (w x h x 1, spacing 1), see :func:`trace`.

        The arrays are assembled on the device (``gbuffer_finish`` in ``kernels/gbuffer.cl``:
        background values, the closest-approach points on each pixel's ray, positions in
        float64 world coordinates where the device has float64) into buffers that no earlier
        G-buffer still in use holds, handed out mapped (:class:`~vesselvtk.cl.OutputPool`:
        no copy and no fresh memory on a CPU device).
        """
        import pyvista as pv

        w, h = self.size
        n = w * h
        rt, q = self.runtime, self.runtime.queue
        if self._kfinish is None:
            fp64 = "cl_khr_fp64" in rt.device.extensions
            self._fp64 = fp64
            self._kfinish = rt.kernel(rt.program("gbuffer.cl", ["-DVV_FP64"] if fp64 else []),
                                      "gbuffer_finish")
            pos_t = np.float64 if fp64 else np.float32
            self._outputs = OutputPool(rt, [(name, pos_t if name.endswith("position") else dt,
                                             (n, k) if k > 1 else (n,))
                                            for name, dt, k in _GBUFFER])
        out = self._outputs.acquire()
        b = self.buffers
        org = np.asarray(self.sdf.origin, np.float64)
        scal = np.float64 if self._fp64 else np.float32
        ev = self._kfinish(q, *nd_range((w, h)), np.int32(w), np.int32(h), self._cam_buf,
                           np.float32(1e37), *(scal(v) for v in (org if self._fp64 else (0, 0, 0))),
                           b["segment"], b["depth"], b["t"], b["position"],
                           b["dmin"], b["dmin_t"], b["contour_dmin"], b["contour_t"],
                           b["normal"], b["steps"],
                           *(out[name] for name, _, _ in _GBUFFER), wait_for=[self.last_event])
        self._events = (*self._events, ev)
        host = self._outputs.hand_out(out, wait_for=[ev])
        if not self._fp64:
            for name in ("position", "dmin_position", "contour_position"):
                host[name] = host[name] + org          # float64 world (NaN stays NaN)
        img = pv.ImageData(dimensions=(w, h, 1))
        for name in ("depth", "t", "position", "normal", "segment", "mask", "dmin", "dmin_t",
                     "dmin_position", "contour_dmin", "contour_t", "contour_position", "steps"):
            img.point_data[name] = host[name]
        img.set_active_scalars("depth")
        img.field_data["camera"] = self._cam_host.copy()
        return img

    @property
    def events(self) -> tuple:
        """The OpenCL events of the last frame (culling, binning, the trace)."""
        return tuple(self._events)

    @property
    def kernel_ms(self):
        """Kernel time of the last frame in ms (event profiling)."""
        from ..cl import profile_ms
        return profile_ms(*self._events)

    @property
    def bin_entries(self) -> int:
        """Entries of the last frame's tile bins (kernel ``"cast"``; 0 for the others)."""
        total = getattr(self, "_total", None)
        return int(total[0]) if total is not None else 0


class CompositeTracer:
    """S3 of a :class:`~vesselvtk.Scene` at the vessel tracer's speed: the vessels by
    :class:`Tracer` (exact, thin vessels kept, 16-lane tiles), the organ (carved) and the
    parts by :class:`vesselvtk.scene.SceneTracer` with ``solids_only`` (trilinear volumes
    only), and per pixel the nearer hit (``combine_nearer`` in ``kernels/gbuffer.cl``): the
    first hit of ``F = min(vessels, max(organ, -carve), parts)`` is the nearer of its
    parts' first hits. The result lies in the vessel tracer's buffers, with the labels of
    :meth:`vesselvtk.Scene.trace` (edge ids, -2 organ, -3 cut face, -4 - k part k, -1
    background): the interface of :class:`Tracer` that
    :class:`~vesselvtk.render.frame.FramePipeline` reads.

    Parameters
    ----------
    scene : vesselvtk.Scene
    size : (w, h)
    eps, max_steps
        Of the solids' march (:class:`~vesselvtk.scene.SceneTracer`).
    **tracer_kw
        Options of the vessels' :class:`Tracer`.

    Examples
    --------
    >>> import pyvista as pv
    >>> import vesselvtk as vv
    >>> from vesselvtk.render.trace import CompositeTracer
    >>> tree = vv.VesselTree([[-8, 0, 0], [8, 0, 0]], [1.5, 1.0], [-1, 0])
    >>> scene = vv.Scene(tree, organ=pv.Icosphere(radius=6.0, nsub=3),
    ...                  carve=vv.carve.box((0, 10, -10, 10, -10, 10)), resolution=48)
    >>> cam = vv.camera.Camera(position=(30, -20, 10), focal_point=(0, 0, 0),
    ...                        view_up=(0, 0, 1), clipping_range=(1, 100), size=(48, 32))
    >>> tr = CompositeTracer(scene, (48, 32)); ev = tr.run(cam)
    >>> sorted(set(tr.read(["segment"])["segment"].tolist()))
    [-3, -2, -1, 1]
    """

    FIELDS = _FIELDS

    def __init__(self, scene, size=(512, 512), *, eps=None, max_steps=1024, **tracer_kw):
        from vesselvtk.scene import SceneTracer

        self.scene, self.sdf = scene, scene.sdf
        self.vessels = Tracer(scene.sdf, size, **tracer_kw)
        self.size = self.vessels.size
        self.runtime = self.vessels.runtime
        solid = scene.organ is not None or bool(scene.parts)
        self.solids = (SceneTracer(scene, self.size, eps=eps, max_steps=max_steps,
                                   solids_only=True) if solid else None)
        self.buffers = self.vessels.buffers
        self.camera_buffer = self.vessels.camera_buffer
        rt = self.runtime
        # the options of Tracer.gbuffer's build of gbuffer.cl: one program for both
        fp64 = "cl_khr_fp64" in rt.device.extensions
        self._combine = rt.kernel(rt.program("gbuffer.cl", ["-DVV_FP64"] if fp64 else []),
                                  "combine_nearer")
        self.camera = None
        self.last_event = None
        self._events: tuple = ()

    def run(self, camera, wait_for=None):
        """Enqueue one frame for ``camera``: both traces and their combination; returns the
        last event without waiting."""
        ev = self.vessels.run(camera, wait_for=wait_for)
        self.camera = self.vessels.camera
        evs = list(self.vessels.events)
        if self.solids is not None:
            es = self.solids.run(self.camera, wait_for=wait_for)
            w, h = self.size
            b, s = self.buffers, self.solids.buffers
            names = ("depth", "t", "position", "normal", "segment", "dmin", "dmin_t",
                     "contour_dmin", "contour_t")
            ev = self._combine(self.runtime.queue, *nd_range((w * h,)), np.int32(w * h),
                               *(b[k] for k in names), *(s[k] for k in names),
                               wait_for=[ev, es])
            evs += [es, ev]
        self.last_event = ev
        self._events = tuple(evs)
        return ev

    @property
    def events(self) -> tuple:
        """The OpenCL events of the last frame."""
        return self._events

    @property
    def kernel_ms(self):
        """Kernel time of the last frame in ms (event profiling)."""
        from ..cl import profile_ms
        return profile_ms(*self._events)

    def read(self, names=None) -> dict:
        """The last frame's buffers as numpy arrays; ``position`` in world coordinates
        (float64), NaN on background (:meth:`vesselvtk.scene.SceneTracer.read`: the same
        buffers and labels)."""
        from vesselvtk.scene import SceneTracer

        return SceneTracer.read(self, names)  # type: ignore[arg-type]


_TRACERS: dict = {}


def trace(sdf, camera, size: tuple[int, int] = (512, 512), *, hybrid: bool = True,
          eps: float = 0.2, max_steps: int = 256, hybrid_threshold: float | None = None,
          kernel: str = "cast") -> "pv.ImageData":
    """Trace a :class:`~vesselvtk.SkeletonSDF` through ``camera`` into a G-buffer.

    By default (kernel ``"cast"``) every ray is intersected exactly with the segments binned
    onto its 4x4 pixel tile, falling back to hybrid exact sphere tracing (Hart 1996;
    Lichtenberg et al., VCBM 2019, section 3.2: bounded steps far from the surface, exact
    sphere-cone distances of the cell's segment list near it) on tiles with too many
    segments; the other kernels sphere trace everywhere. Rays start where they enter the
    volume box.

    Parameters
    ----------
    sdf : SkeletonSDF
    camera : pyvista.Camera, pyvista.Plotter, vtkCamera or vesselvtk.camera.Camera
        VTK's matrices are used as they are (clipping range included), so ``depth`` is
        VTK's z-buffer value for the same camera.
    size : (w, h), default (512, 512)
    hybrid : bool, default True
        ``False`` traces the trilinear volume only (misses sub-voxel vessels, seed Fig. 4).
    eps : float, default 0.2
        Hit threshold as a fraction of the pixel footprint at the ray's distance.
    max_steps : int, default 256
    hybrid_threshold : float, optional
        See :class:`Tracer`.
    kernel : {"cast", "grid", "tile", "pixel"}, default "cast"
        See :class:`Tracer`.

    Returns
    -------
    pyvista.ImageData
        ``w x h x 1``, spacing 1, row 0 at the bottom. Point data: ``depth`` (z-buffer,
        1 on background), ``t`` (world distance from the ray origin on the near plane, inf
        on background), ``position`` (world, NaN on background), ``normal`` (unit gradient
        of the exact distance, analytic), ``segment`` (int32 edge id, -1 on background),
        ``mask`` (uint8), ``dmin`` / ``dmin_t`` / ``dmin_position`` (smallest distance
        passed along the ray, for silhouettes), ``contour_dmin`` / ``contour_t`` /
        ``contour_position`` (the same under the seed's inner-contour rule, section 5) and
        ``steps``.

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.camera import Camera
    >>> from vesselvtk.render.trace import trace
    >>> tree = vv.VesselTree([[-5, 0, 0], [5, 0, 0]], [1.0, 1.0], [-1, 0])
    >>> sdf = vv.SkeletonSDF(tree, resolution=32)
    >>> cam = Camera(position=(0, 0, 30), focal_point=(0, 0, 0), clipping_range=(1, 100))
    >>> g = trace(sdf, cam, size=(32, 32))
    >>> g.dimensions, int(g.point_data["segment"].max())
    ((32, 32, 1), 1)
    """
    key = (id(sdf), tuple(size), bool(hybrid), float(eps), int(max_steps), hybrid_threshold,
           kernel)
    tr = _TRACERS.get(key)
    if tr is None or tr.sdf is not sdf:
        if len(_TRACERS) > 8:
            _TRACERS.clear()
        tr = _TRACERS[key] = Tracer(sdf, size, hybrid=hybrid, eps=eps, max_steps=max_steps,
                                    hybrid_threshold=hybrid_threshold, kernel=kernel)
    tr.run(camera)
    return tr.gbuffer()
