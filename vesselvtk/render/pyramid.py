"""Generic pull-push pyramid (S4): scattered-data reconstruction of images with weights.

Implements the pull-push algorithm of Gortler et al. (1996, "The Lumigraph", SIGGRAPH) with
the neighbourhood topology and bi-quadratic B-spline push of Marroquim, Kraus & Cavalcanti
(2007, "Efficient Point-Based Rendering Using Image Reconstruction", SPBG) as used by the seed
paper (Lichtenberg, Krayer, Hansen, Mueller, Lawonn, VCBM 2019, section 3.3, Eqs. 4-9), with
the filter normalisation made explicit as Kraus (2009, "The Pull-Push Algorithm Revisited",
GRAPP) asks for.

Equations (``w`` is always clamped to [0, 1] before it is used, the clamped weight is what
each level stores):

* Pull (Eqs. 4-5), coarse pixel ``i`` from its 2x2 children ``A-``::

      w_i = sum_j h w_j             g_i = sum_j h w_j g_j / sum_j h w_j

  with ``h = 1`` (``pull_h="sum"``, Gortler-style summation, then ``min(w, 1)``) or
  ``h = 1 / |A-|`` (``pull_h="mean"``).
* Push (Eqs. 6-7), fine pixel ``i`` from its 4 nearest coarse pixels ``A+`` = ``P``,
  ``P + (sx, 0)``, ``P + (0, sy)``, ``P + (sx, sy)`` (``P = (x // 2, y // 2)``, ``sx = +1`` for
  odd ``x``, else ``-1``)::

      w^_i = sum_j h_j w_j          g^_i = sum_j h_j w_j g_j / sum_j h_j w_j

  with box weights ``h = 1/4`` (``push="box"``) or the bi-quadratic B-spline weights
  ``9/16, 3/16, 3/16, 1/16`` (``push="bspline"``; the tensor product of the 1D weights
  (3/4, 1/4), i.e. bilinear interpolation of the coarse level at the fine pixel centre).
* Blend (Eqs. 8-9, with the seed's Eq. 9 typo corrected, pitfall P2)::

      alpha = 1 - (1 - w_i)^k
      g_i <- (1 - alpha) g^_i + alpha g_i   (evaluated as g^_i + alpha (g_i - g^_i))
      w_i <- (1 - alpha) w^_i + alpha w_i

  Evaluated as ``g^ + alpha (g - g^)`` (``g`` itself where ``alpha = 1``), which is the same
  value but keeps a constant field constant and a pixel with ``w = 1`` unchanged, bit for bit
  (the weighted means divide, so a constant that is a power of two passes every level
  exactly; other constants are off by at most a few units in the last place).

  Note: with ``pull_h="sum"`` and binary input weights (0 or 1) every pulled weight is 0 or 1,
  so ``alpha`` is 0 or 1 whatever ``k`` is: ``k`` only matters with fractional weights or with
  ``pull_h="mean"`` (which the background reconstruction of the seed's Fig. 5 needs).

Pull normalisation (pitfall P3). The division in Eq. 5 makes ``g`` a weighted mean whatever
the scale of ``h``, but the confidence ``w`` depends on it. With ``h = 1/|A-|`` sparse data
loses confidence by a factor of up to 4 per level, the top weight equals the coverage
fraction and the weights never reach 1. With ``h = 1`` any coarse pixel that covers data gets
``w -> 1`` within a few levels, which is what the seed states ("after the PPA has run, the
weight of each pixel reaches 1") and what its guiding field uses. The default is therefore
``pull_h="sum"``.

Sizes that are not powers of two. Level ``l + 1`` has ``ceil(H_l / 2) x ceil(W_l / 2)``
pixels, down to 1x1; coarse pixel ``(X, Y)`` has the children ``(2X + a, 2Y + b)`` that lie in
the finer image. Neighbours (children in the pull, coarse pixels in the push) that fall outside
their image are dropped and the remaining ``h`` renormalised to the same total
(``pull_h="mean"`` divides by the number of children present; the push weights are divided
by their in-image sum). No padding is allocated.

Per-neighbour weight factor (hook for the guiding field and the SSP). With ``positions``
(an ``(H, W, P)`` array, e.g. the reconstructed 3D positions), every level also carries the
plain mean position of its in-image children, and the push weights become
``h_j * f(|p_i - p_j|^2)`` with the default ``f(d2) = 1 / (d2 + eps)``. The factor changes the
mix of the coarse neighbours, not the confidence: ``w^_i`` is divided by ``sum_j h_j f_j`` so it
stays in [0, 1]. On the device the factor is a C macro ``FACTOR(d2)`` compiled into a kernel
variant (``factor=`` of :class:`PullPush` takes another C expression of ``d2`` and ``EPS``);
a later pass plugs in by handing a position buffer to :meth:`PullPush.run`.

Two implementations of the same equations:

* :func:`pull_push` / :class:`PullPush`: OpenCL (float32), the device-resident class keeps every
  level on the device, enqueues all levels back to back and finishes once.
* :func:`pull_push_reference`: numpy float64, plain loop over levels, vectorised per level; the
  oracle of the tests.
"""

