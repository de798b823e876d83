"""Filters never modify their inputs: every public entry point that takes a tree, a mesh, an
array or a camera leaves it exactly as it was (values, arrays, flags), and the files it
reads keep their bytes."""

from __future__ import annotations

import copy
import hashlib

import numpy as np
import pytest
import pyvista as pv

import vesselvtk as vv
from vesselvtk.camera import Camera, default_camera
from vesselvtk.samples import sample_path


def _mesh_state(mesh):
    return (np.array(mesh.points), {k: np.array(mesh.point_data[k]) for k in mesh.point_data},
            {k: np.array(mesh.cell_data[k]) for k in mesh.cell_data}, mesh.n_cells)


def _same(a, b):
    if isinstance(a, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray):
        return a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
    return a == b


def _tree_state(tree):
    return (np.array(tree.points), np.array(tree.radii), np.array(tree.parents))


@pytest.fixture(scope="module")
def scene():
    tree = vv.samples.liver_tree(n_edges=150)
    tumour = pv.read(sample_path("tumours.vtp")).extract_surface(algorithm="dataset_surface")
    path = pv.read(sample_path("access_path.vtp"))
    return tree, tumour, path


def test_tree_filters_leave_the_tree(scene, tmp_path):
    tree, tumour, path = scene
    before = _tree_state(tree)
    lay = vv.layout_tree(tree)
    lay.to_polydata(mode="radial")
    vv.write_tree(tree, tmp_path / "t.vtp")
    sdf = vv.SkeletonSDF(tree, resolution=32)
    sdf.to_mesh()
    pts = np.random.default_rng(0).normal(size=(50, 3)) * 20
    p0 = pts.copy()
    vv.exact_sdf(tree, pts)
    sdf.distance(pts)
    vv.convolution_surface(tree, resolution=32)
    vv.at_risk(tree, surfaces=[tumour], path=path, path_radius=1.0)
    vv.analysis.risk_polydata(tree, surfaces=[tumour])
    tree.branch_table()
    assert _same(_tree_state(tree), before)
    assert np.array_equal(pts, p0)


def test_mesh_inputs_unchanged(scene):
    tree, tumour, path = scene
    t0, p0 = _mesh_state(tumour), _mesh_state(path)
    vv.at_risk(tree, surfaces=[tumour], path=path, path_radius=1.0)
    vv.analysis.surface_distance(tree, tumour)
    vv.analysis.path_distance(tree, path, 1.0)
    mesh = vv.SkeletonSDF(tree, resolution=32).to_mesh()
    m0 = _mesh_state(mesh)
    vv.compare_surface(mesh, tree)
    assert _same(_mesh_state(mesh), m0)
    assert _same(_mesh_state(tumour), t0) and _same(_mesh_state(path), p0)
    line = tree.to_polydata()
    l0 = _mesh_state(line)
    line.vessel.tree()
    line.vessel.layout()
    line.vessel.sdf(resolution=24)
    assert _same(_mesh_state(line), l0)


def test_array_and_camera_inputs_unchanged(scene):
    tree = scene[0]
    rng = np.random.default_rng(1)
    values = rng.random((40, 32, 3))
    weights = (rng.random((40, 32)) > 0.7).astype(float)
    weights[0, 0] = np.nan
    values[weights == 0] = np.nan
    v0, w0 = values.copy(), weights.copy()
    vv.pull_push(values, weights, k=3)
    assert np.array_equal(values, v0, equal_nan=True)
    assert np.array_equal(weights, w0, equal_nan=True)
    sdf = vv.SkeletonSDF(tree, resolution=48)
    vtk_cam = default_camera(tree.surface_bounds, (64, 48)).to_vtk()
    state = (vtk_cam.GetPosition(), vtk_cam.GetFocalPoint(), vtk_cam.GetViewUp(),
             vtk_cam.GetClippingRange(), vtk_cam.GetViewAngle())
    g = vv.trace(sdf, vtk_cam, size=(64, 48))
    frame = vv.FramePipeline(sdf, size=(64, 48))
    frame.render(vtk_cam)
    assert (vtk_cam.GetPosition(), vtk_cam.GetFocalPoint(), vtk_cam.GetViewUp(),
            vtk_cam.GetClippingRange(), vtk_cam.GetViewAngle()) == state
    cam = Camera.from_vtk(vtk_cam, (64, 48))
    c0 = copy.deepcopy(cam)
    vv.trace(sdf, cam, size=(64, 48))
    assert cam == c0
    # a G-buffer handed out is the caller's: the next frame does not change it
    seg0 = np.array(g.point_data["segment"])
    vv.trace(sdf, default_camera(tree.surface_bounds, (64, 48), azimuth=90), size=(64, 48))
    assert np.array_equal(np.asarray(g.point_data["segment"]), seg0)


def test_readers_leave_files(tmp_path):
    for name in ("liver_portal.swc", "tumours.vtp"):
        src = sample_path(name)
        digest = hashlib.sha256(src.read_bytes()).hexdigest()
        if name.endswith(".swc"):
            vv.read_tree(src)
        else:
            pv.read(src)
        assert hashlib.sha256(src.read_bytes()).hexdigest() == digest
