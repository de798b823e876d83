"""Screen-space guiding field (S5, first half): a unit 2D direction for every pixel.

Implements section 3.5 of the seed paper (Lichtenberg, Krayer, Hansen, Mueller, Lawonn,
"Distance Field Visualization and 2D Abstraction of Vessel Tree Structures with on-the-fly
Parameterization", VCBM 2019; ``reference/algorithms.md`` section 6). The field guides the
screen-space periodic parameterization (:mod:`vesselvtk.render.ssp`).

Equations (images in camera order: pixel ``(i, j)`` = column ``i``, row ``j`` from the bottom,
screen ``x`` to the right, ``y`` up, as :class:`vesselvtk.camera.Camera`):

1. **Contours.** ``zeta`` = linearised eye depth of the z-buffer (the distance along the view
   direction, ``-z_eye = -(P23 - n P33) / (n P32 - P22)`` with ``n = 2 depth - 1`` and VTK's
   projection matrix ``P``; exact for perspective and parallel cameras). The linear depth is
   used rather than the z-buffer value, which is non-linear in perspective, and rather than
   the positions' view-space ``z`` because it is the same number (up to rounding) and needs
   only the depth buffer. Background pixels count as infinitely far: a foreground pixel with
   a background pixel among its 3x3 neighbours (borders replicate the edge pixel) is a
   silhouette, ``tau = inf`` (a Sobel sum with a far value of ``1e15`` on both sides of a
   vessel one or two pixels wide cancelled to a finite number, and in float32 absorbed the
   depths beside it). Elsewhere the textbook 3x3 Sobel operator ``[-1 0 1; -2 0 2; -1 0 1]``
   (not normalised) gives ``tau = |(S_x zeta, S_y zeta)| / b`` with ``b`` the size
   (diagonal) of the bounding box of the surface. A **foreground** pixel with ``tau > t``
   (``t = 0.2``) is a contour pixel: every vessel pixel next to the background, and pixels at
   a depth step of more than about ``t b / 4`` between overlapping vessels.
2. **Input directions.** On contour pixels ``z`` = the normalised screen projection of the
   normal ``n`` at the surface point ``p``, taken as the 2D normal ``(-b, a)`` of the image
   direction ``(a, b)`` of the tangent ``u = n x v`` (``v`` = view ray at ``p``): with
   ``q = M (p, 1)`` and ``c = M (u, 0)`` (``M`` = view-projection),
   ``(a, b) = (W (c_x q_w - q_x c_w), H (c_y q_w - q_y c_w))``, the exact screen derivative of
   the projection of ``p + s u``. At a silhouette point this is exactly the normal of the
   projected contour (the tangent plane contains ``v`` and projects to a line), and on a tube
   whose axis is perpendicular to the view ray ``u`` is the axis at every pixel. The plain
   derivative of the projection of ``p + s n`` adds a radial perspective term on pixels just
   inside the silhouette (there ``n`` faces the camera by up to 40 degrees): 6 degrees median
   error on the test tube against 1.8 degrees for this form.
   Weight ``w = w_f = 0.2`` there, 0 elsewhere. Remaining error: a tube tilted in depth by
   ``alpha`` has pixel normals off the silhouette by ``phi``, giving about
   ``atan(tan(phi) sin(alpha))`` (7 degrees median on a 6-pixel-radius tube tilted by 13
   degrees); the pull-push averages it with the outermost, better pixels.
3. **Reconstruction.** The tensor ``z z^T = (a^2, ab, b^2)`` (3 channels; makes ``z`` and
   ``-z`` equivalent) is filled by pull-push (:mod:`vesselvtk.render.pyramid`) with pull
   ``h = 1`` (``pull_h="sum"``), push base weights ``1/|A+|`` (``push="box"``, the seed's
   default; ``"bspline"`` is an option) scaled by ``1 / (|p_i - p_j|^2 + eps)`` of the 3D
   positions (the position hook of :class:`~vesselvtk.render.pyramid.PullPush`; coarse levels
   carry the mean position of their children) and the blend exponent ``k = 1``.
4. **Direction.** The principal eigenvector of ``[[A, B], [B, C]]``:
   ``theta = atan2(2B, A - C) / 2``, ``e = (cos theta, sin theta)``. Where the tensor is
   isotropic (``sqrt((A - C)^2 + 4 B^2) <= iso (A + C)``, equal eigenvalues, or no data at
   all) the first anisotropic 4-neighbour's vector is used (order ``x-1, x+1, y-1, y+1``),
   else ``(1, 0)``. The sign is arbitrary (pitfall P5; here ``cos theta >= 0``).

Orientation. ``orientation="contour"`` (default) returns ``e`` turned by 90 degrees,
``(-sin theta, cos theta)``: the direction **along** the contours (along a vessel's
silhouette, so U of the SSP runs along the vessels and its stripes ring them).
``orientation="normal"`` returns ``e`` itself, the direction of the projected normals,
across the vessels. The two fields are exactly perpendicular (eigenvectors of a symmetric
2x2 matrix), so the SSP builds the same grid with U and V exchanged.

Positions. The push factor needs a position for **every** pixel. :func:`guiding_field` fills
non-finite (background) positions from the background reconstruction of
:mod:`vesselvtk.render.background` (depth by pull-push, ``k = 25``, unprojected), as the seed's
pipeline does (section 3.4 runs before 3.5). :class:`GuidingField` takes a full position
buffer (the frame pipeline's S4 output).

Two implementations of the same equations: :class:`GuidingField` / :func:`guiding_field`
(OpenCL, float32, device resident) and :func:`guiding_field_reference` (numpy float64, the
oracle of the tests).

The OpenCL class has two paths with the same results (float32 rounding apart):

* ``impl="fused"`` (the default wherever ``k`` is an integer; any size): planar
  (structure-of-arrays) levels, 16 pixels of a row per ``float16``; the last span of a row
  whose width is not a multiple of 32 gathers its pixels one by one (clamped to the row, as
  ``guide_init``'s border) and stores only the columns in the image. The tensor build
  is fused into the first pull (level 0 is never stored as a tensor: two planes ``a^2/l2``,
  ``ab/l2`` where a 2x32 block has contour pixels, nothing elsewhere), the push into level 0
  is fused with the eigenvector (isotropic pixels recompute their neighbours' tensors, rare),
  and all levels of at most ``tiny`` x ``tiny`` pixels run in one single-work-item launch:
  ``2 L' + 3`` launches for ``L'`` levels above that size (9 at 1024^2).
* ``impl="generic"``: ``guide_init``, the interleaved generic
  :class:`~vesselvtk.render.pyramid.PullPush` (3 channels, 3 position channels) and
  ``guide_eigen``: ``2 + 2 L`` launches for ``L`` pyramid levels, any size.

``benchmarks/bench_guiding.py`` times both in the same run (1024^2 traced tree: about 0.2x
the generic wall time).
"""

