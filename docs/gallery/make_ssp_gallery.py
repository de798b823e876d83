"""SSP pattern gallery: grid / stipple / hatch on analytic tubes and on the 1000-edge sample.

    python docs/gallery/make_ssp_gallery.py [--out docs/gallery]
"""
import argparse
from pathlib import Path

import matplotlib.image
import numpy as np

from vesselvtk.testing import scene_camera, synthetic_gbuffer
from vesselvtk.render.patterns import pattern_ink
from vesselvtk.render.ssp import parameterize


def save(path, rgb):
    matplotlib.image.imsave(path, np.clip(rgb[::-1], 0, 1))   # row 0 at the bottom -> top


def synthetic(out, size=320):
    cam = scene_camera((size, size), azimuth=25.0, elevation=25.0)
    g = synthetic_gbuffer(cam, "cross")
    from vesselvtk.render.ssp import estimate_period
    per = estimate_period(g["position"], g["normal"], g["mask"], periods=10)
    U, V = parameterize(g["position"], g["normal"], g["mask"], g["guide"], per)
    view = -cam.direction
    lam = np.abs(np.nan_to_num(g["normal"]) @ view)
    b = np.where(g["mask"], 0.1 + 0.85 * lam, 1.0)
    for style in ("grid", "stipple", "hatch"):
        ink = pattern_ink(U, V, b, style=style, where=g["mask"], guide=g["guide"])
        base = np.where(g["mask"][..., None], np.array([0.95, 0.9, 0.85]), 1.0)
        save(out / f"ssp_{style}_cylinders.png", base * (1 - ink[..., None]))


def sample(out, size=384):
    import vesselvtk as vv
    from vesselvtk.render.frame import FramePipeline
    from vesselvtk.camera import orbit_camera

    sdf = vv.SkeletonSDF(vv.samples.liver_tree(n_edges=1000), resolution=128)
    for style in ("grid", "stipple", "hatch"):
        r = float(np.median(sdf.tree.radii[sdf.tree.radii > 0]))
        fp = FramePipeline(sdf, size=(size, size), pattern=style, period=2 * np.pi * r / 2)
        img = fp.render(orbit_camera(sdf, (size, size), azimuth=30.0, zoom=3.5))
        rgba = np.asarray(img.point_data["rgba"]).reshape(size, size, 4)
        a = rgba[..., 3:4] / 255.0
        save(out / f"ssp_{style}_sample.png", (rgba[..., :3] / 255.0) * a + (1 - a))


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent))
    a = ap.parse_args()
    out = Path(a.out)
    synthetic(out)
    sample(out)
