"""Which vessels are at risk: distances from every edge's vessel wall to tumours and paths.

An edge's vessel is its sphere-cone, the union of the spheres centred on the edge's axis
with linearly interpolated radii (the convex hull of the two node spheres). So its distance
to any set X is ``min over s of d_X(a + s (b - a)) - r(s)``, which these functions take over
samples of the axis at most ``step`` apart (it is 1-Lipschitz in the axis point and in r, so
the sampled minimum exceeds the exact one by at most ``step``); negative where the vessel
reaches into X. Rows follow the per-edge convention of the package: row ``e`` is the edge
``parents[e] -> e``, the root's row its node sphere.

* :func:`surface_distance`: to a surface mesh (a tumour, the liver capsule), signed by
  ``vtkImplicitPolyDataDistance`` (negative inside a closed mesh, however it is wound);
* :func:`path_distance`: to an access path (a polyline) thickened by a needle radius;
* :func:`at_risk`: both, as a ``pyvista.Table`` with a boolean ``at_risk`` column, for the
  seed paper's "closer than 15 mm" regions (Lichtenberg et al., VCBM 2019, section 5);
  :func:`risk_polydata`: the same as cell data of the tree's lines.
"""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING

import numpy as np

from .errors import TreeError
from .io.surfaces import outward, polygon_count, read_surface

if TYPE_CHECKING:  # annotations only
    import pyvista as pv

    from .tree import VesselTree


__all__ = ["surface_distance", "path_distance", "at_risk", "risk_polydata", "default_step"]

#: The most axis samples the default step makes (see :func:`default_step`).
MAX_SAMPLES = 1_000_000


def default_step(tree) -> float:
    """The axis sampling step of the distances when none is given, in the tree's units:
    the thinnest vessel's radius (the sampled wall distance then errs by less than it), but
    not under the tree's total length / :data:`MAX_SAMPLES`. It scales with the data: 0.3
    for the shipped liver in mm, 11 for a neuron in nm.

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.analysis import default_step
    >>> default_step(vv.VesselTree([[0, 0, 0], [10, 0, 0]], [2.0, 0.5], [-1, 0]))
    0.5
    """
    return max(float(np.min(tree.radii)), float(np.sum(tree.edge_lengths)) / MAX_SAMPLES)


def _axis_samples(tree, step):
    """Points on every edge's axis at most ``step`` apart (None: :func:`default_step`),
    their radii and edge rows."""
    if step is None:
        step = default_step(tree)
    if not step > 0:
        raise ValueError(f"step must be positive, got {step}")
    p = np.asarray(tree.points, np.float64)
    r = np.asarray(tree.radii, np.float64)
    par = np.asarray(tree.parents)
    src = np.where(par >= 0, par, np.arange(len(par)))
    length = np.linalg.norm(p - p[src], axis=1)
    n = np.maximum(np.ceil(length / step).astype(np.int64), 0) + 1
    edge = np.repeat(np.arange(len(par)), n)
    first = np.cumsum(n) - n
    k = np.arange(edge.size) - first[edge]
    s = np.where(n[edge] > 1, k / np.maximum(n[edge] - 1, 1), 1.0)[:, None]
    pts = p[src][edge] + s * (p - p[src])[edge]
    rad = r[src][edge] + s[:, 0] * (r - r[src])[edge]
    return pts, rad, edge


def _min_per_edge(values, edge, n):
    out = np.full(n, np.inf)
    np.minimum.at(out, edge, values)
    return out


def _as_polydata(obj, what):
    import pyvista as pv

    if isinstance(obj, (str, bytes)) or hasattr(obj, "__fspath__"):
        mesh = read_surface(os.fsdecode(obj), what)   # names the file; a surface has polygons
    else:
        mesh = pv.wrap(obj)
    if not isinstance(mesh, pv.PolyData):
        mesh = mesh.extract_surface(algorithm="dataset_surface")
    if mesh.n_points == 0:
        raise ValueError(f"{what} is empty")
    return mesh