from __future__ import annotations

import numpy as np

from ..camera import Camera, as_camera
from ..cl import nd_range

__all__ = ["GuidingField", "contour_pixels", "full_positions", "guiding_field",
           "guiding_field_reference"]

_BIG = 1.0e15
_ORIENT = ("contour", "normal")


# ---------------------------------------------------------------------------------------
# shared helpers
# ---------------------------------------------------------------------------------------
def _translated_vp(camera, origin):
    """View-projection of points given relative to ``origin`` (float64 4x4)."""
    vp = camera.view_projection
    if origin is None:
        return vp
    o = np.asarray(origin, float)
    tr = np.eye(4)
    tr[:3, 3] = o
    return vp @ tr


def _check(depth, normal, position, mask):
    depth = np.asarray(depth, dtype=np.float64)
    if depth.ndim != 2:
        raise ValueError(f"depth must be (H, W), got shape {depth.shape}")
    h, w = depth.shape
    normal = np.asarray(normal, dtype=np.float64).reshape(h, w, 3)
    position = np.asarray(position, dtype=np.float64).reshape(h, w, 3)
    mask = np.asarray(mask).reshape(h, w) > 0.5
    return depth, normal, position, mask


def _bbox_size(position, mask):
    p = position[mask]
    p = p[np.isfinite(p).all(-1)]
    if len(p) == 0:
        return 1.0
    return float(max(np.linalg.norm(p.max(0) - p.min(0)), 1e-12))


