"""Frame benchmark (seed paper Table 1): S5 with l_p = 3 recycling while rotating, and S3, S4,
S5, shading and the whole frame of vesselvtk.render.frame.FramePipeline (1000-edge sample).

    python benchmarks/bench_frame.py [--sizes 512 1024] [--frames 10] [--no-sample]
                                     [--baseline DIR]

S5 alone runs on an analytic G-buffer (two crossing cylinders) so it does not depend on the
other passes; times are OpenCL event-profiled kernel times (pitfall P10) and wall times of
run() with the inputs already on the device. The whole frame is device-resident: stage times
are event-profiled kernel times, "frame wall (device)" is enqueue + finish, "frame" adds the
read-back of every output image into a pyvista.ImageData. Medians over the frames.

The VM's speed drifts 2-3x: a fixed float16 reference kernel (the one of bench_sdf.py) is
timed in every measurement and each row's ratio to it is printed. ``--baseline DIR`` also
runs an older checkout's benchmarks/bench_frame.py in a subprocess (PYTHONPATH=DIR) in the
same invocation and prints its numbers beside these, with the reference kernel timed around
it. Writes benchmarks/results/bench_frame.json.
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

from _reference import reference_ms  # noqa: E402


def bench_s5(size, frames, schedule):
    import pyopencl as cl

    from vesselvtk.testing import scene_camera, synthetic_gbuffer
    from vesselvtk.render.ssp import ScreenSpaceParameterization, estimate_period

    ssp = None
    rows, refs = [], []
    for f in range(frames + 1):
        cam = scene_camera((size, size), azimuth=f * 1.0)
        g = synthetic_gbuffer(cam, "cross")
        if ssp is None:
            per = estimate_period(g["position"], g["normal"], g["mask"])
            ssp = ScreenSpaceParameterization((size, size), per, schedule=schedule)
            mf = cl.mem_flags
            ctx = ssp.rt.context
        bufs = [cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR,
                          hostbuf=np.ascontiguousarray(a, np.float32))
                for a in (g["position"], g["normal"], g["mask"], g["guide"])]
        refs.append(reference_ms())
        t0 = time.perf_counter()
        ssp.run(*bufs, view_projection=cam.view_projection, previous=f > 0, lp=3)
        wall = (time.perf_counter() - t0) * 1e3
        if f > 0:
            rows.append((ssp.kernel_ms(), wall))
    k, w = np.median(np.array(rows), axis=0)
    return {"kernel_ms": float(k), "wall_ms": float(w), "ref_ms": float(np.median(refs))}


def bench_pipeline(size, frames):
    import vesselvtk as vv
    from vesselvtk.render.frame import FramePipeline
    from vesselvtk.camera import orbit_camera

    tree = vv.samples.liver_tree(n_edges=1000)
    sdf = vv.SkeletonSDF(tree, resolution=128)
    fp = FramePipeline(sdf, size=(size, size), lp=3)  # the paper's Table 1 setting
    times, refs = [], []
    for f in range(frames + 1):
        refs.append(reference_ms())
        fp.render(orbit_camera(sdf, (size, size), azimuth=f * 1.0))
        if f > 0:
            times.append(fp.timings)
    out = {k: float(np.median([t[k] for t in times])) for k in times[0]}
    out["ref_ms"] = float(np.median(refs))
    return out


def run_baseline(path, sizes, frames, no_sample):
    """The older checkout's bench (its own JSON), with the reference kernel timed around it."""
    path = Path(path).resolve()
    before = reference_ms()
    env = dict(os.environ, PYTHONPATH=str(path))
    cmd = [sys.executable, str(path / "benchmarks" / "bench_frame.py"), "--sizes",
           *map(str, sizes), "--frames", str(frames)] + (["--no-sample"] if no_sample else [])
    subprocess.run(cmd, cwd=str(path), env=env, check=True, stdout=subprocess.DEVNULL)
    after = reference_ms()
    res = json.loads((path / "benchmarks" / "results" / "bench_frame.json").read_text())
    return {int(k): v for k, v in res.items()}, float(np.median([before, after]))


def _old_stage(res, key, old_names):
    """A baseline's pipeline stage under this version's name or its older one."""
    pipe = res.get("pipeline", {})
    return pipe.get(key, pipe.get(old_names.get(key, "-")))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[512, 1024])
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--no-sample", action="store_true", help="skip the whole-frame pipeline")
    ap.add_argument("--baseline", default=None, help="an older checkout to compare with")
    a = ap.parse_args(argv)
    base, base_ref = (None, None)
    if a.baseline:
        base, base_ref = run_baseline(a.baseline, a.sizes, a.frames, a.no_sample)
    res = {}
    for s in a.sizes:
        res[s] = {"S5 redblack": bench_s5(s, a.frames, "redblack"),
                  "S5 jacobi": bench_s5(s, a.frames, "jacobi")}
        if not a.no_sample:
            res[s]["pipeline"] = bench_pipeline(s, a.frames)
    rows = []
    for key in ("S5 redblack", "S5 jacobi"):
        for m in ("kernel_ms", "wall_ms"):
            rows.append((f"{key} {m}", {s: (res[s][key][m], res[s][key]["ref_ms"])
                                        for s in a.sizes},
                         None if base is None else {s: base[s].get(key, {}).get(m)
                                                    for s in a.sizes}))
    if not a.no_sample:
        old_names = {"S3 trace": "S3 trace", "S4 background": "S4 background",
                     "S4 guiding": "S4 guiding", "S5": "S5 kernels",
                     "shade+pattern": "shade+pattern", "frame": "frame"}
        for k in res[a.sizes[0]]["pipeline"]:
            if k == "ref_ms":
                continue
            rows.append((f"frame {k}", {s: (res[s]["pipeline"][k], res[s]["pipeline"]["ref_ms"])
                                        for s in a.sizes},
                         None if base is None else {s: _old_stage(base[s], k, old_names)
                                                    for s in a.sizes}))
    ref_line = {s: res[s]["S5 redblack"]["ref_ms"] for s in a.sizes}
    print(f"reference kernel: {', '.join(f'{ref_line[s]:.3f} ms ({s}^2 run)' for s in a.sizes)}"
          + ("" if base is None else f"; around the baseline run {base_ref:.3f} ms"))
    head = f"{'stage (ms; x ref = ms / reference kernel ms)':46s}"
    for s in a.sizes:
        head += f" {f'{s}^2':>9s} {'x ref':>6s}"
        if base is not None:
            head += f" {'before':>9s} {'x ref':>6s}"
    print(head)
    for name, vals, old in rows:
        line = f"{name:46s}"
        for s in a.sizes:
            v, r = vals[s]
            line += f" {v:9.2f} {v / r:6.1f}"
            if base is not None:
                o = old[s]
                line += (f" {o:9.2f} {o / base_ref:6.1f}" if o is not None
                         else f" {'-':>9s} {'-':>6s}")
        print(line)
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    res_json = {str(s): v for s, v in res.items()}
    if base is not None:
        res_json["baseline"] = {"path": str(a.baseline), "ref_ms": base_ref,
                                **{str(s): v for s, v in base.items()}}
    (out / "bench_frame.json").write_text(json.dumps(res_json, indent=2))


if __name__ == "__main__":
    main()
