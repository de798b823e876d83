"""Benchmark: pull-push depth reconstruction (S4) against IDW and a numpy pull-push.

Depth images: until the tracer exists, synthetic z-buffers of random spheres and capsules
(tubes) traced analytically in numpy through a :class:`vesselvtk.camera.Camera`, about 30 %
foreground. Reconstruction as in the seed's background pass: foreground w = 1, background
w = 0, B-spline push, k = 25 (``pull_h="mean"``, the variant where k matters).

Compared in the same run:

* OpenCL ``PullPush.run`` on device buffers (kernel time by events, wall time with finish),
  and the numpy API ``pull_push`` (wall, with the upload and read-back);
* ``pull_push_reference`` (numpy float64, the oracle);
* inverse-distance weighting (Shepard, power 2) over the k = 32 nearest foreground pixels by
  ``scipy.spatial.cKDTree`` (``workers=2``).

Median of 10 after one warm-up (IDW: median of 3, it takes seconds). Prints a table and writes
``benchmarks/results/bench_pullpush.json``.

Usage: ``python benchmarks/bench_pullpush.py [--quick]``
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from vesselvtk.testing import synthetic_depth


def idw_fill(depth, mask, k=32, power=2.0):
    """Shepard interpolation of the background from the k nearest foreground pixels."""
    from scipy.spatial import cKDTree

    fy, fx = np.nonzero(mask)
    by, bx = np.nonzero(~mask)
    tree = cKDTree(np.column_stack([fx, fy]).astype(np.float64))
    dist, idx = tree.query(np.column_stack([bx, by]).astype(np.float64), k=k, workers=2)
    wts = 1.0 / dist ** power
    vals = depth[fy, fx][idx]
    out = depth.copy()
    out[by, bx] = (wts * vals).sum(1) / wts.sum(1)
    return out


def _median_ms(fn, repeat):
    fn()  # warm-up
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t) * 1e3)
    return float(np.median(times))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="512^2 only, IDW once")
    ap.add_argument("--repeat", type=int, default=10)
    args = ap.parse_args(argv)

    import pyopencl as cl

    from vesselvtk.cl import get_runtime, profile_ms
    from vesselvtk.render.pyramid import PullPush, pull_push, pull_push_reference

    rt = get_runtime()
    sizes = [(512, 512)] if args.quick else [(512, 512), (1024, 1024), (1024, 768)]
    rows = []
    for width, height in sizes:
        depth, mask, _ = synthetic_depth(width, height)
        w = mask.astype(np.float32)
        g = np.where(mask, depth, 0.0).astype(np.float32)
        pp = PullPush((height, width), 1, k=25, push="bspline", pull_h="mean")
        mf = cl.mem_flags
        gb = cl.Buffer(rt.context, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=g)
        wb = cl.Buffer(rt.context, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=w)
        go = cl.Buffer(rt.context, mf.READ_WRITE, g.nbytes)
        wo = cl.Buffer(rt.context, mf.READ_WRITE, w.nbytes)
        pp.run(gb, wb, go, wo)
        kern, wall = [], []
        for _ in range(args.repeat):
            t = time.perf_counter()
            evs = pp.run(gb, wb, go, wo)
            wall.append((time.perf_counter() - t) * 1e3)
            kern.append(profile_ms(*evs))
        out = np.empty_like(g)
        cl.enqueue_copy(rt.queue, out, go)
        rt.queue.finish()
        kw = dict(k=25, push="bspline", pull_h="mean")
        api_ms = _median_ms(lambda: pull_push(g, w, **kw), args.repeat)
        ref_ms = _median_ms(lambda: pull_push_reference(g, w, **kw), max(3, args.repeat // 2))
        ref = pull_push_reference(g, w, **kw)[0]
        nrep = 1 if args.quick else 3
        idw_ms = _median_ms(lambda: idw_fill(depth, mask), nrep - 1) if nrep > 1 else None
        if idw_ms is None:
            t = time.perf_counter()
            idw_fill(depth, mask)
            idw_ms = (time.perf_counter() - t) * 1e3
        rows.append(dict(size=f"{width}x{height}", foreground=float(mask.mean()),
                         levels=len(pp.shapes), launches=2 * (len(pp.shapes) - 1),
                         cl_kernel_ms=float(np.median(kern)), cl_wall_ms=float(np.median(wall)),
                         cl_api_wall_ms=api_ms, numpy_ref_ms=ref_ms, idw_k32_ms=idw_ms,
                         max_rel_err_vs_ref=float(np.abs(out - ref).max() / np.abs(ref).max())))
    head = ("size", "fg", "CL kernel ms", "CL wall ms", "pull_push() ms", "numpy ref ms",
            "IDW k=32 ms", "rel err")
    print(f"device: {rt.description}")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in rows:
        print(f"| {r['size']} | {r['foreground']:.0%} | {r['cl_kernel_ms']:.2f} | "
              f"{r['cl_wall_ms']:.2f} | {r['cl_api_wall_ms']:.2f} | {r['numpy_ref_ms']:.1f} | "
              f"{r['idw_k32_ms']:.0f} | {r['max_rel_err_vs_ref']:.1e} |")
    res = Path(__file__).resolve().parent / "results"
    res.mkdir(exist_ok=True)
    (res / "bench_pullpush.json").write_text(json.dumps(
        dict(device=rt.description, machine=platform.platform(), repeat=args.repeat,
             setting="depth, w = mask, k = 25, bspline push, pull_h = mean", rows=rows),
        indent=2))


if __name__ == "__main__":
    main()
