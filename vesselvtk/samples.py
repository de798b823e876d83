"""Deterministic sample data: liver-like portal vein trees, a liver, tumours, an access path.

Everything here is made by numpy's ``np.random.default_rng(seed)`` and plain float64
arithmetic, in millimetres, in patient coordinates (LPS, as in DICOM): ``+x`` to the
patient's left, ``+y`` posterior, ``+z`` superior. The liver is an implicit shape
(:func:`liver_sdf`), about 200 x 150 x 120 mm, with the bigger right lobe at ``-x``.

The tree generator (:func:`liver_tree`) is a "constructive optimisation lite" in the
spirit of CCO (Schreiner & Buxbaum 1993; Karch et al. 1999):

1. Terminal points are drawn uniformly in the liver and ordered by farthest-point
   sampling, so the first terminals are spread over the whole organ (they make the
   main trunks) and later ones fill the gaps.
2. The tree starts at the hilum (porta hepatis) with one root segment. Each new
   terminal is joined to the nearest existing segment that it can reach without
   leaving the liver, entering a tumour or passing closer than ``clearance`` to another
   segment; the new bifurcation is pulled a little towards the terminal (less for big
   subtrees), as a length-minimising bifurcation would be. Each join adds one
   bifurcation, so the tree is binary and its root has exactly one child.
3. Growth stops when the skeleton is long enough for ``n_edges`` edges of about
   ``EDGE_LENGTH`` mm (or when there are ``n_edges / 6`` terminals).
4. Each branch (root/bifurcation/leaf to the next) becomes a smooth Hermite curve that
   leaves its bifurcation along the parent's direction, with a small random wiggle,
   cut into edges of about equal length; the number of edges per branch is allotted
   by largest remainders so that the tree has **exactly** ``n_edges`` edges.
5. Radii: leaves get ``LEAF_RADIUS`` (0.3 mm); at every bifurcation Murray's law holds
   exactly, ``r_parent**g = r_1**g + r_2**g`` with ``g = MURRAY_EXPONENT`` (2.6), where
   ``r_parent`` is the bifurcation node's radius and ``r_1``, ``r_2`` those of its two
   children; along a branch (between bifurcations) the radius grows linearly towards
   the root, by ``beta`` mm per mm of arc length, with ``beta`` found by bisection so
   that the root radius is ``ROOT_RADIUS`` (5 mm). (A linear taper keeps the big
   vessels thick: with a few hundred leaves Murray's law alone reaches only about 2 mm.)

Coordinates are rounded to 1e-3 mm and radii to 1e-4 mm, which keeps the files short
and hides last-bit differences between numpy builds.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from .tree import VesselTree

__all__ = ["liver_sdf", "liver_tree", "large_liver_tree", "liver_scene", "tumour_spheres", "sample_path",
           "write_samples", "SAMPLE_FILES", "ROOT_RADIUS", "LEAF_RADIUS", "MURRAY_EXPONENT",
           "EDGE_LENGTH", "HILUM"]

#: Radius of the root (portal vein at the hilum), mm.
ROOT_RADIUS = 5.0
#: Radius of every leaf, mm.
LEAF_RADIUS = 0.3
#: Murray exponent g in r_parent**g = r_1**g + r_2**g.
MURRAY_EXPONENT = 2.6
#: Target edge length, mm (edges come out between about 1.5 and 6 mm).
EDGE_LENGTH = 3.5
#: Position of the root node: the porta hepatis on the visceral (inferior) surface, mm.
HILUM = np.array([-8.0, 18.0, -30.0])
# the first bifurcation (right / left portal vein) and the ends of the two first branches
_PORTAL_BIFURCATION = np.array([-6.0, 14.0, -8.0])
_RIGHT_PV_END = np.array([-78.0, 12.0, 2.0])
_LEFT_PV_END = np.array([70.0, -22.0, 18.0])

#: The files :func:`write_samples` writes, and what each holds.
SAMPLE_FILES = {
    "liver_portal.swc": "portal vein tree, liver_tree(1000)",
    "liver_portal_6k.swc": "portal vein tree, liver_tree(6000)",
    "liver_surface.vtp": "closed liver surface (triangles)",
    "tumours.vtp": "the tumours, one closed surface each, point and cell data 'tumour' (id)",
    "access_path.vtp": "needle path from the skin to the largest tumour's centre (polyline)",
}

def _check_n_edges(n_edges) -> int:
    """``n_edges`` as an int, at least 12 (the generated trees' smallest)."""
    n = int(n_edges)
    if n < 12:
        raise ValueError(f"n_edges must be at least 12, got {n}")
    return n


# --------------------------------------------------------------------------------------
# the liver shape


def _ellipsoid(p, centre, axes):
    """Approximate signed distance to an ellipsoid (I. Quilez), negative inside."""
    q = (p - centre) / axes
    k0 = np.linalg.norm(q, axis=-1)
    k1 = np.linalg.norm(q / axes, axis=-1)
    return k0 * (k0 - 1.0) / np.maximum(k1, 1e-12)


def _smin(a, b, k):
    """Polynomial smooth minimum (smooth union) with blend width ``k``."""
    h = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b + (a - b) * h - k * h * (1.0 - h)


# (centre, semi-axes) of the lobes, mm
_RIGHT_LOBE = (np.array([-38.0, 8.0, 0.0]), np.array([64.0, 72.0, 58.0]))
_LEFT_LOBE = (np.array([42.0, -14.0, 16.0]), np.array([60.0, 46.0, 27.0]))
_CAUDATE = (np.array([-2.0, 40.0, 4.0]), np.array([22.0, 20.0, 30.0]))
# the visceral impression (stomach, duodenum, kidney) carved out of the underside
_VISCERAL = (np.array([22.0, 12.0, -88.0]), np.array([95.0, 80.0, 52.0]))


def liver_sdf(points):
    """Signed distance (approximately, in mm) to the sample liver surface; negative inside.

    The liver is a smooth union of three ellipsoids (the big right lobe at ``-x``, the
    flat left lobe reaching to ``+x`` and the caudate lobe behind), with the visceral
    impression carved out of its underside. It measures about 200 x 150 x 120 mm.

    Parameters
    ----------
    points : (..., 3) array_like
        Positions in mm (LPS: ``+x`` left, ``+y`` posterior, ``+z`` superior).

    Returns
    -------
    ndarray, shape (...)
        The signed distance: < 0 inside, 0 on the surface, > 0 outside. It is exact
        near the surface of each ellipsoid only; use it as an implicit function.

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.samples import liver_sdf
    >>> bool(liver_sdf([-40.0, 0.0, 0.0]) < 0), bool(liver_sdf([0.0, 0.0, 200.0]) > 0)
    (True, True)
    """
    p = np.asarray(points, dtype=np.float64)
    right = _ellipsoid(p, *_RIGHT_LOBE)
    left = _ellipsoid(p, *_LEFT_LOBE)
    caudate = _ellipsoid(p, *_CAUDATE)
    d = _smin(_smin(right, left, 22.0), caudate, 10.0)
    carve = _ellipsoid(p, *_VISCERAL)
    return -_smin(-d, carve, 12.0)  # smooth subtraction


# --------------------------------------------------------------------------------------
# tumours


def tumour_spheres(seed=0):
    """Centres and radii (mm) of the sample tumours of ``seed``: 3 spheres inside the liver.

    The tumours are placed deterministically (two in the right lobe, one in the left),
    jittered by ``seed``; :func:`liver_tree` grows its vessels around them and
    :func:`liver_scene` meshes them. The first is the largest.

    Returns
    -------
    centres : (3, 3) ndarray
    radii : (3,) ndarray

    Examples
    --------
    >>> from vesselvtk.samples import tumour_spheres, liver_sdf
    >>> c, r = tumour_spheres()
    >>> bool((liver_sdf(c) < -r).all())
    True
    """
    rng = np.random.default_rng([seed, 7])
    centres = np.array([[-62.0, -12.0, 12.0], [-30.0, 38.0, -8.0], [48.0, -20.0, 20.0]])
    radii = np.array([19.0, 11.0, 9.0])
    centres = centres + rng.uniform(-4.0, 4.0, size=centres.shape)
    radii = radii * rng.uniform(0.92, 1.08, size=3)
    radii[1:] = np.minimum(radii[1:], 0.95 * radii[0])
    return np.round(centres, 3), np.round(radii, 3)


def _domain_sdf(p, centres, radii, margin):
    """Liver minus the tumours grown by ``margin``: where vessel centrelines may run."""
    d = liver_sdf(p)
    if centres is None or len(centres) == 0:
        return d
    t = np.linalg.norm(p[..., None, :] - centres, axis=-1) - (radii + margin)
    return np.maximum(d, -t.min(axis=-1))


# --------------------------------------------------------------------------------------
# tree growth


def _seg_dist(p, a, b):
    """Distance from points p (M, 3) or (3,) to segments a-b (S, 3): (M, S) or (S,),
    plus the parameter of the closest point."""
    ab = b - a
    den = np.maximum((ab * ab).sum(-1), 1e-12)
    if p.ndim == 1:
        t = np.clip(((p - a) * ab).sum(-1) / den, 0.0, 1.0)
        return np.linalg.norm(a + t[:, None] * ab - p, axis=-1), t
    t = np.clip(((p[:, None, :] - a) * ab).sum(-1) / den, 0.0, 1.0)
    return np.linalg.norm(a + t[..., None] * ab - p[:, None, :], axis=-1), t


def _grow_skeleton(rng, inside, n_edges, *, clearance=2.5, k_candidates=12):
    """Grow the branch skeleton (bifurcations and terminals joined by straight segments).

    Returns node positions (M, 3), parents (M,), and the number of terminals.
    """
    # candidate terminals: uniform in the domain, ordered by farthest-point sampling
    lo = np.array([-110.0, -80.0, -65.0])
    hi = np.array([110.0, 85.0, 65.0])
    n_cand = 24000
    cand = rng.uniform(lo, hi, size=(3 * n_cand, 3))
    cand = cand[inside(cand, 3.0)][:n_cand]
    max_leaves = max(2, n_edges // 6)
    target_length = n_edges * EDGE_LENGTH

    cap = 2 * max_leaves + 4
    pos = np.zeros((cap, 3))
    par = np.full(cap, -1, dtype=np.int64)
    leaves = np.zeros(cap, dtype=np.int64)  # terminals in the subtree (flow)
    # the scaffold: the portal trunk to its bifurcation, the right and left portal veins
    scaffold = [HILUM, _PORTAL_BIFURCATION, _RIGHT_PV_END, _LEFT_PV_END]
    pos[:4] = scaffold
    par[:4] = [-1, 0, 1, 1]
    leaves[:4] = [2, 2, 1, 1]
    n, n_leaves = 4, 2
    total = float(sum(np.linalg.norm(pos[i] - pos[par[i]]) for i in (1, 2, 3)))
    dmin = np.min([np.linalg.norm(cand - q, axis=1) for q in scaffold], axis=0)
    used = np.zeros(len(cand), bool)
    while n_leaves < max_leaves and total < target_length:
        dm = np.where(used, -1.0, dmin)
        j = int(np.argmax(dm))
        if dm[j] <= 0:
            break
        used[j] = True
        t = cand[j]
        dmin = np.minimum(dmin, np.linalg.norm(cand - t, axis=1))
        ids = np.arange(1, n)
        a, b = pos[par[ids]], pos[ids]
        dist, s = _seg_dist(t, a, b)
        if dist.min() < 3.0:
            continue  # already supplied: a segment runs right past it
        seg_len = np.linalg.norm(b - a, axis=1)
        order = np.argsort(dist, kind="stable")[:k_candidates]
        # sample points on every segment for the clearance test
        chosen = None
        for k in order:
            if seg_len[k] < 4.0:
                continue
            lo_s = 2.0 / seg_len[k]
            sk = float(np.clip(s[k], lo_s, 1.0 - lo_s))
            x0 = a[k] + sk * (b[k] - a[k])
            pull = 0.35 / (1.0 + leaves[ids[k]]) ** 0.5
            x = x0 + pull * (t - x0)
            if not inside(x[None], 1.0)[0]:
                x = x0
            if np.linalg.norm(t - x) < 3.0:
                continue
            # the three new straight pieces must stay inside and clear of other segments
            u = np.linspace(0.0, 1.0, 9)[:, None]
            new = t - x
            samples = x + u[2:] * new
            if not inside(samples, 0.5).all():
                continue
            pieces = np.concatenate([a[k] + u[1:-1] * (x - a[k]), x + u[1:-1] * (b[k] - x)])
            if not inside(pieces, 0.5).all():
                continue
            others = np.ones(n - 1, bool)
            others[k] = False
            if others.any():
                dd, _ = _seg_dist(samples, a[others], b[others])
                if dd.min() < clearance:
                    continue
            chosen = (k, x)
            break
        if chosen is None:
            continue
        k, x = chosen
        child = ids[k]
        xb, tb = n, n + 1
        pos[xb], par[xb] = x, par[child]
        par[child] = xb
        pos[tb], par[tb] = t, xb
        leaves[xb] = leaves[child]
        leaves[tb] = 1
        q = xb
        while q >= 0:
            leaves[q] += 1
            q = par[q]
        n += 2
        n_leaves += 1
        total += float(np.linalg.norm(t - x) + np.linalg.norm(x - a[k]) + np.linalg.norm(b[k] - x)
                       - seg_len[k])
    return pos[:n].copy(), par[:n].copy(), n_leaves


def _allot(lengths, n_edges):
    """Edges per branch: at least one, proportional to length, summing to n_edges."""
    nb = len(lengths)
    if n_edges < nb:
        raise ValueError(f"n_edges={n_edges} is too small for {nb} branches")
    ideal = lengths * (n_edges / lengths.sum())
    k = np.maximum(1, np.floor(ideal)).astype(np.int64)
    rest = n_edges - int(k.sum())
    frac = ideal - k
    if rest > 0:
        k[np.argsort(-frac, kind="stable")[:rest]] += 1
    while rest < 0:  # only possible through the max(1, .) floor
        can = np.flatnonzero(k > 1)
        drop = can[np.argsort(frac[can], kind="stable")[: -rest]]
        k[drop] -= 1
        rest = n_edges - int(k.sum())
    return k


def _hermite(p0, p1, m0, m1, u):
    u = u[:, None]
    h00 = 2 * u**3 - 3 * u**2 + 1
    h10 = u**3 - 2 * u**2 + u
    h01 = -2 * u**3 + 3 * u**2
    h11 = u**3 - u**2
    return h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1


def _unit(v):
    return v / max(float(np.linalg.norm(v)), 1e-12)


def liver_tree(n_edges=1000, *, seed=0, avoid_tumours=True):
    """A deterministic portal-vein-like vessel tree in the sample liver (mm).

    See the module docstring for the method. The tree is binary (every branch node
    has exactly two children, the root exactly one), its branches are smooth curves
    of several short edges (about ``EDGE_LENGTH`` = 3.5 mm; 1.5 to 6 mm), the root sits
    at the hilum with radius 5 mm, the leaves have radius 0.3 mm, and Murray's law
    ``r**2.6 = r1**2.6 + r2**2.6`` holds at every branch node (to the 1e-4 mm rounding).
    Every node lies inside :func:`liver_sdf` and outside the tumours of
    :func:`tumour_spheres` (by ``avoid_tumours``), with a 4 mm margin.

    Parameters
    ----------
    n_edges : int, default: 1000
        The number of edges; the tree has exactly this many (and ``n_edges + 1`` nodes).
        At least 12.
    seed : int, default: 0
        Seed of ``np.random.default_rng``; the same seed gives the same tree on every
        machine.
    avoid_tumours : bool, default: True
        Grow around the tumours of ``tumour_spheres(seed)`` (as vessels in a liver with
        metastases are displaced), so that :func:`liver_scene` is consistent.

    Returns
    -------
    VesselTree
        Node ids are parents-first (depth first from the root, id 0). Point data
        ``type``: the SWC type column, 1 for the root and 3 for the rest.

    Examples
    --------
    >>> from vesselvtk.samples import liver_tree
    >>> tree = liver_tree(300)
    >>> tree.n_edges, tree.is_binary, round(float(tree.radii[tree.root]), 3)
    (300, True, 5.0)
    """
    n_edges = _check_n_edges(n_edges)
    rng = np.random.default_rng(seed)
    if avoid_tumours:
        centres, radii_t = tumour_spheres(seed)
    else:
        centres, radii_t = None, None

    def inside(p, margin):
        return _domain_sdf(p, centres, radii_t, 4.0) < -margin

    pos, par, _ = _grow_skeleton(rng, inside, n_edges)
    m = len(pos)
    children = [[] for _ in range(m)]
    for i in range(1, m):
        children[par[i]].append(i)
    # branches in depth-first order, the bigger subtree first
    size = np.ones(m, dtype=np.int64)
    bfs = [0]
    for q in bfs:
        bfs.extend(children[q])
    for q in bfs[:0:-1]:
        size[par[q]] += size[q]
    order = []
    stack = [0]
    while stack:
        q = stack.pop()
        order.append(q)
        kids = sorted(children[q], key=lambda c: (size[c], -c))  # pushed small first
        stack.extend(kids)
    branches = order[1:]  # reduced nodes in DFS order; branch i ends at node i
    lengths = np.array([np.linalg.norm(pos[b] - pos[par[b]]) for b in branches])
    k_edges = _allot(lengths, n_edges)

    # tangents: a branch leaves its start along the parent branch's end direction
    chord_dir = {b: _unit(pos[b] - pos[par[b]]) for b in branches}
    points = [HILUM.copy()]
    parents = [-1]
    tree_id = {0: 0}
    for b, k in zip(branches, k_edges):
        a = par[b]
        p0, p1 = pos[a], pos[b]
        ell = float(np.linalg.norm(p1 - p0))
        c = chord_dir[b]
        d_in = chord_dir[a] if a != 0 else c
        t0 = _unit(0.55 * d_in + c)
        t1 = c
        kids = children[b]
        if kids:
            t1 = _unit(c + 0.5 * _unit(sum(chord_dir[x] for x in kids)))
        u = np.linspace(0.0, 1.0, int(k) + 1)
        curve = _hermite(p0, p1, t0 * ell, t1 * ell, u)
        if k > 1:
            side = _unit(np.cross(c, rng.normal(size=3)))
            amp = min(0.05 * ell, 2.5) * rng.normal()
            curve = curve + np.sin(np.pi * u)[:, None] * amp * side
            if not inside(curve[1:-1], 0.3).all():
                curve = p0 + u[:, None] * (p1 - p0)
        prev = tree_id[a]
        for i in range(1, int(k) + 1):
            points.append(curve[i])
            parents.append(prev)
            prev = len(points) - 1
        tree_id[b] = prev
    points = np.round(np.asarray(points), 3)
    parents = np.asarray(parents, dtype=np.int64)

    radii = _murray_radii(points, parents)
    types = np.full(len(points), 3, dtype=np.int64)
    types[0] = 1
    return VesselTree(points, radii, parents, point_data={"type": types})


def _murray_radii(points, parents, g=MURRAY_EXPONENT):
    """Leaf radius, exact Murray at branch nodes, linear taper beta per mm; root = ROOT_RADIUS."""
    n = len(points)
    nchild = np.bincount(parents[1:], minlength=n)
    edge_len = np.zeros(n)
    edge_len[1:] = np.linalg.norm(points[1:] - points[parents[1:]], axis=1)
    # ids are parents-first, so a reverse sweep sees children before parents
    rev = np.arange(n - 1, 0, -1)

    def radii_for(beta):
        r = np.where(nchild == 0, LEAF_RADIUS, 0.0)
        acc = np.zeros(n)  # sum of r_child**g at branch nodes
        for i in rev:
            if nchild[i] >= 2:
                r[i] = acc[i] ** (1.0 / g)
            p = parents[i]
            if nchild[p] == 1:
                r[p] = r[i] + beta * edge_len[i]
            else:
                acc[p] += r[i] ** g
        if nchild[0] >= 2:
            r[0] = acc[0] ** (1.0 / g)
        return r

    lo, hi = 0.0, 0.2
    r = radii_for(lo)
    if r[0] < ROOT_RADIUS:
        for _ in range(48):
            mid = 0.5 * (lo + hi)
            if radii_for(mid)[0] < ROOT_RADIUS:
                lo = mid
            else:
                hi = mid
        r = radii_for(0.5 * (lo + hi))
    return np.round(r, 4)


# --------------------------------------------------------------------------------------
# whole-organ trees: a second generator, O(n log n)


def _domain_points(rng, inside, m, margin):
    """``m`` points uniform in the growth domain (rejection sampling in its box)."""
    lo = np.array([-110.0, -80.0, -65.0])
    hi = np.array([110.0, 85.0, 65.0])
    out, have = [], 0
    while have < m:
        cand = rng.uniform(lo, hi, size=(5 * (m - have) + 64, 3))
        keep = cand[inside(cand, margin)][: m - have]
        out.append(keep)
        have += len(keep)
    return np.concatenate(out)


def _split_clusters(rng, pts, split):
    """Recursive spatial bisection of the terminals, one level of the cluster tree at a time.

    Every cluster of two or more terminals is cut across its longest extent; the first
    ``k`` terminals along that axis (``k / size`` uniform in ``split``) form its first
    child. Returns per cluster: parent, size, centroid, the terminal of a one-terminal
    cluster (else -1), and the two children (-1 for a leaf cluster). Cluster ids are
    parents-first.
    """
    m = len(pts)
    lab = np.zeros(m, np.int64)
    parent, size, cent = [np.array([-1])], [np.array([m])], [pts.mean(axis=0)[None]]
    n_clusters = 1
    kids = []
    active = np.arange(m)  # terminals of clusters with >= 2 terminals
    while active.size:
        la = lab[active]
        order = np.lexsort((active, la))  # group by cluster (stable by terminal id)
        act, la = active[order], la[order]
        start = np.flatnonzero(np.r_[True, la[1:] != la[:-1]])
        cl = la[start]
        cnt = np.diff(np.r_[start, len(act)])
        p = pts[act]
        ext = np.maximum.reduceat(p, start, axis=0) - np.minimum.reduceat(p, start, axis=0)
        axis = np.argmax(ext, axis=1)
        key = p[np.arange(len(act)), np.repeat(axis, cnt)]
        grp = np.repeat(np.arange(len(cl)), cnt)
        order = np.lexsort((act, key, grp))
        act = act[order]
        rank = np.arange(len(act)) - np.repeat(start, cnt)
        frac = rng.uniform(split[0], split[1], size=len(cl))
        k = np.clip(np.rint(frac * cnt), 1, cnt - 1).astype(np.int64)
        first = rank < np.repeat(k, cnt)
        left = n_clusters + 2 * np.arange(len(cl))
        new_lab = np.repeat(left, cnt) + (~first)
        lab[act] = new_lab
        nn = 2 * len(cl)
        csize = np.empty(nn, np.int64)
        csize[0::2], csize[1::2] = k, cnt - k
        sums = np.zeros((nn, 3))
        np.add.at(sums, new_lab - n_clusters, pts[act])
        parent.append(np.repeat(cl, 2))
        size.append(csize)
        cent.append(sums / csize[:, None])
        kids.append(np.stack([cl, left, left + 1], axis=1))
        n_clusters += nn
        active = act[csize[new_lab - n_clusters + nn] >= 2]
    parent = np.concatenate(parent)
    size = np.concatenate(size)
    cent = np.concatenate(cent)
    children = np.full((n_clusters, 2), -1, np.int64)
    for kk in kids:
        children[kk[:, 0]] = kk[:, 1:]
    term = np.full(n_clusters, -1, np.int64)
    term[lab] = np.arange(m)  # the final label of every terminal is its one-terminal cluster
    return parent, size, cent, term, children


def _push_out_of_spheres(x, centres, radii):
    """Move points that lie inside any sphere radially onto its surface (nearest first)."""
    if centres is None:
        return x
    x = x.copy()
    for c, r in zip(centres, radii):
        v = x - c
        d = np.linalg.norm(v, axis=1)
        bad = d < r
        if bad.any():
            x[bad] = c + v[bad] / np.maximum(d[bad], 1e-9)[:, None] * r
    return x


def _murray_radii_reduced(bparent, kids, depth, arc, first_arc, g=MURRAY_EXPONENT):
    """Vectorised :func:`_murray_radii` on the reduced tree (branches parents-first).

    ``arc[b]``: edge length summed over branch ``b``; ``first_arc[b]``: the same less its
    first edge (the arc from the branch's first node to its end). Returns the radius at
    each branch's end node and ``beta``.
    """
    nb = len(bparent)
    levels = [np.flatnonzero(depth == d) for d in range(int(depth.max()), -1, -1)]
    inner = [lv[kids[lv, 0] >= 0] for lv in levels]

    def ends(beta):
        r_end = np.full(nb, LEAF_RADIUS)
        r_first = np.zeros(nb)
        for lv, inn in zip(levels, inner):
            if inn.size:
                r1 = r_first[kids[inn, 0]]
                r2 = r_first[kids[inn, 1]]
                r_end[inn] = (r1 ** g + r2 ** g) ** (1.0 / g)
            r_first[lv] = r_end[lv] + beta * first_arc[lv]
        return r_end

    def root(beta):  # the root node continues the first branch: r = r_end + beta * arc
        return ends(beta)[0] + beta * arc[0]

    lo, hi = 0.0, 0.2
    r0 = root(lo)
    if r0 >= ROOT_RADIUS:
        # so many leaves that Murray's law alone makes the root thicker than ROOT_RADIUS:
        # no taper, thinner leaves (all radii scale with the leaf radius)
        return ends(0.0) * (ROOT_RADIUS / r0), 0.0
    for _ in range(48):
        mid = 0.5 * (lo + hi)
        if root(mid) < ROOT_RADIUS:
            lo = mid
        else:
            hi = mid
    beta = 0.5 * (lo + hi)
    return ends(beta), beta


def large_liver_tree(n_edges: int = 100_000, *, seed: int = 0, avoid_tumours: bool = True,
                     split: tuple = (0.3, 0.7)) -> VesselTree:
    """A deterministic portal-vein-like tree of up to millions of edges, in O(n log n).

    The whole-organ companion of :func:`liver_tree` (which joins terminals one by one
    and is quadratic): the same kind of tree, grown top-down instead of by
    constrained joins.

    1. ``n_edges // 6`` terminals uniform in the liver (outside the tumours, 3 mm
       inside the domain of :func:`liver_tree`), as :func:`liver_tree` has.
    2. Recursive spatial bisection: a cluster of terminals is cut across its longest
       extent at a random fraction (uniform in ``split``) of its terminals, so the tree
       is binary and unbalanced as vascular trees are. The first cluster (all terminals)
       bifurcates at the portal bifurcation behind the hilum root; every other cluster
       bifurcates halfway from its parent's bifurcation to its centroid (pushed out of the
       tumours), a one-terminal cluster ends at its terminal.
    3. Branches become the Hermite curves of :func:`liver_tree` (same tangents, same
       wiggle, a straight chord where the curve would leave the liver), cut into edges
       allotted by largest remainders: **exactly** ``n_edges`` edges.
    4. Radii as in :func:`liver_tree`: ``LEAF_RADIUS`` leaves, exact Murray
       (``MURRAY_EXPONENT``) at every branch node, a linear taper along branches with
       ``beta`` bisected to make the root ``ROOT_RADIUS``; computed level by level on the
       reduced tree. Past about 8000 edges Murray's law alone would make the root thicker
       than ``ROOT_RADIUS`` (1667 leaves of 0.3 mm): then there is no taper and all leaves
       share the smaller radius that gives the root ``ROOT_RADIUS`` (0.12 mm at 10^5
       edges), as capillary-scale models do.

    Every step is vectorised over a level of the cluster tree (about 2 log2 of the number
    of terminals levels), so the cost grows as n log n: 10^5 edges in about a second,
    10^6 in about 15 s on one core. Nothing is shipped as a file.

    Parameters
    ----------
    n_edges : int, default: 100000
        The number of edges (the tree has ``n_edges + 1`` nodes); at least 12.
    seed : int, default: 0
        Seed of ``np.random.default_rng``; the same seed gives the same tree.
    avoid_tumours : bool, default: True
        Keep terminals out of the tumours of ``tumour_spheres(seed)`` (with a 4 mm
        margin) and bifurcations out of the tumours themselves.
    split : (float, float), default: (0.3, 0.7)
        Range of the fraction of a cluster's terminals that go to its first child
        (``(0.5, 0.5)``: balanced).

    Returns
    -------
    VesselTree
        Parents-first node ids (the branches in breadth-first order of the cluster
        tree, each branch's nodes consecutive); point data ``type`` (SWC: 1 root, 3 rest).

    Raises
    ------
    ValueError
        For ``n_edges < 12`` or a ``split`` range outside (0, 1).

    Examples
    --------
    >>> from vesselvtk.samples import large_liver_tree
    >>> tree = large_liver_tree(3000)
    >>> tree.n_edges, tree.is_binary, round(float(tree.radii[tree.root]), 3)
    (3000, True, 5.0)
    """
    n_edges = _check_n_edges(n_edges)
    s0, s1 = (float(v) for v in split)
    if not 0.0 < s0 <= s1 < 1.0:
        raise ValueError(f"split must be a range inside (0, 1), got {split}")
    rng = np.random.default_rng([seed, 15])
    if avoid_tumours:
        centres, radii_t = tumour_spheres(seed)
    else:
        centres, radii_t = None, None

    def inside(p, margin):
        return _domain_sdf(p, centres, radii_t, 4.0) < -margin

    def in_liver(p, margin):
        return liver_sdf(p) < -margin

    n_leaves = max(2, n_edges // 6)
    terminals = _domain_points(rng, inside, n_leaves, 3.0)
    cpar, csize, cent, cterm, ckids = _split_clusters(rng, terminals, (s0, s1))
    nc = len(cpar)
    # bifurcation positions, parents first (cluster ids are)
    x = np.empty((nc, 3))
    x[0] = _PORTAL_BIFURCATION
    leaf = csize == 1
    x[leaf] = terminals[cterm[leaf]]
    order = np.flatnonzero(~leaf)[1:]
    # parents-first levels of the inner clusters: the parent of a level is on an earlier one
    depth = np.zeros(nc, np.int64)
    depth[1:] = -1
    todo = np.arange(1, nc)
    while todo.size:
        ready = depth[cpar[todo]] >= 0
        depth[todo[ready]] = depth[cpar[todo[ready]]] + 1
        todo = todo[~ready]
    for d in range(1, int(depth[order].max(initial=0)) + 1):
        lv = order[depth[order] == d]
        xp = x[cpar[lv]]
        q = xp + 0.5 * (cent[lv] - xp)
        x[lv] = _push_out_of_spheres(q, centres, None if radii_t is None else radii_t + 1.0)
    # the reduced tree: node 0 the hilum, reduced node c + 1 the end of cluster c's branch
    bpar = np.r_[-1, cpar + 1]
    bpar[1] = 0
    pos = np.concatenate([HILUM[None], x])
    nb = nc  # branches: one per cluster, branch c ends at reduced node c + 1
    a_pos = pos[bpar[1:]]
    b_pos = pos[1:]
    chord = b_pos - a_pos
    ell = np.linalg.norm(chord, axis=1)
    c_dir = chord / np.maximum(ell, 1e-12)[:, None]
    k_edges = _allot(ell, n_edges)
    # tangents as liver_tree: t0 along 0.55 (parent chord) + chord, t1 towards the children
    d_in = np.where((cpar >= 0)[:, None], c_dir[np.maximum(cpar, 0)], c_dir)
    t0 = 0.55 * d_in + c_dir
    t0 /= np.maximum(np.linalg.norm(t0, axis=1), 1e-12)[:, None]
    inner = ckids[:, 0] >= 0
    kid_sum = np.zeros((nb, 3))
    kid_sum[inner] = c_dir[ckids[inner, 0]] + c_dir[ckids[inner, 1]]
    ks = kid_sum / np.maximum(np.linalg.norm(kid_sum, axis=1), 1e-12)[:, None]
    t1 = np.where(inner[:, None], c_dir + 0.5 * ks, c_dir)
    t1 /= np.maximum(np.linalg.norm(t1, axis=1), 1e-12)[:, None]
    side = np.cross(c_dir, rng.normal(size=(nb, 3)))
    side /= np.maximum(np.linalg.norm(side, axis=1), 1e-12)[:, None]
    amp = np.minimum(0.05 * ell, 2.5) * rng.normal(size=nb)
    amp[k_edges == 1] = 0.0
    # all edge end points at once: branch of each new node and its parameter u = i / k
    bi = np.repeat(np.arange(nb), k_edges)
    first = np.zeros(nb + 1, np.int64)
    np.cumsum(k_edges, out=first[1:])
    step = np.arange(len(bi)) - first[bi] + 1
    u = (step / k_edges[bi])[:, None]
    h00, h10 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u
    h01, h11 = -2 * u**3 + 3 * u**2, u**3 - u**2
    L = ell[bi][:, None]
    curve = (h00 * a_pos[bi] + h10 * t0[bi] * L + h01 * b_pos[bi] + h11 * t1[bi] * L
             + np.sin(np.pi * u) * amp[bi][:, None] * side[bi])
    straight = a_pos[bi] + u * chord[bi]
    interior = step < k_edges[bi]
    bad = np.zeros(len(bi), bool)
    bad[interior] = ~in_liver(curve[interior], 0.3)
    bad_branch = np.zeros(nb, bool)
    np.logical_or.at(bad_branch, bi, bad)
    curve[bad_branch[bi]] = straight[bad_branch[bi]]
    if centres is not None:  # chords may still cut a tumour: push those points out of it
        curve[interior] = _push_out_of_spheres(curve[interior], centres, radii_t + 1.0)
    points = np.round(np.concatenate([HILUM[None], curve]), 3)
    # parents: node ids 1 + first[b] .. first[b] + k[b]; branch b ends at first[b] + k[b]
    end_id = first[1:]
    parents = np.arange(-1, len(points) - 1, dtype=np.int64)
    start_par = np.where(cpar >= 0, end_id[np.maximum(cpar, 0)], 0)
    parents[1 + first[:-1]] = start_par
    # radii
    edge_len = np.zeros(len(points))
    edge_len[1:] = np.linalg.norm(points[1:] - points[parents[1:]], axis=1)
    arc = np.bincount(bi, weights=edge_len[1:], minlength=nb)
    first_arc = arc - edge_len[1 + first[:-1]]
    r_end, beta = _murray_radii_reduced(cpar, ckids, depth, arc, first_arc)
    # arc from each node to its branch's end: (branch arc) - (cumulative arc up to the node)
    cum = np.cumsum(edge_len[1:])
    before = np.r_[0.0, cum][first[:-1]]  # arc of all earlier branches
    to_end = arc[bi] - (cum - before[bi])
    radii = np.empty(len(points))
    radii[1:] = r_end[bi] + beta * to_end
    radii[0] = r_end[0] + beta * arc[0]
    radii = np.round(radii, 4)
    types = np.full(len(points), 3, dtype=np.int64)
    types[0] = 1
    return VesselTree(points, radii, parents, point_data={"type": types})


# --------------------------------------------------------------------------------------
# meshes: liver surface, tumours, access path


def _liver_surface(spacing=2.5, target_points=3000):
    """Closed, smoothed and decimated iso-surface of :func:`liver_sdf` (float32 points)."""
    import pyvista as pv
    import vtk

    lo = np.array([-112.0, -82.0, -66.0])
    dims = np.ceil((-2 * lo) / spacing).astype(int) + 1
    grid = pv.ImageData(dimensions=dims, spacing=(spacing,) * 3, origin=lo)
    grid.point_data["sdf"] = liver_sdf(grid.points)
    fe = vtk.vtkFlyingEdges3D()
    fe.SetInputData(grid)
    fe.SetValue(0, 0.0)
    fe.ComputeNormalsOff()
    fe.ComputeGradientsOff()
    fe.ComputeScalarsOff()
    fe.Update()
    surf = pv.wrap(fe.GetOutput())
    ratio = 1.0 - min(1.0, target_points / max(surf.n_points, 1))
    dec = vtk.vtkQuadricDecimation()
    dec.SetInputData(surf)
    dec.SetTargetReduction(ratio)
    dec.VolumePreservationOn()
    dec.Update()
    smooth = vtk.vtkWindowedSincPolyDataFilter()
    smooth.SetInputData(dec.GetOutput())
    smooth.SetNumberOfIterations(15)
    smooth.SetPassBand(0.1)
    smooth.NonManifoldSmoothingOn()
    smooth.NormalizeCoordinatesOn()
    smooth.Update()
    out = _clean_mesh(pv.wrap(smooth.GetOutput()))
    # flying edges winds the triangles of a field negative inside inward: turn them out
    tri = out.regular_faces
    p = np.asarray(out.points, np.float64)
    if np.einsum("ij,ij->", p[tri[:, 0]], np.cross(p[tri[:, 1]], p[tri[:, 2]])) < 0:
        out = pv.PolyData(out.points, faces=np.column_stack(
            [np.full(len(tri), 3), tri[:, ::-1]]).ravel())
    return out


def _clean_mesh(mesh):
    """Only points and triangles, float32, no extra arrays: small, deterministic files."""
    import pyvista as pv

    faces = mesh.faces
    pts = np.asarray(mesh.points, dtype=np.float32)
    out = pv.PolyData(pts, faces=faces)
    return out


def _tumour_mesh(centre, radius, rng, nsub=3):
    """An icosphere, stretched and displaced radially by smooth random bumps (closed,
    manifold), scaled to touch the sphere of ``radius`` from inside."""
    import pyvista as pv

    ico = pv.Icosphere(radius=1.0, nsub=nsub)
    d = np.asarray(ico.points, dtype=np.float64)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    bump = np.zeros(len(d))
    for _ in range(6):
        axis = _unit(rng.normal(size=3))
        freq = rng.uniform(1.0, 3.0)
        bump += rng.uniform(0.02, 0.06) * np.cos(freq * np.pi * (d @ axis) + rng.uniform(0, 2 * np.pi))
    scale = rng.uniform(0.85, 1.15, size=3)
    scale /= np.cbrt(scale.prod())
    shape = (1.0 + bump)[:, None] * d * scale
    shape /= np.linalg.norm(shape, axis=1).max()  # inside the sphere: vessels keep clear
    pts = centre + radius * shape
    return pv.PolyData(pts.astype(np.float32), faces=ico.faces)


def _access_path(centre, tree, n_dirs=400, wall=35.0, n_points=41):
    """Straight needle path to ``centre`` from the skin, keeping clear of the vessels.

    Directions in the anterolateral right half-space (``-x`` or ``-y``) are tried; the
    one whose path inside the liver stays farthest (relative to the vessel radius) from
    the vessels wins. The entry point is where the path leaves the liver plus ``wall`` mm
    of abdominal wall.
    """
    import pyvista as pv

    # a deterministic Fibonacci sphere of directions
    i = np.arange(n_dirs) + 0.5
    phi = np.arccos(1 - 2 * i / n_dirs)
    theta = np.pi * (1 + 5**0.5) * i
    dirs = np.column_stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)])
    # anterior or right lateral, not through the diaphragm or from behind
    ok = (dirs @ _unit(np.array([-1.0, -1.0, 0.0])) > 0.35) & (np.abs(dirs[:, 2]) < 0.6)
    dirs = dirs[ok]
    pts, rad, par = tree.points, tree.radii, tree.parents
    e = tree.edge_ids
    a, b = pts[par[e]], pts[e]
    r = 0.5 * (rad[par[e]] + rad[e])
    s = np.linspace(0.0, 150.0, 301)
    best, best_score = None, -np.inf
    for d in dirs:
        ray = centre + s[:, None] * d
        inside = liver_sdf(ray) < 0
        out = np.flatnonzero(~inside)
        if out.size == 0:
            continue
        exit_s = s[out[0]]
        probe = ray[(s > 0) & (s <= exit_s)][::2]
        dist, _ = _seg_dist(probe, a, b)
        score = float(((dist - r) / np.sqrt(r)).min()) - 0.02 * exit_s
        if score > best_score:
            best, best_score = (d, exit_s), score
    d, exit_s = best
    entry = centre + (exit_s + wall) * d
    line = entry + np.linspace(0.0, 1.0, n_points)[:, None] * (centre - entry)
    path = pv.lines_from_points(np.round(line, 3).astype(np.float32))
    return path


