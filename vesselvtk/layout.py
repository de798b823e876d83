"""2D layout of a vessel tree: Algorithm 1 of Lichtenberg et al. (VCBM 2019, section 3.1).

Every node of the reduced tree T_r (root, branch and leaf nodes) gets two parameters,
``h`` (the position across the tree, later the hue) and ``s`` (the position along the
tree, later the saturation). Drawn with x = h and y = s (linear) or with angle 2 pi h and
radius 1 - s (radial), they give a 2D overview graph of the branching topology; used as
HSV colours they colour the 3D surface identically, so the two views are linked.

Reference: N. Lichtenberg, B. Krayer, C. Hansen, S. Müller, K. Lawonn, "Distance Field
Visualization and 2D Abstraction of Vessel Tree Structures with on-the-fly
Parameterization", VCBM 2019, DOI 10.2312/vcbm.20191251, section 3.1 and Algorithm 1.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .tree import VesselTree

__all__ = ["layout_tree", "TreeLayout", "closeness_weights"]

#: Default radial/linear stub length of the root edge in :meth:`TreeLayout.to_polydata`.
DEFAULT_ROOT_LENGTH = 0.05


@dataclass(repr=False)
class TreeLayout:
    """The result of :func:`layout_tree`: (h, s) for every node of T_r.

    Attributes
    ----------
    tree : VesselTree
        The tree that was laid out (the caller's tree, not its binarized copy).
    nodes : (M,) int64 ndarray
        Ids in ``tree`` of the reduced nodes (root, branch and leaf nodes of ``tree``),
        root first, parents before children. Same set as ``tree.reduced.nodes``.
    h, s : (M,) float64 ndarray
        The paper's parameters, both in [0, 1]. The root (and its reduced child) have
        ``h = 0.5`` and ``s = 1``; the deepest node has ``s = 0``.
    parent : (M,) int64 ndarray
        Index into ``nodes`` of each node's reduced parent, -1 for the root.
    chains : list of (k,) int64 ndarray
        ``chains[i]``: the tree edge ids of the reduced edge ending at ``nodes[i]``,
        top to bottom (empty for the root).
    w : (M,) float64 ndarray
        The subtree weight w of each node that Algorithm 1 used.
    h_range : (M, 2) float64 ndarray
        The (shifted) h-range [r1 + m, r2 + m] handed to ``ChildLayout`` for each node
        (Algorithm 1, lines 13-14); ``h`` is its centre. ``[0, 1]`` for the root and its
        child.
    ph : float
        The overlap parameter p_h that was used (also readable as :attr:`p_h`).
    """

    tree: VesselTree
    nodes: np.ndarray
    h: np.ndarray
    s: np.ndarray
    parent: np.ndarray
    chains: list
    w: np.ndarray
    h_range: np.ndarray
    ph: float
    _index: dict | None = field(default=None, init=False, compare=False)

    # -- lookup ---------------------------------------------------------------------------
    @property
    def p_h(self) -> float:
        """The paper's name of :attr:`ph`."""
        return self.ph

    @property
    def n_nodes(self) -> int:
        """Number of laid-out (reduced) nodes M."""
        return len(self.nodes)

    def index_of(self, node: int) -> int:
        """Index into :attr:`nodes` of tree node id ``node`` (a reduced node).

        Examples
        --------
        >>> import vesselvtk as vv
        >>> tree = vv.VesselTree([[0, 0, 0], [0, 0, 1], [1, 0, 2], [-1, 0, 2]],
        ...                      [1, 1, 1, 1], [-1, 0, 1, 1])
        >>> lay = vv.layout_tree(tree)
        >>> lay.index_of(1)
        1
        """
        if self._index is None:
            self._index = {int(n): i for i, n in enumerate(self.nodes)}
        try:
            return self._index[int(node)]
        except KeyError:
            raise KeyError(f"node {node} is not a reduced node (root, branch or leaf)") from None

    def node_positions(self) -> np.ndarray:
        """(N, 2) float64 (h, s) of every node of the tree.

        Reduced nodes get their own (h, s); a regular node lies on the straight line of its
        reduced edge, at the fraction of the edge's 3D length from the top (equal steps
        where the chain has length 0).

        Examples
        --------
        >>> import vesselvtk as vv
        >>> tree = vv.VesselTree([[0, 0, 0], [0, 0, 1], [0, 0, 2], [1, 0, 3], [-1, 0, 3]],
        ...                      [1, 1, 1, 1, 1], [-1, 0, 1, 2, 2])
        >>> lay = vv.layout_tree(tree)
        >>> lay.node_positions()[1].tolist()    # a regular node on the trunk
        [0.5, 1.0]
        """
        pos = np.full((self.tree.n_nodes, 2), np.nan)
        pos[self.nodes, 0] = self.h
        pos[self.nodes, 1] = self.s
        lengths = self.tree.edge_lengths
        for i in range(1, self.n_nodes):
            chain = self.chains[i]
            if chain.size < 2:
                continue
            frac = _chain_fractions(lengths[chain])
            a = np.array([self.h[self.parent[i]], self.s[self.parent[i]]])
            b = np.array([self.h[i], self.s[i]])
            pos[chain[:-1]] = a + frac[:-1, None] * (b - a)
        return pos

    # -- colours --------------------------------------------------------------------------
    def node_colors(self) -> np.ndarray:
        """(M, 3) float64 RGB in [0, 1] of each reduced node: HSV with hue = h,
        saturation = s and value = 1 (the paper's colour code).

        Examples
        --------
        >>> import vesselvtk as vv
        >>> tree = vv.VesselTree([[0, 0, 0], [0, 0, 1]], [1, 1], [-1, 0])
        >>> vv.layout_tree(tree).node_colors()[0].tolist()   # h = 0.5, s = 1: cyan
        [0.0, 1.0, 1.0]
        """
        from matplotlib.colors import hsv_to_rgb

        hsv = np.column_stack([self.h, self.s, np.ones_like(self.h)])
        return np.clip(hsv_to_rgb(hsv), 0.0, 1.0)

    def edge_colors(self) -> np.ndarray:
        """(N, 3) float64 RGB per tree edge id, for colouring the 3D surface identically.

        Row ``e`` is the colour of edge ``e`` (parents[e] -> e): every edge of a reduced
        edge's chain gets the colour of the reduced edge's lower (child) node, as in
        :meth:`to_polydata`. The root's row, which is no edge, is NaN.

        Examples
        --------
        >>> import vesselvtk as vv
        >>> tree = vv.VesselTree([[0, 0, 0], [0, 0, 1], [0, 0, 2]], [1, 1, 1], [-1, 0, 1])
        >>> colors = vv.layout_tree(tree).edge_colors()
        >>> colors.shape, bool(np.isnan(colors[0]).all())
        ((3, 3), True)
        """
        out = np.full((self.tree.n_nodes, 3), np.nan)
        node_rgb = self.node_colors()
        for i in range(1, self.n_nodes):
            out[self.chains[i]] = node_rgb[i]
        return out

    # -- geometry -------------------------------------------------------------------------
    def to_polydata(self, mode: str = "linear", *, root_length: float | None = None,
                    spacing: str = "length"):
        """The 2D graph as a ``pyvista.PolyData``: one line cell per tree edge.

        Point ``i`` is tree node ``i``, so the polydata has ``tree.n_nodes`` points and
        ``tree.n_edges`` line cells, ordered by edge id. Each reduced edge is the straight
        line between its two nodes' (h, s) (in the drawing plane), cut into
        ``len(chain)`` pieces, one per tree edge of its chain, so that a pick maps back to
        exactly one tree edge. Regular nodes sit on that line at the fraction of the 3D
        length of the chain (``spacing='length'``) or at equal steps (``'equal'``).

        Parameters
        ----------
        mode : {'linear', 'radial'}, default: 'linear'
            ``'linear'``: x = h, y = s, z = 0 (root at the top). ``'radial'``: angle
            2 pi h, radius 1 - s, root at the centre.
        root_length : float, optional
            Algorithm 1 puts the root and its reduced child at the same (h, s) = (0.5, 1),
            so the trunk (the root's reduced edge) has length 0. In linear mode the root
            is drawn ``root_length`` above its child (default 0.05) so the trunk stays
            visible and pickable; in radial mode (default 0) every other radius becomes
            ``root_length + (1 - root_length) (1 - s)`` and the trunk runs from the
            centre towards angle 2 pi h = pi. With 0 the trunk collapses to a point.
        spacing : {'length', 'equal'}, default: 'length'
            Where regular nodes sit along their reduced edge.

        Returns
        -------
        pyvista.PolyData
            Cell data ``segment`` (int64, the tree edge id of each line) and ``rgb``
            (uint8 (E, 3), HSV hue = h, saturation = s, value = 1 of the reduced edge's
            child node); point data ``h``, ``s`` (of each point, interpolated for regular
            nodes), ``node`` (the tree node id) and ``Radius``.

        Examples
        --------
        >>> import vesselvtk as vv
        >>> tree = vv.VesselTree([[0, 0, 0], [0, 0, 1], [1, 0, 2], [-1, 0, 2]],
        ...                      [1, 1, 1, 1], [-1, 0, 1, 1])
        >>> poly = vv.layout_tree(tree).to_polydata("radial")
        >>> poly.n_lines, sorted(poly.cell_data["segment"].tolist())
        (3, [1, 2, 3])
        """
        import pyvista as pv

        if mode not in ("linear", "radial"):
            raise ValueError(f"mode must be 'linear' or 'radial', got {mode!r}")
        if spacing not in ("length", "equal"):
            raise ValueError(f"spacing must be 'length' or 'equal', got {spacing!r}")
        tree = self.tree
        n = tree.n_nodes
        if root_length is None:
            root_length = DEFAULT_ROOT_LENGTH if mode == "linear" else 0.0
        root_length = float(root_length)
        if not np.isfinite(root_length) or root_length < 0:
            raise ValueError(f"root_length must be >= 0, got {root_length}")

        # display coordinates of the reduced nodes
        if mode == "linear":
            xy = np.column_stack([self.h, self.s])
            xy[0, 1] += root_length
        else:
            radius = root_length + (1.0 - root_length) * (1.0 - self.s)
            angle = 2.0 * np.pi * self.h
            xy = np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])
            xy[0] = 0.0

        pts = np.zeros((n, 3))
        hs = np.full((n, 2), np.nan)
        pts[self.nodes, :2] = xy
        hs[self.nodes, 0] = self.h
        hs[self.nodes, 1] = self.s
        lengths = tree.edge_lengths
        for i in range(1, self.n_nodes):
            chain = self.chains[i]
            if chain.size < 2:
                continue
            if spacing == "length":
                frac = _chain_fractions(lengths[chain])
            else:
                frac = np.arange(1, chain.size + 1) / chain.size
            p = self.parent[i]
            pts[chain[:-1], :2] = xy[p] + frac[:-1, None] * (xy[i] - xy[p])
            hs[chain[:-1]] = (np.array([self.h[p], self.s[p]])
                              + frac[:-1, None] * np.array([self.h[i] - self.h[p], self.s[i] - self.s[p]]))

        edges = tree.edges
        lines = np.column_stack([np.full(len(edges), 2), edges]).ravel() if len(edges) else None
        poly = pv.PolyData(pts, lines=lines)
        poly.point_data["h"] = hs[:, 0]
        poly.point_data["s"] = hs[:, 1]
        poly.point_data["node"] = np.arange(n, dtype=np.int64)
        poly.point_data["Radius"] = tree.radii.copy()
        if len(edges):
            poly.cell_data["segment"] = tree.edge_ids.astype(np.int64)
            rgb = self.edge_colors()[tree.edge_ids]
            poly.cell_data["rgb"] = np.round(rgb * 255).astype(np.uint8)
        return poly

    # -- export ---------------------------------------------------------------------------
    def as_dict(self) -> dict:
        """Plain arrays: ``nodes``, ``h``, ``s``, ``parent``, ``w``, ``h_range``, ``ph``.

        Examples
        --------
        >>> import vesselvtk as vv
        >>> tree = vv.VesselTree([[0, 0, 0], [0, 0, 1]], [1, 1], [-1, 0])
        >>> sorted(vv.layout_tree(tree).as_dict())
        ['h', 'h_range', 'nodes', 'parent', 'ph', 's', 'w']
        """
        return {"nodes": self.nodes.copy(), "h": self.h.copy(), "s": self.s.copy(),
                "parent": self.parent.copy(), "w": self.w.copy(),
                "h_range": self.h_range.copy(), "ph": float(self.ph)}

    def __repr__(self) -> str:
        leaves = int(np.sum(np.bincount(self.parent[self.parent >= 0], minlength=self.n_nodes) == 0))
        return (f"TreeLayout({self.n_nodes} reduced nodes, {leaves} leaves, "
                f"{self.tree.n_edges} tree edges, ph={self.ph:.4g})")


