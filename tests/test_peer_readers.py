"""Readers against files the peer libraries write themselves (issue 16): TubeTK / ITK
``.tre`` (itk-tubetk 1.4.1, ITK 5.4.7), VMTK centerlines (vmtk 1.5.2), MorphIO SWC.

The fixture files in ``tests/fixtures/peers/`` were made by those tools (the scripts
beside them); the tests that run the peers themselves skip where they are not
installed (``pip install -e ".[peers]"``; vmtk runs in its own environment, named by
``$VESSELVTK_VMTK_PYTHON``).
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import pyvista as pv

import vesselvtk as vv
from vesselvtk.io import tre
from vesselvtk.io.centerlines import tree_from_polydata

PEERS = Path(__file__).resolve().parent / "fixtures" / "peers"
TRE_EXPECTED = json.loads((PEERS / "tre_expected.json").read_text())
VMTK_EXPECTED = json.loads((PEERS / "vmtk_expected.json").read_text())


def write_text(path, text):
    path.write_text(text)
    return path


def total_length(tree):
    edge = tree.parents >= 0
    return float(np.linalg.norm(tree.points[edge] - tree.points[tree.parents[edge]],
                                axis=1).sum())


def load_script(name):
    spec = importlib.util.spec_from_file_location(name, PEERS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def read_quiet(path, **options):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return vv.read_tree(path, **options)


# -- TubeTK .tre: the issue's minimal cases -------------------------------------------------------
ISSUE_TRE = (PEERS / "issue_minimal.tre").read_text()


def test_tre_group_without_id_applies_its_offset(tmp_path):
    """The issue's file: a Group (no ID) with Offset 100 0 0, a tube without ParentID."""
    tree = vv.read_tree(write_text(tmp_path / "g.tre", ISSUE_TRE))
    np.testing.assert_array_equal(tree.points, [[100, 0, 0], [101, 0, 0]])
    np.testing.assert_array_equal(tree.radii, [1, 1])
    # as ITK's reader gave it (recorded by make_tre_fixtures.py)
    np.testing.assert_allclose(tree.points, TRE_EXPECTED["files"]["issue_minimal.tre"]["0"]["itk"])


GROUP_TRANSFORM = """ObjectType = Scene
NDims = 3
ObjectType = Group
NDims = 3
TransformMatrix = 0 -1 0 1 0 0 0 0 2
Offset = 1 2 3
CenterOfRotation = 10 20 30
ElementSpacing = 5 5 5
EndGroup =
ObjectType = Tube
NDims = 3
ID = 0
ElementSpacing = 2 3 4
PointDim = x y z r
NPoints = 2
Points =
0 0 0 1
1 1 1 0.5
"""


def test_tre_group_rotation_center_and_spacing(tmp_path):
    """Row-major TransformMatrix, Offset as the affine offset (CenterOfRotation does not
    move points), the group's spacing scales nothing, the tube's per axis and its radii
    by the first spacing; radii by |det M| ** (1/3)."""
    tree = vv.read_tree(write_text(tmp_path / "r.tre", GROUP_TRANSFORM))
    m = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 2]], float)
    expected = np.array([[0, 0, 0], [2, 3, 4]], float) @ m.T + [1, 2, 3]
    np.testing.assert_allclose(tree.points, expected)
    np.testing.assert_allclose(tree.radii, np.array([1, 0.5]) * 2 * 2 ** (1 / 3))


def test_tre_hierarchy_mode_composes_tube_transforms(tmp_path):
    text = ISSUE_TRE.replace("ID = 0\n",
                             "ID = 0\nOffset = 0 0 5\nTransformMatrix = 0 -1 0 1 0 0 0 0 1\n")
    path = write_text(tmp_path / "h.tre", text)
    # ITK's reader drops the tube's own transform (see the tre module notes)
    np.testing.assert_array_equal(vv.read_tree(path).points, [[100, 0, 0], [101, 0, 0]])
    composed = vv.read_tree(path, transforms="hierarchy")
    np.testing.assert_allclose(composed.points, [[100, 0, 5], [100, 1, 5]])
    with pytest.raises(vv.TreeError, match="transforms must be one of"):
        vv.read_tree(path, transforms="vtk")


