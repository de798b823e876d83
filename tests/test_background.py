"""Background reconstruction (S4, seed section 3.4) on synthetic depth images."""

from __future__ import annotations

import numpy as np

from vesselvtk.camera import Camera
from vesselvtk.render.background import background_normals, chromadepth, depth_isolines, reconstruct_depth, shade_background, unproject_depth
from vesselvtk.testing import synthetic_depth


def _silhouette_steps(a, m):
    out = {}
    for name, sel in (("cross", lambda p, q: p != q), ("fg", lambda p, q: p & q)):
        sx = np.abs(np.diff(a, axis=1))[sel(m[:, 1:], m[:, :-1])]
        sy = np.abs(np.diff(a, axis=0))[sel(m[1:, :], m[:-1, :])]
        out[name] = np.r_[sx, sy]
    return out


def test_depth_continuous_across_silhouette():
    depth, mask, _ = synthetic_depth(256, 192, seed=3)
    med = {}
    for k in (1.0, 25.0):
        full = reconstruct_depth(depth, mask, k=k).astype(float)
        assert np.array_equal(full[mask], depth[mask].astype(np.float32))
        s = _silhouette_steps(full, mask)
        # bound: no step across the silhouette exceeds the largest step between two adjacent
        # foreground pixels (occlusion edges between vessels; measured 0.09-0.10 vs 0.148)
        assert s["cross"].max() < s["fg"].max()
        med[k] = float(np.median(s["cross"]))
    # k = 25 follows the contour depth more closely (measured medians 0.0072 and 0.0028)
    assert med[25.0] < 0.5 * med[1.0] and med[25.0] < 0.005


def test_positions_and_normals_of_a_sphere():
    cam = Camera(position=(0, 0, 10), focal_point=(0, 0, 0), clipping_range=(5, 15),
                 size=(96, 80))
    o, d = cam.rays()
    c, r = np.array([0.3, -0.2, 0.0]), 1.5
    oc = o - c
    b = np.einsum("ijc,ijc->ij", oc, d)
    disc = b * b - (np.einsum("ijc,ijc->ij", oc, oc) - r * r)
    mask = disc > 0
    t = -b - np.sqrt(np.where(mask, disc, 0.0))
    depth = np.where(mask, cam.depth_of_distance(o, d, t), 1.0)
    full = reconstruct_depth(depth, mask).astype(float)
    pos = unproject_depth(full, cam)
    rad = np.linalg.norm(pos - c, axis=-1)
    assert np.abs(rad[mask] - r).max() < 2e-3 * r  # float32 depth
    n = background_normals(pos, cam)
    inner = mask.copy()
    for ax in (0, 1):
        inner &= np.roll(mask, 1, ax) & np.roll(mask, -1, ax)
    exact = (pos - c) / rad[..., None]
    cosang = np.einsum("ijc,ijc->ij", n, exact)[inner]
    assert np.median(cosang) > 0.999 and cosang.min() > 0.9
    assert np.allclose(np.linalg.norm(n, axis=-1), 1.0)
    # every background normal faces the camera
    view = np.asarray(cam.position) - pos
    assert (np.einsum("ijc,ijc->ij", n, view) >= 0).all()


def test_frame_coherence_and_colouring():
    depth, mask, cam = synthetic_depth(128, 96, seed=1)
    first = reconstruct_depth(depth, mask)
    again = reconstruct_depth(depth, mask, previous=first)
    assert np.array_equal(again[mask], first[mask])
    assert np.abs(again - first).max() < 0.02  # w_B = 0.01 barely moves a converged frame
    rgb = chromadepth(first)
    near, far = np.unravel_index(first.argmin(), first.shape), np.unravel_index(
        first.argmax(), first.shape)
    assert rgb[near][0] > rgb[near][2] and rgb[far][2] > rgb[far][0]  # red near, blue far
    iso = depth_isolines(first, 10)
    assert 0 < iso.mean() < 0.2
    img = shade_background(depth, mask, cam)
    assert img.shape == (96, 128, 3) and 0 <= img.min() and img.max() <= 1
