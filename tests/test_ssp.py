"""Screen-space periodic parameterization (S5): kernel vs numpy reference, quality on analytic
G-buffers (alignment, regularity, coherence under rotation), schedules (pitfall P8).

The kernel-vs-reference and whole-image energy tests run unculled (``cull_margin=None``: the
reference solves every pixel); the quality and coherence tests run with the default
background culling (``tests/test_ssp_cull.py`` compares the two).

Seed paper: Lichtenberg et al., VCBM 2019, sections 3.6-3.7; issue 6.
"""

from __future__ import annotations

import numpy as np
import pytest

from vesselvtk.testing import scene_camera, synthetic_gbuffer
from vesselvtk.render.ssp import ScreenSpaceParameterization, estimate_period, parameterize
from vesselvtk.render.ssp_reference import ssp_energy, ssp_reference

from ssp_quality import circ, interior, quality_uv, tracked_uv


def quality(g, cam, U, V):
    """:func:`ssp_quality.quality_uv`, with ``angle`` the U angle (deg)."""
    q = quality_uv(g, cam, U, V)
    q["angle"] = q["angle_U"]
    return q





N = 128


@pytest.fixture(scope="module")
def scenes():
    out = {}
    for scene in ("cylinder", "cross", "torus"):
        cam = scene_camera((N, N))
        g = synthetic_gbuffer(cam, scene)
        out[scene] = (cam, g, estimate_period(g["position"], g["normal"], g["mask"]))
    return out


# -- kernel vs reference --------------------------------------------------------------------
def _plane(size, seed=0):
    """A tilted, slightly curved sheet with a random-sign guide (exercises conjugation)."""
    rng = np.random.default_rng(seed)
    w, h = size
    yy, xx = np.mgrid[0:h, 0:w].astype(float) * 0.1
    pos = np.stack([xx, yy, 0.3 * xx + 0.2 * np.sin(yy)], -1)
    nrm = np.stack([-0.3 + 0 * xx, -0.2 * np.cos(yy), 1 + 0 * xx], -1)
    nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
    ang = 0.3 + 0.02 * xx
    g = np.stack([np.cos(ang), np.sin(ang)], -1) * rng.choice([-1.0, 1.0], (h, w, 1))
    mask = rng.random((h, w)) < 0.8
    return pos, nrm, mask, g


def _scene_inputs(scene, size):
    """(position, normal, mask, guide) and the period of a test scene."""
    if scene == "plane":
        return _plane(size), 0.7
    g = synthetic_gbuffer(scene_camera(size), scene)
    return ((g["position"], g["normal"], g["mask"], g["guide"]),
            estimate_period(g["position"], g["normal"], g["mask"]))


@pytest.mark.parametrize("schedule", ["redblack", "jacobi"])
@pytest.mark.parametrize("scene,size", [("cross", (40, 33)), ("torus", (37, 29)),
                                        ("plane", (16, 1)), ("plane", (1, 9)),
                                        ("plane", (23, 17))])
def test_kernel_matches_reference(schedule, scene, size):
    args, per = _scene_inputs(scene, size)
    U, V = ssp_reference(*args, per, schedule=schedule)
    s = ScreenSpaceParameterization(size, per, schedule=schedule, cull_margin=None)
    s.run(*args)
    Uk, Vk = s.uv()
    assert Uk.shape == (size[1], size[0])
    assert ((Uk >= 0) & (Uk < 1)).all() and ((Vk >= 0) & (Vk < 1)).all()
    # float32 vs float64 through ~10 levels x 4 iterations: phases agree to 1e-3 period
    assert np.percentile(circ(U - Uk), 99) < 1e-3
    assert np.percentile(circ(V - Vk), 99) < 1e-3


@pytest.mark.parametrize("scene,size", [("torus", (37, 29)), ("plane", (23, 17))])
def test_kernel_matches_reference_screen_lift(scene, size):
    """lift="screen" (the frame pipeline's): kernel = reference."""
    args, per = _scene_inputs(scene, size)
    U, V = ssp_reference(*args, per, lift="screen")
    s = ScreenSpaceParameterization(size, per, lift="screen", cull_margin=None)
    s.run(*args)
    Uk, Vk = s.uv()
    assert np.percentile(circ(U - Uk), 99) < 1e-3
    assert np.percentile(circ(V - Vk), 99) < 1e-3


