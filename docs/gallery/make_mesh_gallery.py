"""The SDF's zero level set of the 1000-edge sample at resolution 128, exact and with the thin
vessels kept one voxel thick: python docs/gallery/make_mesh_gallery.py [OUT.png]"""

import sys
import warnings

import numpy as np
import pyvista as pv

import vesselvtk as vv

pv.OFF_SCREEN = True


def main(out="docs/gallery/sdf_mesh_thin_vessels.png"):
    tree = vv.samples.liver_tree(n_edges=1000)
    sdf = vv.SkeletonSDF(tree, resolution=128)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        exact = sdf.to_mesh()
    kept = sdf.to_mesh(min_radius="voxel")
    pl = pv.Plotter(off_screen=True, shape=(1, 2), window_size=(1200, 570), border=False)
    edges = np.flatnonzero(tree.parents >= 0)
    for col, (mesh, title) in enumerate(
            ((exact, "to_mesh(): the exact level set"),
             (kept, 'to_mesh(min_radius="voxel")'))):
        pl.subplot(0, col)
        pl.set_background("white")
        regions = mesh.connectivity().point_data["RegionId"].max() + 1
        missing = np.setdiff1d(edges, mesh.point_data["segment"]).size
        pl.add_mesh(mesh, scalars=np.asarray(mesh.point_data["segment"]) % 20, cmap="tab20",
                    smooth_shading=True, show_scalar_bar=False)
        pl.add_text(f"{title}\n{regions} connected pieces, {missing} of {edges.size} edges "
                    f"without a vertex", font_size=10, color="black")
        pl.camera_position = [(-150, -400, 170), (0, 5, 0), (0, 0, 1)]
        pl.camera.zoom(1.45)
    pl.screenshot(out)
    print(out, *(str(w.message) for w in caught))


if __name__ == "__main__":
    main(*sys.argv[1:])
