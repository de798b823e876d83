"""Frame benchmark (seed paper Table 1): S5 with l_p = 3 recycling while rotating, and S3, S4,
S5, shading and the whole frame of vesselvtk.render.frame.FramePipeline (1000-edge sample).

    python benchmarks/bench_frame.py [--sizes 512 1024] [--frames 10] [--no-sample]
                                     [--edges 1000] [--baseline DIR]

The whole frame runs twice: "default" is FramePipeline(sdf, size) as a user gets it (l_p and
the period chosen per frame by the pipeline), "lp=3" the paper's Table 1 setting with the
older default period (four periods around a median vessel), the setting a --baseline older
checkout ran. "(rgba depth segment)" rows read back only what an interactive view needs
(FramePipeline.VIEW_ARRAYS). S5 culls the background by default (ScreenSpaceParameterization
``cull_margin=16``): the default frame runs beside a twin pipeline with culling off on the same
cameras, whose S5 is the "S5 unculled" row, and the active fraction of the spans per level is
printed. ``--edges`` picks the sample tree's size (1000 or 6000 edges). The roofline table gives, for each S5 kernel of the default
frame, the bytes it moves and the operations it executes (S5_MODEL, counted from
kernels/ssp.cl), and the same for S3, S4 and the shading as whole stages (STAGE_MODEL; S3 by
the frame's tile-bin entries), against the copy bandwidth and the f16 throughput of pocl-facts.md, both
scaled by the reference kernel's achieved rate in the same run.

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


# -- roofline ---------------------------------------------------------------------------------
# The unloaded machine (pocl-facts.md): float16 arithmetic about 400 GFLOP/s, device copies about
# 24 GB/s, host to buffer and back 12 GB/s. The reference kernel's work: a = a * 0.999 + v;
# v = v + 1 -> 3 flops a lane, 16 lanes, 512 steps, 4096 work-items (0.25 ms at 400 GFLOP/s);
# its achieved rate in the same run shows how loaded the shared machine was.
REF_FLOP = 3 * 16 * 512 * 4096
PEAK_FLOPS, COPY_BPS, HOST_BPS = 400e9, 24e9, 12e9

# Bytes moved and operations executed per pixel of the level a kernel runs on (counted from
# kernels/ssp.cl: float planes read + written, 4 bytes each; flops of the lane arithmetic, a
# sine/cosine pair ~ 25, a reciprocal square root ~ 8). Per launch of one level; optimize is
# one red-black iteration (both colours, main + edge launches).
S5_MODEL = {
    "span_active": (2, 1),                   # FL of 3 spans twice a row, per span (culled levels)
    "load_inputs": (4 * (4 + 4), 6),         # pos, mask -> G p m
    "lift": (4 * (3 + 5 + 6), 110),          # G p (+ neighbours in cache), nrm, guide -> z, y
    "pull_geom": (4 * (4 * 10 + 10), 190),   # per coarse pixel: 4 children x 10 planes -> 10
    "edges": (4 * (9 + 12), 230),            # G p z y -> EA 12 planes; 4 omega + sincos
    "optimize": (4 * (1 + 12 + 4 + 4), 110),  # m, EA, S in, S out; 2 fields x 4 neighbours
    "push": (4 * (10 + 14 / 4 + 4), 470),    # G + coarse G, S (1/4) -> S; 8 targets w/ sincos
    "reproject": (4 * (10 + 14 + 5), 160),   # G, previous G + S gathered -> R
    "pull_phase": (4 * (4 * 15 + 5), 470),   # per coarse pixel: 4 children G + R -> R
    "init_top": (16, 1),
    "finish": (4 * (1 + 4 + 5 + 2), 40),     # G m, S, R -> (U, V); two atan2
}


# The other stages of the frame, per pixel of the image (bytes of the planes read and
# written at least once, 4 bytes each; lane flops counted from the kernels as above), with
# ``f`` the fraction of pixels on a vessel. S3 (Tracer kernel "cast", kernels/trace.cl and
# trace_grid.cl) is counted per entry of the tiles' segment bins instead: each entry is one
# 64-byte record and a 4-byte index read, and 16 lanes x (SC_RAY ~160 + SC_DIST ~52 + the
# bounding-sphere test, the closest-approach point and the selects ~100) flops, plus the
# G-buffer written (14 floats a pixel), the rays set up (~60 flops a pixel) and the binning
# (two passes over the segment records, ~30 flops an entry). Tiles whose bin exceeds
# BIN_MAX are sphere traced and not counted (none on the sample's views).
STAGE_MODEL = {
    # bg_prep 5 planes; pull16/push16 on (g, w) over the pyramid (x 4/3): pull reads 2
    # and writes 2/4, push reads 2 fine + 2/4 coarse and writes 2; bg_unproject reads
    # depth and segment, copies traced position/normal on hits (f), writes 6 planes.
    # Flops: 5 unprojections (~57 each) + gradient, cross, normalise (~65) a pixel.
    "S4 background": (lambda f: 4 * (5 + (2.5 + 4.5) * 4 / 3 + 2 + 6 * f + 6),
                      lambda f: 3 + 35 + 350),
    # gp_init_pull: depth (4 rows for 2), positions, normals + the contour's t01 (f),
    # 7 planes at 1/4; the 7-plane pyramid above level 1 (~19 B); gp_push_eigen:
    # positions, t01 (f), 7 coarse planes (cached), the field (2). Flops: Sobel ~20,
    # tensor ~40 on contours, push 4 neighbours x ~22, blend ~10, eigen ~40, pyramid ~37.
    "S4 guiding": (lambda f: 4 * (1 + 3 + 7 / 4 + 3 + 2) + 19 + 4 * (3 + 2 + 2) * f,
                   lambda f: 20 + 20 + 88 + 10 + 40 + 37 + 40 * f),
    # shade: segment, dmin, dmin_t on every pixel, normal, t, cmin, ctmin, UV, guide on
    # vessels, rgba written; flops: the ray (~20), lighting + contours (~60) and the
    # pattern (~120: four gradients, two square roots, the smooth steps) on vessels.
    "shade+pattern": (lambda f: 4 * (3 + 1) + 4 * (3 + 3 + 2 + 2) * f,
                      lambda f: 20 + 180 * f),
}
# Why a kernel (or stage) stays below 20 % of its roofline; printed under the table for each
# row below 20 % in the run.
BELOW_ROOFLINE = {
    "S3 trace (stage)": "the 16 lanes of a tile walk its bin one segment at a time (~10 a "
                        "tile): a gather by index, then SC_RAY's chain of 3 square roots and 2 "
                        "divisions and two ANY16 reductions with branches, latency-bound; the "
                        "binning's blocking read of the bin total is a host round trip",
    "S4 guiding (stage)": "seven launches down the pyramid to 1 px (launch-bound below 64^2) "
                          "and gp_push_eigen's per-lane gathers of 4 coarse neighbours x 7 "
                          "planes with a division each",
    "shade+pattern (stage)": "a scalar kernel (a pixel a work-item; its data-dependent branches "
                             "keep PoCL from vectorising): on a whole-tree view most pixels "
                             "are background, three loads and a store each",
    "push": "each work-item gathers 4 coarse pixels x 14 planes through lane shuffles: bound "
            "by shuffles, not by bytes or flops",
    "reproject": "lanes whose previous pixels are not one or two contiguous runs fall back to "
                 "16 scalar loads a plane: latency-bound gathers",
    "pull_phase": "4 children x 15 planes through even/odd lane shuffles",
    "pull_geom": "4 children x 10 planes through even/odd lane shuffles (as pull_phase)",
    "read-back all arrays": "not a kernel: 13.6 MB copied out of mapped buffers by the host",
    "init_top": "the 1-pixel top level: one launch and no work",
    "read-back rgba depth segment": "not a kernel: three small copies out of mapped buffers, "
                                    "call overhead against 3 MB",
}
S3_ENTRY_BYTES, S3_ENTRY_FLOPS = 68 + 2 * 4, 16 * 310 + 30
S3_PIXEL_BYTES, S3_PIXEL_FLOPS = 4 * 14, 60


def stage_roofline(stage, ms, n_pixels, hit_fraction, bin_entries=0, n_segments=0):
    """(bytes, flops) of one frame stage by STAGE_MODEL (S3: by its bin entries)."""
    if stage == "S3 trace":
        nb = S3_PIXEL_BYTES * n_pixels + S3_ENTRY_BYTES * bin_entries + 2 * 64 * n_segments
        fl = S3_PIXEL_FLOPS * n_pixels + S3_ENTRY_FLOPS * bin_entries
    else:
        b, f = STAGE_MODEL[stage]
        nb, fl = b(hit_fraction) * n_pixels, f(hit_fraction) * n_pixels
    return {"ms": ms, "bytes": nb, "flops": fl, "fraction": roofline(ms, nb, fl)}


def s5_launch_pixels(ssp, lp, coherent_iterations, active=None):
    """Pixels (padded rows) each S5 kernel touches in one coherent frame, summed over levels;
    ``active`` (the fraction of spans solved per level) scales the culled kernels' pixels."""
    from vesselvtk.render.ssp_reference import coherent_iteration_counts, level_iterations

    top = ssp.nlevels - 1
    lp = max(0, min(int(lp), top - 1))
    act = [1.0] * ssp.nlevels if active is None else list(active)
    npx = [ssp.pitch[lv] * hh * act[lv] for lv, (hh, _) in enumerate(ssp.shapes)]
    full = [ssp.pitch[lv] * hh for lv, (hh, _) in enumerate(ssp.shapes)]
    culled = sum(full[lv] for lv in range(len(ssp.cull_radii)))
    counts = coherent_iteration_counts(coherent_iterations)
    opt = sum(npx[lv] * (level_iterations(counts, lv, ssp.iterations) if lv < lp
                         else ssp.iterations) for lv in range(max(top, 1)))
    return {"load_inputs": full[0], "lift": full[0], "pull_geom": sum(full[1:]),
            "span_active": culled,
            "edges": sum(npx[:max(top, 1)]), "optimize": opt, "push": sum(npx[:top]),
            "reproject": npx[0], "pull_phase": sum(npx[1:lp + 1]), "init_top": npx[top],
            "finish": npx[0]}


