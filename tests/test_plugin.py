"""The ParaView plugin's algorithms in a plain VTK pipeline (ParaView's decorators are then
no-ops): every filter's output equals the library's, Vessel SDF returns the extent asked
for, bad input is one error line naming the filter. ParaView itself: tests/test_paraview.py."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import pyvista as pv
from vtkmodules.vtkCommonDataModel import vtkDataSetAttributes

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


@pytest.fixture(scope="module")
def reader(vp, swc):
    r = vp.VesselTreeReader()
    r.SetFileName(str(swc))
    r.Update()
    return r


def _run(alg, reader, **props):
    for name, value in props.items():
        getattr(alg, f"Set{name}")(*np.atleast_1d(value))
    alg.SetInputConnection(0, reader.GetOutputPort())
    alg.Update()
    assert alg.error_message is None, alg.error_message
    return pv.wrap(alg.GetOutputDataObject(0))


def test_reader_equals_read_tree(reader, swc):
    tree = vv.read_tree(swc)
    poly = pv.wrap(reader.GetOutputDataObject(0))
    ref = tree.to_polydata()
    assert poly.n_lines == tree.n_edges == 60
    np.testing.assert_array_equal(poly.points, ref.points)
    np.testing.assert_array_equal(poly.point_data["Radius"], ref.point_data["Radius"])
    np.testing.assert_array_equal(poly.cell_data["segment"], ref.cell_data["segment"])


def test_sdf_whole_and_sub_extents(vp, reader, swc):
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline as sddp

    tree = vv.read_tree(swc)
    s = vp.VesselSDF()
    img = _run(s, reader, Resolution=40, Padding=3.0)
    ref = vv.SkeletonSDF(tree, resolution=40, padding=3.0).volume
    assert img.dimensions == ref.dimensions
    np.testing.assert_allclose(img.origin, ref.origin)
    for name in ("sdf", "segment"):
        np.testing.assert_array_equal(img.point_data[name], ref.point_data[name])
    nx, ny, nz = ref.dimensions
    assert tuple(s.GetOutputInformation(0).Get(sddp.WHOLE_EXTENT())) == (0, nx - 1, 0, ny - 1,
                                                                         0, nz - 1)
    # a sub-extent (a fresh filter: VTK keeps a larger output that contains the request)
    ext = (3, nx - 5, 2, ny - 1, 6, 17)
    s = vp.VesselSDF()
    s.SetResolution(40)
    s.SetPadding(3.0)
    s.SetInputConnection(reader.GetOutputPort())
    s.UpdateExtent(ext)
    sub = pv.wrap(s.GetOutputDataObject(0))
    assert tuple(sub.extent) == ext and s.last_extent == ext
    full = np.asarray(ref.point_data["sdf"]).reshape(nz, ny, nx)
    np.testing.assert_array_equal(np.asarray(sub.point_data["sdf"]).reshape(12, ny - 2, nx - 7),
                                  full[6:18, 2:, 3:nx - 4])
    # pieces 0 and 1 of 2, with a ghost layer: they overlap by one plane more than
    # without, the extra layer's cells are marked as duplicates, the values are the whole's
    exts, cells = [], []
    for piece in (0, 1):
        s = vp.VesselSDF()
        s.SetResolution(40)
        s.SetPadding(3.0)
        s.SetInputConnection(reader.GetOutputPort())
        s.UpdatePiece(piece, 2, 1)
        out = s.GetOutputDataObject(0)
        e = out.GetExtent()
        exts.append(e)
        sl = (slice(e[4], e[5] + 1), slice(e[2], e[3] + 1), slice(e[0], e[1] + 1))
        np.testing.assert_array_equal(pv.wrap(out).point_data["sdf"], full[sl].ravel())
        ghost = out.GetCellData().GetArray(vtkDataSetAttributes.GhostArrayName())
        g = np.array([ghost.GetValue(i) for i in range(ghost.GetNumberOfTuples())])
        cells.append((g == 0).sum())
        assert 0 < (g == vtkDataSetAttributes.DUPLICATECELL).sum() < g.size
    axis = next(a for a in range(3) if exts[0][2 * a + 1] < nx - 1 + (ny - nx) * (a == 1)
                + (nz - nx) * (a == 2))
    assert exts[0][2 * axis + 1] - exts[1][2 * axis] == 2, exts   # 1 shared + 1 ghost plane
    assert sum(cells) == (nx - 1) * (ny - 1) * (nz - 1)          # the own cells tile the grid
    # the spacing property
    img = _run(vp.VesselSDF(), reader, Spacing=2.5)
    ref = vv.SkeletonSDF(tree, spacing=2.5).volume
    np.testing.assert_array_equal(img.point_data["sdf"], ref.point_data["sdf"])


def test_surfaces_layout_table_equal_the_library(vp, reader, swc):
    tree = vv.read_tree(swc)
    m = _run(vp.VesselSurface(), reader, Resolution=40)
    ref = vv.SkeletonSDF(tree, resolution=40).to_mesh()
    np.testing.assert_array_equal(m.points, ref.points)
    np.testing.assert_array_equal(m.point_data["segment"], ref.point_data["segment"])
    m = _run(vp.VesselSurface(), reader, Resolution=40, KeepThinVessels=1)
    ref = vv.SkeletonSDF(tree, resolution=40).to_mesh(min_radius="voxel")
    np.testing.assert_array_equal(m.points, ref.points)

    c = _run(vp.VesselConvolutionSurface(), reader, Resolution=40)
    cref = vv.convolution_surface(tree, resolution=40)
    assert c.n_cells == cref.n_cells > 100
    np.testing.assert_allclose(c.points, cref.points, atol=1e-5)

    for radial, weights, mode in ((0, 0, "linear"), (1, 1, "radial")):
        lp = _run(vp.VesselLayout(), reader, Radial=radial, Weights=weights)
        lref = vv.layout_tree(tree, weights=("reduced", "nodes")[weights]).to_polydata(mode)
        np.testing.assert_array_equal(lp.points, lref.points)
        np.testing.assert_array_equal(lp.cell_data["rgb"], lref.cell_data["rgb"])
        np.testing.assert_array_equal(lp.cell_data["segment"], lref.cell_data["segment"])
    point = np.asarray(tree.points)[10]
    lp = _run(vp.VesselLayout(), reader, Weights=2, ReferencePoint=point)
    lref = vv.layout_tree(tree, weights="distance", reference_point=point).to_polydata()
    np.testing.assert_array_equal(lp.points, lref.points)

    t = vp.VesselBranchTable()
    t.SetInputConnection(reader.GetOutputPort())
    t.Update()
    table = t.GetOutputDataObject(0)
    ref = tree.branch_table()
    assert table.GetNumberOfColumns() == len(ref) and table.GetNumberOfRows() == len(ref["branch"])
    for name, values in ref.items():
        col = table.GetColumnByName(name)
        got = np.array([col.GetValue(i) for i in range(col.GetNumberOfTuples())])
        np.testing.assert_array_equal(got, values)


def test_risk_equals_surface_distance(vp, reader, swc):
    from vesselvtk.analysis import surface_distance

    tree = vv.read_tree(swc)
    ball = pv.Sphere(radius=10.0, center=np.asarray(tree.points).mean(0))
    risk = vp.VesselRisk()
    risk.SetMargin(5.0)
    risk.SetInputConnection(0, reader.GetOutputPort())
    risk.SetInputDataObject(1, ball)
    risk.Update()
    out = pv.wrap(risk.GetOutputDataObject(0))
    d = surface_distance(tree, ball)
    seg = np.asarray(out.cell_data["segment"])
    np.testing.assert_allclose(out.cell_data["surface"], d[seg])
    assert np.array_equal(out.cell_data["at_risk"] > 0, d[seg] < 5.0)
    assert ball.n_points == pv.Sphere(radius=10.0).n_points  # the input is untouched
    assert "path" not in out.cell_data                        # no path input: no +inf array


def test_risk_without_surface_is_one_message(vp, reader, capfd, caplog, monkeypatch):
    """Input 1 is optional for the pipeline: no "Input port 1 has 0 connections" errors
    from VTK, one message of the filter's."""
    lines = _reports(vp, monkeypatch)
    risk = vp.VesselRisk()
    risk.SetInputConnection(0, reader.GetOutputPort())
    risk.Update()
    vtk_messages = capfd.readouterr().err + caplog.text   # pyvista sends VTK's to logging
    assert risk.error_message.startswith("Vessel Risk: no Surface is connected (input 1")
    assert lines == [("error", risk.error_message)]
    assert "connections" not in vtk_messages, vtk_messages
    assert risk.GetOutputDataObject(0).GetNumberOfPoints() == 0


