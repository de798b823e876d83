"""The numpy float64 oracle: hand cases, a dense-polygon brute force and invariants."""

import numpy as np
import pytest

from vesselvtk.geometry import exact_sdf, sphere_cone_distance, tree_segments
from sdf_trees import duck_tree, random_tree

# hand cases from shared/reference/baselines.md section 2: (p, a, ra, b, rb, expected)
HAND = [
    ((13, 0, 0), (0, 0, 0), 2.0, (10, 0, 0), 1.0, 2.0),
    ((-4, 0, 0), (0, 0, 0), 2.0, (10, 0, 0), 1.0, 2.0),
    ((-1, 0, 0), (0, 0, 0), 2.0, (10, 0, 0), 1.0, -1.0),
    ((5, 0, 0), (0, 0, 0), 2.0, (10, 0, 0), 1.0, -1.5),
    ((5, 1, 0), (0, 0, 0), 2.0, (10, 0, 0), 1.0, -0.505013),
    ((5, 4, 0), (0, 0, 0), 2.0, (10, 0, 0), 1.0, 2.479950),
    ((0, 5, 0), (0, 0, 0), 2.0, (10, 0, 0), 1.0, 3.0),
    ((5, 1, 0), (10, 0, 0), 1.0, (0, 0, 0), 2.0, -0.505013),
    ((5, 3, 0), (0, 0, 0), 1.0, (10, 0, 0), 1.0, 2.0),
    ((12, 0, 0), (0, 0, 0), 1.0, (10, 0, 0), 1.0, 1.0),
    ((5, 0, 0), (0, 0, 0), 3.0, (1, 0, 0), 1.0, 2.0),
    ((1, 0, 0), (0, 0, 0), 3.0, (1, 0, 0), 1.0, -2.0),
    ((0, 10, 0), (0, 0, 0), 3.0, (1, 0, 0), 1.0, 7.0),
    ((1, 0, 0), (1, 0, 0), 1.0, (0, 0, 0), 3.0, -2.0),
    ((4, 0, 0), (0, 0, 0), 3.0, (2, 0, 0), 1.0, 1.0),
    ((0, 0, 4), (0, 0, 0), 2.0, (0, 0, 0), 1.0, 2.0),
]


@pytest.mark.parametrize("p, a, ra, b, rb, expected", HAND)
def test_hand_cases(p, a, ra, b, rb, expected):
    got = sphere_cone_distance([p], a, b, ra, rb)[0]
    assert got == pytest.approx(expected, abs=1e-6)
    tree = duck_tree([a, b], [ra, rb], [-1, 0])
    d, seg = exact_sdf(tree, [p])
    assert d[0] == pytest.approx(expected, abs=1e-6) and seg[0] == 1


def _hull_distance_2d(q, a2, ra, b2, rb, n=4000):
    """Signed distance from 2D points q to the convex hull of two discs (dense polygon)."""
    from scipy.spatial import ConvexHull
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    circ = np.stack([np.cos(t), np.sin(t)], 1)
    pts = np.concatenate([a2 + ra * circ, b2 + rb * circ])
    hull = ConvexHull(pts)
    poly = pts[hull.vertices]
    p0, p1 = poly, np.roll(poly, -1, axis=0)
    e = p1 - p0
    w = q[:, None, :] - p0[None]
    tt = np.clip(np.sum(w * e, -1) / np.sum(e * e, -1), 0, 1)
    dist = np.linalg.norm(w - tt[..., None] * e, axis=-1).min(1)
    inside = np.all(e[None, :, 0] * w[..., 1] - e[None, :, 1] * w[..., 0] >= 0, axis=1)
    return np.where(inside, -dist, dist)


def test_against_dense_polygon_hull():
    rng = np.random.default_rng(1)
    worst = 0.0
    for case in range(60):
        a = rng.uniform(-5, 5, 3)
        b = a + rng.normal(size=3) * rng.uniform(0, 6)
        ra, rb = rng.uniform(0, 3, 2)
        if case % 10 == 0:
            rb = 0.0
        p = a + rng.normal(size=(40, 3)) * 5
        got = sphere_cone_distance(p, a, b, ra, rb)
        # reduce to 2D: axial coordinate and distance from the axis
        d = b - a
        s = np.linalg.norm(d)
        e = d / s if s > 0 else np.array([1.0, 0, 0])
        x = (p - a) @ e
        rho = np.linalg.norm(np.cross(p - a, e), axis=1)
        ref = _hull_distance_2d(np.stack([x, rho], 1), np.zeros(2), ra, np.array([s, 0.0]), rb)
        tol = 1e-5 * (1 + max(ra, rb))
        worst = max(worst, np.abs(got - ref).max())
        assert np.allclose(got, ref, atol=tol), (case, np.abs(got - ref).max())
    assert worst < 1e-4


