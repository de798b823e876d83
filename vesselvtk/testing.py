"""Analytic test scenes with known answers: z-buffers of spheres and capsules, G-buffers
of cylinders, crossings and tori, and the camera that looks at them.

Used by the tests, the benchmarks and the docstring examples as inputs whose exact
geometry is known (the numpy references then have an oracle that does not come from a
kernel).

Examples
--------
>>> from vesselvtk.testing import scene_camera, synthetic_gbuffer
>>> g = synthetic_gbuffer(scene_camera((48, 32)), "cylinder")
>>> sorted(g)[:3]  # the G-buffer arrays, plus the exact axis and guide
['axis', 'depth', 'guide']
"""

from __future__ import annotations

import numpy as np

from .camera import Camera

__all__ = ["scene_camera", "synthetic_gbuffer", "synthetic_depth"]


def scene_camera(size=(256, 256), *, azimuth=0.0, elevation=20.0, distance=14.0,
                   view_angle=30.0):
    """A perspective :class:`~vesselvtk.camera.Camera` orbiting the origin (degrees).

    Examples
    --------
    >>> from vesselvtk.testing import scene_camera
    >>> scene_camera((64, 32)).size
    (64, 32)
    """
    a, e = np.radians(azimuth), np.radians(elevation)
    pos = distance * np.array([np.sin(a) * np.cos(e), -np.cos(a) * np.cos(e), np.sin(e)])
    return Camera(position=tuple(pos), focal_point=(0.0, 0.0, 0.0), view_up=(0.0, 0.0, 1.0),
                  view_angle=view_angle, clipping_range=(distance - 8.0, distance + 8.0),
                  size=tuple(size))


def _cylinder(o, d, c, a, r, half):
    w = o - c
    dp = d - (d @ a)[..., None] * a
    wp = w - (w @ a)[..., None] * a
    A = np.einsum("...c,...c->...", dp, dp)
    B = 2 * np.einsum("...c,...c->...", wp, dp)
    C = np.einsum("...c,...c->...", wp, wp) - r * r
    disc = B * B - 4 * A * C
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (-B - np.sqrt(disc)) / (2 * A)
    p = o + t[..., None] * d
    ax = (p - c) @ a
    hit = (disc > 0) & (t > 0) & (np.abs(ax) <= half)
    t = np.where(hit, t, np.inf)
    q = p - c - ax[..., None] * a
    n = q / r
    tang = np.broadcast_to(a, p.shape)
    return t, n, tang


def _torus(o, d, R, r, steps=120):
    t = np.zeros(o.shape[:-1])
    for _ in range(steps):
        p = o + t[..., None] * d
        q = np.sqrt(p[..., 0] ** 2 + p[..., 1] ** 2) - R
        f = np.sqrt(q * q + p[..., 2] ** 2) - r
        t = t + np.where(np.isfinite(f), f, 0.0)
        t = np.minimum(t, 1e6)
    p = o + t[..., None] * d
    rho = np.sqrt(p[..., 0] ** 2 + p[..., 1] ** 2)
    q = rho - R
    f = np.sqrt(q * q + p[..., 2] ** 2) - r
    hit = np.abs(f) < 1e-4 * (1 + t)
    cen = np.stack([p[..., 0] / rho * R, p[..., 1] / rho * R, 0 * rho], -1)
    n = p - cen
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    tang = np.stack([-p[..., 1], p[..., 0], 0 * rho], -1) / rho[..., None]
    return np.where(hit, t, np.inf), n, tang


