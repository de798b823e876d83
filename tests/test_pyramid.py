"""Pull-push pyramid (S4): equations, borders, OpenCL against the numpy float64 oracle."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from vesselvtk.render.pyramid import PullPush, pull_push, pull_push_reference, pyramid_shapes

MODES = [(push, ph) for push in ("bspline", "box") for ph in ("sum", "mean")]
IMPLS = {"cl": pull_push, "ref": pull_push_reference}


def _rel(a, b):
    return float(np.abs(np.asarray(a, float) - b).max() / max(np.abs(b).max(), 1e-30))


def _sparse(rng, shape, channels=None, frac=0.05):
    full = shape if channels is None else shape + (channels,)
    g = rng.normal(size=full)
    w = np.where(rng.random(shape) < frac, rng.uniform(0.05, 1.0, shape), 0.0)
    w[rng.random(shape) < frac / 2] = 1.0
    g[w == 0] = np.nan  # values under zero weight must never be used
    return g, w


def _smooth_scene(shape=(128, 160), seed=1):
    """A smooth function known everywhere, sampled on random discs (w = 1)."""
    rng = np.random.default_rng(seed)
    h, w = shape
    y, x = np.mgrid[0:h, 0:w]
    f = np.sin(x / 17.0) + np.cos(y / 13.0) + 2e-4 * x * y
    mask = np.zeros(shape, bool)
    for _ in range(12):
        cx, cy, r = rng.uniform(0, w), rng.uniform(0, h), rng.uniform(3, 8)
        mask |= (x - cx) ** 2 + (y - cy) ** 2 < r * r
    return f, mask


def test_pyramid_shapes():
    assert pyramid_shapes((1024, 768))[-1] == (1, 1)
    assert len(pyramid_shapes((1024, 1024))) == 11
    assert pyramid_shapes((37, 53))[:3] == [(37, 53), (19, 27), (10, 14)]
    with pytest.raises(ValueError, match=r"at least 1x1, got \(0, 5\)"):
        pyramid_shapes((0, 5))


@pytest.mark.parametrize("impl", IMPLS)
@pytest.mark.parametrize("push,pull_h", MODES)
def test_constant_field_reproduced(impl, push, pull_h):
    rng = np.random.default_rng(0)
    shape = (37, 53)
    w = np.where(rng.random(shape) < 0.1, rng.random(shape), 0.0)
    for c in (0.5, -4.0):  # powers of two pass every weighted mean exactly: bit for bit
        g, wout = IMPLS[impl](np.full(shape, c), w, k=3.0, push=push, pull_h=pull_h)
        assert np.array_equal(g, np.full(shape, c)), (c, np.abs(g - c).max())
        assert np.all((wout >= 0) & (wout <= 1))
    c = 0.7310585  # any other constant: within float rounding of the weighted means
    g, _ = IMPLS[impl](np.full(shape, c), w, k=3.0, push=push, pull_h=pull_h)
    tol = 4 * np.finfo(np.float32).eps if impl == "cl" else 1e-14
    assert np.abs(g - c).max() <= tol * c


@pytest.mark.parametrize("impl", IMPLS)
@pytest.mark.parametrize("push,pull_h", MODES)
@pytest.mark.parametrize("shape", [(37, 53), (64, 64), (1, 9)])
def test_single_pixel_fills_image(impl, push, pull_h, shape):
    g = np.full(shape, np.nan)
    w = np.zeros(shape)
    g[shape[0] // 3, shape[1] - 1] = 2.5
    w[shape[0] // 3, shape[1] - 1] = 1.0
    out, wout = IMPLS[impl](g, w, k=25.0, push=push, pull_h=pull_h)
    assert np.allclose(out, 2.5, rtol=1e-6, atol=0)
    if pull_h == "sum":
        assert np.allclose(wout, 1.0)
    else:  # the top weight is the coverage fraction (pitfall P3)
        assert wout.min() > 0 and wout[w == 0].max() < 1


@pytest.mark.parametrize("impl", IMPLS)
@pytest.mark.parametrize("k", [1.0, 2.5, 25.0])
def test_unit_weight_keeps_value(impl, k):
    rng = np.random.default_rng(2)
    g, w = _sparse(rng, (37, 53), channels=3, frac=0.2)
    out, wout = IMPLS[impl](g, w, k=k)
    one = w == 1.0
    # alpha = 1 - (1 - 1)^k = 1: the pixel's own value, bit for bit (in float32 for OpenCL)
    expect = g[one].astype(np.float32 if impl == "cl" else np.float64)
    assert np.array_equal(out[one], expect)
    assert np.all(wout[one] == 1.0)


def test_larger_k_stays_closer_to_nearby_data():
    """Seed Fig. 5: k = 25 trusts local data more than k = 1. Measured on a smooth function
    sampled on discs: mean error on the background pixels within 3 px of the data."""
    f, mask = _smooth_scene()
    dist = ndimage.distance_transform_edt(~mask)
    near = (dist > 0) & (dist <= 3)
    err = {}
    for k in (1.0, 5.0, 25.0):
        g, _ = pull_push(np.where(mask, f, np.nan), mask.astype(float), k=k, pull_h="mean")
        err[k] = float(np.abs(g - f)[near].mean())
    # measured: 0.32, 0.14, 0.12
    assert err[25.0] < err[5.0] < err[1.0]
    assert err[25.0] < 0.5 * err[1.0]


def test_k_irrelevant_for_sum_pull_with_binary_weights():
    """With h = 1 and w in {0, 1} every pulled weight is 0 or 1, so alpha is too."""
    f, mask = _smooth_scene()
    a, _ = pull_push_reference(np.where(mask, f, 0), mask.astype(float), k=1.0)
    b, _ = pull_push_reference(np.where(mask, f, 0), mask.astype(float), k=25.0)
    assert np.array_equal(a, b)
    # ... but fractional weights make k matter again
    a, _ = pull_push_reference(np.where(mask, f, 0), 0.5 * mask, k=1.0)
    b, _ = pull_push_reference(np.where(mask, f, 0), 0.5 * mask, k=25.0)
    assert np.abs(a - b).max() > 1e-3


@pytest.mark.parametrize("push,pull_h", MODES)
@pytest.mark.parametrize("shape,channels", [((37, 53), None), ((37, 53), 2), ((37, 53), 3),
                                            ((53, 37), 3), ((1, 1), None), ((2, 7), None)])
def test_opencl_equals_reference_small(push, pull_h, shape, channels):
    rng = np.random.default_rng(3)
    g, w = _sparse(rng, shape, channels, frac=0.1)
    if shape == (1, 1):
        w[:] = 0.5
        g[:] = 1.25
    for k in (1.0, 25.0, 2.5):
        a, aw = pull_push(g, w, k=k, push=push, pull_h=pull_h)
        b, bw = pull_push_reference(g, w, k=k, push=push, pull_h=pull_h)
        assert a.shape == b.shape and a.dtype == np.float32
        assert _rel(a, b) < 1e-5 and np.abs(aw - bw).max() < 1e-5, (k, _rel(a, b))


@pytest.mark.parametrize("w0", [0.0, 1.5, -0.5, np.nan])
def test_one_pixel_image_as_the_reference(w0):
    """A 1x1 image (no level to pull): the weight clamped to [0, 1] and the value 0 under
    weight 0, as every pull reads its pixels (it was copied through unchanged)."""
    g, w = np.array([[0.75]]), np.array([[w0]])
    a, aw = pull_push(g, w)
    b, bw = pull_push_reference(g, w)
    np.testing.assert_array_equal(a, b.astype(np.float32))
    np.testing.assert_array_equal(aw, bw.astype(np.float32))


@pytest.mark.parametrize("shape,channels", [((768, 1024), None), ((1024, 768), 3)])
def test_opencl_equals_reference_large(shape, channels):
    rng = np.random.default_rng(4)
    g, w = _sparse(rng, shape, channels, frac=0.3)
    a, aw = pull_push(g, w, k=25.0)
    b, bw = pull_push_reference(g, w, k=25.0)
    assert _rel(a, b) < 1e-5 and np.abs(aw - bw).max() < 1e-5


@pytest.mark.parametrize("dtype", [np.float64, np.float32, np.float16])
def test_input_dtypes_and_layouts_agree(dtype):
    """float64 and float32 images are read by the kernels where they lie (float64 by the
    level-0 kernels that convert in their lanes), other dtypes and strided arrays are
    converted on the host: every path gives the reference's answer, inputs untouched."""
    from vesselvtk.render.pyramid import _cached

    rng = np.random.default_rng(7)
    g, w = _sparse(rng, (96, 128), None, frac=0.2)
    b, bw = pull_push_reference(g, w, k=25.0)
    gi, wi = g.astype(dtype), w.astype(dtype)
    keep = (gi.copy(), wi.copy())
    a, aw = pull_push(gi, wi, k=25.0)
    assert np.array_equal(gi, keep[0], equal_nan=True)
    assert np.array_equal(wi, keep[1], equal_nan=True)
    tol = 2e-3 if dtype == np.float16 else 1e-5
    assert _rel(a, b) < tol and np.abs(aw - bw).max() < tol
    # a strided view (not C-contiguous) takes the same answer
    gs = np.zeros((96, 256), dtype)[:, ::2]
    gs[:] = gi
    a2, _ = pull_push(gs, wi, k=25.0)
    assert np.array_equal(a2, a)
    if dtype == np.float64:
        assert _cached((96, 128), 1, 25.0, "bspline", "sum", 0, 1e-6).reads_float64()


