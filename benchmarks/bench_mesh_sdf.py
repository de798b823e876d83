"""Benchmark of the mesh SDF vesselvtk.triangle_sdf against vtkImplicitPolyDataDistance.

    python benchmarks/bench_mesh_sdf.py [--repeat 5] [--res 64 128]

Mesh: the sample liver (sample_trees/liver_surface.vtp, 5998 triangles), and the largest
sample tumour. For each grid (``resolution`` voxels along the longest axis): each stage's
kernel time (event profiling), the total kernel time and the end-to-end wall time of
``MeshSDF(mesh, resolution=N).volume`` (validation, pseudonormals, upload, build, read
back), the median of ``--repeat`` runs after a warm-up; then, in the same run, VTK's
``vtkImplicitPolyDataDistance`` over the same grid points (pyvista's
``compute_implicit_distance``, one run) and the brute-force float64 numpy oracle
(``mesh_sdf_reference`` on a random subset of voxels, scaled to the grid). Prints the
ratios and writes benchmarks/results/bench_mesh_sdf.json. The machine's speed drifts:
compare the ratios of one run.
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

import pyvista as pv  # noqa: E402

import vesselvtk as vv  # noqa: E402
from vesselvtk.triangle_sdf import MeshSDF, mesh_sdf_reference, mesh_triangles  # noqa: E402
from vesselvtk.samples import sample_path  # noqa: E402
from _reference import reference_ms, timed_builds  # noqa: E402

STAGES = ["upload", "bin_count", "scan", "bin_fill", "edt", "refine"]


def meshes():
    liver = pv.read(sample_path("liver_surface.vtp"))
    tum = pv.read(sample_path("tumours.vtp"))
    t0 = tum.threshold((0, 0), scalars="tumour", preference="cell").extract_surface(
        algorithm="dataset_surface").clean()
    return {"liver": liver, "tumour-0": t0}


def bench_one(mesh, res, repeat):
    m, wall_ms, med = timed_builds(lambda: MeshSDF(mesh, resolution=res), repeat)
    vol = m.volume
    img = pv.ImageData(dimensions=m.dims, spacing=tuple(m.spacing), origin=tuple(m.origin))
    # VTK signs by the mesh's own normals: give it the outward-oriented triangles (the
    # sample liver's file is inward-oriented; MeshSDF flips it itself)
    v, f = mesh_triangles(mesh)
    oriented = pv.PolyData(v, faces=np.hstack([np.full((len(f), 1), 3), f]).ravel())
    t0 = time.perf_counter()
    vtk_out = img.compute_implicit_distance(oriented)
    vtk_ms = (time.perf_counter() - t0) * 1e3
    d_vtk = np.asarray(vtk_out.point_data["implicit_distance"])
    d = np.asarray(vol.point_data["sdf"])
    rng = np.random.default_rng(0)
    n_sub = 2000
    sel = rng.choice(m.n_voxels, n_sub, replace=False)
    t0 = time.perf_counter()
    ref = mesh_sdf_reference(mesh, m.points()[sel])
    numpy_ms = (time.perf_counter() - t0) * 1e3 * m.n_voxels / n_sub
    band = np.abs(d_vtk) < m.band
    return {
        "dims": m.dims, "triangles": m.n_triangles, "list_entries": m.n_list_entries,
        "stages_ms": {k: med[k] for k in STAGES}, "kernel_ms": med["total"],
        "wall_ms": wall_ms, "vtk_ms": vtk_ms, "numpy_ms": numpy_ms,
        "band_max_diff_vs_vtk_mm": float(np.abs(d - d_vtk)[band].max()),
        "sign_disagreements_vs_vtk": int(np.sum((np.sign(d) != np.sign(d_vtk)) & (np.abs(d_vtk) > 1e-3))),
        "subset_max_band_err_vs_numpy_mm": float(np.abs(d[sel] - ref)[np.abs(ref) < m.band].max()),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--res", type=int, nargs="+", default=[128])
    args = ap.parse_args(argv)
    from vesselvtk.cl import get_runtime

    rt = get_runtime()
    print(f"device: {rt.description}")
    ref0 = reference_ms(rt)
    # a yardstick with a known figure: the vessel SDF of the 1000-edge sample at 128^3
    # (3.2 ms of kernel time on this VM type when idle, shared/reference/pocl-facts.md)
    tree = vv.read_tree(sample_path("liver_portal.swc"))
    vv.SkeletonSDF(tree, resolution=128).finish()
    vessel_ms = float(np.median([vv.SkeletonSDF(tree, resolution=128).timings["total"]
                                 for _ in range(args.repeat)]))
    print(f"yardstick: SkeletonSDF(liver_portal.swc, 128) kernel {vessel_ms:.1f} ms "
          f"(3.2 ms on an idle machine)")
    rows = []
    hdr = (f"{'mesh':10} {'grid':>14} {'tris':>5} {'kernel':>8} {'wall':>8} {'vtk':>9} "
           f"{'vtk/wall':>8} {'numpy':>9} {'np/wall':>8} {'band err':>9}")
    print(hdr)
    for name, mesh in meshes().items():
        for res in args.res:
            r = bench_one(mesh, res, args.repeat)
            r.update(mesh=name, resolution=res, vessel_sdf_kernel_ms=vessel_ms)
            rows.append(r)
            g = "x".join(str(v) for v in r["dims"])
            print(f"{name:10} {g:>14} {r['triangles']:5d} {r['kernel_ms']:8.1f} {r['wall_ms']:8.1f} "
                  f"{r['vtk_ms']:9.0f} {r['vtk_ms'] / r['wall_ms']:7.0f}x {r['numpy_ms']:9.0f} "
                  f"{r['numpy_ms'] / r['wall_ms']:7.0f}x {r['subset_max_band_err_vs_numpy_mm']:9.1e}")
            print("    stages ms: " + ", ".join(f"{k} {v:.2f}" for k, v in r["stages_ms"].items())
                  + f"; vs VTK: band max diff {r['band_max_diff_vs_vtk_mm']:.1e} mm, "
                  f"{r['sign_disagreements_vs_vtk']} sign disagreements; kernel / vessel "
                  f"yardstick {r['kernel_ms'] / vessel_ms:.1f}x")
    ref1 = reference_ms(rt)
    print(f"reference kernel {ref0:.3f} ms before, {ref1:.3f} ms after (machine speed)")
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    (out / "bench_mesh_sdf.json").write_text(json.dumps(
        {"device": rt.description, "machine": platform.platform(), "reference_ms": [ref0, ref1],
         "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