@pytest.mark.parametrize("coherent_iterations", [None, (1, 2), 0])
def test_kernel_matches_reference_coherent(coherent_iterations):
    size = (40, 36)
    cams = [scene_camera(size, azimuth=a) for a in (0.0, 2.0)]
    gs = [synthetic_gbuffer(c, "cross") for c in cams]
    per = estimate_period(gs[0]["position"], gs[0]["normal"], gs[0]["mask"])
    args = [(g["position"], g["normal"], g["mask"], g["guide"]) for g in gs]
    *_, st = ssp_reference(*args[0], per, return_state=True)
    st["view_projection"] = cams[0].view_projection
    U, V = ssp_reference(*args[1], per, previous=st, lp=2,
                         coherent_iterations=coherent_iterations)
    if coherent_iterations is not None:   # fewer iterations do change the result
        U4, _ = ssp_reference(*args[1], per, previous=st, lp=2)
        assert np.percentile(circ(U - U4), 99) > 1e-3
    s = ScreenSpaceParameterization(size, per, coherent_iterations=coherent_iterations,
                                    cull_margin=None)
    s.run(*args[0], view_projection=cams[0].view_projection)
    s.run(*args[1], view_projection=cams[1].view_projection, previous=True, lp=2)
    Uk, Vk = s.uv()
    assert np.percentile(circ(U - Uk), 99) < 1e-3
    assert np.percentile(circ(V - Vk), 99) < 1e-3


def test_coherent_iterations_checked():
    with pytest.raises(ValueError, match="coherent_iterations must be counts >= 0"):
        ScreenSpaceParameterization((8, 8), 1.0, coherent_iterations=(1, -2))


def test_plane_is_exact():
    """A plane with a constant guide: U advances exactly spacing / period per pixel."""
    yy, xx = np.mgrid[0:20, 0:30].astype(float) * 0.1
    pos = np.stack([xx, yy, 0.3 * xx], -1)
    nrm = np.broadcast_to(np.array([-0.3, 0, 1]) / np.hypot(0.3, 1), pos.shape)
    g = np.zeros((20, 30, 2))
    g[..., 0] = 1
    U, V = parameterize(pos, nrm, np.ones((20, 30)), g, period=0.5)
    step = 0.1 * np.hypot(1, 0.3) / 0.5
    assert np.allclose(circ(U[:, 1:] - U[:, :-1]), step, atol=2e-4)
    assert np.allclose(circ(V[1:, :] - V[:-1, :]), 0.2, atol=2e-4)


def test_inputs_are_checked():
    with pytest.raises(ValueError, match="period"):
        ScreenSpaceParameterization((4, 4), period=-1)
    with pytest.raises(ValueError, match="schedule"):
        ScreenSpaceParameterization((4, 4), period=1, schedule="sor")
    pos = np.full((4, 4, 3), np.nan)
    with pytest.raises(ValueError, match="non-finite"):
        ssp_reference(pos, pos, np.zeros((4, 4)), np.zeros((4, 4, 2)), 1.0)


# -- quality ---------------------------------------------------------------------------------
@pytest.mark.parametrize("elevation", [20.0, 50.0])
def test_quality_cylinder(elevation):
    cam = scene_camera((N, N), elevation=elevation, azimuth=15.0)
    g = synthetic_gbuffer(cam, "cylinder")
    per = estimate_period(g["position"], g["normal"], g["mask"])
    assert per == pytest.approx(2 * np.pi / 4, rel=0.02)     # 4 periods around r = 1
    U, V = parameterize(g["position"], g["normal"], g["mask"], g["guide"], per)
    q = quality(g, cam, U, V)
    print(f"cylinder elev {elevation}: {q}")
    assert q["angle"] < 10.0
    assert q["cv_U"] < 0.25 and q["cv_V"] < 0.25
    assert q["period_U"] == pytest.approx(per, rel=0.05)
    assert q["period_V"] == pytest.approx(per, rel=0.05)


