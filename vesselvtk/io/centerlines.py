"""Vessel trees from VTK line cells: centerlines, VMTK output, skeletons.

:func:`tree_from_polydata` turns the line cells of a polydata into a
:class:`~vesselvtk.VesselTree`. It handles

* trees drawn as one 2-point line per edge, or as polylines that share point ids at
  their junctions (``VesselTree.to_polydata()`` output reads back identically);
* VMTK centerlines (``vmtkcenterlines``): one polyline per source-to-target path, each
  with its own copy of the points, so the common trunk is stored once per path and
  the copies drift apart a little before the paths really separate;
* branch-split centerlines (``vmtkbranchextractor``): segments whose end points
  coincide with the start points of the next segments.

How lines are merged
--------------------
When the cells share point ids (some point id is used by two or more cells), or
there is a single cell, the connectivity is explicit: points are merged by id only,
never by position, so zero-length edges and nodes that happen to coincide survive
(this is the ``to_polydata`` case). Otherwise (a "soup" of lines with a copy of the
points each, as VMTK writes) points are merged by position:

A point of a later line *lies on* the tree built so far when its distance to the
tree as a curve (to the nearest of its segments, point to segment) is at most
``tolerance * min(r_p, r_s)`` (``r_p`` the point's radius, ``r_s`` the radius
interpolated along the segment; never less than ``1e-9`` times the size of the
bounding box, so exact copies always lie on it). Sample to sample matching is not
enough: resampled VMTK lines share the trunk's curve to within a few hundredths of
the radius while their samples drift out of step by up to a quarter of it. The lines
are taken in cell order; the points of the first line become nodes. For each later
line:

1. the *prefix*: from its first point on, as long as each point lies on the tree and
   its segment continues the previous point's (they share a node or lie within a few
   edges of each other in the graph built so far), the point merges into the tree
   (it names the nearer end of its segment). The prefix stops at the first point that
   does not; that is where the line diverges, so the shared trunk appears once and
   never as a ladder of cross-links or a second copy beside the first;
2. the *suffix*: the same from the last point backwards (a line that ends on the tree,
   as branch-split segments do);
3. the points in between become new nodes, a chain joined to the tree at each end
   that merged: at the end of the last prefix point's segment through which the path
   (along the segment from that point, then straight to the first new point) is
   shortest, and the same for the suffix. Points of one line never merge with other
   points of the same line, except consecutive exact copies (which become one node).

The result must be a tree: a cycle raises :class:`~vesselvtk.TreeError` naming the
point ids on it. The root is ``root`` if given; otherwise, when the lines read as
directed from their first to their last point give exactly one node that no line
enters, that node (true of ``to_polydata`` output and of VMTK centerlines); otherwise
the first point of the first line.

Node ids follow the point ids: the nodes are numbered in the order of the smallest
point id merged into each (so a polydata whose points are all distinct nodes keeps
its point ids). Each node takes its position, radius and other point data from the
first point (in line order) that made it.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from ..errors import TreeError
from . import as_dataset

__all__ = ["tree_from_polydata", "RADIUS_NAMES", "line_cells"]

#: Array names searched, in order, for the radius (point data first, then cell data).
RADIUS_NAMES = ("Radius", "radius", "MaximumInscribedSphereRadius")

#: How many graph edges apart a merged point may be from the previous one and still
#: "continue" it (centerlines sampled at different densities skip nodes).
_FOLLOW_HOPS = 8


def line_cells(poly) -> list:
    """The line cells of a polydata as a list of int64 arrays of point ids.

    Examples
    --------
    >>> import pyvista as pv
    >>> poly = pv.PolyData([[0., 0, 0], [1, 0, 0], [2, 0, 0]], lines=[3, 0, 1, 2])
    >>> [c.tolist() for c in line_cells(poly)]
    [[0, 1, 2]]
    """
    flat = np.asarray(poly.lines, dtype=np.int64)
    cells, i = [], 0
    while i < len(flat):
        n = int(flat[i])
        cells.append(flat[i + 1:i + 1 + n])
        i += n + 1
    return cells


def _wrap(poly):
    import pyvista as pv

    return as_dataset(poly, "centerlines", "a pyvista.PolyData or vtkPolyData with line cells",
                      TreeError, pv.PolyData)


def _find_radius(poly, name, cells, source):
    """Per-point radius array (float64) and the name it came from."""
    point_names = list(poly.point_data.keys())
    cell_names = list(poly.cell_data.keys())
    if name is not None:
        candidates = [name]
    else:
        candidates = list(RADIUS_NAMES)
    for names, data, where in ((point_names, poly.point_data, "point"),
                               (cell_names, poly.cell_data, "cell")):
        for cand in candidates:
            if cand not in names:
                continue
            arr = np.asarray(data[cand])
            if arr.ndim != 1 or arr.dtype.kind not in "biuf":
                raise TreeError(f"radius array {cand!r} must be one number per {where}, "
                                f"got shape {arr.shape} of {arr.dtype}", path=source)
            arr = arr.astype(np.float64)
            if where == "cell":
                arr = _cell_to_point(poly, arr, cells, source)
            return arr, cand
    present = ", ".join([f"point:{k}" for k in point_names] + [f"cell:{k}" for k in cell_names])
    what = f"radius array {name!r} not found" if name is not None else (
        f"no radius array (looked for {', '.join(RADIUS_NAMES)})")
    raise TreeError(f"{what}; arrays present: {present or 'none'}", path=source)


def _cell_to_point(poly, cell_values, cells, source):
    """Mean of the values of the line cells touching each point."""
    # cell data is indexed by all cells (verts, lines, polys, strips in VTK order);
    # line cells follow the vertex cells.
    offset = poly.n_verts
    if len(cell_values) < offset + len(cells):
        raise TreeError("cell radius array is shorter than the number of cells", path=source)
    total = np.zeros(poly.n_points)
    count = np.zeros(poly.n_points)
    for k, cell in enumerate(cells):
        ids = np.unique(cell)
        total[ids] += cell_values[offset + k]
        count[ids] += 1
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


class _Graph:
    """Undirected graph of merged nodes, built line by line."""

    def __init__(self):
        self.adj = []
        self.rep = []        # first point id that made each node
        self.line = []       # index of the line that made it

    def add_node(self, point, line):
        self.adj.append(set())
        self.rep.append(point)
        self.line.append(line)
        return len(self.adj) - 1

    def add_edge(self, a, b):
        if a != b:
            self.adj[a].add(b)
            self.adj[b].add(a)

    def near(self, a, b, hops=_FOLLOW_HOPS):
        """Whether b is a or within ``hops`` edges of it."""
        if a == b or b in self.adj[a]:
            return True
        seen = {a}
        front = [a]
        for _ in range(hops):
            nxt = []
            for u in front:
                for v in self.adj[u]:
                    if v == b:
                        return True
                    if v not in seen:
                        seen.add(v)
                        nxt.append(v)
            front = nxt
            if not front:
                break
        return False


def _find_cycle(adj, start):
    """Nodes on one cycle of the component of ``start`` (undirected), or []."""
    parent = {start: -1}
    stack = [start]
    while stack:
        u = stack.pop()
        for v in adj[u]:
            if v == parent[u]:
                continue
            if v in parent:
                # cycle: u .. lca .. v
                path_u, x = [], u
                while x != -1:
                    path_u.append(x)
                    x = parent[x]
                path_v, x = [], v
                while x != -1:
                    path_v.append(x)
                    x = parent[x]
                common = set(path_u) & set(path_v)
                cyc = [x for x in path_u if x not in common] + \
                      [next(x for x in path_u if x in common)] + \
                      [x for x in reversed(path_v) if x not in common]
                return cyc
            parent[v] = u
            stack.append(v)
    return []


def _segments(graph):
    """Edges of the graph as (a, b) node arrays, plus (v, v) for isolated nodes."""
    a, b = [], []
    for u, nbrs in enumerate(graph.adj):
        if not nbrs:
            a.append(u)
            b.append(u)
        for v in nbrs:
            if u < v:
                a.append(u)
                b.append(v)
    return np.asarray(a, dtype=np.int64), np.asarray(b, dtype=np.int64)


class _Curve:
    """The tree built so far as a set of segments, for point-to-curve distances."""

    def __init__(self, graph, points, radii):
        from scipy.spatial import cKDTree

        self.a, self.b = _segments(graph)
        reps = np.asarray(graph.rep, dtype=np.int64)
        self.pa, self.pb = points[reps[self.a]], points[reps[self.b]]
        self.ra, self.rb = radii[reps[self.a]], radii[reps[self.b]]
        mid = 0.5 * (self.pa + self.pb)
        self.half = 0.5 * np.linalg.norm(self.pb - self.pa, axis=1)
        self.hmax = float(self.half.max()) if len(self.half) else 0.0
        self.kd = cKDTree(mid)

    def locate(self, p, r, tolerance, eps):
        """Segments that point p (radius r) lies on: (distance, a, b, t), nearest first."""
        reach = max(tolerance * r, eps)
        idx = np.asarray(self.kd.query_ball_point(p, self.hmax + reach), dtype=np.int64)
        if not idx.size:
            return []
        pa, pb = self.pa[idx], self.pb[idx]
        ab = pb - pa
        den = np.einsum("ij,ij->i", ab, ab)
        with np.errstate(invalid="ignore", divide="ignore"):
            t = np.where(den > 0, np.einsum("ij,ij->i", p - pa, ab) / den, 0.0)
        t = np.clip(t, 0.0, 1.0)
        d = np.linalg.norm(pa + t[:, None] * ab - p, axis=1)
        r_seg = (1 - t) * self.ra[idx] + t * self.rb[idx]
        ok = d <= np.maximum(tolerance * np.minimum(r, r_seg), eps)
        order = np.argsort(d[ok], kind="stable")
        sel = idx[ok][order]
        return [(float(dd), int(self.a[j]), int(self.b[j]), float(tt))
                for dd, j, tt in zip(d[ok][order], sel, t[ok][order])]


def _continues(graph, prev, loc):
    """Whether location ``loc`` follows ``prev`` on the graph (shared or nearby nodes)."""
    pa, pb = prev[1], prev[2]
    a, b = loc[1], loc[2]
    if {pa, pb} & {a, b}:
        return True
    return any(graph.near(x, y) for x in (pa, pb) for y in (a, b))


def _walk(graph, locs, order):
    """Longest run of points (in ``order``) that lie on the tree, each one's location
    following the previous one's; returns the chosen locations."""
    chosen = []
    for i in order:
        options = locs[i]
        if not chosen:
            pick = options[0] if options else None
        else:
            pick = next((o for o in options if _continues(graph, chosen[-1], o)), None)
        if pick is None:
            break
        chosen.append(pick)
    return chosen


