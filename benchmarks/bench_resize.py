"""Resize benchmark: the first frame of ``FramePipeline(sdf, size)`` at sizes the process has
not drawn yet (a window resized by the user), and the frames after it.

    python benchmarks/bench_resize.py [--sizes 512x512 640x480 801x599 1000x700 333x777]
                                      [--frames 5] [--baseline DIR]

Each checkout runs in a subprocess with an empty PoCL kernel cache of its own
(``POCL_CACHE_DIR``), so the first size pays every compile and each later size shows what
a new size costs by itself: PoCL compiles a kernel anew for each work-group shape, and a
launch that leaves the local size to PoCL gets one that depends on the global size
(``vesselvtk.cl.nd_range`` fixes the shapes). 1000-edge liver sample, 128^3 SDF, the view
arrays (rgba depth segment) read back, orbiting 10 degrees a frame. ``--baseline DIR`` runs
an older checkout's copy of this measurement (this file, ``PYTHONPATH=DIR``) in the same
invocation. Writes benchmarks/results/bench_resize.json.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

from _reference import write_results  # noqa: E402


def measure(sizes, frames):
    """{size: (first frame s, median of the next frames ms)} in this process."""
    import vesselvtk as vv
    from vesselvtk.camera import orbit_camera
    from vesselvtk.render.frame import FramePipeline

    sdf = vv.SkeletonSDF(vv.samples.liver_tree(n_edges=1000), resolution=128)
    rows = {}
    for size in sizes:
        t0 = time.perf_counter()
        fp = FramePipeline(sdf, size=size)
        fp.render(orbit_camera(sdf, size), arrays=FramePipeline.VIEW_ARRAYS)
        first = time.perf_counter() - t0
        ts = []
        for i in range(1, frames + 1):
            cam = orbit_camera(sdf, size, azimuth=10.0 * i)
            t = time.perf_counter()
            fp.render(cam, arrays=FramePipeline.VIEW_ARRAYS)
            ts.append(1e3 * (time.perf_counter() - t))
        rows[f"{size[0]}x{size[1]}"] = (first, float(np.median(ts)))
    return rows


def run_checkout(path, sizes, frames):
    """:func:`measure` in a subprocess on ``path`` (a checkout) with an empty kernel cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, PYTHONPATH=str(Path(path).resolve()), POCL_CACHE_DIR=cache)
        res = subprocess.run([sys.executable, __file__, "--json-only", "--frames", str(frames),
                              "--sizes", *(f"{w}x{h}" for w, h in sizes)],
                             env=env, capture_output=True, text=True, cwd=ROOT)
    if res.returncode:
        print(f"{path}: failed: {res.stderr[-800:]}")
        return {}
    return json.loads(res.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="+", default=["512x512", "640x480", "801x599", "1000x700",
                                                   "333x777"])
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--baseline", default=None, help="an older checkout to compare with")
    ap.add_argument("--json-only", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    sizes = [tuple(int(v) for v in s.split("x")) for s in a.sizes]
    if a.json_only:
        print(json.dumps(measure(sizes, a.frames)))
        return
    rows = run_checkout(ROOT, sizes, a.frames)
    base = run_checkout(a.baseline, sizes, a.frames) if a.baseline else None
    checkouts = {"": rows, "base ": base} if base is not None else {"": rows}
    print(f"{'size (new to the process)':26s}" + "".join(
        f" | {tag}first frame s {tag}then ms" for tag in checkouts))
    for name in rows:
        print(f"{name:26s}" + "".join(
            f" | {res[name][0]:{len(tag) + 13}.2f} {res[name][1]:{len(tag) + 7}.1f}"
            if name in (res or {}) else " | -" for tag, res in checkouts.items()))
    write_results("bench_resize", {"rows": rows, "baseline": base})


if __name__ == "__main__":
    main()