def test_quality_crossing_cylinders(scenes):
    cam, g, per = scenes["cross"]
    U, V = parameterize(g["position"], g["normal"], g["mask"], g["guide"], per)
    q = quality(g, cam, U, V)
    print(f"cross: {q}")
    assert q["angle"] < 10.0
    assert q["period_U"] == pytest.approx(per, rel=0.05)


@pytest.fixture(scope="module")
def liver_sdf():
    import vesselvtk as vv

    tree = vv.samples.liver_tree(n_edges=1000)
    return tree, vv.SkeletonSDF(tree, resolution=192)


def frame_quality(tree, sdf, zoom, size=(512, 512)):
    """quality() of one FramePipeline frame (S3 trace, S4 guide, S5 with the screen lift, 3
    frames with reprojection) at the default view, period from ``screen_period``."""
    from vesselvtk.render.ssp import screen_period
    from vesselvtk.render.frame import FramePipeline
    from vesselvtk.camera import default_camera as view_camera

    cam = view_camera(tree.surface_bounds, size, elevation=20, zoom=zoom)
    period = screen_period(cam, tree)
    fp = FramePipeline(sdf, size=size, period=period)
    for _ in range(3):
        img = fp.render(cam)
    shape = (size[1], size[0])
    g = {k: np.asarray(img.point_data[k]).reshape(*shape, -1)
         for k in ("position", "normal", "guide")}
    g["mask"] = np.asarray(img.point_data["mask"]).reshape(shape) > 0
    U = np.asarray(img.point_data["U"]).reshape(shape)
    V = np.asarray(img.point_data["V"]).reshape(shape)
    return period, quality(g, cam, U, V)


@pytest.mark.parametrize("zoom", [1.0, 3.0])
def test_quality_liver_sample(liver_sdf, zoom):
    """The issue's alignment and regularity targets on the real 1000-edge sample, through the
    whole device frame pipeline, 512^2."""
    tree, sdf = liver_sdf
    period, q = frame_quality(tree, sdf, zoom)
    print(f"liver sample zoom {zoom}, period {period:.3f} mm: {q}")
    assert q["pixels"] > 500
    assert q["angle"] < 10.0
    assert q["cv_U"] < 0.25
    # V: the same standard as U (issue 18) where its period is defined
    assert q["cv_reg_V"] < 0.25 and q["cv_reg_U"] < 0.25 and q["angle_V"] < 10.0
    assert q["period_U"] == pytest.approx(period, rel=0.1)
    assert q["period_V"] == pytest.approx(period, rel=0.1)


def test_quality_brava(shared_data):
    """The same on a real BraVa tree no one here made (skipped without ../shared/data)."""
    import vesselvtk as vv

    tree = vv.read_tree(shared_data / "brava" / "BH0002.CNG.swc")
    sdf = vv.SkeletonSDF(tree, resolution=192)
    period, q = frame_quality(tree, sdf, 3.0)
    print(f"BraVa BH0002 zoom 3, period {period:.3f} mm: {q}")
    assert q["pixels"] > 5000
    assert q["angle"] < 10.0
    assert q["cv_U"] < 0.25
    assert q["period_U"] == pytest.approx(period, rel=0.1)


def test_redblack_converges_faster_than_jacobi(scenes):
    """Pitfall P8: same iteration count, red-black leaves a smaller local defect."""
    res = {}
    for scene in ("cross", "torus"):
        cam, g, per = scenes[scene]
        for sched in ("redblack", "jacobi"):
            for it in (1, 4):
                s = ScreenSpaceParameterization((N, N), per, schedule=sched, iterations=it,
                                                cull_margin=None)
                s.run(g["position"], g["normal"], g["mask"], g["guide"])
                res[scene, sched, it] = sum(ssp_energy(g["position"], g["normal"], g["mask"],
                                                       g["guide"], per, s.phases()))
    print(res)
    for scene in ("cross", "torus"):
        for it in (1, 4):
            assert res[scene, "redblack", it] < res[scene, "jacobi", it]


