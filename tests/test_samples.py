"""The sample data: deterministic, binary, Murray-like, inside the liver, files reproducible."""

from __future__ import annotations

import filecmp

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")

import vesselvtk as vv  # noqa: E402
from vesselvtk import samples  # noqa: E402
from vesselvtk.samples import (LEAF_RADIUS, MURRAY_EXPONENT, ROOT_RADIUS, SAMPLE_DIR,  # noqa: E402
                               SAMPLE_FILES, liver_scene, liver_sdf, liver_tree, tumour_spheres,
                               write_samples)
from sdf_trees import assert_deterministic, liver_fill  # noqa: E402


@pytest.fixture(scope="module")
def tree():
    return liver_tree(1000)


@pytest.fixture(scope="module")
def scene():
    return liver_scene()


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    a = tmp_path_factory.mktemp("samples_a")
    b = tmp_path_factory.mktemp("samples_b")
    return write_samples(a), write_samples(b)


def test_counts_and_speed():
    # pytest asserts no wall-clock time: the cost is in benchmarks/bench_scale.py; here
    # the value that the speed depends on, the number of terminals joined (n_edges // 6)
    t = liver_tree(1000)
    assert t.n_edges == 1000
    assert 50 <= (t.kind == vv.NodeKind.LEAF).sum() <= 1000 // 6
    for n in (12, 50, 333, 2000):
        assert liver_tree(n, seed=3).n_edges == n
    with pytest.raises(ValueError):
        liver_tree(5)


def test_same_tree_every_time(tree):
    assert_deterministic(lambda seed: liver_tree(1000, seed=seed), tree)


def test_binary_and_parents_first(tree):
    assert tree.is_binary
    assert tree.root == 0 and tree.n_children[0] == 1
    assert set(np.unique(tree.n_children)) == {0, 1, 2}
    assert (tree.parents[1:] < np.arange(1, tree.n_nodes)).all()
    # curved branches of several edges: many regular nodes, edges a few mm long
    kind = tree.kind
    assert (kind == vv.NodeKind.REGULAR).sum() > 0.5 * tree.n_nodes
    el = tree.edge_lengths[1:]
    assert 2.5 < np.median(el) < 5.0 and el.max() < 7.0 and el.min() > 0.5


def test_radii(tree):
    r = tree.radii
    assert r[tree.root] == pytest.approx(ROOT_RADIUS, abs=1e-3)
    leaves = tree.kind == vv.NodeKind.LEAF
    np.testing.assert_allclose(r[leaves], LEAF_RADIUS)
    assert r.min() >= LEAF_RADIUS - 1e-9 and r.max() <= ROOT_RADIUS + 1e-9
    # radii never grow from parent to child
    p = tree.parents[1:]
    assert (r[1:] <= r[p] + 1e-4).all()


def test_murray_at_branch_nodes(tree):
    g = MURRAY_EXPONENT
    r = tree.radii
    for b in np.flatnonzero(tree.kind == vv.NodeKind.BRANCH):
        c1, c2 = tree.children(b)
        assert r[b] ** g == pytest.approx(r[c1] ** g + r[c2] ** g, rel=2e-3)


def test_inside_liver_and_outside_tumours(tree):
    # inside the liver, outside the tumours, and the tree fills the liver
    assert liver_fill(tree.points, min_tumour_gap=3.0) < 20.0


def test_liver_bound_size():
    rng = np.random.default_rng(1)
    p = rng.uniform([-130, -100, -80], [130, 100, 80], size=(200000, 3))
    p = p[liver_sdf(p) < 0]
    size = p.max(axis=0) - p.min(axis=0)
    assert 180 < size[0] < 220 and 130 < size[1] < 170 and 100 < size[2] < 135
    # the right lobe (-x) is the bigger one
    assert (p[:, 0] < 0).sum() > 1.3 * (p[:, 0] > 0).sum()


