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
from pathlib import Path

__all__ = ["main"]


class UsageError(Exception):
    """A user error that the CLI reports in one line (exit status 2)."""


def _same_file(a, b) -> bool:
    a, b = Path(a), Path(b)
    try:
        return a.resolve() == b.resolve() or (a.exists() and b.exists() and os.path.samefile(a, b))
    except OSError:
        return False


def _check_output(inp, out, suffixes):
    if _same_file(inp, out):
        raise UsageError(f"output {out} is the input file; refusing to overwrite it")
    if Path(out).suffix.lower() not in suffixes:
        raise UsageError(f"output {out}: unsupported suffix (use one of {', '.join(sorted(suffixes))})")
    parent = Path(out).resolve().parent
    if not parent.is_dir():
        raise UsageError(f"output folder {parent} does not exist")


def _read(path, args=None):
    from . import read_tree

    if not Path(path).exists():
        raise UsageError(f"{path}: no such file")
    kwargs = {}
    if args is not None and getattr(args, "largest", False):
        kwargs["forest"] = "largest"
    return read_tree(path, **kwargs)


# -- commands ------------------------------------------------------------------------------
def cmd_info(args):
    if args.devices:
        from .cl import list_devices

        for line in list_devices():
            print(line)
        if not args.file:
            return 0
    if not args.file:
        raise UsageError("info needs a FILE (or --devices)")
    import numpy as np

    tree = _read(args.file, args)
    lo, hi = tree.points.min(axis=0), tree.points.max(axis=0)
    kinds = np.bincount(tree.kind, minlength=4)
    table = tree.branch_table()
    print(f"file       {args.file}")
    print(f"nodes      {tree.n_nodes}   edges {tree.n_edges}   binary {tree.is_binary}")
    print(f"kinds      root {kinds[0]}  regular {kinds[1]}  branch {kinds[2]}  leaf {kinds[3]}")
    print(f"bounds     x {lo[0]:.4g} .. {hi[0]:.4g}   y {lo[1]:.4g} .. {hi[1]:.4g}   "
          f"z {lo[2]:.4g} .. {hi[2]:.4g}")
    print(f"radius     {tree.radii.min():.4g} .. {tree.radii.max():.4g}   (mean {tree.radii.mean():.4g})")
    print(f"length     {tree.edge_lengths.sum():.6g} along all edges")
    if len(table["branch"]):
        tort = table["tortuosity"][np.isfinite(table["tortuosity"])]
        print(f"branches   {len(table['branch'])}   Strahler order up to {table['strahler'].max()}")
        print(f"  length   median {np.median(table['length']):.4g}   max {table['length'].max():.4g}")
        print(f"  radius   mean of branch means {table['mean_radius'].mean():.4g}   "
              f"smallest {table['min_radius'].min():.4g}")
        if tort.size:
            print(f"  tortuosity median {np.median(tort):.4g}   max {tort.max():.4g}")
    return 0


def cmd_convert(args):
    from . import write_tree

    _check_output(args.input, args.output, {".swc", ".vtp", ".vtk", ".json"})
    tree = _read(args.input, args)
    write_tree(tree, args.output)
    print(f"wrote {args.output} ({tree.n_nodes} nodes, {tree.n_edges} edges)")
    return 0


def _layout(tree, args):
    from . import layout_tree

    if args.weights == "distance":
        if args.point is None:
            raise UsageError("--weights distance needs --point X Y Z")
        return layout_tree(tree, weights="distance", reference_point=args.point)
    if args.point is not None:
        raise UsageError("--point only goes with --weights distance")
    return layout_tree(tree)


def cmd_layout(args):
    _check_output(args.file, args.output, {".png", ".vtp", ".vtk"})
    tree = _read(args.file, args)
    lay = _layout(tree, args)
    mode = "radial" if args.radial else "linear"
    if Path(args.output).suffix.lower() == ".png":
        from .views import plot_layout

        plot_layout(lay, args.output, mode=mode, title=Path(args.file).name)
    else:
        lay.to_polydata(mode=mode).save(args.output)
    print(f"wrote {args.output} ({mode} layout of {len(lay.nodes)} reduced nodes)")
    return 0


def cmd_sdf(args):
    from . import SkeletonSDF

    _check_output(args.file, args.output, {".vti"})
    tree = _read(args.file, args)
    kwargs = {"device": args.device}
    if args.spacing is not None:
        kwargs["spacing"] = args.spacing
    else:
        kwargs["resolution"] = args.resolution
    sdf = SkeletonSDF(tree, **kwargs)
    sdf.save(args.output)
    dims = sdf.volume.dimensions
    print(f"wrote {args.output} ({dims[0]} x {dims[1]} x {dims[2]} voxels, "
          f"spacing {sdf.volume.spacing[0]:.4g})")
    return 0