# -- coherence -------------------------------------------------------------------------------
def _rotate(scene, coherent, frames=30, step=1.0):
    cam0 = scene_camera((N, N))
    g0 = synthetic_gbuffer(cam0, scene)
    per = estimate_period(g0["position"], g0["normal"], g0["mask"])
    s = ScreenSpaceParameterization((N, N), per)
    pts = g0["position"][interior(g0, cam0)][::5]
    per_frame, first, prev = [], None, None
    for f in range(frames + 1):
        cam = scene_camera((N, N), azimuth=f * step)
        g = synthetic_gbuffer(cam, scene)
        s.run(g["position"], g["normal"], g["mask"], g["guide"],
              view_projection=cam.view_projection, previous=coherent and f > 0)
        U, V = s.uv()
        uv, vis = tracked_uv(cam, g, pts, U, V)
        if prev is not None:
            both = vis & prev[1]
            per_frame.append(np.median(circ(uv[both] - prev[0][both])))
        if first is None:
            first = (uv, vis)
        prev = (uv, vis)
    both = vis & first[1]
    return float(np.median(per_frame)), float(np.median(circ(uv[both] - first[0][both])))


@pytest.mark.parametrize("scene", ["cylinder", "cross"])
def test_coherence_under_rotation(scene):
    """1 degree a frame, 30 frames: median change of (U, V) at tracked surface points.

    The per-frame change includes the nearest-pixel sampling of the tracked points
    (about 0.5 px / period in px ~ 0.01); the drift from frame 0 to 30 shows the difference.
    """
    coh = _rotate(scene, True)
    scratch = _rotate(scene, False)
    print(f"{scene}: per-frame median / drift 0->30, with reprojection {coh}, "
          f"without {scratch}")
    assert coh[0] < 0.05
    assert coh[1] < 0.1
    assert scratch[1] > 2.0 * coh[1]


def _phase_at(F, g, x, y, gd):
    """F (U or V) at continuous pixel positions: bilinear mean of the unit phases of the four
    neighbours, each sign-aligned (P5) to the guide ``gd`` of the tracked point."""
    H, W = F.shape
    x0 = np.clip(np.floor(x).astype(int), 0, W - 2)
    y0 = np.clip(np.floor(y).astype(int), 0, H - 2)
    fx, fy = np.clip(x - x0, 0, 1), np.clip(y - y0, 0, 1)
    z = 0
    for dx, dy, wgt in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)),
                        (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):
        xx, yy = x0 + dx, y0 + dy
        sgn = np.where(np.einsum("ij,ij->i", g["guide"][yy, xx], gd) < 0, -1.0, 1.0)
        z = z + np.where(g["mask"][yy, xx], wgt, 0.0) * np.exp(2j * np.pi * sgn * F[yy, xx])
    return np.angle(z) / (2 * np.pi) % 1.0


