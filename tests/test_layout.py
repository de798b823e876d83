"""Tests of the 2D layout (Algorithm 1 of Lichtenberg et al., VCBM 2019, section 3.1)."""

from __future__ import annotations

import warnings
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import vesselvtk as vv
from vesselvtk.layout import TreeLayout, closeness_weights, layout_tree

from sdf_trees import DATA  # $VESSELVTK_DATA or ../shared/data


# -- helpers ------------------------------------------------------------------------------
def make_tree(parents, seed=0):
    parents = np.asarray(parents, dtype=np.int64)
    rng = np.random.default_rng(seed)
    n = len(parents)
    pts = np.zeros((n, 3))
    for i in range(1, n):  # parents come first in these trees
        pts[i] = pts[parents[i]] + rng.normal(size=3) + [0, 0, 1]
    return vv.VesselTree(pts, np.full(n, 0.5), parents)


@st.composite
def any_trees(draw, max_nodes=60):
    """Random recursive trees: multifurcations, roots with several children."""
    n = draw(st.integers(2, max_nodes))
    parents = [-1] + [draw(st.integers(0, i - 1)) for i in range(1, n)]
    return make_tree(parents, seed=n)


@st.composite
def binary_trees(draw, max_nodes=60):
    """Random binary trees whose root has one child (the paper's assumption)."""
    n = draw(st.integers(2, max_nodes))
    parents = [-1, 0]
    kids = [1, 0]
    for i in range(2, n):
        free = [j for j in range(1, i) if kids[j] < 2]
        j = free[draw(st.integers(0, len(free) - 1))]
        parents.append(j)
        kids[j] += 1
        kids.append(0)
    return make_tree(parents, seed=n)


def subtree_members(lay):
    """For each layout index, the layout indices of its subtree (itself included)."""
    members = [[i] for i in range(lay.n_nodes)]
    for i in range(lay.n_nodes - 1, 0, -1):   # children after parents
        members[lay.parent[i]].extend(members[i])
    return members


def layout_children(lay):
    out = [[] for _ in range(lay.n_nodes)]
    for i, p in enumerate(lay.parent):
        if p >= 0:
            out[p].append(i)
    return out


