"""VTK polydata files: XML ``.vtp`` and legacy ``.vtk``, line cells with a radius.

Reading goes through :func:`vesselvtk.io.centerlines.tree_from_polydata`: the radius
array is found among ``Radius``, ``radius``, ``MaximumInscribedSphereRadius`` (point
data, else cell data) or named with ``radius=``, and overlapping VMTK centerlines are
merged into one tree. Writing stores ``tree.to_polydata()`` (legacy files in the VTK 4.2 layout, readable by
older tools): one 2-point line per edge,
point data ``Radius`` (the 3D Slicer / VMTK-friendly name) plus the tree's point data,
cell data ``segment`` (edge ids). Reading such a file back gives the same arrays. The
XML files are written binary, uncompressed, so the same tree gives the same bytes.
"""

from __future__ import annotations

import os

from ..errors import TreeError

__all__ = ["read", "write"]


def _load(path):
    import vtk

    source = os.fspath(path)
    legacy = source.lower().endswith(".vtk")
    if legacy:
        reader = vtk.vtkPolyDataReader()
    else:
        reader = vtk.vtkXMLPolyDataReader()
    reader.SetFileName(source)
    # VTK reports problems through its output window, not exceptions: collect them.
    errors = []
    observer = _ErrorObserver(errors)
    reader.AddObserver("ErrorEvent", observer)
    reader.AddObserver("WarningEvent", observer)
    executive = reader.GetExecutive()
    executive.AddObserver("ErrorEvent", observer)
    if legacy:
        kind_ok = True
        try:
            reader.OpenVTKFile()  # header check
            reader.ReadHeader()
            kind_ok = bool(reader.IsFilePolyData())
        finally:
            reader.CloseVTKFile()
        if not kind_ok:
            raise TreeError("legacy VTK file does not hold POLYDATA", path=source)
    else:
        if not reader.CanReadFile(source):
            raise TreeError("not a VTK XML PolyData file", path=source)
    reader.Update()
    if errors:
        raise TreeError(f"VTK could not read the file: {errors[0]}", path=source)
    poly = reader.GetOutput()
    if poly is None:
        raise TreeError("VTK could not read the file", path=source)
    if not legacy and poly.GetNumberOfPoints() == 0:
        with open(source, "rb") as f:   # VTK reads a cut-off XML file as an empty one
            f.seek(max(0, os.path.getsize(source) - 256))
            if b"</VTKFile>" not in f.read():
                raise TreeError("the file is cut short (it does not end with </VTKFile>)",
                                path=source)
    import pyvista as pv

    return pv.wrap(poly)


class _ErrorObserver:
    def __init__(self, sink):
        self.sink = sink

    def __call__(self, caller, event):
        self.sink.append(event)


def read(path, *, radius=None, root=None, tolerance=0.05, forest="error", min_radius=None):
    """Read a ``.vtp`` or legacy ``.vtk`` polydata file of lines.

    Parameters
    ----------
    path : str or os.PathLike
    radius : str, optional
        Name of the radius array; default: found automatically.
    root : int, optional
        Point id of the root.
    tolerance : float, default: 0.05
        Merge tolerance, a fraction of the radius.
    forest, min_radius
        As for :class:`~vesselvtk.VesselTree`.

    Examples
    --------
    >>> import os, tempfile, vesselvtk as vv
    >>> tree = vv.VesselTree([[0, 0, 0], [0, 0, 1], [1, 0, 2]], [1.0, 0.8, 0.5], [-1, 0, 1])
    >>> path = os.path.join(tempfile.mkdtemp(), "t.vtp")
    >>> write(tree, path)
    >>> read(path).parents.tolist()
    [-1, 0, 1]
    """
    source = os.fspath(path)
    import vtk

    # silence VTK's own output window while reading; problems become TreeErrors
    previous = vtk.vtkObject.GetGlobalWarningDisplay()
    vtk.vtkObject.GlobalWarningDisplayOff()
    try:
        poly = _load(path)
    except TreeError:
        raise
    except Exception as err:  # noqa: BLE001 - VTK/pyvista errors of any kind
        raise TreeError(f"cannot read the file: {err}", path=source) from None
    finally:
        vtk.vtkObject.SetGlobalWarningDisplay(previous)
    try:
        from .centerlines import tree_from_polydata

        return tree_from_polydata(poly, radius=radius, root=root, tolerance=tolerance,
                                  source=source, forest=forest, min_radius=min_radius)
    except TreeError as err:
        raise err.with_location(source) from None


def write(tree, path):
    """Write ``tree.to_polydata()`` as ``.vtp`` (XML, binary) or ``.vtk`` (legacy).

    Examples
    --------
    >>> import os, tempfile, vesselvtk as vv
    >>> tree = vv.VesselTree([[0, 0, 0], [0, 0, 1]], [1.0, 0.5], [-1, 0])
    >>> path = os.path.join(tempfile.mkdtemp(), "t.vtk")
    >>> write(tree, path)
    >>> read(path).radii.tolist()
    [1.0, 0.5]
    """
    import vtk

    poly = tree.to_polydata()
    source = os.fspath(path)
    if source.lower().endswith(".vtk"):
        writer = vtk.vtkPolyDataWriter()
        writer.SetFileTypeToBinary()
        if hasattr(writer, "SetFileVersion"):  # VTK >= 9.1: the widely readable 4.2 layout
            writer.SetFileVersion(42)
    else:
        writer = vtk.vtkXMLPolyDataWriter()
        writer.SetDataModeToBinary()
        writer.SetCompressorTypeToNone()
    writer.SetFileName(source)
    writer.SetInputData(poly)
    if not writer.Write():
        raise OSError(f"VTK could not write {source}")
