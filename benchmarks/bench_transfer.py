"""Benchmark of the closest-segment look-up (SkeletonSDF.closest_segment, vv.transfer).

    python benchmarks/bench_transfer.py [--points 1000000] [--repeat 7] [--baseline DIR]

Tree: the 1000-edge liver sample at 128^3. Points: ``--points`` around the sample tumours
(their vertices jittered by 2 mm: the transfer of Fig. 11 left) and as many uniform in the
grid box. Per set: the median wall time of ``closest_segment`` over ``--repeat`` calls on
one SDF (after a warm-up call that compiles the kernels and one call per set that builds
the lists of its cells; the first call and the list build kernels are printed apart), its
kernel time (event profiling: the
sum of its launches), the reference kernel of ``benchmarks/_reference.py`` timed beside it
(the VM's speed drifts 2-3x; ratios to it compare runs), and the brute-force float64 numpy
oracle (``exact_sdf`` on 20 000 points, scaled to all), with the largest distance difference
and the number of id differences (ties) in that subset. The issue's target: 10^6 points
in <= 150 ms wall on two cores.

``--baseline DIR`` runs the same measurements on an older checkout (e.g. ``git worktree add
/tmp/base HEAD``) in a subprocess, its calls interleaved one by one with these, and prints
its figures beside these. Writes benchmarks/results/bench_transfer.json.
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


class Bench:
    """The liver SDF, the point sets and the timed call of one implementation (this
    checkout or, in a ``--serve`` subprocess, the baseline's)."""

    def __init__(self, n):
        self.tree = vv.read_tree(sample_path("liver_portal.swc"))
        self.sdf = sdf = vv.SkeletonSDF(self.tree, resolution=128)
        sdf.finish()
        rng = np.random.default_rng(0)
        tum = np.asarray(pv.read(sample_path("tumours.vtp")).points, np.float64)
        self.sets = {
            "tumour surfaces +- 2 mm": tum[rng.integers(0, len(tum), n)]
            + rng.normal(scale=2.0, size=(n, 3)),
            "uniform in the grid": rng.uniform(np.array(sdf.bounds[::2]),
                                               np.array(sdf.bounds[1::2]), (n, 3)),
        }
        t0 = time.perf_counter()
        sdf.closest_segment(self.sets["uniform in the grid"][:1000])  # kernel builds, lists
        self.first_ms = (time.perf_counter() - t0) * 1e3
        self.timer = _kernel_timer(sdf)
        for p in self.sets.values():
            sdf.closest_segment(p)  # first touch of this size's buffers, the cells' lists
        self.build_ms = (profile_ms(*sdf._closest["build_events"])
                         if hasattr(sdf, "_closest_state") else 0.0)

    def run(self, name):
        """One timed call: (wall ms, kernel ms, ids, distances)."""
        t0 = time.perf_counter()
        ids, d = self.sdf.closest_segment(self.sets[name])
        wall = (time.perf_counter() - t0) * 1e3
        return wall, self.timer(), ids, d


def serve(n):
    """The baseline's side of an interleaved comparison: one line per request (a set name)
    on stdin, one JSON line (wall, kernel, reference ms) on stdout."""
    b = Bench(n)
    print(json.dumps(dict(first_ms=b.first_ms, build_ms=b.build_ms)), flush=True)
    for line in sys.stdin:
        wall, kern, _, _ = b.run(line.strip())
        print(json.dumps(dict(wall=wall, kernel=kern, ref=reference_ms(b.sdf.runtime))),
              flush=True)


def measure(n, repeat, baseline=None, numpy_subset=20000):
    """Median wall / kernel / reference ms per set; with ``baseline`` (a checkout) its
    figures too, its calls interleaved with these (the VM's load drifts within seconds)."""
    b = Bench(n)
    proc = base = None
    if baseline:
        env = dict(os.environ, VV_BENCH_ROOT=str(Path(baseline).resolve()))
        proc = subprocess.Popen([sys.executable, __file__, "--serve", "--points", str(n)],
                                env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                text=True)
        line = proc.stdout.readline()
        if not line:
            print("baseline failed to start")
            proc = None
        else:
            base = dict(json.loads(line), rows=[])
    rng = np.random.default_rng(1)
    rows = []
    for name, p in b.sets.items():
        walls, kerns, refs, bw, bk, br = [], [], [], [], [], []
        for _ in range(repeat):
            wall, kern, ids, d = b.run(name)
            walls.append(wall)
            kerns.append(kern)
            refs.append(reference_ms(b.sdf.runtime))
            if proc is not None:
                proc.stdin.write(name + "\n")
                proc.stdin.flush()
                r = json.loads(proc.stdout.readline())
                bw.append(r["wall"])
                bk.append(r["kernel"])
                br.append(r["ref"])
        sub = rng.choice(len(p), min(numpy_subset, len(p)), replace=False)
        t0 = time.perf_counter()
        de, se = vv.exact_sdf(b.tree, p[sub])
        np_ms = (time.perf_counter() - t0) * 1e3 * len(p) / len(sub)
        rows.append(dict(points=name, n=len(p), wall_ms=float(np.median(walls)),
                         kernel_ms=float(np.median(kerns)), reference_ms=float(np.median(refs)),
                         walls=walls, kernels=kerns, refs=refs, numpy_ms=np_ms,
                         max_abs_diff=float(np.abs(d[sub] - de).max()),
                         id_differences_in_subset=int(np.sum(ids[sub] != se)),
                         subset=len(sub)))
        if base is not None:
            base["rows"].append(dict(points=name, wall_ms=float(np.median(bw)),
                                     kernel_ms=float(np.median(bk)),
                                     reference_ms=float(np.median(br)), walls=bw, kernels=bk,
                                     refs=br))
    if proc is not None:
        proc.stdin.close()
        proc.wait()
    res = dict(device=b.sdf.runtime.description, sdf=repr(b.sdf), first_call_ms=b.first_ms,
               list_build_ms=b.build_ms, rows=rows)
    return res, base


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=10**6)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--baseline", default=None, help="an older checkout to compare with")
    ap.add_argument("--serve", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.serve:
        serve(args.points)
        return
    res, base = measure(args.points, args.repeat, args.baseline)
    print(f"device: {res['device']}\n{res['sdf']}")
    print(f"first call (kernel builds + lists of its cells, 1000 points): "
          f"{res['first_call_ms']:.0f} ms; list build kernels of all cells "
          f"{res['list_build_ms']:.1f} ms"
          + (f"; baseline first call {base['first_ms']:.0f} ms" if base else ""))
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
    print("(medians over --repeat calls, the baseline's calls interleaved with these; wall x /"
          " k x: baseline over this; ref ms: the reference kernel after each call)")
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    (out / "bench_transfer.json").write_text(json.dumps({"result": res, "baseline": base},
                                                        indent=1))


if __name__ == "__main__":
    main()
