"""Screen-space periodic parameterization (S5): frame-coherent (U, V) stripe coordinates.

Implements section 3.6 and 3.7 of the seed paper (Lichtenberg, Krayer, Hansen, Mueller, Lawonn,
"Distance Field Visualization and 2D Abstraction of Vessel Tree Structures with on-the-fly
Parameterization", VCBM 2019): the local, parallel stripe optimisation of LSHL18 (Lichtenberg,
Smit, Hansen, Lawonn, "Real-time field aligned stripe patterns", Computers & Graphics 2018) run
on the screen-space image pyramid, with the sign-aware transport of Knoeppel, Crane, Pinkall,
Schroeder ("Stripe Patterns on Surfaces", SIGGRAPH 2015). The resulting (U, V) are the
structure grid of Son, Lee, Kang, Lee ("Structure grid for directional stippling", Graphical
Models 2011) that :mod:`vesselvtk.render.patterns` draws.

Equations (``f`` is the direction field of U, ``z``; of V, ``y = n x z``; both solved at once):

* Per pyramid level (ceil halving to 1x1, as :func:`vesselvtk.render.pyramid.pyramid_shapes`)
  every pixel has a position ``p``, the foreground fraction ``m`` (box-mean pull of the mask),
  and unit tangent directions ``z`` and ``y``. Level 0: ``z = tangent(g_x dp/dx + g_y dp/dy)``,
  the 2D guide lifted into the tangent plane through the screen derivatives of ``p`` (one-sided,
  the shorter of the two on each axis, so silhouettes do not leak). Coarser: ``c_j = m_j + 1e-3``
  weighted means of ``p`` and ``n``, a sign-aligned weighted sum of ``z`` made tangent.
* Phases ``psi`` are unit complex numbers. Target at ``i`` from neighbour ``j``
  (LSHL18 Eq. 8 as rebuilt in the reference notes, pitfall P5)::

      sigma = sign <f_i, f_j>,   zbar = normalize(f_i + sigma f_j)
      omega = nu <zbar, p_i - p_j>,   nu = 2 pi / period          (pitfall P6)
      phi_ji = psi_j' e^{i omega},  psi_j' = psi_j (sigma > 0) or conj(psi_j) (sigma < 0)
      h_ji = m'_j |<f_i, f_j>| / (|p_i - p_j|^2 + eps)            (seed Eq. 10)
      psi_i <- normalize(sum_j h_ji phi_ji)  (kept if the sum vanishes)

  with ``m' = max(m, background_weight)``: the paper's ``m`` for ``background_weight = 0``; a
  small floor (default 0.01) lets the reconstructed background carry a parameterization too.
* Schedule: top level ``psi = 1`` (w = 1, u = v = 0); for every finer level a push over ``A+``
  then ``iterations`` optimisation steps over the 4-neighbourhood, either Jacobi ping-pong or
  red-black Gauss-Seidel (``schedule=``; pitfall P8: red-black converges faster, see the tests
  and the report in ``tests/test_ssp.py``).
* U, V = ``fract(arg(psi) / 2 pi + 1/2)`` in [0, 1) (periods).

Frame coherence (seed section 3.7, pitfall P9): every level-0 pixel is reprojected through the
previous frame's view-projection; the previous pixel is accepted if it is of the same kind
(foreground or background) and within ``reproject_tol`` in world units (a depth test in world
space), and its phase is transported to the new position with the same target rule. The
accepted phases are pulled to level ``lp`` (Eq. 5 with the target and weights above), levels
above ``lp`` are solved from the top as usual, at level ``lp`` pixels with pulled data keep it
and the others are pushed from this frame's coarser level, then push plus optimisation resume
down to level 0. Background pixels with an accepted reprojection copy the previous value.

Conjugation makes ``psi`` meaningful only up to ``psi -> conj(psi)`` where ``z`` flips sign, so
U is a line field's coordinate: the distance to the nearest grid line, ``|fract(U + 1/2) - 1/2|``,
is what patterns use, and it is continuous.

Two implementations of the same equations: :class:`ScreenSpaceParameterization` (OpenCL,
float32, device resident) and :func:`vesselvtk.render.ssp_reference.ssp_reference` (numpy
float64, the oracle of the tests).
"""

from __future__ import annotations

import numpy as np

from ..camera import Camera
from ..cl import nd_range
from .pyramid import pyramid_shapes
from .ssp_reference import (LIFTS, SCHEDULES, check_parameters, coherent_iteration_counts,
                            level_iterations, ssp_energy)

__all__ = ["screen_period", "ScreenSpaceParameterization", "parameterize", "estimate_period",
           "fill_background", "ssp_energy", "SCHEDULES"]