def full_positions(depth, mask, position, camera, *, k=25.0):
    """Positions for every pixel: the given ones where finite, the unprojected background
    reconstruction (:func:`vesselvtk.render.background.reconstruct_depth`) elsewhere.

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.testing import synthetic_depth
    >>> from vesselvtk.render.background import unproject_depth
    >>> from vesselvtk.render.guiding import full_positions
    >>> depth, mask, cam = synthetic_depth(32, 24)
    >>> pos = np.where(mask[..., None], unproject_depth(depth, cam), np.nan)
    >>> bool(np.isfinite(full_positions(depth, mask, pos, cam)).all())
    True
    """
    from .background import reconstruct_depth, unproject_depth

    depth = np.asarray(depth, float)
    mask = np.asarray(mask) > 0.5
    position = np.asarray(position, float).reshape(depth.shape + (3,))
    ok = np.isfinite(position).all(-1)
    if ok.all():
        return position.copy()
    cam = as_camera(camera, depth.shape[::-1])
    if not mask.any():
        full = np.ones(depth.shape)
    else:
        full = reconstruct_depth(depth, mask, k=k).astype(np.float64)
    bg = unproject_depth(full, cam)
    return np.where(ok[..., None], position, bg)


def _linear_depth(depth, mask, camera):
    P = camera.projection_matrix
    n = 2.0 * depth - 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        z = -(P[2, 3] - n * P[3, 3]) / (n * P[3, 2] - P[2, 2])
    return np.where(mask, z, _BIG)


def _sobel(z):
    zp = np.pad(z, 1, mode="edge")
    c = zp[1:-1, 2:] - zp[1:-1, :-2]
    gx = (zp[:-2, 2:] - zp[:-2, :-2]) + 2.0 * c + (zp[2:, 2:] - zp[2:, :-2])
    r = zp[2:, 1:-1] - zp[:-2, 1:-1]
    gy = (zp[2:, :-2] - zp[:-2, :-2]) + 2.0 * r + (zp[2:, 2:] - zp[:-2, 2:])
    return gx, gy


def contour_pixels(depth, mask, camera, *, t=0.2, bbox_size=1.0):
    """Contour pixels of step 1 (boolean (H, W)) and ``tau`` (Sobel magnitude of the linear
    eye depth over ``bbox_size``; infinite where a background pixel is among the 3 x 3, a
    silhouette), numpy float64.

    Examples
    --------
    >>> from vesselvtk.testing import synthetic_depth
    >>> from vesselvtk.render.guiding import contour_pixels
    >>> depth, mask, cam = synthetic_depth(48, 32)
    >>> c, tau = contour_pixels(depth, mask, cam, bbox_size=10.0)
    >>> bool((c <= mask).all()), bool(c.any())
    (True, True)
    """
    depth = np.asarray(depth, float)
    mask = np.asarray(mask) > 0.5
    cam = as_camera(camera, depth.shape[::-1])
    gx, gy = _sobel(_linear_depth(depth, mask, cam))
    bp = np.pad(~mask, 1, mode="edge")   # a background pixel among the 3 x 3: a silhouette
    h, w = mask.shape
    near_bg = np.zeros_like(mask)
    for dy in range(3):
        for dx in range(3):
            near_bg |= bp[dy:dy + h, dx:dx + w]
    tau = np.where(near_bg, np.inf, np.hypot(gx, gy) / float(bbox_size))
    return mask & (tau > t), tau


def _view_rays(position, camera):
    """Unit view directions at the positions (parallel cameras: the view direction)."""
    if camera.parallel_projection:
        return np.broadcast_to(camera.direction, position.shape)
    v = position - np.asarray(camera.position, float)
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)


def _screen_normals(position, normal, camera, vp):
    """2D screen normal ``z`` (unnormalised) of each pixel: the perpendicular ``(-b, a)`` of
    the image direction ``(a, b)`` of the tangent ``u = n x v`` (``v`` = view ray at ``p``),
    the exact screen-space derivative of the projection of ``p + s u`` (pixel units)."""
    w, h = camera.size
    u = np.cross(normal, _view_rays(position, camera))
    q = position @ vp[:3, :3].T + vp[:3, 3]
    qw = position @ vp[3, :3] + vp[3, 3]
    c = u @ vp[:3, :3].T
    cw = u @ vp[3, :3]
    a = w * (c[..., 0] * qw - q[..., 0] * cw)
    b = h * (c[..., 1] * qw - q[..., 1] * cw)
    return -b, a


