"""Gallery of the device frame pipeline (issue 6): a coherent rotation and BraVa patterns.

    python docs/gallery/make_frame_gallery.py [OUT_DIR]

* ``frame_rotation_stipple.png``: the 1000-edge sample, layout colours, stipples (period at
  least 6 px), 320^2, turning 1 degree a frame; frames 0, 10, 20 and 30 of one sequence (each frame reprojects
  the previous one's (U, V), l_p = 3).
* ``brava_patterns_grid_stipple_hatch.png``: BraVa BH0002 (``../shared/data``; skipped if
  missing), 512^2, zoom 2.5 from below, grid / stipple / hatch, plain colour, period 2 pi r90 / 4 (r90: the 90th-percentile
  radius; with the median radius most BraVa cells are under 3 px and fade out).
"""
import sys
from pathlib import Path

import matplotlib.image
import numpy as np

import vesselvtk as vv
from vesselvtk.render.ssp import screen_period
from vesselvtk.render.frame import FramePipeline
from vesselvtk.render.shading import edge_colors
from vesselvtk.camera import default_camera

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent
brava = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "brava" / "BH0002.CNG.swc"

tree = vv.samples.liver_tree(n_edges=1000)
sdf = vv.SkeletonSDF(tree, resolution=128)
size = (320, 320)
cam0 = default_camera(tree.surface_bounds, size, elevation=20, zoom=1.2)
fp = FramePipeline(sdf, size=size, pattern="stipple", colors=edge_colors(tree, "layout"),
                   silhouette=1.5, period=screen_period(cam0, tree, min_pixels=6.0))
frames = []
for k in range(31):
    fp.render(default_camera(tree.surface_bounds, size, azimuth=k, elevation=20, zoom=1.2),
              readback=False)
    if k % 10 == 0:
        frames.append(fp.rgba())
matplotlib.image.imsave(out / "frame_rotation_stipple.png", np.concatenate(frames, axis=1))

if brava.exists():
    bt = vv.read_tree(brava)
    bsdf = vv.SkeletonSDF(bt, resolution=192)
    period = 2 * np.pi * float(np.percentile(bt.radii, 90)) / 4
    size = (512, 512)
    cam = default_camera(bt.surface_bounds, size, elevation=-90, zoom=2.5)
    tiles = []
    for style in ("grid", "stipple", "hatch"):
        p = FramePipeline(bsdf, size=size, pattern=style, period=period, silhouette=1.5)
        for _ in range(3):
            p.render(cam, readback=False)
        tiles.append(p.rgba())
    matplotlib.image.imsave(out / "brava_patterns_grid_stipple_hatch.png",
                            np.concatenate(tiles, axis=1))
print(f"wrote {out / 'frame_rotation_stipple.png'}"
      + (f" and {out / 'brava_patterns_grid_stipple_hatch.png'}" if brava.exists() else ""))
