"""The plugin in a real ParaView, started by ``vesselvtk paraview``: pvpython runs every
filter on the samples and the outputs equal the library's; ``mpirun -np 2 pvbatch`` builds
a split SDF whose pieces equal the serial volume bit for bit; pvbatch renders the SDF
contour to a PNG. Skipped where pvpython is absent, except in CI (``CI=true``: fails)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import pyvista as pv

import vesselvtk as vv

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "sample_trees"
HAVE = shutil.which("pvpython") is not None and shutil.which("pvbatch") is not None
if not HAVE and os.environ.get("CI", "").lower() in ("1", "true", "yes"):
    pytest.fail("CI: ParaView's pvpython / pvbatch are not on PATH (apt-get install paraview "
                "python3-paraview)", pytrace=False)
pytestmark = pytest.mark.skipif(not HAVE, reason="ParaView (pvpython, pvbatch) not installed")


def _vesselvtk_paraview(*args, timeout=600, mpi=0):
    """Run ``vesselvtk paraview ARGS`` (under ``mpirun -np mpi`` when mpi > 0)."""
    cmd = [sys.executable, "-m", "vesselvtk.cli.main", "paraview", *args]
    env = dict(os.environ)
    if mpi:
        mpirun = shutil.which("mpirun")
        if mpirun is None:
            pytest.fail("mpirun is not on PATH (apt-get install openmpi-bin)")
        if os.geteuid() == 0:
            env.update(OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
        cmd = [mpirun, "--oversubscribe", "-np", str(mpi), *cmd]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env,
                         cwd=ROOT)
    return res, res.stdout + res.stderr


def assert_same_volume(sdf, seg, ref_sdf, ref_seg, tree, points, spacing):
    """``sdf`` bit for bit; ``segment`` too except at ties: SkeletonSDF lists a cell's
    segments in the order of device atomics, so two builds of one grid (two processes) may
    name different edges where two are equally near (measured: 4 of 82k voxels at 40^3,
    1192 of 57M at 512^3). Each such voxel must be a tie: in the exact band both edges at
    the same distance (float32 rounding), and the mismatches rare."""
    np.testing.assert_array_equal(sdf, ref_sdf)
    bad = np.flatnonzero(np.asarray(seg) != np.asarray(ref_seg))
    assert bad.size <= max(8, 1e-4 * len(seg)), bad.size
    from vesselvtk.geometry import sphere_cone_distance

    pts, r, par = np.asarray(tree.points), np.asarray(tree.radii), np.asarray(tree.parents)
    band = 2.0 * float(np.linalg.norm(spacing))
    for i in bad:
        if abs(float(ref_sdf[i])) >= band:          # far field: the edge is an estimate
            continue
        d = [float(sphere_cone_distance(points[i:i + 1], pts[par[e]], pts[e], r[par[e]],
                                        r[e])[0]) for e in (int(seg[i]), int(ref_seg[i]))]
        assert abs(d[0] - d[1]) <= 1e-5 * max(1.0, abs(d[0])) + 1e-4 * float(spacing[0]), (i, d)


FILTERS = r"""
import os, sys
from paraview.simple import *
from paraview import servermanager as sm
from vtkmodules.vtkIOXML import vtkXMLImageDataWriter, vtkXMLPolyDataWriter, vtkXMLTableWriter

out, swc, tumour, bad, liver = sys.argv[1:6]
cx, cy, cz = (float(v) for v in sys.argv[6:9])

def save(proxy, name):
    proxy.UpdatePipeline()
    data = sm.Fetch(proxy)
    w = (vtkXMLImageDataWriter() if data.IsA("vtkImageData") else
         vtkXMLTableWriter() if data.IsA("vtkTable") else vtkXMLPolyDataWriter())
    w.SetInputData(data)
    w.SetFileName(os.path.join(out, name))
    w.Write()
    print("WROTE", name, flush=True)