def liver_scene(seed=0):
    """The clinical sample scene: liver surface, tumours, access path and portal tree.

    Parameters
    ----------
    seed : int, default: 0
        Seed for the tree and the tumour shapes (:func:`liver_tree`, :func:`tumour_spheres`).

    Returns
    -------
    dict
        ``"liver"``: closed triangle surface of :func:`liver_sdf` (``pyvista.PolyData``,
        contoured with ``vtkFlyingEdges3D``, decimated and smoothed, about 3000 points);
        ``"tumours"``: list of 3 closed triangle meshes (bumpy ellipsoids around
        :func:`tumour_spheres`, largest first, inside their spheres), each at least
        4 mm from every vessel centreline, with vessels passing within 5 to 15 mm;
        ``"access_path"``: a straight polyline (41 points) from a skin entry point about
        35 mm outside the liver to the centre of the largest tumour (its last point),
        chosen among anterolateral directions to keep clear of the vessels;
        ``"tree"``: ``liver_tree(1000, seed=seed)``.

    Examples
    --------
    >>> from vesselvtk.samples import liver_scene
    >>> scene = liver_scene()                                   # doctest: +SKIP
    >>> scene["liver"].n_open_edges, len(scene["tumours"])     # doctest: +SKIP
    (0, 3)
    """
    tree = liver_tree(1000, seed=seed)
    centres, radii = tumour_spheres(seed)
    rng = np.random.default_rng([seed, 11])
    tumours = [_tumour_mesh(c, r, rng) for c, r in zip(centres, radii)]
    path = _access_path(centres[0].astype(np.float64), tree)
    return {"liver": _liver_surface(), "tumours": tumours, "access_path": path, "tree": tree}


