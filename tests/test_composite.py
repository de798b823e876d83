"""Meshes composited into a traced image by depth."""

from __future__ import annotations

import numpy as np
import pyvista as pv

import vesselvtk as vv
from vesselvtk.render.composite import composite_meshes
from vesselvtk.camera import default_camera


def test_mesh_in_front_covers_vessel_and_behind_is_hidden():
    tree = vv.VesselTree([[-10, 0, 0], [10, 0, 0]], [1.0, 1.0], [-1, 0])
    sdf = vv.SkeletonSDF(tree, resolution=48)
    cam = default_camera((-12, 12, -12, 12, -12, 12), (64, 64))
    gbuf = vv.trace(sdf, cam, size=(64, 64))
    depth = np.asarray(gbuf.point_data["depth"]).reshape(64, 64)
    rgba = np.zeros((64, 64, 4), np.uint8)
    rgba[depth[::-1] < 1] = (0, 0, 255, 255)  # the vessel in blue (row 0 at the top)
    toward_camera = np.subtract(cam.position, cam.focal_point)
    toward_camera /= np.linalg.norm(toward_camera)
    front = pv.Sphere(radius=2.0, center=tuple(6.0 * toward_camera + [-5, 0, 0]))
    behind = pv.Sphere(radius=2.0, center=tuple(-6.0 * toward_camera + [5, 0, 0]))
    out = composite_meshes(rgba, depth, cam, [(front, "red", 1.0), (behind, "red", 1.0)])
    x, y, _ = cam.project([[-5, 0, 0], [5, 0, 0]])
    (i0, i1), rows = np.rint(x).astype(int), 63 - np.rint(y).astype(int)
    assert out[rows[0], i0, 0] > 100 and out[rows[0], i0, 2] == 0   # sphere in front: red
    assert tuple(out[rows[1], i1]) == (0, 0, 255, 255)              # sphere behind: vessel
    assert tuple(rgba[rows[0], i0]) == (0, 0, 255, 255)             # input unchanged
