"""The ParaView plugin's algorithms in a plain VTK pipeline (ParaView's decorators are then
no-ops), and loaded in ParaView's pvpython where that is installed (skipped otherwise)."""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import pyvista as pv

import vesselvtk as vv

PLUGIN = Path(__file__).resolve().parents[1] / "plugins" / "vesselvtk_plugin.py"


@pytest.fixture(scope="module")
def vp():
    spec = importlib.util.spec_from_file_location("vesselvtk_plugin", PLUGIN)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def swc(tmp_path_factory):
    path = tmp_path_factory.mktemp("plugin") / "tree.swc"
    vv.write_tree(vv.samples.liver_tree(n_edges=60), path)
    return path


def _reader(vp, path):
    r = vp.VesselTreeReader()
    r.SetFileName(str(path))
    r.Update()
    return r


def test_reader_and_filters_in_a_vtk_pipeline(vp, swc):
    tree = vv.read_tree(swc)
    r = _reader(vp, swc)
    poly = pv.wrap(r.GetOutputDataObject(0))
    assert poly.n_lines == tree.n_edges and "Radius" in poly.point_data

    s = vp.VesselSDF()
    s.SetResolution(40)
    s.SetInputConnection(r.GetOutputPort())
    s.Update()
    img = pv.wrap(s.GetOutputDataObject(0))
    ref = vv.SkeletonSDF(tree, resolution=40).volume
    assert img.dimensions == ref.dimensions
    np.testing.assert_allclose(img.point_data["sdf"], ref.point_data["sdf"])
    info = s.GetOutputInformation(0)
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline as sddp
    assert tuple(info.Get(sddp.WHOLE_EXTENT())) == ref.extent

    m = vp.VesselSurface()
    m.SetResolution(40)
    m.SetInputConnection(r.GetOutputPort())
    m.Update()
    assert pv.wrap(m.GetOutputDataObject(0)).n_cells > 100

    lay = vp.VesselLayout()
    lay.SetRadial(1)
    lay.SetInputConnection(r.GetOutputPort())
    lay.Update()
    lp = pv.wrap(lay.GetOutputDataObject(0))
    assert lp.n_lines == tree.n_edges and "rgb" in lp.cell_data

    ball = pv.Sphere(radius=10.0, center=np.asarray(tree.points).mean(0))
    risk = vp.VesselRisk()
    risk.SetMargin(5.0)
    risk.SetInputConnection(0, r.GetOutputPort())
    risk.SetInputDataObject(1, ball)
    risk.Update()
    out = pv.wrap(risk.GetOutputDataObject(0))
    from vesselvtk.analysis import surface_distance
    d = surface_distance(tree, ball)
    seg = np.asarray(out.cell_data["segment"])
    np.testing.assert_allclose(out.cell_data["surface"], d[seg])
    assert np.array_equal(out.cell_data["at_risk"] > 0, d[seg] < 5.0)


def test_reader_error_names_the_file(vp, tmp_path):
    bad = tmp_path / "bad.swc"
    bad.write_text("1 1 0 0 0 1 -1\n2 1 0 0 nan 1 1\n")
    r = vp.VesselTreeReader()
    r.SetFileName(str(bad))
    with pytest.raises(Exception, match="bad.swc"):
        r.RequestData(None, None, None)


def _paraview_vtk():
    """(pvpython, its VTK version) or None."""
    exe = shutil.which("pvpython")
    if exe is None:
        return None
    res = subprocess.run([exe, "-c", "import vtkmodules; print(vtkmodules.__version__)"],
                         capture_output=True, text=True, timeout=120)
    try:
        return exe, tuple(int(v) for v in res.stdout.strip().split(".")[:3])
    except ValueError:
        return None


PARAVIEW = _paraview_vtk()


@pytest.mark.skipif(PARAVIEW is None or PARAVIEW[1] < (9, 3, 1),
                    reason="needs ParaView's pvpython with VTK >= 9.3.1 (pyvista's minimum; "
                           "Debian's ParaView 5.11 has VTK 9.2)")
def test_plugin_loads_in_paraview(swc, tmp_path):
    site = next(p for p in sys.path if p.endswith("site-packages"))
    libs = Path(site) / "pyopencl" / ".libs"
    script = tmp_path / "s.py"
    script.write_text(f"""
import inspect, sys
if not hasattr(inspect, "getargspec"):
    inspect.getargspec = inspect.getfullargspec
sys.path.append({str(Path(__file__).resolve().parents[1])!r})
sys.path.append({site!r})
from paraview.simple import *
LoadPlugin({str(PLUGIN)!r}, remote=False, ns=globals())
r = VesselTreeReader(FileName={str(swc)!r})
lay = VesselLayout(Input=r)
lay.UpdatePipeline()
print("LINES", servermanager.Fetch(lay).GetNumberOfLines())
s = VesselSDF(Input=r)
s.Resolution = 40
s.UpdatePipeline()
print("DIMS", servermanager.Fetch(s).GetDimensions())
""")
    env = dict(os.environ, OCL_ICD_VENDORS=str(libs),
               LD_LIBRARY_PATH=f"{libs}:{os.environ.get('LD_LIBRARY_PATH', '')}")
    res = subprocess.run([PARAVIEW[0], str(script)], capture_output=True, text=True,
                         timeout=300, env=env)
    assert "LINES 60" in res.stdout, res.stdout[-2000:] + res.stderr[-2000:]
    dims = vv.SkeletonSDF(vv.read_tree(swc), resolution=40).dims
    assert f"DIMS {tuple(dims)}" in res.stdout, res.stdout[-2000:] + res.stderr[-2000:]
