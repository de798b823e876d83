"""How the tests measure a screen-space parameterization (S5) against the seed's goals:
grad U along the guide and grad V along its normal (mean angles), a regular world period
(its CV), sign-aligned as the solver aligns them (pitfall P5). Shared by test_ssp.py,
test_frame_defaults.py and test_ssp_cull.py."""

from __future__ import annotations

import numpy as np


def circ(a):
    a = np.abs(a) % 1.0
    return np.minimum(a, 1.0 - a)


def wrap(a):
    return (a + 0.5) % 1.0 - 0.5


def footprint(g, cam):
    """World size of one pixel at each pixel's position (perspective or parallel)."""
    h = g["mask"].shape[0]
    if cam.parallel_projection:
        return np.full(g["mask"].shape, 2.0 * cam.parallel_scale / h)
    dist = np.linalg.norm(np.nan_to_num(g["position"]) - np.asarray(cam.position), axis=-1)
    return dist * 2.0 * np.tan(np.radians(cam.view_angle) / 2.0) / h


def interior(g, cam, erode=3, min_cos=0.3, jump=3.0):
    """Foreground pixels at least ``erode`` px from any silhouette, not grazing.

    A silhouette is the border with the background or with another surface piece: a
    neighbour whose position jumps by more than ``jump`` footprints (divided by the cosine of
    the view angle, at least ``min_cos``, the larger of the two pixels'), such as a vessel
    passing in front of another one.
    Differences across such borders do not measure the parameterization of either surface.
    """
    p = np.nan_to_num(g["position"])
    view = np.asarray(cam.position) - p
    view /= np.maximum(np.linalg.norm(view, axis=-1, keepdims=True), 1e-12)
    cosv = np.abs(np.einsum("ijc,ijc->ij", np.nan_to_num(g["normal"]), view))
    reach = jump * footprint(g, cam) / np.maximum(cosv, min_cos)
    m = g["mask"].copy()
    # the stricter reach of the two pixels: a grazing pixel's long reach hid the border of
    # a vessel in front of its sibling where they leave their junction
    bx = np.linalg.norm(p[:, 1:] - p[:, :-1], axis=-1) > np.minimum(reach[:, 1:], reach[:, :-1])
    by = np.linalg.norm(p[1:] - p[:-1], axis=-1) > np.minimum(reach[1:], reach[:-1])
    m[:, 1:] &= ~bx
    m[:, :-1] &= ~bx
    m[1:] &= ~by
    m[:-1] &= ~by
    for _ in range(erode):
        e = m.copy()
        e[1:, :] &= m[:-1, :]
        e[:-1, :] &= m[1:, :]
        e[:, 1:] &= m[:, :-1]
        e[:, :-1] &= m[:, 1:]
        e[0, :] = e[-1, :] = e[:, 0] = e[:, -1] = False
        m = e
    return m & (cosv > min_cos)


def singularities(F, G, mask):
    """Pixels next to a singularity of the line-field coordinate ``F`` (U or V): 2x2 blocks of
    foreground pixels around which the sign-aligned (P5) phase winds (``|sum| > 1/2``
    period). Stripe patterns have them where the field's topology needs them (Knoeppel et
    al. 2015: at branchings, ends); there the gradient vanishes and the measured period is
    unbounded. Returns an (H, W) bool array (the four pixels of every winding block)."""
    ref = G[:-1, :-1]
    corners = [(slice(None, -1), slice(None, -1)), (slice(None, -1), slice(1, None)),
               (slice(1, None), slice(1, None)), (slice(1, None), slice(None, -1))]
    vals = []
    ok = np.ones(ref.shape[:2], bool)
    for sl in corners:
        flip = np.einsum("ijc,ijc->ij", G[sl], ref) < 0
        vals.append(np.where(flip, -F[sl], F[sl]))
        ok &= mask[sl]
    wind = sum(wrap(vals[(k + 1) % 4] - vals[k]) for k in range(4))
    blk = ok & (np.abs(wind) > 0.5)
    out = np.zeros(F.shape, bool)
    for sl in corners:
        out[sl] |= blk
    return out


def dilate(m, r):
    out = m.copy()
    for _ in range(r):
        e = out.copy()
        e[1:] |= out[:-1]
        e[:-1] |= out[1:]
        e[:, 1:] |= out[:, :-1]
        e[:, :-1] |= out[:, 1:]
        out = e
    return out