def test_bad_input_is_one_error_naming_the_filter(vp, tmp_path):
    bad = tmp_path / "bad.swc"
    bad.write_text("1 1 0 0 0 1 -1\n2 1 0 0 nan 1 1\n")
    r = vp.VesselTreeReader()
    r.SetFileName(str(bad))
    r.Update()
    assert r.error_message.startswith("Vessel Tree Reader: ")
    assert "bad.swc:2" in r.error_message and "non-finite" in r.error_message
    assert r.GetOutputDataObject(0).GetNumberOfPoints() == 0

    empty = pv.PolyData()
    s = vp.VesselSDF()
    s.SetInputDataObject(0, empty)
    s.Update()
    assert s.error_message == "Vessel SDF: the input tree has no points"


def _reports(vp, monkeypatch):
    """The error and warning lines the plugin writes to the output window."""
    lines = []
    monkeypatch.setattr(vp, "_report", lambda text: lines.append(("error", text)))
    monkeypatch.setattr(vp, "_report_warning", lambda text: lines.append(("warning", text)))
    return lines


def _fails(alg, reader, lines, message, **props):
    """``alg`` with ``props`` fails with one error line ``message`` (a substring) and no
    output: no points, and for an image an empty whole extent."""
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline as sddp

    for name, value in props.items():
        getattr(alg, f"Set{name}")(*np.atleast_1d(value))
    if reader is not None:
        alg.SetInputConnection(0, reader.GetOutputPort())
    del lines[:]
    alg.Update()
    assert alg.error_message is not None and message in alg.error_message, alg.error_message
    assert alg.error_message.startswith(alg.label + ": ")
    assert lines == [("error", alg.error_message)], lines            # once, not per pass
    out = alg.GetOutputDataObject(0)
    assert out.GetNumberOfPoints() == 0
    if out.IsA("vtkImageData"):
        assert tuple(alg.GetOutputInformation(0).Get(sddp.WHOLE_EXTENT())) == (0, -1) * 3
        assert out.GetPointData().GetNumberOfArrays() == 0


