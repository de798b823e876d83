"""The whole-organ tree generator (issue 15): exact counts, deterministic, the statistics of
liver_tree (binary, Murray, taper, inside the liver, outside the tumours), n log n work.

No wall-clock time is asserted (benchmarks/bench_scale.py measures it); the work is
checked through the number of levels of the cluster tree, which bounds the passes."""

from __future__ import annotations

import numpy as np
import pytest

import vesselvtk as vv
from vesselvtk import samples
from vesselvtk.samples import LEAF_RADIUS, MURRAY_EXPONENT, ROOT_RADIUS, large_liver_tree
from sdf_trees import assert_deterministic, liver_fill


@pytest.fixture(scope="module")
def big():
    return large_liver_tree(20000)


@pytest.fixture(scope="module")
def small():
    return large_liver_tree(3000)


@pytest.mark.parametrize("n", [12, 13, 100, 999, 5000])
def test_exact_edge_count(n):
    t = large_liver_tree(n, seed=2)
    assert t.n_edges == n and t.n_nodes == n + 1
    assert t.is_binary and t.n_children[t.root] == 1


def test_bad_arguments():
    with pytest.raises(ValueError, match="at least 12"):
        large_liver_tree(11)
    with pytest.raises(ValueError, match="split"):
        large_liver_tree(100, split=(0.0, 0.5))
    with pytest.raises(ValueError, match="split"):
        large_liver_tree(100, split=(0.7, 0.3))


def test_deterministic(small):
    assert_deterministic(lambda seed: large_liver_tree(3000, seed=seed), small)


def test_parents_first_and_kinds(big):
    assert (big.parents[1:] < np.arange(1, big.n_nodes)).all()
    kind = big.kind
    leaves = (kind == vv.NodeKind.LEAF).sum()
    assert leaves == 20000 // 6
    assert (kind == vv.NodeKind.BRANCH).sum() == leaves - 1  # binary: one fewer
    assert (kind == vv.NodeKind.REGULAR).sum() > 0.5 * big.n_nodes
    assert big.edge_lengths[1:].min() > 0.0


def test_radii_murray_and_taper(small, big):
    g = MURRAY_EXPONENT
    for t in (small, big):
        r = t.radii
        assert r[t.root] == pytest.approx(ROOT_RADIUS, abs=2e-4)
        assert (r[1:] <= r[t.parents[1:]] + 1e-4).all()  # never thicker than the parent
        for b in np.flatnonzero(t.kind == vv.NodeKind.BRANCH)[:300]:
            c1, c2 = t.children(b)
            assert r[b] ** g == pytest.approx(r[c1] ** g + r[c2] ** g, rel=3e-3)
    # 3000 edges (500 leaves): leaf radius as liver_tree, the taper makes up the rest
    leaf = small.kind == vv.NodeKind.LEAF
    np.testing.assert_allclose(small.radii[leaf], LEAF_RADIUS)
    # 20000 edges: Murray alone exceeds the root radius: thinner leaves, one radius
    leaf = big.kind == vv.NodeKind.LEAF
    lr = big.radii[leaf]
    assert lr.max() - lr.min() < 1e-4 and 0.05 < lr[0] < LEAF_RADIUS
    expected = ROOT_RADIUS / (leaf.sum() ** (1 / g))  # balanced or not: sum of r^g is kept
    assert lr[0] == pytest.approx(expected, rel=2e-3)


def test_inside_liver_outside_tumours(big):
    # inside the liver, outside the tumours, and the tree fills the liver
    assert liver_fill(big.points, min_tumour_gap=0.5) < 8.0


def test_cluster_levels_logarithmic():
    # the passes of the generator: one per level of the cluster tree; with cuts at 30..70 %
    # a level shrinks the largest cluster to at most 70 %: levels <= log(m) / log(1 / 0.7) + 1
    rng = np.random.default_rng(0)
    for m in (100, 3000, 30000):
        pts = rng.uniform(size=(m, 3))
        parent, size, cent, term, kids = samples._split_clusters(np.random.default_rng(1), pts,
                                                                 (0.3, 0.7))
        assert len(parent) == 2 * m - 1 and (size[term >= 0] == 1).all()
        assert sorted(term[term >= 0].tolist()) == list(range(m))
        depth = np.zeros(len(parent), int)
        for c in range(1, len(parent)):
            assert parent[c] < c
            depth[c] = depth[parent[c]] + 1
        assert depth.max() <= np.log(m) / np.log(1 / 0.7) + 2
        # centroids are the mean of the cluster's terminals
        leaves_of = {c: [int(term[c])] for c in np.flatnonzero(term >= 0)}
        for c in range(len(parent) - 1, -1, -1):
            if kids[c, 0] >= 0:
                leaves_of[c] = leaves_of[kids[c, 0]] + leaves_of[kids[c, 1]]
        for c in (0, 1, 2, len(parent) // 2):
            np.testing.assert_allclose(cent[c], pts[leaves_of[c]].mean(axis=0), atol=1e-9)
            assert size[c] == len(leaves_of[c])


def test_balanced_split():
    t = large_liver_tree(600, split=(0.5, 0.5))
    assert t.n_edges == 600 and t.is_binary
