"""vesselvtk.cl.Runtime.new_kernel: typed scalar arguments, the invoker kept once a process."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="module")
def rt():
    from vesselvtk.cl import get_runtime

    return get_runtime()


def _scan(rt, k, counts, n):
    import pyopencl as cl

    mf = cl.mem_flags
    cnt = cl.Buffer(rt.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=counts)
    out = cl.Buffer(rt.context, mf.READ_WRITE, counts.nbytes)
    k(rt.queue, (1,), (1,), cnt, out, n)
    res = np.empty_like(counts)
    cl.enqueue_copy(rt.queue, res, out)
    return res


@pytest.mark.parametrize("n", [7, np.int32(7), np.int64(7)])
def test_typed_scalars_accept_python_and_numpy_ints(rt, n):
    counts = np.arange(1, 11, dtype=np.uint32)
    k = rt.new_kernel(rt.program("runtime.cl"), "serial_scan")
    got = _scan(rt, k, counts, n)
    want = np.concatenate([[0], np.cumsum(counts[:6])])
    assert np.array_equal(got[:7], want)


def test_kernels_of_one_name_share_the_invoker_and_keep_their_own_arguments(rt):
    from vesselvtk.cl import runtime

    prg = rt.program("runtime.cl")
    a, b = rt.new_kernel(prg, "serial_scan"), rt.new_kernel(prg, "serial_scan")
    assert a is not b
    keys = [k for k in runtime._INVOKERS if k[1] == "serial_scan"]
    assert len(keys) == 1 and runtime._INVOKERS[keys[0]], keys
    ca = np.full(8, 2, np.uint32)
    cb = np.full(8, 3, np.uint32)
    assert np.array_equal(_scan(rt, a, ca, 8), 2 * np.arange(8))
    assert np.array_equal(_scan(rt, b, cb, 8), 3 * np.arange(8))


def test_falls_back_to_pyopencl_s_own_typing(rt, monkeypatch):
    """Where pyopencl's internals differ (no invoker of ours), set_scalar_arg_dtypes."""
    from vesselvtk.cl import runtime

    prg = rt.program("runtime.cl")
    rt.new_kernel(prg, "serial_scan")
    for key in [k for k in runtime._INVOKERS if k[1] == "serial_scan"]:
        monkeypatch.setitem(runtime._INVOKERS, key, False)
    k = rt.new_kernel(prg, "serial_scan")
    counts = np.ones(5, np.uint32)
    # a Python int: an untyped kernel would refuse it (clSetKernelArg: invalid argument)
    assert np.array_equal(_scan(rt, k, counts, 5), np.arange(5))


def test_an_untyped_kernel_refuses_a_python_int(rt):
    """What the typing buys (the check above would pass on an untyped kernel otherwise)."""
    import pyopencl as cl

    k = cl.Kernel(rt.program("runtime.cl"), "serial_scan")
    with pytest.raises(cl.LogicError, match="invalid kernel argument"):
        _scan(rt, k, np.ones(5, np.uint32), 5)


@pytest.mark.parametrize("nbytes", [0, 4, 64, 100, 4096, 4096 + 68])
def test_zero_sets_exactly_the_first_bytes(rt, nbytes):
    """Whole 64-byte words by the kernel, the rest by a fill; the bytes after stay."""
    import pyopencl as cl

    host = np.full(8192, 7, np.uint8)
    buf = cl.Buffer(rt.context, cl.mem_flags.READ_WRITE | cl.mem_flags.COPY_HOST_PTR,
                    hostbuf=host)
    ev = rt.zero(buf, nbytes)
    assert (ev is None) == (nbytes == 0)
    out = np.empty_like(host)
    cl.enqueue_copy(rt.queue, out, buf)
    assert not out[:nbytes].any()
    assert (out[nbytes:] == 7).all()