r = VesselTreeReader(FileName=swc)
save(r, "tree.vtp")
save(VesselSDF(Input=r, Resolution=40), "sdf.vti")
save(VesselSDF(Input=r, Spacing=4.0, Padding=2.0), "sdf_spacing.vti")
save(VesselSurface(Input=r, Resolution=40), "surface.vtp")
save(VesselSurface(Input=r, Resolution=40, KeepThinVessels=1), "surface_thin.vtp")
save(VesselConvolutionSurface(Input=r, Resolution=40), "convolution.vtp")
save(VesselLayout(Input=r, Radial=1), "layout_radial.vtp")
save(VesselLayout(Input=r, Weights=2, ReferencePoint=[10.0, -20.0, 5.0]), "layout_distance.vtp")
save(VesselBranchTable(Input=r), "branches.vtt")
save(VesselRisk(Input=r, Surface=XMLPolyDataReader(FileName=tumour), Margin=15.0), "risk.vtp")
organ = XMLPolyDataReader(FileName=liver)
save(VesselMeshSDF(Input=organ, Resolution=40), "mesh_sdf.vti")
save(VesselCarve(Input=organ, Resolution=40, Centre=[cx, cy, cz], Radius=25.0), "carve.vti")
VesselTreeReader(FileName=bad).UpdatePipeline()
print("DONE", flush=True)
"""


@pytest.fixture(scope="module")
def filters_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("pvpython")
    script = tmp / "filters.py"
    script.write_text(FILTERS)
    bad = tmp / "bad.swc"
    bad.write_text("1 1 0 0 0 1 -1\n2 1 0 0 nan 1 1\n")
    centre = pv.read(SAMPLES / "liver_surface.vtp").center
    res, log = _vesselvtk_paraview("pvpython", str(script), str(tmp), str(SAMPLES / "liver_portal.swc"),
                                   str(SAMPLES / "tumours.vtp"), str(bad),
                                   str(SAMPLES / "liver_surface.vtp"), *(repr(c) for c in centre))
    assert "DONE" in res.stdout, log[-4000:]
    return tmp, log


@pytest.fixture(scope="module")
def tree():
    return vv.read_tree(SAMPLES / "liver_portal.swc")


def test_pvpython_reader_and_bad_file(filters_run, tree):
    out, log = filters_run
    poly = pv.read(out / "tree.vtp")
    ref = tree.to_polydata()
    assert poly.n_lines == tree.n_edges == 1000
    np.testing.assert_array_equal(poly.points, ref.points)
    np.testing.assert_array_equal(poly.point_data["Radius"], ref.point_data["Radius"])
    np.testing.assert_array_equal(poly.cell_data["segment"], ref.cell_data["segment"])
    # one clear line in the output window (stderr), naming the filter, the file and the line
    line = next(x for x in log.splitlines() if "Vessel Tree Reader:" in x)
    assert "bad.swc:2" in line and "non-finite" in line and "Traceback" not in log


def test_pvpython_sdf_equals_library(filters_run, tree):
    out, _ = filters_run
    for name, kw in (("sdf.vti", {"resolution": 40}), ("sdf_spacing.vti", {"spacing": 4.0,
                                                                            "padding": 2.0})):
        img = pv.read(out / name)
        ref = vv.SkeletonSDF(tree, **kw).volume
        assert img.dimensions == ref.dimensions
        np.testing.assert_allclose(img.origin, ref.origin, rtol=0, atol=1e-12)
        np.testing.assert_allclose(img.spacing, ref.spacing, rtol=1e-15)
        assert_same_volume(img.point_data["sdf"], img.point_data["segment"],
                           ref.point_data["sdf"], ref.point_data["segment"], tree, ref.points,
                           ref.spacing)


def test_pvpython_surfaces_equal_library(filters_run, tree):
    out, _ = filters_run
    # ParaView's VTK 9.2 and the venv's VTK contour the same volume (bit-equal, above)
    surf = pv.read(out / "surface.vtp")
    ref = vv.SkeletonSDF(tree, resolution=40).to_mesh()
    assert surf.n_points == ref.n_points > 200 and surf.n_cells == ref.n_cells
    np.testing.assert_allclose(surf.points, ref.points, atol=1e-4)
    np.testing.assert_array_equal(surf.point_data["segment"], ref.point_data["segment"])
    # Keep Thin Vessels: the tree's radii raised to a voxel (one surface at 40 voxels)
    thin = pv.read(out / "surface_thin.vtp")
    tref = vv.SkeletonSDF(tree, resolution=40).to_mesh(min_radius="voxel")
    assert thin.n_points == tref.n_points > surf.n_points and thin.n_cells == tref.n_cells
    np.testing.assert_allclose(thin.points, tref.points, atol=1e-4)
    conv = pv.read(out / "convolution.vtp")
    cref = vv.convolution_surface(tree, resolution=40)
    assert conv.n_points == cref.n_points > 200
    np.testing.assert_allclose(conv.points, cref.points, atol=1e-4)
    np.testing.assert_array_equal(conv.point_data["segment"], cref.point_data["segment"])


def test_pvpython_layout_table_risk_equal_library(filters_run, tree):
    out, _ = filters_run
    lay = pv.read(out / "layout_radial.vtp")
    ref = vv.layout_tree(tree).to_polydata("radial")
    np.testing.assert_allclose(lay.points, ref.points, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(lay.cell_data["segment"], ref.cell_data["segment"])
    np.testing.assert_allclose(lay.cell_data["rgb"], ref.cell_data["rgb"], atol=1e-12)
    lay = pv.read(out / "layout_distance.vtp")
    ref = vv.layout_tree(tree, weights="distance", reference_point=(10.0, -20.0, 5.0)).to_polydata()
    np.testing.assert_allclose(lay.points, ref.points, rtol=0, atol=1e-12)

    from vtkmodules.vtkIOXML import vtkXMLTableReader

    r = vtkXMLTableReader()
    r.SetFileName(str(out / "branches.vtt"))
    r.Update()
    table = pv.wrap(r.GetOutput())
    ref = tree.branch_table()
    assert table.n_rows == len(ref["branch"]) > 100
    for name, values in ref.items():
        np.testing.assert_allclose(table[name], values, rtol=1e-15, equal_nan=True)

    from vesselvtk.analysis import risk_polydata

    risk = pv.read(out / "risk.vtp")
    ref = risk_polydata(tree, surfaces=[pv.read(SAMPLES / "tumours.vtp")], margin=15.0)
    np.testing.assert_allclose(risk.cell_data["surface"], ref.cell_data["surface"], atol=1e-6)
    np.testing.assert_array_equal(risk.cell_data["at_risk"], ref.cell_data["at_risk"])
    assert 0 < int(np.sum(ref.cell_data["at_risk"])) < tree.n_edges


def test_pvpython_mesh_sdf_and_carve_equal_library(filters_run):
    out, _ = filters_run
    liver = pv.read(SAMPLES / "liver_surface.vtp").triangulate()
    ref = vv.mesh_sdf(liver, resolution=40)
    got = pv.read(out / "mesh_sdf.vti")
    assert got.dimensions == ref.dimensions
    np.testing.assert_array_equal(np.asarray(got["sdf"]), np.asarray(ref["sdf"]))
    carved = vv.sdf_difference(ref, vv.carve.sphere(liver.center, 25.0).on_grid(ref))
    got = pv.read(out / "carve.vti")
    np.testing.assert_array_equal(np.asarray(got["sdf"]), np.asarray(carved["sdf"]))
    assert (np.asarray(got["sdf"]) > np.asarray(ref["sdf"])).any()   # something was cut


SPLIT = r"""
import sys
from paraview.simple import *
from paraview import servermanager as sm
out, swc = sys.argv[1:3]
r = VesselTreeReader(FileName=swc)
s = VesselSDF(Input=r, Resolution=64)
SaveData(out + "/split.pvti", proxy=s)
pm = sm.vtkProcessModule.GetProcessModule()
print("RANKS", pm.GetNumberOfLocalPartitions(), flush=True)
"""


def test_mpirun_two_pvbatch_ranks_equal_serial(tmp_path, tree):
    script = tmp_path / "split.py"
    script.write_text(SPLIT)
    res, log = _vesselvtk_paraview("pvbatch", str(script), str(tmp_path),
                                   str(SAMPLES / "liver_portal.swc"), mpi=2)
    assert "RANKS 2" in res.stdout, log[-4000:]
    pieces = sorted((tmp_path / "split").glob("*.vti"))
    assert len(pieces) == 2, log[-2000:]
    ref = vv.SkeletonSDF(tree, resolution=64).volume
    nx, ny, nz = ref.dimensions
    full = {a: np.asarray(ref.point_data[a]).reshape(nz, ny, nx) for a in ("sdf", "segment")}
    grid = np.asarray(ref.points).reshape(nz, ny, nx, 3)
    covered = np.zeros((nz, ny, nx), bool)
    for f in pieces:
        piece = pv.read(f)
        e = piece.extent
        assert piece.n_points < ref.n_points                      # a piece, not the whole
        sl = (slice(e[4], e[5] + 1), slice(e[2], e[3] + 1), slice(e[0], e[1] + 1))
        assert_same_volume(np.asarray(piece.point_data["sdf"]),
                           np.asarray(piece.point_data["segment"]), full["sdf"][sl].ravel(),
                           full["segment"][sl].ravel(), tree, grid[sl].reshape(-1, 3),
                           ref.spacing)
        covered[sl] = True
    assert covered.all()
    whole = pv.read(tmp_path / "split.pvti")
    np.testing.assert_array_equal(whole.point_data["sdf"], ref.point_data["sdf"])


SHARED = r"""
import sys
from paraview.simple import *
from paraview import servermanager as sm
swc, liver_file = sys.argv[1:3]
ranks = sm.vtkProcessModule.GetProcessModule().GetNumberOfLocalPartitions()

