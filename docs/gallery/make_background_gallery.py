"""Seed Fig. 5 analogue: background reconstruction with k = 1 and k = 25 side by side.

Synthetic depth image (analytic spheres and capsules; the tracer's G-buffer stands in later),
pull-push of the depth (B-spline push, pull h = 1/|A-|), chromadepth + isolines + shading.

Usage: python docs/gallery/make_background_gallery.py [OUT.png]
"""

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vesselvtk.render.background import shade_background  # noqa: E402
from vesselvtk.testing import synthetic_depth  # noqa: E402

out = sys.argv[1] if len(sys.argv) > 1 else "docs/gallery/background_k1_vs_k25.png"
depth, mask, cam = synthetic_depth(480, 360, n_spheres=5, n_tubes=6, seed=3)
fig, axes = plt.subplots(1, 2, figsize=(12, 4.8), dpi=100)
for ax, k in zip(axes, (1.0, 25.0)):
    ax.imshow(shade_background(depth, mask, cam, k=k), origin="lower")  # row 0 at the bottom
    ax.set_title(f"k = {k:g}")
    ax.axis("off")
fig.tight_layout()
fig.savefig(out)
print(out)