def _eigen(T, iso):
    """Principal eigenvector field of (H, W, 3) tensors with the neighbour fallback."""
    A, B, C = T[..., 0], T[..., 1], T[..., 2]
    aniso = (A - C) ** 2 + 4 * B ** 2 > iso ** 2 * (A + C) ** 2 + 1e-30
    theta = 0.5 * np.arctan2(2 * B, A - C)
    th = theta.copy()
    ok = aniso.copy()
    h, w = ok.shape
    for dy, dx in ((0, -1), (0, 1), (-1, 0), (1, 0)):
        ys, xs = np.mgrid[0:h, 0:w]
        yy, xx = ys + dy, xs + dx
        inside = (yy >= 0) & (yy < h) & (xx >= 0) & (xx < w)
        yy, xx = np.clip(yy, 0, h - 1), np.clip(xx, 0, w - 1)
        take = ~ok & inside & aniso[yy, xx]
        th = np.where(take, theta[yy, xx], th)
        ok |= take
    th = np.where(ok, th, 0.0)
    return np.stack([np.cos(th), np.sin(th)], -1)


def _orient(e, orientation):
    if orientation == "contour":
        return np.stack([-e[..., 1], e[..., 0]], -1)
    return e


def _check_opts(t, w_f, orientation, push):
    if orientation not in _ORIENT:
        raise ValueError(f"orientation must be 'contour' or 'normal', got {orientation!r}")
    if push not in ("box", "bspline"):
        raise ValueError(f"push must be 'box' or 'bspline', got {push!r}")
    if not (np.isfinite(t) and t >= 0):
        raise ValueError(f"t must be a non-negative number, got {t!r}")
    if not (0 < w_f <= 1):
        raise ValueError(f"w_f must be in (0, 1], got {w_f!r}")


# ---------------------------------------------------------------------------------------
# numpy float64 reference
# ---------------------------------------------------------------------------------------
def guiding_field_reference(depth, normal, position, mask, camera, *, t=0.2, w_f=0.2,
                            bbox_size=None, k=1.0, push="box", eps=1e-6,
                            orientation="contour", iso=1e-4, return_tensor=False):
    """Guiding field in numpy float64: the oracle of :class:`GuidingField` (same equations,
    see the module documentation; seed section 3.5).

    Parameters and returns as :func:`guiding_field` (float64). With ``return_tensor`` also
    the reconstructed tensor (H, W, 3), the input weights (H, W) and the contour mask.

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.testing import synthetic_depth
    >>> from vesselvtk.render.background import unproject_depth
    >>> from vesselvtk.render.background import background_normals
    >>> from vesselvtk.render.guiding import guiding_field_reference
    >>> depth, mask, cam = synthetic_depth(32, 24, n_spheres=3, n_tubes=2)
    >>> pos = unproject_depth(depth, cam); nrm = background_normals(pos, cam)
    >>> f = guiding_field_reference(depth, nrm, pos, mask, cam)
    >>> f.shape, bool(np.allclose(np.linalg.norm(f, axis=-1), 1.0))
    ((24, 32, 2), True)
    """
    from .pyramid import pull_push_reference

    _check_opts(t, w_f, orientation, push)
    depth, normal, position, mask = _check(depth, normal, position, mask)
    h, w = depth.shape
    cam = as_camera(camera, (w, h))
    if bbox_size is None:
        bbox_size = _bbox_size(position, mask)
    position = full_positions(depth, mask, position, cam)
    contour, _ = contour_pixels(depth, mask, cam, t=t, bbox_size=bbox_size)
    a, b = _screen_normals(position, normal, cam, cam.view_projection)
    l2 = a * a + b * b
    contour &= l2 > 1e-30
    with np.errstate(divide="ignore", invalid="ignore"):
        T = np.where(contour[..., None], np.stack([a * a, a * b, b * b], -1) / l2[..., None],
                     0.0)
    wts = np.where(contour, float(w_f), 0.0)
    Tf, _ = pull_push_reference(T, wts, k=k, push=push, pull_h="sum", positions=position,
                                eps=eps)
    field = _orient(_eigen(Tf, iso), orientation)
    if return_tensor:
        return field, Tf, wts, contour
    return field


