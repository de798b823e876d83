"""FramePipeline on a composite vv.Scene (seed section 5, Fig. 11 right; issue 11): S3 is the
scene's device trace (vesselvtk.scene.SceneTracer), the later passes read its buffers.

The oracle of the labels and depths is Scene.trace (host rays, the same march; itself tested
against the float64 reference in tests/test_scene.py); the colours are checked per label with
pure, distinct colours; the pattern by the difference to the same frame without a pattern.
"""

from __future__ import annotations

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")

import vesselvtk as vv  # noqa: E402
from vesselvtk.camera import orbit_camera  # noqa: E402
from vesselvtk.render.frame import FramePipeline  # noqa: E402
from vesselvtk.scene import CUT_LABEL, ORGAN_LABEL, PART_LABEL0, Scene, SceneTracer  # noqa: E402

SIZE = (128, 96)
RED, GREEN, BLUE, YELLOW = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (1.0, 1.0, 0.0)


@pytest.fixture(scope="module")
def parts():
    """A 150-edge liver tree inside an ellipsoid organ, a ball of 70 mm carved around the
    tree node nearest the box centre, a small "tumour" inside the ball."""
    tree = vv.samples.liver_tree(n_edges=150)
    b = np.asarray(tree.bounds).reshape(3, 2)
    organ = pv.Icosphere(radius=1.0, nsub=4)
    organ.points = organ.points * (0.62 * (b[:, 1] - b[:, 0])) + b.mean(1)
    pts = np.asarray(tree.points)
    centre = pts[np.argmin(np.linalg.norm(pts - b.mean(1), axis=1))]
    tumour = pv.Icosphere(radius=6.0, nsub=3, center=centre + np.array([0.0, 0.0, -8.0]))
    return tree, organ, centre, tumour


@pytest.fixture(scope="module")
def scene(parts):
    tree, organ, centre, tumour = parts
    return Scene(tree, organ=organ, carve=vv.carve.sphere(centre, 70.0), parts=[tumour],
                 resolution=64)


@pytest.fixture(scope="module")
def into_cut(scene, parts):
    """A camera looking into the cut from outside the organ."""
    return scene.view_of(parts[2], SIZE, distance=220.0)


def _pipeline(scene, **kw):
    n = len(scene.tree.parents)
    kw.setdefault("colors", np.tile(RED, (n, 1)))
    return FramePipeline(scene, SIZE, organ_color=GREEN, cut_color=BLUE, part_colors=[YELLOW],
                         **kw)


def _seg(img):
    return np.asarray(img.point_data["segment"]).reshape(SIZE[1], SIZE[0])


def test_frame_trace_equals_scene_trace(scene, into_cut):
    """Segment labels and depths of the frame's S3 = Scene.trace, for the cut view and a few
    random orbits."""
    rng = np.random.default_rng(11)
    cams = [into_cut] + [orbit_camera(scene.sdf, SIZE, azimuth=float(a), elevation=float(e))
                         for a, e in zip(rng.uniform(0, 360, 3), rng.uniform(-60, 60, 3))]
    fp = _pipeline(scene, pattern=None)
    assert fp.scene is scene and fp.sdf is scene.sdf
    for cam in cams:
        img = fp.render(cam)
        g = scene.trace(cam, SIZE)
        s_fp = np.asarray(img.point_data["segment"])
        s_ref = np.asarray(g.point_data["segment"])
        assert np.mean(s_fp == s_ref) >= 0.995
        hit = (s_fp == s_ref) & (s_ref != -1)
        assert hit.sum() > 500
        d_fp = np.asarray(img.point_data["depth"])
        d_ref = np.asarray(g.point_data["depth"])
        ddep = np.abs(d_fp[hit] - d_ref[hit])          # traced depth kept by S4
        assert np.percentile(ddep, 99) < 1e-4 and ddep.max() < 1e-3
        assert np.array_equal(np.asarray(img.point_data["mask"]) > 0, s_fp != -1)
        p_fp = np.asarray(img.point_data["position"], np.float64)[hit]
        p_ref = np.asarray(g.point_data["position"], np.float64)[hit]
        # both hits lie on the surface: |F| within the hit threshold (the vessels come from
        # the vessel tracer, Newton-refined: far closer); the positions differ by the
        # reference's stopping distance eps along grazing rays
        assert np.abs(scene.distance(p_fp)).max() <= 1.01 * scene.hit_eps
        assert np.percentile(np.linalg.norm(p_fp - p_ref, axis=1), 99) < 10 * scene.hit_eps
        # the device depth is the z-buffer value of the position (VTK convention)
        assert np.abs(cam.project(p_fp)[2] - d_fp[hit]).max() < 1e-4
        assert np.all(np.isfinite(np.asarray(img.point_data["rgba"], float)))


