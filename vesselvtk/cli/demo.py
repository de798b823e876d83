"""``vesselvtk demo``: the shipped liver scene in the linked 2D + 3D window.

Vessels are coloured by the wall distance to the tumours and stippled where it is within
15 mm, in both views; the tumours and the access path are drawn in the 3D view, composited
by depth with the traced vessels. Scenarios (seed paper, Lichtenberg et al., VCBM 2019):
``tumour`` (Fig. 2, 15 mm), ``path`` (Fig. 10: wall distance to the access path; 30 mm here, since the
sample's path keeps 22.8 mm from every vessel wall, where the seed used 20 mm) and
``focus`` (Fig. 12: layout weights by closeness to the largest tumour).

Headless (no display, or ``-o OUT.png``) it writes the whole window as a PNG
(``vesselvtk_demo.png``) and exits; with a display it opens the window.

Examples
--------
>>> from vesselvtk.cli.main import main
>>> main(["demo", "-o", "demo.png"])                  # doctest: +SKIP
0
"""

from __future__ import annotations

import sys
from pathlib import Path

from ..io.surfaces import split_surfaces
from .common import MAX_SIZE, check_output, check_size

__all__ = ["cmd_demo", "demo_views", "SCENARIOS"]

#: scenario -> what it shows
SCENARIOS = {
    "tumour": "wall distance to the tumours, stippled within 15 mm (seed Fig. 2)",
    "path": "wall distance to the access path, stippled within 30 mm (seed Fig. 10: 20 mm; "
            "the sample's path keeps 22.8 mm from every vessel wall)",
    "focus": "layout weighted by closeness to the largest tumour (seed Fig. 12)",
}


def demo_views(scenario="tumour", *, size=(1024, 512), linear=False, off_screen=None,
               resolution=128):
    """The demo's :class:`~vesselvtk.LinkedViews` on the shipped liver scene.

    Examples
    --------
    >>> from vesselvtk.cli.demo import demo_views
    >>> lv = demo_views("path", size=(512, 256), off_screen=True)      # doctest: +SKIP
    >>> lv.screenshot("path.png"); lv.close()                          # doctest: +SKIP
    """
    import numpy as np
    import pyvista as pv

    from .. import layout_tree, read_tree
    from ..samples import sample_path, tumour_spheres
    from ..views import LinkedViews

    if scenario not in SCENARIOS:
        raise ValueError(f"scenario must be one of {', '.join(SCENARIOS)}, got {scenario!r}")
    src = sample_path("liver_portal.swc")
    tree = read_tree(src)
    tumours = split_surfaces(pv.read(sample_path("tumours.vtp")))
    path = pv.read(sample_path("access_path.vtp"))
    organ = pv.read(sample_path("liver_surface.vtp"))
    mode = "linear" if linear else "radial"
    kw = dict(size=size, mode=mode, off_screen=off_screen, resolution=resolution, organ=organ)
    if scenario == "tumour":
        lv = LinkedViews(tree, tumours=tumours, path=path, color_by="surface",
                         pattern_where="surface<15", clim=(0.0, 60.0),
                         title=f"{src.name}: wall to tumours, stippled < 15 mm", **kw)
    elif scenario == "path":
        lv = LinkedViews(tree, tumours=tumours[:1], path=path, color_by="path",
                         pattern_where="path<30", clim=(0.0, 80.0),
                         title=f"{src.name}: wall to the access path, stippled < 30 mm", **kw)
    else:
        centres, _ = tumour_spheres(0)
        centre = np.asarray(centres[0], float)
        layout = layout_tree(tree, weights="distance", reference_point=centre)
        lv = LinkedViews(tree, tumours=tumours, layout=layout, color_by="distance",
                         point=centre, pattern_where="surface<15",
                         title=f"{src.name}: layout weighted by closeness to the largest "
                         "tumour", **kw)
    return lv


def cmd_demo(args):
    from ..render.view3d import has_display

    out = args.output
    headless = out is not None or not has_display()
    if out is None and headless:
        out = "vesselvtk_demo.png"
    if out is not None:
        check_output("", Path(out), {".png"})
    size = int(args.size)
    check_size(size, low=64, high=MAX_SIZE // 2)   # the window is 2 size x size
    # a first run compiles every OpenCL kernel (PoCL keeps them): say so before the wait
    print("vesselvtk demo: building the linked views (a first run also compiles the OpenCL "
          "kernels for this CPU, about 15 s) ...", file=sys.stderr, flush=True)
    lv = demo_views(args.scenario, size=(2 * size, size), linear=args.linear,
                    off_screen=headless)
    try:
        if headless:
            lv.screenshot(out)
            print(f"wrote {Path(out).resolve()} (the linked 3D + 2D views of the liver sample, "
                  f"{lv.tree.n_edges} edges: {SCENARIOS[args.scenario]})")
        else:
            lv.show()
    finally:
        lv.close()
    return 0