from __future__ import annotations

import numpy as np

from ..cl import nd_range

__all__ = ["PullPush", "pull_push", "pull_push_reference", "pyramid_shapes", "PUSH_1D", "integer_k"]

# the 1D weights (near, far coarse pixel) of the push filters: bi-quadratic B-spline, box
PUSH_1D = {"bspline": (0.75, 0.25), "box": (0.5, 0.5)}
_PULL_H = ("sum", "mean")


def pyramid_shapes(shape):
    """Level shapes ``(H, W)`` from the base level down to 1x1.

    Examples
    --------
    >>> from vesselvtk.render.pyramid import pyramid_shapes
    >>> pyramid_shapes((5, 3))
    [(5, 3), (3, 2), (2, 1), (1, 1)]
    """
    h, w = int(shape[0]), int(shape[1])
    if h < 1 or w < 1:
        raise ValueError(f"image shape must be at least 1x1, got {shape!r}")
    out = [(h, w)]
    while (h, w) != (1, 1):
        h, w = (h + 1) // 2, (w + 1) // 2
        out.append((h, w))
    return out


def _check_params(k, push, pull_h):
    if push not in PUSH_1D:
        raise ValueError(f"push must be 'bspline' or 'box', got {push!r}")
    if pull_h not in _PULL_H:
        raise ValueError(f"pull_h must be 'sum' or 'mean', got {pull_h!r}")
    k = float(k)
    if not np.isfinite(k) or k <= 0:
        raise ValueError(f"k must be a positive number, got {k!r}")
    return k


def _check_shapes(values, weights):
    if values.ndim not in (2, 3):
        raise ValueError(f"values must be (H, W) or (H, W, C), got shape {values.shape}")
    if weights.shape != values.shape[:2]:
        raise ValueError(f"weights must have shape {values.shape[:2]} (that of values' first "
                         f"two axes), got {weights.shape}")


def _as_inputs(values, weights, dtype):
    values = np.asarray(values)
    weights = np.asarray(weights)
    _check_shapes(values, weights)
    scalar = values.ndim == 2
    g = values.reshape(values.shape[:2] + (-1,)).astype(dtype, copy=True)
    w = np.clip(np.nan_to_num(weights.astype(dtype, copy=True), nan=0.0), 0.0, 1.0)
    g[w <= 0] = 0.0  # values under zero weight are never used (NaN allowed there)
    return g, w, scalar


# ---------------------------------------------------------------------------------------
# numpy float64 reference
# ---------------------------------------------------------------------------------------
def _pull_level(g, w, pos, pull_h):
    """One pull step (Eqs. 4-5) with out-of-image children dropped."""
    h, wd = w.shape
    hc, wc = (h + 1) // 2, (wd + 1) // 2
    C = g.shape[2]
    wp = np.zeros((2 * hc, 2 * wc))
    wp[:h, :wd] = w
    gp = np.zeros((2 * hc, 2 * wc, C))
    gp[:h, :wd] = g * w[..., None]
    sw = wp.reshape(hc, 2, wc, 2).sum(axis=(1, 3))
    sg = gp.reshape(hc, 2, wc, 2, C).sum(axis=(1, 3))
    present = np.zeros((2 * hc, 2 * wc))
    present[:h, :wd] = 1.0
    count = present.reshape(hc, 2, wc, 2).sum(axis=(1, 3))
    with np.errstate(invalid="ignore", divide="ignore"):
        gc = np.where(sw[..., None] > 0, sg / sw[..., None], 0.0)
    wc_ = sw if pull_h == "sum" else sw / count
    pc = None
    if pos is not None:
        pp = np.zeros((2 * hc, 2 * wc, pos.shape[2]))
        pp[:h, :wd] = pos
        pc = pp.reshape(hc, 2, wc, 2, -1).sum(axis=(1, 3)) / count[..., None]
    return gc, np.clip(wc_, 0.0, 1.0), pc