def _rotate_liver(tree, sdf, previous, size=(384, 384), frames=30):
    """FramePipeline (default l_p "auto") turning 1 degree a frame; per-frame median change
    of U and V at surface points tracked from frame 0 (projected exactly, phases
    interpolated), guide signs aligned between frames."""
    from vesselvtk.render.ssp import screen_period
    from vesselvtk.render.frame import FramePipeline
    from vesselvtk.camera import default_camera as view_camera

    W, H = size
    cam0 = view_camera(tree.surface_bounds, size, elevation=20, zoom=2.0)
    fp = FramePipeline(sdf, size=size, period=screen_period(cam0, tree))
    pts, prev, changes = None, None, []
    for f in range(frames + 1):
        cam = view_camera(tree.surface_bounds, size, azimuth=f, elevation=20, zoom=2.0)
        img = fp.render(cam, previous=previous)
        g = {k: np.asarray(img.point_data[k]).reshape(H, W, -1)
             for k in ("position", "normal", "guide")}
        g["mask"] = np.asarray(img.point_data["mask"]).reshape(H, W) > 0
        if pts is None:
            pts = g["position"][interior(g, cam)][::7]
        x, y, _ = cam.project(pts)
        ix = np.clip(np.round(x).astype(int), 0, W - 1)
        iy = np.clip(np.round(y).astype(int), 0, H - 1)
        vis = g["mask"][iy, ix] & (np.linalg.norm(np.nan_to_num(g["position"][iy, ix]) - pts,
                                                  axis=-1) < 0.3)
        gd = g["guide"][iy, ix]
        uv = np.stack([_phase_at(np.asarray(img.point_data[k]).reshape(H, W), g, x, y, gd)
                       for k in ("U", "V")], -1)
        if prev is not None:
            both = vis & prev[2]
            flip = (np.einsum("ij,ij->i", gd, prev[1]) < 0)[:, None]
            d = circ(uv - np.where(flip, -prev[0], prev[0]))[both]
            changes.append(np.median(d, axis=0))
        prev = (uv, gd, vis)
    return np.median(np.array(changes), axis=0)


def test_coherence_liver_sample(liver_sdf):
    """The coherence target on the real 1000-edge sample (periods of about 8 px on screen):
    with reprojection the median change of (U, V) a frame is far below 0.05 period, without
    it the phases are new every frame (about 0.25, the mean of a uniform phase)."""
    tree, sdf = liver_sdf
    coh = _rotate_liver(tree, sdf, True)
    scratch = _rotate_liver(tree, sdf, False)
    print(f"liver sample, per-frame median change of U, V: with reprojection {coh}, "
          f"without {scratch}")
    assert np.all(coh < 0.05)
    assert np.all(scratch > 4 * coh)


def test_static_camera_converges_then_stops(scenes):
    cam, g, per = scenes["torus"]
    s = ScreenSpaceParameterization((N, N), per, static_runs=200)
    args = (g["position"], g["normal"], g["mask"], g["guide"])
    s.run(*args, view_projection=cam.view_projection)
    U0, _ = s.uv()
    changes = []
    for _ in range(200):
        ev = s.run(*args, view_projection=cam.view_projection, previous=True, static=True)
        if not ev:
            break
        changes.append(s.last_change)
    assert s.converged, changes[-5:]
    assert s.run(*args, view_projection=cam.view_projection, previous=True, static=True) == []
    U1, _ = s.uv()
    # converging keeps the pattern where it was (no jump)
    assert np.median(circ(U1 - U0)[g["mask"]]) < 0.05


# -- frame pipeline, device shading and the render CLI -----------------------------------------
def test_device_shading_matches_numpy():
    """The frame's shade kernel = shading.shade + patterns.pattern_ink + apply_pattern."""
    import vesselvtk as vv
    from vesselvtk.render.frame import FramePipeline
    from vesselvtk.camera import orbit_camera
    from vesselvtk.render.patterns import apply_pattern, pattern_ink
    from vesselvtk.render.shading import shade

    tree = vv.samples.liver_tree(n_edges=120)
    sdf = vv.SkeletonSDF(tree, resolution=48)
    size = (72, 56)
    for style in ("stipple", "hatch", "grid"):
        fp = FramePipeline(sdf, size=size, pattern=style, pattern_where=lambda s: s % 2 == 0)
        img = fp.render(orbit_camera(sdf, size))
        assert {"depth", "position", "normal", "segment", "mask", "guide", "U", "V",
                "rgba"} <= set(img.point_data.keys())
        ref = shade(fp.tracer.gbuffer(), silhouette=1.5)
        seg = np.asarray(img.point_data["segment"]).reshape(size[1], size[0])
        U = np.asarray(img.point_data["U"]).reshape(seg.shape)
        V = np.asarray(img.point_data["V"]).reshape(seg.shape)
        lum = ref[..., :3].astype(float).mean(-1)[::-1] / 255.0
        guide = np.asarray(img.point_data["guide"]).reshape(*seg.shape, 2)
        ink = pattern_ink(U, V, np.clip(lum, 0, 1), style=style,
                          where=(seg >= 0) & (seg % 2 == 0), guide=guide)
        ref = apply_pattern(ref, ink)
        d = np.abs(ref.astype(int) - fp.rgba().astype(int))
        assert (d > 2).mean() < 1e-3, style


