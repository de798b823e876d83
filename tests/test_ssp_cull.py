"""Background culling of S5 (issue 12): only spans near the foreground are solved on the finest
levels (``ScreenSpaceParameterization(cull_margin=16)``, the default).

Measured when this was written (thin crossing cylinders, 256^2, 7.5 % foreground, 6 frames
turning 2 degrees, l_p 2; max / median over the foreground pixels of all frames, periods):
red-black U 5.1e-4 / 8.7e-7, V 7.6e-4 / 4.8e-7; Jacobi U 3.5e-4 / 1.2e-7, V 5.0e-5 / 0;
with cull_margin=8 the maximum grows to 4.9e-3 (red-black) and 1.5e-2 (Jacobi). On the
1000-edge liver sample (FramePipeline defaults, 512^2, 8 frames turning 1 degree): max 3.8e-5
(U) and 5.2e-5 (V), median 0; 22 / 25 / 33 % of the spans of levels 0 / 1 / 2 active.
"""

from __future__ import annotations

import numpy as np
import pytest

from vesselvtk.testing import scene_camera, synthetic_gbuffer
from vesselvtk.render.ssp import ScreenSpaceParameterization, estimate_period

from ssp_quality import circ, tracked_uv

N = 256


def _args(g):
    return g["position"], g["normal"], g["mask"], g["guide"]


def _pixels(act, width):
    """Span activity (H, pitch / 16) as a per-pixel (H, W) mask."""
    return np.repeat(act, 16, axis=1)[:, :width]


@pytest.fixture(scope="module")
def sequence():
    """Thin crossing cylinders far from the camera (7.5 % foreground), turning 2 degrees."""
    frames = []
    for f in range(6):
        cam = scene_camera((N, N), azimuth=2.0 * f, distance=24.0)
        frames.append((cam, synthetic_gbuffer(cam, "cross", radius=0.5)))
    g = frames[0][1]
    return frames, estimate_period(g["position"], g["normal"], g["mask"])


@pytest.mark.parametrize("schedule", ["redblack", "jacobi"])
def test_culled_matches_unculled_on_foreground(sequence, schedule):
    frames, per = sequence
    s = {m: ScreenSpaceParameterization((N, N), per, schedule=schedule, cull_margin=m)
         for m in (None, 16)}
    du, dv = [], []
    for f, (cam, g) in enumerate(frames):
        uv = {}
        for m, ss in s.items():
            ss.run(*_args(g), view_projection=cam.view_projection, previous=f > 0, lp=2)
            uv[m] = ss.uv()
        fg = g["mask"]
        du.append(circ(uv[16][0] - uv[None][0])[fg])
        dv.append(circ(uv[16][1] - uv[None][1])[fg])
    du, dv = np.concatenate(du), np.concatenate(dv)
    print(f"{schedule}: culled - unculled on the foreground, U max {du.max():.2e} median "
          f"{np.median(du):.2e}, V max {dv.max():.2e} median {np.median(dv):.2e}")
    assert s[16].cull_radii == [16, 10]
    assert s[16].active_fraction()[0] < 0.35   # culling did happen
    # 5e-3 period is far below a pixel of pattern (periods are >= 8 px)
    assert du.max() < 5e-3 and dv.max() < 5e-3
    assert np.median(du) < 1e-5 and np.median(dv) < 1e-5


@pytest.mark.parametrize("size,culled", [((300, 203), 1), ((1030, 300), 3)])
def test_odd_sizes(size, culled):
    """Rows of partial spans (W not a multiple of 16 or 32); one or three levels culled (those
    of at least 128^2 pixels)."""
    s = None
    for f in range(3):
        cam = scene_camera(size, azimuth=2.0 * f, distance=24.0)
        g = synthetic_gbuffer(cam, "cross", radius=0.5)
        if s is None:
            per = estimate_period(g["position"], g["normal"], g["mask"])
            s = {m: ScreenSpaceParameterization(size, per, cull_margin=m) for m in (None, 16)}
        uv = {}
        for m, ss in s.items():
            ss.run(*_args(g), view_projection=cam.view_projection, previous=f > 0, lp=2)
            uv[m] = ss.uv()
        assert np.isfinite(uv[16][0]).all() and np.isfinite(uv[16][1]).all()
        fg = g["mask"]
        assert circ(uv[16][0] - uv[None][0])[fg].max() < 5e-3
        assert circ(uv[16][1] - uv[None][1])[fg].max() < 5e-3
    assert len(s[16].cull_radii) == culled
    assert s[16].active_fraction()[0] < 0.3


