"""Cost curves to 10^6 edges (issue 15): every stage against the tree size, and the SDF
against the voxel count, with log-log exponents.

    python benchmarks/bench_scale.py [--edges 1000 10000 100000 1000000]
                                     [--resolutions 128 256 512] [--trace-size 1024]
                                     [--frame-size 512] [--limit 900] [--skip-voxels N]
                                     [--dask-spacing H --dask-brick 128 --dask-workers 2]

Per edge count (each in its own subprocess, killed after ``--limit`` seconds; what it had
finished is kept): the tree made by ``vv.samples.large_liver_tree(n)`` (generate), written
and read back as SWC (load: ``read_tree``, which validates), ``layout_tree`` (layout),
``SkeletonSDF`` at each resolution (wall time of build + finish), ``trace`` (cast kernel)
at ``trace-size``^2 on the 256^3 volume, and one ``FramePipeline`` frame S3-S5 at
``frame-size``^2 (the second frame, kernel times). Peak host memory is the largest RSS a
10 ms sampler saw during the stage, less the RSS before it; "device" memory is
``SkeletonSDF.memory_estimate()`` (on the PoCL CPU device the buffers are host memory, and
included in the RSS). SDF builds whose voxel count exceeds ``--skip-voxels`` are skipped.

Then: a table, and per stage the exponent ``k`` of ``time ~ edges^k`` (least squares on
log-log over the edge counts that ran), and of the SDF build ``time ~ voxels^k`` at the
largest tree built at every resolution. ``--dask-spacing`` also builds that tree's volume
through ``vesselvtk.distributed.build_sdf`` on a LocalCluster and reports it. Wall times on
a shared 2-core VM: compare exponents and ratios within one run, not absolute times across
runs. Writes benchmarks/results/bench_scale.json.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def _rss():
    with open("/proc/self/status", encoding="ascii") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    return 0


class _Peak:
    """Largest RSS during a ``with`` block, sampled every 10 ms, less the RSS before."""

    def __enter__(self):
        self.base = _rss()
        self.peak = self.base
        self._stop = threading.Event()

        def run():
            while not self._stop.wait(0.01):
                self.peak = max(self.peak, _rss())
        self._t = threading.Thread(target=run, daemon=True)
        self._t.start()
        self.t0 = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.seconds = time.perf_counter() - self.t0
        self._stop.set()
        self._t.join()
        self.peak = max(self.peak, _rss())
        self.mib = (self.peak - self.base) / 2**20


def one(n, args, out_path):
    """All stages for one edge count; the JSON is rewritten after every stage."""
    import vesselvtk as vv
    from vesselvtk.camera import default_camera
    from vesselvtk.render.frame import FramePipeline

    res = {"edges": n, "stages": {}}
    # compile the kernels first: one program per -DMAXN (the resolution's cell count)
    tiny = vv.VesselTree([[0, 0, 0], [10, 0, 0], [10, 10, 0]], [1.0, 0.8, 0.5], [-1, 0, 1])
    for r in args.resolutions:
        vv.SkeletonSDF(tiny, resolution=r).finish()

    def keep(name, peak, **extra):
        res["stages"][name] = {"s": peak.seconds, "host_mib": peak.mib, **extra}
        Path(out_path).write_text(json.dumps(res))

    with _Peak() as p:
        tree = vv.samples.large_liver_tree(n)
    keep("generate", p)
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "t.swc"
        vv.write_tree(tree, f)
        with _Peak() as p:
            tree = vv.read_tree(f)
        keep("load", p, bytes=f.stat().st_size)
    with _Peak() as p:
        vv.layout_tree(tree)
    keep("layout", p)
    sdf256 = None
    for r in args.resolutions:
        if r ** 3 > args.skip_voxels:
            continue
        with _Peak() as p:
            sdf = vv.SkeletonSDF(tree, resolution=r).finish()
        keep(f"sdf{r}", p, voxels=sdf.n_voxels, device_mib=sdf.memory_estimate() / 2**20,
             kernel_ms=sdf.timings["total"], list_entries=int(sdf.n_list_entries))
        if r == 256 or sdf256 is None:
            sdf256 = sdf
        else:
            del sdf
    if sdf256 is None:
        return res
    size = args.trace_size
    cam = default_camera(sdf256.bounds, (size, size), azimuth=30.0, elevation=20.0)
    vv.trace(sdf256, cam, size=(size, size))  # warm up (kernel build)
    with _Peak() as p:
        vv.trace(sdf256, cam, size=(size, size))
    keep("trace", p, volume=list(sdf256.dims))
    fs = args.frame_size
    fp = FramePipeline(sdf256, size=(fs, fs), lp=3)
    cam = default_camera(sdf256.bounds, (fs, fs), azimuth=30.0, elevation=20.0)
    fp.render(cam)
    fp.render(default_camera(sdf256.bounds, (fs, fs), azimuth=30.5, elevation=20.0))
    with _Peak() as p:
        fp.render(default_camera(sdf256.bounds, (fs, fs), azimuth=31.0, elevation=20.0))
    t = fp.timings
    keep("frame", p, kernel_ms={k: float(v) for k, v in t.items()})
    return res


def dask_run(n, spacing, brick, workers):
    import vesselvtk as vv
    from vesselvtk.distributed import build_sdf

    tree = vv.samples.large_liver_tree(n)
    with tempfile.TemporaryDirectory() as tmp:
        vol = build_sdf(tree, spacing=spacing, brick=brick, store=Path(tmp) / "v.zarr",
                        n_workers=workers)
        nx, ny, nz = vol.dims
        return {"edges": n, "spacing": spacing, "dims": [nx, ny, nz], "voxels": nx * ny * nz,
                "bricks": len(vol.report), "empty": sum(not r["kernel"] for r in vol.report),
                "workers": workers, "brick": brick, "s": vol.seconds}


def fit(xs, ys):
    xs, ys = np.asarray(xs, float), np.asarray(ys, float)
    ok = (xs > 0) & (ys > 0)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(xs[ok]), np.log(ys[ok]), 1)[0])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--edges", type=int, nargs="+", default=[1000, 10000, 100000, 1000000])
    ap.add_argument("--resolutions", type=int, nargs="+", default=[128, 256, 512])
    ap.add_argument("--trace-size", type=int, default=1024)
    ap.add_argument("--frame-size", type=int, default=512)
    ap.add_argument("--limit", type=float, default=900.0, help="seconds per edge count")
    ap.add_argument("--skip-voxels", type=float, default=float("inf"))
    ap.add_argument("--dask-spacing", type=float)
    ap.add_argument("--dask-edges", type=int)
    ap.add_argument("--dask-brick", type=int, default=128)
    ap.add_argument("--dask-workers", type=int, default=2)
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one is not None:
        one(args.one, args, args.out)
        return 0
    results = []
    for n in args.edges:
        with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as fh:
            out = fh.name
        cmd = [sys.executable, __file__, "--one", str(n), "--out", out, "--resolutions",
               *map(str, args.resolutions), "--trace-size", str(args.trace_size),
               "--frame-size", str(args.frame_size), "--skip-voxels", str(args.skip_voxels)]
        t0 = time.perf_counter()
        try:
            subprocess.run(cmd, timeout=args.limit, check=False)
            timed_out = False
        except subprocess.TimeoutExpired:
            timed_out = True
        try:
            r = json.loads(Path(out).read_text())
        except (OSError, ValueError):
            r = {"edges": n, "stages": {}}
        os.unlink(out)
        r["timed_out"] = timed_out
        r["wall"] = time.perf_counter() - t0
        results.append(r)
        done = ", ".join(f"{k} {v['s']:.3g}s" for k, v in r["stages"].items())
        print(f"{n} edges: {done}{' (TIMED OUT)' if timed_out else ''}", flush=True)
    stages = []
    for r in results:
        for k in r["stages"]:
            if k not in stages:
                stages.append(k)
    print()
    print("stage       " + "".join(f"{r['edges']:>12}" for r in results) + "   exponent (edges)")
    exps = {}
    for k in stages:
        xs = [r["edges"] for r in results if k in r["stages"]]
        ys = [r["stages"][k]["s"] for r in results if k in r["stages"]]
        exps[k] = fit(xs, ys)
        row = "".join(f"{r['stages'][k]['s']:>11.3g}s" if k in r["stages"] else f"{'-':>12}"
                      for r in results)
        print(f"{k:<12}{row}   {exps[k]:.2f}")
    print("host MiB    (peak RSS growth per stage)")
    for k in stages:
        row = "".join(f"{r['stages'][k]['host_mib']:>12.0f}" if k in r["stages"] else f"{'-':>12}"
                      for r in results)
        print(f"  {k:<10}{row}")
    sdf_keys = [k for k in stages if k.startswith("sdf")]
    vox = {}
    full = [r for r in results if all(k in r["stages"] for k in sdf_keys)]
    if full and len(sdf_keys) > 1:
        r = full[-1]
        xs = [r["stages"][k]["voxels"] for k in sdf_keys]
        ys = [r["stages"][k]["s"] for k in sdf_keys]
        vox = {"edges": r["edges"], "exponent": fit(xs, ys), "voxels": xs, "s": ys}
        print(f"SDF build vs voxels at {r['edges']} edges: exponent {vox['exponent']:.2f} "
              f"({', '.join(f'{x:,} vox {y:.3g}s' for x, y in zip(xs, ys))})")
    dask = None
    if args.dask_spacing:
        n = args.dask_edges or max(r["edges"] for r in results)
        dask = dask_run(n, args.dask_spacing, args.dask_brick, args.dask_workers)
        print(f"dask: {dask['edges']} edges, spacing {dask['spacing']}, dims {dask['dims']} "
              f"({dask['voxels']:,} voxels), {dask['bricks']} bricks of {dask['brick']} "
              f"({dask['empty']} empty), {dask['workers']} workers: {dask['s']:.1f} s")
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    (out / "bench_scale.json").write_text(json.dumps(
        {"results": results, "exponents_edges": exps, "sdf_voxels": vox, "dask": dask},
        indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