# --------------------------------------------------------------------------------------
# files


def _write_polydata(mesh, path):
    """VTK XML polydata, binary (base64) without compression: the same bytes every time."""
    import vtk

    mesh = mesh.copy()
    for cells in (mesh.GetVerts(), mesh.GetLines(), mesh.GetPolys(), mesh.GetStrips()):
        cells.ConvertTo32BitStorage()  # half the size of VTK's default 64-bit ids
    writer = vtk.vtkXMLPolyDataWriter()
    writer.SetFileName(os.fspath(path))
    writer.SetInputData(mesh)
    writer.SetDataModeToBinary()
    writer.SetCompressorTypeToNone()
    writer.SetHeaderTypeToUInt32()
    writer.SetIdTypeToInt32()
    if writer.Write() != 1:
        raise OSError(f"cannot write {path}")


def _tumours_polydata(tumours):
    """The tumours as one PolyData with point and cell data ``tumour`` (0 = largest)."""
    import pyvista as pv

    out = []
    for i, t in enumerate(tumours):
        t = t.copy()
        t.point_data["tumour"] = np.full(t.n_points, i, dtype=np.int32)
        t.cell_data["tumour"] = np.full(t.n_cells, i, dtype=np.int32)
        out.append(t)
    merged = out[0].merge(out[1:], merge_points=False) if len(out) > 1 else out[0]
    return pv.PolyData(merged) if not isinstance(merged, pv.PolyData) else merged