def test_inactive_spans_hold_defined_values(sequence):
    """Inactive level-0 spans: psi = 0 (also right after they were active), U = V = 1/2, no
    NaN anywhere; active ones unit phases."""
    frames, per = sequence
    s = ScreenSpaceParameterization((N, N), per)
    seen_inactive_after_active = False
    prev_act = None
    for f, (cam, g) in enumerate(frames + frames[::-1]):
        s.run(*_args(g), view_projection=cam.view_projection, previous=f > 0, lp=2)
        act = _pixels(s.activity()[0], N)
        U, V = s.uv()
        ph = s.phases()
        assert np.isfinite(U).all() and np.isfinite(V).all() and np.isfinite(ph).all()
        assert 0.1 < act.mean() < 0.4
        assert act[g["mask"]].all()
        assert (ph[~act] == 0).all()
        assert (U[~act] == 0.5).all() and (V[~act] == 0.5).all()
        # unit up to the kernels' one-Newton-step normalisation (a few 1e-3)
        assert np.allclose(np.abs(ph[act]), 1.0, atol=1e-2)
        if prev_act is not None:
            seen_inactive_after_active |= bool((prev_act & ~act).any())
        prev_act = act
    assert seen_inactive_after_active   # the marks were rewritten where the region moved


def test_reproject_rejects_culled_pixels(sequence):
    """A pixel the previous frame culled has no phase to reproject: Rw = 0 there."""
    frames, per = sequence
    cam, g = frames[0]
    half = dict(g)
    half["mask"] = g["mask"].copy()
    half["mask"][:, N // 2:] = False
    s = ScreenSpaceParameterization((N, N), per)
    s.run(*_args(half), view_projection=cam.view_projection)
    act_a = _pixels(s.activity()[0], N)
    s.run(*_args(g), view_projection=cam.view_projection, previous=True, lp=2)
    act_b = _pixels(s.activity()[0], N)
    import pyopencl as cl

    pw, ps = s.pitch[0], s.pstride[0]
    raw = np.empty(5 * ps + 32, np.float32)
    cl.enqueue_copy(s.queue, raw, s._R[0])   # R: 5 planes, Rw the last (kernels/ssp.cl)
    s.queue.finish()
    rw = raw[16 + 4 * ps: 16 + 4 * ps + pw * N].reshape(N, pw)[:, :N]
    new = act_b & ~act_a
    assert new.sum() > 1000
    assert (rw[new] == 0).all()
    same = act_a & act_b & (half["mask"] == g["mask"])
    assert (rw[same] == 1).all()   # same view, same kind: accepted
    assert (rw[~act_b] == 0).all()


def test_activity_of_one_pixel_is_exact():
    """One foreground pixel: the active spans are exactly those within the margins (16 px at
    level 0, 10 at level 1, Chebyshev), and culling is on by default."""
    w, h = 320, 208
    yy, xx = np.mgrid[0:h, 0:w].astype(float) * 0.1
    pos = np.stack([xx, yy, np.zeros_like(xx)], -1)
    nrm = np.zeros_like(pos)
    nrm[..., 2] = 1
    gd = np.zeros((h, w, 2))
    gd[..., 0] = 1
    mask = np.zeros((h, w))
    mask[77, 100] = 1
    s = ScreenSpaceParameterization((w, h), 0.8)
    assert s.cull_margin == 16 and s.cull_radii == [16, 10]
    s.run(pos, nrm, mask, gd)
    act = s.activity()
    want0 = np.zeros_like(act[0])
    want0[77 - 16: 77 + 17, (100 - 16) // 16: (100 + 16) // 16 + 1] = True
    assert (act[0] == want0).all()
    want1 = np.zeros_like(act[1])
    want1[38 - 10: 38 + 11, (50 - 10) // 16: (50 + 10) // 16 + 1] = True
    assert (act[1] == want1).all()
    assert act[2].all()   # level 2 (80 x 52 px) is not culled
    fr = s.active_fraction()
    assert fr[0] == pytest.approx(want0[:, :w // 16].mean())
    U, V = s.uv()
    assert np.isfinite(U).all() and np.isfinite(V).all()
    # a regular grid of the period where solved (the plane's U advances 0.125 period a pixel)
    d = (U[77, 90:110] - U[77, 89:109]) % 1.0
    assert np.allclose(np.minimum(d, 1 - d), 0.125, atol=1e-3)
    s.set_cull(None)
    s.run(pos, nrm, mask, gd)
    assert all(a.all() for a in s.activity())
    assert s.active_fraction() == [1.0] * s.nlevels


def _track(frames, per, cull_margin):
    """Median per-frame change of (U, V) at surface points of frame 0 (nearest pixel)."""
    cam0, g0 = frames[0]
    s = ScreenSpaceParameterization((N, N), per, cull_margin=cull_margin)
    pts = g0["position"][g0["mask"]][::5]
    prev, changes = None, []
    for f, (cam, g) in enumerate(frames):
        s.run(*_args(g), view_projection=cam.view_projection, previous=f > 0)
        U, V = s.uv()
        uv, vis = tracked_uv(cam, g, pts, U, V)
        if prev is not None:
            both = vis & prev[1]
            changes.append(np.median(circ(uv[both] - prev[0][both]), axis=0))
        prev = (uv, vis)
    return np.median(np.array(changes), axis=0)


def test_culled_coherence_under_rotation():
    """Turning 1 degree a frame with culling keeps the coherence target (median change of
    the tracked (U, V) < 0.05 period a frame) and matches the unculled solve's."""
    frames = []
    for f in range(16):
        cam = scene_camera((N, N), azimuth=1.0 * f, distance=24.0)
        frames.append((cam, synthetic_gbuffer(cam, "cross", radius=0.5)))
    g = frames[0][1]
    per = estimate_period(g["position"], g["normal"], g["mask"])
    culled = _track(frames, per, 16)
    full = _track(frames, per, None)
    print(f"per-frame median change of U, V: culled {culled}, unculled {full}")
    assert np.all(culled < 0.05)
    assert np.all(np.abs(culled - full) < 0.005)


def test_liver_default_frame_is_culled():
    """The default FramePipeline frame of the 1000-edge sample: culling is on, a quarter of
    the level-0 spans is solved, and on the vessels U, V equal the unculled solve's."""
    import vesselvtk as vv
    from vesselvtk.camera import orbit_camera
    from vesselvtk.render.frame import FramePipeline

    tree = vv.samples.liver_tree(n_edges=1000)
    sdf = vv.SkeletonSDF(tree, resolution=128)
    size = (512, 512)
    fps = [FramePipeline(sdf, size=size) for _ in range(2)]
    assert fps[0].ssp.cull_margin == 16
    fps[1].ssp.set_cull(None)
    du, dv = [], []
    for f in range(3):
        cam = orbit_camera(sdf, size, azimuth=1.0 * f)
        out = []
        for fp in fps:
            fp.render(cam)
            img = fp.read(("U", "V", "segment"))
            out.append({k: np.asarray(img.point_data[k]) for k in ("U", "V", "segment")})
        fg = out[1]["segment"] >= 0
        assert np.isfinite(out[0]["U"]).all() and np.isfinite(out[0]["V"]).all()
        du.append(circ(out[0]["U"] - out[1]["U"])[fg])
        dv.append(circ(out[0]["V"] - out[1]["V"])[fg])
    fr = fps[0].ssp.active_fraction()
    du, dv = np.concatenate(du), np.concatenate(dv)
    print(f"liver 512^2: active spans by level {fr[:4]}; culled - unculled on the vessels "
          f"U max {du.max():.2e} median {np.median(du):.2e}, V max {dv.max():.2e} median "
          f"{np.median(dv):.2e}")
    assert 0.12 < fr[0] < 0.35 and 0.12 < fr[1] < 0.4
    assert fps[1].ssp.active_fraction()[0] == 1.0
    assert du.max() < 5e-3 and dv.max() < 5e-3
    assert np.median(du) < 1e-5 and np.median(dv) < 1e-5


def test_switching_culling_mid_sequence(sequence):
    """Culling turned off and on again between coherent frames: no NaN, the marks of the
    inactive spans are rewritten, and the foreground matches an always-unculled solve."""
    frames, per = sequence
    s = ScreenSpaceParameterization((N, N), per)
    ref = ScreenSpaceParameterization((N, N), per, cull_margin=None)
    for f, (cam, g) in enumerate(frames):
        if f == 2:
            s.set_cull(None)
        if f == 3:
            s.set_cull(16)
        for ss in (s, ref):
            ss.run(*_args(g), view_projection=cam.view_projection, previous=f > 0, lp=2)
        U, V = s.uv()
        Ur, Vr = ref.uv()
        assert np.isfinite(U).all() and np.isfinite(V).all()
        act = _pixels(s.activity()[0], N)
        assert (s.phases()[~act] == 0).all() and (U[~act] == 0.5).all()
        fg = g["mask"]
        assert circ(U - Ur)[fg].max() < 5e-3 and circ(V - Vr)[fg].max() < 5e-3
    assert s.cull_radii == [16, 10]