def test_scene_tracer_gbuffer_and_bad_input(scene, into_cut):
    tr = SceneTracer(scene, SIZE)
    tr.run(into_cut)
    g, ref = tr.gbuffer(), scene.trace(into_cut, SIZE)
    assert set(ref.point_data.keys()) <= set(g.point_data.keys())
    assert np.mean(np.asarray(g.point_data["segment"]) == np.asarray(
        ref.point_data["segment"])) >= 0.995
    assert tr.kernel_ms > 0
    with pytest.raises(ValueError, match="between 1 and"):
        SceneTracer(scene, (0, 8))
    with pytest.raises(ValueError, match="eps must be positive"):
        SceneTracer(scene, (8, 8), eps=-1.0)
    with pytest.raises(TypeError, match="needs a vesselvtk.Scene"):
        SceneTracer(scene.sdf, (8, 8))
    with pytest.raises(TypeError, match="SkeletonSDF or a vesselvtk.Scene"):
        FramePipeline("liver.swc", (16, 16))
    with pytest.raises(ValueError, match="outline"):
        FramePipeline(scene, (16, 16), outline=2.0)
    with pytest.raises(ValueError, match="part_colors"):
        FramePipeline(scene, (16, 16), part_colors=[])


def test_carved_organ_shows_the_vessels_in_the_cut(scene, parts, into_cut):
    """Fig. 11 right: the vessels show inside the cut (none without the carve), the organ
    in its colour outside it, the cut face and the tumour in theirs."""
    tree, organ, centre, tumour = parts
    fp = _pipeline(scene, pattern=None)
    img = fp.render(into_cut)
    seg = _seg(img)
    rgb = fp.rgba()[::-1, :, :3].astype(int)          # row 0 at the bottom, as seg
    vessel = seg >= 0
    assert vessel.sum() > 300
    for lab in (ORGAN_LABEL, CUT_LABEL, PART_LABEL0):
        assert (seg == lab).sum() > 20, lab
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    organ_px, cut_px, part_px = seg == ORGAN_LABEL, seg == CUT_LABEL, seg == PART_LABEL0
    assert np.mean(((g > r) & (g > b))[organ_px]) > 0.99
    assert np.mean(((b > r) & (b > g))[cut_px]) > 0.99
    assert np.mean(((r > b) & (g > b))[part_px]) > 0.95       # yellow
    assert np.mean(((r > g) & (r > b))[vessel]) > 0.99        # the vessels' own colour
    # outlines: darker pixels on the cut face along the vessels, the vessels not darkened
    lum = rgb.sum(-1)
    near_vessel = np.zeros_like(vessel)
    near_vessel[1:] |= vessel[:-1]
    near_vessel[:-1] |= vessel[1:]
    near_vessel[:, 1:] |= vessel[:, :-1]
    near_vessel[:, :-1] |= vessel[:, 1:]
    rim = cut_px & near_vessel
    assert rim.sum() > 50
    assert np.median(lum[rim]) < 0.5 * np.median(lum[cut_px & ~near_vessel])
    # the vessels' neighbours are the cut face (inside the ball), not the organ surface
    assert (near_vessel & cut_px).sum() > 10 * (near_vessel & organ_px).sum()
    # without the carve the organ hides the vessels (but a few tips that leave the ellipsoid)
    solid = Scene(scene.sdf, organ=scene.organ, parts=scene.parts)
    img2 = _pipeline(solid, pattern=None).render(into_cut)
    seg2 = _seg(img2)
    assert (seg2 >= 0).sum() < 0.05 * vessel.sum()
    assert (seg2 == ORGAN_LABEL).sum() > 0.9 * (seg != -1).sum()