def cmd_compare(args):
    from .compare import compare_command

    if not Path(args.file).exists():
        raise UsageError(f"{args.file}: no such file")
    prefix = args.write
    if prefix is not None:
        for suffix in ("_convolution.vtp", "_sdf.vtp"):
            if _same_file(args.file, f"{prefix}{suffix}"):
                raise UsageError(f"output {prefix}{suffix} is the input file; refusing to overwrite it")
    print(compare_command(args.file, resolution=args.resolution, spacing=args.spacing,
                          write_prefix=prefix, device=args.device))
    return 0


def cmd_risk(args):
    import numpy as np

    from .analysis import at_risk, risk_polydata

    if not args.surface and args.path is None:
        raise UsageError("risk needs --surface FILE (a tumour; repeatable) and/or --path FILE")
    for f in (args.surface or []) + ([args.path] if args.path else []):
        if not Path(f).exists():
            raise UsageError(f"{f}: no such file")
    if args.output is not None:
        _check_output(args.file, args.output, {".csv", ".vtp"})
    if args.margin < 0 or args.path_margin < 0 or args.path_radius < 0:
        raise UsageError("--margin, --path-margin and --path-radius must be >= 0")
    tree = _read(args.file, args)
    kw = dict(surfaces=args.surface or [], path=args.path, path_radius=args.path_radius,
              margin=args.margin, path_margin=args.path_margin)
    table = at_risk(tree, **kw)
    edge = np.asarray(table["parent"]) >= 0  # the root's row is its sphere, inside edge 1's
    risk = np.asarray(table["at_risk"], bool) & edge
    surf = np.where(edge, np.asarray(table["surface"]), np.inf)
    path = np.where(edge, np.asarray(table["path"]), np.inf)
    rules = ([f"{args.margin:g} of a surface"] if args.surface else []) + \
        ([f"{args.path_margin:g} of the path"] if args.path else [])
    what = (["surface"] if args.surface else []) + (["path"] if args.path else [])
    col = {"surface": surf, "path": path}
    print(f"{int(risk.sum())} of {int(edge.sum())} edges at risk (wall within "
          f"{' or '.join(rules)}); nearest: "
          + ", ".join(f"{k} {col[k].min():.2f}" for k in what))
    order = np.argsort(np.minimum(surf - args.margin, path - args.path_margin))
    for e in order[:min(args.top, int(risk.sum()))]:
        print(f"  edge {e} (parent node {int(table['parent'][e])}, radius "
              f"{float(table['radius'][e]):.2f}): "
              + ", ".join(f"{k} {col[k][e]:.2f}" for k in what))
    if args.output is not None:
        if Path(args.output).suffix.lower() == ".vtp":
            risk_polydata(tree, **kw).save(args.output)
        else:
            cols = [k for k in table.keys()]
            data = np.column_stack([np.asarray(table[k], float) for k in cols])
            np.savetxt(args.output, data, delimiter=",", header=",".join(cols), comments="",
                       fmt="%.6g")
        print(f"wrote {args.output}")
    return 0


def cmd_demo(args):
    from . import read_tree
    from .samples import sample_path
    from .views import linked_views_png

    out = Path(args.output)
    _check_output("", out, {".png"})
    src = sample_path("liver_portal.swc")
    tree = read_tree(src)
    linked_views_png(tree, out, size=args.size, mode="linear" if args.linear else "radial",
                     elevation=20.0, title=f"{src.name}: {tree.n_edges} edges")
    print(f"wrote {out.resolve()} (traced 3D view beside the 2D layout of {src.name}, "
          f"{tree.n_edges} edges)")
    return 0


# -- parser --------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vesselvtk",
        description="Distance fields, sphere tracing and 2D layouts of vessel trees.")
    from . import __version__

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

    p = add("sdf", cmd_sdf, "signed distance volume of the vessel surface (OpenCL), as .vti")
    p.add_argument("file")
    p.add_argument("-o", "--output", required=True, help="OUT.vti")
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

    from .render.cli_render import add_render_command

    add_render_command(sub)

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
    p.add_argument("--largest", action="store_true", help="keep the largest tree of a forest")

    p = add("demo", cmd_demo,
            "the shipped liver sample: traced 3D view beside its 2D layout, as one PNG")
    p.add_argument("-o", "--output", default="vesselvtk_demo.png", help="OUT.png")
    p.add_argument("--linear", action="store_true", help="linear instead of radial layout")
    p.add_argument("--size", type=int, default=512, help="height of the picture in pixels")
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
    from .errors import TreeError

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
    except (UsageError, TreeError, FileNotFoundError, IsADirectoryError, PermissionError,
            MemoryError, ValueError) as err:
        print(f"vesselvtk {args.command}: error: {err}", file=sys.stderr)
        return 2
    except RuntimeError as err:  # no OpenCL platform and the like
        print(f"vesselvtk {args.command}: error: {err}", file=sys.stderr)
        return 3


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"vesselvtk: warning: {message}", file=sys.stderr)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
