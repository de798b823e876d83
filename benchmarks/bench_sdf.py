"""Benchmark of the SDF volume (S1): SkeletonSDF (OpenCL) against numpy baselines.

    python benchmarks/bench_sdf.py [--quick] [--repeat 5] [--res 64 128 256]

Trees: the 1000- and 6000-edge liver samples (vesselvtk.samples) and BraVa BH0002 (from
../shared/data when present). For each grid: the device, each stage's kernel time (event
profiling), the total kernel time and the end-to-end wall time of
``SkeletonSDF(tree, resolution=N).volume`` (upload, build, read back into pyvista), the
median of ``--repeat`` runs after a warm-up; then, in the same run, a numpy narrow-band
baseline (benchmarks/_numpy_sdf.py, one run) and brute-force numpy (exact_sdf on a random
subset of voxels, scaled to the whole grid). Writes benchmarks/results/bench_sdf.json.
Machine timings drift up to 2x: compare the ratios of the same run.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

import vesselvtk as vv  # noqa: E402
from vesselvtk.sdf import SkeletonSDF  # noqa: E402
from _numpy_sdf import narrow_band_sdf  # noqa: E402

STAGES = ["upload", "bin_count", "scan", "bin_fill", "edt", "refine"]
BRAVA = HERE.parent.parent / "shared" / "data" / "brava" / "BH0002.CNG.swc"


def trees(quick):
    out = {"liver-1000": vv.samples.liver_tree(n_edges=1000, seed=0)}
    if not quick:
        out["liver-6000"] = vv.samples.liver_tree(n_edges=6000, seed=0)
        if BRAVA.is_file():
            import warnings
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                out["BraVa-BH0002"] = vv.read_tree(BRAVA)
    return out


from _reference import reference_ms, timed_builds  # noqa: E402


def bench_one(tree, res, repeat):
    sdf, wall_ms, med = timed_builds(lambda: SkeletonSDF(tree, resolution=res), repeat)
    return sdf, med, wall_ms


def baselines(tree, sdf, n_brute=1500, seed=0):
    t0 = time.perf_counter()
    nb, _ = narrow_band_sdf(tree, sdf.origin, sdf.spacing, sdf.dims, sdf.band)
    t_nb = time.perf_counter() - t0
    rng = np.random.default_rng(seed)
    sub = rng.choice(sdf.n_voxels, min(n_brute, sdf.n_voxels), replace=False)
    pts = sdf.points()[sub]
    t0 = time.perf_counter()
    ref, _ = vv.exact_sdf(tree, pts)
    t_bf = (time.perf_counter() - t0) * sdf.n_voxels / len(sub)
    got = np.asarray(sdf.volume["sdf"], np.float64)[sub]
    band = np.abs(ref) < sdf.band
    band_err = float(np.abs(got - ref)[band].max()) if band.any() else 0.0
    far_under = float(((ref - got)[~band]).max() / sdf.voxel_diagonal) if (~band).any() else 0.0
    nb_band = np.abs(nb) < 0.5 * sdf.band
    vv_band = np.abs(np.asarray(sdf.volume["sdf"])) < 0.5 * sdf.band
    agree = float(np.abs(nb[nb_band] - np.asarray(sdf.volume["sdf"])[nb_band]).max()) if nb_band.any() else 0.0
    return {"numpy_narrow_band_ms": t_nb * 1e3, "numpy_brute_force_ms_scaled": t_bf * 1e3,
            "brute_subset": int(len(sub)), "band_max_err_mm": band_err,
            "far_max_under_voxel_diagonals": far_under,
            "narrow_band_vs_kernel_max_diff_mm": agree,
            "band_voxels": int(vv_band.sum())}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, nargs="+", default=[64, 128, 256])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="the 1000-edge tree only")
    ap.add_argument("--no-baselines", action="store_true")
    ap.add_argument("--out", default=str(HERE / "results" / "bench_sdf.json"))
    args = ap.parse_args(argv)
    from vesselvtk.cl import get_runtime
    rt = get_runtime()
    print(f"device: {rt.description}")
    print(f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}")
    rows = []
    head = (f"{'tree':<13} {'grid':>13} {'lists':>7} " + " ".join(f"{s:>9}" for s in STAGES)
            + f" {'kernels':>8} {'wall':>7} {'ref':>5} {'np-band':>9} {'np-brute':>9} {'x band':>7}"
              f" {'x brute':>8} {'err mm':>8} {'far vd':>6}")
    print("times in ms (median of %d after a warm-up); x = numpy time / wall; ref = a fixed "
          "reference kernel just before (machine speed)" % args.repeat)
    print(head)
    print("-" * len(head))
    for name, tree in trees(args.quick).items():
        for res in args.res:
            ref_ms = reference_ms(rt)
            sdf, med, wall = bench_one(tree, res, args.repeat)
            row = {"tree": name, "n_edges": int(sdf.n_segments), "resolution": res,
                   "dims": list(sdf.dims), "spacing": float(sdf.spacing[0]),
                   "list_entries": int(sdf.n_list_entries),
                   "kernel_ms": med, "wall_ms": wall, "reference_kernel_ms": ref_ms}
            if not args.no_baselines:
                row.update(baselines(tree, sdf))
            rows.append(row)
            g = "x".join(str(d) for d in sdf.dims)
            line = (f"{name:<13} {g:>13} {sdf.n_list_entries:>7} "
                    + " ".join(f"{med[s]:>9.2f}" for s in STAGES)
                    + f" {med['total']:>8.2f} {wall:>7.2f} {ref_ms:>5.2f}")
            if not args.no_baselines:
                line += (f" {row['numpy_narrow_band_ms']:>9.0f} {row['numpy_brute_force_ms_scaled']:>9.0f}"
                         f" {row['numpy_narrow_band_ms'] / wall:>7.0f}"
                         f" {row['numpy_brute_force_ms_scaled'] / wall:>8.0f}"
                         f" {row['band_max_err_mm']:>8.1e} {row['far_max_under_voxel_diagonals']:>6.2f}")
            print(line, flush=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"device": rt.description, "repeat": args.repeat,
                               "time": time.strftime("%Y-%m-%d %H:%M:%S"), "rows": rows},
                              indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