def test_failed_image_filters_announce_an_empty_extent_once(vp, reader, monkeypatch):
    """A Vessel SDF, Mesh SDF or Carve that cannot be built announces an empty extent (the
    error found in RequestInformation, before the extent), reports it once and runs the
    failing step once; a piece that fails in RequestData leaves no extent behind either."""
    from vesselvtk.samples import sample_path
    from vtkmodules.vtkIOXML import vtkXMLPolyDataReader

    lines = _reports(vp, monkeypatch)
    # 3000 voxels along the longest axis: 6.5e9 voxels, more than SkeletonSDF builds
    _fails(vp.VesselSDF(), reader, lines, "more than 2^31 voxels", Resolution=3000)
    _fails(vp.VesselSDF(), reader, lines, "no OpenCL device matches 'nosuchdevice'",
           Device="nosuchdevice")
    _fails(vp.VesselSDF(), reader, lines, "Resolution must be at least 7", Resolution=6)
    liver = vtkXMLPolyDataReader()
    liver.SetFileName(str(sample_path("liver_surface.vtp")))
    made = []
    real = vp.VesselMeshSDF._make
    monkeypatch.setattr(vp.VesselMeshSDF, "_make", lambda self, i: made.append(1) or real(self, i))
    _fails(vp.VesselMeshSDF(), liver, lines, "Resolution must be at least 7", Resolution=6)
    import vesselvtk.triangle_sdf

    monkeypatch.setattr(vesselvtk.triangle_sdf, "available_memory", lambda: 2**30)  # 1 GiB
    _fails(vp.VesselMeshSDF(), liver, lines, "memory", Resolution=1000)
    assert len(made) == 1                                         # the failing build once
    _fails(vp.VesselCarve(), liver, lines, "memory", Resolution=1000)
    monkeypatch.undo()
    lines = _reports(vp, monkeypatch)

    # the build of the piece itself fails (after RequestInformation passed)
    def no_memory(self, grid, ext):
        raise MemoryError("no memory for this piece")
    monkeypatch.setattr(vp.VesselSDF, "_piece", no_memory)
    s = vp.VesselSDF()
    s.SetResolution(24)
    s.SetInputConnection(reader.GetOutputPort())
    s.Update()
    assert s.error_message == "Vessel SDF: no memory for this piece" and len(lines) == 1
    out = s.GetOutputDataObject(0)
    assert out.GetNumberOfPoints() == 0 and out.GetPointData().GetNumberOfArrays() == 0
    s.Update()
    assert len(lines) == 1                         # not rebuilt, nor reported, again