# -- the hand-computed example ------------------------------------------------------------
# Tree (ids): 0 root - 1 regular - 2 branch n1; 2 -> 3 (A), 4 (B);
# 3 -> 5 (C), 6 regular -> 7 (D, leaf); 5 -> 8 (E), 9 (F); 4 -> 10 (G), 11 (H).
# Leaves: D, E, F, G, H (five). T_r = {0, 2, 3, 4, 5, 7, 8, 9, 10, 11}: N_r = 10, ph = 0.4.
# Weights (T_r nodes in each subtree): E = F = D = G = H = 1, C = 3, B = 3, A = 5.
# Algorithm 1 as printed (lines 5-14):
#
# n1: (h, s) = (0.5, 1), range [r1, r2] = [0, 1]; c1 = A (w1 = 5), c2 = B (w2 = 3):
#   5-6: s(A) = 1 - sqrt(min(5/3, 1)) = 0;  s(B) = 1 - sqrt(3/5) = 1 - 0.7745967 = 0.2254033
#   7:   rt = (3*0 + 5*1)/8 = 0.625
#   8:   wr = (3/5) ** (0.4 * 5/3) = 0.6 ** (2/3) = exp(-0.5108256 * 2/3) = exp(-0.3405504)
#           = 0.7113787;  wr - 1 = -0.2886213
#   9:   m1 = -0.2886213 * (0/2 + 0.625/2 - 0.5) = -0.2886213 * -0.1875 = 0.0541165
#   10:  m2 = -0.2886213 * (0.625/2 + 1/2 - 0.5) = -0.2886213 * 0.3125 = -0.0901942
#   A: [0.0541165, 0.6791165], h(A) = 0.3666165
#   B: [0.625 - 0.0901942, 1 - 0.0901942] = [0.5348058, 0.9098058], h(B) = 0.7223058
# A: range [0.0541165, 0.6791165], h(A) = 0.3666165; c1 = C (w1 = 3), c2 = D (w2 = 1):
#   5-6: s(C) = 0 - 1 = -1;  s(D) = 0 - sqrt(1/3) = -0.5773503
#   7:   rt = (1*0.0541165 + 3*0.6791165)/4 = 2.0914660/4 = 0.5228665
#   8:   wr = (1/3) ** (0.4 * 3) = exp(-1.2 * 1.0986123) = exp(-1.3183347) = 0.2675805
#           wr - 1 = -0.7324195
#   9:   m1 = -0.7324195 * ((0.0541165 + 0.5228665)/2 - 0.3666165)
#           = -0.7324195 * (0.2884915 - 0.3666165) = -0.7324195 * -0.078125 = 0.0572203
#   10:  m2 = -0.7324195 * ((0.5228665 + 0.6791165)/2 - 0.3666165)
#           = -0.7324195 * (0.6009915 - 0.3666165) = -0.7324195 * 0.234375 = -0.1716608
#   C: [0.1113368, 0.5800868], h(C) = 0.3457118
#   D: [0.5228665 - 0.1716608, 0.6791165 - 0.1716608] = [0.3512057, 0.5074557],
#      h(D) = 0.4293307 (the light leaf pulled from 0.6009915 most of the way to h(A))
# C: E, F equal weights: wr = 1, m = 0, s = -1 - 1 = -2, rt = 0.3457118:
#   h(E) = (0.1113368 + 0.3457118)/2 = 0.2285243;  h(F) = (0.3457118 + 0.5800868)/2 = 0.4628993
# B: G, H equal weights: s = 0.2254033 - 1 = -0.7745967, rt = 0.7223058:
#   h(G) = (0.5348058 + 0.7223058)/2 = 0.6285558;  h(H) = (0.7223058 + 0.9098058)/2 = 0.8160558
# Scaling s: max 1, min -2, s' = (s + 2)/3:
#   root, n1: 1; A: 0.6666667; B: 0.7418011; C: 0.3333333; D: 0.4742166; E, F: 0;
#   G, H: 0.4084678.  h is in [0, 1] already and is left as is.
HAND_PARENTS = [-1, 0, 1, 2, 2, 3, 3, 6, 5, 5, 4, 4]
HAND = {  # node id: (h, s)
    0: (0.5, 1.0), 2: (0.5, 1.0),
    3: (0.3666165, 0.6666667), 4: (0.7223058, 0.7418011),
    5: (0.3457118, 0.3333333), 7: (0.4293307, 0.4742166),
    8: (0.2285243, 0.0), 9: (0.4628993, 0.0),
    10: (0.6285558, 0.4084678), 11: (0.8160558, 0.4084678),
}


def test_hand_computed_five_leaves():
    tree = make_tree(HAND_PARENTS)
    lay = layout_tree(tree)
    assert isinstance(lay, TreeLayout)
    assert lay.ph == pytest.approx(0.4)
    assert sorted(lay.nodes.tolist()) == sorted(HAND)
    for node, (h, s) in HAND.items():
        i = lay.index_of(node)
        assert lay.h[i] == pytest.approx(h, abs=1e-6), node
        assert lay.s[i] == pytest.approx(s, abs=1e-6), node
    assert lay.w[lay.index_of(3)] == 5 and lay.w[lay.index_of(4)] == 3
    np.testing.assert_allclose(lay.h_range[lay.index_of(7)], [0.3512057, 0.5074557], atol=1e-6)
    np.testing.assert_allclose(lay.h_range[lay.index_of(4)], [0.5348058, 0.9098058], atol=1e-6)
    # chains: the trunk 0-1-2 and the reduced edge 3-6-7
    assert lay.chains[lay.index_of(2)].tolist() == [1, 2]
    assert lay.chains[lay.index_of(7)].tolist() == [6, 7]
    assert lay.parent[lay.index_of(7)] == lay.index_of(3)


