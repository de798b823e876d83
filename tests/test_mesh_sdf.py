"""Mesh SDF vesselvtk.triangle_sdf: the OpenCL volume against the float64 oracle
(mesh_sdf_reference), closed forms (sphere, torus), the sample liver and random closed
meshes; signs against the winding number and VTK's enclosed-point test; bad meshes."""

from __future__ import annotations

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")

import vesselvtk as vv  # noqa: E402
from vesselvtk.triangle_sdf import (MeshError, MeshSDF, MeshVolumeTooLargeError,  # noqa: E402
                                mesh_sdf_reference, mesh_triangles, winding_number)
from vesselvtk.samples import sample_path  # noqa: E402

TOL = 1e-4  # mm, the band target


def _faces(tri):
    tri = np.asarray(tri, np.int64)
    return np.hstack([np.full((len(tri), 1), 3), tri]).ravel()


def torus_mesh(R=10.0, r=3.0, nu=48, nv=24):
    u = np.arange(nu) * 2 * np.pi / nu
    v = np.arange(nv) * 2 * np.pi / nv
    uu, vv_ = np.meshgrid(u, v, indexing="ij")
    pts = np.stack([(R + r * np.cos(vv_)) * np.cos(uu), (R + r * np.cos(vv_)) * np.sin(uu),
                    r * np.sin(vv_)], -1).reshape(-1, 3)
    idx = lambda i, j: (i % nu) * nv + (j % nv)  # noqa: E731
    tri = []
    for i in range(nu):
        for j in range(nv):
            a, b, c, d = idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)
            tri += [(a, b, c), (a, c, d)]
    return pv.PolyData(pts, faces=_faces(tri))


def bumpy_mesh(seed, nsub=2):
    """A random star-shaped closed mesh (an icosphere displaced by random bumps)."""
    rng = np.random.default_rng(seed)
    ico = pv.Icosphere(radius=1.0, nsub=nsub)
    d = np.asarray(ico.points)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    rad = np.ones(len(d))
    for _ in range(5):
        ax = rng.normal(size=3)
        ax /= np.linalg.norm(ax)
        rad += rng.uniform(0.1, 0.3) * np.cos(rng.uniform(1, 4) * np.pi * (d @ ax) + rng.uniform(0, 6))
    pts = rng.uniform(-3, 3, size=3) + rng.uniform(4, 8) * rad[:, None] * d
    return pv.PolyData(pts, faces=ico.faces)


def _check(msdf, mesh, *, n_band=600, n_any=600, seed=0, full=False):
    """Band accuracy, signs and the lower bound of the far field against the oracle."""
    d = np.asarray(msdf.volume.point_data["sdf"], np.float64)
    p = msdf.points()
    rng = np.random.default_rng(seed)
    if full:
        sel = np.arange(len(p))
    else:
        band = np.flatnonzero(np.abs(d) < 2.5 * msdf.voxel_diagonal)
        sel = np.concatenate([rng.choice(band, min(n_band, len(band)), replace=False),
                              rng.choice(len(p), n_any, replace=False)])
    ref = mesh_sdf_reference(mesh, p[sel])
    got = d[sel]
    inband = np.abs(ref) <= msdf.band
    assert inband.sum() > 50
    err = np.abs(got - ref)[inband]
    assert err.max() <= TOL, f"band error {err.max():.2e} mm"
    wrong = (np.sign(got) != np.sign(ref)) & (np.abs(ref) > 1e-5)
    assert not wrong.any(), f"{wrong.sum()} sign errors, e.g. ref {ref[wrong][:3]}"
    # far field: a lower bound of the magnitude, never above it
    assert np.all(np.abs(got) <= np.abs(ref) + TOL)
    # and exact wherever |d| < T - |v - c| (at least the band), the under-estimate bounded
    assert np.max(np.abs(ref) - np.abs(got)) <= 7.0 * msdf.voxel_diagonal
    return ref, got


