"""Distances from the vessel walls to tumours and access paths (vesselvtk.analysis), against
closed forms (a sphere: the sphere-cone distance of its centre minus its radius) and brute
force; the sample liver scene."""

from __future__ import annotations

import numpy as np
import pytest
import pyvista as pv

import vesselvtk as vv
from vesselvtk.analysis import at_risk, path_distance, surface_distance
from vesselvtk.geometry import sphere_cone_distance


@pytest.fixture(scope="module")
def tree():
    return vv.samples.liver_tree(n_edges=100)


@pytest.fixture(scope="module")
def scene():
    return vv.samples.liver_scene()


def _scene_files(scene, tmp_path, tree, name="tree.vtp"):
    """``tree``, the scene's largest tumour and its access path written as files."""
    src, tum, path = tmp_path / name, tmp_path / "tumour.vtp", tmp_path / "path.vtp"
    vv.write_tree(tree, src)
    scene["tumours"][0].save(tum)
    scene["access_path"].save(path)
    return src, tum, path


def _edge_ends(tree):
    p = np.asarray(tree.points, float)
    par = np.asarray(tree.parents)
    src = np.where(par >= 0, par, np.arange(len(par)))
    return p[src], p, np.asarray(tree.radii, float)[src], np.asarray(tree.radii, float)


def test_surface_distance_to_a_sphere_is_exact(tree):
    a, b, ra, rb = _edge_ends(tree)
    c = np.asarray(tree.points, float).mean(0)
    R = 12.0
    ball = pv.Sphere(radius=R, center=c, theta_resolution=180, phi_resolution=180)
    d = surface_distance(tree, ball, step=0.1)
    exact = np.array([sphere_cone_distance([c], a[e], b[e], ra[e], rb[e])[0]
                      for e in range(len(a))]) - R
    out = exact > 0  # vessels outside the ball: the wall-to-wall distance
    assert out.sum() > 50
    tess = R * (1 - np.cos(np.pi / 180))  # facets lie inside the sphere by at most this
    assert np.all(d[out] >= exact[out] - 1e-9)
    assert np.all(d[out] <= exact[out] + 0.1 + tess + 1e-6)
    inside = exact < -0.5
    assert np.all(d[inside] < 0)  # a vessel reaching into the tumour: negative


def test_path_distance_matches_brute_force(tree):
    rng = np.random.default_rng(2)
    pts = np.asarray(tree.points, float)
    path = np.array([pts[5] + [0, 0, 80], pts[5] + rng.normal(size=3) * 5, pts[40]])
    d = path_distance(tree, path, radius=1.0, step=0.05)
    a, b, ra, rb = _edge_ends(tree)
    s = np.linspace(0, 1, 400)
    q = np.concatenate([path[k] + s[:, None] * (path[k + 1] - path[k]) for k in range(2)])
    brute = np.array([sphere_cone_distance(q, a[e], b[e], ra[e], rb[e]).min()
                      for e in range(len(a))]) - 1.0
    far = brute > 0.5
    assert np.all(np.abs(d[far] - brute[far]) < 0.15)
    assert d[40] < 0 and brute[40] < 0  # the path ends inside the vessel of node 40


def test_at_risk_on_the_liver_scene(scene, tmp_path):
    tree = scene["tree"]
    files = []
    for k, m in enumerate(scene["tumours"]):
        f = tmp_path / f"tumour{k}.vtp"
        m.save(f)
        files.append(f)
    t = at_risk(tree, surfaces=files, path=scene["access_path"], path_radius=1.0)
    assert set(t.keys()) >= {"edge", "surface_0", "surface", "path", "at_risk"}
    assert len(t["edge"]) == len(tree.parents)
    # the scene's tumours keep 4 mm from every centreline and have vessels 5-15 mm away
    assert 4.0 - 5.0 - 1e-6 < t["surface"].min() < 15.0   # wall distance: minus radii <= 5
    assert 0 < t["at_risk"].sum() < len(tree.parents)
    np.testing.assert_allclose(t["surface"], np.minimum.reduce(
        [t[f"surface_{k}"] for k in range(len(files))]))


def test_bad_inputs_are_named(tree, tmp_path):
    with pytest.raises(ValueError, match="empty"):
        surface_distance(tree, pv.PolyData())
    bad = tmp_path / "nothing.vtp"
    bad.write_text("not a vtp file")
    with pytest.raises(ValueError, match="nothing.vtp"):
        surface_distance(tree, bad)
    with pytest.raises(ValueError, match=r"\(M, 3\)"):
        path_distance(tree, [[0, 0], [1, 1]])
    with pytest.raises(ValueError, match="non-finite"):
        path_distance(tree, [[0, 0, 0], [np.nan, 0, 0]])
    with pytest.raises(ValueError, match="step"):
        surface_distance(tree, pv.Sphere(), step=0)


