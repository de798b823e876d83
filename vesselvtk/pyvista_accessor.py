"""``mesh.vessel``: vesselvtk as a pyvista accessor on line meshes (centerlines).

pyvista (0.48 and later) imports this module on the first ``mesh.vessel`` access through
the ``pyvista.accessors`` entry point; ``import vesselvtk.pyvista_accessor`` registers it
by hand.

Examples
--------
>>> import pyvista as pv
>>> import vesselvtk.pyvista_accessor  # noqa: F401 (pyvista does this itself)
>>> line = pv.lines_from_points([[0, 0, 0], [10, 0, 0], [20, 5, 0]])
>>> line.point_data["Radius"] = [2.0, 1.5, 1.0]
>>> line.vessel.tree().n_edges
2
>>> graph = line.vessel.layout()
>>> sorted(set(graph.cell_data["segment"].tolist()))
[1, 2]
>>> line.vessel.risk(surfaces=[pv.Sphere(radius=1.0, center=(20, 10, 0))], margin=5.0
...                  ).cell_data["at_risk"].tolist()
[0, 1]
"""

from __future__ import annotations

import pyvista as pv

__all__ = ["VesselAccessor"]


class VesselAccessor:
    """Vessel-tree tools on a ``pyvista.PolyData`` of lines with a radius array.

    Every method returns a new object; the mesh is never modified.
    """

    def __init__(self, mesh):
        self._mesh = mesh

    def tree(self, *, radius=None, root=None, tolerance=0.05):
        """The mesh as a :class:`vesselvtk.VesselTree` (see ``VesselTree.from_polydata``)."""
        from .tree import VesselTree

        return VesselTree.from_polydata(self._mesh, radius=radius, root=root, tolerance=tolerance)

    def layout(self, *, mode="linear", radius=None, **kwargs):
        """The 2D graph of the paper's layout (``layout_tree(...).to_polydata(mode)``)."""
        from .layout import layout_tree

        return layout_tree(self.tree(radius=radius), **kwargs).to_polydata(mode=mode)

    def sdf(self, resolution=128, *, radius=None, **kwargs):
        """The signed distance volume (``SkeletonSDF(...).volume``), a ``pyvista.ImageData``."""
        from .sdf import SkeletonSDF

        return SkeletonSDF(self.tree(radius=radius), resolution, **kwargs).volume

    def risk(self, *, surfaces=(), path=None, radius=None, **kwargs):
        """The tree's lines with per-edge ``surface`` / ``path`` wall distances and
        ``at_risk`` as cell data (:func:`vesselvtk.analysis.risk_polydata`)."""
        from .analysis import risk_polydata

        return risk_polydata(self.tree(radius=radius), surfaces=surfaces, path=path, **kwargs)


if hasattr(pv, "register_dataset_accessor"):  # pyvista >= 0.48; imported once per process
    pv.register_dataset_accessor("vessel", pv.PolyData)(VesselAccessor)