def test_hand_example_no_overlap_with_ph_zero():
    # ph = 0: wr = 1, no shift; A gets [0, 0.625] (h = 0.3125), B [0.625, 1] (h = 0.8125)
    lay = layout_tree(make_tree(HAND_PARENTS), ph=0)
    assert lay.h[lay.index_of(3)] == pytest.approx(0.3125)
    assert lay.h[lay.index_of(4)] == pytest.approx(0.8125)


def test_p_h_alias():
    tree = make_tree(HAND_PARENTS)
    a = layout_tree(tree, ph=0.3)
    b = layout_tree(tree, p_h=0.3)
    np.testing.assert_array_equal(a.h, b.h)
    assert b.p_h == b.ph == 0.3
    assert layout_tree(tree, ph=0.3, p_h=0.3).ph == 0.3
    with pytest.raises(ValueError, match="not both"):
        layout_tree(tree, ph=0.3, p_h=0.5)
    with pytest.raises(ValueError, match="p_h"):
        layout_tree(tree, p_h=float("nan"))


# -- Algorithm 1 as printed, written out independently --------------------------------------
def printed_algorithm_1(parents, ph=None):
    """Algorithm 1 of the paper, straight from its text, for a binary tree whose root has
    one child: returns {node id: (h, s)} for the nodes of T_r.

    Written from the printed lines only (no vesselvtk helpers). c1 is the child that
    comes first breadth first from the root (children by ascending id), which is the
    order ``layout_tree`` documents.
    """
    parents = [int(p) for p in parents]
    n = len(parents)
    root = parents.index(-1)
    kids = [[] for _ in range(n)]
    for i, p in enumerate(parents):
        if p >= 0:
            kids[p].append(i)
    # breadth-first rank (children ascending)
    rank, queue = {}, [root]
    while queue:
        nxt = []
        for node in queue:
            rank[node] = len(rank)
            nxt.extend(sorted(kids[node]))
        queue = nxt
    # T_r: root, branch and leaf nodes; reduced children found by walking down chains
    def reduced_end(node):
        while len(kids[node]) == 1:
            node = kids[node][0]
        return node

    red_kids = {}

    def collect(node):
        ends = sorted((reduced_end(c) for c in kids[node]), key=lambda e: rank[e])
        red_kids[node] = ends
        for e in ends:
            collect(e)

    collect(root)
    n_r = len(red_kids)
    if ph is None:
        ph = 4.0 / n_r

    def weight(node):             # number of T_r nodes in the subtree, itself included
        return 1 + sum(weight(c) for c in red_kids[node])

    h, s = {root: 0.5}, {root: 1.0}
    n1 = red_kids[root][0]
    h[n1], s[n1] = 0.5, 1.0

    def child_layout(ni, r1, r2):
        if len(red_kids[ni]) == 2:                                  # line 2
            c1, c2 = red_kids[ni]                                   # line 3
            w1, w2 = float(weight(c1)), float(weight(c2))           # line 4
            s[c1] = s[ni] - math.sqrt(min(w1 / w2, 1.0))            # line 5
            s[c2] = s[ni] - math.sqrt(min(w2 / w1, 1.0))            # line 6
            rt = (w2 * r1 + w1 * r2) / (w1 + w2)                    # line 7
            wr = min(w1 / w2, w2 / w1) ** (ph * max(w1 / w2, w2 / w1))   # line 8
            m1 = (wr - 1.0) * (0.5 * r1 + 0.5 * rt - h[ni])         # line 9
            m2 = (wr - 1.0) * (0.5 * rt + 0.5 * r2 - h[ni])         # line 10
            h[c1] = ((r1 + m1) + (rt + m1)) / 2.0                   # line 11
            h[c2] = ((rt + m2) + (r2 + m2)) / 2.0                   # line 12
            child_layout(c1, r1 + m1, rt + m1)                      # line 13
            child_layout(c2, rt + m2, r2 + m2)                      # line 14

    child_layout(n1, 0.0, 1.0)
    lo, hi = min(s.values()), max(s.values())
    return {k: (h[k], (s[k] - lo) / (hi - lo) if hi > lo else 1.0) for k in h}