def _attach(loc, q, curve_points):
    """Node of the segment ``loc`` through which point q joins: the end that makes the
    path (along the segment from the located point, then straight to q) shortest."""
    _, a, b, t = loc
    pa, pb = curve_points(a), curve_points(b)
    proj = pa + t * (pb - pa)
    cost_a = np.linalg.norm(proj - pa) + np.linalg.norm(q - pa)
    cost_b = np.linalg.norm(proj - pb) + np.linalg.norm(q - pb)
    return a if cost_a <= cost_b else b


def _merge_line(graph, node_of, cell, line_no, points, radii, tolerance, eps):
    """Add one line of a soup (each line its own copy of the points) to the graph:
    its start and its end, as far as they lie on the curve of the earlier lines,
    merge into it; the points in between become a chain of new nodes."""
    m = len(cell)
    curve = _Curve(graph, points, radii)
    locs = [curve.locate(points[p], radii[p], tolerance, eps) for p in cell]
    prefix = _walk(graph, locs, range(m))
    k = len(prefix)
    suffix = _walk(graph, locs, range(m - 1, k - 1, -1)) if k < m else []
    s = m - len(suffix)

    def pos(node):
        return points[graph.rep[node]]

    def nearest_end(loc):
        return loc[1] if loc[3] < 0.5 else loc[2]

    for i, loc in zip(range(k), prefix):
        node_of[cell[i]] = nearest_end(loc)
    for i, loc in zip(range(m - 1, s - 1, -1), suffix):
        node_of[cell[i]] = nearest_end(loc)
    if k == s:
        if 0 < k < m:   # the line lies on the tree but jumps between two places of it
            a, b = nearest_end(prefix[-1]), nearest_end(suffix[-1])
            if not _continues(graph, prefix[-1], suffix[-1]):
                graph.add_edge(a, b)
        return
    prev = _attach(prefix[-1], points[cell[k]], pos) if k > 0 else -1
    prev = _add_run(graph, node_of, cell, k, s, prev, line_no, points, eps)
    if s < m:
        graph.add_edge(prev, _attach(suffix[-1], points[cell[s - 1]], pos))