def test_union_is_min_and_argmin():
    tree = random_tree(40, seed=3)
    pts = np.random.default_rng(0).uniform(-20, 20, (500, 3))
    d, seg = exact_sdf(tree, pts)
    a, b, ra, rb, ids = tree_segments(tree)
    all_d = np.stack([sphere_cone_distance(pts, a[k], b[k], ra[k], rb[k]) for k in range(len(ids))], 1)
    assert np.allclose(d, all_d.min(1), atol=1e-12)
    chosen = all_d[np.arange(len(pts)), np.searchsorted(ids, seg)]
    assert np.allclose(chosen, all_d.min(1), atol=1e-12)   # argmin up to exact ties
    srt = np.sort(all_d, 1)
    unique = srt[:, 1] - srt[:, 0] > 1e-9
    assert np.array_equal(seg[unique], ids[all_d.argmin(1)][unique])
    d2, seg2 = exact_sdf(tree, pts, chunk=7)   # tiny chunks: same answer
    assert np.allclose(d, d2, atol=1e-12) and np.array_equal(seg[unique], seg2[unique])


def test_offset_precision():
    base = random_tree(30, seed=5)
    off = np.array([1e5, -1e5, 2e5])
    moved = duck_tree(np.asarray(base.points) + off, base.radii, base.parents)
    pts = np.random.default_rng(2).uniform(-10, 10, (300, 3))
    d0, s0 = exact_sdf(base, pts)
    d1, s1 = exact_sdf(moved, pts + off)
    assert np.abs(d0 - d1).max() < 1e-8
    assert np.mean(s0 == s1) > 0.99


def test_degenerate_edges():
    # zero radii: distance to a line segment
    t = duck_tree([[0, 0, 0], [10, 0, 0]], [0.0, 0.0], [-1, 0])
    d, _ = exact_sdf(t, [[5, 3, 4], [-3, 4, 0], [13, 0, 0]])
    assert np.allclose(d, [5, 5, 3])
    # zero-length edge: the larger sphere
    t = duck_tree([[1, 1, 1], [1, 1, 1]], [2.0, 0.5], [-1, 0])
    d, _ = exact_sdf(t, [[1, 1, 5]])
    assert d[0] == pytest.approx(2.0)
    # all zero: a point
    t = duck_tree([[0, 0, 0], [0, 0, 0]], [0.0, 0.0], [-1, 0])
    assert exact_sdf(t, [[3, 4, 0]])[0][0] == pytest.approx(5.0)


def test_no_edges_raises():
    from vesselvtk.errors import TreeError
    with pytest.raises(TreeError, match="no edges"):
        exact_sdf(duck_tree([[0, 0, 0]], [1.0], [-1]), [[0, 0, 0]])
    with pytest.raises(ValueError, match="no edges"):
        exact_sdf(duck_tree(np.zeros((0, 3)), [], []), [[0, 0, 0]])


def test_bad_points_shape():
    with pytest.raises(ValueError, match=r"points must have shape \(M, 3\), got \(4, 2\)"):
        exact_sdf(random_tree(5), np.zeros((4, 2)))
    d, s = exact_sdf(random_tree(5), np.zeros((0, 3)))
    assert d.shape == (0,) and s.shape == (0,)


def test_ray_sphere_cone_matches_marching():
    """The analytic first hit against sphere tracing of the exact distance itself, on random
    round cones (tapered, cylinders, one sphere inside the other) and rays aimed near them
    (grazing, along the axis, through the caps)."""
    from vesselvtk.geometry import ray_sphere_cone

    rng = np.random.default_rng(3)
    checked = 0
    for trial in range(40):
        a = rng.normal(size=3)
        b = a + rng.normal(size=3) * rng.choice([0.0, 0.3, 3.0])
        ra, rb = rng.uniform(0.05, 1.5, 2)
        if trial % 5 == 0:
            rb = ra
        target = a + rng.uniform(-0.3, 1.3) * (b - a) + rng.normal(size=(64, 3)) * max(ra, rb)
        o = target + rng.normal(size=(64, 3)) * 8.0
        if trial % 7 == 0:  # along the axis
            ax = (b - a) / max(np.linalg.norm(b - a), 1e-9)
            o[:16] = a - 6.0 * ax + rng.normal(size=(16, 3)) * 0.2 * ra
            target[:16] = o[:16] + ax
        d = target - o
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        t = ray_sphere_cone(o, d, a, b, ra, rb)
        start = sphere_cone_distance(o, a, b, ra, rb)
        # sphere tracing to 1e-9, with a far limit
        tm = np.zeros(len(o))
        hit = np.zeros(len(o), bool)
        for _ in range(4000):
            dist = sphere_cone_distance(o + tm[:, None] * d, a, b, ra, rb)
            hit |= dist < 1e-9
            tm = np.where(hit, tm, tm + dist)
            if np.all(hit | (tm > 100)):
                break
        ok = start > 1e-6
        hm = hit & ok & (tm < 100)
        assert np.all(np.isfinite(t[hm])), trial
        assert np.allclose(t[hm], tm[hm], atol=1e-6), (trial, np.abs(t[hm] - tm[hm]).max())
        # misses: the analytic miss, or a grazing ray the marching did not finish
        miss = ok & ~hit
        assert np.all(~np.isfinite(t[miss]) | (t[miss] > 99)), trial
        checked += hm.sum()
    assert checked > 1000
