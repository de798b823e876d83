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
float32, device resident) and :func:`ssp_reference` (numpy float64, the oracle of the tests).
"""

from __future__ import annotations

import numpy as np

from ..camera import Camera
from .pyramid import pyramid_shapes

__all__ = ["screen_period", "ScreenSpaceParameterization", "parameterize", "ssp_reference", "lift_reference",
           "estimate_period", "fill_background", "ssp_energy", "SCHEDULES"]

SCHEDULES = ("redblack", "jacobi")
LIFTS = ("screen", "surface")
_CW = 1e-3  # child weight floor of the geometry pull


# ---------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------
def _dot(a, b):
    return np.einsum("...c,...c->...", a, b)


def _tangent(d, n):
    """Unit tangent from d and the unit normal n, with the kernel's fallback."""
    t = d - _dot(d, n)[..., None] * n
    l2 = _dot(t, t)
    bad = ~(l2 > 1e-20)
    if bad.any():
        nb = n[bad]
        alt = np.where((np.abs(nb[:, 0]) < 0.9)[:, None],
                       np.stack([np.zeros(len(nb)), -nb[:, 2], nb[:, 1]], -1),
                       np.stack([nb[:, 2], np.zeros(len(nb)), -nb[:, 0]], -1))
        la = _dot(alt, alt)
        alt[~(la > 1e-20)] = (1.0, 0.0, 0.0)
        t[bad] = alt
        l2 = _dot(t, t)
    return t / np.sqrt(l2)[..., None]


def _as_inputs(position, normal, mask, guide):
    position = np.asarray(position, dtype=np.float64)
    h, w = position.shape[:2]
    if position.shape != (h, w, 3):
        raise ValueError(f"position must be (H, W, 3), got {position.shape}")
    normal = np.asarray(normal, dtype=np.float64)
    guide = np.asarray(guide, dtype=np.float64)
    mask = np.asarray(mask)
    if normal.shape != (h, w, 3):
        raise ValueError(f"normal must be {(h, w, 3)}, got {normal.shape}")
    if guide.shape != (h, w, 2):
        raise ValueError(f"guide must be {(h, w, 2)}, got {guide.shape}")
    if mask.shape != (h, w):
        raise ValueError(f"mask must be {(h, w)}, got {mask.shape}")
    for name, arr in (("position", position), ("normal", normal), ("guide", guide)):
        if not np.isfinite(arr).all():
            raise ValueError(f"{name} has non-finite values: fill the background first "
                             "(vesselvtk.render.ssp.fill_background)")
    return position, normal, (mask > 0.5).astype(np.float64), guide


def lift_reference(position, normal, mask, guide, lift="surface"):
    """Level-0 geometry ``(P, Z, Y)`` of the SSP: positions with ``m`` in the last channel,
    the guide lifted into the tangent plane (``Z``) and ``Y = n x Z`` (numpy float64).

    ``lift="surface"`` (default): ``Z = tangent(g_x dp/dx + g_y dp/dy)`` (the guide's 3D
    image; on a tube whose guide is the projected axis this is the 3D axis).
    ``lift="screen"`` (the frame pipeline's): ``Y = tangent(-g_y dp/dx + g_x dp/dy)`` (the
    perpendicular lifted) and ``Z = Y x n``, so that ``<Z, dp/dx> : <Z, dp/dy> = g_x : g_y``:
    the *screen* gradient of a U that follows Z
    is parallel to the guide also where the surface is foreshortened (issue 6: on the liver
    sample the surface lift leaves 12-13 degrees mean angle between grad U and the guide, the
    screen lift 5-8). Both coincide where ``dp/dx``, ``dp/dy`` are orthogonal and equally long.

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.render.ssp import lift_reference
    >>> yy, xx = np.mgrid[0:4, 0:5].astype(float)
    >>> pos = np.stack([xx, yy, np.zeros_like(xx)], -1)
    >>> nrm = np.zeros_like(pos); nrm[..., 2] = 1
    >>> g = np.zeros((4, 5, 2)); g[..., 0] = 1
    >>> P, Z, Y = lift_reference(pos, nrm, np.ones((4, 5)), g)
    >>> Z[0, 0].tolist(), Y[0, 0].tolist()
    ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    """
    p, n, m, g = _as_inputs(position, normal, mask, guide)
    nl = np.sqrt(_dot(n, n))
    n = np.where((nl > 1e-10)[..., None], n / np.where(nl > 0, nl, 1)[..., None],
                 np.array([0.0, 0.0, 1.0]))

    def onesided(axis):
        big = np.inf
        fwd = np.full_like(p, 0.0)
        bwd = np.full_like(p, 0.0)
        lf = np.full(p.shape[:2], big)
        lb = np.full(p.shape[:2], big)
        sl = [slice(None)] * 2
        a = [slice(None)] * 2
        if p.shape[axis] > 1:
            sl[axis] = slice(0, -1)
            a[axis] = slice(1, None)
            d = p[tuple(a)] - p[tuple(sl)]
            fwd[tuple(sl)] = d
            lf[tuple(sl)] = _dot(d, d)
            bwd[tuple(a)] = d
            lb[tuple(a)] = _dot(d, d)
        return np.where((lf <= lb)[..., None], fwd, bwd)

    dx, dy = onesided(1), onesided(0)
    P = np.concatenate([p, m[..., None]], -1)
    if lift == "surface":
        z = _tangent(g[..., 0:1] * dx + g[..., 1:2] * dy, n)
        return P, z, np.cross(n, z)
    if lift != "screen":
        raise ValueError(f"lift must be one of {LIFTS}, got {lift!r}")
    y = _tangent(g[..., 0:1] * dy - g[..., 1:2] * dx, n)
    z = np.cross(y, n)
    return P, z, np.cross(n, z)