def test_render_cli_pattern(tmp_path):
    import vesselvtk as vv
    from vesselvtk.cli import main

    tree = vv.samples.liver_tree(n_edges=80)
    src = tmp_path / "tree.vtp"
    vv.write_tree(tree, src)
    out = tmp_path / "x.png"
    rc = main(["render", str(src), "-o", str(out), "--size", "64", "--resolution", "48",
               "--pattern", "stipple", "--pattern-where", "radius<1.0"])
    assert rc in (0, None)
    assert out.is_file() and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["render", str(src), "-o", str(tmp_path / "y.png"), "--size", "32",
                 "--pattern", "grid", "--pattern-where", "radius~1"]) != 0


def test_pattern_gradient_is_sign_aligned():
    """Where the guide's sign flips, the solver stores the conjugate phase (U -> -U); the
    pattern's cell size must not see a fold there (pitfall P5)."""
    from vesselvtk.render.patterns import _grad

    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:40, 0:48].astype(float)
    U = (xx + 0.3 * yy) / 16.0
    sign = np.where(rng.random(U.shape) < 0.3, -1.0, 1.0)
    guide = np.stack([np.ones_like(U), 0.3 * np.ones_like(U)], -1) * sign[..., None]
    stored = (sign * U) % 1.0
    want = np.hypot(1 / 16.0, 0.3 / 16.0)
    assert np.allclose(_grad(stored, guide), want, atol=1e-9)
    assert np.abs(_grad(stored) - want).max() > 0.05     # without the guide: broken at folds


def test_static_runs_are_capped(scenes):
    """A still camera refines its frame at most ``static_runs`` times (default 3), then the
    runs do nothing; a moving camera starts the count again."""
    cam, g, per = scenes["torus"]
    s = ScreenSpaceParameterization((N, N), per, converge_tol=0.0)   # never "converged"
    args = (g["position"], g["normal"], g["mask"], g["guide"])
    vp = cam.view_projection
    s.run(*args, view_projection=vp)
    done = [bool(s.run(*args, view_projection=vp, previous=True, static=True))
            for _ in range(5)]
    assert done == [True, True, True, False, False] and not s.converged
    assert s.run(*args, view_projection=vp, previous=True)           # moving: solves
    assert s.run(*args, view_projection=vp, previous=True, static=True)


def test_a_dropped_pipeline_frees_its_buffers_at_once():
    """No reference cycle keeps a FramePipeline's parts (the S5 levels are ~230 MB at
    1024^2): a resized window drops the old pipeline, and with a cycle its buffers waited for
    a full garbage collection (three resizes at 1024^2 views: peak RSS 1.8 GB, 1.06 GB
    without). Checked with the collector off; kernel_ms still names each launch."""
    import gc
    import weakref

    import vesselvtk as vv
    from vesselvtk.camera import default_camera
    from vesselvtk.render.frame import FramePipeline

    tree = vv.samples.liver_tree(n_edges=100)
    sdf = vv.SkeletonSDF(tree, resolution=48)
    cam = default_camera(tree.surface_bounds, (96, 80))
    was = gc.isenabled()
    gc.disable()
    try:
        fp = FramePipeline(sdf, (96, 80))
        fp.render(cam)
        fp.render(cam)
        by_kernel = fp.ssp.kernel_ms(by_kernel=True)
        assert {"load_inputs", "optimize", "finish"} <= set(by_kernel), by_kernel
        parts = {n: weakref.ref(getattr(fp, n)) for n in ("ssp", "tracer", "guide", "bg")}
        parts["pipeline"] = weakref.ref(fp)
        del fp
        assert [n for n, r in parts.items() if r() is not None] == []
    finally:
        if was:
            gc.enable()
