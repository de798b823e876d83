"""``vesselvtk render``: trace a tree file's exact vessel surface into a PNG.

Hybrid exact sphere tracing (Hart 1996; Lichtenberg et al., VCBM 2019, section 3.2) of the
tree's SDF volume, shaded with a headlight and the section 5 effects.

Examples
--------
>>> import argparse
>>> from vesselvtk.cli.render import add_render_command
>>> parser = argparse.ArgumentParser(prog="vesselvtk")
>>> _ = add_render_command(parser.add_subparsers(dest="command"))
>>> args = parser.parse_args(["render", "tree.swc", "-o", "tree.png", "--silhouette", "2"])
>>> args.silhouette, args.size
(2.0, 512)
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..io import read_tree
from ..render.frame import FramePipeline
from ..render.selection import edge_selection
from ..render.shading import edge_colors
from ..render.ssp import screen_period
from ..render.view3d import render_png, save_png
from ..camera import default_camera
from ..sdf import SkeletonSDF
from .common import UsageError, check_finite, check_output, check_size

__all__ = ["add_render_command", "cmd_render", "render_pattern_png"]


def cmd_render(args):
    """Handler of ``vesselvtk render`` (returns the exit status 0; raises
    :class:`~vesselvtk.cli.common.UsageError` for user errors).

    Examples
    --------
    >>> import argparse
    >>> from vesselvtk.cli.render import add_render_command, cmd_render
    >>> p = argparse.ArgumentParser(); _ = add_render_command(p.add_subparsers())
    >>> cmd_render(p.parse_args(["render", "in.swc", "-o", "out.png"]))   # doctest: +SKIP
    0
    """
    inp, out = Path(args.file), Path(args.output)
    if not inp.exists():
        raise UsageError(f"{inp}: no such file")
    check_output(inp, out, {".png"})
    check_size(args.size)
    check_finite(args, "azimuth", "elevation")
    if args.resolution < 8:
        raise UsageError(f"--resolution must be at least 8, got {args.resolution}")
    if not (args.zoom > 0 and math.isfinite(args.zoom)):
        raise UsageError(f"--zoom must be a finite number > 0, got {args.zoom}")
    if args.silhouette < 0:
        raise UsageError(f"--silhouette must be >= 0, got {args.silhouette}")
    tree = read_tree(inp)
    pattern = getattr(args, "pattern", None)
    where = getattr(args, "pattern_where", None)
    if where is not None and pattern is None:
        raise UsageError("--pattern-where needs --pattern grid|stipple|hatch")
    if pattern is not None:
        try:
            selected = edge_selection(tree, where, getattr(args, "point", None),
                                      surfaces=getattr(args, "surface", None) or (),
                                      path=getattr(args, "path", None),
                                      path_radius=getattr(args, "path_radius", 0.0))
        except ValueError as err:
            raise UsageError(str(err)) from err
    sdf = SkeletonSDF(tree, resolution=args.resolution, device=args.device)
    if pattern is not None:
        render_pattern_png(sdf, out, pattern=pattern, where=selected, size=args.size,
                           azimuth=args.azimuth, elevation=args.elevation, zoom=args.zoom,
                           colors=edge_colors(tree, args.color_by),
                           silhouette=args.silhouette or 1.5,
                           period=getattr(args, "period", None))
        print(f"wrote {out} ({args.size} x {args.size}, {tree.n_edges} edges, "
              f"pattern {pattern}{'' if where is None else ' where ' + where}: "
              f"{int(selected.sum())} edges)")
        return 0
    render_png(sdf, out, size=args.size, azimuth=args.azimuth, elevation=args.elevation,
               zoom=args.zoom, color_by=args.color_by, silhouette=args.silhouette,
               contours=args.contours, depth_shadows=args.depth_shadows)
    print(f"wrote {out} ({args.size} x {args.size}, {tree.n_edges} edges, "
          f"SDF {sdf.dims[0]} x {sdf.dims[1]} x {sdf.dims[2]})")
    return 0


def add_render_command(subparsers):
    """Add ``render`` to an argparse sub-parser collection (``parser.add_subparsers()``).

    Examples
    --------
    >>> import argparse
    >>> from vesselvtk.cli.render import add_render_command
    >>> p = argparse.ArgumentParser(); p2 = add_render_command(p.add_subparsers())
    >>> p2.prog.endswith("render")
    True
    """
    help_ = "trace the exact vessel surface into a PNG (paper section 3.2, 5)"
    p = subparsers.add_parser("render", help=help_, description=help_)
    p.set_defaults(func=cmd_render)
    p.add_argument("file", help="tree file (.swc .vtp .vtk .tre .json)")
    p.add_argument("-o", "--output", required=True, help="OUT.png")
    p.add_argument("--size", type=int, default=512, help="image width and height (512)")
    p.add_argument("--azimuth", type=float, default=0.0, help="camera azimuth in degrees")
    p.add_argument("--elevation", type=float, default=0.0, help="camera elevation in degrees")
    p.add_argument("--zoom", type=float, default=1.0, help="camera zoom factor")
    p.add_argument("--color-by", choices=["layout", "radius", "strahler"], default="layout",
                   help="edge colours: the 2D layout's HSV colours (default), radius or "
                        "Strahler order")
    p.add_argument("--silhouette", type=float, default=1.5, metavar="W",
                   help="silhouette width in pixels (1.5; 0: none, where vessels thinner "
                   "than a pixel break into dashes)")
    p.add_argument("--contours", action="store_true", help="draw inner contours")
    p.add_argument("--depth-shadows", action="store_true", help="depth-dependent shadows")
    p.add_argument("--pattern", choices=["grid", "stipple", "hatch"], default=None,
                   help="draw a stipple / hatch / grid pattern from the screen-space "
                        "parameterization (paper sections 3.6-3.7, 5; FramePipeline)")
    p.add_argument("--pattern-where", default=None, metavar="ARRAY<VALUE",
                   help="draw the pattern only on edges where a per-edge array (radius, "
                        "strahler, distance to --point, surface: wall distance to the "
                        "--surface meshes, path: to the --path) is below / above a value, "
                        "e.g. 'radius<1.0', 'distance<15' or 'surface<15'")
    p.add_argument("--period", type=float, default=None, metavar="L",
                   help="pattern period in data units (default: at least 8 pixels, and four "
                        "periods around a vessel of median radius)")
    p.add_argument("--point", type=float, nargs=3, default=None, metavar=("X", "Y", "Z"),
                   help="the point of --pattern-where distance<...>")
    p.add_argument("--surface", action="append", default=None, metavar="FILE",
                   help="a surface mesh (e.g. a tumour; repeat for several) for "
                        "--pattern-where surface<...>")
    p.add_argument("--path", default=None, metavar="FILE",
                   help="an access path polyline for --pattern-where path<...>")
    p.add_argument("--path-radius", type=float, default=0.0, metavar="R",
                   help="the needle radius of --path (0)")
    p.add_argument("--resolution", type=int, default=128, help="SDF voxels along the longest "
                   "axis (128)")
    p.add_argument("--device", default=None, help="OpenCL device (see `vesselvtk info "
                   "--devices`)")
    return p


def render_pattern_png(sdf, out, *, pattern="stipple", where=None, point=None, size=512,
                       azimuth=0.0, elevation=0.0, zoom=1.0, colors=None, silhouette=1.5,
                       period=None):
    """Render one frame with a pattern through :class:`~vesselvtk.render.frame.FramePipeline`
    and write it as a PNG; returns the (H, W, 4) uint8 image. ``where``: a condition for
    :func:`edge_selection`, or already a bool per edge. The camera is the one
    ``vesselvtk render`` uses without a pattern; ``period`` (world units) defaults to
    :func:`screen_period`."""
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
    save_png(rgba, out)
    return rgba