# ---------------------------------------------------------------------------------------
# OpenCL
# ---------------------------------------------------------------------------------------
class GuidingField:
    """Device-resident guiding field for one image size (seed section 3.5).

    Generic path: one launch builds the contour tensors (Sobel, contour test, projected
    normals), a :class:`~vesselvtk.render.pyramid.PullPush` with 3 channels and 3 position
    channels reconstructs them in place, one launch takes the principal eigenvectors. Fused
    path: the same equations in planar float16 kernels (module documentation). All buffers are
    allocated once; nothing is copied to the host by :meth:`run`.

    Parameters
    ----------
    size : (2,) tuple of int
        Image width and height ``(W, H)`` (as the tracer's ``size``).
    t : float, default: 0.2
        Contour threshold on the Sobel magnitude over the bounding-box size.
    w_f : float, default: 0.2
        Weight of the contour pixels.
    k : float, default: 1.0
        Blend exponent of the pull-push.
    push : {"box", "bspline"}, default: "box"
        Push base weights (the seed's default ``1/|A+|``, then the ``1/|p_i - p_j|^2`` factor).
    eps : float, default: 1e-6
        Added to ``|p_i - p_j|^2`` (world units squared).
    orientation : {"contour", "normal"}, default: "contour"
        Along the contours or along the projected normals (module documentation).
    mask : {"mask", "segment"}, default: "mask"
        Element type of the mask buffer: float32 (foreground where > 0.5) or int32 segment
        ids (foreground where >= 0, the tracer's ``segment`` buffer).
    iso : float, default: 1e-4
        Relative anisotropy below which a pixel takes a neighbour's vector.
    impl : {"auto", "fused", "generic"}, default: "auto"
        "fused" (needs an integer ``k`` in 1..4095) or "generic" (any ``k``); both take
        any size; "auto" takes "fused" where it applies. See the module
        documentation. The chosen path is :attr:`impl`.
    tiny : int, default: 64
        Fused path: levels of at most ``tiny`` x ``tiny`` pixels run in one launch.
    runtime : vesselvtk.cl.Runtime, optional

    Attributes
    ----------
    tensor, weight, field : pyopencl.Buffer
        ``(H, W, 3)`` reconstructed tensor, ``(H, W)`` weights, ``(H, W, 2)`` float32 result.
        The fused path writes ``tensor`` and ``weight`` only when :meth:`read_tensor` asks.

    Examples
    --------
    >>> import numpy as np, pyopencl as cl
    >>> from vesselvtk.testing import synthetic_depth
    >>> from vesselvtk.render.background import unproject_depth
    >>> from vesselvtk.render.background import background_normals
    >>> from vesselvtk.render.guiding import GuidingField
    >>> depth, mask, cam = synthetic_depth(64, 48)
    >>> pos = unproject_depth(depth, cam); nrm = background_normals(pos, cam)
    >>> gf = GuidingField((64, 48))
    >>> bufs = [gf.upload(a) for a in (depth, nrm, pos, mask)]
    >>> _ = gf.run(*bufs, cam, bbox_size=20.0)
    >>> gf.read().shape
    (48, 64, 2)
    """

    _extra_defs = ""  # kernel variants for benchmarks (C defines)

    def __init__(self, size, *, t=0.2, w_f=0.2, k=1.0, push="box", eps=1e-6,
                 orientation="contour", mask="mask", iso=1e-4, impl="auto", tiny=64,
                 runtime=None):
        import pyopencl as cl

        from vesselvtk.cl import get_runtime, kernel_source

        from .pyramid import PUSH_1D, integer_k, pyramid_shapes

        _check_opts(t, w_f, orientation, push)
        if mask not in ("mask", "segment"):
            raise ValueError(f"mask must be 'mask' or 'segment', got {mask!r}")
        if impl not in ("auto", "fused", "generic"):
            raise ValueError(f"impl must be 'auto', 'fused' or 'generic', got {impl!r}")
        self.size = (int(size[0]), int(size[1]))
        w, h = self.size
        if w < 1 or h < 1:
            raise ValueError(f"size must be positive, got {size!r}")
        self.t, self.w_f = float(t), float(w_f)
        self.k, self.push, self.eps = float(k), push, float(eps)
        self.orientation, self.mask_kind = orientation, mask
        self.rt = runtime or get_runtime()
        self.queue = self.rt.queue
        fusable = integer_k(self.k) > 0
        if impl == "fused" and not fusable:
            raise ValueError(f"impl='fused' needs an integer k in 1..4095, got k={self.k!r}")
        self.impl = "fused" if (impl == "auto" and fusable) else ("generic" if impl == "auto"
                                                                  else impl)
        defs = ("#define MASK_T int\n#define MASK16 int16\n#define FG(m) ((m) >= 0)\n"
                if mask == "segment" else
                "#define MASK_T float\n#define MASK16 float16\n#define FG(m) ((m) > 0.5f)\n")
        defs += f"#define ROTATE {int(orientation == 'contour')}\n#define ISO {float(iso)!r}f\n"
        defs += f"#define EPS {float(eps)!r}f\n" + self._extra_defs
        prg = self.rt.build(defs + kernel_source("guiding.cl"))
        self._init = self.rt.new_kernel(prg, "guide_init")
        self._eigen = self.rt.new_kernel(prg, "guide_eigen")
        self._pullpush = None
        mf = cl.mem_flags
        n = w * h
        self.tensor = cl.Buffer(self.rt.context, mf.READ_WRITE, 12 * n)
        self.weight = cl.Buffer(self.rt.context, mf.READ_WRITE, 4 * n)
        self.field = cl.Buffer(self.rt.context, mf.READ_WRITE, 8 * n)
        self.events = []
        self._last = None
        if self.impl == "fused":
            self._k_init = self.rt.new_kernel(prg, "gp_init_pull")
            self._k_pull = self.rt.new_kernel(prg, "gp_pull")
            self._k_push = self.rt.new_kernel(prg, "gp_push")
            self._k_tiny = self.rt.new_kernel(prg, "gp_tiny")
            self._k_final = self.rt.new_kernel(prg, "gp_push_eigen")
            self._ha, self._hb = (np.float32(v) for v in PUSH_1D[push])
            self._kb = np.int32(integer_k(self.k))
            # levels >= 1 in one buffer: 7 planes (w, A, B, C, px, py, pz) per level, rows
            # of pitch roundup(W_l, 32), planes rounded to 16 floats plus 32 floats of slack
            self.shapes = pyramid_shapes((h, w))
            meta = np.zeros((len(self.shapes), 8), np.int32)
            off = 0
            for lv, (hh, ww) in enumerate(self.shapes[1:], start=1):
                pitch = -(-ww // 32) * 32
                plane = -(-(pitch * hh + 32) // 16) * 16
                meta[lv, :5] = (off, pitch, ww, hh, plane)
                off += 7 * plane
            self._meta_np = meta
            self._meta = cl.Buffer(self.rt.context, mf.READ_ONLY | mf.COPY_HOST_PTR,
                                   hostbuf=meta)
            self._levels = cl.Buffer(self.rt.context, mf.READ_WRITE, 4 * off)
            self.rt.zero(self._levels, 4 * off)
            self._t01 = cl.Buffer(self.rt.context, mf.READ_WRITE, 8 * n)
            self._flag = cl.Buffer(self.rt.context, mf.READ_WRITE,
                                   4 * -(-w // 32) * self.shapes[1][0])
            nl = len(self.shapes)
            self._l0 = next((lv for lv in range(1, nl) if self.shapes[lv][0] <= tiny
                             and self.shapes[lv][1] <= tiny), nl - 1)
            self.queue.finish()

    @property
    def pullpush(self):
        """The generic :class:`~vesselvtk.render.pyramid.PullPush` of ``impl="generic"``
        (built on first use)."""
        if self._pullpush is None:
            from .pyramid import PullPush

            w, h = self.size
            self._pullpush = PullPush((h, w), 3, k=self.k, push=self.push, pull_h="sum",
                                      positions=3, eps=self.eps, runtime=self.rt)
        return self._pullpush

    def upload(self, array):
        """A new float32 (or int32 for a ``"segment"`` mask of integers) device buffer holding
        ``array`` (a convenience for tests and :func:`guiding_field`)."""
        import pyopencl as cl

        a = np.asarray(array)
        dt = np.int32 if (self.mask_kind == "segment" and a.dtype.kind in "iu") else np.float32
        a = np.ascontiguousarray(a, dtype=dt)
        return cl.Buffer(self.rt.context, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR,
                         hostbuf=a)

    def run(self, depth, normal, position, mask, camera, *, bbox_size, origin=None,
            wait=True):
        """Compute the field into :attr:`field` on the device.

        Parameters
        ----------
        depth : pyopencl.Buffer
            ``(H, W)`` float32 z-buffer depth (read on the foreground only).
        normal : pyopencl.Buffer
            ``(H, W, 3)`` float32 unit normals (read on contour pixels only).
        position : pyopencl.Buffer
            ``(H, W, 3)`` float32 positions, finite on **every** pixel (background from the
            background reconstruction), world coordinates minus ``origin``.
        mask : pyopencl.Buffer
            ``(H, W)`` float32 mask or int32 segment ids (see ``mask=``).
        camera : vesselvtk.camera.Camera or anything :func:`~vesselvtk.camera.as_camera`
            takes.
        bbox_size : float
            Size (diagonal) of the surface's bounding box, world units.
        origin : (3,) array_like, optional
            World position of the coordinate origin of ``position`` (the tracer's local
            coordinates); default: world coordinates.
        wait : bool, default: True

        Returns
        -------
        list of pyopencl.Event
        """
        w, h = self.size
        cam = as_camera(camera, self.size)
        P = cam.projection_matrix
        M = _translated_vp(cam, origin)
        f4 = np.float32
        pz = np.array([P[2, 2], P[2, 3], P[3, 2], P[3, 3]], f4)
        rows = [np.ascontiguousarray(M[r], f4) for r in (0, 1, 3)]
        o = np.zeros(3) if origin is None else np.asarray(origin, float)
        vr = (np.append(cam.direction, 0.0) if cam.parallel_projection else
              np.append(np.asarray(cam.position, float) - o, 1.0)).astype(f4)
        thr2 = f4((self.t * float(bbox_size)) ** 2)
        q = self.queue
        i32 = np.int32
        if self.impl == "fused":
            evs = self._run_fused(depth, normal, position, mask, pz, rows, vr, thr2)
        else:
            evs = [self._init(q, *nd_range((w, h)), depth, normal, position, mask, i32(w), i32(h),
                              pz, *rows, vr, thr2, f4(self.w_f), self.tensor, self.weight)]
            evs += self.pullpush.run(self.tensor, self.weight, positions=position, wait=False)
            evs.append(self._eigen(q, *nd_range((w, h)), self.tensor, i32(w), i32(h), self.field))
        if wait:
            q.finish()
        self.events = evs
        return evs

    def _final(self, position, mode):
        w, h = self.size
        i32 = np.int32
        m1 = self._meta_np[1]
        return self._k_final(self.queue, *nd_range((-(-w // 16), h)), self._levels, i32(m1[1]),
                             i32(m1[2]), i32(m1[3]), i32(m1[4]), self._t01, self._flag,
                             position, i32(w),
                             i32(h), np.float32(self.w_f), self._ha, self._hb, self._kb,
                             i32(mode), i32(self._meta_np[-1][0]), self.field, self.tensor,
                             self.weight)

    def _run_fused(self, depth, normal, position, mask, pz, rows, vr, thr2):
        """Fused planar path: 1 + (l0 - 1) + 1 + (l0 - 1) + 1 launches."""
        w, h = self.size
        q = self.queue
        i32 = np.int32
        m = self._meta_np
        nl = len(self.shapes)
        evs = [self._k_init(q, *nd_range((-(-w // 32), m[1][3])), depth, normal, position, mask,
                            i32(w), i32(h), pz, *rows, vr, thr2, np.float32(self.w_f),
                            self._t01, self._flag, self._levels, i32(m[1][1]),
                            i32(m[1][4]))]
        for lv in range(1, self._l0):
            wc, hc = m[lv + 1][2], m[lv + 1][3]
            evs.append(self._k_pull(q, *nd_range((-(-wc // 16), hc)), self._levels, self._meta,
                                    i32(lv)))
        evs.append(self._k_tiny(q, (1,), (1,), self._levels, self._meta, i32(self._l0),
                                i32(nl), self._ha, self._hb, self._kb))
        for lv in range(self._l0 - 1, 0, -1):
            wf, hf = m[lv][2], m[lv][3]
            evs.append(self._k_push(q, *nd_range((-(-wf // 16), hf)), self._levels, self._meta,
                                    i32(lv), self._ha, self._hb, self._kb))
        self._last = position
        evs.append(self._final(position, 0))
        return evs

    def read(self):
        """The last result as a numpy ``(H, W, 2)`` float32 array."""
        import pyopencl as cl

        w, h = self.size
        out = np.empty((h, w, 2), np.float32)
        cl.enqueue_copy(self.queue, out, self.field)
        return out

    def read_tensor(self):
        """The last reconstructed tensor ``(H, W, 3)`` and the weights ``(H, W)`` (float32)."""
        import pyopencl as cl

        w, h = self.size
        T = np.empty((h, w, 3), np.float32)
        W_ = np.empty((h, w), np.float32)
        if self.impl == "fused" and self._last is not None:
            # the fused path never stores the level-0 tensor: write it from the levels
            self._final(self._last, 1)
        cl.enqueue_copy(self.queue, T, self.tensor)
        cl.enqueue_copy(self.queue, W_, self.weight)
        return T, W_

    def kernel_ms(self):
        """Device time of the last :meth:`run` in milliseconds (event profiling)."""
        from vesselvtk.cl import profile_ms

        return profile_ms(*self.events)


_CACHE: dict = {}


def guiding_field(depth, normal, position, mask, camera, *, t=0.2, w_f=0.2, bbox_size=None,
                  k=1.0, push="box", eps=1e-6, orientation="contour"):
    """Screen-space guiding field of a G-buffer (OpenCL; seed section 3.5).

    Lichtenberg et al., VCBM 2019, section 3.5: contours by a Sobel filter on the depth over
    the bounding-box size (``tau > t``), the normalised screen projections of the normals
    there (weight ``w_f``), pull-push of their tensors ``z z^T`` (pull ``h = 1``, push weights
    times ``1/|p_i - p_j|^2``) and the principal eigenvector. See the module documentation.

    Parameters
    ----------
    depth : (H, W) array_like
        z-buffer depth in [0, 1] (camera order, row 0 at the bottom).
    normal : (H, W, 3) or (H*W, 3) array_like
        Unit surface normals (world); only contour pixels are read.
    position : (H, W, 3) or (H*W, 3) array_like
        World positions; non-finite (background) ones are filled by
        :func:`full_positions` (background depth reconstruction, unprojected).
    mask : (H, W) array_like
        Foreground (vessel) pixels.
    camera : vesselvtk.camera.Camera, pyvista.Camera, vtkCamera or pyvista.Plotter
    t : float, default: 0.2
        Contour threshold (fraction of the bounding-box size).
    w_f : float, default: 0.2
        Weight of contour pixels.
    bbox_size : float, optional
        Size of the surface's bounding box; default: the diagonal of the bounding box of the
        foreground positions.
    k, push, eps, orientation
        See :class:`GuidingField`.

    Returns
    -------
    (H, W, 2) float32 ndarray
        Unit 2D directions ``(x right, y up)`` for every pixel, foreground and background,
        sign arbitrary.

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.testing import synthetic_depth
    >>> from vesselvtk.render.background import unproject_depth
    >>> from vesselvtk.render.background import background_normals
    >>> from vesselvtk.render.guiding import guiding_field
    >>> depth, mask, cam = synthetic_depth(64, 48)
    >>> pos = unproject_depth(depth, cam); nrm = background_normals(pos, cam)
    >>> f = guiding_field(depth, nrm, pos, mask, cam)
    >>> f.shape, f.dtype, bool(np.allclose(np.linalg.norm(f, axis=-1), 1, atol=1e-5))
    ((48, 64, 2), dtype('float32'), True)
    """
    depth, normal, position, mask = _check(depth, normal, position, mask)
    h, w = depth.shape
    cam = as_camera(camera, (w, h))
    if bbox_size is None:
        bbox_size = _bbox_size(position, mask)
    position = full_positions(depth, mask, position, cam)
    key = ((w, h), float(t), float(w_f), float(k), push, float(eps), orientation)
    gf = _CACHE.get(key)
    if gf is None:
        if len(_CACHE) > 8:
            _CACHE.clear()
        gf = _CACHE[key] = GuidingField((w, h), t=t, w_f=w_f, k=k, push=push, eps=eps,
                                        orientation=orientation)
    bufs = [gf.upload(np.where(np.isfinite(a), a, 0.0)) for a in
            (depth, normal, position, mask.astype(np.float32))]
    gf.run(*bufs, cam, bbox_size=bbox_size)
    return gf.read()