def quality_uv(g, cam, U, V, away=1):
    """Mean angle (deg) of grad U to the guide and of grad V to the guide's normal, CV and
    median of both world periods, on interior pixels (pitfall P5 sign alignment), as
    ``test_ssp.quality``; also the CV ``cv_reg_*`` where the period is defined: on the
    interior pixels more than ``away`` px from the field's singularities (:func:`singularities`;
    their number ``sing_*``) and with a period under 3 medians (a vanishing gradient: a fold or
    a near-singularity; one such pixel of 10^4 can double the plain CV). ``dropped_*`` is the
    fraction of interior pixels that leaves out; ``cv_trim_*`` the CV without only the pixels
    whose period exceeds 3 medians, ``trimmed_*`` their fraction.

    Why the plain CV is not bounded: the surface around a bifurcation is a pair of pants
    (Euler characteristic -1), grad U crosses its boundary circles and grad V is tangent to
    them, so each field has zeros there whose indices sum to -1 (Poincare-Hopf): a saddle on
    the crotch. Near a zero the period grows like 1 / r and its square integrates to a
    logarithm, so the pixels nearest the visible saddles decide the plain CV."""
    sel = interior(g, cam)[1:-1, 1:-1]
    p = g["position"]
    dpx = (p[1:-1, 2:] - p[1:-1, :-2]) / 2
    dpy = (p[2:, 1:-1] - p[:-2, 1:-1]) / 2
    G = g["guide"]
    gc = G[1:-1, 1:-1]
    gx, gy = gc[..., 0], gc[..., 1]
    right, left = (slice(1, -1), slice(2, None)), (slice(1, -1), slice(None, -2))
    up, down = (slice(2, None), slice(1, -1)), (slice(None, -2), slice(1, -1))

    def aligned(F, sl):
        flip = np.einsum("ijc,ijc->ij", G[sl], gc) < 0
        return np.where(flip, -F[sl], F[sl])

    out = {"pixels": int(sel.sum())}
    for name, F, (ex, ey) in (("U", U, (gx, gy)), ("V", V, (-gy, gx))):
        fx = wrap(aligned(F, right) - aligned(F, left)) / 2
        fy = wrap(aligned(F, up) - aligned(F, down)) / 2
        gn = np.hypot(fx, fy)
        ok = sel & (gn > 1e-6)
        en = np.maximum(np.hypot(ex, ey), 1e-12)
        cosang = np.abs(fx * ex + fy * ey) / np.maximum(gn, 1e-12) / en
        out["angle_" + name] = float(np.degrees(np.arccos(np.clip(cosang[ok], 0, 1))).mean())
        ux, uy = fx / np.maximum(gn, 1e-12), fy / np.maximum(gn, 1e-12)
        foot = np.linalg.norm(ux[..., None] * dpx + uy[..., None] * dpy, axis=-1)
        per = (foot / np.maximum(gn, 1e-12))[ok]
        out["cv_" + name] = float(per.std() / per.mean())
        out["period_" + name] = float(np.median(per))
        sing = singularities(F, G, g["mask"])
        out["sing_" + name] = int(sing.sum() // 4)
        pall = foot / np.maximum(gn, 1e-12)
        short = pall < 3.0 * np.median(per)
        reg = ok & ~dilate(sing, away)[1:-1, 1:-1] & short
        pr = pall[reg]
        out["dropped_" + name] = float(1.0 - reg.sum() / max(ok.sum(), 1))
        out["cv_reg_" + name] = float(pr.std() / pr.mean())
        # only the pixels whose local period exceeds 3 medians left out (the gradient
        # vanishes: the saddles of the phase where branches meet, folds)
        pt = pall[ok & short]
        out["trimmed_" + name] = float(1.0 - pt.size / max(ok.sum(), 1))
        out["cv_trim_" + name] = float(pt.std() / pt.mean())
    return out


def tracked_uv(cam, g, pts, U, V):
    """(U, V) at the pixels where the world points ``pts`` project, and whether each is
    visible there (a foreground pixel whose position is the point's): the frame-coherence
    measure follows the same surface points from frame to frame."""
    N = g["mask"].shape[1]
    x, y, _ = cam.project(pts)
    ix = np.clip(np.round(x).astype(int), 0, N - 1)
    iy = np.clip(np.round(y).astype(int), 0, g["mask"].shape[0] - 1)
    vis = g["mask"][iy, ix] & (np.linalg.norm(np.nan_to_num(g["position"][iy, ix]) - pts,
                                              axis=-1) < 0.05)
    return np.stack([U[iy, ix], V[iy, ix]], -1), vis