def random_binary_parents(n, seed):
    """A random binary tree of n nodes whose root (0) has one child; ids are not in
    breadth-first order, regular (one-child) nodes occur."""
    rng = np.random.default_rng(seed)
    parents, kids = [-1, 0], [1, 0]
    for i in range(2, n):
        free = [j for j in range(1, i) if kids[j] < 2]
        j = free[rng.integers(len(free))]
        parents.append(j)
        kids[j] += 1
        kids.append(0)
    return parents


@pytest.mark.parametrize("n, seed", [(5, 0), (6, 1), (9, 2), (17, 3), (40, 4), (77, 5),
                                     (120, 6), (150, 7), (231, 8), (260, 9), (300, 10),
                                     (300, 11)])
def test_matches_printed_algorithm(n, seed):
    parents = random_binary_parents(n, seed)
    tree = make_tree(parents, seed=seed)
    for ph in (None, 0.05, 1.0):
        expected = printed_algorithm_1(parents, ph)
        lay = layout_tree(tree, ph=ph)
        assert sorted(lay.nodes.tolist()) == sorted(expected)
        h = np.array([expected[int(k)][0] for k in lay.nodes])
        s = np.array([expected[int(k)][1] for k in lay.nodes])
        np.testing.assert_allclose(lay.h, h, rtol=0, atol=1e-12)
        np.testing.assert_allclose(lay.s, s, rtol=0, atol=1e-12)


def test_printed_reference_reproduces_hand_example():
    expected = printed_algorithm_1(HAND_PARENTS)
    for node, (h, s) in HAND.items():
        assert expected[node][0] == pytest.approx(h, abs=1e-6), node
        assert expected[node][1] == pytest.approx(s, abs=1e-6), node


def test_unbalanced_children_both_move_toward_parent():
    # n1 (1) has a leaf (2) and a complete binary subtree of 63 T_r nodes under 3
    parents = [-1, 0, 1, 1]
    for i in range(31):              # nodes 3 + i get children 4 + 2i, 5 + 2i
        parents += [3 + i, 3 + i]
    tree = make_tree(parents)
    lay = layout_tree(tree)
    flat = layout_tree(tree, ph=0)                       # no offsets: w_r = 1
    i1, leaf, big = lay.index_of(1), lay.index_of(2), lay.index_of(3)
    assert lay.w[leaf] == 1 and lay.w[big] == 63 and lay.n_nodes == 66
    wr = (1 / 63) ** ((4 / 66) * 63)                     # line 8, about 1.4e-7
    hn = lay.h[i1]
    assert hn == 0.5
    # unshifted: the leaf (c1, first breadth first) gets [0, 1/64], the subtree [1/64, 1]
    assert flat.h[leaf] == pytest.approx(1 / 128) and flat.h[big] == pytest.approx(65 / 128)
    for c in (leaf, big):
        assert abs(lay.h[c] - hn) < abs(flat.h[c] - hn)             # both move toward h(n1)
        assert lay.h[c] - hn == pytest.approx(wr * (flat.h[c] - hn), rel=1e-9, abs=1e-15)
        assert abs(lay.h[c] - hn) < 1e-6                             # ... and nearly onto it
    # the light leaf hangs (almost) straight below n1, its range centred on h(n1)
    np.testing.assert_allclose(lay.h_range[leaf], [0.5 - 1 / 128, 0.5 + 1 / 128], atol=1e-6)
    np.testing.assert_allclose(lay.h_range[big], [0.5 - 63 / 128, 0.5 + 63 / 128], atol=1e-6)
    # a milder imbalance moves the children part of the way
    mild = layout_tree(tree, ph=0.01)
    wr = (1 / 63) ** (0.01 * 63)
    for c in (leaf, big):
        assert mild.h[c] - hn == pytest.approx(wr * (flat.h[c] - hn), rel=1e-9)
        assert abs(flat.h[c] - hn) > abs(mild.h[c] - hn) > abs(lay.h[c] - hn)


