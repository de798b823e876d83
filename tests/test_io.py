"""File formats: SWC, VTP/VTK, TubeTK .tre, JSON; the VMTK centerline merge; real data."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import vesselvtk as vv
from vesselvtk.io.centerlines import tree_from_polydata

pv = pytest.importorskip("pyvista")


# -- helpers ------------------------------------------------------------------------------
def write_text(path, text):
    path.write_text(text)
    return path


def assert_same_tree(a, b):
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.radii, b.radii)
    np.testing.assert_array_equal(a.parents, b.parents)


def polyline_poly(lines, radius_name="Radius", radii=None):
    """PolyData with one polyline per list of points, each with its own point copies."""
    pts = np.concatenate([np.asarray(line, float) for line in lines])
    cells, start = [], 0
    for line in lines:
        cells += [len(line), *range(start, start + len(line))]
        start += len(line)
    poly = pv.PolyData(pts, lines=np.asarray(cells))
    poly.point_data[radius_name] = np.ones(len(pts)) if radii is None else np.asarray(radii, float)
    return poly


@st.composite
def random_trees(draw, max_nodes=30):
    n = draw(st.integers(1, max_nodes))
    # a random tree, then shuffled ids so that children may come before parents
    parent_rank = [-1] + [draw(st.integers(0, i - 1)) for i in range(1, n)]
    perm = np.asarray(draw(st.permutations(range(n))))
    parents = np.full(n, -1, dtype=np.int64)
    for rank in range(1, n):
        parents[perm[rank]] = perm[parent_rank[rank]]
    coord = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False, width=64)
    points = np.asarray(draw(st.lists(st.tuples(coord, coord, coord), min_size=n, max_size=n)))
    radii = np.asarray(draw(st.lists(st.floats(1e-3, 50, allow_nan=False), min_size=n, max_size=n)))
    types = np.asarray(draw(st.lists(st.integers(0, 7), min_size=n, max_size=n)), dtype=np.int64)
    return vv.VesselTree(points, radii, parents, point_data={"type": types})


FAST = settings(max_examples=40, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])


# -- dispatch -------------------------------------------------------------------------------
def test_unknown_suffix_lists_supported(tmp_path):
    with pytest.raises(vv.TreeError, match=r"\.swc.*\.vtp.*\.vtk.*\.tre.*\.json"):
        vv.read_tree(tmp_path / "tree.xyz")
    tree = vv.VesselTree([[0, 0, 0], [1, 0, 0]], [1, 1], [-1, 0])
    with pytest.raises(vv.TreeError, match="read only"):
        vv.write_tree(tree, tmp_path / "tree.tre")
    with pytest.raises(vv.TreeError, match="supported"):
        vv.write_tree(tree, tmp_path / "tree")


def test_missing_file_names_path(tmp_path):
    missing = tmp_path / "nope.swc"
    with pytest.raises(FileNotFoundError, match="nope.swc"):
        vv.read_tree(missing)


def test_suffix_is_case_insensitive(tmp_path):
    tree = vv.VesselTree([[0, 0, 0], [1, 0, 0]], [1, 0.5], [-1, 0])
    vv.write_tree(tree, tmp_path / "T.SWC")
    assert_same_tree(vv.read_tree(tmp_path / "T.SWC"), tree)


# -- round trips --------------------------------------------------------------------------------
@FAST
@given(tree=random_trees())
def test_swc_round_trip_identical_and_deterministic(tmp_path_factory, tree):
    d = tmp_path_factory.mktemp("swc")
    vv.write_tree(tree, d / "a.swc")
    back = vv.read_tree(d / "a.swc")
    assert_same_tree(back, tree)
    np.testing.assert_array_equal(back.point_data["type"], tree.point_data["type"])
    first = (d / "a.swc").read_bytes()
    vv.write_tree(tree, d / "a.swc")
    assert (d / "a.swc").read_bytes() == first
    vv.write_tree(back, d / "b.swc")

    def data(name):
        return [ln for ln in (d / name).read_bytes().splitlines() if not ln.startswith(b"#")]

    assert data("a.swc") == data("b.swc")


@FAST
@given(tree=random_trees())
def test_swc_bfs_order_lists_parents_first(tmp_path_factory, tree):
    d = tmp_path_factory.mktemp("swcbfs")
    from vesselvtk.io import swc

    swc.write(tree, d / "t.swc", order="bfs")
    back = vv.read_tree(d / "t.swc")
    assert back.root == 0
    assert (back.parents[1:] < np.arange(1, back.n_nodes)).all()
    order = tree.order
    np.testing.assert_array_equal(back.points, tree.points[order])
    np.testing.assert_array_equal(back.radii, tree.radii[order])


@FAST
@given(tree=random_trees())
def test_json_round_trip(tmp_path_factory, tree):
    d = tmp_path_factory.mktemp("json")
    tree = tree.copy(point_data={**tree.point_data, "flow": tree.radii * 2.5,
                                 "edge:label": np.arange(tree.n_nodes)})
    vv.write_tree(tree, d / "t.json")
    back = vv.read_tree(d / "t.json")
    assert_same_tree(back, tree)
    for key, value in tree.point_data.items():
        np.testing.assert_array_equal(back.point_data[key], value)
    doc = json.loads((d / "t.json").read_text())
    assert doc["format"] == "vesselvtk-tree" and doc["version"] == 1
    assert set(doc["edge_data"]) == {"label"} and set(doc["point_data"]) == {"flow", "type"}
    first = (d / "t.json").read_bytes()
    vv.write_tree(back, d / "t.json")
    assert (d / "t.json").read_bytes() == first


@settings(max_examples=15, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(tree=random_trees(max_nodes=20))
def test_vtp_and_vtk_round_trip(tmp_path_factory, tree):
    d = tmp_path_factory.mktemp("vtp")
    for name in ("t.vtp", "t.vtk"):
        vv.write_tree(tree, d / name)
        back = vv.read_tree(d / name)
        assert_same_tree(back, tree)
        np.testing.assert_array_equal(back.point_data["type"], tree.point_data["type"])


def test_vtp_write_is_deterministic(tmp_path):
    tree = vv.VesselTree([[0, 0, 0], [0, 0, 1.1], [0.3, 0, 2]], [1, 0.7, 0.5], [-1, 0, 1])
    for name in ("a.vtp", "a.vtk"):
        vv.write_tree(tree, tmp_path / name)
        first = (tmp_path / name).read_bytes()
        vv.write_tree(tree, tmp_path / name)
        assert (tmp_path / name).read_bytes() == first
    poly = pv.read(tmp_path / "a.vtp")
    assert "Radius" in poly.point_data and "MaximumInscribedSphereRadius" not in poly.point_data


# -- SWC reading ----------------------------------------------------------------------------------
SWC_OK = """\
# a comment
   # indented comment