def test_properties_are_checked_when_the_filter_runs(vp, reader, swc, monkeypatch):
    """Every property is checked in RequestData (RequestInformation for the volumes): one
    error line in the user's terms, no output; 0 keeps its documented meaning."""
    from vesselvtk.samples import sample_path
    from vtkmodules.vtkIOXML import vtkXMLPolyDataReader

    lines = _reports(vp, monkeypatch)
    lay = vp.VesselLayout()
    lay.SetWeights(7)                                            # no traceback here
    _fails(lay, reader, lines, "Weights must be 0 (reduced tree nodes), 1 (tree nodes) or 2 "
           "(closeness to Reference Point), got 7")
    _fails(vp.VesselLayout(), reader, lines, "got -1", Weights=-1)
    lay.SetWeights(1)
    lay.Update()
    assert lay.error_message is None and lay.GetOutputDataObject(0).GetNumberOfLines() == 60

    # Spacing: 0 is "use Resolution", negative an error (not the default)
    liver = vtkXMLPolyDataReader()
    liver.SetFileName(str(sample_path("liver_surface.vtp")))
    for alg, inp in ((vp.VesselSDF(), reader), (vp.VesselSurface(), reader),
                     (vp.VesselConvolutionSurface(), reader), (vp.VesselMeshSDF(), liver),
                     (vp.VesselCarve(), liver)):
        _fails(alg, inp, lines, "Spacing must be positive (or 0: use Resolution), got -1",
               Spacing=-1.0)
    # Padding: -1 is the default, 0 no margin, other negatives an error
    _fails(vp.VesselSDF(), reader, lines, "Padding must be at least 0 (or -1: twice the "
           "largest radius), got -5", Padding=-5.0)
    tree = vv.read_tree(swc)
    for pad in (0.0, -1.0):
        img = _run(vp.VesselSDF(), reader, Resolution=24, Padding=pad)
        ref = vv.SkeletonSDF(tree, resolution=24, padding=None if pad < 0 else pad).volume
        np.testing.assert_array_equal(img.point_data["sdf"], ref.point_data["sdf"])
    # Iso in the user's terms; an Iso the field reaches nowhere says so
    for iso in (0.0, -1.0):
        _fails(vp.VesselConvolutionSurface(), reader, lines,
               f"Iso must lie in (0, 1000) (0.5: the vessel wall), got {iso:g}", Iso=iso)
    del lines[:]
    c = _run(vp.VesselConvolutionSurface(), reader, Resolution=24, Iso=2.0)
    assert c.n_points == 0 and len(lines) == 1 and lines[0][0] == "warning"
    assert "reaches Iso 2 nowhere" in lines[0][1] and "lower Iso" in lines[0][1]

    # Resolution: one rule a filter, the library's (the property's minimum is the same)
    lib = {vp.VesselSDF: lambda n: vv.SkeletonSDF.grid_of(tree, resolution=n),
           vp.VesselSurface: lambda n: vv.SkeletonSDF.grid_of(tree, resolution=n),
           vp.VesselConvolutionSurface: lambda n: vv.convolution_surface(tree, resolution=n),
           vp.VesselMeshSDF: lambda n: vv.mesh_sdf(pv.Icosphere(radius=5.0), resolution=n),
           vp.VesselCarve: lambda n: vv.mesh_sdf(pv.Icosphere(radius=5.0), resolution=n)}
    assert {cls.min_resolution for cls in lib} == {7, 8}
    for cls, build in lib.items():
        n = cls.min_resolution
        with pytest.raises(ValueError, match=f"resolution must be at least {n}, got {n - 1}"):
            build(n - 1)
        build(n)
        inp = liver if cls in (vp.VesselMeshSDF, vp.VesselCarve) else reader
        _fails(cls(), inp, lines, f"Resolution must be at least {n} (or set Spacing), got "
               f"{n - 1}", Resolution=n - 1)
        alg = cls()
        alg.SetResolution(n)
        alg.SetInputConnection(inp.GetOutputPort())
        alg.Update()
        assert alg.error_message is None, alg.error_message