# -- properties ---------------------------------------------------------------------------
def check_basic(tree, lay):
    assert lay.h.dtype == np.float64 and lay.s.dtype == np.float64
    assert np.all((lay.h >= 0) & (lay.h <= 1)) and np.all((lay.s >= 0) & (lay.s <= 1))
    assert lay.nodes[0] == tree.root and lay.parent[0] == -1
    assert sorted(lay.nodes.tolist()) == sorted(tree.reduced.nodes.tolist())
    assert lay.s[0] == 1.0 and lay.h[0] == 0.5
    root_is_branch = tree.n_children[tree.root] >= 2
    for i in range(1, lay.n_nodes):
        p = lay.parent[i]
        if p == 0 and not root_is_branch:
            assert lay.s[i] == 1.0 and lay.h[i] == 0.5        # the root's child n1
        else:
            assert lay.s[i] < lay.s[p]                          # strictly down
    # chains are those of the given tree's T_r
    red = tree.reduced
    for i, node in enumerate(lay.nodes):
        j = int(np.flatnonzero(red.nodes == node)[0])
        assert lay.chains[i].tolist() == red.chains[j].tolist()
        assert lay.nodes[lay.parent[i]] == red.nodes[red.parent[j]] if i else True


def check_polydata(tree, lay):
    for mode in ("linear", "radial"):
        poly = lay.to_polydata(mode)
        assert poly.n_points == tree.n_nodes
        seg = poly.cell_data["segment"] if tree.n_edges else np.zeros(0, int)
        assert sorted(seg.tolist()) == tree.edge_ids.tolist()      # every edge exactly once
        assert poly.n_lines == tree.n_edges
        if tree.n_edges:
            lines = poly.lines.reshape(-1, 3)
            assert np.all(lines[:, 0] == 2)
            np.testing.assert_array_equal(lines[:, 2], seg)         # cell ends at its edge's child
            np.testing.assert_array_equal(lines[:, 1], tree.parents[seg])
            rgb = poly.cell_data["rgb"]
            assert rgb.dtype == np.uint8 and rgb.shape == (tree.n_edges, 3)
            np.testing.assert_array_equal(rgb, np.round(lay.edge_colors()[seg] * 255))
        assert np.all(np.isfinite(poly.point_data["h"])) and np.all(np.isfinite(poly.point_data["s"]))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(binary_trees())
def test_properties_binary(tree):
    lay = layout_tree(tree)
    check_basic(tree, lay)
    # the heavier child gets the larger h-range
    width = lay.h_range[:, 1] - lay.h_range[:, 0]
    for kids in layout_children(lay):
        if len(kids) == 2:
            a, b = kids
            if lay.w[a] > lay.w[b]:
                assert width[a] > width[b]
            elif lay.w[a] == lay.w[b]:
                assert width[a] == pytest.approx(width[b])
            # h is the centre of its range, and the ranges stay inside the parent's
            for c in kids:
                assert lay.h[c] == pytest.approx(lay.h_range[c].mean())
                p = lay.parent[c]
                assert lay.h_range[p, 0] - 1e-12 <= lay.h_range[c, 0] <= lay.h_range[c, 1] \
                    <= lay.h_range[p, 1] + 1e-12
            # lines 9-12: each child's centre moves from the centre of its unshifted
            # range [r1, rt] or [rt, r2] toward h(parent) by the factor wr
            p = lay.parent[a]
            (r1, r2), w1, w2 = lay.h_range[p], lay.w[a], lay.w[b]
            rt = (w2 * r1 + w1 * r2) / (w1 + w2)
            wr = min(w1 / w2, w2 / w1) ** (lay.ph * max(w1 / w2, w2 / w1))
            for c, centre in ((a, (r1 + rt) / 2), (b, (rt + r2) / 2)):
                assert lay.h[c] - lay.h[p] == pytest.approx(wr * (centre - lay.h[p]), abs=1e-12)
                assert abs(lay.h[c] - lay.h[p]) <= abs(centre - lay.h[p]) + 1e-12


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(any_trees())
def test_properties_any_tree(tree):
    lay = layout_tree(tree)
    check_basic(tree, lay)
    check_polydata(tree, lay)