def test_position_factor_equals_reference():
    rng = np.random.default_rng(5)
    g, w = _sparse(rng, (37, 53), 3, frac=0.1)
    y, x = np.mgrid[0:37, 0:53]
    pos = np.stack([x * 0.1, y * 0.1, np.sin(x / 5.0)], axis=-1)
    for push in ("box", "bspline"):
        a, aw = pull_push(g, w, positions=pos, push=push, eps=1e-4)
        b, bw = pull_push_reference(g, w, positions=pos, push=push, eps=1e-4)
        assert _rel(a, b) < 1e-5 and np.abs(aw - bw).max() < 1e-5
        c, _ = pull_push_reference(g, w, push=push)
        assert np.abs(b - c).max() > 1e-3  # the factor does change the mix


def test_weights_reach_one_with_sum_pull():
    rng = np.random.default_rng(6)
    shape = (200, 300)
    w = np.zeros(shape)
    idx = rng.choice(w.size, 20, replace=False)  # 0.03 % coverage
    w.flat[idx] = 1.0
    g = rng.normal(size=shape)
    _, ws = pull_push(g, w, pull_h="sum")
    assert ws.min() == 1.0
    _, wm = pull_push_reference(g, w, pull_h="mean")
    assert wm[w == 0].max() < 0.1 and wm.min() < 1e-3  # confidence lost by level (P3)