# ---------------------------------------------------------------------------------------
# period and background helpers
# ---------------------------------------------------------------------------------------
def screen_period(camera, tree, *, min_pixels=8.0):
    """A grid period (world units) for one picture: the pipeline's default (four periods
    around a vessel of median radius) but at least ``min_pixels`` pixels on screen at the
    focal point, so that the pattern does not fade out on a whole-tree view.

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.camera import default_camera
    >>> from vesselvtk.render.ssp import screen_period
    >>> tree = vv.VesselTree([[-50, 0, 0], [50, 0, 0]], [0.5, 0.5], [-1, 0])
    >>> cam = default_camera(tree.surface_bounds, (100, 100))
    >>> round(screen_period(cam, tree), 2) > round(2 * 3.1416 * 0.5 / 4, 2)
    True
    """
    cam = camera if isinstance(camera, Camera) else Camera.from_vtk(camera)
    footprint = cam.focal_footprint()
    r = np.asarray(tree.radii, float)
    r = r[r > 0]
    base = 2 * np.pi * float(np.median(r)) / 4.0 if r.size else 0.0
    return max(base, min_pixels * footprint)


def estimate_period(position, normal, mask, *, periods=4.0):
    """Default grid period: ``2 pi r / periods`` for the median radius of curvature ``r`` of the
    foreground, so that a vessel shows about ``periods`` periods around its circumference.

    ``r`` is estimated per foreground pixel as the smaller of ``|dp| / |dn|`` over the two
    screen axes (across a tube that is its radius), then the median is taken.

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.render.ssp import estimate_period
    >>> t = np.linspace(-1.2, 1.2, 40); x = np.linspace(0, 4, 30)
    >>> T, X = np.meshgrid(t, x, indexing="ij")       # a cylinder of radius 2 seen from +z
    >>> nrm = np.stack([0 * T, np.sin(T), np.cos(T)], -1)
    >>> pos = 2.0 * nrm + np.stack([X, 0 * X, 0 * X], -1)
    >>> round(estimate_period(pos, nrm, np.ones(T.shape)) / (2 * np.pi * 2 / 4), 2)
    1.0
    """
    p = np.asarray(position, float)
    n = np.asarray(normal, float)
    m = np.asarray(mask) > 0.5
    best = np.full(m.shape, np.inf)
    for axis in (0, 1):
        sl = [slice(None)] * 2
        a = [slice(None)] * 2
        sl[axis] = slice(0, -1)
        a[axis] = slice(1, None)
        dp = np.linalg.norm(p[tuple(a)] - p[tuple(sl)], axis=-1)
        dn = np.linalg.norm(n[tuple(a)] - n[tuple(sl)], axis=-1)
        ok = m[tuple(a)] & m[tuple(sl)] & (dn > 1e-4)
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(ok, dp / dn, np.inf)
        best[tuple(sl)] = np.minimum(best[tuple(sl)], r)
    vals = best[np.isfinite(best)]
    if vals.size == 0:
        raise ValueError("cannot estimate a period: no curved foreground; pass period=")
    return float(2 * np.pi * np.median(vals) / float(periods))


def fill_background(position, normal, mask, guide=None):
    """Fill non-finite background values so the SSP sees a full image.

    Positions and normals are reconstructed by pull-push (:func:`vesselvtk.render.pyramid.
    pull_push`, ``k = 25``, B-spline push) from the finite pixels, normals renormalised; a
    guide, if given, through its tensor ``z z^T`` (seed section 3.5) and the principal
    eigenvector. A pipeline with a camera should prefer the depth-based background of
    :mod:`vesselvtk.render.background` (seed section 3.4); this helper needs no camera.

    Returns
    -------
    position, normal[, guide] : float64 arrays, finite everywhere

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.render.ssp import fill_background
    >>> pos = np.full((4, 4, 3), np.nan); pos[1, 1] = (1, 2, 3)
    >>> nrm = np.full((4, 4, 3), np.nan); nrm[1, 1] = (0, 0, 1)
    >>> p, n = fill_background(pos, nrm, np.zeros((4, 4)))
    >>> bool(np.allclose(p, (1, 2, 3), atol=1e-5)), bool(np.allclose(n, (0, 0, 1), atol=1e-5))
    (True, True)
    """
    from .pyramid import pull_push

    p = np.asarray(position, float)
    n = np.asarray(normal, float)
    ok = np.isfinite(p).all(-1) & np.isfinite(n).all(-1)
    if ok.all():
        out = [p.copy(), n.copy()]
    else:
        if not ok.any():
            raise ValueError("no finite position to reconstruct the background from")
        w = ok.astype(np.float32)
        pf, _ = pull_push(np.where(ok[..., None], p, 0.0), w, k=25)
        nf, _ = pull_push(np.where(ok[..., None], n, 0.0), w, k=25)
        pf = np.where(ok[..., None], p, pf)
        nf = np.where(ok[..., None], n, nf)
        nl = np.linalg.norm(nf, axis=-1, keepdims=True)
        nf = np.where(nl > 1e-12, nf / np.where(nl > 0, nl, 1), (0.0, 0.0, 1.0))
        out = [pf.astype(float), nf.astype(float)]
    if guide is not None:
        g = np.asarray(guide, float)
        gok = np.isfinite(g).all(-1)
        if not gok.all():
            from .pyramid import pull_push as _pp
            t = np.stack([g[..., 0] ** 2, g[..., 0] * g[..., 1], g[..., 1] ** 2], -1)
            tf, _ = _pp(np.where(gok[..., None], t, 0.0), gok.astype(np.float32))
            th = 0.5 * np.arctan2(2 * tf[..., 1], tf[..., 0] - tf[..., 2])
            g = np.where(gok[..., None], g, np.stack([np.cos(th), np.sin(th)], -1))
        out.append(g)
    return tuple(out)