def write_samples(folder, *, seed=0):
    """Write the sample files (see :data:`SAMPLE_FILES`) into ``folder``.

    ``liver_portal.swc`` (``liver_tree(1000)``), ``liver_portal_6k.swc``
    (``liver_tree(6000)``), ``liver_surface.vtp``, ``tumours.vtp`` (all tumours in one
    file: point and cell data ``tumour`` with the tumour id, 0 the largest) and
    ``access_path.vtp``. The VTK files are XML, binary without compression, so writing
    twice gives the same bytes. Units: mm.

    Parameters
    ----------
    folder : str or os.PathLike
        Created if needed; existing sample files are overwritten.
    seed : int, default: 0

    Returns
    -------
    dict of str to pathlib.Path
        File name -> path written.

    Examples
    --------
    >>> import tempfile
    >>> from vesselvtk.samples import write_samples
    >>> paths = write_samples(tempfile.mkdtemp())              # doctest: +SKIP
    >>> sorted(paths)                                          # doctest: +SKIP
    ['access_path.vtp', 'liver_portal.swc', 'liver_portal_6k.swc', 'liver_surface.vtp', 'tumours.vtp']
    """
    from .io import write_tree

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    scene = liver_scene(seed)
    paths = {name: folder / name for name in SAMPLE_FILES}
    header = "vesselvtk sample portal vein tree, mm; made by vesselvtk.samples.liver_tree({n}, seed={s})"
    write_tree(scene["tree"], paths["liver_portal.swc"], header=header.format(n=1000, s=seed))
    write_tree(liver_tree(6000, seed=seed), paths["liver_portal_6k.swc"],
               header=header.format(n=6000, s=seed))
    _write_polydata(scene["liver"], paths["liver_surface.vtp"])
    _write_polydata(_tumours_polydata(scene["tumours"]), paths["tumours.vtp"])
    _write_polydata(scene["access_path"], paths["access_path.vtp"])
    return paths


