"""Convolution surface (Oeltze & Preim) against the SDF build, as in the seed's section 5.

The seed (Lichtenberg et al., VCBM 2019, section 5 / Fig. 7) quotes ~2.5 s for a convolution
surface of a 6000-edge tree in MeVisLab against 102 ms for its 128^3 SDF on a GTX 1080: a
ratio of about 25. This script measures, in one run and on the same OpenCL device, for the
1000- and 6000-edge samples at 128^3:

* convolution surface: binning (boxes on the host, lists on the device; ``bin_ms``), the
  device time of the binning and field kernels (``kernel_ms``), marching cubes on the device
  (``contour_ms``), the surface without labels (``conv_ms``), and with the ``segment`` /
  ``Radius`` labels (``labelled_ms``; ``label_ms`` = the difference);
* SDF: ``SkeletonSDF`` build with readback of the volume (``sdf_ms``; device time of its
  kernels ``sdf_kernel_ms``) and its zero level set (``sdf_mesh_ms``; by the device
  contour, :mod:`vesselvtk.cl.contour`).

Times are the median of ``--repeat`` runs after one warm-up; the VM's speed drifts, so the
ratios of the same run are what to quote. Usage::

    python benchmarks/bench_convolution.py [--repeat 5] [--resolution 128] [--edges 1000 6000]

Writes ``benchmarks/results/bench_convolution.json``.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path

import numpy as np

import vesselvtk as vv
from vesselvtk.cl import get_runtime
from vesselvtk.compare import compare_surface
from vesselvtk.convolution import convolution_surface
from vesselvtk.sdf import sdf_mesh


def _median(xs):
    return float(statistics.median(xs))


def bench_tree(tree, resolution, repeat, device=None):
    conv = {k: [] for k in ("conv_ms", "bin_ms", "kernel_ms", "field_wall_ms", "contour_ms",
                            "labelled_ms", "label_ms")}
    sdf = {k: [] for k in ("sdf_ms", "sdf_kernel_ms", "sdf_mesh_ms")}
    info = {}
    for it in range(repeat + 1):
        tim = {}
        t0 = time.perf_counter()
        mesh = convolution_surface(tree, resolution, timings=tim, label=False, device=device)
        t1 = time.perf_counter()
        convolution_surface(tree, resolution, device=device)
        t2 = time.perf_counter()
        s = vv.SkeletonSDF(tree, resolution=resolution, device=device)
        s.volume  # noqa: B018 - build and read back
        t3 = time.perf_counter()
        smesh = sdf_mesh(s)
        t4 = time.perf_counter()
        if it == 0:  # warm-up: program builds
            info = {"conv_dims": list(tim["dims"]), "conv_spacing": tim["spacing"],
                    "segments": tim["segments"], "active_cells": tim["active_cells"],
                    "pairs": tim["pairs"], "sdf_dims": list(s.dims),
                    "sdf_spacing": float(np.max(s.spacing)),
                    "conv_vertices": int(mesh.n_points), "sdf_vertices": int(smesh.n_points)}
            last = (mesh, smesh)
            continue
        conv["conv_ms"].append((t1 - t0) * 1e3)
        for k in ("bin_ms", "kernel_ms", "field_wall_ms", "contour_ms"):
            conv[k].append(tim[k])
        conv["labelled_ms"].append((t2 - t1) * 1e3)
        conv["label_ms"].append((t2 - t1 - (t1 - t0)) * 1e3)
        sdf["sdf_ms"].append((t3 - t2) * 1e3)
        sdf["sdf_kernel_ms"].append(s.timings["total"])
        sdf["sdf_mesh_ms"].append((t4 - t3) * 1e3)
    out = {k: _median(v) for k, v in {**conv, **sdf}.items()}
    out.update(info)
    out["ratio_surface"] = (out["conv_ms"]) / (out["sdf_ms"] + out["sdf_mesh_ms"])
    out["ratio_field_vs_sdf"] = (out["bin_ms"] + out["field_wall_ms"]) / out["sdf_ms"]
    out["ratio_kernel"] = out["kernel_ms"] / out["sdf_kernel_ms"]
    # accuracy of both meshes against the exact union (same run, same grid size)
    mesh, smesh = last
    for name, m in (("conv", mesh), ("sdf", smesh)):
        res = compare_surface(m, tree)
        for k in ("abs_median", "abs_p95", "bulge_median", "bulge_max", "edges_covered"):
            out[f"{name}_{k}"] = res[k]
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--resolution", type=int, default=128)
    ap.add_argument("--edges", type=int, nargs="+", default=[1000, 6000])
    ap.add_argument("--device", default=None)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" /
                                         "bench_convolution.json"))
    args = ap.parse_args(argv)
    rt = get_runtime(args.device)
    rows = {}
    for n in args.edges:
        tree = vv.samples.liver_tree(n_edges=n)
        rows[n] = bench_tree(tree, args.resolution, args.repeat, args.device)

    head = (f"{'edges':>6} {'conv surf':>10} {'(bin':>7} {'kernels':>8} {'contour)':>9}"
            f" {'labels':>7} {'SDF+read':>9} {'(kernels)':>9} {'SDF mesh':>9} {'conv/SDF':>9}"
            f" {'kernel ratio':>12}")
    lines = [f"convolution surface vs SDF at {args.resolution}^3 on {rt.description}",
             f"median of {args.repeat} runs, ms; conv/SDF = convolution surface (no labels) / "
             "(SDF build + readback + mesh); paper: 2.5 s / 102 ms = 24.5 (6000 edges)",
             head, "-" * len(head)]
    for n, r in rows.items():
        lines.append(f"{n:>6} {r['conv_ms']:>10.1f} {r['bin_ms']:>7.1f} {r['kernel_ms']:>8.1f} "
                     f"{r['contour_ms']:>9.1f} "
                     f"{r['label_ms']:>7.1f} {r['sdf_ms']:>9.1f} {r['sdf_kernel_ms']:>9.1f} "
                     f"{r['sdf_mesh_ms']:>9.1f} {r['ratio_surface']:>9.2f} {r['ratio_kernel']:>12.2f}")
    lines.append("")
    lines.append(f"{'edges':>6} {'grid':>14} {'segments':>9} {'pairs':>10} "
                 f"{'|d| med conv/sdf':>17} {'bulge med conv/sdf':>19} {'covered conv/sdf':>17}")
    for n, r in rows.items():
        lines.append(f"{n:>6} {'x'.join(map(str, r['conv_dims'])):>14} {r['segments']:>9} "
                     f"{r['pairs']:>10} {r['conv_abs_median']:>8.3f}/{r['sdf_abs_median']:<8.3f} "
                     f"{r['conv_bulge_median']:>9.3f}/{r['sdf_bulge_median']:<9.3f} "
                     f"{r['conv_edges_covered']:>8.3f}/{r['sdf_edges_covered']:<8.3f}")
    text = "\n".join(lines)
    print(text)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"device": rt.description, "machine": platform.machine(),
                               "python": platform.python_version(),
                               "resolution": args.resolution, "repeat": args.repeat,
                               "paper": {"convolution_s": 2.5, "sdf_ms": 102, "edges": 6000},
                               "results": {str(k): v for k, v in rows.items()},
                               "table": text}, indent=2))
    return rows


if __name__ == "__main__":
    main()