def test_tre_hierarchy_cycle_is_an_error(tmp_path):
    text = """ObjectType = Group
ID = 1
ParentID = 2
ObjectType = Group
ID = 2
ParentID = 1
ObjectType = Tube
ID = 3
ParentID = 2
PointDim = x y z r
NPoints = 1
Points =
0 0 0 1
"""
    path = write_text(tmp_path / "c.tre", text)
    assert vv.read_tree(path).n_nodes == 1
    with pytest.raises(vv.TreeError, match="ParentID cycle"):
        vv.read_tree(path, transforms="hierarchy")


CHILD_TRE = """ObjectType = Scene
NDims = 3
ObjectType = Tube
ID = 1
PointDim = x y z r
NPoints = 5
Points =
0 0 0 1
1 0 0 1
2 0 0 1
3 0 0 1
4 0 0 1
ObjectType = Tube
ID = 2
ParentID = 1
ParentPoint = 2
PointDim = x y z r
NPoints = 2
Points =
2 1.5 0 0.5
2.3 0.8 0 0.5
"""


def test_tre_child_first_point_joins_parent_point(tmp_path):
    """The issue's leaf tube: two points, no copy of the junction, its far end nearer
    the junction than its first point; ParentPoint names the junction."""
    pts = np.array([[2, 1.5, 0], [2.3, 0.8, 0]])
    assert np.linalg.norm(pts[1] - [2, 0, 0]) < np.linalg.norm(pts[0] - [2, 0, 0])
    tree = vv.read_tree(write_text(tmp_path / "c.tre", CHILD_TRE))
    assert tree.parents.tolist() == [-1, 0, 1, 2, 3, 2, 5]
    assert int((tree.n_children == 2).sum()) == 1 and tree.n_children[2] == 2
    # without a parent point: the nearer end joins the nearest parent point
    loose = vv.read_tree(write_text(tmp_path / "n.tre", CHILD_TRE.replace("ParentPoint = 2\n", "")))
    assert loose.parents.tolist() == [-1, 0, 1, 2, 3, 6, 2]
    minus = vv.read_tree(write_text(tmp_path / "m.tre",
                                    CHILD_TRE.replace("ParentPoint = 2", "ParentPoint = -1")))
    assert minus.parents.tolist() == loose.parents.tolist()
    with pytest.raises(vv.TreeError, match="ParentPoint -2 out of range") as info:
        vv.read_tree(write_text(tmp_path / "b.tre",
                                CHILD_TRE.replace("ParentPoint = 2", "ParentPoint = -2")))
    assert info.value.line == CHILD_TRE.splitlines().index("ParentPoint = 2") + 1


# -- TubeTK .tre: files written by ITK's SpatialObjectWriter -------------------------------------
TRE_FILES = [name for name in TRE_EXPECTED["files"] if name != "issue_minimal.tre"]


def check_tre_against(tree, tubes, key):
    for tid, entry in tubes.items():
        sel = tree.point_data["tube_id"] == int(tid)
        if not sel.any():
            continue
        np.testing.assert_allclose(tree.points[sel], entry[key], atol=1e-4, rtol=0,
                                   err_msg=f"tube {tid}")


def tube_nodes(tree, tid):
    return np.flatnonzero(tree.point_data["tube_id"] == int(tid))


@pytest.mark.parametrize("name", TRE_FILES)
def test_tre_written_by_itk_loads_as_itk_reads_it(name):
    tubes = TRE_EXPECTED["files"][name]
    tree = read_quiet(PEERS / name, forest="largest")
    check_tre_against(tree, tubes, "itk")
    hier = read_quiet(PEERS / name, forest="largest", transforms="hierarchy")
    check_tre_against(hier, tubes, "written")
    # the tree the file holds: every child tube hangs from its ParentID
    for tid, entry in tubes.items():
        own = tube_nodes(tree, tid)
        if not own.size:
            continue
        outside = [n for n in own if tree.parents[n] >= 0 and tree.parents[n] not in own]
        if entry["parent"] < 0 or str(entry["parent"]) not in tubes:
            assert outside == []
            continue
        parent_nodes = tube_nodes(tree, entry["parent"])
        assert len(outside) == 1 and tree.parents[outside[0]] in parent_nodes
        if entry["parent_point"] >= 0:   # the child's first point joins ParentPoint
            assert outside[0] == own[0]
            assert tree.parents[own[0]] == parent_nodes[entry["parent_point"]]