def surface_distance(tree: VesselTree, surface, *, step: float | None = None) -> np.ndarray:
    """Per edge, the distance from its vessel wall to a surface mesh.

    Parameters
    ----------
    tree : VesselTree
    surface : pyvista.PolyData, any pyvista dataset, or a file name pyvista reads
        For example a tumour. Closed meshes give signed distances (negative inside, however
        the file winds its triangles).
    step : float, optional
        Axis sampling step (data units); the result exceeds the exact distance by at most
        ``step``. Default: :func:`default_step` (the thinnest radius).

    Returns
    -------
    (N,) ndarray of float64
        Row ``e``: edge ``parents[e] -> e``; negative where the vessel enters a closed
        surface.

    Examples
    --------
    >>> import pyvista as pv, vesselvtk as vv
    >>> from vesselvtk.analysis import surface_distance
    >>> tree = vv.VesselTree([[0, 0, 0], [10, 0, 0]], [1.0, 1.0], [-1, 0])
    >>> ball = pv.Sphere(radius=2.0, center=(5, 6, 0), theta_resolution=90, phi_resolution=90)
    >>> surface_distance(tree, ball).round(2)    # root sphere, then the edge: 6 - 2 - 1
    array([4.81, 3.  ])
    """
    from vtkmodules.vtkFiltersCore import vtkImplicitPolyDataDistance
    from vtkmodules.util.numpy_support import numpy_to_vtk, vtk_to_numpy

    mesh = _as_polydata(surface, "surface")
    if polygon_count(mesh) == 0:
        name = f" {os.fspath(surface)}" if isinstance(surface, (str, os.PathLike)) else ""
        raise ValueError(f"surface{name} has no polygons ({mesh.n_lines} lines, "
                         f"{mesh.n_points} points): a distance to a surface needs a closed "
                         "triangle mesh (an access path goes to path_distance / path=)")
    pts, rad, edge = _axis_samples(tree, step)
    f = vtkImplicitPolyDataDistance()
    f.SetInput(outward(mesh))   # its sign reads the winding: a file wound inward flips it
    out = numpy_to_vtk(np.zeros(len(pts)), deep=1)
    f.FunctionValue(numpy_to_vtk(np.ascontiguousarray(pts), deep=1), out)
    d = vtk_to_numpy(out).astype(np.float64)
    return _min_per_edge(d - rad, edge, len(tree.parents))