def synthetic_gbuffer(camera, scene="cylinder", *, radius=1.0, background=True):
    """Per-pixel G-buffer of an analytic scene seen through ``camera``.

    Parameters
    ----------
    camera : vesselvtk.camera.Camera
    scene : {"cylinder", "cross", "torus"}
        A cylinder of length 10 along x; two crossing cylinders (along x, and along y a little
        behind); a torus of major radius 3 around z.
    radius : float, default: 1.0
        Tube radius.
    background : bool, default: True
        Fill the background as the pipeline does: depth by pull-push (seed section 3.4,
        :func:`vesselvtk.render.background.reconstruct_depth`), unprojected, normals from
        the cross product of first derivatives; the guide by tensor pull-push.

    Returns
    -------
    dict of ndarray
        ``position``, ``normal`` (H, W, 3), ``mask`` (H, W) bool, ``depth`` (H, W),
        ``guide`` (H, W, 2) unit projected tube axis (x right, y up), ``axis`` (H, W, 3) the
        3D tube direction, ``t`` ray distance (inf on background). Row 0 at the bottom.

    Examples
    --------
    >>> from vesselvtk.testing import scene_camera, synthetic_gbuffer
    >>> g = synthetic_gbuffer(scene_camera((48, 32)), "cylinder", background=False)
    >>> g["position"].shape, bool(g["mask"].any())
    ((32, 48, 3), True)
    """
    o, d = camera.rays()
    if scene == "cylinder":
        t, n, a = _cylinder(o, d, np.zeros(3), np.array([1.0, 0, 0]), radius, 5.0)
    elif scene == "cross":
        t, n, a = _cylinder(o, d, np.zeros(3), np.array([1.0, 0, 0]), radius, 5.0)
        t2, n2, a2 = _cylinder(o, d, np.array([0.0, 2.5 * radius, 0.0]),
                               np.array([0.2, 0.98, 0.0]) / np.hypot(0.2, 0.98), radius, 5.0)
        sel = t2 < t
        t = np.where(sel, t2, t)
        n = np.where(sel[..., None], n2, n)
        a = np.where(sel[..., None], a2, a)
    elif scene == "torus":
        t, n, a = _torus(o, d, 3.0, radius)
    else:
        raise ValueError(f"scene must be 'cylinder', 'cross' or 'torus', got {scene!r}")
    mask = np.isfinite(t)
    p = o + np.where(mask, t, 0.0)[..., None] * d
    h, w = mask.shape
    x0, y0, dep = camera.project(p.reshape(-1, 3))
    x1, y1, _ = camera.project((p + 1e-3 * a).reshape(-1, 3))
    g = np.stack([x1 - x0, y1 - y0], -1).reshape(h, w, 2)
    g /= np.maximum(np.linalg.norm(g, axis=-1, keepdims=True), 1e-30)
    depth = np.where(mask, dep.reshape(h, w), 1.0)
    out = {"mask": mask, "depth": depth, "t": t, "axis": a}
    pos = np.where(mask[..., None], p, np.nan)
    nrm = np.where(mask[..., None], n, np.nan)
    gd = np.where(mask[..., None], g, np.nan)
    if background and mask.any() and not mask.all():
        from vesselvtk.render.background import (background_normals, reconstruct_depth,
                                                 unproject_depth)
        from vesselvtk.render.ssp import fill_background

        full = reconstruct_depth(depth, mask).astype(np.float64)
        bpos = unproject_depth(full, camera)
        bn = background_normals(bpos, camera)
        pos = np.where(mask[..., None], p, bpos)
        nrm = np.where(mask[..., None], n, bn)
        gd = fill_background(pos, nrm, mask, gd)[2]
    out.update(position=pos, normal=nrm, guide=gd)
    return out


def synthetic_depth(width, height, *, n_spheres=10, n_tubes=8, seed=0):
    """Z-buffer depth (H, W), foreground mask and camera of random spheres and capsules.

    A stand-in for the tracer's G-buffer: rays from :meth:`Camera.rays`, exact ray-sphere and
    ray-capsule intersections in float64, depth by :meth:`Camera.depth_of_distance`,
    background depth 1. About 30 % foreground with the defaults.
    """
    rng = np.random.default_rng(seed)
    cam = Camera(position=(0, 0, 30), focal_point=(0, 0, 0), view_angle=30.0,
                 clipping_range=(15, 45), size=(width, height))
    o, d = cam.rays()
    o = o.reshape(-1, 3)
    d = d.reshape(-1, 3)
    t_best = np.full(len(o), np.inf)
    half = 7.0 * np.array([width / height, 1.0, 0.6])

    def sphere(c, r):
        oc = o - c
        b = np.einsum("ij,ij->i", oc, d)
        disc = b * b - (np.einsum("ij,ij->i", oc, oc) - r * r)
        t = -b - np.sqrt(np.maximum(disc, 0.0))
        return np.where((disc >= 0) & (t > 0), t, np.inf)

    def capsule(a, b_, r):
        t = np.minimum(sphere(a, r), sphere(b_, r))
        ax = b_ - a
        length = np.linalg.norm(ax)
        ax = ax / length
        oa = o - a
        dp = d - np.outer(d @ ax, ax)
        op = oa - np.outer(oa @ ax, ax)
        A = np.einsum("ij,ij->i", dp, dp)
        B = np.einsum("ij,ij->i", dp, op)
        Cc = np.einsum("ij,ij->i", op, op) - r * r
        disc = B * B - A * Cc
        tc = (-B - np.sqrt(np.maximum(disc, 0.0))) / np.maximum(A, 1e-300)
        s = (oa + tc[:, None] * d) @ ax
        ok = (disc >= 0) & (tc > 0) & (s >= 0) & (s <= length)
        return np.minimum(t, np.where(ok, tc, np.inf))

    for _ in range(n_spheres):
        t_best = np.minimum(t_best, sphere(rng.uniform(-half, half), rng.uniform(0.8, 1.8)))
    for _ in range(n_tubes):
        a = rng.uniform(-half, half)
        t_best = np.minimum(t_best, capsule(a, a + rng.normal(size=3) * 4.0,
                                            rng.uniform(0.3, 0.9)))
    hit = np.isfinite(t_best)
    depth = np.ones(len(o))
    depth[hit] = cam.depth_of_distance(o[hit], d[hit], t_best[hit])
    return depth.reshape(height, width), hit.reshape(height, width), cam


# ---------------------------------------------------------------------------------------
# background of a traced G-buffer (3D view)
# ---------------------------------------------------------------------------------------
