"""Exceptions of vesselvtk."""

from __future__ import annotations

import os
import sys
import types
import warnings
from collections.abc import Iterable

__all__ = ["TreeError", "warn"]

_PACKAGE = os.path.dirname(os.path.abspath(__file__)) + os.sep


def warn(message: str, category: type[Warning] = UserWarning) -> None:
    """``warnings.warn`` attributed to the first caller outside vesselvtk (the user's line,
    however deep in the package the warning arises).

    Examples
    --------
    >>> import warnings
    >>> from vesselvtk.errors import warn
    >>> with warnings.catch_warnings(record=True) as w:
    ...     warnings.simplefilter("always")
    ...     warn("look")
    >>> str(w[0].message)
    'look'
    """
    frame: types.FrameType | None = sys._getframe(1)
    level = 2
    while frame is not None and os.path.abspath(frame.f_code.co_filename).startswith(_PACKAGE):
        frame, level = frame.f_back, level + 1
    warnings.warn(message, category, stacklevel=level)


def _short_list(ids: Iterable[int], limit: int = 10) -> str:
    ids = [int(i) for i in ids]
    text = ", ".join(str(i) for i in ids[:limit])
    if len(ids) > limit:
        text += f", ... ({len(ids)} in all)"
    return f"[{text}]"


class TreeError(ValueError):
    """A vessel tree, or the file it was read from, is invalid.

    The message names the offending node ids and, when the tree came from a file,
    the file and line.

    Parameters
    ----------
    message : str
        What is wrong.
    nodes : sequence of int, optional
        The offending node ids (as in the file where ``path`` is given).
    path : str or os.PathLike, optional
        The file the tree was read from.
    line : int, optional
        The 1-based line number in ``path``.
    what : str, default "node"
        What the ids are (``"point id"`` for the points of a polydata file).

    Examples
    --------
    >>> import vesselvtk as vv
    >>> try:
    ...     vv.VesselTree([[0, 0, 0]], [-1.0], [-1])
    ... except vv.TreeError as err:
    ...     print(err)
    negative radius at node [0]
    """

    def __init__(self, message: str, *, nodes=None, path=None, line=None, what="node"):
        self.nodes = None if nodes is None else [int(n) for n in nodes]
        self.path = None if path is None else str(path)
        self.line = None if line is None else int(line)
        self.reason = message
        self.what = what
        text = message
        if self.nodes:
            text = f"{text} at {what}{'s' if len(self.nodes) > 1 else ''} {_short_list(self.nodes)}"
        where = self.path or ""
        if self.line is not None:
            where = f"{where}:{self.line}" if where else f"line {self.line}"
        if where:
            text = f"{where}: {text}"
        super().__init__(text)

    def with_location(self, path=None, line=None) -> "TreeError":
        """Return a copy of this error that names ``path`` (and ``line``)."""
        return TreeError(self.reason, nodes=self.nodes, path=path or self.path,
                         line=line if line is not None else self.line, what=self.what)