def _push_axis(n_fine, n_coarse, push):
    """Per fine index: parent, neighbour and their renormalised 1D weights."""
    a, b = PUSH_1D[push]
    x = np.arange(n_fine)
    parent = x // 2
    nb = parent + np.where(x % 2 == 1, 1, -1)
    inside = (nb >= 0) & (nb < n_coarse)
    ha = np.where(inside, a, 1.0)
    hb = np.where(inside, b, 0.0)
    tot = ha + hb
    return parent, np.clip(nb, 0, n_coarse - 1), ha / tot, hb / tot


def _push_level(gc, wc, pc, g, w, pos, k, push, eps):
    """Push (Eqs. 6-7) from the blended coarse level into the pulled fine level, then
    blend (Eqs. 8-9, corrected)."""
    h, wd = w.shape
    hc, wdc = wc.shape
    px, nx, hpx, hnx = _push_axis(wd, wdc, push)
    py, ny, hpy, hny = _push_axis(h, hc, push)
    num = np.zeros(g.shape)
    den = np.zeros(w.shape)
    hsum = np.zeros(w.shape)
    for yy, hy in ((py, hpy), (ny, hny)):
        for xx, hx in ((px, hpx), (nx, hnx)):
            hj = hy[:, None] * hx[None, :]
            if pc is not None:
                d = pos - pc[yy[:, None], xx[None, :]]
                hj = hj / (np.einsum("ijc,ijc->ij", d, d) + eps)
            wj = wc[yy[:, None], xx[None, :]]
            hw = hj * wj
            hsum += hj
            den += hw
            num += hw[..., None] * gc[yy[:, None], xx[None, :]]
    with np.errstate(invalid="ignore", divide="ignore"):
        ghat = np.where(den[..., None] > 0, num / den[..., None], 0.0)
    what = den / hsum
    alpha = 1.0 - (1.0 - w) ** k
    a = alpha[..., None]
    g_new = np.where(a >= 1.0, g, ghat + a * (g - ghat))  # alpha = 1 keeps g exactly
    w_new = what + alpha * (w - what)
    return g_new, np.clip(w_new, 0.0, 1.0)


def pull_push_reference(values, weights, k=1.0, push="bspline", pull_h="sum", *,
                        positions=None, eps=1e-6):
    """Pull-push in numpy float64: the oracle of the OpenCL version (same equations).

    Parameters and returns as :func:`pull_push` (float64 arrays).

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.render.pyramid import pull_push_reference
    >>> g = np.zeros((4, 4)); w = np.zeros((4, 4)); g[1, 2] = 3.0; w[1, 2] = 1.0
    >>> out, wout = pull_push_reference(g, w)
    >>> np.allclose(out, 3.0), bool(wout.min() == 1.0)
    (True, True)
    """
    k = _check_params(k, push, pull_h)
    g, w, scalar = _as_inputs(values, weights, np.float64)
    pos = None
    if positions is not None:
        pos = np.asarray(positions, dtype=np.float64)
        pos = pos.reshape(pos.shape[:2] + (-1,))
        if pos.shape[:2] != w.shape:
            raise ValueError(f"positions must have shape {w.shape} + (P,), got {pos.shape}")
    levels = [(g, w, pos)]
    for _ in pyramid_shapes(w.shape)[1:]:
        levels.append(_pull_level(*levels[-1], pull_h))
    gc, wc, pc = levels[-1]
    for gf, wf, pf in reversed(levels[:-1]):
        gc, wc = _push_level(gc, wc, pc, gf, wf, pf, k, push, eps)
        pc = pf
    return (gc[..., 0] if scalar else gc), wc


# ---------------------------------------------------------------------------------------
# OpenCL
# ---------------------------------------------------------------------------------------
def integer_k(k) -> int:
    """``k`` as the integer the kernels raise ``1 - w`` to by unrolled squaring at run time
    (1..4095), else 0 (a real power instead)."""
    return int(k) if float(k).is_integer() and 1 <= k <= 4095 else 0