def assert_disjoint_siblings(lay):
    members = subtree_members(lay)
    for kids in layout_children(lay):
        spans = sorted((lay.h[members[c]].min(), lay.h[members[c]].max()) for c in kids)
        for (lo1, hi1), (lo2, hi2) in zip(spans, spans[1:]):
            assert hi1 < lo2, (spans, kids)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(any_trees())
def test_equal_weights_give_disjoint_sibling_intervals(tree):
    # every subtree weight 1: wr = 1 everywhere, no overlap
    lay = layout_tree(tree, weights=np.ones(tree.n_nodes), accumulate=False)
    assert_disjoint_siblings(lay)


def test_balanced_tree_default_weights_disjoint():
    parents = [-1, 0]                # root, n1, then a complete binary tree of depth 5
    for i in range(1, 32):
        parents += [i, i]
    tree = make_tree(parents)
    lay = layout_tree(tree)
    assert_disjoint_siblings(lay)
    leaves = np.sort(lay.h[tree.n_children[lay.nodes] == 0])
    np.testing.assert_allclose(np.diff(leaves), 1 / 32)            # even spacing
    assert np.allclose(lay.s[tree.n_children[lay.nodes] == 0], 0)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(any_trees())
def test_radial_geometry(tree):
    lay = layout_tree(tree)
    poly = lay.to_polydata("radial")
    pts = poly.points
    assert np.allclose(pts[:, 2], 0)
    np.testing.assert_allclose(pts[tree.root], 0, atol=1e-6)
    xy = pts[lay.nodes, :2].astype(np.float64)
    r = np.hypot(xy[:, 0], xy[:, 1])
    np.testing.assert_allclose(r, 1 - lay.s, atol=1e-6)               # radius = 1 - s
    far = r > 1e-3
    angle = np.mod(np.arctan2(xy[far, 1], xy[far, 0]), 2 * np.pi)
    diff = np.angle(np.exp(1j * (angle - 2 * np.pi * lay.h[far])))
    np.testing.assert_allclose(diff, 0, atol=1e-3)                     # angle = 2 pi h
    assert r.max() <= 1 + 1e-6
    # linear: x = h, y = s (the root drawn root_length above its child)
    lin = lay.to_polydata("linear", root_length=0.0).points
    np.testing.assert_allclose(lin[lay.nodes, 0], lay.h, atol=1e-6)
    np.testing.assert_allclose(lin[lay.nodes, 1], lay.s, atol=1e-6)


def test_regular_nodes_lie_on_their_reduced_edge():
    tree = make_tree(HAND_PARENTS)
    lay = layout_tree(tree)
    poly = lay.to_polydata("linear")
    pts = poly.points[:, :2]
    a, b, mid = pts[3], pts[7], pts[6]                  # 3 - 6 - 7
    cross = (b - a)[0] * (mid - a)[1] - (b - a)[1] * (mid - a)[0]
    assert abs(cross) < 1e-6
    assert 0 < np.dot(mid - a, b - a) < np.dot(b - a, b - a)
    assert pts[0, 1] == pytest.approx(1 + 0.05)        # root stub above n1
    np.testing.assert_array_equal(poly.point_data["node"], np.arange(tree.n_nodes))