def test_render_cli_surface_and_path(scene, tmp_path, capsys):
    from vesselvtk.cli import main

    tree = vv.samples.liver_tree(n_edges=80)
    src, tum, path = _scene_files(scene, tmp_path, tree)
    out = tmp_path / "x.png"
    rc = main(["render", str(src), "-o", str(out), "--size", "48", "--resolution", "40",
               "--pattern", "stipple", "--pattern-where", "surface<40", "--surface", str(tum)])
    assert rc in (0, None) and out.read_bytes()[:4] == b"\x89PNG"
    n = int(capsys.readouterr().out.split(": ")[-1].split()[0])
    expect = int((surface_distance(tree, tum) < 40).sum())
    assert n == expect and 0 < n < len(tree.parents)
    rc = main(["render", str(src), "-o", str(tmp_path / "y.png"), "--size", "32",
               "--resolution", "32", "--pattern", "grid", "--pattern-where", "path<30",
               "--path", str(path), "--path-radius", "1"])
    assert rc in (0, None)
    # a condition without its input, and an unreadable mesh: clear errors, no picture
    assert main(["render", str(src), "-o", str(tmp_path / "z.png"), "--pattern", "grid",
                 "--pattern-where", "surface<5"]) != 0
    assert "needs --surface" in capsys.readouterr().err
    bad = tmp_path / "bad.vtp"
    bad.write_text("no")
    assert main(["render", str(src), "-o", str(tmp_path / "z.png"), "--pattern", "grid",
                 "--pattern-where", "surface<5", "--surface", str(bad)]) != 0
    assert "bad.vtp" in capsys.readouterr().err
    assert not (tmp_path / "z.png").exists()


def test_risk_command(scene, tmp_path, capsys):
    from vesselvtk.cli import main

    tree = scene["tree"]
    src, tum, path = _scene_files(scene, tmp_path, tree, "tree.swc")
    csv = tmp_path / "risk.csv"
    assert main(["risk", str(src), "--surface", str(tum), "--path", str(path),
                 "--path-radius", "1", "-o", str(csv)]) == 0
    out = capsys.readouterr().out
    expect = at_risk(tree, surfaces=[tum], path=scene["access_path"], path_radius=1.0)
    edge = np.asarray(expect["parent"]) >= 0
    n = int((np.asarray(expect["at_risk"]) & edge).sum())
    assert out.startswith(f"{n} of {tree.n_edges} edges at risk")
    rows = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert rows.shape == (len(tree.parents), len(expect.keys()))
    np.testing.assert_allclose(rows[:, list(expect.keys()).index("surface")],
                               np.asarray(expect["surface"]), rtol=1e-5)
    vtp = tmp_path / "risk.vtp"
    assert main(["risk", str(src), "--surface", str(tum), "-o", str(vtp)]) == 0
    assert "at_risk" in pv.read(vtp).cell_data
    # bad input: no surface nor path, a missing file, the input as output
    assert main(["risk", str(src)]) == 2
    assert main(["risk", str(src), "--surface", str(tmp_path / "none.vtp")]) == 2
    assert main(["risk", str(src), "--surface", str(tum), "-o", str(src)]) == 2
    assert "refusing to overwrite" in capsys.readouterr().err


def test_sign_does_not_depend_on_the_winding():
    # a closed surface wound inward (as the sample liver was) gives the same signed distances
    tree = vv.VesselTree([[0, 0, 0], [10, 0, 0], [-10, 0, 0]], [1.0, 1.0, 1.0], [-1, 0, 0])
    ball = pv.Sphere(radius=3.0, center=(5, 0, 0), theta_resolution=60, phi_resolution=60)
    inward = pv.PolyData(ball.points, faces=np.column_stack(
        [np.full(ball.n_cells, 3), ball.regular_faces[:, ::-1]]).ravel())
    d = surface_distance(tree, ball, step=0.1)
    np.testing.assert_allclose(surface_distance(tree, inward, step=0.1), d)
    assert d[1] < 0 < d[2]   # the edge through the ball is inside, the far one outside


def test_default_step_scales_with_the_units():
    # a tree in nm (x 1e6 of mm) gets the same distances x 1e6, not 1e6 x more samples
    from vesselvtk.analysis import _axis_samples, default_step

    tree = vv.samples.liver_tree(n_edges=80, seed=1)
    ball = pv.Sphere(radius=8.0, center=tree.points[40] + 12.0)
    d = surface_distance(tree, ball)
    big = vv.VesselTree(tree.points * 1e6, tree.radii * 1e6, tree.parents)
    ball_big = ball.scale(1e6, inplace=False)
    assert default_step(big) == pytest.approx(1e6 * default_step(tree))
    assert len(_axis_samples(big, None)[0]) == len(_axis_samples(tree, None)[0])
    np.testing.assert_allclose(surface_distance(big, ball_big) / 1e6, d, rtol=1e-6, atol=1e-6)
