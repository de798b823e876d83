"""``vesselvtk view``: any tree in the linked 2D + 3D window (:class:`vesselvtk.LinkedViews`).

With ``--screenshot OUT.png``, or where there is no display, the window is rendered once off
screen, written as a PNG and the command exits.

Examples
--------
.. code-block:: console

   $ vesselvtk view sample_trees/liver_portal.swc --surface sample_trees/tumours.vtp \\
         --pattern-where "surface<15" --color-by surface --screenshot view.png
"""

from __future__ import annotations

from pathlib import Path

from ..io.surfaces import read_surface, split_surfaces
from .common import UsageError, check_output, check_size, read_input

__all__ = ["cmd_view", "add_view_command", "views_from_args"]


def add_view_command(sub):
    """Register ``view`` on the ``vesselvtk`` sub-parsers."""
    p = sub.add_parser("view", help="the linked 2D graph + 3D window of a tree",
                       description="the linked 2D graph + 3D window of a tree: pick a vessel "
                       "in one view, see it in both (keys p pattern, l layout, c colour, "
                       "r reset, s screenshot)")
    p.set_defaults(func=cmd_view)
    p.add_argument("file", help="tree file (.swc .vtp .vtk .tre .json)")
    p.add_argument("--surface", action="append", metavar="FILE",
                   help="a tumour surface (repeat for several)")
    p.add_argument("--path", metavar="FILE", help="the access path (a polyline file)")
    p.add_argument("--path-radius", type=float, default=1.0, metavar="R",
                   help="the needle radius (1)")
    p.add_argument("--organ", metavar="FILE", help="an organ surface, drawn translucent")
    p.add_argument("--pattern-where", metavar="COND",
                   help="stipple where COND holds, e.g. 'surface<15', 'path<20', 'radius<1'")
    p.add_argument("--pattern", choices=["stipple", "hatch", "grid"],
                   help="the pattern (stipple where --pattern-where is given)")
    p.add_argument("--color-by", default=None,
                   help="layout (default), radius, strahler, surface or path")
    p.add_argument("--linear", action="store_true", help="linear instead of radial layout")
    p.add_argument("--size", type=int, nargs=2, default=(1024, 512), metavar=("W", "H"),
                   help="window size (1024 512)")
    p.add_argument("--resolution", type=int, default=128,
                   help="distance volume resolution (128)")
    p.add_argument("--screenshot", metavar="OUT.png",
                   help="render once off screen, write OUT.png and exit")
    p.add_argument("--largest", action="store_true", help="keep the largest tree of a forest")
    return p


def views_from_args(args, *, off_screen=None):
    """The :class:`~vesselvtk.LinkedViews` that ``vesselvtk view`` opens for ``args``."""
    from ..views import LinkedViews

    w, h = args.size
    check_size(w, low=64)
    check_size(h, low=32)
    tree = read_input(args.file, args)
    tumours = []
    for f in args.surface or []:
        tumours += split_surfaces(read_surface(f, "surface"))
    path = read_surface(args.path, "path") if args.path else None
    organ = read_surface(args.organ, "organ") if args.organ else None
    color_by = args.color_by
    for needs, given, option in (("surface", tumours, "--surface"), ("path", path, "--path")):
        if color_by == needs and given in (None, []):
            raise UsageError(f"--color-by {needs} needs {option} FILE")
    if color_by is None:
        color_by = "surface" if tumours else ("path" if path is not None else "layout")
    lv = LinkedViews(tree, size=(w, h), mode="linear" if args.linear else "radial",
                     color_by=color_by, tumours=tumours, path=path, organ=organ,
                     path_radius=args.path_radius, pattern=args.pattern,
                     pattern_where=args.pattern_where, resolution=args.resolution,
                     off_screen=off_screen, title=f"{Path(args.file).name}: "
                     f"{tree.n_edges} edges")
    return lv


def cmd_view(args):
    from ..render.view3d import has_display

    out = args.screenshot
    if out is None and not has_display():
        out = "vesselvtk_view.png"
    if out is not None:
        inputs = [args.file, *(args.surface or []), args.path or "", args.organ or ""]
        check_output(inputs, out, {".png"})
    lv = views_from_args(args, off_screen=out is not None)
    tree, color_by = lv.tree, lv.color_by
    try:
        if out is not None:
            lv.screenshot(out)
            print(f"wrote {Path(out).resolve()} (linked 3D + 2D views of {Path(args.file).name}, "
                  f"{tree.n_edges} edges, coloured by {color_by})")
        else:
            lv.show()
    finally:
        lv.close()
    return 0
