"""``vesselvtk render --pattern grid|stipple|hatch [--pattern-where ARRAY<VALUE]``.

Renders through :class:`vesselvtk.render.frame.FramePipeline` (S3-S5 of Lichtenberg et al.,
VCBM 2019, and the Son et al. 2011 structure-grid patterns of its section 5). The pattern is
drawn where a per-edge condition holds, e.g. ``radius<1.0``, ``strahler>2``,
``distance<15`` (distance of the edge to the point given by ``--point X Y Z``),
``surface<15`` (distance of the vessel wall to the nearest ``--surface FILE``, a tumour mesh:
the paper's "closer than 15 mm to the tumour" regions) or ``path<5`` (distance of the vessel
wall to the access path ``--path FILE`` of radius ``--path-radius``; see
:mod:`vesselvtk.analysis`).

Examples
--------
>>> from vesselvtk.render.cli_pattern import parse_where
>>> parse_where("radius<1.0")
('radius', '<', 1.0)
"""

from __future__ import annotations

import re

import numpy as np

__all__ = ["parse_where", "edge_values", "edge_selection", "render_pattern_png", "screen_period",
           "ARRAYS"]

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
        from ..analysis import surface_distance
        return np.min([surface_distance(tree, f) for f in surfaces], axis=0)
    if name == "path":
        if path is None:
            raise ValueError("--pattern-where path<...> needs --path FILE")
        from ..analysis import path_distance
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


def screen_period(camera, tree, *, min_pixels=8.0):
    """A grid period (world units) for one picture: the pipeline's default (four periods
    around a vessel of median radius) but at least ``min_pixels`` pixels on screen at the
    focal point, so that the pattern does not fade out on a whole-tree view.

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.render.view3d import default_camera
    >>> from vesselvtk.render.cli_pattern import screen_period
    >>> tree = vv.VesselTree([[-50, 0, 0], [50, 0, 0]], [0.5, 0.5], [-1, 0])
    >>> cam = default_camera(tree.surface_bounds, (100, 100))
    >>> round(screen_period(cam, tree), 2) > round(2 * 3.1416 * 0.5 / 4, 2)
    True
    """
    from vesselvtk.camera import Camera

    cam = camera if isinstance(camera, Camera) else Camera.from_vtk(camera)
    footprint = cam.focal_footprint()
    r = np.asarray(tree.radii, float)
    r = r[r > 0]
    base = 2 * np.pi * float(np.median(r)) / 4.0 if r.size else 0.0
    return max(base, min_pixels * footprint)


def render_pattern_png(sdf, out, *, pattern="stipple", where=None, point=None, size=512,
                       azimuth=0.0, elevation=0.0, zoom=1.0, colors=None, silhouette=1.5,
                       period=None):
    """Render one frame with a pattern through :class:`~vesselvtk.render.frame.FramePipeline`
    and write it as a PNG; returns the (H, W, 4) uint8 image. ``where``: a condition for
    :func:`edge_selection`, or already a bool per edge. The camera is the one
    ``vesselvtk render`` uses without a pattern; ``period`` (world units) defaults to
    :func:`screen_period`."""
    import pyvista as pv

    from .frame import FramePipeline
    from .view3d import default_camera

    sel = edge_selection(sdf.tree, where, point) if where is None or isinstance(where, str) \
        else np.asarray(where, bool)
    camera = default_camera(sdf.tree.surface_bounds, (size, size), azimuth=azimuth,
                            elevation=elevation, zoom=zoom)
    if period is None:
        period = screen_period(camera, sdf.tree)
    fp = FramePipeline(sdf, size=(size, size), pattern=pattern, pattern_where=sel,
                       colors=colors, silhouette=silhouette, period=period)
    fp.render(camera, readback=False)
    rgba = fp.rgba()
    img = pv.ImageData(dimensions=(size, size, 1))
    img.point_data["rgba"] = rgba[::-1].reshape(-1, 4)
    from vtkmodules.vtkIOImage import vtkPNGWriter
    wr = vtkPNGWriter()
    wr.SetFileName(str(out))
    wr.SetInputData(img)
    wr.Write()
    return rgba