def _chain_fractions(lengths: np.ndarray) -> np.ndarray:
    """Cumulative fractions (ending at 1) of a chain's edge lengths; equal steps if all 0."""
    total = lengths.sum()
    if total > 0:
        frac = np.cumsum(lengths) / total
    else:
        frac = np.arange(1, lengths.size + 1) / lengths.size
    frac[-1] = 1.0
    return frac


def closeness_weights(tree: VesselTree, reference_point, *, scale: float | None = None) -> np.ndarray:
    """Per-node closeness to a 3D point, ``1 / (1 + (d / scale)**2)`` (paper's Fig. 12).

    The square makes far parts of the tree count little (about ``(scale / d)**2``), so
    that the subtrees near the point visibly get more room in the layout.

    Parameters
    ----------
    tree : VesselTree
    reference_point : (3,) array_like
        The point of interest (a tumour centre, an access path's target), in the tree's
        units.
    scale : float, optional
        Distance at which the closeness has fallen to 1/2. Default: 5 % of the diagonal
        of the tree's bounding box (so the weights do not depend on the data's units).

    Returns
    -------
    (N,) float64 ndarray
        Values in (0, 1]; 1 at the point itself.

    Examples
    --------
    >>> import vesselvtk as vv
    >>> tree = vv.VesselTree([[0, 0, 0], [0, 0, 10]], [1, 1], [-1, 0])
    >>> closeness_weights(tree, (0, 0, 0), scale=10.0).tolist()
    [1.0, 0.5]
    """
    p = np.asarray(reference_point, dtype=np.float64).reshape(-1)
    if p.shape != (3,) or not np.isfinite(p).all():
        raise ValueError(f"reference_point must be 3 finite numbers, got {reference_point!r}")
    if scale is None:
        lo, hi = tree.points.min(axis=0), tree.points.max(axis=0)
        scale = 0.05 * float(np.linalg.norm(hi - lo)) or 1.0
    scale = float(scale)
    if not scale > 0:
        raise ValueError(f"scale must be > 0, got {scale}")
    d = np.linalg.norm(tree.points - p, axis=1)
    return 1.0 / (1.0 + (d / scale) ** 2)