def test_scene_meshes(scene, tree):
    liver = scene["liver"]
    assert liver.n_open_edges == 0 and liver.is_manifold
    assert liver.n_points < 5000
    tumours = scene["tumours"]
    assert 2 <= len(tumours) <= 3
    volumes = [t.volume for t in tumours]
    assert volumes[0] == max(volumes)
    pts, rad, par = tree.points, tree.radii, tree.parents
    e = tree.edge_ids
    for t in tumours:
        assert t.n_open_edges == 0 and t.is_manifold
        assert (liver_sdf(np.asarray(t.points, float)) < -2).all()
        # clinically interesting: some vessel surface 5-15 mm from the tumour surface
        dist, _ = samples._seg_dist(np.asarray(t.points, float), pts[par[e]], pts[e])
        surface_gap = (dist - rad[e]).min(axis=0)
        assert 0.0 < surface_gap.min() < 15.0  # no vessel enters a tumour
        assert ((surface_gap > 0) & (surface_gap < 15.0)).sum() >= 3
    np.testing.assert_array_equal(scene["tree"].points, tree.points)


def test_access_path(scene):
    path = scene["access_path"]
    pts = np.asarray(path.points, float)
    assert path.n_lines >= 1 and len(pts) >= 2
    big = scene["tumours"][0]
    centre = np.asarray(big.points, float).mean(axis=0)
    centres, _ = tumour_spheres()
    np.testing.assert_allclose(pts[-1], centres[0], atol=1e-3)
    assert np.linalg.norm(pts[-1] - centre) < 3.0
    assert liver_sdf(pts[0]) > 10.0  # starts on the skin, outside the liver
    assert (np.asarray(big.points).max(axis=0) > pts[-1]).all()


def test_write_twice_same_bytes(written):
    a, b = written
    assert sorted(a) == sorted(SAMPLE_FILES)
    total = 0
    for name in SAMPLE_FILES:
        assert filecmp.cmp(a[name], b[name], shallow=False), name
        total += a[name].stat().st_size
    assert total < 2 * 1024 * 1024


def test_files_read_back(written):
    a, _ = written
    t = vv.read_tree(a["liver_portal.swc"])
    ref = liver_tree(1000)
    np.testing.assert_array_equal(t.points, ref.points)
    np.testing.assert_array_equal(t.radii, ref.radii)
    np.testing.assert_array_equal(t.parents, ref.parents)
    assert vv.read_tree(a["liver_portal_6k.swc"]).n_edges == 6000
    tum = pv.read(a["tumours.vtp"])
    assert set(np.unique(tum.cell_data["tumour"])) == {0, 1, 2}
    assert pv.read(a["liver_surface.vtp"]).n_open_edges == 0


@pytest.mark.parametrize("name", sorted(SAMPLE_FILES))
def test_shipped_files_are_fresh(written, name):
    shipped = SAMPLE_DIR / name
    if not shipped.is_file():
        pytest.skip("no sample_trees/ folder (not a source checkout)")
    fresh = written[0][name]
    if name.endswith(".swc"):
        assert shipped.read_bytes() == fresh.read_bytes()
        return
    if shipped.read_bytes() == fresh.read_bytes():
        return
    # another VTK version may decimate / smooth a little differently: same content then
    old, new = pv.read(shipped), pv.read(fresh)
    assert old.n_points == new.n_points and old.n_cells == new.n_cells
    np.testing.assert_allclose(old.points, new.points, atol=1e-3)


def test_sample_path():
    path = samples.sample_path("liver_portal.swc")
    assert path.name == "liver_portal.swc" and path.is_file()
    with pytest.raises(ValueError):
        samples.sample_path("nope.swc")


def test_sample_path_generates_into_cache(tmp_path, monkeypatch):
    monkeypatch.setattr(samples, "SAMPLE_DIR", tmp_path / "absent")
    monkeypatch.setenv("VESSELVTK_CACHE", str(tmp_path / "cache"))
    path = samples.sample_path("access_path.vtp")
    assert path == tmp_path / "cache" / "access_path.vtp" and path.is_file()
    assert (tmp_path / "cache" / "liver_portal.swc").is_file()