def test_sphere_closed_form():
    R = 10.0
    ball = pv.Icosphere(radius=R, nsub=4)
    m = MeshSDF(ball, resolution=40)
    _check(m, ball)
    d = np.asarray(m.volume.point_data["sdf"])
    rr = np.linalg.norm(m.points(), axis=1)
    # the icosphere lies between the inscribed (sag) and the circumscribed sphere
    v, f = mesh_triangles(ball)
    c = v[f].mean(1)
    sag = R - np.linalg.norm(c, axis=1).min()
    near = np.abs(rr - R) < m.band
    assert np.all(np.abs(d[near] - (rr[near] - R)) <= sag + TOL)
    far = np.abs(rr - R) > sag + 1e-3
    assert np.all(np.sign(d[far]) == np.sign(rr[far] - R))
    assert np.all(np.abs(d) <= np.abs(rr - R) + sag + TOL)


def test_torus_closed_form():
    R, r = 10.0, 3.0
    tor = torus_mesh(R, r)
    m = vv.mesh_sdf(tor, spacing=0.6)
    d = np.asarray(m.point_data["sdf"])
    p = np.asarray(m.points)
    q = np.hypot(np.hypot(p[:, 0], p[:, 1]) - R, p[:, 2])
    exact = q - r
    # the faceted torus is within its chord sag of the smooth one
    sag = r * (1 - np.cos(np.pi / 24)) + (R + r) * (1 - np.cos(np.pi / 48))
    near = np.abs(exact) < 1.0
    assert np.all(np.abs(d[near] - exact[near]) <= sag + TOL)
    sure = np.abs(exact) > sag + 1e-3
    assert np.all(np.sign(d[sure]) == np.sign(exact[sure]))  # the hole is outside
    msdf = MeshSDF(tor, spacing=0.6)
    _check(msdf, tor, seed=1)


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_sample_liver_band_and_signs():
    liver = pv.read(sample_path("liver_surface.vtp"))
    m = MeshSDF(liver, resolution=64)
    assert m.n_triangles == 5998
    _check(m, liver, n_band=800, n_any=400)
    d = np.asarray(m.volume.point_data["sdf"])
    # VTK's ray-casting inside test (vtkSelectEnclosedPoints) as the independent sign oracle
    inside = pv.PolyData(m.points()).select_enclosed_points(
        liver, tolerance=1e-6, check_surface=False)["SelectedPoints"].astype(bool)
    sure = np.abs(d) > 1e-3
    assert np.sum((d[sure] < 0) != inside[sure]) == 0  # no sign error at any voxel
    assert (d < 0).sum() > 0.2 * d.size


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_closed_meshes_every_voxel(seed):
    mesh = bumpy_mesh(seed)
    m = MeshSDF(mesh, resolution=22)
    ref, got = _check(m, mesh, full=True)
    wn = winding_number(mesh, m.points())
    assert np.all((wn > 0.5) == (ref < 0))  # the oracle's sign agrees with the winding number


def test_like_grid_and_surface_leaving_the_grid():
    tree = vv.VesselTree([[0, 0, 0], [10, 0, 0]], [2.0, 1.0], [-1, 0])
    sdf = vv.SkeletonSDF(tree, resolution=32)
    ball = pv.Icosphere(radius=9.0, center=(4, 0, 0), nsub=3)  # much larger than the grid
    m = MeshSDF(ball, like=sdf)
    assert m.dims == sdf.dims and np.allclose(m.origin, sdf.origin)
    assert m._outside
    img = vv.mesh_sdf(ball, like=sdf.volume)
    assert img.dimensions == sdf.volume.dimensions
    _check(m, ball, n_band=400, n_any=400)


def test_inside_out_mesh_is_flipped_and_input_untouched():
    ball = pv.Icosphere(radius=5.0, nsub=2)
    flipped = ball.copy()
    f = flipped.faces.reshape(-1, 4).copy()
    f[:, [2, 3]] = f[:, [3, 2]]
    flipped.faces = f.ravel()
    before = flipped.copy(deep=True)
    a = vv.mesh_sdf(ball, resolution=24).point_data["sdf"]
    b = vv.mesh_sdf(flipped, resolution=24).point_data["sdf"]
    assert np.allclose(a, b, atol=1e-5)
    assert np.array_equal(flipped.faces, before.faces) and np.array_equal(flipped.points, before.points)