def _add_run(graph, node_of, cell, k, s, prev, line_no, points, eps):
    """Chain the points ``cell[k:s]`` of line ``line_no`` after node ``prev`` (-1: none):
    a point id seen before is its node again, a point within ``eps`` of the one before it
    (``eps=None``: never) is a consecutive exact copy of it, any other a new node. Returns
    the last node."""
    for i in range(k, s):
        p = cell[i]
        if node_of[p] >= 0:      # the same point id again within this line
            node = node_of[p]
        elif eps is not None and i > k and \
                np.linalg.norm(points[p] - points[cell[i - 1]]) <= eps:
            node = prev          # consecutive exact copy
        else:
            node = graph.add_node(p, line_no)
        node_of[p] = node
        if prev >= 0:
            graph.add_edge(prev, node)
        prev = node
    return prev


def tree_from_polydata(poly, *, radius=None, root=None, tolerance=0.05, source=None,
                       forest="error", min_radius=None):
    """Build a :class:`~vesselvtk.VesselTree` from the line cells of a polydata.

    Parameters
    ----------
    poly : pyvista.PolyData or vtk.vtkPolyData
        Lines or polylines (other cells are ignored).
    radius : str, optional
        Name of the radius array (point data, else cell data). By default the first of
        ``Radius``, ``radius``, ``MaximumInscribedSphereRadius`` found; a cell radius
        becomes per point as the mean over the line cells touching the point.
    root : int, optional
        Point id of the root. Default: see the module notes (the unique point no line
        enters, else the first point of the first line).
    tolerance : float, default: 0.05
        A point of a later line within ``tolerance`` times the radius of the earlier
        lines as a curve (point to segment) merges into them (see the module notes).
        ``0`` merges only points lying exactly on the earlier lines.
    source : str, optional
        File name for error messages.
    forest : {'error', 'largest'}, default: 'error'
        Lines that form several unconnected trees: raise, or keep the largest.
    min_radius : float, optional
        Passed to :class:`~vesselvtk.VesselTree` (the value radii of 0 are raised to).

    Returns
    -------
    VesselTree
        Point data: the other numeric point arrays of ``poly`` (one value per node,
        from the first point merged into it).

    Raises
    ------
    TreeError
        No line cells, no radius array (the message lists the arrays present), a
        non-finite or negative radius, a cycle (naming point ids), several trees
        with ``forest='error'``, or ``root`` not on a line.

    Examples
    --------
    Two overlapping source-to-target lines (as VMTK writes them) share a trunk:

    >>> import numpy as np, pyvista as pv
    >>> trunk = [[0, 0, z] for z in range(5)]
    >>> left = trunk + [[-1, 0, 5], [-2, 0, 6]]
    >>> right = trunk + [[1, 0, 5], [2, 0, 6]]
    >>> poly = pv.PolyData(np.array(left + right, float), lines=[7, *range(7), 7, *range(7, 14)])
    >>> poly.point_data["MaximumInscribedSphereRadius"] = np.full(14, 1.0)
    >>> tree = tree_from_polydata(poly)
    >>> tree.n_nodes, int((tree.n_children == 2).sum()), int((tree.n_children == 0).sum())
    (9, 1, 2)
    """
    from ..tree import VesselTree

    poly = _wrap(poly)
    cells = [c for c in line_cells(poly) if len(c)]
    if not cells and poly.n_points == 1:   # a single-node tree (no edges)
        cells = [np.zeros(1, dtype=np.int64)]
    if not cells:
        raise TreeError(f"no line cells ({poly.n_points} points, {poly.n_cells} cells)",
                        path=source)
    n_points = poly.n_points
    if any(((c < 0) | (c >= n_points)).any() for c in cells):
        raise TreeError("line cell refers to a point id out of range", path=source)
    points = np.asarray(poly.points, dtype=np.float64)
    radii, radius_name = _find_radius(poly, radius, cells, source)
    try:
        tolerance = float(tolerance)
    except (TypeError, ValueError):
        raise TreeError(f"tolerance must be a number, not {tolerance!r}", path=source) from None
    if not tolerance >= 0:
        raise TreeError(f"tolerance must be >= 0, got {tolerance}", path=source)

    used = np.unique(np.concatenate(cells))
    uses = np.bincount(np.concatenate([np.unique(c) for c in cells]), minlength=n_points)
    by_position = len(cells) > 1 and not (uses > 1).any()
    bad = used[~np.isfinite(points[used]).all(axis=1)]
    if bad.size:
        raise TreeError("non-finite coordinates", nodes=bad, path=source, what="point id")
    bad = used[~np.isfinite(radii[used]) | (radii[used] < 0)]
    if bad.size:
        raise TreeError(f"radius {radius_name!r} is negative or not finite", nodes=bad,
                        path=source, what="point id")
    span = np.ptp(points[used], axis=0).max() if used.size else 0.0
    eps = 1e-9 * max(span, 1.0)

    graph = _Graph()
    node_of = np.full(n_points, -1, dtype=np.int64)

    for line_no, cell in enumerate(cells):
        if by_position and line_no > 0:
            _merge_line(graph, node_of, cell, line_no, points, radii, tolerance, eps)
            continue
        # explicit connectivity (shared point ids), or the first line of a soup
        m = len(cell)
        hard = node_of[cell] >= 0
        match = np.where(hard, node_of[cell], -1)
        k = 0
        while k < m and hard[k]:
            if k > 0:
                graph.add_edge(match[k - 1], match[k])
            k += 1
        s = m
        while s - 1 >= k and hard[s - 1]:
            if s < m:
                graph.add_edge(match[s - 1], match[s])
            s -= 1
        prev = match[k - 1] if k > 0 else -1
        # (a soup's first line has no shared ids: k = 0, and its exact copies merge)
        prev = _add_run(graph, node_of, cell, k, s, prev, line_no, points,
                        eps if by_position else None)
        if s < m and prev >= 0:
            graph.add_edge(prev, match[s])

    n_nodes = len(graph.adj)
    # number nodes by the smallest point id merged into each
    smallest = np.full(n_nodes, np.iinfo(np.int64).max)
    np.minimum.at(smallest, node_of[used], used)
    rank = np.empty(n_nodes, dtype=np.int64)
    rank[np.argsort(smallest, kind="stable")] = np.arange(n_nodes)
    reps = np.asarray(graph.rep, dtype=np.int64)
    reps_by_id = np.empty(n_nodes, dtype=np.int64)
    reps_by_id[rank] = reps

    # topology checks
    n_edges = sum(len(a) for a in graph.adj) // 2
    component = np.full(n_nodes, -1, dtype=np.int64)
    comps = 0
    for start in range(n_nodes):
        if component[start] >= 0:
            continue
        component[start] = comps
        stack = [start]
        while stack:
            u = stack.pop()
            for v in graph.adj[u]:
                if component[v] < 0:
                    component[v] = comps
                    stack.append(v)
        comps += 1
    if n_edges != n_nodes - comps:
        for start in range(n_nodes):
            cyc = _find_cycle(graph.adj, start)
            if cyc:
                raise TreeError("the lines form a cycle",
                                nodes=[graph.rep[c] for c in cyc], path=source,
                                what="point id")
        raise TreeError("the lines form a cycle", path=source)  # pragma: no cover

    # root(s)
    if root is not None:
        try:
            root = int(root)
        except (TypeError, ValueError):
            raise TreeError(f"root must be a point id, not {root!r}", path=source) from None
        if not 0 <= root < n_points or node_of[root] < 0:
            raise TreeError(f"root point {root} is not on any line", path=source)
        root_node = int(node_of[root])
    else:
        entered = np.zeros(n_nodes, dtype=bool)
        for cell in cells:
            nodes = node_of[cell]
            step = nodes[1:] != nodes[:-1]
            entered[nodes[1:][step]] = True
        sources = np.flatnonzero(~entered & (component == component[node_of[cells[0][0]]]))
        root_node = int(sources[0]) if sources.size == 1 else int(node_of[cells[0][0]])
    roots = [root_node]
    root_comp = component[root_node]
    for c in range(comps):
        if c != root_comp:
            roots.append(int(np.flatnonzero(component == c)[np.argmin(
                smallest[component == c])]))
    parent_node = np.full(n_nodes, -1, dtype=np.int64)
    seen = np.zeros(n_nodes, dtype=bool)
    for r in roots:
        seen[r] = True
        queue = deque([r])
        while queue:
            u = queue.popleft()
            for v in graph.adj[u]:
                if not seen[v]:
                    seen[v] = True
                    parent_node[v] = u
                    queue.append(v)

    parents = np.full(n_nodes, -1, dtype=np.int64)
    has = parent_node >= 0
    parents[rank[has]] = rank[parent_node[has]]
    point_data = {}
    for key in poly.point_data.keys():
        if key == radius_name:
            continue
        arr = np.asarray(poly.point_data[key])
        if arr.dtype.kind not in "biuf" or arr.ndim not in (1, 2) or len(arr) != n_points:
            continue
        point_data[key] = arr[reps_by_id].copy()
    if comps > 1 and forest != "largest":
        raise TreeError(f"the lines form {comps} unconnected trees; pass forest='largest' to "
                        "keep the largest", nodes=[graph.rep[r] for r in roots], path=source)
    return VesselTree(points[reps_by_id], radii[reps_by_id], parents, point_data=point_data,
                      forest=forest, min_radius=min_radius, source=source)