def _pull_geom(P, Z, Y):
    h, w = P.shape[:2]
    hc, wc = (h + 1) // 2, (w + 1) // 2

    def pad(a, fill=0.0):
        out = np.full((2 * hc, 2 * wc) + a.shape[2:], fill)
        out[:h, :w] = a
        return out.reshape(hc, 2, wc, 2, *a.shape[2:]).transpose(0, 2, 1, 3, *range(4, a.ndim + 2))

    present = pad(np.ones((h, w)))                       # (hc, wc, 2, 2)
    Pp, Zp, Yp = pad(P), pad(Z), pad(Y)
    c = present * (Pp[..., 3] + _CW)
    cs = c.sum(axis=(2, 3))
    p = (c[..., None] * Pp[..., :3]).sum(axis=(2, 3)) / cs[..., None]
    m = (present * Pp[..., 3]).sum(axis=(2, 3)) / present.sum(axis=(2, 3))
    nj = np.cross(Zp, Yp)
    n = (c[..., None] * nj).sum(axis=(2, 3))
    nl = np.sqrt(_dot(n, n))
    n = np.where((nl > 1e-10)[..., None], n / np.where(nl > 0, nl, 1)[..., None], nj[:, :, 0, 0])
    z0 = Zp[:, :, 0:1, 0:1]
    sg = np.where(_dot(Zp, z0) < 0, -1.0, 1.0)
    sg[:, :, 0, 0] = 1.0
    zs = (c[..., None] * sg[..., None] * Zp).sum(axis=(2, 3))
    z = _tangent(zs, n)
    return np.concatenate([p, m[..., None]], -1), z, np.cross(n, z)


def _acc(fi, fj, dij, d2, q, wj, nu, eps):
    """h_ji phi_ji as complex numbers (arrays broadcast)."""
    s = _dot(fi, fj)
    sg = np.where(s < 0, -1.0, 1.0)
    zb = fi + sg[..., None] * fj
    n2 = _dot(zb, zb)
    om = np.where(n2 > 1e-12, nu * _dot(zb, dij) / np.sqrt(np.where(n2 > 0, n2, 1)),
                  nu * _dot(fi, dij))
    qq = np.where(sg < 0, np.conj(q), q)
    return wj * np.abs(s) / (d2 + eps) * qq * np.exp(1j * om)


def _normalize(acc, keep):
    a = np.abs(acc)
    ok = a ** 2 > 1e-30
    return np.where(ok, acc / np.where(ok, a, 1.0), keep)