def _per_node_values(tree, binary, weights, reference_point, distance_scale, accumulate):
    """Per-node values on the *binarized* tree, and whether to sum them over subtrees."""
    n, nb = tree.n_nodes, binary.n_nodes
    original = np.arange(nb) < n          # binarized() keeps ids and appends its nodes

    def extend(values, what):
        values = np.asarray(values, dtype=np.float64)
        if values.shape != (n,):
            raise ValueError(f"{what} must give one weight per node, shape ({n},), got {values.shape}")
        if not np.isfinite(values).all():
            bad = np.flatnonzero(~np.isfinite(values))[:10].tolist()
            raise ValueError(f"{what}: non-finite weights at nodes {bad}")
        out = np.zeros(nb)
        out[:n] = values
        return out

    if weights is None or (isinstance(weights, str) and weights == "reduced"):
        values = np.zeros(nb)
        values[tree.reduced.nodes] = 1.0
        return values, True
    if isinstance(weights, str):
        if weights == "nodes":
            return original.astype(np.float64), True
        if weights == "distance":
            if reference_point is None:
                raise ValueError("weights='distance' needs reference_point=(x, y, z)")
            values = np.zeros(nb)
            red = tree.reduced.nodes
            values[red] = closeness_weights(tree, reference_point, scale=distance_scale)[red]
            return values, True
        raise ValueError(
            f"weights must be None, 'reduced', 'nodes', 'distance', an array or a callable; got {weights!r}")
    if callable(weights):
        return extend(weights(tree), "weights(tree)"), accumulate
    return extend(weights, "weights"), accumulate


