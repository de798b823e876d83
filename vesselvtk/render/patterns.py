"""Grid lines, stipples and hatching from a screen-space parameterization (U, V).

The structure grid of Son, Lee, Kang, Lee ("Structure grid for directional stippling",
Graphical Models 73, 2011) drawn per pixel, as the seed paper (Lichtenberg et al., VCBM 2019,
section 5) uses its (U, V) from sections 3.6-3.7 (:mod:`vesselvtk.render.ssp`):

* distance to the nearest grid line in pixels: ``dU = |fract(U + 1/2) - 1/2| / |grad U|`` with
  ``grad U`` from wrapped one-sided differences, sign-aligned by the guide (periods per
  pixel); likewise ``dV``;
* cell size ``c = 1 / sqrt(|grad U| |grad V|)`` pixels, target brightness ``b`` in [0, 1];
* stipple: a dot of radius ``r = c sqrt((1 - b) / pi)`` at each grid intersection (dot area =
  darkness); once dots would touch (``r > c / 2``) cross-hatching of width ``c (1 - sqrt b)``;
* hatch: lines along V (across U) of width ``c (1 - b)``, cross-hatching with width
  ``c (1 - sqrt b)`` for tones darker than ``cross_below``;
* grid: both line sets at a constant width;
* everything anti-aliased with a smoothstep over about one pixel, and drawn only where
  ``where`` is true (e.g. vessels closer than 15 mm to a tumour, as in the seed paper).

numpy only: about 30-60 ms at 512^2 on this machine (see ``benchmarks/bench_frame.py``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["pattern_ink", "apply_pattern", "STYLES"]

STYLES = ("grid", "stipple", "hatch")


def _smoothstep(e0, e1, x):
    t = np.clip((x - e0) / np.maximum(e1 - e0, 1e-12), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _grad(F, guide=None):
    """|grad F| in periods per pixel from wrapped differences: the smaller one-sided one
    inside, the one there is at borders. With ``guide`` ((H, W, 2), the guiding field the
    parameterization used), a neighbour whose guide points against the pixel's counts as -F
    (its phase is conjugated, pitfall P5), so fold lines of the sign do not break it."""
    F = np.asarray(F, np.float64)
    G = None if guide is None else np.asarray(guide, np.float64)

    def diffs(axis):
        lo = (slice(None), slice(None, -1)) if axis == 1 else (slice(None, -1), slice(None))
        hi = (slice(None), slice(1, None)) if axis == 1 else (slice(1, None), slice(None))
        if G is None:
            fwd = F[hi] - F[lo]   # F[i+1] - F[i], seen from i
            bwd = fwd             # F[i+1] - F[i], seen from i + 1
        else:
            flip = np.einsum("ijc,ijc->ij", G[hi], G[lo]) < 0
            fwd = np.where(flip, -F[hi], F[hi]) - F[lo]
            bwd = F[hi] - np.where(flip, -F[lo], F[lo])
        return (fwd + 0.5) % 1.0 - 0.5, (bwd + 0.5) % 1.0 - 0.5

    gx = np.zeros_like(F)
    gy = np.zeros_like(F)
    if F.shape[1] > 1:
        f, b = diffs(1)  # f[:, i]: forward difference at i; b[:, i]: backward one at i + 1
        gx[:, 1:-1] = np.where(np.abs(f[:, 1:]) < np.abs(b[:, :-1]), f[:, 1:], b[:, :-1])
        gx[:, 0], gx[:, -1] = f[:, 0], b[:, -1]
    if F.shape[0] > 1:
        f, b = diffs(0)
        gy[1:-1, :] = np.where(np.abs(f[1:, :]) < np.abs(b[:-1, :]), f[1:, :], b[:-1, :])
        gy[0, :], gy[-1, :] = f[0, :], b[-1, :]
    return np.hypot(gx, gy)


def pattern_ink(U, V, brightness=0.5, *, style="stipple", where=None, line_width=1.0,
                cross_below=0.5, min_cell=3.0, guide=None):
    """Ink coverage in [0, 1] of a grid, stipple or hatch pattern from (U, V).

    Son et al. 2011 structure-grid primitives per pixel (see the module documentation), on the
    parameterization of Lichtenberg et al., VCBM 2019, sections 3.6-3.7 (after LSHL18 and
    Knoeppel et al. 2015).

    Parameters
    ----------
    U, V : (H, W) array_like
        Coordinates in periods (any offset; only ``fract`` matters).
    brightness : float or (H, W) array_like, default: 0.5
        Target brightness ``b`` (1 = white, no ink).
    style : {"grid", "stipple", "hatch"}, default: "stipple"
    where : (H, W) bool array_like, optional
        Where the pattern is drawn (default everywhere).
    line_width : float, default: 1.0
        Grid line width in pixels (``style="grid"``).
    cross_below : float, default: 0.5
        Hatching: brightness below which the second line set is added.
    min_cell : float, default: 3.0
        Cells smaller than this many pixels fade out (their pattern would alias).
    guide : (H, W, 2) array_like, optional
        The guiding field the parameterization used: where two neighbours' guides point
        against each other, the neighbour's U, V count negated in the gradients (its phase
        was conjugated, pitfall P5). Without it a fold line of the guide's sign gets wrong
        cell sizes on about 1 % of a tree's pixels.

    Returns
    -------
    (H, W) float ndarray
        0 = paper, 1 = full ink.

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.render.patterns import pattern_ink
    >>> yy, xx = np.mgrid[0:64, 0:64] / 16.0          # 16 px cells
    >>> ink = pattern_ink(xx, yy, 0.8, style="stipple")
    >>> abs(float(ink.mean()) - 0.2) < 0.03           # dot area = darkness
    True
    """
    if style not in STYLES:
        raise ValueError(f"style must be one of {STYLES}, got {style!r}")
    U = np.asarray(U, np.float64)
    V = np.asarray(V, np.float64)
    b = np.clip(np.broadcast_to(np.asarray(brightness, np.float64), U.shape), 0.0, 1.0)
    gu = np.maximum(_grad(U, guide), 1e-6)
    gv = np.maximum(_grad(V, guide), 1e-6)
    du = np.abs((U + 0.5) % 1.0 - 0.5) / gu
    dv = np.abs((V + 0.5) % 1.0 - 0.5) / gv
    c = 1.0 / np.sqrt(gu * gv)

    def line(d, width):
        return 1.0 - _smoothstep(width / 2 - 0.5, width / 2 + 0.5, d)

    if style == "grid":
        ink = np.maximum(line(du, line_width), line(dv, line_width))
    elif style == "stipple":
        r = c * np.sqrt((1.0 - b) / np.pi)
        dots = 1.0 - _smoothstep(r - 0.5, r + 0.5, np.hypot(du, dv))
        wc = c * (1.0 - np.sqrt(b))
        cross = np.maximum(line(du, wc), line(dv, wc))
        ink = np.where(r > c / 2, cross, dots)
    else:
        w1 = c * (1.0 - b)
        wc = c * (1.0 - np.sqrt(b))
        single = line(du, w1)
        cross = np.maximum(line(du, wc), line(dv, wc))
        ink = np.where(b < cross_below, cross, single)
    ink = ink * _smoothstep(min_cell * 0.5, min_cell, c)
    if where is not None:
        ink = ink * np.asarray(where, bool)
    return np.clip(ink, 0.0, 1.0)


def apply_pattern(rgba, ink, *, color=(0, 0, 0), flip=True):
    """Composite ink over an RGBA uint8 image (``flip``: ``ink`` has row 0 at the bottom and
    ``rgba`` at the top, as :func:`vesselvtk.render.shading.shade` returns it).

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.render.patterns import apply_pattern
    >>> out = apply_pattern(np.full((2, 2, 4), 255, np.uint8), np.eye(2))
    >>> out[..., 0].tolist()
    [[255, 0], [0, 255]]
    """
    a = np.asarray(ink, np.float64)
    if flip:
        a = a[::-1]
    out = np.array(rgba, copy=True)
    col = np.asarray(color, np.float64)
    rgb = out[..., :3].astype(np.float64)
    out[..., :3] = np.clip(rgb * (1 - a[..., None]) + col * a[..., None], 0, 255).astype(np.uint8)
    if out.shape[-1] == 4:
        out[..., 3] = np.maximum(out[..., 3], (255 * a).astype(np.uint8))
    return out