def _push(Pc, Zc, Yc, Sc, P, Z, Y, nu, eps, mbg, prior=None, prior_w=None):
    """Push (A+) from the coarse level into the fine one; S are (H, W, 2) complex (U, V)."""
    h, w = P.shape[:2]
    hc, wc = Pc.shape[:2]
    x = np.arange(w)
    y = np.arange(h)
    px, py = x // 2, y // 2
    nx = np.where(x % 2 == 1, px + 1, px - 1)
    ny = np.where(y % 2 == 1, py + 1, py - 1)
    inx = (nx >= 0) & (nx < wc)
    iny = (ny >= 0) & (ny < hc)
    nxc, nyc = np.clip(nx, 0, wc - 1), np.clip(ny, 0, hc - 1)
    acc = np.zeros((h, w, 2), complex)
    p = P[..., :3]
    for yy, oky in ((py, np.ones(h, bool)), (nyc, iny)):
        for xx, okx in ((px, np.ones(w, bool)), (nxc, inx)):
            ok = (oky[:, None] & okx[None, :]).astype(float)
            J = (yy[:, None], xx[None, :])
            pj = Pc[J]
            dij = p - pj[..., :3]
            d2 = _dot(dij, dij)
            mj = np.maximum(pj[..., 3], mbg) * ok
            acc[..., 0] += _acc(Z, Zc[J], dij, d2, Sc[J][..., 0], mj, nu, eps)
            acc[..., 1] += _acc(Y, Yc[J], dij, d2, Sc[J][..., 1], mj, nu, eps)
    J0 = (py[:, None], px[None, :])
    q0 = Sc[J0]
    keep = np.stack([np.where(_dot(Z, Zc[J0]) < 0, np.conj(q0[..., 0]), q0[..., 0]),
                     np.where(_dot(Y, Yc[J0]) < 0, np.conj(q0[..., 1]), q0[..., 1])], -1)
    out = _normalize(acc, keep)
    if prior is not None:
        out = np.where((prior_w > 0)[..., None], prior, out)
    return out


def _optimize_step(P, Z, Y, S, nu, eps, mbg, parity=None):
    """One Jacobi step (parity None) or one red-black half sweep (parity 0/1, returns the new S)."""
    h, w = P.shape[:2]
    p = P[..., :3]
    mp = np.maximum(P[..., 3], mbg)
    acc = np.zeros((h, w, 2), complex)
    for dy, dx in ((0, 1), (1, 0), (0, -1), (-1, 0)):
        # neighbour j = i + (dx, dy), for the pixels i whose neighbour is inside
        if h - abs(dy) <= 0 or w - abs(dx) <= 0:
            continue
        ys = slice(max(0, -dy), h - max(0, dy))
        xs = slice(max(0, -dx), w - max(0, dx))
        yj = slice(max(0, dy), h - max(0, -dy))
        xj = slice(max(0, dx), w - max(0, -dx))
        I = (ys, xs)
        J = (yj, xj)
        # the kernel stores one omega per edge, with zbar of its low (left / down) end
        dij = p[I] - p[J]
        d2 = _dot(dij, dij)
        if (dx, dy) in ((1, 0), (0, 1)):   # j above/right: kernel uses zbar of i
            acc[I + (0,)] += _acc_edge(Z[I], Z[J], dij, d2, S[J][..., 0], mp[J], nu, eps, True)
            acc[I + (1,)] += _acc_edge(Y[I], Y[J], dij, d2, S[J][..., 1], mp[J], nu, eps, True)
        else:                              # j below/left: kernel uses zbar of j
            acc[I + (0,)] += _acc_edge(Z[I], Z[J], dij, d2, S[J][..., 0], mp[J], nu, eps, False)
            acc[I + (1,)] += _acc_edge(Y[I], Y[J], dij, d2, S[J][..., 1], mp[J], nu, eps, False)
    new = _normalize(acc, S)
    if parity is None:
        return new
    xx, yy = np.meshgrid(np.arange(w), np.arange(h))
    sel = ((xx + yy) & 1) == parity
    return np.where(sel[..., None], new, S)