def test_device_class_reuse_in_place_and_out():
    import pyopencl as cl

    rng = np.random.default_rng(7)
    shape = (45, 61)
    pp = PullPush(shape, 2, k=25.0)
    ctx, q, mf = pp.rt.context, pp.queue, cl.mem_flags
    ref = None
    for frame in range(3):
        g, w = _sparse(rng, shape, 2, frac=0.2)
        g = np.nan_to_num(g).astype(np.float32)
        w = w.astype(np.float32)
        gb = cl.Buffer(ctx, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=g)
        wb = cl.Buffer(ctx, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=w)
        go = cl.Buffer(ctx, mf.READ_WRITE, g.nbytes)
        wo = cl.Buffer(ctx, mf.READ_WRITE, w.nbytes)
        evs = pp.run(gb, wb, go, wo)
        assert len(evs) == 2 * (len(pp.shapes) - 1) and pp.kernel_ms() > 0
        a, aw = np.empty_like(g), np.empty_like(w)
        cl.enqueue_copy(q, a, go)
        cl.enqueue_copy(q, aw, wo)
        gin = np.empty_like(g)
        cl.enqueue_copy(q, gin, gb)
        assert np.array_equal(gin, g)  # out-of-place leaves the input alone
        pp.run(gb, wb)  # in place
        b = np.empty_like(g)
        cl.enqueue_copy(q, b, gb)
        q.finish()
        assert np.array_equal(a, b)
        ref = pull_push_reference(g, w, k=25.0)[0]
        assert _rel(a, ref) < 1e-5


def test_bad_input():
    with pytest.raises(ValueError, match="weights"):
        pull_push(np.zeros((4, 4)), np.zeros((4, 5)))
    with pytest.raises(ValueError, match="push"):
        pull_push(np.zeros((4, 4)), np.zeros((4, 4)), push="cubic")
    with pytest.raises(ValueError, match="pull_h"):
        pull_push_reference(np.zeros((4, 4)), np.zeros((4, 4)), pull_h="max")
    with pytest.raises(ValueError, match="k"):
        pull_push(np.zeros((4, 4)), np.zeros((4, 4)), k=0)
    with pytest.raises(ValueError, match="position"):
        PullPush((4, 4), positions=3).run(None, None)
    # filters never modify their input
    g = np.arange(16.0).reshape(4, 4)
    w = np.eye(4)
    pull_push(g, w)
    assert g[0, 1] == 1.0 and w[0, 1] == 0.0
