"""LinkedViews: picking in both views, the shared selection, keys, depth compositing of
meshes with the traced frame, the real window under Xvfb, image regression of the demo and
of ``vesselvtk view``."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import vesselvtk as vv
from vesselvtk.views import PATTERNS, LinkedViews, branch_labels

REPO = Path(__file__).resolve().parents[1]
SIZE = (512, 256)


def _neighbours(tree, e):
    """Edges meeting edge e at a joint (its parent edge, children, siblings) and e."""
    p = tree.parents
    out = {int(e)}
    if p[e] >= 0:
        out.add(int(p[e]))  # the parent edge ends at e's start node
        out.update(int(c) for c in np.flatnonzero(p == p[e]))  # siblings
    out.update(int(c) for c in np.flatnonzero(p == e))  # children
    return out


@pytest.fixture(scope="module", params=[(0, 10.0, 20.0), (3, 130.0, -35.0)],
            ids=["seed0", "seed3-random-view"])
def views(request):
    seed, az, el = request.param
    tree = vv.samples.liver_tree(n_edges=150, seed=seed)
    from vesselvtk.camera import default_camera

    cam = default_camera(tree.surface_bounds, (SIZE[0] // 2, SIZE[1]), azimuth=az,
                         elevation=el)
    lv = LinkedViews(tree, size=SIZE, off_screen=True, resolution=64, camera=cam)
    lv.render()
    yield lv
    lv.close()


def test_plotter_shape_and_graph(views):
    lv = views
    assert lv.plotter.shape == (1, 2)
    assert lv.plotter.renderers[0] is lv._ren3d and lv.plotter.renderers[1] is lv._ren2d
    ref = lv.layout.to_polydata("radial", root_length=0.05)   # the trunk drawn
    assert lv.graph.n_cells == lv.tree.n_edges
    np.testing.assert_array_equal(lv.graph.cell_data["segment"], ref.cell_data["segment"])
    np.testing.assert_allclose(lv.graph.points, ref.points)
    assert lv.frames >= 1


def test_pick_3d_at_visible_midpoints_selects_the_branch_in_both_views(views):
    lv = views
    tree, cam = lv.tree, lv.camera
    p = tree.points
    edges = tree.edge_ids
    mid = 0.5 * (p[edges] + p[tree.parents[edges]])
    x, y, _ = cam.project(mid)
    i, j = np.rint(x).astype(int), np.rint(y).astype(int)
    w, h = cam.size
    inside = (i >= 0) & (i < w) & (j >= 0) & (j < h)
    ox, oy = lv._view_origin(lv._ren3d)
    tested = hits = 0
    for e, ii, jj in zip(edges[inside], i[inside], j[inside]):
        d = lv._depth[jj, ii]
        if lv._seg[jj, ii] < 0:
            continue
        # visible: the traced surface at that pixel lies within the vessel around the midpoint
        hit = cam.unproject(np.array([ii]), np.array([jj]), np.array([d]))[0]
        r = max(tree.radii[e], tree.radii[tree.parents[e]])
        if np.linalg.norm(hit - mid[edges == e][0]) > 1.2 * r + 2 * cam.focal_footprint():
            continue
        tested += 1
        got = lv.pick(ox + ii, oy + jj)
        hits += got in _neighbours(tree, e)
    assert tested >= 15, tested
    assert hits >= 0.95 * tested, (hits, tested)
    # the picked edge selects its branch in the 2D graph
    e = lv.pick(ox + i[inside][0], oy + j[inside][0]) or int(edges[inside][0])
    lv.select(e)
    chain = np.sort(tree.reduced.chains[tree.reduced.edge_of[e]])
    np.testing.assert_array_equal(lv.selected, chain)
    sel = lv.graph.cell_data["selected"]
    assert sel.dtype == np.uint8
    np.testing.assert_array_equal(np.flatnonzero(sel), np.flatnonzero(
        np.isin(lv.graph.cell_data["segment"], chain)))
    lv.select(None)
    assert lv.selected.size == 0 and lv.graph.cell_data["selected"].sum() == 0


def test_pick_2d_at_line_midpoints(views):
    lv = views
    d2 = lv.graph_display_points()
    lines = lv._graph_lines
    seg = lv.graph.cell_data["segment"]
    mids = 0.5 * (d2[lines[:, 0]] + d2[lines[:, 1]])
    length = np.linalg.norm(d2[lines[:, 1]] - d2[lines[:, 0]], axis=1)
    exact = total = 0
    for k in np.flatnonzero(length > 1.0):
        got = lv.pick(*mids[k])
        assert got is not None, k
        total += 1
        exact += got == seg[k]
    assert total >= 0.5 * len(seg)
    assert exact >= 0.9 * total, (exact, total)  # the rest: crossing or touching lines
    # far from every line (a corner of the 2D view): nothing
    ox, oy = lv._view_origin(lv._ren2d)
    assert lv.pick(ox + 1, oy + SIZE[1] - 2) is None


def test_select_whole_branch_and_bad_edge(views):
    lv = views
    tree = lv.tree
    red = tree.reduced
    i = int(np.argmax([len(c) for c in red.chains]))
    chain = red.chains[i]
    lv.select(int(chain[len(chain) // 2]))
    np.testing.assert_array_equal(lv.selected, np.sort(chain))
    lv.select([int(chain[0]), int(red.chains[1][0])])
    assert set(chain) | set(red.chains[1]) == set(lv.selected.tolist())
    with pytest.raises(ValueError, match="not an edge"):
        lv.select(0)  # the root is no edge
    lv.select(None)


def test_hover_text_names_the_branch(views):
    lv = views
    d2 = lv.graph_display_points()
    lines = lv._graph_lines
    k = int(np.argmax(np.linalg.norm(d2[lines[:, 1]] - d2[lines[:, 0]], axis=1)))
    text = lv.hover(*(0.5 * (d2[lines[k, 0]] + d2[lines[k, 1]])))
    e = int(lv.graph.cell_data["segment"][k])
    assert f"edge {e}" in text and "Strahler" in text and "mean radius" in text
    ox, oy = lv._view_origin(lv._ren2d)
    assert lv.hover(ox + 1, oy + SIZE[1] - 2) == ""


def test_keys_through_the_interactor(views):
    lv = views
    iren = lv.interactor

    def press(k):
        iren.SetKeyCode(k)
        iren.InvokeEvent("CharEvent")

    start = lv.pattern
    frames = lv.frames
    press("p")
    assert lv.pattern == PATTERNS[(PATTERNS.index(start) + 1) % len(PATTERNS)]
    assert lv._fp.pattern == lv.pattern
    assert lv.frames == frames + 1  # the pattern change re-traced
    press("l")
    assert lv.mode == "linear"
    np.testing.assert_allclose(lv.graph.points, lv.layout.to_polydata("linear").points)
    press("c")
    assert lv.color_by == "radius"
    press("l")
    press("c")
    press("c")
    assert lv.mode == "radial" and lv.color_by == "layout"
    while lv.pattern != start:
        press("p")


def test_click_through_the_interactor_selects(views):
    lv = views
    iren = lv.interactor
    d2 = lv.graph_display_points()
    lines = lv._graph_lines
    k = int(np.argmax(np.linalg.norm(d2[lines[:, 1]] - d2[lines[:, 0]], axis=1)))
    x, y = (int(round(v)) for v in 0.5 * (d2[lines[k, 0]] + d2[lines[k, 1]]))
    iren.SetEventInformation(x, y, 0, 0, "\0", 0)
    iren.InvokeEvent("LeftButtonPressEvent")
    iren.InvokeEvent("LeftButtonReleaseEvent")
    e = lv.pick(x, y)
    assert e is not None and e in lv.selected
    lv.select(None)


def _window_rgb(lv, x, y):
    img = lv.screenshot()
    return img[img.shape[0] - 1 - y, x, :3].astype(int)


def test_mesh_behind_a_vessel_is_hidden_in_front_visible(views):
    import pyvista as pv

    lv = views
    lv.render()
    cam, seg, depth = lv.camera, lv._seg, lv._depth
    # the pixel deepest inside the vessels' mask (away from silhouettes)
    from scipy.ndimage import distance_transform_edt

    inner = distance_transform_edt(seg >= 0)
    jj, ii = np.unravel_index(int(np.argmax(inner)), inner.shape)
    hit = cam.unproject(np.array([ii]), np.array([jj]), np.array([depth[jj, ii]]))[0]
    view = hit - np.asarray(cam.position)
    view /= np.linalg.norm(view)
    r = 2.0 * float(inner[jj, ii]) * cam.focal_footprint()
    ox, oy = lv._view_origin(lv._ren3d)
    before = _window_rgb(lv, ox + ii, oy + jj)
    for where, visible in ((hit + view * 4 * r + view * lv.tree.radii.max() * 2, False),
                           (hit - view * 3 * r, True)):
        ball = pv.Sphere(radius=r, center=where)
        lv.plotter.subplot(0, 0)
        actor = lv.plotter.add_mesh(ball, color="#ff00ff", lighting=False, reset_camera=False)
        rgb = _window_rgb(lv, ox + ii, oy + jj)
        lv.plotter.renderers[0].RemoveActor(actor)
        if visible:
            np.testing.assert_array_equal(rgb, [255, 0, 255])
        else:
            np.testing.assert_array_equal(rgb, before)
    lv.render()


def _vessel_pixels(lv):
    """Pixels of the 3D half of the window that are not the white background."""
    img = lv.plotter.screenshot(return_img=True)
    return int((img[:, : img.shape[1] // 2, :3] < 250).any(-1).sum())


def test_tree_far_from_the_origin_is_drawn():
    # the traced frame's quad sits at the origin in model space; VTK's frustum culler used
    # to drop it when the origin was out of view (the VMTK aorta, a neuron in nm: blank)
    tree = vv.samples.liver_tree(n_edges=150, seed=0)
    counts = []
    for shift in ((0.0, 0.0, 0.0), (1000.0, -500.0, 200.0), (1e5, 0.0, 0.0)):
        t = vv.VesselTree(tree.points + shift, tree.radii, tree.parents)
        lv = LinkedViews(t, size=SIZE, off_screen=True, resolution=64)
        counts.append(_vessel_pixels(lv))
        lv.close()
    assert counts[0] > 2000, counts
    for c in counts[1:]:
        assert abs(c - counts[0]) <= 0.01 * counts[0], counts


def test_off_screen_by_default_without_a_display(tmp_path):
    env = dict(os.environ)
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    code = textwrap.dedent("""
        import pyvista as pv, vesselvtk as vv
        pv.OFF_SCREEN = False
        lv = vv.LinkedViews(vv.samples.liver_tree(n_edges=60), size=(256, 128),
                            resolution=48)
        print(lv.off_screen)
        lv.screenshot("out.png")
    """)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, cwd=tmp_path, timeout=600)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split()[0] == "True"
    assert (tmp_path / "out.png").read_bytes()[:4] == b"\x89PNG"


def test_pattern_where_in_both_views():
    tree = vv.samples.liver_tree(n_edges=120, seed=1)
    where = tree.radii < np.median(tree.radii)
    lv = LinkedViews(tree, size=SIZE, off_screen=True, resolution=48, pattern_where=where,
                     color_by="radius")
    try:
        lv.render()
        assert lv.pattern == "stipple"
        exp = where.copy()
        exp[tree.parents < 0] = False
        np.testing.assert_array_equal(lv.where, exp)
        np.testing.assert_array_equal(np.asarray(lv._fp.pattern_where, bool), exp)
        dots = lv._actors2d["pattern_dots"].GetMapper().GetInput()
        assert dots.GetNumberOfPoints() > 0
        # the dots lie on flagged lines only
        pts = np.array([dots.GetPoint(k)[:2] for k in range(dots.GetNumberOfPoints())])
        gp = np.asarray(lv.graph.points)[:, :2]
        ln = lv._graph_lines
        flagged = lv.where[lv.graph.cell_data["segment"]]
        a, b = gp[ln[flagged, 0]], gp[ln[flagged, 1]]
        ab = b - a
        t = np.clip(np.einsum("kij,ij->ki", pts[:, None] - a, ab)
                    / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0, 1)
        dist = np.linalg.norm(a + t[..., None] * ab - pts[:, None], axis=2).min(1)
        assert dist.max() < 1e-6
        # the background carries the pattern (darker pixels) near flagged lines only
        bg = lv.background_rgb.astype(int).sum(-1)
        plain = LinkedViews(tree, size=SIZE, off_screen=True, sdf=lv.sdf, color_by="radius")
        try:
            diff = np.abs(plain.background_rgb.astype(int).sum(-1) - bg) > 0
            assert diff.any()
            near, _ = lv._nearest_line()
            assert lv.where[near[diff]].all()
        finally:
            plain.close()
    finally:
        lv.close()


def test_resize_frees_the_old_pipeline_at_once():
    """A new window size builds a new FramePipeline; the old one (its S5 levels are ~230 MB
    at 1024^2 views) is gone when the resized window is drawn, with the garbage collector
    off (a reference cycle kept each size's buffers until a full collection: 60 resizes of a
    600x300 window grew the process from 440 to 902 MB)."""
    import gc
    import weakref

    tree = vv.samples.liver_tree(n_edges=80, seed=2)
    lv = LinkedViews(tree, size=(256, 128), off_screen=True, resolution=48)
    was = gc.isenabled()
    try:
        lv.render()
        old = weakref.ref(lv._fp)
        old_ssp = weakref.ref(lv._fp.ssp)
        gc.disable()
        lv.plotter.window_size = (300, 150)
        lv.render()
        assert lv._fp.size == (150, 150)
        assert old() is None and old_ssp() is None
    finally:
        if was:
            gc.enable()
        lv.close()


def test_bad_input_is_named():
    tree = vv.samples.liver_tree(n_edges=30, seed=2)
    with pytest.raises(ValueError, match="one value per edge id"):
        LinkedViews(tree, pattern_where=np.ones(3, bool), off_screen=True, resolution=32)
    with pytest.raises(ValueError, match=r"scalars\['x'\] has 2 values"):
        LinkedViews(tree, scalars={"x": [1.0, 2.0]}, off_screen=True, resolution=32)
    with pytest.raises(ValueError, match="color_by must be one of"):
        LinkedViews(tree, color_by="nope", off_screen=True, resolution=32)
    with pytest.raises(ValueError, match="mode must be"):
        LinkedViews(tree, mode="circle", off_screen=True, resolution=32)
    with pytest.raises(ValueError, match="--pattern-where must look like"):
        LinkedViews(tree, pattern_where="radius about 3", off_screen=True, resolution=32)
    lv = LinkedViews(tree, size=(128, 64), off_screen=True, resolution=32)
    lv.show()   # off screen it renders and returns, closing the window
    with pytest.raises(RuntimeError, match="window is closed"):
        lv.screenshot()


def test_branch_labels_from_dict_point_data_and_swc(tmp_path):
    tree = vv.VesselTree([[0, 0, 0], [0, 0, 1], [0, 0, 2], [1, 0, 3], [-1, 0, 3]],
                         [1, 1, 1, 1, 1], [-1, 0, 1, 2, 2],
                         point_data={"name": np.array(["", "", "trunk", "LPV", ""])})
    labels = branch_labels(tree, {4: "RPV"})
    assert labels == {4: "RPV", 2: "trunk", 3: "LPV"}
    with pytest.raises(ValueError, match="edge 9"):
        branch_labels(tree, {9: "x"})
    swc = tmp_path / "named.swc"
    swc.write_text("# name 4 right portal vein\n1 1 0 0 0 1 -1\n2 3 0 0 1 1 1\n"
                   "3 3 0 0 2 1 2\n4 3 1 0 3 1 3\n5 3 -1 0 3 1 3\n")
    t2 = vv.read_tree(swc)
    node = int(np.flatnonzero(t2.original_ids == 3)[0])  # SWC id 4, the 4th line
    assert branch_labels(t2) == {node: "right portal vein"}
    lv = LinkedViews(tree, size=(256, 128), off_screen=True, resolution=32, labels={4: "RPV"})
    try:
        lv.render()
        assert "labels" in lv._actors2d
        assert "RPV" in lv.info(4)
    finally:
        lv.close()


# -- the real window under Xvfb ------------------------------------------------------------
_WINDOW_SCRIPT = textwrap.dedent("""
    import numpy as np, vesselvtk as vv
    from vesselvtk.views import LinkedViews
    tree = vv.samples.liver_tree(n_edges=120, seed=0)
    lv = LinkedViews(tree, size=(512, 256), off_screen=False, resolution=48)
    lv.plotter.show(interactive_update=True, auto_close=False)
    lv.render()
    iren = lv.interactor
    print("window", lv.plotter.render_window.GetClassName(), iren.GetClassName())
    d2 = lv.graph_display_points(); ln = lv._graph_lines
    k = int(np.argmax(np.linalg.norm(d2[ln[:, 1]] - d2[ln[:, 0]], axis=1)))
    x, y = (int(round(v)) for v in 0.5 * (d2[ln[k, 0]] + d2[ln[k, 1]]))
    iren.SetEventInformation(x, y, 0, 0, "\\0", 0)
    iren.InvokeEvent("LeftButtonPressEvent"); iren.InvokeEvent("LeftButtonReleaseEvent")
    lv.render()
    print("picked", lv.pick(x, y), "selected", lv.selected.tolist())
    assert lv.pick(x, y) in lv.selected.tolist()
    lv.close()
    print("closed")
