"""The linked 2D + 3D window (vesselvtk.LinkedViews): the demo's three scenarios, a selection
in both views, and the linear layout with the hatch pattern.

python docs/gallery/make_views_gallery.py [OUT_DIR]

Pictures (each the whole 1024 x 512 window, 3D view left, 2D view right):

* views_demo_tumour.png   ``vesselvtk demo``: wall distance to the tumours, stippled < 15 mm
                          (seed Fig. 2), tumours, access path and liver in the 3D view;
* views_demo_path.png     ``vesselvtk demo --scenario path``: wall distance to the access path
                          (seed Fig. 10), stippled < 30 mm;
* views_demo_focus.png    ``vesselvtk demo --scenario focus``: the layout weighted by
                          closeness to the largest tumour (seed Fig. 12);
* views_selection.png     the tumour scenario with the branch nearest the largest tumour
                          selected (``lv.select``): outlined in both views, hover text on;
* views_view_linear_hatch.png  ``vesselvtk view sample_trees/liver_portal_6k.swc --linear
                          --pattern hatch --pattern-where "radius<0.8" --color-by radius``.
"""

import sys
from pathlib import Path

import numpy as np

from vesselvtk.cli.demo import demo_views
from vesselvtk.cli.main import build_parser
from vesselvtk.cli.view import views_from_args
from vesselvtk.samples import sample_path

out = Path(sys.argv[1] if len(sys.argv) > 1 else "docs/gallery")
for scenario in ("tumour", "path", "focus"):
    lv = demo_views(scenario, off_screen=True)
    lv.screenshot(out / f"views_demo_{scenario}.png")
    if scenario == "tumour":
        d = lv.scalars["surface"].copy()
        d[lv.tree.parents < 0] = np.inf
        e = int(np.argmin(d))
        lv.select(e)
        # hover over the selected branch in the 2D view
        pts = lv.graph_display_points()
        k = int(np.flatnonzero(lv.graph.cell_data["segment"] == e)[0])
        ln = lv._graph_lines[k]
        lv.hover(*(0.5 * (pts[ln[0]] + pts[ln[1]])))
        lv.screenshot(out / "views_selection.png")
        print(f"selected branch of edge {e}: {lv.selected.size} edges, wall "
              f"{d[e]:.1f} mm from a tumour")
    lv.close()
args = build_parser().parse_args(["view", str(sample_path("liver_portal_6k.swc")), "--linear",
                                  "--pattern", "hatch", "--pattern-where", "radius<0.8",
                                  "--color-by", "radius"])
lv = views_from_args(args, off_screen=True)
lv.screenshot(out / "views_view_linear_hatch.png")
lv.close()
print(f"wrote the views_*.png pictures into {out}")
