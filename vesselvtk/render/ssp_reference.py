"""The screen-space periodic parameterization in numpy float64: the oracle of the OpenCL SSP.

The same equations, schedule and borders as :class:`vesselvtk.render.ssp.ScreenSpaceParameterization`
(``kernels/ssp.cl``; the equations are in the documentation of :mod:`vesselvtk.render.ssp`;
Lichtenberg et al., VCBM 2019, sections 3.6-3.7; LSHL18; Knoeppel et al. 2015), written for
clarity: :func:`lift_reference` (level-0 geometry), :func:`ssp_reference` (the whole solve, with
frame coherence) and :func:`ssp_energy` (the local defect of a converged field). Slow; meant for
the tests' small images.
"""

from __future__ import annotations

import numpy as np

from .pyramid import pyramid_shapes

__all__ = ["ssp_reference", "lift_reference", "ssp_energy", "check_parameters",
           "coherent_iteration_counts", "level_iterations", "SCHEDULES", "LIFTS"]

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
    ``lift="screen"`` (the frame pipeline's), one lift per field:
    ``Z = tangent(-g_y dp/dx + g_x dp/dy) x n`` (the perpendicular lifted, turned), so that
    ``<Z, dp/dx> : <Z, dp/dy> = g_x : g_y``: the *screen* gradient of a U that follows Z
    is parallel to the guide also where the surface is foreshortened (issue 6: on the liver
    sample the surface lift leaves 12-13 degrees mean angle between grad U and the guide, the
    screen lift 5-8); and ``Y = n x tangent(g_x dp/dx + g_y dp/dy)``, so that the screen
    gradient of V is parallel to the guide's normal (issue 18: ``Y = n x Z`` left V 10-14
    degrees off on whole-tree views). Z and Y are then orthogonal only where ``dp/dx``,
    ``dp/dy`` are; both lifts coincide where those are orthogonal and equally long.

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.render.ssp_reference import lift_reference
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
    z = np.cross(_tangent(g[..., 0:1] * dy - g[..., 1:2] * dx, n), n)
    y = np.cross(n, _tangent(g[..., 0:1] * dx + g[..., 1:2] * dy, n))
    return P, z, y


def _pull_geom(P, Z, Y, lift="surface"):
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
    if lift == "surface":
        y = np.cross(n, z)
    else:   # the screen lift's Y is not n x Z: pulled as Z is
        y0 = Yp[:, :, 0:1, 0:1]
        sy = np.where(_dot(Yp, y0) < 0, -1.0, 1.0)
        sy[:, :, 0, 0] = 1.0
        y = _tangent((c[..., None] * sy[..., None] * Yp).sum(axis=(2, 3)), n)
    return np.concatenate([p, m[..., None]], -1), z, y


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


def check_parameters(period, iterations, schedule, background_weight):
    """Validate the SSP's scalar parameters (ValueError naming the bad one); returns the
    period as a float.

    Examples
    --------
    >>> from vesselvtk.render.ssp_reference import check_parameters
    >>> check_parameters(2, 4, "redblack", 0.01)
    2.0
    """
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


def coherent_iteration_counts(counts):
    """Validated ``coherent_iterations``: None, or a tuple of counts >= 0 from level 0; one
    int is that count at every level (marked by a trailing None).

    Examples
    --------
    >>> from vesselvtk.render.ssp_reference import coherent_iteration_counts
    >>> coherent_iteration_counts(2), coherent_iteration_counts([1, 2])
    ((2, None), (1, 2))
    """
    if counts is None:
        return None
    if isinstance(counts, (int, np.integer)):
        counts = (int(counts),)
        one = True
    else:
        counts = tuple(int(c) for c in counts)
        one = False
    if any(c < 0 for c in counts) or not counts:
        raise ValueError(f"coherent_iterations must be counts >= 0, got {counts!r}")
    return counts + ((None,) if one else ())


def level_iterations(counts, lv, default):
    """The iteration count of level ``lv`` below ``l_p`` in a coherent frame.

    Examples
    --------
    >>> from vesselvtk.render.ssp_reference import coherent_iteration_counts, level_iterations
    >>> [level_iterations(coherent_iteration_counts([1, 2]), lv, 4) for lv in range(3)]
    [1, 2, 4]
    """
    if counts is None:
        return int(default)
    if counts[-1] is None:   # one count for every level
        return counts[0]
    return counts[lv] if lv < len(counts) else int(default)


def ssp_reference(position, normal, mask, guide, period, *, iterations=4, schedule="redblack",
                  levels=None, background_weight=0.01, eps=None, previous=None, lp=3,
                  reproject_tol=None, return_state=False, lift="surface",
                  coherent_iterations=None):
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
    coherent_iterations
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
    >>> from vesselvtk.render.ssp_reference import ssp_reference
    >>> yy, xx = np.mgrid[0:8, 0:8].astype(float) * 0.1
    >>> pos = np.stack([xx, yy, np.zeros_like(xx)], -1)
    >>> nrm = np.zeros_like(pos); nrm[..., 2] = 1
    >>> g = np.zeros((8, 8, 2)); g[..., 0] = 1
    >>> U, V = ssp_reference(pos, nrm, np.ones((8, 8)), g, period=0.4)
    >>> d = (U[:, 1:] - U[:, :-1]) % 1.0        # 0.1 / 0.4 period per pixel along x
    >>> bool(np.allclose(np.minimum(d, 1 - d), 0.25, atol=1e-6))
    True
    """
    period = check_parameters(period, iterations, schedule, background_weight)
    nu = 2 * np.pi / period
    eps = (1e-3 * period) ** 2 if eps is None else float(eps)
    mbg = float(background_weight)
    tol = 0.5 * period if reproject_tol is None else float(reproject_tol)
    counts = coherent_iteration_counts(coherent_iterations)
    P0, Z0, Y0 = lift_reference(position, normal, mask, guide, lift)
    geo = [(P0, Z0, Y0)]
    shapes = pyramid_shapes(P0.shape[:2])
    nlev = len(shapes) if levels is None else max(1, min(int(levels), len(shapes)))
    for _ in range(1, nlev):
        geo.append(_pull_geom(*geo[-1], lift=lift))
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
        n_it = int(iterations)
        if previous is not None and lv < lp:
            n_it = level_iterations(counts, lv, n_it)
        S = _optimize(*geo[lv], S, nu, eps, mbg, n_it, schedule)
    if top == 0:
        S = _optimize(*geo[0], S, nu, eps, mbg, int(iterations), schedule)
    if previous is not None:
        bg = (P0[..., 3] < 0.5) & (r[0] > 0)
        S = np.where(bg[..., None], R[0], S)
    uv = _to_uv(S)
    if return_state:
        return uv[..., 0], uv[..., 1], {"P": P0, "Z": Z0, "Y": Y0, "S": S}
    return uv[..., 0], uv[..., 1]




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
    >>> from vesselvtk.render.ssp_reference import ssp_energy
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