def test_tre_itk_fixture_trees():
    rot = read_quiet(PEERS / "group_rotation_tree.tre")
    assert (int((rot.n_children == 2).sum()), int((rot.n_children == 0).sum())) == (2, 3)
    # the group scales by 1.5: radii too
    np.testing.assert_allclose(rot.radii[:2], [3.0, 2.925], rtol=1e-6)
    rev = read_quiet(PEERS / "reversed_children.tre")
    trunk, t2, t3 = (tube_nodes(rev, i) for i in (1, 2, 3))
    assert rev.parents[t2[0]] == trunk[6] and rev.parents[t2[1]] == t2[0]
    # tube 3 is listed far end first, without ParentPoint: its last point joins
    assert rev.parents[t3[-1]] == trunk[3] and rev.parents[t3[0]] == t3[1]
    assert (int((rev.n_children == 2).sum()), int((rev.n_children == 0).sum())) == (2, 3)
    with pytest.raises(vv.TreeError, match="2 roots"):
        vv.read_tree(PEERS / "forest.tre")
    with pytest.warns(UserWarning, match="largest"):
        forest = vv.read_tree(PEERS / "forest.tre", forest="largest")
    assert set(forest.point_data["tube_id"].tolist()) == {4, 5}
    # ITK's reader drops the tubes' own transforms: the file has them
    written = TRE_EXPECTED["files"]["tube_transforms.tre"]["1"]
    assert np.abs(np.array(written["itk"]) - written["written"]).max() > 1
    np.testing.assert_allclose(read_quiet(PEERS / "tube_transforms.tre").radii,
                               np.repeat([1.5, 0.8], [8, 5]), rtol=1e-6)


def test_tre_live_itk_round_trip(tmp_path):
    """Write the fixtures again with ITK and compare with ITK's own reader."""
    pytest.importorskip("itk")
    script = load_script("make_tre_fixtures")
    script.main(tmp_path)
    fresh = json.loads((tmp_path / "tre_expected.json").read_text())["files"]
    for name, tubes in fresh.items():
        check_tre_against(read_quiet(tmp_path / name, forest="largest"), tubes, "itk")


# -- VMTK centerlines: the issue's minimal cases --------------------------------------------------
def lines_poly(lines, radius=1.0):
    pts = np.concatenate([np.asarray(line, float) for line in lines])
    cells, start = [], 0
    for line in lines:
        cells += [len(line), *range(start, start + len(line))]
        start += len(line)
    poly = pv.PolyData(pts, lines=cells)
    poly.point_data["MaximumInscribedSphereRadius"] = np.full(len(pts), radius)
    return poly


LINE_A = [[x, 0, 0] for x in range(11)] + [[10, y, 0] for y in range(1, 6)]
#: B's samples are out of step with A's from x = 3 on (4.4 .. 9.4), on the same curve;
#: B turns down at x = 10, its next sample 1 mm further along its curve
LINE_B = [[x, 0, 0] for x in range(4)] + [[4.4 + k, 0, 0] for k in range(6)] + \
    [[10, -0.4 - k, 0] for k in range(5)]


def test_resampled_lines_out_of_step_share_one_trunk():
    tree = tree_from_polydata(lines_poly([LINE_A, LINE_B]))
    branch = tree.points[tree.n_children == 2]
    np.testing.assert_array_equal(branch, [[10, 0, 0]])
    assert int((tree.n_children == 0).sum()) == 2
    # A: 10 + 5; B's own part: 0.4 to (10, -0.4), then 4 more
    assert total_length(tree) == pytest.approx(19.4)
    assert tree.n_nodes == 16 + 5
    # sample-to-sample merging at 0.05 r would branch at x = 3 and store 6.4 mm twice
    assert tree_from_polydata(lines_poly([LINE_A, LINE_B]), tolerance=0).n_nodes == 21


def test_branch_extractor_tracts_beside_each_other_are_no_cycle():
    a0 = [[x, 0, 0] for x in range(11)]
    b0 = [[x, 0, 0] for x in range(4)] + [[4.4 + k, 0, 0] for k in range(6)] + [[10, 0, 0]]
    a1 = [[10, y, 0] for y in range(6)]
    b1 = [[10, -y, 0] for y in range(6)]
    for order in ((a0, a1, b0, b1), (a0, b0, a1, b1), (b0, a0, b1, a1)):
        tree = tree_from_polydata(lines_poly(list(order)))
        np.testing.assert_array_equal(tree.points[tree.n_children == 2], [[10, 0, 0]])
        assert total_length(tree) == pytest.approx(20.0)
        np.testing.assert_array_equal(tree.points[tree.root], [0, 0, 0])


