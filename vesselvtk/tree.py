"""The vessel tree: nodes with a position and a radius, joined by edges to a parent.

Edge ``e`` runs from ``parents[e]`` to node ``e``: an edge id is its child node id, and
the root (``parents == -1``) has none. Every ``segment`` array that vesselvtk writes uses
these ids. Each edge is a *sphere-cone*, the convex hull of the spheres at its two ends;
the vessel surface is the union of all sphere-cones (Lichtenberg et al., VCBM 2019).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .errors import TreeError, warn

__all__ = ["VesselTree", "ReducedTree", "NodeKind", "DEFAULT_MIN_RADIUS_FRACTION"]

# the largest |coordinate| and radius accepted: squares of distances stay finite in float32
MAX_COORDINATE = 1e15

#: Radii of 0 are raised to this fraction of the smallest positive radius of the tree
#: (or to 1e-3 data units where every radius is 0), with a warning that counts them.
DEFAULT_MIN_RADIUS_FRACTION = 0.5


class NodeKind:
    """Codes of :attr:`VesselTree.kind`: the paper's node types (section 3.1)."""

    ROOT = 0     #: the node with no parent
    REGULAR = 1  #: exactly one child
    BRANCH = 2   #: two or more children
    LEAF = 3     #: no children
    NAMES = ("root", "regular", "branch", "leaf")


@dataclass(frozen=True)
class ReducedTree:
    """The reduced tree T_r: root, branch and leaf nodes only (paper section 3.1).

    Attributes
    ----------
    nodes : (M,) int64 ndarray
        Ids (in the full tree) of the reduced nodes, root first, parents before children.
    parent : (M,) int64 ndarray
        Index into ``nodes`` of each reduced node's reduced parent, -1 for the root.
    chains : list of (k,) int64 ndarray
        For reduced node ``i`` (``i > 0``), the tree edge ids of the reduced edge that
        ends at it, ordered from the reduced parent down to ``nodes[i]``. ``chains[0]``
        is empty.
    edge_of : (N,) int64 ndarray
        For each tree edge id, the index of the reduced node whose reduced edge holds it
        (-1 for the root, which is no edge).
    """

    nodes: np.ndarray
    parent: np.ndarray
    chains: list
    edge_of: np.ndarray

    @property
    def n_nodes(self) -> int:
        """Number of reduced nodes."""
        return len(self.nodes)

    @cached_property
    def children(self) -> list:
        """Per reduced node, the indices of its reduced children (ascending)."""
        out: list[list[int]] = [[] for _ in range(len(self.nodes))]
        for i, p in enumerate(self.parent):
            if p >= 0:
                out[p].append(i)
        return [np.asarray(c, dtype=np.int64) for c in out]


def _as_array(value, dtype, shape_tail, name, source):
    try:
        arr = np.array(value, dtype=dtype)
    except (TypeError, ValueError) as err:
        raise TreeError(f"{name} cannot be read as {np.dtype(dtype).name}: {err}",
                        path=source) from None
    if arr.ndim == 1 and arr.size == 0 and shape_tail:
        arr = arr.reshape(0, *shape_tail)
    if arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != shape_tail:
        want = "(N, 3)" if shape_tail else "(N,)"
        raise TreeError(f"{name} must have shape {want}, got {arr.shape}", path=source)
    return arr


