"""What every ``vesselvtk`` command shares: the user error it reports in one line, the
checks that an output never overwrites an input and can be written, that a picture size
fits, and reading a tree file argument.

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

import math
import os
import tempfile
from pathlib import Path

from ..io import read_tree

__all__ = ["UsageError", "same_file", "check_output", "check_size", "check_finite",
           "read_input"]

#: The largest picture side the commands draw (pixels): a frame's device buffers at
#: 8192 x 8192 take about 2 GiB.
MAX_SIZE = 8192


class UsageError(Exception):
    """A user error that the CLI reports in one line (exit status 2)."""


def same_file(a, b) -> bool:
    """Whether paths ``a`` and ``b`` name the same file (resolved, or by inode)."""
    a, b = Path(a), Path(b)
    try:
        return a.resolve() == b.resolve() or (a.exists() and b.exists() and os.path.samefile(a, b))
    except OSError:
        return False


def check_output(inputs, out, suffixes) -> None:
    """Refuse an output that is one of the ``inputs`` (a path or a list of paths), has a
    suffix not in ``suffixes``, is a folder, or lies in a folder that does not exist or
    where no file can be made (:class:`UsageError`), before any work is done."""
    names = [inputs] if isinstance(inputs, (str, os.PathLike)) else list(inputs)
    for k, inp in enumerate(names):
        if inp and same_file(inp, out):
            what = "the input file" if k == 0 else f"an input ({inp})"
            raise UsageError(f"output {out} is {what}; refusing to overwrite it")
    out = Path(out)
    if out.suffix.lower() not in suffixes:
        raise UsageError(f"output {out}: unsupported suffix (use one of {', '.join(sorted(suffixes))})")
    if out.is_dir() and out.suffix.lower() != ".zarr":
        raise UsageError(f"output {out} is a folder")
    parent = out.resolve().parent
    if not parent.is_dir():
        raise UsageError(f"output folder {parent} does not exist")
    try:  # a file made and removed at once: the folder takes new files
        with tempfile.TemporaryFile(dir=parent):
            pass
    except OSError as err:
        raise UsageError(f"output {out}: cannot write in {parent} ({err.strerror})") from None


def check_size(values, option="--size", low=8, high=MAX_SIZE) -> None:
    """Refuse a picture size (an int or a list of ints) outside ``[low, high]`` pixels a side
    (:class:`UsageError`), before anything is allocated."""
    sizes = [values] if isinstance(values, int) else list(values)
    if not all(low <= int(v) <= high for v in sizes):
        shown = " ".join(str(v) for v in sizes)
        raise UsageError(f"{option} must be between {low} and {high} pixels, got {shown}")


def check_finite(args, *names, low=None) -> None:
    """Refuse options that are not finite numbers (or under ``low``): ``names`` are the
    attributes of ``args``, shown as ``--name``."""
    for name in names:
        v = getattr(args, name)
        if v is None:
            continue
        if not math.isfinite(v) or (low is not None and v < low):
            rule = "a finite number" if low is None else f"a finite number >= {low:g}"
            raise UsageError(f"--{name.replace('_', '-')} must be {rule}, got {v}")


def read_input(path, args=None):
    """Read the tree file ``path`` (:class:`UsageError` if it does not exist); with
    ``args.largest`` keep the largest tree of a forest."""
    if not Path(path).exists():
        raise UsageError(f"{path}: no such file")
    kwargs = {}
    if args is not None and getattr(args, "largest", False):
        kwargs["forest"] = "largest"
    return read_tree(path, **kwargs)