def test_line_off_the_curve_is_not_merged():
    """A line running beside the trunk at 0.1 r (beyond tolerance 0.05) is a second
    path that joins at the shared first point only."""
    a = [[x, 0, 0] for x in range(6)]
    b = [[0, 0, 0]] + [[x + 0.5, 0.1, 0] for x in range(5)]
    tree = tree_from_polydata(lines_poly([a, b]))
    assert tree.n_nodes == 11 and tree.n_children[tree.root] == 2
    assert tree_from_polydata(lines_poly([a, b]), tolerance=0.15).n_nodes == 6


# -- VMTK centerlines written by vmtk 1.5.2 -------------------------------------------------------
VMTK_CASES = [(name, kind) for name in VMTK_EXPECTED for kind in ("raw", "resampled", "branches")]


@pytest.mark.parametrize("name, kind", VMTK_CASES)
def test_vmtk_output_loads_as_the_tree_it_holds(name, kind):
    expected = VMTK_EXPECTED[name]
    tree = vv.read_tree(PEERS / f"{name}_{kind}.vtp")
    bifurcations = np.array(expected["bifurcations"], float)
    assert int((tree.n_children == 2).sum()) == len(bifurcations)
    assert int((tree.n_children > 2).sum()) == 0
    assert int((tree.n_children == 0).sum()) == len(expected["leaves"])
    # each branch point within the vessel's radius of the skeleton's bifurcation
    branch = tree.points[tree.n_children == 2]
    for point, radius in zip(bifurcations, expected["radius_at_bifurcations"]):
        assert np.linalg.norm(branch - point, axis=1).min() <= radius
    np.testing.assert_allclose(tree.points[tree.root], expected["root"], atol=2.5)
    # no length stored twice: the skeleton's length, to within the caps and the
    # bifurcation rounding (a trunk stored twice adds 17-40 % here)
    length = total_length(tree)
    assert 0.95 * expected["skeleton_length"] < length < 1.05 * expected["skeleton_length"]
    if kind != "raw":
        raw = total_length(vv.read_tree(PEERS / f"{name}_raw.vtp"))
        assert length == pytest.approx(raw, rel=0.02)


@pytest.mark.parametrize("name", ["vmtk_y", "vmtk_side_branch"])
def test_vmtk_resampled_drift_is_as_the_issue_describes(name):
    """The fixtures show what the issue reports: after -resampling 1 the second line
    follows the first one's curve to within 0.001 r along the trunk while its samples
    are out of step by up to 0.15 r or more (sample to sample at 0.05 r splits at once)."""
    poly = pv.read(PEERS / f"{name}_resampled.vtp")
    pts = np.asarray(poly.points, float)
    r = np.asarray(poly.point_data["MaximumInscribedSphereRadius"], float)
    flat, cells, i = np.asarray(poly.lines), [], 0
    while i < len(flat):
        cells.append(flat[i + 1:i + 1 + flat[i]])
        i += flat[i] + 1
    a, b = cells
    seg_a, seg_b = pts[a[:-1]], pts[a[1:]]
    step = seg_b - seg_a
    curve, sample = [], []
    for j in b:     # b's trunk: as long as it lies on a's curve
        t = np.clip(((pts[j] - seg_a) * step).sum(1) / (step * step).sum(1), 0, 1)
        c = np.linalg.norm(seg_a + t[:, None] * step - pts[j], axis=1).min() / r[j]
        if c > 0.05:
            break
        curve.append(c)
        sample.append(np.linalg.norm(pts[a] - pts[j], axis=1).min() / r[j])
    assert len(curve) > 10
    assert max(curve) < 0.001 and max(sample) > 0.15 and sample[1] > 0.05


