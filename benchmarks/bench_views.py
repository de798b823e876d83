"""LinkedViews latency: a camera change to the updated window, and a click to both views
highlighted, beside VTK rendering the same tree as tubes in the same window, same run.

    python benchmarks/bench_views.py [--sizes 512 1024] [--frames 12] [--samples 1000 6000]

For each sample tree (the shipped 1000- and 6000-edge liver trees) and each view size S
(the window is 2S x S: the 3D view and the 2D view side by side, each S x S):

* rotate: the 3D camera turns 2 degrees a frame; each frame is timed from the camera change
  to the finished window (``vtkRenderWindow.Render`` + ``WaitForCompletion``): trace, S4, S5,
  pattern and shading on the device (FramePipeline, read-back included), the composite into
  the quad's textures (selection overlay, depth packing) and the OpenGL render of both views.
  Medians over the rotation; the stage columns are FramePipeline's event-profiled kernel
  times.
* click: ``select(edge)`` of a random visible edge to both views redrawn (no re-trace; select
  renders the window once itself).
* resize: the window set to three sizes it has not had (``plotter.window_size``) to the
  finished window: a new FramePipeline at the new view size, its first frame included.
* VTK tubes: the same tree as ``tube()`` surfaces (12 sides, radius from the tree) in the
  left renderer of a (1, 2) window of the same size with the 2D graph lines on the right,
  rotated the same way: the plain-VTK baseline.

The drift of the shared VM is tracked by the fixed reference kernel of bench_sdf.py (its
time in ms is printed per row). Writes benchmarks/results/bench_views.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _reference import reference_ms  # noqa: E402


def _finish(pl):
    rw = pl.render_window
    rw.Render()
    if hasattr(rw, "WaitForCompletion"):
        rw.WaitForCompletion()


def bench_linked(tree, size, frames, sdf):
    from vesselvtk.views import LinkedViews

    lv = LinkedViews(tree, size=(2 * size, size), off_screen=True, sdf=sdf,
                     pattern="stipple", pattern_where=tree.radii < np.median(tree.radii))
    cam = lv.plotter.renderers[0].GetActiveCamera()
    _finish(lv.plotter)  # first frame: buffers, kernels
    for _ in range(2):
        cam.Azimuth(2.0)
        _finish(lv.plotter)
    rows = []
    for _ in range(frames):
        t0 = time.perf_counter()
        cam.Azimuth(2.0)
        _finish(lv.plotter)
        total = (time.perf_counter() - t0) * 1e3
        tm = lv._fp.timings
        rows.append({"total": total, "trace+read": lv.timings["trace"],
                     "composite": lv.timings["composite"],
                     "S3": tm.get("S3 trace", np.nan),
                     "S4": tm.get("S4 background", 0) + tm.get("S4 guiding", 0),
                     "S5": tm.get("S5", np.nan), "shade": tm.get("shade+pattern", np.nan),
                     "GL": total - lv.timings["trace"] - lv.timings["composite"]})
    # clicks: visible edges of the last frame
    seg = lv._seg
    vis = np.unique(seg[seg >= 0])
    rng = np.random.default_rng(0)
    clicks = []
    for e in rng.choice(vis, size=min(frames, vis.size), replace=False):
        t0 = time.perf_counter()
        lv.select(int(e))   # redraws both views itself (one Render of the window)
        rw = lv.plotter.render_window
        if hasattr(rw, "WaitForCompletion"):
            rw.WaitForCompletion()
        clicks.append((time.perf_counter() - t0) * 1e3)
    resizes = []
    for dw, dh in ((37, 23), (-50, 11), (64, -9)):
        t0 = time.perf_counter()
        lv.plotter.window_size = (2 * size + dw, size + dh)
        _finish(lv.plotter)
        resizes.append((time.perf_counter() - t0) * 1e3)
    frames_traced = lv.frames
    lv.close()
    med = {k: float(np.median([r[k] for r in rows])) for k in rows[0]}
    med["click"] = float(np.median(clicks))
    med["resize"] = float(np.median(resizes))
    med["frames"] = frames_traced
    return med


def bench_tubes(tree, size, frames):
    import pyvista as pv

    from vesselvtk.layout import layout_tree

    poly = tree.to_polydata()
    if "Radius" not in poly.point_data:
        poly.point_data["Radius"] = np.asarray(tree.radii, float)
    tubes = poly.tube(scalars="Radius", absolute=True, n_sides=12, capping=True)
    pl = pv.Plotter(shape=(1, 2), window_size=(2 * size, size), off_screen=True)
    pl.subplot(0, 0)
    pl.add_mesh(tubes, color="#d06050", smooth_shading=True)
    pl.view_xz()
    pl.subplot(0, 1)
    pl.add_mesh(layout_tree(tree).to_polydata("radial"), scalars="rgb", rgb=True,
                line_width=3)
    pl.view_xy()
    pl.show(auto_close=False)
    cam = pl.renderers[0].GetActiveCamera()
    for _ in range(2):
        cam.Azimuth(2.0)
        _finish(pl)
    times = []
    for _ in range(frames):
        t0 = time.perf_counter()
        cam.Azimuth(2.0)
        pl.renderers[0].ResetCameraClippingRange()
        _finish(pl)
        times.append((time.perf_counter() - t0) * 1e3)
    n_tri = tubes.n_cells
    pl.close()
    return float(np.median(times)), n_tri


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[512, 1024])
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--samples", type=int, nargs="+", default=[1000, 6000])
    args = ap.parse_args(argv)

    import vesselvtk as vv
    from vesselvtk.samples import sample_path

    files = {1000: "liver_portal.swc", 6000: "liver_portal_6k.swc"}
    out = []
    head = (f"{'edges':>6} {'view':>5} | {'total':>7} {'S3':>6} {'S4':>6} {'S5':>6} "
            f"{'shade':>6} {'trace+rd':>8} {'compos':>6} {'GL':>6} | {'click':>6} {'resize':>7} | "
            f"{'VTK tubes':>9} {'ratio':>6} | {'ref':>5}")
    print(head)
    print("-" * len(head))
    for n in args.samples:
        tree = vv.read_tree(sample_path(files[n]))
        sdf = vv.SkeletonSDF(tree, resolution=128)
        for s in args.sizes:
            ref0 = reference_ms()
            m = bench_linked(tree, s, args.frames, sdf)
            tube_ms, n_tri = bench_tubes(tree, s, args.frames)
            ref = 0.5 * (ref0 + reference_ms())
            row = {"edges": tree.n_edges, "view": s, **m, "vtk_tubes": tube_ms,
                   "tube_triangles": n_tri, "reference_ms": ref}
            out.append(row)
            print(f"{tree.n_edges:>6} {s:>5} | {m['total']:7.1f} {m['S3']:6.1f} {m['S4']:6.1f} "
                  f"{m['S5']:6.1f} {m['shade']:6.1f} {m['trace+read']:8.1f} "
                  f"{m['composite']:6.1f} {m['GL']:6.1f} | {m['click']:6.1f} {m['resize']:7.1f} | "
                  f"{tube_ms:9.1f} {m['total'] / tube_ms:6.1f} | {ref:5.1f}", flush=True)
    print("ms, medians; total = camera change to the finished window; click = select() to "
          "both views redrawn; resize = a new window size to the finished window; ratio = "
          "total / VTK tubes")
    res = HERE / "results"
    res.mkdir(exist_ok=True)
    (res / "bench_views.json").write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