""")


def test_real_window_under_xvfb(tmp_path):
    ci = os.environ.get("CI", "").lower() == "true"
    env = dict(os.environ)
    env.pop("PYVISTA_OFF_SCREEN", None)
    env.pop("VTK_DEFAULT_OPENGL_WINDOW", None)
    script = tmp_path / "window.py"
    script.write_text(_WINDOW_SCRIPT)
    if os.environ.get("DISPLAY"):
        cmd = [sys.executable, str(script)]
    elif shutil.which("xvfb-run"):
        cmd = ["xvfb-run", "-a", "-s", "-screen 0 1280x1024x24", sys.executable, str(script)]
    else:
        if ci:
            pytest.fail("CI=true but neither an X display nor xvfb-run is available "
                        "(apt-get install xvfb)")
        pytest.skip("no X display and no xvfb-run")
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600, cwd=REPO)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "vtkXOpenGLRenderWindow" in res.stdout, res.stdout
    assert "closed" in res.stdout


# -- image regression -----------------------------------------------------------------------
def test_demo_image(verify_image_cache):
    from vesselvtk.cli.demo import demo_views

    verify_image_cache.high_variance_test = True  # llvmpipe vs GPU line rasterisation
    lv = demo_views("tumour", size=SIZE, off_screen=True)
    lv.render()
    lv.plotter.show()


def test_view_command_image(verify_image_cache):
    from vesselvtk.cli.main import build_parser
    from vesselvtk.cli.view import views_from_args
    from vesselvtk.samples import sample_path

    verify_image_cache.high_variance_test = True
    args = build_parser().parse_args(
        ["view", str(sample_path("liver_portal.swc")), "--path",
         str(sample_path("access_path.vtp")), "--pattern-where", "path<20", "--linear",
         "--size", str(SIZE[0]), str(SIZE[1])])
    lv = views_from_args(args, off_screen=True)
    lv.render()
    lv.plotter.show()


# -- the commands ---------------------------------------------------------------------------
def test_view_command_writes_png_and_rejects_bad_input(tmp_path, capsys):
    from vesselvtk.cli.main import main
    from vesselvtk.samples import sample_path

    out = tmp_path / "v.png"
    swc = str(sample_path("liver_portal.swc"))
    code = main(["view", swc, "--surface", str(sample_path("tumours.vtp")),
                 "--pattern-where", "surface<15", "--size", "256", "128",
                 "--resolution", "48", "--screenshot", str(out)])
    text = capsys.readouterr().out
    assert code == 0 and str(out.resolve()) in text and "coloured by surface" in text
    assert out.read_bytes()[:4] == b"\x89PNG"
    assert main(["view", str(tmp_path / "missing.swc"), "--screenshot", str(out)]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["view", swc, "--color-by", "nope", "--screenshot", str(out),
                 "--resolution", "32"]) == 2
    assert "color_by must be one of" in capsys.readouterr().err
    assert main(["view", swc, "--screenshot", str(tmp_path / "v.jpg")]) == 2


def test_demo_headless_without_display_writes_default_png(tmp_path):
    env = dict(os.environ)
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    run = "import sys; from vesselvtk.cli import main; sys.exit(main(sys.argv[1:]))"
    res = subprocess.run([sys.executable, "-c", run, "demo", "--scenario", "path",
                          "--size", "256"], capture_output=True, text=True, env=env,
                         cwd=tmp_path, timeout=600)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "vesselvtk_demo.png").read_bytes()[:4] == b"\x89PNG"
    assert "access path" in res.stdout
