"""Benchmark of the closest-segment look-up (SkeletonSDF.closest_segment, vv.transfer).

    python benchmarks/bench_transfer.py [--points 1000000] [--repeat 5] [--baseline DIR]

Tree: the 1000-edge liver sample at 128^3. Points: ``--points`` around the sample tumours
(their vertices jittered by 2 mm: the transfer of Fig. 11 left) and as many uniform in the
grid box. Per set: the median wall time of ``closest_segment`` over ``--repeat`` calls on
one SDF (after a warm-up call that compiles the kernels and builds the per-cell lists; that
first call and the list build are printed apart), its kernel time (event profiling: the
sum of its launches), the reference kernel of ``benchmarks/_reference.py`` timed beside it
(the VM's speed drifts 2-3x; ratios to it compare runs), and the brute-force float64 numpy
oracle (``exact_sdf`` on 20 000 points, scaled to all), with the largest distance difference
and the number of id differences (ties) in that subset. The issue's target: 10^6 points
in <= 150 ms wall on two cores.

``--baseline DIR`` runs the same measurements on an older checkout (e.g. ``git worktree add
/tmp/base HEAD``; in a subprocess, the same run) and prints its figures beside these. Writes
benchmarks/results/bench_transfer.json.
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
ROOT = Path(os.environ.get("VV_BENCH_ROOT", HERE.parent)).resolve()
sys.path.insert(0, str(ROOT))
sys.path.insert(1, str(HERE))

import pyvista as pv  # noqa: E402

import vesselvtk as vv  # noqa: E402
from _reference import reference_ms  # noqa: E402
from vesselvtk.cl import profile_ms  # noqa: E402
from vesselvtk.samples import sample_path  # noqa: E402


def _kernel_timer(sdf):
    """A function returning the kernel ms of the last ``closest_segment`` call: the new
    implementation keeps its events; the old one (one kernel of scene.cl) is wrapped."""
    if hasattr(sdf, "_closest_state"):
        return lambda: sum(profile_ms(*v) for v in sdf._closest["events"].values())
    cache = sdf._closest_cache
    kern, last = cache[-1], []

    def wrapped(*a, **kw):
        ev = kern(*a, **kw)
        last[:] = [ev]
        return ev

    sdf._closest_cache = cache[:-1] + (wrapped,)
    return lambda: profile_ms(*last)


def measure(n, repeat, numpy_subset=20000):
    tree = vv.read_tree(sample_path("liver_portal.swc"))
    sdf = vv.SkeletonSDF(tree, resolution=128)
    sdf.finish()
    rng = np.random.default_rng(0)
    tum = np.asarray(pv.read(sample_path("tumours.vtp")).points, np.float64)
    sets = {
        "tumour surfaces +- 2 mm": tum[rng.integers(0, len(tum), n)]
        + rng.normal(scale=2.0, size=(n, 3)),
        "uniform in the grid": rng.uniform(np.array(sdf.bounds[::2]), np.array(sdf.bounds[1::2]),
                                           (n, 3)),
    }
    t0 = time.perf_counter()
    sdf.closest_segment(sets["uniform in the grid"][:1000])  # warm-up: kernel builds, lists
    first_ms = (time.perf_counter() - t0) * 1e3
    build_ms = (profile_ms(*sdf._closest["build_events"]) if hasattr(sdf, "_closest_state")
                else 0.0)
    timer = _kernel_timer(sdf)
    rows = []
    for name, p in sets.items():
        sdf.closest_segment(p)  # first touch of this size's buffers
        refs = [reference_ms(sdf.runtime)]
        walls, kerns = [], []
        for _ in range(repeat):
            t0 = time.perf_counter()
            ids, d = sdf.closest_segment(p)
            walls.append((time.perf_counter() - t0) * 1e3)
            kerns.append(timer())
        refs.append(reference_ms(sdf.runtime))
        sub = rng.choice(len(p), min(numpy_subset, len(p)), replace=False)
        t0 = time.perf_counter()
        de, se = vv.exact_sdf(tree, p[sub])
        np_ms = (time.perf_counter() - t0) * 1e3 * len(p) / len(sub)
        rows.append(dict(points=name, n=len(p), wall_ms=float(np.median(walls)),
                         kernel_ms=float(np.median(kerns)), reference_ms=float(np.median(refs)),
                         walls=walls, numpy_ms=np_ms,
                         max_abs_diff=float(np.abs(d[sub] - de).max()),
                         id_differences_in_subset=int(np.sum(ids[sub] != se)),
                         subset=len(sub)))
    return dict(device=sdf.runtime.description, sdf=repr(sdf), first_call_ms=first_ms,
                list_build_ms=build_ms, rows=rows)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=10**6)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--baseline", default=None, help="an older checkout to compare with")
    ap.add_argument("--json-only", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    res = measure(args.points, args.repeat)
    if args.json_only:
        print(json.dumps(res))
        return
    base = None
    if args.baseline:
        env = dict(os.environ, VV_BENCH_ROOT=str(Path(args.baseline).resolve()))
        out = subprocess.run([sys.executable, __file__, "--json-only", "--points",
                              str(args.points), "--repeat", str(args.repeat)],
                             env=env, capture_output=True, text=True)
        if out.returncode:
            print(f"baseline failed: {out.stderr[-800:]}")
        else:
            base = json.loads(out.stdout.strip().splitlines()[-1])
    print(f"device: {res['device']}\n{res['sdf']}")
    print(f"first call (kernel builds + list build, 1000 points): {res['first_call_ms']:.0f} ms;"
          f" list build kernels {res['list_build_ms']:.1f} ms")
    head = (f"{'points':24} {'n':>8} {'wall ms':>8} {'kern ms':>8} {'ref ms':>7} "
            f"{'numpy ms':>9} {'x numpy':>8} {'max |dd|':>8} {'ties':>5}")
    if base:
        head += f" | {'base wall':>9} {'base k':>7} {'base ref':>8} {'wall x':>6} {'k x':>5}"
    print(head)
    for k, r in enumerate(res["rows"]):
        line = (f"{r['points']:24} {r['n']:8d} {r['wall_ms']:8.1f} {r['kernel_ms']:8.1f} "
                f"{r['reference_ms']:7.2f} {r['numpy_ms']:9.0f} "
                f"{r['numpy_ms'] / r['wall_ms']:7.0f}x "
                f"{r['max_abs_diff']:8.1e} {r['id_differences_in_subset']:5d}")
        if base:
            b = base["rows"][k]
            line += (f" | {b['wall_ms']:9.1f} {b['kernel_ms']:7.1f} {b['reference_ms']:8.2f} "
                     f"{b['wall_ms'] / r['wall_ms']:5.2f}x {b['kernel_ms'] / r['kernel_ms']:4.2f}x")
        print(line)
    print("(medians; wall x / k x: baseline time over this one; ref ms: the reference kernel "
          "beside each, its ratio between the runs shows the machine's drift)")
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    (out / "bench_transfer.json").write_text(json.dumps({"result": res, "baseline": base},
                                                        indent=1))


if __name__ == "__main__":
    main()
