"""SWC files: one node a line, ``id type x y z radius parent``.

Reading
-------
* ``#`` starts a comment (whole line or the rest of a line); blank lines are skipped.
* Ids may come in any order and need not be contiguous. Node ``i`` of the tree is the
  ``i``-th data line of the file (file order); :attr:`VesselTree.original_ids` keeps
  that index, and the SWC ids are kept as point data ``"swc_id"`` only when they are
  not simply ``1..N`` in file order.
* A negative parent (usually ``-1``) marks a root. Several roots are a forest: pass
  ``forest='largest'`` to keep the largest tree.
* The ``type`` column is kept as point data ``"type"`` (int64). Columns after the
  seventh are ignored.
* A malformed line (fewer than 7 columns, a value that is not a number, an id or type
  that is not an integer), a duplicated id, a parent id that no line defines, or a
  cycle raise :class:`~vesselvtk.TreeError` with the file, the 1-based line number and
  the SWC id.

Writing
-------
Node ``i`` is written with id ``i + 1`` and parent ``parents[i] + 1`` (``-1`` for the
root), in index order, so that reading the file back gives *identical* arrays. Some
tools expect every parent to be listed before its children; that holds whenever the
tree's ids are already parents-first (as for trees read from such files, and the
samples), and ``write(..., order='bfs')`` renumbers the nodes breadth first to enforce
it (then the read-back tree is the same tree with renumbered nodes). Coordinates and
radii are written in Python's shortest exact ``repr``, so the output is
deterministic and round trips are exact.
"""

from __future__ import annotations

import os

import numpy as np

from ..errors import TreeError

__all__ = ["read", "write", "parse"]


def _is_int(text):
    try:
        value = float(text)
    except ValueError:
        return None
    if not np.isfinite(value) or value != int(value):
        return None
    return int(value)


def parse(lines, *, source=None):
    """Parse SWC text lines into columns.

    Parameters
    ----------
    lines : iterable of str
        The lines of the file.
    source : str, optional
        File name for error messages.

    Returns
    -------
    dict
        ``ids``, ``types``, ``parents`` (int64 SWC ids, not indices), ``points``
        (N, 3), ``radii`` (N,) and ``lines`` (1-based line number of each node).

    Examples
    --------
    >>> cols = parse(["# comment", "5 3 0 0 0 1.5 -1", "7 3 0 0 1 1.0 5"])
    >>> cols["ids"].tolist(), cols["parents"].tolist(), cols["lines"].tolist()
    ([5, 7], [-1, 5], [2, 3])
    """
    ids, types, parents, values, line_nos = [], [], [], [], []
    for lineno, raw in enumerate(lines, start=1):
        text = raw.split("#", 1)[0].strip()
        if not text:
            continue
        cols = text.split()
        if len(cols) < 7:
            raise TreeError(f"malformed SWC line: {len(cols)} columns, expected 7 "
                            "(id type x y z radius parent)", path=source, line=lineno)
        node = _is_int(cols[0])
        if node is None:
            raise TreeError(f"malformed SWC line: id {cols[0]!r} is not an integer",
                            path=source, line=lineno)
        kind = _is_int(cols[1])
        if kind is None:
            raise TreeError(f"malformed SWC line: type {cols[1]!r} is not an integer",
                            nodes=[node], path=source, line=lineno)
        parent = _is_int(cols[6])
        if parent is None:
            raise TreeError(f"malformed SWC line: parent {cols[6]!r} is not an integer",
                            nodes=[node], path=source, line=lineno)
        try:
            xyzr = [float(c) for c in cols[2:6]]
        except ValueError:
            bad = next(c for c in cols[2:6] if not is_float(c))
            raise TreeError(f"malformed SWC line: {bad!r} is not a number",
                            nodes=[node], path=source, line=lineno) from None
        ids.append(node)
        types.append(kind)
        parents.append(parent)
        values.append(xyzr)
        line_nos.append(lineno)
    values = np.asarray(values, dtype=np.float64).reshape(-1, 4)
    return {
        "ids": np.asarray(ids, dtype=np.int64),
        "types": np.asarray(types, dtype=np.int64),
        "parents": np.asarray(parents, dtype=np.int64),
        "points": values[:, :3].copy(),
        "radii": values[:, 3].copy(),
        "lines": np.asarray(line_nos, dtype=np.int64),
    }


def is_float(text) -> bool:
    """Whether ``float(text)`` succeeds (the readers name the first bad number).

    Examples
    --------
    >>> from vesselvtk.io.swc import is_float
    >>> is_float("1e-3"), is_float("x")
    (True, False)
    """
    try:
        float(text)
    except ValueError:
        return False
    return True