#: Where the shipped files live in a source checkout.
SAMPLE_DIR = Path(__file__).resolve().parents[1] / "sample_trees"


def sample_path(name):
    """Path of a sample file, e.g. ``sample_path("liver_portal.swc")``.

    Looks in the checkout's ``sample_trees/`` folder; where that does not hold the
    file (a non-editable install), the samples are generated once with
    :func:`write_samples` into ``$VESSELVTK_CACHE`` or ``~/.cache/vesselvtk/sample_trees``
    (or a temporary folder where the home folder is not writable).

    Parameters
    ----------
    name : str
        One of :data:`SAMPLE_FILES`.

    Returns
    -------
    pathlib.Path

    Examples
    --------
    >>> from vesselvtk.samples import sample_path
    >>> sample_path("liver_portal.swc").name
    'liver_portal.swc'
    """
    if name not in SAMPLE_FILES:
        raise ValueError(f"unknown sample {name!r}; choose from {', '.join(SAMPLE_FILES)}")
    shipped = SAMPLE_DIR / name
    if shipped.is_file():
        return shipped
    env = os.environ.get("VESSELVTK_CACHE")
    candidates = [Path(env)] if env else []
    candidates += [Path.home() / ".cache" / "vesselvtk" / "sample_trees",
                   Path(tempfile.gettempdir()) / "vesselvtk-sample_trees"]
    for folder in candidates:
        path = folder / name
        if path.is_file():
            return path
        try:
            write_samples(folder)
        except OSError:
            continue
        return path
    raise OSError("cannot write the sample files to any cache folder")


def _main(argv=None):
    import argparse

    parser = argparse.ArgumentParser(prog="python -m vesselvtk.samples",
                                     description="write the vesselvtk sample files")
    parser.add_argument("folder", nargs="?", default=str(SAMPLE_DIR))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    for name, path in write_samples(args.folder, seed=args.seed).items():
        print(f"{path}  {path.stat().st_size} bytes")
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
