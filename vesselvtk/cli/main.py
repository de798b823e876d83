"""The ``vesselvtk`` command line.

Every command prints one clear line and exits with status 2 on bad input (a missing or
malformed file, an unknown option value, an output path equal to the input); it never
overwrites its input. Library code raises; only this module maps exceptions to exit codes.

Examples
--------
.. code-block:: console

   $ vesselvtk info sample_trees/liver_portal.swc
   $ vesselvtk layout sample_trees/liver_portal.swc -o layout.png --radial
   $ vesselvtk sdf sample_trees/liver_portal.swc -o liver.vti --resolution 128
   $ vesselvtk risk sample_trees/liver_portal.swc --surface tumour.vtp -o risk.csv
   $ vesselvtk demo -o demo.png
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings

from .commands import (cmd_compare, cmd_convert, cmd_info, cmd_layout, cmd_risk,
                       cmd_sdf)
from .common import UsageError
from .demo import cmd_demo

__all__ = ["main", "build_parser"]


# -- parser --------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vesselvtk",
        description="Distance fields, sphere tracing and 2D layouts of vessel trees.")
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"vesselvtk {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name, func, help_):
        p = sub.add_parser(name, help=help_, description=help_)
        p.set_defaults(func=func)
        return p

    p = add("info", cmd_info, "counts, bounds, radius range and branch summary of a tree file")
    p.add_argument("file", nargs="?", help="tree file (.swc .vtp .vtk .tre .json)")
    p.add_argument("--devices", action="store_true", help="list the OpenCL devices")
    p.add_argument("--largest", action="store_true", help="keep the largest tree of a forest")

    p = add("convert", cmd_convert, "convert a tree file to another format")
    p.add_argument("input")
    p.add_argument("output", help="output file (.swc .vtp .vtk .json)")
    p.add_argument("--largest", action="store_true", help="keep the largest tree of a forest")

    p = add("layout", cmd_layout, "2D layout of the reduced tree (paper section 3.1, Algorithm 1)")
    p.add_argument("file")
    p.add_argument("-o", "--output", required=True, help="OUT.png (picture) or OUT.vtp (graph)")
    p.add_argument("--radial", action="store_true", help="radial instead of linear layout")
    p.add_argument("--weights", choices=["subtree", "distance"], default="subtree",
                   help="subtree node counts (default) or closeness to --point")
    p.add_argument("--point", type=float, nargs=3, metavar=("X", "Y", "Z"),
                   help="reference point for --weights distance")
    p.add_argument("--largest", action="store_true", help="keep the largest tree of a forest")

    p = add("sdf", cmd_sdf, "signed distance volume of the vessel surface (OpenCL), as .vti "
            "or as OME-Zarr bricks built on a Dask cluster (.zarr)")
    p.add_argument("file")
    p.add_argument("-o", "--output", required=True, help="OUT.vti or OUT.zarr (Dask bricks)")
    p.add_argument("--brick", type=int, default=256, help="voxels per brick edge (.zarr only)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="Dask scheduler address (.zarr only; default: a local cluster)")
    p.add_argument("--workers", type=int, default=2,
                   help="workers of the local cluster (.zarr only, without --scheduler)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--resolution", type=int, default=128, help="voxels along the longest axis")
    group.add_argument("--spacing", type=float, help="voxel size in data units")
    p.add_argument("--device", help="OpenCL device (substring of platform or device name)")
    p.add_argument("--largest", action="store_true", help="keep the largest tree of a forest")

    p = add("compare", cmd_compare,
            "convolution surface and SDF mesh against the exact sphere-cone union")
    p.add_argument("file")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--resolution", type=int, default=128, help="voxels along the longest axis")
    group.add_argument("--spacing", type=float, help="voxel size in data units")
    p.add_argument("--write", metavar="PREFIX",
                   help="also write PREFIX_convolution.vtp and PREFIX_sdf.vtp coloured by error")
    p.add_argument("--device", help="OpenCL device (substring of platform or device name)")

    from .render import add_render_command

    add_render_command(sub)

    from .paraview import add_paraview_command

    add_paraview_command(sub)

    p = add("risk", cmd_risk,
            "vessels whose wall comes within a margin of tumours or an access path")
    p.add_argument("file")
    p.add_argument("--surface", action="append", metavar="FILE",
                   help="a surface mesh, e.g. a tumour (repeat for several)")
    p.add_argument("--path", metavar="FILE", help="the access path (a polyline file)")
    p.add_argument("--path-radius", type=float, default=0.0, metavar="R",
                   help="the needle radius (0)")
    p.add_argument("--margin", type=float, default=15.0, help="risk distance to a surface (15)")
    p.add_argument("--path-margin", type=float, default=5.0,
                   help="risk distance to the path (5)")
    p.add_argument("--top", type=int, default=10, help="list this many nearest edges (10)")
    p.add_argument("-o", "--output", help="OUT.csv (the per-edge table) or OUT.vtp (the tree "
                   "with cell data surface, path, at_risk)")
    p.add_argument("--organ", metavar="FILE", help="the organ's closed surface (for --carve)")
    p.add_argument("--carve", metavar="OUT.png", help="picture of the organ carved within "
                   "--margin of the surfaces, the vessels exposed (at risk in red; needs --organ)")
    p.add_argument("--transfer", metavar="OUT.vtp", help="the surfaces with point data of "
                   "their nearest vessel: segment, distance, radius")
    p.add_argument("--size", type=int, nargs=2, default=(800, 800), metavar=("W", "H"),
                   help="--carve picture size (800 800)")
    p.add_argument("--largest", action="store_true", help="keep the largest tree of a forest")

    p = add("demo", cmd_demo,
            "the shipped liver scene in the linked 2D + 3D window (headless: a PNG)")
    p.add_argument("-o", "--output", default=None,
                   help="write OUT.png and exit (default without a display: vesselvtk_demo.png)")
    p.add_argument("--scenario", choices=["tumour", "path", "focus"], default="tumour",
                   help="tumour (Fig. 2, 15 mm), path (Fig. 10, 30 mm here), focus (Fig. 12)")
    p.add_argument("--linear", action="store_true", help="linear instead of radial layout")
    p.add_argument("--size", type=int, default=512, help="height of the window in pixels")

    from .view import add_view_command

    add_view_command(sub)

    from .serve import add_serve_command

    add_serve_command(sub)
    return parser


def main(argv=None) -> int:
    """Run the command line; returns the exit status (0 ok, 2 user error).

    Examples
    --------
    >>> from vesselvtk.cli import main
    >>> main(["info", "no-such-file.swc"])      # doctest: +SKIP
    vesselvtk info: error: no-such-file.swc: no such file
    2
    """
    from ..errors import TreeError

    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        import ctypes.util

        if ctypes.util.find_library("EGL"):
            # no display: let VTK open its EGL window directly, without the X warning
            os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            warnings.showwarning = _show_warning
            return args.func(args)
    except BrokenPipeError:  # the reader went away (`vesselvtk info T | head`): stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141   # as a shell reports a command stopped by SIGPIPE
    except (UsageError, TreeError, OSError, MemoryError, ValueError) as err:
        # OSError: a file that cannot be read or written (FileNotFoundError, IsADirectoryError,
        # PermissionError, a writer that failed)
        print(f"vesselvtk {args.command}: error: {err}", file=sys.stderr)
        return 2
    except RuntimeError as err:  # no OpenCL platform and the like
        print(f"vesselvtk {args.command}: error: {err}", file=sys.stderr)
        return 3


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"vesselvtk: warning: {message}", file=sys.stderr)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