def _acc_edge(fi, fj, dij, d2, q, wj, nu, eps, i_low):
    """Target at i from j as the kernel's edge formulation computes it (zbar of the low end)."""
    s = _dot(fi, fj)
    sg = np.where(s < 0, -1.0, 1.0)
    if i_low:   # edge (i, j): zbar_i = normalize(f_i + sg f_j); omega_e = nu <zbar_i, p_j - p_i>
        zb = fi + sg[..., None] * fj
        fb = fi
    else:       # edge (j, i): zbar_j = normalize(f_j + sg f_i)
        zb = fj + sg[..., None] * fi
        fb = fj
    n2 = _dot(zb, zb)
    zbn = np.where((n2 > 1e-12)[..., None], zb / np.sqrt(np.where(n2 > 0, n2, 1))[..., None], fb)
    if i_low:
        om_e = nu * _dot(zbn, -dij)          # p_j - p_i
        t = np.where(sg < 0, np.conj(q), q) * np.exp(-1j * om_e)
    else:
        om_e = nu * _dot(zbn, dij)           # p_i - p_j (i is the high end)
        t = q * np.exp(1j * om_e)
        t = np.where(sg < 0, np.conj(t), t)
    return wj * np.abs(s) / (d2 + eps) * t


def _optimize(P, Z, Y, S, nu, eps, mbg, iterations, schedule):
    for _ in range(iterations):
        if schedule == "jacobi":
            S = _optimize_step(P, Z, Y, S, nu, eps, mbg)
        else:
            S = _optimize_step(P, Z, Y, S, nu, eps, mbg, parity=0)
            S = _optimize_step(P, Z, Y, S, nu, eps, mbg, parity=1)
    return S