30 1 0 0 0 2.0 -1
7 3 0 0 10 1.5 30   # inline comment
12 3 -5 0 15 1.0 7 extra columns ignored
9 3 5 0 15 1.0 7
"""


def test_swc_any_order_noncontiguous_ids(tmp_path):
    tree = vv.read_tree(write_text(tmp_path / "t.swc", SWC_OK))
    assert tree.parents.tolist() == [-1, 0, 1, 1]
    assert tree.point_data["type"].tolist() == [1, 3, 3, 3]
    assert tree.point_data["type"].dtype == np.int64
    assert tree.point_data["swc_id"].tolist() == [30, 7, 12, 9]
    assert tree.points[2].tolist() == [-5.0, 0.0, 15.0]


def test_swc_child_listed_before_parent(tmp_path):
    text = "2 3 0 0 1 1 1\n3 3 0 0 2 1 2\n1 1 0 0 0 1 -1\n"
    tree = vv.read_tree(write_text(tmp_path / "t.swc", text))
    assert tree.parents.tolist() == [2, 0, -1]
    assert tree.root == 2


def test_swc_any_negative_parent_is_root(tmp_path):
    tree = vv.read_tree(write_text(tmp_path / "t.swc", "1 1 0 0 0 1 -5\n2 1 0 0 1 1 1\n"))
    assert tree.parents.tolist() == [-1, 0]


@pytest.mark.parametrize("text, line, pattern", [
    ("1 1 0 0 0 1 -1\n2 1 0 0 1 1 5\n", 2, r"parent id 5 .*not defined.* at node \[2\]"),
    ("1 1 0 0 0 1 -1\n2 1 0 0 1 1 1\n\n2 1 0 0 2 1 1\n", 4, r"duplicated SWC id 2 .*line 2"),
    ("1 1 0 0 0 1 -1\n2 1 0 0 1 1\n", 2, r"6 columns"),
    ("1 1 0 0 0 1 -1\n2 1 0 abc 1 1 1\n", 2, r"'abc' is not a number.* at node \[2\]"),
    ("1 1 0 0 0 1 -1\n2.5 1 0 0 1 1 1\n", 2, r"id '2.5' is not an integer"),
    ("1 1 0 0 0 1 -1\n2 x 0 0 1 1 1\n", 2, r"type 'x'"),
    ("1 1 0 0 0 1 -1\n2 1 0 0 1 1 one\n", 2, r"parent 'one'"),
    ("# header\n1 1 0 0 0 1 -1\n2 1 0 0 1 1 3\n3 1 0 0 2 1 2\n", 3, r"cycle.* at nodes \[2, 3\]"),
    ("1 1 0 0 0 1 -1\n2 1 0 0 1 1 2\n", 2, r"own parent"),
    ("1 1 0 0 0 -1 -1\n", 1, r"negative radius"),
    ("1 1 0 0 0 1 -1\n2 1 nan 0 1 1 1\n", 2, r"non-finite"),
])
def test_swc_errors_name_line_and_node(tmp_path, text, line, pattern):
    path = write_text(tmp_path / "bad.swc", text)
    with pytest.raises(vv.TreeError, match=pattern) as info:
        vv.read_tree(path)
    err = info.value
    assert err.line == line
    assert err.path == str(path)
    assert str(err).startswith(f"{path}:{line}: ")


def test_swc_empty_and_forest(tmp_path):
    with pytest.raises(vv.TreeError, match="no SWC nodes"):
        vv.read_tree(write_text(tmp_path / "empty.swc", "# nothing\n\n"))
    forest = write_text(tmp_path / "f.swc", "1 1 0 0 0 1 -1\n2 1 0 0 1 1 1\n3 1 5 5 5 1 -1\n")
    with pytest.raises(vv.TreeError, match="forest"):
        vv.read_tree(forest)
    with pytest.warns(UserWarning, match="kept the largest"):
        tree = vv.read_tree(forest, forest="largest")
    assert tree.n_nodes == 2


def test_swc_header_and_format(tmp_path):
    tree = vv.VesselTree([[0.1, 0.2, 1e-300], [1 / 3, 0, 0]], [1.0, 0.5], [-1, 0])
    vv.write_tree(tree, tmp_path / "t.swc")
    lines = (tmp_path / "t.swc").read_text().splitlines()
    assert lines[0].startswith("#")
    data = [ln for ln in lines if not ln.startswith("#")]
    assert data == ["1 0 0.1 0.2 1e-300 1.0 -1", f"2 0 {1 / 3!r} 0.0 0.0 0.5 1"]


# -- JSON schema errors -------------------------------------------------------------------------------
GOOD_DOC = {"format": "vesselvtk-tree", "version": 1, "points": [[0, 0, 0], [1, 0, 0]],
            "radii": [1, 0.5], "parents": [-1, 0]}


@pytest.mark.parametrize("change, pattern", [
    ({"format": "other"}, "'format'"),
    ({"version": 2}, "'version'"),
    ({"version": "1"}, "'version'"),
    ({"points": None}, "'points' must be a list"),
    ({"points": [[0, 0], [1, 0]]}, r"'points' must have shape"),
    ({"radii": ["a", 1]}, "'radii' must hold only numbers"),
    ({"parents": [-1, 0.5]}, "'parents' must hold integers"),
    ({"point_data": {"x": [1]}}, r"point_data\['x'\] has 1 values for 2 nodes"),
    ({"edge_data": []}, "'edge_data' must be an object"),
    ({"radii": [1, -1]}, "negative radius"),
])
def test_json_schema_errors_name_key(tmp_path, change, pattern):
    doc = {**GOOD_DOC, **change}
    path = tmp_path / "t.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(vv.TreeError, match=pattern) as info:
        vv.read_tree(path)
    assert info.value.path == str(path)


def test_json_missing_key_and_invalid_json(tmp_path):
    doc = dict(GOOD_DOC)
    del doc["radii"]
    path = tmp_path / "t.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(vv.TreeError, match="missing required key 'radii'"):
        vv.read_tree(path)
    path.write_text('{"format": "vesselvtk-tree",\n "version": 1,,}')
    with pytest.raises(vv.TreeError, match="invalid JSON") as info:
        vv.read_tree(path)
    assert info.value.line == 2
    path.write_text("[1, 2]")
    with pytest.raises(vv.TreeError, match="must be an object"):
        vv.read_tree(path)


def test_json_edge_data_null_root(tmp_path):
    doc = {**GOOD_DOC, "edge_data": {"w": [None, 2.5]}, "units": "mm"}
    path = tmp_path / "t.json"
    path.write_text(json.dumps(doc))
    tree = vv.read_tree(path)
    w = tree.point_data["edge:w"]
    assert np.isnan(w[0]) and w[1] == 2.5


# -- polydata: radius detection, merging ---------------------------------------------------------------
def test_radius_autodetect_point_data_names():
    for name in ("Radius", "radius", "MaximumInscribedSphereRadius"):
        poly = polyline_poly([[[0, 0, 0], [1, 0, 0], [2, 0, 0]]], name, [3, 2, 1])
        tree = vv.VesselTree.from_polydata(poly)
        assert tree.radii.tolist() == [3, 2, 1]
        assert name not in tree.point_data


def test_radius_from_cell_data_is_mean_of_touching_cells():
    poly = pv.PolyData(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [2, 1, 0]], float),
                       lines=np.array([2, 0, 1, 3, 1, 2, 3]))
    poly.cell_data["Radius"] = [4.0, 2.0]
    tree = tree_from_polydata(poly)
    assert tree.radii.tolist() == [4.0, 3.0, 2.0, 2.0]


def test_radius_by_name_and_missing_name_lists_arrays():
    poly = polyline_poly([[[0, 0, 0], [1, 0, 0]]], "Thickness", [2, 1])
    poly.cell_data["GroupIds"] = [0]
    assert tree_from_polydata(poly, radius="Thickness").radii.tolist() == [2, 1]
    with pytest.raises(vv.TreeError, match=r"'Diameter' not found.*point:Thickness.*cell:GroupIds"):
        tree_from_polydata(poly, radius="Diameter")
    with pytest.raises(vv.TreeError, match=r"no radius array.*point:Thickness"):
        tree_from_polydata(poly)


def test_no_lines_is_an_error():
    with pytest.raises(vv.TreeError, match="no line cells"):
        tree_from_polydata(pv.PolyData(np.zeros((3, 3))))
    with pytest.raises(vv.TreeError, match="PolyData"):
        tree_from_polydata("not a polydata")


def test_raw_vtk_polydata_and_other_point_arrays():
    poly = polyline_poly([[[0, 0, 0], [1, 0, 0], [2, 0, 0]]], "radius", [1, 1, 1])
    poly.point_data["Abscissas"] = [0.0, 1.0, 2.0]
    raw = poly.copy()  # a vtkPolyData subclass; unwrap to the plain VTK object
    import vtk

    plain = vtk.vtkPolyData()
    plain.DeepCopy(raw)
    tree = tree_from_polydata(plain)
    assert tree.n_nodes == 3 and tree.point_data["Abscissas"].tolist() == [0, 1, 2]


def test_overlapping_polylines_share_one_trunk():
    """Two source-to-target lines: an identical trunk, then copies that drift apart
    slowly (within tolerance for a while, alternately nearer and farther) before the
    branches separate. The result is one trunk, one bifurcation, no cross-links."""
    trunk = [[0.0, 0.0, z] for z in range(10)]
    drift = [0.01, 0.03, 0.02, 0.05, 0.04, 0.2, 0.5, 1.0, 2.0, 3.0]
    left = trunk + [[-d, 0.0, 10.0 + k] for k, d in enumerate(drift)]
    right = trunk + [[d, 0.0, 10.0 + k + 0.01] for k, d in enumerate(drift)]
    poly = polyline_poly([left, right], "MaximumInscribedSphereRadius", np.ones(40))
    tree = tree_from_polydata(poly, tolerance=0.15)
    assert (tree.n_children == 2).sum() == 1
    assert (tree.n_children == 0).sum() == 2
    assert (tree.n_children > 2).sum() == 0
    # merged: the 10 trunk copies and the drift points closer than 0.15 (all of the
    # first five are within 0.1 of each other; 0.2 apart is 0.4 > 0.15)
    assert tree.n_nodes == 40 - 10 - 5
    assert np.allclose(tree.points[tree.root], [0, 0, 0])


def test_tree_polydata_round_trip_keeps_ids_and_root():
    tree = vv.VesselTree([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], [2, 1, 0]],
                         [1, 2, 3, 4, 5], [1, 2, 3, -1, 2])
    back = vv.VesselTree.from_polydata(tree.to_polydata())
    assert_same_tree(back, tree)


def test_explicit_root_and_bad_root():
    poly = polyline_poly([[[0, 0, 0], [1, 0, 0], [2, 0, 0]]])
    assert tree_from_polydata(poly, root=2).parents.tolist() == [1, 2, -1]
    with pytest.raises(vv.TreeError, match="root point 7"):
        tree_from_polydata(poly, root=7)


def test_cycle_in_lines_names_points():
    poly = pv.PolyData(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 5]], float),
                       lines=np.array([4, 3, 0, 1, 2, 2, 2, 0]))
    poly.point_data["Radius"] = np.ones(4)
    with pytest.raises(vv.TreeError, match="cycle") as info:
        tree_from_polydata(poly)
    assert sorted(info.value.nodes) == [0, 1, 2]


def test_unconnected_lines_are_a_forest():
    poly = polyline_poly([[[0, 0, 0], [1, 0, 0]], [[10, 0, 0], [11, 0, 0], [12, 0, 0]]])
    with pytest.raises(vv.TreeError, match="2 unconnected trees"):
        tree_from_polydata(poly)
    with pytest.warns(UserWarning, match="largest"):
        assert tree_from_polydata(poly, forest="largest").n_nodes == 3


def test_bad_vtk_files(tmp_path):
    with pytest.raises(vv.TreeError, match="bad.vtp"):
        vv.read_tree(write_text(tmp_path / "bad.vtp", "not xml at all"))
    with pytest.raises(vv.TreeError, match="bad.vtk"):
        vv.read_tree(write_text(tmp_path / "bad.vtk", "garbage\n"))
    legacy = ("# vtk DataFile Version 3.0\nx\nASCII\nDATASET POLYDATA\nPOINTS 2 float\n"
              "0 0 0 1 0 0\nLINES 1 3\n2 0 1\n")
    with pytest.raises(vv.TreeError, match=r"lines.vtk.*no radius array"):
        vv.read_tree(write_text(tmp_path / "lines.vtk", legacy))


# -- TubeTK .tre ------------------------------------------------------------------------------------
TRE = """\
ObjectType = Scene
NDims = 3
NObjects = 4
ObjectType = Group
NDims = 3
ID = 0
ParentID = -1
Offset = 100 0 0
ObjectType = Tube
NDims = 3
ID = 1
ParentID = 0
Root = True
TransformMatrix = 1 0 0 0 1 0 0 0 1
Offset = 0 0 0
ElementSpacing = 1 1 1
PointDim = x y z r v1x v1y v1z v2x v2y v2z tx ty tz red green blue alpha id
NPoints = 4
Points =
0 0 0 2 0 0 0 0 0 0 0 0 1 1 0 0 1 0
0 0 1 2 0 0 0 0 0 0 0 0 1 1 0 0 1 1
0 0 2 1.5 0 0 0 0 0 0 0 0 1 1 0 0 1 2
0 0 3 1.5 0 0 0 0 0 0 0 0 1 1 0 0 1 3
ObjectType = Tube
NDims = 3
ID = 2
ParentID = 1
PointDim = id x y z r
NPoints = 3
Points =
0 3 0 1.0 1
1 2 0 1.0 1
2 1 0 1.0 1
ObjectType = Tube
ID = 5
ParentID = 1
ParentPoint = 3
ElementSpacing = 2 2 2
PointDim = x y r z
NPoints = 2
Points =
0 0.5 0.25 1.6
0 1.0 0.25 1.7
"""


def test_tre_fixture(tmp_path):
    tree = vv.read_tree(write_text(tmp_path / "t.tre", TRE))
    assert tree.n_nodes == 9
    assert tree.point_data["tube_id"].tolist() == [1, 1, 1, 1, 2, 2, 2, 5, 5]
    # tube 1 chain; tube 2 is listed far end first: its point (1, 0, 1) joins the
    # nearest point of tube 1, (0, 0, 1); tube 5 joins ParentPoint 3 of tube 1
    assert tree.parents.tolist() == [-1, 0, 1, 2, 5, 6, 1, 3, 7]
    np.testing.assert_allclose(tree.points[0], [100, 0, 0])   # group offset
    np.testing.assert_allclose(tree.points[4], [103, 0, 1])
    np.testing.assert_allclose(tree.points[7], [100, 1.0, 3.2])  # spacing 2
    np.testing.assert_allclose(tree.radii, [2, 2, 1.5, 1.5, 1, 1, 1, 0.5, 0.5])
    assert tree.root == 0


@pytest.mark.parametrize("edit, marker, pattern", [
    (("PointDim = id x y z r", "PointDim = id x y z q"), "PointDim = id x y z q",
     "no radius column"),
    (("1 2 0 1.0 1\n", "1 2 0 1.0\n"), "1 2 0 1.0\n", "4 values, PointDim names 5"),
    (("2 1 0 1.0 1\n", "2 1 zero 1.0 1\n"), "zero", "'zero' is not a number"),
    (("ParentPoint = 3", "ParentPoint = 9"), "ParentPoint = 9", "ParentPoint 9 out of range"),
    (("ID = 5\nParentID = 1", "ID = 5\nParentID = 8"), "ParentID = 8",
     "ParentID 8 is not an object"),
    (("ID = 5", "ID = 2"), "ID = 2", "duplicated object ID 2"),
    (("Offset = 100 0 0", "Offset = 100 0"), "Offset = 100 0", "Offset must have 3 numbers"),
    (("NPoints = 2\n", "NPoints = 3\n"), None, "ends after 2 of 3 points"),
])
def test_tre_errors(tmp_path, edit, marker, pattern):
    assert edit[0] in TRE
    text = TRE.replace(edit[0], edit[1], 1)
    lines = text.splitlines()
    line = len(lines) if marker is None else \
        max(i for i, ln in enumerate(lines, 1) if marker.strip() in ln)
    path = write_text(tmp_path / "bad.tre", text)
    with pytest.raises(vv.TreeError, match=pattern) as info:
        vv.read_tree(path)
    assert info.value.line == line
    assert info.value.path == str(path)


def test_tre_no_tubes_and_binary(tmp_path):
    with pytest.raises(vv.TreeError, match="no Tube"):
        vv.read_tree(write_text(tmp_path / "e.tre", "ObjectType = Scene\nNDims = 3\n"))
    with pytest.raises(vv.TreeError, match="binary"):
        vv.read_tree(write_text(tmp_path / "b.tre", "ObjectType = Tube\nBinaryData = True\n"
                                                    "NPoints = 1\nPoints =\n"))


# -- real data ---------------------------------------------------------------------------------------
def swc_columns(path):
    """Independent reading: the 7 SWC columns with numpy (all these files are 1..N)."""
    return np.loadtxt(path, comments="#", ndmin=2)[:, :7]


def children_histogram(parent_ids, ids):
    counts = {i: 0 for i in ids.tolist()}
    for p in parent_ids.tolist():
        if p >= 0:
            counts[p] += 1
    values, freq = np.unique(list(counts.values()), return_counts=True)
    return dict(zip(values.tolist(), freq.tolist()))


@pytest.mark.parametrize("name, nodes, bifurcations, leaves", [
    ("BH0002.CNG.swc", 4327, 164, 165),
    ("BH0013.CNG.swc", 2006, 68, None),
    ("BG0003_ColorCoded.CNG.swc", 3470, 110, None),
])
def test_brava_swc(shared_data, name, nodes, bifurcations, leaves):
    path = shared_data / "brava" / name
    if not path.exists():
        pytest.skip(f"{path} missing")
    cols = swc_columns(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tree = vv.read_tree(path)
    hist = children_histogram(cols[:, 6].astype(int), cols[:, 0].astype(int))
    assert tree.n_nodes == len(cols) == nodes
    assert hist.get(2, 0) == bifurcations == int((tree.n_children == 2).sum())
    assert hist.get(0, 0) == int((tree.n_children == 0).sum())
    if leaves is not None:
        assert hist[0] == leaves
    assert set(hist) <= {0, 1, 2}
    np.testing.assert_array_equal(tree.points, cols[:, 2:5])
    np.testing.assert_array_equal(tree.radii, cols[:, 5])
    np.testing.assert_allclose(tree.bounds, np.ravel(list(zip(cols[:, 2:5].min(0),
                                                               cols[:, 2:5].max(0)))))
    assert tree.radii.min() == cols[:, 5].min() and tree.radii.max() == cols[:, 5].max()
    np.testing.assert_array_equal(tree.point_data["type"], cols[:, 1].astype(int))
    if name == "BH0002.CNG.swc":
        assert (tree.radii.min(), round(tree.radii.max(), 2)) == (0.31, 2.81)
    if name.startswith("BG0003"):
        assert set(np.unique(tree.point_data["type"]).tolist()) <= {0, 2, 3, 4, 5, 6, 7}


def test_brava_zero_radius_warns(shared_data):
    path = shared_data / "brava" / "BG0002.CNG.swc"
    if not path.exists():
        pytest.skip(f"{path} missing")
    cols = swc_columns(path)
    zeros = int((cols[:, 5] == 0).sum())
    assert zeros >= 1
    with pytest.warns(UserWarning, match=f"{zeros} radii of 0"):
        tree = vv.read_tree(path)
    assert tree.n_nodes == len(cols) == 3514
    assert (tree.radii > 0).all()
    assert tree.radii.max() == cols[:, 5].max() == 2.17
    assert int((tree.n_children == 2).sum()) == 105


def test_warnings_name_the_callers_line(tmp_path):
    # a warning from deep inside the reader points at the user's line, not at the package
    swc = tmp_path / "zero.swc"
    swc.write_text("1 1 0 0 0 1.0 -1\n2 1 5 0 0 0 1\n3 1 0 5 0 1.0 1\n4 1 9 9 9 1.0 -1\n")
    with pytest.warns(UserWarning) as record:
        vv.read_tree(swc, forest="largest")
    assert {w.filename for w in record} == {__file__}, [w.filename for w in record]
    assert any("radii of 0" in str(w.message) for w in record)
    assert any("2 roots" in str(w.message) for w in record)


def test_navis_neuron_multifurcations_nm(shared_data, tmp_path):
    path = shared_data / "navis_neuron" / "722817260.swc"
    if not path.exists():
        pytest.skip(f"{path} missing")
    cols = swc_columns(path)
    tree = vv.read_tree(path)
    assert tree.n_nodes == len(cols) == 4332
    assert children_histogram(cols[:, 6].astype(int), cols[:, 0].astype(int)) == \
        dict(zip(*np.unique(tree.n_children, return_counts=True)))
    hist = dict(zip(*[a.tolist() for a in np.unique(tree.n_children, return_counts=True)]))
    assert {k: hist[k] for k in (1, 2, 3, 4)} == {1: 3043, 2: 612, 3: 20, 4: 1}
    assert not tree.is_binary
    np.testing.assert_array_equal(tree.points, cols[:, 2:5])
    assert tree.radii.min() == cols[:, 5].min() and tree.radii.max() == cols[:, 5].max()
    assert 11 <= tree.radii.min() and tree.radii.max() <= 142.5
    assert tree.points.max() > 10_000  # nm
    for name in ("n.swc", "n.json", "n.vtp"):
        vv.write_tree(tree, tmp_path / name)
        assert_same_tree(vv.read_tree(tmp_path / name), tree)


def vmtk_lines(poly):
    flat, out, i = np.asarray(poly.lines), [], 0
    while i < len(flat):
        out.append(flat[i + 1:i + 1 + flat[i]])
        i += flat[i] + 1
    return out


def test_vmtk_centerlines_merge_to_one_trunk(shared_data):
    path = shared_data / "vmtk_test_data" / "aorta-centerline.vtp"
    if not path.exists():
        pytest.skip(f"{path} missing")
    poly = pv.read(path)
    pts = np.asarray(poly.points, dtype=np.float64)
    r = np.asarray(poly.point_data["MaximumInscribedSphereRadius"], dtype=np.float64)
    a, b = vmtk_lines(poly)
    assert poly.n_points == 409 and len(a) + len(b) == 409
    # independently: the identical prefix, the repeated points inside a line, and
    # the further points of line b within 0.05 r of line a as a curve (distance to its
    # segments, r the smaller of the point's and the segment's interpolated radius)
    # before the first that is not
    shared = 0
    while (pts[a[shared]] == pts[b[shared]]).all():
        shared += 1
    repeats = sum(int((pts[line[1:]] == pts[line[:-1]]).all(axis=1).sum()) for line in (a, b))
    seg_a, seg_b = pts[a[:-1]], pts[a[1:]]
    step = seg_b - seg_a
    length2 = np.maximum((step * step).sum(axis=1), 1e-300)
    near = 0
    for j in b[shared:]:
        t = np.clip(((pts[j] - seg_a) * step).sum(axis=1) / length2, 0, 1)
        d = np.linalg.norm(seg_a + t[:, None] * step - pts[j], axis=1)
        r_seg = (1 - t) * r[a[:-1]] + t * r[a[1:]]
        if not (d <= 0.05 * np.minimum(r_seg, r[j])).any():
            break
        near += 1
    assert (shared, repeats, near) == (62, 1, 5)
    assert len(np.unique(pts, axis=0)) == 409 - shared - repeats == 346

    tree = vv.read_tree(path)
    assert tree.n_nodes == 409 - shared - repeats - near == 341
    assert int((tree.n_children == 2).sum()) == 1
    assert int((tree.n_children == 0).sum()) == 2
    assert int((tree.n_children > 2).sum()) == 0
    np.testing.assert_array_equal(tree.points[tree.root], pts[a[0]])
    np.testing.assert_allclose(tree.bounds, poly.bounds)
    assert set(tree.radii.tolist()) <= set(r.tolist())
    assert tree.radii.min() == r.min() and tree.radii.max() == r.max()
    assert 2.7 < tree.radii.min() < 2.8 and 7.5 < tree.radii.max() < 7.6
    assert {"EdgeArray", "EdgePCoordArray"} <= set(tree.point_data)
    # exact copies only
    exact = vv.read_tree(path, tolerance=0)
    assert exact.n_nodes == 346 and int((exact.n_children == 2).sum()) == 1


def test_vmtk_branch_split_centerlines(shared_data):
    path = shared_data / "vmtk_test_data" / "aorta-centerline-branches.vtp"
    if not path.exists():
        pytest.skip(f"{path} missing")
    tree = vv.read_tree(path)
    assert int((tree.n_children == 2).sum()) == 1
    assert int((tree.n_children == 0).sum()) == 2
    assert tree.n_nodes < pv.read(path).n_points


def test_cut_off_vtp_is_named(tmp_path):
    from vesselvtk.samples import sample_path

    data = open(sample_path("access_path.vtp"), "rb").read()
    cut = tmp_path / "cut.vtp"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(vv.TreeError, match=r"cut\.vtp.*cut short"):
        vv.read_tree(cut)
