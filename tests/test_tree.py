"""The tree model: validation, derived topology, binarization."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import vesselvtk as vv
from vesselvtk.tree import NodeKind


def random_tree(rng, n, max_children=2):
    """Random tree of n nodes whose nodes have at most max_children children."""
    parents = np.full(n, -1, dtype=np.int64)
    counts = np.zeros(n, dtype=np.int64)
    for i in range(1, n):
        while True:
            p = int(rng.integers(0, i))
            if counts[p] < max_children:
                break
        parents[i] = p
        counts[p] += 1
    points = np.cumsum(rng.normal(size=(n, 3)), axis=0)
    radii = rng.uniform(0.2, 2.0, size=n)
    return vv.VesselTree(points, radii, parents)


@st.composite
def trees(draw, max_children=4):
    n = draw(st.integers(1, 60))
    seed = draw(st.integers(0, 2**31))
    return random_tree(np.random.default_rng(seed), n, max_children)


Y = vv.VesselTree([[0, 0, 0], [0, 0, 10], [-5, 0, 15], [5, 0, 15]], [2.0, 1.5, 1.0, 1.0], [-1, 0, 1, 1])


def test_arrays_and_edges():
    assert Y.points.dtype == np.float64 and Y.points.shape == (4, 3)
    assert Y.radii.dtype == np.float64 and Y.parents.dtype == np.int64
    assert Y.edges.tolist() == [[0, 1], [1, 2], [1, 3]]
    assert Y.edge_ids.tolist() == [1, 2, 3]
    assert Y.edge_lengths[1] == 10.0 and Y.edge_lengths[0] == 0.0
    assert Y.is_binary
    with pytest.raises(ValueError, match="read-only"):
        Y.points[0, 0] = 1.0


@pytest.mark.parametrize(
    ("points", "radii", "parents", "match", "nodes"),
    [
        (np.zeros((0, 3)), [], [], "empty tree", None),
        ([[0, 0, 0], [np.nan, 0, 0]], [1, 1], [-1, 0], "non-finite coordinates", [1]),
        ([[0, 0, 0], [1, 0, 0]], [1, np.inf], [-1, 0], "non-finite radius", [1]),
        ([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [1, -1, -2], [-1, 0, 1], "negative radius", [1, 2]),
        ([[0, 0, 0], [1, 0, 0]], [1, 1], [-1, 7], "out of range", [1]),
        ([[0, 0, 0], [1, 0, 0]], [1, 1], [1, 0], "no root", None),
        ([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], [1] * 4, [-1, 0, 3, 2], "cycle", [2, 3]),
        ([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [1] * 3, [-1, 2, 2], "cycle", [1, 2]),
        ([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [1] * 3, [-1, -1, 1], "forest", [0, 1]),
        ([[0, 0, 0], [1, 0, 0]], [1, 1], [-1, 0.5], "not an integer", [1]),
        ([[0, 0], [1, 0]], [1, 1], [-1, 0], r"shape \(N, 3\)", None),
        ([[0, 0, 0], [1, 0, 0]], [1], [-1, 0], "differ in length", None),
    ],
)
def test_validation_names_nodes(points, radii, parents, match, nodes):
    with pytest.raises(vv.TreeError, match=match) as info:
        vv.VesselTree(points, radii, parents, source="tree.swc")
    assert isinstance(info.value, ValueError)
    assert str(info.value).startswith("tree.swc: ")
    if nodes is not None:
        assert info.value.nodes == nodes


def test_forest_keeps_largest_with_warning():
    points = np.arange(15, dtype=float).reshape(5, 3)
    with pytest.warns(UserWarning, match="kept the largest tree"):
        tree = vv.VesselTree(points, [1] * 5, [-1, -1, 1, 2, 0], forest="largest")
    assert tree.n_nodes == 3
    assert tree.original_ids.tolist() == [1, 2, 3]
    np.testing.assert_array_equal(tree.points, points[[1, 2, 3]])
    assert tree.parents.tolist() == [-1, 0, 1]


def test_zero_radii_are_raised_and_counted():
    with pytest.warns(UserWarning, match="2 radii of 0 raised to 0.15"):
        tree = vv.VesselTree(np.eye(3), [0.3, 0.0, 0.0], [-1, 0, 1])
    assert tree.radii.tolist() == [0.3, 0.15, 0.15]
    with pytest.warns(UserWarning, match="raised to 0.01"):
        tree = vv.VesselTree(np.eye(3), [0.0, 0.0, 0.4], [-1, 0, 1], min_radius=0.01)
    assert tree.radii.min() == 0.01


def test_error_type_and_location():
    err = vv.TreeError("malformed line", nodes=[4], path="a.swc", line=12)
    assert str(err) == "a.swc:12: malformed line at node [4]"
    assert str(err.with_location("b.swc")) == "b.swc:12: malformed line at node [4]"
    many = vv.TreeError("bad", nodes=range(30))
    assert "30 in all" in str(many)


def test_kinds_and_reduced_tree():
    # root 0 - 1 - 2 (branch) -> 3 (branch) -> 5, 6 ; 2 -> 4
    tree = vv.VesselTree(np.arange(21, dtype=float).reshape(7, 3), [1] * 7, [-1, 0, 1, 2, 2, 3, 3])
    kinds = [NodeKind.NAMES[k] for k in tree.kind]
    assert kinds == ["root", "regular", "branch", "branch", "leaf", "leaf", "leaf"]
    red = tree.reduced
    assert red.nodes.tolist() == [0, 2, 3, 4, 5, 6]
    assert red.parent.tolist() == [-1, 0, 1, 1, 2, 2]
    assert [c.tolist() for c in red.chains] == [[], [1, 2], [3], [4], [5], [6]]
    assert red.edge_of.tolist() == [-1, 1, 1, 2, 3, 4, 5]
    assert [c.tolist() for c in red.children] == [[1], [2, 3], [4, 5], [], [], []]
    assert tree.strahler.tolist() == [2, 2, 2, 2, 1, 1, 1]
    assert tree.subtree_size.tolist() == [7, 6, 5, 3, 1, 1, 1]
    assert tree.depth.tolist() == [0, 1, 2, 3, 3, 4, 4]


def test_branch_table():
    # an L-shaped root branch (3 + 4 = 7 long, chord 5) splitting into two straight leaves
    pts = [[0, 0, 0], [0, 0, 3], [0, 4, 3], [0, 4, 5], [0, 6, 3]]
    tree = vv.VesselTree(pts, [2.0, 2.0, 1.0, 0.5, 0.5], [-1, 0, 1, 2, 2])
    table = tree.branch_table()
    assert table["start"].tolist() == [0, 2, 2]
    assert table["end"].tolist() == [2, 3, 4]
    assert table["n_edges"].tolist() == [2, 1, 1]
    np.testing.assert_allclose(table["length"], [7, 2, 2])
    np.testing.assert_allclose(table["tortuosity"], [7 / 5, 1, 1])
    # edge means 2.0 (length 3) and 1.5 (length 4): (6 + 6) / 7
    np.testing.assert_allclose(table["mean_radius"], [12 / 7, 0.75, 0.75])
    np.testing.assert_allclose(table["min_radius"], [1.0, 0.5, 0.5])
    assert table["strahler"].tolist() == [2, 1, 1]
    assert table["parent_branch"].tolist() == [-1, 0, 0]
    import pyvista as pv

    assert pv.Table(table).n_rows == 3


def test_binarized_star_and_root():
    star = vv.VesselTree(np.eye(4) [:, :3] * 5, [1, 1, 1, 1], [-1, 0, 0, 0])
    b = star.binarized()
    assert b.is_binary and b.n_children[b.root] == 1
    assert b.parents.tolist() == [4, 0, 5, 5, -1, 0]
    assert b.original_ids.tolist() == [0, 1, 2, 3, 0, 0]
    assert b.original_edges.tolist() == [-1, 1, 2, 3, -1, -1]
    assert Y.binarized() is Y


@settings(max_examples=60, deadline=None)
@given(trees(max_children=5))
def test_binarized_properties(tree):
    b = tree.binarized()
    assert b.n_children.max(initial=0) <= 2
    if tree.n_nodes > 1:
        assert b.n_children[b.root] == 1
    n = tree.n_nodes
    # existing nodes keep ids, positions and radii; added nodes copy their original
    np.testing.assert_array_equal(b.points[:n], tree.points)
    np.testing.assert_array_equal(b.points, tree.points[b.original_ids])
    np.testing.assert_array_equal(b.radii, tree.radii[b.original_ids])
    # every original edge survives once, and new edges have zero length
    kept = b.original_edges[b.original_edges >= 0]
    assert sorted(kept.tolist()) == tree.edge_ids.tolist()
    new = b.edge_ids[b.original_edges[b.edge_ids] < 0]
    np.testing.assert_allclose(b.edge_lengths[new], 0.0)
    # ancestry is kept: the original parent of every original node is an ancestor in b
    for e in tree.edge_ids:
        q = b.parents[e]
        while b.original_edges[q] < 0 and b.parents[q] >= 0 and b.original_ids[q] != tree.parents[e]:
            q = b.parents[q]
        assert b.original_ids[q] == tree.parents[e]


@settings(max_examples=60, deadline=None)
@given(trees(max_children=3))
def test_reduced_tree_covers_every_edge_once(tree):
    red = tree.reduced
    chained = np.concatenate([np.zeros(0, np.int64), *red.chains])
    assert sorted(chained.tolist()) == tree.edge_ids.tolist()
    assert (tree.kind[red.nodes] != NodeKind.REGULAR).all()
    for i in range(1, red.n_nodes):
        chain = red.chains[i]
        assert chain[-1] == red.nodes[i]
        assert tree.parents[chain[0]] == red.nodes[red.parent[i]]
        assert (tree.kind[chain[:-1]] == NodeKind.REGULAR).all()
    assert tree.subtree_size[tree.root] == tree.n_nodes
    np.testing.assert_allclose(tree.subtree_sum(np.ones(tree.n_nodes)), tree.subtree_size)


def test_to_polydata():
    poly = Y.to_polydata()
    assert poly.n_points == 4 and poly.n_lines == 3
    assert poly.cell_data["segment"].tolist() == [1, 2, 3]
    np.testing.assert_array_equal(poly.point_data["Radius"], Y.radii)
    assert poly.lines.reshape(-1, 3)[:, 1:].tolist() == Y.edges.tolist()


def test_copy_does_not_touch_the_original():
    t2 = Y.copy(radii=[3, 3, 3, 3])
    assert Y.radii[0] == 2.0 and t2.radii[0] == 3.0


def test_import_is_cheap_and_makes_no_opencl_context():
    code = (
        "import time, sys; t = time.perf_counter(); import vesselvtk; "
        "dt = time.perf_counter() - t; "
        "print(dt, 'pyopencl' in sys.modules, 'vtk' in sys.modules or 'pyvista' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    dt, cl_loaded, vtk_loaded = out.stdout.split()
    assert cl_loaded == "False" and vtk_loaded == "False"
    assert float(dt) < 1.0


def test_public_names_resolve():
    import types

    for name in vv._LAZY:
        value = getattr(vv, name)
        assert isinstance(value, types.ModuleType) == (name in vv._MODULES), name
    assert callable(vv.trace) and callable(vv.read_tree) and callable(vv.pull_push)
