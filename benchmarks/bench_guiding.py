"""Benchmark of the screen-space guiding field (seed section 3.5).

G-buffers traced from ``vesselvtk.samples.liver_tree(1000)`` (falls back to
``synthetic_depth`` if the tracer fails), background positions from the depth
reconstruction; then :class:`vesselvtk.render.guiding.GuidingField` on the device (wall time
of ``run`` with its finish, and event-profiled kernel time split into the tensor pass, the
pull-push and the eigenvector pass) against the numpy float64 reference
:func:`vesselvtk.render.guiding.guiding_field_reference` in the same run. Target (issue 5):
at most 10 ms at 1024^2 on two CPU cores.

Usage: python benchmarks/bench_guiding.py [--repeat N] [--sizes 512 1024]
Writes benchmarks/results/bench_guiding.json.
"""

import argparse
import json
import os
import time

import numpy as np

from vesselvtk.cl import get_runtime, profile_ms


def gbuffer(size):
    from vesselvtk.camera import Camera

    try:
        import vesselvtk as vv
        from vesselvtk.render.trace import trace

        tree = vv.samples.liver_tree(n_edges=1000)
        lo, hi = tree.points.min(0), tree.points.max(0)
        c = (lo + hi) / 2
        r = np.linalg.norm(hi - lo) / 2
        cam = Camera(position=tuple(c + np.array([0.0, -2.2 * r, 0.6 * r])),
                     focal_point=tuple(c), view_up=(0, 0, 1), view_angle=30.0,
                     clipping_range=(0.5 * r, 4.5 * r), size=(size, size))
        sdf = vv.SkeletonSDF(tree, resolution=128)
        g = trace(sdf, cam, size=(size, size))
        d = g.point_data["depth"].reshape(size, size).astype(float)
        m = g.point_data["mask"].reshape(size, size) > 0
        n = g.point_data["normal"].reshape(size, size, 3).astype(float)
        p = g.point_data["position"].reshape(size, size, 3).astype(float)
        src = "traced liver_tree(1000)"
    except Exception as err:  # pragma: no cover - tracer not available
        from vesselvtk.render.background import background_normals, unproject_depth
        from vesselvtk.testing import synthetic_depth
        d, m, cam = synthetic_depth(size, size)
        p = unproject_depth(d, cam)
        n = background_normals(p, cam)
        p = np.where(m[..., None], p, np.nan)
        src = f"synthetic_depth ({type(err).__name__})"
    return d, m, n, p, cam, src


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--sizes", type=int, nargs="+", default=[512, 1024])
    args = ap.parse_args()
    from vesselvtk.render.guiding import (GuidingField, _bbox_size, full_positions,
                                          guiding_field_reference)

    rt = get_runtime()
    rows = []
    impls = ("generic", "fused")
    for size in args.sizes:
        d, m, n, p, cam, src = gbuffer(size)
        bbox = _bbox_size(p, m)
        full = full_positions(d, m, p, cam)
        gfs = {impl: GuidingField((size, size), impl=impl) for impl in impls}
        bufs = [gfs["fused"].upload(np.nan_to_num(a)) for a in (d, n, full, m.astype(np.float32))]
        meas = {impl: [] for impl in impls}
        for gf in gfs.values():
            gf.run(*bufs, cam, bbox_size=bbox)  # warm-up (build)
        for _ in range(args.repeat):  # interleaved, so both see the same machine load
            for impl, gf in gfs.items():
                t0 = time.perf_counter()
                evs = gf.run(*bufs, cam, bbox_size=bbox)
                wall = (time.perf_counter() - t0) * 1e3
                meas[impl].append((wall, profile_ms(*evs), profile_ms(evs[0]),
                                   profile_ms(*evs[1:-1]), profile_ms(evs[-1]), len(evs)))
        t0 = time.perf_counter()
        ref = guiding_field_reference(d, n, full, m, cam, bbox_size=bbox)
        t_ref = (time.perf_counter() - t0) * 1e3
        for impl, gf in gfs.items():
            f = gf.read()
            c = np.abs(np.sum(f * ref, -1))
            ang = np.degrees(np.arccos(np.clip(c, 0, 1)))
            md = np.median(np.array(meas[impl]), axis=0)
            rows.append(dict(size=size, impl=impl, source=src, foreground=float(m.mean()),
                             launches=int(md[5]), opencl_wall_ms=float(md[0]),
                             opencl_kernel_ms=float(md[1]), tensor_ms=float(md[2]),
                             pullpush_ms=float(md[3]), eigen_ms=float(md[4]),
                             numpy_reference_ms=t_ref, speedup_vs_numpy=t_ref / float(md[0]),
                             angle_vs_reference_deg_median=float(np.median(ang)),
                             angle_vs_reference_deg_p999=float(np.percentile(ang, 99.9))))
    print(f"device: {rt.description}")
    print("generic: guide_init | PullPush(C=3, NPOS=3) | guide_eigen;  fused: init+pull0 | "
          "planar float16 levels | push0+eigen")
    hdr = ("size", "impl", "launches", "wall ms", "kernel ms", "tensor(+pull0)", "pull-push",
           "eigen(+push0)", "numpy ms", "speed-up", "angle med/99.9% deg")
    print("| " + " | ".join(hdr) + " |")
    print("|" + "---|" * len(hdr))
    for r in rows:
        print(f"| {r['size']}^2 | {r['impl']} | {r['launches']} | {r['opencl_wall_ms']:.1f} | "
              f"{r['opencl_kernel_ms']:.1f} | {r['tensor_ms']:.2f} | {r['pullpush_ms']:.2f} | "
              f"{r['eigen_ms']:.2f} | {r['numpy_reference_ms']:.0f} | "
              f"{r['speedup_vs_numpy']:.0f}x | {r['angle_vs_reference_deg_median']:.4f}/"
              f"{r['angle_vs_reference_deg_p999']:.3f} |")
    for size in args.sizes:
        g, f = (next(r for r in rows if r["size"] == size and r["impl"] == i) for i in impls)
        print(f"{size}^2: fused / generic wall = {f['opencl_wall_ms'] / g['opencl_wall_ms']:.3f} "
              f"(same run)")
    print(f"input: {rows[0]['source']}; target: <= 10 ms at 1024^2")
    out = os.path.join(os.path.dirname(__file__), "results", "bench_guiding.json")
    os.makedirs(os.path.dirname(out), exist_ok=True)
    with open(out, "w") as fh:
        json.dump(dict(device=rt.description, repeat=args.repeat, rows=rows), fh, indent=1)
    print(out)


if __name__ == "__main__":
    main()
