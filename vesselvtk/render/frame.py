"""The frame pipeline (S3-S5 and shading) with frame coherence, and analytic G-buffers.

:class:`FramePipeline` runs, for a camera, the seed paper's screen-space passes (Lichtenberg,
Krayer, Hansen, Mueller, Lawonn, VCBM 2019, sections 3.2-3.7): sphere tracing (S3), background
reconstruction and guiding field (S4), the screen-space periodic parameterization with
reprojection (S5, :mod:`vesselvtk.render.ssp`), then shading with a stipple / hatch / grid
pattern (:mod:`vesselvtk.render.patterns`, after Son et al. 2011). It takes a
:class:`~vesselvtk.SkeletonSDF` or a composite :class:`~vesselvtk.Scene` (vessels, an organ
carved open, solid parts; seed section 5, Fig. 11), whose S3 is
:class:`vesselvtk.render.trace.CompositeTracer` (the vessels by the vessel tracer, the solids
by :class:`vesselvtk.scene.SceneTracer`, the nearer hit per pixel).

:func:`synthetic_gbuffer` makes analytic G-buffers (cylinder, two crossing cylinders, torus)
for tests, benchmarks and the gallery, independent of the tracer and of the guiding pass (the
guide of a tube is its projected axis).
"""

from __future__ import annotations

from ..camera import as_camera
from ..cl import nd_range
from .trace import check_image_size

import numpy as np

__all__ = ["FramePipeline", "DeviceShade"]