class VesselTree:
    """A validated skeletal vessel tree.

    Parameters
    ----------
    points : (N, 3) array_like of float
        Node positions, in the data's units (mm for clinical data).
    radii : (N,) array_like of float
        Node radii, same units. Negative or non-finite radii are an error; radii of 0
        are raised to ``min_radius`` with a warning.
    parents : (N,) array_like of int
        Index of each node's parent, -1 for the root.
    point_data : dict of str to (N, ...) ndarray, optional
        Per-node arrays carried along (the SWC ``type`` column, say).
    forest : {'error', 'largest'}, default: 'error'
        What to do with several roots: raise, or keep the tree with the most nodes
        (with a warning; :attr:`original_ids` maps back).
    min_radius : float, optional
        The value zero radii are raised to. Default: ``DEFAULT_MIN_RADIUS_FRACTION``
        (0.5) times the smallest positive radius.
    source : str, optional
        Where the tree came from (a file name); named in error messages.

    Raises
    ------
    TreeError
        For an empty tree, non-finite coordinates or radii, negative radii, a parent
        index out of range, a cycle, no root, or several roots with ``forest='error'``.
        The message names the offending node ids.

    Examples
    --------
    A root with one child that branches into two leaves:

    >>> import vesselvtk as vv
    >>> tree = vv.VesselTree(
    ...     points=[[0, 0, 0], [0, 0, 10], [-5, 0, 15], [5, 0, 15]],
    ...     radii=[2.0, 1.5, 1.0, 1.0],
    ...     parents=[-1, 0, 1, 1])
    >>> tree.n_edges, tree.root
    (3, 0)
    >>> [vv.NodeKind.NAMES[k] for k in tree.kind]
    ['root', 'branch', 'leaf', 'leaf']
    """

    def __init__(self, points, radii, parents, *, point_data=None, forest="error",
                 min_radius=None, source=None, _original_ids=None, _original_edges=None):
        self.source = None if source is None else str(source)
        points = _as_array(points, np.float64, (3,), "points", source)
        radii = _as_array(radii, np.float64, (), "radii", source)
        parents = _as_array(parents, np.float64, (), "parents", source)
        n = len(points)
        if n == 0:
            raise self._error("empty tree (no nodes)")
        if len(radii) != n or len(parents) != n:
            raise self._error(
                f"points, radii and parents differ in length ({n}, {len(radii)}, {len(parents)})")
        bad = np.flatnonzero(~np.isfinite(points).all(axis=1))
        if bad.size:
            raise self._error("non-finite coordinates", bad)
        bad = np.flatnonzero(np.abs(points).max(axis=1) > MAX_COORDINATE)
        if bad.size:
            raise self._error(f"coordinates beyond +-{MAX_COORDINATE:g} (the kernels compute "
                              "in float32)", bad)
        bad = np.flatnonzero(~np.isfinite(radii))
        if bad.size:
            raise self._error("non-finite radius", bad)
        bad = np.flatnonzero(radii > MAX_COORDINATE)
        if bad.size:
            raise self._error(f"radius above {MAX_COORDINATE:g} (the kernels compute in "
                              "float32)", bad)
        bad = np.flatnonzero(radii < 0)
        if bad.size:
            raise self._error("negative radius", bad)
        bad = np.flatnonzero(~np.isfinite(parents) | (parents != np.round(parents)))
        if bad.size:
            raise self._error("parent index is not an integer", bad)
        parents = parents.astype(np.int64)
        bad = np.flatnonzero((parents < -1) | (parents >= n))
        if bad.size:
            raise self._error(f"parent index out of range (valid: -1 .. {n - 1})", bad)

        point_data = {k: np.asarray(v) for k, v in (point_data or {}).items()}
        for key, arr in point_data.items():
            if len(arr) != n:
                raise self._error(f"point_data[{key!r}] has {len(arr)} values for {n} nodes")

        original = np.arange(n, dtype=np.int64) if _original_ids is None else np.asarray(_original_ids)
        if _original_edges is None:
            original_edges = np.where(parents >= 0, original, -1)
        else:
            original_edges = np.asarray(_original_edges)

        roots = np.flatnonzero(parents < 0)
        if roots.size == 0:
            raise self._error("no root (no node has parent -1; the parents form a cycle)")
        order = self._bfs(parents, roots)
        if len(order) < n:
            seen = np.zeros(n, bool)
            seen[order] = True
            raise self._error("cycle in the parents (nodes not reachable from a root)",
                              np.flatnonzero(~seen))
        if roots.size > 1:
            if forest != "largest":
                raise self._error(
                    f"{roots.size} roots (a forest); pass forest='largest' to keep the largest tree",
                    roots)
            keep = self._largest_component(parents, roots, order)
            warn(f"{self._where()}{roots.size} roots: kept the largest tree "
                 f"({keep.size} of {n} nodes, root {int(parents.size and keep[0])})")
            remap = np.full(n, -1, dtype=np.int64)
            remap[keep] = np.arange(keep.size)
            points, radii = points[keep], radii[keep]
            parents = np.where(parents[keep] >= 0, remap[np.maximum(parents[keep], 0)], -1)
            point_data = {k: v[keep] for k, v in point_data.items()}
            original, original_edges = original[keep], original_edges[keep]
            n = keep.size
            roots = np.flatnonzero(parents < 0)
            order = self._bfs(parents, roots)

        zero = radii == 0
        if zero.any():
            if min_radius is None:
                positive = radii[radii > 0]
                min_radius = (DEFAULT_MIN_RADIUS_FRACTION * positive.min()) if positive.size else 1e-3
            radii = np.where(zero, float(min_radius), radii)
            warn(f"{self._where()}{int(zero.sum())} radii of 0 raised to {min_radius:.4g}")

        self._points = points
        self._radii = radii
        self._parents = parents
        self._order = order
        self.point_data = point_data
        self._original_ids = original
        self._original_edges = original_edges
        for arr in (self._points, self._radii, self._parents, self._order):
            arr.flags.writeable = False

    # -- validation helpers -------------------------------------------------------------
    def _where(self):
        return f"{self.source}: " if self.source else ""

    def _error(self, message, nodes=None):
        return TreeError(message, nodes=nodes, path=self.source)

    @staticmethod
    def _bfs(parents, roots):
        """Nodes reachable from ``roots``, parents before children (breadth first)."""
        n = len(parents)
        has_parent = parents >= 0
        child_nodes = np.flatnonzero(has_parent)
        sort = np.argsort(parents[child_nodes], kind="stable")
        child_nodes = child_nodes[sort]
        offsets = np.searchsorted(parents[child_nodes], np.arange(n + 1))
        order = [np.asarray(roots, dtype=np.int64)]
        front = order[0]
        total = front.size
        while front.size and total <= n:
            starts, ends = offsets[front], offsets[front + 1]
            counts = ends - starts
            if not counts.any():
                break
            idx = np.repeat(starts - np.cumsum(counts) + counts, counts) + np.arange(counts.sum())
            front = child_nodes[idx]
            order.append(front)
            total += front.size
        return np.concatenate(order)

    @staticmethod
    def _largest_component(parents, roots, order):
        top = np.empty(len(parents), dtype=np.int64)
        for node in order:  # parents come first, so top[parent] is known
            p = parents[node]
            top[node] = node if p < 0 else top[p]
        counts = np.bincount(top, minlength=len(parents))
        best = roots[np.argmax(counts[roots])]
        keep = np.flatnonzero(top == best)
        # put the kept root first so that its id is stable and small
        return np.concatenate([[best], keep[keep != best]])

    # -- basic arrays ---------------------------------------------------------------------
    @property
    def points(self) -> np.ndarray:
        """(N, 3) float64 node positions (read-only)."""
        return self._points

    @property
    def radii(self) -> np.ndarray:
        """(N,) float64 node radii (read-only, zeros already raised)."""
        return self._radii

    @property
    def parents(self) -> np.ndarray:
        """(N,) int64 parent index of each node, -1 for the root (read-only)."""
        return self._parents

    @property
    def n_nodes(self) -> int:
        """Number of nodes N."""
        return len(self._parents)

    @property
    def n_edges(self) -> int:
        """Number of edges, N - 1."""
        return len(self._parents) - 1

    @property
    def root(self) -> int:
        """Id of the root node."""
        return int(self._order[0])

    @property
    def order(self) -> np.ndarray:
        """Node ids in breadth-first order from the root (parents before children)."""
        return self._order

    @property
    def original_ids(self) -> np.ndarray:
        """For each node, its id in the tree this one was made from (file order for a
        tree read from a file; the copied node for nodes that :meth:`binarized` added)."""
        return self._original_ids

    @property
    def original_edges(self) -> np.ndarray:
        """For each edge id, the edge id in the tree this one was made from, or -1 for
        an edge that :meth:`binarized` added (and for the root)."""
        return self._original_edges

    @cached_property
    def edge_ids(self) -> np.ndarray:
        """(E,) int64 ids of the edges (their child nodes), ascending."""
        return np.flatnonzero(self._parents >= 0).astype(np.int64)

    @cached_property
    def edges(self) -> np.ndarray:
        """(E, 2) int64 rows (parent, child), ordered by edge id."""
        e = self.edge_ids
        return np.column_stack([self._parents[e], e])

    @cached_property
    def edge_lengths(self) -> np.ndarray:
        """(N,) float64 length of the edge ending at each node (0 for the root)."""
        p = np.where(self._parents >= 0, self._parents, np.arange(self.n_nodes))
        return np.linalg.norm(self._points - self._points[p], axis=1)

    @property
    def bounds(self) -> tuple:
        """(xmin, xmax, ymin, ymax, zmin, zmax) of the node positions."""
        lo, hi = self._points.min(axis=0), self._points.max(axis=0)
        return (lo[0], hi[0], lo[1], hi[1], lo[2], hi[2])

    @property
    def surface_bounds(self) -> tuple:
        """Bounds of the vessel surface: node positions grown by their radii."""
        lo = (self._points - self._radii[:, None]).min(axis=0)
        hi = (self._points + self._radii[:, None]).max(axis=0)
        return (lo[0], hi[0], lo[1], hi[1], lo[2], hi[2])

    # -- topology -------------------------------------------------------------------------
    @cached_property
    def n_children(self) -> np.ndarray:
        """(N,) int64 number of children of each node."""
        return np.bincount(self._parents[self._parents >= 0], minlength=self.n_nodes).astype(np.int64)

    @cached_property
    def _child_csr(self):
        child_nodes = self.edge_ids[np.argsort(self._parents[self.edge_ids], kind="stable")]
        offsets = np.concatenate([[0], np.cumsum(self.n_children)])
        return offsets, child_nodes

    def children(self, node: int) -> np.ndarray:
        """Ids of the children of ``node``, ascending.

        Examples
        --------
        >>> import vesselvtk as vv
        >>> tree = vv.VesselTree([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [1, 1, 1], [-1, 0, 0])
        >>> tree.children(0).tolist()
        [1, 2]
        """
        offsets, child_nodes = self._child_csr
        return child_nodes[offsets[node]:offsets[node + 1]]

    @cached_property
    def kind(self) -> np.ndarray:
        """(N,) int8 node kind: :class:`NodeKind` codes root, regular, branch, leaf."""
        nc = self.n_children
        kind = np.where(nc == 0, NodeKind.LEAF, np.where(nc == 1, NodeKind.REGULAR, NodeKind.BRANCH))
        kind = kind.astype(np.int8)
        kind[self.root] = NodeKind.ROOT
        return kind

    @property
    def is_binary(self) -> bool:
        """True when every node has at most two children and the root exactly one
        (the paper's assumption)."""
        return bool(self.n_children.max(initial=0) <= 2 and self.n_children[self.root] == 1)

    @cached_property
    def depth(self) -> np.ndarray:
        """(N,) int64 number of edges from the root."""
        depth = np.zeros(self.n_nodes, dtype=np.int64)
        p = self._parents
        for node in self._order[1:]:
            depth[node] = depth[p[node]] + 1
        return depth

    @cached_property
    def path_length(self) -> np.ndarray:
        """(N,) float64 distance from the root along the tree."""
        dist = np.zeros(self.n_nodes)
        p, el = self._parents, self.edge_lengths
        for node in self._order[1:]:
            dist[node] = dist[p[node]] + el[node]
        return dist

    @cached_property
    def subtree_size(self) -> np.ndarray:
        """(N,) int64 number of nodes in the subtree of each node, itself included
        (the default layout weight)."""
        size = np.ones(self.n_nodes, dtype=np.int64)
        p = self._parents
        for node in self._order[:0:-1]:  # children before parents
            size[p[node]] += size[node]
        return size

    def subtree_sum(self, values) -> np.ndarray:
        """Sum of per-node ``values`` over each node's subtree (itself included).

        Examples
        --------
        >>> import vesselvtk as vv
        >>> tree = vv.VesselTree([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [1, 1, 1], [-1, 0, 1])
        >>> tree.subtree_sum([1.0, 2.0, 3.0]).tolist()
        [6.0, 5.0, 3.0]
        """
        total = np.array(values, dtype=np.float64, copy=True)
        if total.shape != (self.n_nodes,):
            raise ValueError(f"values must have shape ({self.n_nodes},), got {total.shape}")
        p = self._parents
        for node in self._order[:0:-1]:
            total[p[node]] += total[node]
        return total

    # -- reduced tree and branches ----------------------------------------------------------
    @cached_property
    def reduced(self) -> ReducedTree:
        """The reduced tree T_r (root, branch and leaf nodes; see :class:`ReducedTree`)."""
        kind = self.kind
        keep = self._order[kind[self._order] != NodeKind.REGULAR]
        index = np.full(self.n_nodes, -1, dtype=np.int64)
        index[keep] = np.arange(keep.size)
        edge_of = np.full(self.n_nodes, -1, dtype=np.int64)
        p = self._parents
        parent = np.full(keep.size, -1, dtype=np.int64)
        chains = [np.zeros(0, dtype=np.int64) for _ in range(keep.size)]
        for i, node in enumerate(keep[1:], start=1):
            chain = [node]
            q = p[node]
            while index[q] < 0:
                chain.append(q)
                q = p[q]
            parent[i] = index[q]
            chains[i] = np.asarray(chain[::-1], dtype=np.int64)
            edge_of[chains[i]] = i
        return ReducedTree(nodes=keep.astype(np.int64), parent=parent, chains=chains, edge_of=edge_of)

    @cached_property
    def strahler(self) -> np.ndarray:
        """(N,) int64 Strahler order of each node (leaves 1; a node whose two highest
        child orders are equal gets one more)."""
        order = np.ones(self.n_nodes, dtype=np.int64)
        best = np.zeros(self.n_nodes, dtype=np.int64)
        ties = np.zeros(self.n_nodes, dtype=np.int64)
        p = self._parents
        for node in self._order[::-1]:
            if self.n_children[node]:
                order[node] = best[node] + (1 if ties[node] >= 2 else 0)
            q = p[node]
            if q >= 0:
                if order[node] > best[q]:
                    best[q], ties[q] = order[node], 1
                elif order[node] == best[q]:
                    ties[q] += 1
        # a regular node passes its single child's order up unchanged (handled above,
        # since a single child never makes a tie)
        return order

    def branch_table(self) -> dict:
        """Per branch (reduced edge): geometry and topology as a dict of arrays.

        A branch is the chain of edges between two reduced nodes (root, branch or leaf
        nodes). Keys: ``branch`` (index of the reduced node it ends at), ``start`` and
        ``end`` (node ids), ``n_edges``, ``length`` (along the chain), ``chord``
        (straight distance), ``tortuosity`` (length / chord, 1 for a straight branch,
        NaN for a zero chord), ``mean_radius`` (length-weighted mean of the edge mean
        radii), ``min_radius``, ``strahler`` and ``parent_branch`` (-1 for the root
        branch). Wrap it with ``pyvista.Table(tree.branch_table())`` for a table.

        Examples
        --------
        >>> import vesselvtk as vv
        >>> tree = vv.VesselTree([[0, 0, 0], [0, 0, 3], [0, 4, 3]], [1, 1, 1], [-1, 0, 1])
        >>> table = tree.branch_table()
        >>> float(table["length"][0]), float(table["chord"][0])
        (7.0, 5.0)
        """
        red = self.reduced
        m = red.n_nodes - 1
        out = {k: np.zeros(m) for k in ("length", "chord", "tortuosity", "mean_radius", "min_radius")}
        start = np.zeros(m, dtype=np.int64)
        end = np.zeros(m, dtype=np.int64)
        n_edges = np.zeros(m, dtype=np.int64)
        parent_branch = np.full(m, -1, dtype=np.int64)
        el, r, p = self.edge_lengths, self._radii, self._parents
        for b in range(m):
            i = b + 1
            chain = red.chains[i]
            seg_r = 0.5 * (r[chain] + r[p[chain]])
            length = el[chain].sum()
            start[b], end[b], n_edges[b] = p[chain[0]], chain[-1], chain.size
            chord = np.linalg.norm(self._points[chain[-1]] - self._points[p[chain[0]]])
            out["length"][b] = length
            out["chord"][b] = chord
            out["tortuosity"][b] = length / chord if chord > 0 else np.nan
            out["mean_radius"][b] = (seg_r * el[chain]).sum() / length if length > 0 else seg_r.mean()
            out["min_radius"][b] = min(r[chain].min(), r[p[chain[0]]])
            parent_branch[b] = red.parent[i] - 1
        return {"branch": np.arange(1, m + 1), "start": start, "end": end, "n_edges": n_edges,
                **out, "strahler": self.strahler[end], "parent_branch": parent_branch}

    # -- transformations ----------------------------------------------------------------------
    def binarized(self) -> "VesselTree":
        """Return a binary tree whose root has exactly one child (the paper's assumption).

        What it does, exactly:

        * A node ``n`` with ``k > 2`` children ``c1 < c2 < ... < ck`` keeps ``c1`` and gets
          a chain of ``k - 2`` new branch nodes ``b1 ... b(k-2)`` at its own position and
          radius: ``b1`` is a child of ``n``, each ``bj`` a child of ``b(j-1)``; ``c2`` moves
          to ``b1``, ``c3`` to ``b2``, ... and ``c(k-1)`` and ``ck`` to ``b(k-2)``. The new
          edges have zero length, so the surface is unchanged.
        * A root with ``k >= 2`` children gets a new root at its position and radius, whose
          single (zero-length) edge ends at the old root; the old root is then treated as
          above.
        * Existing nodes keep their ids; new nodes are appended. :attr:`original_ids` maps
          every node back to the original node at its position, and
          :attr:`original_edges` maps every edge back to the original edge (-1 for the new
          zero-length edges).

        Returns ``self`` when the tree is already binary.

        Examples
        --------
        >>> import vesselvtk as vv
        >>> star = vv.VesselTree([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]],
        ...                      [1, 1, 1, 1], [-1, 0, 0, 0])
        >>> b = star.binarized()
        >>> b.is_binary, b.root, b.parents.tolist()
        (True, 4, [4, 0, 5, 5, -1, 0])
        >>> b.original_ids.tolist(), b.original_edges.tolist()
        ([0, 1, 2, 3, 0, 0], [-1, 1, 2, 3, -1, -1])
        """
        if self.is_binary:
            return self
        points = [self._points]
        radii = [self._radii]
        parents = self._parents.copy()
        new_parents = []
        n = self.n_nodes
        orig_ids = list(self._original_ids)
        orig_edges = list(self._original_edges)
        next_id = n

        def add_node(copy_of, parent):
            nonlocal next_id
            points.append(self._points[copy_of][None])
            radii.append(self._radii[copy_of:copy_of + 1])
            new_parents.append(parent)
            orig_ids.append(self._original_ids[copy_of])
            orig_edges.append(-1)
            next_id += 1
            return next_id - 1

        root = self.root
        if self.n_children[root] >= 2:
            new_root = add_node(root, -1)
            parents[root] = new_root
            orig_edges[root] = -1
        for node in self._order:
            kids = self.children(node)
            k = kids.size
            if k <= 2:
                continue
            prev = node
            for j in range(1, k - 1):
                b = add_node(node, prev)
                parents[kids[j]] = b
                prev = b
            parents[kids[-1]] = prev
        all_parents = np.concatenate([parents, np.asarray(new_parents, dtype=np.int64)])
        return VesselTree(np.concatenate(points), np.concatenate(radii), all_parents,
                          point_data={k: self._extend(v, orig_ids) for k, v in self.point_data.items()},
                          source=self.source, _original_ids=np.asarray(orig_ids, dtype=np.int64),
                          _original_edges=np.asarray(orig_edges, dtype=np.int64))

    def _extend(self, values, orig_ids):
        """Per-node values for a derived tree whose node i copies node orig_ids[i]."""
        lookup = np.full(self._original_ids.max() + 1, -1, dtype=np.int64)
        lookup[self._original_ids] = np.arange(self.n_nodes)
        return values[lookup[np.asarray(orig_ids)]]

    def copy(self, **changes) -> "VesselTree":
        """A new tree with some of ``points``, ``radii``, ``parents``, ``point_data`` replaced.

        Examples
        --------
        >>> import vesselvtk as vv
        >>> tree = vv.VesselTree([[0, 0, 0], [1, 0, 0]], [1, 1], [-1, 0])
        >>> tree.copy(radii=[2, 2]).radii.tolist()
        [2.0, 2.0]
        """
        kwargs = dict(points=self._points, radii=self._radii, parents=self._parents,
                      point_data=self.point_data, source=self.source)
        kwargs.update(changes)
        return VesselTree(**kwargs)

    # -- VTK ----------------------------------------------------------------------------------
    def to_polydata(self):
        """The skeleton as a ``pyvista.PolyData``: one line cell per edge.

        Point data ``Radius`` and every array of :attr:`point_data`; cell data
        ``segment`` (the edge id of each line).

        Examples
        --------
        >>> import vesselvtk as vv
        >>> tree = vv.VesselTree([[0, 0, 0], [1, 0, 0]], [1, 0.5], [-1, 0])
        >>> poly = tree.to_polydata()
        >>> poly.n_lines, poly.cell_data["segment"].tolist()
        (1, [1])
        """
        import pyvista as pv

        edges = self.edges
        lines = np.column_stack([np.full(len(edges), 2), edges]).ravel()
        poly = pv.PolyData(self._points.copy(), lines=lines if len(edges) else None)
        poly.point_data["Radius"] = self._radii.copy()
        for key, arr in self.point_data.items():
            poly.point_data[key] = np.asarray(arr).copy()
        if len(edges):
            poly.cell_data["segment"] = self.edge_ids.astype(np.int32)
        return poly

    @classmethod
    def from_polydata(cls, poly, *, radius=None, root=None, tolerance=0.05, source=None,
                      forest="error", min_radius=None):
        """Build a tree from line cells (VTK polylines), as in VMTK centerlines.

        Parameters
        ----------
        poly : pyvista.PolyData or vtk.vtkPolyData
            Lines or polylines; overlapping polylines (VMTK's source-to-target
            centerlines) are merged by coincident points.
        radius : str, optional
            Name of the radius array, in point or cell data. Found automatically
            among ``Radius``, ``radius``, ``MaximumInscribedSphereRadius``.
        root : int, optional
            Point id of the root. Default: the first point of the first line.
        tolerance : float, default: 0.05
            A point of a later line merges into an earlier line when its distance to
            that line as a curve (point to segment) is within ``tolerance`` times the
            smaller of the two radii (VMTK's source-to-target lines share their trunk).
        source : str, optional
            File name for error messages.
        forest, min_radius
            As in :class:`VesselTree`.

        Examples
        --------
        >>> import pyvista as pv, vesselvtk as vv
        >>> line = pv.lines_from_points([[0, 0, 0], [1, 0, 0], [2, 0, 0]])
        >>> line.point_data["Radius"] = [1.0, 0.8, 0.6]
        >>> vv.VesselTree.from_polydata(line).n_edges
        2
        """
        from .io.centerlines import tree_from_polydata

        return tree_from_polydata(poly, radius=radius, root=root, tolerance=tolerance,
                                  source=source, forest=forest, min_radius=min_radius)

    def __repr__(self) -> str:
        lo, hi = self._points.min(axis=0), self._points.max(axis=0)
        return (f"VesselTree({self.n_nodes} nodes, {self.n_edges} edges, "
                f"radius {self._radii.min():.3g}..{self._radii.max():.3g}, "
                f"bounds {np.round(lo, 3).tolist()}..{np.round(hi, 3).tolist()})")