def test_vmtk_live(tmp_path):
    """Run vmtk itself (its own Python: $VESSELVTK_VMTK_PYTHON) and load what it writes."""
    python = os.environ.get("VESSELVTK_VMTK_PYTHON")
    if not python:
        pytest.skip("set VESSELVTK_VMTK_PYTHON to a Python with vmtk 1.5.2 to run vmtk")
    done = subprocess.run([python, str(PEERS / "make_vmtk_fixtures.py"), str(tmp_path)],
                          capture_output=True, text=True, timeout=1200)
    assert done.returncode == 0, done.stderr[-2000:]
    expected = json.loads((tmp_path / "vmtk_expected.json").read_text())
    for name, entry in expected.items():
        for kind in ("raw", "resampled", "branches"):
            tree = vv.read_tree(tmp_path / f"{name}_{kind}.vtp")
            assert int((tree.n_children == 2).sum()) == len(entry["bifurcations"])
            assert int((tree.n_children == 0).sum()) == len(entry["leaves"])
            assert total_length(tree) < 1.05 * entry["skeleton_length"]


# -- MorphIO SWC ----------------------------------------------------------------------------------
def test_morphio_written_swc_loads_exactly():
    path = PEERS / "morphio_neuron.swc"
    tree = vv.read_tree(path)
    cols = np.loadtxt(path, comments="#", ndmin=2)
    np.testing.assert_array_equal(tree.points, cols[:, 2:5])
    np.testing.assert_array_equal(tree.radii, cols[:, 5])
    ids = {int(i): k for k, i in enumerate(cols[:, 0])}
    assert tree.parents.tolist() == [ids.get(int(p), -1) for p in cols[:, 6]]
    # the soma point has 3 children (its contour and two neurites), the contour ends in
    # a leaf; the dendrite bifurcates
    assert sorted(tree.n_children.tolist()) == [0, 0, 0, 0] + [1] * 8 + [2, 3]
    morphio = pytest.importorskip("morphio")
    m = morphio.Morphology(str(path))
    neurite = np.concatenate([s.points for s in m.iter()])
    # MorphIO repeats a section's start point; every point it holds is a node
    assert {tuple(p) for p in neurite.astype(np.float32)} <= \
        {tuple(p) for p in tree.points.astype(np.float32)}
    diam = np.concatenate([s.diameters for s in m.iter()])
    rows = [np.flatnonzero((tree.points.astype(np.float32) == p).all(axis=1)) for p in neurite]
    for p_rows, d in zip(rows, diam):
        assert np.isclose(tree.radii[p_rows], d / 2, rtol=1e-6).any()


def test_morphio_live(tmp_path):
    morphio = pytest.importorskip("morphio")
    script = load_script("make_morphio_fixtures")
    script.main(tmp_path)
    path = tmp_path / "morphio_neuron.swc"
    tree = vv.read_tree(path)
    m = morphio.Morphology(str(path))
    sections = list(m.iter())
    neurite = tree.point_data["type"] != 1
    assert int((tree.n_children[neurite] == 2).sum()) == \
        sum(len(s.children) == 2 for s in sections)
    assert int((tree.n_children[neurite] == 0).sum()) == sum(not s.children for s in sections)
    assert (PEERS / "morphio_neuron.swc").read_text().splitlines()[1:] == \
        path.read_text().splitlines()[1:]


@pytest.mark.parametrize("name", ["BH0002.CNG.swc", "BH0013.CNG.swc"])
def test_real_swc_agrees_with_morphio(shared_data, name):
    morphio = pytest.importorskip("morphio")
    path = shared_data / "brava" / name
    if not path.exists():
        pytest.skip(f"{path} missing")
    morphio.set_maximum_warnings(0)
    m = morphio.Morphology(str(path))
    sections = list(m.iter())
    tree = vv.read_tree(path)
    assert int((tree.n_children >= 2).sum()) == sum(len(s.children) >= 2 for s in sections)
    assert int((tree.n_children == 0).sum()) == sum(not s.children for s in sections)
    # MorphIO's sections leave out the edges to the soma point
    soma = tree.point_data["type"] == 1
    edge = (tree.parents >= 0) & ~soma
    edge &= ~soma[np.where(edge, tree.parents, 0)]
    ours = np.linalg.norm(tree.points[edge] - tree.points[tree.parents[edge]], axis=1).sum()
    theirs = sum(np.linalg.norm(np.diff(s.points, axis=0), axis=1).sum() for s in sections)
    assert ours == pytest.approx(theirs, rel=1e-6)
    assert len(sections) == 2 * int((tree.n_children >= 2).sum()) + 1