class PullPush:
    """Device-resident pull-push pyramid for one image shape and channel count.

    Every level's buffers are allocated once and reused for each :meth:`run`; the levels are
    enqueued back to back (one pull and one push launch per level) and the queue is finished
    once. Nothing is copied to the host.

    Parameters
    ----------
    shape : (2,) tuple of int
        Image height and width ``(H, W)`` (numpy order; row 0 is VTK's bottom row, which does
        not matter here).
    channels : int, default: 1
        ``C``: 1 for scalars (depth), 2 or more for vectors, 3 for a symmetric 2x2 tensor
        ``(a, b, c)`` of ``[[a, b], [b, c]]`` (the tensor is reconstructed component-wise).
    k : float, default: 1.0
        Blend exponent of Eq. 8: ``alpha = 1 - (1 - w)^k``. ``k = 1`` is Gortler's blend; a larger
        ``k`` trusts local data more (the seed uses 25 for the background). Integer ``k`` up to
        4095 is a run-time argument (unrolled squaring); any other ``k`` compiles a variant
        with ``powf``.
    push : {"bspline", "box"}, default: "bspline"
        Push weights over ``A+``: bi-quadratic B-spline ``(9, 3, 3, 1) / 16`` or box ``1/4``.
    pull_h : {"sum", "mean"}, default: "sum"
        Pull weight ``h``: ``1`` (then ``min(w, 1)``; weights reach 1 everywhere, pitfall P3) or
        ``1/|A-|``.
    positions : int, default: 0
        ``P`` > 0 builds the kernel variant with a per-neighbour push factor: :meth:`run` then
        needs a ``(H, W, P)`` float32 position buffer, every level carries mean positions and the
        push weights are multiplied by ``FACTOR(d2)``, ``d2 = |p_i - p_j|^2``.
    factor : str, default: "1.0f / (d2 + EPS)"
        C expression of ``d2`` and ``EPS`` (only with ``positions``).
    eps : float, default: 1e-6
        ``EPS`` of the factor.
    runtime : vesselvtk.cl.Runtime, optional
        Default: :func:`vesselvtk.cl.get_runtime`.

    Examples
    --------
    >>> import numpy as np, pyopencl as cl
    >>> from vesselvtk.render.pyramid import PullPush
    >>> pp = PullPush((64, 64), channels=1, k=25)                       # doctest: +SKIP
    >>> depth = cl.array.to_device(pp.queue, np.ones((64, 64), np.float32))  # doctest: +SKIP
    >>> mask = cl.array.to_device(pp.queue, np.zeros((64, 64), np.float32))  # doctest: +SKIP
    >>> pp.run(depth.data, mask.data)        # in place; returns the profiling events  # doctest: +SKIP
    """

    def __init__(self, shape, channels=1, *, k=1.0, push="bspline", pull_h="sum",
                 positions=0, factor="1.0f / (d2 + EPS)", eps=1e-6, runtime=None):
        import pyopencl as cl

        from vesselvtk.cl import get_runtime, kernel_source

        self.k = _check_params(k, push, pull_h)
        self.push, self.pull_h = push, pull_h
        self.channels = int(channels)
        self.npos = int(positions)
        if self.channels < 1 or self.npos < 0:
            raise ValueError("channels must be >= 1 and positions >= 0")
        self.shapes = pyramid_shapes(shape)
        self.shape = self.shapes[0]
        self.rt = runtime or get_runtime()
        self.queue = self.rt.queue
        self._ha, self._hb = (np.float32(v) for v in PUSH_1D[push])
        self._mean = np.int32(pull_h == "mean")
        self._kb = np.int32(integer_k(self.k))
        # one program per (C, NPOS, factor, eps); k and the modes are run-time arguments
        defs = [f"#define C {self.channels}\n", f"#define NPOS {self.npos}\n"]
        if self.npos:
            defs += [f"#define EPS {float(eps)!r}f\n", f"#define FACTOR(d2) ({factor})\n"]
        if not self._kb:
            defs.append(f"#define POW_K(r, x) {{ r = (x) > 0.0f ? "
                        f"__builtin_powf((x), {self.k!r}f) : 0.0f; }}\n")
        self._src = "".join(defs) + kernel_source("pullpush.cl")
        prg = self.rt.build(self._src)
        self._pull = self.rt.new_kernel(prg, "pull")
        self._push = self.rt.new_kernel(prg, "push")
        # explicit float16 kernels for scalar images (rows a multiple of 16 or 32 wide)
        self._vec = self.channels == 1 and self.npos == 0 and bool(self._kb)
        if self._vec:
            self._pull16 = self.rt.new_kernel(prg, "pull16")
            self._push16 = self.rt.new_kernel(prg, "push16")
        mf = cl.mem_flags
        ctx = self.rt.context
        f4 = np.dtype(np.float32).itemsize
        self._g, self._w, self._p = [None], [None], [None]
        for hh, ww in self.shapes[1:]:
            n = hh * ww
            self._g.append(cl.Buffer(ctx, mf.READ_WRITE, n * self.channels * f4))
            self._w.append(cl.Buffer(ctx, mf.READ_WRITE, n * f4))
            self._p.append(cl.Buffer(ctx, mf.READ_WRITE, n * max(self.npos, 1) * f4))
        self._dummy = cl.Buffer(ctx, mf.READ_WRITE, 4 * f4)
        self.events = []

    def reads_float64(self) -> bool:
        """Whether :meth:`run` can take float64 level-0 buffers (``input_dtype=np.float64``):
        scalar images whose width is a multiple of 32, on a device with ``cl_khr_fp64``."""
        return (self._vec and len(self.shapes) > 1 and self.shapes[0][1] % 32 == 0
                and "cl_khr_fp64" in self.rt.device.extensions)

    def _level0_kernels(self, input_dtype):
        """(pull16, push16) reading the level-0 buffers as ``input_dtype``."""
        if np.dtype(input_dtype) == np.float32:
            return self._pull16, self._push16
        if not self.reads_float64():
            raise ValueError("float64 input buffers need a scalar image with a width that is "
                             "a multiple of 32 on a device with cl_khr_fp64")
        if getattr(self, "_k64", None) is None:
            prg = self.rt.build("#define VV_IN_DOUBLE\n" + self._src)
            self._k64 = (self.rt.new_kernel(prg, "pull16"), self.rt.new_kernel(prg, "push16"))
        return self._k64

    def run(self, values, weights, out_values=None, out_weights=None, positions=None,
            wait=True, input_dtype=np.float32):
        """Reconstruct on the device.

        Parameters
        ----------
        values : pyopencl.Buffer
            ``(H, W, C)`` float32 (or ``input_dtype``), C-contiguous. Values under zero
            weight are ignored (their content may be anything finite or not).
        weights : pyopencl.Buffer
            ``(H, W)`` float32 (or ``input_dtype``), clamped to [0, 1] on use.
        out_values, out_weights : pyopencl.Buffer, optional
            Where the result goes; default: in place (``values`` and ``weights``).
        positions : pyopencl.Buffer, optional
            ``(H, W, P)`` float32, required when the object was built with ``positions=P``.
        wait : bool, default: True
            Finish the queue before returning.
        input_dtype : numpy dtype, default: float32
            ``np.float64``: ``values`` and ``weights`` hold float64 (only where
            :meth:`reads_float64`; the level-0 kernels convert in their lanes).

        Returns
        -------
        list of pyopencl.Event
            One event per launch (pull levels, then push levels), for
            :func:`vesselvtk.cl.profile_ms`.
        """
        pull0, push0 = self._level0_kernels(input_dtype) if self._vec else (None, None)
        if self.npos and positions is None:
            raise ValueError(f"this PullPush was built with positions={self.npos}: "
                             "pass a position buffer")
        out_values = values if out_values is None else out_values
        out_weights = weights if out_weights is None else out_weights
        i32 = np.int32
        q = self.queue
        g = [values] + self._g[1:]
        w = [weights] + self._w[1:]
        p = [positions if positions is not None else self._dummy] + self._p[1:]
        evs = []
        n = len(self.shapes)
        for lv in range(n - 1):
            hf, wf = self.shapes[lv]
            hc, wc = self.shapes[lv + 1]
            if self._vec and wf % 32 == 0:
                k16 = pull0 if lv == 0 else self._pull16
                evs.append(k16(q, *nd_range((wc // 16, hc)), g[lv], w[lv], i32(wf),
                                        i32(hf), g[lv + 1], w[lv + 1], i32(wc), self._mean))
                continue
            evs.append(self._pull(q, *nd_range((wc, hc)), g[lv], w[lv], p[lv], i32(wf), i32(hf),
                                  g[lv + 1], w[lv + 1], p[lv + 1], i32(wc), self._mean))
        for lv in range(n - 2, -1, -1):
            hf, wf = self.shapes[lv]
            hc, wc = self.shapes[lv + 1]
            go = out_values if lv == 0 else g[lv]
            wo = out_weights if lv == 0 else w[lv]
            if self._vec and wf % 16 == 0:
                k16 = push0 if lv == 0 else self._push16
                evs.append(k16(q, *nd_range((wf // 16, hf)), g[lv + 1], w[lv + 1],
                                        i32(wc), i32(hc), g[lv], w[lv], go, wo, i32(wf), i32(hf),
                                        self._ha, self._hb, self._kb))
                continue
            evs.append(self._push(q, *nd_range((wf, hf)), g[lv + 1], w[lv + 1], p[lv + 1],
                                  i32(wc), i32(hc), g[lv], w[lv], p[lv], go, wo, i32(wf), i32(hf),
                                  self._ha, self._hb, self._kb))
        if n == 1:  # a 1x1 image: nothing to reconstruct; the pixel as the reference's
            # inputs take it (as every pull reads its pixels)
            import pyopencl as cl
            v = np.empty((1, 1, self.channels), np.float32)
            wt = np.empty((1, 1), np.float32)
            cl.enqueue_copy(q, v, values)
            cl.enqueue_copy(q, wt, weights)
            v, wt, _ = _as_inputs(v, wt, np.float32)
            evs.append(cl.enqueue_copy(q, out_values, v))
            evs.append(cl.enqueue_copy(q, out_weights, wt))
        if wait:
            q.finish()
        self.events = evs
        return evs

    def output_pool(self):
        """The :class:`~vesselvtk.cl.OutputPool` of :func:`pull_push`'s results (values,
        weights) for this shape: reused once the caller dropped earlier results."""
        if getattr(self, "_pool", None) is None:
            from vesselvtk.cl import OutputPool
            h, w = self.shapes[0]
            self._pool = OutputPool(self.rt, [("values", np.float32, (h, w, self.channels)),
                                              ("weights", np.float32, (h, w))])
        return self._pool

    def io_buffers(self):
        """Device buffers (values, weights, positions or None) of this pyramid's shape for
        one-shot callers (:func:`pull_push`), allocated on first use and kept."""
        if getattr(self, "_io", None) is None:
            import pyopencl as cl
            h, w = self.shapes[0]
            mf = cl.mem_flags
            ctx = self.rt.context
            self._io = (cl.Buffer(ctx, mf.READ_WRITE, 4 * h * w * self.channels),
                        cl.Buffer(ctx, mf.READ_WRITE, 4 * h * w),
                        cl.Buffer(ctx, mf.READ_ONLY, 4 * h * w * self.npos) if self.npos
                        else None)
        return self._io

    def kernel_ms(self):
        """Device time of the last :meth:`run`, in milliseconds (event profiling)."""
        from vesselvtk.cl import profile_ms

        return profile_ms(*self.events)


_CACHE: dict = {}


def _cached(shape, channels, k, push, pull_h, npos, eps):
    key = (tuple(shape), channels, float(k), push, pull_h, npos, float(eps))
    pp = _CACHE.get(key)
    if pp is None:
        if len(_CACHE) > 8:
            _CACHE.clear()
        pp = PullPush(shape, channels, k=k, push=push, pull_h=pull_h, positions=npos, eps=eps)
        _CACHE[key] = pp
    return pp


def pull_push(values, weights, k: float = 1.0, push: str = "bspline", pull_h: str = "sum", *,
              positions=None, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Fill an image from weighted samples by pull-push (OpenCL, float32).

    Gortler et al. 1996 (pull-push), Marroquim, Kraus & Cavalcanti 2007 (neighbourhoods ``A-``,
    ``A+`` and the bi-quadratic B-spline push), Kraus 2009 (filter normalisation), as in the seed
    paper (Lichtenberg et al., VCBM 2019, section 3.3, Eqs. 4-9, with Eq. 9 corrected). See the
    module documentation for the equations, borders and the position hook.

    Parameters
    ----------
    values : (H, W) or (H, W, C) array_like
        ``g``: scalars, vectors, or symmetric 2x2 tensors as 3 channels.
    weights : (H, W) array_like
        ``w``: per-pixel confidence, clamped to [0, 1]; 0 = no data (value ignored).
    k : float, default: 1.0
        Blend exponent: ``alpha = 1 - (1 - w)^k``. Pixels with ``w = 1`` keep their value
        exactly for any ``k``; larger ``k`` keeps the fill closer to nearby data.
    push : {"bspline", "box"}, default: "bspline"
        Push weights ``h`` over ``A+``: ``(9, 3, 3, 1) / 16`` or ``1/4`` each.
    pull_h : {"sum", "mean"}, default: "sum"
        Pull weights ``h`` over ``A-``: ``1`` (Gortler) or ``1/|A-|``. "sum" is the default because
        only then do the weights reach 1 everywhere, as the seed states (pitfall P3).
    positions : (H, W, P) array_like, optional
        Turns on the per-neighbour push factor ``1 / (|p_i - p_j|^2 + eps)``.
    eps : float, default: 1e-6

    Returns
    -------
    values : ndarray, float32, same shape as ``values``
    weights : ndarray, float32, (H, W)

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.render.pyramid import pull_push
    >>> g = np.zeros((37, 53)); w = np.zeros((37, 53))
    >>> g[10, 20], w[10, 20] = 2.5, 1.0
    >>> out, wout = pull_push(g, w, k=25)
    >>> bool(np.allclose(out, 2.5)), bool(np.allclose(wout, 1.0))
    (True, True)
    """
    import pyopencl as cl

    # The kernels clamp the weights to [0, 1] (NaN counts as 0) and never read a value
    # under zero weight, so the host only converts to float32, in the same pass that writes
    # the mapped device buffer; the outputs are device buffers handed out mapped and reused
    # once the caller has dropped them (on a CPU device: no copy, no fresh memory).
    values = np.asarray(values)
    weights = np.asarray(weights)
    _check_shapes(values, weights)
    scalar = values.ndim == 2
    shape = values.shape[:2] + (1 if scalar else values.shape[2],)
    npos = 0
    if positions is not None:
        positions = np.asarray(positions)
        if positions.shape[:2] != weights.shape:
            raise ValueError(f"positions must have shape {weights.shape} + (P,), got "
                             f"{positions.shape}")
        npos = int(np.prod(positions.shape[2:], dtype=int)) if positions.ndim > 2 else 1
    pp = _cached(weights.shape, shape[2], k, push, pull_h, npos, eps)
    q, mp, mf = pp.queue, cl.map_flags, cl.mem_flags
    # float32 inputs, and float64 ones where the level-0 kernels read doubles, are read by
    # the kernels where they lie (USE_HOST_PTR); the others are converted into the mapped
    # device buffers
    f64 = np.dtype(np.float64)
    direct = None
    for dt in (np.dtype(np.float32), f64):
        if (values.dtype == dt and weights.dtype == dt and not npos
                and (dt != f64 or pp.reads_float64())):
            direct = dt
    if direct is not None:
        held = [np.ascontiguousarray(values), np.ascontiguousarray(weights)]
        gbuf, wbuf = (cl.Buffer(pp.rt.context, mf.READ_ONLY | mf.USE_HOST_PTR, hostbuf=a)
                      for a in held)
        pbuf = None
    else:
        gbuf, wbuf, pbuf = pp.io_buffers()
        for buf, arr, shp in ((gbuf, values, shape), (wbuf, weights, weights.shape)) + \
                (((pbuf, positions, weights.shape + (npos,)),) if npos else ()):
            dst, _ = cl.enqueue_map_buffer(q, buf, mp.WRITE_INVALIDATE_REGION, 0, shp,
                                           np.dtype(np.float32), is_blocking=True)
            np.copyto(dst, np.reshape(arr, shp), casting="unsafe")
            del dst                                                     # unmap
    pool = pp.output_pool()
    out = pool.acquire()
    evs = pp.run(gbuf, wbuf, out["values"], out["weights"], positions=pbuf if npos else None,
                 wait=False, input_dtype=direct or np.float32)
    res = pool.hand_out(out, wait_for=evs[-1:])   # finishes: `held` may go now
    g, w = res["values"], res["weights"]
    return (g[..., 0] if scalar else g), w
