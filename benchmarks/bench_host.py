"""Host overhead of the one-shot entry points (issue 18): wall time of a user's call against
the device time of its kernels, at the sizes the other benchmarks use.

    python benchmarks/bench_host.py [--repeat 7] [--baseline DIR]

Rows: ``vv.pull_push`` at 1024^2 (float64 input, as numpy users pass it), ``vv.trace`` of the
6000-edge sample at 512^2, ``SkeletonSDF`` of the 1000-edge sample at 128^3, ``vv.mesh_sdf``
of the sample liver (5998 triangles) at 128 voxels along its longest axis,
``vv.convolution_surface`` of the 1000-edge sample at 128 (the seed's reference surface:
field, marching cubes and exact labels on the device, the segments' binning on the host), and
``FramePipeline.render`` of the 1000-edge sample at 512^2. Kernel time is event-profiled
(``kernel_ms`` / ``timings``); the target is wall <= 1.5 x kernels. ``--baseline DIR`` runs
the same measurements on an older checkout (``PYTHONPATH=DIR``, in a subprocess, same run)
and prints its figures beside these. Medians over the repeats. Writes
benchmarks/results/bench_host.json.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

from _reference import write_results  # noqa: E402


def measure(repeat):
    import vesselvtk as vv
    from vesselvtk.render import pyramid, trace as trace_mod
    try:
        from vesselvtk.camera import default_camera
    except ImportError:  # an older checkout
        from vesselvtk.render.view3d import default_camera

    rows = {}

    def timed(call, kernel_ms):
        call()
        walls, ks = [], []
        for _ in range(repeat):
            t0 = time.perf_counter()
            call()
            walls.append((time.perf_counter() - t0) * 1e3)
            ks.append(kernel_ms())
        return float(np.median(walls)), float(np.median(ks))

    rng = np.random.default_rng(0)
    v = rng.random((1024, 1024))
    w = (rng.random((1024, 1024)) > 0.9).astype(np.float64)
    vv.pull_push(v, w, k=25)
    pp = next(iter(pyramid._CACHE.values()))
    rows["pull_push 1024^2"] = timed(lambda: vv.pull_push(v, w, k=25), pp.kernel_ms)

    big = vv.read_tree(ROOT / "sample_trees" / "liver_portal_6k.swc")
    sdf6 = vv.SkeletonSDF(big, resolution=128)
    cam = default_camera(big.surface_bounds, (512, 512), zoom=1.5)
    vv.trace(sdf6, cam, size=(512, 512))
    tr = next(t for t in trace_mod._TRACERS.values() if t.sdf is sdf6)
    rows["trace 6000 edges 512^2"] = timed(lambda: vv.trace(sdf6, cam, size=(512, 512)),
                                           lambda: tr.kernel_ms)

    small = vv.read_tree(ROOT / "sample_trees" / "liver_portal.swc")
    last = {}

    def build():
        last["sdf"] = vv.SkeletonSDF(small, resolution=128)
        last["sdf"].finish()
    rows["SkeletonSDF 1000 edges 128^3"] = timed(build, lambda: last["sdf"].timings["total"])

    import pyvista as pv
    from vesselvtk.samples import sample_path
    from vesselvtk.triangle_sdf import MeshSDF
    liver = pv.read(sample_path("liver_surface.vtp"))

    def mesh_build():  # vv.mesh_sdf's body, keeping the build for its timings
        last["mesh"] = MeshSDF(liver, resolution=128)
        last["mesh"].volume
    rows["mesh_sdf liver 128^3"] = timed(mesh_build, lambda: last["mesh"].timings["total"])

    conv = {}
    rows["convolution_surface 1000 edges 128"] = timed(
        lambda: vv.convolution_surface(small, resolution=128, timings=conv),
        lambda: conv.get("kernels_ms", conv["kernel_ms"]))  # (older code: the field only)

    sdf1 = vv.SkeletonSDF(small, resolution=128)
    fp = vv.FramePipeline(sdf1, size=(512, 512))
    cam1 = default_camera(small.surface_bounds, (512, 512), zoom=1.5)
    rows["FramePipeline.render 1000 edges 512^2"] = timed(
        lambda: fp.render(cam1), lambda: fp.timings["kernels (sum)"])
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--baseline", default=None, help="an older checkout to compare with")
    ap.add_argument("--json-only", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    rows = measure(a.repeat)
    if a.json_only:
        print(json.dumps(rows))
        return
    base = None
    if a.baseline:
        env = dict(os.environ, PYTHONPATH=str(Path(a.baseline).resolve()))
        res = subprocess.run([sys.executable, __file__, "--json-only", "--repeat", str(a.repeat)],
                             env=env, capture_output=True, text=True, cwd=ROOT)
        base = json.loads(res.stdout.strip().splitlines()[-1]) if res.returncode == 0 else {}
        if res.returncode:
            print(f"baseline failed: {res.stderr[-500:]}")
    head = f"{'entry point':40s} {'wall ms':>8s} {'kern ms':>8s} {'wall/k':>7s}"
    if base is not None:
        head += f" | {'base wall':>9s} {'base k':>7s} {'wall/k':>7s}"
    print(head)
    for name, (wall, k) in rows.items():
        line = f"{name:40s} {wall:8.1f} {k:8.1f} {wall / k:7.2f}"
        if base is not None and name in base:
            bw, bk = base[name]
            line += f" | {bw:9.1f} {bk:7.1f} {bw / bk:7.2f}"
        print(line)
    write_results("bench_host", {"rows": rows, "baseline": base})


if __name__ == "__main__":
    main()