def test_surface_warning_names_the_checkbox(vp, reader, monkeypatch):
    """Vessel Surface's lost thin vessels: a warning line in the output window naming the
    Keep Thin Vessels checkbox (not min_radius), no Python warning, no error."""
    import warnings

    lines = _reports(vp, monkeypatch)
    s = vp.VesselSurface()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _run(s, reader, Resolution=40)
    assert not [w for w in caught if issubclass(w.category, UserWarning)], caught
    assert len(lines) == 1 and lines[0][0] == "warning", lines
    text = lines[0][1]
    assert text.startswith("Vessel Surface: 30 of 60 edges have no surface")
    assert "the Keep Thin Vessels checkbox keeps them" in text and "min_radius" not in text
    assert s.warning_messages == [text]
    del lines[:]
    _run(vp.VesselSurface(), reader, Resolution=40, KeepThinVessels=1)
    assert lines == []


def test_reader_suffixes_agree_with_the_library(vp, tmp_path):
    """The reader registers what read_tree reads (.vtk included) and its error lists it."""
    from vesselvtk.io import READ_SUFFIXES

    assert sorted(vp.VesselTreeReader.suffixes) == sorted(READ_SUFFIXES)
    tree = vv.samples.liver_tree(n_edges=20)
    vv.write_tree(tree, tmp_path / "tree.vtk")
    r = vp.VesselTreeReader()
    r.SetFileName(str(tmp_path / "tree.vtk"))
    r.Update()
    assert r.error_message is None and r.GetOutputDataObject(0).GetNumberOfLines() == 20
    (tmp_path / "tree.txt").write_text("1 1 0 0 0 1 -1\n")
    r.SetFileName(str(tmp_path / "tree.txt"))
    r.Update()
    listed = r.error_message.split("supported: ")[1].replace(",", " ").split()
    assert sorted(listed) == sorted(vp.VesselTreeReader.suffixes)