def path_distance(tree: VesselTree, path, radius: float = 0.0, *,
                  step: float | None = None) -> np.ndarray:
    """Per edge, the distance from its vessel wall to an access path of a given radius.

    Parameters
    ----------
    tree : VesselTree
    path : (M, 3) array_like, pyvista.PolyData with lines, or a file name pyvista reads
        The path's points in order (a needle from the skin to the target).
    radius : float, default: 0.0
        The needle's radius (plus any safety margin).
    step : float, optional
        As in :func:`surface_distance`.

    Returns
    -------
    (N,) ndarray of float64
        Negative where the needle would cut the vessel.

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.analysis import path_distance
    >>> tree = vv.VesselTree([[0, 0, 0], [10, 0, 0]], [1.0, 1.0], [-1, 0])
    >>> path_distance(tree, [[5, 5, -20], [5, 5, 20]], radius=0.5).round(3)
    array([5.571, 3.5  ])
    """
    if isinstance(path, (str, bytes)) or hasattr(path, "__fspath__") or hasattr(path, "points"):
        path = _as_polydata(path, "path").points
    q = np.asarray(path, np.float64)
    if q.ndim != 2 or q.shape[1] != 3 or len(q) < 1:
        raise ValueError(f"path must be (M, 3) points, got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError("path has non-finite points")
    if not radius >= 0:
        raise ValueError(f"radius must be >= 0, got {radius}")
    pts, rad, edge = _axis_samples(tree, step)
    a = q[:-1] if len(q) > 1 else q
    b = q[1:] if len(q) > 1 else q
    best = np.full(len(pts), np.inf)
    for a0, b0 in zip(a, b):  # a path has few segments
        d = b0 - a0
        L2 = float(d @ d)
        x = pts - a0
        t = np.clip(x @ d / L2, 0.0, 1.0) if L2 > 0 else np.zeros(len(pts))
        best = np.minimum(best, np.linalg.norm(x - t[:, None] * d, axis=1))
    return _min_per_edge(best - rad - radius, edge, len(tree.parents))


def at_risk(tree: VesselTree, *, surfaces=(), path=None, path_radius: float = 0.0,
            margin: float = 15.0, path_margin: float = 5.0, step: float | None = None) -> dict:
    """A per-edge table of distances to tumours and an access path, and which edges are at
    risk: within ``margin`` of a surface or within ``path_margin`` of the path.

    Parameters
    ----------
    tree : VesselTree
    surfaces : sequence of meshes or file names, default: ()
        Tumours (each one column ``surface_<k>``); ``surface`` is their minimum.
    path : optional
        The access path (see :func:`path_distance`); column ``path``.
    path_radius, margin, path_margin, step : float
        The needle radius; the risk distances to the surfaces and to the path.

    Returns
    -------
    pyvista.Table
        Columns ``edge``, ``parent``, ``radius``, ``surface_<k>``, ``surface``, ``path``
        (inf where not given) and ``at_risk`` (bool).

    Examples
    --------
    >>> import pyvista as pv, vesselvtk as vv
    >>> from vesselvtk.analysis import at_risk
    >>> tree = vv.VesselTree([[0, 0, 0], [10, 0, 0], [10, -30, 0]], [1, 1, 1], [-1, 0, 1])
    >>> t = at_risk(tree, surfaces=[pv.Sphere(radius=2.0, center=(5, 8, 0))], margin=6)
    >>> t["surface"].round(1).tolist(), t["at_risk"].tolist()
    ([6.4, 5.0, 6.4], [False, True, False])
    """
    import pyvista as pv

    if tree.n_edges == 0:
        raise TreeError("the tree has no edges (it needs at least two nodes joined by an edge)")
    for name, v in (("margin", margin), ("path_margin", path_margin),
                    ("path_radius", path_radius)):
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {v}")
    n = len(tree.parents)
    table = pv.Table()
    table["edge"] = np.arange(n)
    table["parent"] = np.asarray(tree.parents)
    table["radius"] = np.asarray(tree.radii, np.float64)
    surf = np.full(n, np.inf)
    for k, s in enumerate(surfaces):
        d = surface_distance(tree, s, step=step)
        table[f"surface_{k}"] = d
        surf = np.minimum(surf, d)
    table["surface"] = surf
    pd = np.full(n, np.inf) if path is None else path_distance(tree, path, path_radius,
                                                               step=step)
    table["path"] = pd
    table["at_risk"] = (surf < margin) | (pd < path_margin)
    return table


def risk_polydata(tree: VesselTree, **kwargs) -> pv.PolyData:
    """The tree as lines (:meth:`VesselTree.to_polydata`) with :func:`at_risk`'s columns
    ``surface``, ``path`` and ``at_risk`` (uint8) as cell data, one value a line.

    Examples
    --------
    >>> import pyvista as pv, vesselvtk as vv
    >>> from vesselvtk.analysis import risk_polydata
    >>> tree = vv.VesselTree([[0, 0, 0], [10, 0, 0], [10, -30, 0]], [1, 1, 1], [-1, 0, 1])
    >>> poly = risk_polydata(tree, surfaces=[pv.Sphere(radius=2.0, center=(5, 8, 0))],
    ...                      margin=6)
    >>> poly.cell_data["at_risk"].tolist()
    [1, 0]
    """
    table = at_risk(tree, **kwargs)
    poly = tree.to_polydata()
    seg = np.asarray(poly.cell_data["segment"])
    for name in ("surface", "path"):
        poly.cell_data[name] = np.asarray(table[name])[seg]
    poly.cell_data["at_risk"] = np.asarray(table["at_risk"])[seg].astype(np.uint8)
    return poly
