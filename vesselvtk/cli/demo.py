"""``vesselvtk demo``: the shipped liver sample in the linked 2D + 3D views.

Examples
--------
>>> from vesselvtk.cli.main import main
>>> main(["demo", "-o", "demo.png"])                  # doctest: +SKIP
0
"""

from __future__ import annotations

from pathlib import Path

from .common import check_output

__all__ = ["cmd_demo"]


def cmd_demo(args):
    from .. import read_tree
    from ..samples import sample_path
    from ..views import linked_views_png

    out = Path(args.output)
    check_output("", out, {".png"})
    src = sample_path("liver_portal.swc")
    tree = read_tree(src)
    linked_views_png(tree, out, size=args.size, mode="linear" if args.linear else "radial",
                     elevation=20.0, title=f"{src.name}: {tree.n_edges} edges")
    print(f"wrote {out.resolve()} (traced 3D view beside the 2D layout of {src.name}, "
          f"{tree.n_edges} edges)")
    return 0
