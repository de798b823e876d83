"""The paper's clinical use: vessels near the largest tumour stippled (seed section 5), and
Fig. 11 (both halves): the tumour coloured by its nearest vessel, the carved liver.

python docs/gallery/make_clinical_gallery.py [OUT.png] [--fig11-only]

Also (not with ``--fig11-only``) the risk views of Figs. 2 (right), 10 and 12 in the linked
window, ``views_demo_tumour.png``, ``views_demo_path.png``, ``views_demo_focus.png`` (the
scenarios of ``vesselvtk demo``; ``make_views_gallery.py`` writes the same three).

Fig. 11 left (``clinical_fig11_transfer.png``): the largest sample tumour coloured by the
layout colour of its nearest vessel edge (:func:`vesselvtk.transfer`, exact
closest-segment look-up), beside the nearby vessels in the same colours, and the same
tumour coloured by the nearest vessel's radius. Fig. 11 right
(``clinical_fig11_carve.png``): :class:`vesselvtk.Scene` of the tree, the liver (a mesh SDF
on the vessels' grid) carved by a ball around the largest tumour, and the tumour, traced
directly (kernels/scene.cl): the liver a solid, the vessels exposed inside the cut, the
cut face darker. ``clinical_fig11_frame.png``: the same Scene through
:class:`vesselvtk.render.frame.FramePipeline` (S3 the scene's device trace, then S4, S5 and
the device shading), the vessels within 15 mm of the tumour stippled.

Traces the shipped 1000-edge liver sample through the device frame pipeline (S3-S5) with
the camera framing a 90 mm box around the largest sample tumour; edges whose vessel wall is
closer than 15 mm to the tumour's mesh (:func:`vesselvtk.analysis.at_risk`) carry the
stipple pattern, the rest stays plain, all coloured by the
layout's HSV colours (the same as the 2D view). The tumours (translucent, the largest dark
red) and the access path are VTK meshes composited by depth
(:func:`vesselvtk.render.composite.composite_meshes`).
"""

import sys

import numpy as np

import vesselvtk as vv
from vesselvtk.analysis import at_risk
from vesselvtk.render.ssp import screen_period
from vesselvtk.render.composite import composite_meshes
from vesselvtk.render.frame import FramePipeline
from vesselvtk.render.shading import edge_colors
from vesselvtk.camera import default_camera
from vesselvtk.samples import sample_path, tumour_spheres

args = [a for a in sys.argv[1:] if not a.startswith("--")]
out = args[0] if args else "docs/gallery/clinical_tumour_stipple.png"
fig11_only = "--fig11-only" in sys.argv
tree = vv.read_tree(sample_path("liver_portal.swc"))
centres, radii = tumour_spheres(0)
centre, radius = np.asarray(centres[0], float), float(radii[0])
sdf = vv.SkeletonSDF(tree, resolution=192)
box = np.ravel(np.column_stack([centre - radius - 25.0, centre + radius + 25.0]))
size = (640, 640)
cam = default_camera(box, size, elevation=20.0)
scene = vv.samples.liver_scene(0)
tumours, liver = scene["tumours"], scene["liver"]
risk = at_risk(tree, surfaces=tumours[:1], margin=15.0)
import matplotlib.image  # noqa: E402
from pathlib import Path  # noqa: E402

folder = Path(out).parent
layout_colors = edge_colors(tree, "layout")

# -- Fig. 11 left: the tumour coloured by its nearest vessel (transfer) ------------------
import pyvista as pv  # noqa: E402

colored = vv.transfer(tumours[0], sdf, values="radius")
seg = np.asarray(colored.point_data["segment"])
colored.point_data["nearest vessel"] = (layout_colors[seg] * 255).astype(np.uint8)
# the vessels within 30 mm of the tumour's centre as tubes of their true radius
lines = tree.to_polydata()
mid = 0.5 * (tree.points[tree.parents[tree.edge_ids]] + tree.points[tree.edge_ids])
close = np.linalg.norm(mid - centre, axis=1) < radius + 30.0
lines = lines.extract_cells(np.flatnonzero(close)).extract_surface(algorithm="dataset_surface")
near_vessels = lines.tube(scalars="Radius", absolute=True, n_sides=12, capping=True)
near_vessels.cell_data["rgb"] = (layout_colors[np.asarray(
    near_vessels.cell_data["segment"])] * 255).astype(np.uint8)