def _reproject(P, Z, Y, prev, vp, tol, nu):
    """Transported previous phases and acceptance at level 0 (see the module doc)."""
    Pp, Zp, Yp, Sp = prev
    h, w = P.shape[:2]
    p = P[..., :3]
    clip = np.concatenate([p, np.ones((h, w, 1))], -1) @ np.asarray(vp, float).T
    cw = clip[..., 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        fx = (clip[..., 0] / cw + 1) * 0.5 * w - 0.5
        fy = (clip[..., 1] / cw + 1) * 0.5 * h - 0.5
    ok0 = (cw > 0) & (fx > -0.5) & (fy > -0.5) & (fx < w - 0.5) & (fy < h - 0.5)
    jx = np.clip(np.where(ok0, np.floor(fx + 0.5), 0), 0, w - 1).astype(int)
    jy = np.clip(np.where(ok0, np.floor(fy + 0.5), 0), 0, h - 1).astype(int)
    J = (jy, jx)
    pj = Pp[J]
    dij = p - pj[..., :3]
    d2 = _dot(dij, dij)
    ok = ok0 & (d2 < tol * tol) & ((pj[..., 3] > 0.5) == (P[..., 3] > 0.5))
    one = np.ones((h, w), complex)
    r = np.stack([_normalize(_acc(Z, Zp[J], dij, 0.0, Sp[J][..., 0], 1.0, nu, 1.0), one),
                  _normalize(_acc(Y, Yp[J], dij, 0.0, Sp[J][..., 1], 1.0, nu, 1.0), one)], -1)
    return r, ok.astype(float)


def _pull_phase(Pf, Zf, Yf, Rf, rf, Pc, Zc, Yc, nu, eps, mbg):
    h, w = Pf.shape[:2]
    hc, wc = Pc.shape[:2]
    acc = np.zeros((hc, wc, 2), complex)
    anyv = np.zeros((hc, wc), bool)
    for b in (0, 1):
        for a in (0, 1):
            ys = np.arange(hc) * 2 + b
            xs = np.arange(wc) * 2 + a
            oky, okx = ys < h, xs < w
            J = (np.clip(ys, 0, h - 1)[:, None], np.clip(xs, 0, w - 1)[None, :])
            ok = oky[:, None] & okx[None, :] & (rf[J] > 0)
            pj = Pf[J]
            dij = Pc[..., :3] - pj[..., :3]
            d2 = _dot(dij, dij)
            mj = np.where(ok, rf[J] * np.maximum(pj[..., 3], mbg), 0.0)
            acc[..., 0] += _acc(Zc, Zf[J], dij, d2, Rf[J][..., 0], mj, nu, eps)
            acc[..., 1] += _acc(Yc, Yf[J], dij, d2, Rf[J][..., 1], mj, nu, eps)
            anyv |= ok
    out = _normalize(acc, np.ones((hc, wc, 2), complex))
    rc = (anyv & (np.abs(acc[..., 0]) ** 2 > 1e-30)).astype(float)
    return out, rc


def _to_uv(S):
    uv = np.angle(S) / (2 * np.pi) + 0.5
    uv = uv - np.floor(uv)
    return np.where(uv >= 1.0, 0.0, uv)


def _check(period, iterations, schedule, background_weight):
    period = float(period)
    if not np.isfinite(period) or period <= 0:
        raise ValueError(f"period must be a positive length, got {period!r}")
    if int(iterations) < 0:
        raise ValueError(f"iterations must be >= 0, got {iterations!r}")
    if schedule not in SCHEDULES:
        raise ValueError(f"schedule must be one of {SCHEDULES}, got {schedule!r}")
    if not 0.0 <= float(background_weight) <= 1.0:
        raise ValueError("background_weight must be in [0, 1]")
    return period


def ssp_reference(position, normal, mask, guide, period, *, iterations=4, schedule="redblack",
                  levels=None, background_weight=0.01, eps=None, previous=None, lp=3,
                  reproject_tol=None, return_state=False, lift="surface"):
    """The SSP in numpy float64: the oracle of :class:`ScreenSpaceParameterization`.

    Same equations, schedule and borders as the OpenCL kernels (see the module documentation;
    Lichtenberg et al., VCBM 2019, sections 3.6-3.7; LSHL18; Knoeppel et al. 2015).

    Parameters
    ----------
    position, normal : (H, W, 3) array_like
        World positions and normals of every pixel (background reconstructed: finite).
    mask : (H, W) array_like
        Foreground (> 0.5).
    guide : (H, W, 2) array_like
        2D screen directions (x right, y up), any sign.
    period : float
        Grid period in world units (``nu = 2 pi / period``).
    iterations, schedule, levels, background_weight, eps, lp, reproject_tol, lift
        As :class:`ScreenSpaceParameterization`.
    previous : dict, optional
        ``return_state=True`` output of the previous frame plus ``"view_projection"``: its
        (4, 4) world-to-clip matrix.
    return_state : bool, default: False
        Also return the state that ``previous`` needs.

    Returns
    -------
    U, V : ndarray (H, W) float64 in [0, 1)
    state : dict, only with ``return_state``

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.render.ssp import ssp_reference
    >>> yy, xx = np.mgrid[0:8, 0:8].astype(float) * 0.1
    >>> pos = np.stack([xx, yy, np.zeros_like(xx)], -1)
    >>> nrm = np.zeros_like(pos); nrm[..., 2] = 1
    >>> g = np.zeros((8, 8, 2)); g[..., 0] = 1
    >>> U, V = ssp_reference(pos, nrm, np.ones((8, 8)), g, period=0.4)
    >>> d = (U[:, 1:] - U[:, :-1]) % 1.0        # 0.1 / 0.4 period per pixel along x
    >>> bool(np.allclose(np.minimum(d, 1 - d), 0.25, atol=1e-6))
    True
    """
    period = _check(period, iterations, schedule, background_weight)
    nu = 2 * np.pi / period
    eps = (1e-3 * period) ** 2 if eps is None else float(eps)
    mbg = float(background_weight)
    tol = 0.5 * period if reproject_tol is None else float(reproject_tol)
    P0, Z0, Y0 = lift_reference(position, normal, mask, guide, lift)
    geo = [(P0, Z0, Y0)]
    shapes = pyramid_shapes(P0.shape[:2])
    nlev = len(shapes) if levels is None else max(1, min(int(levels), len(shapes)))
    for _ in range(1, nlev):
        geo.append(_pull_geom(*geo[-1]))
    top = nlev - 1
    R, r = None, None
    if previous is not None:
        lp = max(0, min(int(lp), top))
        prev = (previous["P"], previous["Z"], previous["Y"], previous["S"])
        R0, r0 = _reproject(P0, Z0, Y0, prev, previous["view_projection"], tol, nu)
        R, r = [R0], [r0]
        for lv in range(1, lp + 1):
            Rc, rc = _pull_phase(*geo[lv - 1], R[-1], r[-1], *geo[lv], nu, eps, mbg)
            R.append(Rc)
            r.append(rc)
    S = np.ones(geo[top][0].shape[:2] + (2,), complex)
    if previous is not None and lp == top:
        S = np.where((r[top] > 0)[..., None], R[top], S)
    for lv in range(top - 1, -1, -1):
        use = previous is not None and lv == lp
        S = _push(*geo[lv + 1], S, *geo[lv], nu, eps, mbg,
                  prior=R[lv] if use else None, prior_w=r[lv] if use else None)
        S = _optimize(*geo[lv], S, nu, eps, mbg, int(iterations), schedule)
    if top == 0:
        S = _optimize(*geo[0], S, nu, eps, mbg, int(iterations), schedule)
    if previous is not None:
        bg = (P0[..., 3] < 0.5) & (r[0] > 0)
        S = np.where(bg[..., None], R[0], S)
    uv = _to_uv(S)
    if return_state:
        return uv[..., 0], uv[..., 1], {"P": P0, "Z": Z0, "Y": Y0, "S": S}
    return uv[..., 0], uv[..., 1]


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
    lift : {"screen", "surface"}, default: "surface"
        How the 2D guide becomes the 3D tangent direction Z (:func:`lift_reference`).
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
                 lift="surface", runtime=None):
        import pyopencl as cl

        from vesselvtk.cl import get_runtime

        w, h = int(size[0]), int(size[1])
        self.size = (w, h)
        self.iterations = int(iterations)
        _check(1.0 if period is None else period, self.iterations, schedule, background_weight)
        if lift not in LIFTS:
            raise ValueError(f"lift must be one of {LIFTS}, got {lift!r}")
        self.lift = lift
        self.schedule = schedule
        self.background_weight = float(background_weight)
        self.converge_tol = float(converge_tol)
        self._eps_arg, self._tol_arg = eps, reproject_tol
        self.period = None
        if period is not None:
            self._set_period(period)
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
        self._k = {name: _Tagged(cl.Kernel(prg, name), name, self) for name in
                   ("load_inputs", "lift", "pull_geom", "edges", "optimize", "push",
                    "reproject", "pull_phase", "init_top", "finish")}
        self._prg = prg
        self._rb = {}   # (level, level-0 buffer index) -> red-black kernels with their arguments
        ctx, mf = self.rt.context, cl.mem_flags
        q = self.queue
        zero = np.zeros(1, np.float32)

        def buf(lv, planes):
            nb = 4 * (planes * self.pstride[lv] + 32)
            b = cl.Buffer(ctx, mf.READ_WRITE, nb)
            cl.enqueue_fill_buffer(q, b, zero, 0, nb)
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
        self._T = buf(0, 5)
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
        self._tags = []

    # -- parameters ------------------------------------------------------------------------
    def _set_period(self, period):
        self.period = float(_check(period, 0, "redblack", 0.0))
        self.nu = 2 * np.pi / self.period
        self.eps = (1e-3 * self.period) ** 2 if self._eps_arg is None else float(self._eps_arg)
        self.reproject_tol = (0.5 * self.period if self._tol_arg is None
                              else float(self._tol_arg))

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
            complex number; 2e-3 is 3e-4 period, invisible) in one run (:attr:`converged`);
            later static runs then do nothing.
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
            self._set_period(estimate_period(position, normal, mask))
        prev_vp = None
        if previous is not False and previous is not None:
            if not self._have_prev:
                prev_vp = None
            elif previous is True:
                prev_vp = self._prev_vp
            else:
                prev_vp = np.asarray(previous, float)
        if static and prev_vp is not None:
            if self.converged:
                self.events = []
                return []
            lp = 0
        else:
            self.converged = False
        q = self.queue
        i32 = np.int32
        NU, EPS, MBG = self._scalars()
        k = self._k
        evs = []
        self._tags = []
        cur = 1 - self._cur if self._have_prev else self._cur
        prv = 1 - cur
        self._G[0], self._S[0] = self._G0[cur], self._S0[cur]
        self._cur_buf = cur
        pos = self._upload("pos", position, (h, w, 3))
        nrm = self._upload("nrm", normal, (h, w, 3))
        msk = self._upload("mask", mask, (h, w))
        gd = self._upload("guide", guide, (h, w, 2))
        a0, g0 = self._lv(0)
        evs.append(k["load_inputs"](q, g0, None, pos, nrm, msk, gd, *a0, self._G[0], self._T))
        evs.append(k["lift"](q, g0, None, *a0, self._G[0], self._T))
        for lv in range(1, self.nlevels):
            af, _ = self._lv(lv - 1)
            ac, gc = self._lv(lv)
            evs.append(k["pull_geom"](q, gc, None, self._G[lv - 1], *af, self._G[lv],
                                      ac[0], ac[2], ac[3]))
        top = self.nlevels - 1
        for lv in range(top if top > 0 else 1):
            a, g = self._lv(lv)
            evs.append(k["edges"](q, g, None, self._G[lv], *a, self._EA[lv], NU, EPS, MBG))
        coherent = prev_vp is not None and top > 0
        if coherent:
            lp = max(0, min(int(lp), top - 1))
            vp = np.asarray(prev_vp, np.float32).reshape(16)
            vp16 = np.zeros(1, cl.cltypes.float16)
            for c in range(16):
                vp16[0][f"s{c}"] = vp[c]
            evs.append(k["reproject"](q, g0, None, self._G[0], self._G0[prv], self._S0[prv],
                                      *a0, vp16[0], np.float32(self.reproject_tol ** 2),
                                      self._R[0], NU, EPS, MBG))
            for lv in range(1, lp + 1):
                af, _ = self._lv(lv - 1)
                ac, gc = self._lv(lv)
                evs.append(k["pull_phase"](q, gc, None, self._G[lv - 1], self._R[lv - 1], *af,
                                           self._G[lv], self._R[lv], ac[0], ac[2], ac[3],
                                           NU, EPS, MBG))
        at, gt = self._lv(top)
        evs.append(k["init_top"](q, gt, None, self._S[top], at[0], at[2], at[3]))
        Scur = list(self._S)
        for lv in range(top - 1, -1, -1):
            a, g = self._lv(lv)
            ac, _ = self._lv(lv + 1)
            use = coherent and lv == lp
            evs.append(k["push"](q, g, None, self._G[lv + 1], Scur[lv + 1], *ac, self._G[lv],
                                 self._S[lv], *a, self._R[lv], i32(use), NU, EPS, MBG))
            Scur[lv] = self._optimize(lv, evs)
        if top == 0:
            Scur[0] = self._optimize(0, evs)
        if Scur[0] is not self._S[0]:
            evs.append(cl.enqueue_copy(q, self._S[0], Scur[0]))
        evs.append(k["finish"](q, g0, None, self._G[0], self._S[0], self._R[0], i32(coherent),
                               a0[0], a0[2], a0[3], self._uvbuf))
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
        import pyopencl as cl

        key = (lv, self._cur_buf if lv == 0 else 0)
        ks = self._rb.get(key)
        if ks is None:
            hh, ww = self.shapes[lv]
            band = int(max(2, min(32, -(-hh // 8))))
            nb = -(-hh // band)
            args = (self._G[lv], self._EA[lv], self._S[lv], np.int32(ww), np.int32(hh),
                    np.int32(self.pitch[lv]), np.int32(self.pstride[lv]), np.int32(band),
                    np.float32(self.background_weight))
            main = cl.Kernel(self._prg, "optimize_rb")
            main.set_args(*args)
            edge = cl.Kernel(self._prg, "optimize_rb_edge")
            edge.set_args(*args)
            ks = self._rb[key] = (main, (nb,), edge, (self.pitch[lv] // 32, 2 * nb))
        return ks

    def _optimize(self, lv, evs):
        import pyopencl as cl

        q = self.queue
        a, g = self._lv(lv)
        s, s2 = self._S[lv], self._S2[lv]
        if self.schedule != "jacobi":
            main, gm, edge, ge = self._rb_kernels(lv)
            for _ in range(self.iterations):
                ev = cl.enqueue_nd_range_kernel(q, main, gm, (1,))
                self._tags.append(("optimize", ev))
                evs.append(ev)
                ev = cl.enqueue_nd_range_kernel(q, edge, ge, None)
                self._tags.append(("optimize", ev))
                evs.append(ev)
            return s
        NU, EPS, MBG = self._scalars()
        opt = self._k["optimize"]
        for _ in range(self.iterations):
            evs.append(opt(q, g, None, self._G[lv], self._EA[lv], s, s2, *a, np.int32(-1),
                           NU, EPS, MBG))
            s, s2 = s2, s
        return s

    # -- outputs -------------------------------------------------------------------------------
    @property
    def uv_buffer(self):
        """The (H, W, 2) float32 device buffer of (U, V) of the last run."""
        return self._uvbuf

    @property
    def phase_buffer(self):
        """The level-0 phases of the last run on the device: planar float32, 4 planes
        (U.re, U.im, V.re, V.im) of ``pitch[0] x H`` floats, ``pstride[0]`` floats apart,
        starting 16 floats in (see ``kernels/ssp.cl``)."""
        return self._S0[self._cur]

    def uv(self):
        """(U, V) of the last run as two (H, W) float32 arrays in periods, [0, 1).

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
        """Level-0 phases of the last run as an (H, W, 2) complex64 array (U, V)."""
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
    """A kernel that records (name, event) of each launch on its owner."""

    def __init__(self, kernel, name, owner):
        self.kernel, self.name, self.owner = kernel, name, owner

    def __call__(self, *args, **kw):
        ev = self.kernel(*args, **kw)
        self.owner._tags.append((self.name, ev))
        return ev


_CACHE: dict = {}


def parameterize(position, normal, mask, guide, period=None, *, iterations=4,
                 schedule="redblack", levels=None, background_weight=0.01, lift="surface"):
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
    key = ((w, h), int(iterations), schedule, levels, float(background_weight), lift)
    ssp = _CACHE.get(key)
    if ssp is None:
        if len(_CACHE) > 4:
            _CACHE.clear()
        ssp = _CACHE[key] = ScreenSpaceParameterization(
            (w, h), period, levels=levels, iterations=iterations, schedule=schedule,
            background_weight=background_weight, lift=lift)
    ssp._set_period(period)
    ssp._have_prev = False
    ssp.run(position, normal, mask, guide)
    return ssp.uv()


def ssp_energy(position, normal, mask, guide, period, phases, *, background_weight=0.01,
               eps=None, lift="surface"):
    """Mean local defect ``1 - Re(conj(psi_i) sum_j h_ji phi_ji) / sum_j h_ji`` on the foreground.

    0 where every neighbour's target agrees with every other (a converged, singularity-free
    field); the measure behind the Jacobi / red-black comparison (pitfall P8). ``phases`` is
    an (H, W, 2) complex array (U, V), e.g. :meth:`ScreenSpaceParameterization.phases`.
    Returns the pair (U, V).

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.render.ssp import ssp_energy
    >>> yy, xx = np.mgrid[0:6, 0:6].astype(float)
    >>> pos = np.stack([xx, yy, 0 * xx], -1); nrm = 0 * pos; nrm[..., 2] = 1
    >>> g = np.zeros((6, 6, 2)); g[..., 0] = 1
    >>> psi = np.stack([np.exp(1j * np.pi / 2 * xx), np.exp(1j * np.pi / 2 * yy)], -1)
    >>> [round(e, 6) for e in ssp_energy(pos, nrm, np.ones((6, 6)), g, 4.0, psi)]
    [0.0, 0.0]
    """
    nu = 2 * np.pi / float(period)
    eps = (1e-3 * period) ** 2 if eps is None else float(eps)
    P, Z, Y = lift_reference(position, normal, mask, guide, lift)
    S = np.asarray(phases)
    h, w = P.shape[:2]
    p = P[..., :3]
    mp = np.maximum(P[..., 3], background_weight)
    acc = np.zeros((h, w, 2), complex)
    hs = np.zeros((h, w, 2))
    for dy, dx in ((0, 1), (1, 0), (0, -1), (-1, 0)):
        I = (slice(max(0, -dy), h - max(0, dy)), slice(max(0, -dx), w - max(0, dx)))
        J = (slice(max(0, dy), h - max(0, -dy)), slice(max(0, dx), w - max(0, -dx)))
        dij = p[I] - p[J]
        d2 = _dot(dij, dij)
        for c, F in ((0, Z), (1, Y)):
            acc[I + (c,)] += _acc(F[I], F[J], dij, d2, S[J][..., c], mp[J], nu, eps)
            hs[I + (c,)] += mp[J] * np.abs(_dot(F[I], F[J])) / (d2 + eps)
    fg = P[..., 3] > 0.5
    with np.errstate(invalid="ignore", divide="ignore"):
        e = 1.0 - np.real(np.conj(S) * acc) / hs
    return float(np.nanmean(e[fg, 0])), float(np.nanmean(e[fg, 1]))