def area(proxy):
    ia = IntegrateVariables(Input=proxy)
    ia.UpdatePipeline()
    return sm.Fetch(ia).GetCellData().GetArray("Area").GetValue(0)

liver = XMLPolyDataReader(FileName=[liver_file])
tree = VesselTreeReader(FileName=swc)
tree.UpdatePipeline()
print("BEFORE", area(liver), liver.GetDataInformation().GetNumberOfPoints(),
      tree.GetDataInformation().GetNumberOfPoints())
for name, f in (("meshsdf", VesselMeshSDF), ("carve", VesselCarve)):
    c = Contour(Input=f(Input=liver, Resolution=40), ContourBy=["POINTS", "sdf"],
                Isosurfaces=[0.0])
    print("CONTOUR", name, area(c))
VesselRisk(Input=tree, Surface=liver).UpdatePipeline()
VesselSDF(Input=tree, Resolution=32).UpdatePipeline()
print("AFTER", area(liver), liver.GetDataInformation().GetNumberOfPoints(),
      tree.GetDataInformation().GetNumberOfPoints())
print("RANKS", ranks, flush=True)
"""


def test_mpirun_shared_inputs_untouched_and_image_pieces(tmp_path):
    """Under ``mpirun -np 2``: the filters gather their inputs without changing what a
    shared upstream holds for its other consumers (the liver's area and the tree's points
    are those of one copy), and Vessel Mesh SDF / Carve hand out a piece a rank, so their
    contours have the serial area (not twice it)."""
    script = tmp_path / "shared.py"
    script.write_text(SHARED)
    args = ("pvbatch", str(script), str(SAMPLES / "liver_portal.swc"),
            str(SAMPLES / "liver_surface.vtp"))
    runs = {}
    for mpi in (0, 2):
        res, log = _vesselvtk_paraview(*args, mpi=mpi)
        assert f"RANKS {max(mpi, 1)}" in res.stdout, log[-4000:]
        runs[mpi] = {}
        for line in res.stdout.splitlines():
            words = line.split()
            if words and words[0] in ("BEFORE", "AFTER"):
                runs[mpi][words[0]] = words[1:]
            elif words and words[0] == "CONTOUR":
                runs[mpi][words[1]] = float(words[2])
    serial, parallel = runs[0], runs[2]
    assert parallel["AFTER"] == parallel["BEFORE"] == serial["BEFORE"], runs
    assert serial["BEFORE"][1:] == ["3001", "1001"], serial
    for name in ("meshsdf", "carve"):
        np.testing.assert_allclose(parallel[name], serial[name], rtol=1e-9)
    assert serial["carve"] > serial["meshsdf"] > 6e4


def test_pvbatch_example_renders_the_contour(tmp_path):
    """plugins/examples/sdf_mpi.py (small): a PNG of the SDF contour coloured by segment."""
    prefix = tmp_path / "shot"
    res, log = _vesselvtk_paraview("pvbatch", str(ROOT / "plugins" / "examples" / "sdf_mpi.py"),
                                   "--tree", str(SAMPLES / "liver_portal.swc"), "--resolution",
                                   "96", "--size", "320", "240", "-o", str(prefix))
    assert "wrote" in res.stdout, log[-4000:]
    img = np.asarray(pv.read(prefix.with_suffix(".png")).point_data["PNGImage"])
    rgb = img[:, :3].astype(int)
    assert len(rgb) == 320 * 240
    vessel = np.abs(rgb - 255).sum(1) > 60                 # not the white background
    assert 0.02 < vessel.mean() < 0.6, vessel.mean()
    assert len(np.unique(rgb[vessel] // 32, axis=0)) > 8   # coloured by segment, not one hue
    pieces = list((tmp_path / "shot").glob("*.vti"))
    assert len(pieces) == 1 and pv.read(tmp_path / "shot.pvti").n_points > 10000