def test_paraview_command_requirements_and_environment(monkeypatch, tmp_path):
    from vesselvtk.cli import main
    from vesselvtk.cli.common import UsageError
    from vesselvtk.cli.paraview import (PYVISTA_FOR_VTK92, cache_root, find_program,
                                        launch_environment, requirements)

    none = {"vtk": "9.2.20230111", "modules": {}}
    reqs = requirements(none)
    assert reqs[0] == f"pyvista=={PYVISTA_FOR_VTK92}" and "pocl-binary-distribution" in reqs
    assert "numpy" not in reqs and "scipy" not in reqs        # never ParaView's own
    newer = requirements({"vtk": "9.4.2", "modules": {}})
    assert newer[0] == f"pyvista=={pv.__version__}"
    have = requirements({"vtk": "9.2.2", "modules": dict.fromkeys(
        ["pyvista", "pyopencl", "pocl_binary_distribution"], True)})
    assert not any(r.startswith(("pyvista", "pyopencl", "pocl")) for r in have)

    env = launch_environment({"site": "/c/site", "plugins": "/c/plugins"},
                             {"PYTHONPATH": "/x", "PYTHONHOME": "/h"})
    assert env["PYTHONPATH"] == "/c/site:/x" and env["PV_PLUGIN_PATH"] == "/c/plugins"
    assert env["VESSELVTK_PARAVIEW_SITE"] == "/c/site" and "PYTHONHOME" not in env

    monkeypatch.setenv("VESSELVTK_CACHE", str(tmp_path / "c"))
    assert cache_root() == tmp_path / "c"
    with pytest.raises(UsageError, match="no pvbatch in"):
        find_program("pvbatch", str(tmp_path))
    with pytest.raises(UsageError, match="unknown ParaView program 'vtk'"):
        find_program("vtk")
    assert main(["paraview", "--paraview", str(tmp_path), "pvpython"]) == 2  # options first


def test_mesh_sdf_and_carve_filters_equal_the_library(vp):
    import pyvista as pv
    from vtkmodules.vtkIOXML import vtkXMLPolyDataReader

    import vesselvtk as vv
    from vesselvtk.samples import sample_path

    r = vtkXMLPolyDataReader()
    r.SetFileName(str(sample_path("liver_surface.vtp")))
    f = vp.VesselMeshSDF()
    f.SetInputConnection(r.GetOutputPort())
    f.SetResolution(40)
    f.Update()
    liver = pv.read(sample_path("liver_surface.vtp")).triangulate()
    ref = vv.mesh_sdf(liver, resolution=40)
    got = pv.wrap(f.GetOutputDataObject(0))
    assert np.array_equal(np.asarray(got["sdf"]), np.asarray(ref["sdf"]))
    c = vp.VesselCarve()
    c.SetInputConnection(r.GetOutputPort())
    c.SetResolution(40)
    c.SetCentre(*liver.center)
    c.SetRadius(25.0)
    c.Update()
    carved = vv.sdf_difference(ref, vv.carve.sphere(liver.center, 25.0).on_grid(ref))
    assert np.array_equal(np.asarray(pv.wrap(c.GetOutputDataObject(0))["sdf"]),
                          np.asarray(carved["sdf"]))
    # an open surface: one error line naming the filter, no output
    from vtkmodules.vtkFiltersSources import vtkSphereSource
    from vtkmodules.vtkFiltersCore import vtkClipPolyData
    from vtkmodules.vtkCommonDataModel import vtkPlane

    sphere = vtkSphereSource()
    plane = vtkPlane()
    clip = vtkClipPolyData()
    clip.SetInputConnection(sphere.GetOutputPort())
    clip.SetClipFunction(plane)
    bad = vp.VesselMeshSDF()
    bad.SetInputConnection(clip.GetOutputPort())
    bad.Update()
    assert "open edges" in (bad.error_message or "")