def read(path, *, forest="error", min_radius=None):
    """Read an SWC file.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    forest : {'error', 'largest'}, default: 'error'
        Several roots: raise, or keep the largest tree (with a warning).
    min_radius : float, optional
        Value radii of 0 are raised to (see :class:`~vesselvtk.VesselTree`).

    Returns
    -------
    VesselTree
        Point data ``type`` (int64), plus ``swc_id`` where the ids are not ``1..N``
        in file order.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "t.swc")
    >>> _ = open(path, "w").write("# two nodes\\n10 1 0 0 0 2 -1\\n20 3 0 0 5 1 10\\n")
    >>> tree = read(path)
    >>> tree.parents.tolist(), tree.point_data["type"].tolist(), tree.point_data["swc_id"].tolist()
    ([-1, 0], [1, 3], [10, 20])
    """
    from ..tree import VesselTree

    source = os.fspath(path)
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            cols = parse(fh, source=source)
    except UnicodeError as err:  # pragma: no cover - errors='replace'
        raise TreeError(f"cannot decode: {err}", path=source) from None
    ids, lines = cols["ids"], cols["lines"]
    n = len(ids)
    if n == 0:
        raise TreeError("no SWC nodes in the file", path=source)
    order = np.argsort(ids, kind="stable")
    sorted_ids = ids[order]
    dup = np.flatnonzero(sorted_ids[1:] == sorted_ids[:-1])
    if dup.size:
        second = order[dup[0] + 1]
        first = order[dup[0]]
        raise TreeError(f"duplicated SWC id {int(ids[second])} (first defined on line "
                        f"{int(lines[first])})", nodes=[ids[second]], path=source,
                        line=lines[second])
    parent_ids = cols["parents"]
    has_parent = parent_ids >= 0
    pos = np.searchsorted(sorted_ids, parent_ids)
    pos = np.minimum(pos, n - 1)
    found = sorted_ids[pos] == parent_ids
    missing = np.flatnonzero(has_parent & ~found)
    if missing.size:
        i = missing[0]
        raise TreeError(f"parent id {int(parent_ids[i])} of SWC id {int(ids[i])} is not defined "
                        f"({missing.size} missing parent{'s' if missing.size > 1 else ''} in all)",
                        nodes=[ids[i]], path=source, line=lines[i])
    self_parent = np.flatnonzero(has_parent & (parent_ids == ids))
    if self_parent.size:
        i = self_parent[0]
        raise TreeError(f"SWC id {int(ids[i])} is its own parent (a cycle)",
                        nodes=[ids[i]], path=source, line=lines[i])
    parents = np.where(has_parent, order[pos], -1).astype(np.int64)
    point_data = {"type": cols["types"]}
    if not np.array_equal(ids, np.arange(1, n + 1)):
        point_data["swc_id"] = ids
    try:
        return VesselTree(cols["points"], cols["radii"], parents, point_data=point_data,
                          forest=forest, min_radius=min_radius, source=source)
    except TreeError as err:
        if not err.nodes:
            raise err.with_location(source) from None
        swc_ids = [int(ids[i]) for i in err.nodes]
        raise TreeError(f"{err.reason} (SWC ids)", nodes=swc_ids, path=source,
                        line=int(lines[err.nodes[0]])) from None


def _fmt(value):
    return repr(float(value))


def write(tree, path, *, order="index", header=None):
    """Write a tree as SWC.

    Parameters
    ----------
    tree : VesselTree
        The tree. Point data ``type`` (if present) fills the type column, else 0
        (undefined). Other point data is not written (nor ``swc_id``: the file's
        ids are always ``1..N``).
    path : str or os.PathLike
        The output file (overwritten).
    order : {'index', 'bfs'}, default: 'index'
        ``'index'``: node ``i`` gets id ``i + 1`` (reading back gives identical
        arrays). ``'bfs'``: ids ``1..N`` in breadth-first order from the root, so every
        parent precedes its children (for tools that need that).
    header : str, optional
        Extra comment text for the header (each line gets a ``#``).

    Examples
    --------
    >>> import os, tempfile, vesselvtk as vv
    >>> tree = vv.VesselTree([[0, 0, 0], [0, 0, 0.1]], [1.0, 0.3], [-1, 0])
    >>> path = os.path.join(tempfile.mkdtemp(), "t.swc")
    >>> write(tree, path)
    >>> print(open(path).read().splitlines()[-1])
    2 0 0.0 0.0 0.1 0.3 1
    """
    n = tree.n_nodes
    if order == "index":
        perm = np.arange(n)
    elif order == "bfs":
        perm = np.asarray(tree.order)
    else:
        raise ValueError(f"order must be 'index' or 'bfs', not {order!r}")
    new_id = np.empty(n, dtype=np.int64)
    new_id[perm] = np.arange(1, n + 1)
    types = tree.point_data.get("type")
    if types is None or np.asarray(types).ndim != 1:
        types = np.zeros(n, dtype=np.int64)
    else:
        types = np.asarray(types)
    pts, rad, par = tree.points, tree.radii, tree.parents
    out = ["# SWC written by vesselvtk", f"# {n} nodes, root id {int(new_id[tree.root])}"]
    if tree.source:
        out.append(f"# source: {os.path.basename(tree.source)}")
    if header:
        out.extend(f"# {line}" for line in str(header).splitlines())
    out.append("# id type x y z radius parent")
    for i in perm:
        p = int(new_id[par[i]]) if par[i] >= 0 else -1
        x, y, z = pts[i]
        out.append(f"{int(new_id[i])} {int(types[i])} {_fmt(x)} {_fmt(y)} {_fmt(z)} "
                   f"{_fmt(rad[i])} {p}")
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write("\n".join(out) + "\n")

