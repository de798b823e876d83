"""Work-group shapes that do not depend on the size of the work (``vesselvtk.cl.nd_range``).

PoCL compiles a kernel anew for each work-group shape it runs; a launch with no local size
gets one that divides the global size, so before ``nd_range`` every new window size cost
seconds of compiles on its first frame. These tests record every launch (pyopencl's
``Kernel.__call__`` and ``enqueue_nd_range_kernel``) of a frame, a scene frame and point
queries at two different sizes and check that each kernel ran with the same explicit shapes
at both; the outputs themselves are checked against the numpy references elsewhere.
"""

from __future__ import annotations

import numpy as np
import pytest

from sdf_trees import random_tree


@pytest.fixture
def launches(monkeypatch):
    """The (kernel name, local size) of every launch while the fixture is active."""
    import pyopencl as cl

    log = []
    call, enqueue = cl.Kernel.__call__, cl.enqueue_nd_range_kernel

    def logged_call(self, queue, global_size, local_size, *args, **kw):
        log.append((self.function_name, None if local_size is None else tuple(local_size)))
        return call(self, queue, global_size, local_size, *args, **kw)

    def logged_enqueue(queue, kernel, global_size, local_size, *args, **kw):
        log.append((kernel.function_name, None if local_size is None else tuple(local_size)))
        return enqueue(queue, kernel, global_size, local_size, *args, **kw)

    monkeypatch.setattr(cl.Kernel, "__call__", logged_call)
    monkeypatch.setattr(cl, "enqueue_nd_range_kernel", logged_enqueue)
    return log


def shapes_of(log, run):
    """The set of (kernel, local size) launched by ``run()``."""
    del log[:]
    run()
    assert log, "nothing was launched"
    unsized = sorted({name for name, local in log if local is None})
    assert not unsized, f"launched without a local size: {unsized}"
    return set(log)


@pytest.fixture(scope="module")
def sdf():
    import vesselvtk as vv

    return vv.SkeletonSDF(random_tree(40, seed=3), resolution=48)


@pytest.mark.parametrize("sizes", [((801, 599), (333, 777)), ((512, 512), (640, 480))],
                         ids=["odd widths (partial spans)", "widths of 32s"])
def test_frame_shapes_do_not_depend_on_the_size(launches, sdf, sizes):
    from vesselvtk.camera import orbit_camera
    from vesselvtk.render.frame import FramePipeline

    def frame(size):
        fp = FramePipeline(sdf, size=size)
        for i in range(2):   # the second frame is a coherent one (reprojection, l_p)
            fp.render(orbit_camera(sdf, size, azimuth=20.0 * i))

    frame((96, 64))   # what a first frame builds once for the tree (the tracer's fine grid)
    a, b = (shapes_of(launches, lambda s=s: frame(s)) for s in sizes)
    assert a == b
    names = {name for name, _ in a}
    assert {"trace_tile", "shade", "gp_push_eigen", "push", "finish", "bg_unproject"} <= names


def test_scene_frame_and_queries_shapes_do_not_depend_on_the_size(launches, sdf):
    import vesselvtk as vv
    from vesselvtk.camera import orbit_camera

    scene = vv.Scene(random_tree(40, seed=3), resolution=48)
    rng = np.random.default_rng(0)
    lo, hi = np.asarray(sdf.bounds[::2]), np.asarray(sdf.bounds[1::2])

    def run(size, n):
        scene.render(orbit_camera(sdf, size), size=size)
        pts = rng.uniform(lo, hi, (n, 3))
        scene.distance(pts)
        sdf.distance(pts)
        sdf.closest_segment(pts)

    assert shapes_of(launches, lambda: run((301, 203), 1000)) == \
        shapes_of(launches, lambda: run((200, 150), 1237))