pl = pv.Plotter(off_screen=True, window_size=(1200, 600), shape=(1, 2), border=False)
pl.set_background("white")
for col, (label, kw) in enumerate((("nearest vessel (layout colour)",
                                    dict(scalars="nearest vessel", rgb=True)),
                                   ("nearest vessel radius (mm)",
                                    dict(scalars="radius", cmap="viridis")))):
    pl.subplot(0, col)
    pl.add_mesh(colored.copy(), smooth_shading=True, show_scalar_bar=col == 1,
                scalar_bar_args=dict(title=label, color="black"), **kw)
    pl.add_mesh(near_vessels, scalars="rgb", rgb=True, preference="cell", smooth_shading=True)
    pl.add_text(label, font_size=10, color="black")
    pl.camera_position = [tuple(centre + np.array([-1.0, -1.6, 0.8]) * 3.2 * radius),
                          tuple(centre), (0, 0, 1)]
    pl.camera.zoom(1.15)
left = folder / "clinical_fig11_transfer.png"
pl.screenshot(str(left))
pl.close()
print(f"wrote {left}: the tumour's {colored.n_points} points take {len(np.unique(seg))} "
      f"nearest edges (distance {float(colored.point_data['distance'].min()):.1f} to "
      f"{float(colored.point_data['distance'].max()):.1f} mm)")

# -- Fig. 11 right: the liver carved around the tumour, vessels exposed -------------------
cut = vv.carve.sphere(centre, radius + 22.0)
# a vessel grid that covers the whole liver, so the organ is not clipped by the box
sdf_liver = vv.SkeletonSDF(tree, resolution=192, bounds=liver.bounds, padding=4.0)
carved = vv.Scene(sdf_liver, organ=liver, carve=cut, parts=tumours[:1])
lv = np.asarray(liver.points, float)
outward = lv[np.argmin(np.linalg.norm(lv - centre, axis=1))] - centre
outward /= np.linalg.norm(outward)
from vesselvtk.camera import Camera  # noqa: E402

cam11 = Camera(position=tuple(centre + outward * 260.0 + np.array([0, 0, 60.0])),
               focal_point=tuple(centre), view_up=(0, 0, 1), view_angle=30.0,
               clipping_range=(50.0, 700.0), size=(700, 700))
rgba11 = carved.render(cam11, (700, 700), colors=layout_colors)
right = folder / "clinical_fig11_carve.png"
matplotlib.image.imsave(right, rgba11)
print(f"wrote {right}: traced in {carved.kernel_ms:.0f} ms (kernel)")

# -- Fig. 11 right through the frame pipeline: the same Scene, S3-S5 on the device ---------
near = np.asarray(risk["at_risk"], bool)
fp11 = FramePipeline(carved, size=(700, 700), pattern="stipple", pattern_where=near,
                     colors=layout_colors, silhouette=1.5)
fp11.render(cam11, arrays=FramePipeline.VIEW_ARRAYS)
frame11 = folder / "clinical_fig11_frame.png"
matplotlib.image.imsave(frame11, fp11.rgba())
print(f"wrote {frame11}: FramePipeline(Scene) frame {fp11.timings['frame']:.0f} ms "
      f"(S3 {fp11.timings['S3 trace']:.0f} ms), stipple on {int(near.sum())} edges")
if fig11_only:
    raise SystemExit(0)
fp = FramePipeline(sdf, size=size, pattern="stipple", pattern_where=near,
                   colors=edge_colors(tree, "layout"), silhouette=1.5,
                   period=screen_period(cam, tree, min_pixels=7.0))
img = fp.render(cam)
mask = np.asarray(img.point_data["mask"]).reshape(size[1], size[0]) > 0
# the pipeline's depth is filled in the background by pull-push (S4): keep the vessels' only
depth = np.where(mask, np.asarray(img.point_data["depth"]).reshape(size[1], size[0]), 1.0)
meshes = [(tumours[0], "#b22222", 0.55), *[(t, "#e9967a", 0.55) for t in tumours[1:]],
          (scene["access_path"].tube(radius=1.0), "black", 1.0)]
rgba = composite_meshes(fp.rgba(), depth, cam, meshes)

matplotlib.image.imsave(out, rgba)
print(f"wrote {out}: {int(near.sum())} edges with the wall within 15 mm of the tumour "
      f"(nearest {float(np.min(risk['surface'])):.1f} mm)")

# -- Figs. 2 (right), 10, 12: the risk views in the linked window (vesselvtk demo's scenarios)
from vesselvtk.cli.demo import demo_views  # noqa: E402

for scenario, fig in (("tumour", "Fig. 2 right"), ("path", "Fig. 10"), ("focus", "Fig. 12")):
    lv = demo_views(scenario, off_screen=True)
    lv.screenshot(folder / f"views_demo_{scenario}.png")
    lv.close()
    print(f"wrote {folder / f'views_demo_{scenario}.png'} ({fig})")