def layout_tree(tree: VesselTree, weights=None, ph: float | None = None, *,
                p_h: float | None = None, reference_point=None,
                distance_scale: float | None = None, accumulate: bool = True) -> TreeLayout:
    """2D layout of a vessel tree: Algorithm 1 of Lichtenberg et al. (VCBM 2019, §3.1).

    Parameters
    ----------
    tree : VesselTree
        Any valid tree. The algorithm runs on the reduced tree T_r of
        ``tree.binarized()`` (the paper assumes a binary tree whose root has one child).
    weights : None, str, (N,) array_like or callable, optional
        The subtree weight w that decides how much h-range a child gets.

        * ``None`` or ``'reduced'`` (default): the number of nodes of the reduced tree
          T_r in the child's subtree (itself included), the paper's "number of nodes in
          each subtree" counted on the tree the algorithm runs on. It does not change
          when a vessel is resampled more finely.
        * ``'nodes'``: the number of nodes of the full tree hanging off the branch node
          through that child (the regular nodes of its reduced edge included).
        * ``'distance'``: closeness to ``reference_point`` (the paper's Fig. 12): each
          reduced node counts ``1 / (1 + (d / distance_scale)**2)`` instead of 1 (see
          :func:`closeness_weights`), so subtrees near the point get more room.
        * an array of one value per node of ``tree``, or a callable ``f(tree)`` that
          returns one: with ``accumulate=True`` (default) the values are summed over
          the full-tree nodes hanging off through each child (ones give ``'nodes'``);
          with ``accumulate=False`` the value at each reduced node is its subtree weight
          w directly.

        Nodes added by binarization count 0. Every weight Algorithm 1 compares must be
        positive; a ValueError names the node otherwise.
    ph : float, optional
        The overlap parameter p_h; default ``4 / N_r`` with N_r the number of nodes of
        the reduced tree the algorithm runs on. 0 turns overlap off (w_r = 1).
    p_h : float, optional
        The same parameter under the paper's name; give ``ph`` or ``p_h``, not both
        with different values.
    reference_point : (3,) array_like, optional
        The point for ``weights='distance'``.
    distance_scale : float, optional
        Half-closeness distance for ``weights='distance'`` (default 5 % of the bounding
        box diagonal).
    accumulate : bool, default: True
        For array and callable weights: sum the values over subtrees, or take them as the
        subtree weights.

    Returns
    -------
    TreeLayout
        ``nodes`` (the reduced nodes of ``tree``, ids of ``tree``), ``h``, ``s`` in
        [0, 1], ``parent``, ``chains``, ``w``, ``h_range``.

    Notes
    -----
    Algorithm 1 as printed in the paper. The root and its (only) reduced child n1 get
    (h, s) = (0.5, 1); then ``ChildLayout(n1, 0, 1)`` runs on every branch node n_i with
    h-range [r1, r2] and children c1, c2 of weights w1, w2 (c1 is the one that comes
    first in ``tree.binarized().order``: breadth first, children by ascending id):

    * lines 5-6: ``s(c1) = s(n_i) - sqrt(min(w1/w2, 1))``,
      ``s(c2) = s(n_i) - sqrt(min(w2/w1, 1))``: the heavier child steps down by 1,
      the lighter one by less.
    * line 7: ``rt = (w2 r1 + w1 r2) / (w1 + w2)`` splits the range: [r1, rt] for c1,
      [rt, r2] for c2, lengths in proportion to w1 : w2.
    * line 8: ``wr = min(w1/w2, w2/w1) ** (ph * max(w1/w2, w2/w1))`` (the extracted text
      garbles the superscript, pitfall P11; this reading stays in (0, 1], is 1 for
      equal weights and falls towards 0 as the imbalance grows relative to N_r). At a
      split made by ``binarized()``, where one side stands for k original siblings,
      the ratio compares mean weights per original sibling (w1 / k1) / (w2 / k2), so
      that k equally heavy siblings do not overlap; in a binary tree k = 1 and this is
      the paper's formula.
    * lines 9-10: ``m1 = (wr - 1) (r1/2 + rt/2 - h(n_i))``,
      ``m2 = (wr - 1) (rt/2 + r2/2 - h(n_i))``.
    * lines 11-14: ``h(c1) = mean(r1 + m1, rt + m1)``, ``h(c2) = mean(rt + m2, r2 + m2)``,
      then ``ChildLayout(c1, r1 + m1, rt + m1)``, ``ChildLayout(c2, rt + m2, r2 + m2)``.

    Since h(n_i) is the centre of [r1, r2], the offsets move each child's centre from
    the centre of its unshifted range a fraction (1 - wr) of the way to h(n_i):
    ``h(c) - h(n_i) = wr (centre - h(n_i))``. For equal weights (wr = 1) nothing moves
    and sibling subtrees are disjoint; for very unequal weights (wr -> 0) both children's
    ranges are centred on h(n_i) and overlap, the light child hanging straight below its
    parent. The ranges keep their lengths (the heavier child keeps the larger range) and
    stay inside [r1, r2], so every h stays in [0, 1].

    Final scaling ("the (h, s) parameter is scaled to the range [0, 1]"): s is mapped
    affinely so that the root has s = 1 and the deepest node s = 0 (s = 1 everywhere for
    a single path). h already lies in [0, 1] (the nested ranges never leave [0, 1]), so
    it is left as computed: stretching [min h, max h] to [0, 1] would distort the
    proportional ranges and put the outermost leaves on the same angle in the radial
    layout.

    Multifurcations: ``tree.binarized()`` replaces a node with k > 2 children by a chain
    of copies joined by zero-length edges. Those copies are laid out like any branch
    node, but the returned layout leaves them out: their children hang from the
    original node (whose (h, s) is unchanged), so ``nodes`` are exactly the reduced
    nodes of ``tree`` and the drawing holds only real edges. A root with several
    children is the layout root itself, at (0.5, 1).

    The traversal is iterative (explicit stack), so deep trees are fine.

    Examples
    --------
    A branch node with two leaves of equal weight: the leaves split [0, 1] in halves.

    >>> import vesselvtk as vv
    >>> tree = vv.VesselTree([[0, 0, 0], [0, 0, 1], [1, 0, 2], [-1, 0, 2]],
    ...                      [1, 1, 1, 1], [-1, 0, 1, 1])
    >>> lay = vv.layout_tree(tree)
    >>> lay.nodes.tolist(), lay.h.tolist(), lay.s.tolist()
    ([0, 1, 2, 3], [0.5, 0.5, 0.25, 0.75], [1.0, 1.0, 0.0, 0.0])
    """
    if not isinstance(tree, VesselTree):
        raise TypeError(f"tree must be a VesselTree, got {type(tree).__name__}")
    binary = tree.binarized()
    red = binary.reduced
    m = red.n_nodes
    n_given = tree.n_nodes

    if p_h is not None:
        if ph is not None and float(ph) != float(p_h):
            raise ValueError(f"give ph or p_h (the same parameter), not both: ph={ph}, p_h={p_h}")
        ph = p_h
    if ph is None:
        ph = 4.0 / m
    ph = float(ph)
    if not np.isfinite(ph) or ph < 0:
        raise ValueError(f"ph (p_h) must be a finite number >= 0, got {ph}")

    values, acc = _per_node_values(tree, binary, weights, reference_point, distance_scale, accumulate)
    if acc:
        total = binary.subtree_sum(values)
        # a child's weight: everything hanging off its parent branch node through it,
        # i.e. the subtree of the first node of its reduced edge
        w = np.array([total[red.chains[i][0]] if i else total[red.nodes[0]] for i in range(m)])
    else:
        w = values[red.nodes].copy()
        # nodes added by binarization: the sum of their reduced children's weights
        for i in range(m - 1, 0, -1):
            if red.nodes[i] >= n_given:
                w[i] = sum(w[c] for c in red.children[i])

    count = np.ones(m)
    for i in range(m - 1, 0, -1):
        if red.nodes[i] >= n_given:
            count[i] = sum(count[c] for c in red.children[i])

    h = np.full(m, 0.5)
    s = np.ones(m)
    rng = np.zeros((m, 2))
    rng[:, 1] = 1.0
    children = red.children

    stack = []
    if m > 1:
        stack.append(int(children[0][0]))      # n1, the root's only reduced child
    while stack:
        n = stack.pop()
        kids = children[n]
        if kids.size == 0:
            continue
        if kids.size != 2:  # pragma: no cover - binarized() guarantees binary branches
            raise AssertionError(f"reduced node {red.nodes[n]} has {kids.size} children")
        c1, c2 = int(kids[0]), int(kids[1])
        w1, w2 = w[c1], w[c2]
        for c, wc in ((c1, w1), (c2, w2)):
            if not (wc > 0 and np.isfinite(wc)):
                node = int(red.nodes[c])
                raise ValueError(f"the subtree weight of node {node} is {wc}; weights must be > 0")
        r1, r2 = rng[n]
        s[c1] = s[n] - np.sqrt(min(w1 / w2, 1.0))
        s[c2] = s[n] - np.sqrt(min(w2 / w1, 1.0))
        rt = (w2 * r1 + w1 * r2) / (w1 + w2)
        # overlap factor; a node added by binarized() stands for k original subtrees,
        # compared by their mean weight (k = 1 everywhere in a binary tree)
        ratio = (w1 / count[c1]) / (w2 / count[c2])
        wr = min(ratio, 1.0 / ratio) ** (ph * max(ratio, 1.0 / ratio))
        # lines 9-10: offsets that pull each child's range toward h(n_i)
        m1 = (wr - 1.0) * (0.5 * r1 + 0.5 * rt - h[n])
        m2 = (wr - 1.0) * (0.5 * rt + 0.5 * r2 - h[n])
        # lines 13-14: the shifted ranges handed on; lines 11-12: h is their centre
        rng[c1] = (r1 + m1, rt + m1)
        rng[c2] = (rt + m2, r2 + m2)
        h[c1] = 0.5 * ((r1 + m1) + (rt + m1))
        h[c2] = 0.5 * ((rt + m2) + (r2 + m2))
        stack.append(c2)
        stack.append(c1)

    lo, hi = s.min(), s.max()
    s = (s - lo) / (hi - lo) if hi > lo else np.ones(m)
    h = np.clip(h, 0.0, 1.0)

    # back to the caller's tree: drop the nodes binarized() added
    # (binarized() keeps the ids of the given tree and appends the nodes it adds; an
    # added root is dropped and the original root, its only child, becomes the root)
    keep = red.nodes < n_given
    idx = np.flatnonzero(keep)
    new_index = np.full(m, -1, dtype=np.int64)
    new_index[idx] = np.arange(idx.size)
    parent = np.full(idx.size, -1, dtype=np.int64)
    for j, i in enumerate(idx.tolist()):
        p = int(red.parent[i])
        while p >= 0 and not keep[p]:
            p = int(red.parent[p])
        parent[j] = new_index[p] if p >= 0 else -1
    chains = []
    given_parent = np.append(tree.parents, -1)      # index n_given: "added by binarized()"
    for i in idx.tolist():
        chain = red.chains[i]
        # keep the edges of the given tree; drop the zero-length edges binarized() added
        chain = chain[given_parent[np.minimum(chain, n_given)] >= 0]
        chains.append(np.asarray(chain, dtype=np.int64))
    return TreeLayout(tree=tree, nodes=red.nodes[idx].astype(np.int64), h=h[idx], s=s[idx],
                      parent=parent, chains=chains, w=w[idx], h_range=rng[idx], ph=ph)
