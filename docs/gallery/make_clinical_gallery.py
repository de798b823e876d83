"""The paper's clinical use: vessels near the largest tumour stippled (seed section 5).

python docs/gallery/make_clinical_gallery.py [OUT.png]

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

out = sys.argv[1] if len(sys.argv) > 1 else "docs/gallery/clinical_tumour_stipple.png"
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
near = np.asarray(risk["at_risk"], bool)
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
import matplotlib.image  # noqa: E402

matplotlib.image.imsave(out, rgba)
print(f"wrote {out}: {int(near.sum())} edges with the wall within 15 mm of the tumour "
      f"(nearest {float(np.min(risk['surface'])):.1f} mm)")
