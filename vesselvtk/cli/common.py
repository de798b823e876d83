"""What every ``vesselvtk`` command shares: the user error it reports in one line, the
check that an output never overwrites its input, and reading a tree file argument.

Examples
--------
>>> from vesselvtk.cli.common import UsageError, check_output
>>> try:
...     check_output("tree.swc", "tree.swc", {".swc"})
... except UsageError as err:
...     print(err)
output tree.swc is the input file; refusing to overwrite it
"""

from __future__ import annotations

import os
from pathlib import Path

from ..io import read_tree

__all__ = ["UsageError", "same_file", "check_output", "read_input"]


class UsageError(Exception):
    """A user error that the CLI reports in one line (exit status 2)."""


def same_file(a, b) -> bool:
    """Whether paths ``a`` and ``b`` name the same file (resolved, or by inode)."""
    a, b = Path(a), Path(b)
    try:
        return a.resolve() == b.resolve() or (a.exists() and b.exists() and os.path.samefile(a, b))
    except OSError:
        return False


def check_output(inp, out, suffixes) -> None:
    """Refuse an output that is the input, has a suffix not in ``suffixes`` or lies in a
    folder that does not exist (:class:`UsageError`)."""
    if same_file(inp, out):
        raise UsageError(f"output {out} is the input file; refusing to overwrite it")
    if Path(out).suffix.lower() not in suffixes:
        raise UsageError(f"output {out}: unsupported suffix (use one of {', '.join(sorted(suffixes))})")
    parent = Path(out).resolve().parent
    if not parent.is_dir():
        raise UsageError(f"output folder {parent} does not exist")


def read_input(path, args=None):
    """Read the tree file ``path`` (:class:`UsageError` if it does not exist); with
    ``args.largest`` keep the largest tree of a forest."""
    if not Path(path).exists():
        raise UsageError(f"{path}: no such file")
    kwargs = {}
    if args is not None and getattr(args, "largest", False):
        kwargs["forest"] = "largest"
    return read_tree(path, **kwargs)