def test_edge_colors():
    tree = make_tree(HAND_PARENTS)
    lay = layout_tree(tree)
    colors = lay.edge_colors()
    assert colors.shape == (tree.n_nodes, 3)
    assert np.isnan(colors[tree.root]).all()
    assert np.all((colors[1:] >= 0) & (colors[1:] <= 1))
    # a chain shares its reduced edge's colour, that of HSV(h, s, 1) of its child node
    np.testing.assert_allclose(colors[6], colors[7])
    from matplotlib.colors import hsv_to_rgb
    i = lay.index_of(7)
    np.testing.assert_allclose(colors[7], hsv_to_rgb([lay.h[i], lay.s[i], 1.0]))
    assert np.allclose(colors[1], [0, 1, 1])            # trunk: h = 0.5, s = 1: cyan


# -- weights ------------------------------------------------------------------------------
def test_weights_array_and_callable():
    tree = make_tree(HAND_PARENTS)
    ones = np.ones(tree.n_nodes)
    a = layout_tree(tree, weights=ones)
    b = layout_tree(tree, weights=lambda t: np.ones(t.n_nodes))
    c = layout_tree(tree, weights="nodes")
    np.testing.assert_allclose(a.h, b.h)
    np.testing.assert_allclose(a.h, c.h)
    # full-tree counts: A's side holds 3, 5, 6, 7, 8, 9 (6 nodes), B's 4, 10, 11 (3)
    assert a.w[a.index_of(3)] == 6 and a.w[a.index_of(4)] == 3
    # reduced-node indicator summed over subtrees = the default
    ind = np.zeros(tree.n_nodes)
    ind[tree.reduced.nodes] = 1
    np.testing.assert_allclose(layout_tree(tree, weights=ind).h, layout_tree(tree).h)
    # accumulate=False: values at reduced nodes are the subtree weights themselves
    direct = np.zeros(tree.n_nodes)
    direct[[3, 4]] = [1, 9]
    direct[[5, 7, 8, 9, 10, 11]] = 1
    d = layout_tree(tree, weights=direct, accumulate=False, ph=0)
    assert d.h[d.index_of(3)] == pytest.approx(0.05)    # range [0, 0.1]
    assert d.h[d.index_of(4)] == pytest.approx(0.55)    # range [0.1, 1]


def test_weights_errors():
    tree = make_tree(HAND_PARENTS)
    with pytest.raises(ValueError, match="reference_point"):
        layout_tree(tree, weights="distance")
    with pytest.raises(ValueError, match="shape"):
        layout_tree(tree, weights=np.ones(3))
    with pytest.raises(ValueError, match="> 0"):
        layout_tree(tree, weights=np.zeros(tree.n_nodes))
    with pytest.raises(ValueError, match="weights"):
        layout_tree(tree, weights="bogus")
    with pytest.raises(ValueError, match="ph"):
        layout_tree(tree, ph=-1)
    with pytest.raises(ValueError, match="mode"):
        layout_tree(tree).to_polydata("polar")


def mirrored_tree():
    """n1 at the origin with two mirror-image subtrees at x < 0 and x > 0."""
    pts = [[0, 0, -10], [0, 0, 0]]
    parents = [-1, 0]
    for side in (-1, 1):
        base = len(pts)
        pts += [[side * 10, 0, 5], [side * 15, 0, 10], [side * 15, 5, 15], [side * 20, 0, 15]]
        parents += [1, base, base + 1, base + 1]
    return vv.VesselTree(np.array(pts, float), np.ones(len(pts)), parents)


def test_distance_weights():
    tree = mirrored_tree()
    left, right = 3, 7          # the branch nodes of the two sides
    plain = layout_tree(tree)
    width = lambda lay, n: np.diff(lay.h_range[lay.index_of(n)])[0]
    assert width(plain, left) == pytest.approx(width(plain, right))
    near_left = layout_tree(tree, weights="distance", reference_point=(-20, 0, 15))
    assert width(near_left, left) > width(near_left, right)
    near_right = layout_tree(tree, weights="distance", reference_point=(20, 0, 15))
    assert width(near_right, right) > width(near_right, left)
    c = closeness_weights(tree, (-20, 0, 15), scale=1.0)
    assert c.max() == 1.0 and np.all(c > 0)


