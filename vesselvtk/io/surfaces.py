"""Surface files beside a tree: tumours, an organ, an access path (any format pyvista
reads), checked for what they must hold, and a tumour file split into its tumours.

Examples
--------
>>> from vesselvtk.io.surfaces import read_surface, split_surfaces
>>> from vesselvtk.samples import sample_path
>>> [m.n_cells for m in split_surfaces(read_surface(sample_path("tumours.vtp")))]
[1280, 1280, 1280]
"""

from __future__ import annotations

import os
import warnings

import numpy as np

__all__ = ["read_surface", "split_surfaces", "polygon_count", "outward"]


def polygon_count(mesh) -> int:
    """The polygons and triangle strips of a mesh (of its outer surface for a volume mesh).

    Examples
    --------
    >>> import pyvista as pv
    >>> from vesselvtk.io.surfaces import polygon_count
    >>> polygon_count(pv.Line()), polygon_count(pv.Plane(i_resolution=2, j_resolution=1))
    (0, 2)
    """
    import pyvista as pv

    mesh = pv.wrap(mesh)
    if not isinstance(mesh, pv.PolyData):
        mesh = mesh.extract_surface(algorithm="dataset_surface")
    return int(mesh.GetNumberOfPolys() + mesh.GetNumberOfStrips())


def read_surface(path, what: str = "surface"):
    """Read a mesh file: a ``ValueError`` naming the file where it cannot be read, has no
    points, or (``what`` other than ``"path"``) has no polygons.

    Parameters
    ----------
    path : str or os.PathLike
    what : str, default "surface"
        What the file is for, in the messages: ``"surface"``, ``"organ"`` (closed
        surfaces) or ``"path"`` (a polyline).

    Examples
    --------
    >>> from vesselvtk.io.surfaces import read_surface
    >>> from vesselvtk.samples import sample_path
    >>> read_surface(sample_path("access_path.vtp"), "path").n_points
    41
    >>> read_surface(sample_path("access_path.vtp"))      # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: .../access_path.vtp: the surface has no polygons (40 lines, 41 points): ...
    """
    import pyvista as pv

    name = os.fspath(path)
    if not os.path.isfile(name):
        raise FileNotFoundError(f"{name}: no such {what} file")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            mesh = pv.read(name)
        except Exception as err:  # noqa: BLE001 - VTK readers raise many kinds
            why = (str(err).strip().splitlines() or [type(err).__name__])[0]
            raise ValueError(f"{name}: cannot read the {what} ({why})") from None
    if mesh is None or mesh.n_points == 0:
        why = str(caught[0].message).splitlines()[0] if caught else "no points"
        raise ValueError(f"{name}: cannot read the {what} ({why})")
    if what != "path" and polygon_count(mesh) == 0:
        hint = "; an access path is a polyline" if mesh.n_lines else ""
        raise ValueError(f"{name}: the {what} has no polygons ({mesh.n_lines} lines, "
                         f"{mesh.n_points} points): a closed triangle surface is needed{hint}")
    return mesh


def split_surfaces(mesh) -> list:
    """A surface holding several tumours (cell data ``tumour``, as the shipped
    ``tumours.vtp``) as one mesh per tumour, in the order of their ids; other meshes as
    they are (a list of one).

    Examples
    --------
    >>> import pyvista as pv
    >>> from vesselvtk.io.surfaces import split_surfaces
    >>> len(split_surfaces(pv.Sphere()))
    1
    """
    if "tumour" not in mesh.cell_data:
        return [mesh]
    lab = np.asarray(mesh.cell_data["tumour"])
    return [mesh.extract_cells(np.flatnonzero(lab == k)).extract_surface(
        algorithm="dataset_surface") for k in np.unique(lab)]


def outward(mesh):
    """A closed surface with every connected piece wound outward (its normals pointing out,
    as signed distances read them: negative inside), whatever winding the file had; an open
    surface as it is (its inside is not defined).

    Examples
    --------
    >>> import numpy as np, pyvista as pv
    >>> from vesselvtk.io.surfaces import outward
    >>> s = pv.Sphere()
    >>> inward = pv.PolyData(s.points, faces=np.column_stack(
    ...     [np.full(s.n_cells, 3), s.regular_faces[:, ::-1]]).ravel())
    >>> n = outward(inward).point_normals
    >>> bool(np.all(np.sum(n * outward(inward).points, axis=1) > 0))
    True
    """
    import pyvista as pv
    from vtkmodules.vtkFiltersCore import vtkPolyDataNormals

    mesh = pv.wrap(mesh)
    if not isinstance(mesh, pv.PolyData):
        mesh = mesh.extract_surface(algorithm="dataset_surface")
    if mesh.n_open_edges:
        return mesh
    f = vtkPolyDataNormals()   # reorders each region's polygons so their normals point out
    f.SetInputData(mesh)
    f.AutoOrientNormalsOn()
    f.ConsistencyOn()
    f.SplittingOff()
    f.Update()
    return pv.wrap(f.GetOutput())
