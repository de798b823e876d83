"""Benchmark of the hybrid exact sphere tracer (S3) against VTK rendering tubes.

For the 1000- and 6000-edge liver samples and BraVa BH0002 (skipped if missing), at 512^2
and 1024^2: median of 10 frames while the camera rotates, kernel time (OpenCL events) and
wall time with the read-back of depth, segment and normal; in the same run VTK renders
tubes of the same tree (absolute radii, off screen, same size: ``plotter.render()`` +
screenshot). The machine's speed drifts (shared CPUs): every row also times a fixed
float16 arithmetic reference kernel between the frames (median), and prints each kernel
time as a ratio to it. Several tracer kernels are timed in the same run (default: the
hybrid sphere tracer ``grid`` and the default ``cast``, exact ray casting of per-tile bins;
their kernel time includes the per-frame binning / culling pass). Prints a table and writes
``benchmarks/results/bench_trace.json``.

    python benchmarks/bench_trace.py [--frames 10] [--sizes 512 1024] [--kernel grid cast]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import vesselvtk as vv
from vesselvtk.render.trace import Tracer
from vesselvtk.camera import default_camera

HERE = Path(__file__).resolve().parent
BRAVA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "brava" / "BH0002.CNG.swc"


def trees():
    out = [("liver 1000", vv.samples.liver_tree(n_edges=1000)),
           ("liver 6000", vv.samples.liver_tree(n_edges=6000))]
    if BRAVA.exists():
        out.append(("BraVa BH0002", vv.read_tree(BRAVA)))
    return out


def tube_mesh(tree):
    import pyvista as pv

    pts = np.asarray(tree.points, np.float64)
    par = np.asarray(tree.parents)
    e = np.flatnonzero(par >= 0)
    p = np.empty((2 * len(e), 3))
    p[0::2], p[1::2] = pts[par[e]], pts[e]
    r = np.empty(2 * len(e))
    r[0::2], r[1::2] = tree.radii[par[e]], tree.radii[e]
    lines = np.column_stack([np.full(len(e), 2), 2 * np.arange(len(e)),
                             2 * np.arange(len(e)) + 1]).ravel()
    poly = pv.PolyData(p, lines=lines)
    poly.point_data["radius"] = np.maximum(r, 1e-3)
    return poly.tube(scalars="radius", absolute=True, n_sides=12, capping=True)


def bench_vtk(mesh, bounds, size, frames):
    import pyvista as pv

    pl = pv.Plotter(off_screen=True, window_size=(size, size))
    pl.add_mesh(mesh, color="tomato")
    pl.show(auto_close=False)
    ts = []
    for k in range(frames + 1):
        cam = default_camera(bounds, (size, size), azimuth=6 * k, zoom=1.5)
        vc = pl.camera
        vc.position, vc.focal_point, vc.up = cam.position, cam.focal_point, cam.view_up
        t0 = time.perf_counter()
        pl.render()
        pl.screenshot(return_img=True)
        ts.append(1e3 * (time.perf_counter() - t0))
    pl.close()
    return float(np.median(ts[1:]))


_REF_SRC = """__kernel void ref(__global float16* o) {
    float16 a = (float16)(get_global_id(0) * 1e-3f), b = a;
    for (int i = 0; i < 2000; ++i) { a = a * b + 0.5f; b = b * a - 0.25f; }
    o[get_global_id(0)] = a + b; }"""


class Reference:
    """A fixed float16 arithmetic kernel (2 x 4096 x 2000 x 16 FMAs), timed between frames."""

    def __init__(self, runtime):
        import pyopencl as cl

        self.rt = runtime
        self.k = cl.Program(runtime.context, _REF_SRC).build().ref
        self.buf = cl.Buffer(runtime.context, cl.mem_flags.READ_WRITE, 64 * 4096)
        self.ms = []

    def __call__(self):
        ev = self.k(self.rt.queue, (4096,), None, self.buf)
        ev.wait()
        self.ms.append(1e-6 * (ev.profile.end - ev.profile.start))


def bench_trace(sdf, size, frames, kernel, ref=None):
    tr = Tracer(sdf, (size, size), kernel=kernel)
    kern, wall = [], []
    hits = 0
    for k in range(frames + 1):
        if ref is not None:
            ref()
        cam = default_camera(sdf.tree.surface_bounds, (size, size), azimuth=6 * k, zoom=1.5)
        t0 = time.perf_counter()
        tr.run(cam)
        a = tr.read(["depth", "segment", "normal"])
        wall.append(1e3 * (time.perf_counter() - t0))
        kern.append(tr.kernel_ms)
        hits = int((a["segment"] >= 0).sum())
    return float(np.median(kern[1:])), float(np.median(wall[1:])), hits


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--sizes", type=int, nargs="+", default=[512, 1024])
    ap.add_argument("--kernel", nargs="+", default=["grid", "cast"],
                    choices=["cast", "grid", "tile", "pixel"])
    ap.add_argument("--no-vtk", action="store_true")
    args = ap.parse_args(argv)
    rows = []
    print(f"{'tree':14s} {'edges':>6s} {'size':>5s} {'kernel':>6s} {'kernel ms':>10s} "
          f"{'wall ms':>8s} {'ref ms':>7s} {'k/ref':>6s} {'VTK tubes ms':>12s} {'hit px':>8s}")
    ref = None
    for name, tree in trees():
        sdf = vv.SkeletonSDF(tree, resolution=128)
        sdf.finish()
        if ref is None:
            ref = Reference(sdf.runtime)
        mesh = None if args.no_vtk else tube_mesh(tree)
        for size in args.sizes:
            res = {}
            ref.ms = []
            for kernel in args.kernel:
                res[kernel] = bench_trace(sdf, size, args.frames, kernel, ref)
            r = float(np.median(ref.ms))
            v = None if mesh is None else bench_vtk(mesh, tree.surface_bounds, size, args.frames)
            vs = "-" if v is None else f"{v:.1f}"
            for kernel, (k, w, hits) in res.items():
                rows.append(dict(tree=name, edges=int(tree.n_edges), size=size, kernel_ms=k,
                                 wall_ms=w, ref_ms=r, vtk_tubes_ms=v, hit_pixels=hits,
                                 kernel=kernel))
                print(f"{name:14s} {tree.n_edges:6d} {size:5d} {kernel:>6s} {k:10.1f} "
                      f"{w:8.1f} {r:7.2f} {k / r:6.2f} {vs:>12s} {hits:8d}", flush=True)
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    (out / "bench_trace.json").write_text(json.dumps(rows, indent=2))
    return rows


if __name__ == "__main__":
    main()
