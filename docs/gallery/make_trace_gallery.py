"""Gallery of the hybrid exact sphere tracer (S3): 1000-edge liver sample and BraVa BH0002.

    python docs/gallery/make_trace_gallery.py [OUT_DIR]
"""
import sys
from pathlib import Path

import vesselvtk as vv
from vesselvtk.render.view3d import render_png

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent
brava = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "brava" / "BH0002.CNG.swc"
liver = vv.SkeletonSDF(vv.read_tree(vv.samples.sample_path("liver_portal.swc")), resolution=128)
render_png(liver, out / "trace_liver_lit.png", 512, zoom=1.6, color_by="layout", silhouette=0)
render_png(liver, out / "trace_liver_silhouette.png", 512, zoom=1.6, azimuth=40, elevation=15,
           color_by="radius", silhouette=2.0)
render_png(liver, out / "trace_liver_shadows_contours.png", 512, zoom=1.6, azimuth=40,
           elevation=15, color_by="layout", silhouette=2.0, contours=True, depth_shadows=True)
if brava.exists():
    b = vv.SkeletonSDF(vv.read_tree(brava), resolution=128)
    render_png(b, out / "trace_brava_lit.png", 512, zoom=1.5, elevation=-90,
               color_by="strahler", silhouette=0)
    render_png(b, out / "trace_brava_silhouette.png", 512, zoom=1.5, elevation=-90,
               color_by="layout", silhouette=2.0, depth_shadows=True)