def test_stipple_only_on_the_selected_vessels(scene, into_cut):
    """The pattern's ink (the difference to the same frame without a pattern) lies on vessel
    pixels of the selected edges only: never on the organ, the cut, the tumour or the
    background."""
    n = len(scene.tree.parents)
    select = np.arange(n) % 2 == 0
    plain = _pipeline(scene, pattern=None)
    plain.render(into_cut)
    base = plain.rgba()[::-1].astype(int)
    for where in (None, select):
        fp = _pipeline(scene, pattern="stipple", pattern_where=where)
        seg = _seg(fp.render(into_cut))
        ink = np.abs(fp.rgba()[::-1].astype(int) - base).sum(-1) > 0
        on = seg >= 0 if where is None else (seg >= 0) & select[np.maximum(seg, 0)]
        assert ink.sum() > 30
        assert not ink[~on].any()
        assert ink[on].mean() > 0.05


def test_rotation_keeps_running_coherently(scene, parts):
    """A few frames of a turning camera through the frame-coherence path (reprojection of
    the previous frame's phases): the labels follow Scene.trace every frame, (U, V) stay
    finite, and the pattern does not jump between consecutive frames."""
    fp = _pipeline(scene, pattern="stipple")
    prev_v = None
    changes = []
    for k in range(5):
        cam = scene.view_of(parts[2], SIZE, distance=220.0)
        cam = vv.camera.Camera.from_vtk(_turned(cam, 2.0 * k), SIZE)
        img = fp.render(cam)
        seg = np.asarray(img.point_data["segment"])
        if k in (0, 4):
            ref = np.asarray(scene.trace(cam, SIZE).point_data["segment"])
            assert np.mean(seg == ref) >= 0.995
        u = np.asarray(img.point_data["U"])
        v = np.asarray(img.point_data["V"])
        assert np.isfinite(u[seg >= 0]).all() and np.isfinite(v[seg >= 0]).all()
        assert set(fp.timings) >= {"S3 trace", "S4 background", "S4 guiding", "S5",
                                   "shade+pattern", "frame"}
        if prev_v is not None:
            both = (seg >= 0) & (prev_seg >= 0)
            dv = np.abs((v[both] - prev_v[both] + 0.5) % 1.0 - 0.5)
            changes.append(float(np.median(dv)))
        prev_v, prev_seg = v, seg
    assert fp._prev_cam is not None
    # measured: 0.056-0.070 a frame with the reprojection, 0.15-0.29 solving each frame
    # afresh (previous=False); a random phase would be 0.25
    assert max(changes) < 0.12


def _turned(cam, degrees):
    c = cam.to_vtk()
    c.Azimuth(degrees)
    return c


def test_composite_tracer_is_the_nearer_of_vessels_and_solids(scene, into_cut):
    """CompositeTracer (FramePipeline's S3 of a Scene): the solids-only march has no vessel
    labels; the combination takes the vessel tracer's hit where it is the nearer and the
    solids' elsewhere, and equals the full march's labels."""
    from vesselvtk.render.trace import CompositeTracer, Tracer

    solids = SceneTracer(scene, SIZE, solids_only=True)
    solids.run(into_cut)
    ls = solids.read(["segment", "t"])
    assert set(np.unique(ls["segment"])) <= {-1, -2, -3, -4}
    comp = CompositeTracer(scene, SIZE)
    comp.run(into_cut)
    out = comp.read(["segment", "t"])
    ves = Tracer(scene.sdf, SIZE)
    ves.run(into_cut)
    lv = ves.read(["segment", "t"])
    v_hit = lv["segment"] >= 0
    t_v = np.where(v_hit, lv["t"], np.inf)
    t_s = np.where(ls["segment"] != -1, ls["t"], np.inf)
    expect = np.where(t_s < t_v, ls["segment"], np.where(v_hit, lv["segment"], -1))
    assert np.mean(out["segment"] == expect) >= 0.999
    full = SceneTracer(scene, SIZE)
    full.run(into_cut)
    assert np.mean(full.read(["segment"])["segment"] == out["segment"]) >= 0.995
    assert len(comp.events) >= 3 and comp.kernel_ms > 0