class DeviceShade:
    """Blinn-Phong headlight shading, silhouettes and (optionally) a pattern of a tracer's
    G-buffer on the device (``shade`` in ``kernels/frame.cl``; the numpy references are
    :func:`vesselvtk.render.shading.shade` and :func:`vesselvtk.render.patterns.pattern_ink`).

    ``run`` enqueues the shading of a tracer's last frame into :attr:`rgba_buffer` (uchar4,
    row 0 at the bottom).

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.camera import orbit_camera
    >>> from vesselvtk.render.frame import DeviceShade
    >>> from vesselvtk.render.trace import Tracer
    >>> sdf = vv.SkeletonSDF(vv.samples.liver_tree(n_edges=50), resolution=48)
    >>> tr = Tracer(sdf, (64, 48)); cam = orbit_camera(sdf, (64, 48)); ev = tr.run(cam)
    >>> sh = DeviceShade(sdf.runtime, (64, 48)); ev = sh.run(tr)
    >>> sh.rgba().shape
    (48, 64, 4)
    """

    PHONG = (0.25, 0.7, 0.35, 32.0)  # ambient, diffuse, specular, shininess (shading.shade)
    #: default colours of a Scene's organ, cut face and parts (as :meth:`vesselvtk.Scene.render`)
    ORGAN_COLOR = (0.92, 0.76, 0.62)
    CUT_COLOR = (0.72, 0.42, 0.36)
    PART_COLORS = ((0.55, 0.1, 0.1),)

    def __init__(self, runtime, size, colors=None, *, label_colors=None, outline=0.15):
        import pyopencl as cl

        self.rt = runtime
        self.size = (int(size[0]), int(size[1]))
        self._k = runtime.new_kernel(runtime.program("frame.cl"), "shade")
        ctx, mf = runtime.context, cl.mem_flags
        w, h = self.size
        self.rgba_buffer = cl.Buffer(ctx, mf.READ_WRITE, 4 * w * h)
        self._dummy = cl.Buffer(ctx, mf.READ_ONLY, 16)
        outline = float(outline)
        if not (np.isfinite(outline) and 0.0 <= outline <= 1.0):
            raise ValueError(f"outline must be a brightness in [0, 1], got {outline!r}")
        self.outline = outline
        self.set_colors(colors)
        self.set_label_colors(label_colors)

    def set_colors(self, colors=None):
        """RGB per edge id in [0, 1] (uploaded once; ``None``: the default light red)."""
        import pyopencl as cl

        if colors is None:
            col = np.zeros((1, 3), np.float32)
            self._ncol = 0
        else:
            col = np.ascontiguousarray(np.clip(np.asarray(colors, float), 0, 1), np.float32)
            self._ncol = len(col)
        self._col = cl.Buffer(self.rt.context, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR,
                              hostbuf=col.reshape(-1))

    def set_label_colors(self, label_colors=None):
        """RGB in [0, 1] of a Scene's labels -2, -3, -4, ... (organ, cut face, part 0, ...),
        row ``k`` for label ``-2 - k`` (uploaded once; ``None``: :attr:`ORGAN_COLOR`,
        :attr:`CUT_COLOR`, :attr:`PART_COLORS` [0]).

        Examples
        --------
        >>> sh.set_label_colors([(1, 1, 1), (0.5, 0, 0)])                    # doctest: +SKIP
        """
        import pyopencl as cl

        if label_colors is None:
            label_colors = (self.ORGAN_COLOR, self.CUT_COLOR, *self.PART_COLORS)
        col = np.asarray(label_colors, float)
        if col.ndim != 2 or col.shape[1] != 3 or len(col) == 0 or not np.isfinite(col).all():
            raise ValueError(f"label_colors must be RGB rows in [0, 1], got shape {col.shape}")
        col = np.ascontiguousarray(np.clip(col, 0, 1), np.float32)
        self._nlcol = len(col)
        self._lcol = cl.Buffer(self.rt.context,
                               cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR,
                               hostbuf=col.reshape(-1))

    def run(self, tracer, *, silhouette=1.5, contours=None, depth_shadows=False,
            shadow_m=0.1, shadow_a=8.0, shadow_strength=0.55, style=-1, where=None, uv=None,
            guide=None, pattern=(1.0, 0.5, 3.0), wait_for=None):
        """Enqueue the shading of the :class:`~vesselvtk.render.trace.Tracer`'s last frame
        (its device buffers and camera coefficients): ``silhouette``, ``contours`` (width in
        px, ``True`` for the silhouette's or 1.5) and the depth shadows as in
        :func:`vesselvtk.render.shading.shade`; ``style`` 0 grid, 1 stipple, 2 hatch with
        the ``where`` (uchar per edge), ``uv`` and ``guide`` buffers and ``pattern`` =
        (line width, cross-hatching below, minimum cell); -1 none. Labels <= -2 (a
        :class:`~vesselvtk.Scene`'s organ, cut face, parts) are shaded in their
        :meth:`set_label_colors` with outlines (see ``shade`` in ``kernels/frame.cl``)."""
        import pyopencl as cl

        g = tracer.buffers
        w, h = self.size
        ph = np.zeros(1, cl.cltypes.float4)
        ph[0]["x"], ph[0]["y"], ph[0]["z"], ph[0]["w"] = self.PHONG
        pat = np.zeros(1, cl.cltypes.float4)
        pat[0]["x"], pat[0]["y"], pat[0]["z"] = pattern
        cs = np.zeros(1, cl.cltypes.float4)
        if contours is True:
            contours = silhouette or 1.5
        cs[0]["x"] = float(contours or 0.0)
        cs[0]["y"], cs[0]["z"] = shadow_m, shadow_a if depth_shadows else 0.0
        cs[0]["w"] = shadow_strength
        d = self._dummy
        return self._k(self.rt.queue, *nd_range((w, h)), g["segment"], g["normal"], g["dmin"],
                       g["dmin_t"], tracer.camera_buffer, self._col, np.int32(self._ncol),
                       where if where is not None else d, uv if uv is not None else d,
                       guide if guide is not None else d, np.int32(w), np.int32(h), ph[0],
                       np.float32(silhouette), np.int32(style), pat[0], g["t"],
                       g["contour_dmin"], g["contour_t"], cs[0], self._lcol,
                       np.int32(self._nlcol), np.float32(self.outline), self.rgba_buffer,
                       wait_for=wait_for)

    def rgba(self):
        """The last frame (H, W, 4) uint8, row 0 at the **top** (for PNG)."""
        import pyopencl as cl

        w, h = self.size
        a = np.empty((h, w, 4), np.uint8)
        cl.enqueue_copy(self.rt.queue, a, self.rgba_buffer)
        return a[::-1].copy()


