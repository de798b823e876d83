"""Reading and writing vessel trees: one module a format, dispatch on the file suffix.

========  =============================================  ============
suffix    format                                         module
========  =============================================  ============
``.swc``  SWC (neuron / vessel morphology text)          :mod:`.swc`
``.vtp``  VTK XML polydata (lines; VMTK centerlines)     :mod:`.vtp`
``.vtk``  legacy VTK polydata (lines)                    :mod:`.vtp`
``.tre``  TubeTK MetaIO tubes (read only)                :mod:`.tre`
``.json`` the vesselvtk JSON schema                      :mod:`.json_`
========  =============================================  ============

Every reader raises :class:`vesselvtk.TreeError` naming the file (and the line, for the
text formats) for any problem in the file, and :class:`FileNotFoundError` for a file
that does not exist.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import importlib
import os
from pathlib import Path

from ..errors import TreeError

if TYPE_CHECKING:  # annotations only
    import pyvista as pv

    from ..tree import VesselTree


__all__ = ["read_tree", "write_tree", "READ_SUFFIXES", "WRITE_SUFFIXES"]

# suffix -> (module, function name suffix)
_MODULES = {
    ".swc": "vesselvtk.io.swc",
    ".vtp": "vesselvtk.io.vtp",
    ".vtk": "vesselvtk.io.vtp",
    ".tre": "vesselvtk.io.tre",
    ".json": "vesselvtk.io.json_",
}
#: Suffixes :func:`read_tree` understands.
READ_SUFFIXES = (".swc", ".vtp", ".vtk", ".tre", ".json")
#: Suffixes :func:`write_tree` understands (``.tre`` is read only).
WRITE_SUFFIXES = (".swc", ".vtp", ".vtk", ".json")


def as_dataset(obj, what: str, expected: str, error: type = TypeError, kind=None):
    """``obj`` as a pyvista data set: itself, or ``pyvista.wrap`` of VTK data (or of a
    points array). Anything else raises ``error`` with "<what>: expected <expected>, got
    <type>"; ``kind`` (a pyvista class, e.g. ``pyvista.PolyData``) narrows what is accepted.

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.io import as_dataset
    >>> as_dataset(np.zeros((2, 3)), "cloud", "points").n_points
    2
    >>> as_dataset(42, "surface", "a mesh")
    Traceback (most recent call last):
    ...
    TypeError: surface: expected a mesh, got int
    """
    import pyvista as pv

    kind = kind or pv.DataSet
    if isinstance(obj, kind):
        return obj
    try:
        wrapped = pv.wrap(obj)
    except Exception:  # noqa: BLE001 - pyvista raises several types for what it cannot wrap
        wrapped = None
    if not isinstance(wrapped, kind):
        raise error(f"{what}: expected {expected}, got {type(obj).__name__}")
    return wrapped


def _suffix(path, allowed, verb):
    suffix = Path(path).suffix.lower()
    if suffix not in allowed:
        what = f"suffix {suffix!r}" if suffix else "no suffix"
        extra = " (.tre is read only)" if suffix == ".tre" else ""
        raise TreeError(f"cannot {verb} a file with {what}{extra}; supported: {', '.join(allowed)}",
                        path=path)
    return suffix


def read_tree(path: str | os.PathLike, **options) -> VesselTree:
    """Read a vessel tree from a file, choosing the format by the suffix.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.swc``, ``.vtp``, ``.vtk`` (legacy), ``.tre`` or ``.json`` file.
    **options
        Passed to the format's reader, e.g. ``forest='largest'`` and ``min_radius``
        (all formats), ``radius``, ``root`` and ``tolerance`` (``.vtp``/``.vtk``, see
        :func:`vesselvtk.io.centerlines.tree_from_polydata`), ``transforms`` (``.tre``:
        ``'itk'``, the positions ITK's own reader gives, or ``'hierarchy'``, every object's
        transform composed along ``ParentID``; see :mod:`vesselvtk.io.tre`).

    Returns
    -------
    VesselTree
        The validated tree; its ``source`` is ``str(path)``.

    Raises
    ------
    FileNotFoundError
        The file does not exist.
    TreeError
        Unknown suffix, or the file is malformed (the message names file and line).

    Examples
    --------
    >>> import os, tempfile, vesselvtk as vv
    >>> tree = vv.VesselTree([[0, 0, 0], [0, 0, 1]], [1.0, 0.5], [-1, 0])
    >>> path = os.path.join(tempfile.mkdtemp(), "tree.swc")
    >>> _ = vv.write_tree(tree, path)
    >>> vv.read_tree(path).radii.tolist()
    [1.0, 0.5]
    """
    suffix = _suffix(path, READ_SUFFIXES, "read")
    if not os.path.exists(path):
        raise FileNotFoundError(f"no such file: {os.fspath(path)}")
    if os.path.isdir(path):
        raise TreeError("is a directory, not a tree file", path=path)
    module = importlib.import_module(_MODULES[suffix])
    return module.read(path, **options)


def write_tree(tree: VesselTree, path: str | os.PathLike, **options) -> str:
    """Write a vessel tree to a file, choosing the format by the suffix.

    An existing file at ``path`` is overwritten. Writing is deterministic: the same
    tree gives the same bytes, and reading the file back gives the same points,
    radii and parents (see each format for what else it keeps).

    Parameters
    ----------
    tree : VesselTree
        The tree to write.
    path : str or os.PathLike
        A ``.swc``, ``.vtp``, ``.vtk`` (legacy) or ``.json`` file.
    **options
        Passed to the format's writer.

    Returns
    -------
    str
        ``path``.

    Raises
    ------
    TreeError
        Unknown or read-only suffix.

    Examples
    --------
    >>> import os, tempfile, vesselvtk as vv
    >>> tree = vv.VesselTree([[0, 0, 0], [0, 0, 1]], [1.0, 0.5], [-1, 0])
    >>> path = os.path.join(tempfile.mkdtemp(), "tree.json")
    >>> vv.write_tree(tree, path) == path
    True
    >>> vv.read_tree(path).parents.tolist()
    [-1, 0]
    """
    suffix = _suffix(path, WRITE_SUFFIXES, "write")
    module = importlib.import_module(_MODULES[suffix])
    module.write(tree, path, **options)
    return os.fspath(path)