# ---------------------------------------------------------------------------------------
# OpenCL
# ---------------------------------------------------------------------------------------
class ScreenSpaceParameterization:
    """Device-resident SSP (S5) for one image size, frame-coherent.

    The phases of every level, the level geometry and the previous frame's level-0 state live
    on the device; :meth:`run` enqueues every pass and finishes once. Seed paper: Lichtenberg
    et al., VCBM 2019, sections 3.6-3.7; local optimisation after LSHL18; sign-aware transport
    after Knoeppel et al. 2015. Equations: see :mod:`vesselvtk.render.ssp`.

    Parameters
    ----------
    size : (2,) tuple of int
        Image width and height ``(W, H)`` (as :class:`vesselvtk.camera.Camera`).
    period : float, optional
        Grid period ``lambda`` in world units; ``nu = 2 pi / lambda`` (pitfall P6). Default: on
        the first :meth:`run` with numpy inputs, :func:`estimate_period` (a few periods around a
        vessel of median radius); kept fixed afterwards so that frames stay coherent.
    levels : int, optional
        Number of pyramid levels used (default: all, down to 1x1).
    iterations : int, default: 4
        ``r``: optimisation iterations per level.
    coherent_iterations : int or sequence of int, optional
        Iterations of the levels below ``l_p`` in a coherent frame (one that reprojects the
        previous one): an int for all of them, or one count per level from level 0 (levels
        not listed: ``iterations``). Default: ``iterations`` everywhere. A rotating frame
        starts from the reprojected phases pulled to ``l_p`` and pushed down, close to the
        optimum already (issue 12).
    schedule : {"redblack", "jacobi"}, default: "redblack"
        Red-black Gauss-Seidel (two half sweeps an iteration) or Jacobi ping-pong (pitfall P8).
    background_weight : float, default: 0.01
        Floor of ``m_j`` in the weights, so the reconstructed background gets a
        parameterization (0: exactly the paper's weights).
    eps : float, optional
        ``eps`` of Eq. 10 in world units squared; default ``(1e-3 period)^2``.
    reproject_tol : float, optional
        World distance below which a reprojected previous pixel is accepted (the depth test of
        pitfall P9); default ``period / 2``.
    converge_tol : float, default: 2e-3
        Static-camera stop criterion (see :meth:`run`).
    static_runs : int, default: 3
        At most this many static runs refine a still frame; later ones do nothing (on the
        sample trees a few pixels at junctions keep moving by up to a phase flip, so the
        maximum change never falls under ``converge_tol``).
    lift : {"screen", "surface"}, default: "surface"
        How the 2D guide becomes the 3D tangent direction Z
        (:func:`vesselvtk.render.ssp_reference.lift_reference`).
    cull_margin : int or None, default: 16
        Background culling (issue 12): on the finest ``cull_levels`` levels only the spans
        (16 pixels of a row, one work-item) within ``cull_margin`` level-0 pixels of the
        foreground are solved (see :meth:`set_cull`); the pattern is drawn on the
        foreground only. ``None`` or 0: every pixel is solved, as the numpy reference.
    cull_levels : int, optional
        How many of the finest levels are culled; default: those of at least 128^2 pixels
        (coarser levels are mostly active anyway and cheap).
    runtime : vesselvtk.cl.Runtime, optional

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.render.ssp import ScreenSpaceParameterization
    >>> yy, xx = np.mgrid[0:16, 0:16].astype(float) * 0.1
    >>> pos = np.stack([xx, yy, np.zeros_like(xx)], -1)
    >>> nrm = np.zeros_like(pos); nrm[..., 2] = 1
    >>> g = np.zeros((16, 16, 2)); g[..., 0] = 1
    >>> ssp = ScreenSpaceParameterization((16, 16), period=0.8)
    >>> _ = ssp.run(pos, nrm, np.ones((16, 16)), g)
    >>> U, V = ssp.uv()
    >>> d = (U[:, 1:] - U[:, :-1]) % 1.0
    >>> bool(np.allclose(np.minimum(d, 1 - d), 0.125, atol=1e-4))
    True
    """

    def __init__(self, size, period=None, *, levels=None, iterations=4, schedule="redblack",
                 background_weight=0.01, eps=None, reproject_tol=None, converge_tol=2e-3,
                 static_runs=3,
                 lift="surface", coherent_iterations=None, cull_margin=16, cull_levels=None,
                 runtime=None):
        import pyopencl as cl

        from vesselvtk.cl import get_runtime

        w, h = int(size[0]), int(size[1])
        self.size = (w, h)
        self.iterations = int(iterations)
        check_parameters(1.0 if period is None else period, self.iterations, schedule,
                         background_weight)
        self.coherent_iterations = coherent_iteration_counts(coherent_iterations)
        if lift not in LIFTS:
            raise ValueError(f"lift must be one of {LIFTS}, got {lift!r}")
        self.lift = lift
        self.schedule = schedule
        self.background_weight = float(background_weight)
        self.converge_tol = float(converge_tol)
        self.static_runs = int(static_runs)
        self._static_done = 0
        self._eps_arg, self._tol_arg = eps, reproject_tol
        self.period = None
        if period is not None:
            self.set_period(period)
        shapes = pyramid_shapes((h, w))
        self.nlevels = len(shapes) if levels is None else max(1, min(int(levels), len(shapes)))
        self.shapes = shapes[:self.nlevels]
        # planar layout: row pitch PW (W rounded up to 32, for the red-black windows of 32
        # columns), plane stride PS = PW H + 32
        self.pitch = [-(-ww // 32) * 32 for _, ww in self.shapes]
        self.pstride = [pw * hh + 32 for pw, (hh, _) in zip(self.pitch, self.shapes)]
        self.rt = runtime or get_runtime()
        self.queue = self.rt.queue
        prg = self.rt.program("ssp.cl", ("-DVV_LIFT_SURFACE",) if lift == "surface" else ())
        self._tags = []   # (name, event) of the last run's launches (kernel_ms)
        self._k = {name: _Tagged(self.rt.new_kernel(prg, name), name, self._tags) for name in
                   ("load_inputs", "lift", "pull_geom", "edges", "optimize", "push",
                    "reproject", "pull_phase", "init_top", "finish", "span_active")}
        self._prg = prg
        self._rb = {}   # (level, level-0 buffer index) -> red-black kernels with their arguments
        ctx, mf = self.rt.context, cl.mem_flags
        q = self.queue

        def buf(lv, planes):
            nb = 4 * (planes * self.pstride[lv] + 32)
            b = cl.Buffer(ctx, mf.READ_WRITE, nb)
            self.rt.zero(b, nb)
            return b

        n0 = w * h
        self._in = {}
        self._G, self._EA, self._S, self._S2, self._R = [], [], [], [], []
        for lv in range(self.nlevels):
            self._G.append(buf(lv, 10))
            self._EA.append(buf(lv, 12))
            self._S.append(buf(lv, 4))
            self._S2.append(buf(lv, 4) if schedule == "jacobi" else None)
            self._R.append(buf(lv, 5))
        # culling: one int a span (pitch / 16 x H) per level, the row pass's scratch
        # (rows of na[lv] ints: the spans rounded up to 16, kernels/ssp.cl NA_OF)
        self._na = [-(-(pw // 16) // 16) * 16 for pw in self.pitch]
        self._act = [cl.Buffer(ctx, mf.READ_WRITE, 4 * na * hh)
                     for na, (hh, _) in zip(self._na, self.shapes)]
        self._fl = cl.Buffer(ctx, mf.READ_WRITE, 4 * (self._na[0] * self.shapes[0][0] + 32))
        cl.enqueue_fill_buffer(q, self._fl, np.int32(65535), 0,
                               4 * (self._na[0] * self.shapes[0][0] + 32))
        self.set_cull(cull_margin, cull_levels)
        # level 0 double-buffered: [current, previous] swap each frame
        self._G0 = [self._G[0], buf(0, 10)]
        self._S0 = [self._S[0], buf(0, 4)]
        self._cur = 0
        self._uvbuf = cl.Buffer(ctx, mf.READ_WRITE, max(8 * n0, 16))
        q.finish()
        self._have_prev = False
        self._prev_vp = None
        self.converged = False
        self.last_change = None
        self.events = []

    # -- parameters ------------------------------------------------------------------------
    def set_period(self, period):
        """Change the grid period (world units; ``nu``, ``eps`` and ``reproject_tol`` follow
        unless given). The next coherent frame reprojects phases of the old period: the
        pattern rescales about the image once.

        Examples
        --------
        >>> from vesselvtk.render.ssp import ScreenSpaceParameterization
        >>> ssp = ScreenSpaceParameterization((8, 8), period=1.0)
        >>> ssp.set_period(2.0); round(ssp.nu, 4)
        3.1416
        """
        self.period = float(check_parameters(period, 0, "redblack", 0.0))
        self.converged = False
        self._static_done = 0
        self.nu = 2 * np.pi / self.period
        self.eps = (1e-3 * self.period) ** 2 if self._eps_arg is None else float(self._eps_arg)
        self.reproject_tol = (0.5 * self.period if self._tol_arg is None
                              else float(self._tol_arg))

    def set_cull(self, margin=16, levels=None):
        """Background culling: solve only the spans near the foreground on the finest levels.

        A span (16 consecutive pixels of a row, one work-item of every kernel) of a culled
        level ``l`` is active when a foreground pixel (``m > 0`` at that level) lies within
        ``r_l`` of one of its pixels (Chebyshev distance in level-``l`` pixels), with
        ``r_0 = margin`` and ``r_{l+1} = ceil((r_l + 1) / 2) + 1``: the four A+ pixels a
        push of an active pixel reads are then active one level up. The activity is computed
        on the device each frame: ``load_inputs`` / ``pull_geom`` note each span's first and
        last foreground column, ``span_active`` dilates them (``kernels/ssp.cl``).

        Inactive spans skip ``edges``, ``push``, the optimisation, ``reproject``,
        ``pull_phase`` and ``finish``. They hold defined values: ``psi = 0`` at level 0
        (:meth:`phases`; U = V = 1/2 in :meth:`uv`), ``Rw = 0``; an active pixel's edges into
        them get weight 0, so the active region is solved as a closed domain. ``psi = 0``
        also marks a pixel the frame did not solve: the next frame's ``reproject`` rejects it
        (its phase comes from the push, as a disocclusion's). The geometry passes
        (``load_inputs``, ``lift``, ``pull_geom``) stay whole: the coarse levels, solved
        everywhere, pull their geometry from all of level 0.

        The margin is how much of the background the solve keeps around the foreground: the
        optimisation moves information 2 pixels a red-black iteration (at most 4 a level)
        and the push 1 coarse pixel a level, and background pixels weigh
        ``background_weight`` (1 %) against the foreground's 1, so what changes at the
        culling boundary reaches the foreground strongly attenuated. Measured (culled minus
        unculled (U, V) on the foreground, periods): margin 16 max 8e-4, median < 1e-6;
        margin 8 max 5e-3 to 1.5e-2 (``tests/test_ssp_cull.py``).

        Parameters
        ----------
        margin : int or None, default: 16
            ``r_0`` in level-0 pixels; ``None`` or 0: no culling.
        levels : int, optional
            Number of the finest levels culled; default: the levels of at least 128^2
            pixels (never the top).

        Examples
        --------
        >>> from vesselvtk.render.ssp import ScreenSpaceParameterization
        >>> s = ScreenSpaceParameterization((512, 512), 1.0)
        >>> s.cull_radii
        [16, 10, 7]
        >>> s.set_cull(None); s.cull_radii
        []
        """
        top = self.nlevels - 1
        if margin is None or int(margin) <= 0 or top == 0:
            self.cull_margin, n = None, 0
        else:
            self.cull_margin = int(margin)
            if levels is None:
                n = sum(1 for hh, ww in self.shapes[:top] if hh * ww >= 128 * 128)
            else:
                n = max(0, min(int(levels), top))
        radii = []
        for lv in range(n):
            radii.append(self.cull_margin if lv == 0 else -(-(radii[-1] + 1) // 2) + 1)
        self.cull_radii = radii
        self._rb = {}
        if radii:   # level 0's history: as if the previous frames solved every span, so the
            import pyopencl as cl   # next one writes the marks of the inactive ones
            cl.enqueue_fill_buffer(self.queue, self._act[0], np.int32(7), 0,
                                   4 * self._na[0] * self.shapes[0][0])

    def _cull(self, lv):
        """(ACT, CULL) kernel arguments of a level: CULL 0 (solve all), 1 (culled), 2 (culled,
        level 0: inactive spans get psi = 0, the mark the next frame's reproject rejects)."""
        return self._act[lv], np.int32(0 if lv >= len(self.cull_radii) else 2 if lv == 0 else 1)

    def activity(self):
        """Active spans of the last run, one (H, pitch / 16) bool array per level (all True
        on the levels not culled): bit 0 of the ACT buffers of ``kernels/ssp.cl``."""
        import pyopencl as cl

        out = []
        for lv, (hh, _) in enumerate(self.shapes):
            ns = self.pitch[lv] // 16
            if lv < len(self.cull_radii):
                a = np.empty((hh, self._na[lv]), np.int32)
                cl.enqueue_copy(self.queue, a, self._act[lv])
                out.append((a[:, :ns] & 1) != 0)
            else:
                out.append(np.ones((hh, ns), bool))
        self.queue.finish()
        return out

    def active_fraction(self):
        """Fraction of the spans (work-items) solved per level in the last run; the spans
        of the image (not the padding of a row) count."""
        out = []
        for lv, a in enumerate(self.activity()):
            ns = -(-self.shapes[lv][1] // 16)
            out.append(float(a[:, :ns].mean()))
        return out

    def _scalars(self):
        f = np.float32
        return f(self.nu), f(self.eps), f(self.background_weight)

    def _lv(self, lv):
        """(W, H, PW, PS) of a level as int32 kernel arguments, and its global size."""
        hh, ww = self.shapes[lv]
        i32 = np.int32
        return (i32(ww), i32(hh), i32(self.pitch[lv]), i32(self.pstride[lv])), \
            (self.pitch[lv] // 16, hh)

    # -- inputs ------------------------------------------------------------------------------
    def _upload(self, name, arr, shape):
        import pyopencl as cl

        if isinstance(arr, cl.MemoryObject):
            return arr
        if hasattr(arr, "data") and isinstance(getattr(arr, "data"), cl.MemoryObject):
            return arr.data  # a pyopencl.array.Array
        a = np.ascontiguousarray(np.asarray(arr, dtype=np.float32))
        if a.shape != shape:
            raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
        b = self._in.get(name)
        if b is None:
            b = self._in[name] = cl.Buffer(self.rt.context, cl.mem_flags.READ_WRITE,
                                           max(a.nbytes, 16))
        cl.enqueue_copy(self.queue, b, a)
        return b

    # -- the solve -----------------------------------------------------------------------------
    def run(self, position, normal, mask, guide, *, view_projection=None, previous=False,
            lp=3, static=False, wait=True):
        """Parameterize one frame on the device.

        Parameters
        ----------
        position, normal : (H, W, 3) float arrays or pyopencl buffers (float32, C order)
            World positions and normals, finite everywhere (background reconstructed).
        mask : (H, W) float array or buffer
            Foreground (> 0.5).
        guide : (H, W, 2) float array or buffer
            2D guiding directions (x right, y up), any sign.
        view_projection : (4, 4) array_like, optional
            This frame's world-to-clip matrix (:attr:`vesselvtk.camera.Camera.view_projection`)
            of the coordinates ``position`` is given in; stored for the next frame's
            reprojection.
        previous : bool or (4, 4) array_like, default: False
            Frame coherence: ``True`` reprojects this object's previous frame through the
            ``view_projection`` given with it; an array is used as that matrix instead.
        lp : int, default: 3
            ``l_p``: the level the reprojected phases are pulled to (``2^lp`` px below one
            projected period is the rule of thumb).
        static : bool, default: False
            The camera and scene did not change since the previous frame: optimise from level 0
            (``l_p = 0``) and stop once no phase moves more than ``converge_tol`` (as a unit
            complex number; 2e-3 is 3e-4 period, invisible) in one run (:attr:`converged`),
            or after ``static_runs`` such runs; later static runs then do nothing.
        wait : bool, default: True
            Finish the queue before returning.

        Returns
        -------
        list of pyopencl.Event
            For :func:`vesselvtk.cl.profile_ms` (empty when a converged static frame is skipped).
        """
        import pyopencl as cl

        w, h = self.size
        if self.period is None:
            if not isinstance(position, np.ndarray):
                raise ValueError("period= is required when the inputs are device buffers")
            self.set_period(estimate_period(position, normal, mask))
        prev_vp = None
        if previous is not False and previous is not None:
            if not self._have_prev:
                prev_vp = None
            elif previous is True:
                prev_vp = self._prev_vp
            else:
                prev_vp = np.asarray(previous, float)
        if static and prev_vp is not None:
            if self.converged or self._static_done >= self.static_runs:
                self.events = []
                return []
            self._static_done += 1
            lp = 0
        else:
            self.converged = False
            self._static_done = 0
        q = self.queue
        i32 = np.int32
        NU, EPS, MBG = self._scalars()
        k = self._k
        evs = []
        self._tags.clear()
        cur = 1 - self._cur if self._have_prev else self._cur
        prv = 1 - cur
        self._G[0], self._S[0] = self._G0[cur], self._S0[cur]
        self._cur_buf = cur
        pos = self._upload("pos", position, (h, w, 3))
        nrm = self._upload("nrm", normal, (h, w, 3))
        msk = self._upload("mask", mask, (h, w))
        gd = self._upload("guide", guide, (h, w, 2))
        a0, g0 = self._lv(0)
        nc = len(self.cull_radii)

        def activity(lv):   # the culled level's ACT from the FL its geometry pass wrote
            if lv < nc:
                a, g = self._lv(lv)
                evs.append(k["span_active"](q, (self._na[lv] // 16,), (1,), self._fl, a[1],
                                            i32(g[0]), i32(self._na[lv]),
                                            i32(self.cull_radii[lv]), self._act[lv],
                                            i32(lv == 0)))

        evs.append(k["load_inputs"](q, *nd_range(g0), pos, msk, *a0, self._G[0], self._fl,
                                    i32(nc > 0)))
        activity(0)
        evs.append(k["lift"](q, *nd_range(g0), nrm, gd, *a0, self._G[0]))
        for lv in range(1, self.nlevels):
            af, _ = self._lv(lv - 1)
            ac, gc = self._lv(lv)
            evs.append(k["pull_geom"](q, *nd_range(gc), self._G[lv - 1], *af, self._G[lv],
                                      ac[0], ac[2], ac[3], self._fl, i32(lv < nc)))
            activity(lv)
        top = self.nlevels - 1
        for lv in range(top if top > 0 else 1):
            a, g = self._lv(lv)
            evs.append(k["edges"](q, *nd_range(g), self._G[lv], *a, self._EA[lv], NU, EPS, MBG,
                                  *self._cull(lv)))
        coherent = prev_vp is not None and top > 0
        if coherent:
            lp = max(0, min(int(lp), top - 1))
            vp = np.asarray(prev_vp, np.float32).reshape(16)
            vp16 = np.zeros(1, cl.cltypes.float16)
            for c in range(16):
                vp16[0][f"s{c}"] = vp[c]
            evs.append(k["reproject"](q, *nd_range(g0), self._G[0], self._G0[prv], self._S0[prv],
                                      *a0, vp16[0], np.float32(self.reproject_tol ** 2),
                                      self._R[0], NU, EPS, MBG, *self._cull(0)))
            for lv in range(1, lp + 1):
                af, _ = self._lv(lv - 1)
                ac, gc = self._lv(lv)
                evs.append(k["pull_phase"](q, *nd_range(gc), self._G[lv - 1], self._R[lv - 1], *af,
                                           self._G[lv], self._R[lv], ac[0], ac[2], ac[3],
                                           NU, EPS, MBG, *self._cull(lv)))
        at, gt = self._lv(top)
        evs.append(k["init_top"](q, *nd_range(gt), self._S[top], *at))
        Scur = list(self._S)
        for lv in range(top - 1, -1, -1):
            a, g = self._lv(lv)
            ac, _ = self._lv(lv + 1)
            use = coherent and lv == lp
            evs.append(k["push"](q, *nd_range(g), self._G[lv + 1], Scur[lv + 1], *ac, self._G[lv],
                                 self._S[lv], *a, self._R[lv], i32(use), NU, EPS, MBG,
                                 *self._cull(lv)))
            n_it = self.iterations
            if coherent and lv < lp:
                n_it = level_iterations(self.coherent_iterations, lv, self.iterations)
            Scur[lv] = self._optimize(lv, evs, n_it)
        if top == 0:
            Scur[0] = self._optimize(0, evs, self.iterations)
        if Scur[0] is not self._S[0]:
            evs.append(cl.enqueue_copy(q, self._S[0], Scur[0]))
        evs.append(k["finish"](q, *nd_range(g0), self._G[0], self._S[0], self._R[0], i32(coherent),
                               *a0, self._uvbuf, *self._cull(0)))
        if static and prev_vp is not None:
            import pyopencl.array as cla
            nf = 4 * self.pstride[0] + 32
            a = cla.Array(q, (nf,), np.float32, data=self._S0[cur])
            b = cla.Array(q, (nf,), np.float32, data=self._S0[prv])
            self.last_change = float(cla.max(abs(a - b)).get())
            self.converged = self.last_change < self.converge_tol
        if wait:
            q.finish()
        self._cur = cur
        self._have_prev = True
        self._prev_vp = None if view_projection is None else np.asarray(view_projection, float)
        self.events = evs
        return evs

    def _rb_kernels(self, lv):
        """The two red-black kernels of a level with their arguments set once (pyopencl's
        per-call argument setting is most of the wall time of the many small launches)."""
        key = (lv, self._cur_buf if lv == 0 else 0)
        ks = self._rb.get(key)
        if ks is None:
            hh, ww = self.shapes[lv]
            band = int(max(2, min(32, -(-hh // 8))))
            nb = -(-hh // band)
            args = (self._G[lv], self._EA[lv], self._S[lv], np.int32(ww), np.int32(hh),
                    np.int32(self.pitch[lv]), np.int32(self.pstride[lv]), np.int32(band),
                    np.float32(self.background_weight), *self._cull(lv))
            main = self.rt.new_kernel(self._prg, "optimize_rb")
            main.set_args(*args)
            edge = self.rt.new_kernel(self._prg, "optimize_rb_edge")
            edge.set_args(*args)
            ks = self._rb[key] = (main, (nb,), edge, (self.pitch[lv] // 32, 2 * nb))
        return ks

    def _optimize(self, lv, evs, iterations):
        import pyopencl as cl

        q = self.queue
        a, g = self._lv(lv)
        s, s2 = self._S[lv], self._S2[lv]
        if self.schedule != "jacobi":
            main, gm, edge, ge = self._rb_kernels(lv)
            for _ in range(iterations):
                ev = cl.enqueue_nd_range_kernel(q, main, gm, (1,))
                self._tags.append(("optimize", ev))
                evs.append(ev)
                ev = cl.enqueue_nd_range_kernel(q, edge, *nd_range(ge))
                self._tags.append(("optimize", ev))
                evs.append(ev)
            return s
        NU, EPS, MBG = self._scalars()
        opt = self._k["optimize"]
        for _ in range(iterations):
            evs.append(opt(q, *nd_range(g), self._G[lv], self._EA[lv], s, s2, *a, np.int32(-1),
                           NU, EPS, MBG, *self._cull(lv)))
            s, s2 = s2, s
        return s

    # -- outputs -------------------------------------------------------------------------------
    @property
    def uv_buffer(self):
        """The (H, W, 2) float32 device buffer of (U, V) of the last run (1/2 on culled
        spans, see :meth:`set_cull`)."""
        return self._uvbuf

    @property
    def phase_buffer(self):
        """The level-0 phases of the last run on the device: planar float32, 4 planes
        (U.re, U.im, V.re, V.im) of ``pitch[0] x H`` floats, ``pstride[0]`` floats apart,
        starting 16 floats in (see ``kernels/ssp.cl``)."""
        return self._S0[self._cur]

    def uv(self):
        """(U, V) of the last run as two (H, W) float32 arrays in periods, [0, 1); 1/2 on
        culled spans (:meth:`set_cull`).

        Examples
        --------
        >>> from vesselvtk.render.ssp import ScreenSpaceParameterization   # doctest: +SKIP
        >>> U, V = ssp.uv()                                               # doctest: +SKIP
        """
        import pyopencl as cl

        w, h = self.size
        out = np.empty((h, w, 2), np.float32)
        cl.enqueue_copy(self.queue, out, self._uvbuf)
        self.queue.finish()
        return out[..., 0], out[..., 1]

    def phases(self):
        """Level-0 phases of the last run as an (H, W, 2) complex64 array (U, V); 0 on
        culled spans (:meth:`set_cull`)."""
        import pyopencl as cl

        w, h = self.size
        pw, ps = self.pitch[0], self.pstride[0]
        raw = np.empty(4 * ps + 32, np.float32)
        cl.enqueue_copy(self.queue, raw, self.phase_buffer)
        self.queue.finish()
        pl = [raw[16 + c * ps: 16 + c * ps + pw * h].reshape(h, pw)[:, :w] for c in range(4)]
        return np.stack([pl[0] + 1j * pl[1], pl[2] + 1j * pl[3]], -1).astype(np.complex64)

    def kernel_ms(self, by_kernel=False):
        """Device time of the last :meth:`run` in milliseconds (event profiling); with
        ``by_kernel`` a dict kernel name -> milliseconds."""
        from vesselvtk.cl import profile_ms

        if by_kernel:
            out = {}
            for name, ev in self._tags:
                out[name] = out.get(name, 0.0) + profile_ms(ev)
            return out
        return profile_ms(*[e for e in self.events if e is not None])


class _Tagged:
    """A kernel that records (name, event) of each launch in ``tags`` (its owner's list, not
    the owner: no reference cycle, so a dropped parameterization frees its buffers at
    once rather than at the next full garbage collection)."""

    def __init__(self, kernel, name, tags):
        self.kernel, self.name, self.tags = kernel, name, tags

    def __call__(self, *args, **kw):
        ev = self.kernel(*args, **kw)
        self.tags.append((self.name, ev))
        return ev


_CACHE: dict = {}


def parameterize(position, normal, mask, guide, period=None, *, iterations=4,
                 schedule="redblack", levels=None, background_weight=0.01, lift="surface",
                 cull_margin=None):
    """Screen-space periodic parameterization (U, V) of a G-buffer, numpy in, numpy out.

    The OpenCL SSP of the seed paper (Lichtenberg et al., VCBM 2019, sections 3.6-3.7; after
    LSHL18 and Knoeppel et al. 2015), solved from the top of the pyramid (no frame coherence;
    use :class:`ScreenSpaceParameterization` or :class:`vesselvtk.render.frame.FramePipeline`
    for animations). Non-finite background values are filled by :func:`fill_background`.

    Parameters
    ----------
    position, normal : (H, W, 3) array_like
    mask : (H, W) array_like
        Foreground.
    guide : (H, W, 2) array_like
        2D guiding field (x right, y up); U follows it, V runs across.
    period : float, optional
        Grid period in world units; default :func:`estimate_period`.
    iterations, schedule, levels, background_weight, lift
        As :class:`ScreenSpaceParameterization`.
    cull_margin : int, optional
        As :class:`ScreenSpaceParameterization`, but off by default here: (U, V) of every
        pixel is returned, the background's too.

    Returns
    -------
    U, V : ndarray (H, W) float32 in [0, 1), in periods

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.render.ssp import parameterize
    >>> yy, xx = np.mgrid[0:32, 0:32].astype(float) * 0.05
    >>> pos = np.stack([xx, yy, np.zeros_like(xx)], -1)
    >>> nrm = np.zeros_like(pos); nrm[..., 2] = 1
    >>> g = np.zeros((32, 32, 2)); g[..., 1] = 1               # guide along y
    >>> U, V = parameterize(pos, nrm, np.ones((32, 32)), g, period=0.5)
    >>> d = (U[1:, :] - U[:-1, :]) % 1.0                       # U advances 0.1 period a row
    >>> bool(np.allclose(np.minimum(d, 1 - d), 0.1, atol=1e-4))
    True
    """
    position = np.asarray(position, float)
    h, w = position.shape[:2]
    if guide is not None and not np.isfinite(np.asarray(guide, float)).all():
        position, normal, guide = fill_background(position, normal, mask, guide)
    elif not (np.isfinite(position).all() and np.isfinite(np.asarray(normal, float)).all()):
        position, normal = fill_background(position, normal, mask)
    if period is None:
        period = estimate_period(position, normal, mask)
    key = ((w, h), int(iterations), schedule, levels, float(background_weight), lift,
           cull_margin)
    ssp = _CACHE.get(key)
    if ssp is None:
        if len(_CACHE) > 4:
            _CACHE.clear()
        ssp = _CACHE[key] = ScreenSpaceParameterization(
            (w, h), period, levels=levels, iterations=iterations, schedule=schedule,
            background_weight=background_weight, lift=lift, cull_margin=cull_margin)
    ssp.set_period(period)
    ssp._have_prev = False
    ssp.run(position, normal, mask, guide)
    return ssp.uv()