# -- multifurcations, size, edge cases ------------------------------------------------------
def test_multifurcation_and_branching_root():
    # root 0 with three children; node 2 with four children
    parents = [-1, 0, 0, 0, 2, 2, 2, 2]
    tree = make_tree(parents)
    lay = layout_tree(tree)
    check_basic(tree, lay)
    check_polydata(tree, lay)
    assert lay.nodes.max() < tree.n_nodes                  # no node added by binarized()
    assert [int(lay.nodes[p]) for p in lay.parent[1:]].count(0) == 3
    assert_disjoint_siblings(layout_tree(tree, weights=np.ones(8), accumulate=False))


def test_small_trees():
    one = vv.VesselTree([[0, 0, 0]], [1], [-1])
    lay = layout_tree(one)
    assert lay.nodes.tolist() == [0] and lay.h.tolist() == [0.5] and lay.s.tolist() == [1.0]
    assert lay.to_polydata().n_lines == 0
    path = make_tree([-1, 0, 1, 2])
    lay = layout_tree(path)
    assert lay.nodes.tolist() == [0, 3] and lay.s.tolist() == [1.0, 1.0]
    assert lay.to_polydata().n_lines == 3
    assert "TreeLayout" in repr(lay) and set(lay.as_dict()) >= {"nodes", "h", "s"}


def test_deep_tree_is_iterative():
    # a 6000-node caterpillar: a long spine with a leaf at every spine node
    n_spine = 3000
    parents = [-1]
    for i in range(1, n_spine):
        parents.append(2 * (i - 1) if i > 1 else 0)
        parents.append(len(parents) - 1)
    parents = parents[:-1]
    tree = make_tree(parents)
    lay = layout_tree(tree)
    check_basic(tree, lay) if lay.n_nodes < 500 else None
    assert np.all((lay.h >= 0) & (lay.h <= 1)) and np.all((lay.s >= 0) & (lay.s <= 1))
    assert lay.to_polydata().n_lines == tree.n_edges


# -- real data and rendering ----------------------------------------------------------------
def read_swc(path):
    try:
        return vv.read_tree(path)
    except (AttributeError, ImportError):     # io not there: a minimal SWC reader
        a = np.loadtxt(path, comments="#")
        ids = a[:, 0].astype(int)
        index = {v: i for i, v in enumerate(ids)}
        parents = [index.get(int(p), -1) if p >= 0 else -1 for p in a[:, 6]]
        return vv.VesselTree(a[:, 2:5], a[:, 5], parents)


@pytest.mark.skipif(not DATA.is_dir(), reason=f"real data folder {DATA} not found")
@pytest.mark.parametrize("name", ["brava/BH0002.CNG.swc", "navis_neuron/722817260.swc"])
def test_real_trees(name):
    path = DATA / name
    if not path.is_file():
        pytest.skip(f"{path} not found")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tree = read_swc(path)
    lay = layout_tree(tree)
    check_basic(tree, lay)
    for mode in ("linear", "radial"):
        seg = lay.to_polydata(mode).cell_data["segment"]
        assert np.array_equal(np.sort(seg), tree.edge_ids)


def test_plot_layout_png(tmp_path):
    pytest.importorskip("pyvista")
    from vesselvtk.views import plot_layout

    lay = layout_tree(make_tree(HAND_PARENTS))
    for mode in ("linear", "radial"):
        out = plot_layout(lay, tmp_path / f"{mode}.png", mode=mode, size=(160, 120),
                          width_by_radius=True, title="t")
        assert Path(out).stat().st_size > 500
        import pyvista as pv

        img = pv.read(out)
        pixels = np.asarray(img.active_scalars).reshape(-1, img.active_scalars.shape[-1])
        assert len(np.unique(pixels[:, :3], axis=0)) > 3          # something coloured was drawn