class FramePipeline:
    """S3-S5 plus shading for a camera, device-resident, with frame coherence (seed sections
    3.2-3.7 and 5).

    Per frame, all on the device and enqueued back to back (one ``finish``):

    * S3: :class:`vesselvtk.render.trace.Tracer` (the G-buffer stays in its buffers);
    * S4 background: ``kernels/frame.cl`` ``bg_prep`` -> :class:`~vesselvtk.render.pyramid.
      PullPush` of the depth (``k = 25``, B-spline push, pull ``h = 1/|A-|``, seed section 3.4)
      -> ``bg_unproject`` (positions unprojected, normals from the cross product of first
      differences, pitfall P7);
    * S4 guiding field: :class:`vesselvtk.render.guiding.GuidingField` (section 3.5) on the
      tracer's depth and segment buffers and the full positions;
    * S5: :class:`vesselvtk.render.ssp.ScreenSpaceParameterization` reprojecting the previous
      frame with ``l_p`` (sections 3.6-3.7);
    * shading + pattern: ``kernels/frame.cl`` ``shade`` (the equations of
      :func:`vesselvtk.render.shading.shade` and :func:`vesselvtk.render.patterns.pattern_ink`).

    Only the camera (a few hundred bytes) goes up and only the final images come back.
    The surface's bounding-box size of the guiding-field contour test is the tree's bounding
    box (points +- radii), fixed for the pipeline, rather than the visible foreground's.

    A :class:`vesselvtk.Scene` (vessels, an organ carved by a shape, solid parts; seed
    section 5, Fig. 11) is traced by :class:`vesselvtk.render.trace.CompositeTracer` in S3
    instead (the vessels by :class:`~vesselvtk.render.trace.Tracer`, the organ and parts by
    :class:`vesselvtk.scene.SceneTracer`, the nearer hit per pixel), into buffers of the
    same names: the vessels stay exact (edge ids, thin vessels kept) and every
    other hit carries its label (``segment`` -2 organ, -3 cut face, -4 - i part i, -1
    background). What the later passes make of the labels:

    * S4 background: every hit is data of the depth pull-push (weight 1, kept exactly), so
      ``depth``, ``position`` and ``normal`` are the traced ones on the organ too and only
      missed rays are reconstructed;
    * S4 guiding field: the vessels only (``mask="segment"``: ``segment >= 0``), so the guide
      follows the vessels; on the organ it is the smooth pull-push fill;
    * S5: the parameterization's foreground is the vessels only (the organ is background to
      it, with its true positions);
    * shading: the labels in ``organ_color``, ``cut_color``, ``part_colors`` (two-sided
      Blinn-Phong), outlined where the label changes (the rim of the cut, vessels in front
      of the organ) and where a ray grazed another surface before its hit (silhouettes of
      the vessels and folds of the organ in front); the pattern only on the vessels that
      ``pattern_where`` selects.

    Parameters
    ----------
    sdf : vesselvtk.SkeletonSDF or vesselvtk.Scene
    size : (2,) tuple of int, default: (512, 512)
    period : float, optional
        Grid period (world units), fixed. Default: chosen per frame by
        :func:`vesselvtk.render.ssp.screen_period` (``2 pi r / 4`` for the median edge radius
        ``r`` of ``sdf.tree``, four periods around a median vessel, but at least
        ``period_pixels`` pixels at the focal point): on a whole-tree view the median vessel
        is 3-4 px a period, where any parameterization aliases (issue 18). The period kept
        from the previous frame is reused while it stays between 1 and ``period_hysteresis``
        times the rule's value, so rotating and small zooms keep the reprojected phases
        coherent; :attr:`period` is the last frame's.
    period_pixels : float, default: 8.0
        The default period's minimum size on screen (pixels at the focal point).
    period_hysteresis : float, default: 1.25
    coherent_iterations : int or sequence of int, default: (1, 2)
        Optimisation iterations of levels 0, 1, ... below l_p in a frame that reprojects the
        previous one (:class:`~vesselvtk.render.ssp.ScreenSpaceParameterization`; ``None``:
        ``iterations``). The reprojected start is close to converged: on the 1000-edge sample
        turning 1 degree a frame (384^2, l_p 1) the per-frame median change of (U, V) was
        0.0097 / 0.0099 period with 4 iterations, 0.0101 / 0.0105 with 1, the rotating frame's
        mean angle of grad U to the guide 7.6 / 8.1 deg, of grad V to its normal 9.9 / 10.1,
        and the regular-pixel CV of the period 0.18 either way (issue 12).
    pattern : {"stipple", "hatch", "grid", None}, default: "stipple"
    lp, l_p : int or "auto", default: "auto"
        The pyramid level l_p the reprojected phases are pulled up to (``l_p``: the paper's
        name, an alias). ``"auto"`` follows
        the rule of thumb 2^l_p px < one projected period (algorithms.md section 7) with a
        factor 4 of margin, from the period's size on screen at the focal point each frame:
        l_p = clip(floor(log2(period_px / 4)), 0, 3), the paper's 3 from 32 px up (measured
        on the 1000-edge sample turning 1 degree a frame, 10 px periods: median change of
        (U, V) a frame 0.066 / 0.099 period with l_p = 3, 0.045 / 0.049 with l_p = 1).
    iterations : int, default: 4
    pattern_where : callable or (N,) bool array_like, optional
        Where the pattern is drawn: ``f(segment_ids) -> bool array`` or a per-edge mask (e.g.
        edges closer than 15 mm to a tumour, :func:`vesselvtk.render.selection.edge_selection`);
        default everywhere on the vessels.
    colors : (N, 3) array_like, optional
        RGB per edge id in [0, 1] (:func:`vesselvtk.render.shading.edge_colors`); default a
        light red.
    silhouette : float, default: 1.5
        Silhouette width in pixels (0: none).
    organ_color, cut_color : RGB in [0, 1], default: (0.92, 0.76, 0.62), (0.72, 0.42, 0.36)
        A Scene's organ surface and cut face (the defaults of :meth:`vesselvtk.Scene.render`).
    part_colors : sequence of RGB, default: ((0.55, 0.1, 0.1),)
        A Scene's extra parts, cycled.
    outline : float, default: 0.15
        Brightness factor of a Scene's outlines (1: none).
    **trace_kw
        Options of :class:`vesselvtk.render.trace.Tracer`; for a Scene ``eps`` (world
        units) and ``max_steps`` are those of the solids' march
        (:class:`vesselvtk.render.trace.CompositeTracer`).
    cull_margin : int or None, default: 16
        S5 solves only within this many pixels of the vessels on its finest levels
        (:class:`~vesselvtk.render.ssp.ScreenSpaceParameterization`; the pattern is drawn on
        the vessels only); ``U``, ``V`` read 0.5 beyond. ``None`` or 0: every pixel.
    readback : bool, default: True
        ``render`` returns the images; ``False`` keeps them on the device (:meth:`read`).

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.render.frame import FramePipeline
    >>> from vesselvtk.camera import orbit_camera
    >>> sdf = vv.SkeletonSDF(vv.samples.liver_tree(n_edges=100))       # doctest: +SKIP
    >>> fp = FramePipeline(sdf, size=(256, 256))                         # doctest: +SKIP
    >>> img = fp.render(orbit_camera(sdf, (256, 256)))                   # doctest: +SKIP
    >>> sorted(img.point_data.keys())[:3]                                # doctest: +SKIP
    ['U', 'V', 'depth']

    A carved organ (seed Fig. 11 right), stippled vessels inside the cut:

    >>> import pyvista as pv
    >>> tree = vv.VesselTree([[-8, 0, 0], [8, 0, 0]], [1.5, 1.0], [-1, 0])
    >>> scene = vv.Scene(tree, organ=pv.Icosphere(radius=6.0, nsub=3),
    ...                  carve=vv.carve.box((0, 10, -10, 10, -10, 10)), resolution=48)
    >>> fp = FramePipeline(scene, size=(64, 48))
    >>> cam = vv.camera.Camera(position=(30, -20, 10), focal_point=(0, 0, 0),
    ...                        view_up=(0, 0, 1), clipping_range=(1, 100))
    >>> img = fp.render(cam)
    >>> sorted(set(img.point_data["segment"].tolist()))
    [-3, -2, -1, 1]
    """

    STYLES = {"grid": 0, "stipple": 1, "hatch": 2}

    def __init__(self, sdf, size=(512, 512), *, period=None, pattern="stipple", lp="auto",
                 iterations=4, pattern_where=None, brightness=None, colors=None,
                 silhouette=1.5, line_width=1.0, cross_below=0.5, min_cell=3.0,
                 period_pixels=8.0, period_hysteresis=1.25, coherent_iterations=(1, 2),
                 cull_margin=16, l_p=None, organ_color=DeviceShade.ORGAN_COLOR,
                 cut_color=DeviceShade.CUT_COLOR, part_colors=DeviceShade.PART_COLORS,
                 outline=0.15, **trace_kw):
        import pyopencl as cl

        if l_p is not None:  # the paper's name
            if lp not in ("auto", l_p):
                raise ValueError(f"give lp or l_p, not both (lp={lp!r}, l_p={l_p!r})")
            lp = l_p

        from vesselvtk.render.guiding import GuidingField
        from vesselvtk.render.pyramid import PullPush
        from vesselvtk.render.ssp import ScreenSpaceParameterization
        from vesselvtk.render.trace import CompositeTracer, Tracer
        from vesselvtk.scene import Scene

        if pattern is not None and pattern not in self.STYLES:
            raise ValueError(f"pattern must be one of {tuple(self.STYLES)} or None, "
                             f"got {pattern!r}")
        self.scene = sdf if isinstance(sdf, Scene) else None
        if self.scene is not None:
            sdf = self.scene.sdf
        elif not hasattr(sdf, "segments_buf"):
            raise TypeError(f"FramePipeline needs a vesselvtk.SkeletonSDF or a vesselvtk.Scene, "
                            f"got {type(sdf).__name__}")
        self.sdf = sdf
        # every pass's buffers (G-buffer, pyramids, guide, phases) and the read-back
        self.size = check_image_size(size, sdf.runtime, "a frame", bytes_per_pixel=800)
        w, h = self.size
        # dmin is only read for the silhouettes: bin the segments with that band only
        trace_kw.setdefault("cull_band", max(2.0, float(silhouette) + 1.0))
        if self.scene is not None:   # the vessels by Tracer, the solids by SceneTracer
            self.tracer = CompositeTracer(self.scene, self.size, **trace_kw)
        else:
            self.tracer = Tracer(sdf, self.size, **trace_kw)
        self.rt = self.tracer.runtime
        self.queue = self.rt.queue
        tree = getattr(sdf, "tree", None)
        if period is not None:
            period = float(period)
            if not np.isfinite(period) or period <= 0:
                raise ValueError(f"period must be a positive length, got {period!r}")
        if not (np.isfinite(period_pixels) and period_pixels >= 0):
            raise ValueError(f"period_pixels must be >= 0, got {period_pixels!r}")
        if not (np.isfinite(period_hysteresis) and period_hysteresis >= 1):
            raise ValueError(f"period_hysteresis must be >= 1, got {period_hysteresis!r}")
        self.fixed_period = period
        self.period_pixels = float(period_pixels)
        self.period_hysteresis = float(period_hysteresis)
        # the world period of four periods around a median vessel (the rule's lower bound)
        self.base_period = 0.0
        radii = getattr(tree, "radii", None)
        if radii is not None and len(radii):
            r = np.asarray(radii, float)
            r = r[r > 0]
            if r.size:
                self.base_period = 2 * np.pi * float(np.median(r)) / 4.0
        if self.base_period <= 0 and self.period_pixels <= 0:
            self.base_period = 0.05 * float(np.linalg.norm(
                np.ptp(np.asarray(sdf.bounds, float).reshape(3, 2), axis=1)))
        if period is None:
            period = self.base_period if self.base_period > 0 else 1.0  # set per frame
        if tree is not None:
            pts = np.asarray(tree.points, float)
            rr = np.asarray(tree.radii, float)[:, None]
            self.bbox_size = float(np.linalg.norm((pts + rr).max(0) - (pts - rr).min(0)))
        else:
            b = np.asarray(sdf.bounds, float).reshape(3, 2)
            self.bbox_size = float(np.linalg.norm(b[:, 1] - b[:, 0]))
        self.origin = np.asarray(sdf.origin, float)
        # lift="screen": the screen gradient of U follows the guide on foreshortened vessels
        # too (issue 6; mean angle on the liver sample 18.5 -> 13.9 deg whole tree, 13.7 -> 6.4
        # deg at zoom 3)
        self.ssp = ScreenSpaceParameterization(self.size, period, iterations=iterations,
                                               coherent_iterations=coherent_iterations,
                                               lift="screen", cull_margin=cull_margin,
                                               runtime=self.rt)
        self.guide = GuidingField(self.size, mask="segment", runtime=self.rt)
        self.bg = PullPush((h, w), 1, k=25, push="bspline", pull_h="mean", runtime=self.rt)
        self.pattern = pattern
        if lp != "auto" and not (isinstance(lp, (int, np.integer)) and 0 <= lp):
            raise ValueError(f"lp must be 'auto' or an int >= 0, got {lp!r}")
        self.lp = lp
        self.line_width, self.cross_below, self.min_cell = line_width, cross_below, min_cell
        self.silhouette = float(silhouette)
        prg = self.rt.program("frame.cl")
        self._kprep = self.rt.new_kernel(prg, "bg_prep")
        self._kout = self.rt.new_kernel(prg, "frame_out")
        self._out_pools: dict = {}   # read(): an OutputPool per set of array names
        self._ktex = None            # composite_textures(): built on first use
        self._kunp = self.rt.new_kernel(prg, "bg_unproject")
        ctx, mf = self.rt.context, cl.mem_flags
        n = w * h

        def buf(nbytes):
            return cl.Buffer(ctx, mf.READ_WRITE, max(int(nbytes), 16))

        nparts = len(self.scene.parts) if self.scene is not None else 0
        pcols = np.asarray(part_colors, float).reshape(-1, 3)
        if len(pcols) == 0:
            raise ValueError("part_colors must hold at least one RGB colour")
        labels = [organ_color, cut_color, *(pcols[k % len(pcols)] for k in range(max(nparts, 1)))]
        self.shader = DeviceShade(self.rt, self.size, colors, label_colors=labels,
                                  outline=outline)
        self.buffers = {"full_depth": buf(4 * n), "weight": buf(4 * n), "mask": buf(4 * n),
                        "position": buf(12 * n), "normal": buf(12 * n),
                        "rgba": self.shader.rgba_buffer}
        nseg = len(tree.parents) if tree is not None else int(getattr(sdf, "n_segments", 1)) + 1
        self.n_edges = max(nseg, 1)
        self.pattern_where = None
        self.set_pattern_where(pattern_where)
        self._prev_cam = None
        self.timings = {}
        self.events = {}

    @property
    def period(self):
        """The grid period (world units) of the last frame (or the fixed one)."""
        return float(self.ssp.period)

    def frame_period(self, camera):
        """The period a frame seen by ``camera`` uses: the fixed ``period`` if one was given,
        else :func:`vesselvtk.render.ssp.screen_period`'s rule (at least ``period_pixels`` px
        at the focal point), keeping the current period while it lies between 1 and
        ``period_hysteresis`` times the rule's value (so that the reprojected phases of a
        rotating or slightly zooming camera stay valid).

        Examples
        --------
        >>> fp.frame_period(orbit_camera(sdf, (256, 256)))                   # doctest: +SKIP
        1.93
        """
        if self.fixed_period is not None:
            return self.fixed_period
        cam = as_camera(camera, self.size)
        want = max(self.base_period, self.period_pixels * cam.focal_footprint())
        cur = float(self.ssp.period)
        if (self._prev_cam is not None
                and want * (1 - 1e-9) <= cur <= self.period_hysteresis * want):
            return cur
        return want

    def level_p(self, camera):
        """The l_p of a frame: ``lp`` itself, or for ``"auto"`` the level whose pixels stay
        under a quarter of the period on screen (at the focal point), at most 3."""
        if self.lp != "auto":
            return int(self.lp)
        px = float(self.ssp.period) / max(camera.focal_footprint(), 1e-12)
        # + 1e-6: the default period is exactly 8 px, where rounding must not flip l_p
        return int(np.clip(np.floor(np.log2(max(px / 4.0, 1.0)) + 1e-6), 0, 3))

    # -- per-edge tables ----------------------------------------------------------------------
    def set_colors(self, colors=None):
        """RGB per edge id (uploaded once; ``None``: the default light red)."""
        self.shader.set_colors(colors)

    def set_pattern_where(self, where=None):
        """Where the pattern is drawn: a callable ``f(segment_ids)`` or an (N,) bool array per
        edge id (uploaded once)."""
        import pyopencl as cl

        ids = np.arange(self.n_edges)
        if where is None:
            sel = np.ones(self.n_edges, bool)
        elif callable(where):
            sel = np.asarray(where(ids), bool).reshape(-1)
        else:
            sel = np.asarray(where, bool).reshape(-1)
        if sel.shape != (self.n_edges,):
            raise ValueError(f"pattern_where must give one value per edge id "
                             f"({self.n_edges}), got shape {sel.shape}")
        self.pattern_where = where
        self._where = cl.Buffer(self.rt.context,
                                cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR,
                                hostbuf=sel.astype(np.uint8))

    # -- the frame ------------------------------------------------------------------------------
    def enqueue(self, camera, *, previous=True):
        """Enqueue one frame on the device (nothing comes back); returns the events by stage."""
        import pyopencl as cl

        cam = as_camera(camera, self.size)
        w, h = self.size
        q = self.queue
        i32 = np.int32
        tb = self.tracer.buffers
        b = self.buffers
        ev = {}
        self.tracer.run(cam)
        ev["S3 trace"] = list(self.tracer.events)
        # S4 background depth, positions, normals
        e = [self._kprep(q, *nd_range((-(-w * h // 16),)), tb["depth"], tb["segment"],
                         b["full_depth"], b["weight"], b["mask"], i32(w * h))]
        e += self.bg.run(b["full_depth"], b["weight"], wait=False)
        tr = np.eye(4)
        tr[:3, 3] = self.origin
        vp_local = cam.view_projection @ tr
        ivp = np.linalg.inv(vp_local).astype(np.float32).reshape(16)
        ivp16 = np.zeros(1, cl.cltypes.float16)
        for c in range(16):
            ivp16[0][f"s{c}"] = ivp[c]
        eye = np.zeros(1, cl.cltypes.float4)
        ex = np.asarray(cam.position, float) - self.origin
        eye[0]["x"], eye[0]["y"], eye[0]["z"] = ex
        e.append(self._kunp(q, *nd_range((-(-w // 16), h)), b["full_depth"], tb["segment"],
                            tb["position"], tb["normal"], i32(w), i32(h), ivp16[0], eye[0],
                            b["position"], b["normal"]))
        ev["S4 background"] = e
        # S4 guiding field
        ev["S4 guiding"] = self.guide.run(tb["depth"], b["normal"], b["position"],
                                          tb["segment"], cam, bbox_size=self.bbox_size,
                                          origin=self.origin, wait=False)
        # S5
        per = self.frame_period(cam)
        if per != self.ssp.period:
            self.ssp.set_period(per)
        static = (self._prev_cam is not None and previous and cam == self._prev_cam)
        ev["S5"] = list(self.ssp.run(b["position"], b["normal"], b["mask"], self.guide.field,
                                     view_projection=vp_local,
                                     previous=bool(previous) and self._prev_cam is not None,
                                     lp=self.level_p(cam), static=static, wait=False))
        # shading + pattern
        style = -1 if not self.pattern else self.STYLES[self.pattern]
        ev["shade+pattern"] = [self.shader.run(
            self.tracer, silhouette=self.silhouette, style=style, where=self._where,
            uv=self.ssp.uv_buffer, guide=self.guide.field,
            pattern=(self.line_width, self.cross_below, self.min_cell))]
        self._prev_cam = cam
        self.camera = cam
        self.events = ev
        return ev

    ARRAYS = ("depth", "position", "normal", "segment", "mask", "guide", "U", "V", "rgba")
    VIEW_ARRAYS = ("rgba", "depth", "segment")   # what an interactive view needs

    def read(self, arrays=None):
        """The last frame's images as a ``pyvista.ImageData`` (w x h x 1) with point data
        ``arrays`` (default :attr:`ARRAYS`: ``depth position normal segment mask guide U V
        rgba``; :attr:`VIEW_ARRAYS` is the cheap ``rgba depth segment``), row 0 at the bottom.
        Only the buffers behind the requested arrays are copied back. ``depth``,
        ``position`` and ``normal`` are the traced ones on every hit and the S4 background's
        elsewhere; ``mask`` is 1 on every hit (for a Scene its organ, cut face and parts
        too; the vessels alone are ``segment >= 0``). ``U`` and ``V`` are 0.5 where S5 culled
        the background (``cull_margin``, about 16 px from the vessels).

        Examples
        --------
        >>> img = fp.read(FramePipeline.VIEW_ARRAYS)                         # doctest: +SKIP
        >>> sorted(img.point_data.keys())                                    # doctest: +SKIP
        ['depth', 'rgba', 'segment']
        """
        import pyvista as pv

        from vesselvtk.cl import OutputPool

        names = self.ARRAYS if arrays is None else tuple(dict.fromkeys(arrays))
        bad = [a for a in names if a not in self.ARRAYS]
        if bad:
            raise ValueError(f"unknown array(s) {bad}; FramePipeline.read knows {self.ARRAYS}")
        w, h = self.size
        n = w * h
        # one device pass writes the asked arrays into mapped buffers (frame_out in
        # kernels/frame.cl); a pool per set of names reuses them once the caller dropped
        # the earlier ImageData (no copy, no fresh memory on a CPU device)
        pool = self._out_pools.get(names)
        if pool is None:
            pool = self._out_pools[names] = OutputPool(
                self.rt, [(a, self._OUT[a][0], (n,) + self._OUT[a][1]) for a in names])
        out = pool.acquire()
        tb, b = self.tracer.buffers, self.buffers
        flags = sum(1 << self.ARRAYS.index(a) for a in names)
        any_out = next(iter(out.values()))
        o = self.origin.astype(np.float32)
        ev = self._kout(self.queue, *nd_range((n,)), np.int32(n), np.int32(flags), *o,
                        b["full_depth"], b["position"], b["normal"], tb["segment"],
                        self.guide.field, self.ssp.uv_buffer, b["rgba"],
                        *(out.get(a, any_out) for a in self.ARRAYS))
        host = pool.hand_out(out, wait_for=[ev])
        img = pv.ImageData(dimensions=(w, h, 1))
        for a in names:
            img.point_data[a] = host[a]
        return img

    #: dtype and trailing shape of each array of :meth:`read`
    _OUT = {"depth": (np.float32, ()), "position": (np.float32, (3,)),
            "normal": (np.float32, (3,)), "segment": (np.int32, ()), "mask": (np.uint8, ()),
            "guide": (np.float32, (2,)), "U": (np.float32, ()), "V": (np.float32, ()),
            "rgba": (np.uint8, (4,))}

    def composite_textures(self) -> dict:
        """What a depth-compositing view shows of the last frame, made on the device
        (``composite_textures`` in ``kernels/frame.cl``) into mapped buffers: ``color``
        (H, W, 4) uint8 with alpha 255, ``packed`` (H, W, 4) uint8: the depth (the tracer's
        on the vessels, S4's elsewhere, so a silhouette takes its vessel's) in 24 bits of
        RGB and alpha 255 where the frame shows a vessel or ink, ``segment`` (H, W) int32
        and ``depth`` (H, W) float32; row 0 at the bottom (:class:`vesselvtk.LinkedViews`).

        Examples
        --------
        >>> fp.render(camera, readback=False)                                # doctest: +SKIP
        >>> fp.composite_textures()["packed"].shape                          # doctest: +SKIP
        (512, 512, 4)
        """
        from vesselvtk.cl import OutputPool

        w, h = self.size
        if self._ktex is None:
            fp64 = "cl_khr_fp64" in self.rt.device.extensions
            prg = self.rt.program("frame.cl", ("-DVV_FP64",) if fp64 else ())
            self._ktex = self.rt.kernel(prg, "composite_textures")
            self._tex_pool = OutputPool(self.rt, [("segment", np.int32, (h, w)),
                                                  ("depth", np.float32, (h, w)),
                                                  ("color", np.uint8, (h, w, 4)),
                                                  ("packed", np.uint8, (h, w, 4))])
        out = self._tex_pool.acquire()
        tb, b = self.tracer.buffers, self.buffers
        ev = self._ktex(self.queue, *nd_range((w * h,)), np.int32(w * h), tb["segment"],
                        b["full_depth"], tb["depth"], b["rgba"], out["segment"], out["depth"],
                        out["color"], out["packed"])
        return self._tex_pool.hand_out(out, wait_for=[ev])

    def rgba(self):
        """The last frame's RGBA image (H, W, 4) uint8, row 0 at the **top** (for PNG)."""
        import pyopencl as cl

        w, h = self.size
        a = np.empty((h, w, 4), np.uint8)
        cl.enqueue_copy(self.queue, a, self.buffers["rgba"])
        return a[::-1].copy()

    def render(self, camera, *, previous=True, readback=True, arrays=None):
        """Render one frame; returns a ``pyvista.ImageData`` (w x h x 1) with point data
        ``arrays`` (default all of :attr:`ARRAYS`: ``depth position normal segment mask guide U
        V rgba``; ``FramePipeline.VIEW_ARRAYS`` reads back only ``rgba depth segment``), row 0
        at the bottom, or ``None`` with ``readback=False``. :attr:`timings` holds the device
        time per stage (event profiling, ms), the wall time of the enqueue + finish and of the
        read-back."""
        import time

        from vesselvtk.cl import profile_ms

        t0 = time.perf_counter()
        ev = self.enqueue(camera, previous=previous)
        self.queue.finish()
        t1 = time.perf_counter()
        img = self.read(arrays) if readback else None
        t2 = time.perf_counter()
        tm = {k: profile_ms(*[e for e in v if e is not None]) for k, v in ev.items()}
        tm["kernels (sum)"] = float(sum(tm.values()))
        tm["frame wall (device)"] = (t1 - t0) * 1e3
        tm["read-back"] = (t2 - t1) * 1e3
        tm["frame"] = (t2 - t0) * 1e3
        self.timings = tm
        return img
