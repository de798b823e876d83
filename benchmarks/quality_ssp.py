"""Quality of the screen-space parameterization (S5) as a user gets it: a plain
``FramePipeline(sdf, size)`` (library defaults) on random views of random trees, and the
same views turned by a fraction of a degree.

    python benchmarks/quality_ssp.py [--trees 80:1 150:7 liver300] [--views 2] [--size 256]
                                     [--jitter 0.1] [--turns 9]

For each view (azimuth, elevation, zoom drawn as tests/test_frame_defaults.py draws them),
after three frames of it: the mean angle of grad U to the guide and of grad V to its normal
(degrees), and three coefficients of variation of each world period, measured as the tests
measure them (tests/ssp_quality.py ``quality_uv``: sign-aligned central differences on the
interior pixels):

* plain: every interior pixel;
* trimmed: without the pixels whose local period exceeds 3 medians (the fraction in "%");
* regular: also 1 px away from the phase's singularities.

With ``--jitter J`` each view is also rendered at ``--turns`` azimuths spread over +-J degrees
and the range of every figure over them is printed: the plain CV is decided by the few pixels
nearest a zero of the phase's gradient (a saddle where branches meet, the core of a stripe
fork; ssp_quality.py explains why they exist), so a turn of 0.1 degree moves it by several
times the target of 0.25 while the trimmed and regular CVs and the angles barely move.
Writes benchmarks/results/quality_ssp.json. No timing: a quality table, not a benchmark.
"""

from __future__ import annotations

import argparse
import sys
import zlib
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))

from _reference import write_results  # noqa: E402
from sdf_trees import random_tree  # noqa: E402
from test_frame_defaults import _views, default_quality  # noqa: E402

KEYS = ("angle_U", "angle_V", "cv_U", "cv_V", "cv_trim_U", "cv_trim_V", "trimmed_U",
        "trimmed_V", "cv_reg_U", "cv_reg_V")


def make_tree(spec):
    """``N:SEED`` a random tree of N nodes (tests/sdf_trees.random_tree), ``liverN`` the
    N-edge liver sample."""
    import vesselvtk as vv

    if spec.startswith("liver"):
        return f"liver {spec[5:]} edges", vv.samples.liver_tree(n_edges=int(spec[5:]))
    n, seed = (int(v) for v in spec.split(":"))
    kw = {"r_root": 3.0} if n == 150 and seed == 7 else {}     # as test_frame_defaults
    return f"random {n} nodes seed {seed}", random_tree(n, seed=seed, **kw)


def fmt(q, lo=None):
    def rng(k, f):
        return f.format(q[k]) if lo is None else f.format(lo[k]) + "-" + f.format(q[k])
    return (f"angle U {rng('angle_U', '{:.1f}')} V {rng('angle_V', '{:.1f}')} | plain CV U "
            f"{rng('cv_U', '{:.3f}')} V {rng('cv_V', '{:.3f}')} | trimmed U "
            f"{rng('cv_trim_U', '{:.3f}')} V {rng('cv_trim_V', '{:.3f}')} | regular U "
            f"{rng('cv_reg_U', '{:.3f}')} V {rng('cv_reg_V', '{:.3f}')}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trees", nargs="+", default=["80:1", "150:7", "liver300"])
    ap.add_argument("--views", type=int, default=2)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--jitter", type=float, default=0.0)
    ap.add_argument("--turns", type=int, default=9)
    args = ap.parse_args(argv)
    size = (args.size, args.size)
    rows = []
    for spec in args.trees:
        name, tree = make_tree(spec)
        for az, el, zoom in _views(zlib.crc32(name.encode()), args.views):
            per, px, q = default_quality(tree, (az, el, zoom), size=size)
            row = {"tree": name, "azimuth": az, "elevation": el, "zoom": zoom,
                   "period_px": px, **{k: q[k] for k in KEYS}}
            print(f"{name}, az/el/zoom {az:.0f}/{el:.0f}/{zoom}, period {px:.1f} px: {fmt(q)}",
                  flush=True)
            if args.jitter > 0:
                turns = [default_quality(tree, (az + d, el, zoom), size=size)[2]
                         for d in np.linspace(-args.jitter, args.jitter, args.turns)]
                lo = {k: min(t[k] for t in turns) for k in KEYS}
                hi = {k: max(t[k] for t in turns) for k in KEYS}
                row["turned"] = {"jitter_deg": args.jitter, "turns": args.turns,
                                 "min": lo, "max": hi}
                print(f"    turned +-{args.jitter} deg ({args.turns} views): {fmt(hi, lo)}",
                      flush=True)
            rows.append(row)
    for k in ("cv_U", "cv_V", "cv_trim_U", "cv_trim_V", "cv_reg_U", "cv_reg_V"):
        v = np.array([r[k] for r in rows])
        print(f"{k:10s} median {np.median(v):.3f} max {v.max():.3f}, under 0.25 in "
              f"{int((v < 0.25).sum())} of {v.size} views")
    write_results("quality_ssp", rows)


if __name__ == "__main__":
    main()