def test_open_mesh_is_refused():
    ball = pv.Icosphere(radius=5.0, nsub=2)
    f = ball.faces.reshape(-1, 4)[1:]  # one triangle removed: a hole of 3 edges
    opened = pv.PolyData(ball.points, faces=f.ravel())
    with pytest.raises(MeshError, match=r"not closed: 3 open edges"):
        vv.mesh_sdf(opened, resolution=16)
    with pytest.raises(MeshError, match=r"open edges"):
        vv.mesh_sdf(pv.Plane(), resolution=16)


def test_inconsistent_orientation_is_refused():
    ball = pv.Icosphere(radius=5.0, nsub=2)
    f = ball.faces.reshape(-1, 4).copy()
    half = np.arange(len(f)) % 2 == 0
    f[half, 2], f[half, 3] = f[half, 3].copy(), f[half, 2].copy()
    bad = pv.PolyData(ball.points, faces=f.ravel())
    with pytest.raises(MeshError, match=r"inconsistent orientation: \d+ edges"):
        vv.mesh_sdf(bad, resolution=16)


def test_empty_and_non_manifold_meshes_are_refused():
    with pytest.raises(MeshError, match="empty"):
        vv.mesh_sdf(pv.PolyData(), resolution=16)
    with pytest.raises(MeshError, match="empty"):
        vv.mesh_sdf(pv.PolyData(np.eye(3)), resolution=16)  # points, no triangles
    # two tetrahedra sharing one edge plus a fin: an edge used by three triangles
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, -1, 0.5]], float)
    tri = [(0, 2, 1), (0, 1, 3), (1, 2, 3), (0, 3, 2), (0, 1, 4)]
    with pytest.raises(MeshError, match="(not manifold|open edges)"):
        vv.mesh_sdf(pv.PolyData(pts, faces=_faces(tri)), resolution=16)
    with pytest.raises(MeshError, match="triangle surface"):
        vv.mesh_sdf(pv.ImageData(dimensions=(3, 3, 3)))


def test_edge_shared_by_four_triangles_is_refused():
    # two closed tetrahedra sharing one edge (0-1): every edge count even, that one 4
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1],
                    [0, -1, 0], [0, 0, -1]], float)
    tet = [(0, 2, 1), (0, 1, 3), (1, 2, 3), (0, 3, 2)]
    other = [(0, 1, 4), (0, 5, 1), (1, 5, 4), (0, 4, 5)]
    with pytest.raises(MeshError, match=r"not manifold: 1 edges are shared by more than two"):
        vv.mesh_sdf(pv.PolyData(pts, faces=_faces(tet + other)), resolution=16)


@pytest.mark.parametrize("flip", [False, True])
def test_half_edge_twins(flip):
    from vesselvtk.triangle_sdf import _checked_triangles

    ball = pv.Icosphere(radius=5.0, nsub=2)
    f = ball.faces.reshape(-1, 4).copy()
    if flip:  # inward: the faces come back flipped, their twins renumbered
        f[:, [2, 3]] = f[:, [3, 2]]
    surf = _checked_triangles(pv.PolyData(ball.points, faces=f.ravel()))
    start = surf.faces.ravel()
    end = np.roll(surf.faces, -1, axis=1).ravel()
    tw = surf.twin
    assert np.all(tw != np.arange(len(tw))) and np.array_equal(tw[tw], np.arange(len(tw)))
    assert np.array_equal(start[tw], end) and np.array_equal(end[tw], start)
    assert np.array_equal(surf.corners, surf.v[surf.faces].transpose(1, 2, 0))


def test_too_large_volume_refused_before_allocating():
    ball = pv.Icosphere(radius=5.0, nsub=1)
    with pytest.raises(MeshVolumeTooLargeError, match="voxels"):
        MeshSDF(ball, spacing=0.001)
    with pytest.raises(ValueError, match="resolution"):
        MeshSDF(ball, resolution=2)


def test_timings_and_repr():
    m = MeshSDF(pv.Icosphere(radius=5.0, nsub=2), resolution=24)
    t = m.timings
    assert set(t) == {"upload", "bin_count", "scan", "bin_fill", "edt", "refine", "total"}
    assert t["total"] >= t["refine"] > 0
    assert "MeshSDF(320 triangles" in repr(m)
