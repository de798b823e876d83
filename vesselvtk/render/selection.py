"""Per-edge selections for patterns: which vessels a pattern is drawn on (Lichtenberg et al.,
VCBM 2019, section 5). A selection is a per-edge condition, e.g. ``radius<1.0``, ``strahler>2``,
``distance<15`` (distance of the edge to the point given by ``--point X Y Z``),
``surface<15`` (distance of the vessel wall to the nearest ``--surface FILE``, a tumour mesh:
the paper's "closer than 15 mm to the tumour" regions) or ``path<5`` (distance of the vessel
wall to the access path ``--path FILE`` of radius ``--path-radius``; see
:mod:`vesselvtk.analysis`).

Examples
--------
>>> from vesselvtk.render.selection import parse_where
>>> parse_where("radius<1.0")
('radius', '<', 1.0)
"""

from __future__ import annotations

import re

import numpy as np

from ..analysis import path_distance, surface_distance

__all__ = ["parse_where", "edge_values", "edge_selection", "ARRAYS"]

ARRAYS = ("radius", "strahler", "distance", "surface", "path")
_WHERE = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(<=|>=|<|>)\s*([-+0-9.eE]+)\s*$")


def parse_where(text):
    """``"ARRAY<VALUE"`` (or ``>``, ``<=``, ``>=``) -> ``(array, op, value)``; ValueError if
    malformed."""
    m = _WHERE.match(str(text))
    if not m:
        raise ValueError(f"--pattern-where must look like ARRAY<VALUE or ARRAY>VALUE, "
                         f"got {text!r}")
    try:
        value = float(m.group(3))
    except ValueError as err:
        raise ValueError(f"--pattern-where: {m.group(3)!r} is not a number") from err
    return m.group(1), m.group(2), value


def edge_values(tree, name, point=None, *, surfaces=(), path=None, path_radius=0.0):
    """Per-edge scalar (row ``e`` = edge ``parents[e] -> e``): ``radius`` (child node),
    ``strahler``, ``distance`` (shortest distance from ``point`` to the edge's segment),
    ``surface`` (vessel wall to the nearest of ``surfaces``, meshes or file names) or
    ``path`` (vessel wall to the polyline ``path`` of radius ``path_radius``)."""
    if name == "radius":
        return np.asarray(tree.radii, float)
    if name == "strahler":
        return np.asarray(tree.strahler, float)
    if name == "distance":
        if point is None:
            raise ValueError("--pattern-where distance<...> needs --point X Y Z")
        p = np.asarray(tree.points, float)
        par = np.asarray(tree.parents)
        a = p[np.where(par >= 0, par, np.arange(len(par)))]
        d = p - a
        x = np.asarray(point, float) - a
        L2 = np.einsum("ij,ij->i", d, d)
        t = np.clip(np.einsum("ij,ij->i", x, d) / np.where(L2 > 0, L2, 1), 0, 1)
        return np.linalg.norm(x - t[:, None] * d, axis=1)
    if name == "surface":
        if not surfaces:
            raise ValueError("--pattern-where surface<...> needs --surface FILE")
        return np.min([surface_distance(tree, f) for f in surfaces], axis=0)
    if name == "path":
        if path is None:
            raise ValueError("--pattern-where path<...> needs --path FILE")
        return path_distance(tree, path, path_radius)
    raise ValueError(f"unknown per-edge array {name!r}; use one of {ARRAYS}")


def edge_selection(tree, where, point=None, **context):
    """(N,) bool per edge id from a ``"ARRAY<VALUE"`` condition (``None``: all edges);
    ``context``: the ``surfaces``, ``path`` and ``path_radius`` of :func:`edge_values`."""
    n = len(tree.parents)
    if where is None:
        return np.ones(n, bool)
    name, op, value = parse_where(where)
    v = edge_values(tree, name, point, **context)
    return {"<": v < value, ">": v > value, "<=": v <= value, ">=": v >= value}[op]
