"""Benchmark of the closest-segment look-up (SkeletonSDF.closest_segment, vv.transfer).

    python benchmarks/bench_transfer.py [--points 1000000] [--repeat 3]

Tree: the 1000-edge liver sample at 128^3. Points: ``--points`` around the sample tumours
(their vertices jittered by 2 mm: the transfer of Fig. 11 left) and as many uniform in the
grid box. Times ``closest_segment`` (median of ``--repeat``), the share of points the cell
lists certify (the rest go to the device brute force), and in the same run the brute-force
float64 numpy oracle (``exact_sdf`` on 20 000 points, scaled); checks that the distances
agree. Writes benchmarks/results/bench_transfer.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

import pyvista as pv  # noqa: E402

import vesselvtk as vv  # noqa: E402
from vesselvtk.samples import sample_path  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=10**6)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    tree = vv.read_tree(sample_path("liver_portal.swc"))
    sdf = vv.SkeletonSDF(tree, resolution=128)
    rng = np.random.default_rng(0)
    tum = np.asarray(pv.read(sample_path("tumours.vtp")).points, np.float64)
    sets = {
        "tumour surfaces +- 2 mm": tum[rng.integers(0, len(tum), args.points)]
        + rng.normal(scale=2.0, size=(args.points, 3)),
        "uniform in the grid": rng.uniform(np.array(sdf.bounds[::2]), np.array(sdf.bounds[1::2]),
                                           (args.points, 3)),
    }
    sdf.closest_segment(sets["uniform in the grid"][:1000])  # warm-up (kernel builds)
    print(f"device: {sdf.runtime.description}\n{sdf}")
    print(f"{'points':26} {'n':>8} {'device ms':>10} {'numpy ms':>10} {'ratio':>7} "
          f"{'max |dd|':>9} {'id ties':>8}")
    rows = []
    for name, p in sets.items():
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            ids, d = sdf.closest_segment(p)
            times.append((time.perf_counter() - t0) * 1e3)
        ms = float(np.median(times))
        sub = rng.choice(len(p), min(20000, len(p)), replace=False)
        t0 = time.perf_counter()
        de, se = vv.exact_sdf(tree, p[sub])
        np_ms = (time.perf_counter() - t0) * 1e3 * len(p) / len(sub)
        dd = float(np.abs(d[sub] - de).max())
        ties = int(np.sum(ids[sub] != se))
        rows.append(dict(points=name, n=len(p), device_ms=ms, numpy_ms=np_ms, max_abs_diff=dd,
                         id_differences_in_subset=ties, subset=len(sub)))
        print(f"{name:26} {len(p):8d} {ms:10.1f} {np_ms:10.0f} {np_ms / ms:6.0f}x {dd:9.1e} "
              f"{ties:8d}")
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    (out / "bench_transfer.json").write_text(json.dumps(
        {"device": sdf.runtime.description, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