def roofline(ms, nbytes, flops, bps=COPY_BPS):
    """Fraction of the roofline reached: max(bytes / bandwidth, flops / peak) / measured, with
    the unloaded machine's bandwidth and f16 throughput (pocl-facts.md). On a loaded machine
    (the reference kernel slower than REF_FLOP / PEAK_FLOPS = 0.25 ms) it is a lower bound."""
    t = max(nbytes / bps, flops / PEAK_FLOPS) * 1e3
    return t / ms if ms > 0 else float("nan")


_SDF = {}


def sample_sdf(n_edges):
    """The benchmark's sample tree and its 128^3 SDF (built once per tree size)."""
    import vesselvtk as vv

    if n_edges not in _SDF:
        _SDF[n_edges] = vv.SkeletonSDF(vv.samples.liver_tree(n_edges=n_edges), resolution=128)
    return _SDF[n_edges]


def bench_pipeline(size, frames, n_edges=1000, unculled_twin=False, **fp_kw):
    """Whole-frame medians; with ``unculled_twin`` a second pipeline with S5's culling off
    renders the same cameras interleaved (its S5 kernel times: "S5 unculled ...")."""
    from vesselvtk.render.frame import FramePipeline
    from vesselvtk.camera import orbit_camera

    sdf = sample_sdf(n_edges)
    fp = FramePipeline(sdf, size=(size, size), **fp_kw)
    twin = None
    if unculled_twin:
        twin = FramePipeline(sdf, size=(size, size), **fp_kw)
        twin.ssp.set_cull(None)
    times, refs, s5k, s5u, s5u_k, active, entries, hits = [], [], [], [], [], [], [], []
    for f in range(frames + 1):
        refs.append(reference_ms())
        cam = orbit_camera(sdf, (size, size), azimuth=f * 1.0)
        fp.render(cam)
        t0 = time.perf_counter()
        img = fp.read(FramePipeline.VIEW_ARRAYS)
        view_rb = (time.perf_counter() - t0) * 1e3
        hits.append(float(np.mean(np.asarray(img.point_data["segment"]) >= 0)))
        entries.append(getattr(fp.tracer, "bin_entries", 0))  # older checkouts: none
        if twin is not None:
            twin.render(cam)
        if f > 0:
            tm = dict(fp.timings)
            tm["read-back (rgba depth segment)"] = view_rb
            tm["frame (rgba depth segment)"] = tm["frame wall (device)"] + view_rb
            times.append(tm)
            s5k.append(fp.ssp.kernel_ms(by_kernel=True))
            active.append(fp.ssp.active_fraction())
            if twin is not None:
                s5u.append(twin.ssp.kernel_ms())
                s5u_k.append(twin.ssp.kernel_ms(by_kernel=True))
    out = {k: float(np.median([t[k] for t in times])) for k in times[0]}
    if twin is not None:
        out["S5 unculled (same cameras)"] = float(np.median(s5u))
        out["S5 culled / unculled"] = out["S5"] / out["S5 unculled (same cameras)"]
        out["s5_unculled_by_kernel"] = {
            name: float(np.median([k.get(name, 0.0) for k in s5u_k])) for name in s5u_k[0]}
    out["active"] = [float(a) for a in np.median(np.array(active), axis=0)]
    out["cull_margin"] = fp.ssp.cull_margin
    out["ref_ms"] = float(np.median(refs))
    cam = orbit_camera(sdf, (size, size))
    lp = fp.level_p(cam)
    out["lp"] = lp
    out["period_px"] = fp.period / cam.focal_footprint()
    pix = s5_launch_pixels(fp.ssp, lp, fp.ssp.coherent_iterations, out["active"])
    roof = {}
    n = size * size
    for stage in ("S3 trace", "S4 background", "S4 guiding", "shade+pattern"):
        roof[stage + " (stage)"] = stage_roofline(
            stage, out[stage], n, float(np.median(hits)), int(np.median(entries)),
            fp.sdf.n_segments)
    out["hit_fraction"] = float(np.median(hits))
    out["bin_entries"] = int(np.median(entries))
    for name in s5k[0]:
        ms = float(np.median([k.get(name, 0.0) for k in s5k]))
        nb, fl = S5_MODEL[name]
        roof[name] = {"ms": ms, "bytes": nb * pix[name], "flops": fl * pix[name],
                      "fraction": roofline(ms, nb * pix[name], fl * pix[name])}
    rb = {"all arrays": (out["read-back"], n * (4 + 12 + 12 + 4 + 8 + 8 + 4)),
          "rgba depth segment": (out["read-back (rgba depth segment)"], n * 12)}
    for k, (ms, nb) in rb.items():
        roof["read-back " + k] = {"ms": ms, "bytes": nb, "flops": 0,
                                  "fraction": roofline(ms, nb, 0, HOST_BPS)}
    out["roofline"] = roof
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
    ap.add_argument("--edges", type=int, default=1000, choices=(1000, 6000),
                    help="the sample tree's edges (vesselvtk.samples.liver_tree)")
    a = ap.parse_args(argv)
    base, base_ref = (None, None)
    if a.baseline:
        base, base_ref = run_baseline(a.baseline, a.sizes, a.frames, a.no_sample)
    res = {}
    for s in a.sizes:
        res[s] = {"S5 redblack": bench_s5(s, a.frames, "redblack"),
                  "S5 jacobi": bench_s5(s, a.frames, "jacobi")}
        if not a.no_sample:
            # the library's defaults (l_p and the period as the pipeline chooses them)
            res[s]["pipeline"] = bench_pipeline(s, a.frames, a.edges, unculled_twin=True)
            # the paper's Table 1 setting and the older default period, as the baseline ran
            import vesselvtk as vv
            r = np.asarray(vv.samples.liver_tree(n_edges=a.edges).radii, float)
            res[s]["pipeline lp3"] = bench_pipeline(s, a.frames, a.edges, lp=3,
                                                    period=2 * np.pi * np.median(r[r > 0]) / 4)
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
        skip = ("ref_ms", "roofline", "lp", "period_px", "active", "cull_margin",
                "s5_unculled_by_kernel", "hit_fraction", "bin_entries")
        for pipe, label in (("pipeline lp3", "lp=3"), ("pipeline", "default")):
            for k in res[a.sizes[0]][pipe]:
                if k in skip:
                    continue
                if k == "S5 culled / unculled":   # a ratio: no "x ref"
                    continue
                rows.append((f"frame {label} {k}",
                             {s: (res[s][pipe][k], res[s][pipe]["ref_ms"]) for s in a.sizes},
                             None if base is None or pipe != "pipeline lp3" else
                             {s: _old_stage(base[s], k, old_names) for s in a.sizes}))
    ref_line = {s: res[s]["S5 redblack"]["ref_ms"] for s in a.sizes}
    print(f"sample tree: {a.edges} edges")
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
                o = None if old is None else old[s]
                line += (f" {o:9.2f} {o / base_ref:6.1f}" if o is not None
                         else f" {'-':>9s} {'-':>6s}")
        print(line)
    if not a.no_sample:
        print("\nS5 background culling (default frame; margin "
              f"{res[a.sizes[0]]['pipeline']['cull_margin']} px): active spans per level, "
              "culled / unculled S5 kernel time on the same cameras")
        for s in a.sizes:
            p = res[s]["pipeline"]
            acts = " ".join(f"{100 * x:.0f}%" for x in p["active"][:5])
            print(f"  {s}^2: active {acts} ...; S5 {p['S5']:.2f} ms culled, "
                  f"{p['S5 unculled (same cameras)']:.2f} ms unculled, ratio "
                  f"{p['S5 culled / unculled']:.2f}")
        for s in a.sizes:
            p = res[s]["pipeline"]
            uk = p["s5_unculled_by_kernel"]
            print(f"\nS5 per kernel, {s}^2 default frame (ms; reference kernel "
                  f"{p['ref_ms']:.3f} ms): {'culled':>8s} {'unculled':>9s}")
            for name in list(p["roofline"]) + [n for n in uk if n not in p["roofline"]]:
                if name.startswith("read-back") or name.endswith("(stage)"):
                    continue
                c = p["roofline"].get(name, {}).get("ms", 0.0)
                print(f"  {name:32s} {c:8.2f} {uk.get(name, 0.0):9.2f}")
        for s in a.sizes:
            p = res[s]["pipeline"]
            print(f"\nroofline, {s}^2 frame with the defaults (l_p {p['lp']}, period "
                  f"{p['period_px']:.1f} px; reference kernel {p['ref_ms']:.3f} ms = "
                  f"{REF_FLOP / p['ref_ms'] / 1e6:.0f} GFLOP/s now, "
                  f"{PEAK_FLOPS / 1e9:.0f} unloaded; vessels on {100 * p['hit_fraction']:.0f} % "
                  f"of the pixels, {p['bin_entries']} S3 bin entries):")
            print(f"  {'kernel':32s} {'ms':>8s} {'MB':>8s} {'MFLOP':>8s} {'B/FLOP':>7s} "
                  f"{'of roofline':>11s}  (nominal rates; lower bounds under load)")
            for name, r in p["roofline"].items():
                bf = r["bytes"] / r["flops"] if r["flops"] else float("inf")
                print(f"  {name:32s} {r['ms']:8.2f} {r['bytes'] / 1e6:8.2f} "
                      f"{r['flops'] / 1e6:8.1f} {bf:7.2f} {100 * r['fraction']:10.0f} %")
            low = [n for n, r in p["roofline"].items() if r["fraction"] < 0.2]
            for name in low:
                print(f"  below 20 %, {name}: {BELOW_ROOFLINE.get(name, 'NO REASON WRITTEN')}")
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    res_json = {str(s): v for s, v in res.items()}
    if base is not None:
        res_json["baseline"] = {"path": str(a.baseline), "ref_ms": base_ref,
                                **{str(s): v for s, v in base.items()}}
    (out / "bench_frame.json").write_text(json.dumps(res_json, indent=2))


if __name__ == "__main__":
    main()
